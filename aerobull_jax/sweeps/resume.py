"""Resume that cannot lie: what a chunk's results depend on, and the chunk files on disk.

A sweep's ``manifest`` is one hash per part its numbers depend on (the spec, Params,
the options, the sampling, the chunk size, the platform, the numerics (JAX's precision
and the XLA flags), the versions, the code).
The code part hashes every source file of the package and the MJCF (``code_hash``):
a module the rollout uses cannot be left off a list, because there is no list of what is
hashed; only what shows or reads results (``PRESENTATION``) is left out.
Chunks are written to a temporary file and renamed, so a killed run leaves whole
chunks only; each names the samples it holds and carries a checksum of its arrays. A
resume keeps them only if every part matches and each chunk is whole, holds the samples
its place says, and matches its checksum.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os

import numpy as np


class StaleChunks(ValueError):
    """The chunks on disk come from another sweep (spec, Params, options or code)."""


def _package_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


#: Folders of the package that hold no code of its own: an installed package maps the MJCF's
#: folder in as ``aerobull_jax/mjcf`` (with an ``__init__.py``), a source checkout does not, and
#: the MJCF is hashed on its own; so the same code hashes the same installed or not.
_NOT_CODE = ("__pycache__", "mjcf")


#: What shows or reads results and never feeds a sweep's numbers, left out of ``code_hash`` so that
#: a change to how results are shown leaves every study and stored program valid: the command
#: line (its values reach a sweep through the spec and Params, which are hashed), the figures, the
#: viewer and its re-run of a study's sample (which checks its row against the stored one), the
#: offscreen renderer and the report. tests/test_resume.py checks that the numerical core (the
#: simulation, the controllers, the tasks, the sweeps, the model) imports none of them.
PRESENTATION = ("cli", "plots", "viewer.py", "render.py", "report.py", os.path.join("jobs", "view_sample.py"),
                os.path.join("sweeps", "rerun.py"))


def presentation(rel: str) -> bool:
    """Whether the package file ``rel`` (relative to the package) is one of ``PRESENTATION``; not
    ``cli/__init__.py``, which sets the process up (XLA flags, the compile cache) before any command."""
    if rel == os.path.join("cli", "__init__.py"):
        return False
    return any(rel == p or rel.startswith(p + os.sep) for p in PRESENTATION)


def source_files() -> list:
    """Every Python source of the package, relative to its folder, sorted (what ``code_hash`` reads)."""
    root = _package_root()
    out = []
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x not in _NOT_CODE)
        out += [os.path.relpath(os.path.join(d, f), root) for f in files if f.endswith(".py")]
    return sorted(out)


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """sha256 of the MJCF and of every source file of the package but ``PRESENTATION`` (16 hex digits)."""
    from aerobull_jax import model

    root = _package_root()
    h = hashlib.sha256()
    for rel in (f for f in source_files() if not presentation(f)):
        with open(os.path.join(root, rel), "rb") as f:
            h.update(rel.encode() + b"\0" + f.read())
    with open(model.mjcf_path(), "rb") as f:
        h.update(b"mjcf\0" + f.read())
    return h.hexdigest()[:16]


def versions(also: tuple = ()) -> dict:
    """The versions of this package, JAX, MuJoCo, MJX and NumPy, and of the packages ``also``
    (None where one is not installed)."""
    import importlib.metadata as md

    from aerobull_jax import __version__

    out = {"aerobull-jax": __version__}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", *also):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def numerics() -> dict:
    """The JAX and XLA settings that change a result: float64 or not, the matmul precision,
    the random-number generator (its implementation, and whether threefry is partitionable:
    the same key then draws other noise), and the XLA flags."""
    import jax

    return {"x64": bool(jax.config.jax_enable_x64), "matmul_precision": str(jax.config.jax_default_matmul_precision),
            "prng": str(jax.config.jax_default_prng_impl),
            "threefry_partitionable": bool(jax.config.jax_threefry_partitionable),
            "xla_flags": os.environ.get("XLA_FLAGS", "")}


def _json_default(x):
    """NumPy scalars as the Python numbers JSON writes back (so that a study's record, read
    again, hashes the same), anything else by its str."""
    return x.item() if hasattr(x, "item") and getattr(x, "ndim", 0) == 0 else str(x)


def short_hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=_json_default).encode()).hexdigest()[:16]


def fingerprint(manifest: dict) -> str:
    return short_hash(manifest)


def chunk_path(cdir: str, c: int) -> str:
    return os.path.join(cdir, f"chunk_{c:05d}.npz")


def finished_chunks(out_dir: str) -> int:
    """How many chunk files ``out_dir/chunks`` holds (by name only)."""
    cdir = os.path.join(out_dir, "chunks")
    if not os.path.isdir(cdir):
        return 0
    return sum(f.startswith("chunk_") and f.endswith(".npz") for f in os.listdir(cdir))


def checksum(results: dict) -> str:
    """sha256 of a chunk's arrays (names, dtypes, shapes and bytes), 16 hex digits."""
    h = hashlib.sha256()
    for k in sorted(results):
        a = np.ascontiguousarray(results[k])
        h.update(f"{k}\0{a.dtype.str}\0{a.shape}\0".encode() + a.tobytes())
    return h.hexdigest()[:16]


def _check_chunk(path: str, fp: str, idx, columns=()) -> None:
    """A chunk on disk is this sweep's, holds the samples ``idx`` (a row of each of ``columns``
    for each) and matches its checksum."""
    try:
        with np.load(path) as z:
            files = set(z.files)
            if not {"fingerprint", "samples", "checksum"} <= files:
                raise StaleChunks(f"{path} is not a chunk of this version (no sample indices or checksum); "
                                  f"run with --fresh to start over")
            if str(z["fingerprint"]) != fp:
                raise StaleChunks(f"{path} is not from this sweep; run with --fresh to start over")
            if not np.array_equal(z["samples"], idx):
                raise StaleChunks(f"{path} holds samples {int(z['samples'][0])}..{int(z['samples'][-1])}, not its "
                                  f"place's {int(idx[0])}..{int(idx[-1])}; delete it or run with --fresh")
            results = {k: z[k] for k in files - {"fingerprint", "chunk", "samples", "checksum"}}
            short = [k for k in columns if k not in results or np.ndim(results[k]) < 1
                     or len(results[k]) != len(idx)]
            if short:
                raise StaleChunks(f"{path} lacks {len(idx)} rows of {short[0]}; delete it or run with --fresh")
            if str(z["checksum"]) != checksum(results):
                raise StaleChunks(f"{path} is damaged (its arrays do not match its checksum); delete it or run "
                                  f"with --fresh")
    except StaleChunks:
        raise
    except Exception:  # noqa: BLE001 - a truncated or foreign file, named in one line
        raise StaleChunks(f"{path} is damaged (not a whole chunk); delete it or run with --fresh") from None


def kept_chunks(out_dir: str, manifest: dict, chunks: list, columns=()) -> dict:
    """The chunks in ``out_dir/chunks`` that a resume keeps: {chunk index: path}.

    ``chunks`` lists each chunk's sample indices. Raises ``StaleChunks``, naming what
    differs, if any chunk there comes from another sweep, holds other samples, or is
    damaged. Cheap: nothing is compiled.
    """
    cdir = os.path.join(out_dir, "chunks")
    if not os.path.isdir(cdir):
        return {}
    on_disk = sorted(f for f in os.listdir(cdir) if f.startswith("chunk_") and f.endswith(".npz"))
    if not on_disk:
        return {}
    mpath = os.path.join(cdir, "manifest.json")
    old = {}
    if os.path.exists(mpath):
        try:
            with open(mpath) as f:
                old = json.load(f)
        except (OSError, ValueError):
            raise StaleChunks(f"{mpath} is damaged (not JSON); run with --fresh to start over") from None
        if not isinstance(old, dict):
            raise StaleChunks(f"{mpath} is damaged (not a manifest); run with --fresh to start over")
    else:
        raise StaleChunks(f"{cdir} holds {len(on_disk)} chunk(s) but no manifest.json: it cannot be told whose "
                          f"they are; run with --fresh to start over")
    differ = [k for k in manifest if old.get(k) != manifest[k]]
    if differ:
        raise StaleChunks(f"{cdir} holds {len(on_disk)} chunk(s) of a different sweep (it differs in: "
                          f"{', '.join(differ)}); run with --fresh to start over, or give another --out")
    fp, kept = fingerprint(manifest), {}
    for c, idx in enumerate(chunks):
        path = chunk_path(cdir, c)
        if os.path.exists(path):
            _check_chunk(path, fp, np.asarray(idx), columns)
            kept[c] = path
    extra = sorted(set(on_disk) - {os.path.basename(chunk_path(cdir, c)) for c in range(len(chunks))})
    if extra:
        raise StaleChunks(f"{os.path.join(cdir, extra[0])} has no place in this sweep of {len(chunks)} chunk(s); "
                          f"run with --fresh to start over")
    return kept


def _plain(x):
    """A number as JSON writes it back (NumPy scalars as Python ones, ints kept: the spec's hash reads them)."""
    return x.item() if hasattr(x, "item") else x


def study_record(sw) -> dict:
    """What a study's folder keeps to make its ``Sweep`` ``sw`` again (``sweeps.rerun``): the task,
    the spec, the arguments the sweep was made with, its chunk, its device count and the numerics
    it ran under (readable, where the manifest holds only their hashes). The grid is a list of
    (name, points) pairs: its order is the order of the samples."""
    sp = sw.spec
    made = json.loads(json.dumps(sw.made_with, default=_json_default))  # plain Python values, as hashed
    return {"task": sw.task.name, "devices": len(sw.devices), "numerics": numerics(),
            "spec": {"table": {k: [float(x) for x in v] for k, v in sp.table.items()},
                     "ranges": {k: [_plain(x) for x in v] for k, v in sp.ranges.items()},
                     "grid": [[k, int(v)] for k, v in sp.grid.items()], "samples": int(sp.samples),
                     "seed": int(sp.seed), "duration": sp.duration, "noise_group": int(sp.noise_group)},
            **made, "chunk": int(sw.chunk)}


#: the file beside the manifest that says how to make the sweep again (``sweeps.rerun``)
STUDY_FILE = "study.json"


def write_study(out: str, record: dict, manifest: dict):
    """A finished study's ``STUDY_FILE`` beside its table: its record and manifest, atomically and
    compact (a design's table is most of it)."""
    path = os.path.join(out, STUDY_FILE)
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump({"record": record, "manifest": manifest}, f)
    os.replace(tmp, path)


def write_manifest(cdir: str, manifest: dict, study: dict | None = None):
    """The manifest (and ``study``, the sweep's own record, as ``STUDY_FILE``), each atomically."""
    os.makedirs(cdir, exist_ok=True)
    for name, obj in (("manifest.json", manifest), (STUDY_FILE, study)):
        if obj is None:
            continue
        path = os.path.join(cdir, name)
        tmp = f"{path}.tmp"
        with open(tmp, "w") as f:  # the study's record in its own order (a table's columns, a grid's axes)
            json.dump(obj, f, indent=1 if name == "manifest.json" else None, sort_keys=name == "manifest.json")
        os.replace(tmp, path)


def write_chunk(cdir: str, c: int, fp: str, chunk: int, results: dict, samples):
    """One finished chunk, atomically (a temporary file, then a rename), with the indices of
    the samples it holds and a checksum of its arrays."""
    tmp = os.path.join(cdir, f".chunk_{c:05d}.tmp.npz")
    np.savez(tmp, fingerprint=fp, chunk=chunk, samples=np.asarray(samples, np.int64),
             checksum=checksum(results), **results)
    os.replace(tmp, chunk_path(cdir, c))


def drop_chunks(cdir: str):
    for f in os.listdir(cdir):
        if f.startswith("chunk_") and f.endswith(".npz"):
            os.remove(os.path.join(cdir, f))
