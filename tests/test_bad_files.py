"""Every file the tool reads is checked before anything compiles or is written: damaged,
truncated, foreign or malformed traces and chunks each give one line (a table of cases), and
generated mutations of a good trace and chunk (hypothesis) are refused or read back unchanged."""

import io
import json
import os
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aerobull_jax import axes, cli, identify
from aerobull_jax.identify.replay import expected_samples
from aerobull_jax.jobs import identify as identify_job
from aerobull_jax.jobs import probe as probe_job
from aerobull_jax.sweeps import resume

#: generated cases per property (AEROBULL_FUZZ_EXAMPLES=2000 pytest tests/test_bad_files.py runs more)
EXAMPLES = int(os.environ.get("AEROBULL_FUZZ_EXAMPLES", "60"))


def _good(path, **meta_over):
    """A probe trace that identify's checks accept: its meta, and channels of the right shapes."""
    from aerobull_jax.tasks import probe

    meta = dict(probe_job.meta(probe.ProbeConfig(), 100.0, bool(meta_over.get("ideal", False)), "c", 1.0, 7),
                **meta_over)
    n = expected_samples(meta)
    trace = {"t": np.arange(n) / 100.0}
    for m, _, k, _, _ in identify.CHANNELS:
        trace[m] = np.zeros((n, k)) if k > 1 else np.zeros(n)
    # what the probe's open-loop windows read: the logged rates and the tick-mean controls
    trace.update(meas_v=np.zeros((n, 3)), meas_omega=np.zeros((n, 3)), ctrl_mean=np.zeros((n, 12)))
    identify.save_trace(str(path), trace, meta)
    return trace, meta


def _write(path, trace, meta):
    np.savez(path, meta=np.asarray(meta if isinstance(meta, str) else json.dumps(meta)), **trace)


def _cases(tmp):
    good = tmp / "good.npz"
    trace, meta = _good(good)
    raw = good.read_bytes()
    out = []

    def case(name, make, words):
        out.append((name, make, words))

    case("empty file", lambda p: p.write_bytes(b""), "empty, truncated or damaged")
    case("text file", lambda p: p.write_text("t,meas_p\n0,1\n"), "not a trace file")
    case("truncated", lambda p: p.write_bytes(raw[: len(raw) // 2]), "empty, truncated or damaged")
    case("bit-flipped", lambda p: p.write_bytes(raw[:200] + bytes([raw[200] ^ 0xFF]) + raw[201:]), "trace file")
    case("a bare .npy", lambda p: np.save(open(p, "wb"), np.zeros(3)), "one bare array")
    case("pickled objects", lambda p: np.savez(p, meta=np.asarray([{"a": 1}], dtype=object)), "pickled")
    case("a folder", lambda p: os.makedirs(p), "is a folder")
    case("meta not JSON", lambda p: _write(p, trace, "{not json"), "not JSON")
    case("meta a list", lambda p: _write(p, trace, "[1, 2]"), "not a JSON object (a list)")
    case("sample_hz a string", lambda p: _write(p, trace, dict(meta, sample_hz="fast")), "sample_hz must be a finite")
    case("sample_hz zero", lambda p: _write(p, trace, dict(meta, sample_hz=0)), "sample_hz must be a finite positive")
    case("sample_hz off the ticks", lambda p: _write(p, trace, dict(meta, sample_hz=30.0)), "whole ticks")
    case("config a string", lambda p: _write(p, trace, dict(meta, config={"t_hover": "long"})), "config t_hover")
    case("config unknown", lambda p: _write(p, trace, dict(meta, config={"t_warp": 1.0})), "unknown fields t_warp")
    case("task unknown", lambda p: _write(p, trace, dict(meta, task="task9")), "not 'task9'")
    case("no meta", lambda p: np.savez(p, **trace), "no 'meta' record")
    case("channel missing", lambda p: _write(p, {k: v for k, v in trace.items() if k != "thrust"}, meta),
         "lacks the fields thrust")
    case("no tick-mean controls", lambda p: _write(p, {k: v for k, v in trace.items() if k != "ctrl_mean"}, meta),
         "lacks the fields ctrl_mean")
    case("rates of one column", lambda p: _write(p, dict(trace, meas_omega=trace["meas_omega"][:, :1]), meta),
         "its meas_omega must be a float array of shape")
    case("controls of another model", lambda p: _write(p, dict(trace, ctrl_mean=trace["ctrl_mean"][:, :9]), meta),
         "its ctrl_mean holds 9 controls a sample, the model's actuators are 12")
    case("channel of strings", lambda p: _write(p, dict(trace, meas_l=np.asarray(["a"] * len(trace["t"]))), meta),
         "its meas_l must be numeric")
    case("channel trimmed", lambda p: _write(p, dict(trace, meas_p=trace["meas_p"][:-5]), meta),
         "its meas_p must be numeric of shape")
    case("every array trimmed", lambda p: _write(p, {k: v[:-5] for k, v in trace.items()}, meta),
         "makes %d samples, but it holds %d" % (len(trace["t"]), len(trace["t"]) - 5))
    case("t of one sample", lambda p: _write(p, {k: v[:1] for k, v in trace.items()}, meta), "2 or more samples")
    case("a NaN", lambda p: _write(p, dict(trace, meas_alpha=np.full(len(trace["t"]), np.nan)), meta), "NaN or inf")
    case("a 1e30 glitch", lambda p: _write(p, dict(trace, thrust=trace["thrust"] + np.eye(len(trace["t"]), 8) * 1e30),
                                           meta), "thrust holds 1e+30 at t = 0 s")
    case("flipped", lambda p: _write(p, dict(trace, flipped=np.ones(len(trace["t"]), bool)), meta), "flipped")
    case("task1 gains malformed", lambda p: _write(p, trace, dict(meta, task="task1", duration=5.25, gains=[1, 2],
                                                                   config={})), "gains must be")
    case("env malformed", lambda p: _write(p, trace, dict(meta, task="task1", duration=5.25, config={},
                                                           gains={"k_alpha": 0.05, "k_alpha_i": 0.085},
                                                           env={"sensor_noise": -1})), "--sensor-noise must be")
    case("duration overflows", lambda p: _write(p, trace, dict(meta, task="task1", duration=1e308, config={},
                                                                gains={"k_alpha": 0.05, "k_alpha_i": 0.085})),
         "duration must be at most")
    return out


@pytest.fixture(scope="module")
def compiles():
    import jax

    from aerobull_jax.identify import REPLAYS

    # the tasks' config defaults hold JAX arrays, whose first creation compiles a dtype conversion: made
    # here, so that a test run alone counts what the checks compile, not what the suite's order left
    for task in REPLAYS.values():
        task.config()
    seen = []
    jax.monitoring.register_event_duration_secs_listener(lambda e, d, **kw: seen.append(e) if "compile" in e else None)
    return seen


def test_a_good_trace_passes_the_checks(tmp_path):
    _good(tmp_path / "good.npz")
    trace, meta, names = identify_job.check(str(tmp_path / "good.npz"), identify.DEFAULT_UNKNOWNS)
    assert len(trace["t"]) == expected_samples(meta) and names == tuple(identify.DEFAULT_UNKNOWNS)


def test_every_damaged_or_malformed_trace_is_one_line_exit_2_before_any_compile(tmp_path, capsys, compiles):
    for name, make, words in _cases(tmp_path):
        path = tmp_path / f"case_{abs(hash(name))}.npz"
        make(path)
        out = tmp_path / f"out_{abs(hash(name))}"
        before = len(compiles)
        assert cli.main(["identify", str(path), "--out", str(out)]) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:") and words in err[0], (name, err)
        assert len(compiles) == before, (name, compiles[before:])
        assert not out.exists(), name  # refused before the output folder is made


def test_an_ideal_trace_whose_stack_has_a_rotor_lag_is_refused(tmp_path, capsys):
    # the meta contradicts itself: the ideal vehicle's rotors have no lag
    trace, meta = _good(tmp_path / "ideal.npz", ideal=True)
    meta["stack"]["motor_tau"] = 0.03
    identify.save_trace(str(tmp_path / "bad.npz"), trace, meta)
    assert cli.main(["identify", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ideal" in err[0] and "motor_tau" in err[0] and not (tmp_path / "o").exists()


def test_an_ideal_trace_with_only_motor_tau_to_estimate_is_refused(tmp_path, capsys):
    _good(tmp_path / "ideal.npz", ideal=True, sensor_noise=0.0)
    assert cli.main(["identify", str(tmp_path / "ideal.npz"), "--params", "motor_tau", "--out",
                     str(tmp_path / "o")]) == 2
    assert "nothing is left to estimate" in capsys.readouterr().err


# ------------------------------------------------------------------ generated mutations
def _mutations():
    """(kind, position, value) of a mutation of a file's bytes or of its arrays."""
    return st.tuples(st.sampled_from(["truncate", "flip", "drop_key", "dtype", "trim"]),
                     st.floats(0.0, 1.0, allow_nan=False), st.integers(0, 255))


def _mutate_npz(raw: bytes, kind: str, where: float, value: int) -> bytes:
    if kind == "truncate":
        return raw[:int(where * len(raw))]
    if kind == "flip":
        i = min(int(where * len(raw)), len(raw) - 1)
        return raw[:i] + bytes([raw[i] ^ (value or 1)]) + raw[i + 1:]
    with np.load(io.BytesIO(raw), allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    keys = sorted(d)
    k = keys[min(int(where * len(keys)), len(keys) - 1)]
    if kind == "drop_key":
        d.pop(k)
    elif kind == "dtype":
        try:
            d[k] = d[k].astype(str) if value % 2 else d[k].astype(np.int8)
        except (TypeError, ValueError):  # a string that is no number: replace it by one
            d[k] = np.int16(value)
    else:
        d[k] = d[k][: max(len(d[k]) - 1 - value % 5, 0)] if d[k].ndim else d[k]
    buf = io.BytesIO()
    np.savez(buf, **d)
    return buf.getvalue()


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(m=_mutations())
def test_a_mutated_trace_is_refused_in_one_line_or_read_unchanged(tmp_path_factory, m):
    tmp = tmp_path_factory.mktemp("mut")
    trace, meta = _good(tmp / "good.npz")
    raw = (tmp / "good.npz").read_bytes()
    (tmp / "bad.npz").write_bytes(_mutate_npz(raw, *m))
    try:
        got, _, _ = identify_job.check(str(tmp / "bad.npz"), identify.DEFAULT_UNKNOWNS)
    except ValueError as e:
        assert "\n" not in str(e) and str(e)
        return
    for k in trace:  # accepted: then it is the good trace (a mutation that changed nothing read)
        np.testing.assert_array_equal(got[k], trace[k])


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(m=_mutations())
def test_a_mutated_chunk_is_refused_in_one_line_or_read_unchanged(tmp_path_factory, m):
    tmp = tmp_path_factory.mktemp("chunk")
    manifest = {"spec": "a"}
    fp = resume.fingerprint(manifest)
    cdir = tmp / "chunks"
    resume.write_manifest(str(cdir), manifest)
    res = {"l_star_m": np.linspace(0.2, 0.3, 4), "flipped": np.array([False, True, False, False])}
    resume.write_chunk(str(cdir), 0, fp, 4, res, np.arange(4))
    path = resume.chunk_path(str(cdir), 0)
    with open(path, "rb") as f:
        raw = f.read()
    with open(path, "wb") as f:
        f.write(_mutate_npz(raw, *m))
    try:
        kept = resume.kept_chunks(str(tmp), manifest, [np.arange(4)])
    except resume.StaleChunks as e:
        assert "\n" not in str(e) and "chunk_00000.npz" in str(e)
        return
    with np.load(kept[0]) as z:
        for k, v in res.items():
            np.testing.assert_array_equal(z[k], v)


def _out_of_range(a):
    span = (a.hi - a.lo) or 1.0
    return st.one_of(st.floats(a.hi + 1e-3 * span, a.hi + 1e6 * span), st.floats(a.lo - 1e6 * span, a.lo - 1e-3 * span),
                     st.sampled_from([float("nan"), float("inf"), float("-inf")]))


RANGED = [k for k in axes.AXES if axes.AXES[k].option and not axes.AXES[k].integer and axes.AXES[k].acts_in("task1")
          and k in cli.RANGES]


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(RANGED), data=st.data())
def test_a_generated_bad_range_of_any_sweep_option_is_one_line_exit_2(name, data, tmp_path_factory, capsys):
    a = axes.AXES[name]
    x = data.draw(_out_of_range(a))
    out = tmp_path_factory.mktemp("o") / "out"
    rc = cli.main(["sweep", f"{a.option}={x!r}:{x!r}", "--samples", "1", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error:"), (name, x, err)
    assert not out.exists()


def test_a_zip_member_damaged_after_its_header_is_named(tmp_path):
    # the zip's own CRC catches a changed member: a chunk's file then is "damaged", in one line
    manifest = {"spec": "a"}
    fp = resume.fingerprint(manifest)
    resume.write_manifest(str(tmp_path / "chunks"), manifest)
    resume.write_chunk(str(tmp_path / "chunks"), 0, fp, 2, {"x": np.arange(2.0)}, np.arange(2))
    path = resume.chunk_path(str(tmp_path / "chunks"), 0)
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("x.npy")
    raw = bytearray(open(path, "rb").read())
    raw[info.header_offset + 30 + len(info.filename) + len(info.extra) + 130] ^= 0xFF
    open(path, "wb").write(bytes(raw))
    with pytest.raises(resume.StaleChunks, match="damaged"):
        resume.kept_chunks(str(tmp_path), manifest, [np.arange(2)])


def _numeric_options():
    """(command, option) of every number-typed option of every command (argparse's own table)."""
    from aerobull_jax.cli.common import finite_float, gust, integer, value_range

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "cmd")
    out = []
    for name, p in sorted(sub.choices.items()):
        for a in p._actions:
            if a.option_strings and a.type in (finite_float, integer, value_range, gust):
                out.append((name, a.option_strings[0]))
    return out


NUMERIC = _numeric_options()
BAD_TOKENS = ["nan", "inf", "-inf", "1e999", "abc", "", "0x10", "1,5", "--", "NaN:1", "1:inf"]


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(opt=st.sampled_from(NUMERIC), token=st.one_of(st.sampled_from(BAD_TOKENS), st.text(max_size=6).filter(
    lambda s: s.strip() and not any(c in "0123456789" for c in s))))
def test_a_generated_bad_number_for_any_option_of_any_command_is_one_line_exit_2(opt, token, tmp_path_factory,
                                                                                    capsys):
    cmd, option = opt
    out = tmp_path_factory.mktemp("o") / "out"
    argv = [cmd, f"{option}={token}"] + ([] if cmd == "identify" else ["--out", str(out)])
    if cmd == "identify":
        argv += ["/nonexistent.npz", "--out", str(out)]
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error:"), (argv, err)
    assert not out.exists()


def test_every_command_has_numeric_options_in_the_generated_test():
    assert {c for c, _ in NUMERIC} >= {"statics", "task1", "task2", "sweep", "tune", "energy", "gate", "robust",
                                       "probe"}


@pytest.mark.parametrize("env, words", [({"MUJOCO_GL": "bogus"}, "MUJOCO_GL='bogus' is not one of"),
                                        ({"JAX_PLATFORMS": "cuda"}, "JAX_PLATFORMS='cuda'")])
def test_an_environment_that_breaks_imports_is_one_line(env, words, tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "aerobull_jax.cli", "statics", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, env=dict(os.environ, **env), timeout=120)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and words in err[0], r.stderr[-2000:]
    assert not (tmp_path / "o").exists()
