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


class ProgressBar:
    """A ``(done, total)`` progress callback for long runs, on ``stream`` (stderr).

    On a terminal: a ``tqdm`` bar with its rate and ETA. Elsewhere (a log file, CI): a plain
    line at the first report, every ``PLAIN_EVERY_S`` seconds, and once at the end, with the
    elapsed time, the rate and the ETA. The clock starts at the first report, which comes after
    the compile, so the rate is the run's own. Use it in a ``with`` block: a run that stops early
    (an error, Ctrl-C) closes the bar, so that the error starts on a line of its own."""

    def __init__(self, label, stream=None):
        self.label, self.stream = label, sys.stderr if stream is None else stream
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self._bar, self._t0, self._last, self._finished = None, None, -math.inf, False

    def __call__(self, done, total):
        done, total = int(done), int(total)
        if self._finished:
            return
        (self._draw if self.tty else self._plain)(done, total)
        self._finished = done >= total
        if self._finished:
            self.close()

    def _plain(self, done, total):
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = (now, done)
        t0, d0 = self._t0
        if done < total and now - self._last < PLAIN_EVERY_S:
            return
        self._last = now
        el = now - t0
        rate = (done - d0) / el if el > 0 and done > d0 else 0.0
        eta = "0 s" if done >= total else f"{(total - done) / rate:.0f} s" if rate else "unknown"
        print(f"{self.label}: {done}/{total} after {el:.0f} s, {rate:.3g}/s, ETA {eta}", file=self.stream, flush=True)

    def _draw(self, done, total):
        from tqdm import tqdm

        if self._bar is None:
            # the bar opens at the first report, with what was already done (a resume) counted
            self._bar = tqdm(total=total, initial=done, desc=self.label, file=self.stream, unit="",
                             dynamic_ncols=True, leave=True)
        self._bar.update(done - self._bar.n)

    def close(self):
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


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
