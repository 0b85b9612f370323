"""Closed-loop rollouts: MJX in one ``lax.scan``, and the MuJoCo C engine as an oracle.

Both engines run the *same* controller tick (``_tick``): it takes the raw
qpos/qvel, the time and the wall forces on the tip and the end effector, and
returns the actuator controls. Only the physics differ.

Timing: the controllers run at ``Params.control_hz`` (100 Hz, as in the seed)
with zero-order hold. The physics step is ``Params.dt`` = 2 ms, 5 steps per
tick. That is small enough to resolve MuJoCo's default 20 ms contact time
constant (it needs dt <= tc/2) and the tilt servo (about 40 rad/s).

The trace is sampled every ``ticks_per_sample`` control ticks. Health flags
(``flipped``, ``slipped``, ``contact_lost``, ``nonfinite``) are checked every
tick and latch; ``flipped`` means the vehicle is lost, tilted past
``Health.flip_deg`` or down near the floor; ``slipped`` means the frame tip slid
more than ``Health.slip_slide`` along the wall during the phase the task scores. A flipped or non-finite run
freezes at its last good state (its "done"), so it cannot slow or poison the
rest of a vmapped batch.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from aerobull_jax._mjx import mjx

from aerobull_jax import energy, gusts, implicit, sensing
from aerobull_jax.control.types import Measurement, quat_to_mat
from aerobull_jax.model import Built, Index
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
    slip_ratio: float = 0.95  # |f_t| / (mu f_n) from which the tip's friction is at the Coulomb limit
    f_contact: float = 0.5  # N, least normal force that counts as contact
    lost_s: float = 0.2  # s, contact missing this long while expected = lost
    v_diverged: float = 50.0  # m/s or rad/s, any joint velocity above this is a blow-up


# ----------------------------------------------------------------------------- the environment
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


# ----------------------------------------------------------------------------- measurement
def measure(idx: Index, qpos, qvel, tip_force, ee_force) -> Measurement:
    """Sensor model: exact state, and the normal forces of the tip and tool load cells.

    ``tip_force`` and ``ee_force`` are the wall's forces on the frame tip and on
    the end effector, in world axes (N). The wall normal is -x, so a normal
    force is the -x component.
    """
    r = idx.qpos_root
    w = idx.qvel_root
    a, b = idx.qpos_arm, idx.qvel_arm
    return Measurement(
        p=qpos[r:r + 3], R=quat_to_mat(qpos[r + 3:r + 7]), v=qvel[w:w + 3], omega=qvel[w + 3:w + 6],
        alpha=qpos[idx.qpos_tilt], l=qpos[idx.qpos_plate], f_n=jp.maximum(-tip_force[0], 0.0),
        q_arm=qpos[a:a + 2], qd_arm=qvel[b:b + 2], f_ee=jp.maximum(-ee_force[0], 0.0))


#: The two wall contacts every rollout reads: the frame tip and the end effector.
WALL_CONTACTS = (("tip", "wall"), ("ee", "wall"))


def contact_slots(built: Built) -> tuple:
    """Indices of the tip/wall and ee/wall contacts among mjx.Data's (fixed) contacts; (None,
    None) for a free-flight model without wall pairs (``model.build(wall_contacts=False)``)."""
    if built.idx.tip_pair < 0:
        return None, None
    # MJX's contact slots are fixed by the model alone (grouped by collision function and
    # condim), so MJX's collision pass, run eagerly on a fresh Data, lays them out as every
    # step does; a jitted mjx.forward would cost a 30 s compile for the same geom indices
    d = mjx.collision(built.mjx_model, mjx.make_data(built.mjx_model))
    m = built.mj_model
    geoms = [set(g.tolist()) for g in np.asarray(d._impl.contact.geom)]
    slots = []
    for a, b in WALL_CONTACTS:
        want = {m.geom(a).id, m.geom(b).id}
        if want not in geoms:
            raise RuntimeError(f"no {a}/{b} contact slot in the MJX model")
        slots.append(geoms.index(want))
    return tuple(slots)


def _world_force(frame, fc):
    """Contact-frame force -> force on the vehicle (world axes), pointing away from the wall."""
    f = frame.T @ fc
    # The frame's normal may point either way; the wall always pushes toward -x.
    return jp.where(frame[0, 0] > 0, -f, f)


def wall_force_mjx(d: mjx.Data, slot: int, dim: int = 3):
    """Wall force on the geom of contact ``slot`` (world axes, N).

    ``dim`` is the contact's condim (static): 3 is a pyramidal cone of 4 rows,
    decoded into normal and friction forces; 1 is a frictionless contact of one row. A slot
    of None (no wall pairs) has no force.
    """
    if slot is None:
        return jp.zeros(3, d.qpos.dtype)
    c = d._impl.contact
    addr = jp.maximum(c.efc_address[slot], 0)
    if dim == 1:
        fc = jp.array([d._impl.efc_force[addr], 0.0, 0.0])
    else:
        f = jax.lax.dynamic_slice(d._impl.efc_force, (addr,), (4,))
        mu = c.friction[slot]
        fc = jp.array([f.sum(), mu[0] * (f[0] - f[1]), mu[1] * (f[2] - f[3])])
    fc = jp.where(c.efc_address[slot] >= 0, fc, 0.0)
    return _world_force(c.frame[slot], fc)


def contact_dims(built: Built) -> tuple:
    """condim of the tip/wall and ee/wall pairs (static): 3, or 1 for a frictionless wall."""
    m = built.mj_model
    return tuple(int(m.pair_dim[p]) if p >= 0 else 0 for p in (built.idx.tip_pair, built.idx.ee_pair))


def wall_forces_c(m: mujoco.MjModel, d: mujoco.MjData, pairs) -> tuple:
    """Wall forces on the tip and the end effector (world axes, N) from the C engine's
    active contacts; the C twin of ``wall_force_mjx``."""
    out = [np.zeros(3) for _ in pairs]
    buf = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g = {int(c.geom1), int(c.geom2)}
        for k, pair in enumerate(pairs):
            if g == pair:
                mujoco.mj_contactForce(m, d, i, buf)
                out[k] += np.asarray(_world_force(c.frame.reshape(3, 3), buf[:3]))
    return tuple(out)


# ----------------------------------------------------------------------------- health
#: Phases a task may have (Task 2 has five); the tip slide is kept per phase.
N_PHASES = 5
SLIDE_NOTE = ("slide: the frame tip's path along the wall (y, z) while it is loaded and its friction is at "
              "the Coulomb limit (|f_t| >= 0.95 mu f_n), summed per phase at the control rate. travel: "
              "its largest displacement along the wall from where it stood when it was loaded in that "
              "phase. MuJoCo's soft friction lets a stuck tip creep inside the cone (about 0.5 mm/s per "
              "N of tangential force): that creep is travel, not slide")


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
    expect_contact = info["expect_contact"]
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
    at_limit = tip_force[1] ** 2 + tip_force[2] ** 2 >= (health.slip_ratio * mu * meas.f_n) ** 2
    speed = jp.sqrt(v_tip @ v_tip + 1e-12) - 1e-6  # NaN-safe at rest
    ds = jp.where(moving & at_limit, jp.maximum(speed, 0.0) * p.control_dt, 0.0)
    phase = jp.clip(info["phase"], 0, N_PHASES - 1).astype(jp.int32)
    slide = flags.slide.at[phase].add(ds)
    slide_scored = flags.slide_scored + jp.where(info["scored"], ds, 0.0)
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


# ----------------------------------------------------------------------------- the trace
#: What the flight computer logged: its sensors' readings (noisy, before any delay), the
#: channels an identification fits (``identify``). The other fields are the true state.
MEASURED_FIELDS = ("meas_p", "meas_rpy", "meas_v", "meas_omega", "meas_alpha", "meas_l")
TRACE_FIELDS = ("t", "p", "rpy", "v", "alpha", "alpha_ref", "l", "l_ref", "d", "f_n", "f_t",
                "f_ee", "f_gate", "f_tip_w", "f_ee_w", "act_force", "q_arm", "tau_arm", "thrust", "phase", "qpos",
                "ctrl", *MEASURED_FIELDS,
                "flipped", "slipped", "contact_lost", "nonfinite", "slide", "slide_scored", "travel",
                "solver_unconverged", "solver_active_changes", "energy", "phase_time")


def rpy(R):
    """Roll, pitch, yaw (rad) of a rotation matrix, ZYX convention."""
    pitch = jp.arcsin(jp.clip(-R[2, 0], -1.0, 1.0))
    roll = jp.arctan2(R[2, 1], R[2, 2])
    yaw = jp.arctan2(R[1, 0], R[0, 0])
    return jp.array([roll, pitch, yaw])


def sample(p: Params, t, meas: Measurement, tip_force, ee_force, act_force, info, flags: Flags,
           qpos, seen: Measurement, ctrl) -> dict:
    """One trace record. ``meas`` is the true state; ``seen`` what the sensors read (the
    ``meas_*`` fields), and ``ctrl`` the actuator controls sent this tick (MuJoCo's ``ctrl``:
    an open-loop replay needs them). ``f_t`` is the tip friction along the wall (y, z), in N;
    ``f_tip_w`` and ``f_ee_w`` are the wall's whole forces on the tip and the end
    effector (world axes, N), and ``act_force`` the engine's actuator forces (N or
    N m, MuJoCo's ``actuator_force``), for force and moment budgets; ``qpos`` is
    kept so that a run can be replayed (rendered) afterwards."""
    return dict(qpos=qpos, f_tip_w=tip_force, f_ee_w=ee_force, act_force=act_force, ctrl=ctrl,
        meas_p=seen.p, meas_rpy=jax.lax.stop_gradient(rpy(seen.R)), meas_v=seen.v, meas_omega=seen.omega,
        meas_alpha=seen.alpha, meas_l=seen.l,
        t=t, p=meas.p, rpy=jax.lax.stop_gradient(rpy(meas.R)), v=meas.v, alpha=meas.alpha,
        alpha_ref=info["alpha_ref"], l=meas.l, l_ref=info["l_ref"], d=p.m_S / p.m * meas.l,
        f_n=meas.f_n, f_t=tip_force[1:], f_ee=meas.f_ee, q_arm=meas.q_arm,
        tau_arm=info["tau_arm"], thrust=info["thrust"], phase=info["phase"], f_gate=info["f_gate"],
        flipped=flags.flipped, slipped=flags.slipped, contact_lost=flags.contact_lost,
        nonfinite=flags.nonfinite, slide=flags.slide, slide_scored=flags.slide_scored, travel=flags.travel,
        solver_unconverged=flags.unconverged, solver_active_changes=flags.active_changes,
        energy=flags.energy, phase_time=flags.time)


def sampling(p: Params, duration: float, sample_hz: float) -> tuple:
    """(control ticks per trace sample, trace samples) for ``duration`` s sampled at ``sample_hz``."""
    ticks = max(1, int(round(p.control_hz / sample_hz)))
    return ticks, max(1, int(round(duration * p.control_hz / ticks)))


# ----------------------------------------------------------------------------- policies
#: A policy tick: (policy_params, Params, t, Measurement, policy_state)
#:   -> (ctrl (nu,), new policy_state, info dict with "phase", "expect_contact",
#:       "scored" (the tip's slide now counts toward ``slipped``), "alpha_ref", "l_ref",
#:       "thrust", "tau_arm").
Policy = Callable


def _tick(policy, idx, p, pp, t, qpos, qvel, tip_force, ee_force, pstate, env, line, key, exact=False):
    """One controller tick: (true measurement, the sensors' reading, ctrl, policy state, info,
    delay line, gust key). The controller reads the sensors ``delay`` ticks late; ``exact``
    (static) leaves out the sensing code: the controller reads the true state at once."""
    k_noise, k_gust = jax.random.split(key)
    meas = measure(idx, qpos, qvel, tip_force, ee_force)
    if exact:
        seen = late = meas
    else:
        seen = sensing.corrupt(meas, env.noise, env.noise_scale, k_noise)
        late, line = sensing.delayed(line, seen, env.delay)
    ctrl, pstate, info = policy(pp, p, t, late, pstate)
    return meas, seen, ctrl, pstate, info, line, k_gust


def _rotor_thrust(idx, act_force):
    return act_force[jp.asarray(idx.act_rotor)]


# ----------------------------------------------------------------------------- MJX
#: How derivatives pass the constraint solver (``make_rollout``'s ``solver_grad``).
SOLVER_GRADS = ("unrolled", "implicit")


def make_rollout(built: Built, policy: Policy, n_samples: int, ticks_per_sample: int,
                 health: Health = Health(), progress: Callable | None = None,
                 fields: tuple | None = None, remat: bool = False, solver_grad: str = "unrolled",
                 frozen_samples: int = 0, unroll: int = 1, still: bool = False):
    """Build ``rollout(mjx_model, params, policy_params, data0, policy_state0, env=None) -> (trace, final)``.

    Pure and jittable; wrap it in ``jax.jit`` and ``jax.vmap`` as needed. The
    model is an argument, so a stack of variants (``model.stack_models``) can be
    vmapped. ``trace`` is a dict of arrays with a leading axis of n_samples.

    The controller clock is an integer tick count, not ``data.time``: float32
    time drifts by milliseconds over a long run, and the phase logic and the C
    oracle must see the same clock. ``progress(i)``, if given, is called from
    the compiled loop with the number of samples done (for a terminal display).
    ``fields`` keeps only those trace fields (a sweep needs a few, not all).
    ``remat`` rematerializes each control tick under reverse-mode autodiff, so
    the tape holds one carry per tick instead of every intermediate of its
    physics steps. ``solver_grad`` is how derivatives pass the constraint
    solver: ``"unrolled"`` through its iterations (``mjx.step``), or
    ``"implicit"`` from its optimality condition (``implicit.step``: the same
    primal, cheaper tangents, and reverse mode at full iterations).
    The first ``frozen_samples`` trace samples run in a scan of their own with
    the policy parameters under ``stop_gradient``: for parameters that cannot
    act yet (Task 1's eq. (5) gains before self-displacement can start) the
    derivatives are the same, and that stretch carries no tangents.
    ``unroll`` unrolls the scan over a tick's physics steps (``lax.scan``'s
    ``unroll``); the values are the same. ``env`` (``Env``) is the sensing and the
    wind; None is ``Env.quiet()``, exact measurements in still air. ``still=True`` leaves the
    sensing and gust code out of the program altogether (``env`` is then ignored): the same
    values as ``Env.quiet()``, a smaller program to compile and differentiate.
    """
    if not 0 <= frozen_samples <= n_samples:
        raise ValueError(f"frozen_samples must be in [0, {n_samples}], got {frozen_samples}")
    if solver_grad not in SOLVER_GRADS:
        raise ValueError(f"solver_grad must be one of {', '.join(SOLVER_GRADS)}, got {solver_grad!r}")
    if solver_grad == "implicit":
        implicit.check_supported()
    if solver_grad == "implicit":
        mj_step = implicit.step_info
    else:
        def mj_step(m, d):
            return mjx.step(m, d), implicit.NO_INFO
    record = TRACE_FIELDS if fields is None else tuple(fields)
    idx = built.idx
    tip_slot, ee_slot = contact_slots(built)
    tip_dim, ee_dim = contact_dims(built)
    tip_pair = idx.tip_pair

    base = idx.base_body

    def rollout(mx: mjx.Model, p: Params, pp, data0: mjx.Data, pstate0, env: Env | None = None):
        env = Env.quiet() if env is None else env
        substeps = p.substeps
        mu = mx.pair_friction[tip_pair, 0] if tip_pair >= 0 else jp.zeros(())

        def physics(carry, _):
            d, n_unc, n_chg = carry
            d, info = mj_step(mx, d)
            return (d, n_unc + info["unconverged"], n_chg + info["active_changed"]), None

        def tick(pp, carry):
            d, pstate, flags, k, key, wind, line = carry
            t = k * p.control_dt
            f_tip = wall_force_mjx(d, tip_slot, tip_dim)
            f_ee = wall_force_mjx(d, ee_slot, ee_dim)
            key, k_tick = jax.random.split(key)
            meas, seen, ctrl, pstate_new, info, line_new, k_gust = _tick(policy, idx, p, pp, t, d.qpos, d.qvel,
                                                                         f_tip, f_ee, pstate, env, line, k_tick,
                                                                         exact=still)
            wind_new = wind if still else gusts.step(env.gust, wind, k_gust, p.control_dt)
            d_in = d.replace(ctrl=ctrl, xfrc_applied=d.xfrc_applied.at[base, :3].set(wind))
            zero = jp.zeros((), jp.int32)
            (d_new, n_unc, n_chg), _ = jax.lax.scan(physics, (d_in, zero, zero), None,
                                                    length=substeps, unroll=unroll)
            flags_new = update_flags(flags, health, p, idx, meas, d_new.qpos, d_new.qvel, f_tip, mu, info,
                                     _rotor_thrust(idx, d.actuator_force))
            flags_new = dataclasses.replace(flags_new, unconverged=flags.unconverged + n_unc,
                                            active_changes=flags.active_changes + n_chg)
            # A flipped or non-finite run stops at its last good state.
            keep = flags_new.done
            d_new = jax.tree.map(lambda a, b: jp.where(keep, a, b), d, d_new)
            pstate_new = jax.tree.map(lambda a, b: jp.where(keep, a, b), pstate, pstate_new)
            rec = sample(p, t, meas, f_tip, f_ee, d.actuator_force, info, flags_new, d.qpos, seen, ctrl)
            return (d_new, pstate_new, flags_new, k + 1, key, wind_new, line_new), {f: rec[f] for f in record}

        tick_fn = jax.checkpoint(tick) if remat else tick

        def chunks(pp, carry, first, n):
            def chunk(carry, i):
                carry, recs = jax.lax.scan(lambda c, _: tick_fn(pp, c), carry, None,
                                           length=ticks_per_sample)
                if progress is not None:  # about 50 reports a run: each one costs a host round trip
                    every = max(1, n_samples // 50)
                    report = ((i + 1) % every == 0) | (i + 1 == n_samples)
                    jax.lax.cond(report, lambda: jax.debug.callback(progress, i + 1), lambda: None)
                return carry, jax.tree.map(lambda x: x[-1], recs)
            return jax.lax.scan(chunk, carry, first + jp.arange(n))

        f_tip0 = wall_force_mjx(data0, tip_slot, tip_dim)
        line0 = sensing.DelayLine.filled(measure(idx, data0.qpos, data0.qvel, f_tip0,
                                                 wall_force_mjx(data0, ee_slot, ee_dim)))
        key, k_wind = jax.random.split(env.key)
        carry = (data0, pstate0, Flags.zero(), jp.zeros((), jp.int32), key,
                 gusts.stationary(env.gust, k_wind), line0)
        parts = []
        if frozen_samples:
            carry, tr = chunks(jax.lax.stop_gradient(pp), carry, 0, frozen_samples)
            parts.append(tr)
        if frozen_samples < n_samples:
            carry, tr = chunks(pp, carry, frozen_samples, n_samples - frozen_samples)
            parts.append(tr)
        trace = parts[0] if len(parts) == 1 else jax.tree.map(lambda *a: jp.concatenate(a), *parts)
        d, pstate, flags = carry[:3]
        return trace, (d, pstate, flags)

    return rollout


def with_tangent(tree, z):
    """``tree`` with ``0 * sum(z)`` added to its float leaves: the same values, but every
    float carry of the rollout's scans now holds a tangent from the start. JAX's forward
    mode and vmap of a scan iterate to a fixed point of which carries have tangents (are
    batched), tracing the body each time, and nested scans multiply those traces; with
    every carry live at entry each scan is traced once (about a third less tracing)."""
    e = 0.0 * jp.sum(z)
    return jax.tree.map(lambda x: x + e.astype(x.dtype) if jp.issubdtype(x.dtype, jp.floating) else x, tree)


def compile_and_run(fn, *args):
    """Compile a jitted ``fn`` for ``args``, run it once, and return
    (output as NumPy arrays, compile seconds, run seconds): the runners' timings."""
    import time

    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.tree.map(np.asarray, jax.block_until_ready(compiled(*args)))
    return out, compile_s, time.perf_counter() - t0


# ----------------------------------------------------------------------------- MuJoCo C
def rollout_c(built: Built, policy: Policy, p: Params, pp, qpos0, qvel0, pstate0,
              n_samples: int, ticks_per_sample: int, health: Health = Health(),
              progress: Callable | None = None, env: Env | None = None):
    """The same closed loop on the MuJoCo C engine (``mj_step``), float64.

    The controller, the sensing and the gusts are the same jitted functions the
    MJX rollout uses, from the same keys; only the physics engine differs.
    Returns a trace dict of NumPy arrays.
    """
    env = Env.quiet() if env is None else env
    m = built.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos0
    d.qvel[:] = qvel0
    mujoco.mj_forward(m, d)
    idx = built.idx
    pairs = [{m.geom(a).id, m.geom(b).id} for a, b in WALL_CONTACTS]
    mu = float(m.pair_friction[idx.tip_pair, 0]) if idx.tip_pair >= 0 else 0.0

    @jax.jit
    def step_ctrl(pp, t, qpos, qvel, f_tip, f_ee, pstate, line, key, wind):
        key, k_tick = jax.random.split(key)
        meas, seen, ctrl, pstate, info, line, k_gust = _tick(policy, idx, p, pp, t, qpos, qvel, f_tip, f_ee,
                                                             pstate, env, line, k_tick)
        return meas, seen, ctrl, pstate, info, line, key, gusts.step(env.gust, wind, k_gust, p.control_dt)

    @jax.jit
    def post(flags, meas, qpos, qvel, f_tip, f_ee, act_force, t, info, qpos_tick, seen, ctrl):
        flags = update_flags(flags, health, p, idx, meas, qpos, qvel, f_tip, mu, info,
                             _rotor_thrust(idx, act_force))
        return flags, sample(p, t, meas, f_tip, f_ee, act_force, info, flags, qpos_tick, seen, ctrl)

    @jax.jit
    def start(qpos, qvel, f_tip, f_ee):
        line = sensing.DelayLine.filled(measure(idx, qpos, qvel, f_tip, f_ee))
        key, k_wind = jax.random.split(env.key)
        return line, key, gusts.stationary(env.gust, k_wind)

    line, key, wind = start(d.qpos.copy(), d.qvel.copy(), *wall_forces_c(m, d, pairs))
    pstate = pstate0
    flags = Flags.zero()
    recs = []
    k = 0
    for i in range(n_samples):
        for _ in range(ticks_per_sample):
            f_tip, f_ee = wall_forces_c(m, d, pairs)
            t = k * p.control_dt
            k += 1
            meas, seen, ctrl, pstate_new, info, line_new, key, wind_new = step_ctrl(
                pp, np.float32(t), d.qpos.copy(), d.qvel.copy(), f_tip, f_ee, pstate, line, key, wind)
            qpos_tick, act_tick = d.qpos.copy(), d.actuator_force.copy()
            if not bool(flags.done):
                qpos_prev, qvel_prev, act_prev = d.qpos.copy(), d.qvel.copy(), d.act.copy()
                d.ctrl[:] = np.asarray(ctrl)
                d.xfrc_applied[idx.base_body, :3] = np.asarray(wind)
                for _ in range(p.substeps):
                    mujoco.mj_step(m, d)
            flags_new, rec = post(flags, meas, d.qpos.copy(), d.qvel.copy(), f_tip, f_ee, act_tick,
                                  t, info, qpos_tick, seen, ctrl)
            if bool(flags_new.done) and not bool(flags.done):
                d.qpos[:], d.qvel[:], d.act[:] = qpos_prev, qvel_prev, act_prev
                mujoco.mj_forward(m, d)
            if not bool(flags_new.done):
                pstate, line = pstate_new, line_new
            wind = wind_new
            flags = flags_new
        recs.append(jax.tree.map(np.asarray, rec))
        if progress is not None:
            progress(i + 1, n_samples)
    return {k: np.stack([r[k] for r in recs]) for k in recs[0]}
