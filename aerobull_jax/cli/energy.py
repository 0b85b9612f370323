"""``aerobull energy``: parse, check, call ``jobs.energy.run``, print."""

import os
import sys

from aerobull_jax.cli.common import (add_vehicle_options, checked, claim_out, env_opts, finite_float, float_list,
                                 integer)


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
    p.add_argument("--samples", type=integer, default=None,
                   help="with --posture energy: the Monte Carlo's held-out samples (default 4096; 0: the walls and "
                        "pushes alone), each a vehicle and wall drawn over mu, CoM offset, rotor lag, sensor noise "
                        "and wind, flown with the probe and the lean and with the plate at home")
    p.add_argument("--margin-samples", type=integer, default=None,
                   help="with --posture energy: the samples of the draw that chooses the margin (default 512)")
    p.add_argument("--margins", type=float_list, default=None,
                   help="with --posture energy: the margins that draw flies, comma-separated (default "
                        "0.5,0.6,0.7,0.8,0.9)")
    p.add_argument("--chunk", type=integer, default=None,
                   help="with --posture energy: flights per vmapped chunk (default: 64 per CPU device, 65536 per GPU)")
    p.add_argument("--resume", action="store_true", help="with --posture energy: keep the Monte Carlo's chunks "
                   "of this same study in OUT/margins/chunks and OUT/heldout/chunks")
    p.add_argument("--fresh", action="store_true", help="with --posture energy: delete them and start over")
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
    for name in ("samples", "margin_samples", "margins", "chunk"):
        if getattr(args, name) is not None:
            checked(_study_only, "--" + name.replace("_", "-"))
    for name in ("resume", "fresh"):
        if getattr(args, name):
            checked(_study_only, "--" + name)
    if args.margin != 0.8:
        checked(_study_only, "--margin")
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


def _study_only(option):
    raise ValueError(f"{option} is the energy posture's study's: give it with --posture energy")


def _study(args, opts) -> int:
    from aerobull_jax.cli.common import note
    from aerobull_jax.jobs import checks, common, energy_mc, energy_posture
    from aerobull_jax.jobs import energy_study as job
    from aerobull_jax.jobs import sweep as sweep_job
    from aerobull_jax.params import Params

    if args.push_force != 10.0:
        checked(_study_pushes, args)
    # the probe's slip watch is set for the documented noise (energy_posture.check)
    checked(energy_posture.check, Params(), 0.5, 10.0, None, args.margin, opts.get("sensor_noise", 1.0))
    samples = 4096 if args.samples is None else args.samples
    checked(checks.count, "--samples", samples, 0)
    if not samples:  # the walls and pushes alone: the Monte Carlo's options would be ignored
        for name in ("margin_samples", "margins", "chunk"):
            if getattr(args, name) is not None:
                checked(_mc_only, "--" + name.replace("_", "-"))
        for name in ("resume", "fresh"):
            if getattr(args, name):
                checked(_mc_only, "--" + name)
    margin_samples = 512 if args.margin_samples is None else args.margin_samples
    margins = energy_mc.MARGINS if args.margins is None else tuple(args.margins)
    if args.chunk is not None:
        checked(checks.count, "--chunk", args.chunk)
    mc = None
    args.out = "figures/energy_study" if args.out is None else args.out
    if samples:
        checked(energy_mc.check, samples, margin_samples, margins, opts["seed"], args.margin)
        if args.ideal:
            checked(_no_ideal_mc)
        # the vehicle options the Monte Carlo does not draw hold in every flight of it (the axes' units: ms, s, m/s)
        fixed = {k: v for k, v, default in (("delay", opts["delay_ms"], 0.0), ("wind_tau", opts["wind_tau"], 1.0),
                                            ("wind_x", opts["wind_x"], 0.0),
                                            ("imu_delay", opts.get("imu_delay_ms"), None))
                 if v is not None and v != default}
        if opts["sensor_noise"] != 1.0 or opts["wind_sigma"] != 0.0:
            note("note: the Monte Carlo draws the sensor noise and the wind's turbulence (jobs.energy_mc.RANGES); "
                 "--sensor-noise and --wind's sigma set the walls and pushes alone")
        for name in ("margins", "heldout"):
            checked(sweep_job.check_chunks, os.path.join(args.out, name), args.resume, args.fresh)
        plan = energy_mc.specs(samples, margin_samples, margins, opts["seed"], fixed, args.margin)
        if args.resume:  # another study's chunks are refused here, before anything flies
            checked(energy_mc.check_resume, args.out, plan, Params(), args.chunk)
        mc = {"samples": samples, "margin_samples": margin_samples, "margins": margins, "seed": opts["seed"],
              "resume": args.resume, "store": args.out, "chunk": args.chunk, "fixed": fixed,
              "default_margin": args.margin}
    out = claim_out(args, "energy_study", nested=("margins", "heldout"))
    try:
        with common.ProgressBar("chunks") as bar:
            if mc is not None:
                mc["progress"] = bar
            s = checked(job.run, out, margin=args.margin, ideal=args.ideal, env_opts=opts, mc=mc)
    except KeyboardInterrupt:
        kept = (f"; the Monte Carlo's finished chunks are kept in {args.out}/margins/chunks and "
                f"{args.out}/heldout/chunks: run the same command with --resume to go on" if mc else "")
        print(f"\nerror: interrupted{kept}", file=sys.stderr)
        return 130
    pct = lambda x: "-" if x is None else f"{100 * x:+.1f}%"  # noqa: E731
    print(f"{'push':>5} {'mu':>5} {'probed':>7} {'power':>7} {'l = 0':>7} {'saved':>7} {'vs 90':>7} {'minutes':>8} "
          f"{'travel':>7}  cause")
    for r in s["rows"]:
        est = "-" if r["mu_estimate"] is None else (">=" if r["mu_censored"] else "") + f"{r['mu_estimate']:.3f}"
        print(f"{r['push_N']:5g} {r['mu']:5g} {est:>7} {r['power_W']:7.0f} {r['power_l0_W']:7.0f} "
              f"{100 * r['saving_vs_l0']:6.1f}% {100 * r['saving_vs_alpha90']:6.1f}% {r['endurance_min']:8.2f} "
              f"{r['travel_mm']:6.2f}  {r['fail_cause']}" + ("  (lean taken back)" if r["lean_unloaded"] else ""))
    mc = s.get("monte_carlo")
    if mc:
        print(f"margin sweep ({mc['margin_samples']} samples each): "
              + ", ".join(f"{r['margin']:g}: {pct(r['saving_vs_l0_median'])} median (n {r['n_saving']}), "
                          f"{r['lean_failures']} failed by the lean, {r['lean_unloaded']} taken back"
                          for r in mc["margin_sweep"])
              + f"; chosen {mc['margin_chosen']:g}" + ("" if mc["choice_met"] else " (none met the rule)"))
        for m, bands in mc["heldout"].items():
            b = bands[-1]
            print(f"held out ({b['samples']} samples), margin {m}: "
                  + "; ".join(f"mu {x['band'][0]:g}-{x['band'][1]:g} (n {x['n_saving']}): "
                              f"{pct(x['saving_vs_l0_median'])}" for x in bands[:-1])
                  + f"; travel <= {mc['travel_max_mm']:g} mm {b['travel_within_max']}/{b['samples']}, failed by the "
                    f"lean {b['lean_failures']}/{b['samples']}, taken back {b['lean_unloaded']}/{b['samples']}")
    print(f"battery: {s['battery_Wh']:g} Wh, {100 * s['battery_usable']:.0f}% drawn; "
          f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0


def _mc_only(option):
    raise ValueError(f"{option} is the Monte Carlo's: it does not run with --samples 0")


def _no_ideal_mc():
    raise ValueError("--ideal measures exactly, and the Monte Carlo draws the sensor noise: give --samples 0 with it")


def _study_pushes(args):
    raise ValueError("--posture energy flies pushes of 5, 10 and 15 N: --push-force is the grid's")
