"""Closed-loop rollouts: MJX in one ``lax.scan``, and the MuJoCo C engine as an oracle.

Both engines run the *same* controller tick (``_tick``): it takes the raw
qpos/qvel, the time and the wall forces on the tip and the end effector, and
returns the actuator controls. Only the physics differ.

Timing: the controllers run at ``Params.control_hz`` (100 Hz, as in the seed)
with zero-order hold. The physics step is ``Params.dt`` = 2 ms, 5 steps per
tick. That is small enough to resolve MuJoCo's default 20 ms contact time
constant (it needs dt <= tc/2) and the tilt servo (about 40 rad/s).

The trace is sampled every ``ticks_per_sample`` control ticks. Health flags
(``flipped``, ``slipped``, ``contact_lost``, ``nonfinite``) are checked every
tick and latch; ``flipped`` means the vehicle is lost, tilted past
``Health.flip_deg`` or down near the floor; ``slipped`` means the frame tip slid
more than ``Health.slip_slide`` along the wall during the phase the task scores. A flipped or non-finite run
freezes at its last good state (its "done"), so it cannot slow or poison the
rest of a vmapped batch.
"""

# One module per concept; every name the old ``sim`` module had is here, so callers keep
# ``sim.make_rollout``, ``sim.Env``, ``sim._tick`` and the rest.
from aerobull_jax import energy  # sim.energy: callers read the energy tally's module here
from aerobull_jax.control.types import Measurement
from aerobull_jax.sim.env import Env
from aerobull_jax.sim.contact import (WALL_CONTACTS, _world_force, contact_dims, contact_slots, measure,
                                     tip_arm, wall_force_mjx, wall_forces_c)
from aerobull_jax.sim.health import N_PHASES, POWER, SLIDE_NOTE, Flags, Health, update_flags
from aerobull_jax.sim.trace import MEASURED_FIELDS, REPLAY_FIELDS, TRACE_FIELDS, rpy, sample, sampling
from aerobull_jax.sim.rollout import (SOLVER_GRADS, Policy, _rotor_thrust, _tick, compile_and_run, make_rollout,
                                     with_tangent)
from aerobull_jax.sim.oracle import rollout_c

__all__ = [
    "energy",
    "Measurement",
    "Env",
    "measure",
    "tip_arm",
    "WALL_CONTACTS",
    "contact_slots",
    "_world_force",
    "wall_force_mjx",
    "contact_dims",
    "wall_forces_c",
    "Health",
    "N_PHASES",
    "SLIDE_NOTE",
    "Flags",
    "POWER",
    "update_flags",
    "MEASURED_FIELDS",
    "TRACE_FIELDS",
    "REPLAY_FIELDS",
    "rpy",
    "sample",
    "sampling",
    "Policy",
    "_tick",
    "_rotor_thrust",
    "SOLVER_GRADS",
    "make_rollout",
    "with_tangent",
    "compile_and_run",
    "rollout_c",
]
