"""The MuJoCo C engine as an oracle: the same closed loop as the MJX rollout, on ``mj_step``."""

from __future__ import annotations

from typing import Callable

import jax
import mujoco
import numpy as np

from aerobull_jax import gusts, sensing
from aerobull_jax.model import Built
from aerobull_jax.params import Params
from aerobull_jax.sim.contact import WALL_CONTACTS, body_attitude, measure, tip_arm, wall_forces_c
from aerobull_jax.sim.env import Env
from aerobull_jax.sim.health import Flags, Health, update_flags
from aerobull_jax.sim.rollout import Policy, _fast, _imu, _rotor_thrust, _tick, air_wrench, imu_key
from aerobull_jax.sim.trace import sample


def rollout_c(built: Built, policy: Policy, p: Params, pp, qpos0, qvel0, pstate0,
              n_samples: int, ticks_per_sample: int, health: Health = Health(),
              progress: Callable | None = None, env: Env | None = None):
    """The same closed loop on the MuJoCo C engine (``mj_step``), float64.

    The controller, the sensing, the wind and its drag are the same jitted functions the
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
    mu = np.float32(m.pair_friction[idx.tip_pair, 0] if idx.tip_pair >= 0 else 0.0)

    two_rate = p.two_rate  # the attitude loop at the physics rate, on the IMU (as sim.make_rollout)
    # Params, the env and the friction are arguments, not constants of the programs: the programs of
    # one policy and one stack are then the same for every run, and a second run (or process) loads
    # them from the compilation cache instead of compiling them again

    @jax.jit
    def step_ctrl(p, env, pp, t, qpos, qvel, f_tip, f_ee, pstate, line, key, wind, com):
        key, k_tick = jax.random.split(key)
        imu = None
        if two_rate:
            line, line_imu = line
            imu, line_imu = _imu(idx, p, env, qpos, qvel, imu_key(k_tick, 0), line_imu)
        meas, seen, ctrl, pstate, info, line, k_gust = _tick(policy, idx, p, pp, t, qpos, qvel, f_tip, f_ee,
                                                             pstate, env, line, k_tick, imu=imu)
        if two_rate:
            line = (line, line_imu)
        return (meas, seen, ctrl, pstate, info, line, key, gusts.step(env.gust, wind, k_gust, p.control_dt), k_tick,
                air_wrench(p, meas, wind, com))

    @jax.jit
    def fast(p, env, pp, ctrl, qpos, qvel, pstate, line, k_tick, j, sp):
        """A two-rate stack's attitude loop on physics step j > 0 of the tick."""
        line_m, line_imu = line
        imu, line_imu = _imu(idx, p, env, qpos, qvel, imu_key(k_tick, j), line_imu)
        ctrl, pstate = _fast(idx, p, pp, ctrl, pstate, imu, sp, j)
        return ctrl, pstate, (line_m, line_imu)

    @jax.jit
    def post(p, mu, flags, meas, qpos, qvel, f_tip, f_ee, act_force, t, info, qpos_tick, seen, ctrl, ctrl_mean):
        flags = update_flags(flags, health, p, idx, meas, qpos, qvel, f_tip, mu, info,
                             _rotor_thrust(idx, act_force))
        return flags, sample(p, t, meas, f_tip, f_ee, act_force, info, flags, qpos_tick, seen, ctrl, ctrl_mean)

    @jax.jit
    def start(p, env, qpos, qvel, f_tip, f_ee):
        line = sensing.DelayLine.filled(measure(idx, qpos, qvel, f_tip, f_ee, tip_arm(p)))
        if two_rate:
            line = (line, sensing.DelayLine.filled(sensing.Imu(*body_attitude(idx, qpos, qvel)), sensing.MAX_IMU_DELAY))
        key, k_wind = jax.random.split(env.key)
        return line, key, gusts.stationary(env.gust, k_wind)

    com = np.asarray(m.body_ipos[idx.base_body], np.float32)  # the base's CoM in its frame (a variant's own)
    # placed once: a Python float is converted on every call (Params has 45 of them), and these
    # programs run six times a tick; a placed scalar keeps its weak type, so the programs are the same
    p_in, env, pp, mu, com = jax.device_put((p, env, pp, mu, com))
    line, key, wind = start(p_in, env, d.qpos.copy(), d.qvel.copy(), *wall_forces_c(m, d, pairs))
    pstate = pstate0
    flags = Flags.zero()
    recs = []
    k = 0
    for i in range(n_samples):
        for _ in range(ticks_per_sample):
            f_tip, f_ee = wall_forces_c(m, d, pairs)
            t = k * p.control_dt
            k += 1
            meas, seen, ctrl, pstate_new, info, line_new, key, wind_new, k_tick, wrench = step_ctrl(
                p_in, env, pp, np.float32(t), d.qpos.copy(), d.qvel.copy(), f_tip, f_ee, pstate, line, key, wind, com)
            qpos_tick, act_tick = d.qpos.copy(), d.actuator_force.copy()
            if not bool(flags.done):
                qpos_prev, qvel_prev, act_prev = d.qpos.copy(), d.qvel.copy(), d.act.copy()
                d.ctrl[:] = np.asarray(ctrl)
                d.xfrc_applied[idx.base_body] = np.asarray(wrench)
                total = np.zeros(m.nu)  # the controls of every physics step, for the tick's mean
                for j in range(p.substeps):
                    if two_rate and j > 0:
                        ctrl_j, pstate_new, line_new = fast(p_in, env, pp, d.ctrl.copy(), d.qpos.copy(), d.qvel.copy(),
                                                            pstate_new, line_new, k_tick, j, info.setpoint)
                        d.ctrl[:] = np.asarray(ctrl_j)
                    total += d.ctrl
                    mujoco.mj_step(m, d)
                ctrl_mean = (total / p.substeps).astype(np.float32)
            else:
                ctrl_mean = np.asarray(ctrl)
            flags_new, rec = post(p_in, mu, flags, meas, d.qpos.copy(), d.qvel.copy(), f_tip, f_ee, act_tick,
                                  t, info, qpos_tick, seen, ctrl, ctrl_mean)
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
