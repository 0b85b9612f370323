"""The implicit solver derivative (aerobull_jax/implicit.py): the same physics as
mjx.step, the tangent that the unrolled Newton iterations converge to, and reverse
mode at the full iteration count, in a state where the tip presses on the wall."""

import types

import jax
import jax.numpy as jp
import numpy as np
import pytest
from aerobull_jax._mjx import mjx

from aerobull_jax import implicit, sim
from aerobull_jax.tasks import task1


@pytest.fixture(scope="module")
def pressing(built, task1_default):
    """Zone 2 of the default Task 1 (alpha at 90 deg, the tip pushing), at rest, with
    that moment's controls."""
    tr = task1_default
    i = int(np.searchsorted(tr["t"], 12.0))
    assert tr["phase"][i] == task1.SELF_DISPLACE and np.degrees(tr["alpha"][i]) > 89.0
    cmd = types.SimpleNamespace(thrust=jp.asarray(tr["thrust"][i]), alpha=jp.asarray(tr["alpha_ref"][i]),
                                l=jp.asarray(tr["l_ref"][i]))
    ctrl = task1.ctrl_vector(built.idx, built.mj_model.nu, cmd, jp.asarray(tr["tau_arm"][i]))
    d = mjx.make_data(built.mjx_model)
    # every leaf placed as make_data's are: jit(mjx.step) on it is then the program that
    # tests/test_realism.py compiles (an uncommitted leaf would lower another one)
    return jax.device_put(d.replace(qpos=jp.asarray(tr["qpos"][i]), ctrl=ctrl), d.qpos.sharding)


def _qvel_after(step, mx, d):
    return lambda u: step(mx, d.replace(ctrl=u)).qvel


def test_same_primal_as_mjx_step_with_the_tip_loaded(built, pressing):
    mx = built.mjx_model
    a = jax.jit(mjx.step)(mx, pressing)
    b = jax.jit(implicit.step)(mx, pressing)
    tip, _ = sim.contact_slots(built)
    assert -float(sim.wall_force_mjx(a, tip)[0]) > 5.0  # the contact carries the push
    for f in ("qpos", "qvel", "qacc", "qfrc_constraint"):
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), err_msg=f)
    np.testing.assert_array_equal(np.asarray(a._impl.efc_force), np.asarray(b._impl.efc_force))


@pytest.fixture(scope="module")
def tangents(built, pressing):
    """d qvel / d ctrl along ``du`` (thrusts and tilt) after one step, both ways."""
    mx = built.mjx_model
    u0 = pressing.ctrl
    du = jp.zeros_like(u0).at[jp.asarray(built.idx.act_rotor)].set(1.0).at[built.idx.act_tilt].set(0.1)
    out = {"u0": u0, "du": du}
    for name, step in (("unrolled", mjx.step), ("implicit", implicit.step)):
        f = _qvel_after(step, mx, pressing)
        out[name] = np.asarray(jax.jit(lambda u, v: jax.jvp(f, (u,), (v,))[1])(u0, du))
    return out


def test_tangent_equals_the_converged_unrolled_tangent(tangents):
    t_unrolled, t_implicit = tangents["unrolled"], tangents["implicit"]
    assert np.all(np.isfinite(t_implicit)) and np.linalg.norm(t_unrolled) > 1e-4
    assert np.linalg.norm(t_implicit - t_unrolled) <= 2e-3 * np.linalg.norm(t_unrolled)


def test_reverse_mode_runs_at_full_iterations_and_transposes_the_tangent(built, pressing, tangents):
    # With the MJCF's 20 solver iterations, jax.vjp of mjx.step would have to transpose the
    # solver's while_loop; the implicit step has none to transpose.
    assert int(built.mj_model.opt.iterations) > 1
    f = _qvel_after(implicit.step, built.mjx_model, pressing)
    ct = jp.zeros_like(pressing.qvel).at[0].set(1.0).at[2].set(0.5).at[built.idx.qvel_plate].set(0.3)
    vj = jax.jit(lambda u, c: jax.vjp(f, u)[1](c)[0])(tangents["u0"], ct)
    lhs = float(np.dot(np.asarray(ct), tangents["implicit"]))
    rhs = float(jp.dot(vj, tangents["du"]))
    assert np.isfinite(lhs) and abs(lhs) > 1e-6
    assert rhs == pytest.approx(lhs, rel=1e-4)
