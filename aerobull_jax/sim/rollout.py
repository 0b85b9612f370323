"""The controller tick both engines share (``_tick``) and the MJX rollout in one ``lax.scan``."""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jp
import numpy as np
from aerobull_jax._mjx import mjx

from aerobull_jax import aero, gusts, implicit, precision, sensing
from aerobull_jax.model import Built
from aerobull_jax.params import Params
from aerobull_jax.control.cascade import attitude_loop
from aerobull_jax.sim.contact import body_attitude, contact_dims, contact_slots, measure, tip_arm, wall_force_mjx
from aerobull_jax.sim.env import Env
from aerobull_jax.sim.health import Flags, Health, update_flags
from aerobull_jax.sim.trace import TRACE_FIELDS, sample


#: A policy tick: (tasks.base.PolicyParams, Params, t, Measurement, policy_state)
#:   -> (ctrl (nu,), new policy_state, tasks.base.PolicyInfo).
Policy = Callable


def _tick(policy, idx, p, pp, t, qpos, qvel, tip_force, ee_force, pstate, env, line, key, exact=False,
          imu=None):
    """One controller tick: (true measurement, the sensors' reading, ctrl, policy state, info,
    delay line, gust key). The controller reads the sensors ``delay`` ticks late; ``exact``
    (static) leaves out the sensing code: the controller reads the true state at once. ``imu``
    (``sensing.Imu``, a two-rate stack's) replaces the attitude and the body rates it reads: then
    only the motion-capture position and velocity come ``delay`` ticks late, and the encoders
    and the force gate at once."""
    k_noise, k_gust = jax.random.split(key)
    meas = measure(idx, qpos, qvel, tip_force, ee_force, tip_arm(p))
    if exact:
        seen = late = meas
    else:
        seen = sensing.corrupt(meas, env.noise, env.noise_scale, k_noise)
        late, line = sensing.delayed(line, seen, env.delay)
    if imu is not None:
        late = dataclasses.replace(seen, p=late.p, v=late.v, R=imu.R, omega=imu.omega)
        seen = dataclasses.replace(seen, R=imu.R, omega=imu.omega)  # the trace logs what the loop read
    ctrl, pstate, info = policy(pp, p, t, late, pstate)
    if imu is not None and info.setpoint is None:
        raise ValueError("the two-rate stack (Params.attitude_hz) needs a policy whose PolicyInfo carries "
                         "control.cascade's setpoint")
    return meas, seen, ctrl, pstate, info, line, k_gust


#: the IMU's noise stream of a tick, folded off the tick's key (whose own streams stay as they are)
IMU_STREAM = 0x1A5


def imu_key(k_tick, j):
    """The key of the IMU's reading on physics step ``j`` of the tick whose key is ``k_tick``."""
    return jax.random.fold_in(jax.random.fold_in(k_tick, IMU_STREAM), j)


def _imu(idx, p, env, qpos, qvel, key, line, exact=False):
    """The IMU's reading of this physics step, ``env.imu_delay`` steps late: (reading, line)."""
    R, omega = body_attitude(idx, qpos, qvel)
    if exact:
        return sensing.Imu(R=R, omega=omega), line
    imu = sensing.imu_reading(R, omega, env.noise, env.noise_scale, p.attitude_hz / p.control_hz, key)
    return sensing.delayed(line, imu, env.imu_delay)


def _fast(idx, p, pp, ctrl, pstate, imu, sp, j):
    """A two-rate stack's attitude loop on physics step ``j`` > 0 of a tick: the rotor and tilt
    commands of ``ctrl`` from the IMU and the tick's set-point ``sp`` (``PolicyInfo.setpoint``);
    the loop's state is the policy state's ``cascade`` (``control.cascade.CascadeState``). Its
    ``thrust_prev``, the momentum observer's input, becomes the mean command of the tick so far:
    the observer integrates one command per tick."""
    cst = pstate.cascade
    thrust, alpha_ref, new = attitude_loop(pp.gains, p, imu.R, imu.omega, sp, cst, p.attitude_dt)
    mean = cst.thrust_prev + (thrust - cst.thrust_prev) / (jp.asarray(j, thrust.dtype) + 1.0)
    ctrl = ctrl.at[jp.asarray(idx.act_rotor)].set(thrust).at[idx.act_tilt].set(alpha_ref)
    return ctrl, dataclasses.replace(pstate, cascade=dataclasses.replace(new, thrust_prev=mean))


def air_wrench(p, meas, wind, com):
    """(6,): the wind's drag on the base as ``xfrc_applied`` takes it (force, then moment about
    the base CoM ``com``, world axes), from the true attitude and velocity of this tick
    (``aero.drag``); held over the tick's physics steps."""
    f, moment = aero.drag(p, meas.R, meas.v, wind, com)
    return jp.concatenate([f, moment])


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
    model is an argument, so a stack of variants (``model_fields.stack_models``) can be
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
    wind (its drag on the base, ``air_wrench``); None is ``Env.quiet()``, exact measurements in
    still air. ``still=True`` leaves the sensing, wind and drag code out of the program altogether (``env`` is then ignored): the same
    values as ``Env.quiet()``, a smaller program to compile and differentiate.
    With ``Params.two_rate`` (``attitude_hz`` the physics rate) the attitude loop and the
    allocation also run on each remaining physics step of a tick, on the IMU (``_imu``,
    ``_fast``); the C oracle runs the same loop.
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
    ell = idx.elliptic_cone  # the efc rows' layout of a contact (static)
    tip_pair = idx.tip_pair

    base = idx.base_body

    def rollout(mx: mjx.Model, p: Params, pp, data0: mjx.Data, pstate0, env: Env | None = None):
        env = Env.quiet() if env is None else env
        substeps = p.substeps
        two_rate = p.two_rate  # static: the attitude loop at the physics rate, on the IMU
        mu = mx.pair_friction[tip_pair, 0] if tip_pair >= 0 else jp.zeros(())

        def physics(carry, _):
            d, n_unc, n_chg = carry
            d, info = mj_step(mx, d)
            return (d, n_unc + info["unconverged"], n_chg + info["active_changed"]), None

        def tick(pp, carry):
            d, pstate, flags, k, key, wind, line = carry
            t = k * p.control_dt
            f_tip = wall_force_mjx(d, tip_slot, tip_dim, elliptic=ell)
            f_ee = wall_force_mjx(d, ee_slot, ee_dim, elliptic=ell)
            key, k_tick = jax.random.split(key)
            zero = jp.zeros((), jp.int32)
            if two_rate:  # the attitude loop reads the IMU, on this step and every later one of the tick
                line, line_imu = line
                lines_old = (line, line_imu)
                imu, line_imu = _imu(idx, p, env, d.qpos, d.qvel, imu_key(k_tick, 0), line_imu, still)
            meas, seen, ctrl, pstate_new, info, line_new, k_gust = _tick(policy, idx, p, pp, t, d.qpos, d.qvel,
                                                                         f_tip, f_ee, pstate, env, line, k_tick,
                                                                         exact=still, imu=imu if two_rate else None)
            if still:
                wind_new, d_in = wind, d.replace(ctrl=ctrl)
            else:
                wind_new = gusts.step(env.gust, wind, k_gust, p.control_dt)
                d_in = d.replace(ctrl=ctrl, xfrc_applied=d.xfrc_applied.at[base].set(
                    air_wrench(p, meas, wind, mx.body_ipos[base])))
            if two_rate:
                def physics_fast(carry, j):
                    d, ps, li, n_unc, n_chg, total = carry
                    reading, li_j = _imu(idx, p, env, d.qpos, d.qvel, imu_key(k_tick, j), li, still)
                    ctrl_j, ps_j = _fast(idx, p, pp, d.ctrl, ps, reading, info.setpoint, j)
                    later = j > 0  # the tick itself ran the loop on step 0
                    sel = lambda a, b: jax.tree.map(lambda x, y: jp.where(later, x, y), a, b)  # noqa: E731
                    u = jp.where(later, ctrl_j, d.ctrl)
                    d, solved = mj_step(mx, d.replace(ctrl=u))
                    return (d, sel(ps_j, ps), sel(li_j, li), n_unc + solved["unconverged"],
                            n_chg + solved["active_changed"], total + u), None

                (d_new, pstate_new, line_imu, n_unc, n_chg, total), _ = jax.lax.scan(
                    physics_fast, (d_in, pstate_new, line_imu, zero, zero, jp.zeros_like(ctrl)), jp.arange(substeps),
                    unroll=unroll)
                line_new = (line_new, line_imu)
                ctrl_mean = total / substeps
            else:
                ctrl_mean = ctrl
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
            if two_rate:  # and so do its reading lines (as in the C oracle)
                line_new = jax.tree.map(lambda a, b: jp.where(keep, a, b), lines_old, line_new)
            rec = sample(p, t, meas, f_tip, f_ee, d.actuator_force, info, flags_new, d.qpos, seen, ctrl, ctrl_mean)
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

        f_tip0 = wall_force_mjx(data0, tip_slot, tip_dim, elliptic=ell)
        line0 = sensing.DelayLine.filled(measure(idx, data0.qpos, data0.qvel, f_tip0,
                                                 wall_force_mjx(data0, ee_slot, ee_dim, elliptic=ell), tip_arm(p)))
        if two_rate:
            line0 = (line0, sensing.DelayLine.filled(sensing.Imu(*body_attitude(idx, data0.qpos, data0.qvel)),
                                                     sensing.MAX_IMU_DELAY))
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

    # float32 products in float32 on a GPU too (TF32 breaks the solver at a stiff friction)
    return precision.full(rollout)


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
