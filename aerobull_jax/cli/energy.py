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
    p.add_argument("--posture", choices=("grid", "energy"), default="grid",
                   help="grid (default): the plate held at each l of a grid, as above; energy: the energy posture "
                        "in closed loop with the friction probe (mu measured on board), on walls of mu 0.2-0.8 at "
                        "pushes of 5, 10 and 15 N, beside the plate at home, with minutes of pushing per battery "
                        "(writes energy_study.png, energy_study.csv)")
    p.add_argument("--margin", type=finite_float, default=0.8,
                   help="with --posture energy: the share of the probed lower bound of mu N the lean may load")
    add_vehicle_options(p)
    p.add_argument("--out", default=None,
                   help="output folder (default: figures/energy; with --posture energy figures/energy_study)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks
    from aerobull_jax.jobs import energy as job
    from aerobull_jax.params import Params

    checked(checks.push_force, args.push_force, Params())
    opts = env_opts(args)
    checked(checks.seed, opts["seed"])
    checked(checks.env, **{k: v for k, v in opts.items() if k != "seed"})
    if args.posture == "energy":
        return _study(args, opts)
    if args.margin != 0.8:
        checked(_grid_margin, args)
    args.out = "figures/energy" if args.out is None else args.out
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


def _grid_margin(args):
    raise ValueError("--margin is the energy posture's: give it with --posture energy")


def _study(args, opts) -> int:
    from aerobull_jax.jobs import energy_posture
    from aerobull_jax.jobs import energy_study as job
    from aerobull_jax.params import Params

    if args.push_force != 10.0:
        checked(_study_pushes, args)
    # the probe's slip watch is set for the documented noise (energy_posture.check)
    checked(energy_posture.check, Params(), 0.5, 10.0, None, args.margin, opts.get("sensor_noise", 1.0))
    args.out = "figures/energy_study" if args.out is None else args.out
    out = claim_out(args, "energy_study")
    s = job.run(out, margin=args.margin, ideal=args.ideal, env_opts=opts)
    print(f"{'push':>5} {'mu':>5} {'probed':>7} {'power':>7} {'l = 0':>7} {'saved':>7} {'vs 90':>7} {'minutes':>8} "
          f"{'travel':>7}  cause")
    for r in s["rows"]:
        est = "-" if r["mu_estimate"] is None else (">=" if r["mu_censored"] else "") + f"{r['mu_estimate']:.3f}"
        print(f"{r['push_N']:5g} {r['mu']:5g} {est:>7} {r['power_W']:7.0f} {r['power_l0_W']:7.0f} "
              f"{100 * r['saving_vs_l0']:6.1f}% {100 * r['saving_vs_alpha90']:6.1f}% {r['endurance_min']:8.2f} "
              f"{r['travel_mm']:6.2f}  {r['fail_cause']}" + ("  (lean taken back)" if r["lean_unloaded"] else ""))
    print(f"battery: {s['battery_Wh']:g} Wh, {100 * s['battery_usable']:.0f}% drawn; "
          f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0


def _study_pushes(args):
    raise ValueError("--posture energy flies pushes of 5, 10 and 15 N: --push-force is the grid's")
