"""The probe: a short free-flight manoeuvre that makes the mass distribution identifiable.

Far from the wall, the vehicle hovers, climbs a little and moves its plate out
and back (``ProbeConfig``). Nothing touches anything, so a wrong guess of the
CoM cannot tip it over. What the trace then shows:

- the CoM offsets x and y: the thrust difference front/back and left/right
  that holds the vehicle level in hover (the attitude integrators carry it);
- the total mass: the mean thrust in hover, and the climb's response;
- the plate's mass: how that thrust difference changes as the plate moves
  (the controller feeds forward the nominal m_S, eq. (4), and the integrators
  make up the rest, visibly, in the pitch);
- the rotors' time constant, weakly: the transients of the climb and the plate.

Wall friction does not act in free flight: ``identify`` reports it as not
identifiable from this trace.

Phases (``phase`` in the trace): 0 hover, 1 plate out (and climb), 2 hold,
3 plate home, 4 hold.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim
from aerobull_jax.control.arm import arm_control
from aerobull_jax.control.cascade import CascadeState, Gains, cascade
from aerobull_jax.control.types import NO_CAP, Measurement, Reference, rate_limit
from aerobull_jax.params import Params
from aerobull_jax.tasks import common
from aerobull_jax.tasks.base import PolicyInfo, PolicyParams

#: the trace's ``phase`` by number (the module's docstring)
PHASE_NAMES = ("hover", "plate out", "hold", "plate home", "hold home")

HOVER, OUT, HOLD_OUT, HOME, HOLD_HOME = 0, 1, 2, 3, 4


def _f(x):
    return dataclasses.field(default_factory=lambda: jp.asarray(x, dtype=float))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ProbeConfig:
    """The probe's schedule (pytree leaves). Times in s, lengths in m."""

    p0: jax.Array = _f([0.0, 0.0, 1.0])  # m, hover point, far from the wall (x_wall = 1 m)
    t_hover: jax.Array = _f(0.75)  # s, hover before the plate moves
    l_probe: jax.Array = _f(0.06)  # m, the plate's excursion (rate-limited: 1.5 s at 0.04 m/s)
    t_hold: jax.Array = _f(0.75)  # s, hold at each end
    dz: jax.Array = _f(0.05)  # m, climb during the plate's way out (min-jerk over t_climb)
    t_climb: jax.Array = _f(1.0)  # s

    def replace(self, **kw) -> "ProbeConfig":
        return dataclasses.replace(self, **{k: jp.asarray(v, dtype=float) for k, v in kw.items()})

    def times(self, p: Params) -> tuple:
        """s, the starts of phases OUT, HOLD_OUT, HOME, HOLD_HOME and the end."""
        t_move = float(self.l_probe) / p.l_rate
        t1 = float(self.t_hover)
        t2 = t1 + t_move
        t3 = t2 + float(self.t_hold)
        t4 = t3 + t_move
        return t1, t2, t3, t4, t4 + float(self.t_hold)

    def duration(self, p: Params) -> float:
        return self.times(p)[-1]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ProbeState:
    cascade: CascadeState
    l_ref: jax.Array  # m, the rate-limited plate command

    @staticmethod
    def zero():
        return ProbeState(cascade=CascadeState.zero(), l_ref=jp.zeros(()))


def reference(cfg: ProbeConfig, p: Params, t):
    """(position set-point, velocity set-point, plate target, phase) at time t."""
    t_move = cfg.l_probe / p.l_rate
    t1 = cfg.t_hover
    t2 = t1 + t_move
    t3 = t2 + cfg.t_hold
    t4 = t3 + t_move
    phase = ((t >= t1).astype(jp.int32) + (t >= t2).astype(jp.int32) + (t >= t3).astype(jp.int32)
             + (t >= t4).astype(jp.int32))
    s, ds = common.minjerk((t - t1) / cfg.t_climb)
    up = jp.array([0.0, 0.0, 1.0])
    p_ref = cfg.p0 + s * cfg.dz * up
    v_ref = ds / cfg.t_climb * cfg.dz * up
    l_target = jp.where((t >= t1) & (t < t3), cfg.l_probe, 0.0)
    return p_ref, v_ref, l_target, phase


def make_policy(idx: model_mod.Index, nu: int):
    """The probe's policy tick for ``sim.make_rollout``; ``PolicyParams`` (gains, ProbeConfig, arm model)."""

    def policy(pp, p: Params, t, meas: Measurement, st: ProbeState):
        gains, cfg, arm = pp.gains, pp.cfg, pp.arm
        p_ref, v_ref, l_target, phase = reference(cfg, p, t)
        ref = Reference(p=p_ref, v=v_ref, yaw=jp.asarray(0.0), sd_enable=jp.asarray(False),
                        plate_home=jp.asarray(False), l_fixed=jp.asarray(-1.0), T_back_max=jp.asarray(NO_CAP))
        cmd, cst = cascade(gains, p, meas, ref, st.cascade)
        # the plate follows the probe's schedule, rate-limited like eq. (5)'s command
        l_ref = rate_limit(st.l_ref, l_target, p.l_rate, p.control_dt)
        cmd = dataclasses.replace(cmd, l=l_ref)
        tau = arm_control(gains.arm, arm, meas.q_arm, meas.qd_arm, meas.R, common.stow_reference(p))
        info = PolicyInfo(phase=phase, expect_contact=jp.asarray(False), scored=jp.asarray(False), f_gate=meas.f_n,
                          alpha_ref=cmd.alpha, l_ref=l_ref, thrust=cmd.thrust, tau_arm=tau, setpoint=cmd.sp)
        return common.ctrl_vector(idx, nu, cmd, tau), ProbeState(cascade=cst, l_ref=l_ref), info

    return policy


def policy_params(params: Params = Params(), gains: Gains | None = None, cfg: ProbeConfig | None = None):
    return PolicyParams(gains=Gains() if gains is None else gains, cfg=ProbeConfig() if cfg is None else cfg,
                        arm=common.arm_model(params, model_mod.Variant()))


# the start is Task 1's: hover at cfg.p0, level, arm stowed (both configs carry p0)
initial_qpos = common.initial_qpos
initial_data = common.initial_data


@dataclasses.dataclass
class ProbeRun:
    trace: dict
    compile_s: float
    run_s: float
    engine: str


def run(params: Params = Params(), variant: model_mod.Variant = model_mod.Variant(),
        cfg: ProbeConfig | None = None, engine: str = "mjx", env: sim.Env | None = None,
        sample_hz: float = 100.0) -> ProbeRun:
    """Fly the probe once on MJX or on the MuJoCo C engine; the trace holds the true state,
    the sensors' readings (``sim.MEASURED_FIELDS``), the commands and the controls."""
    env = sim.Env.make() if env is None else env
    cfg = ProbeConfig() if cfg is None else cfg
    built = model_mod.build(params, variant)
    ticks, n = sim.sampling(params, cfg.duration(params), sample_hz)
    policy = make_policy(built.idx, built.mj_model.nu)
    pp = policy_params(params, cfg=cfg)
    if engine == "c":
        t0 = time.perf_counter()
        trace = sim.rollout_c(built, policy, params, pp, initial_qpos(built, cfg, params),
                              np.zeros(built.mj_model.nv), ProbeState.zero(), n, ticks, env=env)
        return ProbeRun(trace, 0.0, time.perf_counter() - t0, "c")
    if engine != "mjx":
        raise ValueError(f"engine must be 'mjx' or 'c', got {engine!r}")
    rollout = jax.jit(sim.make_rollout(built, policy, n, ticks))
    (trace, _), compile_s, run_s = sim.compile_and_run(rollout, built.mjx_model, params, pp,
                                                       initial_data(built, cfg, params), ProbeState.zero(), env)
    return ProbeRun(trace, compile_s, run_s, "mjx")
