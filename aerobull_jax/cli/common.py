"""What the command modules share: the one-line error, option types and range options."""

from __future__ import annotations

import argparse
import sys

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


def value_range(text):
    """'lo:hi' -> (lo, hi); 'x' -> (x, x)."""
    parts = text.split(":")
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"a range is lo:hi or one value, got {text!r}")
    vals = tuple(finite_float(x) for x in parts)
    return vals * 2 if len(vals) == 1 else vals


def checked(fn, *a, **kw):
    """Call a library check or constructor; its ValueError (a bad value) becomes a UserError."""
    try:
        return fn(*a, **kw)
    except ValueError as e:
        raise UserError(str(e)) from None


def note(msg):
    print(msg, file=sys.stderr, flush=True)


#: The sweep parameters with a --name LO:HI option, and their units.
RANGE_UNITS = {"mu": "-", "com_offset_x": "m", "com_offset_y": "m", "plate_mass_error": "kg",
               "extra_mass": "kg", "y0": "m", "z0": "m", "motor_tau": "s", "sensor_noise": "- (1: realistic)",
               "delay": "control ticks", "gust_sigma": "N", "gust_tau": "s", "wind_x": "N"}
MASS_RANGES = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass")
#: The ranges a training distribution of ``aerobull tune`` may have besides friction.
TRAIN_RANGES = MASS_RANGES + ("motor_tau", "sensor_noise", "delay", "gust_sigma", "gust_tau", "wind_x")


def add_vehicle_options(p):
    """--ideal and the sensing and wind of one run (Task 1, Task 2)."""
    p.add_argument("--ideal", action="store_true",
                   help="the idealized vehicle: no rotor lag, no servo or plate force limits, exact "
                        "measurements, and an ideal tip load cell for the contact gate")
    p.add_argument("--sensor-noise", type=finite_float, default=1.0, metavar="S",
                   help="scale on the documented sensor noise (1, the default: realistic; 0: none)")
    p.add_argument("--delay", type=integer, default=0, help="measurement delay in control ticks (default 0)")
    p.add_argument("--gust", type=value_range, default=(0.0, 1.0), metavar="SIGMA[:TAU]",
                   help="gusts: N of each force component's std, and their correlation time in s (default 0:1)")
    p.add_argument("--wind-x", type=finite_float, default=0.0, help="mean wind force toward the wall, N")
    p.add_argument("--seed", type=integer, default=0, help="seed of the noise and the gusts (default 0)")


def env_opts(args) -> dict:
    sigma, tau = args.gust
    return {"seed": args.seed, "sensor_noise": args.sensor_noise, "delay": args.delay, "gust_sigma": sigma,
            "gust_tau": tau, "wind_x": args.wind_x}


def add_range_options(p, names, help_fmt):
    """One --name LO:HI option per sweep parameter in ``names``."""
    for k in names:
        p.add_argument("--" + k.replace("_", "-"), dest=k, type=value_range, default=None, metavar="LO:HI",
                       help=help_fmt.format(k=k, unit=RANGE_UNITS[k]))
