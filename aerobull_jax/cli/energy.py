"""``aerobull energy``: parse, check, call ``jobs.energy.run``, print."""

from aerobull_jax.cli.common import claim_out, add_vehicle_options, checked, env_opts, finite_float


def add(sub):
    p = sub.add_parser("energy", help="the power a push costs against the plate position and friction",
                       description="Hold the plate at each l of a grid on walls of three frictions, push with "
                                   "the same force, and measure the rotors' steady electrical power and the "
                                   "weight that tip friction carries; beside it, the statics' posture of least "
                                   "power for pushes of 5, 10 and 15 N. Writes energy_push.png, energy_optimal.png, "
                                   "energy.csv and summary.json.")
    p.add_argument("--push-force", type=finite_float, default=10.0, help="push in N (default 10)")
    add_vehicle_options(p)
    p.add_argument("--out", default="figures/energy", help="output folder (default: figures/energy)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks
    from aerobull_jax.jobs import energy as job
    from aerobull_jax.params import Params

    checked(checks.push_force, args.push_force, Params())
    opts = env_opts(args)
    checked(checks.seed, opts["seed"])
    checked(checks.env, **{k: v for k, v in opts.items() if k != "seed"})
    out = claim_out(args, "energy")
    s = job.run(out, push_force=args.push_force, ideal=args.ideal, env_opts=opts)
    print(f"hover: {s['hover_power_W']:.0f} W; pushing {s['push_force_N']:g} N:")
    for mu, r in s["per_mu"].items():
        print(f"  mu {mu}: {r['power_at_l0_W']:.0f} W at l = 0, {r['power_at_l_star_W']:.0f} W at l* = "
              f"{r['l_star_m']:.2f} m: {r['watts_per_newton_at_l_star']:+.1f} W per N of push; tip friction "
              f"carries {100 * r['friction_share_of_weight']:.1f}% of the weight there")
    opt = s["optimal_posture"]
    r = opt["10"]
    i = opt["mus"].index(0.5)
    print(f"statics, pushing 10 N on mu 0.5 with friction loaded to {opt['margin']:g} mu N: least power "
          f"{r['power_W'][i] / opt['hover_W']:.2f} x hover at l = {r['l_m'][i]:.3f} m, "
          f"alpha {r['alpha_deg'][i]:.1f} deg "
          f"(l = 0: {r['l_0']['power_W'] / opt['hover_W']:.2f} x; alpha = 90 deg: "
          f"{r['alpha_90']['power_W'] / opt['hover_W']:.2f} x)")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
