"""Offscreen rendering with MuJoCo: stills and animations of a trace.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported, so
``choose_backend()`` must run before ``import mujoco`` (the CLI calls it first).
Headless machines need OSMesa (Debian: ``apt-get install libosmesa6``) or EGL.
Without either, ``RenderUnavailable`` says why, and the caller skips only
the image.
"""

from __future__ import annotations

import ctypes.util
import os

import numpy as np


class RenderUnavailable(RuntimeError):
    """No offscreen GL context could be made."""


def choose_backend() -> str | None:
    """Set MUJOCO_GL (and PYOPENGL_PLATFORM) for a headless machine, unless the user has.

    Returns the backend chosen, or None when the user's setting stands or none
    is found.
    """
    if os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY"):
        return None
    for backend, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    return None


def _renderer(mj_model, height, width):
    import mujoco

    try:
        return mujoco.Renderer(mj_model, height, width)
    except Exception as e:  # the GL libraries raise many kinds of errors
        gl = os.environ.get("MUJOCO_GL", "default")
        raise RenderUnavailable(
            f"offscreen rendering is not available (MUJOCO_GL={gl}: {e}); on Debian, "
            f"'apt-get install libosmesa6' gives OSMesa") from None


def frames(mj_model, qposes, height=480, width=640, camera="side"):
    """Render each qpos (N, nq) from ``camera``; yields (H, W, 3) uint8 images."""
    import mujoco

    r = _renderer(mj_model, height, width)
    d = mujoco.MjData(mj_model)
    try:
        for q in np.atleast_2d(qposes):
            d.qpos[:] = q
            mujoco.mj_forward(mj_model, d)
            r.update_scene(d, camera=camera)
            yield r.render().copy()
    finally:
        r.close()  # before interpreter exit, or osmesa's teardown prints a traceback


def still(mj_model, qpos, path, height=720, width=960, camera="side"):
    """Write one rendered frame as PNG."""
    from PIL import Image

    img = next(frames(mj_model, qpos, height, width, camera))
    Image.fromarray(img).save(path)
    return path


def animation(mj_model, qposes, times, path, fps=15, height=360, width=480, camera="side"):
    """Write an animated GIF of a trace, resampled to ``fps``."""
    from PIL import Image

    times = np.asarray(times)
    want = np.arange(times[0], times[-1], 1.0 / fps)
    pick = np.searchsorted(times, want).clip(0, len(times) - 1)
    imgs = [Image.fromarray(f) for f in frames(mj_model, np.asarray(qposes)[pick], height, width, camera)]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0,
                 optimize=True)
    return path
