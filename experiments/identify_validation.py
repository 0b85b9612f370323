"""Validate ``aerobull identify`` on data the fitting code did not make.

Vehicles with hidden parameters drawn at random from a fixed seed fly the probe on the
MuJoCo C engine (float64, ``mj_step``), with the documented sensor noise (S = 1) in the
loop and in the log. Each trace is then identified on MJX, with no access to the truth.
The table gives, per parameter, the median and largest error and how often the truth lies
inside the reported 95% interval (the correlation-robust one, and for comparison the
plain Gauss-Newton one).

    python experiments/identify_validation.py [--vehicles 20] [--seed 2026]

Writes experiments/results/identify_validation.{md,json}; the traces go to a scratch
folder (--traces), never into the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

#: The hidden truth's distribution: uniform on these ranges (units of ``identify.UNKNOWNS``).
TRUTH_RANGES = {"com_offset_x": (-0.015, 0.015), "com_offset_y": (-0.015, 0.015),
                "plate_mass_error": (-0.1, 0.1), "extra_mass": (0.0, 0.3), "motor_tau": (0.02, 0.05),
                "mu": (0.3, 0.8)}


def draw(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    cols = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in TRUTH_RANGES.items()}
    return [{k: float(cols[k][i]) for k in TRUTH_RANGES} for i in range(n)]


def fly(truth: dict, seed: int, noise_scale: float = 1.0) -> tuple:
    """(trace, meta) of the probe flown on the C engine by the vehicle ``truth``, with ``noise_scale``
    times the documented sensor noise in the loop and in the log (its seed ``seed``)."""
    from aerobull_jax import model, sim
    from aerobull_jax.jobs import probe as probe_job
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import probe

    cfg = probe.ProbeConfig()
    run = probe.run(Params(), model.Variant(**truth), cfg, engine="c",
                    env=sim.Env.make(seed=seed, noise_scale=noise_scale))
    return run.trace, probe_job.meta(cfg, 100.0, False, "c", noise_scale, seed)


def stats(rows, k) -> dict:
    """The table entry of parameter ``k`` over fitted ``rows`` (truth, estimates, std errors,
    identifiable; Gauss-Newton std errors if the rows have them): on how many it was
    identifiable, its median and largest |error|, median std error, and how often the 95%
    interval holds the truth."""
    from aerobull_jax import identify

    ok = [r for r in rows if r["identifiable"][k]]
    err = np.array([r["estimates"][k] - r["truth"][k] for r in ok])
    se = np.array([r["std_errors"][k] for r in ok])
    laplace = bool(ok) and all("laplace_std_errors" in r for r in ok)
    lse = np.array([r["laplace_std_errors"][k] for r in ok]) if laplace else None
    return {"identifiable": len(ok), "of": len(rows),
            "median_abs_error": float(np.median(np.abs(err))) if ok else None,
            "max_abs_error": float(np.max(np.abs(err))) if ok else None,
            "coverage_95": float(np.mean(np.abs(err) <= identify.Z95 * se)) if ok else None,
            "coverage_95_laplace": float(np.mean(np.abs(err) <= identify.Z95 * lse)) if laplace else None,
            "median_std_error": float(np.median(se)) if ok else None}


def write_json(out: str, name: str, summary: dict) -> None:
    """``out/name.json``: an experiment's results, written before its table is formatted."""
    with open(os.path.join(out, f"{name}.json"), "w") as f:
        json.dump(summary, f, indent=1)


def write_md(out: str, name: str, lines: list) -> None:
    """``out/name.md``: an experiment's table (rendered into the README), also printed."""
    with open(os.path.join(out, f"{name}.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--traces", default="/tmp/aerobull_identify_traces")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args(argv)

    from aerobull_jax import identify

    os.makedirs(a.traces, exist_ok=True)
    os.makedirs(a.out, exist_ok=True)
    truths = draw(a.vehicles, a.seed)
    # 1. traces on the C engine, noise in the loop and in the log
    paths = []
    t0 = time.perf_counter()
    for i, truth in enumerate(truths):
        path = os.path.join(a.traces, f"vehicle_{i:02d}.npz")
        identify.save_trace(path, *fly(truth, a.seed + i))
        paths.append(path)
        print(f"trace {i + 1}/{a.vehicles} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    gen_s = time.perf_counter() - t0
    # 2. identify them on MJX, all in one batch (Identifier.identify_many: one compile)
    loaded = [identify.load_trace(q) for q in paths]
    idf = identify.Identifier(loaded[0][1])
    t1 = time.perf_counter()
    results = idf.identify_many([t for t, _ in loaded])
    batch_s = time.perf_counter() - t1
    rows = []
    for i, (res, truth) in enumerate(zip(results, truths)):
        rows.append({"vehicle": i, "truth": truth, "estimates": res.estimates, "std_errors": res.std_errors,
                     "laplace_std_errors": res.laplace_std_errors, "identifiable": res.identifiable,
                     "lm_steps": res.steps})
        print(f"identified {i + 1}/{a.vehicles}: " + ", ".join(
            f"{k} {res.estimates[k] - truth[k]:+.2e}" for k in res.names if res.estimates[k] is not None),
            file=sys.stderr, flush=True)
    names = idf.names
    table = {k: stats(rows, k) for k in names}
    pooled = [np.abs(r["estimates"][k] - r["truth"][k]) <= identify.Z95 * r["std_errors"][k]
              for r in rows for k in names if r["identifiable"][k]]
    off = [abs(r["estimates"][k] - r["truth"][k]) for r in rows for k in ("com_offset_x", "com_offset_y")
           if r["identifiable"][k]]
    summary = {"vehicles": a.vehicles, "seed": a.seed, "truth_ranges": TRUTH_RANGES, "engine_of_traces": "c",
               "sensor_noise": 1.0, "table": table, "coverage_95_pooled": float(np.mean(pooled)),
               "com_offset_median_abs_error_m": float(np.median(off)) if off else None,
               "trace_generation_s": gen_s, "compile_s": results[0].compile_s, "batch_s": batch_s,
               "fit_s_per_vehicle": results[0].run_s, "rows": rows}
    write_json(a.out, "identify_validation", summary)
    units = {k: identify.UNKNOWNS[k].unit for k in names}
    lines = [f"# identify on {a.vehicles} vehicles flown on the MuJoCo C engine",
             "",
             f"Hidden parameters uniform on {', '.join(f'{k} {lo:g}..{hi:g}' for k, (lo, hi) in TRUTH_RANGES.items())}"
             f" (seed {a.seed}); probe traces on the C engine with the documented sensor noise (S = 1) in the loop "
             "and in the log; identified on MJX (float32). Coverage: how often the truth lies inside the 95% "
             "interval, the correlation-robust (Newey-West) one that `identify` reports and the plain "
             "Gauss-Newton one.",
             "",
             "| parameter | identifiable | median \\|error\\| | largest \\|error\\| | median std error | "
             "95% coverage | plain Gauss-Newton coverage |",
             "|---|---|---|---|---|---|---|"]
    for k in names:
        r = table[k]
        fmt = lambda x: "-" if x is None else f"{x:.3g} {units[k]}"  # noqa: E731
        pct = lambda x: "-" if x is None else f"{100 * x:.0f}%"  # noqa: E731
        lines.append(f"| {k} | {r['identifiable']} of {r['of']} | {fmt(r['median_abs_error'])} | "
                     f"{fmt(r['max_abs_error'])} | {fmt(r['median_std_error'])} | {pct(r['coverage_95'])} | "
                     f"{pct(r['coverage_95_laplace'])} |")
    lines += ["", f"Pooled over the identifiable parameters: the truth is inside the 95% interval "
              f"{100 * summary['coverage_95_pooled']:.1f}% of the time. Median CoM-offset error "
              f"{1e3 * summary['com_offset_median_abs_error_m']:.4f} mm.",
              "", f"Timing on this machine: the {a.vehicles} C traces {gen_s:.0f} s; identified in one batch, "
              f"{batch_s:.0f} s in all: its compile {summary['compile_s']:.0f} s, then "
              f"{summary['fit_s_per_vehicle']:.1f} s per vehicle."]
    write_md(a.out, "identify_validation", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.expose_cpu_cores()  # a JAX device per core, and XLA's fast compile, before JAX starts: as the CLI
    devices.fast_cpu_compile()
    sys.exit(main())
