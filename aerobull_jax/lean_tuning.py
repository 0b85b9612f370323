"""Gradient tuning of the lean's gains (issue 25, part 4): the energy posture's closed loop on MJX,
differentiated in forward mode, over a training batch of the Monte Carlo's vehicles and walls, with
optax's Adam.

The gains (``GAINS``, ``Task1Config`` fields and ``axes`` rows, kept positive by tuning their logs):
- ``probe_k_lower`` (sd): the lower bound of mu the posture trusts is the probe's estimate less this
  many of its standard deviations. Less leans harder: more saving, more creep, and a bound over the
  wall's mu more often;
- ``probe_unload`` (in probe rates): how fast the capacity falls to the posture's once the probe has
  called the slip. Faster stops the probe's slip sooner, with a harder kick to the attitude loop.

The objective of a sample (dimensionless, ``objective``): its window power over ``P_REF``, the statics
power of the same push with the plate at home (so 1 less it is about the saving against l = 0), plus
the failure penalty: ``TRAVEL_WEIGHT`` per mm of the tip's travel past ``TRAVEL_MAX_MM`` (the slide
the issue allows; a softplus of width ``TRAVEL_SOFT_MM``, so that its derivative is defined
everywhere), and ``FAIL`` in place of all of it for a flight that flipped, lost the wall or went
non-finite (a constant: no gradient, and its NaN kept out of the mean by ``where``).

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

from aerobull_jax import sweeps
from aerobull_jax.params import Params

#: the tuned gains, in this order (``Task1Config`` fields and ``axes`` rows)
GAINS = ("probe_k_lower", "probe_unload")
#: mm, the travel the issue allows (``jobs.energy_mc.TRAVEL_MAX_MM``)
TRAVEL_MAX_MM = 2.0
#: per mm past TRAVEL_MAX_MM, in units of P_REF: a millimetre over costs as much as 5% of the power
TRAVEL_WEIGHT = 0.05
#: mm, the softplus's width
TRAVEL_SOFT_MM = 0.25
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


def objective(m: dict, pref: float):
    """Per flight (jnp or NumPy arrays of the energy task's metrics ``m``): the power over ``pref``
    plus the travel's penalty, or ``FAIL`` where the flight failed (module docstring)."""
    xp = jp if isinstance(m["power_W"], jax.Array) else np
    failed = m["flipped"] | m["contact_lost"] | m["nonfinite"] | ~xp.isfinite(m["power_W"])
    over = (m["travel_mm"] - TRAVEL_MAX_MM) / TRAVEL_SOFT_MM
    soft = xp.logaddexp(over, 0.0) * TRAVEL_SOFT_MM  # softplus, NaN-safe far on either side
    j = m["power_W"] / pref + TRAVEL_WEIGHT * soft
    # forward mode: the tangent of where() is the chosen branch's, so a failed flight's NaN stays out
    return xp.where(failed, FAIL, j)


def theta_of(gains: dict):
    """log-gains (``GAINS``' order) from a dict of positive, finite gains."""
    vals = [float(gains[k]) for k in GAINS]
    if not all(v > 0 and math.isfinite(v) for v in vals):
        raise ValueError(f"the lean's gains must be positive and finite, got {dict(zip(GAINS, vals))}")
    return jp.log(jp.asarray(vals, dtype=float))


def gains_of(theta) -> dict:
    return {k: float(v) for k, v in zip(GAINS, np.exp(np.asarray(theta, dtype=np.float64)))}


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
    objective alone: central differences and held-out samples) are compiled, once each."""

    def __init__(self, spec: sweeps.SweepSpec, params: Params = Params(), sample_hz: float = 10.0):
        task = _energy().TASK
        self.spec, self.params = spec, params
        self.pref = p_ref(params)
        self.sweep = sweeps.Sweep(spec, params, chunk=spec.n, sample_hz=sample_hz, solver_grad="implicit", task=task)
        self.plain = sweeps.Sweep(spec, params, chunk=spec.n, sample_hz=sample_hz, task=task,
                                  devices=self.sweep.devices)
        self.args = self.sweep.inputs(np.arange(spec.n))
        sw, pref = self.sweep, self.pref

        def per_flight(mx, pp, d0, env):
            trace, (_, last, _) = sw.rollout(mx, params, pp, d0, task.state0(), env)
            return {**task.metrics(trace, params), **task.final(last, params)}

        def loss(theta, mx, pp, d0, env):
            m = jax.vmap(per_flight, in_axes=(sw.mx_axes, 0, 0, 0))(mx, with_gains(pp, theta), d0, env)
            j = objective(m, pref)
            return j.mean(), (j.mean(), m)

        self._grad = jax.jit(jax.jacfwd(loss, has_aux=True))
        #: s, the gradient program's first call (its compile and one evaluation)
        self.first_call_s = None

    def value_and_grad(self, theta) -> tuple:
        """(loss, gradient (2,) in log-gain, the batch's metrics as NumPy)."""
        import time

        theta = jp.asarray(theta, dtype=float)
        t0 = time.perf_counter()
        g, (value, m) = jax.tree.map(np.asarray, self._grad(theta, *self.args))
        if self.first_call_s is None:
            self.first_call_s = time.perf_counter() - t0
        return float(value), g, m

    def run_spec(self, spec: sweeps.SweepSpec, gains: dict) -> dict:
        """The energy task's metrics (NumPy, (spec.n,)) and ``objective`` of every flight of ``spec`` at
        ``gains``, on the plain program in chunks of the training batch's size (no compile of its own)."""
        n, sw = self.spec.n, self.plain.like(spec)
        theta = theta_of(gains)
        parts = []
        for i in range(0, spec.n, n):
            idx = np.arange(i, min(i + n, spec.n))
            full = np.concatenate([idx, np.repeat(idx[-1:], n - len(idx))])
            mx, pp, d0, env = sw.inputs(full)
            out = self.plain.call((mx, self.plain._shard(with_gains(pp, theta), 0), d0, env))
            out = {k: np.asarray(v)[:len(idx)] for k, v in out.items() if k != "trace"}
            out["objective"] = objective(out, self.pref)
            parts.append(out)
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def loss(self, gains: dict) -> float:
        return float(np.mean(self.run_spec(self.spec, gains)["objective"]))

    def check(self, gains: dict, h: float = 0.05) -> dict:
        """The gradient at ``gains`` against central differences of the batch objective, ``h`` apart in
        log-gain (the plain program's), per gain."""
        theta = np.asarray(theta_of(gains))
        _, g, _ = self.value_and_grad(theta)
        out = {}
        for i, name in enumerate(GAINS):
            step = np.zeros_like(theta)
            step[i] = h
            fd = (self.loss(gains_of(theta + step)) - self.loss(gains_of(theta - step))) / (2 * h)
            out[name] = {"forward": float(g[i]), "central_difference": float(fd), "h": h}
        return out

    def fit(self, gains: dict, steps: int, lr: float = 0.1, clip: float = 1.0, progress=None) -> list:
        """Adam on the log-gains from ``gains``, ``steps`` steps: the history, one record per evaluation
        (its gains, loss, gradient, and the batch's median power and travel, flips and failures)."""
        opt = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))
        theta = jp.asarray(theta_of(gains))
        state = opt.init(theta)
        history = []
        for k in range(steps + 1):
            value, g, m = self.value_and_grad(theta)
            history.append({"step": k, "gains": gains_of(theta), "loss": value, "grad": [float(x) for x in g],
                            "power_W_median": float(np.nanmedian(m["power_W"])),
                            "travel_mm_median": float(np.median(m["travel_mm"])),
                            "travel_within_max": int(np.sum(m["travel_mm"] <= TRAVEL_MAX_MM)),
                            "unloaded": int(np.sum(m["lean_unloaded"])),
                            "failed": int(np.sum(m["flipped"] | m["contact_lost"] | m["nonfinite"]))})
            if progress is not None:
                progress(history[-1])
            if k == steps or not np.all(np.isfinite(g)):
                break
            updates, state = opt.update(jp.asarray(g), state, theta)
            theta = optax.apply_updates(theta, updates)
        return history
