"""What the command modules share: the one-line error, option types and range options."""

from __future__ import annotations

import argparse
import sys

from aerobull_jax import axes

EXIT_USAGE = 2


class UserError(Exception):
    """A problem with the user's input, reported as one line."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage dump
        raise UserError(f"{self.prog}: {message} (see {self.prog} --help)")


def finite_float(text):
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return x


def integer(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def float_list(text):
    """'a,b,c' -> (a, b, c), each finite."""
    return tuple(finite_float(x) for x in text.split(","))


def value_range(text):
    """'lo:hi' -> (lo, hi); 'x' -> (x, x)."""
    parts = text.split(":")
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"a range is lo:hi or one value, got {text!r}")
    vals = tuple(finite_float(x) for x in parts)
    return vals * 2 if len(vals) == 1 else vals


def gust(text):
    """'SIGMA[:TAU]' -> (sigma m/s, tau s); TAU defaults to 1 s (not to SIGMA, as a range would)."""
    parts = text.split(":")
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"a wind is SIGMA or SIGMA:TAU, got {text!r}")
    vals = tuple(finite_float(x) for x in parts)
    return (vals[0], 1.0) if len(vals) == 1 else vals


def checked(fn, *a, **kw):
    """Call a library check or constructor; its ValueError (a bad value) becomes a UserError."""
    try:
        return fn(*a, **kw)
    except ValueError as e:
        raise UserError(str(e)) from None


def note(msg):
    print(msg, file=sys.stderr, flush=True)


def claim_out(args, command: str, nested: tuple = ()) -> str:
    """Hold ``args.out`` for ``command`` (``outdir.claim``; one line if it is refused) and return
    the staging folder the command writes into; ``cli.main`` publishes it once the command
    succeeds, and releases the folder either way."""
    from aerobull_jax import outdir

    c = checked(outdir.claim, args.out, command, bool(getattr(args, "force", False)), nested)
    for line in c.notes:
        note(line)
    args.claim = c
    return c.stage


#: The quantities of ``axes.AXES`` with a --name LO:HI option of their own: all but the gains,
#: which ``--gains NAME=LO:HI`` takes.
RANGES = tuple(k for k, a in axes.AXES.items() if a.where != axes.GAINS)
#: The ranges a training distribution of ``aerobull tune`` may have besides friction (--mu-dist):
#: the vehicle and its air.
TRAIN_RANGES = tuple(k for k in RANGES if k != "mu" and axes.AXES[k].where in (axes.MODEL, axes.ENV))


def add_vehicle_options(p):
    """--ideal and the sensing and wind of one run (Task 1, Task 2)."""
    p.add_argument("--ideal", action="store_true",
                   help="the idealized vehicle: no rotor lag, no servo or plate force limits, exact "
                        "measurements, and an ideal tip load cell for the contact gate")
    p.add_argument("--sensor-noise", type=finite_float, default=1.0, metavar="S",
                   help="scale on the documented sensor noise (1, the default: realistic; 0: none)")
    p.add_argument("--delay", type=finite_float, default=0.0, metavar="MS",
                   help="the motion capture's delay in ms, whole 10 ms control ticks (default 0); with "
                        "--attitude-rate 100 it delays every reading. A real estimator fuses late motion capture "
                        "with the IMU's prediction, so a raw delay is the conservative case")
    p.add_argument("--imu-delay", type=finite_float, default=None, metavar="MS",
                   help="the IMU's delay in ms, whole 2 ms physics steps, up to 10 (default 2: a PX4-class flight "
                        "controller's gyro-to-motor latency; 0 with --ideal)")
    p.add_argument("--wind", type=gust, default=(0.0, 1.0), metavar="SIGMA[:TAU]",
                   help="turbulent wind: std of each horizontal wind speed component in m/s (vertical: half), and "
                        "its correlation time in s (TAU defaults to 1; default 0:1); the frame's drag turns it "
                        "into force and moment (aero.drag)")
    p.add_argument("--wind-x", type=finite_float, default=0.0, metavar="M/S",
                   help="mean wind speed toward the wall, m/s (default 0)")
    p.add_argument("--seed", type=integer, default=0, help="seed of the noise and the wind (default 0)")


def add_stack_options(p, motor_tau: bool = True):
    """The flight stack: eq. (5)'s law, the attitude loop's rate and (``motor_tau``) the rotor lag."""
    p.add_argument("--sd-law", choices=("seed", "guarded"), default="seed",
                   help="eq. (5)'s error: 'seed' (alpha_max - the measured alpha, default) or 'guarded' (the "
                        "allocation's unclipped tilt, which changes sign past the front rotors, with a latch "
                        "once Zone 2 is reached; beyond the seed)")
    p.add_argument("--attitude-rate", type=integer, choices=(100, 500), default=500, metavar="HZ",
                   help="rate of the attitude and rate loops in Hz: 500, the physics rate (default), on an IMU "
                        "read --imu-delay late, while --delay delays only the motion-capture position and "
                        "velocity; or 100, the seed's single rate, every reading --delay late")
    if motor_tau:
        p.add_argument("--motor-tau", type=finite_float, default=None, metavar="S",
                       help="the rotors' thrust time constant in s (default 0.03, Params.motor_tau; 0: no lag)")


def stack_params(args, params):
    """``params`` with the flight stack of ``add_stack_options``'s options (ValueError if invalid)."""
    kw = {"sd_law": args.sd_law, "attitude_hz": 0 if args.attitude_rate == 100 else args.attitude_rate}
    if getattr(args, "motor_tau", None) is not None:
        hi = axes.AXES["motor_tau"].hi  # the sweeps' bound: past it the rotor is no longer a rotor
        if not 0.0 <= args.motor_tau <= hi:
            raise ValueError(f"--motor-tau must be in [0, {hi:g}] s (0: no lag), got {args.motor_tau:g}")
        kw["motor_tau"] = args.motor_tau
    return params.replace(**kw)


def env_opts(args) -> dict:
    """The sensing and wind options, as ``jobs.checks.make_env`` takes them (and a trace's meta keeps them)."""
    sigma, tau = args.wind
    opts = {"seed": args.seed, "sensor_noise": args.sensor_noise, "delay_ms": args.delay, "wind_sigma": sigma,
            "wind_tau": tau, "wind_x": args.wind_x}
    if args.imu_delay is not None:
        opts["imu_delay_ms"] = args.imu_delay
    return opts


def range_help(name: str) -> str:
    """An option's help, from its row of ``axes.AXES`` (the bounds only where they are plain
    numbers: a derived bound needs JAX, and ``--help`` must not start it)."""
    a = axes.AXES[name]
    bounds = "" if callable(a.bounds) else f", within [{a.bounds[0]:g}, {a.bounds[1]:g}]"
    return f"{a.doc}: a range LO:HI, or one value, in {a.unit}{bounds} (acts on {a.where})"


def add_range_options(p, names, suffix=""):
    """One --name LO:HI option per quantity in ``names``, with the help of its ``axes`` row."""
    for k in names:
        a = axes.AXES[k]
        p.add_argument(a.option, dest=k, type=value_range, default=None, metavar="LO:HI",
                       help=range_help(k) + suffix)
