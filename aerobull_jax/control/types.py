"""The measured state and the reference that every controller reads."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Measurement:
    """What the flight computer measures (all SI, world frame unless noted)."""

    p: jax.Array  # (3,) m, position of O_B
    R: jax.Array  # (3, 3) body-to-world rotation
    v: jax.Array  # (3,) m/s, velocity of O_B
    omega: jax.Array  # (3,) rad/s, angular velocity, body frame
    alpha: jax.Array  # () rad, back-rotor tilt (servo encoder)
    l: jax.Array  # () m, plate position (actuator encoder)
    f_n: jax.Array  # () N, normal force at the frame tip (tip load cell)
    q_arm: jax.Array  # (2,) rad, arm joint angles (servo encoders)
    qd_arm: jax.Array  # (2,) rad/s
    f_ee: jax.Array  # () N, normal force at the end effector (tool load cell)
    # (2,) m, the tip odometer (``sensing``): the tip's (y, z) along the wall (``sim.tip_arm``'s point);
    # zero where a Measurement is built by hand or ``sim.measure`` is given no ``arm``
    tip: jax.Array = dataclasses.field(default_factory=lambda: jp.zeros(2))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Reference:
    """Set-points from the task's phase logic."""

    p: jax.Array  # (3,) m, position set-point (may lie "inside" the wall)
    v: jax.Array  # (3,) m/s, velocity set-point
    yaw: jax.Array  # () rad
    sd_enable: jax.Array  # () bool, self-displacement allowed
    plate_home: jax.Array  # () bool, drive the plate back to l = 0
    l_fixed: jax.Array  # () m, plate target instead of the PI law; < 0: use the PI law
    T_back_max: jax.Array  # () N, cap on the back group's total thrust (NO_CAP: the rotors' own limit)
    # () m, a plate limit for eq. (5) below the stroke's (an identified safe limit); 1e6: none
    l_limit: jax.Array = dataclasses.field(default_factory=lambda: jp.asarray(1e6))
    # () N, the friction load asked of the wall (control.lean): the vertical force command drops
    # by it and the altitude integral is held while it is > 0; None (static): no lean in the
    # program at all, which is then the seed task's exactly
    lean: jax.Array | None = None


#: N, a back-thrust cap that never binds (the rotors' ``u_max`` limits them first).
NO_CAP = 1e6


def hat(w):
    return jp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(S):
    return jp.array([S[2, 1], S[0, 2], S[1, 0]])


def quat_to_mat(q):
    """Rotation matrix of a unit quaternion (w, x, y, z), MuJoCo's order."""
    w, x, y, z = q
    return jp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def safe_atan2(y, x, eps=1e-12):
    """atan2 with a finite gradient at (0, 0), where it returns 0."""
    small = x * x + y * y < eps
    return jp.where(small, 0.0, jp.arctan2(jp.where(small, 0.0, y), jp.where(small, 1.0, x)))


def rate_limit(prev, target, rate, dt):
    """Move prev toward target by at most rate*dt (a slew-rate limit)."""
    step = rate * dt
    return prev + jp.clip(target - prev, -step, step)
