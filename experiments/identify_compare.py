"""Which trace tells which parameter: the probe against a Task 1 trace, on the same vehicles.

The first ``--vehicles`` vehicles of ``identify_validation.py`` (the same seed, the same
hidden truths, friction included) also fly Task 1 on the MuJoCo C engine (approach, press,
eq. (5) self-displacement; no return), with the same sensor noise. Each Task 1 trace is
identified on MJX like a probe trace: the closed loop re-run, here with the tip's contact
in it (its solver passed by the implicit derivative). The probe's results are the
validation's own rows for those vehicles (run identify_validation.py first).

    python experiments/identify_compare.py [--vehicles 6] [--duration 12]

Writes experiments/results/identify_compare.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=6)
    ap.add_argument("--duration", type=float, default=12.0, help="s of Task 1 (approach, press, eq. (5))")
    ap.add_argument("--sample-hz", type=float, default=100.0)
    ap.add_argument("--traces", default="/tmp/aerobull_identify_traces")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args(argv)

    from aerobull_jax import identify, model, sim
    from aerobull_jax.control.cascade import Gains
    from aerobull_jax.jobs import task1 as task1_job
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import task1

    import identify_validation as val

    with open(os.path.join(a.out, "identify_validation.json")) as f:
        v = json.load(f)
    if v["vehicles"] < a.vehicles:
        print(f"error: the validation has {v['vehicles']} vehicles, fewer than {a.vehicles}", file=sys.stderr)
        return 2
    truths = val.draw(v["vehicles"], v["seed"])[:a.vehicles]
    probe_rows = v["rows"][:a.vehicles]
    assert all(r["truth"] == t for r, t in zip(probe_rows, truths)), "the validation was run with another draw"
    os.makedirs(a.traces, exist_ok=True)
    p = Params()
    cfg = task1.Task1Config().replace(t_return=0.0)
    k_alpha, k_alpha_i = 0.05, 0.085
    gains = Gains().with_sd(k_alpha, k_alpha_i)
    t0 = time.perf_counter()
    loaded = []
    for i, truth in enumerate(truths):
        seed = v["seed"] + i
        run = task1.run(p, model.Variant(**truth), gains, cfg, duration=a.duration, engine="c",
                        sample_hz=a.sample_hz, env=sim.Env.make(seed=seed))
        path = os.path.join(a.traces, f"task1_vehicle_{i:02d}.npz")
        identify.save_trace(path, run.trace, task1_job.meta(cfg, (k_alpha, k_alpha_i), a.duration, a.sample_hz,
                                                            False, "c", {"sensor_noise": 1.0, "seed": seed}))
        loaded.append(identify.load_trace(path))
        print(f"task 1 vehicle {i + 1}/{a.vehicles} flown ({time.perf_counter() - t0:.0f} s)", file=sys.stderr,
              flush=True)
    # identified in one batch (Identifier.identify_many): one compile, every LM step of all of them at once
    idf = identify.Identifier(loaded[0][1])
    results = idf.identify_many([t for t, _ in loaded])
    rows, fit_s = [], []
    for i, (truth, res, (trace, _)) in enumerate(zip(truths, results, loaded)):
        fit_s.append(res.run_s)
        rows.append({"vehicle": i, "truth": truth, "estimates": res.estimates, "std_errors": res.std_errors,
                     "identifiable": res.identifiable, "why": res.why, "lm_steps": res.steps,
                     "lm_converged": res.converged, "residual_rms": res.residual_rms,
                     "max_tip_force_N": float(np.max(trace["f_n"])), "l_end_m": float(trace["l"][-1]),
                     "compile_s": res.compile_s, "fit_s": fit_s[-1]})
        print(f"task 1 vehicle {i + 1}/{a.vehicles}: " + ", ".join(
            f"{k} {res.estimates[k] - truth[k]:+.2e}" for k in res.names if res.estimates[k] is not None),
            file=sys.stderr, flush=True)
    names = idf.names
    table = {k: {"probe": val.stats(probe_rows, k), "task1": val.stats(rows, k)}
             for k in names}
    summary = {"vehicles": a.vehicles, "seed": v["seed"], "task1_duration_s": a.duration,
               "sample_hz": a.sample_hz, "gains": {"k_alpha": k_alpha, "k_alpha_i": k_alpha_i}, "table": table,
               "task1_compile_s": rows[0]["compile_s"], "task1_fit_s_median": float(np.median(fit_s)),
               "rows": rows}
    # the probe's fit time as identify_peer.py measured it, one trace at a time
    peer_json = os.path.join(a.out, "identify_peer.json")
    if os.path.exists(peer_json):
        with open(peer_json) as f:
            summary["probe_fit_s_median"] = json.load(f)["timing"]["ours_median_s"]
    val.write_json(a.out, "identify_compare", summary)
    units = {k: identify.UNKNOWNS[k].unit for k in names}
    lines = [f"# The probe against a Task 1 trace, on the same {a.vehicles} vehicles", "",
             f"Vehicles 0-{a.vehicles - 1} of the validation (seed {v['seed']}); the probe's 5.25 s of free flight "
             f"against {a.duration:g} s of Task 1 (approach, press, eq. (5) at k_alpha = {k_alpha:g}, "
             f"k_alpha_i = {k_alpha_i:g}), both on the C engine at {a.sample_hz:g} Hz with the documented "
             "sensor noise, both identified on MJX. Each cell: how many vehicles the trace identifies the "
             "parameter on, the median |error|, the median std error, and how often the 95% interval holds "
             "the truth.", "",
             "| parameter | probe | Task 1 |", "|---|---|---|"]

    def cell(s, unit):
        if not s["identifiable"]:
            return f"0 of {s['of']}: not identifiable"
        return (f"{s['identifiable']} of {s['of']}: error {s['median_abs_error']:.3g} {unit}, "
                f"std {s['median_std_error']:.3g} {unit}, holds {100 * s['coverage_95']:.0f}%")

    for k in names:
        lines.append(f"| {k} | {cell(table[k]['probe'], units[k])} | {cell(table[k]['task1'], units[k])} |")
    groups = list(rows[0]["residual_rms"])
    noise = {f"{m} [{u}]": sig for m, _, _, sig, u in identify.CHANNELS}
    lines += ["", "Task 1's residual RMS at the estimate (median over vehicles) against the first-pass scale "
              "(the sensor noise at S = 1; 0.1 N for a thrust): " + ", ".join(
        f"{g} {np.median([r['residual_rms'][g] for r in rows]):.3g} (scale {noise[g]:g})" for g in groups) + ".",
        "", "LM steps per vehicle (first pass, second pass; the second is capped at "
        f"{identify.MAX_STEPS[1]}): " + ", ".join(f"{r['lm_steps'][0]}+{r['lm_steps'][1]}" for r in rows) + "."]
    why_mu = sorted({r["why"]["mu"] for r in rows if not r["identifiable"]["mu"]})
    lines += ["", "Task 1, friction: " + ("; ".join(why_mu) if why_mu else "identified on every vehicle") + "."]
    probe_s = summary.get("probe_fit_s_median")
    lines += ["", "Fit time per vehicle: " + (f"probe {probe_s:.0f} s one at a time (identify_peer.py, median), "
                                              if probe_s else "")
              + f"Task 1 {summary['task1_fit_s_median']:.0f} s in a batch of {a.vehicles} (after its compile of "
              f"{summary['task1_compile_s']:.0f} s)."]
    val.write_md(a.out, "identify_compare", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.expose_cpu_cores()  # a JAX device per core, and XLA's fast compile, before JAX starts: as the CLI
    devices.fast_cpu_compile()
    sys.exit(main())
