"""``aerobull identify`` side by side with MuJoCo's own toolbox, ``mujoco.sysid``, on the same traces.

The traces are ``identify_validation.py``'s: vehicles with hidden parameters flying the
probe on the MuJoCo C engine, sensor noise in the loop and in the log. Both fit the same
parameters to the same logged channels (position, attitude, plate, tilt), in one process,
vehicle by vehicle, alternating:

- **ours**: the closed loop re-run on MJX, forward-mode Jacobians, the Newey-West interval
  (``aerobull_jax.identify``);
- **the peer**: ``mujoco.sysid.optimize`` (``mujoco.minimize``'s Levenberg-Marquardt with
  finite-difference Jacobians over C rollouts) and ``mujoco.sysid.calculate_intervals``.
  The peer replays recorded controls open loop (``mujoco.rollout``); it cannot run our
  controller. A hovering vehicle replayed open loop drifts off in a fraction of a second, so
  its best set-up here is the one its ``SystemTrajectory.split`` is for: short windows
  (``--window`` ticks, default 0.2 s), each restarted from the logged state (position,
  attitude, their rates, tilt and plate), with the rotors' lag state rebuilt from the
  logged commands through the candidate time constant. The thrust commands are its input,
  not a fitted channel.

    python experiments/identify_peer.py [--vehicles 20] [--window 20]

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
#: the fitted channels and their weights: the documented sensor noise (sensing.SensorNoise)
SIGMA = {"p": 0.002, "rpy": 0.0035, "alpha": 0.0017, "l": 1e-4}


def _rpy_of_quat(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def _quat_of_rpy(r):
    cr, sr = np.cos(r[..., 0] / 2), np.sin(r[..., 0] / 2)
    cp, sp = np.cos(r[..., 1] / 2), np.sin(r[..., 1] / 2)
    cy, sy = np.cos(r[..., 2] / 2), np.sin(r[..., 2] / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


class Peer:
    """The ``mujoco.sysid`` fit of one probe trace, open-loop windows on the C engine."""

    def __init__(self, window: int = 20):
        import mujoco

        from aerobull_jax import model as model_mod
        from aerobull_jax.params import Params

        self.mujoco, self.model_mod = mujoco, model_mod
        self.p = Params()
        self.window = window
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
        ctrl = np.asarray(trace["ctrl"], np.float64)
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

        def residual_one(x):
            theta = dict(zip(NAMES, x.tolist()))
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
                                                     identify.UNKNOWNS[k].hi) for k in NAMES})
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # mujoco.minimize prints every iteration
            opt, res = sysid.optimize(pd, residual_fn, optimizer="mujoco", verbose=False, max_iters=100,
                                      x_scale=np.array([identify.UNKNOWNS[k].scale for k in NAMES]))
        x = opt.as_vector()
        r = residual_one(x)
        _, half = sysid.calculate_intervals([r], np.asarray(res.jac))
        wall = time.perf_counter() - t0
        return {"estimates": dict(zip(NAMES, x.tolist())), "half_width_95": dict(zip(NAMES, np.asarray(half).tolist())),
                "residual_rms": float(np.sqrt(np.mean(r * r))), "windows": int(len(starts)), "wall_s": wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=20)
    ap.add_argument("--window", type=int, default=20, help="ticks per open-loop window of the peer (default 20)")
    ap.add_argument("--traces", default="/tmp/aerobull_identify_traces")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args(argv)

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
    peer = Peer(a.window)
    ours_idf = None
    rows = []
    for i, (path, truth) in enumerate(zip(paths, truths)):
        trace, meta = identify.load_trace(path)
        t0 = time.perf_counter()
        if ours_idf is None:
            ours_idf = identify.Identifier(meta, NAMES)
        o = ours_idf.identify(trace)
        ours_s = time.perf_counter() - t0
        q = peer.fit(trace)
        rows.append({"vehicle": i, "truth": truth, "ours": {"estimates": o.estimates, "std_errors": o.std_errors,
                                                            "identifiable": o.identifiable, "wall_s": ours_s,
                                                            "compile_s": o.compile_s},
                     "peer": q})
        print(f"vehicle {i + 1}/{a.vehicles}: ours {ours_s:.1f} s, peer {q['wall_s']:.1f} s", file=sys.stderr,
              flush=True)
    table = {}
    for k in NAMES:
        e_o, c_o, e_p, c_p, n_o, n_p = [], [], [], [], 0, 0
        for r in rows:
            t = r["truth"][k]
            if r["ours"]["identifiable"][k]:
                n_o += 1
                e = r["ours"]["estimates"][k] - t
                e_o.append(abs(e))
                c_o.append(abs(e) <= identify.Z95 * r["ours"]["std_errors"][k])
            h = r["peer"]["half_width_95"][k]
            if np.isfinite(h) and h < identify.UNKNOWNS[k].scale:  # the same rule as ours
                n_p += 1
                e = r["peer"]["estimates"][k] - t
                e_p.append(abs(e))
                c_p.append(abs(e) <= h)
        med = lambda v: float(np.median(v)) if v else None  # noqa: E731
        mean = lambda v: float(np.mean(v)) if v else None  # noqa: E731
        table[k] = {"ours_identifiable": n_o, "peer_identifiable": n_p, "ours_median_abs_error": med(e_o),
                    "peer_median_abs_error": med(e_p), "ours_coverage_95": mean(c_o), "peer_coverage_95": mean(c_p)}
    ours_s = [r["ours"]["wall_s"] for r in rows]
    peer_s = [r["peer"]["wall_s"] for r in rows]
    summary = {"vehicles": a.vehicles, "window_ticks": a.window, "table": table, "rows": rows,
               "ours_first_s": ours_s[0], "ours_median_s": float(np.median(ours_s[1:] or ours_s)),
               "ours_total_s": float(np.sum(ours_s)), "peer_median_s": float(np.median(peer_s)),
               "peer_total_s": float(np.sum(peer_s))}
    val.write_json(a.out, "identify_peer", summary)
    units = {k: identify.UNKNOWNS[k].unit for k in NAMES}
    g = lambda x, u: "-" if x is None else f"{x:.3g} {u}"  # noqa: E731
    pct = lambda x: "-" if x is None else f"{100 * x:.0f}%"  # noqa: E731
    lines = [f"# identify against mujoco.sysid on {a.vehicles} C-engine probe traces (one run, alternating)", "",
             f"Ours: the closed loop re-run on MJX, forward-mode Jacobians, Newey-West intervals. The peer: "
             f"`mujoco.sysid.optimize` (LM, finite differences over C rollouts) on open-loop windows of "
             f"{a.window} ticks restarted from the logged state, `calculate_intervals`. A parameter counts as "
             "identified when its 95% half-width is below its scale, for both.", "",
             "| parameter | identified (ours / peer) | median \\|error\\| ours | peer | 95% coverage ours | peer |",
             "|---|---|---|---|---|---|"]
    for k in NAMES:
        r = table[k]
        lines.append(f"| {k} | {r['ours_identifiable']} / {r['peer_identifiable']} | "
                     f"{g(r['ours_median_abs_error'], units[k])} | {g(r['peer_median_abs_error'], units[k])} | "
                     f"{pct(r['ours_coverage_95'])} | {pct(r['peer_coverage_95'])} |")
    lines += ["", f"Wall time on this machine's 2-core CPU, same process: ours {summary['ours_first_s']:.0f} s for the "
              f"first vehicle (the compile), then {summary['ours_median_s']:.0f} s per vehicle (median), "
              f"{summary['ours_total_s']:.0f} s for all {a.vehicles}; the peer {summary['peer_median_s']:.1f} s per "
              f"vehicle (median), {summary['peer_total_s']:.0f} s for all."]
    val.write_md(a.out, "identify_peer", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    sys.exit(main())
