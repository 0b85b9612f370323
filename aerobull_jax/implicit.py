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
``step_info`` says, per step, whether either happened; the tuner counts both,
and drops the gradient of a sample with an unconverged step (``tuning``).
It relies on ``mujoco.mjx._src.solver`` internals (``Context``,
``_update_constraint``) of mujoco-mjx 3.17; ``check_supported`` says so
clearly if they are missing.
"""

from __future__ import annotations

import jax
from aerobull_jax._mjx import mjx

try:  # private: the solver's context (cost, gradient, Newton direction) of mjx 3.17
    from mujoco.mjx._src import solver as _solver
except ImportError:  # pragma: no cover - only with another mujoco-mjx layout
    _solver = None


def check_supported():
    """Raise a one-line error if this mujoco-mjx lacks the solver internals used here."""
    need = ("Context", "solve", "_update_constraint", "_update_gradient", "_linesearch", "_rescale")
    if _solver is None or not all(hasattr(_solver, n) for n in need):
        raise RuntimeError("implicit solver gradients need mujoco-mjx 3.17's solver internals "
                           "(mujoco.mjx._src.solver.Context); use the unrolled solver instead")
    if not hasattr(_solver.Context, "create"):
        raise RuntimeError("mujoco.mjx._src.solver.Context.create is missing; use the unrolled solver")


def check_solver_grad(mj_model, solver_grad: str) -> None:
    """Refuse derivatives through the unrolled solver on an elliptic cone, in one line.

    There mjx.step's own forward-mode tangent is NaN (mujoco-mjx 3.x; tests/test_implicit.py
    watches for a fix); the implicit derivative is exact on both cones
    (experiments/results/cone_derivatives.json)."""
    import mujoco

    if solver_grad == "unrolled" and mj_model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        raise ValueError("--solver-grad unrolled: mjx.step's derivative through the solver's iterations is NaN on "
                         "the model's elliptic friction cone; use --solver-grad implicit (exact on both cones)")


def _tangent_only(primal, x):
    """``primal``'s value with ``x``'s derivative (x and primal agree to rounding)."""
    return jax.lax.stop_gradient(primal) + (x - jax.lax.stop_gradient(x))


def _solve_counted(m: mjx.Model, d: mjx.Data):
    """``mjx._src.solver.solve`` (3.17) step for step, also returning how it stopped.

    The same functions in the same order as MJX's ``solve``, so the result is bit
    for bit MJX's. ``converged`` is MJX's own stopping test without its iteration
    cap (the cost's improvement or its gradient under ``opt.tolerance``);
    ``warm_active`` is the active set at the start of the iterations.
    """
    S = _solver

    def stop(ctx):
        improvement = S._rescale(m, d, ctx.prev_cost - ctx.cost)
        gradient = S._rescale(m, d, S.math.norm(ctx.grad))
        return (improvement < m.opt.tolerance) | (gradient < m.opt.tolerance)

    def cond(ctx):
        return ~((ctx.solver_niter >= m.opt.iterations) | stop(ctx))

    def body(ctx):
        ctx = S._linesearch(m, d, ctx)
        prev_grad, prev_Mgrad = ctx.grad, ctx.Mgrad  # noqa: N806
        ctx = S._update_constraint(m, d, ctx)
        ctx = S._update_gradient(m, d, ctx)
        if m.opt.solver == S.SolverType.NEWTON:
            search = -ctx.Mgrad
        else:  # polak-ribiere
            beta = jax.numpy.dot(ctx.grad, ctx.Mgrad - prev_Mgrad)
            beta = beta / jax.numpy.maximum(S.mujoco.mjMINVAL, jax.numpy.dot(prev_grad, prev_Mgrad))
            search = -ctx.Mgrad + jax.numpy.maximum(0, beta) * ctx.search
        return ctx.replace(search=search, solver_niter=ctx.solver_niter + 1)

    qacc = d.qacc_smooth
    if not m.opt.disableflags & S.DisableBit.WARMSTART:
        warm = S.Context.create(m, d.replace(qacc=d.qacc_warmstart), grad=False)
        smth = S.Context.create(m, d.replace(qacc=d.qacc_smooth), grad=False)
        qacc = jax.numpy.where(warm.cost < smth.cost, d.qacc_warmstart, d.qacc_smooth)
    d = d.replace(qacc=qacc)
    ctx = S.Context.create(m, d)
    warm_active = ctx.active
    if m.opt.iterations == 1:
        ctx = body(ctx)
    else:
        ctx = jax.lax.while_loop(cond, body, ctx)
    d = d.tree_replace({"qfrc_constraint": ctx.qfrc_constraint, "qacc": ctx.qacc,
                        "_impl.efc_force": ctx.efc_force})
    return d, stop(ctx), warm_active


def solve(m: mjx.Model, d: mjx.Data):
    """``mjx._src.solver.solve`` with the implicit derivative (see the module docstring).

    Returns (data, info): ``info["unconverged"]`` is 1 if the solver stopped at its
    iteration cap without meeting its tolerance (the optimality condition, and so
    the tangent, is then only approximate); ``info["active_changed"]`` is 1 if the
    active constraint rows at the solution differ from those at the warm start
    (a contact opened, closed or slid within the step: the tangent is that of the
    new active set, one-sided at the switch).
    """
    sg = jax.lax.stop_gradient
    # The iterations see constants only: no tangent in the while_loop, no tape.
    star, converged, warm_active = _solve_counted(sg(m), sg(d))
    qacc_star = sg(star.qacc)
    ctx = _solver.Context.create(m, d.replace(qacc=qacc_star))  # g and s = -H^-1 g at qacc*
    qacc = _tangent_only(qacc_star, qacc_star + ctx.search)
    changed = jax.numpy.any(sg(ctx.active) != warm_active)
    ctx = _solver.Context.create(m, d.replace(qacc=qacc), grad=False)  # forces at that qacc
    d = d.tree_replace({
        "qacc": qacc,
        "qfrc_constraint": _tangent_only(star.qfrc_constraint, ctx.qfrc_constraint),
        "_impl.efc_force": _tangent_only(star._impl.efc_force, ctx.efc_force),
    })
    info = {"unconverged": (~converged).astype(jax.numpy.int32), "active_changed": changed.astype(jax.numpy.int32)}
    return d, info


NO_INFO = {"unconverged": 0, "active_changed": 0}


def forward(m: mjx.Model, d: mjx.Data):
    """``mjx.forward`` with ``solve`` above in place of MJX's solver; returns (data, info)."""
    d = mjx.fwd_position(m, d)
    d = mjx.sensor_pos(m, d)
    d = mjx.fwd_velocity(m, d)
    d = mjx.sensor_vel(m, d)
    d = mjx.fwd_actuation(m, d)
    d = mjx.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        return d.replace(qacc=d.qacc_smooth), {k: jax.numpy.int32(v) for k, v in NO_INFO.items()}
    d, info = solve(m, d)
    return mjx.sensor_acc(m, d), info


def step_info(m: mjx.Model, d: mjx.Data):
    """``mjx.step`` (Euler integrator) with implicit solver derivatives; returns (data, info)."""
    if m.opt.integrator != mjx.IntegratorType.EULER:
        raise ValueError("implicit.step supports the Euler integrator only (the MJCF's)")
    d, info = forward(m, d)
    return mjx.euler(m, d), info


def step(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.step`` (Euler integrator) with implicit solver derivatives."""
    return step_info(m, d)[0]
