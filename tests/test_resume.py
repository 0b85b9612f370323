"""Resume that cannot lie: a sweep killed mid-run (SIGKILL, then an interrupt) resumes to
exactly the table of an uninterrupted run, and chunks of another sweep are refused."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from aerobull_jax import sweeps
from aerobull_jax.params import Params

#: chunks of two samples of 13 s: the program of tests/test_cli.py and tests/test_sweeps.py (conftest)
ARGS = ["sweep", "--mu", "0.3:0.9", "--samples", "8", "--chunk", "2", "--duration", "13"]


def _sweep(out, *extra, wait=True, args=ARGS):
    cmd = [sys.executable, "-m", "aerobull_jax.cli", *args, *extra, "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, JAX_PLATFORMS="cpu"))
    if wait:
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stderr[-2000:]
    return p


def _table(out):
    with np.load(out / "sweep.npz") as z:
        return {k: z[k] for k in z.files}


def _wait_for_chunks(out, n, p, timeout=180):
    t0 = time.time()
    while time.time() - t0 < timeout:
        done = [f for f in os.listdir(out / "chunks")] if (out / "chunks").exists() else []
        if sum(f.startswith("chunk_") for f in done) >= n:
            return
        assert p.poll() is None, p.stderr.read()[-2000:]
        time.sleep(0.05)
    raise AssertionError(f"no {n} chunks after {timeout} s")


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)  # bit for bit: same machine, same code


def test_sigkill_then_interrupt_then_resume_equals_an_uninterrupted_run(reference, tmp_path, monkeypatch, capsys):
    from aerobull_jax import cli

    # SIGKILL once a chunk is on disk: whole chunks only, no table
    p = _sweep(tmp_path, wait=False)
    _wait_for_chunks(tmp_path, 1, p)
    p.send_signal(signal.SIGKILL)
    p.wait()
    kept = sorted(f for f in os.listdir(tmp_path / "chunks") if f.startswith("chunk_"))
    assert 1 <= len(kept) < 3 and not (tmp_path / "sweep.npz").exists()
    for f in kept:  # no half-written chunk can pass for a whole one: each one on disk loads
        with np.load(tmp_path / "chunks" / f) as z:
            assert "fingerprint" in z.files
    # resume here, and interrupt it (what Ctrl-C raises) once it has added a chunk: a clean
    # exit 130 that says what it kept
    finish_chunk = sweeps.Sweep.finish_chunk

    def one_then_interrupt(self, started):
        if getattr(self, "_ran_one", False):
            raise KeyboardInterrupt
        self._ran_one = True
        return finish_chunk(self, started)

    monkeypatch.setattr(sweeps.Sweep, "finish_chunk", one_then_interrupt)
    capsys.readouterr()
    assert cli.main([*ARGS, "--resume", "--out", str(tmp_path)]) == 130
    monkeypatch.undo()
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "interrupted" in last and "chunk(s) are kept" in last
    n = int(last.split("interrupted; ")[1].split(" finished")[0])
    assert n == len([f for f in os.listdir(tmp_path / "chunks") if f.startswith("chunk_")]) == len(kept) + 1
    # and resume to the end in a fresh process: bit for bit the uninterrupted run, on the program
    # that the uninterrupted run traced and stored (programs.py), loaded without tracing
    _sweep(tmp_path, "--resume")
    _same(_table(tmp_path), reference)
    assert json.loads((tmp_path / "summary.json").read_text())["program"] == "stored"


@pytest.fixture(scope="module")
def reference_dir(tmp_path_factory):
    # uninterrupted, in this process: the same compiled program as the subprocesses' (the cache)
    from aerobull_jax import cli

    out = tmp_path_factory.mktemp("whole")
    assert cli.main([*ARGS, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def reference(reference_dir):
    return _table(reference_dir)


def test_a_finished_sweeps_sample_runs_again_from_its_table(reference_dir, reference, tmp_path, capsys):
    # aerobull view on the CLI's finished study: its record and manifest in study.json, checked
    # against the summary's checksums with the table; sample 5 runs again in its chunk (4 and 5)
    # on the study's own program, and its row is the table's, exactly
    import shutil

    from aerobull_jax import cli

    assert "study.json" in json.loads((reference_dir / "summary.json").read_text())["sha256"]
    assert cli.main(["view", str(reference_dir), "--sample", "5", "--out", str(tmp_path / "v")]) == 0
    v = json.loads((tmp_path / "v" / "summary.json").read_text())
    assert v["sample"] == 5 and v["chunk"] == 2 and v["rerun"]["matches"]
    assert all(c["abs_diff"] == 0.0 for c in v["rerun"]["columns"].values())
    assert v["sample_values"]["mu"] == float(reference["mu"][5])
    # a table that is not the one its run wrote is refused in one line, before anything runs
    bad = tmp_path / "bad"
    shutil.copytree(reference_dir, bad)
    with open(bad / "sweep.npz", "r+b") as f:
        f.seek(-40, os.SEEK_END)
        f.write(b"\0" * 8)
    capsys.readouterr()
    assert cli.main(["view", str(bad), "--sample", "5", "--out", str(tmp_path / "v2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sweep.npz is not the file its run wrote" in err[0], err
    assert not (tmp_path / "v2").exists()


def test_resume_refuses_chunks_of_another_sweep(reference_dir):
    # the chunks of the reference run (ARGS); every refusal comes before anything is compiled
    spec = sweeps.SweepSpec(ranges={"mu": (0.3, 0.9)}, samples=8, duration=13.0)
    assert len(sweeps.Sweep(spec, chunk=2).check_resume(str(reference_dir))) == 4  # the same sweep
    with pytest.raises(sweeps.StaleChunks, match="differs in: params"):
        sweeps.Sweep(spec, Params(l_rate=0.05), chunk=2).check_resume(str(reference_dir))
    with pytest.raises(sweeps.StaleChunks, match="differs in: spec"):
        sweeps.Sweep(sweeps.SweepSpec(ranges={"mu": (0.3, 0.9)}, samples=8, duration=13.0, seed=1),
                     chunk=2).check_resume(str(reference_dir))
    with pytest.raises(sweeps.StaleChunks, match="options"):
        sweeps.Sweep(spec, chunk=2, iterations=5).check_resume(str(reference_dir))
    with pytest.raises(sweeps.StaleChunks, match="chunk"):
        sweeps.Sweep(spec, chunk=1).check_resume(str(reference_dir))


def test_the_fingerprint_covers_every_source_file_of_the_package(tmp_path, monkeypatch):
    from aerobull_jax.sweeps import resume

    root = os.path.dirname(os.path.dirname(resume.__file__))
    on_disk = sorted(os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root)
                     for f in fs if f.endswith(".py") and "__pycache__" not in d)
    # no hand-kept list: a new module is hashed too; only an installed package's mjcf/__init__.py
    # (the MJCF's folder, mapped in by the install; the MJCF is hashed on its own) is not code
    assert resume.source_files() == [f for f in on_disk if not f.startswith("mjcf" + os.sep)]
    assert len(on_disk) >= 80
    # a copy of the package with one byte changed in one file hashes differently
    import shutil

    copy = tmp_path / "aerobull_jax"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "mjcf").mkdir(exist_ok=True)
    (copy / "mjcf" / "__init__.py").write_text("")  # as an install lays it out: the same code
    a = resume.code_hash()
    monkeypatch.setattr(resume, "_package_root", lambda: str(copy))
    resume.code_hash.cache_clear()
    try:
        assert resume.code_hash() == a
        # how results are shown is not what they are: the viewer changed, the same studies
        with open(copy / "viewer.py", "a") as f:
            f.write("\n# a change\n")
        resume.code_hash.cache_clear()
        assert resume.code_hash() == a
        with open(copy / "gusts.py", "a") as f:
            f.write("\n# a change\n")
        resume.code_hash.cache_clear()
        assert resume.code_hash() != a
    finally:
        resume.code_hash.cache_clear()


def test_the_numerical_core_imports_nothing_that_the_code_hash_leaves_out():
    # resume.PRESENTATION is left out of the code hash: no module of the simulation, the
    # controllers, the tasks, the sweeps (but the re-run itself), the model or the parameters may
    # import it, at the top or inside a function
    import ast

    from aerobull_jax.sweeps import resume

    root = os.path.dirname(os.path.dirname(resume.__file__))
    core = ("sim", "control", "tasks", "sweeps", "model.py", "model_fields.py", "params.py", "axes.py", "aero.py",
            "gusts.py", "sensing.py", "implicit.py", "setconst.py", "energy.py", "objective.py", "tuning.py")
    checked = 0
    for rel in resume.source_files():
        if resume.presentation(rel) or not any(rel == c or rel.startswith(c + os.sep) for c in core):
            continue
        checked += 1
        tree = ast.parse(open(os.path.join(root, rel)).read())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [f"{node.module}.{a.name}" for a in node.names] if isinstance(node, ast.ImportFrom) and node.module
                     else [])
            for name in names:
                parts = name.split(".")
                if parts[0] != "aerobull_jax":
                    continue
                path = os.path.join(*parts[1:])
                assert not any(resume.presentation(x) for x in (path, path + ".py")), f"{rel} imports {name}"
    assert checked >= 40


def test_two_sweeps_into_one_folder_the_second_is_refused_naming_the_first(tmp_path, capsys):
    from aerobull_jax import cli, outdir

    one_chunk = [a if a != "8" else "2" for a in ARGS]  # the same program, a shorter run
    p = _sweep(tmp_path, wait=False, args=one_chunk)
    t0 = time.time()
    while not (tmp_path / outdir.LOCK).exists():
        assert p.poll() is None and time.time() - t0 < 120, p.stderr.read()[-2000:]
        time.sleep(0.02)
    capsys.readouterr()
    assert cli.main([*one_chunk, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"in use by `aerobull sweep` (pid {p.pid}" in err[0]
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 0, stderr[-2000:]
    s = outdir.check_whole(str(tmp_path))  # the first run's files, whole
    assert s["command"] == "sweep" and "sweep.npz" in s["sha256"] and not (tmp_path / outdir.LOCK).exists()
