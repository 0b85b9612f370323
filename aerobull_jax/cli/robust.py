"""``aerobull robust``: parse, check, call ``jobs.robust.run``, print."""

import os
import sys

from aerobull_jax.cli.common import claim_out, checked, integer


def add(sub):
    p = sub.add_parser("robust", help="Monte Carlo over friction, CoM, rotor lag, noise, delay and gusts",
                       description="The realistic vehicle's self-displacement over friction, CoM offset, rotor "
                                   "time constant, sensor noise, measurement delay and gusts: flip and slide "
                                   "maps, and each factor's share of the variance of l* and of the flips. "
                                   "Writes the sweep's files, three figures and summary.json.")
    p.add_argument("--samples", type=integer, default=4096, help="samples (default 4096)")
    p.add_argument("--seed", type=integer, default=0, help="seed (default 0)")
    p.add_argument("--resume", action="store_true", help="keep the chunks of this same study in OUT/chunks")
    p.add_argument("--fresh", action="store_true", help="delete the finished chunks in OUT/chunks and start over")
    p.add_argument("--out", default="figures/robust", help="output folder (default: figures/robust)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks, common
    from aerobull_jax.jobs import robust as job
    from aerobull_jax.jobs import sweep as sweep_job

    checked(checks.samples, args.samples)
    checked(checks.seed, args.seed)
    checked(sweep_job.check_chunks, args.out, args.resume, args.fresh)
    out = claim_out(args, "robust")
    try:
        s = checked(job.run, out, args.samples, args.seed, resume=args.resume, store=args.out,
                    progress=common.progress_bar("chunks"))
    except KeyboardInterrupt:
        print(f"\nerror: interrupted; the finished chunks are kept in {os.path.join(args.out, 'chunks')}; "
              f"run the same command with --resume to go on", file=sys.stderr)
        return 130
    print(f"{s['count']} samples: flip probability {s['flip_probability']:.3f}, slip probability "
          f"{s['slip_probability']:.3f}")
    if s["most_important"] is None:
        print(f"too few samples for variance shares ({s['count']} < {s['shares_min_samples']}): no factor is named")
        print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
        return 0
    print(f"the factor that matters most (first-order variance shares over n = {s['count']}): {s['most_important']}")
    for k, e in s["factor_effects"].items():
        print(f"  {k:<14} l* {100 * e['l_star']:5.1f}%  flips {100 * e['flipped']:5.1f}%  slide {100 * e['slide']:5.1f}%")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
