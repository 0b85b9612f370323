"""The closed-loop re-run of a recorded task (probe or Task 1), from its trace's ``meta``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim
from aerobull_jax.control.cascade import Gains
from aerobull_jax.identify import windows
from aerobull_jax.params import Params
from aerobull_jax.tasks import common, probe, task1


@dataclasses.dataclass(frozen=True)
class Replay:
    """What re-runs a recorded task in closed loop: its policy, inputs and sampling."""

    built: model_mod.Built
    policy: object
    pp: object
    state0: object
    d0: object
    n_samples: int
    ticks: int
    env: object  # sim.Env: exact sensing in still air, with the flight's own latencies (``sensing_of``)
    #: ticks of each open-loop window of the roll axis (``windows``), 0 for none, and why none
    window_ticks: int = 0
    no_windows: str | None = "only the probe's free flight is replayed open loop"


def sensing_of(meta: dict):
    """The re-run's ``sim.Env``: exact sensing in still air (the noise and the wind are what the fit
    cannot know), with the latencies the flight stack had, which it does know: the IMU's (``meta["env"]``'s
    ``imu_delay_ms``, else the stack's default, 2 ms, none on the ideal vehicle) and the motion
    capture's (``delay_ms``). A re-run with a faster IMU than the flight's had biased the rotors' time
    constant by +0.17 ms (experiments/identify_bias.py, before this)."""
    from aerobull_jax import axes

    opts = meta.get("env") or {}
    imu = opts.get("imu_delay_ms")
    steps = (0 if meta.get("ideal") else None) if imu is None else round(float(imu) / axes.STEP_MS)
    kw = {} if steps is None else {"imu_delay": int(steps)}
    return sim.Env.make(0, noise_scale=0.0, delay=round(float(opts.get("delay_ms", 0.0)) / axes.TICK_MS), **kw)


def _replay_probe(params: Params, meta: dict) -> Replay:
    # the probe flies far from the wall: its replay's model has no wall pairs (a smaller
    # program; friction then has no field to act on, and is reported as not identifiable)
    built = model_mod.build(params, wall_contacts=False)
    cfg = probe.ProbeConfig().replace(**meta["config"])
    ticks, n = sim.sampling(params, cfg.duration(params), meta["sample_hz"])
    why = windows.usable(n, ticks, windows.WINDOW_TICKS)
    return Replay(built, probe.make_policy(built.idx, built.mj_model.nu), probe.policy_params(params, cfg=cfg),
                  probe.ProbeState.zero(), probe.initial_data(built, cfg, params), n, ticks, sensing_of(meta),
                  0 if why else windows.WINDOW_TICKS, why)


def _replay_task1(params: Params, meta: dict) -> Replay:
    # the wall is in the model: friction acts through the tip's contact, whose solver the
    # Jacobian passes by its implicit derivative (``implicit.solve``)
    built = model_mod.build(params)
    cfg = task1.Task1Config().replace(**meta["config"])
    g = meta["gains"]
    gains = Gains().with_sd(g["k_alpha"], g["k_alpha_i"]).with_gate(load_cell=bool(meta.get("ideal")))
    ticks, n = sim.sampling(params, meta["duration"], meta["sample_hz"])
    return Replay(built, task1.make_policy(built.idx, built.mj_model.nu),
                  task1.policy_params(params, model_mod.Variant(), gains, cfg), task1.Task1State.zero(),
                  common.initial_data(built, cfg, params), n, ticks, sensing_of(meta))


@dataclasses.dataclass(frozen=True)
class Replayable:
    """A task whose traces ``identify`` re-runs: how (``replay(params, meta)``), its config
    class (a trace's ``meta["config"]`` may name only its fields), and what the replay reads
    from a trace's meta."""

    replay: Callable
    config: type
    meta_keys: tuple
    windows: bool = False  # whether its replay fits open-loop windows too (``Replay.window_ticks``)


#: The tasks whose traces ``identify`` can re-run, by ``meta["task"]``.
REPLAYS = {"probe": Replayable(_replay_probe, probe.ProbeConfig, ("config", "sample_hz"), windows=True),
           "task1": Replayable(_replay_task1, task1.Task1Config, ("config", "gains", "duration", "sample_hz"))}


def config_record(cfg) -> dict:
    """A task's config as a trace's ``meta["config"]``: every field, as JSON lists."""
    return {f.name: np.asarray(getattr(cfg, f.name)).tolist() for f in dataclasses.fields(cfg)}


def params_of(meta: dict) -> Params:
    """The Params a trace flew: the ideal vehicle's or the default's, with its flight stack."""
    from aerobull_jax.identify.trace_io import stack_params

    params = Params().ideal() if meta.get("ideal") else Params()
    return stack_params(meta["stack"], params) if "stack" in meta else params


def expected_samples(meta: dict) -> int:
    """The trace samples a replay of ``meta`` makes (what the trace must hold); nothing is built."""
    params = params_of(meta)
    if meta["task"] == "probe":
        duration = probe.ProbeConfig().replace(**meta["config"]).duration(params)
    else:
        duration = meta["duration"]
    return sim.sampling(params, duration, meta["sample_hz"])[1]
