import json
import subprocess
import sys

import pytest

from aerobull_jax import cli


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0
    assert "statics" in capsys.readouterr().out


def test_statics_help_describes_options(capsys):
    with pytest.raises(SystemExit):
        cli.main(["statics", "--help"])
    out = capsys.readouterr().out
    for opt in ("--out", "--G0", "--T2"):
        assert opt in out


def test_statics_writes_files(tmp_path, capsys):
    assert cli.main(["statics", "--out", str(tmp_path)]) == 0
    for f in ("force_com.png", "force_arm.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["fc_over_T2_at_rl_half"] == pytest.approx(0.661, abs=1e-3)
    assert s["rl_where_fc_zero"] == pytest.approx(2 / 3)
    assert s["fc_at_rl_zero_N"] == pytest.approx(20.0)


@pytest.mark.parametrize("argv", [
    ["statics", "--bogus"],
    ["nonsense"],
    ["statics", "--G0", "abc"],
    ["statics", "--G0", "-5"],
    ["statics", "--T2", "nan"],
])
def test_bad_input_is_one_line_and_exit_2(argv, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path)] if argv[0] == "statics" else argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err and "Traceback" not in err


def test_unwritable_out_is_reported(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli.main(["statics", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot write to output folder" in err and "\n" not in err


def test_console_script_exit_code(tmp_path):
    # The installed entry point, as a user runs it.
    r = subprocess.run([sys.executable, "-m", "aerobull_jax.cli", "statics", "--G0", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr


TASK1_KEYS = ("l_at_alpha90_m", "l_star_m", "alpha_zone2_deg", "alpha_max_deg", "push_force_zone2_N",
              "flipped", "slipped", "nonfinite", "mu", "k_alpha", "k_alpha_i", "compile_s", "run_s")


@pytest.mark.parametrize("argv", [
    ["task1", "--mu", "-0.5"],
    ["task1", "--k-alpha", "0"],
    ["task1", "--k-alpha-i", "-1"],
    ["task1", "--duration", "0"],
    ["task1", "--engine", "bullet"],
    ["task1", "--sample-hz", "30"],
    ["task1", "--push-force", "inf"],
])
def test_task1_bad_input(argv, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
    assert not (tmp_path / "summary.json").exists()


def test_task1_short_run_on_the_c_engine(tmp_path, capsys):
    # 3 s of approach on the MuJoCo C engine: the CLI path, its files and its keys.
    assert cli.main(["task1", "--engine", "c", "--duration", "3", "--sample-hz", "10",
                     "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in TASK1_KEYS:
        assert k in s, k
    assert s["engine"] == "c" and s["mu"] == 0.5 and s["flipped"] is False
    assert s["l_star_m"] is None  # Zone 2 is not reached in 3 s: reported as null, not NaN
    for f in ("task1_alpha_l.png", "task1_trace.npz"):
        assert (tmp_path / f).stat().st_size > 0


@pytest.mark.parametrize("argv, words", [
    (["task2", "--l-star", "0.1"], "--l-star must be within"),
    (["task2", "--l-star", "0.5"], "--l-star must be within"),
    (["task2", "--force", "0"], "--force"),
    (["task2", "--force", "50"], "--force"),
    (["task2", "--mu", "-1"], "--mu"),
    (["task2", "--mu", "0"], "friction"),
    (["reproduce", "--bogus"], "unrecognized arguments"),
])
def test_task2_and_reproduce_bad_input(argv, words, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


@pytest.mark.parametrize("argv, words", [
    (["sweep", "--samples", "0"], "--samples"),
    (["sweep", "--mu", "-0.1:0.5"], "mu"),
    (["sweep", "--mu", "0.9:0.5"], "lo <= hi"),
    (["sweep", "--gains", "k_beta=0.1:0.2"], "unknown gain"),
    (["sweep", "--chunk", "0"], "--chunk"),
    (["sweep", "--grid", "mu=x", "--mu", "0.2:0.4"], "integer"),
    (["sweep", "--com-offset-x", "-0.2:0.01"], "com_offset_x"),
])
def test_sweep_bad_input(argv, words, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


def test_sweep_small_run_writes_its_files(tmp_path, capsys):
    # negative range values in the space form, as a user types them
    assert cli.main(["sweep", "--mu", "0.3:0.9", "--com-offset-x", "-0.01:0.01", "--samples", "3",
                     "--duration", "6", "--out", str(tmp_path)]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for k in ("count", "flip_probability", "l_star_quantiles_m", "env_steps_per_s", "compile_s", "run_s"):
        assert k in s, k
    assert s["count"] == 3 and s["ranges"]["com_offset_x"] == [-0.01, 0.01]
    for f in ("sweep.npz", "sweep.csv", "sweep_lstar_vs_mu.png", "sweep_flip_map.png", "sweep_lstar_hist.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    rows = (tmp_path / "sweep.csv").read_text().strip().splitlines()
    assert len(rows) == 4 and rows[0].startswith("mu,com_offset_x")
    # --resume with every chunk on disk runs nothing and gives the same table
    assert cli.main(["sweep", "--mu", "0.3:0.9", "--com-offset-x", "-0.01:0.01", "--samples", "3",
                     "--duration", "6", "--resume", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "sweep.csv").read_text().strip().splitlines() == rows
