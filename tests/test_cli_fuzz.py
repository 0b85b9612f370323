"""Every command refuses bad input on one line with exit status 2, before anything is
compiled or written: a table of bad invocations, run in this process."""

import os

import pytest

from aerobull_jax import cli

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

BAD = [
    # (argv, words the one line must hold)
    (["nonsense"], "invalid choice"),
    ([], "required"),
    (["statics", "--bogus"], "unrecognized arguments"),
    (["statics", "--G0", "abc"], "not a number"),
    (["statics", "--G0", "-5"], "--G0 must be within [0.01, 1000] N"),
    (["statics", "--G0", "0"], "--G0 must be within [0.01, 1000] N"),
    (["statics", "--T2", "nan"], "not a finite number"),
    (["statics", "--T2", "inf"], "not a finite number"),
    (["statics", "--T2", "40", "--G0", "30"], "must not exceed --G0"),
    (["task1", "--mu", "-0.5"], "--mu (friction)"),
    (["task1", "--mu", "5"], "within [0, 2]"),
    (["task1", "--k-alpha", "0"], "--k-alpha must be > 0"),
    (["task1", "--k-alpha-i", "-1"], "--k-alpha-i must be > 0"),
    (["task1", "--duration", "0"], "--duration must be > 0"),
    (["task1", "--duration", "-3"], "--duration must be > 0"),
    (["task1", "--engine", "bullet"], "invalid choice"),
    (["task1", "--sample-hz", "30"], "whole ticks"),
    (["task1", "--sample-hz", "0.3"], "whole ticks"),
    (["task1", "--sample-hz", "0"], "--sample-hz must be > 0"),
    (["task1", "--sample-hz", "0.01", "--duration", "10"], "fewer than 2 samples"),
    (["task1", "--push-force", "inf"], "not a finite number"),
    (["task1", "--push-force", "1000"], "at most 37.0 N"),
    (["task1", "--push-force", "1"], "contact gate"),
    (["task2", "--l-star", "0.1"], "--l-star must be within"),
    (["task2", "--l-star", "0.5"], "--l-star must be within"),
    (["task2", "--f-arm", "0"], "--f-arm must be > 0"),
    (["task2", "--f-arm", "50"], "below the vehicle's 10 N push"),
    (["task2", "--f-arm", "12"], "below the vehicle's 10 N push"),
    (["task2", "--mu", "-1"], "--mu (friction)"),
    (["task2", "--mu", "0"], "needs friction"),
    (["task2", "--mu", "3"], "within [0, 2]"),
    (["task2", "--sample-hz", "7"], "whole ticks"),
    (["sweep", "--samples", "0"], "--samples must be an integer >= 1"),
    (["sweep", "--samples", "abc"], "not an integer"),
    (["sweep", "--mu", "-0.1:0.5"], "friction"),
    (["sweep", "--mu", "0.1:5"], "within [0, 2]"),
    (["sweep", "--mu", "0.9:0.5"], "lo <= hi"),
    (["sweep", "--mu", "0.1:0.2:0.3"], "lo:hi"),
    (["sweep", "--gains", "k_beta=0.1:0.2"], "unknown gain"),
    (["sweep", "--gains", "k_alpha"], "name=value"),
    (["sweep", "--chunk", "0"], "--chunk must be an integer >= 1"),
    (["sweep", "--grid", "mu=x", "--mu", "0.2:0.4"], "integer"),
    (["sweep", "--grid", "z0=3"], "has no range"),
    (["sweep", "--com-offset-x", "-0.2:0.01"], "com_offset_x"),
    (["sweep", "--seed", "-1"], "--seed must be an integer in [0, 2^32 - 1]"),
    (["sweep", "--duration", "3"], "at least 5.5 s"),
    (["sweep", "--extra-mass", "-0.6:0.2"], "extra_mass"),
    (["sweep", "--task", "task2", "--l-limit", "0.1:0.2"], "does not act in task2"),
    (["sweep", "--f-arm", "1:2"], "does not act in task1"),
    (["sweep", "--task", "task2", "--duration", "10"], "for Task 2"),
    (["sweep", "--task", "task2", "--arm-l1", "0.1:0.3"], "reaches the wall only from"),
    (["sweep", "--task", "task2", "--f-push", "3:4"], "--f-arm must be below the vehicle's 3 N push"),
    (["sweep", "--task", "task2", "--t-displace", "20:30", "--duration", "25"], "for Task 2"),
    (["sweep", "--grid", "arm-l1=3", "--mu", "0.2:0.4"], "grid parameter 'arm_L1' has no range"),
    (["probe", "--com-offset-x", "0.2"], "--com-offset-x (base CoM error along x_B) must be within"),
    (["probe", "--extra-mass", "-0.6"], "--extra-mass (unmodelled payload"),
    (["probe", "--sensor-noise", "-1"], "--sensor-noise must be within"),
    (["probe", "--seed", "-2"], "--seed must be an integer in [0, 2^32 - 1]"),
    (["identify", "/nonexistent/probe_trace.npz"], "no such trace file"),
    (["identify", "/nonexistent/probe_trace.npz", "--params", "com_offset_z"], "unknown parameter"),
    (["identify", "/nonexistent/probe_trace.npz", "--params", ","], "at least one parameter"),
    (["tune", "--samples", "0"], "--samples must be an integer >= 1"),
    (["tune", "--eval-samples", "0"], "--eval-samples must be an integer >= 1"),
    (["tune", "--steps", "-1"], "--steps must be an integer >= 0"),
    (["tune", "--mu-dist", "uniform:0.8"], "uniform:LO:HI"),
    (["tune", "--mu-dist", "uniform:0.8:0.2"], "LO <= HI"),
    (["tune", "--mu-dist", "uniform:-0.2:0.5"], "friction"),
    (["tune", "--mu-dist", "uniform:0:0.5"], "stay above 0"),
    (["tune", "--init", "0.05"], "k_alpha,k_alpha_i"),
    (["tune", "--init", "-0.05,0.1"], "gains must be > 0"),
    (["tune", "--mode", "sideways"], "invalid choice"),
    (["tune", "--solver-grad", "magic"], "invalid choice"),
    (["tune", "--solver-grad", "unrolled"], "NaN on the model's elliptic friction cone"),
    (["tune", "--lr", "0"], "--lr must be > 0"),
    (["tune", "--seed", "-1"], "--seed must be an integer in [0, 2^32 - 1]"),
    (["tune", "--duration", "3"], "at least 5.5 s"),
    (["tune", "--l-rate", "0"], "--l-rate must be > 0"),
    (["tune", "--com-offset-x", "-0.2:0.01"], "com_offset_x"),
    (["reproduce", "--bogus"], "unrecognized arguments"),
    (["task1", "--sensor-noise", "-1"], "--sensor-noise must be within [0, 10]"),
    (["task1", "--delay", "9"], "--delay must be a whole number of 10 ms periods in [0, 50] ms"),
    (["task1", "--delay", "60"], "--delay must be a whole number of 10 ms periods in [0, 50] ms"),
    (["task1", "--imu-delay", "3"], "--imu-delay must be a whole number of 2 ms periods in [0, 10] ms"),
    (["task2", "--imu-delay", "-2"], "--imu-delay must be a whole number of 2 ms periods"),
    (["task1", "--wind", "20"], "--wind sigma must be within [0, 15] m/s"),
    (["task1", "--wind", "1:0.01"], "--wind tau must be within"),
    (["task2", "--wind-x", "20"], "--wind-x must be within +-15 m/s"),
    (["task2", "--seed", "-3"], "--seed must be an integer in [0, 2^32 - 1]"),
    (["sweep", "--motor-tau", "0:0.05"], "motor_tau"),
    (["sweep", "--delay", "0:90"], "delay"),
    (["tune", "--sensor-noise", "0:20"], "sensor_noise"),
    (["energy", "--push-force", "1"], "contact gate"),
    (["energy", "--sensor-noise", "11"], "--sensor-noise must be within [0, 10]"),
    (["gate", "--samples", "0"], "--samples must be an integer >= 1"),
    (["robust", "--samples", "0"], "--samples must be an integer >= 1"),
    (["robust", "--seed", "-1"], "--seed must be an integer in [0, 2^32 - 1]"),
    (["robust", "--samples", "100"], "--samples must be N x 8 with N a power of 2"),
    (["energy", "--wind", "--"], "'--' is neither an option nor a value"),  # argparse gave --wind []
    (["task1", "--", "--mu", "0.5"], "'--' is neither an option nor a value"),
    (["task1", "--wind=--"], "--wind needs a value ('--' is not one)"),
    (["robust", "--samples", "24"], "--samples must be N x 8 with N a power of 2"),
    # issue 26: overflow, extremes and results that would lie
    (["statics", "--G0", "1e308"], "--G0 must be within [0.01, 1000] N"),
    (["statics", "--G0", "1e-308", "--T2", "1e-308"], "--G0 must be within [0.01, 1000] N"),
    (["statics", "--T2", "1e-308"], "--T2 must be within [0.01, 1000] N"),
    (["sweep", "--seed", str(2 ** 32)], "JAX's random keys take 32 bits"),
    (["sweep", "--seed", str(2 ** 63)], "JAX's random keys take 32 bits"),
    (["task1", "--seed", str(2 ** 40)], "JAX's random keys take 32 bits"),
    (["sweep", "--duration", "1e308"], "--duration must be at most 3600 s"),
    (["task1", "--duration", "1e308"], "--duration must be at most 3600 s"),
    (["tune", "--duration", "1e308"], "--duration must be at most 3600 s"),
    (["task1", "--sample-hz", "1e-300"], "at least one sample in 3600 s"),
    (["task1", "--sample-hz", "1000"], "at most the 100 Hz control rate"),
    (["task1", "--sample-hz", "0.05"], "fewer than 2 samples"),  # the default run is 26 s long
    (["task1", "--sample-hz", "0.2"], "fewer than 2 samples in the 7 s of Zone 3"),
    (["task2", "--sample-hz", "0.01"], "fewer than 2 samples"),
    (["sweep", "--samples", "2000000000"], "of host memory"),
    (["sweep", "--samples", "100000000", "--grid", "mu=100", "--mu", "0.2:0.4"], "of host memory"),
    (["sweep", "--gains", "k_alpha=0:0.1"], "k_alpha: range 0:0.1 is outside [0.0001, 1]"),
    (["sweep", "--ideal", "--sensor-noise", "0:3"], "sensor_noise cannot be swept on the ideal vehicle"),
    (["sweep", "--resume", "--fresh"], "give one of them"),
    (["robust", "--resume", "--fresh"], "give one of them"),
    (["probe", "--ideal", "--motor-tau", "0.05"], "cannot be hidden in the ideal vehicle"),
    (["task1", "--posture", "energy", "--no-probe"], "--no-probe needs --mu-assumed"),
    (["task1", "--no-probe"], "give them with --posture energy"),
    (["energy", "--margin", "0.5"], "give it with --posture energy"),
    (["energy", "--posture", "energy", "--push-force", "12"], "flies pushes of 5, 10 and 15 N"),
    (["energy", "--posture", "energy", "--margin", "1.5"], "--margin must be in (0, 1]"),
    (["energy", "--posture", "energy", "--sensor-noise", "2"], "set for sensor noise up to"),
    (["energy", "--posture", "energy", "--samples", "-1"], "--samples must be an integer >= 0"),
    (["energy", "--posture", "energy", "--margins", "0.8,1.5"], "--margins: each must be in [0.05, 1]"),
    (["energy", "--posture", "energy", "--margins", "0.8,0.8"], "--margins: each margin once"),
    (["energy", "--posture", "energy", "--margins", "0.8,x"], "not a number"),
    (["energy", "--posture", "energy", "--margin-samples", "0"], "--margin-samples must be an integer >= 1"),
    (["energy", "--posture", "energy", "--chunk", "0"], "--chunk must be an integer >= 1"),
    (["energy", "--posture", "energy", "--resume", "--fresh"], "give one of them"),
    (["energy", "--posture", "energy", "--ideal"], "give --samples 0 with it"),
    (["energy", "--samples", "8"], "--samples is the energy posture's study's"),
    (["energy", "--resume"], "--resume is the energy posture's study's"),
    (["sweep", "--task", "energy", "--f-push", "5:10"], "--f-push does not act in energy"),
    (["sweep", "--task", "energy", "--sensor-noise", "0:3"], "set for sensor noise up to x1"),
    (["sweep", "--task", "task1", "--margin", "0.5"], "--margin does not act in task1"),
    (["sweep", "--task", "energy", "--probe-rate", "0:0.85"], "--probe-rate: the push lasts for a probe at 0.85"),
    (["sweep", "--task", "energy", "--probe-rate", "0.5"], "--probe-rate: the push lasts for a probe at 0.85"),
    (["sweep", "--task", "energy", "--duration", "10"], "--duration is not the energy task's to set"),
    (["energy", "--posture", "energy", "--samples", "0", "--margins", "0.5"], "--margins is the Monte Carlo's"),
    (["energy", "--posture", "energy", "--samples", "0", "--resume"], "--resume is the Monte Carlo's"),
    (["energy", "--posture", "energy", "--margin", "0.755"], "--margin, with the Monte Carlo, must be"),
    (["energy", "--posture", "energy", "--margins", "0.7,0.805"], "in steps of 0.01"),
    (["task1", "--posture", "energy", "--mu-assumed", "0"], "--mu-assumed must be > 0"),
    (["task1", "--posture", "energy", "--mu-assumed", "0.5", "--margin", "2"], "--margin must be in (0, 1]"),
    (["task1", "--posture", "energy", "--mu-assumed", "0.5", "--engine", "c"], "runs on MJX"),
    (["task1", "--mu-assumed", "0.5"], "give them with --posture energy"),
    (["task1", "--posture", "lazy"], "invalid choice"),
    (["view", "no_such_trace.npz"], "no such trace file"),
    (["view", os.path.join(_ROOT, "tests")], "is a folder, not a trace file nor a study's folder"),
    (["view", os.path.join(_ROOT, "pyproject.toml")], "is not a trace file"),
    (["view", os.path.join(_ROOT, "figures", "identify", "identify_fit.png")], "is not a trace file"),
    (["view", os.path.join(_ROOT, "figures", "task1", "task1_trace.npz"), "--serve", "--port", "80"], "--port must be in"),
    (["view", os.path.join(_ROOT, "figures", "task1", "task1_trace.npz"), "--port", "9191"], "give it with --serve"),
    (["view", os.path.join(_ROOT, "figures", "task1", "task1_trace.npz"), "--frame", "99"], "--frame must be a time"),
    (["view", os.path.join(_ROOT, "figures", "task1", "task1_trace.npz"), "--serve", "--spawn"], "not allowed with"),
]


@pytest.fixture(scope="module")
def compiles():
    """Names of the JAX compile events seen (jax.monitoring), so a test can assert none."""
    import jax

    seen = []

    def listen(event, duration, **kw):
        if "compile" in event:
            seen.append(event)

    jax.monitoring.register_event_duration_secs_listener(listen)
    return seen


@pytest.mark.parametrize("argv, words", BAD, ids=[" ".join(a) or "(none)" for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(argv, words, capsys, tmp_path, compiles):
    out = tmp_path / "out"
    full = argv + ["--out", str(out)] if argv and argv[0] != "nonsense" else argv
    before = len(compiles)
    assert cli.main(full) == 2
    assert len(compiles) == before, compiles[before:]  # refused before anything was compiled
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error:") and "Traceback" not in err[0]
    assert words in err[0], err[0]
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("cmd", ["statics", "task1", "task2", "sweep", "tune", "energy", "gate", "robust",
                                 "reproduce"])
def test_an_unwritable_out_is_one_line(cmd, capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli.main([cmd, "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write to output folder" in err[0]

assert len(BAD) >= 40
