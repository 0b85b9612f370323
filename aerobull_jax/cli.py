"""The ``aerobull`` command line: a thin layer over the library.

A user error (a bad value, an unknown option, an unwritable --out) prints one
line on stderr and exits with status 2. Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

EXIT_USAGE = 2


class UserError(Exception):
    """A problem with the user's input, reported as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage dump
        raise UserError(f"{self.prog}: {message} (see {self.prog} --help)")


def _finite_float(text):
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return x


def prepare_out(path: str) -> str:
    """Create the output folder and check it is writable."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".aerobull_write_test")
        with open(probe, "w") as f:
            f.write("")
        os.remove(probe)
    except OSError as e:
        raise UserError(f"cannot write to output folder {path!r}: {e.strerror or e}") from None
    return path


def write_summary(out_dir: str, summary: dict) -> str:
    path = os.path.join(out_dir, "summary.json")
    with open(path, "w") as f:
        json.dump(summary, f, indent=2, sort_keys=True)
        f.write("\n")
    return path


def checked(make, *a, **kw):
    """Call a library constructor; its ValueError (a bad parameter) becomes a UserError."""
    try:
        return make(*a, **kw)
    except ValueError as e:
        raise UserError(str(e)) from None


def _progress(msg):
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- statics
def cmd_statics(args) -> int:
    from aerobull_jax import plots, statics
    from aerobull_jax.params import Params

    if args.G0 <= 0 or args.T2 <= 0:
        raise UserError("aerobull statics: --G0 and --T2 must be > 0")
    out = prepare_out(args.out)
    t0 = time.perf_counter()
    s = statics.summary(args.G0, args.T2)
    p = checked(Params)
    s["L_m"] = p.L
    s["l_ideal_m"] = float(statics.l_ideal(p.L, p.m_S, p.m))
    s["files"] = [os.path.basename(plots.force_com(out, args.G0, args.T2)),
                  os.path.basename(plots.force_arm(out, args.T2))]
    s["run_s"] = time.perf_counter() - t0
    write_summary(out, s)
    print(f"f_c(r_l=0.5) = {s['fc_at_rl_half_N']:.3f} N = {s['fc_over_T2_at_rl_half']:.3f} T2"
          f"   (seed: 0.65 T2)")
    print(f"f_c = 0 at r_l = {s['rl_where_fc_zero']:.3f}   (seed: about 0.7)")
    print(f"f_c(r_l=0)   = {s['fc_at_rl_zero_N']:.3f} N = {s['fc_over_T2_at_rl_zero']:.3f} T2"
          f"   (seed: T2)")
    print(f"ideal plate position l = m L / m_S = {s['l_ideal_m']:.4f} m")
    print(f"wrote {', '.join(s['files'])} and summary.json to {out}")
    return 0


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="aerobull",
        description="AEROBULL differentiable simulator (JAX + MuJoCo MJX): "
                    "reproduce the seed paper's statics and tasks.")
    sub = parser.add_subparsers(dest="cmd", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("statics", help="seed eqs. 1-3 and 5-6: figures and numbers",
                       description="Static wrench analysis of the seed: writes force_com.png "
                                   "(Fig. 3), force_arm.png (Fig. 9) and summary.json.")
    p.add_argument("--G0", type=_finite_float, default=30.0,
                   help="gravity force G0 in N (seed: 30)")
    p.add_argument("--T2", type=_finite_float, default=20.0, help="back thrust T2 in N (seed: 20)")
    p.add_argument("--out", default="figures", help="output folder (default: figures)")
    p.set_defaults(func=cmd_statics)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
