"""MuJoCo's pyramidal friction cone with impratio 1 (the MJCF's until 2026-12-24) against the
elliptic cone with impratio 10 (the MJCF's since) (MuJoCo's advice for a cone that does not creep: the friction rows are
ten times stiffer than the normal one), on the same Task 1 samples: friction 0.15-0.9 and wind
turbulence up to a drag of 1.5 N std (the robustness study's ranges, ``jobs.robust.RANGES``; the
realistic vehicle, its default two-rate stack). Each model's slip test reads
its own cone (``sim.health.friction_at_limit``).

The agreement asked of the two, stated before the run: the median l* within 2 mm, the slip
probability within 0.05 and the median self-displacement power within 1%. If they had agreed,
the pyramidal cone would have stayed the default; they did not, so the default is elliptic. Writes ``experiments/results/cone_compare.md`` and
``.json``. (2-core CPU: about 3 minutes.)

    python experiments/cone_compare.py [--samples 64]
"""

import argparse
import json
import os

import numpy as np

from aerobull_jax import sweeps
from aerobull_jax.jobs import robust

TOL = {"l_star_median_m": ("abs", 0.002), "slip_probability": ("abs", 0.05), "power_sd_median_W": ("rel", 0.01)}
CONES = (("pyramidal", 1.0), ("elliptic", 10.0))


def stats(t) -> dict:
    ok = ~t["flipped"] & np.isfinite(t["l_star_m"])
    return {"l_star_median_m": float(np.median(t["l_star_m"][ok])), "slip_probability": float(np.mean(t["slipped"])),
            "flip_probability": float(np.mean(t["flipped"])),
            "power_sd_median_W": float(np.nanmedian(t["power_sd_W"][ok])),
            "slide_mm_median": float(np.nanmedian(t["slide_mm"])), "travel_mm_median": float(np.nanmedian(t["travel_mm"]))}


def main(samples: int = 64):
    ranges = {k: robust.RANGES[k] for k in ("mu", "wind_sigma")}
    spec = sweeps.SweepSpec(ranges=ranges, samples=samples, seed=0)
    res = {}
    for cone, imp in CONES:
        r = sweeps.Sweep(spec, cone=cone, impratio=imp).run()
        res[cone] = dict(stats(r.table), impratio=imp, compile_s=r.summary.get("compile_s"),
                         run_s=r.summary.get("run_s"))
    a, b = res["pyramidal"], res["elliptic"]
    agree = {}
    for k, (kind, tol) in TOL.items():
        d = abs(b[k] - a[k]) if kind == "abs" else abs(b[k] / a[k] - 1)
        agree[k] = {"difference": d, "tolerance": tol, "kind": kind, "agree": bool(d <= tol)}
    verdict = all(v["agree"] for v in agree.values())
    lines = [f"# friction cones ({os.path.basename(__file__)})",
             f"{samples} Task 1 samples (mu {ranges['mu'][0]:g}-{ranges['mu'][1]:g}, wind_sigma "
             f"{ranges['wind_sigma'][0]:g}-{ranges['wind_sigma'][1]:g} m/s, seed 0), the same on both models.", "",
             "| quantity | pyramidal, impratio 1 | elliptic, impratio 10 | difference | tolerance |", "|---|---|---|---|---|"]
    for k in a:
        if k in ("impratio", "compile_s", "run_s"):
            continue
        tol = agree.get(k)
        diff = "-" if tol is None else (f"{tol['difference']:.3g}" if tol["kind"] == "abs" else f"{100 * tol['difference']:.2f}%")
        t = "-" if tol is None else (f"{tol['tolerance']:g}" if tol["kind"] == "abs" else f"{100 * tol['tolerance']:g}%")
        lines.append(f"| {k} | {a[k]:.4g} | {b[k]:.4g} | {diff} | {t} |")
    lines += ["", "They agree within every tolerance." if verdict else
              "They do not agree within the tolerances: " + ", ".join(k for k, v in agree.items() if not v["agree"])
              + " differ. The MJCF's cone is the elliptic one, whose stuck tip creeps far less (travel)."]
    print("\n".join(lines))
    here = os.path.join(os.path.dirname(__file__), "results")
    with open(os.path.join(here, "cone_compare.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    with open(os.path.join(here, "cone_compare.json"), "w") as f:
        json.dump({"samples": samples, "cones": res, "agreement": agree, "agree": verdict}, f, indent=2)


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=64)
    main(ap.parse_args().samples)
