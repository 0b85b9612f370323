"""``aerobull gate``: parse, check, call ``jobs.gate.run``, print."""

from aerobull_jax.cli.common import claim_out, checked, integer


def add(sub):
    p = sub.add_parser("gate", help="the contact gate (observer or load cell) against sensor noise",
                       description="Task 1 up to early self-displacement at sensor-noise scales 0, 1, 2 and 4, with "
                                   "the momentum observer and with an ideal load cell: decision times and false "
                                   "triggers. Writes gate.png and summary.json.")
    p.add_argument("--samples", type=integer, default=16, help="frictions per noise scale and gate (default 16)")
    p.add_argument("--seed", type=integer, default=0, help="seed of the noise (default 0)")
    p.add_argument("--out", default="figures/gate", help="output folder (default: figures/gate)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks
    from aerobull_jax.jobs import gate as job

    checked(checks.samples, args.samples)
    checked(checks.seed, args.seed)
    out = claim_out(args, "gate")
    s = job.run(out, samples=args.samples, seed=args.seed)
    print(f"{'noise S':>8}{'gate':>11}{'decision s':>12}{'false triggers':>16}{'flips':>7}")
    for r in s["rows"]:
        d = "-" if r["gate_delay_s_median"] is None else f"{r['gate_delay_s_median']:.2f}"
        print(f"{r['sensor_noise']:>8g}{r['gate']:>11}{d:>12}{r['false_trigger_samples']:>9} of {r['samples']:<4}"
              f"{r['flips']:>7}")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
