"""The compiled Levenberg-Marquardt fit (``Fitter``): the closed loop's residual and its
forward-mode Jacobian, stepped by ``optimistix``."""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import sim
from aerobull_jax.identify.model_map import ModelMap
from aerobull_jax.identify.replay import Replay
from aerobull_jax.identify.trace_io import CHANNELS, simulated
from aerobull_jax.params import Params

#: LM steps of the first pass, and of the second (re-weighted, re-centred on the first's
#: estimate: its GN steps are then a small correction)
MAX_STEPS = (30, 10)
#: the LM's tolerances, in scaled parameters (``UNKNOWNS``' scales) and in the weighted residual
RTOL = ATOL = 1e-2


@dataclasses.dataclass
class Fitter:
    """A compiled fit of one task's traces (one shape): reusable across traces and passes.

    Two programs. The heavy one is the residual with its exact forward-mode Jacobian
    (``jax.jacfwd`` of the closed loop: one tangent per parameter), compiled once. The
    light one is ``optimistix.LevenbergMarquardt``'s own step (damping, acceptance,
    termination), stepped from Python as optimistix documents for interactive solves,
    on the affine model ``r + J (y - y_eval)`` of the heavy program's output at the
    step's evaluation point: the model is exact there, so each step sees the true
    residual and Jacobian, one heavy evaluation per step, as a jitted
    ``optx.least_squares`` would; but the rollout is not traced a second and third time
    inside the solver's loop (which had doubled the compile).
    """

    replay: Replay
    params: Params
    names: tuple
    mmap: ModelMap

    def __post_init__(self):
        import equinox as eqx
        import optimistix as optx

        rp, p = self.replay, self.params
        # the tip's slide only where there is a wall (it costs the probe's program a tenth of its compile)
        walls = rp.built.idx.tip_pair >= 0
        rollout = sim.make_rollout(rp.built, rp.policy, rp.n_samples, rp.ticks,
                                   fields=("t",) + (("slide",) if walls else ()) + tuple(s for _, s, _, _, _ in CHANNELS),
                                   solver_grad="implicit", still=True)
        env = sim.Env.quiet()
        mmap = self.mmap

        def residual(z, args):
            base, tangents, scale, mask, meas, sigma, w = args
            mx = mmap.apply(base, tangents, z * scale * mask)
            trace, _ = rollout(mx, p, rp.pp, sim.with_tangent(rp.d0, z), sim.with_tangent(rp.state0, z), env)
            # and the re-run's own tip slide (m, summed over the phases), for friction's identifiability
            slide = jp.sum(trace["slide"][-1]) if walls else jp.zeros(())
            return ((meas - simulated(trace)) / sigma * w).ravel(), slide

        def residual_and_jacobian(z, args):
            J, (r, slide) = jax.jacfwd(lambda zz: (lambda o: (o[0], o))(residual(zz, args)), has_aux=True)(z)
            return r, J, slide

        self._rj = jax.jit(residual_and_jacobian)
        self._compiled = None
        self.compile_s = None

        def affine(y, lin):
            y0, r0, J0 = lin
            return r0 + J0 @ (y - y0), None

        # z is in units of each parameter's scale: a step of 1e-2 is 0.1 mm of CoM and 1 g of mass,
        # far below the noise; and a weighted residual whose RMS (about 1) moves by under 1%
        solver = optx.LevenbergMarquardt(rtol=RTOL, atol=ATOL, norm=optx.rms_norm)
        tags = frozenset()
        self._init = lambda y, lin, f_struct: solver.init(affine, y, lin, {}, f_struct, None, tags)
        self._step = eqx.filter_jit(lambda y, state, lin: solver.step(affine, y, lin, {}, state, tags))

    def run(self, z0, args, max_steps: int = 30):
        """(z, residual, Jacobian at z, steps, converged, the re-run's tip slide at z in m): at most
        ``max_steps`` LM steps from z0."""
        z0 = jp.asarray(z0)
        if self._compiled is None:
            t0 = time.perf_counter()
            self._compiled = self._rj.lower(z0, args).compile()
            self.compile_s = time.perf_counter() - t0
        r_struct, J_struct, _ = self._compiled.out_info
        lin = (z0, jp.zeros(r_struct.shape, r_struct.dtype), jp.zeros(J_struct.shape, J_struct.dtype))
        state = self._init(z0, lin, jax.ShapeDtypeStruct(r_struct.shape, r_struct.dtype))
        y, best, steps = z0, None, 0
        while steps < max_steps and not bool(state.terminate):
            ye = state.y_eval
            r, J, slide = self._compiled(ye, args)
            accepted = int(state.num_accepted_steps)
            y, state, _ = self._step(y, state, (ye, r, J))
            steps += 1
            if int(state.num_accepted_steps) > accepted:  # the step accepted ye: y is ye now
                best = (r, J, slide)
            # the step criterion of MINPACK's LM (optimistix checks it only on an accepted step): at
            # the noise floor the next proposal moves y by less than the tolerance, float32 rounding
            # of the loss rejects it, and the rejections would go on to max_steps for nothing
            dy = np.sqrt(np.mean((np.asarray(state.y_eval) - np.asarray(y)) ** 2))
            if dy < ATOL + RTOL * np.sqrt(np.mean(np.asarray(y) ** 2)):
                return self._result(y, best, steps, True)
        return self._result(y, best, steps, bool(state.terminate))

    @staticmethod
    def _result(y, best, steps, converged):
        if best is None or not np.all(np.isfinite(best[0])):
            raise ValueError("the closed loop's re-run is not finite at the start: the trace's task cannot be "
                             "re-run from its record")
        r, J, slide = best
        return np.asarray(y), np.asarray(r), np.asarray(J), steps, converged, float(slide)
