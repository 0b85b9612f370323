"""Benchmark: wall time of the default Task 1 (`aerobull task1`), compile included.

Runs the CLI in fresh processes (so every run pays its own compile, as a user
does) and prints a table of medians. Usage: python experiments/bench_task1.py [N]
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def main(n=3):
    rows = []
    for engine in ("mjx", "c"):
        walls, comp, run = [], [], []
        for _ in range(n):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "aerobull_jax.cli", "task1", "--engine", engine,
                                "--out", out], check=True, capture_output=True)
                walls.append(time.perf_counter() - t0)
                s = json.load(open(os.path.join(out, "summary.json")))
                comp.append(s["compile_s"])
                run.append(s["run_s"])
        rows.append((engine, statistics.median(walls), statistics.median(comp), statistics.median(run)))
    print(f"Task 1 default (26 s simulated, 13,000 physics steps), median of {n} runs, "
          f"{os.cpu_count()} CPU cores")
    print(f"{'engine':<8}{'wall s':>10}{'compile s':>12}{'run s':>10}")
    for e, w, c, r in rows:
        print(f"{e:<8}{w:>10.2f}{c:>12.2f}{r:>10.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
