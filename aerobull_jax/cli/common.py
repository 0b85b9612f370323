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
               "extra_mass": "kg", "y0": "m", "z0": "m"}
MASS_RANGES = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass")


def add_range_options(p, names, help_fmt):
    """One --name LO:HI option per sweep parameter in ``names``."""
    for k in names:
        p.add_argument("--" + k.replace("_", "-"), dest=k, type=value_range, default=None, metavar="LO:HI",
                       help=help_fmt.format(k=k, unit=RANGE_UNITS[k]))
