"""Health flags (flipped, slipped, contact lost, non-finite), the tip's slide and travel,
and the rotors' energy tally, latched once per control tick."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp

from aerobull_jax import energy
from aerobull_jax.control.types import Measurement
from aerobull_jax.model import Index
from aerobull_jax.params import Params


@dataclasses.dataclass(frozen=True)
class Health:
    """Thresholds of the health flags."""

    flip_deg: float = 35.0  # deg, tilt of z_B from vertical that counts as flipped
    # m, base height that also counts as flipped (lost): the feet would be 5 cm off the
    # floor, and the floor contacts are off in the tasks (model.build_spec)
    floor_z: float = 0.15
    # m, the tip's slide (SLIDE_NOTE) during the phase the task scores (Task 1:
    # self-displacement; Task 2: the arm's push) above which the run counts as slipped.
    # 2 mm: past the contact-onset micro-slips of the press (0 to 0.76 mm in Task 1 at mu
    # 0.2-0.8; a stuck tip slides 0 mm while self-displacing), short of the centimetres of a
    # tip that slides off (79 mm at mu 0.1 before the vehicle flips).
    slip_slide: float = 0.002
    # the share of the friction cone's bound (mu f_n, on the model's cone: friction_at_limit) from
    # which the tip's friction counts as at the Coulomb limit
    slip_ratio: float = 0.95
    f_contact: float = 0.5  # N, least normal force that counts as contact
    lost_s: float = 0.2  # s, contact missing this long while expected = lost
    v_diverged: float = 50.0  # m/s or rad/s, any joint velocity above this is a blow-up


#: Phases a task may have (Task 2 has five); the tip slide is kept per phase.
N_PHASES = 5
SLIDE_NOTE = ("slide: the frame tip's path along the wall (y, z) while it is loaded and its friction is at "
              "the Coulomb limit of the model's cone (pyramidal: |f_y| + |f_z| >= 0.95 mu f_n; elliptic: "
              "|f_t| >= 0.95 mu f_n), summed per phase at the control rate. travel: "
              "its largest displacement along the wall from where it stood when it was loaded in that "
              "phase. MuJoCo's soft friction lets a stuck tip creep inside the cone (on the pyramidal cone "
              "with impratio 1 about 0.5 mm/s per N of tangential force; on the MJCF's elliptic cone with "
              "impratio 10 about 0.1 mm/s at 3.6 N): that creep is travel, not slide")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Flags:
    flipped: jax.Array
    slipped: jax.Array
    contact_lost: jax.Array
    nonfinite: jax.Array
    t_lost: jax.Array  # s, how long contact has been missing while expected
    slide: jax.Array  # (N_PHASES,) m, the tip's slide along the wall, per phase (SLIDE_NOTE)
    slide_scored: jax.Array  # m, the same during the phase the task scores
    travel: jax.Array  # (N_PHASES,) m, the tip's largest displacement along the wall, per phase
    anchor: jax.Array  # (2,) m, world (y, z) of the tip when it was loaded in this phase
    anchored: jax.Array  # bool, anchor holds for the current phase and contact
    anchor_phase: jax.Array  # int32, the phase of the anchor
    # physics steps whose implicit solver derivative is approximate (implicit.solve), counted
    # under solver_grad="implicit" only: stopped at the iteration cap, active set changed
    unconverged: jax.Array
    active_changes: jax.Array
    energy: jax.Array  # (N_PHASES,) J, the rotors' electrical energy per phase (energy.rotor_power)
    time: jax.Array  # (N_PHASES,) s, time spent in each phase

    @staticmethod
    def zero():
        f = jp.zeros((), bool)
        i = jp.zeros((), jp.int32)
        return Flags(f, f, f, f, jp.zeros(()), jp.zeros(N_PHASES), jp.zeros(()), jp.zeros(N_PHASES),
                     jp.zeros(2), f, i, i, i, jp.zeros(N_PHASES), jp.zeros(N_PHASES))

    @property
    def done(self):
        return self.flipped | self.nonfinite


def friction_at_limit(idx: Index, tip_force, mu, f_n, ratio):
    """Whether the tip's tangential force (``tip_force[1:]``, y and z along the wall) is at
    ``ratio`` of the bound of the model's friction cone: on MuJoCo's pyramidal cone the bound is
    |f_y| + |f_z| <= mu f_n (a Euclidean test would miss a slide along a diagonal, where the
    pyramid holds only mu f_n / sqrt(2)); on an elliptic cone |f_t| <= mu f_n."""
    fy, fz = tip_force[1], tip_force[2]
    if idx.elliptic_cone:
        return fy ** 2 + fz ** 2 >= (ratio * mu * f_n) ** 2
    return jp.abs(fy) + jp.abs(fz) >= ratio * mu * f_n


#: The power model of the energy tally (``energy.PowerModel``'s documented values).
POWER = energy.PowerModel()


def update_flags(flags: Flags, health: Health, p: Params, idx: Index, meas: Measurement,
                 qpos, qvel, tip_force, mu, info, rotor_thrust=None) -> Flags:
    """Latch the health flags and sum the tip's slide after one control tick.

    ``meas`` and ``tip_force`` are the tick's inputs; the flip and blow-up checks
    use the state *after* the tick (``qpos``, ``qvel``), so a step that diverges
    is caught before its state is kept. ``info`` is the policy's: its ``phase``,
    ``expect_contact`` and ``scored`` (the phase whose slide decides ``slipped``).
    """
    expect_contact = info.expect_contact
    cos_flip = math.cos(math.radians(health.flip_deg))
    q = qpos[idx.qpos_root + 3:idx.qpos_root + 7]
    # z-component of z_B in the world (R[2, 2]) from the quaternion, scaled by |q|^2.
    zz = q[0] ** 2 - q[1] ** 2 - q[2] ** 2 + q[3] ** 2
    flipped = (zz < cos_flip * jp.sum(q * q)) | (qpos[idx.qpos_root + 2] < health.floor_z)
    finite = jp.all(jp.isfinite(qpos)) & jp.all(jp.isfinite(qvel))
    nonfinite = ~finite | jp.any(jp.abs(qvel) > health.v_diverged)
    # The tip along the wall (y, z) (SLIDE_NOTE). Its path while the friction is at the
    # Coulomb limit is the slide; its displacement from where it was loaded is the travel.
    # A frozen (done) run repeats its last state: it moves no further.
    r_tip = jp.array([p.x_tip, 0.0, p.h_r])
    tip = (meas.p + meas.R @ r_tip)[1:]
    v_tip = (meas.v + meas.R @ jp.cross(meas.omega, r_tip))[1:]
    loaded = meas.f_n > health.f_contact
    moving = loaded & ~flags.done
    at_limit = friction_at_limit(idx, tip_force, mu, meas.f_n, health.slip_ratio)
    speed = jp.sqrt(v_tip @ v_tip + 1e-12) - 1e-6  # NaN-safe at rest
    ds = jp.where(moving & at_limit, jp.maximum(speed, 0.0) * p.control_dt, 0.0)
    phase = jp.clip(info.phase, 0, N_PHASES - 1).astype(jp.int32)
    slide = flags.slide.at[phase].add(ds)
    slide_scored = flags.slide_scored + jp.where(info.scored, ds, 0.0)
    new = moving & (~flags.anchored | (phase != flags.anchor_phase))
    anchor = jp.where(new, tip, flags.anchor)
    e = tip - anchor
    disp = jp.where(moving, jp.maximum(jp.sqrt(e @ e + 1e-12) - 1e-6, 0.0), 0.0)
    travel = flags.travel.at[phase].max(disp)
    # the energy the rotors draw over this tick (a frozen run draws none) and the time in the phase
    live = ~flags.done
    power = 0.0 if rotor_thrust is None else jp.sum(energy.rotor_power(POWER, rotor_thrust))
    energy_j = flags.energy.at[phase].add(jp.where(live, power * p.control_dt, 0.0))
    time_s = flags.time.at[phase].add(jp.where(live, p.control_dt, 0.0))
    t_lost = jp.where(expect_contact & ~loaded, flags.t_lost + p.control_dt, 0.0)
    return Flags(flipped=flags.flipped | flipped, slipped=slide_scored > health.slip_slide,
                 contact_lost=flags.contact_lost | (t_lost > health.lost_s),
                 nonfinite=flags.nonfinite | nonfinite, t_lost=t_lost, slide=slide,
                 slide_scored=slide_scored, travel=travel, anchor=anchor, anchored=moving,
                 anchor_phase=jp.where(new, phase, flags.anchor_phase), unconverged=flags.unconverged,
                 active_changes=flags.active_changes, energy=energy_j, time=time_s)
