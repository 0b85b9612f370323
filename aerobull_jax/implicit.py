"""An MJX physics step whose constraint solve is differentiated implicitly.

``step(m, d)`` gives the same primal values as ``mjx.step`` (MJX's own
forward pass, solver iterations included), but its tangents and cotangents
through the constraint solver come from the optimality condition instead of
the unrolled Newton iterations:

The solver minimizes a convex piecewise-quadratic cost c(qacc; theta) whose
gradient g = M qacc - qfrc_smooth - J' f(qacc) vanishes at the solution
qacc*. With the active set of qacc* held, the implicit function theorem gives
dqacc*/dtheta = -H^-1 dg/dtheta, H the cost's Hessian, which is what the
Newton solver factorizes. One Newton step taken from qacc* with qacc* held
constant has exactly that tangent (its primal move is g ~ 0), so

    qacc = qacc* + (s - stop_gradient(s)),    s = -H^-1 g(qacc*; theta)

keeps the primal bit for bit and carries the implicit tangent. The constraint
forces are rebuilt from that qacc the same way.

Why: forward mode through ``mjx.step`` pushes the tangents through every
solver iteration and every line-search trial, and reverse mode cannot go
through the solver's ``while_loop`` at all (MJX 3.17 unrolls it only for
``opt.iterations == 1``). Here the iterations run on constants, so reverse
mode works at the full iteration count and forward mode pays for one Newton
step per physics step.

Limits: like any pathwise gradient through contact, it is the derivative for
the active set of the solution (a contact that is about to open or close
contributes its one-sided derivative); the solver must have converged, which
it has when it stops on ``opt.tolerance`` rather than on ``opt.iterations``.
It relies on ``mujoco.mjx._src.solver`` internals (``Context``,
``_update_constraint``) of mujoco-mjx 3.17; ``check_supported`` says so
clearly if they are missing.
"""

from __future__ import annotations

import jax
from mujoco import mjx

try:  # private: the solver's context (cost, gradient, Newton direction) of mjx 3.17
    from mujoco.mjx._src import solver as _solver
except ImportError:  # pragma: no cover - only with another mujoco-mjx layout
    _solver = None


def check_supported():
    """Raise a one-line error if this mujoco-mjx lacks the solver internals used here."""
    need = ("Context", "solve", "_update_constraint")
    if _solver is None or not all(hasattr(_solver, n) for n in need):
        raise RuntimeError("implicit solver gradients need mujoco-mjx 3.17's solver internals "
                           "(mujoco.mjx._src.solver.Context); use the unrolled solver instead")
    if not hasattr(_solver.Context, "create"):
        raise RuntimeError("mujoco.mjx._src.solver.Context.create is missing; use the unrolled solver")


def _tangent_only(primal, x):
    """``primal``'s value with ``x``'s derivative (x and primal agree to rounding)."""
    return jax.lax.stop_gradient(primal) + (x - jax.lax.stop_gradient(x))


def solve(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx._src.solver.solve`` with the implicit derivative (see the module docstring)."""
    sg = jax.lax.stop_gradient
    # The iterations see constants only: no tangent in the while_loop, no tape.
    star = _solver.solve(sg(m), sg(d))
    qacc_star = sg(star.qacc)
    ctx = _solver.Context.create(m, d.replace(qacc=qacc_star))  # g and s = -H^-1 g at qacc*
    qacc = _tangent_only(qacc_star, qacc_star + ctx.search)
    ctx = _solver.Context.create(m, d.replace(qacc=qacc), grad=False)  # forces at that qacc
    return d.tree_replace({
        "qacc": qacc,
        "qfrc_constraint": _tangent_only(star.qfrc_constraint, ctx.qfrc_constraint),
        "_impl.efc_force": _tangent_only(star._impl.efc_force, ctx.efc_force),
    })


def forward(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.forward`` with ``solve`` above in place of MJX's solver."""
    d = mjx.fwd_position(m, d)
    d = mjx.sensor_pos(m, d)
    d = mjx.fwd_velocity(m, d)
    d = mjx.sensor_vel(m, d)
    d = mjx.fwd_actuation(m, d)
    d = mjx.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        return d.replace(qacc=d.qacc_smooth)
    d = solve(m, d)
    return mjx.sensor_acc(m, d)


def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.step`` (Euler integrator) with implicit solver derivatives."""
    if m.opt.integrator != mjx.IntegratorType.EULER:
        raise ValueError("implicit.step supports the Euler integrator only (the MJCF's)")
    return mjx.euler(m, forward(m, d))
