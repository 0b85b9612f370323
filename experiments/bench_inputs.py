"""Benchmark: a sweep's inputs for N samples by array arithmetic, on this CPU.

Prepares the inputs of a chunk of --samples samples that vary mu, com_offset_x,
plate_mass_error, motor_tau (model fields: ``model_fields.batched_model``) and
sensor_noise (an input of the environment), exactly as ``sweeps.Sweep.inputs`` does
for its compiled program: the batched model, the policy parameters and environments
(``axes`` rows on a broadcast nominal, each sample's PRNG key folded from the seed),
and the start states; timed to ``jax.block_until_ready``. A first call at the same n
compiles (``compile_s``: that call's time); the second is ``prepare_s``, and
``model_s`` is its model part alone. Before printing, 64 samples are checked against
per-sample MjSpec compiles + ``mjx.put_model`` over every field of FIELDS
(``max_rel_err``), and the old path (one MjSpec compile a sample, its fields stacked) is
timed on a 512-sample subset, to stderr.

Prints one JSON line:
    {"samples", "prepare_s", "model_s", "compile_s", "checked", "max_rel_err", "fields"}

    python experiments/bench_inputs.py [--samples 65536] [--seed 0]
"""

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import model, model_fields, sweeps
from aerobull_jax._mjx import mjx
from aerobull_jax.params import Params

#: the varied quantities and their uniform ranges (SI units, friction unitless)
RANGES = {"mu": (0.2, 1.2), "com_offset_x": (-0.03, 0.03), "plate_mass_error": (-0.2, 0.2),
          "motor_tau": (0.01, 0.08), "sensor_noise": (0.0, 2.0)}
CHECKED = 64
OLD_SUBSET = 512


def sweep_of(n: int, seed: int):
    return sweeps.Sweep(sweeps.SweepSpec(ranges=RANGES, samples=n, seed=seed, duration=6.0), chunk=n,
                        devices=jax.devices()[:1])


def prepare(sw, idx):
    """The compiled program's arguments for the samples idx (``Sweep.inputs``), on the device."""
    return jax.block_until_ready(sw.inputs(idx))


def model_only(sw, idx):
    return jax.block_until_ready(model_fields.batched_model(sw.base, sw.params, {
        k: sw.samples[k][idx] for k in ("mu", "com_offset_x", "plate_mass_error", "motor_tau")}, len(idx)))


def check(mx, params, draw: dict, idx) -> float:
    """The largest relative error of FIELDS over the samples idx, against their compiles."""
    worst = 0.0
    for i in idx:
        kw = {k: float(draw[k][i]) for k in draw if k in model_fields.QUANTITIES}
        ref = mjx.put_model(model.build_spec(params, model.Variant(**kw)).compile())
        for f in model_fields.FIELDS:
            want = np.asarray(model_fields.get_field(ref, f), np.float64)
            got = np.asarray(model_fields.get_field(mx, f)[i], np.float64)
            err = np.abs(got - want) / np.maximum(np.abs(want), 1e-12)
            worst = max(worst, float(err.max(initial=0.0)))
    return worst


def old_path(params, draw: dict) -> float:
    """Seconds of the old path for the first OLD_SUBSET samples: one MjSpec compile a sample, its
    fields stacked (what ``sweeps.batch_models`` did before ``model_fields``)."""
    n = min(OLD_SUBSET, len(draw["mu"]))
    t0 = time.perf_counter()
    cols = {f: [] for f in model_fields.FIELDS}
    for i in range(n):
        v = model.Variant(mu=float(draw["mu"][i]), com_offset_x=float(draw["com_offset_x"][i]),
                          plate_mass_error=float(draw["plate_mass_error"][i]), motor_tau=float(draw["motor_tau"][i]))
        m = model.build_spec(params, v).compile()
        for f in cols:
            cols[f].append(np.asarray(model_fields.get_field(m, f)))
    jax.block_until_ready({f: jp.asarray(np.stack(c)) for f, c in cols.items()})
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=65536)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.samples < CHECKED:
        ap.error(f"--samples must be >= {CHECKED}")
    params = Params()
    sw = sweep_of(args.samples, args.seed)
    idx = np.arange(args.samples)
    t0 = time.perf_counter()
    prepare(sw, idx)  # compiles model_fields' program at this n
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    mx = prepare(sw, idx)[0]
    prepare_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    model_only(sw, idx)
    model_s = time.perf_counter() - t0
    draw = {k: sw.samples[k] for k in RANGES}

    checked = np.linspace(0, args.samples - 1, CHECKED).round().astype(int)
    max_rel_err = check(mx, params, draw, checked)
    old_s = old_path(params, draw)
    n_old = min(OLD_SUBSET, args.samples)
    print(f"old path (one MjSpec compile a sample): {old_s:.2f} s for {n_old} samples, "
          f"{old_s / n_old * 1e3:.2f} ms a sample, {old_s / n_old * args.samples:.0f} s for {args.samples}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", file=sys.stderr)
    print(json.dumps({"samples": args.samples, "prepare_s": round(prepare_s, 3), "model_s": round(model_s, 3),
                      "compile_s": round(compile_s, 2),
                      "checked": CHECKED, "max_rel_err": float(f"{max_rel_err:.3g}"),
                      "fields": list(model_fields.FIELDS)}))


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    main()
