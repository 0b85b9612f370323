"""``aerobull task1 --posture energy``: push at the posture of least rotor power, in closed loop.

The statics optimum (``posture.optimal``: plate position l, friction load f <= margin mu N) for
the push and the friction the vehicle assumes is flown as Task 1 with the plate held at that l
(``Task1Config.l_fixed``, in place of eq. (5)) and the lean (``control.lean``): the vertical
command drops by f, the altitude integral is held, the friction's moment is fed forward, and a
slip watch on the measured tip takes the lean back (and the plate home) once the tip slides. The
same vehicle, noise and push is flown again with the plate at home and no lean (``power_l0_W``).

Power is the rotors' electrical power (``energy.rotor_power`` of each rotor's actual thrust, the
engine's actuator force after its lag), averaged over the last ``WINDOW_S`` of the push.

The friction is measured on board (``control.friction_probe``: the vehicle walks the optimum's
path until its tip slips, and flies the optimum at the margin of the estimate's lower bound), or
assumed (``--mu-assumed``, no probe: the plan is made before the flight). ``travel_mm`` is the tip's
real travel along the wall since it was loaded (the engine's, creep and the probe's slip included);
``slide_mm`` Task 1's slide at the Coulomb limit.
"""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params

# the study task's (one place): the push's end over which the power is averaged (s)
from aerobull_jax.tasks.energy_posture import TASK, WINDOW_S

#: the sensor-noise scale up to which the probe's and the watch's thresholds hold: on the tip odometer
#: (the posture's sensing), the CUSUM's 0.1 mm is 7 sd of a step at scale 1; on the seed's sensors
#: (``Task1Config.odometer`` 0), the measured tip's noise is 2.4 mm per axis per tick at scale 1,
#: 0.31 mm after its filter, against the watch's 2.5 mm (``Task1Config.lean_slide_max``)
MAX_NOISE = 1.0


def check(params: Params, mu: float, push: float, mu_assumed, margin: float, sensor_noise: float = 1.0):
    """``mu_assumed`` None: the probe measures mu."""
    checks.mu(mu)
    checks.push_force(push, params)
    if mu_assumed is not None:
        checks.mu(mu_assumed, "--mu-assumed")
        if not mu_assumed > 0:
            raise ValueError("--mu-assumed must be > 0: without friction the posture is the plate at home")
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"--margin must be in (0, 1] (the share of mu N the lean may load), got {margin:g}")
    if sensor_noise > MAX_NOISE:
        raise ValueError(f"--posture energy's slip watch is set for sensor noise up to x{MAX_NOISE:g} (its probe's "
                         f"and its watch's thresholds against the sensors' noise), got x{sensor_noise:g}")


def plan(params: Params, push: float, mu_assumed: float, margin: float):
    """The statics optimum to fly, or a one-line ``ValueError`` if none holds every limit."""
    from aerobull_jax import posture

    opt = posture.optimal(params, push, mu_assumed, margin)
    if not bool(opt.feasible):
        raise ValueError(f"no posture holds a {push:g} N push within the thrust and stroke limits at mu {mu_assumed:g} "
                         f"and margin {margin:g}")
    return opt


def power(trace) -> float:
    """W, the rotors' mean electrical power over the push's last ``WINDOW_S`` (a NumPy trace's energy
    tally: ``tasks.energy_posture.window_power``, the study's own)."""
    from aerobull_jax.tasks.energy_posture import window_power

    return float(window_power({k: trace[k] for k in ("energy", "phase_time")}))


def configs(params: Params, push: float, mu_assumed, margin: float, opt=None) -> dict:
    """{"energy", "l0"}: the Task1Configs of the energy posture (the probe's where ``mu_assumed`` is
    None, else the plan ``opt`` flown as it is) and of the plate at home, for one batch."""
    from aerobull_jax.tasks import task1
    from aerobull_jax.tasks.energy_posture import probe_config

    if mu_assumed is None:
        energy = probe_config(params, push, margin)
        # the plate at home and no lean: the same configuration with the probe off (its l_fixed is 0)
        return {"energy": energy, "l0": energy.replace(probe_rate=0.0)}
    l_opt = max(float(opt.l), 0.0)  # at the l >= 0 bound float32 may leave -1e-7, which would mean eq. (5)
    # no probe: the plan flown as it is, the watch on the tip odometer as the probe's flights
    return {"energy": task1.Task1Config().replace(f_push=push, l_fixed=l_opt, lean_f=float(opt.f), odometer=1.0),
            "l0": task1.Task1Config().replace(f_push=push, l_fixed=0.0)}


def run(out: str, params: Params, mu: float, push: float, mu_assumed, margin: float = 0.8,
        engine: str = "mjx", sample_hz: float = 50.0, ideal: bool = False, env_opts: dict | None = None,
        progress=None, opt=None) -> dict:
    """Fly the energy posture and the plate-at-home posture; write task1_trace.npz (the energy
    posture's), energy_posture.png and summary.json. Returns the summary. ``mu_assumed`` None: the
    probe measures mu in flight, and the optimum is the one it flew."""
    from aerobull_jax import identify, model, plots, posture
    from aerobull_jax.jobs import task1 as task1_job
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1

    env_opts = dict(env_opts or {})
    check(params, mu, push, mu_assumed, margin, env_opts.get("sensor_noise", 1.0))
    params = params.ideal() if ideal else params
    probing = mu_assumed is None
    if not probing:
        opt = plan(params, push, mu_assumed, margin) if opt is None else opt
    common.prepare_out(out)
    ref = posture.postures(params, push)
    cfgs = configs(params, push, mu_assumed, margin, opt)
    variant = model.Variant(mu=mu)
    gains = task1.Gains().with_gate(load_cell=ideal)
    if probing:
        common.log(f"energy posture for {push:g} N, mu measured by the probe (margin {margin:g}); the wall's mu is "
                   f"{mu:g}")
    else:
        common.log(f"energy posture for {push:g} N at assumed mu {mu_assumed:g} (margin {margin:g}): l = "
                   f"{float(opt.l):.4f} m, friction load {float(opt.f):.2f} N; the wall's mu is {mu:g}")
    # both postures in one vmapped rollout, on the lean's program (at home its lean is 0)
    built = model.build(params, variant, impratio=TASK.impratio)  # the lean's contact (energy_posture.IMPRATIO)
    env = checks.make_env(ideal=ideal, **env_opts)
    cases = [tcommon.Case(built, task1.policy_params(params, variant, gains, cfg),
                          task1.initial_data(built, cfg, params), env, cfg.duration) for cfg in cfgs.values()]
    traces, compile_s, run_s, finals = tcommon.run_cases(cases, params, task1.make_policy(built.idx, built.mj_model.nu),
                                                         task1.Task1State.zero(lean=True), sample_hz, finals=True)
    runs = {name: task1.Task1Run(tr, task1.metrics(tr, params), compile_s, run_s, engine, st)
            for name, tr, st in zip(cfgs, traces, finals)}
    act_rotor = built.idx.act_rotor
    tr = runs["energy"].trace
    sd = np.flatnonzero(tr["phase"] == task1.SELF_DISPLACE)
    t_end = float(tr["t"][sd[-1]]) if sd.size else float(tr["t"][-1])
    window = (t_end - WINDOW_S, t_end)
    m = runs["energy"].metrics
    lean = runs["energy"].final.lean  # the policy's own record (control.lean.LeanState)
    started, unloaded = bool(lean.started), bool(lean.unloaded)
    if probing:
        est = probe_record(lean.probe, float(cfgs["energy"].duration), unloaded)
        # the optimum the vehicle flew: at the margin of its estimate's lower bound (none if unfinished)
        opt = (None if est["mu_estimate"] is None else
               posture.optimal(params, push, max(est["mu_lower"], 1e-6), margin))
    else:
        est = {"mu_estimate": mu_assumed, "mu_source": "assumed (--mu-assumed; no probe)"}
    true_opt = posture.optimal(params, push, mu, margin)
    s = {"posture": "energy", "push_N": push, "mu": mu, "mu_assumed": mu_assumed, **est, "margin": margin,
         "optimum": None if opt is None else {
             "l_m": float(opt.l), "alpha_deg": float(np.degrees(opt.alpha)), "friction_load_N": float(opt.f),
             "power_W": float(opt.power), "feasible": bool(opt.feasible)},
         # sanity: the optimum at the wall's true mu, which a vehicle that knew it would fly
         "optimum_true_mu": {"l_m": float(true_opt.l), "friction_load_N": float(true_opt.f),
                             "power_W": float(true_opt.power), "feasible": bool(true_opt.feasible)},
         "power_W": power(tr), "power_l0_W": power(runs["l0"].trace),
         "power_l0_statics_W": float(ref["l_0"].power), "power_alpha90_statics_W": float(ref["alpha_90"].power),
         "power_window_s": list(window), "travel_mm": m["travel_mm"], "slide_mm": m["slide_mm"],
         "friction_carried_N": float(np.mean(np.asarray(tr["f_t"])[(tr["t"] >= window[0]) & (tr["t"] < window[1]), 1])),
         "lean_started": started, "lean_unloaded": unloaded, "fail_cause": m["fail_cause"], "flipped": m["flipped"],
         "contact_lost": m["contact_lost"], "engine": engine, "ideal": ideal, "env": env_opts,
         "slip_sensor": "tip odometer" if float(cfgs["energy"].odometer) > 0.5 else "motion capture",
         "impratio": TASK.impratio,
         "stack": task1_job.stack(params),
         "compile_s": compile_s, "run_s": run_s}
    s["saving_vs_l0_W"] = s["power_l0_W"] - s["power_W"]
    statics_saving = None if opt is None else s["power_l0_statics_W"] - float(opt.power)
    # of what the statics optimum saves (none where it saves under 1 W: the plate at home is the optimum)
    s["saving_share_of_optimum"] = (s["saving_vs_l0_W"] / statics_saving
                                    if statics_saving is not None and statics_saving > 1.0 else None)
    s["power_vs_optimum"] = None if opt is None else s["power_W"] / float(opt.power) - 1.0
    if probing:
        s["probe_slip_after"] = bool(lean.probe.slipped_after)
    identify.save_trace(os.path.join(out, "task1_trace.npz"), tr,
                        {"task": "task1_energy", "config": identify.config_record(cfgs["energy"]), "engine": engine,
                         "sample_hz": float(sample_hz), "ideal": bool(ideal), "env": env_opts, "impratio": TASK.impratio,
                         "stack": task1_job.stack(params), "duration": float(cfgs["energy"].duration)})
    fig = plots.energy_posture(out, {k: r.trace for k, r in runs.items()}, act_rotor, s)
    s["files"] = [os.path.basename(fig), "task1_trace.npz"]
    s = common.jsonable(s)
    common.write_summary(out, s)
    return s


def probe_record(probe, t_run: float, unloaded: bool = False) -> dict:
    """The summary's record of the friction probe's state at the end of a run of ``t_run`` s
    (``friction_probe.ProbeState``); ``unloaded``: the lean's position watch took the lean back."""
    from aerobull_jax.control import friction_probe

    if int(probe.stage) != friction_probe.DONE:
        why = ("the slip watch took the lean back during it (the tip slid twice the watch's travel)" if unloaded
               else "the push ended first")
        return {"mu_estimate": None, "mu_sd": None, "mu_lower": None, "mu_censored": None, "probe_end_s": None,
                "probe_capacity_N": float(probe.s),
                "mu_source": (f"probe (control.friction_probe): unfinished, {why}, at {float(probe.s):.2f} N of "
                              "capacity; no posture was flown after it")}
    censored = bool(probe.censored)
    return {"mu_estimate": float(probe.mu_hat), "mu_sd": float(probe.mu_sd), "mu_lower": float(probe.lower()),
            "mu_censored": censored, "probe_end_s": float(t_run - float(probe.t_done)),
            "mu_source": ("probe (control.friction_probe): no slip by the path's end, so mu_estimate is a lower bound"
                          if censored else "probe (control.friction_probe): the friction the observer saw where the "
                          "tip began to slip, over the normal force")}
