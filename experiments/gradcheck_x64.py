"""Float64 gradient check of the tuning objective, in its own
process (jax_enable_x64 is process-wide). Prints one JSON line. A manual check
(the suite checks float32 at h = 0.01 in-process, tests/test_tuning.py).

    python experiments/gradcheck_x64.py fwd|rev[:implicit|:unrolled] [K_ALPHA,K_ALPHA_I ...]

The solver derivative is implicit unless ``:unrolled`` is given. Without points:
all of POINTS in forward mode, the default point in reverse mode. In forward mode
it also checks, with the same compiled functions, that a sample that blows up
scores the failure penalty with a finite gradient, and that a step against the
gradient lowers the loss as much as the gradient says.
"""

import json
import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jp  # noqa: E402
import numpy as np  # noqa: E402

from aerobull_jax import sweeps, tuning  # noqa: E402

#: the default gains and two other points, in (k_alpha, k_alpha_i). Not (0.03, 0.1): there
#: the plate runs 11 mm past L, the tilt saturates, and the pathwise gradient is off (README).
#: Not near the optimum either, e.g. (0.07, 0.08): there |g| is 0.007 and its relative error 7%.
POINTS = ((0.05, 0.085), (0.1, 0.07))
# Two frictions, and a horizon long enough for the gains to matter: 4.5 s of approach
# and press, then the rate-limited ramp of the plate, then the settling they shape.
SPEC = sweeps.SweepSpec(table={"mu": [0.35, 0.7]}, duration=13.0)


def mask_check(tuner, theta, grad):
    """Sample 1 blows up (a NaN in its initial state): it must score the failure penalty,
    with a finite gradient, which must then be half of sample 0's alone."""
    clean = tuner.evaluate(theta)
    mx, pp, d0, env = tuner.args
    tuner.args = (mx, pp, d0.replace(qpos=d0.qpos.at[1, 0].set(jp.nan)), env)
    try:
        loss, g, aux = tuner.value_and_grad(theta)
    finally:
        tuner.args = (mx, pp, d0, env)
    return {"failed": aux["failed"].tolist(), "loss": loss, "grad": g.tolist(), "penalty": tuner.penalty,
            "clean_total_0": float(clean["terms"]["total"][0]), "clean_grad": list(map(float, grad))}


def descent_check(tuner, theta, grad, eta=0.05):
    """A step of eta (in log-gain) against the gradient lowers the loss by about eta |g|."""
    g = np.asarray(grad)
    step = -eta * g / np.linalg.norm(g)
    return {"loss0": tuner.loss(theta), "loss1": tuner.loss(np.asarray(theta) + step), "eta": eta,
            "grad_norm": float(np.linalg.norm(g))}


def main(name, points=None):
    mode, _, solver_grad = name.partition(":")
    tuner = tuning.Tuner(SPEC, mode=mode, solver_grad=solver_grad or "implicit")
    out = []
    # reverse mode: the default point only (it must agree with forward mode there)
    for k in points or (POINTS if mode == "fwd" else POINTS[:1]):
        r = tuner.fd_check(tuning.theta_of(*k), h=1e-3)
        r["gains"] = k
        r["dtype"] = str(tuner.args[2].qpos.dtype)
        out.append(r)
    theta0 = tuning.theta_of(*POINTS[0])
    extra = {}
    if mode == "fwd":
        extra["mask"] = mask_check(tuner, theta0, out[0]["grad"])
        extra["descent"] = descent_check(tuner, theta0, out[0]["grad"])
    print(json.dumps({"checks": out, **extra}))


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    main(sys.argv[1], [tuple(map(float, a.split(","))) for a in sys.argv[2:]])
