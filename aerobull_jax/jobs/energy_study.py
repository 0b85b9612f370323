"""``aerobull energy --posture energy``: the energy posture in closed loop over walls and pushes,
with friction measured on board (issue 25, part 4's first study).

Every (push, wall mu) of ``PUSHES`` x ``MUS`` is flown as ``aerobull task1 --posture energy --push F``
with the friction probe (``jobs.energy_posture.configs``: the vehicle measures mu, then flies the
optimum at the margin of its lower bound), beside the plate at home on the same vehicle, noise and
push, all in one vmapped rollout. Power is the rotors' electrical power averaged over the push's last
``energy_posture.WINDOW_S``. The seed's posture (alpha = 90 deg, the CoM on the front rotors) is the
statics' (``posture.postures``): in closed loop it is within 1% of the statics (``aerobull energy``).

Endurance is minutes of pushing per battery: ``BATTERY_WH`` (a 6S 5000 mAh lithium-polymer pack,
22.2 V x 5.0 Ah = 111 Wh, the class of pack an octocopter of this size carries), of which
``USABLE`` is drawn (the common 80% rule for lithium-polymer cycle life), over the posture's power.
"""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params

PUSHES = (5.0, 10.0, 15.0)  # N
MUS = (0.2, 0.35, 0.5, 0.65, 0.8)
#: Wh, the battery's rated energy (6S 5000 mAh: 22.2 V x 5.0 Ah), and the share of it drawn
BATTERY_WH, USABLE = 111.0, 0.8


def endurance_min(power_W: float) -> float:
    """Minutes of pushing per battery at ``power_W`` (W): USABLE x BATTERY_WH over the power."""
    return 60.0 * USABLE * BATTERY_WH / power_W


def run(out: str = "figures/energy_study", params: Params = Params(), margin: float = 0.8, ideal: bool = False,
        env_opts: dict | None = None, pushes=PUSHES, mus=MUS, mc: dict | None = None) -> dict:
    """Fly the grid; write energy_study.png, energy_study.csv and summary.json to ``out``; with ``mc``
    (``jobs.energy_mc.run``'s keywords), then the Monte Carlo, into the summary's ``monte_carlo``.
    Returns the summary."""
    import jax

    from aerobull_jax import model, plots, posture
    from aerobull_jax.jobs import energy_posture
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1
    from aerobull_jax.tasks.energy_posture import TASK

    env_opts = dict(env_opts or {})
    checks.env(**{k: v for k, v in env_opts.items() if k != "seed"})
    params = params.ideal() if ideal else params
    common.prepare_out(out)
    gains = task1.Gains().with_gate(load_cell=ideal)
    env = checks.make_env(ideal=ideal, **env_opts)
    cases, keys = [], []
    for push in pushes:
        cfgs = energy_posture.configs(params, push, None, margin)
        for mu in mus:
            v = model.Variant(mu=mu)
            b = model.build(params, v, impratio=TASK.impratio)  # the lean's contact (energy_posture.IMPRATIO)
            for name in ("energy", "l0"):
                cfg = cfgs[name]
                cases.append(tcommon.Case(b, task1.policy_params(params, v, gains, cfg),
                                          task1.initial_data(b, cfg, params), env, cfg.duration))
                keys.append((push, mu, name))
    common.log(f"{len(cases)} flights (the probe's posture and the plate at home, {len(pushes)} pushes x "
               f"{len(mus)} walls) in one batch")
    traces, compile_s, run_s, finals = tcommon.run_cases(cases, params, task1.make_policy(b.idx, b.mj_model.nu),
                                                         task1.Task1State.zero(lean=True), 50.0, finals=True)
    runs = {k: (jax.tree.map(np.asarray, tr), fin) for k, tr, fin in zip(keys, traces, finals)}
    rows = []
    for push in pushes:
        ref = posture.postures(params, push)
        a90 = float(ref["alpha_90"].power)
        for mu in mus:
            tr, fin = runs[(push, mu, "energy")]
            tr0, _ = runs[(push, mu, "l0")]
            m = task1.metrics(tr, params)
            p_e, p_0 = energy_posture.power(tr), energy_posture.power(tr0)
            est = energy_posture.probe_record(fin.lean.probe, float(tr["t"][-1]), bool(fin.lean.unloaded))
            opt = posture.optimal(params, push, mu, margin)
            rows.append({"push_N": push, "mu": mu, "mu_estimate": est["mu_estimate"], "mu_lower": est["mu_lower"],
                         "mu_censored": est["mu_censored"], "power_W": p_e, "power_l0_W": p_0,
                         "power_alpha90_statics_W": a90, "power_optimum_true_mu_W": float(opt.power),
                         "saving_vs_l0": 1.0 - p_e / p_0, "saving_vs_alpha90": 1.0 - p_e / a90,
                         "endurance_min": endurance_min(p_e), "endurance_l0_min": endurance_min(p_0),
                         "endurance_alpha90_min": endurance_min(a90), "travel_mm": m["travel_mm"],
                         "lean_unloaded": bool(fin.lean.unloaded), "fail_cause": m["fail_cause"]})
    csv = os.path.join(out, "energy_study.csv")
    cols = list(rows[0])
    with open(csv, "w") as f:
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join("" if r[c] is None else str(r[c]) for c in cols) + "\n")
    s = {"command": "energy_study", "posture": "energy", "margin": margin, "pushes_N": list(pushes), "mus": list(mus),
         "battery_Wh": BATTERY_WH, "battery_usable": USABLE, "window_s": energy_posture.WINDOW_S, "rows": rows,
         "ideal": ideal, "env": env_opts, "compile_s": compile_s, "run_s": run_s,
         "flights": len(cases), "impratio": TASK.impratio,
         "slip_sensor": "tip odometer" if float(cfgs["energy"].odometer) > 0.5 else "motion capture"}
    fig = plots.energy_study(out, rows, pushes)
    s["files"] = [os.path.basename(fig), "energy_study.csv"]
    if mc is not None:
        from aerobull_jax.jobs import energy_mc

        # the grid's summary first: a Monte Carlo cut short keeps its finished chunks, not a summary
        s["monte_carlo"] = energy_mc.run(out, params=params, **mc)
        s["files"] += s["monte_carlo"].pop("files")
    s = common.jsonable(s)
    common.write_summary(out, s)
    return s
