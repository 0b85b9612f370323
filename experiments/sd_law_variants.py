"""Variants of the guarded eq. (5) under strong wind: where does the final l sit against the
same sample's calm-air l*? One process, every variant on the same strong-wind samples of
figures/robust_guarded (their factors; the noise keys are the subset's own).

    python experiments/sd_law_variants.py OUT_JSON [N] [VARIANT ...]
"""
import json
import sys
import time

import numpy as np

from aerobull_jax import aero, sweeps
from aerobull_jax.control import self_displacement as sd
from aerobull_jax.jobs import robust
from aerobull_jax.params import Params

from aerobull_jax.control import cascade

ORIG_ERROR, ORIG_SD = sd.error, sd.self_displacement


def patch(variant):
    sd.error, sd.self_displacement, cascade.self_displacement = ORIG_ERROR, ORIG_SD, ORIG_SD
    if variant == "base":
        return
    if variant == "nolatch":
        sd.error = lambda p, meas, a, active, latched: (ORIG_ERROR(p, meas, a, active, latched)[0], latched)
        return
    kind, tau = variant.split("_")  # lp_1.0: latch on the measured tilt low-passed over tau s
    tau = float(tau)
    import jax.numpy as jp

    def sdisp(gains, p, meas, ref, state, alpha_alloc=None):
        # before the latch, l_latch (unused then: any value above l_max is no ceiling) carries the filter
        src = meas.alpha if kind == "lp" else alpha_alloc
        lp0 = jp.where(state.l_latch >= sd.NO_CEILING - 1, src, state.l_latch)  # first tick: start at the signal
        lp = jp.where(state.latched, state.l_latch, lp0 + p.control_dt / tau * (src - lp0))
        dt = p.control_dt
        t_c = sd.contact_timer(state.t_contact, meas.f_n, gains.f_contact, dt)
        active = ref.sd_enable & (t_c >= gains.t_contact) & ~ref.plate_home
        e = p.alpha_max - alpha_alloc
        latched = (state.latched | (active & (lp >= sd.LATCH_ALPHA))) & ~ref.plate_home
        l_raw = gains.k_alpha * e + gains.k_alpha_i * state.e_int
        l_latch = jp.where(latched & ~state.latched, l_raw, jp.where(latched, state.l_latch, lp))
        l_hi = jp.minimum(jp.minimum(p.l_max, ref.l_limit), jp.where(latched, l_latch, sd.NO_CEILING))
        winding = ((l_raw >= l_hi) & (e > 0)) | ((l_raw <= 0.0) & (e < 0))
        e_int = jp.where(active & ~winding, state.e_int + e * dt, state.e_int)
        e_int = jp.where(ref.plate_home, 0.0, e_int)
        l_raw = jp.where(ref.l_fixed >= 0, ref.l_fixed, l_raw)
        l_cmd = jp.where(active, jp.clip(l_raw, 0.0, l_hi), 0.0)
        l_ref = sd.rate_limit(state.l_ref, l_cmd, p.l_rate, dt)
        l_latch = jp.where(ref.plate_home, sd.NO_CEILING, l_latch)
        return l_ref, sd.SelfDisplacementState(e_int=e_int, t_contact=t_c, l_ref=l_ref, latched=latched,
                                               l_latch=l_latch)
    sd.self_displacement = cascade.self_displacement = sdisp


def main(out, n=None, *variants):
    p = Params(sd_law="guarded")
    with np.load("figures/robust_guarded/sweep.npz") as z:
        t = {k: z[k] for k in z.files}
    strong = np.flatnonzero(t["wind_sigma"] >= aero.sigma_for_force(p, 0.9))
    rows = strong if not n else strong[np.linspace(0, len(strong) - 1, int(n)).astype(int)]
    table = {k: np.asarray(t[k][rows], float) for k in robust.RANGES}
    res = {}
    for v in variants or ("base", "nolatch", "lp_1.0", "lp_2.0", "alloc_1.0"):
        patch(v)
        both = {}
        t0 = time.time()
        sw = sweeps.Sweep(sweeps.SweepSpec(table=table, seed=0), p)
        both["wind"] = sw.run().table
        # calm air on the same compiled program (like: the same shapes)
        both["calm"] = sw.like(sweeps.SweepSpec(table={**table, "wind_sigma": np.zeros(len(rows))}, seed=0)).run().table
        w, c = both["wind"], both["calm"]
        ok = ~w["flipped"] & ~c["flipped"]
        gap = w["l_end_zone2_m"][ok] - c["l_star_m"][ok]
        med = lambda x: float(1e3 * np.nanmedian(x))  # noqa: E731
        sv = ~w["flipped"]
        r = {"n": int(len(rows)), "twins": int(np.isfinite(gap).sum()), "gap_mm": med(gap), "abs_gap_mm": med(np.abs(gap)),
             "l_star_gap_mm": med(w["l_star_m"][ok] - c["l_star_m"][ok]),
             "calm_end_minus_star_mm": med(c["l_end_zone2_m"][ok] - c["l_star_m"][ok]),
             "calm_l_star_mm": med(c["l_star_m"][ok]), "flip_wind": float(w["flipped"].mean()),
             "flip_calm": float(c["flipped"].mean()),
             "stroke_end": float(np.mean(w["l_end_zone2_m"][sv] >= p.l_max - 1e-3)),
             "zone2_wind": float(np.mean(np.isfinite(w["l_star_m"]))), "s": time.time() - t0}
        # the bootstrap spread of the median gap (1000 resamples)
        g = gap[np.isfinite(gap)]
        rng = np.random.default_rng(0)
        bs = np.median(rng.choice(g, (1000, len(g))), axis=1) * 1e3
        r["gap_ci95_mm"] = [float(np.percentile(bs, 2.5)), float(np.percentile(bs, 97.5))]
        res[v] = r
        print(v, json.dumps(r), flush=True)
        with open(out, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main(*sys.argv[1:])
