"""High-level impedance controller: position/velocity tracking -> desired world force.

Pushing works as in the seed: the set-point is sent "inside" the wall, so at rest
against the wall the force on it is ``K_x * (penetration of the set-point)``.
The vertical axis has a bounded integral, which holds altitude while friction at
the tip or an unmodelled mass takes part of the weight.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.control.types import Measurement, Reference
from aerobull_jax.params import G, Params


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ImpedanceGains:
    K: jax.Array = dataclasses.field(default_factory=lambda: jp.array([40.0, 25.0, 40.0]))  # N/m
    D: jax.Array = dataclasses.field(default_factory=lambda: jp.array([22.0, 16.0, 20.0]))  # N s/m
    K_iz: jax.Array = dataclasses.field(default_factory=lambda: jp.array(15.0))  # N/(m s)
    iz_max: jax.Array = dataclasses.field(default_factory=lambda: jp.array(6.0))  # N, integral bound


def impedance(gains: ImpedanceGains, p: Params, meas: Measurement, ref: Reference, z_int):
    """Desired world force (N) and the new altitude-integral state (N).

    ``F = K (p_ref - p) + D (v_ref - v) + (m g + I_z - lean) e_z``; while ``ref.lean`` > 0 the
    integral is held, or it would take the lean's load back from the wall (``control.lean``).
    """
    e = ref.p - meas.p
    F = gains.K * e + gains.D * (ref.v - meas.v)
    z_new = jp.clip(z_int + gains.K_iz * e[2] * p.control_dt, -gains.iz_max, gains.iz_max)
    if ref.lean is None:
        return F + jp.array([0.0, 0.0, p.m * G]) + jp.array([0.0, 0.0, 1.0]) * z_new, z_new
    z_int = jp.where(ref.lean > 0, z_int, z_new)
    return F + jp.array([0.0, 0.0, p.m * G]) + jp.array([0.0, 0.0, 1.0]) * (z_int - ref.lean), z_int
