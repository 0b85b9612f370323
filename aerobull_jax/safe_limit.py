"""A safe plate limit from identified parameters (the seed's future work: "safely identifying
the maximum CoM displacement").

Quasi-static, as in the project notes: with the back rotors at alpha = 90 deg, the CoM on the
front rotors (x_c = L) needs no friction; past it the tip's friction carries the moment, and
holds up to

    d_max - L = (mu N L0 + (z_t - h_r) N) / (m g),   N the push, here z_t = h_r.

``plate_positions`` turns both into plate positions for a vehicle's parameters: l_90, where
x_c(l) = L, and l_dmax, where x_c(l) = L + (d_max - L). x_c(l) is the compiled model's own
CoM (MuJoCo, the identified masses and CoM offsets). ``limit`` subtracts a margin: twice the
propagated standard error of l_dmax (its gradient by central differences, combined with
the absolute values of the parameters' standard errors, which bounds it whatever their
correlation) and a fixed 5 mm for what the quasi-static model leaves out. The wall's
friction is not identified by a free-flight probe: the limit is for a stated lower bound
``mu_min`` of it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax.params import G, Params

MARGIN_M = 0.005  # m, the fixed part of the margin


def com_x(params: Params, theta: dict, l: float) -> tuple[float, float]:
    """(x of the whole vehicle's CoM in the base frame [m], its mass [kg]) with the plate at l."""
    from aerobull_jax import identify

    m = model_mod.build_spec(params, identify.variant_of(theta, params), wall_contacts=False).compile()
    d = mujoco.MjData(m)
    idx = model_mod.index(m)
    qpos = np.array(m.qpos0)
    qpos[idx.qpos_arm:idx.qpos_arm + 2] = [params.q_stow1, params.q_stow2]
    qpos[idx.qpos_plate] = l
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    base = idx.base_body
    # the root sits at the origin, level: world axes are the base frame's
    return float(d.subtree_com[base][0] - d.xpos[base][0]), float(m.body_subtreemass[base])


def plate_positions(params: Params, theta: dict, mu_min: float, push_N: float) -> dict:
    """l_90 and l_dmax (m) of a vehicle with parameters ``theta`` (``identify.UNKNOWNS`` names)."""
    x0, mass = com_x(params, theta, 0.0)
    x1, _ = com_x(params, theta, 0.1)
    slope = (x1 - x0) / 0.1  # the CoM moves linearly with the plate: m_plate / m
    excess = mu_min * push_N * params.L0 / (mass * G)
    return {"l_90": (params.L - x0) / slope, "l_dmax": (params.L + excess - x0) / slope,
            "d_max_minus_L": excess, "mass": mass}


def limit(params: Params, estimates: dict, std_errors: dict, mu_min: float, push_N: float = 10.0,
          margin_m: float = MARGIN_M) -> dict:
    """The plate limit for eq. (5): l_dmax at the estimate, less 2 standard errors and ``margin_m``."""
    est = {k: v for k, v in estimates.items() if v is not None}
    at = plate_positions(params, est, mu_min, push_N)
    spread = 0.0
    for k, v in est.items():
        s = std_errors.get(k)
        if not s:
            continue
        h = max(1e-4, 0.1 * s)
        hi = plate_positions(params, {**est, k: v + h}, mu_min, push_N)["l_dmax"]
        lo = plate_positions(params, {**est, k: v - h}, mu_min, push_N)["l_dmax"]
        spread += abs((hi - lo) / (2 * h)) * s
    return {**at, "sigma_l_dmax": spread, "l_limit": at["l_dmax"] - 2 * spread - margin_m,
            "mu_min": mu_min, "push_N": push_N, "margin_m": margin_m}

