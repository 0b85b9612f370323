"""Act on the identification: a safe plate limit for eq. (5), tried on held-out vehicles.

The vehicles are ``identify_validation.py``'s: their hidden truth drawn from a fixed seed,
their probe flown on the C engine, their parameters identified on MJX (read from
experiments/results/identify_validation.json). For each, ``safe_limit.limit`` turns the
estimates and their standard errors into a plate limit, for a wall whose friction is at
least ``--mu-min``. Then Task 1 runs (one MJX batch, the realistic vehicle) on:

- the identified vehicle, the default gains: the predicted l* (the simulator's);
- the true vehicle, the default gains: the l* that eq. (5) then finds;
- the true vehicle on a wall of ``--mu-wall`` with a fast integral gain (``--k-alpha-i``,
  which runs the plate on past alpha = 90 deg), without and with the identified limit:
  the flip rates.

    python experiments/safe_limit.py [--mu-wall 0.15] [--mu-min 0.15] [--k-alpha-i 0.15]

Writes experiments/results/safe_limit.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import identify_validation as validation  # noqa: E402

from aerobull_jax import axes  # noqa: E402

VEHICLE = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "motor_tau")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mu-wall", type=float, default=0.15)
    ap.add_argument("--mu-min", type=float, default=0.15)
    ap.add_argument("--k-alpha-i", type=float, default=0.15)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results"))
    a = ap.parse_args(argv)

    from aerobull_jax import safe_limit, sweeps
    from aerobull_jax.params import Params

    val = json.load(open(os.path.join(a.out, "identify_validation.json")))
    rows = val["rows"]
    p = Params()
    lims = [safe_limit.limit(p, r["estimates"], r["std_errors"], a.mu_min) for r in rows]
    truth_pos = [safe_limit.plate_positions(p, {k: r["truth"][k] for k in VEHICLE}, a.mu_min, 10.0) for r in rows]
    n = len(rows)
    # the simulator's own d_max: the identified vehicle holds the plate at each l of a grid on
    # a wall of mu_min (the same gate and rate limit as eq. (5)); the largest l of an unbroken
    # run of holds (no flip, no slip) from the bottom of the grid
    grid = np.round(np.arange(0.20, p.l_max + 1e-9, 0.005), 4)
    hold = {k: [] for k in (*VEHICLE, "mu", "l_fixed")}
    for r in rows:
        for lf in grid:
            for k in VEHICLE:
                v = r["estimates"][k]
                hold[k].append(float(np.clip(v if v is not None else axes.AXES[k].nominal, axes.AXES[k].lo, axes.AXES[k].hi)))
            hold["mu"].append(a.mu_min)
            hold["l_fixed"].append(float(lf))
    t0 = time.perf_counter()
    ht = sweeps.Sweep(sweeps.SweepSpec(table=hold)).run().table
    hold_s = time.perf_counter() - t0
    ok = ~(ht["flipped"] | ht["slipped"])
    l_hold = []
    for j in range(n):
        o = ok[j * len(grid):(j + 1) * len(grid)]
        k = len(grid) if o.all() else int(np.argmin(o))
        l_hold.append(float(grid[k - 1]) if k > 0 else 0.0)
    # a vehicle that holds no plate position of the grid may not self-displace at all: limit 0
    sim_lims = [max(lh - 2 * lim["sigma_l_dmax"] - safe_limit.MARGIN_M, 0.0) if lh > 0 else 0.0
                for lh, lim in zip(l_hold, lims)]
    groups = ("predicted", "actual", "fast_no_limit", "fast_limit", "slow_no_limit", "fast_limit_sim")
    cols = {k: [] for k in (*VEHICLE, "mu", "k_alpha_i", "l_limit")}
    for g in groups:
        for r, lim in zip(rows, lims):
            src = r["estimates"] if g == "predicted" else r["truth"]
            for k in VEHICLE:
                v = src[k] if src[k] is not None else axes.AXES[k].nominal  # unidentified: nominal
                cols[k].append(float(np.clip(v, axes.AXES[k].lo, axes.AXES[k].hi)))
            fast = g.startswith("fast")
            cols["mu"].append(a.mu_wall if fast or g == "slow_no_limit" else r["truth"]["mu"])
            cols["k_alpha_i"].append(a.k_alpha_i if fast else axes.AXES["k_alpha_i"].nominal)
            cols["l_limit"].append(lim["l_limit"] if g == "fast_limit" else
                                   sim_lims[len(cols["l_limit"]) % n] if g == "fast_limit_sim" else -1.0)
    t0 = time.perf_counter()
    res = sweeps.Sweep(sweeps.SweepSpec(table=cols)).run()
    run_s = time.perf_counter() - t0
    t = res.table
    part = {g: slice(i * n, (i + 1) * n) for i, g in enumerate(groups)}
    pred, act = t["l_star_m"][part["predicted"]], t["l_star_m"][part["actual"]]
    err = pred - act
    study = ("fast_no_limit", "fast_limit", "fast_limit_sim", "slow_no_limit")
    flips = {g: int(np.sum(t["flipped"][part[g]])) for g in study}
    reached = {g: int(np.sum(np.isfinite(t["l_star_m"][part[g]]))) for g in study}
    np.savez(os.path.join(a.out, "safe_limit_table.npz"), **t)
    for g in study:
        sl = part[g]
        for j in range(n):
            print(g, j, "flip", bool(t["flipped"][sl][j]), "slip", bool(t["slipped"][sl][j]),
                  "slide_mm %.1f" % t["slide_mm"][sl][j], "max_l %.3f" % ((t["max_over_displacement_m"][sl][j] + p.L)
                                                                      * p.m / p.m_S),
                  "limit %.3f" % lims[j]["l_limit"], "true_l_dmax %.3f" % truth_pos[j]["l_dmax"], file=sys.stderr)
    summary = {"vehicles": n, "mu_wall": a.mu_wall, "mu_min": a.mu_min, "k_alpha_i_fast": a.k_alpha_i,
               "margin_m": safe_limit.MARGIN_M, "l_star_error_median_abs_m": float(np.nanmedian(np.abs(err))),
               "l_star_error_max_abs_m": float(np.nanmax(np.abs(err))), "flips": flips, "zone2_reached": reached,
               "limits_m": [x["l_limit"] for x in lims], "l_dmax_true_m": [x["l_dmax"] for x in truth_pos],
               "l_dmax_error_median_abs_m": float(np.median([abs(x["l_dmax"] - y["l_dmax"])
                                                             for x, y in zip(lims, truth_pos)])),
               "predicted_l_star_m": pred.tolist(), "actual_l_star_m": act.tolist(),
               "l_hold_sim_m": l_hold, "limits_sim_m": sim_lims, "hold_grid_m": grid.tolist(), "hold_s": hold_s,
               "run_s": run_s}
    validation.write_json(a.out, "safe_limit", summary)
    lines = [f"# A safe plate limit from identify, on {n} held-out vehicles", "",
             f"Identified from each vehicle's C-engine probe (`identify_validation.py`); limit = quasi-static "
             f"l_dmax for a wall of mu >= {a.mu_min:g} at a 10 N push, less 2 standard errors and "
             f"{1e3 * safe_limit.MARGIN_M:.0f} mm (or, simulated, the identified vehicle's own hold). Task 1 on MJX, "
             "the realistic vehicle.", "",
             "| | value |", "|---|---|",
             f"| predicted l* (identified vehicle) against the l* eq. (5) finds, median \\|error\\| | "
             f"{1e3 * summary['l_star_error_median_abs_m']:.2f} mm |",
             f"| the same, largest \\|error\\| | {1e3 * summary['l_star_error_max_abs_m']:.2f} mm |",
             f"| l_dmax from the estimate against from the truth, median \\|error\\| | "
             f"{1e3 * summary['l_dmax_error_median_abs_m']:.2f} mm |",
             f"| flips, mu = {a.mu_wall:g}, k_alpha_i = {a.k_alpha_i:g}, no limit | {flips['fast_no_limit']} of {n} |",
             f"| flips, the same with the identified quasi-static limit | {flips['fast_limit']} of {n} |",
             f"| flips, the same with the identified simulated limit | {flips['fast_limit_sim']} of {n} |",
             f"| flips, mu = {a.mu_wall:g}, the default k_alpha_i = 0.085, no limit | {flips['slow_no_limit']} of {n} |",
             f"| alpha reached 89 deg: no limit / quasi-static / simulated limit | {reached['fast_no_limit']} / "
             f"{reached['fast_limit']} / {reached['fast_limit_sim']} of {n} |",
             "", "The quasi-static limit: l_dmax of the project notes at the identified CoM. The simulated "
             "limit: the largest plate position that the identified vehicle holds on the simulated wall of "
             f"mu_min (a grid of {1e3 * (grid[1] - grid[0]):.0f} mm, plate driven there as eq. (5) would, no "
             "flip or slip), less the same margin; a vehicle that holds none of the grid (from 0.20 m) gets "
             f"0, no self-displacement ({sum(1 for x in l_hold if x <= 0)} of {n}). Median simulated hold "
             f"{np.median(l_hold):.3f} m against the quasi-static l_dmax {np.median([x['l_dmax'] for x in lims]):.3f} m."]
    validation.write_md(a.out, "safe_limit", lines)
    return 0


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    sys.exit(main())
