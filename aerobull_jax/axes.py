"""One table of every quantity a study can vary or identify (``AXES``), one row each.

A row says what the quantity is (name, unit, meaning), its nominal value (read from
where the value lives: ``model.Variant``, ``Params``, ``Gains``, ``Task1Config``,
``sim.Env``), the bounds a study may draw it in, its finite-difference step, where
it acts and how it is applied:

* ``MODEL``: a field of the simulated vehicle or world. The controller never sees it
  (a modelling error, or the wall). ``model_fields`` computes the mjx.Model fields it
  changes for N samples at once, exactly; a per-sample ``model.Variant`` builds the
  same model with MuJoCo (the C engine, and the tests).
* ``ENV``: the run's sensing and air (``sim.Env``), per sample.
* ``GAINS``: a controller gain (``Gains``).
* ``CONFIG``: a field of the task's configuration (e.g. ``Task1Config``).
* ``INIT``: the initial state.

``apply(batch, v)`` sets the row's value in a batch of policy parameters and environments
(``sweeps.inputs.Batch``) for every sample at once. A model row's fields come from
``model_fields``; it has an ``apply`` only where the controller knows the value too (the
arm's tool and beams, which the arm controller's model carries). The
sweep and tuning ranges, the CLI's range options and their help, the single-run checks,
identify's unknowns and the README's table are all generated from this table: a new
batched quantity is one row here (plus, for a model quantity, its line in
``model_fields``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

MODEL, ENV, GAINS, CONFIG, INIT = "model", "env", "gains", "config", "init"
WHERE = {MODEL: "the simulated vehicle or world (a model field; the controller keeps its nominal belief)",
         ENV: "the run's sensing and air (sim.Env)", GAINS: "a controller gain (Gains)",
         CONFIG: "the task's configuration", INIT: "the initial state"}


@dataclasses.dataclass(frozen=True)
class Axis:
    """One quantity a study can vary. ``nominal`` is read from ``default`` (the place the value
    lives), so the table never holds a second copy of a default."""

    name: str
    unit: str
    doc: str
    bounds: Any  # (least, largest) value a study may draw, in ``unit``; or a function giving them
    step: float  # finite-difference step (sensitivities, identify's model tangents), in ``unit``
    where: str  # MODEL, ENV, GAINS, CONFIG or INIT
    default: Callable[[], float]
    apply: Callable[[Any, Any], Any] | None = None  # (Batch, (n,) values) -> Batch; None: the model alone
    scale: float | None = None  # identify: the size that matters (None: not identified)
    integer: bool = False  # drawn values are applied as whole numbers of ``period``
    period: float = 1.0  # an integer row's applied unit, in ``unit`` (a delay's: a tick of 10 ms)
    why: str = ""  # the reason for the bounds, for the one-line error
    tasks: tuple | None = None  # the tasks it acts in (None: every task)

    def acts_in(self, task: str) -> bool:
        return self.tasks is None or task in self.tasks

    @property
    def lo(self) -> float:
        return float((self.bounds() if callable(self.bounds) else self.bounds)[0])

    @property
    def hi(self) -> float:
        return float((self.bounds() if callable(self.bounds) else self.bounds)[1])

    @property
    def nominal(self) -> float:
        import numpy as np

        v = np.asarray(self.default())
        # a float32 leaf (the gains) reads as its shortest decimal: 0.05, not 0.0500000007
        return float(str(np.float32(v))) if v.dtype == np.float32 else float(v)

    @property
    def option(self) -> str:
        """The CLI's range option of this row (lower case: ``--arm-l1``)."""
        return "--" + self.name.replace("_", "-").lower()

    def check(self, value: float, what: str | None = None) -> float:
        """``value`` if finite and within [lo, hi]; else ``ValueError`` with one line."""
        import math

        what = what or self.option
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{what} must be a finite number, got {value!r}")
        if not self.lo <= value <= self.hi:
            raise ValueError(f"{what} ({self.doc}) must be within [{self.lo:g}, {self.hi:g}] {self.unit}, "
                             f"got {value:g}" + (f" ({self.why})" if self.why else ""))
        return float(value)


# --------------------------------------------------------------------------- nominals and appliers
# ``apply`` functions take a batch (``sweeps.inputs.Batch``: policy parameters ``pp`` and ``env``,
# each leaf with a leading axis of n samples) and (n,) float64 host values.
def _dc_replace(obj, **kw):
    return dataclasses.replace(obj, **kw)


def _as(v, like):
    """The (n,) host values ``v`` as a JAX array of ``like``'s dtype (float32, or float64 under x64)."""
    import jax.numpy as jp

    return jp.asarray(v, dtype=like.dtype)


def _at(make, path: str):
    """A nominal reader: the value at ``path`` (attribute names and indices, dot-separated) of
    ``make()``, read when asked (the factories import JAX; the CLI's parser must not)."""
    def get():
        x = make()
        for part in path.split("."):
            x = x[int(part)] if part.isdigit() else getattr(x, part)
        return x
    return get


def _variant():
    from aerobull_jax import model

    return model.Variant()


def _params():
    from aerobull_jax.params import Params

    return Params()


def _gains():
    from aerobull_jax.control.cascade import Gains

    return Gains()


def _env():
    from aerobull_jax import sim

    return sim.Env.make()


def _task1():
    from aerobull_jax.tasks import task1

    return task1.Task1Config()


def _task2():
    from aerobull_jax.tasks import task2

    return task2.Task2Config()


def _set_gain(section, field, col=None):
    """apply: Gains.<section>.<field>[:, col] = v (col None: the whole leaf)."""
    def apply(b, v):
        sec = getattr(b.pp.gains, section)
        x = getattr(sec, field)
        new = _as(v, x) if col is None else x.at[:, col].set(_as(v, x))
        gains = _dc_replace(b.pp.gains, **{section: _dc_replace(sec, **{field: new})})
        return _dc_replace(b, pp=_dc_replace(b.pp, gains=gains))
    return apply


def _flight(cfg):
    """The flight part of a task's configuration: Task 2's ``flight``, or the whole (Task 1's)."""
    return getattr(cfg, "flight", cfg)


def _with_flight(cfg, flight):
    return _dc_replace(cfg, flight=flight) if hasattr(cfg, "flight") else flight


def _set_cfg(field, flight=True, whole=False):
    """apply: the task configuration's ``field`` (of its flight part: Task 1's fields, which
    Task 2 flies too; ``flight=False``: the configuration's own); ``whole``: rounded to a whole
    number (a switch)."""
    def apply(b, v):
        v = v.round() if whole else v  # a NumPy array (axes.apply's)
        cfg = b.pp.cfg
        part = _flight(cfg) if flight else cfg
        new = _dc_replace(part, **{field: _as(v, getattr(part, field))})
        cfg = _with_flight(cfg, new) if flight else new
        return _dc_replace(b, pp=_dc_replace(b.pp, cfg=cfg))
    return apply


def _set_arm(field):
    """apply: the arm controller's model of the arm (it knows the arm it carries)."""
    def apply(b, v):
        arm = b.pp.arm
        return _dc_replace(b, pp=_dc_replace(b.pp, arm=_dc_replace(arm, **{field: _as(v, getattr(arm, field))})))
    return apply


def _set_gust(field, col=None):
    def apply(b, v):
        g = b.env.gust
        x = getattr(g, field)
        new = _as(v, x) if col is None else x.at[:, col].set(_as(v, x))
        return _dc_replace(b, env=_dc_replace(b.env, gust=_dc_replace(g, **{field: new})))
    return apply


def _set_noise(b, v):
    return _dc_replace(b, env=_dc_replace(b.env, noise_scale=_as(v, b.env.noise_scale)))


def _ticks(v, period_ms):
    """ms -> whole periods, rounded in float64 on the host (int32)."""
    import jax.numpy as jp
    import numpy as np

    return jp.asarray(np.rint(np.asarray(v, dtype=np.float64) / period_ms), dtype=jp.int32)


def _set_periods(field, period_ms):
    """apply: the env's integer ``field`` (a delay) from ms, in whole periods of ``period_ms``."""
    def apply(b, v):
        return _dc_replace(b, env=_dc_replace(b.env, **{field: _ticks(v, period_ms)}))
    return apply


def _ms(field, period_ms):
    """A nominal reader: the env's integer ``field`` (whole periods) in ms."""
    return lambda: float(getattr(_env(), field)) * period_ms


def _set_p0(col):
    """apply: the start position's component ``col`` (the task's ``cfg.p0``, from which the
    initial qpos is made)."""
    def apply(b, v):
        flight = _flight(b.pp.cfg)
        flight = _dc_replace(flight, p0=flight.p0.at[:, col].set(_as(v, flight.p0)))
        return _dc_replace(b, pp=_dc_replace(b.pp, cfg=_with_flight(b.pp.cfg, flight)))
    return apply


def _push_bounds() -> tuple:
    """N: the contact gate's least push, and the most the back rotors can push (``checks``); read
    when asked, since ``checks`` imports JAX and the CLI's parser must not."""
    from aerobull_jax.jobs import checks

    return checks.PUSH_MIN, checks.push_max()


#: control ticks, the longest measurement delay (the sensing's delay line holds this many ticks)
MAX_DELAY = 5
#: ms, a control tick and a physics step of Params' rates (100 Hz, dt = 2 ms; a test holds them to
#: Params): the delays are given in ms and applied in whole ticks and steps
TICK_MS, STEP_MS = 10.0, 2.0
#: physics steps, the longest IMU delay (sensing.MAX_IMU_DELAY)
MAX_IMU_DELAY = 5

#: Every quantity a study can vary or identify, in a fixed order (the order of a sweep's draws:
#: the same seed gives the same samples).
AXES = {a.name: a for a in (
    Axis("mu", "-", "tip/wall friction coefficient (seed: static friction 0.5)", (1e-3, 2.0), 1e-2, MODEL,
         _at(_variant, "mu"), scale=0.2,
         why="past twice rubber on dry concrete the Coulomb model means little; mu = 0 is a frictionless "
             "model of its own"),
    Axis("com_offset_x", "m", "base CoM error along x_B", (-0.05, 0.05), 1e-3, MODEL, _at(_variant, "com_offset_x"),
         scale=0.01),
    Axis("com_offset_y", "m", "base CoM error along y_B", (-0.05, 0.05), 1e-3, MODEL, _at(_variant, "com_offset_y"),
         scale=0.01),
    Axis("plate_mass_error", "kg", "plate heavier (+) or lighter (-) than m_S", (-0.5, 0.5), 1e-2, MODEL,
         _at(_variant, "plate_mass_error"), scale=0.1),
    Axis("extra_mass", "kg", "unmodelled payload at the base CoM (< 0: a lighter base)", (-0.5, 1.0), 1e-2, MODEL,
         _at(_variant, "extra_mass"), scale=0.1),
    Axis("k_alpha", "m/rad", "proportional gain of eq. (5)", (1e-4, 1.0), 1e-3, GAINS, _at(_gains, "sd.k_alpha"),
         apply=_set_gain("sd", "k_alpha")),
    Axis("k_alpha_i", "m/(rad s)", "integral gain of eq. (5)", (1e-4, 1.0), 1e-3, GAINS, _at(_gains, "sd.k_alpha_i"),
         apply=_set_gain("sd", "k_alpha_i")),
    Axis("K_x", "N/m", "impedance stiffness along x", (1.0, 200.0), 0.5, GAINS, _at(_gains, "impedance.K.0"),
         apply=_set_gain("impedance", "K", 0)),
    Axis("D_x", "N s/m", "impedance damping along x", (0.0, 200.0), 0.5, GAINS, _at(_gains, "impedance.D.0"),
         apply=_set_gain("impedance", "D", 0)),
    Axis("y0", "m", "initial lateral position", (-1.0, 1.0), 1e-3, INIT, _at(_task1, "p0.1"),
         apply=_set_p0(1)),
    Axis("z0", "m", "initial altitude", (0.3, 3.0), 1e-3, INIT, _at(_task1, "p0.2"), apply=_set_p0(2)),
    Axis("motor_tau", "s", "the rotors' thrust time constant (the vehicle's; the controller keeps Params')",
         (0.005, 0.2), 1e-3, MODEL, _at(_params, "motor_tau"), scale=0.01),
    Axis("sensor_noise", "-", "scale on the sensor noise's standard deviations (sensing.SensorNoise; "
         "1: realistic, 0: exact)", (0.0, 10.0), 0.1, ENV, _at(_env, "noise_scale"), apply=_set_noise),
    Axis("delay", "ms", "the motion capture's delay (position and velocity; with the seed's single-rate stack, "
         "every reading's), applied in whole 10 ms control ticks", (0.0, MAX_DELAY * TICK_MS), TICK_MS, ENV,
         _ms("delay", TICK_MS), apply=_set_periods("delay", TICK_MS), integer=True, period=TICK_MS),
    Axis("imu_delay", "ms", "the IMU's delay (attitude and gyro) in the two-rate stack, applied in whole 2 ms "
         "physics steps", (0.0, MAX_IMU_DELAY * STEP_MS), STEP_MS, ENV, _ms("imu_delay", STEP_MS),
         apply=_set_periods("imu_delay", STEP_MS), integer=True, period=STEP_MS),
    Axis("wind_sigma", "m/s", "the wind's turbulence, std of each horizontal component (vertical: half), "
         "turned into force and moment by the frame's drag (aero.drag)", (0.0, 15.0), 0.05, ENV,
         _at(_env, "gust.sigma"), apply=_set_gust("sigma"), why="past 15 m/s of turbulence (a gale) nobody "
         "flies a manipulator"),
    Axis("wind_tau", "s", "the turbulence's correlation time (the Dryden length scale over the mean speed)",
         (0.05, 10.0), 0.05, ENV, _at(_env, "gust.tau"), apply=_set_gust("tau")),
    Axis("wind_x", "m/s", "mean wind speed along world x (toward the wall)", (-15.0, 15.0), 0.05, ENV,
         _at(_env, "gust.mean.0"), apply=_set_gust("mean", 0)),
    Axis("l_limit", "m", "eq. (5)'s plate limit, e.g. a safe limit from identify (< 0: the stroke's)",
         (-1.0, 1.0), 1e-3, CONFIG, _at(_task1, "l_limit"), apply=_set_cfg("l_limit"), tasks=("task1",)),
    Axis("l_fixed", "m", "drive the plate to this l instead of eq. (5) (< 0: eq. (5))", (-1.0, 1.0), 1e-3, CONFIG,
         _at(_task1, "l_fixed"), apply=_set_cfg("l_fixed"), tasks=("task1",)),
    Axis("f_push", "N", "Task 1's push on the wall: the set-point's penetration times K_x", _push_bounds,
         0.1, CONFIG, _at(_task1, "f_push"), apply=_set_cfg("f_push"),
         why="the contact gate needs more than 2 N, and 4 back rotors that also carry half the weight push "
             "at most this much", tasks=("task1", "task2")),
    Axis("probe_rate", "N/s", "the energy posture's friction probe: the ramp of the friction capacity it asks "
         "before the lean (0: no probe and no lean, the plate at home: the posture's baseline)", (0.0, 0.9), 0.05,
         CONFIG, _at(_task1, "probe_rate"), apply=_set_cfg("probe_rate"), tasks=("energy",),
         why="faster, the plate (its lead screw runs at 0.04 m/s) falls behind the probe's path"),
    Axis("margin", "-", "the energy posture's share of the probe's lower bound of mu N that the lean loads",
         (0.05, 1.0), 0.01, CONFIG, _at(_task1, "margin"), apply=_set_cfg("margin"), tasks=("energy",),
         why="a margin over 1 trusts more friction than the probe's lower bound"),
    Axis("probe_k_lower", "sd", "the energy posture's lower bound of mu: the probe's estimate less this many of its "
         "standard deviations (a lean gain: lean_tuning tunes it)", (0.5, 6.0), 0.01, CONFIG,
         _at(_task1, "probe_k_lower"), apply=_set_cfg("probe_k_lower"), tasks=("energy",),
         why="under 0.5 sd the bound is all but the estimate itself (at 0.5 it is over the wall's mu in 28% of "
             "the Monte Carlo's held-out samples, 5% at the default 2); past 6 sd the posture gives away a tenth "
             "of the friction it measured (the median sample's)"),
    Axis("probe_unload", "-", "the energy posture's unload once the probe has called the slip: the capacity "
         "moves to the posture's at this many probe rates (a lean gain: lean_tuning tunes it)", (1.0, 200.0), 0.1,
         CONFIG, _at(_task1, "probe_unload"), apply=_set_cfg("probe_unload"), tasks=("energy",),
         why="at 200 probe rates the capacity drops in one control tick; under 1 the unload is slower than "
             "the probe that slipped"),
    Axis("odometer", "-", "the energy posture's slip sensing: 1 the tip odometer (an optical sensor in the tip pad, "
         "10 um of noise), 0 the motion capture, the attitude and the gyro (the seed's sensors)", (0.0, 1.0), 1.0,
         CONFIG, _at(_task1, "odometer"), apply=_set_cfg("odometer", whole=True), tasks=("energy",), integer=True,
         why="a switch: 0 or 1"),
    Axis("m_tool", "kg", "the tool's mass at the end effector (the arm controller knows it; m_S is kept, so "
         "the plate is lighter by as much)", (0.01, 0.5), 1e-3,
         MODEL, _at(_params, "m_tool"), apply=_set_arm("m_tool")),
    Axis("arm_L1", "m", "the arm's first beam (the arm controller knows it)", (0.01, 0.5), 1e-3, MODEL,
         _at(_variant, "arm_L1"), apply=_set_arm("L1")),
    Axis("arm_L2", "m", "the arm's second beam (the arm controller knows it)", (0.01, 0.5), 1e-3, MODEL,
         _at(_variant, "arm_L2"), apply=_set_arm("L2")),
    Axis("f_arm", "N", "Task 2: the end effector's push on the wall (seed: 5 N)", (0.5, 9.5), 0.05, CONFIG,
         _at(_task2, "f_arm"), apply=_set_cfg("f_arm", flight=False), tasks=("task2",),
         why="the vehicle pushes 10 N and the alignment frame carries the rest"),
    Axis("l_target", "m", "Task 2: the plate's position before and during the push (scenario (b): 0)",
         (0.0, 0.3), 1e-3, CONFIG, _at(_task2, "l_target"), apply=_set_cfg("l_target", flight=False), tasks=("task2",)),
    Axis("t_displace", "s", "Task 2: time allowed for the plate to reach l_target and settle before the arm "
         "unfolds", (1.0, 30.0), 0.01, CONFIG, _at(_task2, "t_displace"), apply=_set_cfg("t_displace", flight=False),
         tasks=("task2",)),
)}


def names(where: str | None = None, task: str | None = None) -> tuple:
    """The rows' names, in table order (only those acting in ``where`` and in ``task``, if given)."""
    return tuple(k for k, a in AXES.items() if (where is None or a.where == where)
                 and (task is None or a.acts_in(task)))


def identifiable() -> dict:
    """The rows ``identify`` can estimate (those with a scale): name -> Axis."""
    return {k: a for k, a in AXES.items() if a.scale is not None}


def get(name: str) -> Axis:
    """The row ``name``; ``ValueError`` naming the known rows otherwise."""
    if name not in AXES:
        raise ValueError(f"unknown quantity {name!r} (known: {', '.join(AXES)})")
    return AXES[name]


def apply(batch, values: dict):
    """``batch`` with every non-model row of ``values`` (name -> (n,) host array) applied."""
    import numpy as np

    for k, v in values.items():
        a = get(k)
        if a.apply is not None:
            batch = a.apply(batch, np.asarray(v, dtype=np.float64))
    return batch


def markdown() -> str:
    """The README's table of the rows, with each study task's nominal."""
    from aerobull_jax.tasks import study_task

    own = study_task("task2").nominal()
    own_e = study_task("energy").nominal()
    lines = ["| quantity | unit | meaning | nominal (Task 1) | nominal (Task 2 study) | nominal (energy study) | "
             "bounds | acts on | tasks | FD step |", "|---|---|---|---|---|---|---|---|---|---|"]
    for a in AXES.values():
        t1 = f"{a.nominal:g}" if a.acts_in("task1") else "-"
        t2 = f"{own.get(a.name, a.nominal):.4g}" if a.acts_in("task2") else "-"
        te = f"{own_e.get(a.name, a.nominal):.4g}" if a.acts_in("energy") else "-"
        lines.append(f"| `{a.name}` | {a.unit} | {a.doc} | {t1} | {t2} | {te} | [{a.lo:g}, {a.hi:g}] | {a.where} "
                     f"| {', '.join(a.tasks) if a.tasks else 'all'} | {a.step:g} |")
    return "\n".join(lines)
