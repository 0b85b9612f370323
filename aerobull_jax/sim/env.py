"""``Env``: the sensing and the air around a run (sensor noise, delay, gusts, their key)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax import gusts, sensing


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Env:
    """The sensing and the air around a run (pytree leaves: a sweep batches them per sample).

    ``noise_scale`` times ``sensing.SensorNoise``'s standard deviations corrupts what
    the controllers measure (1: the realistic level, 0: exact), ``delay`` whole
    control ticks late (0 to ``sensing.MAX_DELAY``); ``gust`` is the wind on the
    base (``gusts.Gust``). ``key`` seeds this run's noise and gusts. The health
    flags and the trace always read the true state.
    """

    noise_scale: jax.Array
    delay: jax.Array  # int32, control ticks
    gust: gusts.Gust
    key: jax.Array  # a PRNG key (uint32[2])
    noise: sensing.SensorNoise = dataclasses.field(default_factory=sensing.SensorNoise)

    @staticmethod
    def make(seed: int = 0, noise_scale: float = 1.0, delay: int = 0, gust: gusts.Gust | None = None) -> "Env":
        return Env(noise_scale=jp.asarray(noise_scale, dtype=float), delay=jp.asarray(delay, jp.int32),
                   gust=gusts.Gust() if gust is None else gust, key=jax.random.PRNGKey(seed))

    @staticmethod
    def quiet(seed: int = 0) -> "Env":
        """Exact measurements, no delay, still air: the idealized vehicle's world."""
        return Env.make(seed, noise_scale=0.0)
