"""The energy posture as a study task (``aerobull sweep --task energy``, the Monte Carlo of
``aerobull energy --posture energy``): Task 1 pushing ``PUSH_N`` with the friction probe first
(``control.friction_probe``: the vehicle measures mu on board), then the statics optimum at the margin
of the probe's lower bound (``control.lean``).

A sample is one flight. Its ``probe_rate`` (an ``axes`` row, N/s) is the probe's ramp, and 0 flies
the same push with the plate at home and no lean (``l_fixed`` = 0): so one table flies the lean and
its baseline on the same vehicle, noise and wind (``SweepSpec.noise_group`` pairs them). ``margin``
(a row too) is the share of mu's lower bound the posture loads. The probe and the slip watch read
the tip odometer (``odometer``, a row: 0 is the seed's sensors), and the wall's contact is stiffer in
friction than the MJCF's (``IMPRATIO``).

Power is the rotors' electrical power (``energy.rotor_power`` of each rotor's actual thrust, the
engine's actuator force after its lag, tallied each control tick: ``sim.Health``'s energy), averaged
over the last ``WINDOW_S`` of the push. What the probe found is read from the policy's final state
(``Task.final``): the estimate, its sd, the lower bound, whether it was censored, and whether the
watch took the lean back.
"""

from __future__ import annotations

import functools

import jax.numpy as jp
import numpy as np

from aerobull_jax.params import Params
from aerobull_jax.tasks import task1
from aerobull_jax.tasks.base import Task

#: N, the study's push (the seed's Task 1)
PUSH_N = 10.0
#: N/s, the probe's friction ramp along the optimum's path (its plate then moves at up to 0.036 m/s of
#: the lead screw's 0.04)
PROBE_RATE = 0.85
#: s, the push after the probe: the plate's move to the posture, the settle, and the power window
T_AFTER_PROBE_S = 8.0
#: s, the end of the push over which the power is averaged
WINDOW_S = 4.0
#: -, the share of the lower bound of mu N the lean loads, unless told otherwise
MARGIN = 0.8
#: the wall contact's impratio for the lean (the MJCF's is 10). The lean holds friction at 80% of
#: mu N for 8 s or more, and a soft friction row lets a held tip creep, the slower the higher it is:
#: at a 4 N hold 137 um/s at 10, 19 at 100 (experiments/results/contact_creep.md). At 10 the
#: odometer's watch took the lean back in 456 of 512 held-out samples, at 100 in none
#: (experiments/results/energy_mc_impratio.md). A static friction contact does not creep below its
#: limit. At 1000 the seed's Task 1 itself changed (contact_creep), so the lean stops at 100.
IMPRATIO = 100.0


@functools.lru_cache(maxsize=8)
def probe_config(params: Params = Params(), push: float = PUSH_N, margin: float = MARGIN) -> task1.Task1Config:
    """Task 1 pushing ``push`` N with the probe (``posture.path``'s table at ``push``), then the lean at
    ``margin``; with ``probe_rate`` set to 0 it is the plate at home (``l_fixed`` 0) with no lean. The
    push lasts the probe's longest ramp and ``T_AFTER_PROBE_S``."""
    from aerobull_jax import posture
    from aerobull_jax.control import friction_probe

    path = posture.path(params, push, friction_probe.PATH_POINTS)
    t_sd = max(float(path["s"][-1] / PROBE_RATE + T_AFTER_PROBE_S), task1.T_SD_S)
    return task1.Task1Config().replace(f_push=push, probe_rate=PROBE_RATE, probe_s=path["s"], probe_f=path["f"],
                                       probe_l=path["l"], margin=margin, lean_ramp=0.5, t_sd=t_sd, l_fixed=0.0,
                                       odometer=1.0)


def window_power(trace) -> jp.ndarray:
    """W, the rotors' mean electrical power over the last ``WINDOW_S`` of the push (Task 1's
    self-displacement phase), from the energy tally (``trace["energy"]``, ``trace["phase_time"]``:
    per phase, cumulative): exact over the window that starts at the first trace sample inside it.
    NaN if the push lasted under ``WINDOW_S``."""
    e = jp.asarray(trace["energy"])[:, task1.SELF_DISPLACE]
    T = jp.asarray(trace["phase_time"])[:, task1.SELF_DISPLACE]
    t_end, e_end = T[-1], e[-1]
    inside = T >= t_end - WINDOW_S
    k = jp.argmax(inside)
    span = t_end - T[k]
    return jp.where((t_end >= WINDOW_S) & (span > 0), (e_end - e[k]) / jp.maximum(span, 1e-9), jp.nan)


METRIC_FIELDS = (*task1.METRIC_FIELDS, "f_t")
#: the columns of ``task1.metrics_jax`` the study keeps
TASK1_COLUMNS = ("travel_mm", "slide_mm", "flipped", "slipped", "contact_lost", "nonfinite", "fail_cause",
                 "fail_phase", "fail_time_s")
COLUMNS = ("power_W", "friction_carried_N", *TASK1_COLUMNS, "probe_done", "mu_estimate", "mu_sd", "mu_lower",
           "mu_censored", "probe_capacity_N", "lean_started", "lean_unloaded")


def metrics_jax(trace, p: Params) -> dict:
    """The trace's numbers, as JAX scalars: the window's power and the friction the wall carried
    then (N, the tangential tip force along z, mean over the window's trace samples), with Task 1's
    travel, slide and failures."""
    m = task1.metrics_jax(trace, p)
    T = jp.asarray(trace["phase_time"])[:, task1.SELF_DISPLACE]
    w = (T >= T[-1] - WINDOW_S) & (T > 0) & (jp.asarray(trace["phase"]) == task1.SELF_DISPLACE)
    f_z = jp.asarray(trace["f_t"])[:, 1]
    carried = jp.where(w.any(), jp.sum(jp.where(w, f_z, 0.0)) / jp.maximum(w.sum(), 1), jp.nan)
    return {"power_W": window_power(trace), "friction_carried_N": carried, **{k: m[k] for k in TASK1_COLUMNS}}


def final_metrics(state: task1.Task1State, p: Params) -> dict:
    """What the probe and the lean ended with (``control.lean.LeanState``): the estimate of mu, its
    sd and the lower bound flown (NaN where the probe did not finish), whether it was censored (no
    slip by the path's end: the estimate is a lower bound), its capacity at the end (N: while probing,
    the one asked; once done, the one the posture flies), and whether the lean began and was taken
    back."""
    from aerobull_jax.control import friction_probe

    pr = state.lean.probe
    done = pr.stage == friction_probe.DONE
    nan = jp.nan
    return {"probe_done": done, "mu_estimate": jp.where(done, pr.mu_hat, nan), "mu_sd": jp.where(done, pr.mu_sd, nan),
            "mu_lower": jp.where(done, pr.lower(), nan), "mu_censored": done & pr.censored, "probe_capacity_N": pr.s,
            "lean_started": state.lean.started, "lean_unloaded": state.lean.unloaded}


def study_summary(table: dict, ok) -> dict:
    """The flights with the probe and without it (``probe_rate`` 0), each with its count: finished
    probes, leans taken back, failures, and the median power of those that did not fail."""
    out = {}
    for name, rows in (("lean", table["probe_rate"] > 0), ("l0", table["probe_rate"] <= 0)):
        good = rows & ok & (table["fail_cause"] == 0) & np.isfinite(table["power_W"])
        out[name] = {"flights": int(rows.sum()), "failed": int(np.sum(rows & (table["fail_cause"] != 0))),
                     "median_power_W": float(np.median(table["power_W"][good])) if good.any() else None}
        if name == "lean":
            out[name].update(probe_done=int(np.sum(rows & table["probe_done"])),
                             lean_unloaded=int(np.sum(rows & table["lean_unloaded"])))
    return out


def study_config(params: Params = Params()) -> task1.Task1Config:
    """The study's flight: the push, with no return phase after it (nothing there is scored, and a
    flip while returning would count against the lean), as Task 1's study."""
    return probe_config(params).replace(t_return=0.0)


def policy_params(params: Params = Params(), gains=None, cfg=None):
    return task1.policy_params(params, gains=gains, cfg=study_config(params) if cfg is None else cfg)


def nominal() -> dict:
    """The probe is on, and it and the watch read the tip odometer (``Task1Config``'s own defaults, 0,
    are the seed's Task 1 and sensors)."""
    return {"probe_rate": PROBE_RATE, "odometer": 1.0}


TASK = Task(name="energy", config=study_config, state0=lambda: task1.Task1State.zero(lean=True),
            make_policy=task1.make_policy, policy_params=policy_params, initial_qpos=task1.initial_qpos,
            duration=lambda cfg, samples: cfg.duration, metric_fields=METRIC_FIELDS, metrics=metrics_jax,
            columns=COLUMNS, summary=study_summary, nominal=nominal, final=final_metrics, impratio=IMPRATIO)
