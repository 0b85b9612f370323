"""Seed Task 2: the arm pushes on the wall, with a displaced and a non-displaced CoM.

The operation flow of the seed's Fig. 8 (jittable phase logic):

0. APPROACH and 1. PRESS, as in Task 1: contact with the alignment frame.
2. DISPLACE: the plate goes to its ideal position l* (from a Task 1 run or
   given); in scenario (b) it stays at 0.
3. EXTEND: the arm unfolds from its stowed pose to a pre-contact pose, ``ee_gap``
   in front of the wall and ``l_C`` above the frame tip (joint PD, min-jerk).
4. PUSH: Jacobian-transpose force control presses the end effector on the wall
   with ``f_arm`` (5 N), ramped in over ``t_ramp``.

Scenario (a): plate at l*, beams L1 = L2 = 0.05 m. Scenario (b): plate at 0,
beams 0.2 m. Both run in one vmapped rollout: same structure, stacked models.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim, statics
from aerobull_jax.control.arm import ArmModel, ArmReference, arm_control, ik
from aerobull_jax.control.cascade import CascadeState, Gains, cascade
from aerobull_jax.control.types import Measurement, Reference
from aerobull_jax.params import G, Params
from aerobull_jax.tasks import task1

APPROACH, PRESS, DISPLACE, EXTEND, PUSH = 0, 1, 2, 3, 4
SCENARIOS = ("a", "b")
STEADY_S = 2.0  # s, the end of PUSH over which steady values are averaged


def _f(x):
    return dataclasses.field(default_factory=lambda: jp.asarray(x, dtype=float))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Task2Config:
    flight: task1.Task1Config = dataclasses.field(default_factory=task1.Task1Config)
    l_target: jax.Array = _f(0.28)  # m, plate position during the push (a: l*, b: 0)
    t_displace: jax.Array = _f(9.0)  # s, allowed for the plate to reach l_target and settle
    t_extend: jax.Array = _f(2.0)  # s, arm unfolding
    t_ramp: jax.Array = _f(1.0)  # s, force ramp
    t_push: jax.Array = _f(6.0)  # s, pushing
    f_arm: jax.Array = _f(5.0)  # N, normal force of the end effector (seed: 5 N)
    ee_gap: jax.Array = _f(0.01)  # m, pre-contact stand-off of the end effector

    def replace(self, **kw) -> "Task2Config":
        return dataclasses.replace(self, **{k: jp.asarray(v, dtype=float) for k, v in kw.items()})

    @property
    def duration(self) -> float:
        f = self.flight
        return float(f.t_approach + f.t_press + f.t_stable + self.t_displace + self.t_extend
                     + self.t_push + 0.3)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Task2State:
    phase: jax.Array
    t_phase: jax.Array  # s, when the current phase began
    t_contact: jax.Array
    cascade: CascadeState

    @staticmethod
    def zero():
        z = jp.zeros(())
        return Task2State(phase=jp.zeros((), jp.int32), t_phase=z, t_contact=z,
                          cascade=CascadeState.zero())


def ee_target(p: Params, l, gap):
    """EE set-point relative to the shoulder (plate x-z, m): ``gap`` before the wall,
    l_C above the frame tip. The wall is at x_B = L + L0 while the tip touches it."""
    x = p.x_tip - p.r_ee - gap - (l + p.arm_mount_x)
    z = p.h_r + p.l_C - p.arm_mount_z
    return jp.array([x, z])


def arm_reference(cfg: Task2Config, p: Params, arm: ArmModel, t, meas: Measurement, st: Task2State):
    stow = jp.array([p.q_stow1, p.q_stow2])
    q_pre = ik(arm, ee_target(p, meas.l, cfg.ee_gap))
    s, _ = task1.minjerk((t - st.t_phase) / cfg.t_extend)
    q_des = jp.where(st.phase == EXTEND, stow + s * (q_pre - stow), stow)
    ramp = jp.clip((t - st.t_phase) / cfg.t_ramp, 0.0, 1.0)
    pushing = st.phase == PUSH
    return ArmReference(force_mode=pushing, q=q_des, f_push=jp.where(pushing, cfg.f_arm * ramp, 0.0),
                        z=ee_target(p, meas.l, 0.0)[1])


def reference(cfg: Task2Config, gains: Gains, p: Params, t, meas: Measurement, st: Task2State):
    f = cfg.flight
    p_ref, v_ref = task1.flight_setpoint(f, gains, p, t, st.phase >= PRESS)
    stable, t_contact = task1.contact_started(f, gains, p, t, meas, st.t_contact)
    go = jp.stack([
        (st.phase == APPROACH) & (t >= f.t_approach),
        (st.phase == PRESS) & stable,
        (st.phase == DISPLACE) & (t >= st.t_phase + cfg.t_displace),
        (st.phase == EXTEND) & (t >= st.t_phase + cfg.t_extend),
    ]).any()
    phase = st.phase + go.astype(jp.int32)
    t_phase = jp.where(go, t, st.t_phase)
    ref = Reference(p=p_ref, v=v_ref, yaw=f.yaw, sd_enable=phase >= DISPLACE,
                    plate_home=jp.asarray(False), l_fixed=cfg.l_target)
    return ref, dataclasses.replace(st, phase=phase, t_phase=t_phase, t_contact=t_contact)


def make_policy(idx: model_mod.Index, nu: int):
    """Task 2's policy tick: policy params are (Gains, Task2Config, ArmModel)."""

    def policy(pp, p: Params, t, meas: Measurement, st: Task2State):
        gains, cfg, arm = pp
        ref, st = reference(cfg, gains, p, t, meas, st)
        cmd, cst = cascade(gains, p, meas, ref, st.cascade)  # the arm is a disturbance to it
        tau = arm_control(gains.arm, arm, meas.q_arm, meas.qd_arm, meas.R,
                          arm_reference(cfg, p, arm, t, meas, st))
        info = dict(phase=st.phase, expect_contact=st.phase >= DISPLACE, alpha_ref=cmd.alpha,
                    l_ref=cmd.l, thrust=cmd.thrust, tau_arm=tau)
        return task1.ctrl_vector(idx, nu, cmd, tau), dataclasses.replace(st, cascade=cst), info

    return policy


# ----------------------------------------------------------------------------- metrics
def metrics(trace, p: Params) -> dict:
    """Steady-state and peak numbers of one scenario's trace (NumPy)."""
    t = np.asarray(trace["t"])
    phase = np.asarray(trace["phase"])
    push = phase == PUSH
    nan = float("nan")
    m = {"flipped": bool(trace["flipped"][-1]), "nonfinite": bool(trace["nonfinite"][-1]),
         "contact_lost": bool(trace["contact_lost"][-1]), "l_m": nan, "push_reached": bool(push.any())}
    if not push.any():
        return dict(m, tau1_Nm=nan, tau2_Nm=nan, tau_peak_Nm=nan, ee_force_N=nan, frame_force_N=nan,
                    alpha_deg=nan, statics_check=None)
    steady = push & (t >= t[push][-1] - STEADY_S)
    tau = np.abs(np.asarray(trace["tau_arm"]))
    back = np.asarray(trace["thrust"])[:, [2, 3, 4, 7]].sum(axis=1)
    f_ee = np.asarray(trace["f_ee"])
    f_tip = np.asarray(trace["f_n"])
    alpha = np.asarray(trace["alpha"])
    l = np.asarray(trace["l"])
    m.update(
        tau1_Nm=float(tau[steady, 0].mean()), tau2_Nm=float(tau[steady, 1].mean()),
        tau_peak_Nm=float(tau[push].max()),
        ee_force_N=float(f_ee[steady].mean()), frame_force_N=float(f_tip[steady].mean()),
        alpha_deg=float(np.degrees(alpha[steady].mean())), l_m=float(l[steady].mean()),
        ee_contact_lost=bool((f_ee[steady] < 0.5).any()),
    )
    m["statics_check"] = statics_check(p, T2=float(back[steady].mean()), f_C1=m["ee_force_N"],
                                       f_C2=m["frame_force_N"], l=m["l_m"])
    return m


def statics_check(p: Params, T2, f_C1, f_C2, l) -> dict:
    """Compare the measured push f_C1 + f_C2 with seed eqs. 5-6 for the measured thrust.

    Eq. 5 takes moments about the front rotors with the CoM on them (r_l = 0):
    the back thrust's vertical part, f_g = f_C1 l_C / (l1 + l2), carries the
    arm's moment. Eq. 6 then gives the push, ``f_h = sqrt(T2^2 - f_g^2)``. The
    equations hold only near r_l = 0 (``applies``). Scenario (b) has its CoM
    midway (r_l = 0.5), where the back thrust carries half the weight as well.
    For it, ``f_h_general_N`` adds eq. 1's share, ``m g r_l``, to f_g.
    """
    l12 = 2 * p.L
    r_l = float(statics.r_l_from_d(p.m_S / p.m * l, p.L))
    fg = float(statics.f_g_arm(f_C1, p.l_C, l12))
    fh = float(statics.f_h_arm(f_C1, p.l_C, T2, l12))
    fg_general = fg + p.m * G * max(r_l, 0.0)
    fh_general = float(np.sqrt(max(T2 ** 2 - fg_general ** 2, 0.0)))
    measured = f_C1 + f_C2
    rel = lambda ref: (measured - ref) / ref if ref > 0 else None  # noqa: E731
    return {"T2_N": T2, "l_C_m": p.l_C, "l1_plus_l2_m": l12, "r_l": r_l,
            "applies": abs(r_l) < 0.05, "f_g_N": fg, "f_h_eq6_N": fh,
            "f_C1_plus_f_C2_N": measured, "rel_diff": rel(fh),
            "f_h_general_N": fh_general, "rel_diff_general": rel(fh_general)}


# ----------------------------------------------------------------------------- runner
@dataclasses.dataclass
class Task2Run:
    trace: dict  # name -> trace of that scenario
    metrics: dict  # name -> metrics
    compile_s: float
    run_s: float
    l_star: float


def scenarios(params: Params, l_star: float, mu: float = 0.5):
    """(variant, Task2Config) of scenarios (a) displaced and (b) non-displaced."""
    base = Task2Config()
    move = lambda l: float(l / params.l_rate + 2.0)  # noqa: E731  plate travel, then settle
    a = (model_mod.Variant(mu=mu, arm_L1=0.05, arm_L2=0.05),
         base.replace(l_target=l_star, t_displace=move(l_star)))
    b = (model_mod.Variant(mu=mu, arm_L1=0.2, arm_L2=0.2),
         base.replace(l_target=0.0, t_displace=move(l_star)))  # same timeline as (a)
    return {"a": a, "b": b}


def run(params: Params = Params(), l_star: float = 0.281, f_arm: float = 5.0, mu: float = 0.5,
        gains: Gains | None = None, sample_hz: float = 50.0) -> Task2Run:
    """Both scenarios in one vmapped MJX rollout."""
    gains = Gains() if gains is None else gains
    sc = scenarios(params, l_star, mu)
    builts = {k: model_mod.build(params, v) for k, (v, _) in sc.items()}
    cfgs = {k: c.replace(f_arm=f_arm) for k, (_, c) in sc.items()}
    b0 = builts["a"]
    ticks, n = sim.sampling(params, cfgs["a"].duration, sample_hz)
    policy = make_policy(b0.idx, b0.mj_model.nu)
    rollout = sim.make_rollout(b0, policy, n, ticks)
    batched = jax.jit(jax.vmap(rollout, in_axes=(0, None, 0, 0, None)))
    stack = lambda xs: jax.tree.map(lambda *a: jp.stack(a), *xs)  # noqa: E731
    mx = model_mod.stack_models([builts[k].mjx_model for k in SCENARIOS])
    pp = stack([(gains, cfgs[k], task1.arm_model(params, sc[k][0])) for k in SCENARIOS])
    d0 = stack([task1.initial_data(builts[k], cfgs[k].flight, params) for k in SCENARIOS])
    t0 = time.perf_counter()
    compiled = batched.lower(mx, params, pp, d0, Task2State.zero()).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    trace, _ = compiled(mx, params, pp, d0, Task2State.zero())
    trace = jax.tree.map(np.asarray, jax.block_until_ready(trace))
    run_s = time.perf_counter() - t0
    traces = {k: jax.tree.map(lambda x: x[i], trace) for i, k in enumerate(SCENARIOS)}
    mets = {k: metrics(traces[k], params) for k in SCENARIOS}
    return Task2Run(traces, mets, compile_s, run_s, l_star)


def min_l_star(params: Params, L1: float = 0.05, L2: float = 0.05) -> float:
    """m, the least plate position from which scenario (a)'s arm reaches its pre-contact pose."""
    reach = 0.98 * (L1 + L2)  # a little short of straight, where J^T has authority along x
    z = params.h_r + params.l_C - params.arm_mount_z
    x_max = float(np.sqrt(max(reach ** 2 - z ** 2, 0.0)))
    return params.x_tip - params.r_ee - float(Task2Config().ee_gap) - params.arm_mount_x - x_max
