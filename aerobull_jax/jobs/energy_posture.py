"""``aerobull task1 --posture energy``: push at the posture of least rotor power, in closed loop.

The statics optimum (``posture.optimal``: plate position l, friction load f <= margin mu N) for
the push and the friction the vehicle assumes is flown as Task 1 with the plate held at that l
(``Task1Config.l_fixed``, in place of eq. (5)) and the lean (``control.lean``): the vertical
command drops by f, the altitude integral is held, the friction's moment is fed forward, and a
slip watch on the measured tip takes the lean back (and the plate home) once the tip slides. The
same vehicle, noise and push is flown again with the plate at home and no lean (``power_l0_W``).

Power is the rotors' electrical power (``energy.rotor_power`` of each rotor's actual thrust, the
engine's actuator force after its lag), averaged over the last ``WINDOW_S`` of the push. The friction is assumed (``--mu-assumed``): the on-board probe that would
measure it is not built yet, so ``mu_estimate`` is that assumption. ``travel_mm`` is the tip's
real travel along the wall (the engine's, creep included); ``slide_mm`` Task 1's slide at the
Coulomb limit.
"""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params

#: s, the end of the push over which the power is averaged
WINDOW_S = 4.0


#: the sensor-noise scale up to which the slip watch's threshold (``Task1Config.lean_slide_max``)
#: holds: the measured tip's noise is 2.4 mm per axis per tick at scale 1, 0.31 mm after its filter
MAX_NOISE = 1.0


def check(params: Params, mu: float, push: float, mu_assumed, margin: float, sensor_noise: float = 1.0):
    checks.mu(mu)
    checks.push_force(push, params)
    if mu_assumed is None:
        raise ValueError("--posture energy needs --mu-assumed MU (the friction the posture trusts; the on-board "
                         "probe that would measure it is not built yet)")
    checks.mu(mu_assumed, "--mu-assumed")
    if not mu_assumed > 0:
        raise ValueError("--mu-assumed must be > 0: without friction the posture is the plate at home")
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"--margin must be in (0, 1] (the share of mu N the lean may load), got {margin:g}")
    if sensor_noise > MAX_NOISE:
        raise ValueError(f"--posture energy's slip watch is set for sensor noise up to x{MAX_NOISE:g} (its 2.5 mm "
                         f"threshold against the measured tip's noise), got x{sensor_noise:g}")


def plan(params: Params, push: float, mu_assumed: float, margin: float):
    """The statics optimum to fly, or a one-line ``ValueError`` if none holds every limit."""
    from aerobull_jax import posture

    opt = posture.optimal(params, push, mu_assumed, margin)
    if not bool(opt.feasible):
        raise ValueError(f"no posture holds a {push:g} N push within the thrust and stroke limits at mu {mu_assumed:g} "
                         f"and margin {margin:g}")
    return opt


def _power(trace, act_rotor, t0, t1) -> float:
    from aerobull_jax import energy

    w = (trace["t"] >= t0) & (trace["t"] < t1)
    thrust = np.asarray(trace["act_force"])[:, list(act_rotor)]
    return float(np.mean(np.asarray(energy.rotor_power(energy.PowerModel(), thrust)).sum(axis=1)[w]))


def run(out: str, params: Params, mu: float, push: float, mu_assumed: float, margin: float = 0.8,
        engine: str = "mjx", sample_hz: float = 50.0, ideal: bool = False, env_opts: dict | None = None,
        progress=None, opt=None) -> dict:
    """Fly the energy posture and the plate-at-home posture; write task1_trace.npz (the energy
    posture's), energy_posture.png and summary.json. Returns the summary."""
    from aerobull_jax import identify, model, plots, posture
    from aerobull_jax.jobs import task1 as task1_job
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1

    env_opts = dict(env_opts or {})
    check(params, mu, push, mu_assumed, margin, env_opts.get("sensor_noise", 1.0))
    params = params.ideal() if ideal else params
    opt = plan(params, push, mu_assumed, margin) if opt is None else opt
    common.prepare_out(out)
    ref = posture.postures(params, push)
    l_opt = max(float(opt.l), 0.0)  # at the l >= 0 bound float32 may leave -1e-7, which would mean eq. (5)
    cfgs = {"energy": task1.Task1Config().replace(f_push=push, l_fixed=l_opt, lean_f=float(opt.f)),
            "l0": task1.Task1Config().replace(f_push=push, l_fixed=0.0)}
    variant = model.Variant(mu=mu)
    gains = task1.Gains().with_gate(load_cell=ideal)
    common.log(f"energy posture for {push:g} N at assumed mu {mu_assumed:g} (margin {margin:g}): l = "
               f"{float(opt.l):.4f} m, friction load {float(opt.f):.2f} N; the wall's mu is {mu:g}")
    # both postures in one vmapped rollout, on the lean's program (at home its lean is 0)
    built = model.build(params, variant)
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
    s = {"posture": "energy", "push_N": push, "mu": mu, "mu_assumed": mu_assumed, "mu_estimate": mu_assumed,
         "mu_source": "assumed (--mu-assumed; no probe)", "margin": margin,
         "optimum": {"l_m": float(opt.l), "alpha_deg": float(np.degrees(opt.alpha)), "friction_load_N": float(opt.f),
                     "power_W": float(opt.power), "feasible": bool(opt.feasible)},
         "power_W": _power(tr, act_rotor, *window), "power_l0_W": _power(runs["l0"].trace, act_rotor, *window),
         "power_l0_statics_W": float(ref["l_0"].power), "power_alpha90_statics_W": float(ref["alpha_90"].power),
         "power_window_s": list(window), "travel_mm": m["travel_mm"], "slide_mm": m["slide_mm"],
         "friction_carried_N": float(np.mean(np.asarray(tr["f_t"])[(tr["t"] >= window[0]) & (tr["t"] < window[1]), 1])),
         "lean_started": started, "lean_unloaded": unloaded, "fail_cause": m["fail_cause"], "flipped": m["flipped"],
         "contact_lost": m["contact_lost"], "engine": engine, "ideal": ideal, "env": env_opts,
         "stack": task1_job.stack(params),
         "compile_s": compile_s, "run_s": run_s}
    s["saving_vs_l0_W"] = s["power_l0_W"] - s["power_W"]
    statics_saving = s["power_l0_statics_W"] - float(opt.power)
    # of what the statics optimum saves (none where it saves under 1 W: the plate at home is the optimum)
    s["saving_share_of_optimum"] = s["saving_vs_l0_W"] / statics_saving if statics_saving > 1.0 else None
    s["power_vs_optimum"] = s["power_W"] / float(opt.power) - 1.0
    identify.save_trace(os.path.join(out, "task1_trace.npz"), tr,
                        {"task": "task1_energy", "config": identify.config_record(cfgs["energy"]), "engine": engine,
                         "sample_hz": float(sample_hz), "ideal": bool(ideal), "env": env_opts,
                         "stack": task1_job.stack(params), "duration": float(cfgs["energy"].duration)})
    fig = plots.energy_posture(out, {k: r.trace for k, r in runs.items()}, act_rotor, s)
    s["files"] = [os.path.basename(fig), "task1_trace.npz"]
    s = common.jsonable(s)
    common.write_summary(out, s)
    return s
