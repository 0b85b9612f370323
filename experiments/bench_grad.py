"""Benchmark: the cost of one gradient of the tuning objective against one forward rollout
of the same batch (the objective alone, plain ``mjx.step``), for each gradient mode:

- fwd:implicit  forward mode, solver derivative from its optimality condition (the default)
- fwd:unrolled  forward mode through the solver's iterations
- rev:implicit  reverse mode, full solver iterations
- rev:unrolled  reverse mode through a one-iteration solver (its own one-iteration forward)

Each mode is compiled once; the table gives medians of --repeats calls. The ratio
is what issue 6 asks about: one gradient over one objective evaluation.

    python experiments/bench_grad.py [--samples 8] [--duration 19] [--repeats 3] [--modes ...]
"""

import argparse
import json
import resource
import time

import jax

from aerobull_jax import devices, sweeps, tuning


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--duration", type=float, default=None, help="s per sample (default 19)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--modes", default="fwd:implicit,fwd:unrolled,rev:implicit,rev:unrolled")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    spec = sweeps.SweepSpec(ranges={"mu": (0.2, 0.8)}, samples=a.samples, duration=a.duration)
    theta = tuning.theta_of(0.05, 0.085)
    dev = jax.devices()
    print(f"{len(dev)} {dev[0].platform} device(s); {a.samples} samples; median of {a.repeats}")
    print(f"{'mode':>14}{'solver iters':>14}{'forward s':>11}{'gradient s':>12}{'ratio':>8}{'compile s':>11}")
    rows = []
    for name in a.modes.split(","):
        mode, _, solver_grad = name.partition(":")
        tuner = tuning.Tuner(spec, mode=mode, solver_grad=solver_grad or "implicit")
        t0 = time.perf_counter()
        tuner.value_and_grad(theta)
        compile_s = time.perf_counter() - t0
        r = tuning.time_gradient(tuner, theta, repeats=a.repeats)
        its = int(tuner.sweep.base.mj_model.opt.iterations)
        rows.append(dict(mode=name, iterations=its, compile_s=compile_s, **r))
        print(f"{name:>14}{its:>14}{r['loss_s']:>11.2f}{r['grad_s']:>12.2f}{r['ratio']:>8.2f}{compile_s:>11.1f}",
              flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    try:  # the accelerator's own allocator, where there is one
        dev_peak = dev[0].memory_stats().get("peak_bytes_in_use") / 2**20
    except Exception:  # noqa: BLE001 - CPU devices have no allocator statistics
        dev_peak = None
    print(f"peak memory: {peak:,.0f} MiB of host memory"
          + ("" if dev_peak is None else f", {dev_peak:,.0f} MiB on {dev[0].device_kind}"))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rows": rows, "peak_mib": peak, "device_peak_mib": dev_peak, "samples": a.samples,
                       "device": getattr(dev[0], "device_kind", dev[0].platform)}, f, indent=1)


if __name__ == "__main__":
    devices.expose_cpu_cores()  # as the CLI does
    devices.fast_cpu_compile()  # as the CLI does
    main()
