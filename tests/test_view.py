"""``aerobull view``: a trace as a Rerun recording, read back with Rerun's own dataframe reader;
its web viewer served on a local port; one line without the extra."""

import os
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from aerobull_jax import cli, model, viewer

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TASK1 = os.path.join(ROOT, "figures", "task1", "task1_trace.npz")
TASK2 = os.path.join(ROOT, "figures", "task2", "task2_trace.npz")


def _read(rrd):
    """The recording's rows on the ``t`` timeline (a pandas frame), by Rerun's dataframe API."""
    import rerun as rr

    with rr.server.Server(datasets={"view": [str(rrd)]}) as server:
        client = server.client()  # held: the reader's query runs through it
        dataset = client.get_dataset("view")
        return dataset.reader(index="t").to_pandas()


def _column(df, entity, component):
    return f"/{entity}:{component}"


def _rows(df, entity, component) -> list:
    """Each row's batch of the column as a float array: (instances, 3) for vectors, (1,) for a scalar."""
    return [np.stack([np.asarray(x, np.float64) for x in v]) for v in df[_column(df, entity, component)]]


@pytest.fixture(scope="module")
def task1_view(tmp_path_factory):
    out = tmp_path_factory.mktemp("view")
    assert cli.main(["view", TASK1, "--out", str(out)]) == 0
    with np.load(TASK1) as z:
        trace = {k: z[k] for k in z.files if k != "meta"}
    return out, _read(out / "task1_trace.rrd").sort_values("t"), trace


def _quat_matrix(q):
    """Rotation matrix of a quaternion given as Rerun stores it (x, y, z, w)."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.array([q[3], q[0], q[1], q[2]], np.float64))
    return R.reshape(3, 3)


def test_the_recording_holds_the_bodies_forces_and_signals_one_frame_per_sample(task1_view):
    out, df, trace = task1_view
    m = model.build_spec().compile()
    # one row per trace sample, at the trace's times
    assert len(df) == len(trace["t"])
    t = df["t"].to_numpy()
    t = t.astype("timedelta64[ns]").astype(np.int64) * 1e-9 if np.issubdtype(t.dtype, np.timedelta64) else t
    np.testing.assert_allclose(t, trace["t"], atol=1e-6)
    cols = set(df.columns)
    root = "world/vehicle"
    bodies = ["base", "base/tilt_frame", "base/plate", "base/plate/arm_link1", "base/plate/arm_link1/arm_link2",
              "base/plate/arm_link1/arm_link2/tool"]
    assert len(bodies) == m.nbody - 1
    for b in bodies:
        assert _column(df, f"{root}/{b}", "Transform3D:translation") in cols, b
    for f in ("tip", "ee", "rotors"):
        assert _column(df, f"{root}/forces/{f}", "Arrows3D:vectors") in cols, f
    for s in ("alpha_deg", "l_m", "d_m", "f_n_N", "slide_mm", "power_W", "phase"):
        assert _column(df, f"signals/vehicle/{s}", "Scalars:scalars") in cols, s
    assert _column(df, "events/vehicle", "TextLog:text") in cols


def test_the_logged_poses_compose_to_the_engines_and_the_arrows_are_its_forces(task1_view):
    import mujoco

    _, df, trace = task1_view
    m = model.build_spec().compile()
    paths = viewer._entity_paths(m, "world/vehicle")
    d = mujoco.MjData(m)
    rotors = list(model.index(m).act_rotor)
    for i in (0, 300, 600, 900, len(trace["t"]) - 1):
        row = df.iloc[i]
        d.qpos[:] = trace["qpos"][i]
        mujoco.mj_kinematics(m, d)
        # each body's world pose, composed from its parents' logged poses (the root sits at the origin)
        for b in range(1, m.nbody):
            chain, c = [], b
            while c:
                chain.append(c)
                c = m.body_parentid[c]
            R, x = np.eye(3), np.zeros(3)
            for c in reversed(chain):
                x = x + R @ np.asarray(row[_column(df, paths[c], "Transform3D:translation")][0], np.float64)
                R = R @ _quat_matrix(np.asarray(row[_column(df, paths[c], "Transform3D:quaternion")][0], np.float64))
            np.testing.assert_allclose(x, d.xpos[b], atol=1e-5, err_msg=m.body(b).name)
            np.testing.assert_allclose(R, d.xmat[b].reshape(3, 3), atol=1e-5, err_msg=m.body(b).name)
        # the rotors' arrows: from each rotor's site along its axis, the rotor's actual thrust long
        vec = np.stack(row[_column(df, "world/vehicle/forces/rotors", "Arrows3D:vectors")]).astype(np.float64)
        org = np.stack(row[_column(df, "world/vehicle/forces/rotors", "Arrows3D:origins")]).astype(np.float64)
        for k, a in enumerate(rotors):
            s = m.actuator_trnid[a, 0]
            want = d.site_xmat[s].reshape(3, 3)[:, 2] * trace["act_force"][i, a] * viewer.FORCE_SCALE
            np.testing.assert_allclose(vec[k], want, atol=1e-6)
            np.testing.assert_allclose(org[k], d.site_xpos[s], atol=1e-6)
        for name, field, site in (("tip", "f_tip_w", "tip"), ("ee", "f_ee_w", "ee")):
            f = row[_column(df, f"world/vehicle/forces/{name}", "Arrows3D:vectors")][0]
            np.testing.assert_allclose(np.asarray(f) / viewer.FORCE_SCALE, trace[field][i], atol=1e-4)
            o = row[_column(df, f"world/vehicle/forces/{name}", "Arrows3D:origins")][0]
            np.testing.assert_allclose(o, d.site_xpos[m.site(site).id], atol=1e-6)
    # a geom sits at its MJCF pose in its body: the tip's sphere
    g = m.geom("tip")
    gp = f"{paths[g.bodyid[0]]}/geoms/tip"
    static = df[_column(df, gp, "Transform3D:translation")].dropna()
    np.testing.assert_allclose(np.asarray(static.iloc[0][0], np.float64), g.pos, atol=1e-6)


def test_the_plate_is_the_trace_l_and_the_signals_are_the_trace_in_their_units(task1_view):
    from aerobull_jax import energy

    _, df, trace = task1_view
    m = model.build_spec().compile()
    rest = m.body("plate").pos  # the plate's slide joint moves it along x_B from its body offset
    plate = np.concatenate(_rows(df, "world/vehicle/base/plate", "Transform3D:translation"))
    np.testing.assert_allclose(plate[:, 0] - rest[0], trace["l"], atol=1e-6)
    np.testing.assert_allclose(plate[:, 1:], np.broadcast_to(rest[1:], (len(plate), 2)), atol=1e-6)
    power = np.asarray(energy.rotor_power(energy.PowerModel(), trace["act_force"][:, list(model.index(m).act_rotor)]))
    want = {"alpha_deg": np.degrees(trace["alpha"]), "l_m": trace["l"], "d_m": trace["d"], "f_n_N": trace["f_n"],
            "slide_mm": 1e3 * trace["slide"].sum(axis=1), "power_W": power.sum(axis=1), "phase": trace["phase"]}
    for name, values in want.items():
        got = np.concatenate(_rows(df, f"signals/vehicle/{name}", "Scalars:scalars"))
        np.testing.assert_allclose(got, values, rtol=1e-5, atol=1e-6, err_msg=name)
    assert np.ptp(want["power_W"]) > 10 and np.ptp(want["d_m"]) > 0.05  # signals that move
    texts = [str(x) for v in df[_column(df, "events/vehicle", "TextLog:text")].dropna() for x in v]
    assert texts == [f"phase: {n}" for n in ("approach", "press", "self-displacement", "return")]


def test_a_task2_trace_holds_both_scenarios_side_by_side(tmp_path):
    assert cli.main(["view", TASK2, "--out", str(tmp_path)]) == 0
    import json

    s = json.load(open(tmp_path / "summary.json"))
    assert set(s["vehicles"]) == {"a", "b"} and s["task"] == "task2"
    with np.load(TASK2) as z:
        n = len(z["a_t"])
        l_b = z["b_l"]
    df = _read(tmp_path / "task2_trace.rrd").sort_values("t")
    assert len(df) == n
    for v in ("a", "b"):
        assert _column(df, f"world/{v}/base/plate", "Transform3D:translation") in df.columns
        assert _column(df, f"signals/{v}/l_m", "Scalars:scalars") in df.columns
    np.testing.assert_allclose(np.concatenate(_rows(df, "signals/b/l_m", "Scalars:scalars")), l_b, atol=1e-7)
    # side by side: each vehicle's root, static, 1 m apart along y
    roots = {v: df[_column(df, f"world/{v}", "Transform3D:translation")].dropna() for v in ("a", "b")}
    np.testing.assert_allclose(np.asarray(roots["b"].iloc[0][0]) - np.asarray(roots["a"].iloc[0][0]),
                               [0.0, viewer.SIDE_BY_SIDE, 0.0], atol=1e-9)


def test_without_the_extra_it_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now raises ImportError
    assert cli.main(["view", TASK1, "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'aerobull-jax[view]'" in err[0]
    assert not (tmp_path / "v").exists()


def test_serve_serves_the_web_viewer_on_a_local_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    proc = subprocess.Popen([sys.executable, "-m", "aerobull_jax.cli", "view", TASK1, "--out", str(tmp_path),
                             "--serve", "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=env, cwd=ROOT)
    try:
        page, deadline = None, time.time() + 90
        while page is None and time.time() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                    page = r.status, r.read().decode("utf-8", "replace")
            except OSError:
                time.sleep(0.5)
        assert page is not None, proc.stdout.read().decode() if proc.poll() is not None else "no page"
        assert page[0] == 200 and "Rerun" in page[1] and "<html" in page[1].lower()
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_a_failed_run_shows_its_cause_on_the_timeline(tmp_path):
    # the default Task 1 trace, flipped from sample 600 on: the failure is the attitude loop's
    # (no slip, contact loss or stroke end before it), at that sample's time, in its phase
    with np.load(TASK1) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["flipped"] = arrays["flipped"].copy()
    arrays["flipped"][600:] = True
    path = tmp_path / "flipped_trace.npz"
    np.savez(path, **arrays)
    assert cli.main(["view", str(path), "--out", str(tmp_path / "v")]) == 0
    import json

    fail = json.load(open(tmp_path / "v" / "summary.json"))["vehicles"]["vehicle"]["failure"]
    assert fail["cause"] == "unstable" and fail["time_s"] == pytest.approx(float(arrays["t"][600]))
    df = _read(tmp_path / "v" / "flipped_trace.rrd")
    texts = [str(x) for v in df[_column(df, "events/vehicle", "TextLog:text")].dropna() for x in v]
    assert any(x.startswith("failed: unstable") for x in texts), texts


@pytest.mark.parametrize("field, value, words", [
    ("act_force", lambda a: a[:, :4], "its act_force must be real numbers of shape"),
    ("f_tip_w", lambda a: a[:, 0], "its f_tip_w must be real numbers of shape"),
    ("flipped", lambda a: a.astype(float), "its flipped must be true/false"),
    ("t", lambda a: a * 1e30, "its t must increase and stay within"),
    ("alpha", lambda a: np.where(np.arange(len(a)) == 5, np.nan, a), "its alpha holds NaN or inf"),
    ("phase", lambda a: a + 0.5, "its phase must be whole numbers"),
    ("qpos", lambda a: a[:, :7], "its qpos must be real numbers of shape"),
])
def test_a_damaged_trace_is_one_line_and_writes_nothing(tmp_path, capsys, field, value, words):
    with np.load(TASK1) as z:
        arrays = {k: z[k] for k in z.files}
    arrays[field] = value(arrays[field])
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    assert cli.main(["view", str(path), "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and words in err[0], err
    assert not (tmp_path / "v").exists()


def test_it_never_writes_beside_its_trace_or_over_another_run(tmp_path, capsys):
    import shutil

    folder = tmp_path / "task1"
    folder.mkdir()
    shutil.copy(TASK1, folder / "task1_trace.npz")
    (folder / "summary.json").write_text('{"l_star_m": 0.28}')  # a task's results (reproduce's nested summary)
    assert cli.main(["view", str(folder / "task1_trace.npz"), "--out", str(folder), "--force"]) == 2
    assert "the trace's own folder" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "summary.json").write_text('{"l_star_m": 0.28}')
    assert cli.main(["view", TASK1, "--out", str(other)]) == 2
    assert "holds another run's results" in capsys.readouterr().err
    assert (other / "summary.json").read_text() == '{"l_star_m": 0.28}' and (folder / "task1_trace.npz").exists()


def _fake_study(folder, finished=(0,), duration=13.0, spec=None, platform=None, **kw):
    """A study's folder as a sweep leaves it (its manifest, study.json and chunk files), without
    running it: its rows are made up, which the checks before any compile never read."""
    import jax

    from aerobull_jax import sweeps
    from aerobull_jax.params import Params
    from aerobull_jax.sweeps import resume as store

    spec = spec or sweeps.SweepSpec(table={"mu": [0.8, 0.1, 0.5, 0.3], "z0": [1.0, 1.2, 0.9, 1.1]}, duration=duration)
    sw = sweeps.Sweep(spec, Params(), chunk=2, devices=jax.devices()[:1], **kw)
    cdir = os.path.join(folder, "chunks")
    manifest = {**sw.manifest(), **({"platform": platform} if platform else {})}  # as if run there
    store.write_manifest(cdir, manifest, store.study_record(sw))
    for c in finished:
        rows = {k: np.zeros(2, bool if k in sweeps.FLAGS else np.int32 if k.startswith("fail_") and
                            not k.endswith("_s") else np.float32) for k in sw.metric_names}
        store.write_chunk(cdir, c, store.fingerprint(manifest), sw.chunk, rows, np.arange(2 * c, 2 * c + 2))
    return cdir, sw


def _edit_json(path, **kw):
    import json

    d = json.load(open(path))
    d.update(kw)
    with open(path, "w") as f:
        json.dump(d, f)


@pytest.mark.parametrize("args, damage, words", [
    ([], None, "is a folder: give --sample I or --worst KIND"),
    (["--sample", "9"], None, "--sample must be in [0, 3] (the study has 4 samples)"),
    (["--sample", "3"], None, "sample 3's chunk is not finished: resume the study first"),
    (["--worst", "flipped"], None, "none of the 2 finished samples flipped"),
    (["--worst", "nope"], None, "--worst must be one of flipped, slide, over_displacement"),
    (["--sample", "0", "--frame", "99"], None, "--frame must be a time within the trace, [0.09, 12.99] s"),
    (["--sample", "0"], lambda c: _edit_json(os.path.join(c, "manifest.json"), code="0123456789abcdef"),
     "was run by other code (code hash 0123456789abcdef"),
    (["--sample", "0"], lambda c: _edit_json(os.path.join(c, "manifest.json"), platform="gpu"), "ran on gpu"),
    (["--sample", "0"], lambda c: os.remove(os.path.join(c, "study.json")),
     "keeps no study.json: an aerobull older than this one wrote it"),
    (["--sample", "0"], lambda c: open(os.path.join(c, "study.json"), "w").write("{oops"), "is damaged (not JSON)"),
    (["--sample", "0"], lambda c: _edit_json(os.path.join(c, "study.json"), task="task9"),
     "does not make a sweep here: unknown task 'task9'"),
    (["--sample", "0"], lambda c: _edit_json(os.path.join(c, "study.json"), params={"m": "heavy"}),
     "is damaged (a field is missing or of the wrong type)"),
    (["--sample", "0"], lambda c: _edit_json(os.path.join(c, "study.json"), params={"m": -3.0}),
     "does not make a sweep here"),
    (["--sample", "0"], lambda c: _edit_json(os.path.join(c, "study.json"), spec=7), "is damaged (a field is missing"),
    (["--sample", "0"], lambda c: open(os.path.join(c, "chunk_00000.npz"), "wb").write(b"PK\x03\x04junk"),
     "chunk_00000.npz is damaged"),
    (["--sample", "0"], lambda c: __import__("shutil").rmtree(c), "is a folder, not a trace file nor a study's folder"),
    # a finished study's study.json whose summary lists no checksums for it and its table
    (["--sample", "0"], lambda c: (__import__("shutil").copy(os.path.join(c, "study.json"), os.path.join(c, "..")),
                                   open(os.path.join(c, "..", "summary.json"), "w").write('{"command": "sweep"}'),
                                   __import__("shutil").rmtree(c)),
     "summary.json does not list study.json and sweep.npz with their checksums"),
])
def test_a_bad_study_or_pick_is_one_line_before_any_compile(tmp_path, capsys, args, damage, words):
    study = tmp_path / "study"
    cdir, _ = _fake_study(str(study))
    if damage is not None:
        damage(cdir)
    capsys.readouterr()
    assert cli.main(["view", str(study), *args, "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and words in err[0], err
    assert not (tmp_path / "v").exists()


def test_a_gpu_studys_sample_flies_on_the_c_engine_here_but_not_on_mjx(tmp_path, capsys):
    # the C engine runs on neither the study's platform nor under its XLA flags; MJX must match it
    _fake_study(str(tmp_path / "gpu"), platform="gpu")
    assert cli.main(["view", str(tmp_path / "gpu"), "--sample", "0", "--out", str(tmp_path / "v")]) == 2
    assert "ran on gpu, this process on another platform" in capsys.readouterr().err
    # past every check of the study, to the frame's (nothing flown, nothing written)
    assert cli.main(["view", str(tmp_path / "gpu"), "--sample", "0", "--engine", "c", "--frame", "99",
                     "--out", str(tmp_path / "v")]) == 2
    assert "--frame must be a time within" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()


def test_a_studys_options_need_a_study(tmp_path, capsys):
    for extra in (["--sample", "1"], ["--worst", "slide"], ["--engine", "c"]):
        assert cli.main(["view", TASK1, *extra, "--out", str(tmp_path / "v")]) == 2
        assert "give the study's folder, not the file" in capsys.readouterr().err
    assert not (tmp_path / "v").exists()


def test_the_c_engine_flies_the_samples_own_vehicle_from_its_own_start(tmp_path, capsys):
    # --engine c on a study's sample: the vehicle MuJoCo compiles from the sample's own quantities
    # (its friction), started where the sample starts (z0), with the study's keys; 3 s of the
    # approach (the MJX re-run of a real study: tests/test_sweeps.py)
    import json

    from aerobull_jax.sweeps import rerun
    from aerobull_jax.tasks import task1

    study = tmp_path / "study"
    _fake_study(str(study), finished=(1,), duration=3.0)
    st = rerun.load(str(study))
    built = rerun.sample_model(st, 3)
    assert built.mj_model.pair_friction[built.idx.tip_pair, 0] == pytest.approx(0.3)
    assert cli.main(["view", str(study), "--sample", "3", "--engine", "c", "--out", str(tmp_path / "c")]) == 0
    assert "the C engine re-run (compared, not required to match)" in capsys.readouterr().out  # compared against the (made-up) row, not matched
    s = json.load(open(tmp_path / "c" / "summary.json"))
    assert s["engine"] == "c" and not s["match_required"] and s["sample_values"]["z0"] == 1.1
    with np.load(tmp_path / "c" / "study_sample3_c_trace.npz") as z:
        p, phase, l = z["p"], z["phase"], z["l"]
    # it holds its own start height (1.1 m, the others start at 0.9 to 1.2) while it approaches the
    # wall, after a sag of a few cm while its rotors spin up (their lag), the plate at home
    assert np.all(phase == task1.APPROACH) and len(p) == st.sweep.n_trace
    assert np.min(p[:, 2]) > 1.05 and abs(p[-1, 2] - 1.1) < 0.01 and np.max(np.abs(l)) < 1e-3


def test_a_sweeps_program_records_what_a_view_of_its_sample_needs():
    # a study's sample runs again on the study's own program: each study task's sweep records
    # every field the viewer reads (and the failure's)
    import jax

    from aerobull_jax import sweeps
    from aerobull_jax.params import Params
    from aerobull_jax.sim import causes
    from aerobull_jax.tasks import task1, task2_study

    for task in (task1.TASK, task2_study.TASK):
        sw = sweeps.Sweep(sweeps.SweepSpec(samples=2, duration=9.0), Params(), chunk=2, devices=jax.devices()[:1],
                          task=task)
        assert set(viewer.FIELDS) | set(causes.FIELDS) <= set(sw.trace_fields), task.name


def test_a_study_is_made_again_sample_for_sample_and_its_folder_is_never_the_output(tmp_path, capsys):
    # a grid's samples come in its axes' order (itertools.product), which the record keeps; a
    # task2 study's worst slide is its push's; a sensitivities study's rows are its forward-mode
    # program's, so its primal re-run is compared but not required to match. Nothing is compiled.
    from aerobull_jax import sweeps
    from aerobull_jax.sweeps import rerun
    from aerobull_jax.tasks import task2_study

    grid = sweeps.SweepSpec(ranges={"mu": (0.2, 0.8), "com_offset_x": (-0.01, 0.01)}, grid={"mu": 3, "com_offset_x": 2},
                            duration=13.0)
    cdir, sw = _fake_study(str(tmp_path / "grid"), finished=(0, 1, 2), spec=grid)
    st = rerun.load(str(tmp_path / "grid"))
    for k in ("mu", "com_offset_x"):
        np.testing.assert_array_equal(st.sweep.values(np.arange(6))[k], sw.values(np.arange(6))[k])
    assert st.sweep.values([1])["com_offset_x"][0] == 0.01 and st.match_required and not st.notes
    # the same axes in the other order are another study (their samples' order differs)
    other = sweeps.SweepSpec(ranges=grid.ranges, grid={"com_offset_x": 2, "mu": 3}, duration=13.0)
    assert other.fingerprint() != grid.fingerprint()
    # --out inside the study's folder is refused, with --force too
    for out in (tmp_path / "grid", tmp_path / "grid" / "v"):
        assert cli.main(["view", str(tmp_path / "grid"), "--sample", "1", "--out", str(out), "--force"]) == 2
        assert "is inside the study's folder" in capsys.readouterr().err
    t2 = sweeps.SweepSpec(ranges={"m_tool": (0.02, 0.2)}, samples=4, duration=9.0)
    _fake_study(str(tmp_path / "t2"), spec=t2, task=task2_study.TASK)
    st2 = rerun.load(str(tmp_path / "t2"))
    st2.rows["slide_push_mm"][:] = [0.5, 2.0, np.nan, np.nan]
    assert rerun.pick(st2, worst="slide")[0] == 1
    with pytest.raises(ValueError, match="a task2 study has no such column"):
        rerun.pick(st2, worst="over_displacement")
    st2.rows["flipped"][:] = [False, True, False, False]
    assert rerun.pick(st2, worst="flipped")[0] == 1
    sens = sweeps.SweepSpec(table={"mu": [0.4, 0.6], "sensor_noise": [0.0, 0.0]}, duration=13.0)
    _fake_study(str(tmp_path / "sens"), spec=sens, sensitivities=True)
    st3 = rerun.load(str(tmp_path / "sens"))
    assert not st3.match_required and not st3.sweep.forward and "forward-mode program" in st3.notes[0]
