"""The robustness study's distribution on both flight stacks, same samples: the seed's single-rate
stack (the attitude loop at 100 Hz on every reading ``delay`` ticks late) and the two-rate one
(``Params()``, attitude_hz 500, the default since issue 24: the attitude loop on every physics step on the IMU, 2 ms late, and
only the motion capture ``delay`` ticks late). Saltelli's design of ``jobs.robust`` at N base
samples (N x 8 samples), its noise groups, the same seed.

    python experiments/two_rate_robust.py [N]      # default N = 64: 512 samples per stack

Writes experiments/results/two_rate_robust.json: each stack's flip probability, failures by cause
and the share that failed before self-displacement, with the sample count.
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

from aerobull_jax import devices  # noqa: E402

devices.expose_cpu_cores()
devices.fast_cpu_compile()  # as the CLI does

from aerobull_jax import sweeps  # noqa: E402
from aerobull_jax.jobs import robust  # noqa: E402
from aerobull_jax.params import Params  # noqa: E402
from aerobull_jax.sim import causes  # noqa: E402
from aerobull_jax.tasks import task1  # noqa: E402


def main(n_base: int = 64, seed: int = 0) -> int:
    samples = n_base * (len(robust.RANGES) + 2)
    spec = sweeps.SweepSpec(table=robust.design(robust.RANGES, samples, seed), seed=seed,
                            noise_group=len(robust.RANGES) + 2)
    out = {"samples": samples, "sobol_base_samples": n_base, "ranges": {k: list(v) for k, v in robust.RANGES.items()},
           "seed": seed, "stacks": {}}
    for name, p in (("single_rate_100Hz", Params(attitude_hz=100)), ("two_rate_500Hz", Params())):
        t0 = time.perf_counter()
        t = sweeps.Sweep(spec, p).run().table
        code, phase = t["fail_cause"], t["fail_phase"]
        out["stacks"][name] = {
            "flip_probability": float(np.mean(t["flipped"])), "slip_probability": float(np.mean(t["slipped"])),
            "failure_by_cause": {c: float(np.mean(code == k)) for k, c in enumerate(causes.CAUSES) if k},
            "failure_before_sd": float(np.mean((code > 0) & (phase < task1.SELF_DISPLACE))),
            "l_star_median_m": float(np.nanmedian(np.where(t["flipped"], np.nan, t["l_star_m"]))),
            "wall_s": time.perf_counter() - t0}
        print(name, json.dumps(out["stacks"][name]), flush=True)
    out["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                   cwd=os.path.dirname(__file__)).stdout.strip()
    out["machine"], out["python"] = f"{os.cpu_count()}-core CPU", platform.python_version()
    path = os.path.join(os.path.dirname(__file__), "results", "two_rate_robust.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 64))
