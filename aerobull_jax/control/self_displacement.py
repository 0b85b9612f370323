"""CoM self-displacement, seed eq. (5): ``l = k_alpha e_alpha + k_alpha_i * int(e_alpha)``,
with ``e_alpha = alpha_max - alpha``.

The plate moves until the back rotors reach alpha_max = 90 deg, i.e. until the CoM
sits on the front rotors and all the back thrust pushes on the wall.

Safety, from the project notes: the law runs only while the frame tip is in
stable contact (a normal force above ``f_contact`` for ``t_contact``), its
integrator stops when the command saturates (anti-windup), and the plate
command is rate-limited like a real linear actuator. Without stable contact
the plate is sent home, since a displaced CoM in free flight is unsafe.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp

from aerobull_jax.control.types import Measurement, Reference, rate_limit
from aerobull_jax.params import Params


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SelfDisplacementGains:
    """Gains of eq. (5) and of its contact gate.

    Defaults: k_alpha = 0.05 m/rad is chosen; **k_alpha_i = 0.085 m/(rad s) is
    calibrated** to the seed's Task 1 (l* = 0.281 m). With the plate limited to
    0.04 m/s, the integral runs ahead of the plate while alpha rises. The plate
    then carries on a little past d = L, and the wall friction holds it there.
    This is the seed's Zone 2: alpha is at 90 deg from l = 0.24 m, and the plate
    settles at l* = 0.28 m. Below k_alpha_i = 0.08, alpha creeps up to 90 deg too
    slowly for the 14 s phase. Above 0.1, the plate runs to the end of its stroke,
    and at low friction it flips. The gate (2 N for 0.3 s) is chosen.
    """

    k_alpha: jax.Array = dataclasses.field(default_factory=lambda: jp.array(0.05))  # m/rad
    k_alpha_i: jax.Array = dataclasses.field(default_factory=lambda: jp.array(0.085))  # m/(rad s)
    f_contact: jax.Array = dataclasses.field(default_factory=lambda: jp.array(2.0))  # N
    t_contact: jax.Array = dataclasses.field(default_factory=lambda: jp.array(0.3))  # s


#: m, "no ceiling": far past any plate stroke (finite, so that min() stays differentiable)
NO_CEILING = 1e3
#: rad, the tilt from which the guarded law latches: Zone 2, the seed's "alpha ~ 90 deg"
#: (``tasks.task1.ALPHA_REACHED_DEG``)
LATCH_ALPHA = math.radians(89.0)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SelfDisplacementState:
    e_int: jax.Array  # rad s, integral of e_alpha
    t_contact: jax.Array  # s, how long the tip has been loaded
    l_ref: jax.Array  # m, rate-limited plate command
    latched: jax.Array = dataclasses.field(default_factory=lambda: jp.zeros((), bool))  # the guarded law's
    # m, the guarded law's ceiling once latched: eq. (5)'s command when Zone 2 was reached
    # a strong float, as the law returns it (a weak one makes a second program of a jitted tick)
    l_latch: jax.Array = dataclasses.field(default_factory=lambda: jp.zeros(()) + NO_CEILING)

    @staticmethod
    def zero():
        z = jp.zeros(())
        return SelfDisplacementState(e_int=z, t_contact=z, l_ref=z, latched=jp.zeros((), bool),
                                     l_latch=z + NO_CEILING)


def error(p: Params, meas: Measurement, alpha_alloc, active, latched):
    """(e_alpha, latched) of eq. (5) by ``Params.sd_law``.

    - ``seed``: ``alpha_max - alpha`` of the measured tilt. The tilt stop holds alpha within
      ``tilt_stop_margin`` of 90 deg, so e is almost never negative: once alpha is there the
      integral cannot unwind, and every gust that dips alpha pushes the plate further out.
    - ``guarded`` (beyond the seed): ``alpha_max - alpha_alloc``, the allocation's unclipped tilt
      (``atan2`` of the back group's asked horizontal and vertical thrust): past 90 deg when the
      CoM is past the front rotors (the back group would have to pull down), so e changes sign
      and zero-mean gusts average out instead of ratcheting. Once alpha has reached Zone 2
      (``LATCH_ALPHA``) while the law runs, it latches (``self_displacement``): the plate may
      still come back, when the CoM is past the front rotors, and return, but never beyond the
      command it had when it latched."""
    if p.sd_law == "seed":
        return p.alpha_max - meas.alpha, latched
    return p.alpha_max - alpha_alloc, latched | (active & (meas.alpha >= LATCH_ALPHA))


def contact_timer(t, f_n, f_min, dt):
    """Seconds of uninterrupted contact with a normal force above f_min (N)."""
    return jp.where(f_n > f_min, t + dt, 0.0)


def self_displacement(gains: SelfDisplacementGains, p: Params, meas: Measurement,
                      ref: Reference, state: SelfDisplacementState, alpha_alloc=None):
    """Plate command l_ref (m) and the new state. ``alpha_alloc`` (rad): the allocation's
    unclipped tilt, which the guarded law reads (``error``)."""
    dt = p.control_dt
    t_c = contact_timer(state.t_contact, meas.f_n, gains.f_contact, dt)
    stable = t_c >= gains.t_contact
    active = ref.sd_enable & stable & ~ref.plate_home
    e, latched = error(p, meas, alpha_alloc, active, state.latched)
    latched = latched & ~ref.plate_home
    l_raw = gains.k_alpha * e + gains.k_alpha_i * state.e_int
    # the guarded law's latch: a ceiling at the command of the tick it latched on, kept until home
    l_latch = jp.where(latched & ~state.latched, l_raw, jp.where(latched, state.l_latch, NO_CEILING))
    # the plate's upper limit: the stroke's, or a safe limit the task sets (ref.l_limit), or the latch's
    l_hi = jp.minimum(p.l_max, ref.l_limit)
    if p.sd_law == "guarded":  # static: the seed's law has no latch
        l_hi = jp.minimum(l_hi, l_latch)
    # Conditional integration: no winding up against the limit (or below 0).
    winding = ((l_raw >= l_hi) & (e > 0)) | ((l_raw <= 0.0) & (e < 0))
    e_int = jp.where(active & ~winding, state.e_int + e * dt, state.e_int)
    e_int = jp.where(ref.plate_home, 0.0, e_int)
    # A fixed target (a known l* from an earlier calibration run) replaces the
    # PI law, with the same contact gate and rate limit.
    l_raw = jp.where(ref.l_fixed >= 0, ref.l_fixed, l_raw)
    # short of the end stop: a servo pushed onto its stop chatters in and out of contact
    l_cmd = jp.where(active, jp.clip(l_raw, 0.0, l_hi), 0.0)
    l_ref = rate_limit(state.l_ref, l_cmd, p.l_rate, dt)
    return l_ref, SelfDisplacementState(e_int=e_int, t_contact=t_c, l_ref=l_ref, latched=latched, l_latch=l_latch)
