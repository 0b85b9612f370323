"""``aerobull identify``: parse, check, call ``jobs.identify.run``, print."""

from aerobull_jax.cli.common import claim_out, checked


def add(sub):
    p = sub.add_parser("identify", help="estimate CoM offsets, masses, friction, rotor lag from a trace",
                       description="Re-run a recorded trace's task in closed loop on MJX and fit the vehicle's "
                                   "physical parameters to what it logged (Levenberg-Marquardt, forward-mode "
                                   "Jacobians of the closed loop), with 95% intervals from a correlation-"
                                   "robust covariance and an identifiability report. Writes identify_fit.png "
                                   "and summary.json.")
    p.add_argument("trace", help="a trace file written by 'aerobull probe' (probe_trace.npz) or "
                                     "'aerobull task1' (task1_trace.npz)")
    p.add_argument("--params", default=None, metavar="NAME,...",
                   help="what to estimate (default: com_offset_x,com_offset_y,plate_mass_error,extra_mass,"
                        "mu,motor_tau)")
    p.add_argument("--out", default="figures/identify", help="output folder (default: figures/identify)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax import identify
    from aerobull_jax.jobs import identify as job

    names = identify.DEFAULT_UNKNOWNS if args.params is None else tuple(
        x.strip() for x in args.params.split(",") if x.strip())
    loaded = checked(job.check, args.trace, names)
    out = claim_out(args, "identify")
    s = job.run(args.trace, out, loaded[2], loaded=loaded)
    print(f"{'parameter':<18}{'estimate':>12}{'95% interval':>26}  identifiable")
    for k in loaded[2]:
        e, iv = s["estimates"][k], s["interval_95"][k]
        unit = s["units"][k]
        if e is None:
            print(f"{k:<18}{'-':>12}{'-':>26}  no: {s['why'][k]}")
        else:
            print(f"{k:<18}{e:>12.5g}{f'[{iv[0]:.5g}, {iv[1]:.5g}]':>26}  yes ({unit})")
    print("residual RMS: " + ", ".join(f"{k} {v:.3g}" for k, v in s["residual_rms"].items()))
    print(f"compile {s['compile_s']:.1f} s, fit {s['run_s']:.1f} s; wrote {', '.join(s['files'])} and "
          f"summary.json to {args.out}")
    return 0
