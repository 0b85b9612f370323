"""The arm (seed Fig. 10a) and Task 2 (seed Sec. VII-C)."""

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest

from aerobull_jax import model
from aerobull_jax.control.arm import ArmModel, fk, gravity_torque, ik
from aerobull_jax.params import G, Params
from aerobull_jax.tasks import common
from aerobull_jax.tasks import fig8 as fig8_mod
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
        target = task2.ee_target(P, l, gap, P.l_C)
        _, ee, _ = fk(arm(0.05), ik(arm(0.05), target))
        err = float(jp.linalg.norm(ee - target))
        assert (err < 1e-4) == reachable, (l, err)


@pytest.fixture(scope="module")
def both():
    """Task 2's two scenarios, and the eqs. (6)-(7) check case with one capped Fig. 8 case, in one
    program (``common.run_cases``: each case's trace cut at its own length): (Task2Run, StaticsStudy)."""
    t2 = task2.cases(P, l_star=0.28)
    st = fig8_mod.study_cases(P, f_C1s=(4.0,), l_Cs=(0.15,))
    b0 = t2["a"].built
    traces, c, r = common.run_cases([*t2.values(), *st.cases], P, task2.make_policy(b0.idx, b0.mj_model.nu),
                                    task2.Task2State.zero(), sample_hz=20)
    return (task2.results(P, t2, traces[:len(t2)], c, r, 0.28),
            fig8_mod.study_results(P, st, traces[len(t2):], c, r))


@pytest.fixture(scope="module")
def task2_run(both):
    return both[0]


def test_task2_ee_force_converges_to_5N(task2_run):
    for k in task2.SCENARIOS:
        m = task2_run.metrics[k]
        assert m["ee_force_N"] == pytest.approx(5.0, rel=0.05), k
        assert not (m["flipped"] or m["nonfinite"] or m["contact_lost"] or m["ee_contact_lost"]), k
        # the vehicle keeps its push: the frame carries the rest of the 10 N
        assert m["ee_force_N"] + m["frame_force_N"] == pytest.approx(10.0, rel=0.03), k


def test_task2_torques_as_in_the_seed(task2_run):
    a, b = task2_run.metrics["a"], task2_run.metrics["b"]
    assert b["tau_peak_Nm"] == pytest.approx(0.4, rel=0.25)  # seed: 0.4 N m (m_tool was fitted to it)
    assert a["tau_peak_Nm"] <= b["tau_peak_Nm"] / 3
    # the displaced CoM lets the back rotors tilt fully; the non-displaced one cannot
    assert a["alpha_deg"] > 85 and b["alpha_deg"] < 60


def test_task2_moment_budget_is_measured_and_closes(task2_run):
    for k in task2.SCENARIOS:
        m = task2_run.metrics[k]
        bud = m["moment_budget_Nm"]
        # the arm's moment is the EE force times its height above the frame contact: l_C, to
        # where the EE first stuck on the wall (the rotors' lag changes the approach: 6 mm)
        assert bud["arm"] / m["ee_force_N"] == pytest.approx(task2.Params().l_C, abs=0.01), k
        # the paths are each computed from the engine's forces; at rest they sum to the arm's
        carried = bud["back_thrust"] + bud["gravity"] + bud["tip_friction"] + bud["other"]
        assert carried == pytest.approx(bud["arm"], rel=0.02), k
        assert abs(m["residual_Nm"]) <= 0.02 * bud["arm"], k
    a, b = task2_run.metrics["a"], task2_run.metrics["b"]
    # (a): alpha is at 90 deg, so the back thrust carries nothing of it (eq. (6) does not hold,
    # its assumptions fail): gravity through the CoM past the front rotors and tip friction do
    assert a["f_g_measured_N"] < 0.05 and abs(a["moment_budget_Nm"]["back_thrust"]) < 0.01
    assert a["com_ahead_of_front_rotors_m"] > 0.002 and a["moment_budget_Nm"]["gravity"] > 0.1
    # and the tip friction carries a part of it (about a tenth)
    assert a["moment_budget_Nm"]["tip_friction"] > 0.05 * a["moment_budget_Nm"]["arm"]
    assert a["eq67"]["f_g_eq6_N"] > 1.5  # what eq. (6) would have asked of the back thrust
    # (b): the CoM is far behind: the back thrust carries its weight share and the arm's moment
    assert b["com_ahead_of_front_rotors_m"] < -0.05
    assert b["moment_budget_Nm"]["back_thrust"] > 2.0 and b["moment_budget_Nm"]["gravity"] < -1.8


@pytest.fixture(scope="module")
def statics_study(both):
    return both[1]


def test_eqs_6_and_7_hold_under_their_own_assumptions(statics_study):
    # No vertical friction, the CoM on the front rotors, the arm pushing 5 N 0.05 m above the
    # frame contact: eq. (6) gives f_g, eqs. (6)-(7) give the tilt and the push.
    e = statics_study.check["eq67"]
    assert e["f_g_measured_N"] == pytest.approx(e["f_g_eq6_N"], rel=0.05)  # REPORT: +-5%
    assert abs(e["alpha_err_deg"]) < 0.5  # REPORT: +-0.5 deg; f_g = 0 would be 9.3 deg off
    assert abs(e["f_h_rel_err"]) < 0.005  # REPORT: +-0.5%; f_g = 0 would be 1.3% off
    assert abs(e["f_h_if_f_g_zero_N"] / e["f_h_eq7_N"] - 1) > 0.01  # the check can tell them apart


def test_fig8_case_follows_eq_7_at_the_thrust_cap(statics_study):
    fig8 = [r for r in statics_study.rows if r["kind"] == "fig8"]
    assert len(fig8) == 1
    e = fig8[0]["eq67"]
    assert e is not None and e["T2_N"] == pytest.approx(20.0, abs=0.01)  # the back group at its cap
    assert abs(e["f_h_rel_err"]) < 0.05  # REPORT: <= 5%
    assert e["f_h_measured_N"] < 20.0 - 0.3  # the arm's moment costs push: eq. (7) gives 20 - 0.39 N


def test_task2_steady_torques_match_the_static_arm(task2_run):
    # In the steady push the arm is static: tau = J^T F + g(q), F the arm's force on the wall
    # (the EE's normal force and the friction that holds it), averaged over the last 2 s: the
    # controller reads noisy encoders, so one sample is off by their noise (0.03 N m)
    tr = task2_run.trace["b"]
    a = arm(0.2)
    err = []
    for i in range(-int(2.0 * 20), 0):  # task2_run samples at 20 Hz
        q = jp.asarray(tr["q_arm"][i])
        _, _, J = fk(a, q)
        pitch = tr["rpy"][i][1]
        g_xz = jp.array([G * np.sin(pitch), -G * np.cos(pitch)])
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, np.asarray(tr["qpos"][i][3:7], dtype=np.float64))
        F = -(R.reshape(3, 3).T @ np.asarray(tr["f_ee_w"][i]))  # the arm on the wall, body frame
        err.append(np.asarray(tr["tau_arm"][i]) - np.asarray(J.T @ jp.array([F[0], F[2]]) + gravity_torque(a, q, g_xz)))
    np.testing.assert_allclose(np.mean(err, axis=0), 0.0, atol=0.02)


def test_the_task2_studys_samples_are_scenario_b_with_its_noise():
    # The inputs of a Task 2 study's samples (model by model_fields, PolicyParams by the axes'
    # rows, one noise key for all) equal what `aerobull task2` builds for scenario (b) with
    # MuJoCo's own compile: the same inputs to the same rollout (the measured peak torques agree
    # to 4e-6, README)
    from aerobull_jax import sim, sweeps
    from aerobull_jax._mjx import mjx
    from aerobull_jax.control.cascade import Gains
    from aerobull_jax.tasks import common, task2_study
    from aerobull_jax.tasks.base import PolicyParams

    sw = sweeps.Sweep(sweeps.SweepSpec(samples=2, seed=0), task=task2_study.TASK, chunk=2,
                      devices=jax.devices()[:1])
    mx, pp, d0, env = sw.inputs(np.arange(2))
    v, cfg = task2.scenarios(P, task2_study.L_STAR_SEED)["b"]
    ref_mx = mjx.put_model(model.build_spec(P, v).compile())
    ref_pp = PolicyParams(Gains(), cfg, common.arm_model(P, v))
    ref_env = sim.Env.make(0)
    ref_q = common.initial_qpos(model.build(P, v), cfg.flight, P)
    assert len(jax.tree.leaves(mx)) == len(jax.tree.leaves(ref_mx))  # zip below drops no leaf
    assert len(jax.tree.leaves(pp)) == len(jax.tree.leaves(ref_pp))
    for i in (0, 1):
        got = sweeps.take(mx, sw.mx_axes, i)
        for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(ref_mx)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7,
                                       err_msg=jax.tree_util.keystr(path))
        for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(jax.tree.map(lambda x: x[i], pp)),
                                jax.tree.leaves(ref_pp)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, err_msg=jax.tree_util.keystr(path))
        np.testing.assert_array_equal(np.asarray(env.key[i]), np.asarray(ref_env.key))
        assert float(env.noise_scale[i]) == 1.0 and int(env.delay[i]) == 0
        np.testing.assert_allclose(np.asarray(d0.qpos[i]), ref_q, rtol=1e-6, atol=1e-7)
    assert sw.n_trace * sw.ticks / P.control_hz == pytest.approx(cfg.duration, abs=0.02)  # 50 Hz, the whole run
