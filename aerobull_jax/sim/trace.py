"""The trace: its fields, one record per sample, and the sampling of a run."""

from __future__ import annotations

import jax
import jax.numpy as jp

from aerobull_jax.control.types import Measurement
from aerobull_jax.params import Params
from aerobull_jax.sim.health import Flags


#: What the flight computer logged: its sensors' readings (noisy, before any delay), the
#: channels an identification fits (``identify``). The other fields are the true state.
MEASURED_FIELDS = ("meas_p", "meas_rpy", "meas_v", "meas_omega", "meas_alpha", "meas_l")
TRACE_FIELDS = ("t", "p", "rpy", "v", "alpha", "alpha_ref", "l", "l_ref", "d", "f_n", "f_t",
                "f_ee", "f_gate", "f_tip_w", "f_ee_w", "act_force", "q_arm", "tau_arm", "thrust", "phase", "qpos",
                "ctrl", "ctrl_mean", *MEASURED_FIELDS,
                "flipped", "slipped", "contact_lost", "nonfinite", "slide", "slide_scored", "travel",
                "solver_unconverged", "solver_active_changes", "energy", "phase_time")


#: What a view of one sample needs besides its metrics (``aerobull view STUDY --sample I``): a
#: sweep's program records them too, so that a study's sample runs again on the study's own
#: program (``sweeps.rerun``). Per sample and trace sample about 30 numbers.
REPLAY_FIELDS = ("qpos", "d", "f_tip_w", "f_ee_w", "act_force")


def rpy(R):
    """Roll, pitch, yaw (rad) of a rotation matrix, ZYX convention."""
    pitch = jp.arcsin(jp.clip(-R[2, 0], -1.0, 1.0))
    roll = jp.arctan2(R[2, 1], R[2, 2])
    yaw = jp.arctan2(R[1, 0], R[0, 0])
    return jp.array([roll, pitch, yaw])


def sample(p: Params, t, meas: Measurement, tip_force, ee_force, act_force, info, flags: Flags,
           qpos, seen: Measurement, ctrl, ctrl_mean=None) -> dict:
    """One trace record. ``meas`` is the true state; ``seen`` what the sensors read (the
    ``meas_*`` fields), and ``ctrl`` the actuator controls sent this tick (MuJoCo's ``ctrl``:
    an open-loop replay needs them); ``ctrl_mean`` their mean over the tick's physics steps (a
    two-rate stack's attitude loop changes the rotor and tilt commands on every step, and an
    open-loop replay that holds one command a tick holds this one; ``ctrl`` if not given). ``f_t`` is the tip friction along the wall (y, z), in N;
    ``f_tip_w`` and ``f_ee_w`` are the wall's whole forces on the tip and the end
    effector (world axes, N), and ``act_force`` the engine's actuator forces (N or
    N m, MuJoCo's ``actuator_force``), for force and moment budgets; ``qpos`` is
    kept so that a run can be replayed (rendered) afterwards."""
    return dict(qpos=qpos, f_tip_w=tip_force, f_ee_w=ee_force, act_force=act_force, ctrl=ctrl,
        ctrl_mean=ctrl if ctrl_mean is None else ctrl_mean,
        meas_p=seen.p, meas_rpy=jax.lax.stop_gradient(rpy(seen.R)), meas_v=seen.v, meas_omega=seen.omega,
        meas_alpha=seen.alpha, meas_l=seen.l,
        t=t, p=meas.p, rpy=jax.lax.stop_gradient(rpy(meas.R)), v=meas.v, alpha=meas.alpha,
        alpha_ref=info.alpha_ref, l=meas.l, l_ref=info.l_ref, d=p.m_S / p.m * meas.l,
        f_n=meas.f_n, f_t=tip_force[1:], f_ee=meas.f_ee, q_arm=meas.q_arm,
        tau_arm=info.tau_arm, thrust=info.thrust, phase=info.phase, f_gate=info.f_gate,
        flipped=flags.flipped, slipped=flags.slipped, contact_lost=flags.contact_lost,
        nonfinite=flags.nonfinite, slide=flags.slide, slide_scored=flags.slide_scored, travel=flags.travel,
        solver_unconverged=flags.unconverged, solver_active_changes=flags.active_changes,
        energy=flags.energy, phase_time=flags.time)


def sampling(p: Params, duration: float, sample_hz: float) -> tuple:
    """(control ticks per trace sample, trace samples) for ``duration`` s sampled at ``sample_hz``."""
    ticks = max(1, int(round(p.control_hz / sample_hz)))
    return ticks, max(1, int(round(duration * p.control_hz / ticks)))
