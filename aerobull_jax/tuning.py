"""Gradient-based tuning of the self-displacement gains (k_alpha, k_alpha_i) with optax,
robust over a distribution of wall friction and mass asymmetry. The objective and its
failure penalty are ``aerobull_jax.objective``'s.

Gains are kept positive by optimizing theta = log(k_alpha, k_alpha_i).

Gradients (``mode``), and how they pass the constraint solver (``solver_grad``):
- ``mode="fwd"`` (default): ``jax.jacfwd``, one tangent per gain, through the
  full MJX solver at the MJCF's iterations. It is the forward-mode program of a Task 1
  chunk (``sweeps.derivative``) along the two log-gains: the program that
  ``sweep --sensitivities`` runs along model quantities.
- ``mode="rev"``: ``jax.grad``, each control tick rematerialized to bound the tape.
- ``solver_grad="implicit"`` (default, ``aerobull_jax.implicit``): the solver's
  iterations run on constants and its derivative comes from its optimality
  condition, one Newton step's worth of tangent work per physics step. The
  physics is bit for bit that of ``mjx.step``, in both modes.
- ``solver_grad="unrolled"``: the tangents go through every solver iteration
  (``mjx.step`` as it is). Reverse mode then needs ``opt.iterations == 1``
  (MJX 3.17's solver is a ``while_loop`` otherwise), so it runs one-iteration
  physics; ``physics_change`` reports how much that changes the rollouts.
Reverse mode runs the first ``Task1Config.t_sd_earliest`` seconds (approach and
press, before eq. (5) can act) in a scan of their own with the gains under
``stop_gradient``: the same derivative, with no tape kept there. Forward mode carries
the gains' tangents from the start (they stay zero until eq. (5) acts), because it is the
sensitivities' program, whose model tangents act from the first tick: one program, compiled
once for both, at the price of the zero tangents' run time.
"""

from __future__ import annotations

import copy
import math
import time

import jax
import jax.numpy as jp
import numpy as np
import optax

from aerobull_jax import implicit, sweeps
from aerobull_jax.sweeps import derivative
from aerobull_jax.objective import Weights, failure_penalty, objective_terms  # noqa: F401 (the API)
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1

MODES = ("fwd", "rev")
GAINS = derivative.GAINS


def theta_of(k_alpha: float, k_alpha_i: float):
    """log-gains from gains (m/rad, m/(rad s)); both must be > 0."""
    if not (k_alpha > 0 and k_alpha_i > 0 and math.isfinite(k_alpha) and math.isfinite(k_alpha_i)):
        raise ValueError(f"gains must be positive and finite, got k_alpha={k_alpha}, k_alpha_i={k_alpha_i}")
    return jp.log(jp.asarray([k_alpha, k_alpha_i], dtype=float))


def gains_of(theta) -> dict:
    k = np.exp(np.asarray(theta, dtype=np.float64))
    return {"k_alpha": float(k[0]), "k_alpha_i": float(k[1])}


def _with_gains(pp, theta):
    """Policy parameters of a batch with every sample's eq. (5) gains set to exp(theta)."""
    n = pp.gains.sd.k_alpha.shape[0]
    k = jp.exp(theta)
    return pp.replace(gains=pp.gains.with_sd(jp.broadcast_to(k[0], (n,)), jp.broadcast_to(k[1], (n,))))


class Tuner:
    """The objective over one batch of samples, its gradient, and the optax loop.

    ``spec`` is the training distribution; its gain ranges, if any, are
    overridden by the gains being tuned.
    """

    def __init__(self, spec: sweeps.SweepSpec, params: Params = Params(), weights: Weights = Weights(),
                 mode: str = "fwd", sample_hz: float = 20.0, solver_grad: str = "implicit",
                 ideal: bool = False):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.spec, self.params, self.weights, self.mode = spec, params, weights, mode
        self.sample_hz = sample_hz
        self.solver_grad = solver_grad
        rev = mode == "rev"
        if weights != Weights() and not rev:
            raise ValueError("forward mode differentiates the objective at its default weights (sweeps.derivative)")
        # Only reverse mode through the unrolled solver needs the one-iteration physics.
        self.iterations = 1 if rev and solver_grad == "unrolled" else None
        if rev:
            self.sweep = sweeps.Sweep(spec, params, chunk=spec.n, sample_hz=sample_hz, iterations=self.iterations,
                                      remat=True, solver_grad=solver_grad, frozen_s=task1.Task1Config().t_sd_earliest,
                                      ideal=ideal)
        else:
            self.sweep = sweeps.Sweep(spec, params, chunk=spec.n, sample_hz=sample_hz, solver_grad=solver_grad,
                                      ideal=ideal, forward=sweeps.GAINS)
        # before any compile: derivatives through the unrolled solver are NaN on an elliptic cone
        implicit.check_solver_grad(self.sweep.base.mj_model, solver_grad)
        self.ideal = bool(ideal)
        params = self.sweep.params  # the ideal vehicle's, with ideal=True
        #: the plain program, the sweep's own (``Sweep``: metrics and the metric fields' trace, no
        #: tangents): the objective, the held-out runs and the figure's runs. Every sweep of this
        #: shape (samples per chunk, duration, trace rate) is this one program, compiled once.
        self.plain = sweeps.Sweep(spec, self.params, chunk=spec.n, sample_hz=sample_hz, iterations=self.iterations,
                                  devices=self.sweep.devices, ideal=ideal)
        args = self.sweep.inputs(np.arange(spec.n))
        #: (model, policy parameters, start data, environment) of the training batch
        self.args = args[:4]
        self._dirs = None if rev else args[4]  # the forward program's directions: the two log-gains
        sw, tip = self.sweep, self.sweep.base.idx.tip_pair
        self._tip = tip
        # the objective's terms of each trace the plain program returns (a small program of its own)
        self._terms = jax.jit(jax.vmap(lambda tr, mu: objective_terms(tr, params, mu, weights)))
        self.penalty = failure_penalty(params, weights)
        if rev:
            def per_sample(mx, pp, d0, env):
                trace, _ = sw.rollout(mx, params, pp, d0, task1.Task1State.zero(), env)
                terms = objective_terms(trace, params, mx.pair_friction[tip, 0], weights)
                return terms, task1.metrics_jax(trace, params)

            def loss(theta, mx, pp, d0, env):
                terms, metrics = jax.vmap(per_sample, in_axes=(sw.mx_axes, 0, 0, 0))(mx, _with_gains(pp, theta), d0, env)
                failed = metrics["flipped"] | metrics["nonfinite"]
                # where(), not a product: a failed sample's NaN must not reach the mean or its tangent
                total = jp.where(failed, self.penalty, terms["total"])
                unconverged = metrics["solver_unconverged"] > 0
                total = jp.where(unconverged, jax.lax.stop_gradient(total), total)
                return total.mean(), {"terms": terms, "metrics": metrics}

            self._rev = jax.jit(jax.grad(loss, has_aux=True))

    # the objective and its gradient on the training batch
    def _plain_outputs(self, theta, args):
        """The plain program's outputs (in flight) on ``args`` with every sample's gains at exp(theta)."""
        mx, pp, d0, env = args
        theta = jp.asarray(theta, dtype=float)
        return self.plain.call((mx, self.plain._shard(_with_gains(pp, theta), 0), d0, env))

    def _aux(self, terms: dict, metrics: dict) -> dict:
        """The batch's loss and what the tuner reports of it (NumPy): a failed sample scores the
        penalty; where(), not a product, so that its NaN stays out of the mean."""
        failed = metrics["flipped"] | metrics["nonfinite"]
        total = np.where(failed, self.penalty, terms["total"])
        return {"loss": float(np.mean(total)), "terms": terms, "failed": failed, "ok": ~failed, "metrics": metrics,
                "unconverged": metrics["solver_unconverged"], "active_changes": metrics["solver_active_changes"]}

    def _scored(self, out, mx) -> dict:
        """The objective of the plain program's outputs ``out`` on the model ``mx``: NumPy."""
        mu = np.asarray(mx.pair_friction)[:, self._tip, 0]  # always batched (model_fields.FIELDS)
        terms = jax.tree.map(np.asarray, self._terms(out["trace"], mu))
        out = jax.tree.map(np.asarray, out)
        return {**self._aux(terms, {k: v for k, v in out.items() if k != "trace"}), "trace": out["trace"]}

    def loss(self, theta) -> float:
        return self.evaluate(theta)["loss"]

    def evaluate(self, theta) -> dict:
        return self._scored(self._plain_outputs(theta, self.args), self.args[0])

    def on(self, spec: sweeps.SweepSpec) -> "Tuner":
        """The same objective and gradient, compiled once, over the samples of ``spec``
        instead: as many as the training spec's, as long, varying no other model field."""
        if spec.n != self.spec.n:
            raise ValueError(f"the spec must have the training spec's {self.spec.n} samples, got {spec.n}")
        other = copy.copy(self)
        other.spec, other.args = spec, self.plain.like(spec).inputs(np.arange(spec.n))
        return other

    def run_spec(self, spec: sweeps.SweepSpec, gains: dict) -> tuple:
        """(metrics, traces) of every sample of ``spec`` at ``gains``, with the objective's own
        compiled program: the samples run in chunks of the training batch's size, on its
        devices. ``spec`` must run as long as training; its samples may be any number.
        Returns dicts of (spec.n, ...) NumPy arrays. Held-out evaluation and the before/after
        figure run this way: no compile of their own.
        """
        n = self.spec.n
        sw = self.plain.like(spec)
        theta = theta_of(gains["k_alpha"], gains["k_alpha_i"])
        parts = []
        for i in range(0, spec.n, n):
            idx = np.arange(i, min(i + n, spec.n))
            full = np.concatenate([idx, np.repeat(idx[-1:], n - len(idx))])
            out = jax.tree.map(np.asarray, self._plain_outputs(theta, sw.inputs(full)))
            parts.append(jax.tree.map(lambda x: x[:len(idx)], ({k: v for k, v in out.items() if k != "trace"},
                                                               out["trace"])))
        return jax.tree.map(lambda *a: np.concatenate(a), *parts)

    def _grad_outputs(self, theta):
        """The gradient program's outputs at ``theta`` on the training batch, in flight."""
        theta = jp.asarray(theta, dtype=float)
        if self.mode == "rev":
            return self._rev(theta, *self.args)
        mx, pp, d0, env = self.args
        # placed as the program's other inputs are (a compiled program takes no other placement)
        return self.sweep.call((mx, self.sweep._shard(_with_gains(pp, theta), 0), d0, env, self._dirs))

    def value_and_grad(self, theta):
        """(loss, gradient (2,) in log-gain space, aux dict)."""
        out = jax.tree.map(np.asarray, self._grad_outputs(theta))
        if self.mode == "rev":
            g, aux = out
            aux = self._aux(aux["terms"], aux["metrics"])
            return aux["loss"], np.asarray(g), aux
        aux = self._aux(out["objective"], {k: v for k, v in out.items() if k not in derivative.OUTPUTS})
        # a failed sample and a sample with an unconverged solver step add no gradient (where(): their
        # NaNs stay out)
        dead = aux["failed"] | (aux["unconverged"] > 0)
        g = np.where(dead[:, None], 0.0, out["d_objective"]).mean(axis=0)
        return aux["loss"], np.asarray(g), aux

    def fd_check(self, theta, h: float = 1e-3, grad=None) -> dict:
        """The gradient against central finite differences of the same objective.

        ``h`` is the step in log-gain space (a relative change of the gain).
        ``rel_err`` is ||g - g_fd|| / ||g_fd||; ``rel_err_each`` is each gain's
        |g - g_fd| over the same ||g_fd|| (a gain the objective ignores has
        g_fd = 0, and its own relative error would mean nothing). ``grad``, if
        given, is the gradient already computed at ``theta``.
        """
        theta = np.asarray(theta, dtype=np.float64)
        g = self.value_and_grad(theta)[1] if grad is None else np.asarray(grad)
        g_fd = np.zeros_like(g)
        for i in range(len(theta)):
            e = np.zeros_like(theta)
            e[i] = h
            g_fd[i] = (self.loss(theta + e) - self.loss(theta - e)) / (2 * h)
        if float(np.linalg.norm(g_fd)) == 0.0:
            # both sides zero (the gains cannot act in this run): a 0/0, not a passed check
            return {"grad": g.tolist(), "grad_fd": g_fd.tolist(), "h": h, "rel_err": None, "rel_err_each": None,
                    "no_effect": True}
        den = float(np.linalg.norm(g_fd))
        each = np.abs(g - g_fd) / den
        return {"grad": g.tolist(), "grad_fd": g_fd.tolist(), "h": h, "no_effect": False,
                "rel_err": float(np.linalg.norm(g - g_fd)) / den, "rel_err_each": each.tolist()}

    def optimize(self, theta0, steps: int = 50, lr: float = 0.05, clip: float = 1.0, progress=None,
                 first=None) -> dict:
        """Adam on theta with gradient clipping. Returns the history and the best theta.

        A step whose gradient is not finite is not applied; it is counted in
        ``skipped``. ``progress(step, loss, gains, grad_norm, n_failed)`` is
        called after every step. ``first``, if given, is ``value_and_grad(theta0)``
        already computed (the call that compiled it): the first step uses it.
        """
        opt = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))
        theta = jp.asarray(theta0, dtype=float)
        state = opt.init(theta)
        hist = {"loss": [], "k_alpha": [], "k_alpha_i": [], "grad_norm": [], "failed": [],
                "unconverged_steps": [], "active_set_changes": []}
        best = (math.inf, np.asarray(theta))
        skipped = 0
        for step in range(steps + 1):
            loss, g, aux = first if step == 0 and first is not None else self.value_and_grad(theta)
            gains = gains_of(theta)
            gn = float(np.linalg.norm(g))
            failed = int(aux["failed"].sum())
            for k, v in (("loss", loss), ("k_alpha", gains["k_alpha"]), ("k_alpha_i", gains["k_alpha_i"]),
                         ("grad_norm", gn), ("failed", failed),
                         ("unconverged_steps", int(aux["unconverged"].sum())),
                         ("active_set_changes", int(aux["active_changes"].sum()))):
                hist[k].append(v)
            if math.isfinite(loss) and loss < best[0]:
                best = (loss, np.asarray(theta))
            if progress is not None:
                progress(step, loss, gains, gn, failed)
            if step == steps:
                break  # the last evaluation only scores the final theta
            if not np.all(np.isfinite(g)):
                skipped += 1
                continue
            updates, state = opt.update(jp.asarray(g, dtype=theta.dtype), state, theta)
            theta = optax.apply_updates(theta, updates)
        steps_per_eval = self.spec.n * self.sweep.steps_per_env
        validity = None
        if self.solver_grad == "implicit":
            validity = {"unconverged_steps": hist["unconverged_steps"][-1],
                        "active_set_changes": hist["active_set_changes"][-1], "steps": steps_per_eval,
                        "unconverged_steps_total": int(sum(hist["unconverged_steps"])),
                        "evaluations": len(hist["loss"]),
                        "policy": "a sample with an unconverged step adds no gradient; an active-set "
                                  "change keeps the new set's (one-sided) tangent"}
        return {"history": hist, "theta_best": best[1], "loss_best": best[0],
                "theta_final": np.asarray(theta), "skipped": skipped, "validity": validity}


def time_gradient(tuner: Tuner, theta, repeats: int = 3, warm: bool = True) -> dict:
    """Wall times (s) of one objective evaluation and of one gradient, compiled.

    The two are timed in alternation, ``repeats`` pairs, so that a slow spell of
    a shared machine hits both; ``ratio`` is the median of the pairs' ratios.
    ``warm`` runs each once first (pass False where both have run already).
    """
    theta = jp.asarray(theta, dtype=float)
    f = lambda: tuner._plain_outputs(theta, tuner.args)  # noqa: E731
    g = lambda: tuner._grad_outputs(theta)  # noqa: E731
    if warm:
        jax.block_until_ready(f())
        jax.block_until_ready(g())

    def timed(fn):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        return time.perf_counter() - t0

    pairs = [(timed(f), timed(g)) for _ in range(repeats)]
    fwd_s, grad_s = (float(np.median(x)) for x in zip(*pairs))
    return {"loss_s": fwd_s, "grad_s": grad_s, "ratio": float(np.median([b / a for a, b in pairs]))}


def evaluate(spec: sweeps.SweepSpec, params: Params, gains_list, chunk: int | None = None,
             iterations: int | None = None, sample_hz: float = 20.0, ideal: bool = False) -> list:
    """Task 1 metrics of every sample of ``spec`` at each gain set ({k_alpha, k_alpha_i}).

    One compiled sweep serves every gain set; returns one dict of (n,) arrays per set.
    ``iterations`` overrides the solver's (``physics_change`` uses 1).
    """
    sw = sweeps.Sweep(spec, params, chunk=chunk, iterations=iterations, sample_hz=sample_hz, ideal=ideal)
    chunks = [np.arange(i, min(i + sw.chunk, spec.n)) for i in range(0, spec.n, sw.chunk)]
    out = []
    for g in gains_list:
        theta = theta_of(g["k_alpha"], g["k_alpha_i"])
        parts = [sw.run_chunk(idx, pp_map=lambda pp: _with_gains(pp, theta)) for idx in chunks]
        out.append({k: np.concatenate([p[k] for p in parts]) for k in parts[0]})
    return out


def physics_change(spec: sweeps.SweepSpec, params: Params, gains: dict, ideal: bool = False) -> dict:
    """How much one solver iteration (reverse mode's physics) changes Task 1 at ``gains``.

    Largest absolute differences over the samples of ``spec`` between the MJCF's
    solver iterations and one, for l*, the rise and settle times, alpha in Zone 2 and the
    largest over-displacement; and how many samples change a flag.
    """
    full, = evaluate(spec, params, [gains], ideal=ideal)
    one, = evaluate(spec, params, [gains], iterations=1, ideal=ideal)
    out = {}
    for k in ("l_star_m", "rise_time_s", "settle_time_s", "alpha_zone2_deg", "max_over_displacement_m"):
        d = np.abs(np.asarray(full[k]) - np.asarray(one[k]))
        out[f"max_abs_diff_{k}"] = float(np.nanmax(d)) if np.isfinite(d).any() else None
    out["flag_changes"] = int(sum((np.asarray(full[f]) != np.asarray(one[f])).sum() for f in sweeps.FLAGS))
    return out
