"""One sample of a finished study, run again from what its folder stores (``aerobull view STUDY``).

A study keeps its record (``resume.study_record``: the task, the spec, the arguments its
``Sweep`` was made with, its chunk and device count, the numerics it ran under) with its
manifest: a finished study in ``study.json`` beside its ``sweep.npz`` (both checked against its
summary's checksums), a study that runs or was stopped in ``chunks/study.json`` beside its
chunks. ``load`` makes that sweep again and refuses, naming the part, where its manifest differs
from the stored one (other code, versions, numerics, platform): a re-run would then not be the
study's. The stored rows come from the table, or from the chunk files, checked as a resume
checks them.

``run_mjx`` runs the stored chunk that holds the sample again, at the chunk's shape, on as many
devices, on the study's own program (a sweep records what a view shows, ``sim.REPLAY_FIELDS``),
and compares the sample's row with the stored one (``compare``). ``run_c`` flies the sample
alone on the MuJoCo C engine, float64, from the same keys: it differs from the row by the
engines' round-off, which grows where the tip's friction sits at the cone's edge.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from aerobull_jax.sweeps import resume as store
from aerobull_jax.sweeps.spec import SweepSpec
from aerobull_jax.sweeps.sweep import Sweep

#: what ``--worst`` ranks by, per kind and task: the column, largest first (``flipped``: the
#: failure's time, earliest first; None: the table has no time, and the first flipped sample is taken)
WORST = {"flipped": {"task1": "fail_time_s", "task2": None, "energy": "fail_time_s"},
         "slide": {"task1": "slide_mm", "task2": "slide_push_mm", "energy": "travel_mm"},
         "over_displacement": {"task1": "max_over_displacement_m"}}
#: a float column of a re-run matches its stored row within this relative error (float32 round-off
#: of the same program; the C engine's difference is reported, not matched)
MATCH_RTOL = 1e-5
#: and this absolute error, in the column's unit, for columns near zero
MATCH_ATOL = 1e-7
#: the manifest's parts that the record cannot make, checked first (before anything is built)
OUTSIDE = ("code", "versions", "numerics", "platform")
_DAMAGED = (KeyError, TypeError, AttributeError, ArithmeticError)


@dataclasses.dataclass(frozen=True)
class Study:
    """A finished (or partly finished) study, made again.

    Attributes:
      folder: the study's folder.
      record: its ``chunks/study.json``.
      sweep: the ``Sweep`` it ran, made again (its primal program where the study ran a
        forward-mode one).
      rows: column -> (n,) the stored rows (NaN, or 0, where a chunk is missing).
      finished: (n,) bool, the samples whose chunk is on disk.
      match_required: whether a re-run on MJX must equal the stored rows: not where the study's
        rows came from its forward-mode program (sensitivities), whose primal rounds otherwise.
      notes: what differs from the study's run, in words.
    """

    folder: str
    record: dict
    sweep: Sweep
    rows: dict
    finished: np.ndarray
    match_required: bool = True
    notes: tuple = ()


_MISSING = object()


def _read_json(path: str):
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        return _MISSING
    except (OSError, ValueError, UnicodeDecodeError):
        raise ValueError(f"{path} is damaged (not JSON): run the study again") from None


def _differs(folder: str, part: str, stored: dict, record: dict) -> str:
    """One line of why the study cannot be re-run here, for the manifest's ``part``."""
    if part == "code":
        return (f"{folder} was run by other code (code hash {stored.get('code')}, this aerobull's "
                f"{store.code_hash()}): run the study again with this code, or view it with the aerobull that made it")
    if part == "numerics":
        now = store.numerics()
        was = record.get("numerics") if isinstance(record.get("numerics"), dict) else {}
        keys = [k for k in now if was.get(k) != now[k]]
        if keys == ["xla_flags"] and isinstance(was.get("xla_flags"), str):
            return (f"{folder} ran with XLA_FLAGS={was['xla_flags']!r}, this process with {now['xla_flags']!r} (on a "
                    f"CPU they hold the device count): start it with XLA_FLAGS={was['xla_flags']!r} (the CLI adds its "
                    f"own device count and compile flag only where XLA_FLAGS lacks them)")
        return f"{folder} ran under other numerics ({', '.join(f'{k} {was.get(k)!r}' for k in keys) or 'unknown'})"
    if part == "platform":
        return f"{folder} ran on {stored.get('platform')}, this process on another platform: re-run it there"
    if part == "versions":
        return f"{folder} ran with other versions of aerobull-jax, JAX or MuJoCo: install those, or run the study again"
    return f"{folder}'s {part} differs from what its study.json makes again: the folder is damaged or edited"


def _spec(record: dict) -> SweepSpec:
    s = dict(record["spec"])
    if not isinstance(s["grid"], list) or not all(isinstance(x, list) and len(x) == 2 for x in s["grid"]):
        raise TypeError("the grid must be a list of (name, points) pairs")
    s["grid"] = {str(k): int(v) for k, v in s["grid"]}  # (name, points) pairs, in the samples' order
    return SweepSpec(**s)


def _make(record: dict, task, spec, devices, primal: bool = True) -> Sweep:
    """The study's ``Sweep`` (``primal``: without its forward-mode directions), at the stored chunk."""
    from aerobull_jax.params import Params

    kw = {k: record[k] for k in ("sample_hz", "iterations", "ls_iterations", "floor_contacts", "remat",
                                 "solver_grad", "frozen_s", "tolerance", "unroll", "ideal", "cone", "impratio")}
    derivs = bool(record["forward"]) or bool(record["sensitivities"])
    if primal:
        forward, sens = (), False
        if kw["solver_grad"] is None and derivs:
            kw["solver_grad"] = "implicit"  # as the study's program ran its primal
    else:
        forward, sens = tuple(record["forward"]), bool(record["sensitivities"])
    sw = Sweep(spec, Params(**record["params"]), chunk=int(record["chunk"]), devices=devices, task=task,
               sensitivities=sens, forward=() if sens else forward, **kw)
    sw.chunk = int(record["chunk"])  # the stored shape, whatever the device count here rounds it to
    return sw


def _devices(n_dev: int, chunk: int) -> list:
    """The study's device count where this machine has as many, else the most that divide its chunk."""
    import jax

    avail = jax.devices()
    k = n_dev if len(avail) >= n_dev else max(j for j in range(1, len(avail) + 1) if chunk % j == 0)
    return avail[:k]


def _stored(folder: str) -> tuple:
    """(record, manifest, where, notes) of a study's folder: the finished study's ``study.json``
    (it and its sweep.npz checked against the checksums its summary.json lists), else
    ``chunks/study.json`` and ``chunks/manifest.json`` (a study that runs or was stopped)."""
    from aerobull_jax import outdir

    top = os.path.join(folder, store.STUDY_FILE)
    cdir = os.path.join(folder, "chunks")
    chunk_record = os.path.join(cdir, store.STUDY_FILE)
    if os.path.isfile(top):
        summary = outdir._summary(folder) or {}
        sums = summary.get("sha256") if isinstance(summary.get("sha256"), dict) else {}
        if not sums:  # a study nested in a command's folder (aerobull energy's draws): the parent lists its files
            parent, name = os.path.split(os.path.normpath(folder))
            up = outdir._summary(parent or ".") or {}
            up = up.get("sha256") if isinstance(up.get("sha256"), dict) else {}
            sums = {f: up.get(f"{name}/{f}") for f in (store.STUDY_FILE, "sweep.npz")}
        listed = [f for f in (store.STUDY_FILE, "sweep.npz") if isinstance(sums.get(f), str)]
        if len(listed) == 2:
            for f in listed:
                if outdir.sha256(os.path.join(folder, f)) != sums[f]:
                    raise ValueError(f"{os.path.join(folder, f)} is not the file its run wrote (its checksum in "
                                     f"summary.json differs): run the study again")
            both = _read_json(top)
            if not isinstance(both, dict) or not isinstance(both.get("record"), dict):
                raise ValueError(f"{top} is damaged (no record): run the study again")
            notes = ()
            chunk_manifest = _read_json(os.path.join(cdir, "manifest.json")) if os.path.isdir(cdir) else _MISSING
            if isinstance(chunk_manifest, dict) and chunk_manifest != both.get("manifest"):
                notes = (f"{cdir} holds another run's chunks: this is the finished study of {top}",)
            return both["record"], both.get("manifest"), top, notes
        if not os.path.isfile(chunk_record):
            raise ValueError(f"{folder}'s summary.json does not list {store.STUDY_FILE} and sweep.npz with their "
                             f"checksums: not a whole finished study; run it again")
    if not os.path.isdir(cdir):
        raise ValueError(f"{folder} is not a study's folder (it has no {store.STUDY_FILE} and no chunks/): give a "
                         f"folder that 'aerobull sweep' or 'aerobull robust' wrote")
    record = _read_json(chunk_record)
    if record is _MISSING:
        raise ValueError(f"{folder} keeps no {store.STUDY_FILE}: an aerobull older than this one wrote it, and kept no "
                         f"record to run a sample from; run the study again")
    if not isinstance(record, dict):
        raise ValueError(f"{chunk_record} is damaged (not a record): run the study again")
    stored = _read_json(os.path.join(cdir, "manifest.json"))
    if not isinstance(stored, dict):
        raise ValueError(f"{os.path.join(cdir, 'manifest.json')} is missing or damaged: run the study again")
    return record, stored, chunk_record, ()


def _table_rows(folder: str, columns, n: int) -> dict:
    """A finished study's rows of ``columns`` from its sweep.npz; one line if one is missing or short."""
    path = os.path.join(folder, "sweep.npz")
    try:
        with np.load(path) as z:
            rows = {k: np.asarray(z[k]) for k in columns if k in z.files}
    except Exception:  # noqa: BLE001 - checked whole already; anything else is one line too
        raise ValueError(f"{path} cannot be read: run the study again") from None
    short = [k for k in columns if k not in rows or rows[k].shape != (n,)]
    if short:
        raise ValueError(f"{path} lacks {n} rows of {short[0]}: run the study again")
    return rows


def load(folder: str, engine: str = "mjx") -> Study:
    """The study in ``folder`` made again; a one-line ``ValueError`` for a folder that is not a
    study's, a record that is missing or damaged, or a manifest that differs (``_differs``): the
    parts from outside the record (code, versions, numerics, platform) and the spec first, before
    anything is built. For a re-run on the C engine (``engine="c"``) the platform and the XLA flags
    do not matter (a GPU study's sample flies on a CPU machine too). Nothing is compiled."""
    import jax

    from aerobull_jax import tasks

    record, stored, where, notes = _stored(folder)
    if not isinstance(stored, dict):
        raise ValueError(f"{where} has no manifest: run the study again")
    damaged = f"{where} is damaged (a field is missing or of the wrong type): run the study again"
    try:
        spec = _spec(record)
        task = tasks.study_task(str(record["task"]))
        n_dev, chunk = int(record["devices"]), int(record["chunk"])
        if n_dev < 1 or chunk < 1:
            raise TypeError
    except _DAMAGED:
        raise ValueError(damaged) from None
    except ValueError as e:
        raise ValueError(f"{where} does not make a sweep here: {e}") from None
    now = {"code": store.code_hash(), "versions": store.short_hash(store.versions()),
           "numerics": store.short_hash(store.numerics()), "platform": jax.devices()[0].platform}
    # the C engine runs neither on the study's platform nor under its XLA flags (its keys: the rest of the numerics)
    skip = ("numerics", "platform") if engine == "c" else ()
    if engine == "c":
        was = record.get("numerics") if isinstance(record.get("numerics"), dict) else {}
        other = [k for k, v in store.numerics().items() if k != "xla_flags" and was.get(k) != v]
        if other:
            raise ValueError(_differs(folder, "numerics", stored, record))
    for part in (*OUTSIDE, "spec"):
        if part not in skip and stored.get(part) != (now[part] if part != "spec" else spec.fingerprint()):
            raise ValueError(_differs(folder, part, stored, record))
    devices = _devices(n_dev, chunk)
    try:
        sw = _make(record, task, spec, devices)
        derivs = bool(record["forward"]) or bool(record["sensitivities"])
        check = _make(record, task, spec, devices, primal=False) if derivs else sw
    except _DAMAGED:
        raise ValueError(damaged) from None
    except ValueError as e:
        raise ValueError(f"{where} does not make a sweep here: {e}") from None
    mine = check.manifest()
    differ = [k for k in mine if k not in skip and stored.get(k) != mine[k]]
    if differ:
        raise ValueError(_differs(folder, differ[0], stored, record))
    if where.endswith(os.path.join("chunks", store.STUDY_FILE)):
        rows, finished = _chunk_rows(folder, check, stored if skip else mine, sw.metric_names)
    else:
        rows, finished = _table_rows(folder, sw.metric_names, spec.n), np.ones(spec.n, bool)
    required = not derivs
    if derivs:
        notes += ("the study's rows come from its forward-mode program and its derivative columns are not run "
                  "again: the re-run's primal is compared, not required to match",)
    if len(devices) != n_dev:
        required = False
        notes += (f"re-run on {len(devices)} device(s); the study ran on {n_dev}: each device holds a larger share of "
                  f"the chunk, whose round-off can differ; compared, not required to match",)
    if engine == "mjx" and now["platform"] != "cpu" and "xla_gpu_exclude_nondeterministic_ops" not in str(
            store.numerics()["xla_flags"]):
        required = False
        notes += ("on a GPU, MJX's scatter-adds run as atomics, whose order (and round-off) can change from run to "
                  "run: compared, not required to match (XLA_FLAGS=--xla_gpu_exclude_nondeterministic_ops=true "
                  "for a run that is)",)
    return Study(folder, record, sw, rows, finished, required, notes)


def _chunk_rows(folder: str, check: Sweep, manifest: dict, columns) -> tuple:
    """(rows, finished) from the chunk files of a study that runs or was stopped, checked as a
    resume checks them."""
    chunks = check.chunks()
    try:
        kept = store.kept_chunks(folder, manifest, chunks, check.metric_names)
    except store.StaleChunks as e:
        raise ValueError(f"{e} (with the study's own command)") from None
    if not kept:
        raise ValueError(f"{folder} holds no finished chunk yet: resume the study first")
    rows, finished = {}, np.zeros(check.spec.n, bool)
    for ci, path in kept.items():
        with np.load(path) as z:
            for k in columns:
                v = np.asarray(z[k])
                if k not in rows:
                    rows[k] = np.full(check.spec.n, np.nan if v.dtype.kind == "f" else 0, v.dtype)
                rows[k][chunks[ci]] = v
        finished[chunks[ci]] = True
    return rows, finished


def pick(study: Study, sample: int | None = None, worst: str | None = None) -> tuple:
    """(sample index, why) of ``--sample`` or ``--worst``; a one-line ``ValueError`` otherwise."""
    n, rows, done, task = study.sweep.spec.n, study.rows, study.finished, study.sweep.task.name
    if (sample is None) == (worst is None):
        raise ValueError("give one of --sample I or --worst KIND with a study's folder")
    if sample is not None:
        if not 0 <= sample < n:
            raise ValueError(f"--sample must be in [0, {n - 1}] (the study has {n} samples), got {sample}")
        if not done[sample]:
            raise ValueError(f"sample {sample}'s chunk is not finished: resume the study first")
        return int(sample), f"sample {sample}"
    if worst not in WORST:
        raise ValueError(f"--worst must be one of {', '.join(WORST)}, got {worst!r}")
    if task not in WORST[worst]:
        raise ValueError(f"--worst {worst}: a {task} study has no such column (it has "
                         f"{', '.join(k for k, v in WORST.items() if task in v)})")
    col = WORST[worst][task]
    of = f"of {int(done.sum())} finished samples"
    if worst == "flipped":
        flipped = done & np.asarray(rows["flipped"], bool)
        if not flipped.any():
            raise ValueError(f"--worst flipped: none of the {int(done.sum())} finished samples flipped")
        if col is None:
            i = int(np.flatnonzero(flipped)[0])
            return i, f"the first flipped sample {of} ({int(flipped.sum())} flipped; a {task} table has no flip time): sample {i}"
        v = np.where(flipped, np.asarray(rows[col], np.float64), np.inf)
        i = int(np.argmin(v))
        return i, f"the earliest flip {of} ({int(flipped.sum())} flipped): sample {i}, {col} = {v[i]:g}"
    v = np.asarray(rows[col], np.float64)
    ok = done & np.isfinite(v)
    if not ok.any():
        raise ValueError(f"--worst {worst}: no finished sample has a finite {col}")
    i = int(np.flatnonzero(ok)[np.argmax(v[ok])])
    return i, f"the largest {col} {of}: sample {i}, {col} = {v[i]:g}"


def compare(row: dict, stored: dict, i: int) -> dict:
    """column -> {stored, rerun, abs_diff, match} of sample ``i``, and ``matches`` (every column)."""
    out, ok = {}, True
    for k, a in row.items():
        if k not in stored:
            continue
        a, b = np.asarray(a).item(), np.asarray(stored[k][i]).item()
        numbers = all(isinstance(x, (bool, int, float)) for x in (a, b))
        if numbers and a == b:
            diff, match = 0.0, True
        elif not numbers:
            diff, match = None, False
        elif isinstance(a, float) or isinstance(b, float):
            both_nan = np.isnan(a) and np.isnan(b)
            diff = 0.0 if both_nan else abs(float(a) - float(b))
            match = both_nan or diff <= MATCH_ATOL + MATCH_RTOL * abs(float(b))
        else:
            diff, match = None, False
        out[k] = {"stored": b, "rerun": a, "abs_diff": diff, "match": bool(match)}
        ok &= bool(match)
    return {"columns": out, "matches": ok}


def run_mjx(study: Study, i: int) -> tuple:
    """(row, trace) of sample ``i``: its stored chunk run again (every sample of it, at its
    shape); ``trace`` holds the sweep's ``trace_fields`` of sample ``i`` as NumPy arrays."""
    sw = study.sweep
    idx = sw.chunks()[i // sw.chunk]
    out, n = sw.start_chunk(idx)
    j = int(i - idx[0])
    trace = {k: np.asarray(v[j]) for k, v in out["trace"].items()}  # the one sample, cut on the device
    row = sw.finish_chunk((out, n))
    return {k: v[j] for k, v in row.items()}, trace


def sample_model(study: Study, i: int):
    """The ``model.Built`` of sample ``i``'s own vehicle, compiled by MuJoCo (its model quantities
    as a ``Variant``, its tool mass in Params), with the study's model options."""
    from aerobull_jax import model as model_mod
    from aerobull_jax.sweeps import inputs

    sw = study.sweep
    values = {k: float(v[0]) for k, v in inputs.model_values(sw.values([i]), sw.ideal).items()}
    p = sw.params if "m_tool" not in values else dataclasses.replace(sw.params, m_tool=values.pop("m_tool"))
    return model_mod.build(p, model_mod.Variant(**values), **sw.options)


def run_c(study: Study, i: int, built=None) -> tuple:
    """(row, trace) of sample ``i`` flown alone on the MuJoCo C engine (``sim.rollout_c``): its own
    vehicle (``sample_model``), its policy parameters, start and keys from the study's batch."""
    import jax

    from aerobull_jax import sim

    sw = study.sweep
    built = sample_model(study, i) if built is None else built
    b = sw.batch(np.array([i]))
    pp, env = jax.tree.map(lambda x: x[0], b.pp), jax.tree.map(lambda x: x[0], b.env)
    trace = sim.rollout_c(built, sw.policy, sw.params, pp, sw.start_qpos(b)[0], np.zeros(built.mj_model.nv),
                          sw.task.state0(), sw.n_trace, sw.ticks, env=env)
    row = {k: np.asarray(v) for k, v in sw.task.metrics(trace, sw.params).items() if k in sw.metric_names}
    return row, trace
