"""``Identifier``: the two-pass fit of a trace, its uncertainty and identifiability."""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jp
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim
from aerobull_jax.identify import windows
from aerobull_jax.identify.fit import MAX_STEPS, SOLVERS, TOLS, Fitter
from aerobull_jax.identify.model_map import DEFAULT_UNKNOWNS, UNKNOWNS, ModelMap
from aerobull_jax.identify.replay import REPLAYS, params_of
from aerobull_jax.identify.stats import Z95, sandwich
from aerobull_jax.identify.trace_io import CHANNELS, measured


@dataclasses.dataclass
class Identification:
    names: tuple
    estimates: dict  # name -> value, or None where not identifiable
    std_errors: dict  # name -> std error (HAC), or None
    laplace_std_errors: dict  # name -> std error of the plain Gauss-Newton covariance, or None
    identifiable: dict  # name -> bool
    why: dict  # name -> a short reason
    residual_rms: dict  # channel group -> RMS of the final residual, in its unit
    singular_values: list  # of the scaled Jacobian (each column times its scale)
    weak_directions: list  # [{name: weight}] of the right singular vectors below 1e-3 of the largest
    covariance: list  # HAC covariance of the identifiable parameters, in ``cov_names`` order
    cov_names: list
    bandwidth: int
    steps: list  # LM steps per pass
    converged: list  # per pass: whether the LM met its tolerance within MAX_STEPS
    rerun_slide_m: float  # the re-run's tip slide along the wall at the estimate
    clipped: list  # the parameters whose first-pass estimate was past a bound (pass 2 restarted at it)
    fitted: np.ndarray  # (N, C) simulated channels at the estimate
    meas: np.ndarray  # (N, C)
    t: np.ndarray
    compile_s: float
    run_s: float
    #: the open-loop windows of the roll axis: their length (ticks), count and samples fitted, or why none
    windows: dict = dataclasses.field(default_factory=dict)

    def summary(self) -> dict:
        return {"estimates": self.estimates, "std_errors": self.std_errors,
                "laplace_std_errors": self.laplace_std_errors, "identifiable": self.identifiable,
                "why": self.why, "residual_rms": self.residual_rms, "singular_values": self.singular_values,
                "weak_directions": self.weak_directions, "covariance": self.covariance,
                "covariance_names": self.cov_names, "hac_bandwidth_samples": self.bandwidth,
                "lm_steps": self.steps, "lm_converged": self.converged, "rerun_slide_m": self.rerun_slide_m,
                "clipped_after_pass_1": self.clipped,
                "compile_s": self.compile_s, "run_s": self.run_s, "windows": self.windows,
                "units": {k: UNKNOWNS[k].unit for k in self.names},
                "interval_95": {k: (None if self.std_errors[k] is None else
                                    [self.estimates[k] - Z95 * self.std_errors[k],
                                     self.estimates[k] + Z95 * self.std_errors[k]]) for k in self.names}}


def check_names(names) -> tuple:
    names = tuple(names)
    if not names:
        raise ValueError("--params needs at least one parameter")
    bad = [k for k in names if k not in UNKNOWNS]
    if bad:
        raise ValueError(f"unknown parameter {bad[0]!r} for --params (known: {', '.join(UNKNOWNS)})")
    if len(set(names)) != len(names):
        raise ValueError("--params names a parameter twice")
    return names


class Identifier:
    """Identify ``names`` from traces of one task and shape; the compiled fit is reused."""

    def __init__(self, meta: dict, names=DEFAULT_UNKNOWNS, windows: bool = True):
        """``windows=False`` fits the closed loop alone, also on a probe (the ablation of
        ``experiments/identify_bias.py``)."""
        self.names = check_names(names)
        self.meta = meta
        self.params = params_of(meta)
        if self.params.is_ideal and "motor_tau" in self.names:
            self.names = tuple(k for k in self.names if k != "motor_tau")
        self.replay = REPLAYS[meta["task"]].replay(self.params, meta)
        if not windows and self.replay.window_ticks:
            self.replay = dataclasses.replace(self.replay, window_ticks=0, no_windows="turned off (windows=False)")
        self.nominal = {k: UNKNOWNS[k].nominal for k in self.names}
        self.scale = np.array([UNKNOWNS[k].scale for k in self.names])
        self.walls = self.replay.built.idx.tip_pair >= 0
        mmap, base, tans = ModelMap.build(self.params, self.names, self.nominal, self.walls)
        self._map0 = (base, tans)
        active = tuple(j for j in range(len(self.names)) if any(np.any(np.asarray(t[j]) != 0) for t in tans))
        self.fitter = Fitter(self.replay, self.params, self.names, mmap, active or None)
        self._win = int(self.replay.window_ticks > 0)  # the windows' roll: one more residual channel
        self._rest = model_mod.stowed_qpos(self.replay.built, self.params)

    def _window_record(self, n):
        rp = self.replay
        if not self._win:
            return {"ticks": 0, "why_none": rp.no_windows}
        return {"ticks": rp.window_ticks, "count": len(windows.starts(n, rp.window_ticks)),
                "samples": int(windows.covered(n, rp.window_ticks).sum()), "axis": "roll"}

    def _windows(self, trace):
        if not self._win:
            return None
        return windows.windows_of(trace, self.replay.built, self._rest, self.params.control_dt,
                                  self.replay.window_ticks)

    def _args(self, center, mask, meas, sigma, w, win=None):
        if center == self.nominal:
            base, tans = self._map0
        else:
            m, base, tans = ModelMap.build(self.params, self.names, center, self.walls)
            if m.varying != self.fitter.mmap.varying:
                raise RuntimeError("the model's varying fields changed between passes")
        f = lambda a: jp.asarray(a, dtype=float)  # noqa: E731
        return (base, tans, f(self.scale), f(mask), f(meas), f(sigma), f(w), win)

    def identify(self, trace: dict) -> Identification:
        return self.identify_many([trace])[0]

    def identify_many(self, traces) -> list:
        """``identify`` of several traces flown as this Identifier's ``meta`` says (the same task, config,
        stack and sensor delays: only the vehicles differ), at once: each LM step evaluates
        them all in one batched program (compiled once per batch size). Each result's ``run_s``
        is the batch's time over its size, its ``compile_s`` the batch's compile (0 if cached)."""
        t0 = time.perf_counter()
        b = len(traces)
        if b < 1:
            raise ValueError("identify_many needs at least one trace")
        compiled_before = b in self.fitter.compile_s
        n = self.replay.n_samples
        for i, trace in enumerate(traces):
            if len(trace["t"]) != n:
                of = "" if b == 1 else f" {i}"
                raise ValueError(f"the trace{of} has {len(trace['t'])} samples, its task's replay {n}")
        meas = [measured(trace) for trace in traces]
        w = np.ones((n, 1))
        w[0] = 0.0  # the first sample is the start state, not a measurement of the model
        sigma = [np.concatenate([np.full(k, s) for _, _, k, s, _ in CHANNELS] + [[windows.ROLL_SIGMA]] * self._win)] * b
        wins = [self._windows(trace) for trace in traces]
        p = len(self.names)
        mask = [np.ones(p)] * b
        center = [dict(self.nominal)] * b
        steps, converged = [[] for _ in range(b)], [[] for _ in range(b)]
        clipped = [[] for _ in range(b)]
        for pss in range(2):
            args = [self._args(center[i], mask[i], meas[i], sigma[i], w, wins[i]) for i in range(b)]
            # the first pass fits the closed loop alone (the windows' residual left at 0): from the nominal,
            # 15 mm of CoM off, a window's roll is far from linear in the parameters (it took one of 4 trial
            # vehicles 9 LM steps, not 3); the second adds the windows, at the roll sensor's noise
            outs = self.fitter.run_many([jp.zeros(p)] * b, args, max_steps=MAX_STEPS[pss], tol=TOLS[pss],
                                          kind=SOLVERS[pss], windows_on=pss > 0)
            for i, (z, r, J, k, conv, slide) in enumerate(outs):
                steps[i].append(int(k))
                converged[i].append(conv)
                theta = np.array([center[i][q] for q in self.names]) + np.asarray(z, np.float64) * self.scale * mask[i]
                center[i] = dict(zip(self.names, theta.tolist()))
                if pss == 0:
                    # the second pass's model map is built where a model exists: a weak direction (friction
                    # where the tip sticks) can step past its bound, where the map's difference is one-sided
                    # to nothing and the map's varying fields would change
                    clipped[i] = [q for q, v in center[i].items() if not UNKNOWNS[q].lo <= v <= UNKNOWNS[q].hi]
                    center[i] = {q: float(np.clip(v, UNKNOWNS[q].lo, UNKNOWNS[q].hi)) for q, v in center[i].items()}
                    # the physical residual of each channel: its RMS is the next pass's weight
                    c = len(sigma[i]) - self._win  # the closed loop's channels (the windows' are 0 in this pass)
                    phys = (np.asarray(r, np.float64).reshape(n, -1)[:, :c] * sigma[i][:c])[1:]
                    rms = np.concatenate([np.sqrt(np.mean(phys ** 2, axis=0)), [windows.ROLL_SIGMA] * self._win])
                    free, _ = self._assess(np.asarray(J, np.float64), np.asarray(r, np.float64), mask[i], n)
                    mask[i] = free.astype(float)
                    sigma[i] = np.maximum(rms, 1e-3 * sigma[i])
        compile_s = 0.0 if compiled_before else float(self.fitter.compile_s[b])
        run_s = (time.perf_counter() - t0 - compile_s) / b
        return [self._result(np.array([center[i][q] for q in self.names]), outs[i], mask[i], sigma[i], meas[i], w,
                             steps[i], converged[i], traces[i], compile_s, run_s, clipped[i]) for i in range(b)]

    def _result(self, theta, out, mask, sigma, meas, w, steps, converged, trace, compile_s, run_s, clipped=()):
        """The Identification of one trace from its second pass's output."""
        z, r, J, _, _, slide = out
        n = self.replay.n_samples
        phys = (np.asarray(r, np.float64).reshape(n, -1) * sigma)[1:]
        free, info = self._assess(np.asarray(J, np.float64), np.asarray(r, np.float64), mask, n)
        cov, lap, K, idx = info["cov"], info["laplace"], info["bandwidth"], info["free_idx"]
        est, se, lse, ok, why = {}, {}, {}, {}, {}
        for j, q in enumerate(self.names):
            u = UNKNOWNS[q]
            if j in idx:
                a = idx.index(j)
                s, ls = math.sqrt(max(cov[a, a], 0.0)), math.sqrt(max(lap[a, a], 0.0))
            else:
                s = ls = math.inf
            # friction acts on a contact only at the Coulomb limit: where the re-run's tip never slides,
            # MuJoCo's soft cone still gives its force a weak dependence on mu, which is the
            # contact model's regularization, not friction, and is not reported
            sticks = q == "mu" and slide < sim.Health().slip_slide
            good = bool(free[j]) and Z95 * s < u.scale and not sticks
            ok[q] = good
            est[q] = float(theta[j]) if good else None
            se[q] = float(s) if good else None
            lse[q] = float(ls) if good else None
            if not info["moves"][j]:
                if q != "mu":
                    cause = "it does not act here"
                elif not self.walls:
                    cause = "nothing touches the wall"
                else:  # the elliptic cone's force at a sticking contact does not depend on mu at all
                    cause = (f"the re-run's tip sticks, {1e3 * slide:.1f} mm of slide at the estimate, and a sticking "
                             "contact's force does not depend on friction")
                why[q] = f"the trace does not depend on it (its Jacobian column is zero: {cause})"
            elif sticks:
                why[q] = (f"the re-run's tip never slides ({1e3 * slide:.1f} mm at the estimate): a sticking "
                          "contact's force does not depend on friction (MuJoCo's soft cone gives it a weak "
                          "dependence, the contact model's regularization, which is fitted but not reported)")
            elif not good:
                why[q] = (f"its 95% interval (+-{Z95 * s:.3g} {u.unit}) is wider than its scale "
                          f"({u.scale:g} {u.unit})")
            else:
                why[q] = f"95% interval +-{Z95 * s:.3g} {u.unit}"
            if q in clipped:
                why[q] += f" (the first pass stepped past its bounds [{u.lo:g}, {u.hi:g}] {u.unit}; the second began at the bound)"
        # the scaled Jacobian's spectrum (each column times its scale: comparable columns)
        sv, vt = info["svd"]
        weak = [{q: float(v) for q, v in zip(self.names, vt[i]) if abs(v) > 0.05}
                for i in range(len(sv)) if sv[i] < 1e-3 * sv[0]]
        c_loop = meas.shape[1]  # the closed loop's channels; the windows' roll, if any, after them
        fitted = meas - (np.asarray(r, np.float64).reshape(n, -1) / np.maximum(w, 1e-30) * sigma)[:, :c_loop]
        fitted[0] = np.nan
        groups, c = {}, 0
        for m, _, k, _, unit in CHANNELS:
            groups[f"{m} [{unit}]"] = float(np.sqrt(np.mean(phys[:, c:c + k] ** 2)))
            c += k
        if self._win:
            live = windows.covered(n, self.replay.window_ticks)[1:]
            groups["window roll [rad]"] = float(np.sqrt(np.mean(phys[live, c] ** 2)))
        cov_names = [self.names[j] for j in idx if ok[self.names[j]]]
        keep = [a for a, j in enumerate(idx) if ok[self.names[j]]]
        return Identification(
            names=self.names, estimates=est, std_errors=se, laplace_std_errors=lse, identifiable=ok, why=why,
            residual_rms=groups, singular_values=[float(x) for x in sv], weak_directions=weak,
            covariance=cov[np.ix_(keep, keep)].tolist(), cov_names=cov_names, bandwidth=int(K), steps=steps,
            converged=converged, rerun_slide_m=slide, clipped=list(clipped),
            fitted=fitted, meas=meas, t=np.asarray(trace["t"]), compile_s=compile_s, run_s=run_s,
            windows=self._window_record(n))

    def _assess(self, J, r, mask, n_t):
        """Which parameters the trace moves, and the covariance of those it moves."""
        norms = np.linalg.norm(J, axis=0)
        moves = norms > 1e-6 * max(norms.max(), 1e-30)
        free = moves & (mask > 0)
        idx = [j for j in range(len(self.names)) if free[j]]
        cov = np.zeros((0, 0))
        lap = np.zeros((0, 0))
        K = 0
        if idx:
            # J is d r / d z, z = theta / scale: back to physical units
            Jp = J[:, idx] / self.scale[idx]
            cov, lap, K = sandwich(Jp, r, n_t)
        sv = np.linalg.svd(J, compute_uv=True, full_matrices=False)
        return free, {"cov": cov, "laplace": lap, "bandwidth": K, "free_idx": idx, "moves": moves,
                      "svd": (sv[1], sv[2])}
