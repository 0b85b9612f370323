"""``aerobull robust``: parse, check, call ``jobs.robust.run``, print."""

import os
import sys

from aerobull_jax.cli.common import add_stack_options, checked, claim_out, integer, stack_params


def add(sub):
    p = sub.add_parser("robust", help="Monte Carlo over friction, CoM, rotor lag, noise, delay and wind",
                       description="The realistic vehicle's self-displacement over friction, CoM offset, rotor "
                                   "time constant, sensor noise, motion-capture delay and wind, on Saltelli's "
                                   "design: flip and slide maps, the failures by cause, and each factor's "
                                   "first- and total-order Sobol' indices of the flips, the slide and each "
                                   "cause, with bootstrap intervals. Writes the sweep's files, four figures "
                                   "and summary.json.")
    p.add_argument("--samples", type=integer, default=4096,
                   help="samples: N x 8 with N a power of 2 (Saltelli's design of 6 factors; default 4096)")
    p.add_argument("--seed", type=integer, default=0, help="seed (default 0)")
    p.add_argument("--resume", action="store_true", help="keep the chunks of this same study in OUT/chunks")
    p.add_argument("--fresh", action="store_true", help="delete the finished chunks in OUT/chunks and start over")
    add_stack_options(p, motor_tau=False)  # the rotor lag is one of the study's factors
    p.add_argument("--out", default="figures/robust", help="output folder (default: figures/robust)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks, common
    from aerobull_jax.jobs import robust as job
    from aerobull_jax.jobs import sweep as sweep_job

    checked(checks.samples, args.samples)
    checked(job.base_samples, args.samples)
    checked(checks.seed, args.seed)
    checked(sweep_job.check_chunks, args.out, args.resume, args.fresh)
    from aerobull_jax.params import Params

    params = checked(stack_params, args, Params())
    out = claim_out(args, "robust")
    try:
        with common.ProgressBar("chunks") as bar:
            s = checked(job.run, out, args.samples, args.seed, params, resume=args.resume, store=args.out,
                        progress=bar)
    except KeyboardInterrupt:
        print(f"\nerror: interrupted; the finished chunks are kept in {os.path.join(args.out, 'chunks')}; "
              f"run the same command with --resume to go on", file=sys.stderr)
        return 130
    print(f"{s['count']} samples: flip probability {s['flip_probability']:.3f}, slip probability "
          f"{s['slip_probability']:.3f}")
    by = ", ".join(f"{c} {v:.3f}" for c, v in s["failure_by_cause"].items() if v)
    print(f"failed by cause: {by or 'none'}; before self-displacement: {s['failure_before_sd']:.3f}")
    if s["most_important"] is None:
        why = ("nothing flipped: no Sobol' index of the flips" if s["sobol"]["flipped"] is None else
               f"too few samples to name one (N = {s['sobol_base_samples']} < {s['sobol_min_base']})")
        print(f"no factor is named: {why}")
    else:
        print(f"the factor that matters most (total-order Sobol' index of the flips, n = {s['count']}, "
              f"N = {s['sobol_base_samples']}): {s['most_important']}")
        for k, e in s["sobol"]["flipped"].items():
            print(f"  {k:<14} flips S1 {e['S1']:+.3f} +- {e['S1_conf']:.3f}  ST {e['ST']:.3f} +- {e['ST_conf']:.3f}")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
