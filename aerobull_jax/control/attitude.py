"""Low-level attitude controller: geometric PID on SO(3) (Goodarzi, Lee & Lee 2013,
the seed's [lee2013]).

The vehicle makes its forward force with the back-rotor tilt, so it holds pitch at
0 while pushing, and rolls only to make lateral force, as a quadrotor does.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.control.types import Measurement, safe_atan2, vee
from aerobull_jax.params import Params


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class AttitudeGains:
    K_R: jax.Array = dataclasses.field(default_factory=lambda: jp.array([5.0, 5.0, 2.0]))  # N m/rad
    K_W: jax.Array = dataclasses.field(default_factory=lambda: jp.array([0.7, 0.6, 0.5]))  # N m s/rad
    K_I: jax.Array = dataclasses.field(default_factory=lambda: jp.array([2.0, 2.0, 0.5]))  # N m/(rad s)
    # N m, integral bound (chosen): against the wall the integral carries the arm's moment and the
    # free-flight model's error about the push's moment, up to 1.2 + 1.0 N m in the Fig. 8 study
    i_max: jax.Array = dataclasses.field(default_factory=lambda: jp.array(2.5))
    J: jax.Array = dataclasses.field(default_factory=lambda: jp.array([0.035, 0.032, 0.06]))  # kg m^2


def desired_rotation(F_world, yaw):
    """Level pitch, the commanded yaw, and the roll that tilts thrust toward F_y."""
    c, s = jp.cos(yaw), jp.sin(yaw)
    Rz = jp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    Fy = -s * F_world[0] + c * F_world[1]  # lateral force in the yaw frame
    phi = safe_atan2(-Fy, jp.maximum(F_world[2], 1e-3))
    cp, sp = jp.cos(phi), jp.sin(phi)
    Rx = jp.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    return Rz @ Rx


def attitude(gains: AttitudeGains, p: Params, meas: Measurement, ref, e_int, dt=None, tau_ff=None):
    """Body wrench (5,) [Fx, Fz, tau_x, tau_y, tau_z] and the new integral of e_R.

    ``ref`` is ``(F_world, yaw)``. The body force is F_world seen in the body
    frame: Fx goes to the tilting rotors, Fz to all of them. ``dt`` (s) is the loop's
    period (default the control period). ``tau_ff`` (3,) N m is added to the torque (a known
    disturbance cancelled: the lean's friction moment).
    """
    dt = p.control_dt if dt is None else dt
    F_world, yaw = ref
    R = meas.R
    R_d = desired_rotation(F_world, yaw)
    e_R = 0.5 * vee(R_d.T @ R - R.T @ R_d)
    e_W = meas.omega  # the set-point's angular rate is 0
    e_int = jp.clip(e_int + e_R * dt, -gains.i_max / jp.maximum(gains.K_I, 1e-6),
                    gains.i_max / jp.maximum(gains.K_I, 1e-6))
    J = gains.J
    tau = -gains.K_R * e_R - gains.K_W * e_W - gains.K_I * e_int + jp.cross(meas.omega, J * meas.omega)
    if tau_ff is not None:
        tau = tau + tau_ff
    f_body = R.T @ F_world
    return jp.array([f_body[0], f_body[2], tau[0], tau[1], tau[2]]), e_int
