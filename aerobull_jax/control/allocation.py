"""Control allocation: desired body wrench -> 8 rotor thrusts and the common tilt alpha.

The vehicle has 5 actuated DoF: it makes Fx with the back rotors' tilt, Fz,
and the three torques; Fy is left to the attitude loop (roll). The allocation
works in five virtual inputs

    v = [F_f, V_b, H, F_roll, delta]

- F_f: total front thrust (rotors 1, 2, 6, 7, along +z_B)
- V_b, H: vertical and horizontal parts of the total back thrust; with all four
  back rotors at one tilt, ``alpha = atan2(H, V_b)`` and ``T_b = |(H, V_b)|``
- F_roll = F_left - F_right of the two front pairs (rolling moment)
- delta: thrust moved from the top to the bottom rotor in each front coaxial
  pair, in the direction that makes positive yaw drag torque

and the wrench about the CoM, which sits at (d, 0, 0) in the body frame.
The rotor planes and the frame tip are h_r above it. The map is linear:
``allocation_matrix``.

Yaw has a second lever (``back_yaw``): a thrust difference Y_b between the left and
the right back pair. At tilt alpha it yaws by -W sin(alpha) Y_b (and rolls by
W cos(alpha) Y_b, which F_roll takes back). The front pairs' drag torque, 4 k_tau per
N of delta, is about 0.15 N m at full authority; pushing on a wall at alpha = 90 deg, a
lateral gust of 1 N about the tip 0.38 m ahead asks for more. Y_b and delta share the
yaw moment by least squares (both in N), so the back pairs carry most of it once they
tilt, and none in hover. The tilt it reads is the one last sent to the servo.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.params import Params

EPS = 1e-9


def allocation_matrix(d, p: Params):
    """The 5x5 matrix A(d) with ``[Fx, Fz, tau_x, tau_y, tau_z] = A(d) v``.

    The geometry is that of the seed's Fig. 4: front rotors at x = +L, back rotors at
    x = -L, pairs at y = +-W, thrust lines h_r above the CoM. The CoM is displaced
    by d along x_B, so the moment arms are L - d (front) and L + d (back).

    ==========  ======  ======  ====  ======  =========
    row         F_f     V_b     H     F_roll  delta
    ==========  ======  ======  ====  ======  =========
    Fx          0       0       1     0       0
    Fz          1       1       0     0       0
    tau_x       0       0       0     W       0
    tau_y       -(L-d)  L+d     h_r   0       0
    tau_z       0       0       0     0       4 k_tau
    ==========  ======  ======  ====  ======  =========

    tau_y: the front thrust ahead of the CoM pitches the nose up (negative about
    y_B), the back thrust behind it pitches it down, and the forward back thrust
    above the CoM pitches it down too. tau_z: in each front pair the two rotors
    spin in opposite directions. Moving delta from one to the other changes
    the pair's drag torque by 2 k_tau delta. The back pairs share their thrust
    evenly, so their drag torques cancel at any alpha.
    """
    L, W, h, k = p.L, p.W, p.h_r, p.k_tau
    z = jp.zeros_like(d)
    one = jp.ones_like(d)
    return jp.array([
        [z, z, one, z, z],
        [one, one, z, z, z],
        [z, z, z, W * one, z],
        [-(L - d), L + d, h * one, z, z],
        [z, z, z, z, 4 * k * one],
    ])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Allocation:
    """Output of ``allocate``: thrusts in N for rotors 1..8, tilt alpha in rad."""

    thrust: jax.Array  # (8,) N, rotor 1..8
    alpha: jax.Array  # () rad
    virtual: jax.Array  # (5,) the virtual inputs v, before saturation


def _sqrt_pos(x):
    """sqrt(x) for x > 0, else 0, with a finite gradient everywhere."""
    pos = x > 0
    return jp.where(pos, jp.sqrt(jp.where(pos, x, 1.0)), 0.0)


def cap_back_thrust(p: Params, wrench, d, v, T_max):
    """The virtual inputs ``v`` with the back group's total thrust |(H, V_b)| held to T_max (N).

    Where the unconstrained solution asks for more, the Fz and tau_y rows of the
    allocation are solved again with the horizontal part H as the unknown that
    gives: ``F_f + V_b = Fz`` and ``-(L-d) F_f + (L+d) V_b + h_r H = tau_y`` give
    ``V_b = a - b H``, and ``V_b^2 + H^2 = T_max^2`` then fixes H >= 0. So the
    commanded moment is kept, and the push gets what T_max leaves: the trade-off
    of seed eqs. (3) and (7), with T2 = T_max. Where even H = 0 cannot give the
    asked V_b, V_b is clipped to T_max.
    """
    F_f, V_b, H, F_roll, delta = v
    Fz, tau_y = wrench[1], wrench[3]
    a = (tau_y + (p.L - d) * Fz) / (2 * p.L)
    b = p.h_r / (2 * p.L)
    # (1 + b^2) H^2 - 2 a b H + a^2 - T^2 = 0
    disc = (a * b) ** 2 - (1 + b * b) * (a * a - T_max * T_max)
    H_c = jp.maximum((a * b + _sqrt_pos(disc)) / (1 + b * b), 0.0)
    V_c = jp.where(disc > 0, a - b * H_c, jp.clip(a, -T_max, T_max))
    H_c = jp.where(disc > 0, H_c, 0.0)
    over = H * H + V_b * V_b > T_max * T_max
    V_new = jp.where(over, V_c, V_b)
    H_new = jp.where(over, jp.sign(H) * H_c, H)
    F_new = jp.where(over, Fz - V_new, F_f)
    return jp.stack([F_new, V_new, H_new, F_roll, delta])


def unclipped_tilt(v):
    """rad, the back group's tilt that the virtual inputs ``v`` (``Allocation.virtual``) ask:
    atan2(H, V_b), past 90 deg when V_b < 0 (the back group would pull down: the CoM is past the
    front rotors). Guarded: 0, with a finite gradient, when no back thrust is asked."""
    _, V_b, H, _, _ = v
    small = H * H + V_b * V_b < EPS
    return jp.where(small, 0.0, jp.arctan2(jp.where(small, 0.0, H), jp.where(small, 1.0, V_b)))


def back_yaw(p: Params, wrench, alpha_now):
    """(Y_b, wrench left to the five inputs): the back pairs' left-right thrust difference Y_b (N)
    that takes the yaw moment, split with the front pairs' drag torque by least squares of the two
    (N each): at tilt alpha, Y_b makes tau_z = -W sin(alpha) Y_b and tau_x = W cos(alpha) Y_b,
    against 4 k_tau per N of delta."""
    a, b = 4 * p.k_tau, -p.W * jp.sin(alpha_now)
    Y_b = b * wrench[4] / (a * a + b * b)
    rest = wrench.at[2].add(-p.W * jp.cos(alpha_now) * Y_b).at[4].add(-b * Y_b)
    return Y_b, rest


def allocate(p: Params, wrench, d, T_back_max=None, alpha_now=None) -> Allocation:
    """Rotor thrusts and alpha for a desired body wrench.

    Args:
      p: vehicle parameters (nominal: the controller's model).
      wrench: (5,) [Fx (N), Fz (N), tau_x, tau_y, tau_z (N m)] about the CoM, body axes.
      d: CoM displacement along x_B in m (seed eq. (4), from the measured plate position).
      T_back_max: N, optional cap on the back group's total thrust (``cap_back_thrust``).
      alpha_now: rad, the back rotors' present tilt: with it, the back pairs share the yaw
        moment (``back_yaw``); without it, only the front pairs' drag torque yaws.
    """
    Y_b = jp.zeros_like(d)
    if alpha_now is not None:
        Y_b, wrench = back_yaw(p, wrench, alpha_now)
    v = jp.linalg.solve(allocation_matrix(d, p), wrench)
    if T_back_max is not None:
        v = cap_back_thrust(p, wrench, d, v, T_back_max)
    F_f, V_b, H, F_roll, delta = v
    alpha = jp.clip(unclipped_tilt(v), p.alpha_min, p.alpha_max)
    # Thrust along the (possibly clipped) tilt direction: H is still delivered
    # when V_b < 0 is asked at alpha = 90 deg.
    T_b = jp.maximum(H * jp.sin(alpha) + V_b * jp.cos(alpha), 0.0)
    back = 0.25 * T_b
    # Vertical priority: what the back group no longer lifts, the front lifts.
    # Past d = L this drops the pitch command, and the moment (d - L) m g goes
    # to the wall friction, as in the quasi-static model. Raising F_f instead
    # would pitch the nose down further (the front rotors are behind the CoM).
    F_f = F_f + V_b - T_b * jp.cos(alpha)
    F_left = 0.5 * (F_f + F_roll)
    F_right = 0.5 * (F_f - F_roll)
    # Yaw: see model.ROTORS. In the front-right pair, 1 is CCW (top) and 6 is CW
    # (bottom); in the front-left pair, 2 is CW (top) and 7 is CCW (bottom). Moving
    # thrust to the CW rotor of each pair gives positive drag torque (+z).
    u1 = 0.5 * F_right - delta
    u6 = 0.5 * F_right + delta
    u2 = 0.5 * F_left + delta
    u7 = 0.5 * F_left - delta
    y = 0.25 * Y_b  # rotors 3 and 8 on the left (+y_B), 4 and 5 on the right
    thrust = jp.stack([u1, u2, back + y, back - y, back - y, u6, u7, back + y])
    thrust = jp.clip(thrust, 0.0, p.u_max)
    return Allocation(thrust=thrust, alpha=alpha, virtual=v)


def wrench_of(p: Params, thrust, alpha, d):
    """Body wrench about the CoM made by given thrusts and tilt (the forward map).

    Used by tests to check ``allocate`` against the physics. Uses the model's
    per-rotor geometry, rather than the virtual inputs.
    """
    from aerobull_jax.model import ROTORS

    s, c = jp.sin(alpha), jp.cos(alpha)
    F = jp.zeros(3)
    tau = jp.zeros(3)
    for i in range(1, 9):
        front, side, top, sigma = ROTORS[i]
        u = thrust[i - 1]
        zoff = (0.5 if top else -0.5) * p.coax_gap
        if front:
            axis = jp.array([0.0, 0.0, 1.0])
            r = jp.array([p.L - d, side * p.W, p.h_r + zoff])
        else:
            axis = jp.array([s, 0.0, c])
            r = jp.array([-p.L - d, side * p.W, p.h_r]) + zoff * axis
        f = u * axis
        F = F + f
        tau = tau + jp.cross(r, f) - sigma * p.k_tau * u * axis
    return jp.array([F[0], F[2], tau[0], tau[1], tau[2]])
