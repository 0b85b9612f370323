"""End-to-end check that a sharded, batched chunk equals each of its samples run alone.

Four Task 1 samples of 13 s (``tests/test_sweeps.py``'s table: B slips and flips) in one chunk of
four, sharded over two JAX CPU devices (two samples each), against each sample alone on one
device (in a chunk of two beside copies of itself, with its own noise key). Every metric of the samples where nothing
slipped must agree within the suite's tolerance (rtol 2e-4; 1e-3 mm on the slide columns), and
the flipping sample must stay finite.

It needs a compile of its own (the sharded program), so it lives here; the suite runs the
batched half on its shared program, and checks the sharded chunk's placement with a small
program (``tests/test_sweeps.py``).

    python experiments/sharding_check.py

Writes experiments/results/sharding_check.json; exits 1 if a metric differs past its tolerance.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from aerobull_jax import devices  # noqa: E402

devices.expose_cpu_cores()
devices.fast_cpu_compile()  # as the CLI does

import jax  # noqa: E402

from aerobull_jax import sweeps  # noqa: E402

TABLE = {"mu": [0.8, 0.1, 0.5, 0.3], "k_alpha_i": [0.3, 0.6, 0.3, 0.3],
         "com_offset_x": [0.0, 0.03, 0.008, -0.005], "extra_mass": [0.0, 0.0, 0.1, 0.05]}
DURATION_S = 13.0


def main() -> int:
    if len(jax.devices()) < 2:
        print("needs two JAX devices (a machine with two cores or more)", file=sys.stderr)
        return 2
    spec = sweeps.SweepSpec(table=TABLE, duration=DURATION_S)
    sharded = sweeps.Sweep(spec, chunk=4, devices=jax.devices()[:2]).run()
    # a chunk of one sample is padded with copies of it; its noise key is its index's
    one = sweeps.Sweep(spec, chunk=2, devices=jax.devices()[:1])
    rows1 = [one.run_chunk(np.array([i])) for i in range(spec.n)]
    t, t1 = sharded.table, {k: np.concatenate([r[k] for r in rows1]) for k in rows1[0]}
    calm = [i for i in range(4) if not (t["slipped"][i] or t1["slipped"][i])]
    rows, bad = [], 0
    for i in calm:
        for k in sweeps.METRICS:
            a, b = float(t[k][i]), float(t1[k][i])
            atol = 1e-3 if k.endswith("_mm") else 2e-5
            ok = (np.isnan(a) and np.isnan(b)) or abs(a - b) <= atol + 2e-4 * abs(b)
            bad += not ok
            rows.append({"sample": i, "metric": k, "sharded": a, "alone": b, "ok": bool(ok)})
    flips_finite = bool(t["flipped"][1] and not t["nonfinite"][1])
    worst = max((abs(r["sharded"] - r["alone"]) for r in rows if np.isfinite(r["alone"])), default=0.0)
    sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=os.path.dirname(__file__)).stdout.strip()
    out = {"table": TABLE, "duration_s": DURATION_S, "calm_samples": calm, "checks": rows, "failed": bad,
           "count": len(rows), "worst_abs_diff": worst, "flipping_sample_stays_finite": flips_finite,
           "sharded": {"chunk": 4, "devices": 2, "compile_s": sharded.summary["compile_s"]},
           "commit": sha, "machine": f"{os.cpu_count()}-core CPU", "python": platform.python_version()}
    path = os.path.join(os.path.dirname(__file__), "results", "sharding_check.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"{len(rows) - bad} of {len(rows)} metrics of the {len(calm)} samples that did not slip agree "
          f"sharded and alone (largest difference {worst:.3g}); the flipping sample stays finite: "
          f"{flips_finite}; wrote {path}")
    return 1 if bad or not flips_finite else 0


if __name__ == "__main__":
    sys.exit(main())
