"""The compiled Levenberg-Marquardt fit (``Fitter``): the closed loop's residual and its
forward-mode Jacobian, stepped by ``optimistix``."""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from aerobull_jax import sim
from aerobull_jax.identify import windows
from aerobull_jax.identify.model_map import ModelMap
from aerobull_jax.identify.replay import Replay
from aerobull_jax.identify.trace_io import CHANNELS, simulated
from aerobull_jax.params import Params

#: LM steps of the first pass, and of the second (re-weighted, re-centred on the first's
#: estimate: its GN steps are then a small correction)
MAX_STEPS = (30, 10)
#: the tolerances of each pass, in scaled parameters (``UNKNOWNS``' scales) and in the weighted
#: residual: the first pass (Levenberg-Marquardt, from the nominal) only brings the second near; the
#: second (Gauss-Newton from there: a small correction, where the LM's float32 loss rejected its
#: last steps one by one, up to 10 a trace) stops when its next step is under 1e-3 of a scale (10 um
#: of CoM, 0.1 g of mass) and takes that step on the affine model. The first's 1e-2 (0.1 mm) as the
#: last pass's had stopped one of 4 trial vehicles (the validation's first 4) 4 standard errors off.
TOLS = (1e-2, 1e-3)
SOLVERS = ("lm", "gn")
RTOL = ATOL = TOLS[-1]


@dataclasses.dataclass
class Fitter:
    """A compiled fit of one task's traces (one shape): reusable across traces and passes.

    Two programs. The heavy one is the residual with its exact forward-mode Jacobian
    (``jax.jacfwd`` of the closed loop and, on a probe, of its open-loop windows: one tangent
    per parameter), compiled once; the windows run only when a pass asks for them (a
    ``lax.cond`` on one flag of the batch). The light one is the step of
    ``optimistix.LevenbergMarquardt`` (damping, acceptance, termination) or of
    ``optimistix.GaussNewton``, stepped from Python as optimistix documents for interactive solves,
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
    #: the indices of ``names`` that the model map moves: the Jacobian's other columns are zero
    #: (friction without a wall, the ideal vehicle's lag) and cost no tangent
    active: tuple = None

    def __post_init__(self):
        import equinox as eqx
        import lineax as lx
        import optimistix as optx

        rp, p = self.replay, self.params
        # the tip's slide only where there is a wall (it costs the probe's program a tenth of its compile)
        walls = rp.built.idx.tip_pair >= 0
        env = rp.env
        # the sensing and air code is left out of the program (``still``) only where it would change
        # nothing: no sensor delay (the IMU's 2 ms on a real stack) and no drag on the frame (which the
        # flight had, in still air too); otherwise it runs, noiseless and windless
        drag = any(float(getattr(p, f"cd_area_{a}")) != 0.0 for a in "xyz")
        still = int(env.delay) == 0 and int(env.imu_delay) == 0 and not drag
        rollout = sim.make_rollout(rp.built, rp.policy, rp.n_samples, rp.ticks,
                                   fields=("t",) + (("slide",) if walls else ()) + tuple(s for _, s, _, _, _ in CHANNELS),
                                   solver_grad="implicit", still=still)
        mmap = self.mmap
        n_ch = sum(k for _, _, k, _, _ in CHANNELS)
        roll = windows.make_residual(rp.built, p, rp.n_samples, rp.window_ticks) if rp.window_ticks else None

        def residual(z, args, on):
            base, tangents, scale, mask, meas, sigma, w, win = args
            mx = mmap.apply(base, tangents, z * scale * mask)
            d0 = sim.with_tangent(rp.d0, z)
            trace, _ = rollout(mx, p, rp.pp, d0, sim.with_tangent(rp.state0, z), env)
            # and the re-run's own tip slide (m, summed over the phases), for friction's identifiability
            slide = jp.sum(trace["slide"][-1]) if walls else jp.zeros(())
            r = (meas - simulated(trace)) / sigma[:n_ch] * w
            if roll is not None:  # the open-loop windows' roll error: one more channel, 0 where none fits
                # ``on`` is one flag for the whole batch (not vmapped), so the branch not taken costs nothing
                e = jax.lax.cond(on, lambda: roll(mx, win, d0), lambda: jp.zeros(rp.n_samples, r.dtype))
                r = jp.concatenate([r, (-e / sigma[n_ch])[:, None] * w], axis=1)
            return r.ravel(), slide

        active = tuple(range(len(self.names))) if self.active is None else tuple(self.active)
        idx = jp.asarray(active, jp.int32)

        def residual_and_jacobian(z, args, on):
            # the tangents of the parameters the model map moves only; the other columns are zero
            def of_active(za):
                return (lambda o: (o[0], o))(residual(z.at[idx].set(za), args, on))

            Ja, (r, slide) = jax.jacfwd(of_active, has_aux=True)(z[idx])
            return r, jp.zeros(r.shape + z.shape, Ja.dtype).at[:, idx].set(Ja), slide

        # one program per batch of traces (vmapped: on a CPU a batch of 8 evaluates in about twice
        # one's time, the step's small operations amortized), compiled on first use; a large batch is
        # split over the devices (a CPU's cores, ``devices.expose_cpu_cores``); the tangents of one
        # trace stay on one device, where they cost little more than its primal alone
        self._rj = jax.jit(jax.vmap(residual_and_jacobian, in_axes=(0, 0, None)))
        # one trace (a CLI identify's, the suite's): the same program without vmap's batching pass, which
        # took 40 of the 231 s of tracing and compiling it on the 2-core CPU (the estimates move by under
        # 1e-3 of their standard errors: float32 rounding of another program)
        self._rj1 = jax.jit(lambda Z, A, on: jax.tree.map(
            lambda x: x[None], residual_and_jacobian(Z[0], jax.tree.map(lambda a: a[0], A), on)))
        self._devices = jax.devices()
        self._compiled = {}
        self.compile_s = {}  # batch size -> seconds

        def affine(y, lin):
            y0, r0, J0 = lin
            return r0 + J0 @ (y - y0), None

        # z is in units of each parameter's scale: a step of 1e-2 is 0.1 mm of CoM and 1 g of mass,
        # far below the noise; and a weighted residual whose RMS (about 1) moves by under 1%
        tags = frozenset()
        self._solvers = {}

        def solver(tol, kind):
            if (tol, kind) not in self._solvers:
                if kind not in ("lm", "gn"):
                    raise ValueError(f"kind must be 'lm' or 'gn', got {kind!r}")
                if kind == "lm":
                    lm = optx.LevenbergMarquardt(rtol=tol, atol=tol, norm=optx.rms_norm)
                else:  # a least-squares step that takes the pseudo-inverse where a column is zero (mu in free flight)
                    lm = optx.GaussNewton(rtol=tol, atol=tol, norm=optx.rms_norm,
                                          linear_solver=lx.AutoLinearSolver(well_posed=False))
                self._solvers[tol, kind] = (
                    lambda y, lin, f_struct: lm.init(affine, y, lin, {}, f_struct, None, tags),
                    eqx.filter_jit(lambda y, state, lin: lm.step(affine, y, lin, {}, state, tags)))
            return self._solvers[tol, kind]

        self._solver = solver

    def run(self, z0, args, max_steps: int = 30, tol: float = RTOL, kind: str = "lm", windows_on: bool = True):
        """(z, residual, Jacobian at z, steps, converged, the re-run's tip slide at z in m): at most
        ``max_steps`` steps from z0 of ``kind`` (``"lm"`` Levenberg-Marquardt, ``"gn"`` Gauss-Newton),
        to the tolerance ``tol`` (relative and absolute); the open-loop windows' residual (if the
        replay has them) is fitted with ``windows_on``, else left at 0."""
        return self.run_many([z0], [args], max_steps, tol, kind, windows_on)[0]

    def run_many(self, z0s, args_list, max_steps: int = 30, tol: float = RTOL, kind: str = "lm",
                 windows_on: bool = True) -> list:
        """``run`` for several traces of this shape at once, in lockstep: one evaluation of the
        batched program per LM step of all of them (a trace that has finished rides along)."""
        n = len(z0s)
        # a batch of 8 traces a device and more is split over the devices; a smaller one runs on one
        # (its compile is then the single trace's, not the partitioned program's, which took longer here)
        nd = len(self._devices) if n >= 8 * len(self._devices) else 1
        pad = -(-n // nd) * nd  # a whole share per device: the last trace rides along again
        Z = jp.stack([jp.asarray(z0s[min(i, n - 1)]) for i in range(pad)])
        A = jax.tree.map(lambda *x: jp.stack(x), *[args_list[min(i, n - 1)] for i in range(pad)])
        if nd > 1:
            Z, A = jax.device_put((Z, A), NamedSharding(Mesh(np.asarray(self._devices), ("batch",)),
                                                        PartitionSpec("batch")))
        if n not in self._compiled:
            t0 = time.perf_counter()
            self._compiled[n] = (self._rj1 if pad == 1 else self._rj).lower(Z, A, jp.asarray(True)).compile()
            self.compile_s[n] = time.perf_counter() - t0
        compiled = self._compiled[n]
        r_struct, J_struct, _ = (jax.ShapeDtypeStruct(o.shape[1:], o.dtype) for o in compiled.out_info)
        ys = [jp.asarray(z, Z.dtype) for z in z0s]  # each trace's LM, on the default device
        lin = (ys[0], jp.zeros(r_struct.shape, r_struct.dtype), jp.zeros(J_struct.shape, J_struct.dtype))
        init, step = self._solver(tol, kind)
        states = [init(ys[i], lin, r_struct) for i in range(n)]
        best, steps = [None] * n, [0] * n
        done = [None] * n  # converged, once finished
        while not all(d is not None for d in done):
            ye = jp.stack([states[min(i, n - 1)].y_eval for i in range(pad)])
            if nd > 1:
                ye = jax.device_put(ye, Z.sharding)
            R, Jb, S = (np.asarray(x) for x in compiled(ye, A, jp.asarray(bool(windows_on))))
            for i in range(n):
                if done[i] is not None:
                    continue
                st, ye = states[i], states[i].y_eval
                accepted = int(st.num_accepted_steps)
                ys[i], states[i], _ = step(ys[i], st, (ye, jp.asarray(R[i]), jp.asarray(Jb[i])))
                steps[i] += 1
                if int(states[i].num_accepted_steps) > accepted:  # the step accepted ye: y is ye now
                    best[i] = (R[i], Jb[i], S[i])
                # the step criterion of MINPACK's LM (optimistix checks it only on an accepted step):
                # at the noise floor the next proposal moves y by less than the tolerance, float32
                # rounding of the loss rejects it, and the rejections would go on to max_steps for nothing
                y = np.asarray(ys[i])
                dy = np.sqrt(np.mean((np.asarray(states[i].y_eval) - y) ** 2))
                if dy < tol + tol * np.sqrt(np.mean(y ** 2)):
                    done[i] = True
                    if kind == "gn" and best[i] is not None:
                        # the last Gauss-Newton step, under the tolerance, is taken on the affine model (exact
                        # to first order) instead of being evaluated once more: y is its target, the residual
                        # the model's there, the Jacobian the last evaluation's
                        r, J, sl = best[i]
                        y_new = np.asarray(states[i].y_eval)
                        best[i] = (r + J @ (y_new - y).astype(J.dtype), J, sl)
                        ys[i] = jp.asarray(y_new)
                elif bool(states[i].terminate) or steps[i] >= max_steps:
                    done[i] = bool(states[i].terminate)
        return [self._result(ys[i], best[i], steps[i], done[i], i if n > 1 else None) for i in range(n)]

    @staticmethod
    def _result(y, best, steps, converged, which=None):
        if best is None or not np.all(np.isfinite(best[0])):
            of = "" if which is None else f" of trace {which}"
            raise ValueError(f"the closed loop's re-run{of} is not finite at the start: the trace's task cannot be "
                             "re-run from its record")
        r, J, slide = best
        return np.asarray(y), np.asarray(r), np.asarray(J), steps, converged, float(slide)
