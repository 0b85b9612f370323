"""Float64 gradient check of the tuning objective, run by tests/test_tuning.py in its own
process (jax_enable_x64 is process-wide). Prints one JSON line.

    python tests/gradcheck_x64.py fwd|rev[:implicit|:unrolled] [K_ALPHA,K_ALPHA_I ...]

The solver derivative is implicit unless ``:unrolled`` is given. Without points:
all of POINTS. In forward mode it also checks that a sample that blows up is
masked out of the loss and the gradient (the same compiled functions).
"""

import json
import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jp  # noqa: E402

from aerobull_jax import sweeps, tuning  # noqa: E402

#: the default gains and two other points, in (k_alpha, k_alpha_i). Not (0.03, 0.1): there
#: the plate runs 11 mm past L, the tilt saturates, and the pathwise gradient is off (README).
#: Not near the optimum either, e.g. (0.07, 0.08): there |g| is 0.007 and its relative error 7%.
POINTS = ((0.05, 0.085), (0.1, 0.07), (0.07, 0.09))
# Two frictions, and a horizon long enough for the gains to matter: 4.5 s of approach
# and press, then the rate-limited ramp of the plate, then the settling they shape.
SPEC = sweeps.SweepSpec(table={"mu": [0.35, 0.7]}, duration=13.0)


def mask_check(tuner, theta):
    """Sample 1 blows up (a NaN in its initial state): it must be masked out of the loss
    and the gradient, which must then equal those of sample 0 alone."""
    clean = tuner.evaluate(theta)
    mx, pp, d0 = tuner.args
    tuner.args = (mx, pp, d0.replace(qpos=d0.qpos.at[1, 0].set(jp.nan)))
    try:
        loss, g, aux = tuner.value_and_grad(theta)
    finally:
        tuner.args = (mx, pp, d0)
    return {"ok": aux["ok"].tolist(), "loss": loss, "grad": g.tolist(),
            "clean_total_0": float(clean["terms"]["total"][0])}


def main(name, points=None):
    mode, _, solver_grad = name.partition(":")
    tuner = tuning.Tuner(SPEC, mode=mode, solver_grad=solver_grad or "implicit")
    out = []
    for k in points or POINTS:
        r = tuner.fd_check(tuning.theta_of(*k), h=1e-3)
        r["gains"] = k
        r["dtype"] = str(tuner.args[2].qpos.dtype)
        out.append(r)
    mask = mask_check(tuner, tuning.theta_of(*POINTS[0])) if mode == "fwd" else None
    print(json.dumps({"checks": out, "mask": mask}))


if __name__ == "__main__":
    main(sys.argv[1], [tuple(map(float, a.split(","))) for a in sys.argv[2:]])
