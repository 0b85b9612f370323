"""``aerobull energy``: what a push costs in power, against the plate position l and friction.

The seed's future work asks how friction can be leveraged "to save energy". Here
the vehicle pushes with the same force (``--push-force``, the impedance set-point)
while its plate is held at each l of a grid, on walls of each friction, and the
steady state (the last ``STEADY_S`` of the hold) gives the rotors' total electrical
power (``energy.rotor_power`` of the engine's thrusts) and the share of the weight
that the tip's friction carries. One vmapped rollout of every (l, mu) pair.

Beside it, the statics' answer (``posture``): the posture of least power for pushes of 5, 10
and 15 N on walls of every friction, with friction loaded to ``posture.MARGIN`` of mu N
(``energy_optimal.png``, the summary's ``optimal_posture``).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import G, Params

STEADY_S = 3.0  # s, the end of the hold that is averaged
L_GRID = (0.0, 0.05, 0.10, 0.15, 0.20, 0.24, 0.26, 0.28, 0.30)  # m, plate positions
MU_GRID = (0.2, 0.5, 0.8)


def run(out: str = "figures/energy", params: Params = Params(), push_force: float = 10.0,
        l_grid=L_GRID, mu_grid=MU_GRID, ideal: bool = False, env_opts: dict | None = None) -> dict:
    """Write energy_push.png, energy_optimal.png, energy.csv and summary.json to ``out``; returns the summary.

    The summary's ``watts_per_newton_at_l_star`` is (P(l*) - P(0)) / f_push at each mu,
    with l* the grid point where the back rotors first reach 89 deg (positive: self-
    displacement costs power at that push), and ``friction_share_of_weight`` the tip
    friction's vertical force over m g at l*.
    """
    import jax
    import jax.numpy as jp

    from aerobull_jax import plots, sim, sweeps
    from aerobull_jax.tasks import task1

    checks.push_force(push_force, params)
    for mu in mu_grid:
        checks.mu(mu)
        if mu == 0:
            raise ValueError("the energy study needs friction: mu = 0 is another contact model")
    common.prepare_out(out)
    pairs = [(l, mu) for mu in mu_grid for l in l_grid]
    spec = sweeps.SweepSpec(table={"mu": [mu for _, mu in pairs]})
    sw = sweeps.Sweep(spec, params, chunk=len(pairs), sample_hz=20.0, ideal=ideal)
    p = sw.params
    ticks, n = sim.sampling(p, sw.cfg.duration, 20.0)
    rollout = sim.make_rollout(sw.base, sw.policy, n, ticks,
                               fields=("t", "phase", "l", "alpha", "f_n", "f_t", "act_force", "flipped"))
    mx, pp, d0, env = sw.inputs(np.arange(len(pairs)))
    cfg = dataclasses.replace(pp.cfg, l_fixed=jp.asarray([l for l, _ in pairs], dtype=float),
                              f_push=jp.full((len(pairs),), push_force, dtype=float))
    if env_opts:
        one = checks.make_env(ideal=ideal, **env_opts)
        env = jax.tree.map(lambda x: jp.broadcast_to(x, (len(pairs),) + jp.shape(x)), one)
    fn = jax.jit(jax.vmap(lambda mx, pp, d0, env: rollout(mx, p, pp, d0, task1.Task1State.zero(), env)[0],
                          in_axes=(sw.mx_axes, 0, 0, 0)))
    (trace), compile_s, run_s = sim.compile_and_run(fn, mx, pp.replace(cfg=cfg), d0, env)
    rotors = list(sw.base.idx.act_rotor)
    rows = []
    for i, (l, mu) in enumerate(pairs):
        t, phase = trace["t"][i], trace["phase"][i]
        sd = phase == task1.SELF_DISPLACE
        steady = sd & (t >= t[sd][-1] - STEADY_S) if sd.any() else sd
        thrust = trace["act_force"][i][:, rotors]
        power = np.asarray(jax.vmap(lambda u: jp.sum(sim.energy.rotor_power(sim.POWER, u)))(jp.asarray(thrust)))
        ok = steady.any() and not trace["flipped"][i][-1]
        rows.append({"l_m": l, "mu": mu, "held": bool(ok),
                     "power_W": float(power[steady].mean()) if ok else None,
                     "push_N": float(trace["f_n"][i][steady].mean()) if ok else None,
                     "alpha_deg": float(np.degrees(trace["alpha"][i][steady].mean())) if ok else None,
                     "l_measured_m": float(trace["l"][i][steady].mean()) if ok else None,
                     "friction_share_of_weight": float(trace["f_t"][i][steady, 1].mean() / (p.m * G)) if ok else None})
    per_mu = {}
    for mu in mu_grid:
        rs = [r for r in rows if r["mu"] == mu and r["held"]]
        base = next((r for r in rs if r["l_m"] == 0.0), None)
        star = next((r for r in rs if r["alpha_deg"] is not None and r["alpha_deg"] >= task1.ALPHA_REACHED_DEG), None)
        if base and star:
            per_mu[str(mu)] = {"l_star_m": star["l_m"], "power_at_l0_W": base["power_W"],
                               "power_at_l_star_W": star["power_W"],
                               "watts_per_newton_at_l_star": (star["power_W"] - base["power_W"]) / push_force,
                               "friction_share_of_weight": star["friction_share_of_weight"],
                               "min_power_W": min(r["power_W"] for r in rs),
                               "l_at_min_power_m": min(rs, key=lambda r: r["power_W"])["l_m"]}
    from aerobull_jax import posture

    opt = posture.table(p, model=sim.POWER)  # the power model of the closed-loop rows above
    fig = plots.energy_push(out, rows, push_force)
    fig_opt = plots.energy_optimal(out, opt)
    with open(os.path.join(out, "energy.csv"), "w") as f:
        keys = list(rows[0])
        f.write(",".join(keys) + "\n")
        for r in rows:
            f.write(",".join("" if r[k] is None else f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k])
                             for k in keys) + "\n")
    summary = {"push_force_N": push_force, "rows": rows, "per_mu": per_mu, "ideal": ideal,
               "hover_power_W": sim.energy.hover_power(sim.POWER, p.m * G), "power_model":
               dataclasses.asdict(sim.POWER), "compile_s": compile_s, "run_s": run_s,
               "optimal_posture": opt, "files": [os.path.basename(fig), os.path.basename(fig_opt), "energy.csv"]}
    summary = common.jsonable(summary)
    common.write_summary(out, summary)
    return summary
