"""Gusts: an external force on the base from an Ornstein-Uhlenbeck process about a mean wind.

Each horizontal and vertical component of the force follows

    dF = -(F - F_mean) / tau dt + sigma sqrt(2 / tau) dW,

whose stationary standard deviation is ``sigma`` and correlation time ``tau``.
It is stepped exactly at the control rate (``step``: the discrete AR(1) form with
``a = exp(-dt / tau)``), from a PRNG key per sample and tick, and applied to the
base body at its CoM (MuJoCo's ``xfrc_applied``, the same in MJX and the C engine).
``sigma`` = 0 is still air plus the mean wind.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Gust:
    """Parameters of the gust process (pytree leaves: batched per sample in a sweep)."""

    sigma: jax.Array = dataclasses.field(default_factory=lambda: jp.asarray(0.0))  # N, std of each component
    tau: jax.Array = dataclasses.field(default_factory=lambda: jp.asarray(1.0))  # s, correlation time
    mean: jax.Array = dataclasses.field(default_factory=lambda: jp.zeros(3))  # N, mean wind force (world)


def stationary(gust: Gust, key):
    """A draw from the stationary distribution (the force when a run starts), N."""
    return gust.mean + gust.sigma * jax.random.normal(key, (3,), dtype=jp.asarray(gust.mean).dtype)


def step(gust: Gust, force, key, dt):
    """The force dt seconds later (exact AR(1) step of the OU process), N."""
    tau = jp.maximum(gust.tau, 1e-6)
    a = jp.exp(-dt / tau)
    xi = jax.random.normal(key, (3,), dtype=jp.asarray(force).dtype)
    return gust.mean + a * (force - gust.mean) + gust.sigma * jp.sqrt(jp.maximum(1 - a * a, 0.0)) * xi
