"""The lean of the energy posture: a friction load asked of the wall, and the slip watch that
takes it back when the tip starts to slide (issue 25, beyond the seed's future work).

The impedance loop holds the vehicle's weight with thrust. To let the wall's friction carry
``f`` N of it, the vertical force command drops by ``f`` (``Reference.lean``) and the altitude
integral is held, or it would take the load back from the wall within seconds. The tip, stuck,
then carries ``f`` up along the wall.

The slip watch reads only what the vehicle measures: the tip's position on the wall, from the
position estimate (motion capture, ``meas.p``) and the attitude (``meas.R``) through the
frame's geometry (the tip at ``(x_tip, 0, h_r)`` in the body frame), low-passed (``tau``) since
the position estimate is noisy. Once the filtered tip has moved more than ``slide_max`` along
the wall from where it was when the lean began, the lean is dropped at once and for good (a
latch): a tip that has started to slide is not asked again. With the friction probe
(``control.friction_probe``) the lean follows the probe's path; the watch allows twice its travel
while the probe runs (the probe's slip is its measurement), re-anchors on the measured tip for
``friction_probe.T_SETTLE_S`` after it, and the probe's CUSUM, re-armed, watches beside it.
With the tip odometer (``Task1Config.odometer``: on in the energy posture, off in Task 1; an ``axes`` row) the watch reads it
instead (``meas.tip``, ``ODO_TAU_S``), and counts the travel from where the lean began at one
threshold throughout (``ODO_SLIDE_MAX_M``, the probe's slip included), as the issue scores it.
The watch acts only while the posture's phase lasts.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.control import friction_probe
from aerobull_jax.control.friction_probe import ProbeState
from aerobull_jax.control.types import Measurement
from aerobull_jax.params import Params

#: m, the plate this close to its posture's l starts the lean
READY_M = 0.002
#: s and m, the watch's low-pass and threshold when it reads the tip odometer (``Task1Config.odometer``;
#: else ``lean_tau`` and ``lean_slide_max``, set for the motion capture's noise): its 10 um reading needs
#: little filtering, and the threshold is the travel since the lean began, the probe's slip included,
#: with 0.5 mm left of the 2 mm that issue 25 allows for the unload's own
ODO_TAU_S, ODO_SLIDE_MAX_M = 0.05, 0.0015


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LeanState:
    tip: jax.Array  # (2,) m, the filtered measured tip position along the wall (y, z)
    tip0: jax.Array  # (2,) m, where it was when the lean began
    level: jax.Array  # () -, the share of the lean asked now (ramps up and down)
    primed: jax.Array  # () bool, the filter has its first reading
    started: jax.Array  # () bool, the lean has begun
    unloaded: jax.Array  # () bool, the slip watch took it back (latched)
    probe: ProbeState  # the friction probe's (control.friction_probe; idle unless Task1Config.probe_rate > 0)

    @staticmethod
    def zero():
        no = jp.zeros((), bool)
        return LeanState(tip=jp.zeros(2), tip0=jp.zeros(2), level=jp.zeros(()), primed=no, started=no, unloaded=no,
                         probe=ProbeState.zero())


def tip_on_wall(p: Params, meas: Measurement):
    """m, the measured tip's (y, z) in the world: the position estimate plus the frame's reach to
    the tip sphere's centre (whose (y, z) is the contact point's, however the tip rolls)."""
    tip = meas.p + meas.R @ jp.array([p.x_tip - p.r_tip, 0.0, p.h_r])
    return tip[1:]


def lean(p: Params, meas: Measurement, st: LeanState, t, f, ready, active, ramp_s, slide_max, tau, odometer=False):
    """(lean force in N, new LeanState) for one control tick at time ``t`` (s).

    ``f``: N, the friction load to ask (<= 0: none). It begins once ``ready`` (the plate at its
    posture) and ramps up over ``ramp_s`` s; it acts while ``active`` (the phase that holds the
    posture), and ramps down over a quarter of that once the phase ends or the slip watch trips.
    ``slide_max``: m, the filtered tip travel along the wall that unloads it; ``tau``: s, the
    filter's time constant. ``odometer``: the tip is the odometer's (``meas.tip``), not the motion
    capture's.
    """
    now = jp.where(odometer, meas.tip, tip_on_wall(p, meas))
    a = p.control_dt / jp.maximum(tau, p.control_dt)
    tip = jp.where(st.primed, st.tip + a * (now - st.tip), now)  # primed on the first reading
    first = ~st.started & ready & active & (f > 0)
    tip0 = jp.where(first, tip, st.tip0)
    started = st.started | first
    moved = jp.sqrt(jp.sum((tip - tip0) ** 2) + 1e-12)  # NaN-safe at 0
    unloaded = st.unloaded | (started & active & (moved > slide_max))
    up = started & active & ~unloaded
    step = p.control_dt / jp.maximum(ramp_s, 1e-3)
    level = jp.clip(jp.where(up, st.level + step, st.level - 4.0 * step), 0.0, 1.0)
    force = jp.where(f > 0, f * level, 0.0)
    return force, dataclasses.replace(st, tip=tip, tip0=tip0, level=level, primed=jp.ones((), bool), started=started,
                                      unloaded=unloaded)


def lean_moment(p: Params, R, d, f):
    """(3,) N m, the body torque that cancels the lean's friction about the CoM: ``f`` N up along
    the wall (world +z) at the tip, ``(x_tip - d, 0, h_r)`` from the CoM in the body frame. A
    stuck tip carries what the vertical command leaves to it, so the lean asked is the friction
    the wall will carry; without this the attitude loop would meet it as a disturbance (8 deg of
    pitch, 5 cm of height, at f = 4 N, until its integral caught up)."""
    r = jp.array([p.x_tip, 0.0, p.h_r]) - jp.array([1.0, 0.0, 0.0]) * d
    return -jp.cross(r, R.T @ jp.array([0.0, 0.0, 1.0]) * f)


def posture_lean(p: Params, cfg, meas: Measurement, st: LeanState, t, active, r, K_o, free_flight):
    """Task 1's energy posture (``Task1Config``: ``l_fixed``, ``lean_f``, ``lean_ramp``,
    ``lean_slide_max``, ``lean_tau``; with ``probe_rate`` > 0 the friction probe's path and estimate
    instead of ``l_fixed`` and ``lean_f``): (lean force N, new LeanState, plate target m). The lean
    begins once the plate is within ``READY_M`` of its target and acts while ``active``. A tip that
    slid is not asked again, nor to hold a CoM that needs friction: the plate then goes home.
    ``r``, ``K_o``, ``free_flight``: the observer's external force (N), its bandwidth (1/s), and
    whether nothing touches yet, for the probe (``friction_probe.step``)."""
    probing = cfg.probe_rate > 0
    # the probe stops (unfinished) if the position watch has taken the lean back
    s, probe = friction_probe.step(p, cfg, K_o, r, meas, st.probe, free_flight, active & probing & ~st.unloaded)
    f_path, l_path = friction_probe.path_at(cfg, s)
    f_target = jp.where(probing, f_path, cfg.lean_f)
    l_target = jp.where(probing, l_path, cfg.l_fixed)
    ready = active & (l_target >= 0) & (jp.abs(meas.l - l_target) < READY_M)
    # the position watch: while the probe runs, at twice its travel (the probe's slip is its measurement;
    # this catches a slip too slow for its CUSUM); then, from where the probe left the tip once its
    # low-pass has caught up, the posture's own slide, beside the CUSUM re-armed (slipped_after)
    # With the odometer the watch counts from where the lean began, the probe's slip included, at one
    # threshold throughout: its reading is fine enough for the travel itself, which is what is scored.
    odo = cfg.odometer > 0.5
    in_probe = (probe.stage == friction_probe.PROBING) & ~odo
    settling = (probe.stage == friction_probe.DONE) & (probe.t_done <= friction_probe.T_SETTLE_S) & ~odo
    st = dataclasses.replace(st, tip0=jp.where(settling, st.tip, st.tip0),
                             unloaded=st.unloaded | (active & probe.slipped_after))
    slide_max = jp.where(odo, ODO_SLIDE_MAX_M, jp.where(in_probe, 2.0 * cfg.lean_slide_max, cfg.lean_slide_max))
    tau = jp.where(odo, ODO_TAU_S, cfg.lean_tau)
    f, st = lean(p, meas, st, t, f_target, ready, active, cfg.lean_ramp, slide_max, tau, odo)
    st = dataclasses.replace(st, probe=dataclasses.replace(probe, asked=f))
    return f, st, jp.where(st.unloaded, 0.0, l_target)
