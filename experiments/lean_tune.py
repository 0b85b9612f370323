"""The lean's gains tuned by gradient (``aerobull_jax.lean_tuning``, issue 25 part 4): what the tuning
buys on held-out vehicles and walls.

1. A training batch of ``--train`` flights drawn from the Monte Carlo's distribution
   (``jobs.energy_mc.RANGES``, seed 3), the study's push and probe, margin 0.8.
2. The forward-mode gradient at the default gains against central differences of the same batch
   objective (the alarms are hard thresholds, so the two can differ: the table says by how much).
3. ``--steps`` Adam steps on the log-gains.
4. A held-out draw (``--heldout`` vehicles, seed 4) flown at the default gains and at the tuned ones,
   each beside the plate at home on the same vehicle, noise and wind: the saving against l = 0, the
   travel, the leans taken back and the failures, each with its sample size.

Writes ``experiments/results/lean_tune.{md,json}``. (2-core CPU: about 9 minutes at the defaults.)

    python experiments/lean_tune.py [--train 8] [--steps 10] [--heldout 64]
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

TRAIN_SEED, HELDOUT_SEED = 3, 4
MARGIN = 0.8


def _spec(n, seed, probe: bool):
    from aerobull_jax import sweeps
    from aerobull_jax.jobs import energy_mc
    from aerobull_jax.tasks import energy_posture as task

    table = dict(energy_mc.draws(n, seed))
    table["probe_rate"] = np.full(n, task.PROBE_RATE if probe else 0.0)
    table["margin"] = np.full(n, MARGIN)
    return sweeps.SweepSpec(table=table, seed=seed)


def _summary(m, base, mu, margin) -> dict:
    from aerobull_jax.lean_tuning import TRAVEL_MAX_MM, asked_share

    failed = (m["flipped"] | m["contact_lost"] | m["nonfinite"]).astype(bool)
    failed_l0 = (base["flipped"] | base["contact_lost"] | base["nonfinite"]).astype(bool)
    ok = ~failed & ~failed_l0 & np.isfinite(m["power_W"]) & np.isfinite(base["power_W"])
    saving = 1.0 - m["power_W"][ok] / base["power_W"][ok]
    te = m["travel_mm"]
    return {"samples": int(len(te)), "n_saving": int(ok.sum()),
            "saving_vs_l0_median": float(np.median(saving)) if ok.any() else None,
            "saving_vs_l0_q05": float(np.quantile(saving, 0.05)) if ok.any() else None,
            "travel_median_mm": float(np.median(te)), "travel_q99_mm": float(np.quantile(te, 0.99)),
            "travel_max_mm": float(np.max(te)), "travel_within_max": int(np.sum(te <= TRAVEL_MAX_MM)),
            "lean_unloaded": int(np.sum(m["lean_unloaded"])), "failed": int(failed.sum()),
            "probe_done": int(np.sum(np.isfinite(m["mu_lower"]))),
            "lower_over_mu": int(np.sum(np.isfinite(m["mu_lower"]) & (m["mu_lower"] >= mu))),
            "asked_share_max": float(np.max(asked_share(m, margin, mu))),
            "lean_failures": int(np.sum(failed & ~failed_l0)), "objective_mean": float(np.mean(m["objective"]))}


def main(train: int, steps: int, heldout: int, lr: float):
    import jax

    from aerobull_jax import lean_tuning
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import task1

    p = Params()
    default = {g: float(getattr(task1.Task1Config(), g)) for g in lean_tuning.GAINS}
    t0 = time.perf_counter()
    tuner = lean_tuning.LeanTuner(_spec(train, TRAIN_SEED, True), p)
    check = tuner.check(default)
    print("gradient check", json.dumps(check), f"(first call {tuner.first_call_s:.0f} s)", flush=True)
    t_fit = time.perf_counter()
    history = tuner.fit(default, steps, lr=lr, progress=lambda r: print(json.dumps(r), flush=True))
    fit_s = time.perf_counter() - t_fit
    best = lean_tuning.best(history)
    tuned = best["gains"]
    t_held = time.perf_counter()
    base = tuner.run_spec(_spec(heldout, HELDOUT_SEED, False), default)
    spec = _spec(heldout, HELDOUT_SEED, True)
    held = {name: _summary(tuner.run_spec(spec, g), base, spec.table["mu"], MARGIN)
            for name, g in (("default", default), ("tuned", tuned))}
    machine = f"{jax.devices()[0].platform}, {os.cpu_count()} cores"
    held_s = time.perf_counter() - t_held
    out = {"train": train, "train_seed": TRAIN_SEED, "heldout": heldout, "heldout_seed": HELDOUT_SEED, "margin": MARGIN,
           "lr": lr, "steps": steps, "machine": machine, "weights": {"travel_max_mm": lean_tuning.TRAVEL_MAX_MM,
                                                 "travel_weight_per_mm": lean_tuning.TRAVEL_WEIGHT,
                                                 "travel_soft_mm": lean_tuning.TRAVEL_SOFT_MM, "fail": lean_tuning.FAIL,
                                                 "ask_max": lean_tuning.ASK_MAX, "ask_weight": lean_tuning.ASK_WEIGHT,
                                                 "ask_soft": lean_tuning.ASK_SOFT,
                                                 "p_ref_W": tuner.pref},
           "default": default, "tuned": tuned, "tuned_at_step": best["step"], "check": check, "history": history,
           "heldout_results": held, "first_call_s": tuner.first_call_s, "fit_s": fit_s, "heldout_s": held_s,
           "wall_s": time.perf_counter() - t0}
    g = lean_tuning.GAINS
    lines = ["# The lean's gains tuned by gradient (`experiments/lean_tune.py`)", "",
             f"Training: {train} flights drawn from the Monte Carlo's distribution (seed {TRAIN_SEED}), the "
             f"study's push and probe at margin {MARGIN:g}; the objective is the window power over the statics "
             f"power with the plate at home ({tuner.pref:.0f} W), plus {lean_tuning.TRAVEL_WEIGHT:g} per mm of "
             f"travel past {lean_tuning.TRAVEL_MAX_MM:g} mm (softplus, {lean_tuning.TRAVEL_SOFT_MM:g} mm wide) and "
             f"{lean_tuning.ASK_WEIGHT:g} per unit of the share of the wall's friction asked (margin x lower bound / "
             f"the wall's mu) past {lean_tuning.ASK_MAX:g} (softplus, {lean_tuning.ASK_SOFT:g} wide), or "
             f"{lean_tuning.FAIL:g} for a failed flight. Adam (lr {lr:g} in log-gain, held to the axes rows' "
             f"bounds), {len(history) - 1} steps; the tuned gains are those of the least training loss (step "
             f"{best['step']}). Held out: {heldout} vehicles (seed {HELDOUT_SEED}), each also flown with the plate "
             f"at home on the same noise and wind. On {machine}: the gradient program's first call "
             f"{tuner.first_call_s:.0f} s, fit {fit_s:.0f} s, held-out {held_s:.0f} s. Kind: the tuned gains are "
             "calibrated (fitted to the training batch); the held-out rows are predictions; each row's sample size "
             "is in it.", "",
             f"**The gradient against central differences** (the batch objective of the {train} training flights, "
             "at the default gains; h in log-gain):", "",
             "| gain | forward mode | " + " | ".join(f"central difference, h {h}" for h in check[g[0]]["central_difference"])
             + " |", "|---|---|" + "---|" * len(check[g[0]]["central_difference"])]
    for name in g:
        c = check[name]
        lines.append(f"| `{name}` | {c['forward']:+.4g} | "
                     + " | ".join(f"{v:+.4g}" for v in c["central_difference"].values()) + " |")
    lines += ["", "**Training** (the batch's objective):", "",
              "| step | " + " | ".join(f"`{n}`" for n in g) + " | loss | median power | median travel | unloaded | "
              "lower bound over mu | largest share of mu N asked |",
              "|---|" + "---|" * len(g) + "---|---|---|---|---|---|"]
    for r in history:
        lines.append(f"| {r['step']} | " + " | ".join(f"{r['gains'][n]:.3g}" for n in g)
                     + f" | {r['loss']:.4f} | {r['power_W_median']:.0f} W | {r['travel_mm_median']:.2f} mm | "
                     f"{r['unloaded']}/{train} | {r['lower_over_mu']}/{train} | {r['asked_share_max']:.3f} |")
    lines += ["", f"**Held out** ({heldout} vehicles; the saving over the samples where neither flight failed):", "",
              "| gains | " + " | ".join(f"`{n}`" for n in g) + " | saving vs l = 0, median (q05) | travel median "
              "(q99, max) | travel <= 2 mm | unloaded | lower bound over mu | largest share of mu N asked | "
              "failed (by the lean) | objective, mean |",
              "|---|" + "---|" * len(g) + "---|---|---|---|---|---|---|---|"]
    for name, gains in (("default", default), ("tuned", tuned)):
        h = held[name]
        sv = "n/a" if h["saving_vs_l0_median"] is None else (
            f"{100 * h['saving_vs_l0_median']:.1f}% ({100 * h['saving_vs_l0_q05']:.1f}%), n = {h['n_saving']}")
        lines.append(f"| {name} | " + " | ".join(f"{gains[n]:.3g}" for n in g)
                     + f" | {sv} | {h['travel_median_mm']:.2f} ({h['travel_q99_mm']:.2f}, {h['travel_max_mm']:.2f}) mm | "
                     f"{h['travel_within_max']}/{h['samples']} | {h['lean_unloaded']}/{h['samples']} | "
                     f"{h['lower_over_mu']}/{h['probe_done']} | {h['asked_share_max']:.3f} | "
                     f"{h['failed']} ({h['lean_failures']}) | {h['objective_mean']:.4f} |")
    res = os.path.join(os.path.dirname(__file__), "results")
    with open(os.path.join(res, "lean_tune.json"), "w") as f:
        json.dump(out, f, indent=1)
    with open(os.path.join(res, "lean_tune.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=int, default=8)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--heldout", type=int, default=64)
    ap.add_argument("--lr", type=float, default=0.15)
    a = ap.parse_args()
    for name in ("train", "heldout"):
        if getattr(a, name) < 2:
            ap.error(f"--{name} must be at least 2")
    if a.steps < 0:
        ap.error("--steps must be >= 0")
    if not 0 < a.lr < 10:
        ap.error("--lr must be in (0, 10) (a step in log-gain)")
    main(a.train, a.steps, a.heldout, a.lr)
