"""Seed Task 2: the arm pushes on the wall, with a displaced and a non-displaced CoM.

The operation flow of the seed's Fig. 7 (jittable phase logic):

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

import jax
import jax.numpy as jp
import mujoco
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim, statics
from aerobull_jax.control.arm import ArmModel, ArmReference, arm_control, ik
from aerobull_jax.control.cascade import CascadeState, Gains, cascade, contact_gate
from aerobull_jax.control.types import NO_CAP, Measurement, Reference
from aerobull_jax.params import Params
from aerobull_jax.tasks import common, task1
from aerobull_jax.tasks.base import PolicyInfo, PolicyParams

APPROACH, PRESS, DISPLACE, EXTEND, PUSH = 0, 1, 2, 3, 4
PHASE_NAMES = ("approach", "press", "displace", "extend", "push")
SCENARIOS = ("a", "b")
STEADY_S = 2.0  # s, the end of PUSH over which steady values are averaged
T_DISPLACE_S = 9.0  # s, the default time for the plate to reach its target and settle
T_EXTEND_S = 2.0  # s, the arm's unfolding
T_PUSH_S = 6.0  # s, the push
#: s, the default run (``Task2Config().duration``), without making an array (a check reads it)
DURATION_S = task1.T_APPROACH_S + task1.T_PRESS_S + task1.T_STABLE_S + T_DISPLACE_S + T_EXTEND_S + T_PUSH_S + 0.3
F_ARM_N = 5.0  # N, the end effector's push (seed: 5 N)
EE_GAP_M = 0.01  # m, the end effector's pre-contact stand-off from the wall


def _f(x):
    return dataclasses.field(default_factory=lambda: jp.asarray(x, dtype=float))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Task2Config:
    flight: task1.Task1Config = dataclasses.field(default_factory=task1.Task1Config)
    l_target: jax.Array = _f(0.28)  # m, plate position before the push (a: l*, b: 0)
    l_push: jax.Array = _f(-1.0)  # m, plate position during the push; < 0: stay at l_target
    t_displace: jax.Array = _f(T_DISPLACE_S)  # s, allowed for the plate to reach l_target and settle
    t_extend: jax.Array = _f(T_EXTEND_S)  # s, arm unfolding
    t_ramp: jax.Array = _f(1.0)  # s, force ramp
    t_push: jax.Array = _f(T_PUSH_S)  # s, pushing
    f_arm: jax.Array = _f(F_ARM_N)  # N, normal force of the end effector (seed: 5 N)
    ee_gap: jax.Array = _f(EE_GAP_M)  # m, pre-contact stand-off of the end effector
    l_C: jax.Array = _f(0.05)  # m, EE contact height above the frame tip's (seed: 0.05 m in Task 2)
    T_back_max: jax.Array = _f(NO_CAP)  # N, cap on the back group's thrust (the Fig. 8 study: T2)
    f_push_extra: jax.Array = _f(0.0)  # N, extra push asked of the vehicle, ramped in as PUSH begins
    t_push_ramp: jax.Array = _f(3.0)  # s, its ramp
    t_arm_delay: jax.Array = _f(0.0)  # s, from the start of PUSH to the start of the arm's force ramp

    def replace(self, **kw) -> "Task2Config":
        return dataclasses.replace(self, **{k: jp.asarray(v, dtype=float) for k, v in kw.items()})

    @property
    def duration(self) -> float:
        f = self.flight  # Python floats: a check reads it, and an array sum would compile
        return sum(float(x) for x in (f.t_approach, f.t_press, f.t_stable, self.t_displace, self.t_extend,
                                      self.t_push)) + 0.3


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


def ee_target(p: Params, l, gap, l_C):
    """EE set-point relative to the shoulder (plate x-z, m): ``gap`` before the wall,
    ``l_C`` (m) above the frame tip. The wall is at x_B = L + L0 while the tip touches it."""
    x = p.x_tip - p.r_ee - gap - (l + p.arm_mount_x)
    z = p.h_r + l_C - p.arm_mount_z
    return jp.array([x, z])


def arm_reference(cfg: Task2Config, p: Params, arm: ArmModel, t, meas: Measurement, st: Task2State):
    stow = jp.array([p.q_stow1, p.q_stow2])
    q_pre = ik(arm, ee_target(p, meas.l, cfg.ee_gap, cfg.l_C))
    s, _ = common.minjerk((t - st.t_phase) / cfg.t_extend)
    q_des = jp.where(st.phase == EXTEND, stow + s * (q_pre - stow), stow)
    ramp = jp.clip((t - st.t_phase - cfg.t_arm_delay) / cfg.t_ramp, 0.0, 1.0)
    pushing = st.phase == PUSH
    return ArmReference(force_mode=pushing, q=q_des, f_push=jp.where(pushing, cfg.f_arm * ramp, 0.0),
                        z=ee_target(p, meas.l, 0.0, cfg.l_C)[1])


def plate_target(cfg: Task2Config, phase, t_in):
    """m, the plate set-point: l_target, then, once the arm's force is in (t_in s into
    PUSH), a ramp over t_ramp to l_push (if l_push >= 0)."""
    s = jp.clip((t_in - cfg.t_arm_delay - cfg.t_ramp) / cfg.t_ramp, 0.0, 1.0)
    moving = (phase == PUSH) & (cfg.l_push >= 0)
    return jp.where(moving, cfg.l_target + s * (cfg.l_push - cfg.l_target), cfg.l_target)


def reference(cfg: Task2Config, gains: Gains, p: Params, t, meas: Measurement, st: Task2State):
    f = cfg.flight
    p_ref, v_ref = common.flight_setpoint(f, gains, p, t, st.phase >= PRESS)
    # the extra push: the set-point goes deeper into the wall as PUSH begins
    t_in = t - st.t_phase
    s = jp.clip(t_in / cfg.t_push_ramp, 0.0, 1.0)
    extra = jp.where(st.phase == PUSH, cfg.f_push_extra * s, 0.0) / gains.impedance.K[0]
    p_ref = p_ref + jp.array([1.0, 0.0, 0.0]) * extra
    stable, t_contact = common.contact_started(f, gains, p, t, meas, st.t_contact)
    go = jp.stack([
        (st.phase == APPROACH) & (t >= f.t_approach),
        (st.phase == PRESS) & stable,
        (st.phase == DISPLACE) & (t >= st.t_phase + cfg.t_displace),
        (st.phase == EXTEND) & (t >= st.t_phase + cfg.t_extend),
    ]).any()
    phase = st.phase + go.astype(jp.int32)
    t_phase = jp.where(go, t, st.t_phase)
    ref = Reference(p=p_ref, v=v_ref, yaw=f.yaw, sd_enable=phase >= DISPLACE,
                    plate_home=jp.asarray(False),
                    l_fixed=plate_target(cfg, phase, t_in),
                    T_back_max=cfg.T_back_max)
    return ref, dataclasses.replace(st, phase=phase, t_phase=t_phase, t_contact=t_contact)


def make_policy(idx: model_mod.Index, nu: int):
    """Task 2's policy tick: policy params are ``PolicyParams`` (gains, Task2Config, arm model)."""

    def policy(pp, p: Params, t, meas: Measurement, st: Task2State):
        gains, cfg, arm = pp.gains, pp.cfg, pp.arm
        meas, cst = contact_gate(gains, p, meas, st.cascade)  # f_n: load cell or observer
        ref, st = reference(cfg, gains, p, t, meas, dataclasses.replace(st, cascade=cst))
        cmd, cst = cascade(gains, p, meas, ref, st.cascade)  # the arm is a disturbance to it
        tau = arm_control(gains.arm, arm, meas.q_arm, meas.qd_arm, meas.R,
                          arm_reference(cfg, p, arm, t, meas, st))
        info = PolicyInfo(phase=st.phase, expect_contact=st.phase >= DISPLACE, scored=st.phase == PUSH,
                          f_gate=meas.f_n, alpha_ref=cmd.alpha, l_ref=cmd.l, thrust=cmd.thrust, tau_arm=tau,
                          setpoint=cmd.sp)
        return common.ctrl_vector(idx, nu, cmd, tau), dataclasses.replace(st, cascade=cst), info

    return policy


# ----------------------------------------------------------------------------- metrics
def steady_mask(trace):
    """The last ``STEADY_S`` of PUSH, over which steady values are averaged (all False if no push)."""
    t, phase = np.asarray(trace["t"]), np.asarray(trace["phase"])
    push = phase == PUSH
    if not push.any():
        return push
    return push & (t >= t[push][-1] - STEADY_S)


def _moments(built: model_mod.Built, p: Params, trace, i) -> dict:
    """Pitch moments (N m, about y_B) of every external force on the vehicle at trace sample i.

    The axis is the front rotors' thrust line at the frame tip's height, the point
    (L, 0, h_r) of the body frame: the seed's moment point for eq. (6). The forces
    are the engine's: each rotor's ``actuator_force`` along its site's axis (and its
    drag torque, ``gear[5]`` times the thrust), gravity at the whole vehicle's CoM
    (MuJoCo's ``subtree_com``), and the wall's forces on the tip and the end
    effector at their contact points. In a steady push their sum is the rate of
    change of angular momentum, about 0.
    """
    m = built.mj_model
    idx = built.idx
    d = mujoco.MjData(m)
    d.qpos[:] = trace["qpos"][i]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    b = idx.base_body
    R = d.xmat[b].reshape(3, 3)
    P = d.xpos[b] + R @ np.array([p.L, 0.0, p.h_r])

    def moment(pos_w, F_w, tau_w=None):
        r, F = R.T @ (np.asarray(pos_w) - P), R.T @ np.asarray(F_w)
        out = np.cross(r, F)[1]
        return out + (0.0 if tau_w is None else (R.T @ tau_w)[1])

    act = np.asarray(trace["act_force"][i])
    out = {"back_thrust": 0.0, "front_thrust": 0.0, "rotor_drag": 0.0}
    f_back = np.zeros(3)
    for n in range(1, 9):
        a = idx.act_rotor[n - 1]
        site = m.site(f"rotor{n}").id
        axis = d.site_xmat[site].reshape(3, 3)[:, 2]
        F = act[a] * axis
        key = "front_thrust" if n in model_mod.FRONT else "back_thrust"
        out[key] += moment(d.site_xpos[site], F)
        out["rotor_drag"] += (R.T @ (act[a] * m.actuator_gear[a, 5] * axis))[1]
        if n in model_mod.BACK:
            f_back += R.T @ F
    mass = float(m.body_subtreemass[b])
    g = np.asarray(m.opt.gravity)
    com = d.subtree_com[b]
    out["gravity"] = moment(com, mass * g)
    wall_x = p.x_wall
    tip, ee = d.site_xpos[m.site("tip").id], d.site_xpos[m.site("ee").id]
    f_tip, f_ee = np.asarray(trace["f_tip_w"][i]), np.asarray(trace["f_ee_w"][i])
    at = lambda pos: np.array([wall_x, pos[1], pos[2]])  # noqa: E731  contact point on the wall
    out["tip_normal"] = moment(at(tip), [f_tip[0], 0.0, 0.0])
    out["tip_friction"] = moment(at(tip), [0.0, f_tip[1], f_tip[2]])
    out["ee_normal"] = moment(at(ee), [f_ee[0], 0.0, 0.0])
    out["ee_friction"] = moment(at(ee), [0.0, f_ee[1], f_ee[2]])
    out["f_g_measured_N"] = float(f_back[2])
    out["f_h_back_N"] = float(f_back[0])
    out["T2_N"] = float(np.linalg.norm(f_back[[0, 2]]))
    out["com_ahead_of_front_rotors_m"] = float((R.T @ (com - d.xpos[b]))[0] - p.L)
    out["tip_friction_N"] = float((R.T @ f_tip)[2])
    out["ee_friction_N"] = float((R.T @ f_ee)[2])
    return out


def moment_budget(built: model_mod.Built, p: Params, trace, mask) -> dict:
    """How the arm's moment f_C1 l_C is carried in the steady push, in N m (``mask``: samples).

    ``arm`` is the moment of the EE's normal force about the front-rotor axis at the
    frame tip's height (nose up); each path is the opposing moment of one kind of
    force, so that ``back_thrust + gravity + tip_friction + other = arm`` holds when
    the vehicle is at rest. ``other`` is the sum of ``other_parts`` (front thrust,
    EE friction, the tip's normal force, rotor drag), each computed, not a remainder;
    ``residual_Nm`` is what the paths leave over, the vehicle's rate of change of
    angular momentum (small when the push is steady).
    """
    rows = [_moments(built, p, trace, i) for i in np.flatnonzero(mask)]
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    other_parts = {k: mean[k] for k in ("front_thrust", "ee_friction", "tip_normal", "rotor_drag")}
    budget = {"back_thrust": mean["back_thrust"], "gravity": mean["gravity"],
              "tip_friction": mean["tip_friction"], "other": sum(other_parts.values()),
              "arm": -mean["ee_normal"]}
    residual = budget["arm"] - sum(budget[k] for k in ("back_thrust", "gravity", "tip_friction", "other"))
    return {"moment_budget_Nm": budget, "other_parts_Nm": other_parts, "residual_Nm": residual,
            **{k: mean[k] for k in ("f_g_measured_N", "f_h_back_N", "T2_N", "com_ahead_of_front_rotors_m",
                                    "tip_friction_N", "ee_friction_N")}}


def metrics(trace, p: Params, built: model_mod.Built, l_C: float) -> dict:
    """Steady-state and peak numbers of one scenario's trace (NumPy), with its moment budget."""
    t = np.asarray(trace["t"])
    push = np.asarray(trace["phase"]) == PUSH
    nan = float("nan")
    slide = 1e3 * np.asarray(trace["slide"][-1])  # mm per phase (sim.SLIDE_NOTE)
    m = {"flipped": bool(trace["flipped"][-1]), "nonfinite": bool(trace["nonfinite"][-1]),
         "contact_lost": bool(trace["contact_lost"][-1]), "slipped": bool(trace["slipped"][-1]),
         "l_m": nan, "push_reached": bool(push.any()), "l_C_m": float(l_C),
         "slide_onset_mm": float(slide[PRESS]), "slide_displace_mm": float(slide[DISPLACE]),
         "slide_push_mm": float(slide[PUSH]), "travel_push_mm": float(1e3 * np.asarray(trace["travel"][-1])[PUSH])}
    if not push.any() or m["flipped"] or m["nonfinite"]:
        return dict(m, tau1_Nm=nan, tau2_Nm=nan, tau_peak_Nm=nan, ee_force_N=nan, frame_force_N=nan,
                    alpha_deg=nan, eq67=None, moment_budget_Nm=None)
    steady = steady_mask(trace)
    tau = np.abs(np.asarray(trace["tau_arm"]))
    f_ee = np.asarray(trace["f_ee"])
    f_tip = np.asarray(trace["f_n"])
    m.update(
        tau1_Nm=float(tau[steady, 0].mean()), tau2_Nm=float(tau[steady, 1].mean()),
        tau_peak_Nm=float(tau[push].max()),
        ee_force_N=float(f_ee[steady].mean()), frame_force_N=float(f_tip[steady].mean()),
        alpha_deg=float(np.degrees(np.asarray(trace["alpha"])[steady].mean())),
        pitch_deg=float(np.degrees(np.asarray(trace["rpy"])[steady, 1].mean())),
        l_m=float(np.asarray(trace["l"])[steady].mean()),
        ee_contact_lost=bool((f_ee[steady] < 0.5).any()),
        t_steady_s=[float(t[steady][0]), float(t[steady][-1])],
    )
    m.update(moment_budget(built, p, trace, steady))
    m["eq67"] = eq67_check(p, f_C1=m["ee_force_N"], f_C2=m["frame_force_N"], l_C=l_C, T2=m["T2_N"],
                           f_g_measured=m["f_g_measured_N"], alpha_deg=m["alpha_deg"])
    return m


def eq67_check(p: Params, f_C1, f_C2, l_C, T2, f_g_measured, alpha_deg) -> dict:
    """Seed eqs. (6)-(7) against the measured push, for the model's l1 + l2 = 2 L.

    Eq. (6): moments about the front rotors, with the CoM on them and no friction,
    leave the back thrust's vertical part ``f_g = f_C1 l_C / (l1 + l2)`` to carry
    the arm's moment. With the back thrust T2 (measured, or the cap that holds it),
    the tilt is then ``alpha = arccos(f_g / T2)`` and eq. (7) gives the push
    ``f_h = f_C1 + f_C2 = sqrt(T2^2 - f_g^2)``. Each prediction sits beside the
    measured value, and ``f_h_if_f_g_zero_N`` (= T2) is what a vehicle that carried
    the moment some other way would push. ``f_h_from_measured_f_g_N`` is eq. (7)
    with the measured f_g: the horizontal force balance, which holds whatever
    carries the moment.
    """
    l12 = 2 * p.L
    f_g6 = float(statics.f_g_arm(f_C1, l_C, l12))
    f_h7 = float(statics.f_h_arm(f_C1, l_C, T2, l12))
    alpha6 = float(np.degrees(np.arccos(np.clip(f_g6 / T2, -1.0, 1.0)))) if T2 > 0 else float("nan")
    f_h = f_C1 + f_C2
    rel = lambda x, ref: (x - ref) / ref if ref else float("nan")  # noqa: E731
    return {"l1_plus_l2_m": l12, "l_C_m": l_C, "T2_N": T2, "f_C1_N": f_C1, "f_h_measured_N": f_h,
            "f_g_eq6_N": f_g6, "f_g_measured_N": f_g_measured, "f_g_rel_err": rel(f_g_measured, f_g6),
            "alpha_eq67_deg": alpha6, "alpha_measured_deg": alpha_deg, "alpha_err_deg": alpha_deg - alpha6,
            "f_h_eq7_N": f_h7, "f_h_rel_err": rel(f_h, f_h7), "f_h_if_f_g_zero_N": T2,
            "f_h_from_measured_f_g_N": float(np.sqrt(max(T2 ** 2 - f_g_measured ** 2, 0.0)))}


# ----------------------------------------------------------------------------- runner
@dataclasses.dataclass
class Task2Run:
    trace: dict  # name -> trace of that scenario
    metrics: dict  # name -> metrics
    compile_s: float
    run_s: float
    l_star: float


#: m, each scenario's two beams (the seed: (b)'s are 4 times as long as (a)'s)
BEAMS = {"a": 0.05, "b": 0.2}


def displace_time(params: Params, l_star: float) -> float:
    """s, the time both scenarios allow the plate: its travel to l* at the rate limit, then 2 s
    to settle (the same timeline for (a) and (b))."""
    return float(l_star / params.l_rate + 2.0)


def scenarios(params: Params, l_star: float, mu: float = 0.5):
    """(variant, Task2Config) of scenarios (a) displaced and (b) non-displaced."""
    base = Task2Config()
    t = displace_time(params, l_star)
    a = (model_mod.Variant(mu=mu, arm_L1=BEAMS["a"], arm_L2=BEAMS["a"]),
         base.replace(l_target=l_star, t_displace=t, l_C=params.l_C))
    b = (model_mod.Variant(mu=mu, arm_L1=BEAMS["b"], arm_L2=BEAMS["b"]),
         base.replace(l_target=0.0, t_displace=t, l_C=params.l_C))  # same timeline as (a)
    return {"a": a, "b": b}


def cases(params: Params = Params(), l_star: float = 0.281, f_arm: float = 5.0, mu: float = 0.5,
          gains: Gains | None = None, env: sim.Env | None = None, model_opts: dict | None = None) -> dict:
    """{scenario: ``common.Case``} of both scenarios (``env``: as in ``task1.run``; both share it;
    ``model_opts``: ``model.build``'s options, e.g. the friction cone)."""
    env, gains, out = sim.Env.make() if env is None else env, Gains() if gains is None else gains, {}
    for k, (variant, cfg) in scenarios(params, l_star, mu).items():
        built, cfg = model_mod.build(params, variant, **(model_opts or {})), cfg.replace(f_arm=f_arm)
        out[k] = common.Case(built, PolicyParams(gains, cfg, common.arm_model(params, variant)),
                             common.initial_data(built, cfg.flight, params), env, cfg.duration)
    return out


def results(params: Params, cs: dict, traces, compile_s: float, run_s: float, l_star: float) -> Task2Run:
    """The ``Task2Run`` of the scenarios ``cs`` (``cases``) from their traces, in their order."""
    traces = dict(zip(cs, traces))
    mets = {k: metrics(traces[k], params, c.built, float(c.pp.cfg.l_C)) for k, c in cs.items()}
    return Task2Run(traces, mets, compile_s, run_s, l_star)


def run(params: Params = Params(), l_star: float = 0.281, f_arm: float = 5.0, mu: float = 0.5,
        gains: Gains | None = None, sample_hz: float = 50.0, env: sim.Env | None = None,
        model_opts: dict | None = None) -> Task2Run:
    """Both scenarios in one vmapped MJX rollout (``env``, ``model_opts``: as in ``cases``)."""
    cs = cases(params, l_star, f_arm, mu, gains, env, model_opts)
    b0 = cs["a"].built
    traces, compile_s, run_s = common.run_cases(cs.values(), params, make_policy(b0.idx, b0.mj_model.nu),
                                                Task2State.zero(), sample_hz)
    return results(params, cs, traces, compile_s, run_s, l_star)


def min_l_star(params: Params, L1: float = 0.05, L2: float = 0.05) -> float:
    """m, the least plate position from which scenario (a)'s arm reaches its pre-contact pose."""
    reach = 0.98 * (L1 + L2)  # a little short of straight, where J^T has authority along x
    z = params.h_r + params.l_C - params.arm_mount_z
    x_max = float(np.sqrt(max(reach ** 2 - z ** 2, 0.0)))
    return params.x_tip - params.r_ee - EE_GAP_M - params.arm_mount_x - x_max


# ----------------------------------------------------------------------------- eqs. (6)-(7) and Fig. 8
#: The eqs. (6)-(7) / Fig. 8 statics study is in ``tasks.fig8``: it runs this module's policy,
#: so task2 cannot import it at load time (a cycle); ``task2.statics_study`` and the others
#: still resolve, loaded on first use.
_FIG8 = ("com_x", "l_com_on_front_rotors", "FIG8_F_C1", "FIG8_L_C", "FIG8_T2", "WAIT_SHORT_M", "StaticsStudy",
         "statics_study")


def __getattr__(name):
    if name in _FIG8:
        from aerobull_jax.tasks import fig8

        return getattr(fig8, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
