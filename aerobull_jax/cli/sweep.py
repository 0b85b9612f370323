"""``aerobull sweep``: parse, check, call ``jobs.sweep.run``, print."""

import os
import sys

from aerobull_jax import axes
from aerobull_jax.tasks import STUDY_TASKS
from aerobull_jax.cli.common import (RANGES, UserError, add_range_options, checked, claim_out, finite_float, integer,
                                     note,
                                     value_range)

GAIN_NAMES = axes.names(axes.GAINS)


def add(sub):
    p = sub.add_parser("sweep", help="Monte Carlo or grid sweep of a task over friction, mass, the arm and gains",
                       description="Run a task for many samples, vmapped and chunked. Task 1 (default): its "
                                   "self-displacement, reporting l*, alpha, settle time, over-displacement, tip "
                                   "slide and the health flags of each. Task 2: scenario (b), the arm pushing "
                                   "from a non-displaced CoM, reporting the peak and steady joint torques, the "
                                   "forces and the health flags. Energy: Task 1 at the posture of least power "
                                   "with the friction probe (probe_rate 0: the plate at home), reporting the "
                                   "power, the probe's estimate of mu and the tip's travel. Ranges are lo:hi "
                                   "(uniform) or one value. Writes "
                                   "sweep.npz, sweep.csv, the figures and summary.json.")
    p.add_argument("--task", choices=tuple(STUDY_TASKS), default="task1",
                   help="the task each sample runs (default task1); a range of a quantity that does not act "
                        "in it is refused")
    add_range_options(p, RANGES)
    p.add_argument("--gains", default=None, metavar="NAME=LO:HI,...",
                   help="gain ranges: " + "; ".join(f"{k} ({axes.AXES[k].doc}, {axes.AXES[k].unit})"
                                                    for k in GAIN_NAMES))
    p.add_argument("--samples", type=integer, default=64, help="number of random samples (default 64)")
    p.add_argument("--grid", default=None, action="append", metavar="NAME=N,...",
                   help="sample these ranges on a grid of N points each instead (with --samples random "
                        "draws of the other ranges at each grid point)")
    p.add_argument("--seed", type=integer, default=0, help="random seed, >= 0 (default 0)")
    p.add_argument("--chunk", type=integer, default=None,
                   help="samples per vmapped chunk (default: 64 per CPU device, 65536 per GPU)")
    p.add_argument("--duration", type=finite_float, default=None,
                   help="simulated time per sample in s (default: the task's scored run: Task 1 up to the end "
                        "of Zone 2, 19 s; Task 2 to the end of the push, about 22 s)")
    p.add_argument("--resume", action="store_true",
                   help="keep the chunks of this same sweep already in OUT/chunks (refused if they "
                        "come from another spec, Params, options or code)")
    p.add_argument("--fresh", action="store_true",
                   help="delete the finished chunks in OUT/chunks and start over (without --resume or --fresh, "
                        "a sweep refuses to run where finished chunks are)")
    p.add_argument("--ideal", action="store_true",
                   help="the idealized vehicle (no rotor lag or actuator limits, exact sensing, a load cell)")
    p.add_argument("--sensitivities", action="store_true",
                   help="add forward-mode derivatives of l*, l at 89 deg and the over-displacement by mu and "
                        "the CoM offsets to every sample (d_<metric>_d_<param> columns), and their figure")
    p.add_argument("--out", default="figures/sweep", help="output folder (default: figures/sweep)")
    p.set_defaults(func=main)


def _pairs(text, what):
    out = {}
    for item in filter(None, text.split(",")):
        if "=" not in item:
            raise UserError(f"{what}: expected name=value items, got {item!r}")
        k, v = item.split("=", 1)
        out[_name(k.strip())] = v.strip()
    return out


def _name(text: str) -> str:
    """A quantity's name from what a user writes: ``arm-l1``, ``arm_L1`` or ``--arm-l1``."""
    by_option = {a.option[2:]: k for k, a in axes.AXES.items()}
    key = text.lstrip("-").replace("_", "-").lower()
    return by_option.get(key, text.replace("-", "_"))


def ranges_of(args) -> dict:
    ranges = {k: getattr(args, k) for k in RANGES if getattr(args, k) is not None}
    for k, v in _pairs(args.gains or "", "--gains").items():
        if k not in GAIN_NAMES:
            row = axes.AXES.get(k)
            hint = f"; {k} is a row of its own: {row.option} LO:HI" if row is not None else ""
            raise UserError(f"--gains: unknown gain {k!r} (known: {', '.join(GAIN_NAMES)}){hint}")
        try:
            ranges[k] = value_range(v)
        except Exception as e:  # noqa: BLE001 - argparse's type error, as one line
            raise UserError(f"--gains {k}: {e}") from None
    return ranges


def main(args) -> int:
    from aerobull_jax.jobs import checks, common
    from aerobull_jax.jobs import sweep as job
    from aerobull_jax.params import Params

    ranges = ranges_of(args)
    grid = {}
    for k, v in _pairs(",".join(args.grid or []), "--grid").items():
        try:
            grid[k] = int(v)
        except ValueError:
            raise UserError(f"--grid {k}: the number of points must be an integer, got {v!r}") from None
    if args.chunk is not None:
        checked(checks.count, "--chunk", args.chunk)
    spec = checked(job.make_spec, ranges, args.samples, grid, args.seed, args.duration, args.task)
    if args.chunk is not None and args.chunk > spec.n:
        note(f"note: --chunk {args.chunk} is more than the sweep's samples ({spec.n}); the chunk is capped "
             f"at {spec.n}")
    checked(job.check_chunks, args.out, args.resume, args.fresh)
    out = claim_out(args, "sweep")
    params = Params()

    def started(sw):
        n_chunks = -(-spec.n // sw.chunk)
        todo = ("every chunk is on disk: nothing to compile or run" if sw.kept_chunks == n_chunks else
                f"{sw.kept_chunks} on disk; compiling (tens of seconds on a CPU)..." if sw.kept_chunks else
                "compiling (tens of seconds on a CPU)...")
        note(f"sweep: {spec.n} samples over {', '.join(ranges) or 'nothing (all defaults)'}; "
             f"{n_chunks} chunk(s) of {sw.chunk} on {len(sw.devices)} {sw.devices[0].platform} "
             f"device(s); {sw.steps_per_env} physics steps each; {todo}")
        started.sweep = sw

    try:
        with common.ProgressBar("chunks") as bar:
            s = checked(job.run, out, spec, params, args.chunk, args.resume, store=args.out,
                        progress=bar, on_start=started, ideal=args.ideal,
                        sensitivities=args.sensitivities, task=args.task)
    except KeyboardInterrupt:
        sw = getattr(started, "sweep", None)
        kept = 0 if sw is None else sw.kept_chunks
        print(f"\nerror: interrupted; {kept} finished chunk(s) are kept in {os.path.join(args.out, 'chunks')}; "
              f"run the same command with --resume to go on", file=sys.stderr)
        return 130
    if args.task == "task1":
        q = s["l_star_quantiles_m"]
        print(f"{s['count']} samples: flip probability {s['flip_probability']:.3f}, slip probability "
              f"{s['slip_probability']:.3f} (tip slide > {s['slip_threshold_mm']:g} mm while self-displacing), "
              f"{s['nonfinite_count']} non-finite")
        if q:
            print(f"l* quantiles [m]: 5% {q['q05']:.4f}, 25% {q['q25']:.4f}, 50% {q['q50']:.4f}, "
                  f"75% {q['q75']:.4f}, 95% {q['q95']:.4f}")
    elif args.task == "energy":
        for name, g in (("with the probe and the lean", s["lean"]), ("with the plate at home", s["l0"])):
            if g["flights"]:
                med = "-" if g["median_power_W"] is None else f"{g['median_power_W']:.0f} W"
                extra = (f", probe finished {g['probe_done']}, lean taken back {g['lean_unloaded']}"
                         if "probe_done" in g else "")
                print(f"{g['flights']} flights {name}: median power {med}, failed {g['failed']}{extra}")
    else:
        q = s["tau_peak_quantiles_Nm"]
        print(f"{s['count']} samples: {s['held']} pushed and held; flip probability {s['flip_probability']:.3f}, "
              f"slip probability {s['slip_probability']:.3f}, {s['nonfinite_count']} non-finite")
        if q:
            print(f"peak joint torque quantiles [N m] over the {s['held']} that held: 5% {q['q05']:.3f}, "
                  f"50% {q['q50']:.3f}, 95% {q['q95']:.3f}")
    tput = s["env_steps_per_s"]
    print(f"compile {s['compile_s'] or 0:.1f} s, run {s['run_s']:.1f} s, write {s['write_s']:.1f} s"
          + (f", {tput:,.0f} env-steps/s" if tput else " (every chunk resumed from disk)"))
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
