"""Benchmark: wall time of the CLI's jobs, compile included, as a user runs them.

Each command runs in a fresh process, so each pays its own JAX import and
compile. Prints a table of medians over N runs. Targets (2-core CPU): the
default Task 1 within 60 s, and `aerobull reproduce` within 5 minutes.

    python experiments/bench_cli.py [N]
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

JOBS = [
    ("task1 (MJX)", ["task1"], "summary.json"),
    ("task1 (MuJoCo C)", ["task1", "--engine", "c"], "summary.json"),
    ("task2 (both, vmapped)", ["task2", "--l-star", "0.28"], "summary.json"),
    ("reproduce (all)", ["reproduce"], "summary.json"),
]


def main(n=3):
    print(f"median of {n} runs, {os.cpu_count()} CPU cores, Python {sys.version.split()[0]}")
    print(f"{'job':<24}{'wall s':>9}{'compile s':>11}{'run s':>8}")
    for name, argv, _ in JOBS:
        walls, comp, run = [], [], []
        for _ in range(n):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "aerobull_jax.cli", *argv, "--out", out],
                               check=True, capture_output=True)
                walls.append(time.perf_counter() - t0)
                s = json.load(open(os.path.join(out, "summary.json")))
                comp.append(s.get("compile_s", float("nan")))
                run.append(s.get("run_s", float("nan")))
        print(f"{name:<24}{statistics.median(walls):>9.1f}{statistics.median(comp):>11.1f}"
              f"{statistics.median(run):>8.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
