"""``aerobull identify``: estimate the vehicle's physical parameters from a recorded trace."""

from __future__ import annotations

import os

from aerobull_jax.jobs import common


def check(trace_path: str, names):
    """(trace, meta, names) of a trace that identify can read; ``ValueError`` otherwise."""
    from aerobull_jax import identify

    from aerobull_jax.identify.replay import expected_samples, params_of

    names = identify.check_names(names)
    trace, meta = identify.load_trace(trace_path)
    from aerobull_jax.jobs import checks

    try:
        n = expected_samples(meta)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{trace_path}: its meta's config does not make a run (a schedule of the wrong shape)") from None
    checks.duration(n / meta["sample_hz"], f"{trace_path}: its meta's run")
    if len(trace["t"]) != n:
        raise ValueError(f"{trace_path}: its meta ({meta['sample_hz']:g} Hz over the run) makes {n} samples, but "
                         f"it holds {len(trace['t'])} (a trimmed trace, or a meta that is not its own)")
    if "ctrl_mean" in trace and identify.REPLAYS[meta["task"]].windows:
        from aerobull_jax import model as model_mod

        # the model the windows replay, compiled by MuJoCo alone (no JAX program is built before the checks pass)
        nu = model_mod.build_spec(params_of(meta), wall_contacts=False).compile().nu
        if trace["ctrl_mean"].shape[1] != nu:
            raise ValueError(f"{trace_path}: its ctrl_mean holds {trace['ctrl_mean'].shape[1]} controls a sample, the "
                             f"model's actuators are {nu}")
    if params_of(meta).is_ideal and set(names) <= {"motor_tau"}:
        raise ValueError("nothing is left to estimate: the trace was flown by the ideal vehicle, whose rotors "
                         "have no lag (motor_tau); give --params with other parameters")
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
               "compiling the closed loop's forward-mode Jacobian" + (" and its open-loop windows'" if
               identify.REPLAYS[meta["task"]].windows else "") + " (1-2 min on a CPU)...")
    unmodelled = {k: v for k, v in (meta.get("env") or {}).items() if k in ("wind_sigma", "wind_x") and v}
    if unmodelled:
        common.log("note: the trace was flown with " + ", ".join(f"{k} = {v:g}" for k, v in unmodelled.items())
                   + "; the re-run flies in still air (with the flight's sensor delays), so its estimates absorb them")
    if "stack" not in meta:
        common.log("note: the trace's meta names no flight stack (traces before issue 24 flew the seed's single-rate "
                   "stack): it is replayed on the default, the two-rate stack with eq. (5)'s seed law")
    if meta.get("ideal") and "motor_tau" in names:
        common.log("note: motor_tau is left out: the trace was flown by the ideal vehicle, whose rotors have no lag")
    idf = identify.Identifier(meta, names)
    res = idf.identify(trace)
    fig = plots.identify_fit(out, res)
    summary = dict(res.summary(), trace=trace_path, task=meta["task"], engine=meta.get("engine"),
                   files=[os.path.basename(fig)], job_s=time.perf_counter() - t0)
    common.write_summary(out, summary)
    return common.jsonable(summary)
