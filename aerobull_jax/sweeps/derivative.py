"""The forward-mode program of a Task 1 chunk: what ``sweep --sensitivities`` and the tuner
(``tuning.Tuner``, forward mode) both run.

Each sample is differentiated along K directions z, named by ``Sweep(forward=...)``:
- a model quantity of ``SENS_PARAMS`` moves the model through its tangent fields
  (``Directions.tangents``: d field / d z, by central differences of ``model_fields``),
  and the start state and the policy state carry its tangent from the first tick;
- a gain of ``GAINS`` moves eq. (5)'s (k_alpha, k_alpha_i) by a factor exp(z)
  (``Directions.log_gains``: d log gain / d z), so its derivative is one in log-gain.
The program depends only on K: a sweep's sensitivities by two model quantities and the
tuner's gradient by the two gains are one compiled program (the suite runs both on it).

It returns the task's metrics, and two differentiated outputs with their (K,) rows:
the smoothed ``task1.SENS_METRICS`` (``smooth``, ``d_smooth``) and the tuning objective's
terms (``objective``, ``d_objective`` of its total; ``objective.Weights()``, friction from
the sample's own model). The contact solver's derivative is the sweep's ``solver_grad``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import axes, model_fields, objective, sim

#: Model quantities a sweep can differentiate its metrics by; the finite-difference step of
#: their model tangents is each row's ``axes`` step.
SENS_PARAMS = ("mu", "com_offset_x", "com_offset_y")
#: The eq. (5) gains, differentiated in log-gain.
GAINS = ("k_alpha", "k_alpha_i")
#: The program's outputs besides the task's metrics.
OUTPUTS = ("smooth", "d_smooth", "objective", "d_objective")


def _task1():
    from aerobull_jax.tasks import task1

    return task1


def check_names(names) -> tuple:
    names = tuple(names)
    bad = [q for q in names if q not in SENS_PARAMS + GAINS]
    if bad or len(set(names)) != len(names):
        raise ValueError(f"forward-mode directions must be distinct names of {', '.join(SENS_PARAMS + GAINS)}, "
                         f"got {', '.join(names)}")
    return names


def sens_columns(names=SENS_PARAMS) -> tuple:
    """The sensitivity columns: d_<metric>_d_<param> (metric unit per parameter unit)."""
    return tuple(f"d_{m}_d_{q}" for m in _task1().SENS_METRICS for q in names if q in SENS_PARAMS)


def smooth_columns() -> tuple:
    return tuple(f"smooth_{m}" for m in _task1().SENS_METRICS)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Directions:
    """The K directions of one chunk: tangents {field: (n, K, *shape)} of every batched model
    field, and log_gains (n, K, 2): d log(k_alpha, k_alpha_i) / d z."""

    tangents: dict
    log_gains: jax.Array


def shift_model(mx, tangents, z):
    """``mx`` with each field ``f`` of ``tangents`` moved by ``z @ tangents[f]`` (a tangent map)."""
    top, stat = {}, {}
    for f, t in tangents.items():
        ref = model_fields.get_field(mx, f)
        val = ref + jp.tensordot(z.astype(t.dtype), t, axes=1).astype(ref.dtype)
        (stat if f.startswith("stat.") else top)[f[5:] if f.startswith("stat.") else f] = val
    out = mx.replace(**top)
    return out.replace(stat=mx.stat.replace(**stat)) if stat else out


def directions(sweep, values: dict, n: int, names: tuple) -> Directions:
    """The directions ``names`` for ``n`` samples of ``sweep`` with quantities ``values``.

    A model quantity's tangents are central differences of ``model_fields`` (exact for the
    linear fields: friction, the CoM position; second-order accurate for the solver's inverse
    weights), one-sided at the ends of its range, where no model exists beyond."""
    from aerobull_jax.sweeps import inputs

    k = len(names)
    base = {f: np.asarray(model_fields.get_field(sweep.base.mjx_model, f)) for f in sweep.fields}
    cols = {f: np.zeros((n, k) + base[f].shape) for f in sweep.fields}
    log_gains = np.zeros((n, k, 2))
    for b, q in enumerate(names):
        if q in GAINS:
            log_gains[:, b, GAINS.index(q)] = 1.0
            continue
        a = axes.AXES[q]
        x = values[q]
        lo, hi = np.maximum(x - a.step, a.lo), np.minimum(x + a.step, a.hi)
        mlo, _ = inputs.model(sweep.base, sweep.params, {**values, q: lo}, n, sweep.ideal)
        mhi, _ = inputs.model(sweep.base, sweep.params, {**values, q: hi}, n, sweep.ideal)
        for f in sweep.fields:
            ga, gb = (np.asarray(model_fields.get_field(m, f), np.float64) for m in (mlo, mhi))
            cols[f][:, b] = (gb - ga) / (hi - lo).reshape((-1,) + (1,) * (ga.ndim - 1))
    return Directions({f: jp.asarray(c, dtype=float) for f, c in cols.items()}, jp.asarray(log_gains, dtype=float))


def make_one(rollout, task, params, tip_pair: int):
    """The per-sample program ``(mx, pp, d0, env, dirs) -> outputs`` (to vmap)."""
    task1 = _task1()
    weights = objective.Weights()

    def one(mx, pp, d0, env, dirs: Directions):
        def f(z):
            m = shift_model(mx, dirs.tangents, z)
            g = jp.exp(z @ dirs.log_gains)
            sd = pp.gains.sd
            pz = pp.replace(gains=pp.gains.with_sd(sd.k_alpha * g[0], sd.k_alpha_i * g[1]))
            trace, _ = rollout(m, params, pz, sim.with_tangent(d0, z), sim.with_tangent(task.state0(), z), env)
            sm = task1.sensitivity_metrics(trace, params)
            terms = objective.objective_terms(trace, params, m.pair_friction[tip_pair, 0], weights)
            y = jp.concatenate([sm, terms["total"][None]])
            return y, (y, terms, task.metrics(trace, params))

        J, (y, terms, metrics) = jax.jacfwd(f, has_aux=True)(jp.zeros(dirs.log_gains.shape[0]))
        n = len(task1.SENS_METRICS)
        return {**metrics, "smooth": y[:n], "d_smooth": J[:n], "objective": terms, "d_objective": J[n]}

    return one


def columns(out: dict, names: tuple) -> dict:
    """The table columns of the program's outputs (NumPy): the smoothed metrics and
    d_<metric>_d_<param> for each model quantity of ``names``."""
    task1 = _task1()
    cols = {c: out["smooth"][:, a] for a, c in enumerate(smooth_columns())}
    for a, m in enumerate(task1.SENS_METRICS):
        for b, q in enumerate(names):
            if q in SENS_PARAMS:
                cols[f"d_{m}_d_{q}"] = out["d_smooth"][:, a, b]
    return cols
