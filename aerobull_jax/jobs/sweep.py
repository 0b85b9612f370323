"""``aerobull sweep``: Monte Carlo and grid sweeps of Task 1, vmapped, chunked, resumable."""

from __future__ import annotations

import os
import time

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params


def make_spec(ranges: dict, samples: int = 64, grid: dict | None = None, seed: int = 0,
              duration: float | None = None):
    """A checked ``SweepSpec`` (``ValueError`` with one line on bad input)."""
    from aerobull_jax import sweeps

    checks.count("--samples", samples)
    checks.seed(seed)
    checks.scored_duration(duration)
    if "mu" in ranges:
        for x in ranges["mu"]:
            checks.mu(x)
    return sweeps.SweepSpec(ranges=ranges, samples=samples, grid=dict(grid or {}), seed=seed,
                            duration=duration)


def run(out: str, spec, params: Params = Params(), chunk: int | None = None, resume: bool = False,
        progress=None, on_start=None, ideal: bool = False, sensitivities: bool = False) -> dict:
    """Run a sweep and write sweep.npz, sweep.csv, three figures and summary.json to ``out``.

    ``sensitivities`` adds the forward-mode derivatives of l*, l at 89 deg and the
    over-displacement by friction and the CoM offsets to every sample
    (``sweeps.sens_columns``), and a fourth figure of them against mu.

    Every finished chunk is kept in ``out/chunks`` (atomically); ``resume=True``
    keeps those of this very sweep and refuses chunks of another
    (``sweeps.StaleChunks``). ``on_start(sweep)`` is called once the batch is
    built, before the compile. Returns the summary, with ``compile_s``,
    ``run_s`` and ``write_s``.
    """
    from aerobull_jax import plots, sweeps

    params = params.ideal() if ideal else params
    if chunk is not None:
        checks.count("--chunk", chunk)
    common.prepare_out(out)
    sw = sweeps.Sweep(spec, params, chunk=chunk, ideal=ideal, sensitivities=sensitivities)
    if resume:
        sw.check_resume(out)  # StaleChunks before anything is compiled or printed
    if on_start is not None:
        on_start(sw)
    res = sw.run(out, resume=resume, progress=progress)
    t0 = time.perf_counter()
    sweeps.write_table(os.path.join(out, "sweep.npz"), os.path.join(out, "sweep.csv"), res.table)
    files = ["sweep.npz", "sweep.csv",
             os.path.basename(plots.sweep_lstar_vs_mu(out, res.table, params.l_ideal)),
             os.path.basename(plots.sweep_flip_map(out, res.table)),
             os.path.basename(plots.sweep_lstar_hist(out, res.table, params.l_ideal))]
    if sensitivities:
        files.append(os.path.basename(plots.sweep_sensitivities(out, res.table)))
    write_s = time.perf_counter() - t0
    summary = dict(res.summary, ranges={k: list(v) for k, v in spec.ranges.items()}, grid=spec.grid,
                   files=files, write_s=write_s, chunk_asked=sw.chunk_asked, ideal=ideal,
                   sensitivities=sweeps.sens_columns() if sensitivities else [])
    common.write_summary(out, summary)
    return common.jsonable(summary)
