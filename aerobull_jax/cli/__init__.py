"""The ``aerobull`` command line: one small module per command, argument parsing and printing only.

The work is in ``aerobull_jax.jobs``. A user error (a bad value, an unknown
option, an unwritable --out) prints one line on stderr and exits with status 2,
checked before anything is compiled or written. Anything else is a bug and
keeps its traceback.
"""

from __future__ import annotations

import sys

from aerobull_jax.cli import energy, gate, identify, probe, reproduce, robust, statics, sweep, task1, task2, tune, view
from aerobull_jax import axes
from aerobull_jax.cli.common import EXIT_USAGE, RANGES, Parser, UserError, checked

COMMANDS = (statics, task1, task2, sweep, tune, energy, gate, robust, probe, identify, reproduce, view)


def build_parser() -> Parser:
    parser = Parser(prog="aerobull",
                    description="AEROBULL differentiable simulator (JAX + MuJoCo MJX): reproduce the seed "
                                "paper's statics and tasks, and run batch studies.")
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="compile every program afresh instead of loading it from JAX's persistent "
                             "compilation cache (default: on, in ~/.cache/aerobull-jax/jax or "
                             "JAX_COMPILATION_CACHE_DIR; AEROBULL_NO_COMPILE_CACHE=1 turns it off too)")
    sub = parser.add_subparsers(dest="cmd", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for cmd in COMMANDS:
        cmd.add(sub)
    for p in sub.choices.values():  # every command that writes an output folder
        if any("--out" in a.option_strings for a in p._actions):
            p.add_argument("--force", action="store_true",
                           help="write into OUT even if it holds another command's results (replacing them)")
    return parser


def _join_negative_values(argv):
    """'--com-offset-x -0.01:0.01' -> '--com-offset-x=-0.01:0.01': argparse would take the
    value for an option."""
    opts = {axes.AXES[k].option for k in RANGES} | {"--mu-dist", "--init", "--seed", "--samples",
                                                              "--chunk", "--mu", "--duration", "--force",
                                                              "--push-force", "--G0", "--T2", "--l-star",
                                                              "--k-alpha", "--k-alpha-i", "--sample-hz",
                                                              "--steps", "--eval-samples", "--lr", "--l-rate",
                                                              "--wind-x", "--delay", "--sensor-noise",
                                                              "--plate-mass-error", "--extra-mass"}
    out, i = [], 0
    while i < len(argv):
        if argv[i] in opts and i + 1 < len(argv) and argv[i + 1].startswith("-") \
                and argv[i + 1][1:2] in "0123456789.":
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _full_products():
    """A command's every float32 product in float32 on a GPU, the plans' and fits' too (``precision``).
    On a CPU they are full either way, and the setting would change only the programs' text, and so
    the compile cache's keys and the studies' recorded numerics. It imports JAX, so it comes after
    the cache's variables are set."""
    import jax

    from aerobull_jax import precision

    if jax.default_backend() != "cpu":
        precision.for_process()


def main(argv=None) -> int:
    from aerobull_jax import devices, outdir, render

    devices.expose_cpu_cores()  # before JAX starts: a CPU sweep shards over every core
    devices.fast_cpu_compile()  # before JAX starts too: programs compile in 0.7-0.8 of the time
    try:
        devices.check_gl()  # one line, not mujoco's import traceback
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    render.choose_backend()  # before anything imports mujoco
    parser = build_parser()
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    if "--" in argv:  # argparse would hand the option before it an empty list, not a value
        print("error: '--' is neither an option nor a value here: give each option its value", file=sys.stderr)
        return EXIT_USAGE
    args = None
    try:
        args = parser.parse_args(argv)
        # '--opt=--' too: argparse strips the '--' and leaves the option an empty list
        empty = [k for k, v in vars(args).items() if isinstance(v, list) and not v]
        if empty:
            raise UserError(f"--{empty[0].replace('_', '-')} needs a value ('--' is not one)")
        devices.use_compile_cache(not args.no_compile_cache)  # before JAX starts
        checked(devices.check_platforms)  # JAX_PLATFORMS naming a missing GPU: one line
        _full_products()
        rc = args.func(args)
        if rc in getattr(args, "publish_codes", (0,)) and getattr(args, "claim", None) is not None:
            try:
                outdir.publish(args.claim)  # the run's files appear in --out as a whole
            except KeyboardInterrupt:  # held until the publish ended
                print(f"error: interrupted after the run's results were published whole to {args.out}",
                      file=sys.stderr)
                return 130
        return rc
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    finally:
        if getattr(args, "claim", None) is not None:
            outdir.release(args.claim)


if __name__ == "__main__":
    sys.exit(main())
