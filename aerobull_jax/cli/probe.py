"""``aerobull probe``: parse, check, call ``jobs.probe.run``, print."""

from aerobull_jax import axes
from aerobull_jax.cli.common import claim_out, checked, finite_float, integer


def add(sub):
    p = sub.add_parser("probe", help="fly the free-flight probe and write a trace for identify",
                       description="Fly a short free-flight manoeuvre far from the wall (hover, a small climb, "
                                   "the plate out and home) on a vehicle whose hidden parameters you give, "
                                   "and log what its sensors read and what it commanded. Writes "
                                   "probe_trace.npz (read by 'aerobull identify'), probe.png and summary.json "
                                   "(which holds the hidden truth).")
    for k, a in axes.identifiable().items():
        p.add_argument(a.option, dest=k, type=finite_float, default=None,
                       help=f"the vehicle's hidden {a.doc}, in {a.unit}, within [{a.lo:g}, {a.hi:g}] "
                            f"(default: the nominal)")
    p.add_argument("--engine", choices=("mjx", "c"), default="mjx",
                   help="physics: MJX (default) or the MuJoCo C engine")
    p.add_argument("--sensor-noise", type=finite_float, default=1.0, metavar="S",
                   help="scale on the documented sensor noise (1, the default: realistic; 0: none)")
    p.add_argument("--seed", type=integer, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--ideal", action="store_true", help="the idealized vehicle (no rotor lag, exact sensing)")
    p.add_argument("--out", default="figures/probe", help="output folder (default: figures/probe)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import probe as job

    truth = {k: getattr(args, k) for k in job.TRUTH if getattr(args, k) is not None}
    checked(job.check, truth, args.engine, args.sensor_noise, args.seed, args.ideal)
    out = claim_out(args, "probe")
    s = checked(job.run, out, truth, args.engine, args.sensor_noise, args.seed, args.ideal)
    print(f"probe: {s['duration_s']:g} s, {s['samples']} samples on {s['engine']}; largest tip force "
          f"{s['max_tip_force_N']:.2f} N (free flight)")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
