"""Eq. (5)'s two laws on the same robustness samples: the seed's (``figures/robust``) and the
guarded one (``figures/robust_guarded``, ``aerobull robust --sd-law guarded``: the same design,
seed and noise). Prints a markdown table and writes ``experiments/results/sd_law_compare.md``
and ``figures/robust_guarded/compare.json``.

Strong wind (issue 24's acceptance): a drag of at least ``STRONG_N`` std along x_B, so a
turbulence of at least ``aero.sigma_for_force(Params(), STRONG_N)`` m/s. Each strong-wind
survivor of the guarded law is flown again in calm air (the same factors, wind_sigma 0: a
sweep of its own, ``calm_twins``), and its final l is set against that calm-air l*.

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


def calm_twins(t, rows, params: Params):
    """(l*, l at the end of Zone 2) (m) of the samples ``rows`` of table ``t`` flown again with no wind."""
    table = {k: np.asarray(t[k][rows], dtype=float) for k in robust.RANGES}
    table["wind_sigma"] = np.zeros(len(rows))
    r = sweeps.Sweep(sweeps.SweepSpec(table=table, seed=0), params).run()
    return tuple(np.where(r.table["flipped"], np.nan, r.table[k]) for k in ("l_star_m", "l_end_zone2_m"))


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
    rows = np.flatnonzero(sv)
    calm, calm_end = calm_twins(tb, rows, params.replace(sd_law="guarded"))
    med = lambda x: float(np.nanmedian(x)) if np.isfinite(x).any() else None  # noqa: E731
    gap = tb["l_end_zone2_m"][rows] - calm  # the acceptance's: final l against the calm-air l*
    sb["strong_calm_twins"] = int(np.isfinite(gap).sum())
    sb["strong_median_l_end_minus_calm_l_star_m"] = med(gap)
    sb["strong_median_abs_l_end_minus_calm_l_star_m"] = med(np.abs(gap))
    # like with like: l* against l*, and the final l against the calm run's final l
    sb["strong_median_l_star_minus_calm_l_star_m"] = med(tb["l_star_m"][rows] - calm)
    sb["strong_median_l_end_minus_calm_l_end_m"] = med(tb["l_end_zone2_m"][rows] - calm_end)
    for k in ("strong_calm_twins", "strong_median_l_end_minus_calm_l_star_m", "strong_median_abs_l_end_minus_calm_l_star_m",
              "strong_median_l_star_minus_calm_l_star_m", "strong_median_l_end_minus_calm_l_end_m"):
        sa[k] = None
    f = lambda v: "-" if v is None else (f"{v}" if isinstance(v, int) else f"{v:.4g}")  # noqa: E731
    lines = [f"# eq. (5)'s laws ({os.path.basename(__file__)})",
             f"The same {sa['samples']} samples (`{a}` and `{b}`, both on the two-rate stack); strong wind: "
             f"wind_sigma >= {strong_sigma:.2f} m/s, a drag of >= {STRONG_N} N std along x_B. The calm-air l* "
             f"of a strong-wind survivor is its own, flown again with wind_sigma 0 (guarded law).", "",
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
