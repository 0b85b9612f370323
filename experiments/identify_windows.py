"""Choose the length of identify's open-loop windows on a development draw, not the validation's.

Vehicles with hidden parameters (``identify_validation.py``'s ranges, but seed 7, not its
2026) fly the probe on the MuJoCo C engine with the documented sensor noise in the loop and
in the log; each length of the windows of the roll axis (``identify.windows``; 0: the closed
loop alone) then identifies them all in one batch. The rule: the length with the least
larger of the two CoM-offset median errors; ``identify.WINDOW_TICKS`` is set to it by hand.

    python experiments/identify_windows.py [--vehicles 8] [--lengths 0,40,80,120,160,240]

Writes experiments/results/identify_windows.{md,json}; the traces go to a scratch folder.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

NAMES = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "motor_tau")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=8)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--lengths", default="0,40,80,120,160,240", help="window lengths to try, ticks (0: none)")
    ap.add_argument("--traces", default="/tmp/aerobull_identify_windows")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args(argv)
    try:
        lengths = [int(x) for x in a.lengths.split(",")]
    except ValueError:
        print(f"error: --lengths must be whole tick counts separated by commas, got {a.lengths!r}", file=sys.stderr)
        return 2
    if a.vehicles < 2 or min(lengths) < 0 or a.seed == 2026:
        print("error: --vehicles must be at least 2, --lengths at least 0, and --seed not the validation's 2026",
              file=sys.stderr)
        return 2

    from aerobull_jax import identify
    from aerobull_jax.identify import windows

    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, here)
    import identify_validation as val

    os.makedirs(a.traces, exist_ok=True)
    truths = val.draw(a.vehicles, a.seed)
    t0 = time.perf_counter()
    loaded = []
    for i, truth in enumerate(truths):
        path = os.path.join(a.traces, f"vehicle_{i:02d}.npz")
        identify.save_trace(path, *val.fly(truth, a.seed + i))
        loaded.append(identify.load_trace(path))
    fly_s = time.perf_counter() - t0
    rows = {}
    for W in lengths:
        windows.WINDOW_TICKS = W  # what the replay reads when it is built
        idf = identify.Identifier(loaded[0][1], NAMES, windows=W > 0)
        res = idf.identify_many([t for t, _ in loaded])
        row = {"run_s_per_vehicle": res[0].run_s, "compile_s": res[0].compile_s,
               "steps": [r.steps for r in res], "windows": res[0].windows}
        for k in NAMES:
            e = np.array([r.estimates[k] - t[k] for r, t in zip(res, truths)])
            s = np.array([r.std_errors[k] for r in res])
            row[k] = {"median_abs_error": float(np.median(np.abs(e))),
                      "coverage_95": float(np.mean(np.abs(e) <= identify.Z95 * s)), "n": len(e)}
        rows[str(W)] = row
        windows.WINDOW_TICKS = identify.WINDOW_TICKS  # as it was
        print(f"{W} ticks: " + ", ".join(f"{k} {row[k]['median_abs_error']:.3g}" for k in NAMES), file=sys.stderr,
              flush=True)
    chosen = min((w for w in lengths if w > 0), key=lambda w: max(rows[str(w)][k]["median_abs_error"]
                                                                  for k in ("com_offset_x", "com_offset_y")))
    summary = {"vehicles": a.vehicles, "seed": a.seed, "lengths": lengths, "rows": rows, "chosen": chosen,
               "in_use": identify.WINDOW_TICKS, "fly_s": fly_s}
    val.write_json(a.out, "identify_windows", summary)
    units = {k: identify.UNKNOWNS[k].unit for k in NAMES}
    lines = [f"# The open-loop windows' length, chosen on {a.vehicles} development vehicles (seed {a.seed})", "",
             "The probe on the C engine with the documented sensor noise in the loop and the log; identified in one "
             "batch at each length (0: the closed loop alone). Each cell: median |error| / how often the 95% "
             f"interval holds the truth (of {a.vehicles}).", "",
             "| window | " + " | ".join(NAMES) + " | time per vehicle |", "|---|" + "---|" * (len(NAMES) + 1)]
    for W in lengths:
        r = rows[str(W)]
        lines.append(f"| {W if W else 'none'} | " + " | ".join(
            f"{r[k]['median_abs_error']:.3g} {units[k]} / {100 * r[k]['coverage_95']:.0f}%" for k in NAMES)
            + f" | {r['run_s_per_vehicle']:.1f} s |")
    lines += ["", f"The rule (the least larger of the two CoM-offset median errors) picks {chosen} ticks; "
              f"`identify.WINDOW_TICKS` is {identify.WINDOW_TICKS}."]
    val.write_md(a.out, "identify_windows", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.expose_cpu_cores()
    devices.fast_cpu_compile()
    sys.exit(main())
