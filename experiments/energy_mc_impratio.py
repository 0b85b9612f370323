"""The energy study's held-out Monte Carlo (``aerobull energy --posture energy``'s, margin 0.8) with the
slip sensed by the tip odometer (``Task1Config.odometer``) and by the motion capture, against the wall
contact's impratio (the MJCF's is 10): how much of the tip's travel is the contact model's creep, and
how much the probe's own slip.

Per impratio, one MJX sweep of the held-out draw (``jobs.energy_mc``: its seed, ranges and the plate
at home beside each lean): each sample flies the lean with the odometer (``Task1Config.odometer`` 1),
the lean with the motion capture (0, the seed's sensors) and the plate at home, all three on one
noise and wind sequence. Per sensor, the statistics of ``energy_mc.by_band``. Kind: prediction
(nothing fitted to this draw; the odometer's probe bias was calibrated on
experiments/friction_probe_check.py's 20 flights at impratio 100). Writes
``OUT/energy_mc_impratio.{md,json}`` (default experiments/results). On one H100, 512 samples took 16 s
of running at each of impratio 10, 30 and 100 (plus 35-43 s of compiling each); on the 2-core CPU,
hours. The first runs, at d1e08f4, had the GPU's default TF32 products; their record is
``energy_mc_impratio_tf32.{md,json}`` (on an H200: 16, 26 and 64 s, and non-finite flights at 30 and
100, which full float32 products removed: ``aerobull_jax.precision``).

    python experiments/energy_mc_impratio.py [--samples 4096] [--impratios 10,100] [--chunk N] [--out DIR]
    python experiments/energy_mc_impratio.py --merge A.json B.json [--out DIR]   # runs of one draw, side by side
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

MARGIN = 0.8
SENSORS = ("odometer", "motion capture")  # the table's rows per sample, before the plate at home
#: how a run's ``matmul_precision`` reads (``aerobull_jax.precision``): the runs before it was set at
#: d1e08f4 (energy_mc_impratio_tf32.*) had the GPU's default, TF32
PRECISION_WORDS = {"highest": "full float32", "default": "the GPU's default, TF32"}


def main(samples: int, impratios, chunk, out: str):
    import jax

    from aerobull_jax import posture, precision, sweeps, tasks
    from aerobull_jax.jobs import energy_mc
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import energy_posture as task

    sys.path.insert(0, os.path.dirname(__file__))
    from friction_probe_check import write

    p = Params()
    a90 = float(posture.postures(p, task.PUSH_N)["alpha_90"].power)
    seed = 1  # the held-out draw's (energy_mc.specs: the study's seed 0, plus 1)
    table = energy_mc.design(energy_mc.draws(samples, seed), (MARGIN, MARGIN))
    table["odometer"] = np.tile([1.0, 0.0, 1.0], samples)  # the plate at home has no lean to watch
    spec = sweeps.SweepSpec(table=table, seed=seed, noise_group=3)
    res = {"samples": samples, "margin": MARGIN, "seed": seed, "ranges": {k: list(v) for k, v in energy_mc.RANGES.items()},
           "travel_max_mm": energy_mc.TRAVEL_MAX_MM, "runs": {}}
    for imp in impratios:
        t0 = time.perf_counter()
        r = sweeps.Sweep(spec, p, chunk=chunk, task=tasks.study_task("energy"), impratio=imp).run()
        pairs = energy_mc.paired(r.table, SENSORS, a90)
        # the run's record as the energy study keeps its own (compile_s, run_s, env_steps_per_s, platform, ...)
        res["runs"][f"{imp:g}"] = {"wall_s": time.perf_counter() - t0, "device": str(jax.devices()[0].device_kind),
                                    "matmul_precision": precision.MATMUL,
                                    **energy_mc._run_record(r.summary),
                                    **{s: energy_mc.by_band(pairs[s], a90) for s in SENSORS}}
    lines = lines_of(res)
    os.makedirs(out, exist_ok=True)
    write(out, "energy_mc_impratio", res, lines)


def lines_of(res: dict) -> list:
    """The markdown of a record (``main``'s), its impratios in ascending order."""
    samples = res["samples"]
    lines = ["# The energy study's held-out Monte Carlo against the contact's impratio, with the tip odometer and "
             "without it (`experiments/energy_mc_impratio.py`)", "",
             f"{samples} held-out samples (the study's draw, seed {res['seed']}), margin {res['margin']:g}; each sample "
             "flies the lean with the tip odometer, the lean with the motion capture and the plate at home on one "
             "noise and wind sequence. Travel: the tip's real travel along the wall since it was loaded (creep "
             "included). Saving: against the plate at home, median over the samples where neither flight failed. "
             "Failed: a flip, a non-finite state or the wall lost, with the lean (and of those, the ones the lean "
             "caused: the plate at home flew). Kind: prediction.", "",
             "| impratio | slip sensed by | samples | travel <= 2 mm | travel, median | travel, 99th pct | "
             "lean taken back | failed (lean caused) | plate at home failed | saving vs l = 0, median by mu band "
             "(0.2-0.35, 0.35-0.5, 0.5-0.65, 0.65-0.8) |", "|---|---|---|---|---|---|---|---|---|---|"]
    order = sorted(res["runs"], key=float)
    for k in order:
        for s in SENSORS:
            rows = res["runs"][k][s]
            a = rows[-1]
            bands = ", ".join("-" if b["saving_vs_l0_median"] is None else f"{100 * b['saving_vs_l0_median']:+.1f}%"
                              for b in rows[:-1])
            causes = ", ".join(f"{c} {n}" for c, n in a["failures_with_lean_by_cause"].items())
            lines.append(f"| {k}{' (the MJCF' + chr(39) + 's)' if float(k) == 10 else ''} | {s} | {a['samples']} | "
                         f"{a['travel_within_max']} ({100 * a['travel_within_max'] / a['samples']:.1f}%) | "
                         f"{a['travel_median_mm']:.2f} mm | {a['travel_q99_mm']:.2f} mm | {a['lean_unloaded']} | "
                         f"{a['failures_with_lean']} ({a['lean_failures']}){' ' + causes if causes else ''} | "
                         f"{a['failures_l0']} | {bands} |")
    if any(res["runs"][k].get("matmul_precision", "default") == "default" for k in order):
        lines += ["", "These runs had the GPU's default float32 products, TF32 (before `aerobull_jax.precision`): "
                  "every failure with the lean in the table is non-finite (the plate at home's causes were not "
                  "recorded), and the same draw with full float32 products has no failure (`energy_mc_impratio.md`)."]
    lines += ["", "Runs: " + "; ".join(
        f"impratio {k}: {3 * samples} flights on {res['runs'][k].get('device', res['runs'][k]['platform'])} "
        f"(float32 products: {PRECISION_WORDS[res['runs'][k].get('matmul_precision', 'default')]}), compile "
        f"{res['runs'][k]['compile_s']:.0f} s, run {res['runs'][k]['run_s']:.0f} s "
        f"({res['runs'][k]['env_steps_per_s']:,.0f} env-steps/s)" for k in order) + "."]
    return lines


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=4096)
    ap.add_argument("--impratios", default="10,100", help="comma-separated, each >= 1 (the MJCF's is 10)")
    ap.add_argument("--chunk", type=int, default=None, help="flights per vmapped chunk (default: the planner's)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="the records of runs of the same draw (samples, seed, margin) at other impratios: one table")
    a = ap.parse_args()
    if a.merge:
        sys.path.insert(0, os.path.dirname(__file__))
        from friction_probe_check import write
        recs = []
        for path in a.merge:
            try:
                with open(path) as fh:
                    recs.append(json.load(fh))
            except (OSError, ValueError) as e:
                ap.error(f"--merge: cannot read {path}: {e}")
        key = lambda r: (r.get("samples"), r.get("seed"), r.get("margin"), r.get("ranges"))  # noqa: E731
        if any(key(r) != key(recs[0]) or "runs" not in r for r in recs):
            ap.error("--merge: the records are not runs of one draw (samples, seed, margin and ranges must agree)")
        merged = {**recs[0], "runs": {k: v for r in recs for k, v in r["runs"].items()}}
        os.makedirs(a.out, exist_ok=True)
        write(a.out, "energy_mc_impratio", merged, lines_of(merged))
        sys.exit(0)
    try:
        imps = [float(x) for x in a.impratios.split(",")]
    except ValueError:
        ap.error(f"--impratios must be comma-separated numbers, got {a.impratios!r}")
    if not imps or not all(x >= 1.0 for x in imps):
        ap.error("--impratios: each must be >= 1")
    if a.samples < 1:
        ap.error("--samples must be at least 1")
    main(a.samples, imps, a.chunk, a.out)
