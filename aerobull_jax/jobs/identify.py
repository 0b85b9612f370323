"""``aerobull identify``: estimate the vehicle's physical parameters from a recorded trace."""

from __future__ import annotations

import os

from aerobull_jax.jobs import common


def check(trace_path: str, names):
    """(trace, meta, names) of a trace that identify can read; ``ValueError`` otherwise."""
    from aerobull_jax import identify

    names = identify.check_names(names)
    trace, meta = identify.load_trace(trace_path)
    return trace, meta, names


def run(trace_path: str, out: str = "figures/identify", names=None, loaded=None) -> dict:
    """Identify ``names`` (default: every ``identify.UNKNOWNS``) from the trace; write
    identify_fit.png (the measured and the refitted trace) and summary.json."""
    import time

    from aerobull_jax import identify, plots

    t0 = time.perf_counter()
    names = identify.DEFAULT_UNKNOWNS if names is None else tuple(names)
    trace, meta, names = loaded if loaded is not None else check(trace_path, names)
    common.prepare_out(out)
    common.log(f"identifying {', '.join(names)} from {trace_path} ({meta['task']}, {len(trace['t'])} samples); "
               "compiling the closed loop's forward-mode Jacobian (about 1 min on a CPU)...")
    unmodelled = {k: v for k, v in (meta.get("env") or {}).items() if k in ("delay", "gust_sigma", "wind_x") and v}
    if unmodelled:
        common.log("note: the trace was flown with " + ", ".join(f"{k} = {v:g}" for k, v in unmodelled.items())
                   + "; the re-run has exact sensing in still air, so its estimates absorb them")
    idf = identify.Identifier(meta, names)
    res = idf.identify(trace)
    fig = plots.identify_fit(out, res)
    summary = dict(res.summary(), trace=trace_path, task=meta["task"], engine=meta.get("engine"),
                   files=[os.path.basename(fig)], job_s=time.perf_counter() - t0)
    common.write_summary(out, summary)
    return common.jsonable(summary)
