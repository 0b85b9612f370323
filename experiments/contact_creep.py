"""How much of the energy posture's tip travel is the contact model's: the creep of a stuck tip
inside MuJoCo's soft friction cone, against the wall contacts' ``impratio`` (issue 25's slide item).

MuJoCo's friction is a soft constraint. A tip that sticks at a tangential force f below mu N still
creeps, at about v = R f / b (R: the friction rows' regulariser, invweight (1 - d) / d / impratio; b:
the reference's damping, 2 / (dmax timeconst)). A real stuck tip does not creep millimetres over
seconds, so the creep is a modelling choice; ``impratio`` (the MJCF's is 10) is MuJoCo's own lever on
it (elliptic cones: the friction rows' impedance over the normal's).

For each ``impratio`` in ``--impratios``, one batch on MJX:
- the energy posture at a known mu of 0.5 (``--mu-assumed 0.5``: the optimum's lean of 4 N at margin
  0.8, no probe), pushing 10 N, exact sensing in still air: the tip's travel along the wall at the end
  of the push, its creep speed over the last 4 s, and its slide at the cone's limit (the slip alone);
- the same with the probe (the study's flight, its sensor noise), on walls of mu 0.35 and 0.65: the
  travel at the end, and beside it the slide at the cone's limit (a path, not a displacement: a rough
  split of the travel into the slip and the creep);
- the seed's Task 1 (10 N, the realistic vehicle), to show what the choice moves there: l when alpha
  reaches 89 deg, and the tip's travel while self-displacing.

Writes ``experiments/results/contact_creep.{md,json}``. (2-core CPU: about 50 s an impratio.)

    python experiments/contact_creep.py [--impratios 10,100,1000]
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

WINDOW_S = 4.0


def _one(impratio):
    import jax

    from aerobull_jax import model, posture
    from aerobull_jax.jobs import checks, energy_posture
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1

    p = Params()
    gains = task1.Gains().with_gate(load_cell=False)
    opt = posture.optimal(p, 10.0, 0.5, 0.8)
    # the seed's sensors (odometer 0), as the committed table was made: the posture's default is the odometer
    known = energy_posture.configs(p, 10.0, 0.5, 0.8, opt)["energy"].replace(odometer=0.0)
    probe = energy_posture.configs(p, 10.0, None, 0.8)["energy"].replace(odometer=0.0)
    seed_cfg = task1.Task1Config()
    rows, cases = [], []
    for name, cfg, mu, env in (("known mu 0.5, exact sensing", known, 0.5, checks.make_env(sensor_noise=0.0)),
                               ("probe, mu 0.35", probe, 0.35, checks.make_env(seed=0)),
                               ("probe, mu 0.65", probe, 0.65, checks.make_env(seed=0)),
                               ("seed's Task 1, mu 0.5", seed_cfg, 0.5, checks.make_env(seed=0))):
        v = model.Variant(mu=mu)
        b = model.build(p, v, impratio=impratio)
        cases.append(tcommon.Case(b, task1.policy_params(p, v, gains, cfg), task1.initial_data(b, cfg, p), env,
                                  cfg.duration))
        rows.append({"flight": name, "lean_N": float(cfg.lean_f) if name.startswith("known") else None})
    traces, compile_s, run_s = tcommon.run_cases(cases, p, task1.make_policy(b.idx, b.mj_model.nu),
                                                 task1.Task1State.zero(lean=True), 50.0)
    for r, tr in zip(rows, traces):
        tr = jax.tree.map(np.asarray, tr)
        m = task1.metrics(tr, p)
        sd = tr["phase"] == task1.SELF_DISPLACE
        if sd.sum() < 2:
            raise SystemExit(f"{r['flight']} at impratio {impratio:g} never self-displaced: no creep to measure")
        t, travel = tr["t"][sd], 1e3 * tr["travel"][sd, task1.SELF_DISPLACE]
        w = t >= t[-1] - WINDOW_S
        r.update({"travel_mm": m["travel_mm"], "slide_mm": m["slide_mm"],
                  "creep_mm_per_s": float((travel[w][-1] - travel[w][0]) / (t[w][-1] - t[w][0])),
                  "l_at_alpha90_m": m.get("l_at_alpha90_m"), "fail_cause": m["fail_cause"],
                  "solver_unconverged": int(np.asarray(tr["solver_unconverged"]).max())})
    return {"impratio": impratio, "compile_s": compile_s, "run_s": run_s, "flights": rows}


def main(impratios):
    t0 = time.perf_counter()
    runs = [_one(r) for r in impratios]
    lines = ["# The tip's creep inside the friction cone against the wall contacts' impratio "
             "(`experiments/contact_creep.py`)", "",
             "Per impratio (the MJCF's is 10), one MJX batch: the energy posture at a known mu of 0.5 (a 4 N lean, "
             "exact sensing, still air), the study's flight with its probe on walls of mu 0.35 and 0.65, and the "
             "seed's Task 1; one flight a cell (noise seed 0; the known-mu flight noise-free). Travel: the tip's "
             "largest displacement along the wall since it was loaded (creep included); slide: its path while its "
             "friction is within 5% of the cone's limit (mostly the slip; a path, so it can exceed the travel); "
             f"creep: the travel's rate over the push's last {WINDOW_S:g} s. Kind: sanity (a model's property, "
             "measured).", "",
             f"| impratio | flight | travel | slide at the limit | creep, last {WINDOW_S:g} s | l at alpha 89 deg | "
             "failure |",
             "|---|---|---|---|---|---|---|"]
    for run in runs:
        for r in run["flights"]:
            la = r["l_at_alpha90_m"]
            lines.append(f"| {run['impratio']:g} | {r['flight']} | {r['travel_mm']:.2f} mm | {r['slide_mm']:.2f} mm | "
                         f"{1e3 * r['creep_mm_per_s']:.1f} um/s | "
                         + ("-" if la is None or not np.isfinite(la) else f"{1e3 * la:.1f} mm") + f" | {r['fail_cause']} |")
    res = os.path.join(os.path.dirname(__file__), "results")
    with open(os.path.join(res, "contact_creep.json"), "w") as f:
        json.dump({"runs": runs, "wall_s": time.perf_counter() - t0}, f, indent=1)
    with open(os.path.join(res, "contact_creep.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--impratios", default="10,100,1000")
    a = ap.parse_args()
    try:
        imps = [float(x) for x in a.impratios.split(",")]
    except ValueError:
        ap.error("--impratios must be numbers separated by commas")
    if not imps or any(not 1.0 <= x <= 1e4 for x in imps):
        ap.error("--impratios: each must be in [1, 10000]")
    main(imps)
