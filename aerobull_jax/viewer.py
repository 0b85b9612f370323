"""A trace as a Rerun recording (``aerobull view``): the vehicle in 3D beside its signals, on one clock.

The recording holds, per vehicle of the trace (Task 2's two scenarios side by side, 1 m apart
along y):

- the MJCF's geoms, logged once (static) under the body that carries them, at their local pose;
- each body's pose relative to its parent at every trace sample, from the recorded ``qpos``
  through ``mj_kinematics`` (so the plate's translation along x_B is ``l`` plus its rest offset);
- arrows for the wall's force on the tip and on the end effector and for each rotor's thrust
  along its axis, ``FORCE_SCALE`` m per N;
- the signals: alpha, l, d, the tip's normal force, its slide, the rotors' electrical power, the
  phase, and the failure's cause as a text event where the run failed.

Entity paths: ``world/<vehicle>/<body>/<child body>...`` (MuJoCo's tree), ``.../geoms/<geom>``,
``world/<vehicle>/forces/{tip,ee,rotors}``, ``signals/<vehicle>/<name>`` and
``events/<vehicle>``. The timeline is ``t`` (the trace's time, s). Rerun (``rerun-sdk``) is an
optional extra: ``pip install 'aerobull-jax[view]'``.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

#: m of arrow per N of force
FORCE_SCALE = 0.02
#: m between the vehicles of a trace with two (Task 2's scenarios), along y
SIDE_BY_SIDE = 1.0
#: the trace fields a view reads, and each one's shape after its samples ("any": (n,) or (n, k);
#: "nq", "nu": the model's qpos and actuator widths)
SHAPES = {"t": (), "qpos": "nq", "alpha": (), "l": (), "d": (), "f_n": (), "f_tip_w": (3,), "f_ee_w": (3,),
          "act_force": "nu", "phase": (), "slide": "any", "flipped": (), "nonfinite": (), "slipped": (),
          "contact_lost": ()}
FIELDS = tuple(SHAPES)
FLAGS = ("flipped", "nonfinite", "slipped", "contact_lost")
#: s, the largest time a trace may hold
T_MAX_S = 1e5
INSTALL = "aerobull view needs Rerun: pip install 'aerobull-jax[view]' (from a checkout: pip install '.[view]')"


def rerun():
    """The ``rerun`` module, or a one-line ``ValueError`` that says how to install it."""
    try:
        import rerun as rr
    except ImportError:
        raise ValueError(INSTALL) from None
    return rr


def rerun_binary() -> str:
    """The Rerun viewer's executable (``rerun_cli``'s, or ``RERUN_CLI_PATH``): run directly, so
    that stopping it stops the viewer (``python -m rerun`` leaves it running as a child)."""
    path = os.environ.get("RERUN_CLI_PATH")
    if not path:
        try:
            import rerun_cli
        except ImportError:
            raise ValueError(INSTALL) from None
        path = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    if not os.access(path, os.X_OK):
        raise ValueError(f"Rerun's viewer is not at {path}: reinstall with pip install 'aerobull-jax[view]'")
    return path


def _arrays(path: str) -> tuple:
    """(arrays, meta or None) of an npz trace; a one-line ``ValueError`` whatever is wrong with it
    (``identify.trace_io``'s reader, which Task 2's meta-less trace passes too)."""
    from aerobull_jax.identify.trace_io import _read

    return _read(path, need_meta=False)


def load(path: str, nq: int, nu: int) -> tuple:
    """(task, {vehicle: trace}) of a trace file that the tool wrote: task1, probe (one vehicle,
    ``vehicle``) or task2 (``a_*``/``b_*`` fields: scenarios ``a`` and ``b``). Every field of
    ``FIELDS`` must be there, numeric, finite where it is a pose, and as long as ``t``."""
    arrays, meta = _arrays(path)
    if meta is None and arrays and all(k[:2] in ("a_", "b_") for k in arrays):
        task = "task2"
        runs = {s: {k[2:]: v for k, v in arrays.items() if k.startswith(s + "_")} for s in ("a", "b")}
    else:
        task = str((meta or {}).get("task", "trace"))
        runs = {"vehicle": arrays}
    for name, tr in runs.items():
        where = f"{path}" + (f" (scenario {name})" if task == "task2" else "")
        missing = [f for f in FIELDS if f not in tr]
        if missing:
            raise ValueError(f"{where} lacks the fields {', '.join(missing)}: not a trace of task1, task2 or probe")
        t = tr["t"]
        if t.ndim != 1 or len(t) < 1 or not np.issubdtype(t.dtype, np.floating):
            raise ValueError(f"{where}: its t must be a 1-D float array of at least one sample, got {t.dtype} {t.shape}")
        n = len(t)
        widths = {"nq": (nq,), "nu": (nu,)}
        for f, tail in SHAPES.items():
            a = tr[f]
            tail = widths.get(tail, tail)
            kind = "true/false" if f in FLAGS else "real numbers"
            ok_type = a.dtype == bool if f in FLAGS else (np.issubdtype(a.dtype, np.floating)
                                                          or np.issubdtype(a.dtype, np.integer))
            shape_ok = a.shape[:1] == (n,) and (a.shape[1:] == tail if tail != "any" else a.ndim in (1, 2))
            if not ok_type or not shape_ok:
                want = f"({n}{''.join(f', {k}' for k in tail)})" if tail != "any" else f"({n},) or ({n}, phases)"
                raise ValueError(f"{where}: its {f} must be {kind} of shape {want}, got {a.dtype} {a.shape}")
            if f not in FLAGS and not np.all(np.isfinite(a)):
                raise ValueError(f"{where}: its {f} holds NaN or inf (a trace keeps its last good state)")
        if not (np.all(np.diff(t) > 0) and abs(t[0]) <= T_MAX_S and abs(t[-1]) <= T_MAX_S):
            raise ValueError(f"{where}: its t must increase and stay within +-{T_MAX_S:g} s")
        phase = tr["phase"]
        if np.any(phase != np.round(phase)) or np.any(phase < 0) or np.any(phase > 16):
            raise ValueError(f"{where}: its phase must be whole numbers from 0 (a task's phases)")
    return task, runs


def _entity_paths(m: mujoco.MjModel, root: str) -> list:
    """Each body's entity path, its parents' names before its own (body 0 is ``root``)."""
    paths = [root]
    for b in range(1, m.nbody):
        paths.append(f"{paths[m.body_parentid[b]]}/{m.body(b).name or f'body{b}'}")
    return paths


def _geom_archetype(rr, m: mujoco.MjModel, g: int):
    """The Rerun primitive of geom ``g`` at its own origin, or None for a type it has none of."""
    kind, size = int(m.geom_type[g]), m.geom_size[g]
    rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
    color = [int(round(255 * c)) for c in rgba]
    T = mujoco.mjtGeom
    if kind == T.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if kind == T.mjGEOM_PLANE:  # MuJoCo's plane: half sizes in x and y (0: infinite, drawn 5 m)
        hx, hy = (s if s > 0 else 5.0 for s in size[:2])
        return rr.Boxes3D(half_sizes=[[hx, hy, 1e-3]], colors=[color], fill_mode="solid")
    if kind == T.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode="solid")
    if kind == T.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if kind == T.mjGEOM_CAPSULE:  # Rerun's capsule runs from its origin along +z
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                             colors=[color])
    if kind == T.mjGEOM_CYLINDER:  # centred, along z, like MuJoCo's
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid")
    return None


def _log_geoms(rr, rec, m: mujoco.MjModel, paths: list) -> list:
    """Every geom, static, at its local pose under its body; returns the entity paths logged."""
    out = []
    for g in range(m.ngeom):
        arch = _geom_archetype(rr, m, g)
        if arch is None:
            continue
        path = f"{paths[m.geom_bodyid[g]]}/geoms/{m.geom(g).name or f'geom{g}'}"
        w, x, y, z = m.geom_quat[g]
        rec.log(path, rr.Transform3D(translation=m.geom_pos[g], quaternion=rr.Quaternion(xyzw=[x, y, z, w])),
                static=True)
        rec.log(path, arch, static=True)
        out.append(path)
    return out


def _poses(m: mujoco.MjModel, qpos: np.ndarray) -> dict:
    """Per sample: each body's pose relative to its parent, and the sites' world poses."""
    d = mujoco.MjData(m)
    n = len(qpos)
    rel_p, rel_q = np.zeros((n, m.nbody, 3)), np.zeros((n, m.nbody, 4))
    site_p, site_R = np.zeros((n, m.nsite, 3)), np.zeros((n, m.nsite, 3, 3))
    inv, q = np.zeros(4), np.zeros(4)
    for i in range(n):
        d.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        for b in range(1, m.nbody):
            p = m.body_parentid[b]
            rel_p[i, b] = d.xmat[p].reshape(3, 3).T @ (d.xpos[b] - d.xpos[p])
            mujoco.mju_negQuat(inv, d.xquat[p])
            mujoco.mju_mulQuat(q, inv, d.xquat[b])
            rel_q[i, b] = q
        site_p[i], site_R[i] = d.site_xpos, d.site_xmat.reshape(-1, 3, 3)
    return {"rel_p": rel_p, "rel_q": rel_q, "site_p": site_p, "site_R": site_R}


def _signals(tr: dict, rotor_thrust) -> dict:
    """(name -> (values, unit)) of the signals of one trace."""
    from aerobull_jax import energy

    slide = np.asarray(tr["slide"], np.float64)
    slide = slide.sum(axis=1) if slide.ndim == 2 else slide
    # the rotors' actual thrust (the engine's actuator force, after their lag), as the energy tally reads it
    power = np.asarray(energy.rotor_power(energy.PowerModel(), np.asarray(rotor_thrust, np.float32))).sum(axis=-1)
    return {"alpha_deg": (np.degrees(tr["alpha"]), "deg"), "l_m": (tr["l"], "m"), "d_m": (tr["d"], "m"),
            "f_n_N": (tr["f_n"], "N"), "slide_mm": (1e3 * slide, "mm"), "power_W": (power, "W"),
            "phase": (tr["phase"], "-")}


def _failure(tr: dict, params) -> tuple:
    """(cause, phase, time) of the run's failure, or None (``sim.causes``)."""
    from aerobull_jax.sim import causes

    f = causes.failure({k: np.asarray(tr[k]) for k in causes.FIELDS}, params.l_max)
    code = int(f["fail_cause"])
    return None if code == 0 else (causes.CAUSES[code], int(f["fail_phase"]), float(f["fail_time_s"]))


def record(path: str, runs: dict, m: mujoco.MjModel, params, phase_names=(), name: str = "aerobull") -> dict:
    """Write the recording of ``runs`` ({vehicle: trace}) to ``path`` (an .rrd); returns what it
    holds: its entity paths by kind, and per vehicle its samples and failure."""
    from aerobull_jax import model

    rr = rerun()
    rec = rr.RecordingStream(name)
    rec.save(path)
    act_rotor = list(model.index(m).act_rotor)
    rotor_sites = [int(m.actuator_trnid[a, 0]) for a in act_rotor]
    tip, ee = m.site("tip").id, m.site("ee").id
    logged = {"bodies": [], "geoms": [], "forces": [], "signals": [], "events": []}
    summary = {}
    for k, (vehicle, tr) in enumerate(runs.items()):
        root = f"world/{vehicle}"
        rec.log(root, rr.Transform3D(translation=[0.0, SIDE_BY_SIDE * k, 0.0]), static=True)
        paths = _entity_paths(m, root)
        logged["geoms"] += _log_geoms(rr, rec, m, paths)
        t = np.asarray(tr["t"], np.float64)
        times = [rr.TimeColumn("t", duration=t)]
        thrust = np.asarray(tr["act_force"], np.float64)[:, act_rotor]  # N, each rotor's, after its lag
        pose = _poses(m, np.asarray(tr["qpos"], np.float64))
        for b in range(1, m.nbody):
            q = pose["rel_q"][:, b]
            rec.send_columns(paths[b], indexes=times, columns=rr.Transform3D.columns(
                translation=pose["rel_p"][:, b], quaternion=q[:, [1, 2, 3, 0]]))
            logged["bodies"].append(paths[b])
        forces = {"tip": (pose["site_p"][:, [tip]], np.asarray(tr["f_tip_w"])[:, None]),
                  "ee": (pose["site_p"][:, [ee]], np.asarray(tr["f_ee_w"])[:, None]),
                  "rotors": (pose["site_p"][:, rotor_sites],
                             pose["site_R"][:, rotor_sites][..., 2] * thrust[:, :, None])}
        for fname, (origin, force) in forces.items():
            n_arrows = origin.shape[1]
            cols = rr.Arrows3D.columns(origins=origin.reshape(-1, 3), vectors=FORCE_SCALE * force.reshape(-1, 3))
            rec.send_columns(f"{root}/forces/{fname}", indexes=times,
                             columns=cols.partition(lengths=[n_arrows] * len(t)))
            logged["forces"].append(f"{root}/forces/{fname}")
        for sname, (values, unit) in _signals(tr, thrust).items():
            spath = f"signals/{vehicle}/{sname}"
            rec.log(spath, rr.SeriesLines(names=[f"{sname} [{unit}]"] if unit != "-" else [sname]), static=True)
            rec.send_columns(spath, indexes=times, columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))
            logged["signals"].append(spath)
        phase = np.asarray(tr["phase"]).astype(int)
        events = f"events/{vehicle}"
        for i in np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]]):
            rec.set_time("t", duration=float(t[i]))
            label = phase_names[phase[i]] if 0 <= phase[i] < len(phase_names) else f"phase {phase[i]}"
            rec.log(events, rr.TextLog(f"phase: {label}", level="INFO"))
        fail = _failure(tr, params)
        if fail is not None:
            cause, ph, when = fail
            rec.set_time("t", duration=when)
            where = phase_names[ph] if 0 <= ph < len(phase_names) else f"phase {ph}"
            rec.log(events, rr.TextLog(f"failed: {cause}, in {where}, at t = {when:g} s", level="ERROR"))
        logged["events"].append(events)
        summary[vehicle] = {"samples": int(len(t)), "t_end_s": float(t[-1]),
                            "failure": None if fail is None else {"cause": fail[0], "phase": fail[1],
                                                                  "time_s": fail[2]}}
    rec.flush()
    rec.disconnect()
    return {"entities": logged, "vehicles": summary, "force_scale_m_per_N": FORCE_SCALE}
