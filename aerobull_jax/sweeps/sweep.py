"""The sweep: any task over a ``SweepSpec``, vmapped, chunked, sharded and resumable.

One compiled program per task shape (samples per chunk, duration, trace rate, model
options): every model field a study can vary is always batched (``model_fields.FIELDS``)
and every other quantity is an input leaf, so sweeps over different quantities, the
tuner's batches and the resume tests share one program. A flagged sample (flipped,
NaN) freezes at its last good state in the rollout, so it cannot poison its
neighbours.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time

import jax
import jax.numpy as jp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from aerobull_jax import axes, implicit, model_fields, programs, sim
from aerobull_jax import model as model_mod
from aerobull_jax._mjx import mjx
from aerobull_jax.params import Params
from aerobull_jax.sweeps import derivative, inputs
from aerobull_jax.sweeps import resume as store
from aerobull_jax.sweeps.plan import (BYTES_PER_ENV_FACTOR, auto_chunk, auto_devices, device_bytes_limit, round_up,
                                      trace_bytes)
from aerobull_jax.sweeps.spec import SweepSpec

def take(tree, tree_axes, i):
    """Sample i of a batched pytree with vmap ``tree_axes`` (None: shared)."""
    return jax.tree.map(lambda a, x: x if a is None else x[i], tree_axes, tree, is_leaf=lambda a: a is None)


def _check_spec(spec: SweepSpec, task, ideal: bool):
    if ideal:
        if "motor_tau" in spec.varied:
            raise ValueError("motor_tau cannot be swept on the ideal vehicle (its rotors have no lag)")
        if "sensor_noise" in spec.varied:
            raise ValueError("sensor_noise cannot be swept on the ideal vehicle (it measures exactly)")
    idle = [k for k in spec.varied if not axes.get(k).acts_in(task.name)]
    if idle:
        raise ValueError(f"{idle[0]} does not act in {task.name} (it acts in {', '.join(axes.AXES[idle[0]].tasks)})")


@dataclasses.dataclass
class SweepResult:
    table: dict  # name -> (n,) parameters and metrics
    summary: dict


class Sweep:
    """A compiled sweep runner for one spec and task: build once, run chunks.

    ``task`` is a ``tasks.base.Task`` (default Task 1). ``iterations``,
    ``ls_iterations`` and ``floor_contacts`` change the model (speed studies);
    ``remat``, ``solver_grad`` (None: ``implicit`` with ``forward``, else ``unrolled``) and
    ``frozen_s`` only change how the rollout is
    differentiated (``sim.make_rollout``; the tuner sets them): the policy
    parameters run under ``stop_gradient`` for the first ``frozen_s`` seconds.
    ``forward`` names the directions of the forward-mode program (``sweeps.derivative``:
    model quantities and gains); ``sensitivities=True`` is ``forward=SENS_PARAMS``, and the
    table then gains a d_<metric>_d_<param> column for each model quantity. ``cone``,
    ``impratio``: the friction cone (``impratio`` None: ``Task.impratio``, else the MJCF's).
    """

    def __init__(self, spec: SweepSpec, params: Params = Params(), chunk: int | None = None,
                 devices=None, sample_hz: float | None = None, iterations: int | None = None,
                 ls_iterations: int | None = None, floor_contacts: bool = False,
                 remat: bool = False, solver_grad: str | None = None, frozen_s: float = 0.0,
                 tolerance: float | None = None, unroll: int = 1, ideal: bool = False,
                 sensitivities: bool = False, task=None, forward: tuple = (), cone: str | None = None,
                 impratio: float | None = None):
        task = derivative._task1().TASK if task is None else task
        impratio = task.impratio if impratio is None else impratio
        #: what it was made with (but the spec, task and devices): a study keeps it to rerun any sample
        self.made_with = {"params": dataclasses.asdict(params), "chunk": chunk, "sample_hz": sample_hz,
                          "iterations": iterations, "ls_iterations": ls_iterations, "floor_contacts": floor_contacts,
                          "remat": remat, "solver_grad": solver_grad, "frozen_s": frozen_s, "tolerance": tolerance,
                          "unroll": unroll, "ideal": bool(ideal), "sensitivities": bool(sensitivities),
                          "forward": list(forward), "cone": cone, "impratio": impratio}
        if ideal:
            params = params.ideal()
        forward = derivative.check_names(derivative.SENS_PARAMS if sensitivities else forward)
        # derivatives pass the contact solver by its implicit derivative unless told otherwise;
        # a rollout that is not differentiated runs plain mjx.step (the same primal, less work)
        solver_grad = ("implicit" if forward else "unrolled") if solver_grad is None else solver_grad
        if forward and task.name != "task1":
            raise ValueError("sensitivities are Task 1's (l*, l at 89 deg, the over-displacement)")
        _check_spec(spec, task, ideal)
        sample_hz = task.sample_hz if sample_hz is None else sample_hz
        self.task, self.ideal = task, bool(ideal)
        self.spec, self.params = spec, params
        # model options (None: the MJCF's solver settings), for speed studies
        self.options = {"iterations": iterations, "ls_iterations": ls_iterations,
                        "floor_contacts": floor_contacts, "tolerance": tolerance,
                        **({"cone": cone, "impratio": impratio} if cone or impratio else {})}
        self._remat, self._solver_grad, self._frozen_s, self._unroll = remat, solver_grad, frozen_s, unroll
        # the metrics' fields and what a view of one sample needs (sim.REPLAY_FIELDS): a study's sample runs
        # again on this very program (sweeps.rerun); the forward-mode program, keeping no trace, drops them
        self.trace_fields = tuple(dict.fromkeys((*task.metric_fields, *sim.REPLAY_FIELDS)))
        self.kept_chunks = 0
        # devices=None: every local device, except that small CPU sweeps use fewer
        self.devices = auto_devices(spec.n, jax.devices()) if devices is None else list(devices)
        nd = len(self.devices)
        self.base = model_mod.build(params, model_mod.Variant(), **self.options)
        if forward:  # derivatives through the unrolled solver are NaN on an elliptic cone
            implicit.check_solver_grad(self.base.mj_model, solver_grad)
        platform = self.devices[0].platform
        # every quantity that acts in the task; one the spec leaves alone takes the task's own value
        self.samples = self._draw(spec)
        #: every model field a study can vary, batched whatever this spec varies (one program)
        self.fields = list(model_fields.FIELDS)
        self._set_forward(forward)
        self.cfg = task.config()
        duration = task.duration(self.cfg, self.samples) if spec.duration is None else spec.duration
        self.ticks, self.n_trace = sim.sampling(params, duration, sample_hz)
        mj = self.base.mj_model
        # an environment's Data and its temporaries, and its trace (the outputs of two chunks in flight)
        self.bytes_per_env = BYTES_PER_ENV_FACTOR * sum(
            x.nbytes for x in jax.tree.leaves(mjx.make_data(self.base.mjx_model)) if hasattr(x, "nbytes")) + (
            trace_bytes(self.trace_fields, self.n_trace, mj.nq, mj.nu, sim.N_PHASES))
        self.chunk = auto_chunk(spec.n, nd, platform, self.bytes_per_env,
                                device_bytes_limit(self.devices[0])) if chunk is None else int(chunk)
        if self.chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {self.chunk}")
        self.chunk_asked = self.chunk
        # a chunk past the samples would only simulate padding; every device gets a whole share
        self.chunk = min(round_up(self.chunk, nd), round_up(spec.n, nd))
        self.sample_hz = sample_hz
        self.steps_per_env = self.n_trace * self.ticks * params.substeps
        # trace samples whose ticks all come before frozen_s (see sim.make_rollout)
        frozen_samples = min(self.n_trace, math.ceil(frozen_s * params.control_hz - 1e-9) // self.ticks)
        policy = task.make_policy(self.base.idx, self.base.mj_model.nu)
        self.policy = policy  # the tuner builds its plain rollout from it
        rollout = sim.make_rollout(self.base, policy, self.n_trace, self.ticks, fields=self.trace_fields,
                                   remat=remat, solver_grad=solver_grad, frozen_samples=frozen_samples,
                                   unroll=unroll)
        self.rollout = rollout  # (mx, params, pp, d0, state0, env) -> (trace, final); tuning reuses it
        state0 = task.state0

        def one(mx, pp, d0, env):
            trace, (_, last, _) = rollout(mx, params, pp, d0, state0(), env)
            # the metric fields' trace too: the tuner scores its objective on it (one program for
            # a sweep's chunks and the tuner's evaluations); a sweep's table leaves it on the device
            return {**task.metrics(trace, params), **(task.final(last, params) if task.final else {}), "trace": trace}

        self.mx_axes = model_fields.axes(self.base.mjx_model)
        self._qpos0 = task.initial_qpos(self.base, self.cfg, params)
        self._d0 = mjx.make_data(self.base.mjx_model)
        if forward:
            one_fwd = derivative.make_one(rollout, task, params, self.base.idx.tip_pair)
            self._fn = jax.jit(jax.vmap(one_fwd, in_axes=(self.mx_axes, 0, 0, 0, 0)))
        else:
            self._fn = jax.jit(jax.vmap(one, in_axes=(self.mx_axes, 0, 0, 0)))
        self.mesh = Mesh(np.array(self.devices), ("batch",))
        # the compiled program and its compile time, shared with every sweep ``like`` this one
        self._program = {"compiled": None, "compile_s": None, "source": None}
        self._compiled_here = False

    def _draw(self, spec: SweepSpec) -> dict:
        # every quantity that acts in the task; one the spec leaves alone takes the task's own value
        own = {**self.task.nominal(), **({"sensor_noise": 0.0} if self.ideal else {})}  # the ideal vehicle measures exactly
        samples = {k: (np.full(spec.n, float(own[k])) if k in own and k not in spec.varied else v)
                   for k, v in spec.draw().items() if axes.AXES[k].acts_in(self.task.name)}
        model_fields.check_values(self.params, inputs.model_values(samples, self.ideal), spec.n)
        return samples

    def like(self, spec: SweepSpec, forward: tuple | None = None) -> "Sweep":
        """A sweep of ``spec`` that runs on this sweep's compiled program: as long, in chunks as
        large, on the same devices, with as many forward-mode directions (``forward``, default
        this sweep's). The tuner's gradient and a sensitivity check share one compile this way."""
        forward = self.forward if forward is None else derivative.check_names(forward)
        if len(forward) != len(self.forward):
            raise ValueError(f"the program differentiates along {len(self.forward)} directions, not {len(forward)}")
        _check_spec(spec, self.task, self.ideal)
        samples = self._draw(spec)
        duration = self.task.duration(self.cfg, samples) if spec.duration is None else spec.duration
        if sim.sampling(self.params, duration, self.sample_hz) != (self.ticks, self.n_trace):
            raise ValueError("the spec must run as long as this sweep's")
        other = copy.copy(self)
        other.spec, other.samples, other.kept_chunks, other._compiled_here = spec, samples, 0, False
        other.made_with = {**self.made_with, "forward": list(forward), "sensitivities": False}
        other._set_forward(forward)
        return other

    def _set_forward(self, forward: tuple):
        self.forward = forward
        self.sensitivities = any(q in derivative.SENS_PARAMS for q in forward)
        #: the table's metric columns: the task's, and the sensitivities if asked
        self.metric_names = self.task.columns + ((*derivative.sens_columns(forward), *derivative.smooth_columns())
                                                 if self.sensitivities else ())

    # ------------------------------------------------------------------ a chunk's inputs
    def nominal_pp(self):
        """The task's policy parameters at every nominal (the ideal vehicle reads a load cell)."""
        pp = self.task.policy_params(self.params, cfg=self.cfg)
        return pp.replace(gains=pp.gains.with_gate(load_cell=self.params.is_ideal))

    def values(self, idx) -> dict:
        """Every quantity of ``axes.AXES`` for the samples ``idx``: name -> (n,) float64."""
        idx = np.asarray(idx)
        return {k: v[idx] for k, v in self.samples.items()}

    def batch(self, idx) -> inputs.Batch:
        """The policy parameters and environments of the samples ``idx`` (no model: cheap). A
        sample's key depends on its index only (its group's, ``SweepSpec.noise_group``), so the
        chunking cannot change its noise."""
        return inputs.batch(self.nominal_pp(), self.values(idx), self.spec.seed,
                            np.asarray(idx) // int(self.spec.noise_group), fold=not self.task.common_noise)

    def inputs(self, idx):
        """(batched model, policy parameters, start data, environment[, ``derivative.Directions``]) of the
        samples ``idx``, sharded over the sweep's devices: the compiled program's arguments."""
        values = self.values(idx)
        n = len(idx)
        mx, _ = inputs.model(self.base, self.params, values, n, self.ideal)
        b = self.batch(idx)
        qpos = self.start_qpos(b)
        d0 = jax.vmap(lambda q: self._d0.replace(qpos=q))(jp.asarray(qpos, dtype=self._d0.qpos.dtype))
        args = (self._shard(mx, self.mx_axes), self._shard(b.pp, 0), self._shard(d0, 0), self._shard(b.env, 0))
        if self.forward:
            args = args + (self._shard(derivative.directions(self, values, n, self.forward), 0),)
        return args

    def start_qpos(self, b: inputs.Batch) -> np.ndarray:
        """(n, nq) the start configurations of a ``Batch``'s samples (its task's start positions)."""
        return inputs.start_qpos(self._qpos0, self.base.idx.qpos_root, np.asarray(self.task.start(b.pp.cfg), np.float64))

    def chunks(self) -> list:
        """Each chunk's sample indices, in order (the last one may be short: it is padded)."""
        n = self.spec.n
        return [np.arange(i, min(i + self.chunk, n)) for i in range(0, n, self.chunk)]

    def _shard(self, tree, tree_axes):
        batched = NamedSharding(self.mesh, PartitionSpec("batch"))
        shared = NamedSharding(self.mesh, PartitionSpec())
        if not isinstance(tree_axes, int):
            return jax.tree.map(lambda a, x: jax.device_put(x, shared if a is None else batched),
                                tree_axes, tree, is_leaf=lambda a: a is None)
        return jax.device_put(tree, batched)

    def start_chunk(self, idx, pp_map=None):
        """Prepare the inputs of the samples ``idx`` and dispatch their program, without waiting
        for it (JAX runs it asynchronously): (outputs in flight, len(idx)).

        ``pp_map``, if given, edits the batched policy parameters first; the tuner
        evaluates other gains with the same compiled sweep.
        """
        idx = np.asarray(idx)
        pad = self.chunk - len(idx)
        full = np.concatenate([idx, np.repeat(idx[-1:], pad)]) if pad > 0 else idx
        t0 = time.perf_counter()
        args = self.inputs(full)
        if pp_map is not None:
            args = (args[0], pp_map(args[1]), *args[2:])
        return self.call(args, t0), len(idx)

    def call(self, args, t0=None):
        """The compiled program on ``args`` (``inputs``' tuple), compiled at its first call;
        outputs in flight."""
        prog = self._program
        if prog["compiled"] is None:
            t0 = time.perf_counter() if t0 is None else t0
            # the first chunk's inputs compile model_fields' program too: counted as compile, not run;
            # a program of this shape traced before, here or by another run, is loaded (programs)
            prog["compiled"], prog["source"] = programs.compile(self._fn, args, self.program_parts())
            prog["compile_s"] = time.perf_counter() - t0
            self._compiled_here = True
        return prog["compiled"](*args)

    def program_parts(self) -> dict:
        """What the compiled program depends on besides its arguments' shapes: the manifest
        without the spec and the chunk size (``programs.compile``'s key)."""
        return {k: v for k, v in self.manifest().items() if k not in ("spec", "chunk")}

    @property
    def program_source(self) -> str | None:
        """Where the program came from (``programs.compile``): None before the first chunk."""
        return self._program["source"]

    @property
    def compile_s(self) -> float | None:
        """Seconds this sweep spent compiling its program (with its first inputs): None before
        its first chunk, 0.0 where another sweep ``like`` it had compiled the program."""
        if self._compiled_here or self._program["compile_s"] is None:
            return self._program["compile_s"]
        return 0.0

    def finish_chunk(self, started) -> dict:
        """Wait for a chunk of ``start_chunk``: its metrics, dict of (len(idx),) arrays."""
        out, n = started
        out = jax.tree.map(lambda x: np.asarray(x)[:n], jax.block_until_ready(
            {k: v for k, v in out.items() if k != "trace"}))
        if self.sensitivities:
            out = {**out, **derivative.columns(out, self.forward)}
        return {k: v for k, v in out.items() if k in self.metric_names}

    def run_chunk(self, idx, pp_map=None) -> dict:
        """Metrics (dict of (len(idx),) arrays) of the samples ``idx`` (see ``start_chunk``)."""
        return self.finish_chunk(self.start_chunk(idx, pp_map))

    # ------------------------------------------------------------------ resume
    def manifest(self) -> dict:
        """What a chunk's results depend on, one hash per part (``fingerprint`` hashes them all).

        The spec; Params; the task, the solver and model options; the trace rate
        and the duration; the chunk size; the platform (a GPU rounds differently);
        JAX's precision and the XLA flags (``store.numerics``);
        the versions of this package, JAX, MuJoCo and MJX; and every source file of
        the package with the MJCF (``store.code_hash``).
        """
        h = store.short_hash
        return {
            "spec": self.spec.fingerprint(),
            "params": h(dataclasses.asdict(self.params)),
            "options": h({**self.options, "remat": self._remat, "solver_grad": self._solver_grad,
                          "frozen_s": self._frozen_s, "unroll": self._unroll, "ideal": self.ideal,
                          **({"forward": list(self.forward)} if self.forward else {}),
                          **({"task": self.task.name} if self.task.name != "task1" else {})}),
            "sampling": h({"ticks_per_sample": self.ticks, "n_trace": self.n_trace}),
            "chunk": str(self.chunk),
            "platform": self.devices[0].platform,
            "numerics": h(store.numerics()),
            "versions": h(store.versions()),
            "code": store.code_hash(),
        }

    def fingerprint(self) -> str:
        return store.fingerprint(self.manifest())

    def check_resume(self, out_dir: str) -> dict:
        """The chunks in ``out_dir/chunks`` that a resume keeps: {chunk index: path}.

        Raises ``StaleChunks``, naming what differs, if any chunk there comes from
        another sweep (``manifest``). Cheap: nothing is compiled.
        """
        return store.kept_chunks(out_dir, self.manifest(), self.chunks(), self.metric_names)

    def run(self, out_dir: str | None = None, resume: bool = False, progress=None) -> SweepResult:
        """Run every chunk; with ``out_dir``, keep each finished chunk on disk.

        Each chunk is written atomically (a temporary file, then a rename), so a
        killed run leaves whole chunks only. ``resume=True`` keeps the chunks already
        in ``out_dir/chunks`` if they come from this very sweep (``manifest``), and
        raises ``StaleChunks`` naming what differs if they do not. Without
        ``resume``, old chunks there are discarded first.
        """
        chunks = self.chunks()
        fp, manifest = self.fingerprint(), self.manifest()
        cdir = None if out_dir is None else f"{out_dir}/chunks"
        results = [None] * len(chunks)
        if cdir:
            kept = self.check_resume(out_dir) if resume else {}
            store.write_manifest(cdir, manifest, store.study_record(self))
            if not resume:
                store.drop_chunks(cdir)
            for c, path in kept.items():
                with np.load(path) as z:
                    results[c] = {k: z[k] for k in self.metric_names}
        todo = [c for c in range(len(chunks)) if results[c] is None]
        done0 = len(chunks) - len(todo)
        self.kept_chunks = done0
        # the inputs of chunk j + 1 are prepared (on the host) while the device runs chunk j
        t0, compile_s = time.perf_counter(), self.compile_s or 0.0
        started = self.start_chunk(chunks[todo[0]]) if todo else None
        for j, c in enumerate(todo):
            following = self.start_chunk(chunks[todo[j + 1]]) if j + 1 < len(todo) else None
            results[c] = self.finish_chunk(started)
            started = following
            if cdir:
                store.write_chunk(cdir, c, fp, self.chunk, results[c], chunks[c])
            self.kept_chunks = done0 + j + 1
            if progress is not None:
                progress(done0 + j + 1, len(chunks))
        run_s = time.perf_counter() - t0 - ((self.compile_s or 0.0) - compile_s)
        table = dict(self.samples)
        for k in self.metric_names:
            table[k] = np.concatenate([r[k] for r in results])
        ran = sum(len(chunks[c]) for c in todo)
        out = SweepResult(table=table, summary=self._summary(table, ran, run_s))
        out.summary.update(resumed_chunks=done0, chunks=len(chunks), fingerprint=fp)
        return out

    def _summary(self, table, ran, run_s):
        ok = ~(table["flipped"] | table["nonfinite"])
        out = {
            "count": int(len(table["flipped"])), "flip_probability": float(np.mean(table["flipped"])),
            "nonfinite_count": int(np.sum(table["nonfinite"])),
            "env_steps_per_s": (ran * self.steps_per_env / run_s) if run_s > 0 else None,
            "steps_per_env": self.steps_per_env, "compile_s": self.compile_s, "run_s": run_s,
            "program": self.program_source,
            "chunk": self.chunk, "devices": len(self.devices), "platform": self.devices[0].platform,
            "varied_model_fields": self.fields, "fingerprint": self.spec.fingerprint(), "seed": self.spec.seed,
            "task": self.task.name,
        }
        return {**out, **self.task.summary(table, ok)}
