"""The CLI's good paths: the files and keys each command promises, its exit codes, and a
front door without noise. (Bad input: tests/test_cli_fuzz.py.)"""

import io
import json
import os
import re
import subprocess
import sys

import pytest

from aerobull_jax import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for c in ("statics", "task1", "task2", "sweep", "tune", "reproduce"):
        assert c in out


def test_statics_writes_files(tmp_path, capsys):
    assert cli.main(["statics", "--out", str(tmp_path)]) == 0
    for f in ("force_com.png", "force_arm.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["fc_over_T2_at_rl_half"] == pytest.approx(0.661, abs=1e-3)
    assert s["rl_where_fc_zero"] == pytest.approx(2 / 3)
    assert s["fc_at_rl_zero_N"] == pytest.approx(20.0)


def test_console_script_is_quiet_and_exits_with_its_codes(tmp_path):
    # As a user runs it: no line about MJX's optional warp backend, exit 0 and 2.
    ok = subprocess.run([sys.executable, "-m", "aerobull_jax.cli", "statics", "--out", str(tmp_path)],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "warp" not in (ok.stdout + ok.stderr).lower(), ok.stderr
    bad = subprocess.run([sys.executable, "-m", "aerobull_jax.cli", "statics", "--G0", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


TASK1_KEYS = ("l_at_alpha90_m", "l_star_m", "alpha_zone2_deg", "alpha_max_deg", "push_force_zone2_N",
              "slide_mm", "slide_onset_mm", "travel_mm", "flipped", "slipped", "nonfinite", "mu", "k_alpha",
              "k_alpha_i", "compile_s", "run_s")


def test_task1_short_run_on_the_c_engine(tmp_path, capsys):
    # 3 s of approach on the MuJoCo C engine: the CLI path, its files and keys (in this process:
    # the console script's own quiet start is test_console_script_is_quiet_and_exits_with_its_codes)
    assert cli.main(["task1", "--engine", "c", "--duration", "3", "--sample-hz", "10", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "warp" not in err.lower()
    # not a terminal: plain progress lines, the last one at the end (no bar, no carriage returns)
    lines = [x for x in err.splitlines() if x.startswith("simulating: ")]
    assert lines and re.fullmatch(r"simulating: (\d+)/\1 after \d+ s, .*", lines[-1]) and "\r" not in err, err
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in TASK1_KEYS:
        assert k in s, k
    assert s["engine"] == "c" and s["mu"] == 0.5 and s["flipped"] is False
    assert s["l_star_m"] is None  # Zone 2 is not reached in 3 s: reported as null, not NaN
    for f in ("task1_alpha_l.png", "task1_trace.npz"):
        assert (tmp_path / f).stat().st_size > 0
    # the trace says how it was flown, for identify, and not the wall's friction (the truth)
    from aerobull_jax import identify

    trace, meta = identify.load_trace(str(tmp_path / "task1_trace.npz"))
    assert meta["task"] == "task1" and meta["duration"] == 3.0 and meta["sample_hz"] == 10.0
    assert meta["gains"] == {"k_alpha": 0.05, "k_alpha_i": 0.085} and "mu" not in json.dumps(meta)
    assert len(trace["t"]) == 30


def test_sweep_small_run_writes_its_files_and_resumes(tmp_path, capsys):
    # a chunk past the samples is capped. Two samples of 13 s: the program of tests/test_resume.py,
    # of the README's example (their xdist group) and of tests/test_sweeps.py's runs, compiled
    # once for all of them
    argv = ["sweep", "--mu", "0.3:0.9", "--samples", "2", "--chunk", "4096", "--duration", "13",
            "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "--chunk 4096 is more than the sweep's samples (2); the chunk is capped at 2" in err
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in ("count", "flip_probability", "slip_probability", "slip_threshold_mm", "l_star_quantiles_m",
              "env_steps_per_s", "compile_s", "run_s", "write_s", "fingerprint"):
        assert k in s, k
    assert s["count"] == 2 and s["chunk"] == 2 and s["chunk_asked"] == 4096 and s["ranges"]["mu"] == [0.3, 0.9]
    for f in ("sweep.npz", "sweep.csv", "sweep_lstar_vs_mu.png", "sweep_flip_map.png", "sweep_lstar_hist.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    rows = (tmp_path / "sweep.csv").read_text().strip().splitlines()
    assert len(rows) == 3 and rows[0].startswith("mu,") and "slide_mm" in rows[0]
    # --resume with every chunk on disk runs nothing and gives the same table
    assert cli.main(argv + ["--resume"]) == 0
    assert (tmp_path / "sweep.csv").read_text().strip().splitlines() == rows
    assert json.loads((tmp_path / "summary.json").read_text())["resumed_chunks"] == 1
    # a resume of another sweep (another seed) into the same folder is refused, on one line
    capsys.readouterr()
    other = [a for a in argv[:-2] if a not in ("--chunk", "4096")]
    assert cli.main(other + ["--seed", "5", "--resume", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different sweep" in err[0] and "differs in: spec" in err[0]


def test_no_cli_module_is_over_200_lines():
    folder = os.path.join(ROOT, "aerobull_jax", "cli")
    for f in os.listdir(folder):
        if f.endswith(".py"):
            with open(os.path.join(folder, f)) as fh:
                assert len(fh.read().splitlines()) <= 200, f


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_a_tqdm_bar_on_a_terminal_and_plain_lines_elsewhere(monkeypatch):
    from aerobull_jax.jobs import common

    # a terminal: tqdm's bar, opened at the first report with what a resume had already done
    tty = _Terminal()
    show = common.ProgressBar("chunks", tty)
    for done in (3, 4, 5, 6):
        show(done, 6)
    out = tty.getvalue()
    assert "\r" in out and "chunks" in out and "6/6" in out and "3/6" in out and "/s]" in out, out
    # elsewhere: a line at the first report, then at most one per PLAIN_EVERY_S, and one at the end
    log = io.StringIO()
    show = common.ProgressBar("chunks", log)
    for done in range(1, 11):
        show(done, 10)
    lines = log.getvalue().splitlines()
    assert [x.split(" after")[0] for x in lines] == ["chunks: 1/10", "chunks: 10/10"], lines
    assert "ETA unknown" in lines[0] and lines[1].endswith("ETA 0 s") and "\r" not in log.getvalue()
    monkeypatch.setattr(common, "PLAIN_EVERY_S", 0.0)
    log = io.StringIO()
    show = common.ProgressBar("chunks", log)
    for done in (1, 2, 3, 3):  # the end reported twice: one line for it
        show(done, 3)
    assert len(log.getvalue().splitlines()) == 3
    # a resume whose first report is the end
    log = io.StringIO()
    common.ProgressBar("chunks", log)(4, 4)
    assert log.getvalue().strip().endswith("ETA 0 s")
    # a run that stops early closes its bar: what follows starts on a line of its own
    tty = _Terminal()
    with pytest.raises(KeyboardInterrupt):
        with common.ProgressBar("chunks", tty) as show:
            show(1, 5)
            show(2, 5)
            raise KeyboardInterrupt
    assert tty.getvalue().endswith("\n") and "2/5" in tty.getvalue()
