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


# ----------------------------------------------------------------------------- task 1
def _progress_bar(label):
    """A one-line terminal progress display with an ETA: a ``(done, total)`` callback."""
    start = []

    def show(done, total):
        done = int(done)
        if not start:  # the clock starts at the first report, after compilation
            start.append((time.perf_counter(), done))
        t0, d0 = start[0]
        el = time.perf_counter() - t0
        rate = (done - d0) / el if el > 0 and done > d0 else 0.0
        eta = (total - done) / rate if rate else float("nan")
        bar = "#" * int(30 * done / total)
        end = "\n" if done >= total else ""
        print(f"\r{label} [{bar:<30}] {done}/{total}  {el:5.1f} s, ETA {eta:5.1f} s", end=end,
              file=sys.stderr, flush=True)

    return show


def _positive(name, x):
    if x <= 0:
        raise UserError(f"{name} must be > 0, got {x:g}")


def cmd_task1(args) -> int:
    import numpy as np

    from aerobull_jax import model, plots
    from aerobull_jax.control.cascade import Gains
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import task1

    if args.mu < 0:
        raise UserError(f"--mu (friction) must be >= 0, got {args.mu:g}")
    for name in ("k_alpha", "k_alpha_i", "push_force", "sample_hz"):
        _positive("--" + name.replace("_", "-"), getattr(args, name))
    if 100.0 % args.sample_hz:
        raise UserError(f"--sample-hz must divide the 100 Hz control rate, got {args.sample_hz:g}")
    cfg = task1.Task1Config().replace(f_push=args.push_force)
    if args.duration is not None:
        _positive("--duration", args.duration)
    duration = cfg.duration if args.duration is None else args.duration
    out = prepare_out(args.out)
    params = checked(Params)
    variant = checked(model.Variant, mu=args.mu)
    gains = Gains().with_sd(args.k_alpha, args.k_alpha_i)
    _progress(f"task 1 on {args.engine}: mu = {args.mu:g}, k_alpha = {args.k_alpha:g} m/rad, "
              f"k_alpha_i = {args.k_alpha_i:g} m/(rad s), {duration:g} s simulated")
    if args.engine == "mjx":
        _progress("compiling the MJX rollout (about 10 s on a CPU)...")
    bar = _progress_bar("simulating")
    run = task1.run(params, variant, gains, cfg, duration=duration, engine=args.engine,
                    sample_hz=args.sample_hz, progress=bar)
    m = run.metrics
    trace = run.trace
    np.savez_compressed(os.path.join(out, "task1_trace.npz"), **trace)
    fig = plots.task1_alpha_l(out, trace, task1.zones(trace), m,
                              title=f"Task 1 ({args.engine}), $\\mu$ = {args.mu:g}")
    summary = dict(m, mu=args.mu, k_alpha=args.k_alpha, k_alpha_i=args.k_alpha_i,
                   push_force_N=args.push_force, duration_s=duration, engine=args.engine,
                   compile_s=run.compile_s, run_s=run.run_s,
                   L_m=params.L, l_ideal_m=params.l_ideal, stroke_m=params.stroke,
                   files=[os.path.basename(fig), "task1_trace.npz"])
    write_summary(out, _jsonable(summary))
    _print_task1(m, run)
    print(f"wrote task1_alpha_l.png, task1_trace.npz and summary.json to {out}")
    return 0


def _print_task1(m, run):
    rows = [("l at alpha = 89 deg [m]", m["l_at_alpha90_m"], "0.25"),
            ("l* (mean l in Zone 2) [m]", m["l_star_m"], "0.281"),
            ("alpha in Zone 2 [deg]", m["alpha_zone2_deg"], "about 90"),
            ("push force in Zone 2 [N]", m["push_force_zone2_N"], "-"),
            ("l at the end of Zone 3 [m]", m["l_end_zone3_m"], "0")]
    print(f"{'quantity':<30}{'measured':>10}  seed")
    for name, v, seed in rows:
        print(f"{name:<30}{v:>10.4f}  {seed}")
    flags = [k for k in ("flipped", "slipped", "contact_lost", "nonfinite") if m[k]]
    print("health: " + (", ".join(flags) if flags else "ok (no flip, slip, contact loss or NaN)"))
    print(f"compile {run.compile_s:.1f} s, run {run.run_s:.2f} s")


def _jsonable(d):
    import math

    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        elif hasattr(v, "item"):
            v = v.item()
        out[k] = v
    return out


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

    p = sub.add_parser("task1", help="seed Task 1: push with the frame, self-displace the CoM",
                       description="Seed Task 1: approach the wall, push with the alignment frame, "
                                   "move the plate with the PI law of eq. 7 until alpha = 90 deg "
                                   "(Zones 1-2), then bring it home (Zone 3). Writes "
                                   "task1_alpha_l.png, task1_trace.npz and summary.json.")
    p.add_argument("--mu", type=_finite_float, default=0.5, help="tip/wall friction (seed: 0.5)")
    p.add_argument("--k-alpha", type=_finite_float, default=0.05,
                   help="proportional gain of eq. 7 in m/rad (default 0.05)")
    p.add_argument("--k-alpha-i", type=_finite_float, default=0.085,
                   help="integral gain of eq. 7 in m/(rad s) (default 0.085)")
    p.add_argument("--push-force", type=_finite_float, default=10.0,
                   help="push set by the impedance set-point inside the wall, in N (default 10)")
    p.add_argument("--duration", type=_finite_float, default=None,
                   help="simulated time in s (default: every phase, 26 s)")
    p.add_argument("--engine", choices=("mjx", "c"), default="mjx",
                   help="physics: MJX (jitted, default) or the MuJoCo C engine (oracle)")
    p.add_argument("--sample-hz", type=_finite_float, default=50.0,
                   help="trace sample rate in Hz (default 50; the controller runs at 100)")
    p.add_argument("--out", default="figures/task1", help="output folder (default: figures/task1)")
    p.set_defaults(func=cmd_task1)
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
