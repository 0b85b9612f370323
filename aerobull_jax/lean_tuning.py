"""Gradient tuning of the lean's gains (issue 25, part 4): the energy posture's closed loop on MJX,
differentiated in forward mode, over a training batch of the Monte Carlo's vehicles and walls, with
optax's Adam.

The gains (``GAINS``, ``Task1Config`` fields and ``axes`` rows, kept positive by tuning their logs):
- ``probe_k_lower`` (sd): the lower bound of mu the posture trusts is the probe's estimate less this
  many of its standard deviations. Less leans harder: more saving, more creep, and a bound over the
  wall's mu more often;
- ``probe_unload`` (in probe rates): how fast the capacity falls to the posture's once the probe has
  called the slip. Faster stops the probe's slip sooner, with a harder kick to the attitude loop.

The objective of a sample (dimensionless, ``objective``): its window power over ``p_ref``, the statics
power of the same push with the plate at home (the power ratio alone is 1 less the saving against
l = 0), plus the failure penalty:
- ``TRAVEL_WEIGHT`` per mm of the tip's travel past ``TRAVEL_MAX_MM`` (the slide the issue allows);
- ``ASK_WEIGHT`` per unit of the share of the wall's friction the lean asks (margin x the probe's lower
  bound / the wall's true mu, which the tuner knows and the vehicle does not) past ``ASK_MAX``: a lean
  that asks the wall for all it has slips in the hold, on another vehicle if not on this one;
- both softplus (widths ``TRAVEL_SOFT_MM``, ``ASK_SOFT``), so that their derivatives are defined
  everywhere;
- ``FAIL`` in place of all of it for a flight that flipped, lost the wall or went non-finite, or whose
  power or travel is not finite (a constant: no gradient, and its NaN kept out of the mean by ``where``).

What the gradient sees: the probe's CUSUM alarm and the position watch's latch are hard thresholds.
A gain's tangent moves what follows them (the capacity flown, the unload's transient, the creep the
load drives, the power), not the control tick at which they fire. ``LeanTuner.check`` compares the
gradient with central differences of the same batch objective, so that a reader sees how much that
leaves out.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp
import numpy as np
import optax

from aerobull_jax import axes, sweeps
from aerobull_jax.jobs.energy_mc import TRAVEL_MAX_MM  # noqa: F401 (mm, the travel the issue allows)
from aerobull_jax.params import Params

#: the tuned gains, in this order (``Task1Config`` fields and ``axes`` rows, whose bounds hold them)
GAINS = ("probe_k_lower", "probe_unload")
#: per mm past TRAVEL_MAX_MM, in units of P_REF: a millimetre over costs as much as 5% of the power
TRAVEL_WEIGHT = 0.05
#: mm, the softplus's width
TRAVEL_SOFT_MM = 0.25
#: the share of the wall's friction (mu N) the lean may ask before the penalty, its weight per unit of
#: that share (asking all of it costs as much as 10% of the power) and the softplus's width
ASK_MAX, ASK_WEIGHT, ASK_SOFT = 0.95, 2.0, 0.02
#: the objective of a failed flight: more than any flight that does not fail scores here (its power
#: is under 1.2 P_REF, the seed's posture's ratio is 1.45, and travel past 12 mm the watch prevents)
FAIL = 3.0


def _energy():
    from aerobull_jax.tasks import energy_posture

    return energy_posture


def p_ref(params: Params = Params()) -> float:
    """W, the statics power of the study's push with the plate at home (``posture.postures``' l = 0)."""
    from aerobull_jax import posture

    return float(posture.postures(params, _energy().PUSH_N)["l_0"].power)


def asked_share(m: dict, margin, mu):
    """The share of the wall's friction the lean asks: margin x the probe's lower bound (``m["mu_lower"]``)
    over the wall's true ``mu``; 0 where the probe did not finish (no lean)."""
    xp = jp if isinstance(m["power_W"], jax.Array) else np
    low = m["mu_lower"]
    return xp.where(xp.isfinite(low), margin * xp.where(xp.isfinite(low), low, 0.0) / mu, 0.0)


def objective(m: dict, pref: float, margin, mu):
    """Per flight (jnp or NumPy arrays of the energy task's metrics ``m``, its ``margin`` and the wall's
    ``mu``): the power over ``pref`` plus the travel's and the ask's penalties, or ``FAIL`` where the
    flight failed (module docstring)."""
    xp = jp if isinstance(m["power_W"], jax.Array) else np
    failed = (m["flipped"] | m["contact_lost"] | m["nonfinite"] | ~xp.isfinite(m["power_W"])
              | ~xp.isfinite(m["travel_mm"]))
    softplus = lambda x, w: xp.logaddexp(x / w, 0.0) * w  # noqa: E731 (NaN-safe far on either side)
    j = (m["power_W"] / pref + TRAVEL_WEIGHT * softplus(m["travel_mm"] - TRAVEL_MAX_MM, TRAVEL_SOFT_MM)
         + ASK_WEIGHT * softplus(asked_share(m, margin, mu) - ASK_MAX, ASK_SOFT))
    # forward mode: the tangent of where() is the chosen branch's, so a failed flight's NaN stays out
    return xp.where(failed, FAIL, j)


def theta_bounds():
    """(lo, hi) of the log-gains: the ``axes`` rows' bounds (each row's least value is positive)."""
    return (np.log([axes.AXES[g].lo for g in GAINS]), np.log([axes.AXES[g].hi for g in GAINS]))


def theta_of(gains: dict):
    """log-gains (``GAINS``' order) from a dict of gains within their ``axes`` rows' bounds."""
    vals = [float(gains[k]) for k in GAINS]
    for k, v in zip(GAINS, vals):
        row = axes.AXES[k]
        if not (math.isfinite(v) and row.lo <= v <= row.hi):
            raise ValueError(f"the lean's gain {k} must be within [{row.lo:g}, {row.hi:g}] {row.unit}, got {v:g}")
    return jp.log(jp.asarray(vals, dtype=float))


def gains_of(theta) -> dict:
    """Gains from log-gains, held to their rows' bounds (exp(log(0.5)) is under 0.5 in floating point)."""
    k = np.exp(np.asarray(theta, dtype=np.float64))
    return {g: float(np.clip(v, axes.AXES[g].lo, axes.AXES[g].hi)) for g, v in zip(GAINS, k)}


def with_gains(pp, theta):
    """Policy parameters of a batch with every sample's lean gains at exp(theta)."""
    cfg = pp.cfg
    n = cfg.margin.shape[0]
    k = jp.exp(jp.asarray(theta))
    return pp.replace(cfg=dataclasses.replace(cfg, **{g: jp.broadcast_to(k[i], (n,)).astype(cfg.margin.dtype)
                                                      for i, g in enumerate(GAINS)}))


class LeanTuner:
    """The objective over one batch of flights, its forward-mode gradient, and the optax loop.

    ``spec`` is the training batch (an ``energy`` task spec: its ``probe_rate`` and ``margin`` rows as
    the study's; the gains it sets are overridden). One gradient program (``jax.jacfwd`` along the two
    log-gains, the contact solver's implicit derivative) and one plain program (the sweep's, for the
    objective alone: central differences and held-out samples) are compiled, once each. A batch that does
    not divide over the devices is padded with its last flight, which the mean leaves out."""

    def __init__(self, spec: sweeps.SweepSpec, params: Params = Params(), sample_hz: float = 10.0):
        task = _energy().TASK
        self.spec, self.params = spec, params
        self.pref = p_ref(params)
        self.sweep = sweeps.Sweep(spec, params, chunk=spec.n, sample_hz=sample_hz, solver_grad="implicit", task=task)
        self.plain = sweeps.Sweep(spec, params, chunk=spec.n, sample_hz=sample_hz, task=task,
                                  devices=self.sweep.devices)
        self.chunk = self.plain.chunk  # the samples a call flies: spec.n, padded to a whole share a device
        self.args = self.sweep.inputs(self._padded(np.arange(spec.n)))
        sw, pref, tip = self.sweep, self.pref, self.sweep.base.idx.tip_pair
        real = jp.arange(self.chunk) < spec.n  # the padding rides along, out of the mean

        def per_flight(mx, pp, d0, env):
            trace, (_, last, _) = sw.rollout(mx, params, pp, d0, task.state0(), env)
            m = {**task.metrics(trace, params), **task.final(last, params)}
            return objective(m, pref, pp.cfg.margin, mx.pair_friction[tip, 0]), m

        def loss(theta, mx, pp, d0, env):
            j, m = jax.vmap(per_flight, in_axes=(sw.mx_axes, 0, 0, 0))(mx, with_gains(pp, theta), d0, env)
            value = jp.sum(jp.where(real, j, 0.0)) / spec.n
            return value, (value, m)

        self._grad = jax.jit(jax.jacfwd(loss, has_aux=True))
        #: s, the gradient program's first call (its compile and one evaluation)
        self.first_call_s = None

    def _padded(self, idx):
        idx = np.asarray(idx)
        return np.concatenate([idx, np.repeat(idx[-1:], self.chunk - len(idx))])

    def value_and_grad(self, theta) -> tuple:
        """(loss, gradient (2,) in log-gain, the batch's metrics as NumPy, (spec.n,) each)."""
        import time

        theta = jp.asarray(theta, dtype=float)
        t0 = time.perf_counter()
        g, (value, m) = jax.tree.map(np.asarray, self._grad(theta, *self.args))
        if self.first_call_s is None:
            self.first_call_s = time.perf_counter() - t0
        return float(value), g, {k: v[:self.spec.n] for k, v in m.items()}

    def run_spec(self, spec: sweeps.SweepSpec, gains: dict) -> dict:
        """The energy task's metrics (NumPy, (spec.n,), in the spec's order) and ``objective`` of every
        flight of ``spec`` at ``gains``, on the plain program in chunks of its size (no compile of its own)."""
        sw, theta = self.plain.like(spec), theta_of(gains)
        parts = []
        for i in range(0, spec.n, self.chunk):
            idx = np.arange(i, min(i + self.chunk, spec.n))
            full = self._padded(idx)
            mx, pp, d0, env = sw.inputs(full)
            out = self.plain.call((mx, self.plain._shard(with_gains(pp, theta), 0), d0, env))
            out = {k: np.asarray(v)[:len(idx)] for k, v in out.items() if k != "trace"}
            v = sw.values(idx)
            out["objective"] = objective(out, self.pref, v["margin"], v["mu"])
            parts.append(out)
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def loss(self, gains: dict) -> float:
        return float(np.mean(self.run_spec(self.spec, gains)["objective"]))

    def check(self, gains: dict, hs=(0.05, 0.1)) -> dict:
        """The gradient at ``gains`` against central differences of the batch objective (the plain
        program's), ``h`` apart in log-gain for each h of ``hs``, per gain."""
        theta = np.asarray(theta_of(gains))
        _, g, _ = self.value_and_grad(theta)
        lo, hi = theta_bounds()
        out = {}
        for i, name in enumerate(GAINS):
            fds = {}
            for h in hs:
                step = np.zeros_like(theta)
                step[i] = h
                a, b = np.clip(theta + step, lo, hi), np.clip(theta - step, lo, hi)
                fds[f"{h:g}"] = (self.loss(gains_of(a)) - self.loss(gains_of(b))) / float(a[i] - b[i])
            out[name] = {"forward": float(g[i]), "central_difference": fds}
        return out

    def fit(self, gains: dict, steps: int, lr: float = 0.1, clip: float = 1.0, progress=None) -> list:
        """Adam on the log-gains from ``gains``, ``steps`` steps, each step held to the ``axes`` rows'
        bounds: the history, one record per evaluation (its gains, loss, gradient, and the batch's
        median power and travel, the leans taken back, the lower bounds over the wall's mu, the largest
        share of the wall's friction asked, and the failures)."""
        opt = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))
        theta = jp.asarray(theta_of(gains))
        lo, hi = (jp.asarray(b, theta.dtype) for b in theta_bounds())
        state = opt.init(theta)
        v = self.sweep.values(np.arange(self.spec.n))
        history = []
        for k in range(steps + 1):
            value, g, m = self.value_and_grad(theta)
            share = asked_share(m, v["margin"], v["mu"])
            history.append({"step": k, "gains": gains_of(theta), "loss": value, "grad": [float(x) for x in g],
                            "power_W_median": _median(m["power_W"]), "travel_mm_median": _median(m["travel_mm"]),
                            "travel_within_max": int(np.sum(m["travel_mm"] <= TRAVEL_MAX_MM)),
                            "unloaded": int(np.sum(m["lean_unloaded"])),
                            "lower_over_mu": int(np.sum(np.isfinite(m["mu_lower"]) & (m["mu_lower"] >= v["mu"]))),
                            "asked_share_max": float(np.max(share)),
                            "failed": int(np.sum(m["flipped"] | m["contact_lost"] | m["nonfinite"]))})
            if progress is not None:
                progress(history[-1])
            if k == steps or not (np.isfinite(value) and np.all(np.isfinite(g))):
                break
            updates, state = opt.update(jp.asarray(g), state, theta)
            theta = jp.clip(optax.apply_updates(theta, updates), lo, hi)
        return history


def best(history: list) -> dict:
    """The record of the least finite loss (the first one if none is finite)."""
    finite = [r for r in history if np.isfinite(r["loss"])]
    return min(finite, key=lambda r: r["loss"]) if finite else history[0]


def _median(x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")
