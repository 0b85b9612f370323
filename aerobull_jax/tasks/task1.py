"""Seed Task 1: push on the wall with the alignment frame and self-displace the CoM.

Phases (jittable: ``jnp.where`` on traced values, no Python control flow):

0. APPROACH: from hover, a minimum-jerk way-point to a stand-off in front of the wall.
1. PRESS: the set-point moves "inside" the wall, so that the impedance controller
   pushes with ``f_push``; wait for stable contact.
2. SELF_DISPLACE: the PI law (seed eq. (5)) moves the plate. Zone 1 is while alpha
   rises; Zone 2 starts when alpha first reaches 89 deg (seed Fig. 9).
3. RETURN (Zone 3): the plate goes back to l = 0 and alpha falls.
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
from aerobull_jax.control.cascade import CascadeState, Gains, cascade, contact_gate
from aerobull_jax.control.friction_probe import K_LOWER, PATH_POINTS, UNLOAD
from aerobull_jax.control.lean import LeanState, posture_lean
from aerobull_jax.control.types import NO_CAP, Measurement, Reference
from aerobull_jax.params import Params
from aerobull_jax.sim import causes
from aerobull_jax.tasks import common
from aerobull_jax.tasks.base import PolicyInfo, PolicyParams, Task
from aerobull_jax.tasks.common import (arm_model, contact_started, ctrl_vector, flight_setpoint, initial_data,
                                       initial_qpos, stow_reference)

# The flight and arm helpers Task 2 and the probe share are in ``tasks.common``; task1 re-exports
# them (``task1.initial_data``, ``task1.minjerk``, ...) for the callers that import them from here.
minjerk = common.minjerk

APPROACH, PRESS, SELF_DISPLACE, RETURN = 0, 1, 2, 3
PHASE_NAMES = ("approach", "press", "self-displacement", "return")
F_PUSH_N = 10.0  # N, the default push: the set-point's penetration times K_x
#: s, the default phase lengths: approach, press, stable contact, Zones 1 and 2, Zone 3
T_APPROACH_S, T_PRESS_S, T_STABLE_S, T_SD_S, T_RETURN_S = 3.0, 1.0, 0.5, 14.0, 7.0
#: s, the default run (``Task1Config().duration``), without making an array (a check reads it)
DURATION_S = T_APPROACH_S + T_PRESS_S + T_STABLE_S + T_SD_S + T_RETURN_S + 0.5
ALPHA_REACHED_DEG = 89.0  # the seed's "alpha ~ 90 deg"; l_at_alpha90 is read here


def _f(x):
    return dataclasses.field(default_factory=lambda: jp.asarray(x, dtype=float))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Task1Config:
    """Way-points and timing of Task 1 (pytree leaves, so they can be batched)."""

    p0: jax.Array = _f([0.0, 0.0, 1.0])  # m, start (hover)
    gap: jax.Array = _f(0.05)  # m, tip stand-off at the end of the approach
    t_approach: jax.Array = _f(T_APPROACH_S)  # s
    t_press: jax.Array = _f(T_PRESS_S)  # s, ramp of the set-point into the wall
    t_stable: jax.Array = _f(T_STABLE_S)  # s, stable contact needed before self-displacement
    f_push: jax.Array = _f(F_PUSH_N)  # N, set-point penetration times K_x
    t_sd: jax.Array = _f(T_SD_S)  # s, Zones 1 and 2
    t_return: jax.Array = _f(T_RETURN_S)  # s, Zone 3
    yaw: jax.Array = _f(0.0)  # rad
    l_fixed: jax.Array = _f(-1.0)  # m, drive the plate to this l instead of eq. (5); < 0: eq. (5)
    l_limit: jax.Array = _f(-1.0)  # m, eq. (5)'s plate limit (a safe limit from identify); < 0: the stroke's
    # the energy posture's lean with l_fixed (control.lean.posture_lean); lean_f <= 0: none (the seed's)
    lean_f: jax.Array = _f(0.0)  # N
    lean_ramp: jax.Array = _f(2.0)  # s
    lean_slide_max: jax.Array = _f(0.0025)  # m
    lean_tau: jax.Array = _f(0.3)  # s, the slip watch's low-pass on the measured tip
    # 1: the probe and the slip watch read the tip odometer (sensing.SensorNoise.tip); 0: the tip
    # from the motion capture, the attitude and the gyro (the seed's sensors; Task 1's default, and the
    # energy posture flies 1: tasks.energy_posture)
    odometer: jax.Array = _f(0.0)  # -
    # the friction probe (control.friction_probe) before the lean: probe_rate <= 0: none (lean_f and
    # l_fixed are flown as given); the path's table (posture.path) and the margin on mu's lower bound
    probe_rate: jax.Array = _f(0.0)  # N/s
    probe_s: jax.Array = _f(np.linspace(0.0, 1.0, PATH_POINTS))  # N, friction capacities (increasing)
    probe_f: jax.Array = _f(np.zeros(PATH_POINTS))  # N, the optimum's friction load at each
    probe_l: jax.Array = _f(np.zeros(PATH_POINTS))  # m, its plate position
    margin: jax.Array = _f(0.8)  # -, the share of mu's lower bound the posture loads
    # the lean's gains (control.friction_probe; lean_tuning tunes them): the lower bound is the estimate
    # less probe_k_lower sd, and the capacity moves to the posture's at probe_unload times the probe's rate
    probe_k_lower: jax.Array = _f(K_LOWER)  # -, sd
    probe_unload: jax.Array = _f(UNLOAD)  # -, in probe rates

    def replace(self, **kw) -> "Task1Config":
        return dataclasses.replace(self, **{k: jp.asarray(v, dtype=float) for k, v in kw.items()})

    @property
    def t_sd_earliest(self) -> float:
        """s, the earliest self-displacement can start (``contact_started`` needs the press
        done), so eq. (5)'s gains cannot act on anything before it."""
        return float(self.t_approach) + float(self.t_press)

    @property
    def duration(self) -> float:
        """s, a run long enough for every phase (summed as Python floats: a check reads it, and
        an array sum would compile)."""
        return sum(float(x) for x in (self.t_approach, self.t_press, self.t_stable, self.t_sd, self.t_return)) + 0.5


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Task1State:
    phase: jax.Array  # int32
    t_sd_start: jax.Array  # s
    t_contact: jax.Array  # s
    cascade: CascadeState
    lean: LeanState | None = None  # the energy posture's (static: None leaves the lean out of the program)

    @staticmethod
    def zero(lean: bool = False):
        return Task1State(phase=jp.zeros((), jp.int32), t_sd_start=jp.zeros(()),
                          t_contact=jp.zeros(()), cascade=CascadeState.zero(), lean=LeanState.zero() if lean else None)


def reference(cfg: Task1Config, gains: Gains, p: Params, t, meas: Measurement, st: Task1State):
    """Task 1's set-point and phase logic. Returns (Reference, new Task1State)."""
    p_ref, v_ref = flight_setpoint(cfg, gains, p, t, st.phase >= PRESS)
    stable, t_contact = contact_started(cfg, gains, p, t, meas, st.t_contact)
    to_press = (st.phase == APPROACH) & (t >= cfg.t_approach)
    to_sd = (st.phase == PRESS) & stable
    to_return = (st.phase == SELF_DISPLACE) & (t >= st.t_sd_start + cfg.t_sd)
    phase = st.phase + to_press.astype(jp.int32) + to_sd.astype(jp.int32) + to_return.astype(jp.int32)
    t_sd_start = jp.where(to_sd, t, st.t_sd_start)
    sd = phase == SELF_DISPLACE
    # static: the energy posture's lean only where the state carries one (Task1State.zero(lean=True))
    f_lean, lean_st, l_fixed = ((None, None, cfg.l_fixed) if st.lean is None
                                else posture_lean(p, cfg, meas, st.lean, t, sd, st.cascade.obs.r,
                                                  gains.observer.K_o, phase == APPROACH))
    ref = Reference(p=p_ref, v=v_ref, yaw=cfg.yaw, sd_enable=sd,
                    plate_home=phase == RETURN, l_fixed=l_fixed, T_back_max=jp.asarray(NO_CAP),
                    l_limit=jp.where(cfg.l_limit >= 0, cfg.l_limit, NO_CAP), lean=f_lean)
    return ref, dataclasses.replace(st, phase=phase, t_sd_start=t_sd_start, t_contact=t_contact, lean=lean_st)


def policy_params(params: Params = Params(), variant: model_mod.Variant = model_mod.Variant(),
                  gains: Gains | None = None, cfg: Task1Config | None = None):
    """The ``PolicyParams`` (gains, Task1Config, arm model) of ``make_policy``'s policy."""
    return PolicyParams(gains=Gains() if gains is None else gains, cfg=Task1Config() if cfg is None else cfg,
                        arm=arm_model(params, variant))


def make_policy(idx: model_mod.Index, nu: int):
    """The Task 1 policy tick for ``sim.make_rollout``.

    Policy params are ``PolicyParams`` (gains, Task1Config, arm model). The arm stays stowed, held
    by its own joint PD (seed: in Task 1 the arm stays still).
    """

    def policy(pp, p: Params, t, meas: Measurement, st: Task1State):
        gains, cfg, arm = pp.gains, pp.cfg, pp.arm
        meas, cst = contact_gate(gains, p, meas, st.cascade)  # f_n: load cell or observer
        ref, st = reference(cfg, gains, p, t, meas, dataclasses.replace(st, cascade=cst))
        cmd, cst = cascade(gains, p, meas, ref, st.cascade)
        tau = arm_control(gains.arm, arm, meas.q_arm, meas.qd_arm, meas.R, stow_reference(p))
        info = PolicyInfo(phase=st.phase, expect_contact=st.phase >= SELF_DISPLACE,
                          scored=st.phase == SELF_DISPLACE, f_gate=meas.f_n, alpha_ref=cmd.alpha, l_ref=cmd.l,
                          thrust=cmd.thrust, tau_arm=tau, setpoint=cmd.sp)
        return ctrl_vector(idx, nu, cmd, tau), dataclasses.replace(st, cascade=cst), info

    return policy


# ----------------------------------------------------------------------------- metrics
def zone_masks(phase, alpha_deg):
    """(zone1, zone2, zone3) boolean masks over the samples (seed Fig. 9); JAX arrays.

    Zone 2 begins where alpha first reaches 89 deg while self-displacing.
    """
    sd = phase == SELF_DISPLACE
    reached = sd & (alpha_deg >= ALPHA_REACHED_DEG)
    after = (jp.arange(phase.shape[0]) >= jp.argmax(reached)) & reached.any()
    return sd & ~after, sd & after, phase == RETURN


def zones(trace) -> dict:
    """The zone masks of a NumPy trace, for plots."""
    z = zone_masks(jp.asarray(trace["phase"]), jp.degrees(jp.asarray(trace["alpha"])))
    return {name: np.asarray(m) for name, m in zip(("zone1", "zone2", "zone3"), z)}


#: Trace fields that ``metrics_jax`` reads; a sweep records only these.
METRIC_FIELDS = ("t", "alpha", "l", "phase", "f_n", "f_gate", "flipped", "slipped", "contact_lost", "nonfinite",
                 "slide", "travel", "solver_unconverged", "solver_active_changes", "energy", "phase_time")
GATE_N = 2.0  # N, the contact gate's force (SelfDisplacementGains.f_contact's default)
NO_CONTACT_N = 0.5  # N, below it the tip does not touch (sim.Health.f_contact)
#: s: a gate reading counts as a false trigger only with no contact this close before or
#: after it. At first contact the tip bounces (a 27 N spike, then 0.3 N) while the observer,
#: which integrated the impact, reads the push; and a sampled trace can miss an impact the
#: observer saw between two samples. Neither is a trigger in free air.
QUIET_S = 0.2
SETTLED_DEG = 88.0  # deg: alpha within 2 deg of 90 counts as reached (rise) and settled
SETTLE_BAND = 0.02  # -: l within 2 % of its travel of the final l counts as settled
SETTLE_BAND_MIN = 0.001  # m: the band of a plate that hardly moved
SETTLE_HOLD_S = 1.0  # s: a settled stretch shorter than this at the end of the phase does not count


def metrics_jax(trace, p: Params) -> dict:
    """Task 1's numbers from one trace, as JAX scalars: jittable and vmappable.

    Missing quantities (Zone 2 never reached) are NaN. Both times count from
    the start of self-displacement (stable contact). ``rise_time_s``: until
    alpha first comes within 2 deg of 90 deg. ``settle_time_s``: until alpha
    stays there and the plate stays within 2 % of its travel (at least 1 mm)
    of where it ends the phase, the usual 2 % settling time; NaN if that
    stretch is shorter than 1 s at the end of the phase. The plate's rate
    limit sets a floor under the rise time that no gain can beat; what the
    gains decide is how far the plate runs on past that and how soon it stops.
    ``max_over_displacement_m`` is the largest d - L with d = (m_S/m) l, the
    displacement the controller believes in; an unknown CoM error adds to the
    true one.
    """
    t, phase, l = trace["t"], trace["phase"], trace["l"]
    alpha_deg = jp.degrees(trace["alpha"])
    n = t.shape[0]
    i = jp.arange(n)
    nan = jp.nan
    sd = phase == SELF_DISPLACE
    _, z2, z3 = zone_masks(phase, alpha_deg)
    any2 = z2.any()
    first = jp.argmax(z2)
    cnt2 = jp.maximum(z2.sum(), 1)
    mean2 = lambda x: jp.where(any2, jp.sum(jp.where(z2, x, 0.0)) / cnt2, nan)  # noqa: E731
    last2 = jp.max(jp.where(z2, i, -1))
    last3 = jp.max(jp.where(z3, i, -1))
    reached = sd & (alpha_deg >= SETTLED_DEG)
    i_sd0 = jp.argmax(sd)
    t_sd0 = t[i_sd0]
    last_sd = jp.max(jp.where(sd, i, -1))
    l_fin = l[jp.maximum(last_sd, 0)]
    band = jp.maximum(SETTLE_BAND * jp.abs(l_fin - l[i_sd0]), SETTLE_BAND_MIN)
    unsettled = sd & ((alpha_deg < SETTLED_DEG) | (jp.abs(l - l_fin) > band))
    k_settle = jp.maximum(jp.max(jp.where(unsettled, i, -1)) + 1, i_sd0)
    t_settle = t[jp.minimum(k_settle, n - 1)]
    settled = sd.any() & (k_settle <= last_sd) & (t[jp.maximum(last_sd, 0)] - t_settle >= SETTLE_HOLD_S)
    d = p.m_S / p.m * l
    out = {
        "l_at_alpha90_m": jp.where(any2, l[first], nan),
        "l_star_m": mean2(l),
        "l_end_zone2_m": jp.where(any2, l[last2], nan),
        "alpha_zone2_deg": mean2(alpha_deg),
        "alpha_max_deg": jp.max(alpha_deg),
        "push_force_zone2_N": mean2(trace["f_n"]),
        "rise_time_s": jp.where(reached.any(), t[jp.argmax(reached)] - t_sd0, nan),
        "settle_time_s": jp.where(settled, t_settle - t_sd0, nan),
        "l_end_zone3_m": jp.where(last3 >= 0, l[last3], nan),
        "alpha_end_zone3_deg": jp.where(last3 >= 0, alpha_deg[last3], nan),
        "max_over_displacement_m": jp.max(d) - p.L,
        "zone2_reached": any2,
    }
    for k in ("flipped", "slipped", "contact_lost", "nonfinite"):
        out[k] = trace[k][-1]
    slide = trace["slide"][-1]  # the run's totals, per phase (sim.SLIDE_NOTE)
    out["slide_onset_mm"] = 1e3 * slide[PRESS]
    out["slide_mm"] = 1e3 * slide[SELF_DISPLACE]
    out["slide_return_mm"] = 1e3 * slide[RETURN]
    out["travel_mm"] = 1e3 * trace["travel"][-1][SELF_DISPLACE]
    for k in ("solver_unconverged", "solver_active_changes"):  # counted with the implicit derivative
        out[k] = trace[k][-1] if k in trace else jp.zeros((), jp.int32)
    # the contact gate (a load cell or the momentum observer): how long after the tip's true
    # force first passes the gate's 2 N self-displacement starts, and how long the gate read
    # more than 2 N with no contact within QUIET_S of it (a false trigger)
    if "f_gate" in trace:
        dt = t[1] - t[0] if n > 1 else 0.0
        true_on = trace["f_n"] > GATE_N
        t_true = jp.where(true_on.any(), t[jp.argmax(true_on)], nan)
        out["gate_delay_s"] = jp.where(sd.any() & true_on.any(), t_sd0 - t_true, nan)
        # the last contact at or before each sample, and the next one at or after it
        touch = trace["f_n"] >= NO_CONTACT_N
        last = jax.lax.cummax(jp.where(touch, t, -jp.inf))
        nxt = -jax.lax.cummax(jp.where(touch, -t, -jp.inf), reverse=True)
        near = (t - last <= QUIET_S) | (nxt - t <= QUIET_S)
        out["false_gate_s"] = dt * jp.sum((trace["f_gate"] > GATE_N) & ~near)
    if "energy" in trace:
        e, T = trace["energy"][-1], trace["phase_time"][-1]
        out["power_press_W"] = jp.where(T[PRESS] > 0, e[PRESS] / jp.maximum(T[PRESS], 1e-9), nan)
        out["power_sd_W"] = jp.where(T[SELF_DISPLACE] > 0, e[SELF_DISPLACE] / jp.maximum(T[SELF_DISPLACE], 1e-9), nan)
        out["energy_sd_J"] = e[SELF_DISPLACE]
        out["energy_J"] = jp.sum(e)
    out["d_star_m"] = p.m_S / p.m * out["l_star_m"]
    out.update(causes.failure(trace, p.l_max))  # why, in which phase and when a failed run failed
    return out


def metrics(trace, p: Params) -> dict:
    """``metrics_jax`` of a NumPy trace, as plain Python numbers; the failure's cause by its name
    (``sim.causes.CAUSES``: "none" if the run did not fail) and its phase as an int (-1: none)."""
    m = metrics_jax({k: jp.asarray(trace[k]) for k in METRIC_FIELDS if k in trace}, p)
    out = {k: (bool(v) if v.dtype == bool else float(v)) for k, v in m.items()}
    if "fail_cause" in m:
        out["fail_cause"], out["fail_phase"] = causes.CAUSES[int(m["fail_cause"])], int(m["fail_phase"])
    return out


# ----------------------------------------------------------------------------- runner
@dataclasses.dataclass
class Task1Run:
    trace: dict
    metrics: dict
    compile_s: float
    run_s: float
    engine: str
    final: object = None  # the policy's last Task1State (MJX runs; NumPy leaves)


def run(params: Params = Params(), variant: model_mod.Variant = model_mod.Variant(),
        gains: Gains | None = None, cfg: Task1Config | None = None, duration: float | None = None,
        engine: str = "mjx", sample_hz: float = 50.0, progress=None, env: sim.Env | None = None,
        lean: bool | None = None, model_opts: dict | None = None) -> Task1Run:
    """Run Task 1 once, on MJX (jitted scan) or on the MuJoCo C engine.

    The defaults are the realistic vehicle: ``Params()`` (rotor lag, servo and plate
    limits), ``sim.Env.make()`` (sensor noise at its documented level, seed 0) and
    ``Gains()`` (the contact gate reads the momentum observer). ``progress(done,
    total)``, if given, is called as trace samples complete.
    """
    env = sim.Env.make() if env is None else env
    gains = Gains() if gains is None else gains
    cfg = Task1Config() if cfg is None else cfg
    duration = cfg.duration if duration is None else float(duration)
    lean = bool(np.any(np.asarray(cfg.lean_f) > 0)) if lean is None else lean  # its code only where asked
    st0 = Task1State.zero(lean=lean)
    built = model_mod.build(params, variant, **(model_opts or {}))  # model_opts: e.g. the friction cone
    ticks_per_sample, n_samples = sim.sampling(params, duration, sample_hz)
    policy = make_policy(built.idx, built.mj_model.nu)
    pp = policy_params(params, variant, gains, cfg)
    if engine == "c":
        t0 = time.perf_counter()
        trace = sim.rollout_c(built, policy, params, pp, initial_qpos(built, cfg, params),
                              np.zeros(built.mj_model.nv), st0, n_samples,
                              ticks_per_sample, progress=progress, env=env)
        run_s = time.perf_counter() - t0
        return Task1Run(trace, metrics(trace, params), 0.0, run_s, "c")
    if engine != "mjx":
        raise ValueError(f"engine must be 'mjx' or 'c', got {engine!r}")
    hook = None if progress is None else (lambda i: progress(int(i), n_samples))
    rollout = jax.jit(sim.make_rollout(built, policy, n_samples, ticks_per_sample, progress=hook))
    d0 = initial_data(built, cfg, params)
    (trace, (_, final, _)), compile_s, run_s = sim.compile_and_run(rollout, built.mjx_model, params, pp, d0,
                                                                   st0, env)
    return Task1Run(trace, metrics(trace, params), compile_s, run_s, "mjx", final)


# ----------------------------------------------------------------------------- the task's record
#: The metric columns a study's table keeps (``metrics_jax``'s names).
COLUMNS = ("l_star_m", "l_at_alpha90_m", "l_end_zone2_m", "alpha_zone2_deg", "rise_time_s",
           "settle_time_s", "max_over_displacement_m", "push_force_zone2_N", "slide_mm", "slide_onset_mm",
           "travel_mm", "gate_delay_s", "false_gate_s", "power_sd_W", "energy_J",
           "flipped", "slipped", "contact_lost", "nonfinite", "fail_cause", "fail_phase", "fail_time_s")


def study_summary(table: dict, ok) -> dict:
    """A study's headline statistics: slips, slides, Zone 2 and l*'s quantiles (samples ``ok``
    neither flipped nor went non-finite)."""
    ok = ok & np.isfinite(table["l_star_m"])
    ls = table["l_star_m"][ok]
    q = {f"q{int(100 * p):02d}": float(np.quantile(ls, p)) for p in (0.05, 0.25, 0.5, 0.75, 0.95)} if ok.any() else {}
    return {"slip_probability": float(np.mean(table["slipped"])), "slip_threshold_mm": 1e3 * sim.Health().slip_slide,
            "slide_mm_quantiles": {f"q{int(100 * p):02d}": float(np.nanquantile(table["slide_mm"], p))
                                   for p in (0.5, 0.9, 0.99)},
            "slide_onset_mm_median": float(np.nanmedian(table["slide_onset_mm"])),
            "zone2_reached_fraction": float(np.mean(np.isfinite(table["l_star_m"]))),
            "l_star_quantiles_m": q, **causes_summary(table)}


def causes_summary(table: dict) -> dict:
    """The share of the samples that failed by each cause (``sim.causes``), the share that failed
    before self-displacement began (in approach or press) and the sample count. Empty for a table
    written before the causes were recorded."""
    if "fail_cause" not in table:
        return {}
    codes, phase, n = np.asarray(table["fail_cause"]), np.asarray(table["fail_phase"]), len(table["fail_cause"])
    return {"failure_by_cause": {c: float(np.mean(codes == k)) for k, c in enumerate(causes.CAUSES) if k},
            "failure_before_sd": float(np.mean((codes > 0) & (phase >= 0) & (phase < SELF_DISPLACE))),
            "failure_sample_size": int(n)}


def study_config() -> Task1Config:
    """A study's Task 1: up to the end of Zone 2 (no return phase)."""
    return Task1Config().replace(t_return=0.0)


TASK = Task(name="task1", config=study_config, state0=Task1State.zero, make_policy=make_policy,
            policy_params=policy_params, initial_qpos=initial_qpos, duration=lambda cfg, samples: cfg.duration,
            metric_fields=METRIC_FIELDS, metrics=metrics_jax, columns=COLUMNS, summary=study_summary)


# the differentiable forms of the metrics (``sweep --sensitivities``), re-exported: ``task1.SENS_METRICS``
from aerobull_jax.tasks.task1_sensitivity import SENS_METRICS, sensitivity_metrics  # noqa: E402, F401
