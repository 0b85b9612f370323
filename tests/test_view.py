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
