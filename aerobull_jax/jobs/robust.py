"""``aerobull robust``: how the realistic vehicle's self-displacement fails, and which factor matters.

A Monte Carlo over wall friction, the base CoM offset, the rotors' time constant,
the sensor noise, the measurement delay and gusts (``RANGES``), run as a chunked,
resumable sweep (``jobs.sweep``). Beyond the sweep's files it writes flip and
slide maps over friction x CoM offset, and each factor's first-order share of the
variance of l* and of the flips: ``Var(E[y | x_i]) / Var(y)``, estimated from
``BINS`` equal bins of x_i (a factor that does nothing reads near 1/BINS of
sampling noise). The factor with the largest share is the one that matters most.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from aerobull_jax.jobs import common
from aerobull_jax.params import Params

#: The distribution of the study: each factor uniform over its range.
RANGES = {"mu": (0.15, 0.9), "com_offset_x": (-0.01, 0.01), "motor_tau": (0.01, 0.08),
          "sensor_noise": (0.0, 3.0), "delay": (0.0, 3.0), "gust_sigma": (0.0, 1.5)}
BINS = 8
#: the fewest samples whose variance shares are reported (8 per bin of 8 bins); below it the
#: study says there are too few instead of naming a factor
MIN_SHARE_SAMPLES = 64


def first_order(x, y, bins=BINS) -> float:
    """Var(E[y | x]) / Var(y), with E[y | x] the mean of y in each of ``bins`` equal bins of x."""
    ok = np.isfinite(y)
    x, y = np.asarray(x)[ok], np.asarray(y, dtype=float)[ok]
    if len(y) < 2 * bins or np.var(y) == 0:
        return 0.0
    edges = np.linspace(x.min(), x.max() + 1e-12, bins + 1)
    which = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    means = np.array([y[which == b].mean() if np.any(which == b) else y.mean() for b in range(bins)])
    counts = np.array([np.sum(which == b) for b in range(bins)])
    return float(np.sum(counts * (means - y.mean()) ** 2) / len(y) / np.var(y))


def run(out: str = "figures/robust", samples: int = 4096, seed: int = 0, params: Params = Params(),
        resume: bool = False, progress=None, ranges: dict | None = None, store: str | None = None) -> dict:
    """Run the study and write its sweep files, robust_flip_map.png, robust_slide_map.png,
    robust_factors.png and summary.json (with ``factor_effects`` and ``most_important``); the
    finished chunks go to ``store``/chunks (default ``out``: see ``jobs.sweep.run``)."""
    from aerobull_jax import plots
    from aerobull_jax.jobs import sweep as sweep_job

    ranges = dict(RANGES if ranges is None else ranges)
    spec = sweep_job.make_spec(ranges, samples, None, seed, None)
    s = sweep_job.run(out, spec, params, resume=resume, progress=progress, store=store)
    with np.load(os.path.join(out, "sweep.npz")) as z:
        table = {k: z[k] for k in z.files}
    effects = {k: {"l_star": first_order(table[k], np.where(table["flipped"], np.nan, table["l_star_m"])),
                   "flipped": first_order(table[k], table["flipped"].astype(float)),
                   "slide": first_order(table[k], table["slide_mm"])} for k in ranges}
    n = len(table["flipped"])
    if n >= MIN_SHARE_SAMPLES:
        most = max(effects, key=lambda k: effects[k]["flipped"] + effects[k]["l_star"])
    else:  # shares of a handful of samples are noise (or 0 by construction): no winner is named
        most = None
    spread = {}
    for k in ranges:  # l* quartiles in the lowest and the highest quarter of each factor
        lo, hi = np.quantile(table[k], [0.25, 0.75])
        ok = ~table["flipped"] & np.isfinite(table["l_star_m"])
        with warnings.catch_warnings():  # an empty quarter of a tiny study is NaN (null), not a warning
            warnings.simplefilter("ignore", RuntimeWarning)
            spread[k] = {"l_star_low_quarter_m": float(np.median(table["l_star_m"][ok & (table[k] <= lo)])),
                         "l_star_high_quarter_m": float(np.median(table["l_star_m"][ok & (table[k] >= hi)])),
                         "flip_low_quarter": float(np.mean(table["flipped"][table[k] <= lo])),
                         "flip_high_quarter": float(np.mean(table["flipped"][table[k] >= hi]))}
    files = list(s["files"]) + [
        os.path.basename(plots.factor_map(out, table, "mu", "com_offset_x", "flipped", "robust_flip_map.png",
                                          "flip probability")),
        os.path.basename(plots.factor_map(out, table, "mu", "com_offset_x", "slide_mm", "robust_slide_map.png",
                                          "mean tip slide [mm]")),
        os.path.basename(plots.factor_spread(out, effects))]
    summary = dict(s, study_ranges={k: list(v) for k, v in ranges.items()}, factor_effects=effects,
                   most_important=most, spread_by_factor=spread, files=files,
                   shares_sample_size=n, shares_min_samples=MIN_SHARE_SAMPLES)
    summary = common.jsonable(summary)
    common.write_summary(out, summary)
    return summary
