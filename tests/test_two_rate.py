"""The two-rate flight stack (``Params()``, ``attitude_hz=500``, the default): the attitude and rate loops on every
physics step on the IMU, and the measurement delay on the motion capture only. On the C engine
(no MJX compile); MJX against C on this stack is experiments/two_rate_check.py (README)."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax import sensing, sim
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1

LATE = 3  # control ticks of measurement delay: 30 ms
TAU = 0.06  # s, a slow rotor


@pytest.fixture(scope="module")
def both():
    """The first 3 s of Task 1 (free flight toward the wall) with a slow rotor and 30 ms of
    delay, on the seed's single-rate stack and on the two-rate one: the same motion-capture
    noise and gusts (the IMU's noise is a stream of its own, ``sim.rollout.imu_key``)."""
    p = Params(motor_tau=TAU)
    env = sim.Env.make(seed=0, delay=LATE)
    return {k: task1.run(q, duration=3.0, engine="c", sample_hz=50.0, env=env)
            for k, q in (("single", p.replace(attitude_hz=100)), ("two", p))}


def test_the_two_rate_stack_holds_where_the_single_rate_one_flips_in_free_flight(both):
    # the seed's stack reads its gyro 30 ms late into a 100 Hz attitude loop: it goes over before
    # it reaches the wall (the robustness study's early flips); read at 500 Hz on an IMU 2 ms late,
    # with only the position 30 ms late, the same vehicle flies level
    m1, m2 = both["single"].metrics, both["two"].metrics
    assert m1["flipped"] and m1["fail_cause"] == "unstable" and m1["fail_phase"] == task1.APPROACH
    assert not (m2["flipped"] or m2["nonfinite"]) and m2["fail_cause"] == "none" and m2["fail_phase"] == -1
    assert np.degrees(np.max(np.abs(both["two"].trace["rpy"][:, :2]))) < 5.0


def test_the_trace_logs_the_tick_mean_controls_that_an_open_loop_replay_holds(both):
    from aerobull_jax.model import build

    idx = build(Params(), wall_contacts=False).idx
    one, two = both["single"].trace, both["two"].trace
    # one command a tick on the seed's stack: its mean is that command
    np.testing.assert_array_equal(one["ctrl_mean"], one["ctrl"])
    # on the two-rate stack the attitude loop changes the rotor and tilt commands on every physics
    # step, by tens of mN a tick here; the plate and the arm keep the tick's command
    rotors = list(idx.act_rotor)
    assert np.mean(np.abs(two["ctrl_mean"][:, rotors] - two["ctrl"][:, rotors])) > 0.01
    rest = [idx.act_plate, *idx.act_arm]
    np.testing.assert_allclose(two["ctrl_mean"][:, rest], two["ctrl"][:, rest], rtol=1e-6, atol=1e-7)


def test_attitude_hz_is_the_control_or_the_physics_rate():
    assert Params().two_rate and Params(attitude_hz=500).two_rate and not Params(attitude_hz=100).two_rate
    assert not Params(attitude_hz=0).two_rate and Params(attitude_hz=0).attitude_dt == Params().control_dt
    assert Params().attitude_dt == Params().dt  # the default: the physics rate
    assert Params(control_hz=50, attitude_hz=0).attitude_dt == 0.02  # another controller rate, its single-rate loop
    with pytest.raises(ValueError, match="attitude_hz must be 0 or the controller rate"):
        Params(attitude_hz=200)


def test_five_fast_periods_integrate_what_one_tick_does():
    # a constant attitude error and no rates: the loop's integral over 5 periods of 2 ms equals one
    # of 10 ms (its period is the loop's), and the tilt command slews as far
    from aerobull_jax.control.cascade import CascadeState, Gains, Setpoint, attitude_loop

    p1, p5 = Params(attitude_hz=100), Params()
    c, s_ = np.cos(0.05), np.sin(0.05)
    R = jp.array([[c, 0.0, s_], [0.0, 1.0, 0.0], [-s_, 0.0, c]])  # 0.05 rad of pitch
    sp = Setpoint(F_world=jp.array([8.0, 0.0, 30.6]), yaw=jp.zeros(()), T_back_max=jp.asarray(1e6), d=jp.zeros(()))
    one = attitude_loop(Gains(), p1, R, jp.zeros(3), sp, CascadeState.zero(), p1.attitude_dt)[2]
    st = CascadeState.zero()
    for _ in range(5):
        st = attitude_loop(Gains(), p5, R, jp.zeros(3), sp, st, p5.attitude_dt)[2]
    np.testing.assert_allclose(np.asarray(st.e_int), np.asarray(one.e_int), rtol=1e-5)
    assert abs(float(one.e_int[1])) > 1e-4
    np.testing.assert_allclose(float(st.alpha_ref), float(one.alpha_ref), rtol=1e-5)


def test_the_quiet_world_reads_the_imu_as_it_is():
    # Env.quiet() is exact, the IMU too: no noise and no delay, so still=True (no sensing code)
    # and Env.quiet() give the same readings on the two-rate stack
    from aerobull_jax import model
    from aerobull_jax.sim import rollout

    q = sim.Env.quiet()
    assert int(q.imu_delay) == 0 and float(q.noise_scale) == 0 and int(sim.Env.make().imu_delay) == 1
    b = model.build(Params())
    qpos = np.asarray(b.mj_model.qpos0, dtype=np.float32).copy()
    line = sensing.DelayLine.filled(sensing.Imu(R=jp.eye(3), omega=jp.zeros(3)), sensing.MAX_IMU_DELAY)
    qvel = np.zeros(b.mj_model.nv, np.float32)
    qvel[b.idx.qvel_root + 3:b.idx.qvel_root + 6] = [0.1, -0.2, 0.3]
    p5 = Params()
    got, _ = rollout._imu(b.idx, p5, q, jp.asarray(qpos), jp.asarray(qvel), jax.random.PRNGKey(1), line)
    exact, _ = rollout._imu(b.idx, p5, q, jp.asarray(qpos), jp.asarray(qvel), jax.random.PRNGKey(1), line, exact=True)
    np.testing.assert_array_equal(np.asarray(got.omega), np.asarray(exact.omega))
    np.testing.assert_array_equal(np.asarray(got.R), np.asarray(exact.R))
    np.testing.assert_allclose(np.asarray(got.omega), [0.1, -0.2, 0.3], rtol=1e-6)


def test_the_imu_reads_its_delay_in_physics_steps_and_keeps_its_noise_density():
    R0 = jp.eye(3)
    line = sensing.DelayLine.filled(sensing.Imu(R=R0, omega=jp.zeros(3)), sensing.MAX_IMU_DELAY)
    out = []
    for k in range(1, 5):  # body rates 1, 2, 3, 4 rad/s about x, one per physics step
        late, line = sensing.delayed(line, sensing.Imu(R=R0, omega=jp.array([float(k), 0.0, 0.0])), 2)
        out.append(float(late.omega[0]))
    assert out == [0.0, 0.0, 1.0, 2.0]  # two steps late, the start's reading before that
    # the gyro's per-sample noise at 5 times the control rate is sqrt(5) times the 100 Hz one
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    w = jax.vmap(lambda k: sensing.imu_reading(R0, jp.zeros(3), sensing.SensorNoise(), 1.0, 5, k).omega)(keys)
    assert float(jp.std(w)) == pytest.approx(sensing.SensorNoise().omega * np.sqrt(5), rel=0.05)
