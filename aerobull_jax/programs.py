"""Traced programs kept on disk beside JAX's persistent compilation cache.

JAX's cache spares a second run a program's compile, not its tracing and lowering,
which cost about as much again for a closed-loop rollout (a Task 1 sweep chunk: 8 to
12 s of a CPU core, the forward-mode program over 20 s). ``compile`` stores the lowered
program (``jax.export``'s serialized StableHLO) under a key of everything it depends
on, and a later sweep of the same shape, in this process or another, loads it instead of
tracing it; its compile then comes from JAX's cache.

The key hashes what the caller says the program depends on (``parts``: for a sweep its
manifest without the spec and the chunk's samples), the shape, dtype and placement of
every argument and the arguments' tree structure (a model's static fields with it), and
what ``sweeps.resume`` hashes for a resume: every source file of the package and the
MJCF, the versions of the packages, and the numerics (float64 or not, the XLA flags).
So a changed program is traced afresh, never served from the store
(tests/test_programs.py). Every program runs the loaded form, whether it was just traced
or loaded, so that a run's numbers do not depend on which.

On only where JAX's persistent cache is (``devices.use_compile_cache``; off with
``--no-compile-cache``). A file that cannot be read, written or deserialized is traced
afresh and replaced, with no error: the store only saves time.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile

import jax
import numpy as np

#: the store's folder inside JAX's cache folder
SUBDIR = "aerobull-programs"
#: packages whose code a traced program holds, besides ``sweeps.resume.versions()``'
_ALSO = ("equinox", "optax", "optimistix")


def folder() -> str | None:
    """The store's folder, or None where JAX's persistent compilation cache is off."""
    root = jax.config.jax_compilation_cache_dir
    return os.path.join(root, SUBDIR) if root else None


def _versions() -> dict:
    import importlib.metadata as md

    from aerobull_jax.sweeps import resume

    out = resume.versions()
    for name in _ALSO:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


def _canon(aux):
    """A static value of a pytree node (a model's static fields: numbers, names, NumPy arrays
    that MJX wraps for hashing) as text that is the same in every process."""
    val = getattr(aux, "array", aux)  # mjx's _NumPyArrayHashWrapper holds its array in .array
    if isinstance(val, np.ndarray):
        return f"array{val.shape}{val.dtype}:{hashlib.sha256(np.ascontiguousarray(val).tobytes()).hexdigest()}"
    if isinstance(val, (tuple, list)):
        return "(" + ",".join(_canon(v) for v in val) + ")"
    if isinstance(val, dict):
        return "{" + ",".join(f"{k!r}:{_canon(v)}" for k, v in sorted(val.items(), key=lambda kv: repr(kv[0]))) + "}"
    text = repr(val)
    if _ADDRESS.search(text):  # an object known only by its address: no key can name it
        raise ValueError(f"a static value without a stable form: {text[:80]}")
    return text


def _tree_text(tree) -> str:
    data = tree.node_data()
    if data is None:
        return "*"
    typ, aux = data
    kids = ",".join(_tree_text(c) for c in tree.children())
    return f"{typ.__module__}.{typ.__qualname__}[{_canon(aux)}]({kids})"


def key(parts: dict, args) -> str:
    """The store's key of a program of ``args`` (a tuple) that depends on ``parts``. Raises
    ``ValueError`` where the arguments' tree holds a static value with no stable form."""
    from aerobull_jax.sweeps import resume

    leaves, tree = jax.tree.flatten(args)
    avals = [(tuple(x.shape), str(x.dtype), str(getattr(x, "sharding", None))) for x in leaves]
    blob = {"parts": parts, "avals": avals, "tree": hashlib.sha256(_tree_text(tree).encode()).hexdigest(),
            "code": resume.code_hash(), "versions": _versions(), "numerics": resume.numerics(),
            "backend": jax.default_backend(), "devices": [str(d) for d in jax.devices()]}
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _load(path: str, leaves):
    from jax import export

    try:
        with open(path, "rb") as f:
            exp = export.deserialize(bytearray(f.read()))
    except Exception:  # noqa: BLE001 - a missing, truncated or foreign file: trace afresh
        return None
    want = [(tuple(x.shape), x.dtype) for x in leaves]
    if [(tuple(a.shape), a.dtype) for a in exp.in_avals] != want:
        return None
    return exp


def _store(path: str, exp) -> bool:
    try:
        blob = exp.serialize()
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)  # whole or absent: two runs storing at once write the same bytes
        return True
    except Exception:  # noqa: BLE001 - a full disk, a read-only folder, an output JAX cannot serialize
        return False


def compile(fn, args: tuple, parts: dict, store: str | None = None):
    """``fn`` (jitted) compiled for ``args``: (callable of an ``args`` tuple, where it came from).

    Where: ``"stored"`` (loaded from the store, not traced), ``"traced"`` (traced now, and
    stored) or ``"unstored"`` (the store is off, or the arguments have no stable key).
    ``store`` is the store's folder (default ``folder()``)."""
    base = folder() if store is None else store
    if base is None:
        compiled = fn.lower(*args).compile()
        return compiled, "unstored"
    from jax import export

    leaves, tree = jax.tree.flatten(args)
    try:
        path = os.path.join(base, key(parts, args) + ".jaxexport")
    except ValueError:
        return fn.lower(*args).compile(), "unstored"
    exp, source = _load(path, leaves), "stored"
    if exp is None:
        flat = jax.jit(lambda *xs: fn(*jax.tree.unflatten(tree, xs)))
        specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None)) for x in leaves]
        exp, source = export.export(flat)(*specs), "traced"
        _store(path, exp)
    compiled = jax.jit(exp.call).lower(*leaves).compile()
    return (lambda *a: compiled(*jax.tree.leaves(a))), source
