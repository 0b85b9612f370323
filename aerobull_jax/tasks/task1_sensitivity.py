"""Task 1's metrics in a form that is differentiable in the vehicle's parameters
(``sweep --sensitivities``, the tuner's objective); ``task1`` re-exports both names."""

from __future__ import annotations

import jax.numpy as jp

from aerobull_jax.params import Params

#: The metrics whose derivatives ``sweep --sensitivities`` reports, and the parameters.
SENS_METRICS = ("l_star_m", "l_at_alpha90_m", "max_over_displacement_m")


def sensitivity_metrics(trace, p: Params):
    """(3,) the ``SENS_METRICS`` in a form that is differentiable in the vehicle's parameters.

    The sampled metrics step when the crossing of 89 deg moves from one trace sample to the
    next, so their derivative would miss how the crossing time moves. Here the crossing is
    interpolated between the two samples around it (l at 89 deg), and Zone 2's mean of l
    starts at that fractional sample (each sample stands for the half-samples either side
    of it). Both equal the sampled metrics to within a sample's motion of the plate.
    ``max_over_displacement_m`` is the largest d - L as in ``metrics_jax``.
    """
    from aerobull_jax.tasks.task1 import ALPHA_REACHED_DEG, SELF_DISPLACE  # here: task1 imports this module

    phase, l = trace["phase"], trace["l"]
    a = jp.degrees(trace["alpha"])
    n = l.shape[0]
    i = jp.arange(n)
    sd = phase == SELF_DISPLACE
    reached = sd & (a >= ALPHA_REACHED_DEG)
    first = jp.argmax(reached)
    prev = jp.maximum(first - 1, 0)
    a0, a1 = a[prev], a[first]
    ok = sd[prev] & (first > 0) & (a1 > a0)
    frac = jp.where(ok, jp.clip((ALPHA_REACHED_DEG - a0) / jp.where(ok, a1 - a0, 1.0), 0.0, 1.0), 1.0)
    l90 = l[prev] + frac * (l[first] - l[prev])
    k_star = prev + frac  # the fractional sample index of the crossing
    w = jp.where(sd, jp.clip(i + 0.5 - k_star, 0.0, 1.0), 0.0) * (i >= prev)
    l_star = jp.sum(w * l) / jp.maximum(jp.sum(w), 1e-9)
    nan = jp.nan
    any2 = reached.any()
    over = jp.max(p.m_S / p.m * l) - p.L
    return jp.stack([jp.where(any2, l_star, nan), jp.where(any2, l90, nan), over])
