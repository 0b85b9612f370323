"""The full cascade of the seed's Fig. 6: impedance -> attitude -> allocation, plus the
PI self-displacement of the plate. One pure function of (gains, params, measurement,
reference, state) that returns (command, new state)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.control.allocation import allocate, unclipped_tilt
from aerobull_jax.control.arm import ArmGains
from aerobull_jax.control.attitude import AttitudeGains, attitude
from aerobull_jax.control.impedance import ImpedanceGains, impedance
from aerobull_jax.control.lean import lean_moment
from aerobull_jax.control.observer import ObserverGains, ObserverState, observe
from aerobull_jax.control.self_displacement import (SelfDisplacementGains, SelfDisplacementState,
                                                    self_displacement)
from aerobull_jax.control.types import Measurement, Reference, rate_limit
from aerobull_jax.params import Params


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Gains:
    """Every controller gain, as pytree leaves (vmap and differentiate over them)."""

    impedance: ImpedanceGains = dataclasses.field(default_factory=ImpedanceGains)
    attitude: AttitudeGains = dataclasses.field(default_factory=AttitudeGains)
    sd: SelfDisplacementGains = dataclasses.field(default_factory=SelfDisplacementGains)
    arm: ArmGains = dataclasses.field(default_factory=ArmGains)  # the arm's own, decentralized loop
    observer: ObserverGains = dataclasses.field(default_factory=ObserverGains)
    # the contact gate reads an ideal tip load cell (True) or the momentum observer (False, the
    # seed's vehicle, which has no force sensor)
    load_cell: jax.Array = dataclasses.field(default_factory=lambda: jp.asarray(False))

    def with_gate(self, load_cell: bool) -> "Gains":
        return dataclasses.replace(self, load_cell=jp.asarray(bool(load_cell)))

    def with_sd(self, k_alpha=None, k_alpha_i=None) -> "Gains":
        sd = self.sd
        if k_alpha is not None:
            sd = dataclasses.replace(sd, k_alpha=jp.asarray(k_alpha, dtype=float))
        if k_alpha_i is not None:
            sd = dataclasses.replace(sd, k_alpha_i=jp.asarray(k_alpha_i, dtype=float))
        return dataclasses.replace(self, sd=sd)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Setpoint:
    """What a tick hands the attitude loop, held until the next tick (a two-rate stack's)."""

    F_world: jax.Array  # (3,) N, the impedance loop's force, world frame
    yaw: jax.Array  # () rad
    T_back_max: jax.Array  # () N, cap on the back group's thrust
    d: jax.Array  # () m, the CoM displacement the controller believes in, (m_S/m) l (eq. (4))
    # (3,) N m, body torque fed forward: the lean's friction moment, cancelled (control.lean);
    # None (static): none in the program
    tau_ff: jax.Array | None = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CascadeState:
    z_int: jax.Array  # N, altitude integral
    e_int: jax.Array  # (3,) rad s, attitude integral
    alpha_ref: jax.Array  # rad, rate-limited servo command
    sd: SelfDisplacementState
    obs: ObserverState  # the momentum observer of the external force
    thrust_prev: jax.Array  # (8,) N, the last tick's rotor commands (the observer's input)

    @staticmethod
    def zero():
        return CascadeState(z_int=jp.zeros(()), e_int=jp.zeros(3), alpha_ref=jp.zeros(()),
                            sd=SelfDisplacementState.zero(), obs=ObserverState.zero(), thrust_prev=jp.zeros(8))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Command:
    thrust: jax.Array  # (8,) N, rotors 1..8
    alpha: jax.Array  # () rad, servo set-point
    l: jax.Array  # () m, plate set-point
    sp: Setpoint  # the attitude loop's set-point of this tick (a two-rate rollout runs the loop on it)


def contact_gate(gains: Gains, p: Params, meas: Measurement, state: CascadeState):
    """The measurement the contact gate reads, and the observer's new state.

    With ``gains.load_cell`` the tip's normal force is the load cell's; otherwise it is
    the momentum observer's estimate (``control.observer``), from what the vehicle knows.
    """
    f_obs, obs = observe(gains.observer, p, meas, state.thrust_prev, state.obs)
    f_n = jp.where(gains.load_cell, meas.f_n, f_obs)
    return dataclasses.replace(meas, f_n=f_n), dataclasses.replace(state, obs=obs)


def cascade(gains: Gains, p: Params, meas: Measurement, ref: Reference, state: CascadeState):
    """One control tick (100 Hz): returns (Command, new CascadeState).

    The attitude loop runs once here, on this tick's measurement, for ``Params.attitude_dt``; a
    two-rate rollout (``Params.attitude_hz`` the physics rate) runs it again on every other
    physics step of the tick (``attitude_loop``), on the IMU, from the command's set-point."""
    F_world, z_int = impedance(gains.impedance, p, meas, ref, state.z_int)
    # The allocation uses the CoM the controller believes in: d = (m_S/m) l (eq. (4)).
    d = p.m_S / p.m * meas.l
    tau_ff = None if ref.lean is None else lean_moment(p, meas.R, d, ref.lean)
    wrench, e_int = attitude(gains.attitude, p, meas, (F_world, ref.yaw), state.e_int, p.attitude_dt, tau_ff)
    # the back pairs take yaw at the tilt the servo was last sent to (allocation.back_yaw)
    alloc = allocate(p, wrench, d, ref.T_back_max, state.alpha_ref)
    alpha_ref = rate_limit(state.alpha_ref, alloc.alpha, p.alpha_rate, p.attitude_dt)
    l_ref, sd = self_displacement(gains.sd, p, meas, ref, state.sd, unclipped_tilt(alloc.virtual))
    sp = Setpoint(F_world=F_world, yaw=jp.asarray(ref.yaw, F_world.dtype), T_back_max=ref.T_back_max, d=d,
                  tau_ff=tau_ff)
    cmd = Command(thrust=alloc.thrust, alpha=alpha_ref, l=l_ref, sp=sp)
    return cmd, CascadeState(z_int=z_int, e_int=e_int, alpha_ref=alpha_ref, sd=sd, obs=state.obs,
                             thrust_prev=alloc.thrust)


def attitude_loop(gains: Gains, p: Params, R, omega, sp: Setpoint, state: CascadeState, dt):
    """The attitude and rate loop and the allocation for one period ``dt`` (s), as ``cascade``
    runs them: (rotor thrusts (8,) N, rate-limited tilt command rad, the state with its attitude
    integral, tilt command and last thrusts). ``R`` and ``omega`` are what the loop reads of the
    attitude and the body rates: the IMU's, in a two-rate rollout."""
    meas = Measurement(p=jp.zeros(3), R=R, v=jp.zeros(3), omega=omega, alpha=jp.zeros(()), l=jp.zeros(()),
                       f_n=jp.zeros(()), q_arm=jp.zeros(2), qd_arm=jp.zeros(2), f_ee=jp.zeros(()))
    wrench, e_int = attitude(gains.attitude, p, meas, (sp.F_world, sp.yaw), state.e_int, dt, sp.tau_ff)
    alloc = allocate(p, wrench, sp.d, sp.T_back_max, state.alpha_ref)
    alpha_ref = rate_limit(state.alpha_ref, alloc.alpha, p.alpha_rate, dt)
    return alloc.thrust, alpha_ref, dataclasses.replace(state, e_int=e_int, alpha_ref=alpha_ref,
                                                        thrust_prev=alloc.thrust)
