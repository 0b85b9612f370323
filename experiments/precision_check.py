"""What the float32 products' precision does to the simulation, side by side on one device
(``aerobull_jax.precision``): the energy study's held-out draw, margin 0.8, each sample's lean
(the study task's defaults: the tip odometer, impratio 100) and its plate at home, flown once with
the products at full float32 (``precision.MATMUL`` "highest", the package's) and once at JAX's
default precision ("default": TF32 on an NVIDIA GPU since Ampere, full float32 on a CPU), each on a
program of its own in one process.

Also the error of one 64 x 64 float32 product at each precision against float64 (normwise: the
largest error over the largest entry). Kind: sanity (a property of the device and of the model's
numerics, measured). Writes ``OUT/precision_check_<platform>.{md,json}`` (default
experiments/results).

    python experiments/precision_check.py [--samples 512] [--out DIR]
"""

import argparse
import collections
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

MARGIN = 0.8
PRECISIONS = ("highest", "default")
COLS = ("power_W", "travel_mm", "fail_cause", "contact_lost", "lean_unloaded", "mu_estimate")


def product_error(prec: str) -> float:
    import jax

    a = np.random.default_rng(0).standard_normal((64, 64)).astype(np.float32)
    ref = a.astype(np.float64) @ a.T.astype(np.float64)
    with jax.default_matmul_precision(prec):
        r = np.asarray(jax.jit(lambda x, y: x @ y)(a, a.T.copy()), np.float64)
    return float(np.abs(r - ref).max() / np.abs(ref).max())


def main(samples: int, out: str):
    import jax

    from aerobull_jax import precision, sweeps, tasks
    from aerobull_jax.jobs import energy_mc
    from aerobull_jax.params import Params
    from aerobull_jax.sim.causes import names

    sys.path.insert(0, os.path.dirname(__file__))
    from friction_probe_check import write

    dev = jax.devices()[0]
    task = tasks.study_task("energy")
    table = energy_mc.design(energy_mc.draws(samples, 1), (MARGIN,))  # the held-out draw's seed
    spec = sweeps.SweepSpec(table=table, seed=1, noise_group=2)
    res = {"samples": samples, "margin": MARGIN, "impratio": task.impratio, "platform": dev.platform,
           "device": str(dev.device_kind), "jax": jax.__version__,
           "product_error": {p: product_error(p) for p in PRECISIONS}, "runs": {}}
    tables = {}
    try:
        for prec in PRECISIONS:
            precision.MATMUL = prec  # read while the rollout is traced: a program of its own
            t0 = time.perf_counter()
            r = sweeps.Sweep(spec, Params(), task=task).run()
            t = {k: np.asarray(r.table[k]) for k in COLS}
            tables[prec] = t
            lean = np.asarray(r.table["probe_rate"]) > 0
            failed = (t["fail_cause"] != 0) | t["contact_lost"].astype(bool)
            causes = collections.Counter(names(t["fail_cause"][t["fail_cause"] != 0]))
            # the run's record as the energy study keeps its own (compile_s, run_s, env_steps_per_s, ...)
            res["runs"][prec] = {"wall_s": time.perf_counter() - t0, **energy_mc._run_record(r.summary),
                                 "failed_lean": int(np.sum(failed & lean)), "failed_l0": int(np.sum(failed & ~lean)),
                                 "contact_lost": int(np.sum(t["contact_lost"].astype(bool))), "causes": dict(causes),
                                 "taken_back": int(np.sum(t["lean_unloaded"].astype(bool) & lean)),
                                 "travel_within_2mm": int(np.sum((t["travel_mm"] <= energy_mc.TRAVEL_MAX_MM) & lean))}
    finally:
        precision.MATMUL = "highest"
    a, b = tables["highest"], tables["default"]
    res["same"] = {k: bool(np.array_equal(a[k], b[k], equal_nan=True)) for k in COLS}
    both = np.isfinite(a["power_W"]) & np.isfinite(b["power_W"])
    res["power_max_abs_diff_W"] = float(np.max(np.abs(a["power_W"] - b["power_W"])[both])) if both.any() else None
    os.makedirs(out, exist_ok=True)
    write(out, f"precision_check_{dev.platform}", res, lines_of(res))


def lines_of(res: dict) -> list:
    n = res["samples"]
    pe = res["product_error"]
    lines = [f"# The float32 products' precision, side by side on one {res['platform']} ({res['device']}; "
             "`experiments/precision_check.py`)", "",
             f"A 64 x 64 float32 product against float64 (largest error over the largest entry): "
             f"{pe['default']:.2g} at JAX's default precision, {pe['highest']:.2g} at full float32.", "",
             f"{n} samples of the energy study's held-out draw (seed 1), margin {res['margin']:g}: each sample's lean "
             f"(the study task's tip odometer, impratio {res['impratio']:g}) and its plate at home, {2 * n} flights "
             "a run, on one noise and wind sequence; one run at each precision, each on a program of its own, in one "
             "process. Failed: a flip, a non-finite state or the wall lost. Kind: sanity.", "",
             "| float32 products | failed: leans | failed: plate at home | by cause | leans taken back | "
             "leans within 2 mm | env-steps/s | run s | compile s |", "|---|---|---|---|---|---|---|---|---|"]
    for prec, words in (("highest", "full float32 (the package's)"), ("default", "JAX's default")):
        r = res["runs"][prec]
        causes = ", ".join(f"{c} {k}" for c, k in r["causes"].items()) or "-"
        lines.append(f"| {words} | {r['failed_lean']}/{n} | {r['failed_l0']}/{n} | {causes} | {r['taken_back']}/{n} | "
                     f"{r['travel_within_2mm']}/{n} | {r['env_steps_per_s']:,.0f} | {r['run_s']:.1f} | "
                     f"{r['compile_s']:.0f} |")
    same = [k for k, v in res["same"].items() if v]
    lines += ["", "The two runs' columns bit for bit the same: " + (", ".join(f"`{k}`" for k in same) or "none") +
              (f"; the largest difference in power where both flew: {res['power_max_abs_diff_W']:.3g} W."
               if res["power_max_abs_diff_W"] is not None else ".")]
    return lines


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=512)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args()
    if a.samples < 1:
        ap.error("--samples must be at least 1")
    main(a.samples, a.out)
