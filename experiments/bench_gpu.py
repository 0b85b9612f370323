"""Benchmark: closed-loop Task 1 env-steps/s on one accelerator, and what each speed change buys.

Every row is one (variant, B) pair: the batched Task 1 rollout of ``aerobull sweep``
(cascade, eq. (5), the arm's PD, health flags and metrics), or, with the ``bare``
variant, ``mjx.step`` alone on the same batched model and initial state, as many steps.
Each row is compiled once, run once to warm up, then timed ``--repeats`` times (median).
The memory columns are XLA's own account of the compiled program (arguments, outputs
and temporaries) and the device allocator's peak so far in this process.

Variants (each changes one thing against ``default``; combine them with ``+``):

    default   the MJCF's solver settings (Newton, 20 iterations, 10 line-search steps,
              tolerance 1e-8)
    bare      mjx.step alone: the physics ceiling, no controller
    ls4       4 line-search iterations instead of 10
    it4       at most 4 solver iterations instead of 20
    tol6      solver tolerance 1e-6 instead of 1e-8
    unroll5   the 5 physics steps of a control tick unrolled in the scan

XLA flags apply to a whole process: run the script again with ``XLA_FLAGS`` set and
a ``--tag`` to name the rows.

    python experiments/bench_gpu.py --runs default@8192,bare@8192,ls4@8192 --json out.json
"""

import argparse
import json
import os
import statistics
import time

import jax
import numpy as np

from aerobull_jax import sweeps

VARIANTS = {
    "default": {},
    "bare": {},
    "ls4": {"ls_iterations": 4},
    "it4": {"iterations": 4},
    "tol6": {"tolerance": 1e-6},
    "unroll5": {"unroll": 5},
    "ideal": {"ideal": True},  # the idealized vehicle: no rotor lag, exact sensing, the load cell
}


def _options(variant):
    kw = {}
    for part in variant.split("+"):
        if part not in VARIANTS:
            raise SystemExit(f"unknown variant {part!r} (known: {', '.join(VARIANTS)})")
        kw.update(VARIANTS[part])
    return kw


def _bare(sw, unroll):
    """vmapped ``mjx.step`` alone, as many steps as the sweep's rollout."""
    from aerobull_jax._mjx import mjx

    n = sw.steps_per_env

    def one(mx, pp, d0, env):
        d, _ = jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), d0, None, length=n, unroll=unroll)
        return {"flipped": d.qpos[2] < 0.0}

    return jax.jit(jax.vmap(one, in_axes=(sw.mx_axes, 0, 0, 0)))


def _peak_bytes():
    try:
        return int(jax.devices()[0].memory_stats().get("peak_bytes_in_use", 0))
    except Exception:  # noqa: BLE001 - CPU devices have no allocator statistics
        return None


def measure(variant, B, seconds, repeats):
    kw = _options(variant)
    spec = sweeps.SweepSpec(ranges={"mu": (0.3, 0.9)}, samples=B, duration=seconds)
    sw = sweeps.Sweep(spec, chunk=B, **kw)
    args = sw.inputs(np.arange(B))
    bare = "bare" in variant.split("+")
    fn = _bare(sw, kw.get("unroll", 1)) if bare else sw._fn
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    prog = None
    if mem is not None:
        prog = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))  # warm-up
    first_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    t = statistics.median(times) if times else first_s
    row = dict(variant=variant, B=B, steps=sw.steps_per_env, compile_s=compile_s, first_s=first_s,
               run_s=t, runs_s=times, env_steps_per_s=B * sw.steps_per_env / t,
               program_bytes=prog, peak_bytes=_peak_bytes(),
               flipped=int(np.asarray(out["flipped"]).sum()))
    if not bare:
        row["alpha_max_deg_median"] = float(np.nanmedian(np.asarray(out["alpha_max_deg"])))
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", required=True, help="comma-separated VARIANT@B, run in this order")
    ap.add_argument("--seconds", type=float, default=6.0, help="simulated time per env (s)")
    ap.add_argument("--repeats", type=int, default=1, help="timed calls after the warm-up")
    ap.add_argument("--tag", default="", help="a label for these rows (e.g. the XLA flags)")
    ap.add_argument("--json", default=None, help="rows go here, rewritten after every row")
    a = ap.parse_args()
    dev = jax.devices()[0]
    kind = getattr(dev, "device_kind", dev.platform)
    print(f"device: {kind} ({dev.platform}), {len(jax.devices())} device(s); jax {jax.__version__}; "
          f"{a.seconds:g} s of Task 1 per env; warm-up + median of {a.repeats}; "
          f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r} {a.tag}", flush=True)
    print(f"{'variant':>16}{'B':>8}{'steps':>7}{'run s':>9}{'env-steps/s':>14}{'compile s':>10}"
          f"{'program GiB':>12}{'peak GiB':>10}", flush=True)
    rows = []
    for item in a.runs.split(","):
        variant, _, B = item.partition("@")
        try:
            r = measure(variant, int(B), a.seconds, a.repeats)
        except Exception as e:  # noqa: BLE001 - an out-of-memory row is a result too
            r = dict(variant=variant, B=int(B), error=f"{type(e).__name__}: {str(e)[:300]}")
            print(f"{variant:>16}{B:>8}  failed: {r['error'][:200]}", flush=True)
        else:
            gib = lambda x: "-" if x is None else f"{x / 2**30:.2f}"  # noqa: E731
            print(f"{variant:>16}{r['B']:>8}{r['steps']:>7}{r['run_s']:>9.2f}{r['env_steps_per_s']:>14,.0f}"
                  f"{r['compile_s']:>10.1f}{gib(r['program_bytes']):>12}{gib(r['peak_bytes']):>10}",
                  flush=True)
        r["tag"] = a.tag
        rows.append(r)
        if a.json:
            with open(a.json, "w") as f:
                json.dump({"device_kind": kind, "platform": dev.platform, "jax": jax.__version__,
                           "xla_flags": os.environ.get("XLA_FLAGS", ""), "seconds": a.seconds,
                           "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
