"""Task 2 as a study (``aerobull sweep --task task2``): scenario (b), the arm pushing from a
non-displaced CoM, over the tool mass, the beams and the arm's force, with jittable metrics.

The study's sample is scenario (b) of ``task2.scenarios`` at the seed's l* (its plate at
0, beams of 0.2 m); a quantity the spec does not vary keeps that scenario's value.
Every sample reads the same sensor-noise sequence (common random numbers: the key of
``Env.make(seed)``, as ``aerobull task2`` runs both scenarios), so that differences
between samples come from what varies, not from the noise draw; the peak joint torque
is the peak of a signal computed from noisy encoders, and a different draw moves it by
several percent. Hence the nominal sample is Task 2 (b) itself.
"""

from __future__ import annotations

import jax.numpy as jp
import numpy as np

from aerobull_jax.control.cascade import Gains
from aerobull_jax.params import Params
from aerobull_jax.tasks import common, task2
from aerobull_jax.tasks.base import PolicyParams, Task

#: m, the l* that sets the study's timeline (the seed's; ``aerobull task2`` takes Task 1's)
L_STAR_SEED = 0.281
#: Hz, the trace rate of ``aerobull task2``: the peak torque is read at it
SAMPLE_HZ = 50.0


def study_config(params: Params = Params()) -> task2.Task2Config:
    """Scenario (b) at the seed's l*."""
    return task2.scenarios(params, L_STAR_SEED)["b"][1]


def nominal() -> dict:
    """Scenario (b)'s values of the quantities of ``axes`` that differ from the table's nominal
    (``task2.scenarios``' own constants: no array is made, so a check can call it)."""
    b = task2.BEAMS["b"]
    return {"arm_L1": b, "arm_L2": b, "l_target": 0.0, "t_displace": task2.displace_time(Params(), L_STAR_SEED)}


def policy_params(params: Params = Params(), gains: Gains | None = None, cfg=None) -> PolicyParams:
    from aerobull_jax import model

    v = task2.scenarios(params, L_STAR_SEED)["b"][0]
    return PolicyParams(gains=Gains() if gains is None else gains, cfg=study_config(params) if cfg is None else cfg,
                        arm=common.arm_model(params, model.Variant(arm_L1=v.arm_L1, arm_L2=v.arm_L2)))


def duration(cfg: task2.Task2Config, samples: dict) -> float:
    """s, the study's run: scenario (b)'s, longer by as much as the longest ``t_displace`` drawn
    exceeds the configuration's, so that every sample pushes for the whole ``t_push``."""
    t = samples.get("t_displace")
    extra = max(0.0, float(np.max(t)) - float(cfg.t_displace)) if t is not None else 0.0
    return cfg.duration + extra


def initial_qpos(built, cfg: task2.Task2Config, params: Params = Params()) -> np.ndarray:
    return common.initial_qpos(built, cfg.flight, params)


#: Trace fields ``metrics_jax`` reads.
METRIC_FIELDS = ("t", "phase", "tau_arm", "f_ee", "f_n", "alpha", "l", "slide", "travel",
                 "flipped", "slipped", "contact_lost", "nonfinite")
COLUMNS = ("tau_peak_Nm", "tau1_Nm", "tau2_Nm", "ee_force_N", "frame_force_N", "alpha_deg", "l_m",
           "push_reached", "slide_push_mm", "travel_push_mm", "flipped", "slipped", "contact_lost", "nonfinite")


def metrics_jax(trace, p: Params) -> dict:
    """Task 2's numbers of one trace, as JAX scalars (``task2.metrics`` without the moment budget):
    the peak |joint torque| over the push at the trace rate, and means over its last
    ``task2.STEADY_S``. NaN where the push was never reached or the run failed."""
    t, phase = trace["t"], trace["phase"]
    push = phase == task2.PUSH
    reached = push.any()
    t_end = jp.max(jp.where(push, t, -jp.inf))
    steady = push & (t >= t_end - task2.STEADY_S)
    cnt = jp.maximum(steady.sum(), 1)
    done = trace["flipped"][-1] | trace["nonfinite"][-1]
    ok = reached & ~done
    nan = jp.nan
    mean = lambda x: jp.where(ok, jp.sum(jp.where(steady, x, 0.0)) / cnt, nan)  # noqa: E731
    tau = jp.abs(trace["tau_arm"])
    out = {"tau_peak_Nm": jp.where(ok, jp.max(jp.where(push[:, None], tau, 0.0)), nan),
           "tau1_Nm": mean(tau[:, 0]), "tau2_Nm": mean(tau[:, 1]), "ee_force_N": mean(trace["f_ee"]),
           "frame_force_N": mean(trace["f_n"]), "alpha_deg": mean(jp.degrees(trace["alpha"])),
           "l_m": mean(trace["l"]), "push_reached": reached,
           "slide_push_mm": 1e3 * trace["slide"][-1][task2.PUSH],
           "travel_push_mm": 1e3 * trace["travel"][-1][task2.PUSH]}
    for k in ("flipped", "slipped", "contact_lost", "nonfinite"):
        out[k] = trace[k][-1]
    return out


def study_summary(table: dict, ok) -> dict:
    """The study's headline: the peak joint torque's quantiles and the failures, with the count."""
    held = ok & np.isfinite(table["tau_peak_Nm"])
    tau = table["tau_peak_Nm"][held]
    q = {f"q{int(100 * p):02d}": float(np.quantile(tau, p)) for p in (0.05, 0.25, 0.5, 0.75, 0.95)} \
        if held.any() else {}
    limit = Params().arm_tau_max
    return {"tau_peak_quantiles_Nm": q, "held": int(held.sum()), "slip_probability": float(np.mean(table["slipped"])),
            "contact_lost_probability": float(np.mean(table["contact_lost"])),
            "arm_tau_max_Nm": limit, "saturated": int(np.sum(held & (table["tau_peak_Nm"] >= 0.999 * limit)))}


TASK = Task(name="task2", config=study_config, state0=task2.Task2State.zero, make_policy=task2.make_policy,
            policy_params=policy_params, initial_qpos=initial_qpos, duration=duration,
            metric_fields=METRIC_FIELDS, metrics=metrics_jax, columns=COLUMNS, summary=study_summary,
            start=lambda cfg: cfg.flight.p0, nominal=nominal, sample_hz=SAMPLE_HZ, common_noise=True)
