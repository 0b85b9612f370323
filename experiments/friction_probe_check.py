"""The friction probe in closed loop (``control.friction_probe``, issue 25 part 3): does the vehicle
measure the wall's mu, and what does measuring it cost in slide?

``aerobull task1 --posture energy`` with the probe (``jobs.energy_posture.configs``), a push of
``--push`` N (10 by default, where the probe's bias was calibrated; 5 and 15 N are held out), margin
0.8, the realistic vehicle with its sensor noise, on walls of mu 0.2, 0.35, 0.5, 0.65 and 0.8, each
with ``--seeds`` noise seeds, all in one batch on MJX. Per flight: the estimate, its sd and lower
bound against the wall's mu; the tip's real travel along the wall (the engine's, creep included)
when the probe ended and at the end of the push, so that the probe's slip and the creep of the hold
that follows are apart; the power against the statics optimum at the wall's true mu. Writes
``experiments/results/friction_probe_check.{md,json}``. (2-core CPU: about 2 minutes.)

``--odometer`` flies the probe and the watch on the tip odometer (``Task1Config.odometer``; its bias
and sd were calibrated at 10 N and impratio 100: ``--odometer --impratio 100``); its files are
``friction_probe_check_odometer*``.

    python experiments/friction_probe_check.py [--seeds 4] [--push 10] [--impratio R] [--odometer]
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

MUS = (0.2, 0.35, 0.5, 0.65, 0.8)
MARGIN = 0.8


def flights(p, push: float, impratio, seeds: int, odometer: bool = False):
    """(the energy posture's config, the cases, their rows, the last model built): the check's flights
    with the probe at margin ``MARGIN``, ``seeds`` noise seeds on each wall of ``MUS``, the realistic
    vehicle and its sensor noise (also ``experiments/probe_slip_onset.py``'s); ``odometer``: the slip
    sensed by the tip odometer (``Task1Config.odometer``)."""
    from aerobull_jax import model
    from aerobull_jax.jobs import checks, energy_posture
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1

    # the posture's own sensing is the odometer; without it, the motion capture (the check's first runs)
    cfg = energy_posture.configs(p, push, None, MARGIN)["energy"].replace(odometer=1.0 if odometer else 0.0)
    gains = task1.Gains().with_gate(load_cell=False)
    cases, rows = [], []
    for mu in MUS:
        v = model.Variant(mu=mu)
        b = model.build(p, v, impratio=impratio)
        for seed in range(seeds):
            cases.append(tcommon.Case(b, task1.policy_params(p, v, gains, cfg), task1.initial_data(b, cfg, p),
                                      checks.make_env(seed=seed), cfg.duration))
            rows.append({"mu": mu, "seed": seed})
    return cfg, cases, rows, b


def write(res, name, out, lines):
    """``out`` to ``res/name.json`` and the markdown ``lines`` to ``res/name.md``, and print them (also
    ``experiments/probe_slip_onset.py``'s)."""
    with open(os.path.join(res, name + ".json"), "w") as f:
        json.dump(out, f, indent=1)
    with open(os.path.join(res, name + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def name_of(impratio, push: float, odometer: bool) -> str:
    """The results' file name (without its extension)."""
    return ("friction_probe_check" + ("_odometer" if odometer else "") + ("" if impratio is None else f"_impratio{impratio:g}")
            + ("" if push == 10.0 else f"_push{push:g}"))


def calibrated(impratio, push: float, odometer: bool) -> bool:
    """The run the probe's bias and sd were fitted to: 10 N on the MJCF's contact, or with the odometer at
    impratio 100."""
    return push == 10.0 and (impratio == 100.0 if odometer else impratio is None)


def main(seeds: int = 4, impratio=None, push: float = 10.0, odometer: bool = False):
    import jax

    from aerobull_jax import posture
    from aerobull_jax.control import friction_probe
    from aerobull_jax.jobs import energy_posture
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1

    p = Params()
    cfg, cases, rows, b = flights(p, push, impratio, seeds, odometer)
    # the bias and sd that the probe applies with its sensor
    bias, rel_sd = ((friction_probe.BIAS_ODO, friction_probe.REL_SD_ODO) if odometer else
                    (friction_probe.BIAS, friction_probe.REL_SD))
    t0 = time.perf_counter()
    traces, compile_s, run_s, finals = tcommon.run_cases(cases, p, task1.make_policy(b.idx, b.mj_model.nu),
                                                         task1.Task1State.zero(lean=True), 50.0, finals=True)
    for r, tr, fin in zip(rows, traces, finals):
        tr = jax.tree.map(np.asarray, tr)
        m = task1.metrics(tr, p)
        est = energy_posture.probe_record(fin.lean.probe, float(cfg.duration), bool(fin.lean.unloaded))
        sd = tr["phase"] == task1.SELF_DISPLACE
        t_sd = tr["t"][sd]
        travel = 1e3 * tr["travel"][sd, task1.SELF_DISPLACE]
        k = int(np.searchsorted(t_sd, est["probe_end_s"])) if est["probe_end_s"] is not None else 0
        at_probe = float(travel[k - 1]) if k >= 1 else None
        power = energy_posture.power(tr)
        opt_true = posture.optimal(p, push, r["mu"], MARGIN)
        r.update(est)
        # the estimate before its calibrated bias correction, over the wall's mu (what BIAS is fitted to)
        r["raw_ratio"] = (None if est["mu_estimate"] is None else
                          est["mu_estimate"] * (1.0 + bias) / r["mu"])
        r.update({"covered": (None if est["mu_estimate"] is None or est["mu_censored"] else
                              bool(abs(est["mu_estimate"] - r["mu"]) <= 2 * est["mu_sd"])),
                  "lower_below_mu": est["mu_lower"] is not None and bool(est["mu_lower"] < r["mu"]),
                  "travel_at_probe_end_mm": at_probe, "travel_mm": m["travel_mm"], "slide_mm": m["slide_mm"],
                  "unloaded": bool(fin.lean.unloaded), "slip_after_probe": bool(fin.lean.probe.slipped_after),
                  "fail_cause": m["fail_cause"], "power_W": power,
                  "power_optimum_true_mu_W": float(opt_true.power),
                  "power_vs_optimum_true_mu": power / float(opt_true.power) - 1.0})
    wall_s = time.perf_counter() - t0
    out = {"impratio": impratio, "push_N": push, "bias": bias, "rel_sd": rel_sd, "margin": MARGIN, "seeds": seeds, "probe_rate_N_per_s": float(cfg.probe_rate),
           "compile_s": compile_s, "run_s": run_s, "wall_s": wall_s, "flights": rows,
           **({"odometer": True} if odometer else {})}
    res = os.path.join(os.path.dirname(__file__), "results")
    write(res, name_of(impratio, push, odometer), out, lines_of(out))


def lines_of(out: dict) -> list:
    """The markdown of a run's record (``main``'s ``out``)."""
    impratio, push, seeds, rows = out["impratio"], out["push_N"], out["seeds"], out["flights"]
    odometer, compile_s, run_s = bool(out.get("odometer", False)), out["compile_s"], out["run_s"]
    lines = ["# The friction probe in closed loop (`experiments/friction_probe_check.py`)", "",
             f"`aerobull task1 --posture energy --push {push:g}` with the probe, margin {MARGIN:g}, the realistic vehicle "
             f"and its sensor noise"
             + (", the slip sensed by the tip odometer (`Task1Config.odometer` 1)" if odometer else "")
             + f"; {seeds} noise seeds a wall, {len(rows)} flights in one batch "
             + ("" if impratio is None else f"the contact's impratio {impratio:g} (the MJCF's is 10), ")
             + f"(compile {compile_s:.0f} s, run {run_s:.0f} s{'; on ' + out['host'] if out.get('host') else ''}). "
             "Travel is the tip's real travel along the wall since "
             "it was loaded (the engine's, creep included): at the probe's end (its slip and the creep of its ramp) "
             "and at the end of the push (with the creep of the hold). The power is against the statics optimum "
             "at the wall's true mu, which a vehicle that knew mu would fly. Kind: "
             + (("calibrated (the probe's BIAS_ODO and REL_SD_ODO were fitted to these flights' estimates, in a "
                 "first run of them on this project's CPU)." if odometer else
                 "calibrated (the probe's BIAS and REL_SD were fitted to this run's estimates).")
                if calibrated(impratio, push, odometer) else
                "prediction (held out from the probe's calibration " + ("at 10 N and impratio 100)." if odometer else
                                                                          "at 10 N).")), "",
             "| wall mu | estimate, median (range) | sd, median | lower bound < mu | estimate within 2 sd | "
             "travel at the probe's end, median (max) | travel at the end, median (max) | unloaded | failed | "
             "power vs the optimum at the true mu, median |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for mu in MUS:
        g = [r for r in rows if r["mu"] == mu]
        est = np.array([np.nan if r["mu_estimate"] is None else r["mu_estimate"] for r in g])
        cov = [r["covered"] for r in g if r["covered"] is not None]
        tp = np.array([np.nan if r["travel_at_probe_end_mm"] is None else r["travel_at_probe_end_mm"] for r in g])
        te = np.array([r["travel_mm"] for r in g])
        cens = sum(bool(r["mu_censored"]) for r in g)
        lines.append(
            f"| {mu:g} | {np.nanmedian(est):.3f} ({np.nanmin(est):.3f}-{np.nanmax(est):.3f})"
            + (f", {cens} censored" if cens else "")
            + f" | {np.nanmedian([r['mu_sd'] or np.nan for r in g]):.3f} | "
            f"{sum(r['lower_below_mu'] for r in g)}/{len(g)} | {sum(cov)}/{len(cov)} | "
            f"{np.nanmedian(tp):.2f} ({np.nanmax(tp):.2f}) mm | {np.median(te):.2f} ({np.max(te):.2f}) mm | "
            f"{sum(r['unloaded'] for r in g)}/{len(g)} | {sum(r['fail_cause'] != 'none' for r in g)}/{len(g)} | "
            f"{100 * np.median([r['power_vs_optimum_true_mu'] for r in g]):+.1f}% |")
    allp = np.array([r["travel_mm"] for r in rows])
    lines += ["", f"Over all {len(rows)} flights the travel at the end was at most 2 mm in "
              f"{int(np.sum(allp <= 2.0))} ({100 * np.mean(allp <= 2.0):.0f}%)."]
    return lines


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--push", type=float, default=10.0,
                    help="N (default 10, where the probe's bias was calibrated; 5 and 15 are its held-out checks); "
                         "writes friction_probe_check_push<P>.{md,json}")
    ap.add_argument("--impratio", type=float, default=None,
                    help="the contact's friction-to-normal impedance ratio (default: the MJCF's, 10), for the creep's "
                         "ablation; writes friction_probe_check_impratio<R>.{md,json}")
    ap.add_argument("--odometer", action="store_true",
                    help="the slip sensed by the tip odometer (Task1Config.odometer); writes friction_probe_check_odometer*")
    a = ap.parse_args()
    if a.seeds < 1:
        ap.error("--seeds must be at least 1")
    if a.impratio is not None and not a.impratio >= 1.0:
        ap.error("--impratio must be >= 1")
    if not 1.0 <= a.push <= 20.0:
        ap.error("--push must be within [1, 20] N")
    main(a.seeds, a.impratio, a.push, a.odometer)
