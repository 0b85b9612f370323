"""One owner per output folder, results that appear whole, and chunks that cannot be swapped
or damaged unseen (aerobull_jax/outdir.py, sweeps/resume.py). Nothing here compiles."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from aerobull_jax import outdir
from aerobull_jax.sweeps import resume


def _run(out, command, files, force=False):
    c = outdir.claim(str(out), command, force)
    try:
        for name, text in files.items():
            os.makedirs(os.path.dirname(os.path.join(c.stage, name)), exist_ok=True)
            with open(os.path.join(c.stage, name), "w") as f:
                f.write(text)
        with open(os.path.join(c.stage, "summary.json"), "w") as f:
            json.dump({"run": files.get("a.txt", "")}, f)
        return outdir.publish(c)
    finally:
        outdir.release(c)


def test_a_published_run_lists_its_files_with_their_checksums(tmp_path):
    moved = _run(tmp_path, "sweep", {"a.txt": "one", "sub/b.txt": "two"})
    assert moved[-1] == "summary.json" and set(moved) == {"a.txt", "sub/b.txt", "summary.json"}
    s = outdir.check_whole(str(tmp_path))
    assert s["command"] == "sweep" and set(s["sha256"]) == {"a.txt", "sub/b.txt"}
    assert not (tmp_path / outdir.LOCK).exists() and not (tmp_path / outdir.STAGE).exists()
    # a file changed after the run is named
    (tmp_path / "sub" / "b.txt").write_text("three")
    with pytest.raises(ValueError, match="b.txt is not the file its run wrote"):
        outdir.check_whole(str(tmp_path))
    # the next run replaces the files and drops the previous run's that it does not write
    _run(tmp_path, "sweep", {"a.txt": "new"})
    assert (tmp_path / "a.txt").read_text() == "new" and not (tmp_path / "sub" / "b.txt").exists()
    outdir.check_whole(str(tmp_path))


def test_a_folder_of_another_commands_results_needs_force(tmp_path):
    _run(tmp_path, "sweep", {"a.txt": "one"})
    with pytest.raises(outdir.FolderInUse, match=r"holds the results of `aerobull sweep`.*--force"):
        outdir.claim(str(tmp_path), "statics")
    assert outdir.check_whole(str(tmp_path))["command"] == "sweep"  # untouched
    _run(tmp_path, "statics", {"a.txt": "two"}, force=True)
    assert outdir.check_whole(str(tmp_path))["command"] == "statics"


_HOLDER = textwrap.dedent("""
    import sys, time
    from aerobull_jax import outdir
    c = outdir.claim(sys.argv[1], "sweep")
    print("held", flush=True)
    time.sleep(float(sys.argv[2]))
    outdir.publish(c) if sys.argv[3] == "publish" else None
    outdir.release(c)
""")


def test_a_held_folder_is_refused_naming_its_holder_and_a_dead_holders_lock_is_taken_over(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(tmp_path), "60", "-"], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(outdir.FolderInUse, match=rf"in use by `aerobull sweep` \(pid {holder.pid}"):
            outdir.claim(str(tmp_path), "statics")
    finally:
        holder.kill()  # it dies holding the lock: the kernel's lock ends with it
        holder.wait()
    c = outdir.claim(str(tmp_path), "sweep")  # taken over, with a note naming the run that died
    assert len(c.notes) == 1 and f"pid {holder.pid}" in c.notes[0] and "ended without releasing" in c.notes[0]
    outdir.release(c)
    assert not (tmp_path / outdir.LOCK).exists()
    # a lock file that names a live pid but is not held (a reused pid, a copied folder) is not a holder
    (tmp_path / outdir.LOCK).write_text(json.dumps({"pid": os.getpid(), "host": "x", "command": "sweep"}))
    outdir.release(outdir.claim(str(tmp_path), "sweep"))
    (tmp_path / outdir.LOCK).write_text('{"pid": 12')  # cut short by a kill
    outdir.release(outdir.claim(str(tmp_path), "sweep"))


_RACER = textwrap.dedent("""
    import sys
    from aerobull_jax import outdir
    try:
        c = outdir.claim(sys.argv[1], "statics")
    except outdir.FolderInUse:
        print("refused", flush=True)
        sys.exit(0)
    print("held", flush=True)
    sys.stdin.readline()  # hold until told
    outdir.release(c)
""")


def test_of_six_runs_that_claim_one_folder_at_once_exactly_one_holds_it(tmp_path):
    for trial in range(3):
        out = tmp_path / f"t{trial}"
        if trial == 2:  # a lock left by a run that died
            out.mkdir()
            (out / outdir.LOCK).write_text(json.dumps({"pid": 1, "host": "gone", "command": "sweep"}))
        ps = [subprocess.Popen([sys.executable, "-c", _RACER, str(out)], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, text=True) for _ in range(6)]
        said = [p.stdout.readline().strip() for p in ps]
        for p in ps:
            p.communicate("\n", timeout=60)
        assert sorted(said) == ["held"] + ["refused"] * 5, said


def test_ctrl_c_during_the_publish_is_held_until_it_ends(tmp_path, monkeypatch):
    _run(tmp_path, "sweep", {"a.txt": "old", "b.txt": "old"})
    c = outdir.claim(str(tmp_path), "sweep")
    for name in ("a.txt", "b.txt", "summary.json"):
        (tmp_path / outdir.STAGE / name).write_text("{}" if name == "summary.json" else "new")
    real = os.replace
    calls = []

    def replace(a, b):
        calls.append(b)
        if len(calls) == 2:
            signal.raise_signal(signal.SIGINT)  # Ctrl-C between two renames
        return real(a, b)

    monkeypatch.setattr(outdir.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        outdir.publish(c)
    monkeypatch.undo()
    outdir.release(c)
    assert (tmp_path / "a.txt").read_text() == (tmp_path / "b.txt").read_text() == "new"
    outdir.check_whole(str(tmp_path))


_WRITER = textwrap.dedent("""
    import os, sys, time
    from aerobull_jax import outdir
    out, tag = sys.argv[1], sys.argv[2]
    c = outdir.claim(out, "sweep")
    for i in range(20):
        with open(os.path.join(c.stage, f"f{i:02d}.txt"), "w") as f:
            f.write(tag)
    with open(os.path.join(c.stage, "summary.json"), "w") as f:
        f.write('{"tag": "%s"}' % tag)
    real = os.replace
    def slow(a, b):
        time.sleep(0.01)
        return real(a, b)
    outdir.os.replace = slow  # stretch the publish so that a kill can land inside it
    print("publishing", flush=True)
    outdir.publish(c)
    outdir.release(c)
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_a_run_killed_anywhere_in_its_final_write_leaves_one_whole_run_or_none_claimed(tmp_path, sig):
    rng = np.random.default_rng(0)
    outcomes = set()
    for trial in range(6):
        out = tmp_path / f"t{trial}"
        _run(out, "sweep", {f"f{i:02d}.txt": "old" for i in range(20)})
        p = subprocess.Popen([sys.executable, "-c", _WRITER, str(out), "new"], stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().strip() == "publishing"
        time.sleep(float(rng.uniform(0.0, 0.3)))  # anywhere in (or after) the ~0.2 s publish
        p.send_signal(sig)
        p.wait()
        texts = {(out / f"f{i:02d}.txt").read_text() for i in range(20)}
        if (out / "summary.json").exists():
            s = outdir.check_whole(str(out))  # what it claims is whole
            assert texts == ({"new"} if s.get("tag") == "new" else {"old"}), texts
            outcomes.add(s.get("tag", "old"))
        else:
            assert sig == signal.SIGKILL  # Ctrl-C is held: only a kill can cut the publish
            outcomes.add("none claimed")
    assert outcomes  # (which ones occur depends on the timing; each is checked above)


def _chunk(cdir, c, fp, idx, value, **over):
    res = {"l_star_m": np.full(len(idx), value)}
    resume.write_chunk(str(cdir), c, fp, 2, res, idx)
    if over:  # rewrite with a field replaced
        with np.load(resume.chunk_path(str(cdir), c)) as z:
            d = {k: z[k] for k in z.files}
        d.update(over)
        np.savez(resume.chunk_path(str(cdir), c), **d)


def test_a_resume_refuses_a_damaged_swapped_or_foreign_chunk_in_one_line(tmp_path):
    manifest = {"spec": "a", "numerics": resume.short_hash(resume.numerics())}
    fp = resume.fingerprint(manifest)
    cdir = tmp_path / "chunks"
    resume.write_manifest(str(cdir), manifest)
    chunks = [np.arange(0, 2), np.arange(2, 4)]
    _chunk(cdir, 0, fp, chunks[0], 0.1)
    assert list(resume.kept_chunks(str(tmp_path), manifest, chunks)) == [0]
    cases = [
        (dict(l_star_m=np.full(2, 0.2)), "do not match its checksum"),  # a changed number
        (dict(samples=np.arange(2, 4)), "holds samples 2..3, not its place's 0..1"),  # swapped
        (dict(fingerprint=np.asarray("0" * 16)), "not from this sweep"),
    ]
    for over, msg in cases:
        _chunk(cdir, 0, fp, chunks[0], 0.1, **over)
        with pytest.raises(resume.StaleChunks, match=msg) as e:
            resume.kept_chunks(str(tmp_path), manifest, chunks)
        assert "\n" not in str(e.value)
    # truncated
    _chunk(cdir, 0, fp, chunks[0], 0.1)
    path = resume.chunk_path(str(cdir), 0)
    with open(path, "rb") as f:
        head = f.read(100)
    with open(path, "wb") as f:
        f.write(head)
    with pytest.raises(resume.StaleChunks, match="damaged"):
        resume.kept_chunks(str(tmp_path), manifest, chunks)
    # a chunk with no place in the sweep, and a folder of chunks with no manifest
    _chunk(cdir, 0, fp, chunks[0], 0.1)
    _chunk(cdir, 5, fp, np.arange(10, 12), 0.1)
    with pytest.raises(resume.StaleChunks, match="chunk_00005.npz has no place"):
        resume.kept_chunks(str(tmp_path), manifest, chunks)
    os.remove(resume.chunk_path(str(cdir), 5))
    os.remove(cdir / "manifest.json")
    with pytest.raises(resume.StaleChunks, match="no manifest.json"):
        resume.kept_chunks(str(tmp_path), manifest, chunks)


def test_the_fingerprint_names_the_float_precision():
    import jax

    base = resume.numerics()
    with jax.enable_x64(not jax.config.jax_enable_x64):
        assert resume.numerics()["x64"] != base["x64"]
        assert resume.short_hash(resume.numerics()) != resume.short_hash(base)


def test_a_sweep_without_resume_refuses_to_delete_finished_chunks(tmp_path, capsys):
    from aerobull_jax import cli

    (tmp_path / "chunks").mkdir()
    (tmp_path / "chunks" / "chunk_00000.npz").write_bytes(b"x")
    argv = ["sweep", "--mu", "0.3:0.9", "--samples", "1", "--duration", "6", "--out", str(tmp_path)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds 1 finished chunk(s): add --resume" in err[0] and "--fresh" in err[0]
    assert cli.main(argv + ["--resume", "--fresh"]) == 2
    assert "give one of them" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == ["chunks"]  # nothing written, the chunk kept


def test_a_summary_not_written_by_publish_lists_nothing_that_a_run_may_remove(tmp_path):
    # a user's folder whose summary.json is not ours, or whose entries reach outside, a folder or
    # the staging area: the next run removes none of them
    (tmp_path / "data.csv").write_text("keep")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "x").write_text("keep")
    for summary in ({"dataset": 1, "sha256": {"data.csv": "0"}},
                    {"command": "statics", "sha256": "data.csv"},
                    {"command": "statics", "sha256": {"../outside": "0", "/etc/passwd": "0", "sub": "0",
                                                      ".aerobull-staging/a.txt": "0", "./data.csv": "0"}}):
        (tmp_path / "summary.json").write_text(json.dumps(summary))
        _run(tmp_path, "statics", {"a.txt": "new"}, force=True)
        assert (tmp_path / "data.csv").read_text() == "keep" and (tmp_path / "sub" / "x").read_text() == "keep"
        assert (tmp_path / "a.txt").read_text() == "new"
        outdir.check_whole(str(tmp_path))


def test_a_reproduce_with_a_failing_check_is_published_and_its_subfolders_are_owned(tmp_path, monkeypatch, capsys):
    from aerobull_jax import cli
    from aerobull_jax.jobs import reproduce as job

    def fake(out):
        os.makedirs(os.path.join(out, "task1"))
        with open(os.path.join(out, "task1", "task1_alpha_l.png"), "w") as f:
            f.write("png")
        with open(os.path.join(out, "REPORT.md"), "w") as f:
            f.write("one check failed")
        with open(os.path.join(out, "summary.json"), "w") as f:
            json.dump({"all_pass": False}, f)
        return {"report": [], "wall_s": 1.0, "errors": {}, "all_pass": False}

    monkeypatch.setattr(job, "reproduce", fake)
    assert cli.main(["reproduce", "--out", str(tmp_path / "a")]) == 1
    assert (tmp_path / "a" / "REPORT.md").read_text() == "one check failed"  # kept: a failed check is a result
    assert outdir.check_whole(str(tmp_path / "a"))["command"] == "reproduce"
    # a subfolder that holds another command's results is not replaced without --force
    _run(tmp_path / "b" / "task1", "task1", {"task1_trace.npz": "mine"})
    capsys.readouterr()
    assert cli.main(["reproduce", "--out", str(tmp_path / "b")]) == 2
    assert "task1 holds the results of `aerobull task1`" in capsys.readouterr().err
    assert (tmp_path / "b" / "task1" / "task1_trace.npz").read_text() == "mine"
