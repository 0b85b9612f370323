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


#: s between two plain progress lines (when stderr is not a terminal: a log, CI)
PLAIN_EVERY_S = 10.0


def progress_bar(label, stream=None):
    """A ``(done, total)`` progress callback for long runs, on ``stream`` (stderr).

    On a terminal: a ``tqdm`` bar with its rate and ETA. Elsewhere (a log file, CI): a plain
    line at the first report, every ``PLAIN_EVERY_S`` seconds, and at the end, with the
    elapsed time, the rate and the ETA. The clock starts at the first report, which comes after
    the compile, so the rate is the run's own."""
    stream = sys.stderr if stream is None else stream
    state = {}

    def plain(done, total):
        now = time.perf_counter()
        if "t0" not in state:
            state.update(t0=now, d0=done, last=-math.inf)
        el = now - state["t0"]
        if done < total and now - state["last"] < PLAIN_EVERY_S:
            return
        state["last"] = now
        rate = (done - state["d0"]) / el if el > 0 and done > state["d0"] else 0.0
        eta = f"{(total - done) / rate:.0f} s" if rate else "unknown"
        print(f"{label}: {done}/{total} after {el:.0f} s, {rate:.3g}/s, ETA {eta}", file=stream, flush=True)

    def bar(done, total):
        from tqdm import tqdm

        if "bar" not in state:
            # the bar opens at the first report, with what was already done (a resume) counted
            state["bar"] = tqdm(total=total, initial=done, desc=label, file=stream, unit="", dynamic_ncols=True,
                                leave=True)
        b = state["bar"]
        b.update(done - b.n)
        if done >= total:
            b.close()

    tty = getattr(stream, "isatty", lambda: False)()
    return (lambda done, total: (bar if tty else plain)(int(done), int(total)))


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
