"""Monte Carlo and grid sweeps of Task 1's self-displacement, vmapped and chunked.

A sweep draws samples of the wall friction, the mass asymmetry, the gains and
the initial conditions (``SweepSpec``). It runs Task 1 for every sample with
``jax.vmap`` over a batched ``mjx.Model`` and a batched gain pytree, and
reports Task 1's metrics per sample.

- Mass-asymmetry samples are compiled by MuJoCo one by one (``MjSpec``, about
  2 ms each), so their derived constants are right. Only the fields that the
  sweep varies are stacked (``batch_models``); the rest are shared.
- Big batches run in chunks. On a CPU, vmap throughput collapses past about 64
  environments (project notes), so the automatic chunk there is 64 per device.
  Results do not depend on the chunk size.
- Every chunk is sharded across the local JAX devices (``jax.sharding``), so one
  GPU, several GPUs or several CPU devices all work.
- Each finished chunk is written to disk at once; ``resume=True`` skips the
  chunks already there. A flagged sample (flipped, NaN) freezes at its last
  good state in the rollout, so it cannot poison its neighbours.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import time

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from aerobull_jax import gusts, sensing
from aerobull_jax import model as model_mod
from aerobull_jax._mjx import mjx
from aerobull_jax import sim
from aerobull_jax.control.cascade import Gains
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1

#: name -> (default, unit and meaning). Mass parameters need a compiled model per sample.
PARAMS = {
    "mu": (0.5, "-, tip/wall friction"),
    "com_offset_x": (0.0, "m, base CoM error along x_B"),
    "com_offset_y": (0.0, "m, base CoM error along y_B"),
    "plate_mass_error": (0.0, "kg, plate mass error"),
    "extra_mass": (0.0, "kg, unmodelled payload at the base CoM"),
    "k_alpha": (0.05, "m/rad, proportional gain of eq. (5)"),
    "k_alpha_i": (0.085, "m/(rad s), integral gain of eq. (5)"),
    "K_x": (40.0, "N/m, impedance stiffness along x"),
    "D_x": (22.0, "N s/m, impedance damping along x"),
    "y0": (0.0, "m, initial lateral position"),
    "z0": (1.0, "m, initial altitude"),
    "motor_tau": (Params().motor_tau, "s, the rotors' thrust time constant (the vehicle's; the controller keeps Params')"),
    "sensor_noise": (1.0, "-, scale on the sensor noise's standard deviations (sensing.SensorNoise)"),
    "delay": (0.0, "control ticks of measurement delay (rounded to a whole tick)"),
    "gust_sigma": (0.0, "N, standard deviation of each gust force component"),
    "gust_tau": (1.0, "s, gust correlation time"),
    "wind_x": (0.0, "N, mean wind force along world x (toward the wall)"),
    "l_limit": (-1.0, "m, eq. (5)'s plate limit, e.g. a safe limit from identify (< 0: the stroke's)"),
    "l_fixed": (-1.0, "m, drive the plate to this l instead of eq. (5) (< 0: eq. (5))"),
}
MASS_PARAMS = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass")
#: Parameters of the run's environment (sim.Env), batched like the gains: no model compile.
ENV_PARAMS = ("sensor_noise", "delay", "gust_sigma", "gust_tau", "wind_x")
METRICS = ("l_star_m", "l_at_alpha90_m", "l_end_zone2_m", "alpha_zone2_deg", "rise_time_s",
           "settle_time_s", "max_over_displacement_m", "push_force_zone2_N", "slide_mm", "slide_onset_mm", "travel_mm",
           "gate_delay_s", "false_gate_s", "power_sd_W", "energy_J",
           "flipped", "slipped", "contact_lost", "nonfinite")
_BOUNDS = {"mu": (1e-3, 2.0), "com_offset_x": (-0.05, 0.05), "com_offset_y": (-0.05, 0.05),
           "plate_mass_error": (-0.5, 0.5), "extra_mass": (0.0, 1.0), "k_alpha": (0.0, 1.0),
           "k_alpha_i": (1e-4, 1.0), "K_x": (1.0, 200.0), "D_x": (0.0, 200.0), "y0": (-1.0, 1.0),
           "z0": (0.3, 3.0), "motor_tau": (0.005, 0.2), "sensor_noise": (0.0, 10.0),
           "delay": (0.0, float(sensing.MAX_DELAY)), "gust_sigma": (0.0, 5.0), "gust_tau": (0.05, 10.0),
           "wind_x": (-5.0, 5.0), "l_limit": (-1.0, 1.0), "l_fixed": (-1.0, 1.0)}


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """What to sample. ``ranges`` maps a name of ``PARAMS`` to (lo, hi): uniform
    samples, or a grid of ``grid[name]`` points. Names not given keep their default."""

    ranges: dict = dataclasses.field(default_factory=dict)
    samples: int = 64
    grid: dict = dataclasses.field(default_factory=dict)
    seed: int = 0
    duration: float | None = None  # s; default: Task 1 up to the end of Zone 2
    table: dict = dataclasses.field(default_factory=dict)  # explicit samples: name -> values

    def __post_init__(self):
        if self.table:
            lens = {len(v) for v in self.table.values()}
            if len(lens) != 1 or 0 in lens:
                raise ValueError("table: every column needs the same, non-zero length")
            for name, col in self.table.items():
                if name not in PARAMS:
                    raise ValueError(f"unknown sweep parameter {name!r} (known: {', '.join(PARAMS)})")
                blo, bhi = _BOUNDS[name]
                if not np.all((np.asarray(col) >= blo) & (np.asarray(col) <= bhi)):
                    raise ValueError(f"table {name}: values must be within [{blo}, {bhi}]")
            if self.ranges or self.grid:
                raise ValueError("give either a table of samples or ranges, not both")
        for name, r in self.ranges.items():
            if name not in PARAMS:
                raise ValueError(f"unknown sweep parameter {name!r} (known: {', '.join(PARAMS)})")
            lo, hi = r
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ValueError(f"{name}: range {lo}:{hi} must be finite with lo <= hi")
            blo, bhi = _BOUNDS[name]
            if lo < blo or hi > bhi:
                raise ValueError(f"{name}: range {lo}:{hi} is outside [{blo}, {bhi}]"
                                 + (" (mu = 0 needs a frictionless model of its own)" if name == "mu" else ""))
        for name, k in self.grid.items():
            if name not in self.ranges:
                raise ValueError(f"grid parameter {name!r} has no range")
            if int(k) < 1:
                raise ValueError(f"grid {name}: the number of points must be >= 1, got {k}")
        if not self.grid and int(self.samples) < 1:
            raise ValueError(f"samples must be >= 1, got {self.samples}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"duration must be > 0, got {self.duration}")

    @property
    def n(self) -> int:
        if self.table:
            return len(next(iter(self.table.values())))
        if self.grid:
            return int(np.prod([int(k) for k in self.grid.values()])) * (int(self.samples) if self.random_names else 1)
        return int(self.samples)

    @property
    def random_names(self):
        return [k for k in self.ranges if k not in self.grid]

    def draw(self) -> dict:
        """name -> (n,) float64 array of every parameter, in a fixed order."""
        if self.table:
            return {k: np.asarray(self.table.get(k, np.full(self.n, PARAMS[k][0])), dtype=np.float64)
                    for k in PARAMS}
        rng = np.random.default_rng(self.seed)
        if self.grid:
            axes = [np.linspace(*self.ranges[k], int(self.grid[k])) for k in self.grid]
            pts = np.array(list(itertools.product(*axes)))
            reps = int(self.samples) if self.random_names else 1
            pts = np.repeat(pts, reps, axis=0)
            out = {k: pts[:, i] for i, k in enumerate(self.grid)}
        else:
            out = {}
        n = self.n
        for name in PARAMS:  # fixed order: the same seed gives the same samples
            if name in out:
                continue
            if name in self.ranges:
                lo, hi = self.ranges[name]
                out[name] = rng.uniform(lo, hi, n)
            else:
                out[name] = np.full(n, PARAMS[name][0])
        return {k: out[k] for k in PARAMS}

    def fingerprint(self) -> str:
        blob = json.dumps({"table": {k: list(map(float, v)) for k, v in sorted(self.table.items())},
                           "ranges": {k: list(v) for k, v in sorted(self.ranges.items())},
                           "grid": dict(sorted(self.grid.items())), "samples": self.samples,
                           "seed": self.seed, "duration": self.duration}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- model batches
def _model_fields(mj_model, names):
    out = {}
    for n in names:
        if n.startswith("stat."):
            out[n] = np.asarray(getattr(mj_model.stat, n[5:]))
        else:
            out[n] = np.asarray(getattr(mj_model, n))
    return out


def varied_fields(params: Params, spec: SweepSpec, mjx_model, options=None) -> list:
    """The mjx.Model fields that differ across the sweep's samples.

    Found by compiling probe variants at the ends of every range, and comparing
    every array of the MjModel with the nominal one.
    """
    options = options or {}
    nominal = model_mod.build_spec(params, model_mod.Variant(), **options).compile()
    names = [n for n in dir(nominal) if not n.startswith("_")
             and isinstance(getattr(nominal, n), np.ndarray)]
    probes = []
    ends = {k: (min(v), max(v)) for k, v in spec.table.items()} if spec.table else spec.ranges
    # Any value off the default changes the model, even if every sample has it.
    varied = [k for k in (*MASS_PARAMS, "mu", "motor_tau") if k in ends
              and (ends[k][0] != PARAMS[k][0] or ends[k][1] != PARAMS[k][0])]
    for pick in (0, 1):
        kw = {k: ends[k][pick] for k in varied}
        if kw:
            probes.append(model_mod.build_spec(params, model_mod.Variant(**kw), **options).compile())
    mx_fields = {f.name for f in dataclasses.fields(mjx_model)}
    out = []
    for n in names:
        if any(not np.array_equal(getattr(nominal, n), getattr(m, n)) for m in probes):
            if n in mx_fields:
                out.append(n)
            # otherwise MJX has no such field (e.g. dof_length): nothing to batch
    for s in ("meaninertia", "meanmass", "meansize", "extent", "center"):
        if any(not np.array_equal(getattr(nominal.stat, s), getattr(m.stat, s)) for m in probes):
            out.append("stat." + s)
    return out


def batch_models(base: model_mod.Built, params: Params, variants, fields, options=None):
    """A batched mjx.Model and its vmap in_axes: ``fields`` stacked, the rest shared.

    Each variant is compiled by MuJoCo, so derived constants (subtree masses,
    inverse weights, ...) are its own.
    """
    mx = base.mjx_model
    if not fields:
        return mx, model_axes(mx, fields)
    # friction and the rotor lag have no derived constants: no compile needed
    no_compile = set(fields) <= {"pair_friction", "actuator_dynprm"}
    wall = [mujoco.mj_name2id(base.mj_model, mujoco.mjtObj.mjOBJ_PAIR, n) for n in model_mod.WALL_PAIRS]
    rotors = list(base.idx.act_rotor)
    cols = {f: [] for f in fields}
    for v in variants:
        if no_compile:
            if "pair_friction" in cols:
                pf = np.array(base.mj_model.pair_friction)
                pf[wall, 0] = v.mu
                pf[wall, 1] = v.mu if v.mu_z < 0 else max(v.mu_z, model_mod.MU_MIN)
                cols["pair_friction"].append(pf)
            if "actuator_dynprm" in cols:
                dp = np.array(base.mj_model.actuator_dynprm)
                dp[rotors, 0] = v.motor_tau if v.motor_tau >= 0 else params.motor_tau
                cols["actuator_dynprm"].append(dp)
            continue
        m = model_mod.build_spec(params, v, **(options or {})).compile()
        for f, a in _model_fields(m, fields).items():
            cols[f].append(a)
    top, stat = {}, {}
    for f, arrs in cols.items():
        ref = getattr(mx.stat, f[5:]) if f.startswith("stat.") else getattr(mx, f)
        stacked = jp.asarray(np.stack(arrs), dtype=jp.asarray(ref).dtype)
        (stat if f.startswith("stat.") else top)[f[5:] if f.startswith("stat.") else f] = stacked
    mx_b = mx.replace(**top)
    if stat:
        mx_b = mx_b.replace(stat=mx.stat.replace(**stat))
    return mx_b, model_axes(mx, fields)


def shift_model(mx, tangents, z):
    """``mx`` with each field ``f`` of ``tangents`` moved by ``z @ tangents[f]`` (a tangent map)."""
    top, stat = {}, {}
    for f, t in tangents.items():
        ref = getattr(mx.stat, f[5:]) if f.startswith("stat.") else getattr(mx, f)
        val = ref + jp.tensordot(z.astype(t.dtype), t, axes=1).astype(ref.dtype)
        (stat if f.startswith("stat.") else top)[f[5:] if f.startswith("stat.") else f] = val
    out = mx.replace(**top)
    return out.replace(stat=mx.stat.replace(**stat)) if stat else out


def model_axes(mx, fields):
    """vmap in_axes of a model batched by ``batch_models``: 0 for ``fields``, None elsewhere."""
    axes = jax.tree.map(lambda _: None, mx)
    top = [f for f in fields if not f.startswith("stat.")]
    stat = [f[5:] for f in fields if f.startswith("stat.")]
    axes = axes.replace(**{k: 0 for k in top})
    if stat:
        axes = axes.replace(stat=axes.stat.replace(**{k: 0 for k in stat}))
    return axes


def take(tree, axes, i):
    """Sample i of a batched pytree with vmap ``axes`` (None: shared)."""
    return jax.tree.map(lambda a, x: x if a is None else x[i], axes, tree,
                        is_leaf=lambda a: a is None)


# ----------------------------------------------------------------------------- the sweep
#: Bytes an accelerator needs per environment of a chunk, as a multiple of one mjx.Data:
#: the scan carries the Data of a tick and its physics steps, XLA keeps temporaries of
#: the solver and collision, and the model fields a sweep varies are per sample.
BYTES_PER_ENV_FACTOR = 24
#: Largest share of an accelerator's memory a chunk may plan to use.
MEMORY_SHARE = 0.5
#: Samples per accelerator chunk at most (beyond it nothing is gained: the GPU is full).
MAX_PER_ACCELERATOR = 262144


def per_device_chunk(platform: str, bytes_per_env: int | None = None, bytes_limit: int | None = None) -> int:
    """Samples per device in one chunk.

    CPU: 64, where vmap throughput falls off. An accelerator: as many as
    ``MEMORY_SHARE`` of its memory holds at ``bytes_per_env`` each (a multiple of
    1024, at most ``MAX_PER_ACCELERATOR``), or 65536 if either is unknown.
    """
    if platform == "cpu":
        return 64
    if not bytes_per_env or not bytes_limit:
        return 65536
    fit = int(MEMORY_SHARE * bytes_limit // bytes_per_env)
    return int(min(MAX_PER_ACCELERATOR, max(1024, fit // 1024 * 1024)))


def auto_chunk(n: int, n_devices: int, platform: str, bytes_per_env: int | None = None,
               bytes_limit: int | None = None) -> int:
    """Samples per chunk over ``n_devices`` devices (``per_device_chunk`` each), no more than n needs."""
    per = per_device_chunk(platform, bytes_per_env, bytes_limit)
    return max(n_devices, min(per * n_devices, _round_up(n, n_devices)))


def device_bytes_limit(device) -> int | None:
    """Bytes the allocator of ``device`` may use, or None (CPU, or no statistics)."""
    try:
        stats = device.memory_stats() or {}
    except Exception:  # noqa: BLE001 - CPU devices and some plugins have none
        return None
    return stats.get("bytes_limit")


def _round_up(x, k):
    return -(-x // k) * k


#: Fewest samples per CPU device worth sharding for. MJX's solver is a vmapped
#: while_loop: with the batch sharded, every solver iteration waits for every
#: device, and below about 32 samples a device that wait costs more than the
#: second core gives (2-core CPU: B = 16 on 2 devices ran at 57% of 1 device).
MIN_PER_CPU_DEVICE = 32


def auto_devices(n: int, devices: list) -> list:
    """The local devices a sweep of ``n`` samples shards over: all of them on a GPU; on a
    CPU only as many as get ``MIN_PER_CPU_DEVICE`` samples each (at least one)."""
    if devices[0].platform != "cpu":
        return devices
    return devices[:max(1, min(len(devices), n // MIN_PER_CPU_DEVICE))]


class StaleChunks(ValueError):
    """The chunks on disk come from another sweep (spec, Params, options or code)."""


#: The source files whose code decides a chunk's results (with the MJCF).
_ROLLOUT_SOURCES = ("params.py", "model.py", "sim.py", "implicit.py", "sweeps.py", "_mjx.py", "sensing.py",
                    "gusts.py", "energy.py", "control/observer.py",
                    "tasks/task1.py", "control/__init__.py", "control/allocation.py", "control/arm.py",
                    "control/attitude.py", "control/cascade.py", "control/impedance.py",
                    "control/self_displacement.py", "control/types.py")


def _code_hash() -> str:
    """sha256 of the MJCF and of the source files that define the rollout (16 hex digits)."""
    here = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for rel in (*_ROLLOUT_SOURCES, ):
        path = os.path.join(here, rel)
        if os.path.exists(path):
            with open(path, "rb") as f:
                h.update(rel.encode() + b"\0" + f.read())
    with open(model_mod.mjcf_path(), "rb") as f:
        h.update(b"mjcf\0" + f.read())
    return h.hexdigest()[:16]


def _versions() -> dict:
    import importlib.metadata as md

    from aerobull_jax import __version__

    out = {"aerobull-jax": __version__}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


@dataclasses.dataclass
class SweepResult:
    table: dict  # name -> (n,) parameters and metrics
    summary: dict


class Sweep:
    """A compiled sweep runner for one spec: build once, run chunks.

    ``iterations``, ``ls_iterations`` and ``floor_contacts`` change the model
    (speed studies); ``remat``, ``solver_grad`` and ``frozen_s`` only change how
    the rollout is differentiated (``sim.make_rollout``; the tuner sets them):
    the policy parameters run under ``stop_gradient`` for the first
    ``frozen_s`` seconds.
    """

    def __init__(self, spec: SweepSpec, params: Params = Params(), chunk: int | None = None,
                 devices=None, sample_hz: float = 10.0, iterations: int | None = None,
                 ls_iterations: int | None = None, floor_contacts: bool = False,
                 remat: bool = False, solver_grad: str = "unrolled", frozen_s: float = 0.0,
                 tolerance: float | None = None, unroll: int = 1, ideal: bool = False,
                 sensitivities: bool = False):
        if ideal:
            params = params.ideal()
            if "motor_tau" in spec.ranges or "motor_tau" in spec.table:
                raise ValueError("motor_tau cannot be swept on the ideal vehicle (its rotors have no lag)")
        self.ideal = bool(ideal)
        self.spec, self.params = spec, params
        # model options (None: the MJCF's solver settings), for speed studies
        self.options = {"iterations": iterations, "ls_iterations": ls_iterations,
                        "floor_contacts": floor_contacts, "tolerance": tolerance}
        self._remat, self._solver_grad, self._frozen_s, self._unroll = remat, solver_grad, frozen_s, unroll
        self.kept_chunks = 0
        # devices=None: every local device, except that small CPU sweeps use fewer
        self.devices = auto_devices(spec.n, jax.devices()) if devices is None else list(devices)
        nd = len(self.devices)
        self.base = model_mod.build(params, model_mod.Variant(), **self.options)
        platform = self.devices[0].platform
        self.bytes_per_env = BYTES_PER_ENV_FACTOR * sum(
            x.nbytes for x in jax.tree.leaves(mjx.make_data(self.base.mjx_model)) if hasattr(x, "nbytes"))
        self.chunk = auto_chunk(spec.n, nd, platform, self.bytes_per_env,
                                device_bytes_limit(self.devices[0])) if chunk is None else int(chunk)
        if self.chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {self.chunk}")
        # a chunk past the samples would only simulate padding
        self.chunk_asked = self.chunk
        self.chunk = min(_round_up(self.chunk, nd), _round_up(spec.n, nd))  # every device gets a whole share
        self.samples = spec.draw()
        if ideal and not ("sensor_noise" in spec.ranges or "sensor_noise" in spec.table):
            self.samples["sensor_noise"] = np.zeros(spec.n)  # the ideal vehicle measures exactly
        self.fields = varied_fields(params, spec, self.base.mjx_model, self.options)
        self.sensitivities = bool(sensitivities)
        #: the table's metric columns: METRICS, and the sensitivities if asked
        self.metric_names = METRICS + ((*sens_columns(), *(f"smooth_{m}" for m in task1.SENS_METRICS))
                                       if self.sensitivities else ())
        if self.sensitivities:
            # every field that friction and the CoM offsets move is batched, for its tangent
            probe = SweepSpec(ranges={k: (-0.01, 0.01) if k != "mu" else (0.3, 0.7) for k in SENS_PARAMS},
                              samples=1)
            extra = varied_fields(params, probe, self.base.mjx_model, self.options)
            self.fields = self.fields + [f for f in extra if f not in self.fields]
        cfg = task1.Task1Config().replace(t_return=0.0)
        self.cfg = cfg
        duration = cfg.duration if spec.duration is None else spec.duration
        self.ticks, self.n_trace = sim.sampling(params, duration, sample_hz)
        self.steps_per_env = self.n_trace * self.ticks * params.substeps
        # trace samples whose ticks all come before frozen_s (see sim.make_rollout)
        frozen_samples = min(self.n_trace, math.ceil(frozen_s * params.control_hz - 1e-9) // self.ticks)
        policy = task1.make_policy(self.base.idx, self.base.mj_model.nu)
        self.policy = policy  # the tuner builds its plain rollout from it
        rollout = sim.make_rollout(self.base, policy, self.n_trace, self.ticks,
                                   fields=task1.METRIC_FIELDS, remat=remat, solver_grad=solver_grad,
                                   frozen_samples=frozen_samples, unroll=unroll)
        self.rollout = rollout  # (mx, params, pp, d0, state0) -> (trace, final); tuning reuses it

        def one(mx, pp, d0, env):
            trace, _ = rollout(mx, params, pp, d0, task1.Task1State.zero(), env)
            return task1.metrics_jax(trace, params)

        def one_sens(mx, pp, d0, env, tangents):
            # forward mode: one tangent per parameter, through the compiled model's tangent fields
            def f(z):
                trace, _ = rollout(shift_model(mx, tangents, z), params, pp, sim.with_tangent(d0, z),
                                   sim.with_tangent(task1.Task1State.zero(), z), env)
                sm = task1.sensitivity_metrics(trace, params)
                return sm, (sm, task1.metrics_jax(trace, params))

            J, (sm, m) = jax.jacfwd(f, has_aux=True)(jp.zeros(len(SENS_PARAMS)))
            cols = {c: J[a, b] for (a, b), c in zip(itertools.product(range(J.shape[0]), range(J.shape[1])),
                                                     sens_columns())}
            # the differentiated (interpolated) values themselves, for checks against finite differences
            smooth = {f"smooth_{k}": sm[a] for a, k in enumerate(task1.SENS_METRICS)}
            return {**m, **cols, **smooth}

        self.mx_axes = model_axes(self.base.mjx_model, self.fields)
        self._d0 = task1.initial_data(self.base, self.cfg, params)
        if self.sensitivities:
            self._fn = jax.jit(jax.vmap(one_sens, in_axes=(self.mx_axes, 0, 0, 0, 0)))
        else:
            self._fn = jax.jit(jax.vmap(one, in_axes=(self.mx_axes, 0, 0, 0)))
        self.mesh = Mesh(np.array(self.devices), ("batch",))
        self.compile_s = None

    # inputs of one chunk
    def _variants(self, idx):
        s = self.samples
        return [model_mod.Variant(mu=float(s["mu"][i]), com_offset_x=float(s["com_offset_x"][i]),
                                  com_offset_y=float(s["com_offset_y"][i]),
                                  plate_mass_error=float(s["plate_mass_error"][i]),
                                  extra_mass=float(s["extra_mass"][i]),
                                  motor_tau=-1.0 if self.params.is_ideal else float(s["motor_tau"][i]))
                for i in idx]

    def envs(self, idx):
        """The batched ``sim.Env`` of the samples ``idx``: each sample's key is folded from the
        sweep's seed and its index, so its noise and gusts do not depend on the chunking."""
        s = self.samples
        f = lambda a: jp.asarray(np.asarray(a), dtype=float)  # noqa: E731
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(self.spec.seed), i))(
            jp.asarray(np.asarray(idx), dtype=jp.uint32))
        n = len(idx)
        mean = np.zeros((n, 3))
        mean[:, 0] = s["wind_x"][idx]
        gust = gusts.Gust(sigma=f(s["gust_sigma"][idx]), tau=f(s["gust_tau"][idx]), mean=f(mean))
        noise = jax.tree.map(lambda x: jp.full((n,), x, dtype=float), sensing.SensorNoise())
        return sim.Env(noise_scale=f(s["sensor_noise"][idx]),
                       delay=jp.asarray(np.rint(s["delay"][idx]), dtype=jp.int32), gust=gust, key=keys,
                       noise=noise)

    def inputs(self, idx):
        s = self.samples
        n = len(idx)
        mx, _ = batch_models(self.base, self.params, self._variants(idx), self.fields, self.options)
        # JAX's default float: float32, or float64 under jax_enable_x64 (gradient checks)
        f32 = lambda a: jp.asarray(np.asarray(a), dtype=float)  # noqa: E731
        bcast = lambda tree: jax.tree.map(lambda x: jp.broadcast_to(x, (n,) + jp.shape(x)), tree)  # noqa: E731
        g = bcast(Gains().with_gate(load_cell=self.params.is_ideal))
        K = g.impedance.K.at[:, 0].set(f32(s["K_x"][idx]))
        D = g.impedance.D.at[:, 0].set(f32(s["D_x"][idx]))
        g = dataclasses.replace(g, impedance=dataclasses.replace(g.impedance, K=K, D=D),
                                sd=dataclasses.replace(g.sd, k_alpha=f32(s["k_alpha"][idx]),
                                                       k_alpha_i=f32(s["k_alpha_i"][idx])))
        cfg = bcast(self.cfg)
        p0 = np.stack([np.zeros(n), s["y0"][idx], s["z0"][idx]], axis=1)
        cfg = dataclasses.replace(cfg, p0=f32(p0), l_limit=f32(s["l_limit"][idx]), l_fixed=f32(s["l_fixed"][idx]))
        arm = bcast(task1.arm_model(self.params, model_mod.Variant()))
        qpos = np.repeat(task1.initial_qpos(self.base, self.cfg, self.params)[None], n, axis=0)
        qpos[:, self.base.idx.qpos_root:self.base.idx.qpos_root + 3] = p0
        d0 = jax.vmap(lambda q: self._d0.replace(qpos=q))(jp.asarray(qpos, dtype=self._d0.qpos.dtype))
        args = (self._shard(mx, self.mx_axes), self._shard((g, cfg, arm), 0), self._shard(d0, 0),
                self._shard(self.envs(idx), 0))
        if self.sensitivities:
            args = args + (self._shard(self.tangents(idx), 0),)
        return args

    def tangents(self, idx):
        """{field: (n, len(SENS_PARAMS), *shape)}: d field / d parameter of each sample's compiled
        model, by central differences of MuJoCo compiles (exact for the linear fields: friction,
        the CoM position; first order for the solver's inverse weights)."""
        base = self._variants(idx)
        out = {f: [] for f in self.fields}
        for v in base:
            cols = {f: [] for f in self.fields}
            for q in SENS_PARAMS:
                h, x = _SENS_STEP[q], getattr(v, q)
                # one-sided at the ends of the parameter's range, where no model exists beyond
                x_lo, x_hi = max(x - h, _BOUNDS[q][0]), min(x + h, _BOUNDS[q][1])
                lo, hi = dataclasses.replace(v, **{q: x_lo}), dataclasses.replace(v, **{q: x_hi})
                a = _model_fields(model_mod.build_spec(self.params, lo, **self.options).compile(), self.fields)
                b = _model_fields(model_mod.build_spec(self.params, hi, **self.options).compile(), self.fields)
                for f in self.fields:
                    cols[f].append((b[f].astype(np.float64) - a[f].astype(np.float64)) / (x_hi - x_lo))
            for f in self.fields:
                out[f].append(np.stack(cols[f]))
        return {f: jp.asarray(np.stack(a), dtype=float) for f, a in out.items()}

    def _shard(self, tree, axes):
        batched = NamedSharding(self.mesh, PartitionSpec("batch"))
        shared = NamedSharding(self.mesh, PartitionSpec())
        if not isinstance(axes, int):
            return jax.tree.map(lambda a, x: jax.device_put(x, shared if a is None else batched),
                                axes, tree, is_leaf=lambda a: a is None)
        return jax.device_put(tree, batched)

    def run_chunk(self, idx, pp_map=None):
        """Metrics (dict of (len(idx),) arrays) of the samples ``idx``.

        ``pp_map``, if given, edits the batched policy parameters (gains, config,
        arm) first; the tuner evaluates other gains with the same compiled sweep.
        """
        idx = np.asarray(idx)
        pad = self.chunk - len(idx)
        full = np.concatenate([idx, np.repeat(idx[-1:], pad)]) if pad > 0 else idx
        args = self.inputs(full)
        if pp_map is not None:
            args = (args[0], pp_map(args[1]), *args[2:])
        if self.compile_s is None:
            t0 = time.perf_counter()
            self._compiled = self._fn.lower(*args).compile()
            self.compile_s = time.perf_counter() - t0
        out = jax.block_until_ready(self._compiled(*args))
        return {k: np.asarray(v)[:len(idx)] for k, v in out.items()}

    # ------------------------------------------------------------------ resume
    def manifest(self) -> dict:
        """What a chunk's results depend on, one hash per part (``fingerprint`` hashes them all).

        The spec; Params; the solver and model options; the trace rate and the
        duration; the chunk size; the platform (a GPU rounds differently); the
        versions of this package, JAX, MuJoCo and MJX; and the MJCF and the source
        files that define the rollout.
        """
        h = lambda obj: hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]  # noqa: E731
        return {
            "spec": self.spec.fingerprint(),
            "params": h(dataclasses.asdict(self.params)),
            "options": h({**self.options, "remat": self._remat, "solver_grad": self._solver_grad,
                          "frozen_s": self._frozen_s, "unroll": self._unroll, "ideal": self.ideal,
                          **({"sensitivities": True} if self.sensitivities else {})}),
            "sampling": h({"ticks_per_sample": self.ticks, "n_trace": self.n_trace}),
            "chunk": str(self.chunk),
            "platform": self.devices[0].platform,
            "versions": h(_versions()),
            "code": _code_hash(),
        }

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.manifest(), sort_keys=True).encode()).hexdigest()[:16]

    def check_resume(self, out_dir: str) -> dict:
        """The chunks in ``out_dir/chunks`` that a resume keeps: {chunk index: path}.

        Raises ``StaleChunks``, naming what differs, if any chunk there comes from
        another sweep (``manifest``). Cheap: nothing is compiled.
        """
        cdir = os.path.join(out_dir, "chunks")
        if not os.path.isdir(cdir):
            return {}
        on_disk = sorted(f for f in os.listdir(cdir) if f.startswith("chunk_") and f.endswith(".npz"))
        if not on_disk:
            return {}
        mpath = os.path.join(cdir, "manifest.json")
        manifest = self.manifest()
        old = json.load(open(mpath)) if os.path.exists(mpath) else {}
        differ = [k for k in manifest if old.get(k) != manifest[k]]
        if differ:
            raise StaleChunks(f"{cdir} holds {len(on_disk)} chunk(s) of a different sweep (it differs in: "
                              f"{', '.join(differ)}); run without --resume to start afresh, or give another --out")
        fp, n_chunks = self.fingerprint(), -(-self.spec.n // self.chunk)
        kept = {}
        for c in range(n_chunks):
            path = os.path.join(cdir, f"chunk_{c:05d}.npz")
            if os.path.exists(path):
                with np.load(path) as z:
                    if str(z["fingerprint"]) != fp:
                        raise StaleChunks(f"{path} is not from this sweep; run without --resume")
                kept[c] = path
        return kept

    def run(self, out_dir: str | None = None, resume: bool = False, progress=None) -> SweepResult:
        """Run every chunk; with ``out_dir``, keep each finished chunk on disk.

        Each chunk is written atomically (a temporary file, then a rename), so a
        killed run leaves whole chunks only. ``resume=True`` keeps the chunks already
        in ``out_dir/chunks`` if they come from this very sweep (``manifest``), and
        raises ``StaleChunks`` naming what differs if they do not. Without
        ``resume``, old chunks there are discarded first.
        """
        n = self.spec.n
        chunks = [np.arange(i, min(i + self.chunk, n)) for i in range(0, n, self.chunk)]
        fp, manifest = self.fingerprint(), self.manifest()
        cdir = None if out_dir is None else os.path.join(out_dir, "chunks")
        results = [None] * len(chunks)
        if cdir:
            kept = self.check_resume(out_dir) if resume else {}
            os.makedirs(cdir, exist_ok=True)
            if not resume:
                for f in os.listdir(cdir):
                    if f.startswith("chunk_") and f.endswith(".npz"):
                        os.remove(os.path.join(cdir, f))
            for c, path in kept.items():
                with np.load(path) as z:
                    results[c] = {k: z[k] for k in self.metric_names}
            mpath = os.path.join(cdir, "manifest.json")
            tmp = f"{mpath}.tmp"
            with open(tmp, "w") as f:
                json.dump(manifest, f, indent=1, sort_keys=True)
            os.replace(tmp, mpath)
        todo = [c for c in range(len(chunks)) if results[c] is None]
        done0 = len(chunks) - len(todo)
        self.kept_chunks = done0
        run_s = 0.0
        for j, c in enumerate(todo):
            t0 = time.perf_counter()
            first = self.compile_s is None
            results[c] = self.run_chunk(chunks[c])
            dt = time.perf_counter() - t0 - (self.compile_s if first else 0.0)
            run_s += dt
            if cdir:
                tmp = os.path.join(cdir, f".chunk_{c:05d}.tmp.npz")
                np.savez(tmp, fingerprint=fp, chunk=self.chunk, **results[c])
                os.replace(tmp, os.path.join(cdir, f"chunk_{c:05d}.npz"))
            self.kept_chunks = done0 + j + 1
            if progress is not None:
                progress(done0 + j + 1, len(chunks))
        table = dict(self.samples)
        for k in self.metric_names:
            table[k] = np.concatenate([r[k] for r in results])
        ran = sum(len(chunks[c]) for c in todo)
        out = SweepResult(table=table, summary=self._summary(table, ran, run_s))
        out.summary.update(resumed_chunks=done0, chunks=len(chunks), fingerprint=fp)
        return out

    def _summary(self, table, ran, run_s):
        ok = ~(table["flipped"] | table["nonfinite"]) & np.isfinite(table["l_star_m"])
        ls = table["l_star_m"][ok]
        q = {f"q{int(100 * p):02d}": float(np.quantile(ls, p)) for p in (0.05, 0.25, 0.5, 0.75, 0.95)} if ok.any() else {}
        return {
            "count": int(len(table["mu"])), "flip_probability": float(np.mean(table["flipped"])),
            "slip_probability": float(np.mean(table["slipped"])),
            "slip_threshold_mm": 1e3 * sim.Health().slip_slide,
            "slide_mm_quantiles": {f"q{int(100 * p):02d}": float(np.nanquantile(table["slide_mm"], p))
                                   for p in (0.5, 0.9, 0.99)},
            "slide_onset_mm_median": float(np.nanmedian(table["slide_onset_mm"])),
            "nonfinite_count": int(np.sum(table["nonfinite"])),
            "zone2_reached_fraction": float(np.mean(np.isfinite(table["l_star_m"]))),
            "l_star_quantiles_m": q,
            "env_steps_per_s": (ran * self.steps_per_env / run_s) if run_s > 0 else None,
            "steps_per_env": self.steps_per_env, "compile_s": self.compile_s, "run_s": run_s,
            "chunk": self.chunk, "devices": len(self.devices),
            "platform": self.devices[0].platform, "varied_model_fields": self.fields,
            "fingerprint": self.spec.fingerprint(), "seed": self.spec.seed,
        }


FLAGS = ("flipped", "slipped", "contact_lost", "nonfinite")

#: The parameters ``sensitivities=True`` differentiates the metrics by (forward mode).
SENS_PARAMS = ("mu", "com_offset_x", "com_offset_y")
#: finite-difference steps of the compiled model tangents (linear fields: exact at any step)
_SENS_STEP = {"mu": 1e-2, "com_offset_x": 1e-3, "com_offset_y": 1e-3}


def sens_columns() -> tuple:
    """The sensitivity columns: d_<metric>_d_<param> (metric unit per parameter unit)."""
    return tuple(f"d_{m}_d_{q}" for m in task1.SENS_METRICS for q in SENS_PARAMS)


def assert_same_results(a: dict, b: dict, rtol=2e-4, atol=2e-5):
    """Two sweep tables agree, to float tolerance, wherever the physics is not chaotic.

    Once a tip slips, the run is chaotic: a different batch shape rounds
    floats differently, and that can decide whether the vehicle then pitches
    past the flip threshold. So ``slipped`` must agree everywhere. The other
    flags must agree where nothing slipped, and the metrics where no flag
    is set.
    """
    np.testing.assert_array_equal(a["slipped"], b["slipped"], err_msg="slipped")
    calm = ~np.asarray(a["slipped"])
    for k in FLAGS:
        np.testing.assert_array_equal(np.asarray(a[k])[calm], np.asarray(b[k])[calm], err_msg=k)
    ok = ~np.any([a[k] for k in FLAGS], axis=0)
    for k in METRICS:
        if k not in FLAGS:
            # slides and travels are in mm: 1 um is float rounding of a path summed over ticks
            tol = 1e-3 if k.endswith("_mm") else atol
            np.testing.assert_allclose(np.asarray(a[k])[ok], np.asarray(b[k])[ok], rtol=rtol, atol=tol,
                                       equal_nan=True, err_msg=k)


def write_table(path_npz: str, path_csv: str, table: dict):
    np.savez_compressed(path_npz, **table)
    names = list(table)
    with open(path_csv, "w") as f:
        f.write(",".join(names) + "\n")
        for i in range(len(table[names[0]])):
            f.write(",".join(_fmt(table[k][i]) for k in names) + "\n")


def _fmt(x):
    if isinstance(x, (bool, np.bool_)):
        return "1" if x else "0"
    return "" if not np.isfinite(x) else f"{float(x):.6g}"
