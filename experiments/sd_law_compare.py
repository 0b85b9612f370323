"""Eq. (5)'s two laws on the same robustness samples: the seed's (``figures/robust``) and the
guarded one (``figures/robust_guarded``, ``aerobull robust --sd-law guarded``: the same design,
seed and noise). Prints a markdown table and writes ``experiments/results/sd_law_compare.md``
and ``figures/robust_guarded/compare.json``.

Strong wind (issue 24's acceptance): a drag of at least ``STRONG_N`` std along x_B, so a
turbulence of at least ``aero.sigma_for_force(Params(), STRONG_N)`` m/s. Each strong-wind
sample of the guarded law is flown again in calm air (the same factors, wind_sigma 0: a sweep
of its own, ``calm_twins``), and a survivor's final l is set against that calm-air l*.

The study's rows are not independent draws: Saltelli's design runs the D + 2 rows of one base
sample on one noise and wind sequence (common random numbers for the Sobol' estimators), and a
strong-wind base sample gives most of its rows to the strong-wind set. So the median gap gets a
bootstrap interval over those groups (resampled whole), and the strong-wind samples are flown
again on noise and wind sequences of their own (``independent``: each sample the key of its
index in the set, the calm twins' keys), with an ordinary bootstrap interval.

    python experiments/sd_law_compare.py [SEED_DIR] [GUARDED_DIR]
"""

import json
import os
import sys

import numpy as np

from aerobull_jax import aero, sweeps
from aerobull_jax.jobs import robust
from aerobull_jax.params import Params
from aerobull_jax.sim import causes

STRONG_N = 0.9  # N, the drag's std of a strong wind
HERE = os.path.dirname(os.path.abspath(__file__))


def load(d):
    with np.load(os.path.join(d, "sweep.npz")) as z:
        return {k: z[k] for k in z.files}


#: bootstrap resamples of the median gap's intervals
RESAMPLES = 2000


def twins(t, rows, params: Params):
    """The samples ``rows`` of table ``t`` flown again, each on the key of its place in ``rows``:
    in calm air and in their own wind. {"calm"|"wind": {l_star_m, l_end_zone2_m}}, NaN where flipped."""
    table = {k: np.asarray(t[k][rows], dtype=float) for k in robust.RANGES}
    sw = sweeps.Sweep(sweeps.SweepSpec(table={**table, "wind_sigma": np.zeros(len(rows))}, seed=0), params)
    out = {}
    for name, s in (("calm", sw), ("wind", sw.like(sweeps.SweepSpec(table=table, seed=0)))):
        r = s.run().table
        out[name] = {k: np.where(r["flipped"], np.nan, r[k]) for k in ("l_star_m", "l_end_zone2_m")}
    return out


def median_ci(gap, groups=None, seed=0):
    """The median of the finite ``gap`` and its bootstrap 95% interval: the samples resampled, or
    whole ``groups`` of them (samples that share a noise sequence)."""
    ok = np.isfinite(gap)
    gap = gap[ok]
    rng = np.random.default_rng(seed)
    if groups is None:
        meds = np.median(rng.choice(gap, (RESAMPLES, len(gap))), axis=1)
    else:
        groups = groups[ok]
        ids = np.unique(groups)
        members = [gap[groups == g] for g in ids]
        meds = np.array([np.median(np.concatenate([members[j] for j in rng.integers(0, len(ids), len(ids))]))
                         for _ in range(RESAMPLES)])
    return float(np.median(gap)), [float(np.percentile(meds, 2.5)), float(np.percentile(meds, 97.5))]


def stats(t, l_max, strong_sigma):
    n = len(t["flipped"])
    ok = ~t["flipped"] & ~t["nonfinite"]
    strong = t["wind_sigma"] >= strong_sigma
    at_end = t["l_end_zone2_m"] >= l_max - causes.STROKE_END_M
    code, phase = t["fail_cause"], t["fail_phase"]
    sv = ok & strong
    return {"samples": int(n), "flip": float(np.mean(t["flipped"])),
            "before_sd": float(np.mean((code > 0) & (phase >= 0) & (phase < 2))),
            **{f"cause_{c}": float(np.mean(code == k)) for k, c in enumerate(causes.CAUSES) if k},
            "strong_samples": int(strong.sum()), "strong_flip": float(np.mean(t["flipped"][strong])),
            "strong_survivors": int(sv.sum()),
            "strong_survivors_at_stroke_end": float(np.mean(at_end[sv])) if sv.any() else None,
            "strong_median_l_end_m": float(np.nanmedian(t["l_end_zone2_m"][sv])) if sv.any() else None}, sv


def _flip_indices(d):
    with open(os.path.join(d, "summary.json")) as fh:
        return (json.load(fh).get("sobol") or {}).get("flipped")


def main(a="figures/robust", b="figures/robust_guarded"):
    ta, tb = load(a), load(b)
    for k in robust.RANGES:
        if k not in ta or k not in tb or not np.array_equal(ta[k], tb[k]):
            raise SystemExit(f"the two studies' samples differ in {k}: run both with the same --samples and --seed")
    params = Params()
    strong_sigma = aero.sigma_for_force(params, STRONG_N)
    (sa, _), (sb, sv) = stats(ta, params.l_max, strong_sigma), stats(tb, params.l_max, strong_sigma)
    strong = np.flatnonzero(tb["wind_sigma"] >= strong_sigma)
    tw = twins(tb, strong, params.replace(sd_law="guarded"))
    keep = sv[strong]  # the study's strong-wind survivors
    rows = strong[keep]
    calm, calm_end = tw["calm"]["l_star_m"][keep], tw["calm"]["l_end_zone2_m"][keep]
    med = lambda x: float(np.nanmedian(x)) if np.isfinite(x).any() else None  # noqa: E731
    gap = tb["l_end_zone2_m"][rows] - calm  # the acceptance's: final l against the calm-air l*
    sb["strong_calm_twins"] = int(np.isfinite(gap).sum())
    sb["strong_median_l_end_minus_calm_l_star_m"] = med(gap)
    n_group = len(robust.RANGES) + 2  # the rows of one base sample (Saltelli, jobs.robust)
    sb["strong_base_samples"] = int(len(np.unique(rows[np.isfinite(gap)] // n_group)))
    sb["strong_gap_ci95_by_base_sample_m"] = median_ci(gap, rows // n_group)[1]
    # the same samples on noise and wind sequences of their own, against the same calm twins
    gap_i = tw["wind"]["l_end_zone2_m"] - tw["calm"]["l_star_m"]
    sb["independent_strong_samples"] = int(len(strong))
    sb["independent_strong_flip"] = float(np.mean(np.isnan(tw["wind"]["l_end_zone2_m"])))
    sb["independent_pairs"] = int(np.isfinite(gap_i).sum())
    sb["independent_median_l_end_minus_calm_l_star_m"], sb["independent_gap_ci95_m"] = median_ci(gap_i)
    sb["independent_median_abs_gap_m"] = med(np.abs(gap_i))
    sb["strong_median_abs_l_end_minus_calm_l_star_m"] = med(np.abs(gap))
    # like with like: l* against l*, and the final l against the calm run's final l
    sb["strong_median_l_star_minus_calm_l_star_m"] = med(tb["l_star_m"][rows] - calm)
    sb["strong_median_l_end_minus_calm_l_end_m"] = med(tb["l_end_zone2_m"][rows] - calm_end)
    for k in sb:
        sa.setdefault(k, None)
    f = lambda v: ("-" if v is None else f"{v}" if isinstance(v, int)  # noqa: E731
                   else f"[{v[0]:.4g}, {v[1]:.4g}]" if isinstance(v, list) else f"{v:.4g}")
    lines = [f"# eq. (5)'s laws ({os.path.basename(__file__)})",
             f"The same {sa['samples']} samples (`{a}` and `{b}`, both on the two-rate stack); strong wind: "
             f"wind_sigma >= {strong_sigma:.2f} m/s, a drag of >= {STRONG_N} N std along x_B. The calm-air l* "
             f"of a strong-wind survivor is its own, flown again with wind_sigma 0 (guarded law). The study's "
             f"rows share noise and wind within each base sample of Saltelli's design, so the median gap's 95% "
             f"interval resamples whole base samples; `independent_*` flies the {len(strong)} strong-wind samples "
             f"again, each on a noise and wind sequence of its own, against the same calm twins ({RESAMPLES} "
             f"bootstrap resamples).", "",
             "| quantity | seed law | guarded law |", "|---|---|---|"]
    lines += [f"| {k} | {f(sa[k])} | {f(sb[k])} |" for k in sa]
    lines += ["", "Total-order Sobol' indices of the flips on each law (ST ± its bootstrap 95% half-interval; "
              "`sobol` in each study's summary.json):", "", "| factor | seed law | guarded law |", "|---|---|---|"]
    ia, ib = (_flip_indices(d) for d in (a, b))
    for k in robust.RANGES:
        cell = lambda i: "-" if not i or k not in i else f"{i[k]['ST']:.3f} ± {i[k]['ST_conf']:.3f}"  # noqa: E731
        lines.append(f"| {k} | {cell(ia)} | {cell(ib)} |")
    fewer = 1 - sb["strong_flip"] / sa["strong_flip"] if sa["strong_flip"] else None
    lines += ["", f"Under strong wind the guarded law flips {'-' if fewer is None else f'{100 * fewer:.0f}%'} "
              "less than the seed's law on the same samples."]
    print("\n".join(lines))
    with open(os.path.join(HERE, "results", "sd_law_compare.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.join(b, "compare.json"), "w") as fh:
        json.dump({"seed": sa, "guarded": sb, "strong_flip_reduction": fewer, "strong_drag_std_N": STRONG_N,
                   "strong_wind_sigma_m_s": strong_sigma, "dirs": [a, b]}, fh, indent=2)


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    main(*sys.argv[1:3])
