"""The contract between a task and the machinery that runs it (the rollout, sweeps, tuning,
identify): typed pytrees, not tuples or dicts.

A task's policy is a pure function ``policy(pp, params, t, meas, state) -> (ctrl, state, info)``:

* ``pp`` (``PolicyParams``): the controller's gains, the task's configuration and the arm
  controller's model of the arm; every leaf may be batched over samples.
* ``info`` (``PolicyInfo``): what the policy tells the health flags and the trace each
  control tick.
* ``Task`` names a task's pieces, so that a sweep, the tuner or identify take any task.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PolicyParams:
    """The policy's parameters.

    Attributes:
      gains: ``control.cascade.Gains``, every controller gain.
      cfg: the task's configuration (``Task1Config``, ``Task2Config``, ``ProbeConfig``).
      arm: ``control.arm.ArmModel``, the arm controller's model of the arm it carries.
    """

    gains: Any
    cfg: Any
    arm: Any

    def replace(self, **kw) -> "PolicyParams":
        return dataclasses.replace(self, **kw)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PolicyInfo:
    """What a policy reports each control tick.

    Attributes:
      phase: () int32, the task's phase (``sim.N_PHASES`` at most).
      expect_contact: () bool, the tip should touch the wall now (a missing contact counts
        toward ``contact_lost``).
      scored: () bool, the tip's slide now counts toward ``slipped``.
      f_gate: () N, the tip force the contact gate reads (load cell or observer).
      alpha_ref: () rad, the tilt command.
      l_ref: () m, the plate command.
      thrust: (8,) N, the rotor commands.
      tau_arm: (2,) N m, the arm's joint torque commands.
      setpoint: ``control.cascade.Setpoint``, the attitude loop's set-point of this tick (a
        two-rate rollout runs the loop on it on each remaining physics step of the tick).
    """

    phase: jax.Array
    expect_contact: jax.Array
    scored: jax.Array
    f_gate: jax.Array
    alpha_ref: jax.Array
    l_ref: jax.Array
    thrust: jax.Array
    tau_arm: jax.Array
    setpoint: Any = None


@dataclasses.dataclass(frozen=True)
class Task:
    """One task, as the shared machinery sees it.

    Attributes:
      name: the task's name (``aerobull sweep --task NAME``).
      config: a function returning the default configuration (a pytree dataclass).
      state0: a function returning the policy's initial state.
      make_policy: ``(model.Index, nu) -> policy``.
      policy_params: ``(params, gains=None, cfg=None) -> PolicyParams`` at the task's nominals.
      initial_qpos: ``(built, cfg, params) -> (nq,)`` the start configuration.
      duration: ``(cfg, samples) -> s``, the run a study scores by default (``samples``: the
        study's draws, name -> (n,) array, for a task whose timeline they move).
      metric_fields: the trace fields ``metrics`` reads.
      metrics: ``(trace, params) -> dict`` of JAX scalars, jittable and vmappable.
      columns: the metric names a study's table keeps.
      summary: ``(table, ok) -> dict``, the study's headline statistics (``ok``: the samples
        that neither flipped nor went non-finite).
      start: ``cfg -> (3,)`` m, the start position in the configuration (the root of the
        initial qpos).
      nominal: ``() -> dict``, the task's own values of quantities of ``axes`` that differ
        from the table's nominal (a quantity a study does not vary takes them).
      sample_hz: Hz, the trace rate a study records the task at by default.
      common_noise: every sample of a study reads the same noise and gust sequence (the key
        of ``Env.make(seed)``) instead of a key of its own.
      flags: the columns that are health flags (booleans).
      final: ``(policy state, params) -> dict`` of JAX scalars from the policy's last state (what
        the trace does not hold, e.g. the friction probe's estimate), or None.
      impratio: the wall contact's impratio the task flies on (MuJoCo's ratio of the friction
        rows' impedance to the normal's: the higher, the less a held tip creeps), or None for
        the MJCF's (10).
    """

    name: str
    config: Callable[[], Any]
    state0: Callable[[], Any]
    make_policy: Callable
    policy_params: Callable
    initial_qpos: Callable
    duration: Callable[[Any, dict], float]
    metric_fields: tuple
    metrics: Callable
    columns: tuple
    summary: Callable
    start: Callable = lambda cfg: cfg.p0
    nominal: Callable[[], dict] = dict
    sample_hz: float = 10.0
    common_noise: bool = False
    flags: tuple = ("flipped", "slipped", "contact_lost", "nonfinite")
    final: Callable | None = None
    impratio: float | None = None
