"""Flight and arm helpers the tasks share (Task 1, Task 2, the probe).

The minimum-jerk profile; the approach-and-press set-point and the contact timer
of Task 1's first two phases (Task 2 flies them too); the arm controller's model
and its stowed reference; the actuator vector; the start state (hover at the
config's ``p0``, level, arm stowed); and closed loops of one structure run side by
side in one program (``Case``, ``run_cases``).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jp
import numpy as np
from aerobull_jax._mjx import mjx

from aerobull_jax import model as model_mod
from aerobull_jax import model_fields, sim
from aerobull_jax.control.arm import ArmModel, ArmReference
from aerobull_jax.control.cascade import Gains
from aerobull_jax.control.types import Measurement
from aerobull_jax.params import Params

if TYPE_CHECKING:
    from aerobull_jax.tasks.task1 import Task1Config


def minjerk(s):
    """Minimum-jerk profile on [0, 1] and its derivative."""
    s = jp.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


def flight_setpoint(cfg: Task1Config, gains: Gains, p: Params, t, pressing):
    """Position and velocity set-points of the approach, then of the press.

    The approach is a minimum-jerk way-point to a stand-off ``gap`` in front of
    the wall. The press ramps the set-point to ``f_push / K_x`` inside it.
    """
    x_contact = p.x_wall - p.x_tip  # base x at which the tip touches the wall
    p_pre = jp.array([x_contact - cfg.gap, cfg.p0[1], cfg.p0[2]])
    s, ds = minjerk(t / cfg.t_approach)
    p_app = cfg.p0 + s * (p_pre - cfg.p0)
    v_app = ds / cfg.t_approach * (p_pre - cfg.p0)
    depth = cfg.gap + cfg.f_push / gains.impedance.K[0]
    ramp = jp.clip((t - cfg.t_approach) / cfg.t_press, 0.0, 1.0)
    p_in = p_pre + jp.array([1.0, 0.0, 0.0]) * depth * ramp
    return jp.where(pressing, p_in, p_app), jp.where(pressing, 0.0, v_app)


def contact_started(cfg: Task1Config, gains: Gains, p: Params, t, meas: Measurement, t_contact):
    """(stable, new contact timer): the press is done and the tip has been loaded for t_stable."""
    t_contact = jp.where(meas.f_n > gains.sd.f_contact, t_contact + p.control_dt, 0.0)
    stable = (t >= cfg.t_approach + cfg.t_press) & (t_contact >= cfg.t_stable)
    return stable, t_contact


def arm_model(params: Params, variant: model_mod.Variant) -> ArmModel:
    """The arm controller's model of the arm that ``variant`` carries."""
    f = lambda x: jp.asarray(x, dtype=jp.float32)  # noqa: E731
    return ArmModel(L1=f(variant.arm_L1), L2=f(variant.arm_L2), m_link=f(params.m_link),
                    m_tool=f(params.m_tool))


def ctrl_vector(idx: model_mod.Index, nu: int, cmd, tau_arm):
    """Actuator controls from the flight command and the arm torques."""
    return (jp.zeros(nu).at[jp.asarray(idx.act_rotor)].set(cmd.thrust).at[idx.act_tilt].set(cmd.alpha)
            .at[idx.act_plate].set(cmd.l).at[jp.asarray(idx.act_arm)].set(tau_arm))


def stow_reference(p: Params) -> ArmReference:
    return ArmReference(force_mode=jp.asarray(False), q=jp.array([p.q_stow1, p.q_stow2]),
                        f_push=jp.asarray(0.0), z=jp.asarray(0.0))


def initial_qpos(built: model_mod.Built, cfg: Task1Config, params: Params = Params()) -> np.ndarray:
    qpos = model_mod.stowed_qpos(built, params)
    r = built.idx.qpos_root
    qpos[r:r + 3] = np.asarray(cfg.p0)
    qpos[r + 3:r + 7] = [1.0, 0.0, 0.0, 0.0]
    return qpos


def initial_data(built: model_mod.Built, cfg: Task1Config, params: Params = Params(),
                 mx=None) -> mjx.Data:
    mx = built.mjx_model if mx is None else mx
    d = mjx.make_data(mx)
    return d.replace(qpos=jp.asarray(initial_qpos(built, cfg, params), dtype=d.qpos.dtype))


@dataclasses.dataclass(frozen=True)
class Case:
    """One closed loop of a batch: its model, the policy's parameters (``tasks.base.PolicyParams``),
    its start state, its sensing and air (``sim.Env``) and its length ``duration`` in s."""

    built: model_mod.Built
    pp: Any
    d0: mjx.Data
    env: sim.Env
    duration: float


def run_cases(cases, params: Params, policy, pstate0, sample_hz: float, still: bool = False,
              finals: bool = False) -> tuple:
    """Every ``Case`` (models of one structure) in one vmapped MJX rollout, as long as the longest.

    Returns (traces, compile s, run s): one trace per case, cut at its own duration. The loop is
    causal, so a case's trace is the one a run of its own length gives; cases of different tasks
    (Task 2's scenarios and the Fig. 8 cases) then share one compiled program. ``still``: as
    ``sim.make_rollout``'s (the envs are then ignored). ``finals``: also each case's last policy
    state (of the longest run)."""
    cases = list(cases)
    b0 = cases[0].built
    ticks, n = sim.sampling(params, max(c.duration for c in cases), sample_hz)
    rollout = sim.make_rollout(b0, policy, n, ticks, still=still)
    batched = jax.jit(jax.vmap(rollout, in_axes=(0, None, 0, 0, None, 0)))
    stack = lambda xs: jax.tree.map(lambda *a: jp.stack(a), *xs)  # noqa: E731
    mx = model_fields.stack_models([c.built.mjx_model for c in cases])
    (trace, (_, last, _)), compile_s, run_s = sim.compile_and_run(batched, mx, params, stack([c.pp for c in cases]),
                                                                  stack([c.d0 for c in cases]), pstate0,
                                                                  stack([c.env for c in cases]))
    traces = [jax.tree.map(lambda x: x[i, :sim.sampling(params, c.duration, sample_hz)[1]], trace)
              for i, c in enumerate(cases)]
    if finals:
        return traces, compile_s, run_s, [jax.tree.map(lambda x: x[i], last) for i in range(len(cases))]
    return traces, compile_s, run_s
