"""Control of the 2-DoF arm, decentralized from the flight controller (seed Sec. VI-B).

Joint-space PD positions the arm. Jacobian-transpose force control with gravity
compensation then makes the end effector push on the wall (Siciliano et al.,
the seed's [siciliano]): ``tau = J^T F + g(q) - K_d qd``. Here F is the force
the end effector exerts, F_x the commanded normal force, and F_z a stiffness
that holds the contact height. The flight controller knows nothing of the arm.

Geometry is the plate frame's x-z plane, relative to the shoulder. Both hinges
turn about +y_B, so the angle q takes a beam from +x_B toward -z_B:
``elbow = L1 (cos q1, -sin q1)``, ``ee = elbow + L2 (cos q12, -sin q12)``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.params import G


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ArmModel:
    """The arm controller's model of its own arm (SI units)."""

    L1: jax.Array  # m
    L2: jax.Array  # m
    m_link: jax.Array  # kg, each beam, mass at its middle
    m_tool: jax.Array  # kg, at the end effector


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ArmGains:
    omega: jax.Array = dataclasses.field(default_factory=lambda: jp.array(12.0))  # rad/s, PD bandwidth
    zeta: jax.Array = dataclasses.field(default_factory=lambda: jp.array(1.0))  # -, PD damping ratio
    D_x: jax.Array = dataclasses.field(default_factory=lambda: jp.array(3.0))  # N s/m, EE damping along x
    K_z: jax.Array = dataclasses.field(default_factory=lambda: jp.array(60.0))  # N/m, EE height stiffness
    D_z: jax.Array = dataclasses.field(default_factory=lambda: jp.array(3.0))  # N s/m
    tau_max: jax.Array = dataclasses.field(default_factory=lambda: jp.array(1.5))  # N m, servo limit


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ArmReference:
    force_mode: jax.Array  # () bool: Jacobian-transpose force control, else joint PD
    q: jax.Array  # (2,) rad, joint set-point (PD mode)
    f_push: jax.Array  # () N, normal force on the wall along +x_B (force mode)
    z: jax.Array  # () m, EE height set-point relative to the shoulder (force mode)


def fk(arm: ArmModel, q):
    """(elbow (2,), ee (2,), J (2, 2)) in the plate x-z plane, relative to the shoulder."""
    q1, q12 = q[0], q[0] + q[1]
    elbow = arm.L1 * jp.array([jp.cos(q1), -jp.sin(q1)])
    ee = elbow + arm.L2 * jp.array([jp.cos(q12), -jp.sin(q12)])
    J = jp.array([
        [-arm.L1 * jp.sin(q1) - arm.L2 * jp.sin(q12), -arm.L2 * jp.sin(q12)],
        [-arm.L1 * jp.cos(q1) - arm.L2 * jp.cos(q12), -arm.L2 * jp.cos(q12)],
    ])
    return elbow, ee, J


def gravity_torque(arm: ArmModel, q, g_xz):
    """N m, joint torques that hold the arm still against gravity g_xz (m/s^2, plate x-z)."""
    q1, q12 = q[0], q[0] + q[1]
    # derivatives of the beams' unit vectors (cos q, -sin q) with respect to their angles
    d1 = jp.array([-jp.sin(q1), -jp.cos(q1)])
    d2 = jp.array([-jp.sin(q12), -jp.cos(q12)])
    # Jacobians of the three point masses: beam 1 middle, beam 2 middle, tool.
    J1 = jp.stack([0.5 * arm.L1 * d1, jp.zeros(2)], axis=1)
    J2 = jp.stack([arm.L1 * d1 + 0.5 * arm.L2 * d2, 0.5 * arm.L2 * d2], axis=1)
    J3 = jp.stack([arm.L1 * d1 + arm.L2 * d2, arm.L2 * d2], axis=1)
    hold = -g_xz  # force per kg that cancels gravity
    return (arm.m_link * J1.T @ hold + arm.m_link * J2.T @ hold + arm.m_tool * J3.T @ hold)


def inertia_diag(arm: ArmModel, q):
    """kg m^2, diagonal of the arm's joint-space inertia (point masses)."""
    elbow, ee, _ = fk(arm, q)
    mid2 = elbow + 0.5 * (ee - elbow)
    m11 = (arm.m_link * (0.5 * arm.L1) ** 2 + arm.m_link * jp.sum(mid2 * mid2)
           + arm.m_tool * jp.sum(ee * ee))
    m22 = arm.m_link * (0.5 * arm.L2) ** 2 + arm.m_tool * arm.L2 ** 2
    return jp.array([m11, m22]) + 1e-4  # plus the servos' armature


def ik(arm: ArmModel, target):
    """Elbow-down joint angles (rad) that put the EE at ``target`` (m, relative to the shoulder).

    A target out of reach is pulled onto the workspace boundary. The acos and
    atan2 arguments are guarded, so the gradient is finite everywhere.
    """
    x, z = target[0], target[1]
    r2 = jp.maximum(x * x + z * z, 1e-8)
    c2 = (r2 - arm.L1 ** 2 - arm.L2 ** 2) / (2 * arm.L1 * arm.L2)
    c2 = jp.clip(c2, -1.0 + 1e-6, 1.0 - 1e-6)
    th2 = jp.arccos(c2)  # > 0: elbow below the shoulder-EE line
    th1 = jp.arctan2(z, x) - jp.arctan2(arm.L2 * jp.sin(th2), arm.L1 + arm.L2 * jp.cos(th2))
    return jp.array([-th1, -th2])


def arm_control(gains: ArmGains, arm: ArmModel, q, qd, R, ref: ArmReference):
    """Joint torques (2,) in N m, saturated at ``tau_max``.

    ``R`` is the body attitude; gravity compensation uses gravity seen in the
    body frame, so it stays right when the vehicle pitches.
    """
    g_body = R.T @ jp.array([0.0, 0.0, -G])
    g_xz = jp.array([g_body[0], g_body[2]])
    tau_g = gravity_torque(arm, q, g_xz)
    M = inertia_diag(arm, q)
    Kp = gains.omega ** 2 * M
    Kd = 2 * gains.zeta * gains.omega * M
    tau_pd = Kp * (ref.q - q) - Kd * qd
    _, ee, J = fk(arm, q)
    v_ee = J @ qd
    F = jp.array([ref.f_push - gains.D_x * v_ee[0], gains.K_z * (ref.z - ee[1]) - gains.D_z * v_ee[1]])
    tau_f = J.T @ F - 0.2 * Kd * qd
    tau = jp.where(ref.force_mode, tau_f, tau_pd) + tau_g
    return jp.clip(tau, -gains.tau_max, gains.tau_max)
