"""Open-loop windows of the roll axis: the part of a probe trace that needs no controller.

The closed-loop re-run (``replay``) cannot reproduce what the flight's controller did in answer
to its own sensor noise, and that unmodelled motion is most of its residual. A window instead
replays the logged controls open loop for ``WINDOW_TICKS`` ticks from the logged state, as
``mujoco.sysid`` does: then no controller is modelled at all, and a CoM offset shows directly
as a torque, the curvature of the attitude over the window.

Only the roll axis is fitted. The vehicle's moving parts (the shifting plate, the tilting back
rotors, the arm) all move in its x-z plane, and their states the log does not hold (the arm's
angles and rates, the tilt and plate rates) disturb a window's pitch: fitted on all three axes,
80-tick windows restarted from the logged state put com_offset_x 60-250 um off on 4 trial
vehicles (the first 4 of the validation's draw, in the design's first trials; the window's
length was then chosen on a development draw), where the same windows from the true start
state (the rotors' lag states included) gave 8 um. Roll is much less exposed, not immune: the
back rotors' thrust and torque axes turn with the tilt, and windows from 160 ticks on pull
com_offset_x and the masses off (``experiments/identify_windows.py``).

Two things make a window honest:

- the controls held over each tick are the tick's mean (the trace's ``ctrl_mean``): a two-rate
  stack changes the rotor commands on every physics step, and holding the first one had
  doubled com_offset_y's median error on the 4 trial vehicles (12 um against 5, three-axis windows);
- the roll error's constant and linear parts over each window are projected out: to first order
  they are what the noisy start (the logged attitude and gyro rate) put there (the base's roll
  dynamics do not depend on its attitude). The IMU's delay (the logged attitude is 2 ms old)
  leaves a small residue that the projection does not remove. What is left is mostly the
  torque's curvature.

The rotors' lag state at a window's start is rebuilt from the logged tick-mean commands through
the candidate time constant (the model's own ``actuator_dynprm``), so it moves with
``motor_tau``; exact on a single-rate stack, an approximation on the two-rate one (the lag
weighs a tick's later commands a little more than its first).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import implicit, precision
from aerobull_jax._mjx import mjx
from aerobull_jax.control.types import quat_to_mat
from aerobull_jax.model import Built
from aerobull_jax.params import Params
from aerobull_jax.sim.contact import measure
from aerobull_jax.sim.rollout import air_wrench

#: ticks in a window (1.2 s at 100 Hz: 4 windows of the probe's 5.25 s): chosen on a development
#: draw (``experiments/identify_windows.py``: seed 7, not the validation's), the least larger of the
#: two CoM-offset median errors of 40 to 240 ticks; shorter windows see less of the torque's
#: curvature, and longer ones drift off on what the replay does not hold (the rotor commands'
#: changes within a tick)
WINDOW_TICKS = 120
#: the roll residual's weight (rad): the attitude sensor's noise at S = 1 (not re-weighted by the
#: windows' own RMS, as the closed loop's channels are: the windows run in the second pass only)
ROLL_SIGMA = 0.0035


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Windows:
    """The logged inputs of a trace's windows (k windows of W ticks; nq, nv, nu the model's)."""

    qpos0: jax.Array  # (k, nq) each window's start: the logged position, attitude, tilt and plate
    qvel0: jax.Array  # (k, nv) the logged velocity and body rates; tilt and plate rates by differences
    ctrl: jax.Array  # (k, W, nu) the tick-mean controls, held over each tick
    rotor_ctrl: jax.Array  # (n, 8) every tick's tick-mean rotor commands (N), for the lag state
    R_meas: jax.Array  # (k, W, 3, 3) the logged attitude at the end of each tick


def starts(n_samples: int, ticks: int = WINDOW_TICKS) -> np.ndarray:
    """The sample at which each window starts: back to back from sample 1 (sample 0 is the start
    state, not a measurement), each followed by ``ticks`` samples of the trace."""
    return np.arange(1, n_samples - ticks - 1, ticks)


def usable(n_samples: int, ticks_per_sample: int, ticks: int = WINDOW_TICKS) -> str | None:
    """Why a trace gets no windows, or None: a window needs one sample per tick (the controls
    of every tick) and a trace at least two windows long."""
    if ticks <= 0:
        return "the open-loop windows are off (WINDOW_TICKS 0)"
    if ticks_per_sample != 1:
        return (f"the trace holds one sample every {ticks_per_sample} ticks; a window replays the controls of "
                "every tick")
    if len(starts(n_samples, ticks)) < 2:
        return f"the trace is shorter than two windows of {ticks} ticks"
    return None


def _quat_of_rpy(r):
    cr, sr = np.cos(r[..., 0] / 2), np.sin(r[..., 0] / 2)
    cp, sp = np.cos(r[..., 1] / 2), np.sin(r[..., 1] / 2)
    cy, sy = np.cos(r[..., 2] / 2), np.sin(r[..., 2] / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def _mat_of_rpy(r):
    """Rotation matrices of ZYX roll, pitch, yaw (``sim.trace.rpy``'s inverse)."""
    q = _quat_of_rpy(r)
    w, x, y, z = (q[..., i] for i in range(4))
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def windows_of(trace: dict, built: Built, qpos_rest: np.ndarray, dt: float, ticks: int = WINDOW_TICKS) -> Windows:
    """The windows of a trace, from what it logged only (``meas_*`` and ``ctrl_mean``); the
    states the log does not hold (the arm's) are ``qpos_rest``'s, at rest."""
    idx = built.idx
    m = built.mj_model
    keys = ("meas_p", "meas_rpy", "meas_v", "meas_omega", "meas_alpha", "meas_l", "ctrl_mean")
    lacks = [k for k in keys if k not in trace]
    if lacks:
        raise ValueError(f"the trace lacks {', '.join(lacks)}, which the open-loop windows read")
    f = {k: np.asarray(trace[k], np.float64) for k in keys}
    n = len(trace["t"])
    for k, cols in (("meas_v", 3), ("meas_omega", 3), ("ctrl_mean", m.nu)):
        if f[k].shape != (n, cols):
            raise ValueError(f"the trace's {k} must be ({n}, {cols}), got {f[k].shape}")
    s0 = starts(len(trace["t"]), ticks)
    r, w = idx.qpos_root, idx.qvel_root
    qpos = np.tile(np.asarray(qpos_rest, np.float64), (len(s0), 1))
    qvel = np.zeros((len(s0), m.nv))
    qpos[:, r:r + 3] = f["meas_p"][s0]
    qpos[:, r + 3:r + 7] = _quat_of_rpy(f["meas_rpy"][s0])
    qpos[:, idx.qpos_tilt], qpos[:, idx.qpos_plate] = f["meas_alpha"][s0], f["meas_l"][s0]
    qvel[:, w:w + 3], qvel[:, w + 3:w + 6] = f["meas_v"][s0], f["meas_omega"][s0]
    qvel[:, idx.qvel_tilt] = (f["meas_alpha"][s0 + 1] - f["meas_alpha"][s0 - 1]) / (2 * dt)
    qvel[:, idx.qvel_plate] = (f["meas_l"][s0 + 1] - f["meas_l"][s0 - 1]) / (2 * dt)
    ahead = s0[:, None] + np.arange(ticks)[None, :]
    return Windows(qpos0=jp.asarray(qpos), qvel0=jp.asarray(qvel), ctrl=jp.asarray(f["ctrl_mean"][ahead]),
                   rotor_ctrl=jp.asarray(f["ctrl_mean"][:, np.asarray(idx.act_rotor)]),
                   R_meas=jp.asarray(_mat_of_rpy(f["meas_rpy"][ahead + 1])))


def make_residual(built: Built, p: Params, n_samples: int, ticks: int = WINDOW_TICKS):
    """``residual(mx, windows, d0) -> (n_samples,)``: each window's roll error (rad; the
    simulated roll over the logged one, about the body's x axis), with its constant and linear
    parts over the window projected out, at the samples it covers; 0 at the others. ``d0`` is
    the replay's start data (its rotors' lag state is the flight's at t = 0)."""
    idx = built.idx
    s0 = starts(n_samples, ticks)
    cover = jp.asarray((s0[:, None] + 1 + np.arange(ticks)[None, :]).ravel())
    rot = np.asarray(idx.act_rotor)
    adr = np.asarray([built.mj_model.actuator_actadr[a] for a in rot])
    first = jp.asarray(s0)
    t = np.arange(ticks, dtype=np.float64)
    basis = np.stack([np.ones(ticks), (t - t.mean()) / ticks], axis=1)
    proj = jp.asarray(np.eye(ticks) - basis @ np.linalg.pinv(basis))  # removes a constant and a slope
    dt = p.control_dt
    base = idx.base_body

    def one(mx, d0, q0, v0, a0, ctrl, R_meas):
        act = d0.act.at[adr].set(a0.astype(d0.act.dtype)) if lagged else d0.act
        d = mjx.forward(mx, d0.replace(qpos=q0.astype(d0.qpos.dtype), qvel=v0.astype(d0.qvel.dtype), act=act))

        def tick(d, u):
            meas = measure(idx, d.qpos, d.qvel, jp.zeros(3, d.qpos.dtype), jp.zeros(3, d.qpos.dtype))
            wrench = air_wrench(p, meas, jp.zeros(3, d.qpos.dtype), mx.body_ipos[base])
            d = d.replace(ctrl=u.astype(d.ctrl.dtype), xfrc_applied=d.xfrc_applied.at[base].set(wrench))
            # the closed loop's step: the same primal as ``mjx.step``, the solver's tangents by its implicit derivative
            d = jax.lax.fori_loop(0, p.substeps, lambda _, x: implicit.step(mx, x), d)
            return d, quat_to_mat(d.qpos[idx.qpos_root + 3:idx.qpos_root + 7])

        _, R_sim = jax.lax.scan(tick, d, ctrl)
        E = jp.einsum("kji,kjl->kil", R_meas.astype(R_sim.dtype), R_sim)  # R_meas^T R_sim: the error rotation
        roll = 0.5 * (E[:, 2, 1] - E[:, 1, 2])  # about the body's x axis; smooth at 0 (no arctan)
        return proj.astype(roll.dtype) @ roll

    lagged = bool(np.all(adr >= 0))  # the ideal vehicle's rotors have no lag, and no state
    adr = np.maximum(adr, 0)

    def residual(mx, windows: Windows, d0):
        if lagged:
            keep = jp.exp(-dt / mx.actuator_dynprm[rot, 0])

            def lag(a, u):
                return u + (a - u) * keep, a

            _, acts = jax.lax.scan(lag, d0.act[adr], windows.rotor_ctrl)  # the lag state at each tick's start
        else:
            acts = jp.zeros_like(windows.rotor_ctrl)
        e = jax.vmap(one, in_axes=(None, None, 0, 0, 0, 0, 0))(mx, d0, windows.qpos0, windows.qvel0, acts[first],
                                                               windows.ctrl, windows.R_meas)
        return jp.zeros(n_samples, e.dtype).at[cover].set(e.ravel())

    return precision.full(residual)  # the rollout's float32 products (precision.py)


def covered(n_samples: int, ticks: int = WINDOW_TICKS) -> np.ndarray:
    """(n_samples,) bool: the samples some window fits."""
    out = np.zeros(n_samples, bool)
    s0 = starts(n_samples, ticks)
    out[(s0[:, None] + 1 + np.arange(ticks)[None, :]).ravel()] = True
    return out
