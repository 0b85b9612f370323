"""Trace files (``*.npz`` with a ``meta`` record) and the fitted channels of a trace."""

from __future__ import annotations

import dataclasses
import json

import jax.numpy as jp
import numpy as np

from aerobull_jax.identify.replay import REPLAYS


#: The fitted channels: (trace field of the measurement, trace field of the simulation, its
#: columns, the first-pass weight's scale (the sensor's noise at S = 1, or a thrust step), unit).
CHANNELS = (
    ("meas_p", "p", 3, 0.002, "m"),
    ("meas_rpy", "rpy", 3, 0.0035, "rad"),
    ("meas_l", "l", 1, 1e-4, "m"),
    ("meas_alpha", "alpha", 1, 0.0017, "rad"),
    ("thrust", "thrust", 8, 0.1, "N"),
)
CHANNEL_NAMES = tuple(f"{m}[{j}]" if n > 1 else m for m, _, n, _, _ in CHANNELS for j in range(n))


def save_trace(path: str, trace: dict, meta: dict) -> str:
    """A trace as ``*.npz`` with its ``meta`` (the task and its settings, JSON); atomic."""
    import os

    tmp = f"{path}.tmp.npz"
    np.savez_compressed(tmp, meta=np.asarray(json.dumps(meta, sort_keys=True)), **trace)
    os.replace(tmp, path)
    return path


def load_trace(path: str) -> tuple[dict, dict]:
    """(trace, meta) of a trace file; ``ValueError`` with one line if it cannot be identified from."""
    try:
        with np.load(path, allow_pickle=False) as z:
            trace = {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"])) if "meta" in z.files else None
    except FileNotFoundError:
        raise ValueError(f"no such trace file: {path}") from None
    except (OSError, ValueError) as e:
        raise ValueError(f"{path} is not a trace file (*.npz): {e}") from None
    if meta is None:
        raise ValueError(f"{path} has no 'meta' record: write it with 'aerobull probe' or 'aerobull task1'")
    if meta.get("task") not in REPLAYS:
        raise ValueError(f"{path}: identify replays tasks {', '.join(REPLAYS)}, not {meta.get('task')!r}")
    task = REPLAYS[meta["task"]]
    lacks = [k for k in task.meta_keys if k not in meta]
    if lacks:
        raise ValueError(f"{path}: its meta lacks {', '.join(lacks)} (a trace from an older version?)")
    fields = {f.name for f in dataclasses.fields(task.config)}
    bad = sorted(set(meta["config"]) - fields) if isinstance(meta["config"], dict) else ["(not a map)"]
    if bad:
        raise ValueError(f"{path}: its meta's config has unknown fields {', '.join(bad)}")
    need = {"t", *(m for m, *_ in CHANNELS)}
    missing = sorted(need - set(trace))
    if missing:
        raise ValueError(f"{path} lacks the fields {', '.join(missing)} (a trace from an older version?)")
    if not all(np.all(np.isfinite(trace[k])) for k in need):
        raise ValueError(f"{path}: the measured channels hold NaN or inf")
    if bool(np.asarray(trace.get("flipped", [False]))[-1]):
        raise ValueError(f"{path}: the vehicle flipped in this trace; identify needs a trace that stays healthy")
    return trace, meta


def measured(trace: dict) -> np.ndarray:
    """(N, C) measured channels of a trace, in ``CHANNEL_NAMES`` order."""
    return np.concatenate([np.asarray(trace[m], np.float64).reshape(len(trace["t"]), n)
                           for m, _, n, _, _ in CHANNELS], axis=1)


def simulated(trace: dict):
    """(N, C) simulated channels of a rollout's trace (JAX)."""
    n = trace["t"].shape[0]
    return jp.concatenate([jp.reshape(trace[s], (n, k)) for _, s, k, _, _ in CHANNELS], axis=1)
