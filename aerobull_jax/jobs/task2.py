"""``aerobull task2``: the seed's Task 2, the arm pushes with a displaced and a non-displaced CoM."""

from __future__ import annotations

import os

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params


def check(params: Params, l_star=None, force=5.0, mu=0.5, sample_hz=50.0):
    from aerobull_jax.tasks import task1, task2

    checks.mu(mu)
    if mu == 0:
        raise ValueError("--mu 0: Task 2 needs friction at the wall to hold the displaced CoM")
    checks.arm_force(force, task1.F_PUSH_N)
    checks.sample_hz(sample_hz, task2.DURATION_S)
    if l_star is not None:
        checks.finite("--l-star", l_star)
        lo = task2.min_l_star(params)
        if not lo <= l_star <= params.l_max:
            raise ValueError(f"--l-star must be within [{lo:.3f}, {params.l_max:.3f}] m: the 0.05 m beams of "
                             f"scenario (a) reach the wall only from there; got {l_star:g}")


def identify_l_star(params: Params = Params(), mu: float = 0.5, env=None, gains=None) -> float:
    """m, where Task 1's self-displacement settles (the seed's calibration step for Task 2).

    ``ValueError`` if Task 1 does not reach alpha = 90 deg or flips.
    """
    from aerobull_jax import model
    from aerobull_jax.tasks import task1

    run = task1.run(params, model.Variant(mu=mu), gains=gains, env=env)
    m = run.metrics
    if not m["zone2_reached"] or m["flipped"]:
        raise ValueError("Task 1 did not settle at alpha = 90 deg with these settings; give --l-star")
    return float(m["l_end_zone2_m"])


def run(out: str = "figures/task2", params: Params = Params(), l_star: float | None = None,
        force: float = 5.0, mu: float = 0.5, sample_hz: float = 50.0, video: bool = False,
        ideal: bool = False, env_opts: dict | None = None) -> dict:
    """Run both scenarios of Task 2 in one vmapped rollout and write their files.

    Without ``l_star``, Task 1's self-displacement identifies it first. Writes
    task2_joint_torques.png (seed Fig. 10b), task2_trace.npz, task2_frame.png
    (if offscreen GL works) and summary.json, whose scenarios ``a`` and ``b``
    hold the steady torques and forces, the measured back-thrust split
    (``f_g_measured_N``, ``alpha_deg``), the moment budget (``moment_budget_Nm``)
    and eqs. (6)-(7) against it (``eq67``).
    """
    import numpy as np

    from aerobull_jax import model, plots
    from aerobull_jax.tasks import task2

    check(params, l_star, force, mu, sample_hz)
    from aerobull_jax.control.cascade import Gains

    env_opts = dict(env_opts or {})
    env = checks.make_env(ideal=ideal, **env_opts)
    params = params.ideal() if ideal else params
    gains = Gains().with_gate(load_cell=ideal)
    common.prepare_out(out)
    if l_star is None:
        common.log("no --l-star: running Task 1's self-displacement to identify it...")
        l_star = identify_l_star(params, mu, env=env, gains=gains)
        check(params, l_star, force, mu, sample_hz)
        common.log(f"Task 1: the plate settled at l* = {l_star:.4f} m")
    common.log(f"task 2: both scenarios in one vmapped MJX rollout, l* = {l_star:.4f} m, arm force "
               f"{force:g} N; compiling (tens of seconds on a CPU)...")
    res = task2.run(params, l_star=l_star, f_arm=force, mu=mu, sample_hz=sample_hz, env=env, gains=gains)
    np.savez_compressed(os.path.join(out, "task2_trace.npz"),
                        **{f"{k}_{f}": v for k, tr in res.trace.items() for f, v in tr.items()})
    files = [os.path.basename(plots.task2_joint_torques(out, res.trace, task2.PUSH, res.metrics)),
             "task2_trace.npz"]
    sc = task2.scenarios(params, l_star, mu)
    frame = common.still(os.path.join(out, "task2_frame.png"), model.build(params, sc["a"][0]),
                         res.trace["a"]["qpos"][-1])
    if frame:
        files.append(os.path.basename(frame))
    if video:
        for k in task2.SCENARIOS:
            v = common.video(out, f"task2_{k}.gif", model.build(params, sc[k][0]), res.trace[k])
            if v:
                files.append(v)
    summary = dict(res.metrics, l_star_m=l_star, force_N=force, mu=mu, ideal=ideal, env=env_opts,
                   compile_s=res.compile_s,
                   run_s=res.run_s, files=files)
    summary = common.jsonable(summary)
    common.write_summary(out, summary)
    return summary
