"""The realistic vehicle: rotor lag in the engine, the momentum observer, sensing, gusts and
the power model, each against the physical fact it claims."""

import dataclasses

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import pytest

from aerobull_jax import energy, gusts, model, sensing, sim
from aerobull_jax._mjx import mjx
from aerobull_jax.params import G, Params
from aerobull_jax.tasks import task1

P = Params()


def _step_response(engine, built):
    """Rotor 1's thrust after its command steps from 2 N to 6 N, sampled every physics step."""
    m = built.mj_model
    a = built.idx.act_rotor[0]
    n = int(round(4 * P.motor_tau / P.dt))
    if engine == "c":
        d = mujoco.MjData(m)
        d.act[:] = 2.0
        d.ctrl[a] = 6.0
        out = []
        for _ in range(n):
            mujoco.mj_step(m, d)
            mujoco.mj_forward(m, d)
            out.append(d.actuator_force[a])
        return np.array(out)
    d = mjx.make_data(built.mjx_model)
    d = d.replace(act=jp.full_like(d.act, 2.0), ctrl=d.ctrl.at[a].set(6.0))
    # the suite's one jitted mjx.step (the model an argument, not a constant folded into the
    # program): a step reports the force of the state it starts from, so step k + 1 reports
    # what C's mj_forward reports after step k
    step = jax.jit(mjx.step)
    out = []
    for _ in range(n + 1):
        d = step(built.mjx_model, d)
        out.append(float(d.actuator_force[a]))
    return np.array(out[1:])


@pytest.mark.parametrize("engine", ["mjx", "c"])
def test_rotor_thrust_follows_its_command_with_a_first_order_lag(built, engine):
    # the engine's own actuator dynamics (filterexact), the same model in MJX and C: after a step
    # in the command, the thrust has covered 63% of it at t = tau_m (within 10% of tau_m)
    f = _step_response(engine, built)
    t = P.dt * np.arange(1, len(f) + 1)
    t63 = np.interp(2.0 + 0.632 * 4.0, f, t)
    assert t63 == pytest.approx(P.motor_tau, rel=0.1)
    np.testing.assert_allclose(f, 6.0 - 4.0 * np.exp(-t / P.motor_tau), atol=1e-3)  # exact integration


def test_the_ideal_vehicle_has_no_lag_or_limits():
    m = model.build(P.ideal()).mj_model
    assert m.na == 0 and not m.actuator_forcelimited.any()
    m = model.build(P).mj_model
    b = model.build(P)
    assert m.na == 8 and m.actuator_forcelimited[b.idx.act_tilt] and m.actuator_forcelimited[b.idx.act_plate]
    assert m.actuator_forcerange[b.idx.act_tilt, 1] == P.servo_tau_max
    assert m.actuator_forcerange[b.idx.act_plate, 1] == P.plate_f_max


def test_the_observer_sees_the_wall_in_a_steady_push(task1_default, params):
    # Zone 2 of the default run (the gate reads the observer): its estimate of the tip's normal
    # force is within 10% of the contact force the engine reports
    z2 = task1.zones(task1_default)["zone2"]
    est, true = task1_default["f_gate"][z2].mean(), task1_default["f_n"][z2].mean()
    assert true > 5.0 and est == pytest.approx(true, rel=0.1)
    # and before contact it reads next to nothing (free flight: the only external force is none)
    free = task1_default["phase"] == task1.APPROACH
    assert np.abs(task1_default["f_gate"][free]).max() < 1.0


def test_the_noise_is_per_sample_reproducible_and_scaled():
    meas = sim.measure(model.build(P).idx, jp.asarray(model.build(P).mj_model.qpos0), jp.zeros(12),
                       jp.zeros(3), jp.zeros(3))
    k = jax.random.PRNGKey(3)
    a, b = sensing.corrupt(meas, sensing.SensorNoise(), 1.0, k), sensing.corrupt(meas, sensing.SensorNoise(), 1.0, k)
    np.testing.assert_array_equal(a.p, b.p)  # the same key, the same noise
    c = sensing.corrupt(meas, sensing.SensorNoise(), 1.0, jax.random.PRNGKey(4))
    assert not np.allclose(a.p, c.p)
    z = sensing.corrupt(meas, sensing.SensorNoise(), 0.0, k)
    for f in ("p", "v", "R", "omega", "alpha", "l"):
        np.testing.assert_allclose(getattr(z, f), getattr(meas, f), atol=1e-7)  # scale 0 is exact
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    ps = jax.vmap(lambda k: sensing.corrupt(meas, sensing.SensorNoise(), 2.0, k).p)(keys) - meas.p
    assert np.std(np.asarray(ps)) == pytest.approx(2.0 * sensing.SensorNoise().p, rel=0.05)


def test_the_tip_odometer_reads_the_tip_with_its_own_noise_and_leaves_the_other_streams_alone():
    built = model.build(P)
    qpos = np.asarray(built.mj_model.qpos0, dtype=np.float64).copy()
    qpos[built.idx.qpos_root + 3:built.idx.qpos_root + 7] = [np.cos(0.1), 0.0, np.sin(0.1), 0.0]  # pitched 0.2 rad
    meas = sim.measure(built.idx, jp.asarray(qpos), jp.zeros(12), jp.zeros(3), jp.zeros(3), sim.tip_arm(P))
    # the reading is the tip's contact point (x_tip, 0, h_r) from O_B, in the world, along the wall (y, z)
    r = qpos[built.idx.qpos_root:built.idx.qpos_root + 3]
    c, s = np.cos(0.2), np.sin(0.2)
    np.testing.assert_allclose(meas.tip, [r[1], r[2] - s * P.x_tip + c * P.h_r], atol=1e-6)
    # its noise is a stream of its own: the eight older ones are those of before it, key for key
    k = jax.random.PRNGKey(7)
    a = sensing.corrupt(meas, sensing.SensorNoise(), 1.0, k)
    ks = jax.random.split(k, 8)
    np.testing.assert_allclose(a.p, meas.p + sensing.SensorNoise().p * jax.random.normal(ks[0], (3,)), atol=1e-7)
    np.testing.assert_allclose(a.l, meas.l + sensing.SensorNoise().l * jax.random.normal(ks[5], ()), atol=1e-9)
    keys = jax.random.split(jax.random.PRNGKey(1), 4000)
    tips = jax.vmap(lambda k: sensing.corrupt(meas, sensing.SensorNoise(), 1.0, k).tip)(keys) - meas.tip
    assert np.std(np.asarray(tips)) == pytest.approx(sensing.SensorNoise().tip, rel=0.05)
    assert abs(float(np.corrcoef(np.asarray(tips)[:, 1], np.asarray(jax.vmap(
        lambda k: sensing.corrupt(meas, sensing.SensorNoise(), 1.0, k).p)(keys))[:, 2])[0, 1])) < 0.1


def test_the_delay_line_returns_the_measurement_of_n_ticks_ago():
    meas = lambda x: sim.Measurement(p=jp.full(3, x), R=jp.eye(3), v=jp.zeros(3), omega=jp.zeros(3),  # noqa: E731
                                     alpha=jp.asarray(x), l=jp.asarray(0.0), f_n=jp.asarray(0.0),
                                     q_arm=jp.zeros(2), qd_arm=jp.zeros(2), f_ee=jp.asarray(0.0))
    line = sensing.DelayLine.filled(meas(0.0))
    seen = []
    for k in range(1, 9):
        out, line = sensing.delayed(line, meas(float(k)), 3)
        seen.append(float(out.alpha))
    assert seen == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_the_wind_has_the_stationary_statistics_it_claims():
    g = gusts.Gust(sigma=jp.asarray(0.8), tau=jp.asarray(0.5), mean=jp.asarray([1.0, 0.0, 0.0]))
    dt = 0.01

    def run(key):
        k0, ks = jax.random.split(key)
        f0 = gusts.stationary(g, k0)
        def body(f, k):
            f = gusts.step(g, f, k, dt)
            return f, f
        return jax.lax.scan(body, f0, jax.random.split(ks, 2000))[1]

    fs = np.asarray(jax.jit(jax.vmap(run))(jax.random.split(jax.random.PRNGKey(1), 64)))
    assert fs[..., 0].mean() == pytest.approx(1.0, abs=0.05)
    assert fs[..., 1].std() == pytest.approx(0.8, rel=0.05)
    assert fs[..., 2].std() == pytest.approx(gusts.VERTICAL * 0.8, rel=0.05)  # the vertical: half
    lag = int(round(0.5 / dt))  # the autocorrelation at one tau is 1/e
    x = fs[:, :, 1]
    rho = np.mean(x[:, lag:] * x[:, :-lag]) / np.mean(x * x)
    assert rho == pytest.approx(np.exp(-1.0), abs=0.05)


def test_the_power_model_meets_its_bench_point():
    # energy.py's calibration: an isolated 4.9-inch propeller (no coaxial partner) making 1024 g
    # draws 19.13 A at 23.76 V on the bench sheet it cites
    bench = energy.PowerModel(radius=4.9 * 0.0254 / 2, k_coax=1.0)
    assert float(energy.rotor_power(bench, 1.024 * G)) == pytest.approx(19.13 * 23.76, rel=0.01)


def test_hover_power_is_momentum_theory():
    pm = energy.PowerModel()
    T = P.m * G / 8
    ideal = T ** 1.5 / np.sqrt(2 * pm.rho * np.pi * pm.radius ** 2)
    assert energy.hover_power(pm, P.m * G) == pytest.approx(8 * pm.k_coax * ideal / (pm.figure_of_merit * pm.eta))
    # the power has a finite derivative at zero thrust
    g = jax.grad(lambda t: energy.rotor_power(pm, t))(0.0)
    assert np.isfinite(g)


def test_a_noisy_run_in_wind_with_delay_still_self_displaces(task1_setup, built, params):
    # 3 m/s of turbulence: a drag of 0.28 N std along x_B (aero.force_std), 20 ms of motion-capture delay
    s = task1_setup
    env = sim.Env.make(seed=7, noise_scale=1.0, delay=2,
                       gust=gusts.Gust(sigma=jp.asarray(3.0), tau=jp.asarray(1.0), mean=jp.zeros(3)))
    pp = task1.policy_params(params, cfg=s["cfg"])
    tr, _ = s["fn"](built.mjx_model, params, pp, task1.initial_data(built, s["cfg"]), task1.Task1State.zero(), env)
    m = task1.metrics(jax.tree.map(np.asarray, tr), params)
    assert m["zone2_reached"] and not m["flipped"] and 0.22 <= m["l_star_m"] <= 0.32
    assert m["false_gate_s"] == 0.0 and 0.0 < m["gate_delay_s"] < 2.0
    # the rotors' power while self-displacing: above hovering on all eight, below the seed's posture
    # (four rotors lifting everything, four pushing 10 N) with a quarter of margin for the control
    rotor = lambda t: float(energy.rotor_power(sim.POWER, t))  # noqa: E731
    w = params.m * G
    assert m["energy_J"] > 0
    assert energy.hover_power(sim.POWER, w) < m["power_sd_W"] < 1.25 * (4 * rotor(w / 4) + 4 * rotor(10.0 / 4))


def test_the_env_is_batched_like_friction():
    from aerobull_jax import sweeps

    spec = sweeps.SweepSpec(ranges={"sensor_noise": (0.0, 2.0), "delay": (0.0, 30.0), "imu_delay": (0.0, 10.0),
                                    "motor_tau": (0.02, 0.05)},
                            samples=4, duration=5.5)
    sw = sweeps.Sweep(spec, chunk=4)
    assert "actuator_dynprm" in sw.fields  # the rotor lag is a batched model field, no compile
    env = sw.batch(np.arange(4)).env
    assert env.noise_scale.shape == (4,) and env.delay.dtype == jp.int32
    np.testing.assert_allclose(np.asarray(env.noise_scale), sw.samples["sensor_noise"], rtol=1e-6)
    # ms, in whole control ticks (10 ms) and physics steps (2 ms)
    np.testing.assert_array_equal(np.asarray(env.delay), np.rint(sw.samples["delay"] / 10.0).astype(int))
    np.testing.assert_array_equal(np.asarray(env.imu_delay), np.rint(sw.samples["imu_delay"] / 2.0).astype(int))
    assert env.imu_delay.dtype == jp.int32 and int(np.max(np.asarray(env.delay))) <= 3
    # a sample's key depends on its index only: chunking cannot change its noise
    np.testing.assert_array_equal(sw.batch(np.arange(2, 4)).env.key, env.key[2:])
    mx, _, _, _ = sw.inputs(np.arange(4))
    np.testing.assert_allclose(np.asarray(mx.actuator_dynprm)[:, 0, 0], sw.samples["motor_tau"], rtol=1e-6)
    assert dataclasses.is_dataclass(env)


def test_a_false_trigger_is_a_gate_reading_far_from_any_contact(params):
    # 20 Hz; the tip touches at 5 s and bounces off for one sample. The gate reads 3 N in free
    # air at 2 s (a false trigger, one sample), one sample before the trace's first contact
    # (the observer saw the impact between samples) and during the bounce (neither is false).
    t = np.arange(0.0, 10.0, 0.05)
    n = len(t)
    f_n = np.where(np.arange(n) >= 100, 10.0, 0.0)
    f_n[101] = 0.2
    f_gate = np.where(np.arange(n) >= 102, 9.0, 0.0)
    f_gate[[40, 99, 101]] = 3.0
    phase = np.where(t < 6.0, task1.PRESS, task1.SELF_DISPLACE)
    tr = {"t": t, "alpha": np.full(n, 1.0), "l": np.zeros(n), "phase": phase, "f_n": f_n, "f_gate": f_gate,
          "slide": np.zeros((n, 5)), "travel": np.zeros((n, 5)),
          **{k: np.zeros(n, bool) for k in ("flipped", "slipped", "contact_lost", "nonfinite")}}
    m = task1.metrics(tr, params)
    assert m["false_gate_s"] == pytest.approx(0.05, abs=1e-6)
    assert m["gate_delay_s"] == pytest.approx(1.0, abs=1e-6)  # true force past 2 N at 5 s, eq. (5) from 6 s


def test_the_rotor_lag_the_wind_and_the_noise_are_differentiable(built):
    # d thrust / d tau_m after one MJX step, against the exact filter's closed form:
    # act' = ctrl + (act - ctrl) e, e = exp(-dt / tau), so d act' / d tau = (act - ctrl) e dt / tau^2
    mx = built.mjx_model
    a = built.idx.act_rotor[0]
    slot = int(built.mj_model.actuator_actadr[a])
    d = mjx.make_data(mx)
    d = d.replace(act=jp.full_like(d.act, 2.0), ctrl=d.ctrl.at[a].set(6.0))

    def act_after(tau):
        return mjx.step(mx.replace(actuator_dynprm=mx.actuator_dynprm.at[a, 0].set(tau)), d).act[slot]

    val, dval = jax.jit(lambda t: jax.jvp(act_after, (t,), (jp.ones_like(t),)))(jp.asarray(P.motor_tau))
    e = np.exp(-P.dt / P.motor_tau)
    assert float(val) == pytest.approx(6.0 - 4.0 * e, rel=1e-5)
    assert float(dval) == pytest.approx(-4.0 * e * P.dt / P.motor_tau ** 2, rel=1e-3)
    # the wind is linear in its turbulence's intensity, the noise in its scale: the derivative is the draw
    key = jax.random.PRNGKey(3)
    g = gusts.Gust(sigma=jp.asarray(0.5), tau=jp.asarray(1.0), mean=jp.zeros(3))
    f = lambda s: gusts.step(dataclasses.replace(g, sigma=s), jp.zeros(3), key, 0.01)[0]  # noqa: E731
    assert float(jax.grad(f)(0.5)) == pytest.approx(float(f(1.0)), rel=1e-5)
    m0 = sim.measure(built.idx, jp.asarray(task1.initial_qpos(built, task1.Task1Config(), P)),
                     jp.zeros(built.mj_model.nv), jp.zeros(3), jp.zeros(3))
    h = lambda s: sensing.corrupt(m0, sensing.SensorNoise(), s, key).l  # noqa: E731
    assert float(jax.grad(h)(0.3)) == pytest.approx(float(h(1.0) - m0.l), rel=1e-4)
