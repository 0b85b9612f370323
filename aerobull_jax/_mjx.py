"""MuJoCo MJX, imported once, quietly, at the versions this package is written for.

``import mujoco.mjx`` prints "Failed to import warp: ..." and "Failed to import
mujoco_warp: ..." when its optional Warp backend is missing, which it always is
here (aerobull-jax uses MJX's JAX backend only). Those two lines, and nothing
else, are dropped; any other output of the import is passed on.

``implicit.py`` uses private solver internals of mujoco-mjx 3.17, so another
version is refused at import with one clear line.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import re
import sys

#: (package, required version prefix): the range pyproject.toml pins.
SUPPORTED = (("mujoco", "4.0."), ("mujoco-mjx", "3.17."))
_OPTIONAL_BACKEND = re.compile(r"^Failed to import (warp|mujoco_warp):")


def check_versions():
    for name, prefix in SUPPORTED:
        try:
            have = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            raise ImportError(f"aerobull-jax needs {name} {prefix}x, which is not installed") from None
        if not have.startswith(prefix):
            raise ImportError(f"aerobull-jax needs {name} {prefix}x (its solver internals), found {have}; "
                              f"pip install '{name}=={prefix}*'")


def _import():
    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    check_versions()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from mujoco import mjx as module
    for line in buf.getvalue().splitlines():
        if not _OPTIONAL_BACKEND.match(line):
            print(line)
    return module


mjx = _import()
