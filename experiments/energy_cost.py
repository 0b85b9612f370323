"""What self-displacement costs in power, as a fixed part plus a part per newton of push.

Runs ``aerobull energy``'s study (``jobs.energy.run``) at pushes of 5, 10 and 15 N, and fits the
simulated cost of the seed's posture, P(l*) - P(l = 0), as ``a + b F`` on each wall. Beside it,
the quasi-static split of the same difference by momentum theory (``energy.rotor_power``):

- lift: at l* the four front rotors carry the weight, at l = 0 all eight share it (a fixed cost,
  present at zero push): 4 P(m g / 4) - 8 P(m g / 8);
- push: at l* the back group pushes F on its own, horizontally, 4 P(F / 4); at l = 0 the back
  group tilts so that it pushes F and lifts its share: what the push adds there is
  4 P(|(F, m g / 2)| / 4) - 4 P(m g / 8).

Writes ``figures/energy/cost.json`` and ``experiments/results/energy_cost.md`` and prints the
table. (2-core CPU: about 3 minutes; ``--render`` writes the table from the json alone.)

    python experiments/energy_cost.py [--render]
"""

import json
import math
import os
import sys
import tempfile

import numpy as np

from aerobull_jax import energy
from aerobull_jax.jobs import energy as job
from aerobull_jax.params import G, Params

FORCES = (5.0, 10.0, 15.0)


def statics(p: Params, pm: energy.PowerModel, F: float) -> dict:
    P = lambda t: float(energy.rotor_power(pm, t))  # noqa: E731
    w = p.m * G
    lift = 4 * P(w / 4) - 8 * P(w / 8)
    push_star = 4 * P(F / 4)
    push_zero = 4 * P(math.hypot(F, w / 2) / 4) - 4 * P(w / 8)
    return {"lift_W": lift, "push_at_l_star_W": push_star, "push_at_l0_W": push_zero,
            "cost_W": lift + push_star - push_zero}


def main(out="figures/energy/cost.json", render_only=False):
    """Run the three studies and write ``out`` and the results table; ``render_only``: write the
    table from the ``out`` already there."""
    if render_only:
        with open(out) as f:
            res = json.load(f)
    else:
        res = measure()
        os.makedirs(os.path.dirname(out), exist_ok=True)
        with open(out, "w") as f:
            json.dump(res, f, indent=2)
    render(res)


def measure() -> dict:
    p, pm = Params(), energy.PowerModel()
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for F in FORCES:
            s = job.run(os.path.join(tmp, f"F{F:g}"), p, push_force=F)
            runs[F] = s["per_mu"]
    fits = {}
    for mu in runs[FORCES[0]]:
        have = [F for F in FORCES if mu in runs[F]]
        cost = [runs[F][mu]["power_at_l_star_W"] - runs[F][mu]["power_at_l0_W"] for F in have]
        b, a = np.polyfit(have, cost, 1) if len(have) >= 2 else (float("nan"), float("nan"))
        fits[mu] = {"forces_N": have, "cost_W": cost, "fixed_W": float(a), "per_N_W": float(b),
                    "rms_residual_W": float(np.sqrt(np.mean((np.polyval([b, a], have) - cost) ** 2)))}
    st = {str(F): statics(p, pm, F) for F in FORCES}
    sb, sa = np.polyfit(FORCES, [st[str(F)]["cost_W"] for F in FORCES], 1)
    return {"hover_power_W": energy.hover_power(pm, p.m * G), "power_model": {"radius_m": pm.radius, "k_W_per_N15": pm.k},
            "simulated": fits, "statics": st, "statics_fit": {"fixed_W": float(sa), "per_N_W": float(sb)},
            "runs": {str(F): runs[F] for F in FORCES}}


def render(res: dict):
    hover, radius, fits, st = res["hover_power_W"], res["power_model"]["radius_m"], res["simulated"], res["statics"]
    sa, sb = res["statics_fit"]["fixed_W"], res["statics_fit"]["per_N_W"]
    lines = [f"# energy cost ({os.path.basename(__file__)})",
             f"Hover takes {hover:.0f} W (radius {radius} m). The cost of the seed's posture, P(l*) - P(l = 0), "
             "by simulation at three pushes, fitted as fixed + per N; and the quasi-static split:", "",
             "| wall mu | cost at 5 / 10 / 15 N [W] | fixed [W] | per N [W/N] |", "|---|---|---|---|"]
    for mu, r in fits.items():
        lines.append(f"| {mu} | {' / '.join(f'{c:.0f}' for c in r['cost_W'])} | {r['fixed_W']:.0f} | "
                     f"{r['per_N_W']:.1f} |")
    costs = " / ".join(f"{st[str(F)]['cost_W']:.0f}" for F in FORCES)
    lines.append(f"| quasi-static | {costs} | {sa:.0f} | {sb:.1f} |")
    lines += ["", f"Quasi-statically, {st['10.0']['lift_W']:.0f} W of it is lift: at l* the four front rotors carry "
              "the weight that all eight share at l = 0, whatever the push; the rest is the push's, on four "
              "rotors at l* against the tilted back group's vector sum of push and lift at l = 0."]
    print("\n".join(lines))
    with open(os.path.join(os.path.dirname(__file__), "results", "energy_cost.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    main(render_only="--render" in sys.argv)
