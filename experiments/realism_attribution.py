"""Which part of the realistic vehicle moves which reproduced number.

Task 1 and Task 2 (as ``aerobull reproduce`` runs them) on the idealized vehicle, then
with one part of the realism switched on at a time, then all of it. Writes
experiments/results/realism_attribution.json (the README's block renders it):

    python experiments/realism_attribution.py
"""

import json
import os

from aerobull_jax import model, sim
from aerobull_jax.control.cascade import Gains
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1, task2

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cases():
    p = Params()
    ideal, load_cell = p.ideal(), Gains().with_gate(load_cell=True)
    return {
        "ideal": (ideal, sim.Env.quiet(), load_cell),
        "rotor lag only": (ideal.replace(motor_tau=p.motor_tau), sim.Env.quiet(), load_cell),
        "servo and plate limits only": (p.replace(motor_tau=0.0), sim.Env.quiet(), load_cell),
        "observer gate only": (ideal, sim.Env.quiet(), Gains()),
        "sensor noise only": (ideal, sim.Env.make(), load_cell),
        "realistic (all)": (p, sim.Env.make(), Gains()),
    }


def main():
    rows = {}
    for name, (p, env, gains) in cases().items():
        m1 = task1.run(p, model.Variant(), gains=gains, env=env).metrics
        m2 = task2.run(p, l_star=float(m1["l_end_zone2_m"]), gains=gains, env=env).metrics
        rows[name] = {"l_at_alpha89_m": float(m1["l_at_alpha90_m"]), "l_star_m": float(m1["l_star_m"]),
                      "tau_peak_b_Nm": float(m2["b"]["tau_peak_Nm"]), "tau_peak_a_Nm": float(m2["a"]["tau_peak_Nm"])}
        print(name, rows[name], flush=True)
    path = os.path.join(ROOT, "experiments", "results", "realism_attribution.json")
    with open(path, "w") as f:
        json.dump(rows, f, indent=1)
    print("wrote", path)


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    main()
