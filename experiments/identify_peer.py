"""``aerobull identify`` side by side with MuJoCo's own toolbox, ``mujoco.sysid``, on the same traces.

The traces are ``identify_validation.py``'s: vehicles with hidden parameters flying the
probe on the MuJoCo C engine, sensor noise in the loop and in the log. Both fit the same
parameters to the logged position, attitude, plate and tilt (ours to the thrust commands too), in one process,
vehicle by vehicle, alternating:

- **ours**: the closed loop re-run on MJX and, on a probe, open-loop windows of the roll axis;
  forward-mode Jacobians, the Newey-West interval
  (``aerobull_jax.identify``);
- **the peer**: ``mujoco.sysid.optimize`` (``mujoco.minimize``'s Levenberg-Marquardt with
  finite-difference Jacobians over C rollouts) and ``mujoco.sysid.calculate_intervals``.
  The peer replays recorded controls open loop (``mujoco.rollout``); it cannot run our
  controller. A hovering vehicle replayed open loop drifts off in a fraction of a second, so
  its set-up here is the one its ``SystemTrajectory.split`` is for: windows of ``--windows``
  ticks, each restarted from the logged state (position,
  attitude, their rates, tilt and plate), with the rotors' lag state rebuilt from the
  logged commands through the candidate time constant. The thrust commands are its input,
  not a fitted channel (ours fits them too), held over each tick: the log holds one command a
  tick, where the two-rate stack's attitude loop changed them every physics step.

The peer is given its best: its window is swept (``--windows``, from 10 ticks up to where
the open-loop replay drifts off, which its residual shows), and so are its controls: each
tick's first command, or the tick-mean one that our windows hold (``--mean-windows``); each
parameter is compared with the peer at the setting where that parameter's median error is least. Friction is
left out of the peer's fit (nothing touches the wall: it would only cost it a rollout per
Jacobian); ours reports it as not identifiable.

    python experiments/identify_peer.py [--vehicles 20] [--windows 10,20,40,80,120,160] [--mean-windows 20,40,80,120]

Writes experiments/results/identify_peer.{md,json}. Needs ``pip install 'mujoco[sysid]'``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

NAMES = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "mu", "motor_tau")
#: what the peer fits: friction has no effect on a free flight's open-loop replay
PEER_NAMES = tuple(k for k in NAMES if k != "mu")
#: the fitted channels and their weights: the documented sensor noise (sensing.SensorNoise)
SIGMA = {"p": 0.002, "rpy": 0.0035, "alpha": 0.0017, "l": 1e-4}


def _rpy_of_quat(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def _quat_of_rpy(r):
    from aerobull_jax.identify.windows import _quat_of_rpy as quat  # the same start as our windows'

    return quat(r)


class Peer:
    """The ``mujoco.sysid`` fit of one probe trace, open-loop windows on the C engine."""

    def __init__(self, window: int = 20, controls: str = "ctrl"):
        import mujoco

        from aerobull_jax import model as model_mod
        from aerobull_jax.params import Params

        self.mujoco, self.model_mod = mujoco, model_mod
        self.p = Params()
        self.window = window
        self.controls = controls  # the trace field it replays: the first command of each tick, or the tick's mean
        built = model_mod.build(self.p, wall_contacts=False)
        self.idx = built.idx
        self.qpos0 = model_mod.stowed_qpos(built, self.p)
        self.m0 = built.mj_model

    def _model(self, theta: dict):
        from aerobull_jax import identify

        return self.model_mod.build_spec(self.p, identify.variant_of(theta, self.p), wall_contacts=False).compile()

    def fit(self, trace: dict) -> dict:
        import mujoco.rollout
        from mujoco import sysid

        from aerobull_jax import identify

        mj, idx, p, W = self.mujoco, self.idx, self.p, self.window
        n = len(trace["t"])
        ctrl = np.asarray(trace[self.controls], np.float64)
        mp, mr = np.asarray(trace["meas_p"], np.float64), np.asarray(trace["meas_rpy"], np.float64)
        ma, ml = np.asarray(trace["meas_alpha"], np.float64), np.asarray(trace["meas_l"], np.float64)
        mv, mw = np.asarray(trace["meas_v"], np.float64), np.asarray(trace["meas_omega"], np.float64)
        starts = np.arange(1, n - W - 1, W)
        dtk = p.control_dt
        rotors = list(idx.act_rotor)
        spec_state = mj.mjtState.mjSTATE_FULLPHYSICS
        m0 = self.m0
        nstate = mj.mj_stateSize(m0, spec_state)
        datas = [mj.MjData(m0) for _ in range(os.cpu_count() or 1)]
        r0 = idx.qpos_root

        def initial_states(m, tau):
            d = mj.MjData(m)
            # the rotors' lag state: the logged commands through the candidate time constant
            act = np.zeros((n, len(rotors)))
            k = np.exp(-dtk / tau) if tau > 0 else 0.0
            for i in range(1, n):
                u = ctrl[i - 1, rotors]
                act[i] = u + (act[i - 1] - u) * k
            out = np.zeros((len(starts), nstate))
            for j, s in enumerate(starts):
                qpos = self.qpos0.copy()
                qpos[r0:r0 + 3] = mp[s]
                qpos[r0 + 3:r0 + 7] = _quat_of_rpy(mr[s])
                qpos[idx.qpos_tilt], qpos[idx.qpos_plate] = ma[s], ml[s]
                qvel = np.zeros(m.nv)
                qvel[idx.qvel_root:idx.qvel_root + 3] = mv[s]
                qvel[idx.qvel_root + 3:idx.qvel_root + 6] = mw[s]
                qvel[idx.qvel_tilt] = (ma[s + 1] - ma[s - 1]) / (2 * dtk)
                qvel[idx.qvel_plate] = (ml[s + 1] - ml[s - 1]) / (2 * dtk)
                d.qpos[:], d.qvel[:] = qpos, qvel
                d.act[:] = 0.0
                d.act[[m.actuator_actadr[a] for a in rotors]] = act[s]
                mj.mj_forward(m, d)
                mj.mj_getState(m, d, out[j], spec_state)
            return out

        controls = np.stack([np.repeat(ctrl[s:s + W], p.substeps, axis=0) for s in starts])
        target = np.concatenate([np.stack([mp[s + 1:s + W + 1] for s in starts]) / SIGMA["p"],
                                 np.stack([mr[s + 1:s + W + 1] for s in starts]) / SIGMA["rpy"],
                                 np.stack([ma[s + 1:s + W + 1] for s in starts])[..., None] / SIGMA["alpha"],
                                 np.stack([ml[s + 1:s + W + 1] for s in starts])[..., None] / SIGMA["l"]], axis=-1)
        qadr = 1  # the state vector: time, then qpos

        calls = [0]  # C rollouts of every window, the finite differences' included

        def residual_one(x):
            calls[0] += 1
            theta = dict(zip(PEER_NAMES, x.tolist()))
            m = self._model(theta)
            st, _ = mujoco.rollout.rollout(m, datas, initial_states(m, theta["motor_tau"]), controls)
            st = st[:, p.substeps - 1::p.substeps]  # the state at the end of each tick
            q = st[..., qadr:qadr + m.nq]
            pred = np.concatenate([q[..., r0:r0 + 3] / SIGMA["p"], _rpy_of_quat(q[..., r0 + 3:r0 + 7]) / SIGMA["rpy"],
                                   q[..., idx.qpos_tilt:idx.qpos_tilt + 1] / SIGMA["alpha"],
                                   q[..., idx.qpos_plate:idx.qpos_plate + 1] / SIGMA["l"]], axis=-1)
            return (pred - target).ravel()

        def residual_fn(x, params):
            x = np.asarray(x)
            if x.ndim == 1:
                return [residual_one(x)], None, None
            return [np.stack([residual_one(x[:, i]) for i in range(x.shape[1])], axis=1)], None, None

        pd = sysid.ParameterDict({k: sysid.Parameter(k, identify.UNKNOWNS[k].nominal, identify.UNKNOWNS[k].lo,
                                                     identify.UNKNOWNS[k].hi) for k in PEER_NAMES})
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # mujoco.minimize prints every iteration
            opt, res = sysid.optimize(pd, residual_fn, optimizer="mujoco", verbose=False, max_iters=100,
                                      x_scale=np.array([identify.UNKNOWNS[k].scale for k in PEER_NAMES]))
        x = opt.as_vector()
        r = residual_one(x)
        _, half = sysid.calculate_intervals([r], np.asarray(res.jac))
        wall = time.perf_counter() - t0
        return {"estimates": dict(zip(PEER_NAMES, x.tolist())),
                "half_width_95": dict(zip(PEER_NAMES, np.asarray(half).tolist())),
                "residual_rms": float(np.sqrt(np.mean(r * r))), "windows": int(len(starts)), "rollouts": calls[0],
                "wall_s": wall}


def _row_stats(rows, k, est_of, ok_of, half_of) -> dict:
    """Parameter ``k``'s entry over ``rows``: identified count, median |error|, 95% coverage."""
    err, cov = [], []
    for r in rows:
        if not ok_of(r):
            continue
        e = abs(est_of(r) - r["truth"][k])
        err.append(e)
        cov.append(e <= half_of(r))
    return {"identified": len(err), "median_abs_error": float(np.median(err)) if err else None,
            "coverage_95": float(np.mean(cov)) if cov else None,
            "coverage_n": len(cov)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=20)
    ap.add_argument("--windows", default="10,20,40,80,120,160",
                    help="the peer's open-loop window lengths to sweep, ticks (default 10,20,40,80,120,160)")
    ap.add_argument("--mean-windows", default="20,40,80,120",
                    help="window lengths (ticks) at which the peer also replays the tick-mean controls (ctrl_mean, "
                    "what our windows hold) instead of each tick's first command (default 20,40,80,120; '' for none)")
    ap.add_argument("--traces", default="/tmp/aerobull_identify_traces")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    ap.add_argument("--dump", default=None, help="a folder for each vehicle's final Jacobian and residual (ours), "
                    "for offline checks of the interval")
    a = ap.parse_args(argv)
    try:
        windows = sorted({int(w) for w in a.windows.split(",")})
        mean_windows = sorted({int(w) for w in a.mean_windows.split(",") if w.strip()})
    except ValueError:
        print(f"error: --windows and --mean-windows must be whole tick counts separated by commas, got "
              f"{a.windows!r} and {a.mean_windows!r}", file=sys.stderr)
        return 2
    if not windows or windows[0] < 2 or (mean_windows and mean_windows[0] < 2) or a.vehicles < 1:
        print("error: --windows needs lengths of at least 2 ticks, and --vehicles at least 1", file=sys.stderr)
        return 2

    from aerobull_jax import identify

    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, here)
    import identify_validation as val

    val_json = os.path.join(a.out, "identify_validation.json")
    seed = json.load(open(val_json))["seed"] if os.path.exists(val_json) else 2026
    truths = val.draw(a.vehicles, seed)
    paths = [os.path.join(a.traces, f"vehicle_{i:02d}.npz") for i in range(a.vehicles)]
    missing = [q for q in paths if not os.path.exists(q)]
    if missing:
        print(f"error: {len(missing)} traces missing; run experiments/identify_validation.py first", file=sys.stderr)
        return 2
    # the peer's settings: (window, controls), keyed "W" (each tick's first command) or "W mean"
    configs = {**{str(w): (w, "ctrl") for w in windows}, **{f"{w} mean": (w, "ctrl_mean") for w in mean_windows}}
    peers = {c: Peer(*wc) for c, wc in configs.items()}
    ours_idf = None
    rows = []
    for i, (path, truth) in enumerate(zip(paths, truths)):
        trace, meta = identify.load_trace(path)
        t0 = time.perf_counter()
        if ours_idf is None:
            ours_idf = identify.Identifier(meta, NAMES)
            if a.dump:
                os.makedirs(a.dump, exist_ok=True)
                run, last = ours_idf.fitter.run_many, []
                ours_idf.fitter.run_many = lambda *x, **k: (lambda o: (last.append(o[0]), o)[1])(run(*x, **k))
        o = ours_idf.identify(trace)
        ours_s = time.perf_counter() - t0
        if a.dump:
            np.savez(os.path.join(a.dump, f"vehicle_{i:02d}.npz"), J=last[-1][2], r=last[-1][1],
                     scale=ours_idf.scale, mask=np.array([o.identifiable[k] for k in NAMES]))
        row = {"vehicle": i, "truth": truth, "ours": {"estimates": o.estimates, "std_errors": o.std_errors,
                                                      "identifiable": o.identifiable, "wall_s": ours_s,
                                                      "compile_s": o.compile_s, "lm_steps": o.steps},
               "peer": {}}
        for c in configs:  # alternating with ours, vehicle by vehicle: the same machine load
            row["peer"][c] = peers[c].fit(trace)
        rows.append(row)
        print(f"vehicle {i + 1}/{a.vehicles}: ours {ours_s:.1f} s, peer " + ", ".join(
            f"{c} {row['peer'][c]['wall_s']:.1f} s" for c in configs), file=sys.stderr, flush=True)

    # ours again, all the vehicles in one batch (``Identifier.identify_many``: one evaluation of the
    # batched program per LM step of all of them), after its own compile
    t0 = time.perf_counter()
    many = ours_idf.identify_many([identify.load_trace(q)[0] for q in paths])
    batch_compile_s = many[0].compile_s
    batch_s = time.perf_counter() - t0 - batch_compile_s
    # the same estimates as one by one, to float32 round-off of the batched program
    batch_diff = max(abs(m.estimates[k] - r["ours"]["estimates"][k]) / r["ours"]["std_errors"][k]
                     for m, r in zip(many, rows) for k in NAMES if m.identifiable[k] and r["ours"]["identifiable"][k])

    def peer_ok(k, c):
        # the same rule as ours: identified when the 95% half-width is below the parameter's scale
        return lambda r: np.isfinite(r["peer"][c]["half_width_95"][k]) and \
            r["peer"][c]["half_width_95"][k] < identify.UNKNOWNS[k].scale

    ours_t, peer_t, best = {}, {}, {}
    for k in NAMES:
        ours_t[k] = _row_stats(rows, k, lambda r: r["ours"]["estimates"][k], lambda r: r["ours"]["identifiable"][k],
                               lambda r: identify.Z95 * r["ours"]["std_errors"][k])
        if k not in PEER_NAMES:
            continue
        peer_t[k] = {c: _row_stats(rows, k, lambda r: r["peer"][c]["estimates"][k], peer_ok(k, c),
                                   lambda r: r["peer"][c]["half_width_95"][k]) for c in configs}
        done = [c for c in configs if peer_t[k][c]["median_abs_error"] is not None]
        if done:
            c = min(done, key=lambda c: peer_t[k][c]["median_abs_error"])
            best[k] = {"window": configs[c][0], "controls": configs[c][1], "setting": c, **peer_t[k][c]}
    ours_s = [r["ours"]["wall_s"] for r in rows]
    timing = {"ours_first_s": ours_s[0], "ours_median_s": float(np.median(ours_s[1:] or ours_s)),
              "ours_batch_compile_s": batch_compile_s, "ours_batch_s": batch_s,
              "ours_batch_per_vehicle_s": batch_s / len(rows),
              "ours_batch_max_diff_in_std_errors": batch_diff,
              "ours_total_s": float(np.sum(ours_s)),
              "peer_median_s": {c: float(np.median([r["peer"][c]["wall_s"] for r in rows])) for c in configs},
              "peer_total_s": {c: float(np.sum([r["peer"][c]["wall_s"] for r in rows])) for c in configs},
              "peer_residual_rms_median": {c: float(np.median([r["peer"][c]["residual_rms"] for r in rows]))
                                           for c in configs}}
    summary = {"vehicles": a.vehicles, "seed": seed, "windows": windows, "mean_windows": mean_windows,
               "ours": ours_t, "peer": peer_t,
               "peer_best": best, "timing": timing, "rows": rows}
    val.write_json(a.out, "identify_peer", summary)
    units = {k: identify.UNKNOWNS[k].unit for k in NAMES}
    g = lambda x, u: "-" if x is None else f"{x:.3g} {u}"  # noqa: E731
    pct = lambda x: "-" if x is None else f"{100 * x:.0f}%"  # noqa: E731
    n = a.vehicles
    lines = [f"# identify against mujoco.sysid at its best setting, on {n} C-engine probe traces (one run)", "",
             "Ours: the closed loop re-run on MJX and open-loop windows of the roll axis (120 ticks, the tick-mean "
             "controls), forward-mode Jacobians, Newey-West intervals. The peer: "
             "`mujoco.sysid.optimize` (LM, finite differences over C rollouts) on open-loop windows restarted "
             "from the logged state, `calculate_intervals`; its window swept, and its controls: each tick's first "
             "command (\"W\") or the tick's mean (\"W mean\"). A parameter counts as identified "
             f"when its 95% half-width is below its scale, for both. Errors are medians over the vehicles where "
             f"it was identified (of {n}); coverage is how often the 95% interval holds the truth.", "",
             "The peer's sweep (median |error| / 95% coverage; the residual row: the median RMS of the peer's "
             "residual at its estimate, in units of the sensor noise, 1 being a replay that stays on the data):", "",
             "| parameter | " + " | ".join(f"{c} ticks" if " " not in c else c.replace(" ", " ticks, ")
                                           for c in configs) + " |",
             "|---|" + "---|" * len(configs)]
    for k in PEER_NAMES:
        lines.append(f"| {k} | " + " | ".join(
            f"{g(peer_t[k][c]['median_abs_error'], units[k])} / {pct(peer_t[k][c]['coverage_95'])}"
            for c in configs) + " |")
    lines.append("| residual RMS | " + " | ".join(f"{timing['peer_residual_rms_median'][c]:.2f}"
                                                 for c in configs) + " |")
    lines.append("| time per vehicle | " + " | ".join(f"{timing['peer_median_s'][c]:.1f} s" for c in configs)
                 + " |")
    lines += ["", "Ours against the peer's best setting for each parameter (the one of its least median error):",
              "", "| parameter | median \\|error\\| ours | peer's best (setting) | 95% coverage ours | peer at that "
              "setting | ours at or below the peer's best |", "|---|---|---|---|---|---|"]
    for k in NAMES:
        o = ours_t[k]
        if k not in best:
            lines.append(f"| {k} | {g(o['median_abs_error'], units[k])} (identified on {o['identified']} of {n}) | "
                         "- (not fitted: no wall) | " f"{pct(o['coverage_95'])} | - | - |")
            continue
        b = best[k]
        holds = "-" if o["median_abs_error"] is None else ("yes" if o["median_abs_error"] <= b["median_abs_error"]
                                                             else "no")
        setting = f"{b['window']} ticks" + (", mean" if b["controls"] == "ctrl_mean" else "")
        lines.append(f"| {k} | {g(o['median_abs_error'], units[k])} | {g(b['median_abs_error'], units[k])} "
                     f"({setting}) | {pct(o['coverage_95'])} | {pct(b['coverage_95'])} | {holds} |")
    lines += ["", f"Wall time on this machine's 2-core CPU, in the same process, vehicle by vehicle: ours "
              f"{timing['ours_first_s']:.0f} s for the first vehicle (the compile), then {timing['ours_median_s']:.1f} s "
              f"per vehicle (median), one at a time; all {n} in one batch (`Identifier.identify_many`, after its "
              f"compile of {batch_compile_s:.0f} s) {batch_s:.0f} s, **{timing['ours_batch_per_vehicle_s']:.1f} s per "
              f"vehicle** (its estimates within {batch_diff:.2g} standard errors of the one-at-a-time ones); the peer "
              + ", ".join(f"{timing['peer_median_s'][c]:.1f} s at {c.replace(' ', ' ticks, ') if ' ' in c else c + ' ticks'}"
                          for c in configs)
              + " per vehicle (median)."]
    val.write_md(a.out, "identify_peer", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.expose_cpu_cores()  # a JAX device per core, and XLA's fast compile, before JAX starts: as the CLI
    devices.fast_cpu_compile()
    sys.exit(main())
