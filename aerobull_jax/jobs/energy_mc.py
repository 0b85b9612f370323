"""``aerobull energy --posture energy --samples N``: the energy posture's Monte Carlo, with mu
measured on board, its margin chosen on one draw and judged on another (issue 25, part 4).

Each sample is a vehicle and a wall drawn uniformly from ``RANGES`` (the wall's mu, the CoM offset
along x_B, the rotors' time constant, the sensor noise's scale, the wind's turbulence), flown pushing
``tasks.energy_posture.PUSH_N`` with the probe and the lean at each margin asked, and once with the
plate at home and no lean (``probe_rate`` 0), all on the same vehicle, noise and wind (one
``SweepSpec.noise_group`` per sample). Both draws run as chunked, resumable sweeps of the ``energy``
study task (``jobs.sweep``), into ``OUT/margins`` and ``OUT/heldout``.

1. **The margin** is chosen on the first draw (``margin_samples``, seed ``seed``) over ``MARGINS``:
   the largest median saving against the plate at home among the margins under which no sample
   failed that passed without the lean and the lean was taken back in at most ``UNLOAD_MAX`` of the
   samples (``choose``).
2. **The held-out draw** (``samples``, seed ``seed + 1``) flies every margin again: what each buys,
   the chosen one's and the default's (``tasks.energy_posture.MARGIN``) included, on samples the
   choice never saw.

Reported by mu band (``BANDS``), each with its sample size: the power saved against the plate at
home and against the seed's posture (alpha = 90 deg, the statics'), the probe's lower bound against
the wall's mu, the tip's travel along the wall, the lean taken back, failures by cause, and minutes
of pushing per battery (``jobs.energy_study.endurance_min``). A sample fails "because of the lean"
when it fails with it and passes without it.
"""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params

#: the distribution: each factor uniform over its range (mu: rubber to concrete, paint, wood; the CoM
#: error the identification leaves and more; the 5-inch rotor's lag +-10 ms around the 30-40 ms
#: identified; the sensor noise up to the slip watch's documented level; turbulence to 3 m/s)
RANGES = {"mu": (0.2, 0.8), "com_offset_x": (-0.01, 0.01), "motor_tau": (0.02, 0.05), "sensor_noise": (0.0, 1.0),
          "wind_sigma": (0.0, 3.0)}
#: the margins of the sweep that chooses one
MARGINS = (0.5, 0.6, 0.7, 0.8, 0.9)
#: the grid's margin (``aerobull energy --margin``'s default), flown on the held-out draw too
from aerobull_jax.tasks.energy_posture import MARGIN as MARGIN_DEFAULT  # noqa: E402
BANDS = ((0.2, 0.35), (0.35, 0.5), (0.5, 0.65), (0.65, 0.8))
#: mm, the slide the issue allows: the tip's real travel along the wall since it was loaded
TRAVEL_MAX_MM = 2.0
#: the largest share of samples in which the chosen margin's lean may be taken back: the watch
#: acts once the tip has slid 2.5 mm, a near miss that the vehicle survives but that loses the saving
#: and slides the tip (our choice, stated with the result)
UNLOAD_MAX = 0.05


def draws(samples: int, seed: int) -> dict:
    """name -> (samples,) uniform draws of ``RANGES`` (in its order: the same seed, the same draws)."""
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(lo, hi, samples) for k, (lo, hi) in RANGES.items()}


def design(draw: dict, margins, fixed: dict | None = None) -> dict:
    """The sweep's table: for each sample, one row per margin (the probe and the lean) and then one
    row of the plate at home (``probe_rate`` 0), ``len(margins) + 1`` rows in all; ``fixed``: other
    quantities of ``axes.AXES`` at one value for every row (e.g. the motion capture's delay)."""
    from aerobull_jax.tasks import energy_posture as task

    k = len(margins) + 1
    n = len(next(iter(draw.values())))
    table = {name: np.repeat(v, k) for name, v in draw.items()}
    table["probe_rate"] = np.tile([task.PROBE_RATE] * len(margins) + [0.0], n)
    table["margin"] = np.tile([*margins, task.MARGIN], n)
    for name, v in (fixed or {}).items():
        table[name] = np.full(n * k, float(v))
    return table


def paired(table: dict, margins, a90_W: float) -> dict:
    """margin -> per-sample arrays of its flights against the plate at home on the same sample. A
    flight fails where it flipped, went non-finite (``fail_cause``) or lost the wall (``contact_lost``)."""
    k = len(margins) + 1
    col = lambda name, j: np.asarray(table[name])[j::k]  # noqa: E731
    failed = lambda j: (col("fail_cause", j) != 0) | col("contact_lost", j).astype(bool)  # noqa: E731
    base = {"power_W": col("power_W", k - 1), "failed": failed(k - 1), "mu": col("mu", k - 1)}
    out = {}
    for j, m in enumerate(margins):
        pw, lower = col("power_W", j), col("mu_lower", j)
        out[m] = {"mu": base["mu"], "power_W": pw, "power_l0_W": base["power_W"],
                  "saving_vs_l0": 1.0 - pw / base["power_W"], "saving_vs_alpha90": 1.0 - pw / a90_W,
                  "travel_mm": col("travel_mm", j), "slide_mm": col("slide_mm", j), "unloaded": col("lean_unloaded", j).astype(bool),
                  "probe_done": col("probe_done", j).astype(bool), "censored": col("mu_censored", j).astype(bool),
                  "mu_lower": lower, "lower_below_mu": np.isfinite(lower) & (lower < base["mu"]),
                  "fail_cause": col("fail_cause", j), "contact_lost": col("contact_lost", j).astype(bool),
                  "failed": failed(j), "failed_l0": base["failed"], "lean_fail": failed(j) & ~base["failed"]}
    return out


def _q(x, q):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.quantile(x, q)) if x.size else None


def stats(p: dict, a90_W: float) -> dict:
    """One group of samples' figures (``paired``'s arrays), with its counts: ``samples``; the saving's
    and the endurance's statistics are over ``n_saving``, the samples where neither flight failed and
    both powers are finite; the lower bound's over ``probe_done``, the probes that finished."""
    from aerobull_jax.jobs.energy_study import endurance_min
    from aerobull_jax.sim import causes

    n = len(p["mu"])
    ok = ~p["failed"] & ~p["failed_l0"] & np.isfinite(p["power_W"]) & np.isfinite(p["power_l0_W"])
    te = p["travel_mm"]
    return {"samples": n, "n_saving": int(ok.sum()),
            "saving_vs_l0_median": _q(p["saving_vs_l0"][ok], 0.5), "saving_vs_l0_q05": _q(p["saving_vs_l0"][ok], 0.05),
            "saving_vs_l0_q95": _q(p["saving_vs_l0"][ok], 0.95),
            "saving_vs_alpha90_median": _q(p["saving_vs_alpha90"][ok], 0.5),
            "probe_done": int(p["probe_done"].sum()), "lower_below_mu": int(p["lower_below_mu"].sum()),
            "censored": int(p["censored"].sum()),
            "travel_within_max": int(np.sum(te <= TRAVEL_MAX_MM)), "travel_median_mm": _q(te, 0.5),
            "travel_q99_mm": _q(te, 0.99), "travel_max_mm": _q(te, 1.0),
            # the tip's path while its friction is within 5% of the cone's limit (sim.SLIDE_NOTE), beside the
            # travel: a path, not a displacement (it can exceed the travel), so only a rough split of the
            # travel into the slip and the creep inside the cone
            "slide_median_mm": _q(p["slide_mm"], 0.5), "slide_q99_mm": _q(p["slide_mm"], 0.99),
            "lean_unloaded": int(p["unloaded"].sum()), "lean_failures": int(p["lean_fail"].sum()),
            "failures_with_lean": int(p["failed"].sum()), "failures_l0": int(p["failed_l0"].sum()),
            "contact_lost_with_lean": int(p["contact_lost"].sum()),
            "failures_with_lean_by_cause": {c: int(np.sum(p["fail_cause"] == i)) for i, c in enumerate(causes.CAUSES)
                                            if i and np.any(p["fail_cause"] == i)},
            "endurance_min_median": _q(endurance_min(p["power_W"][ok]), 0.5) if ok.any() else None,
            "endurance_l0_min_median": _q(endurance_min(p["power_l0_W"][ok]), 0.5) if ok.any() else None,
            "endurance_alpha90_min": endurance_min(a90_W)}


def by_band(p: dict, a90_W: float) -> list:
    """``stats`` in each mu band of ``BANDS`` (the last one closed), then over all samples."""
    rows = []
    for lo, hi in BANDS:
        sel = (p["mu"] >= lo) & ((p["mu"] < hi) | ((hi == BANDS[-1][1]) & (p["mu"] <= hi)))
        rows.append({"band": [lo, hi], **stats({k: v[sel] for k, v in p.items()}, a90_W)})
    rows.append({"band": "all", **stats(p, a90_W)})
    return rows


def choose(per_margin: dict) -> tuple:
    """(margin, whether it meets the rule): the largest median saving among the margins with no
    failure the lean caused and the lean taken back in at most ``UNLOAD_MAX`` of the samples; where
    none does, the smallest margin, and False."""
    safe = {m: s for m, s in per_margin.items() if s["lean_failures"] == 0 and s["saving_vs_l0_median"] is not None
            and s["lean_unloaded"] <= UNLOAD_MAX * s["samples"]}
    if not safe:
        return min(per_margin), False
    return max(safe, key=lambda m: (safe[m]["saving_vs_l0_median"], -m)), True


def check(samples: int, margin_samples: int, margins, seed: int, default_margin: float = MARGIN_DEFAULT):
    """The study's inputs (one-line ``ValueError``)."""
    checks.count("--samples", samples)
    checks.count("--margin-samples", margin_samples)
    checks.seed(seed)
    checks.seed(seed + 1, "--seed + 1 (the held-out draw's)")
    if not margins:
        raise ValueError("--margins needs at least one margin")
    for m, name in [(m, "--margins: each") for m in margins] + [(default_margin, "--margin, with the Monte Carlo,")]:
        if not (0.05 <= m <= 1.0 and abs(100 * m - round(100 * m)) < 1e-6):
            raise ValueError(f"{name} must be in [0.05, 1] in steps of 0.01 (the share of the probe's lower bound of "
                             f"mu N the lean loads), got {m:g}")
    if len({round(100 * m) for m in margins}) != len(margins):
        raise ValueError("--margins: each margin once")
    checks.samples(margin_samples * (len(margins) + 1), "--margin-samples times the margins")
    checks.samples(samples * (len(margins) + 2))


def specs(samples: int, margin_samples: int, margins, seed: int, fixed: dict | None = None,
          default_margin: float = MARGIN_DEFAULT) -> dict:
    """{"margins", "heldout"}: (margins flown, ``SweepSpec``) of each draw; the held-out draw flies
    every margin and ``default_margin`` (the grid's)."""
    from aerobull_jax import sweeps

    held = tuple(sorted({round(float(m), 2) for m in (*margins, default_margin)}))
    out = {}
    for name, n, s, ms in (("margins", margin_samples, seed, tuple(round(float(m), 2) for m in margins)),
                           ("heldout", samples, seed + 1, held)):
        out[name] = (ms, sweeps.SweepSpec(table=design(draws(n, s), ms, fixed), seed=s, noise_group=len(ms) + 1))
    return out


def check_resume(store: str, plan: dict, params: Params = Params(), chunk: int | None = None):
    """``StaleChunks`` (one line) if either draw's folder in ``store`` holds another study's chunks:
    checked before the walls and pushes fly, nothing compiled."""
    from aerobull_jax import sweeps, tasks

    for name, (_, spec) in plan.items():
        if sweeps.finished_chunks(os.path.join(store, name)):
            sweeps.Sweep(spec, params, chunk=chunk, task=tasks.study_task("energy")).check_resume(
                os.path.join(store, name))


def run(out: str, samples: int = 4096, margin_samples: int = 512, margins=MARGINS, seed: int = 0,
        params: Params = Params(), resume: bool = False, progress=None, store: str | None = None,
        chunk: int | None = None, fixed: dict | None = None, default_margin: float = MARGIN_DEFAULT) -> dict:
    """Both draws; writes ``OUT/margins`` and ``OUT/heldout`` (each a sweep's folder) and energy_mc.png;
    returns the study's record (the caller's summary takes it). ``store``: where the chunks are kept
    (default ``out``); ``fixed``: quantities held at one value in every flight (``design``);
    ``default_margin``: the grid's, flown on the held-out draw beside the sweep's."""
    from aerobull_jax import plots, posture
    from aerobull_jax.jobs import sweep as sweep_job
    from aerobull_jax.tasks import energy_posture as task

    check(samples, margin_samples, margins, seed, default_margin)
    store = out if store is None else store
    a90 = float(posture.postures(params, task.PUSH_N)["alpha_90"].power)
    plan = specs(samples, margin_samples, margins, seed, fixed, default_margin)
    files, flown = [], {}
    for name, (ms, spec) in plan.items():
        common.log(f"{name}: {spec.n // (len(ms) + 1)} samples x {len(ms) + 1} flights (margins "
                   f"{', '.join(f'{m:g}' for m in ms)} and the plate at home)")
        summ = sweep_job.run(os.path.join(out, name), spec, params, chunk=chunk, resume=resume, progress=progress,
                             task="energy", store=os.path.join(store, name))
        files.extend(f"{name}/{f}" for f in (*summ["files"], "summary.json"))
        with np.load(os.path.join(out, name, "sweep.npz")) as z:
            flown[name] = (paired({k: z[k] for k in z.files}, ms, a90), summ)
    cal, held = flown["margins"][0], flown["heldout"][0]
    per_margin = {m: stats(p, a90) for m, p in cal.items()}
    chosen, met = choose(per_margin)
    if not met:
        common.log(f"note: no margin met the rule (no failure the lean caused, the lean taken back in at most "
                   f"{100 * UNLOAD_MAX:g}%): the smallest, {chosen:g}, is reported")
    record = {"ranges": {k: list(v) for k, v in RANGES.items()}, "fixed": dict(fixed or {}), "push_N": task.PUSH_N,
              "margins": list(plan["margins"][0]), "margin_samples": margin_samples, "seed": seed,
              "power_alpha90_statics_W": a90, "travel_max_mm": TRAVEL_MAX_MM, "unload_max": UNLOAD_MAX,
              "choice": f"the largest median saving against l = 0 with no failure the lean caused and the lean "
                        f"taken back in at most {100 * UNLOAD_MAX:g}% of the samples, on the margin draw",
              "margin_sweep": [{"margin": m, **s} for m, s in per_margin.items()], "margin_chosen": chosen,
              "choice_met": met, "default_margin": round(float(default_margin), 2),
              "samples": samples, "heldout_seed": seed + 1, "heldout_margins": list(plan["heldout"][0]),
              "heldout": {f"{m:g}": by_band(p, a90) for m, p in held.items()},
              "runs": {name: _run_record(summ) for name, (_, summ) in flown.items()}}
    files.insert(0, os.path.basename(plots.energy_mc(out, record, held[chosen])))
    record["files"] = files
    return record


def _run_record(s: dict) -> dict:
    return {k: s.get(k) for k in ("count", "compile_s", "run_s", "env_steps_per_s", "platform", "devices", "chunk",
                                  "resumed_chunks", "program", "fingerprint")}
