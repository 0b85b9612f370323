"""Task 1 (seed Sec. VII-B): the closed loop on MJX, checked against the seed and
against the MuJoCo C engine."""

import jax
import numpy as np
import pytest

from aerobull_jax import model, sim
from aerobull_jax.tasks import task1


def test_task1_reproduces_the_seed(task1_default, params):
    m = task1.metrics(task1_default, params)
    assert m["zone2_reached"]
    assert m["alpha_zone2_deg"] >= 88.0
    assert m["l_at_alpha90_m"] == pytest.approx(0.25, abs=0.03)  # seed: 0.25 m (L was fitted to it)
    assert 0.25 <= m["l_star_m"] <= 0.31  # seed: 0.281 m
    assert not (m["flipped"] or m["slipped"] or m["nonfinite"] or m["contact_lost"])
    # Zone 3: the plate comes home and alpha falls
    assert m["l_end_zone3_m"] < 0.01
    assert m["alpha_end_zone3_deg"] < m["alpha_zone2_deg"] - 30


def test_task1_phases_in_order(task1_default):
    phase = task1_default["phase"]
    assert np.all(np.diff(phase) >= 0)
    assert set(np.unique(phase)) == {task1.APPROACH, task1.PRESS, task1.SELF_DISPLACE, task1.RETURN}


def test_task1_push_force_matches_the_impedance_setpoint(task1_default, params):
    # The set-point penetration times K_x is the commanded push (10 N).
    m = task1.metrics(task1_default, params)
    assert m["push_force_zone2_N"] == pytest.approx(10.0, rel=0.03)
    # Zone 2 is static: the engine's rotor forces along world x balance the wall's reaction.
    # The back thrust is tilted by alpha + pitch and the front thrust by the pitch.
    tr = task1_default
    z2 = task1.zones(tr)["zone2"]
    pitch = tr["rpy"][z2][:, 1]
    act = tr["act_force"][z2]
    front = act[:, [0, 1, 5, 6]].sum(axis=1)
    back = act[:, [2, 3, 4, 7]].sum(axis=1)
    fx = front * np.sin(pitch) + back * np.sin(tr["alpha"][z2] + pitch)
    np.testing.assert_allclose(fx.mean(), tr["f_n"][z2].mean(), rtol=0.01)
    # and most of the push is the back thrust, all horizontal (the seed's point)
    assert back.mean() > 0.9 * tr["f_n"][z2].mean()


def test_mjx_matches_the_mujoco_c_engine(task1_default, task1_c, params):
    # The same controller on both engines, MJX float32 against C float64, the whole run:
    # within 0.1 mm in l and in the base position (REPORT's tolerance; measured ~6 um).
    np.testing.assert_allclose(task1_default["l"], task1_c["l"], rtol=0, atol=1e-4)
    np.testing.assert_allclose(task1_default["p"], task1_c["p"], rtol=0, atol=1e-4)
    mj, mc = task1.metrics(task1_default, params), task1.metrics(task1_c, params)
    assert mc["l_star_m"] == pytest.approx(mj["l_star_m"], abs=1e-4)
    assert mc["zone2_reached"] and not mc["flipped"]


def test_over_displacement_flips_and_slides_without_friction_and_holds_with_it(task1_setup, params):
    # Plate forced to 0.31 m: d = 0.089 m, 1.3 cm past L. Without friction the
    # vehicle pitches about the contact and the tip slides down the wall; with mu = 0.8
    # the static friction holds it (the quasi-static limit is d_max = L + mu N L0 / (m g)).
    s = task1_setup
    assert params.m_S / params.m * 0.31 > params.L + 0.01
    cfg = s["cfg"].replace(l_fixed=0.31)
    pp = task1.policy_params(params, cfg=cfg)
    threshold_mm = 1e3 * sim.Health().slip_slide

    grippy = model.build(params, model.Variant(mu=0.8))
    tr, _ = s["fn"](grippy.mjx_model, params, pp, task1.initial_data(grippy, cfg), task1.Task1State.zero(),
                    sim.Env.quiet())
    held = task1.metrics(jax.tree.map(np.asarray, tr), params)
    assert not held["flipped"] and held["max_over_displacement_m"] > 0.01
    assert held["slide_mm"] < threshold_mm and not held["slipped"]

    # almost no friction, in the same compiled program (mu = 0 is a condim-1 contact, another
    # structure and a compile of its own; its force decoding is tested below)
    slick = model.build(params, model.Variant(mu=0.02))
    tr = jax.tree.map(np.asarray, s["fn"](slick.mjx_model, params, pp, task1.initial_data(slick, cfg),
                                           task1.Task1State.zero(), sim.Env.quiet())[0])
    m = task1.metrics(tr, params)
    assert tr["flipped"][-1] and m["flipped"] and not tr["nonfinite"][-1]
    assert m["slide_mm"] > threshold_mm and m["slipped"]
    at = np.argmax(tr["flipped"])
    # it flips only once the CoM is past the front rotors
    assert params.m_S / params.m * tr["l"][at] > params.L
    # the frozen state after the flip stays finite and bounded
    assert np.all(np.isfinite(tr["p"])) and np.abs(tr["l"]).max() <= params.stroke + 1e-3


def test_frictionless_contact_reports_its_own_forces(params):
    # condim 1 contacts have one constraint row each: the tip's force must not pick up the
    # end effector's row (both decoded from efc_force).
    b = model.build(params, model.Variant(mu=0.0))
    assert sim.contact_dims(b) == (1, 1)
    from aerobull_jax._mjx import mjx

    # the contact frames: kinematics and collision, not a whole (30 s to compile) forward pass
    d = jax.jit(lambda m, d: mjx.collision(m, mjx.kinematics(m, d)))(b.mjx_model, mjx.make_data(b.mjx_model))
    tip, ee = sim.contact_slots(b)
    efc = np.zeros(d._impl.efc_force.shape)
    addr = np.asarray(d._impl.contact.efc_address)
    efc[addr[0]], efc[addr[1]] = 3.0, 7.0
    d = d.tree_replace({"_impl.efc_force": jax.numpy.asarray(efc, dtype=d._impl.efc_force.dtype)})
    f_tip, f_ee = np.asarray(sim.wall_force_mjx(d, tip, 1, elliptic=b.idx.elliptic_cone)), \
        np.asarray(sim.wall_force_mjx(d, ee, 1, elliptic=b.idx.elliptic_cone))
    np.testing.assert_allclose(np.abs(f_tip[0]), 3.0, rtol=1e-6)
    np.testing.assert_allclose(np.abs(f_ee[0]), 7.0, rtol=1e-6)


def test_slide_separates_creep_from_onset_and_sliding(task1_default, params):
    # Stuck at mu = 0.5, the tip creeps (MuJoCo's soft friction) but does not slide.
    m = task1.metrics(task1_default, params)
    assert m["slide_mm"] == 0.0 < m["travel_mm"] < 5.0
    assert 0.0 <= m["slide_onset_mm"] < 1e3 * sim.Health().slip_slide
