"""Where identify's CoM error comes from: the same vehicles, three kinds of noise.

The vehicles of ``identify_validation.py`` (the same hidden parameters, seed 2026) fly the
probe on the MuJoCo C engine three ways, and each set of traces is identified on MJX in one
batch (``Identifier.identify_many``):

- **exact**: no sensor noise at all. What is left is the model's own error: the C engine
  (float64) against MJX (float32), the replay's start, the affine model map, any asymmetry.
- **log**: the exact flight, with the documented sensor noise (``sensing.SensorNoise``) added
  to the logged channels afterwards. The controller never saw it: white measurement noise only.
- **loop**: the noise in the loop and in the log, as the validation flies (its traces, reused
  when ``--traces`` holds them). The controller reacts to what it measured, so the vehicle's
  path wanders with the noise, and the closed-loop re-run, which has no noise, cannot follow
  that wander; the open-loop windows of the roll axis, which replay the logged controls, need
  not (the ablation "loop, closed loop only" fits the same traces without them).

Per parameter and condition: the mean error with its standard error over the vehicles (a
bias shows as a mean many standard errors from 0), the spread of the errors, the median
reported standard error, and how often the 95% interval holds the truth.

    python experiments/identify_bias.py [--vehicles 20]

Writes experiments/results/identify_bias.{md,json}.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

CONDITIONS = ("exact", "log", "loop")
#: an ablation of the re-run on the exact traces: its IMU without the flight's 2 ms (the drag on the
#: frame, which the flight had, kept), to show what the IMU's latency alone does to the fit
ABLATION = "exact, re-run's IMU without delay"
#: and of the fit on the validation's traces: the closed loop alone, without the open-loop windows of
#: the roll axis (``identify.windows``), to show what they buy
NO_WINDOWS = "loop, closed loop only (no windows)"
#: the logged channels that a sensor reads (the thrust is the controller's own command), and the
#: sensing.SensorNoise standard deviation of each (the attitude's small rotation, about level, as
#: an error of each of roll, pitch and yaw)
LOGGED = {"meas_p": "p", "meas_rpy": "attitude", "meas_alpha": "alpha", "meas_l": "l", "meas_v": "v",
          "meas_omega": "omega"}


def with_log_noise(trace: dict, seed: int) -> dict:
    """``trace`` with the documented sensor noise added to what its sensors logged."""
    from aerobull_jax import sensing

    sd = sensing.SensorNoise()
    rng = np.random.default_rng(seed)
    out = dict(trace)
    for k, f in LOGGED.items():
        if k in out:
            out[k] = np.asarray(out[k]) + rng.normal(0.0, getattr(sd, f), np.shape(out[k]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--traces", default="/tmp/aerobull_identify_traces",
                    help="identify_validation.py's traces, the loop condition's (flown again where missing)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args(argv)
    if a.vehicles < 2:
        print("error: --vehicles must be at least 2 (a mean error and its standard error)", file=sys.stderr)
        return 2

    from aerobull_jax import identify

    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, here)
    import identify_validation as val

    truths = val.draw(a.vehicles, a.seed)
    t0 = time.perf_counter()
    exact = [val.fly(t, a.seed + i, 0.0) for i, t in enumerate(truths)]
    paths = [os.path.join(a.traces, f"vehicle_{i:02d}.npz") for i in range(a.vehicles)]
    if all(os.path.exists(q) for q in paths):
        loop = [identify.load_trace(q) for q in paths]
    else:
        loop = [val.fly(t, a.seed + i) for i, t in enumerate(truths)]
    sets = {"exact": [t for t, _ in exact],
            "log": [with_log_noise(t, a.seed + 1000 + i) for i, (t, _) in enumerate(exact)],
            "loop": [t for t, _ in loop]}
    fly_s = time.perf_counter() - t0
    idf = identify.Identifier(loop[0][1])
    names = idf.names
    res, fit_s = {}, {}
    for c in CONDITIONS:
        t1 = time.perf_counter()
        res[c] = idf.identify_many(sets[c])
        fit_s[c] = time.perf_counter() - t1
        print(f"{c}: identified {a.vehicles} in {fit_s[c]:.0f} s", file=sys.stderr, flush=True)
    t1 = time.perf_counter()
    res[ABLATION] = identify.Identifier(dict(exact[0][1], env={"imu_delay_ms": 0.0})).identify_many(sets["exact"])
    fit_s[ABLATION] = time.perf_counter() - t1
    t1 = time.perf_counter()
    res[NO_WINDOWS] = identify.Identifier(loop[0][1], windows=False).identify_many(sets["loop"])
    fit_s[NO_WINDOWS] = time.perf_counter() - t1
    conditions = CONDITIONS + (ABLATION, NO_WINDOWS)
    table = {}
    for c in conditions:
        table[c] = {}
        for k in names:
            ok = [(r.estimates[k] - t[k], r.std_errors[k]) for r, t in zip(res[c], truths) if r.identifiable[k]]
            if not ok:
                table[c][k] = None
                continue
            e, s = np.array(ok).T
            table[c][k] = {"n": len(e), "mean_error": float(e.mean()),
                           "mean_error_se": float(e.std(ddof=1) / np.sqrt(len(e))) if len(e) > 1 else None,
                           "error_sd": float(e.std(ddof=1)) if len(e) > 1 else None,
                           "median_abs_error": float(np.median(np.abs(e))), "median_std_error": float(np.median(s)),
                           "coverage_95": float(np.mean(np.abs(e) <= identify.Z95 * s))}
    summary = {"vehicles": a.vehicles, "seed": a.seed, "conditions": list(conditions), "table": table,
               "fly_s": fly_s, "fit_s": fit_s,
               "rows": {c: [{"truth": t, "estimates": r.estimates, "std_errors": r.std_errors}
                            for r, t in zip(res[c], truths)] for c in conditions}}
    val.write_json(a.out, "identify_bias", summary)
    units = {k: identify.UNKNOWNS[k].unit for k in names}
    lines = [f"# Where identify's error comes from: {a.vehicles} vehicles, three kinds of noise", "",
             "The validation's vehicles (seed 2026) on the C engine: **exact** no sensor noise; **log** the "
             "documented noise added to the log only; **loop** the noise in the loop and the log (the "
             "validation's traces). Each set identified on MJX in one batch; the condition \"exact, re-run's IMU "
             "without delay\" is the exact traces re-run with an IMU that has no delay (the flight's was 2 ms), "
             "and \"loop, closed loop only\" the validation's traces fitted without the open-loop windows of the "
             "roll axis. "
             "Mean error ± its standard error "
             "over the vehicles; the errors' spread (sd); the median reported standard error; the 95% "
             "interval's coverage.", "",
             "| parameter | condition | mean error | sd of the errors | median reported std error | 95% coverage |",
             "|---|---|---|---|---|---|"]
    for k in names:
        for c in conditions:
            r = table[c][k]
            if r is None:
                continue
            u = units[k]
            lines.append(f"| {k} | {c} | {r['mean_error']:+.3g} ± {r['mean_error_se']:.2g} {u} | "
                         f"{r['error_sd']:.3g} {u} | {r['median_std_error']:.3g} {u} | "
                         f"{100 * r['coverage_95']:.0f}% (of {r['n']}) |")
    lines += ["", f"Flights {fly_s:.0f} s; fits " + ", ".join(f"{c} {fit_s[c]:.0f} s" for c in conditions)
              + " (the first and the last two include a compile)."]
    val.write_md(a.out, "identify_bias", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.expose_cpu_cores()
    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    sys.exit(main())
