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
#: What the open-loop windows (``windows``) read besides the channels: the logged velocity and body
#: rates (their start) and the tick-mean controls (their input).
WINDOW_FIELDS = ("meas_v", "meas_omega", "ctrl_mean")
CHANNEL_NAMES = tuple(f"{m}[{j}]" if n > 1 else m for m, _, n, _, _ in CHANNELS for j in range(n))
#: The largest magnitude a measured channel can physically hold (SI): a value past it is a glitch
#: of the log, which the fit would otherwise answer by weighting its whole channel away.
CHANNEL_BOUNDS = {"meas_p": 100.0, "meas_rpy": 4.0, "meas_l": 1.0, "meas_alpha": 4.0, "thrust": 1000.0}
#: and of what the windows read: m/s, rad/s, and the controls (N, rad, m, N m)
WINDOW_BOUNDS = {"meas_v": 100.0, "meas_omega": 100.0, "ctrl_mean": 1000.0}


def save_trace(path: str, trace: dict, meta: dict) -> str:
    """A trace as ``*.npz`` with its ``meta`` (the task and its settings, JSON); atomic."""
    import os

    tmp = f"{path}.tmp.npz"
    np.savez_compressed(tmp, meta=np.asarray(json.dumps(meta, sort_keys=True)), **trace)
    os.replace(tmp, path)
    return path


def _read(path: str, need_meta: bool = True) -> tuple:
    """(arrays, meta) of an npz, or ``ValueError`` with one line whatever is wrong with it; without
    ``need_meta`` a file with no meta record gives meta None (Task 2's trace, for ``aerobull view``)."""
    import os
    import zipfile

    if not os.path.exists(path):
        raise ValueError(f"no such trace file: {path}")
    if os.path.isdir(path):
        raise ValueError(f"{path} is a folder, not a trace file (*.npz)")
    try:
        z = np.load(path, allow_pickle=False)
        if not hasattr(z, "files"):
            raise ValueError("it holds one bare array, not the arrays of a trace")
        with z:
            trace = {k: z[k] for k in z.files if k != "meta"}
            meta = str(z["meta"]) if "meta" in z.files else None
    except ValueError as e:
        why = "it holds Python objects (pickled), not arrays" if "pickle" in str(e) else str(e).split("\n")[0]
        raise ValueError(f"{path} is not a trace file (*.npz written by aerobull): {why}") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise ValueError(f"{path} is not a trace file (*.npz written by aerobull): it is empty, truncated or "
                         f"damaged ({type(e).__name__})") from None
    except Exception as e:  # noqa: BLE001 - zlib and friends on a damaged member: one line
        raise ValueError(f"{path} is not a whole trace file: {type(e).__name__}") from None
    if meta is None:
        if not need_meta:
            return trace, None
        raise ValueError(f"{path} has no 'meta' record: write it with 'aerobull probe' or 'aerobull task1'")
    try:
        meta = json.loads(meta)
    except ValueError:
        raise ValueError(f"{path}: its meta record is not JSON") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its meta record is not a JSON object (a {type(meta).__name__})")
    return trace, meta


def _number(path: str, meta: dict, key: str, positive: bool = True) -> float:
    import math

    x = meta.get(key)
    try:
        ok = not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(float(x))
    except OverflowError:  # a JSON integer past any float
        ok = False
    if not ok or (positive and x <= 0):
        raise ValueError(f"{path}: its meta's {key} must be a finite{' positive' if positive else ''} number, "
                         f"got {x!r}")
    return float(x)


def _check_meta(path: str, meta: dict, task) -> None:
    """Every meta field the replay reads has its type and range (one line otherwise)."""
    from aerobull_jax.jobs import checks

    lacks = [k for k in task.meta_keys if k not in meta]
    if lacks:
        raise ValueError(f"{path}: its meta lacks {', '.join(lacks)} (a trace from an older version?)")
    fields = {f.name for f in dataclasses.fields(task.config)}
    cfg = meta["config"]
    bad = sorted(set(cfg) - fields) if isinstance(cfg, dict) else ["(not a map)"]
    if bad:
        raise ValueError(f"{path}: its meta's config has unknown fields {', '.join(bad)}")
    defaults = task.config()
    for k, v in cfg.items():
        want = np.shape(getattr(defaults, k))
        try:
            a = np.asarray(v, dtype=np.float64)
            ok = a.shape == want and bool(np.all(np.isfinite(a))) and not isinstance(v, bool)
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            raise ValueError(f"{path}: its meta's config {k} must be {'a finite number' if not want else f'{want[0]} finite numbers'}, "
                             f"got {v!r}")
    try:
        hz = checks.sample_hz(_number(path, meta, "sample_hz"), name=f"{path}: its meta's sample_hz")
        if "duration" in meta:
            checks.duration(_number(path, meta, "duration"), name=f"{path}: its meta's duration")
        if "gains" in meta:
            g = meta["gains"]
            if not isinstance(g, dict) or set(g) != {"k_alpha", "k_alpha_i"}:
                raise ValueError(f"{path}: its meta's gains must be {{k_alpha, k_alpha_i}}, got {g!r}")
            for k in g:
                _number(path, g, k)
        if "env" in meta:
            e = meta["env"]
            if not isinstance(e, dict):
                raise ValueError(f"{path}: its meta's env must be a map, got {e!r}")
            known = {"seed", "sensor_noise", "delay_ms", "imu_delay_ms", "wind_sigma", "wind_tau", "wind_x"}
            if set(e) - known:
                raise ValueError(f"{path}: its meta's env has unknown fields {', '.join(sorted(set(e) - known))}")
            checks.env(**{k: v for k, v in e.items() if k != "seed"})
        if "stack" in meta:
            st = meta["stack"]
            if not isinstance(st, dict) or set(st) - {"sd_law", "attitude_hz", "motor_tau"}:
                raise ValueError(f"{path}: its meta's stack must map sd_law, attitude_hz and motor_tau, got {st!r}")
            # the flight stack it flew: Params validates it (a law, a rate, a lag)
            stack_params(st)
    except TypeError as e:
        raise ValueError(f"{path}: its meta holds a value of the wrong type ({e})") from None
    if "ideal" in meta and not isinstance(meta["ideal"], bool):
        raise ValueError(f"{path}: its meta's ideal must be true or false, got {meta['ideal']!r}")
    lag = (meta.get("stack") or {}).get("motor_tau", 0)
    if meta.get("ideal") and lag:
        raise ValueError(f"{path}: its meta says the ideal vehicle flew it, whose rotors have no lag, but its "
                         f"stack's motor_tau is {lag!r} s")
    for k in ("seed",):
        if k in meta and (isinstance(meta[k], bool) or not isinstance(meta[k], int)):
            raise ValueError(f"{path}: its meta's {k} must be an integer, got {meta[k]!r}")
    if "engine" in meta and not isinstance(meta["engine"], str):
        raise ValueError(f"{path}: its meta's engine must be a name, got {meta['engine']!r}")
    if "env" in meta and any(isinstance(v, bool) for v in meta["env"].values()):
        raise ValueError(f"{path}: its meta's env holds true/false where numbers belong")
    meta["sample_hz"] = hz


def stack_params(stack: dict, params=None):
    """``params`` (default ``Params()``) with a trace meta's flight stack (``meta["stack"]``)."""
    from aerobull_jax.params import Params

    params = Params() if params is None else params
    kw = {k: stack[k] for k in ("sd_law", "attitude_hz", "motor_tau") if k in stack}
    for k in ("attitude_hz", "motor_tau"):
        if k in kw and (isinstance(kw[k], bool) or not isinstance(kw[k], (int, float))):
            raise ValueError(f"its meta's stack {k} must be a number, got {kw[k]!r}")
    if "sd_law" in kw and not isinstance(kw["sd_law"], str):
        raise ValueError(f"its meta's stack sd_law must be a name, got {kw['sd_law']!r}")
    return params.replace(**kw)


def load_trace(path: str) -> tuple[dict, dict]:
    """(trace, meta) of a trace file; ``ValueError`` with one line if it cannot be identified from:
    not a whole npz, a meta of the wrong shape or types, channels missing, of another type or
    length, not finite, or past what they can physically hold."""
    trace, meta = _read(path)
    if meta.get("task") not in REPLAYS:
        raise ValueError(f"{path}: identify replays tasks {', '.join(REPLAYS)}, not {meta.get('task')!r}")
    task = REPLAYS[meta["task"]]
    _check_meta(path, meta, task)
    need = {"t", *(m for m, *_ in CHANNELS)}
    # the open-loop windows restart from the logged state and hold the tick-mean controls: a trace that
    # samples every tick needs them (one at a lower rate gets no windows, and is fitted without)
    windowed = task.windows and abs(float(stack_params(meta.get("stack") or {}).control_hz) / meta["sample_hz"] - 1) < 1e-9
    if windowed:
        need |= set(WINDOW_FIELDS)
    missing = sorted(need - set(trace))
    if missing:
        raise ValueError(f"{path} lacks the fields {', '.join(missing)} (a trace from an older version?)")
    t = trace["t"]
    if t.ndim != 1 or len(t) < 2 or not np.issubdtype(t.dtype, np.floating):
        raise ValueError(f"{path}: its t must be a 1-D float array of 2 or more samples, got {t.dtype} {t.shape}")
    if not np.allclose(np.diff(t), 1.0 / meta["sample_hz"], rtol=1e-3, atol=1e-6):
        raise ValueError(f"{path}: its t is not sampled every {1.0 / meta['sample_hz']:g} s, as its meta's "
                         f"sample_hz says")
    for m, _, n, _, _ in CHANNELS:
        a = trace[m]
        real = np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)
        if not real or a.shape not in ((len(t), n), (len(t),) * (n == 1)):
            raise ValueError(f"{path}: its {m} must be numeric of shape ({len(t)}, {n}) like t, got {a.dtype} {a.shape}")
    for m in WINDOW_FIELDS if windowed else ():
        a = trace[m]
        cols = 3 if m != "ctrl_mean" or a.ndim != 2 else a.shape[1]  # the controls' count: ``jobs.identify.check``
        if not np.issubdtype(a.dtype, np.floating) or a.ndim != 2 or a.shape != (len(t), cols):
            raise ValueError(f"{path}: its {m} must be a float array of shape ({len(t)}, "
                             f"{cols if m != 'ctrl_mean' else 'the actuators'}) like t, got {a.dtype} {a.shape}")
    if not all(np.all(np.isfinite(trace[k])) for k in need):
        raise ValueError(f"{path}: the measured channels hold NaN or inf")
    for m, bound in {**CHANNEL_BOUNDS, **(WINDOW_BOUNDS if windowed else {})}.items():
        big = np.flatnonzero(np.any(np.abs(np.reshape(trace[m], (len(t), -1))) > bound, axis=1))
        if big.size:
            raise ValueError(f"{path}: {m} holds {np.max(np.abs(trace[m])):.3g} at t = {float(t[big[0]]):g} s, past "
                             f"the {bound:g} it can physically reach (a glitch of the log; {big.size} sample(s))")
    flipped = np.asarray(trace.get("flipped", [False]))
    if flipped.dtype != bool:
        raise ValueError(f"{path}: its flipped must be true/false per sample, got {flipped.dtype}")
    if bool(flipped.ravel()[-1:].any()):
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
