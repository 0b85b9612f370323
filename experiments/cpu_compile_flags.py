"""Benchmark: XLA's CPU fusion emitters on and off, side by side in one run.

``devices.fast_cpu_compile`` turns XLA's CPU fusion emitters off
(``--xla_cpu_use_fusion_emitters=false``): XLA then emits its fused loops with its
elemental emitter, as it did before the fusion emitters came. This script measures what that
changes, on the programs the CLI and the suite compile:

- the default Task 1 rollout (one vehicle, 26 s, traced at 20 Hz): compile and run;
- a plain sweep chunk (64 samples of 13 s over mu, sharded over the CPU devices): compile and run;
- the forward-mode program (2 samples of 13 s along 2 directions, ``aerobull sweep
  --sensitivities``' and the tuner's): compile and run;
- eager ops on a new shape (``jnp.ones``, ``*``, ``+``; 40 shapes): trace, lower and compile;
- the largest difference of the outputs between the two settings (float32 round-off).

XLA reads ``XLA_FLAGS`` once per process, so each setting runs in its own process, the two
alternating, ``--repeats`` times each; medians, and the ratio off/on in the last column.

    python experiments/cpu_compile_flags.py [--repeats 2] [--out experiments/results/cpu_compile_flags.md]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_CHILD = r"""
import json, os, sys, time
import numpy as np
from aerobull_jax import devices
devices.expose_cpu_cores()
import jax, jax.numpy as jp
from aerobull_jax import model, sim, sweeps
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1

out = {}
x = jp.ones(1); (x + 1).block_until_ready()  # the backend up, outside the timings
t = time.perf_counter()
for n in range(2, 42):
    (jp.ones((n,)) * 2 + 1).block_until_ready()
out["eager_ms"] = (time.perf_counter() - t) / 40 * 1e3

p = Params(); b = model.build(p)
cfg = task1.Task1Config(); policy = task1.make_policy(b.idx, b.mj_model.nu)
ticks = 5; n = int(round(cfg.duration * p.control_hz / ticks))
fn = jax.jit(sim.make_rollout(b, policy, n, ticks))
args = (b.mjx_model, p, task1.policy_params(p, cfg=cfg), task1.initial_data(b, cfg), task1.Task1State.zero(),
        sim.Env.quiet())
t = time.perf_counter(); c = fn.lower(*args).compile(); out["task1_compile_s"] = time.perf_counter() - t
jax.block_until_ready(c(*args))
t = time.perf_counter(); tr, _ = c(*args); jax.block_until_ready(tr); out["task1_run_s"] = time.perf_counter() - t
out["task1_l"] = np.asarray(tr["l"], np.float64).ravel().tolist()

def sweep(spec, **kw):
    sw = sweeps.Sweep(spec, **kw)
    t = time.perf_counter(); table = sw.run().table; first = time.perf_counter() - t
    t = time.perf_counter(); sw.run(); again = time.perf_counter() - t
    return sw, table, first, again

mu = np.linspace(0.3, 0.9, 64).tolist()
sw, table, first, again = sweep(sweeps.SweepSpec(table={"mu": mu}, duration=13.0), chunk=64)
out["sweep_compile_s"], out["sweep_run_s"] = sw.compile_s, again
out["sweep"] = {k: np.asarray(v, np.float64).tolist() for k, v in table.items()
                if np.asarray(v).dtype.kind in "fb" and np.asarray(v).ndim == 1}
sw, table, first, again = sweep(sweeps.SweepSpec(table={"mu": [0.4, 0.7]}, duration=13.0),
                                forward=("mu", "com_offset_x"), chunk=2)
out["forward_compile_s"], out["forward_run_s"] = sw.compile_s, again
out["forward"] = {k: np.asarray(v, np.float64).tolist() for k, v in table.items() if k.startswith("d_")}
print("RESULT " + json.dumps(out))
"""

FLAG = "--xla_cpu_use_fusion_emitters=false"
ROWS = (("eager_ms", "3 eager ops on a new shape: trace, lower, compile (ms)"),
        ("task1_compile_s", "Task 1 rollout: compile (s)"), ("task1_run_s", "Task 1 rollout: run, 26 s (s)"),
        ("sweep_compile_s", "sweep chunk of 64: compile (s)"), ("sweep_run_s", "sweep chunk of 64: run, 13 s (s)"),
        ("forward_compile_s", "forward-mode chunk of 2: compile (s)"),
        ("forward_run_s", "forward-mode chunk of 2: run, 13 s (s)"))


def child(emitters_off: bool) -> dict:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)  # no compilation cache: every program compiles
    flags = env.get("XLA_FLAGS", "").replace(FLAG, "").strip()
    env["XLA_FLAGS"] = f"{flags} {FLAG}".strip() if emitters_off else flags
    r = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, env=env, cwd=ROOT)
    line = [s for s in r.stdout.splitlines() if s.startswith("RESULT ")]
    if r.returncode != 0 or not line:
        raise SystemExit(f"child failed (rc {r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    return json.loads(line[0][7:])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--raw", default=None, help="also write every run's outputs to this JSON file")
    ap.add_argument("--out", default=os.path.join(ROOT, "experiments", "results", "cpu_compile_flags.md"))
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error("--repeats must be >= 1")
    runs = {False: [], True: []}
    t0 = time.time()
    for i in range(a.repeats):
        for off in (False, True):
            runs[off].append(child(off))
            print(f"repeat {i + 1}, emitters {'off' if off else 'on'}: done at {time.time() - t0:.0f} s", flush=True)
    import numpy as np

    lines = [f"# XLA CPU fusion emitters on and off ({a.repeats} processes each, alternating; medians)", "",
             f"`{FLAG}` against XLA's default, on {os.cpu_count()} cores. "
             "Produced by `python experiments/cpu_compile_flags.py`.", "",
             "| quantity | emitters on (default) | emitters off | off / on |", "|---|---|---|---|"]
    for k, name in ROWS:
        on, off = (statistics.median(r[k] for r in runs[s]) for s in (False, True))
        lines.append(f"| {name} | {on:.3g} | {off:.3g} | {off / on:.2f} |")
    def columns(key):
        """Per column of ``key``: the largest |on - off| over every entry and repeat, the column's
        largest |value|, and whether the two settings have NaN in the same entries."""
        out = {}
        for r_on, r_off in zip(runs[False], runs[True]):
            for col in r_on[key]:
                x, y = np.asarray(r_on[key][col], float), np.asarray(r_off[key][col], float)
                ok = ~np.isnan(x) & ~np.isnan(y)
                d, scale, same = out.get(col, (0.0, 0.0, True))
                out[col] = (max(d, float(np.max(np.abs(x[ok] - y[ok]), initial=0.0))),
                            max(scale, float(np.max(np.abs(x[ok]), initial=0.0))),
                            same and bool(np.array_equal(np.isnan(x), np.isnan(y))))
        return out

    def worst(key, k=3):
        cols = columns(key)
        ranked = sorted(cols, key=lambda c: -cols[c][0] / max(cols[c][1], 1e-30))
        same = all(v[2] for v in cols.values())
        top = "; ".join(f"`{c}` {cols[c][0]:.3g} of {cols[c][1]:.3g}" for c in ranked[:k])
        return len(cols), same, top

    tl = max(float(np.max(np.abs(np.subtract(r_on["task1_l"], r_off["task1_l"]))))
             for r_on, r_off in zip(runs[False], runs[True]))
    n_sw, sw_nan, sw_top = worst("sweep")
    n_fw, fw_nan, fw_top = worst("forward")
    flips = [sum(r["sweep"].get("flipped", [])) for s in (False, True) for r in runs[s]]
    lines += ["", "Largest differences between the settings (same inputs), as |on - off| of the column's largest "
              "|value|, the three largest relative to it:", "",
              f"- Task 1's trace of l: {tl:.3g} m;",
              f"- the sweep's table ({n_sw} columns, 64 samples): {sw_top}; NaN in the same entries: "
              f"{'yes' if sw_nan else 'NO'}; flips per run {flips};",
              f"- the forward-mode derivatives ({n_fw} columns): {fw_top}; NaN in the same entries: "
              f"{'yes' if fw_nan else 'NO'}."]
    if a.raw:
        with open(a.raw, "w") as f:
            json.dump({"on": runs[False], "off": runs[True]}, f)
    text = "\n".join(lines) + "\n"
    print(text)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
