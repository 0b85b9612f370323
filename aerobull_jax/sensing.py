"""What the flight computer can measure: noisy state, encoders, and a delay of whole ticks.

``corrupt`` adds zero-mean Gaussian noise to a ``Measurement``, ``scale`` times the
standard deviations of ``SensorNoise`` (scale 1: the realistic level below; 0: none),
from a PRNG key per sample and tick. ``delayed`` returns the measurement of
``delay`` ticks ago from a ring buffer (``DelayLine``).

The load cells (``f_n`` at the frame tip, ``f_ee`` at the tool) are left exact: the
seed's vehicle has none, so the controllers that model it read the momentum
observer instead (``control.observer``); the ideal load cell stays an option.

Default standard deviations (S = 1), each typical of an indoor platform flown
with motion capture and a MEMS flight controller:

- position 2 mm and velocity 10 mm/s: motion-capture position and its
  differentiated velocity at 100 Hz;
- attitude 0.2 deg about each axis: the fused estimate of an IMU with motion capture;
- angular rate 0.005 rad/s: a MEMS gyroscope at 100 Hz (about 0.01 deg/s/sqrt(Hz));
- tilt and arm encoders 0.1 deg: a 12-bit magnetic encoder; the arm rates 0.01 rad/s;
- plate encoder 0.1 mm: a lead screw read by a motor encoder;
- tip odometer 10 um: an optical displacement sensor in the frame's tip pad, facing the wall (a
  mouse sensor: about 2 um a count at 12,000 counts per inch, a few counts of noise), which reads
  the tip's (y, z) along the wall (``sim.tip_arm``'s point, where the travel is scored). The model
  is an ideal one: white noise, no drift, no scale error (a few % of the travel, 0.1 mm at most over
  the 2 mm that matter), no loss of the surface; on the two-rate stack (the default) it is read at
  once, as the encoders are, and on the single-rate one ``delay`` ticks late, as every reading is.
  The model reads it at all times; only the energy posture's probe and slip watch use it, and only
  when asked (``Task1Config.odometer``, off by default), in the phases that push (a mouse sensor
  loses the surface once lifted). The seed's vehicle has none.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

from aerobull_jax.axes import MAX_DELAY, MAX_IMU_DELAY  # noqa: F401 - the lines' lengths, ticks and steps
from aerobull_jax.control.types import Measurement, hat


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """Standard deviations at scale 1 (SI units)."""

    p: float = 0.002  # m, position of O_B
    v: float = 0.01  # m/s, its velocity
    attitude: float = 0.0035  # rad, about each body axis (0.2 deg)
    omega: float = 0.005  # rad/s, body angular rate
    alpha: float = 0.0017  # rad, tilt encoder (0.1 deg)
    l: float = 1e-4  # m, plate encoder
    q_arm: float = 0.0017  # rad, arm joint encoders
    qd_arm: float = 0.01  # rad/s, arm joint rates
    tip: float = 1e-5  # m, tip odometer, along each wall axis


def _rotation(w):
    """exp(hat(w)) for a small rotation vector w (Rodrigues), NaN-safe at w = 0."""
    th2 = w @ w
    th = jp.sqrt(th2 + 1e-24)
    small = th2 < 1e-12
    a = jp.where(small, 1.0 - th2 / 6.0, jp.sin(th) / th)
    b = jp.where(small, 0.5 - th2 / 24.0, (1.0 - jp.cos(th)) / (th * th))
    K = hat(w)
    return jp.eye(3) + a * K + b * K @ K


#: the tip odometer's noise stream, folded off the tick's key (the eight older streams stay as they are)
TIP_STREAM = 0x71B


def corrupt(meas: Measurement, noise: SensorNoise, scale, key) -> Measurement:
    """``meas`` with Gaussian noise of ``scale`` times ``noise`` (``scale`` 0: ``meas`` exactly)."""
    k = jax.random.split(key, 8)
    k_tip = jax.random.fold_in(key, TIP_STREAM)
    n = lambda i, shape, s: scale * s * jax.random.normal(k[i], shape, dtype=meas.p.dtype)  # noqa: E731
    R = meas.R @ _rotation(n(2, (3,), noise.attitude))  # a small rotation in the body frame
    return dataclasses.replace(
        meas, p=meas.p + n(0, (3,), noise.p), v=meas.v + n(1, (3,), noise.v), R=R,
        omega=meas.omega + n(3, (3,), noise.omega), alpha=meas.alpha + n(4, (), noise.alpha),
        l=meas.l + n(5, (), noise.l), q_arm=meas.q_arm + n(6, (2,), noise.q_arm),
        qd_arm=meas.qd_arm + n(7, (2,), noise.qd_arm),
        tip=meas.tip + scale * noise.tip * jax.random.normal(k_tip, (2,), dtype=meas.p.dtype))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DelayLine:
    """The last ``MAX_DELAY + 1`` readings (a ring buffer) and where the newest is: of the
    measurement at the control rate, or of the IMU at the physics rate (``Imu``, ``MAX_IMU_DELAY``)."""

    buf: object  # a Measurement or an Imu, every leaf with a leading axis of the line's length
    head: jax.Array  # int32, index of the newest entry

    @staticmethod
    def filled(meas, max_delay: int = MAX_DELAY) -> "DelayLine":
        """A line whose every entry is ``meas`` (the state at the start of a run)."""
        buf = jax.tree.map(lambda x: jp.broadcast_to(x, (max_delay + 1,) + jp.shape(x)), meas)
        return DelayLine(buf=buf, head=jp.zeros((), jp.int32))


def delayed(line: DelayLine, meas, delay):
    """(the reading ``delay`` entries older than ``meas``, the line with ``meas`` pushed).

    ``delay`` is an integer in [0, the line's length - 1] and may be traced (batched per sample).
    """
    n = jax.tree.leaves(line.buf)[0].shape[0]
    head = (line.head + 1) % n
    buf = jax.tree.map(lambda b, x: b.at[head].set(x), line.buf, meas)
    i = (head - jp.clip(delay, 0, n - 1)) % n
    out = jax.tree.map(lambda b: b[i], buf)
    return out, DelayLine(buf=buf, head=head)


# ----------------------------------------------------------------------------- the IMU


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Imu:
    """What the attitude loop of a two-rate stack reads on every physics step."""

    R: jax.Array  # (3, 3) body-to-world rotation (the fused attitude estimate)
    omega: jax.Array  # (3,) rad/s, body rates (the gyro)


def imu_reading(R, omega, noise: SensorNoise, scale, rate_ratio, key) -> Imu:
    """The IMU's reading of the true ``R`` and ``omega``: the attitude estimate with the
    measurement's attitude noise, and the gyro with its noise density kept at the faster rate
    (``rate_ratio`` = the attitude loop's rate over the control rate: std x sqrt(rate_ratio))."""
    k1, k2 = jax.random.split(key)
    w = scale * noise.attitude * jax.random.normal(k1, (3,), dtype=R.dtype)
    g = scale * noise.omega * jp.sqrt(float(rate_ratio)) * jax.random.normal(k2, (3,), dtype=R.dtype)
    return Imu(R=R @ _rotation(w), omega=omega + g)
