"""identify: a probe trace flown on the MuJoCo C engine (float64, sensor noise in the loop and
the log) is fitted on MJX; the CoM offsets come back within 2 mm, and friction, which a
free flight cannot show, is reported as not identifiable rather than given a number."""

import numpy as np
import pytest

from aerobull_jax import identify, model, sim
from aerobull_jax.jobs import probe as probe_job
from aerobull_jax.tasks import probe

TRUTH = {"com_offset_x": 0.009, "com_offset_y": -0.006, "plate_mass_error": 0.04, "extra_mass": 0.12}


@pytest.fixture(scope="module")
def fit(params, tmp_path_factory):
    # one vehicle: a second flight and a batch program cost the suite 37 s (one trace runs the program
    # without vmap, fit.Fitter._rj1; the vmapped batch program is not in the suite:
    # experiments/identify_peer.py checks a batch of 20 against one at a time)
    cfg = probe.ProbeConfig()
    run = probe.run(params, model.Variant(**TRUTH), cfg, engine="c", env=sim.Env.make(seed=7))
    path = str(tmp_path_factory.mktemp("probe") / "probe_trace.npz")
    identify.save_trace(path, run.trace, probe_job.meta(cfg, 100.0, False, "c", 1.0, 7))
    trace, meta = identify.load_trace(path)
    names = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "mu")
    return identify.Identifier(meta, names).identify(trace), run.trace


def test_probe_recovers_the_com_offsets_within_2_mm(fit):
    res, trace = fit
    assert float(np.max(trace["f_n"])) == 0.0  # nothing touched: free flight
    for k in ("com_offset_x", "com_offset_y"):
        assert res.identifiable[k], res.why[k]
        assert abs(res.estimates[k] - TRUTH[k]) < 0.002, (k, res.estimates[k])
    # the fit explains the log down to its noise: the position residual is the sensor's 2 mm
    assert res.residual_rms["meas_p [m]"] < 0.003
    # the roll windows make com_offset_y the precise one: a standard error under 30 um (the closed loop
    # alone gave a median of 45 um on the validation's vehicles), the truth within 3 of them
    se = res.std_errors["com_offset_y"]
    assert se < 3e-5 and abs(res.estimates["com_offset_y"] - TRUTH["com_offset_y"]) < 3 * se, (res.estimates, se)


def test_the_probes_open_loop_windows_replay_its_roll_down_to_the_sensor_noise(fit):
    res, _ = fit
    # 4 windows of 120 ticks after the start sample: 480 of the probe's 525 samples
    assert res.windows == {"ticks": identify.WINDOW_TICKS, "count": 4, "samples": 480, "axis": "roll"}
    # the logged tick-mean controls, replayed open loop from the logged state, stay on the logged
    # roll to within the attitude sensor's noise (0.0035 rad at S = 1), curvature and all; not below
    # it either (five parameters cannot fit the noise away)
    assert 0.8 * 0.0035 < res.residual_rms["window roll [rad]"] < 1.25 * 0.0035


def test_friction_is_reported_unidentifiable_where_nothing_touches(fit):
    res, _ = fit
    assert res.identifiable["mu"] is False
    assert res.estimates["mu"] is None and res.std_errors["mu"] is None
    assert "zero" in res.why["mu"]
    # the scaled Jacobian has a null direction, and it is friction's
    assert any(abs(d.get("mu", 0.0)) > 0.99 for d in res.weak_directions)


def test_a_trace_without_meta_is_refused_in_one_line(tmp_path):
    path = tmp_path / "bare.npz"
    np.savez(path, t=np.zeros(3))
    with pytest.raises(ValueError, match="no 'meta' record"):
        identify.load_trace(str(path))
    with pytest.raises(ValueError, match="unknown parameter"):
        identify.check_names(["com_offset_z"])
    # a Task 1 trace whose meta lacks its gains, and one whose config names a field Task 1 lacks
    fields = {m: np.zeros((3, n)) for m, _, n, _, _ in identify.CHANNELS}
    meta = {"task": "task1", "config": {"t_sd": 3.0}, "duration": 3.0, "sample_hz": 1.0}
    identify.save_trace(str(path), {"t": np.zeros(3), **fields}, meta)
    with pytest.raises(ValueError, match="its meta lacks gains"):
        identify.load_trace(str(path))
    meta = dict(meta, gains={"k_alpha": 0.05, "k_alpha_i": 0.085}, config={"t_warp": 1.0})
    identify.save_trace(str(path), {"t": np.zeros(3), **fields}, meta)
    with pytest.raises(ValueError, match="unknown fields t_warp"):
        identify.load_trace(str(path))


def test_the_rerun_flies_the_flights_sensor_delays():
    # identify.replay.sensing_of: the re-run's Env has the flight's latencies (the IMU's 2 ms had
    # biased the rotor lag +0.17 ms when the re-run left it out), exact sensing and still air
    from aerobull_jax.identify.replay import sensing_of

    default = sensing_of({"task": "probe"})
    assert int(default.imu_delay) == 1 and int(default.delay) == 0 and float(default.noise_scale) == 0.0
    assert int(sensing_of({"task": "probe", "ideal": True}).imu_delay) == 0
    flown = sensing_of({"task": "probe", "env": {"imu_delay_ms": 6.0, "delay_ms": 30.0, "sensor_noise": 2.0}})
    assert int(flown.imu_delay) == 3 and int(flown.delay) == 3 and float(flown.noise_scale) == 0.0
