"""Float64 gradient check of the tuning objective, run by tests/test_tuning.py in its own
process (jax_enable_x64 is process-wide). Prints one JSON line.

    python tests/gradcheck_x64.py fwd|rev[:implicit|:unrolled] [K_ALPHA,K_ALPHA_I ...]

The solver derivative is implicit unless ``:unrolled`` is given. Without points:
all of POINTS.
"""

import json
import sys

import jax

jax.config.update("jax_enable_x64", True)

from aerobull_jax import sweeps, tuning  # noqa: E402

#: the default gains and two other points, in (k_alpha, k_alpha_i). Not (0.03, 0.1): there
#: the plate runs 11 mm past L, the tilt saturates, and the pathwise gradient is off (README).
#: Not near the optimum either, e.g. (0.07, 0.08): there |g| is 0.007 and its relative error 7%.
POINTS = ((0.05, 0.085), (0.1, 0.07), (0.07, 0.09))
# Two frictions, and a horizon long enough for the gains to matter: 4.5 s of approach
# and press, then the rate-limited ramp of the plate, then the settling they shape.
SPEC = sweeps.SweepSpec(table={"mu": [0.35, 0.7]}, duration=13.0)


def main(name, points=None):
    mode, _, solver_grad = name.partition(":")
    tuner = tuning.Tuner(SPEC, mode=mode, solver_grad=solver_grad or "implicit")
    out = []
    for k in points or POINTS:
        r = tuner.fd_check(tuning.theta_of(*k), h=1e-3)
        r["gains"] = k
        r["dtype"] = str(tuner.args[2].qpos.dtype)
        out.append(r)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], [tuple(map(float, a.split(","))) for a in sys.argv[2:]])
