"""The tuning objective of eq. (5)'s gains: what ``aerobull tune`` minimizes, and what the
forward-mode program of a Task 1 chunk (``sweeps.derivative``) differentiates.

It scores the self-displacement phase of Task 1 (Zones 1 and 2,
``Task1Config.t_sd`` long). For one sample, with d = (m_S/m) l the CoM
displacement the controller believes in, and every integral over that phase
divided by its length T (so each term is a time average):

    J = w_alpha  1/T int ((alpha_max - alpha) / alpha_max)^2 dt     shape of the approach to 90 deg
      + w_rise   1/T int sigmoid((alpha_s - alpha) / tau) dt          time before alpha reaches alpha_s
      + w_over   1/T int ((d - L)^+ / s_d)^2 dt                        CoM past the front rotors
      + w_safe   1/T int ((d - d_safe)^+ / s_d)^2 dt                   past what friction holds
      + w_effort 1/T int (l_dot / l_rate)^2 dt                         plate effort

``sigmoid((alpha_s - alpha)/tau)`` is a smooth indicator of "alpha below
alpha_s = 88 deg" (the threshold of ``task1.metrics_jax``), so the rise
term is a differentiable rise time divided by T. The squared-error term
alone would not do: it is dominated by the first seconds, which the
plate's rate limit fixes whatever the gains, and a slow creep over the last
few degrees costs it almost nothing.

``d_safe = L + margin * mu f_n L0 / (m g)`` is the quasi-static limit of the
project notes (tip friction mu f_n holding the moment of d - L about the tip),
with only ``margin`` of the friction cone spent. mu is the sample's true
friction: the objective is a training-time score, the controller never sees it.

Weights (``Weights``): reaching 90 deg counts most; a CoM held s_d = 5 mm
past L for the whole phase costs as much as never reaching it, because past L alpha is
already at 90 deg, so every millimetre there buys nothing and spends the
friction margin that keeps the vehicle from flipping (the seed's own run ends
5 mm past L); past d_safe the cost is ten times that; the squared alpha error
and the effort only shape the approach. The settle time of ``task1.metrics_jax``
(alpha at 90 deg and the plate at rest) is not a term of its own: the rise
term and the over-displacement terms together are what shorten it.

The expected value is the mean over a batch of samples (a ``SweepSpec``). A
sample that flips or goes non-finite scores ``failure_penalty``, a constant
above any sample that does not fail can score (the sum of every term's bound,
plus 1: about 104 at the defaults, where a good run scores under 1), so gains
that flip a sample always score worse than gains that flip none; its
gradient is 0, never NaN (a where() drops its tangent; a product with 0 would keep a NaN). A sample with a
physics step whose implicit solver derivative did not converge keeps its
value but adds no gradient (``implicit.solve``); those steps, and the steps
whose active set changed, are counted and reported.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp

from aerobull_jax.params import G, Params
from aerobull_jax.tasks import task1


@dataclasses.dataclass(frozen=True)
class Weights:
    """Weights and scales of the objective's terms (see the module docstring)."""

    alpha: float = 0.1  # -, squared alpha error
    rise: float = 1.0  # -, soft time fraction with alpha below alpha_s
    over: float = 1.0  # -, displacement past L
    safe: float = 10.0  # -, displacement past the friction-supported d_safe
    effort: float = 0.01  # -, plate speed
    alpha_s: float = math.radians(task1.SETTLED_DEG)  # rad, rise threshold
    tau: float = math.radians(0.5)  # rad, width of the soft rise indicator (at 90 deg it reads 0.02)
    s_d: float = 0.005  # m, scale of the displacement terms
    margin: float = 0.5  # -, share of the friction cone that d_safe may use


def failure_penalty(p: Params, w: Weights = Weights()) -> float:
    """The objective of a failed sample: 1 more than any sample that does not fail can score.

    Each term is a time average of a bounded integrand: alpha within the tilt stops,
    the soft rise indicator at most 1, d at most (m_S/m) times the stroke, and the
    plate's speed at most twice its rate limit (the limiter holds the command to it;
    the servo's overshoot is far less).
    """
    alpha_err = ((p.alpha_max - (p.alpha_min - p.tilt_stop_margin)) / p.alpha_max) ** 2
    over = (max(p.m_S / p.m * p.stroke - p.L, 0.0) / w.s_d) ** 2
    bound = w.alpha * alpha_err + w.rise + (w.over + w.safe) * over + w.effort * 4.0
    return float(math.floor(bound) + 1.0)


def objective_terms(trace: dict, p: Params, mu, w: Weights) -> dict:
    """The objective's weighted terms and their sum (``total``) for one trace; jittable.

    ``trace`` holds ``t``, ``alpha``, ``l``, ``phase`` and ``f_n`` sampled at a
    fixed rate; ``mu`` is the tip/wall friction of the sample.
    """
    sd = trace["phase"] == task1.SELF_DISPLACE
    t = trace["t"]
    dt = t[1] - t[0]
    n_sd = jp.maximum(sd.sum(), 1)
    tmean = lambda x: jp.sum(jp.where(sd, x, 0.0)) / n_sd  # noqa: E731
    alpha, l = trace["alpha"], trace["l"]
    d = p.m_S / p.m * l
    d_safe = p.L + w.margin * mu * trace["f_n"] * p.L0 / (p.m * G)
    l_dot = jp.diff(l, prepend=l[:1]) / dt
    relu = lambda x: jp.maximum(x, 0.0)  # noqa: E731
    terms = {
        "alpha": w.alpha * tmean(((p.alpha_max - alpha) / p.alpha_max) ** 2),
        "rise": w.rise * tmean(jax.nn.sigmoid((w.alpha_s - alpha) / w.tau)),
        "over": w.over * tmean((relu(d - p.L) / w.s_d) ** 2),
        "safe": w.safe * tmean((relu(d - d_safe) / w.s_d) ** 2),
        "effort": w.effort * tmean((l_dot / p.l_rate) ** 2),
    }
    terms["total"] = sum(terms.values())
    return terms
