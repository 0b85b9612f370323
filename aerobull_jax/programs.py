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
(tests/test_programs.py). What the key cannot see is code from outside the package that a
caller passes in (a task of one's own, under a name of the package's): run such a study with
``--no-compile-cache``. Every exportable program runs its exported form, traced now, loaded,
or with the store off, so that a run's numbers do not depend on which. Nothing evicts old
entries (each is a few hundred kB); deleting the folder costs only a trace.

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
    from aerobull_jax.sweeps import resume

    return resume.versions(_ALSO)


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


#: a stored file: this line, the sha256 of the serialized program (hex) and a newline, then it;
#: a file whose bytes do not match their checksum (truncated, flipped, foreign) is traced afresh
_MAGIC = b"aerobull-program 1\n"


def _load(path: str, leaves):
    from jax import export

    try:
        with open(path, "rb") as f:
            raw = f.read()
        if not raw.startswith(_MAGIC):
            return None
        digest, blob = raw[len(_MAGIC):len(_MAGIC) + 64], raw[len(_MAGIC) + 65:]
        if hashlib.sha256(blob).hexdigest().encode() != digest:
            return None
        exp = export.deserialize(bytearray(blob))
    except Exception:  # noqa: BLE001 - a missing or unreadable file: trace afresh
        return None
    want = [(tuple(x.shape), x.dtype) for x in leaves]
    if [(tuple(a.shape), a.dtype) for a in exp.in_avals] != want:
        return None
    return exp


def _store(path: str, exp) -> bool:
    tmp = None
    try:
        blob = bytes(exp.serialize())
        blob = _MAGIC + hashlib.sha256(blob).hexdigest().encode() + b"\n" + blob
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would keep a shared cache folder's other users out
        os.replace(tmp, path)  # whole or absent: two runs storing at once write the same bytes
        return True
    except Exception:  # noqa: BLE001 - a full disk, a read-only folder, an output JAX cannot serialize
        if tmp is not None and os.path.exists(tmp):
            try:
                os.remove(tmp)  # no partial file left behind
            except OSError:
                pass
        return False


def _export(fn, leaves, tree):
    """``fn`` traced and lowered for ``leaves`` (flat), for the platform their devices are on;
    None where JAX cannot export it (a host callback, a custom call export does not allow)."""
    from jax import export

    flat = jax.jit(lambda *xs: fn(*jax.tree.unflatten(tree, xs)))
    specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None)) for x in leaves]
    devs = getattr(getattr(leaves[0], "sharding", None), "device_set", None) if leaves else None
    platform = next(iter(devs)).platform if devs else jax.default_backend()
    if platform == "gpu":  # a device says "gpu"; export names the runtime ("cuda" or "rocm")
        platform = export.default_export_platform()
    try:
        return export.export(flat, platforms=[platform])(*specs)
    except Exception:  # noqa: BLE001 - the program itself is fine: it is compiled the plain way
        return None


def compile(fn, args: tuple, parts: dict, store: str | None = None):
    """``fn`` (jitted) compiled for ``args``: (callable of an ``args`` tuple, where it came from).

    Where: ``"stored"`` (loaded from the store, not traced), ``"traced"`` (traced now, and
    stored) or ``"unstored"`` (the store is off, the arguments have no stable key, or the
    program cannot be exported). ``store`` is the store's folder (default ``folder()``). An
    exportable program always runs its exported form, stored or not, so that a run's numbers
    do not depend on whether the store was on."""
    base = folder() if store is None else store
    leaves, tree = jax.tree.flatten(args)
    path = None
    if base is not None:
        try:
            path = os.path.join(base, key(parts, args) + ".jaxexport")
        except ValueError:
            path = None
    exp = _load(path, leaves) if path else None
    if exp is not None:
        try:
            compiled = jax.jit(exp.call).lower(*leaves).compile()
            return (lambda *a: compiled(*jax.tree.leaves(a))), "stored"
        except Exception:  # noqa: BLE001 - bytes that deserialize but do not compile: trace afresh
            exp = None
    exp = _export(fn, leaves, tree)
    if exp is None:
        return fn.lower(*args).compile(), "unstored"
    source = "traced" if path and _store(path, exp) else "unstored"
    compiled = jax.jit(exp.call).lower(*leaves).compile()
    return (lambda *a: compiled(*jax.tree.leaves(a))), source
