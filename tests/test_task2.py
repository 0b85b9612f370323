"""The arm (seed Fig. 8a) and Task 2 (seed Sec. VII-C)."""

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest

from aerobull_jax import model
from aerobull_jax.control.arm import ArmModel, fk, gravity_torque, ik
from aerobull_jax.params import G, Params
from aerobull_jax.tasks import task2

P = Params()


def arm(L):
    f = lambda x: jp.asarray(x, jp.float64 if jax.config.jax_enable_x64 else jp.float32)  # noqa: E731
    return ArmModel(L1=f(L), L2=f(L), m_link=f(P.m_link), m_tool=f(P.m_tool))


@pytest.mark.parametrize("q", [(0.3, -0.6), (1.2, -2.0), (-0.4, 0.9)])
def test_jacobian_matches_finite_differences(q):
    a = arm(0.2)
    q = jp.asarray(q)
    _, _, J = fk(a, q)
    h = 1e-3
    for i in range(2):
        dq = jp.zeros(2).at[i].set(h)
        fd = (fk(a, q + dq)[1] - fk(a, q - dq)[1]) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-3, atol=1e-5)


def test_jacobian_transpose_torques_for_a_static_5N_push():
    # Hand computation: a horizontal force F at the EE needs, at each joint, F times
    # the EE's height above that joint (r x F about +y: tau = dz * F_x).
    a = arm(0.2)
    q = jp.array([0.4, -0.8])
    elbow, ee, J = fk(a, q)
    F = jp.array([5.0, 0.0])
    tau = J.T @ F
    # z measured downward-positive angles: the EE is at height ee[1], the elbow at elbow[1]
    assert float(tau[0]) == pytest.approx(5.0 * float(ee[1] - 0.0), rel=1e-5)
    assert float(tau[1]) == pytest.approx(5.0 * float(ee[1] - elbow[1]), rel=1e-5)
    # and for the straight, level arm the push makes no torque at all
    _, _, J0 = fk(a, jp.zeros(2))
    np.testing.assert_allclose(J0.T @ F, 0.0, atol=1e-6)


def test_gravity_compensation_matches_mujoco():
    b = model.build(P, model.Variant(arm_L1=0.2, arm_L2=0.2))
    m = b.mj_model
    d = mujoco.MjData(m)
    q = np.array([0.5, -1.1])
    d.qpos[:] = model.stowed_qpos(b, P)
    d.qpos[b.idx.qpos_arm:b.idx.qpos_arm + 2] = q
    mujoco.mj_forward(m, d)
    tau_mj = d.qfrc_bias[b.idx.qvel_arm:b.idx.qvel_arm + 2]  # gravity torques at rest
    tau = gravity_torque(arm(0.2), jp.asarray(q), jp.array([0.0, -G]))
    np.testing.assert_allclose(np.asarray(tau), tau_mj, rtol=1e-4, atol=1e-6)


def test_ik_round_trip_and_elbow_down():
    a = arm(0.05)
    target = jp.array([0.07, 0.01])
    q = ik(a, target)
    elbow, ee, _ = fk(a, q)
    np.testing.assert_allclose(np.asarray(ee), np.asarray(target), atol=1e-5)
    # elbow below the shoulder-EE line
    line_z = float(target[1]) * float(elbow[0]) / float(target[0])
    assert float(elbow[1]) < line_z
    # out of reach: pulled onto the boundary, with a finite gradient
    g = jax.jacfwd(lambda t: ik(a, t))(jp.array([0.3, 0.0]))
    assert np.all(np.isfinite(np.asarray(g)))


def test_min_l_star_reaches():
    # From min_l_star, the short arm reaches its pre-contact pose; 1 cm closer, it cannot.
    gap = task2.Task2Config().ee_gap
    lo = task2.min_l_star(P)
    for l, reachable in ((lo, True), (lo - 0.01, False)):
        target = task2.ee_target(P, l, gap)
        _, ee, _ = fk(arm(0.05), ik(arm(0.05), target))
        err = float(jp.linalg.norm(ee - target))
        assert (err < 1e-4) == reachable, (l, err)


@pytest.fixture(scope="module")
def task2_run():
    return task2.run(P, l_star=0.28, sample_hz=20)


def test_task2_ee_force_converges_to_5N(task2_run):
    for k in task2.SCENARIOS:
        m = task2_run.metrics[k]
        assert m["ee_force_N"] == pytest.approx(5.0, rel=0.05), k
        assert not (m["flipped"] or m["nonfinite"] or m["contact_lost"] or m["ee_contact_lost"]), k
        # the vehicle keeps its push: the frame carries the rest of the 10 N
        assert m["ee_force_N"] + m["frame_force_N"] == pytest.approx(10.0, rel=0.03), k


def test_task2_torques_as_in_the_seed(task2_run):
    a, b = task2_run.metrics["a"], task2_run.metrics["b"]
    assert b["tau_peak_Nm"] == pytest.approx(0.4, rel=0.25)  # seed: 0.4 N m
    assert a["tau_peak_Nm"] <= b["tau_peak_Nm"] / 3
    # the displaced CoM lets the back rotors tilt fully; the non-displaced one cannot
    assert a["alpha_deg"] > 85 and b["alpha_deg"] < 60
    # seed eqs. 5-6 where they apply (CoM on the front rotors)
    sc = a["statics_check"]
    assert sc["applies"] and abs(sc["rel_diff"]) < 0.1


def test_task2_steady_torques_match_the_static_arm(task2_run):
    # In the steady push the arm is static: tau = J^T F + g(q) with the measured force.
    tr = task2_run.trace["b"]
    i = -1
    q = jp.asarray(tr["q_arm"][i])
    a = arm(0.2)
    _, _, J = fk(a, q)
    pitch = tr["rpy"][i][1]
    g_xz = jp.array([G * np.sin(pitch), -G * np.cos(pitch)])
    expect = J.T @ jp.array([tr["f_ee"][i], 0.0]) + gravity_torque(a, q, g_xz)
    np.testing.assert_allclose(tr["tau_arm"][i], np.asarray(expect), atol=0.02)
