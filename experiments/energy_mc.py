"""A first Monte Carlo of the energy posture with friction probed on board (issue 25, part 4; a
smaller forerunner of the study the issue asks for, which is to be 4,096 samples, batched like the
robustness study, with the margin swept and the lean's gains tuned).

Each sample is one vehicle and wall: the wall's mu uniform in [0.2, 0.8], the CoM offset along x_B
uniform in +-10 mm, the rotors' true time constant uniform in [20, 50] ms, the sensor noise's scale
uniform in [0, 1] (the slip watch's range) and the wind's turbulence uniform in [0, 3] m/s, each on
its own noise and wind seed; push 10 N, margin 0.8. Each is flown twice on the same vehicle, noise
and wind: with the lean (``aerobull task1 --posture energy --push 10``, the probe first) and without it
(the plate at home). Reports, by mu band and overall, with the sample sizes: the power saved against
the plate at home, the probe's error and its lower bound against the truth, the tip's travel, the
lean taken back, and failures paired: a sample that fails with the lean on and passes with it off is
the lean's. Writes ``experiments/results/energy_mc.{md,json}``. (2-core CPU: about 4 minutes for
256 samples.)

    python experiments/energy_mc.py [--samples 256] [--chunk 32] [--seed 0]
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

PUSH, MARGIN = 10.0, 0.8
RANGES = {"mu": (0.2, 0.8), "com_offset_x": (-0.01, 0.01), "motor_tau": (0.02, 0.05), "sensor_noise": (0.0, 1.0),
          "wind_sigma": (0.0, 3.0)}
BANDS = ((0.2, 0.35), (0.35, 0.5), (0.5, 0.65), (0.65, 0.8))


def main(samples: int, chunk: int, seed: int):
    import jax
    import jax.numpy as jp

    from aerobull_jax import model, model_fields, posture, sim
    from aerobull_jax.jobs import checks, energy_posture
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import task1

    p = Params()
    rng = np.random.default_rng(seed)
    draw = {k: rng.uniform(lo, hi, samples) for k, (lo, hi) in RANGES.items()}
    cfgs = energy_posture.configs(p, PUSH, None, MARGIN)
    gains = task1.Gains().with_gate(load_cell=False)
    ticks, n = sim.sampling(p, float(cfgs["energy"].duration), 50.0)
    b0 = model.build(p)
    policy = task1.make_policy(b0.idx, b0.mj_model.nu)
    rollout = sim.make_rollout(b0, policy, n, ticks)
    batched = jax.jit(jax.vmap(rollout, in_axes=(0, None, 0, 0, None, 0)))
    stack = lambda xs: jax.tree.map(lambda *a: jp.stack(a), *xs)  # noqa: E731
    a90 = float(posture.postures(p, PUSH)["alpha_90"].power)
    rows, compile_s, t0 = [], None, time.perf_counter()
    for start in range(0, samples, chunk):
        idx = range(start, min(start + chunk, samples))
        built, pps, d0s, envs, keys = [], [], [], [], []
        for i in idx:
            v = model.Variant(mu=float(draw["mu"][i]), com_offset_x=float(draw["com_offset_x"][i]),
                              motor_tau=float(draw["motor_tau"][i]))
            b = model.build(p, v)
            env = checks.make_env(seed=seed * 100000 + i, sensor_noise=float(draw["sensor_noise"][i]),
                                  wind_sigma=float(draw["wind_sigma"][i]))
            for name in ("energy", "l0"):
                built.append(b.mjx_model)
                pps.append(task1.policy_params(p, v, gains, cfgs[name]))
                d0s.append(task1.initial_data(b, cfgs[name], p))
                envs.append(env)
                keys.append((i, name))
        t1 = time.perf_counter()
        trace, (_, last, _) = batched(model_fields.stack_models(built), p, stack(pps), stack(d0s),
                                      task1.Task1State.zero(lean=True), stack(envs))
        trace = jax.tree.map(np.asarray, trace)
        if compile_s is None:
            compile_s = time.perf_counter() - t1
        out = {}
        for j, key in enumerate(keys):
            out[key] = (jax.tree.map(lambda x: x[j], trace), jax.tree.map(lambda x: x[j], last))
        for i in idx:
            tr, fin = out[(i, "energy")]
            tr0, _ = out[(i, "l0")]
            m, m0 = task1.metrics(tr, p), task1.metrics(tr0, p)
            sd = np.flatnonzero(tr["phase"] == task1.SELF_DISPLACE)
            t_end = float(tr["t"][sd[-1]]) if sd.size else float(tr["t"][-1])
            window = (t_end - energy_posture.WINDOW_S, t_end)
            pw, p0 = energy_posture._power(tr, b0.idx.act_rotor, *window), energy_posture._power(tr0, b0.idx.act_rotor,
                                                                                                  *window)
            est = energy_posture.probe_record(fin.lean.probe, float(tr["t"][-1]), bool(fin.lean.unloaded))
            mu = float(draw["mu"][i])
            rows.append({"i": i, **{k: float(draw[k][i]) for k in RANGES}, "mu_estimate": est["mu_estimate"],
                         "mu_lower": est["mu_lower"], "mu_censored": est["mu_censored"],
                         "lower_below_mu": est["mu_lower"] is not None and est["mu_lower"] < mu,
                         "power_W": pw, "power_l0_W": p0, "saving_vs_l0": 1.0 - pw / p0, "saving_vs_alpha90": 1.0 - pw / a90,
                         "travel_mm": m["travel_mm"], "unloaded": bool(fin.lean.unloaded),
                         "fail_cause": m["fail_cause"], "fail_cause_l0": m0["fail_cause"]})
        print(f"samples {idx.start}-{idx.stop - 1}: {time.perf_counter() - t1:.0f} s", flush=True)
    wall_s = time.perf_counter() - t0
    lines = ["# The energy posture with friction probed on board: a first Monte Carlo (`experiments/energy_mc.py`)", "",
             f"{samples} samples (seed {seed}), each a vehicle and wall drawn uniformly from "
             + ", ".join(f"{k} [{lo:g}, {hi:g}]" for k, (lo, hi) in RANGES.items())
             + f", flown at {PUSH:g} N with the lean (the probe first; margin {MARGIN:g}) and without it (the plate at "
             f"home) on the same vehicle, noise and wind; {wall_s:.0f} s (the first chunk's {compile_s:.0f} s include "
             "the compile). Kind: prediction. The seed's posture is the statics' (alpha = 90 deg). The lean's failure "
             "is a sample that fails with it and passes without it.", "",
             "| wall mu | samples | power saved against l = 0, median (5%-95%) | against alpha = 90 deg, median | "
             "lower bound under mu | travel <= 2 mm | travel, median (max) [mm] | lean taken back | "
             "fails with the lean, passes without | fails without it |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def band_line(name, g):
        sv = np.array([r["saving_vs_l0"] for r in g])
        s90 = np.array([r["saving_vs_alpha90"] for r in g])
        te = np.array([r["travel_mm"] for r in g])
        lean_fail = sum(r["fail_cause"] != "none" and r["fail_cause_l0"] == "none" for r in g)
        l0_fail = sum(r["fail_cause_l0"] != "none" for r in g)
        return (f"| {name} | {len(g)} | {100 * np.median(sv):+.1f}% ({100 * np.percentile(sv, 5):+.1f} to "
                f"{100 * np.percentile(sv, 95):+.1f}) | {100 * np.median(s90):+.1f}% | "
                f"{sum(r['lower_below_mu'] for r in g)}/{len(g)} | {int(np.sum(te <= 2.0))}/{len(g)} | "
                f"{np.median(te):.2f} ({te.max():.2f}) | {sum(r['unloaded'] for r in g)}/{len(g)} | "
                f"{lean_fail}/{len(g)} | {l0_fail}/{len(g)} |")

    bands = []
    for lo, hi in BANDS:
        g = [r for r in rows if lo <= r["mu"] < hi or (hi == BANDS[-1][1] and r["mu"] == hi)]
        if g:
            lines.append(band_line(f"{lo:g}-{hi:g}", g))
            bands.append({"band": [lo, hi], "samples": len(g),
                          "median_saving_vs_l0": float(np.median([r["saving_vs_l0"] for r in g]))})
    lines.append(band_line("all", rows))
    causes = {}
    for r in rows:
        if r["fail_cause"] != "none":
            causes[r["fail_cause"]] = causes.get(r["fail_cause"], 0) + 1
    lines += ["", "Failures with the lean, by cause: " + (", ".join(f"{k} {v}" for k, v in sorted(causes.items()))
                                                         if causes else "none") + "."]
    res = os.path.join(os.path.dirname(__file__), "results")
    with open(os.path.join(res, "energy_mc.json"), "w") as f:
        json.dump({"samples": samples, "seed": seed, "ranges": RANGES, "push_N": PUSH, "margin": MARGIN,
                   "compile_s": compile_s, "wall_s": wall_s, "bands": bands, "failure_causes": causes, "rows": rows},
                  f, indent=1)
    with open(os.path.join(res, "energy_mc.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--chunk", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if a.samples < 1 or a.chunk < 1:
        ap.error("--samples and --chunk must be at least 1")
    main(a.samples, a.chunk, a.seed)
