"""Identify the vehicle's physical parameters from a recorded trace, with honest uncertainty.

The model: the recorded manoeuvre is **re-run in closed loop** on MJX (the same
controller, the same set-points, the same start), for candidate parameters, and
compared with what the vehicle logged: its sensors' readings and its thrust
commands. Why not an open-loop replay of the recorded controls: a hovering
multirotor is unstable open loop, so a replay drifts away within a fraction of
a second, and only short windows restarted from noisy measured states can be
fitted (that is what ``mujoco.sysid`` does; ``experiments/identify_peer.py``
compares). In closed loop the controller keeps the simulated vehicle beside the
measured one for the whole trace, and the parameters show where they act on a
real flight: in the thrusts that hold the vehicle level (CoM offsets), in the
mean thrust (mass), and in how both change as the plate moves (plate mass).

The fit: Levenberg-Marquardt (``optimistix``) on the weighted residuals, in
scaled parameters, with the Jacobian from forward-mode differentiation of the
whole closed loop (one ``jax.jacfwd`` per step: one tangent per parameter). The
model's dependence on the parameters is made differentiable by an affine map
of the compiled model (``ModelMap``): MuJoCo compiles the variants, so derived
constants stay right, and the map is exact for the fields that are linear in
the parameters (masses, CoM positions, friction, the rotors' time constant). It
is re-centred on the estimate for a second pass, which also re-weights each
channel by its residual's RMS.

The uncertainty: residuals of a closed loop driven by sensor noise are
correlated in time, so the plain Gauss-Newton (Laplace) covariance
``s^2 (J^T J)^-1`` is too confident. The covariance given is the sandwich
``H^-1 M H^-1`` with ``H = J^T J`` and ``M`` the Newey-West (Bartlett) estimate of
the score's long-run covariance, its bandwidth read from the score's
autocorrelation. Both are reported. A parameter is **identifiable** when the
trace moves it at all (its Jacobian column is not numerically zero) and its 95%
interval is narrower than its ``scale`` (``UNKNOWNS``); otherwise it gets no
estimate, and the report says why. The scaled Jacobian's singular values and
its weakest directions are reported too.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim
from aerobull_jax._mjx import mjx
from aerobull_jax.control.cascade import Gains
from aerobull_jax.params import Params
from aerobull_jax.tasks import probe, task1


@dataclasses.dataclass(frozen=True)
class Unknown:
    """A parameter ``identify`` can estimate: its unit, its scale (the size of error that
    matters, which also sets ``identifiable``), its bounds and the compile step of its
    model tangent."""

    unit: str
    nominal: float
    scale: float
    lo: float
    hi: float
    step: float
    doc: str


#: The parameters ``identify`` can estimate (``model.Variant``'s fields of the same name).
UNKNOWNS = {
    "com_offset_x": Unknown("m", 0.0, 0.01, -0.05, 0.05, 1e-3, "base CoM error along x_B"),
    "com_offset_y": Unknown("m", 0.0, 0.01, -0.05, 0.05, 1e-3, "base CoM error along y_B"),
    "plate_mass_error": Unknown("kg", 0.0, 0.1, -0.5, 0.5, 1e-2, "plate heavier (+) or lighter (-) than m_S"),
    "extra_mass": Unknown("kg", 0.0, 0.1, -0.5, 1.0, 1e-2, "unmodelled payload at the base CoM (< 0: lighter)"),
    "mu": Unknown("-", 0.5, 0.2, 1e-3, 2.0, 1e-2, "tip/wall friction"),
    "motor_tau": Unknown("s", Params().motor_tau, 0.01, 0.005, 0.2, 1e-3, "the rotors' thrust time constant"),
}
DEFAULT_UNKNOWNS = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "mu", "motor_tau")

#: The fitted channels: (trace field of the measurement, trace field of the simulation, its
#: columns, the first-pass weight's scale (the sensor's noise at S = 1, or a thrust step), unit).
CHANNELS = (
    ("meas_p", "p", 3, 0.002, "m"),
    ("meas_rpy", "rpy", 3, 0.0035, "rad"),
    ("meas_l", "l", 1, 1e-4, "m"),
    ("meas_alpha", "alpha", 1, 0.0017, "rad"),
    ("thrust", "thrust", 8, 0.1, "N"),
)
CHANNEL_NAMES = tuple(f"{m}[{j}]" if n > 1 else m for m, _, n, _, _ in CHANNELS for j in range(n))
Z95 = 1.959963984540054
#: LM steps of the first pass, and of the second (re-weighted, re-centred on the first's
#: estimate: its GN steps are then a small correction)
MAX_STEPS = (30, 10)
#: the LM's tolerances, in scaled parameters (``UNKNOWNS``' scales) and in the weighted residual
RTOL = ATOL = 1e-2


# ----------------------------------------------------------------------------- traces
def save_trace(path: str, trace: dict, meta: dict) -> str:
    """A trace as ``*.npz`` with its ``meta`` (the task and its settings, JSON); atomic."""
    import os

    tmp = f"{path}.tmp.npz"
    np.savez_compressed(tmp, meta=np.asarray(json.dumps(meta, sort_keys=True)), **trace)
    os.replace(tmp, path)
    return path


def load_trace(path: str) -> tuple[dict, dict]:
    """(trace, meta) of a trace file; ``ValueError`` with one line if it cannot be identified from."""
    try:
        with np.load(path, allow_pickle=False) as z:
            trace = {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"])) if "meta" in z.files else None
    except FileNotFoundError:
        raise ValueError(f"no such trace file: {path}") from None
    except (OSError, ValueError) as e:
        raise ValueError(f"{path} is not a trace file (*.npz): {e}") from None
    if meta is None:
        raise ValueError(f"{path} has no 'meta' record: write it with 'aerobull probe' or 'aerobull task1'")
    if meta.get("task") not in REPLAYS:
        raise ValueError(f"{path}: identify replays tasks {', '.join(REPLAYS)}, not {meta.get('task')!r}")
    task = REPLAYS[meta["task"]]
    lacks = [k for k in task.meta_keys if k not in meta]
    if lacks:
        raise ValueError(f"{path}: its meta lacks {', '.join(lacks)} (a trace from an older version?)")
    fields = {f.name for f in dataclasses.fields(task.config)}
    bad = sorted(set(meta["config"]) - fields) if isinstance(meta["config"], dict) else ["(not a map)"]
    if bad:
        raise ValueError(f"{path}: its meta's config has unknown fields {', '.join(bad)}")
    need = {"t", *(m for m, *_ in CHANNELS)}
    missing = sorted(need - set(trace))
    if missing:
        raise ValueError(f"{path} lacks the fields {', '.join(missing)} (a trace from an older version?)")
    if not all(np.all(np.isfinite(trace[k])) for k in need):
        raise ValueError(f"{path}: the measured channels hold NaN or inf")
    if bool(np.asarray(trace.get("flipped", [False]))[-1]):
        raise ValueError(f"{path}: the vehicle flipped in this trace; identify needs a trace that stays healthy")
    return trace, meta


def measured(trace: dict) -> np.ndarray:
    """(N, C) measured channels of a trace, in ``CHANNEL_NAMES`` order."""
    return np.concatenate([np.asarray(trace[m], np.float64).reshape(len(trace["t"]), n)
                           for m, _, n, _, _ in CHANNELS], axis=1)


def simulated(trace: dict):
    """(N, C) simulated channels of a rollout's trace (JAX)."""
    n = trace["t"].shape[0]
    return jp.concatenate([jp.reshape(trace[s], (n, k)) for _, s, k, _, _ in CHANNELS], axis=1)


# ----------------------------------------------------------------------------- the replay
@dataclasses.dataclass(frozen=True)
class Replay:
    """What re-runs a recorded task in closed loop: its policy, inputs and sampling."""

    built: model_mod.Built
    policy: object
    pp: object
    state0: object
    d0: object
    n_samples: int
    ticks: int


def _replay_probe(params: Params, meta: dict) -> Replay:
    # the probe flies far from the wall: its replay's model has no wall pairs (a smaller
    # program; friction then has no field to act on, and is reported as not identifiable)
    built = model_mod.build(params, wall_contacts=False)
    cfg = probe.ProbeConfig().replace(**meta["config"])
    ticks, n = sim.sampling(params, cfg.duration(params), meta["sample_hz"])
    return Replay(built, probe.make_policy(built.idx, built.mj_model.nu), probe.policy_params(params, cfg=cfg),
                  probe.ProbeState.zero(), probe.initial_data(built, cfg, params), n, ticks)


def _replay_task1(params: Params, meta: dict) -> Replay:
    # the wall is in the model: friction acts through the tip's contact, whose solver the
    # Jacobian passes by its implicit derivative (``implicit.solve``)
    built = model_mod.build(params)
    cfg = task1.Task1Config().replace(**meta["config"])
    g = meta["gains"]
    gains = Gains().with_sd(g["k_alpha"], g["k_alpha_i"]).with_gate(load_cell=bool(meta.get("ideal")))
    ticks, n = sim.sampling(params, meta["duration"], meta["sample_hz"])
    return Replay(built, task1.make_policy(built.idx, built.mj_model.nu),
                  task1.policy_params(params, model_mod.Variant(), gains, cfg), task1.Task1State.zero(),
                  task1.initial_data(built, cfg, params), n, ticks)


@dataclasses.dataclass(frozen=True)
class Replayable:
    """A task whose traces ``identify`` re-runs: how (``replay(params, meta)``), its config
    class (a trace's ``meta["config"]`` may name only its fields), and what the replay reads
    from a trace's meta."""

    replay: Callable
    config: type
    meta_keys: tuple


#: The tasks whose traces ``identify`` can re-run, by ``meta["task"]``.
REPLAYS = {"probe": Replayable(_replay_probe, probe.ProbeConfig, ("config", "sample_hz")),
           "task1": Replayable(_replay_task1, task1.Task1Config, ("config", "gains", "duration", "sample_hz"))}


def config_record(cfg) -> dict:
    """A task's config as a trace's ``meta["config"]``: every field, as JSON lists."""
    return {f.name: np.asarray(getattr(cfg, f.name)).tolist() for f in dataclasses.fields(cfg)}


def params_of(meta: dict) -> Params:
    return Params().ideal() if meta.get("ideal") else Params()


# ----------------------------------------------------------------------------- the model map
def variant_of(theta: dict, params: Params) -> model_mod.Variant:
    """The compiled variant of parameter values ``theta`` (clipped to where a model exists)."""
    kw = {}
    for k, v in theta.items():
        u = UNKNOWNS[k]
        kw[k] = float(np.clip(v, u.lo, u.hi))
    extra = kw.pop("extra_mass", 0.0)
    if params.is_ideal:
        kw.pop("motor_tau", None)
    # a lighter base (extra_mass < 0) is a base CoM mass error; Variant keeps payloads >= 0
    return model_mod.Variant(**kw, extra_mass=max(extra, 0.0)), min(extra, 0.0)


def _compiled_leaves(params: Params, theta: dict, wall_contacts: bool):
    v, lighter = variant_of(theta, params)
    spec = model_mod.build_spec(params, v, wall_contacts=wall_contacts)
    if lighter:
        base = spec.body("base")
        base.mass = base.mass + lighter
    return jax.tree_util.tree_flatten(mjx.put_model(spec.compile()))


@dataclasses.dataclass(frozen=True)
class ModelMap:
    """mx(theta) = mx(c) + sum_i (theta_i - c_i) T_i, over the model leaves that vary.

    ``T_i`` is the central difference of MuJoCo-compiled models at ``c +- step_i``:
    exact for fields linear in theta (``body_mass``, ``body_ipos``, ``pair_friction``,
    ``actuator_dynprm``, the subtree masses), first order for the others (the
    inverse weights of the constraint solver, which only contacts use).
    """

    treedef: object
    leaves: tuple  # every leaf of mx(c)
    varying: tuple  # indices of the leaves that vary
    names: tuple

    @staticmethod
    def build(params: Params, names, center: dict, wall_contacts: bool = True) -> tuple["ModelMap", tuple, tuple]:
        """(map, varying leaves at c, their tangents (p, *shape) each)."""
        leaves0, treedef = _compiled_leaves(params, center, wall_contacts)
        tans = []
        for k in names:
            u = UNKNOWNS[k]
            h = u.step
            lo, hi = dict(center), dict(center)
            # one-sided at a bound, where a model on the far side does not exist
            a = max(center[k] - h, u.lo)
            b = min(center[k] + h, u.hi)
            lo[k], hi[k] = a, b
            la, _ = _compiled_leaves(params, lo, wall_contacts)
            lb, _ = _compiled_leaves(params, hi, wall_contacts)
            tans.append([(np.asarray(y, np.float64) - np.asarray(x, np.float64)) / (b - a)
                         if _is_float(x) else None for x, y in zip(la, lb)])
        varying = tuple(i for i, x in enumerate(leaves0) if _is_float(x)
                        and any(np.any(t[i] != 0) for t in tans))
        base = tuple(jp.asarray(leaves0[i]) for i in varying)
        tangents = tuple(jp.asarray(np.stack([t[i] for t in tans]), dtype=jp.asarray(leaves0[i]).dtype)
                         for i in varying)
        return ModelMap(treedef, tuple(leaves0), varying, tuple(names)), base, tangents

    def apply(self, base, tangents, dtheta):
        leaves = list(self.leaves)
        for i, b, t in zip(self.varying, base, tangents):
            leaves[i] = b + jp.tensordot(dtheta.astype(t.dtype), t, axes=1)
        return jax.tree_util.tree_unflatten(self.treedef, leaves)


def _is_float(x) -> bool:
    return hasattr(x, "dtype") and np.issubdtype(np.asarray(x).dtype, np.floating)


# ----------------------------------------------------------------------------- the solve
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


# ----------------------------------------------------------------------------- uncertainty
def hac_bandwidth(scores: np.ndarray, cutoff: float = 0.05) -> int:
    """Lags of the Newey-West window: the first lag where every score component's
    autocorrelation has fallen below ``cutoff``, at least 1 and at most a quarter of the trace."""
    n = scores.shape[0]
    g = scores - scores.mean(axis=0)
    var = np.sum(g * g, axis=0)
    live = var > 0
    if not live.any():
        return 1
    kmax = max(1, n // 4)
    for k in range(1, kmax):
        acf = np.sum(g[k:, live] * g[:-k, live], axis=0) / var[live]
        if np.all(np.abs(acf) < cutoff):
            return k
    return kmax


def sandwich(J: np.ndarray, r: np.ndarray, n_t: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(HAC covariance, Laplace covariance, bandwidth) of the parameters of a least-squares fit.

    ``J`` (N*C, p) and ``r`` (N*C,) are time-major: ``n_t`` time samples of C channels.
    """
    p = J.shape[1]
    H = J.T @ J
    Hi = np.linalg.pinv(H)
    dof = max(1, r.size - p)
    laplace = (r @ r / dof) * Hi
    g = (J * r[:, None]).reshape(n_t, -1, p).sum(axis=1)  # the score, per time sample
    K = hac_bandwidth(g)
    M = g.T @ g
    for k in range(1, K + 1):
        G = g[k:].T @ g[:-k]
        M += (1 - k / (K + 1)) * (G + G.T)
    M *= r.size / dof  # the small-sample correction of s^2
    return Hi @ M @ Hi, laplace, K


# ----------------------------------------------------------------------------- identify
@dataclasses.dataclass
class Identification:
    names: tuple
    estimates: dict  # name -> value, or None where not identifiable
    std_errors: dict  # name -> std error (HAC), or None
    laplace_std_errors: dict  # name -> std error of the plain Gauss-Newton covariance, or None
    identifiable: dict  # name -> bool
    why: dict  # name -> a short reason
    residual_rms: dict  # channel group -> RMS of the final residual, in its unit
    singular_values: list  # of the scaled Jacobian (each column times its scale)
    weak_directions: list  # [{name: weight}] of the right singular vectors below 1e-3 of the largest
    covariance: list  # HAC covariance of the identifiable parameters, in ``cov_names`` order
    cov_names: list
    bandwidth: int
    steps: list  # LM steps per pass
    converged: list  # per pass: whether the LM met its tolerance within MAX_STEPS
    rerun_slide_m: float  # the re-run's tip slide along the wall at the estimate
    fitted: np.ndarray  # (N, C) simulated channels at the estimate
    meas: np.ndarray  # (N, C)
    t: np.ndarray
    compile_s: float
    run_s: float

    def summary(self) -> dict:
        return {"estimates": self.estimates, "std_errors": self.std_errors,
                "laplace_std_errors": self.laplace_std_errors, "identifiable": self.identifiable,
                "why": self.why, "residual_rms": self.residual_rms, "singular_values": self.singular_values,
                "weak_directions": self.weak_directions, "covariance": self.covariance,
                "covariance_names": self.cov_names, "hac_bandwidth_samples": self.bandwidth,
                "lm_steps": self.steps, "lm_converged": self.converged, "rerun_slide_m": self.rerun_slide_m,
                "compile_s": self.compile_s, "run_s": self.run_s,
                "units": {k: UNKNOWNS[k].unit for k in self.names},
                "interval_95": {k: (None if self.std_errors[k] is None else
                                    [self.estimates[k] - Z95 * self.std_errors[k],
                                     self.estimates[k] + Z95 * self.std_errors[k]]) for k in self.names}}


def check_names(names) -> tuple:
    names = tuple(names)
    if not names:
        raise ValueError("--params needs at least one parameter")
    bad = [k for k in names if k not in UNKNOWNS]
    if bad:
        raise ValueError(f"unknown parameter {bad[0]!r} for --params (known: {', '.join(UNKNOWNS)})")
    if len(set(names)) != len(names):
        raise ValueError("--params names a parameter twice")
    return names


class Identifier:
    """Identify ``names`` from traces of one task and shape; the compiled fit is reused."""

    def __init__(self, meta: dict, names=DEFAULT_UNKNOWNS):
        self.names = check_names(names)
        self.meta = meta
        self.params = params_of(meta)
        if self.params.is_ideal and "motor_tau" in self.names:
            self.names = tuple(k for k in self.names if k != "motor_tau")
        self.replay = REPLAYS[meta["task"]].replay(self.params, meta)
        self.nominal = {k: UNKNOWNS[k].nominal for k in self.names}
        self.scale = np.array([UNKNOWNS[k].scale for k in self.names])
        self.walls = self.replay.built.idx.tip_pair >= 0
        mmap, base, tans = ModelMap.build(self.params, self.names, self.nominal, self.walls)
        self._map0 = (base, tans)
        self.fitter = Fitter(self.replay, self.params, self.names, mmap)

    def _args(self, center, mask, meas, sigma, w):
        if center == self.nominal:
            base, tans = self._map0
        else:
            m, base, tans = ModelMap.build(self.params, self.names, center, self.walls)
            if m.varying != self.fitter.mmap.varying:
                raise RuntimeError("the model's varying fields changed between passes")
        f = lambda a: jp.asarray(a, dtype=float)  # noqa: E731
        return (base, tans, f(self.scale), f(mask), f(meas), f(sigma), f(w))

    def identify(self, trace: dict) -> Identification:
        t0 = time.perf_counter()
        compiled_before = self.fitter.compile_s is not None
        n = self.replay.n_samples
        if len(trace["t"]) != n:
            raise ValueError(f"the trace has {len(trace['t'])} samples, its task's replay {n}")
        meas = measured(trace)
        w = np.ones((n, 1))
        w[0] = 0.0  # the first sample is the start state, not a measurement of the model
        sigma = np.concatenate([np.full(k, s) for _, _, k, s, _ in CHANNELS])
        p = len(self.names)
        mask = np.ones(p)
        center = dict(self.nominal)
        steps, converged = [], []
        for pss in range(2):
            args = self._args(center, mask, meas, sigma, w)
            z, r, J, k, conv, slide = self.fitter.run(jp.zeros(p), args, max_steps=MAX_STEPS[pss])
            steps.append(int(k))
            converged.append(conv)
            theta = np.array([center[q] for q in self.names]) + np.asarray(z, np.float64) * self.scale * mask
            center = dict(zip(self.names, theta.tolist()))
            # the physical residual of each channel: its RMS is the next pass's weight
            phys = (np.asarray(r, np.float64).reshape(n, -1) * sigma)[1:]
            rms = np.sqrt(np.mean(phys ** 2, axis=0))
            if pss == 0:
                free, _ = self._assess(np.asarray(J, np.float64), np.asarray(r, np.float64), mask, n)
                mask = free.astype(float)
                sigma = np.maximum(rms, 1e-3 * sigma)
        compile_s = 0.0 if compiled_before else float(self.fitter.compile_s)
        free, info = self._assess(np.asarray(J, np.float64), np.asarray(r, np.float64), mask, n)
        cov, lap, K, idx = info["cov"], info["laplace"], info["bandwidth"], info["free_idx"]
        est, se, lse, ok, why = {}, {}, {}, {}, {}
        for j, q in enumerate(self.names):
            u = UNKNOWNS[q]
            if j in idx:
                a = idx.index(j)
                s, ls = math.sqrt(max(cov[a, a], 0.0)), math.sqrt(max(lap[a, a], 0.0))
            else:
                s = ls = math.inf
            # friction acts on a contact only at the Coulomb limit: where the re-run's tip never slides,
            # MuJoCo's soft cone still gives its force a weak dependence on mu, which is the
            # contact model's regularization, not friction, and is not reported
            sticks = q == "mu" and slide < sim.Health().slip_slide
            good = bool(free[j]) and Z95 * s < u.scale and not sticks
            ok[q] = good
            est[q] = float(theta[j]) if good else None
            se[q] = float(s) if good else None
            lse[q] = float(ls) if good else None
            if not info["moves"][j]:
                why[q] = "the trace does not depend on it (its Jacobian column is zero: " + (
                    "nothing touches the wall)" if q == "mu" else "it does not act here)")
            elif sticks:
                why[q] = (f"the re-run's tip never slides ({1e3 * slide:.1f} mm at the estimate): a sticking "
                          "contact's force does not depend on friction (MuJoCo's soft cone gives it a weak "
                          "dependence, the contact model's regularization, which is fitted but not reported)")
            elif not good:
                why[q] = (f"its 95% interval (+-{Z95 * s:.3g} {u.unit}) is wider than its scale "
                          f"({u.scale:g} {u.unit})")
            else:
                why[q] = f"95% interval +-{Z95 * s:.3g} {u.unit}"
        # the scaled Jacobian's spectrum (each column times its scale: comparable columns)
        sv, vt = info["svd"]
        weak = [{q: float(v) for q, v in zip(self.names, vt[i]) if abs(v) > 0.05}
                for i in range(len(sv)) if sv[i] < 1e-3 * sv[0]]
        fitted = meas - np.asarray(r, np.float64).reshape(n, -1) / np.maximum(w, 1e-30) * sigma
        fitted[0] = np.nan
        groups, c = {}, 0
        for m, _, k, _, unit in CHANNELS:
            groups[f"{m} [{unit}]"] = float(np.sqrt(np.mean(phys[:, c:c + k] ** 2)))
            c += k
        cov_names = [self.names[j] for j in idx if ok[self.names[j]]]
        keep = [a for a, j in enumerate(idx) if ok[self.names[j]]]
        return Identification(
            names=self.names, estimates=est, std_errors=se, laplace_std_errors=lse, identifiable=ok, why=why,
            residual_rms=groups, singular_values=[float(x) for x in sv], weak_directions=weak,
            covariance=cov[np.ix_(keep, keep)].tolist(), cov_names=cov_names, bandwidth=int(K), steps=steps,
            converged=converged, rerun_slide_m=slide,
            fitted=fitted, meas=meas, t=np.asarray(trace["t"]), compile_s=compile_s,
            run_s=time.perf_counter() - t0 - compile_s)

    def _assess(self, J, r, mask, n_t):
        """Which parameters the trace moves, and the covariance of those it moves."""
        norms = np.linalg.norm(J, axis=0)
        moves = norms > 1e-6 * max(norms.max(), 1e-30)
        free = moves & (mask > 0)
        idx = [j for j in range(len(self.names)) if free[j]]
        cov = np.zeros((0, 0))
        lap = np.zeros((0, 0))
        K = 0
        if idx:
            # J is d r / d z, z = theta / scale: back to physical units
            Jp = J[:, idx] / self.scale[idx]
            cov, lap, K = sandwich(Jp, r, n_t)
        sv = np.linalg.svd(J, compute_uv=True, full_matrices=False)
        return free, {"cov": cov, "laplace": lap, "bandwidth": K, "free_idx": idx, "moves": moves,
                      "svd": (sv[1], sv[2])}
