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


def _directions(built, pressing):
    """A control direction (thrusts and tilt) and a cotangent of qvel (base x, z and the plate)."""
    du = jp.zeros_like(pressing.ctrl).at[jp.asarray(built.idx.act_rotor)].set(1.0).at[built.idx.act_tilt].set(0.1)
    ct = jp.zeros_like(pressing.qvel).at[0].set(1.0).at[2].set(0.5).at[built.idx.qvel_plate].set(0.3)
    return du, ct


@pytest.fixture(scope="module")
def implicit_step(built, pressing):
    """One program of the implicit step at ``pressing``: its state after the step, d qvel / d ctrl
    along ``du`` (its linearization) and that linearization transposed on ``ct`` (reverse mode)."""
    du, ct = _directions(built, pressing)

    def everything(mx, d, du, ct):
        def f(u):
            out = implicit.step(mx, d.replace(ctrl=u))
            return out.qvel, out

        _, lin, after = jax.linearize(f, d.ctrl, has_aux=True)
        (vj,) = jax.linear_transpose(lin, d.ctrl)(ct)
        return after, lin(du), vj

    after, tangent, vj = jax.jit(everything)(built.mjx_model, pressing, du, ct)
    return {"after": after, "tangent": np.asarray(tangent), "vj": np.asarray(vj), "du": du, "ct": ct}


def test_same_primal_as_mjx_step_with_the_tip_loaded(built, pressing, implicit_step):
    a = jax.jit(mjx.step)(built.mjx_model, pressing)
    b = implicit_step["after"]
    tip, _ = sim.contact_slots(built)
    assert -float(sim.wall_force_mjx(a, tip, 3, elliptic=built.idx.elliptic_cone)[0]) > 5.0  # the contact carries the push
    for f in ("qpos", "qvel", "qacc", "qfrc_constraint"):
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), err_msg=f)
    np.testing.assert_array_equal(np.asarray(a._impl.efc_force), np.asarray(b._impl.efc_force))


def test_the_wall_force_decodes_the_model_cone_as_the_c_engine_does(built, pressing):
    # the elliptic cone's 3 rows per contact against mj_contactForce at the same state: decoding
    # them as the pyramid's 4 would read half the push (2.9 of 5.5 N here) and a wrong friction
    import mujoco

    assert built.idx.elliptic_cone
    a = jax.jit(mjx.step)(built.mjx_model, pressing)  # its contacts and forces are those at ``pressing``
    m = built.mj_model
    c = mujoco.MjData(m)
    c.qpos[:], c.ctrl[:] = np.asarray(pressing.qpos), np.asarray(pressing.ctrl)
    mujoco.mj_step(m, c)
    slots = sim.contact_slots(built)
    pairs = [{int(m.pair_geom1[p]), int(m.pair_geom2[p])} for p in (built.idx.tip_pair, built.idx.ee_pair)]
    for slot, f_c in zip(slots, sim.wall_forces_c(m, c, pairs)):
        f_mjx = np.asarray(sim.wall_force_mjx(a, slot, 3, elliptic=True))
        np.testing.assert_allclose(f_mjx, f_c, atol=2e-3 * max(1.0, np.abs(f_c).max()))
    assert -sim.wall_forces_c(m, c, pairs)[0][0] > 5.0


def test_tangent_matches_central_differences_where_the_unrolled_one_is_nan(built, pressing, implicit_step):
    # d qvel / d ctrl along du after one step: the implicit tangent against central differences
    # of mjx.step. On the elliptic cone the tangent through the unrolled iterations (mjx.step's
    # forward mode) is NaN, which is why ``solver_grad="unrolled"`` is refused there: if MJX
    # fixes it, this test fails and the refusal can go.
    # on the primal test's program (jit(mjx.step) on make_data's placement), not one of its own
    step = jax.jit(mjx.step)

    def f(u):
        return step(built.mjx_model, pressing.replace(ctrl=jax.device_put(u, pressing.qpos.sharding))).qvel

    du, h = implicit_step["du"], 1e-2
    fd = (np.asarray(f(pressing.ctrl + h * du)) - np.asarray(f(pressing.ctrl - h * du))) / (2 * h)
    t_implicit = implicit_step["tangent"]
    assert np.all(np.isfinite(t_implicit)) and np.linalg.norm(fd) > 1e-4
    assert np.linalg.norm(t_implicit - fd) <= 2e-3 * np.linalg.norm(fd)
    t_unrolled = np.asarray(jax.jit(lambda u, v: jax.jvp(_qvel_after(mjx.step, built.mjx_model, pressing),
                                                         (u,), (v,))[1])(pressing.ctrl, du))
    assert not np.all(np.isfinite(t_unrolled))


def test_reverse_mode_runs_at_full_iterations_and_transposes_the_tangent(built, implicit_step):
    # With the MJCF's 20 solver iterations, reverse mode through mjx.step would have to transpose
    # the solver's while_loop; the implicit step's linearization has none to transpose.
    assert int(built.mj_model.opt.iterations) > 1
    lhs = float(np.dot(np.asarray(implicit_step["ct"]), implicit_step["tangent"]))
    rhs = float(jp.dot(implicit_step["vj"], implicit_step["du"]))
    assert np.isfinite(lhs) and abs(lhs) > 1e-6
    assert rhs == pytest.approx(lhs, rel=1e-4)
