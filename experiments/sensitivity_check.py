"""End-to-end check of ``aerobull sweep --sensitivities``: the forward-mode derivatives of l*,
l at 89 deg and the over-displacement by mu and the two CoM offsets against central finite
differences of the same closed loop, at 3 points, 14 s, without sensor noise.

It needs a compile of its own (three directions; the suite's program has two), so it lives
here; ``tests/test_sensitivities.py`` checks the same fact at 2 points along 2 directions on
the program that the tuner's gradient runs.

    python experiments/sensitivity_check.py

Writes experiments/results/sensitivity_check.json; exits 1 if a derivative is off by more
than its tolerance (2% of the derivative, or of the least derivative that matters).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from aerobull_jax import sweeps  # noqa: E402
from aerobull_jax.tasks import task1  # noqa: E402

POINTS = [(0.35, 0.0, 0.0), (0.6, 0.008, -0.005), (0.9, 0.004, 0.006)]
# central-difference steps: on the elliptic cone l(com_offset_x) bends within a millimetre
# (tests/test_sensitivities.py), so that step is 0.1 mm; along y, where the derivative is near 0
# by symmetry, float32 round-off of l (1e-6 m) over a 0.1 mm step would be as large as the
# floor's 2%, so that step stays 1 mm
H = {"mu": 0.02, "com_offset_x": 0.0001, "com_offset_y": 0.001}
# m per unit of the parameter: 1 mm of l per 0.02 of friction, or per 5 mm of CoM offset,
# below which a derivative is ~0 (by symmetry, d/d com_offset_y; friction, where the tip sticks)
FLOOR = {"mu": 0.05, "com_offset_x": 0.2, "com_offset_y": 0.2}
DURATION_S = 14.0


def main() -> int:
    names = sweeps.SENS_PARAMS
    rows = []
    for pt in POINTS:
        base = dict(zip(names, pt))
        rows.append(base)
        for q in names:
            for s in (-1, 1):
                rows.append({**base, q: base[q] + s * H[q]})
    table = {k: [r[k] for r in rows] for k in names}
    table["sensor_noise"] = [0.0] * len(rows)
    t0 = time.perf_counter()
    t = sweeps.Sweep(sweeps.SweepSpec(table=table, duration=DURATION_S), sensitivities=True).run().table
    wall = time.perf_counter() - t0
    stride = 1 + 2 * len(names)
    checks, bad = [], 0
    for p, pt in enumerate(POINTS):
        c = p * stride
        for b, q in enumerate(names):
            lo, hi = c + 1 + 2 * b, c + 2 + 2 * b
            for m in task1.SENS_METRICS:
                fd = float((t[f"smooth_{m}"][hi] - t[f"smooth_{m}"][lo]) / (2 * H[q]))
                ad = float(t[f"d_{m}_d_{q}"][c])
                tol = 0.02 * max(abs(fd), FLOOR[q])
                ok = abs(ad - fd) <= tol
                bad += not ok
                checks.append({"point": pt, "param": q, "metric": m, "ad": ad, "fd": fd, "tol": tol, "ok": ok})
    worst = max(abs(c["ad"] - c["fd"]) / max(abs(c["fd"]), FLOOR[c["param"]]) for c in checks)
    sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=os.path.dirname(__file__)).stdout.strip()
    out = {"points": POINTS, "params": list(names), "h": H, "floor": FLOOR, "duration_s": DURATION_S,
           "flipped": int(np.sum(t["flipped"])), "checks": checks, "failed": bad, "count": len(checks),
           "worst_rel_err": worst, "wall_s": wall, "commit": sha, "machine": f"{os.cpu_count()}-core CPU",
           "python": platform.python_version()}
    path = os.path.join(os.path.dirname(__file__), "results", "sensitivity_check.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"{len(checks) - bad} of {len(checks)} derivatives within tolerance; worst error "
          f"{100 * worst:.2f}% of max(|fd|, floor); {wall:.0f} s; wrote {path}")
    return 1 if bad or out["flipped"] else 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    sys.exit(main())
