"""The posture of least rotor power for a push (statics, beyond the seed's future work).

The seed asks how wall friction could save energy. In the body's x-z plane, about the CoM
(``../shared/notes/quasi-static.md``, re-derived here), a push N against the wall with the
back group at tilt alpha and a friction load f carried by the tip (up, along +z) balances when

    x:       T sin(alpha) = N
    z:       F + T cos(alpha) + f = m g
    moment:  (L - d) F - (L + d) T cos(alpha) + (L + L0 - d) f = 0

(F the front group's thrust, T the back group's, d the CoM's offset; the rotors and the tip at
one height ``h_r``, so the push makes no moment). Given alpha and f, the three fix T, F and

    d = (L m g - 2 L N cot(alpha) + L0 f) / (m g),    l = (m / m_S) d    (eq. (4)).

Each group's four rotors share its thrust, and the power is ``energy.rotor_power`` of each
rotor. With alpha held, more friction load lowers F and leaves T alone, so the power falls
with f wherever F > 0: the least power at a tilt takes the largest f that the limits allow,

    f(alpha) = min(margin mu N, the stroke's limit l <= l_max, F >= 0),

and it must stay above the least f that keeps l >= 0 and F <= 4 u_max. What is left is one
variable: alpha, between the back group's thrust limit (T <= 4 u_max) and ``alpha_max``
(90 deg), minimised with optimistix's BFGS from a few starts on exact JAX gradients
(``optimal``). Tilts where the bounds on f cross are infeasible and carry a penalty. The power
is flat at the optimum, so in float32 the tilt is found to about 0.01 deg and l to about
0.1 mm (rewriting the same formulas moved them that much), the power to about 1e-5.

``margin`` is the share of the friction cone the posture may use (0.8: 20% held back for a
gust or a mis-estimated mu). The seed's posture (alpha = 90 deg, no friction load, CoM on the
front rotors) and the plate at home (l = 0, no friction load) are set beside it (``postures``).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jp
import optimistix as optx

from aerobull_jax import energy, statics
from aerobull_jax.params import G, Params

#: the share of the friction cone a posture may load (0.8 of mu N)
MARGIN = 0.8
#: the starts of the search, as fractions of the tilt range
STARTS = (0.2, 0.5, 0.8)
#: W per N^2 of crossed friction bounds: a crossing of v N pays PENALTY v^2, against the few tens of
#: W per N the power falls with f, so the optimum crosses by under 1e-6 N
PENALTY = 1e8


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Posture:
    """A static posture: tilt alpha (rad), front and back group thrusts F, T (N), the tip's
    friction load f (N, + up), the CoM offset d and plate position l (m), the rotors' electrical
    power (W) and whether every limit holds (``feasible``)."""

    alpha: jax.Array
    F: jax.Array
    T: jax.Array
    f: jax.Array
    d: jax.Array
    l: jax.Array
    power: jax.Array
    feasible: jax.Array


def _cot(alpha):
    return jp.cos(alpha) / jp.sin(alpha)


def _free(p: Params, push, alpha):
    """(F, d) with no friction load at tilt ``alpha``: the z and moment balances. A load f takes
    f from F and adds L0 f / (m g) to d (both affine in f: ``at`` and ``friction_bounds``)."""
    mg = p.m * G
    return mg - push * _cot(alpha), (p.L * mg - 2.0 * p.L * push * _cot(alpha)) / mg


def at(p: Params, push, alpha, f, model: energy.PowerModel = energy.PowerModel()) -> Posture:
    """The posture with tilt ``alpha`` (rad) and friction load ``f`` (N) pushing ``push`` (N)."""
    F0, d0 = _free(p, push, alpha)
    T, F, d = push / jp.sin(alpha), F0 - f, d0 + p.L0 * f / (p.m * G)
    l = statics.l_for_d(d, p.m_S, p.m)
    power = 4.0 * energy.rotor_power(model, F / 4.0) + 4.0 * energy.rotor_power(model, T / 4.0)
    tol = 1e-6
    feasible = ((F >= -tol) & (F <= 4 * p.u_max + tol) & (T <= 4 * p.u_max + tol)
                & (l >= -tol) & (l <= p.l_max + tol))
    return Posture(alpha=alpha, F=F, T=T, f=f, d=d, l=l, power=power, feasible=feasible)


def friction_bounds(p: Params, push, mu, alpha, margin=MARGIN):
    """(least, largest) friction load f (N) at tilt ``alpha`` that the limits allow: the friction
    cone's share, l in [0, l_max] and F in [0, 4 u_max]."""
    F0, d0 = _free(p, push, alpha)
    f_at_d = lambda d: (d - d0) * p.m * G / p.L0  # noqa: E731 - the load that puts the CoM at d
    cone = margin * mu * push
    hi = jp.minimum(jp.minimum(cone, f_at_d(statics.d_from_l(p.l_max, p.m_S, p.m))), F0)
    lo = jp.maximum(jp.maximum(-cone, f_at_d(0.0)), F0 - 4 * p.u_max)
    return lo, hi


def tilt_range(p: Params, push):
    """(least, largest) tilt (rad): the back group's thrust limit, and the servo's ``alpha_max``."""
    return jp.arcsin(jp.minimum(push / (4 * p.u_max), 1.0)), jp.asarray(p.alpha_max)


def _alpha(p, push, s):
    lo, hi = tilt_range(p, push)
    return lo + (hi - lo) * jax.nn.sigmoid(s)


def optimal(p: Params, push, mu, margin=MARGIN, model: energy.PowerModel = energy.PowerModel()) -> Posture:
    """The posture of least power pushing ``push`` (N) on a wall of friction ``mu``, loading at
    most ``margin`` of the friction cone (module docstring). Scalars in; vmap it for arrays."""
    push, mu = jp.asarray(push, dtype=float), jp.asarray(mu, dtype=float)
    solver = optx.BFGS(rtol=1e-7, atol=1e-7)

    # p and the power model are constants of the program (the model's k is a Python float)
    def cost(s, args):
        push, mu, margin = args
        a = _alpha(p, push, s)
        lo, hi = friction_bounds(p, push, mu, a, margin)
        return at(p, push, a, hi, model).power + PENALTY * jp.maximum(lo - hi, 0.0) ** 2

    args = (push, mu, jp.asarray(margin, dtype=float))

    def from_start(frac):
        s0 = jp.log(frac / (1 - frac)) * jp.ones(())
        sol = optx.minimise(cost, solver, s0, args, max_steps=256, throw=False)
        return sol.value, sol.result == optx.RESULTS.successful

    s, ok = jax.vmap(from_start)(jp.asarray(STARTS))
    i = jp.argmin(jax.vmap(lambda x: cost(x, args))(s))
    a = _alpha(p, push, s[i])
    lo, hi = friction_bounds(p, push, mu, a, margin)
    best = at(p, push, a, hi, model)
    # feasible: at()'s limits, the friction cone's share, the bounds on f not crossed, and the search
    # that found it converged (a run stopped at max_steps is not reported as an optimum)
    return dataclasses.replace(best, feasible=best.feasible & (jp.abs(hi) <= margin * mu * push + 1e-5)
                               & (lo <= hi + 1e-5) & ok[i])


def postures(p: Params, push, model: energy.PowerModel = energy.PowerModel()) -> dict:
    """The seed's posture (alpha = alpha_max, 90 deg, no friction load: d = L) and the plate at home
    (l = 0, no friction load: tan(alpha) = 2 N / m g), pushing ``push`` (N)."""
    push = jp.asarray(push, dtype=float)
    home = jp.arctan(2.0 * push / (p.m * G))
    return {"alpha_90": at(p, push, jp.asarray(p.alpha_max), jp.zeros(()), model),
            "l_0": at(p, push, home, jp.zeros(()), model)}


def path(p: Params, push: float, points: int, mu_max: float = 1.0,
         model: energy.PowerModel = energy.PowerModel()) -> dict:
    """The friction probe's path (``control.friction_probe``): the optimum for each friction capacity
    s (N, the cone's share ``margin mu push`` that the optimum may load) from 0 up to where the
    stroke or the thrust stops the load growing (at most ``mu_max push``), ``points`` of them: {"s",
    "f" (the load), "l" (the plate), "alpha"} (NumPy, N, N, m, rad). Only the capacity matters, so
    one table serves every mu and margin."""
    import numpy as np

    fine = np.linspace(0.0, mu_max * push, 4 * points + 1)
    grid = jax.jit(jax.vmap(lambda s: optimal(p, push, s / push, 1.0, model)))
    best = jax.tree.map(np.asarray, grid(jp.asarray(fine[1:], dtype=float)))
    # the path ends where the load stops following the capacity (the stroke's or a thrust limit)
    follows = best.feasible & (best.f >= fine[1:] - 1e-3 * push)
    k = len(follows) if follows.all() else int(np.argmin(follows))  # the first capacity that it does not follow
    s_end = float(fine[max(k, 1)])  # fine[k] is fine[1:][k - 1], the last that it follows
    s = np.linspace(0.0, s_end, points)
    at_s = jax.tree.map(np.asarray, grid(jp.asarray(np.maximum(s, 1e-6), dtype=float)))
    return {"s": s, "f": np.minimum(at_s.f, s), "l": np.maximum(at_s.l, 0.0), "alpha": at_s.alpha}


#: N, the pushes of ``table``; and its wall frictions
PUSHES = (5.0, 10.0, 15.0)
MUS = tuple(round(0.1 + 0.05 * i, 2) for i in range(19))  # 0.1 .. 1.0


def table(p: Params, pushes=PUSHES, mus=MUS, margin=MARGIN, model: energy.PowerModel = energy.PowerModel()) -> dict:
    """The least-power posture at each (push, mu), and the two reference postures at each push:
    {push: {"mu", "power_W", "alpha_deg", "l_m", "d_m", "f_N", "F_N", "T_N", "feasible": lists over
    mu; "l_0", "alpha_90": {"power_W", "alpha_deg", "l_m"}}}, with "hover_W" (8 rotors, m g)."""
    import numpy as np

    grid = jax.jit(jax.vmap(jax.vmap(lambda f, mu: optimal(p, f, mu, margin, model), (None, 0)), (0, None)))
    best = jax.tree.map(np.asarray, grid(jp.asarray(pushes, dtype=float), jp.asarray(mus, dtype=float)))
    out = {"hover_W": energy.hover_power(model, p.m * G), "margin": margin, "mus": list(mus)}
    for i, push in enumerate(pushes):
        row = {"power_W": best.power[i], "alpha_deg": np.degrees(best.alpha[i]), "l_m": best.l[i], "d_m": best.d[i],
               "f_N": best.f[i], "F_N": best.F[i], "T_N": best.T[i]}
        ref = postures(p, push, model)
        out[f"{push:g}"] = {**{k: [float(x) for x in v] for k, v in row.items()},
                            "feasible": [bool(x) for x in best.feasible[i]],
                            **{name: {"power_W": float(r.power), "alpha_deg": math.degrees(float(r.alpha)),
                                      "l_m": float(r.l)} for name, r in ref.items()}}
    return out
