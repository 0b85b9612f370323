"""What the jobs share: JSON summaries, output folders, progress lines, images."""

from __future__ import annotations

import json
import math
import os
import sys
import time


def log(msg: str):
    """A progress line on stderr (stdout carries the results)."""
    print(msg, file=sys.stderr, flush=True)


def jsonable(v):
    """JSON-ready copy: NumPy scalars to Python, NaN and inf to null, recursively."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if hasattr(v, "tolist") and getattr(v, "ndim", 0) > 0:
        return jsonable(v.tolist())
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_json(path: str, obj) -> str:
    """Write ``obj`` as JSON atomically: a killed run never leaves half a file."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(jsonable(obj), f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)
    return path


def write_summary(out_dir: str, summary: dict) -> str:
    return write_json(os.path.join(out_dir, "summary.json"), summary)


def prepare_out(path: str) -> str:
    """Create the output folder and check that it is writable (``ValueError`` if not)."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".aerobull_write_test")
        with open(probe, "w") as f:
            f.write("")
        os.remove(probe)
    except OSError as e:
        raise ValueError(f"cannot write to output folder {path!r}: {e.strerror or e}") from None
    return path


def progress_bar(label):
    """A one-line terminal progress display with an ETA: a ``(done, total)`` callback."""
    start = []

    def show(done, total):
        done = int(done)
        if not start:  # the clock starts at the first report, after compilation
            start.append((time.perf_counter(), done))
        t0, d0 = start[0]
        el = time.perf_counter() - t0
        rate = (done - d0) / el if el > 0 and done > d0 else 0.0
        eta = (total - done) / rate if rate else float("nan")
        bar = "#" * int(30 * done / total)
        end = "\n" if done >= total else ""
        print(f"\r{label} [{bar:<30}] {done}/{total}  {el:5.1f} s, ETA {eta:5.1f} s", end=end,
              file=sys.stderr, flush=True)

    return show


def still(path, built, qpos):
    """Render one frame to ``path``, or say why not and return None (only the image is skipped)."""
    from aerobull_jax import render

    try:
        render.still(built.mj_model, qpos, path)
    except render.RenderUnavailable as e:
        log(f"skipping {os.path.basename(path)}: {e}")
        return None
    return path


def video(out, name, built, trace):
    """Write an animated GIF of a trace, or say why not and return None."""
    from aerobull_jax import render

    path = os.path.join(out, name)
    try:
        render.animation(built.mj_model, trace["qpos"], trace["t"], path)
    except render.RenderUnavailable as e:
        log(f"skipping {name}: {e}")
        return None
    return os.path.basename(path)
