"""Benchmark: batched MJX against MuJoCo C + NumPy on this CPU, side by side in one run.

MJX: Task 1 (the full cascade, eq. (5) and the arm's PD) vmapped over B
environments, sharded over one JAX CPU device per core, in chunks of 64 per
device, as ``aerobull sweep`` does (``--cpu-devices 1`` for one device). The peer:
the same controllers in NumPy (experiments/c_reference.py), stepping
``mujoco.mj_step``, one process per CPU core (multiprocessing). Both simulate the
same seconds of Task 1 (approach, press, contact). Medians of --repeats; ratios
in the last column. Also prints compile time and peak memory.

    python experiments/bench_cpu.py [--batches 1,16,64,256,1024] [--seconds 6]
"""

import argparse
import multiprocessing as mp
import os
import resource
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _c_worker(args):
    import c_reference

    seconds, n_runs = args
    steps = 0
    t0 = time.perf_counter()
    for i in range(n_runs):
        steps += c_reference.run(mu=0.3 + 0.6 * i / max(n_runs, 1), seconds=seconds)["steps"]
    return steps, time.perf_counter() - t0


def c_reference_throughput(seconds, procs, runs_per_proc):
    # One BLAS thread per process: the peer gets one core each, not threads that fight.
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[k] = "1"
    ctx = mp.get_context("spawn")
    try:
        return _pool_run(ctx, seconds, procs, runs_per_proc)
    finally:
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.pop(k, None)


def _pool_run(ctx, seconds, procs, runs_per_proc):
    with ctx.Pool(procs) as pool:
        pool.map(_c_worker, [(0.2, 1)] * procs)  # warm-up: imports and the first model build
        t0 = time.perf_counter()
        res = pool.map(_c_worker, [(seconds, runs_per_proc)] * procs)
        wall = time.perf_counter() - t0
    return sum(s for s, _ in res) / wall


#: "Everything on": the realistic vehicle (rotor lag, servo and plate limits, the observer's
#: gate) with sensor noise at its level, a 20 ms motion-capture delay and 4 m/s of turbulence
#: (a drag of about 0.5 N std, aero.force_std).
REALISTIC = {"sensor_noise": (1.0, 1.0), "delay": (20.0, 20.0), "wind_sigma": (4.0, 4.0)}


def mjx_throughput(B, seconds, chunk, realistic=False):
    import jax

    from aerobull_jax import sweeps
    from aerobull_jax.params import Params

    ranges = {"mu": (0.3, 0.9), **(REALISTIC if realistic else {})}
    spec = sweeps.SweepSpec(ranges=ranges, samples=B, duration=seconds)
    n_dev = len(sweeps.auto_devices(B, jax.devices()))  # as the sweep picks them
    # the peer's stack, the seed's single rate (c_reference.IDEAL), for the realistic column too
    sw = sweeps.Sweep(spec, Params(attitude_hz=100), chunk=min(chunk * n_dev, B), ideal=not realistic)
    r = sw.run()
    return r.summary["env_steps_per_s"], sw.compile_s, sw.chunk, len(sw.devices)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", default="1,16,64,256,1024")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--chunk", type=int, default=64, help="MJX samples per chunk and CPU device")
    ap.add_argument("--cpu-devices", type=int, default=None,
                    help="JAX CPU devices for MJX (default: one per core, as `aerobull sweep` does)")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    from aerobull_jax import devices

    n_dev = devices.expose_cpu_cores(a.cpu_devices)  # before JAX starts
    devices.fast_cpu_compile()  # as the CLI does
    procs = devices.cpu_cores()
    c = [c_reference_throughput(a.seconds, procs, 4) for _ in range(a.repeats)]
    c_med = statistics.median(c)
    print(f"CPU: {procs} cores; {a.seconds:g} s of Task 1 per environment; median of {a.repeats}; "
          f"{n_dev} JAX CPU devices; a sweep shards over those that get >= 32 samples each")
    print(f"MuJoCo C + NumPy, {procs} processes: {c_med:,.0f} steps/s "
          f"(runs: {', '.join(f'{x:,.0f}' for x in c)})")
    print("MJX ideal: the idealized vehicle, the peer's closed loop. MJX realistic: everything on (rotor "
          "lag, actuator limits, the observer's gate, sensor noise, a 20 ms delay, 4 m/s of wind); the two "
          "alternate, median of each")
    print(f"{'B':>6}{'devices':>8}{'chunk':>7}{'MJX ideal':>12}{'ratio to C':>12}{'MJX realistic':>15}"
          f"{'realistic/ideal':>17}{'compile s':>11}")
    for B in (int(x) for x in a.batches.split(",")):
        ideal, real = [], []
        for _ in range(a.repeats):  # alternate, so that a slow spell of the machine hits both
            ideal.append(mjx_throughput(B, a.seconds, a.chunk))
            real.append(mjx_throughput(B, a.seconds, a.chunk, realistic=True))
        ti, tr = (statistics.median(r[0] for r in runs) for runs in (ideal, real))
        print(f"{B:>6}{ideal[0][3]:>8}{ideal[0][2]:>7}{ti:>12,.0f}{ti / c_med:>12.2f}{tr:>15,.0f}{tr / ti:>17.2f}"
              f"{real[0][1]:>11.1f}", flush=True)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory of the MJX process: {peak:,.0f} MiB")


if __name__ == "__main__":
    main()
