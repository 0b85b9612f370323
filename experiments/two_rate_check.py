"""The two-rate flight stack (``Params()``, attitude_hz 500, the default since issue 24): the attitude and rate loops on every
physics step on the IMU, the motion capture ``--delay`` late. Two facts, each in a table:

1. MJX against the MuJoCo C engine, the default Task 1 on the two-rate stack with sensor noise:
   l and the base position within 1 mm over the whole run, and l* within it (REPORT's tolerance:
   from Zone 2 on the tip's friction sits at the elliptic cone's edge, where round-off grows); and
   the same in wind (reported, not part of the exit code).
2. Where the seed's single-rate stack flips before the plate moves (the robustness study's early
   flips: 2 ticks of delay, rotor lag 60 ms), the two-rate stack with the same delay on the
   motion capture only: the first 8 s of Task 1 on the C engine, the largest pitch and whether
   it flipped, for both stacks, on delays 0 to 3 ticks.

It compiles an MJX program of its own, so it lives here; ``tests/test_two_rate.py`` checks fact 2
at one point on the C engine (no MJX compile).

    python experiments/two_rate_check.py

Writes experiments/results/two_rate_check.json; exits 1 if fact 1 fails.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import jax.numpy as jp  # noqa: E402

from aerobull_jax import gusts, sim  # noqa: E402
from aerobull_jax.params import Params  # noqa: E402
from aerobull_jax.tasks import task1  # noqa: E402

TWO = Params(attitude_hz=500)


#: m, the engines' agreement asked of l, the base position and l* (``report``'s parity rows)
TOL_M = 1e-3


def _num(x):
    return None if x is None or not np.isfinite(x) else float(x)


def early(p: Params, delay: int, motor_tau: float) -> dict:
    env = sim.Env.make(seed=0, delay=delay)
    r = task1.run(p.replace(motor_tau=motor_tau), duration=8.0, engine="c", sample_hz=50.0, env=env)
    return {"flipped": bool(r.metrics["flipped"]), "max_pitch_deg": float(np.degrees(np.max(np.abs(r.trace["rpy"][:, 1])))),
            "phase_at_end": int(r.trace["phase"][-1])}


def main() -> int:
    mj = task1.run(TWO, engine="mjx", sample_hz=50.0)
    c = task1.run(TWO, engine="c", sample_hz=50.0)
    dl = float(np.max(np.abs(mj.trace["l"] - c.trace["l"])))
    dp = float(np.max(np.abs(mj.trace["p"] - c.trace["p"])))
    dls = abs(float(mj.metrics["l_star_m"]) - float(c.metrics["l_star_m"]))
    engines = {"max_abs_dl_m": dl, "max_abs_dp_m": dp, "l_star_mjx_m": float(mj.metrics["l_star_m"]),
               "l_star_c_m": float(c.metrics["l_star_m"]), "flipped_mjx": bool(mj.metrics["flipped"]),
               "flipped_c": bool(c.metrics["flipped"]), "ok": dl <= TOL_M and dp <= TOL_M and dls <= TOL_M}
    # the same in wind (3 m/s turbulence, 1 m/s mean along x): both engines apply the drag of the
    # same jitted air_wrench to the base; the flow feeds back through the vehicle's own velocity
    env = sim.Env.make(seed=0, gust=gusts.Gust(sigma=jp.asarray(3.0), mean=jp.asarray([1.0, 0.0, 0.0])))
    mw, cw = (task1.run(TWO, engine=e, sample_hz=50.0, env=env) for e in ("mjx", "c"))
    wind = {"wind_sigma_m_s": 3.0, "wind_x_m_s": 1.0, "max_abs_dl_m": float(np.max(np.abs(mw.trace["l"] - cw.trace["l"]))),
            "max_abs_dp_m": float(np.max(np.abs(mw.trace["p"] - cw.trace["p"]))),
            "l_star_mjx_m": _num(mw.metrics["l_star_m"]), "l_star_c_m": _num(cw.metrics["l_star_m"]),
            "flipped_mjx": bool(mw.metrics["flipped"]), "flipped_c": bool(cw.metrics["flipped"])}
    wind["ok"] = (wind["max_abs_dl_m"] <= TOL_M and wind["max_abs_dp_m"] <= TOL_M
                  and wind["flipped_mjx"] == wind["flipped_c"])
    engines["wind"] = wind
    rows = []
    for delay in (0, 1, 2, 3):
        rows.append({"delay_ticks": delay, "motor_tau_s": 0.06, "single_rate": early(Params(attitude_hz=100), delay, 0.06),
                     "two_rate": early(TWO, delay, 0.06)})
    sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=os.path.dirname(__file__)).stdout.strip()
    out = {"engines": engines, "early_flips": rows, "commit": sha, "machine": f"{os.cpu_count()}-core CPU",
           "python": platform.python_version()}
    path = os.path.join(os.path.dirname(__file__), "results", "two_rate_check.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"MJX vs C on the two-rate stack: max |dl| {dl:.2e} m, max |dp| {dp:.2e} m, l* {engines['l_star_mjx_m']:.4f} "
          f"vs {engines['l_star_c_m']:.4f} m: {'ok' if engines['ok'] else 'FAIL'}")
    print(f"MJX vs C in wind (3 m/s turbulence, 1 m/s mean): max |dl| {wind['max_abs_dl_m']:.2e} m, max |dp| "
          f"{wind['max_abs_dp_m']:.2e} m, l* {wind['l_star_mjx_m']} vs {wind['l_star_c_m']} m: "
          f"{'ok' if wind['ok'] else f'beyond {1e3 * TOL_M:g} mm'}")
    for r in rows:
        print(f"delay {r['delay_ticks']} ticks, tau_m 60 ms, first 8 s: single-rate flipped {r['single_rate']['flipped']} "
              f"(max pitch {r['single_rate']['max_pitch_deg']:.1f} deg), two-rate flipped {r['two_rate']['flipped']} "
              f"(max pitch {r['two_rate']['max_pitch_deg']:.1f} deg)")
    print(f"wrote {path}")
    return 0 if engines["ok"] else 1


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    sys.exit(main())
