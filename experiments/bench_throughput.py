"""Benchmark: env-steps/s of the batched Task 1 rollout (MJX), on whatever JAX device is there.

The Task 1 model and controllers: the full cascade, the self-displacement law and
the arm's PD, with wall friction varied across the batch. Each configuration is
compiled once, then timed over ``--repeats`` calls (median). The time to build the
inputs is not counted. Prints one table row per (solver iterations, B).

``--floor-contacts`` keeps the four foot/floor pairs the tasks drop (the model
before that change); ``--bare`` times ``mjx.step`` alone on the same batched
model and initial state, with no controller, flags or metrics: the difference
to the full row is the cost of the closed loop around the physics.

    python experiments/bench_throughput.py --batches 1,16,64,256,1024 --seconds 2
    python experiments/bench_throughput.py --batches 1024,4096,16384,65536 --iterations 20,4
"""

import argparse
import json
import statistics
import time

import jax
import numpy as np

from aerobull_jax import sweeps


def _bare(sw):
    """vmapped ``mjx.step`` alone, as many steps as the sweep's rollout."""
    from mujoco import mjx

    n = sw.steps_per_env

    def one(mx, pp, d0):
        d, _ = jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), d0, None, length=n)
        return {"flipped": d.qpos[2] < 0.0}

    return jax.jit(jax.vmap(one, in_axes=(sw.mx_axes, 0, 0)))


def measure(B, seconds, iterations, ls_iterations, repeats, floor_contacts=False, bare=False):
    spec = sweeps.SweepSpec(ranges={"mu": (0.3, 0.9)}, samples=B, duration=seconds)
    sw = sweeps.Sweep(spec, chunk=B, iterations=iterations, ls_iterations=ls_iterations,
                      floor_contacts=floor_contacts)
    args = sw.inputs(np.arange(B))
    fn = _bare(sw) if bare else sw._fn
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    t = statistics.median(times)
    flips = int(np.asarray(out["flipped"]).sum())
    return dict(B=B, iterations=iterations, ls_iterations=ls_iterations, steps=sw.steps_per_env,
                floor_contacts=floor_contacts, bare=bare,
                run_s=t, env_steps_per_s=B * sw.steps_per_env / t, compile_s=compile_s, flipped=flips)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", default="1,16,64,256,1024")
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated time per env")
    ap.add_argument("--iterations", default="", help="solver iterations to compare (default: the MJCF's)")
    ap.add_argument("--ls-iterations", default="", help="line-search iterations, one per --iterations")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None, help="also write the rows here")
    ap.add_argument("--floor-contacts", action="store_true", help="keep the foot/floor pairs")
    ap.add_argument("--bare", action="store_true", help="time mjx.step alone, no controller")
    a = ap.parse_args()
    its = [int(x) for x in a.iterations.split(",") if x] or [None]
    lss = [int(x) for x in a.ls_iterations.split(",") if x] or [None] * len(its)
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')}, {len(jax.devices())} device(s); "
          f"jax {jax.__version__}; {a.seconds:g} s simulated per env; median of {a.repeats}; "
          f"{'mjx.step alone' if a.bare else 'closed loop'}"
          f"{', with floor contacts' if a.floor_contacts else ''}")
    print(f"{'iters':>6}{'ls':>6}{'B':>8}{'steps/env':>10}{'run s':>9}{'env-steps/s':>14}{'compile s':>11}")
    rows = []
    for it, ls in zip(its, lss):
        for B in (int(x) for x in a.batches.split(",")):
            r = measure(B, a.seconds, it, ls, a.repeats, a.floor_contacts, a.bare)
            rows.append(r)
            print(f"{str(it or 'mjcf'):>6}{str(ls or 'mjcf'):>6}{B:>8}{r['steps']:>10}{r['run_s']:>9.3f}"
                  f"{r['env_steps_per_s']:>14,.0f}{r['compile_s']:>11.1f}", flush=True)
            if a.json:  # after every row: a run cut short keeps its rows
                with open(a.json, "w") as f:
                    json.dump({"device": str(dev), "device_kind": getattr(dev, "device_kind", ""),
                               "jax": jax.__version__, "seconds": a.seconds, "bare": a.bare,
                               "floor_contacts": a.floor_contacts, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
