"""``aerobull task1``: parse, check, call ``jobs.task1.run``, print."""

from aerobull_jax.cli.common import (add_stack_options, add_vehicle_options, checked, claim_out, env_opts,
                                     finite_float, stack_params)


def add(sub):
    p = sub.add_parser("task1", help="seed Task 1: push with the frame, self-displace the CoM",
                       description="Seed Task 1: approach the wall, push with the alignment frame, move the "
                                   "plate with the PI law of eq. (5) until alpha = 90 deg (Zones 1-2), then "
                                   "bring it home (Zone 3). Writes task1_alpha_l.png (seed Fig. 9), "
                                   "task1_trace.npz and summary.json.")
    p.add_argument("--mu", type=finite_float, default=0.5, help="tip/wall friction (seed: 0.5)")
    p.add_argument("--k-alpha", type=finite_float, default=0.05, help="proportional gain of eq. (5) in m/rad")
    p.add_argument("--k-alpha-i", type=finite_float, default=0.085,
                   help="integral gain of eq. (5) in m/(rad s) (default 0.085)")
    p.add_argument("--push-force", "--push", type=finite_float, default=10.0,
                   help="push set by the impedance set-point inside the wall, in N (default 10)")
    p.add_argument("--posture", choices=("seed", "energy"), default="seed",
                   help="seed (default): eq. (5) moves the plate to alpha = 90 deg; energy: the plate held at the "
                        "posture of least rotor power for the push, leaning on the wall's friction, with a slip watch "
                        "on the tip odometer, on a wall contact of impratio 100 (writes energy_posture.png). The vehicle measures mu itself first, with a probing ramp, "
                        "unless --mu-assumed is given")
    p.add_argument("--mu-assumed", type=finite_float, default=None, metavar="MU",
                   help="with --posture energy: skip the friction probe and trust this mu (implies --no-probe)")
    p.add_argument("--no-probe", action="store_true",
                   help="with --posture energy and --mu-assumed: no friction probe (the assumed mu is flown as it is)")
    p.add_argument("--margin", type=finite_float, default=0.8,
                   help="with --posture energy: the share of mu N the lean may load (default 0.8)")
    p.add_argument("--duration", type=finite_float, default=None,
                   help="simulated time in s (default: every phase, 26 s)")
    p.add_argument("--engine", choices=("mjx", "c"), default="mjx",
                   help="physics: MJX (jitted, default) or the MuJoCo C engine (oracle)")
    p.add_argument("--sample-hz", type=finite_float, default=50.0,
                   help="trace sample rate in Hz (default 50; the controller runs at 100)")
    p.add_argument("--video", action="store_true", help="also write task1.gif (needs offscreen GL)")
    add_vehicle_options(p)
    add_stack_options(p)
    p.add_argument("--out", default=None,
                   help="output folder (default: figures/task1; with --posture energy figures/energy_posture)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks, common
    from aerobull_jax.jobs import task1 as job
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import task1

    params = checked(stack_params, args, Params())
    checked(job.check, params, args.mu, args.k_alpha, args.k_alpha_i, args.push_force, args.duration,
            args.engine, args.sample_hz)
    opts = env_opts(args)
    checked(checks.seed, opts.pop("seed"))
    checked(checks.env, **opts)
    if args.posture == "energy":
        return _energy(args, params)
    args.out = "figures/task1" if args.out is None else args.out
    if args.mu_assumed is not None or args.margin != 0.8 or args.no_probe:
        checked(_seed_only, args)
    out = claim_out(args, "task1")
    with common.ProgressBar("simulating") as bar:
        s = job.run(out, params, args.mu, args.k_alpha, args.k_alpha_i, args.push_force, args.duration,
                    args.engine, args.sample_hz, args.video, progress=bar, ideal=args.ideal, env_opts=env_opts(args))
    rows = [("l at alpha = 89 deg [m]", "l_at_alpha90_m", "0.25"), ("l* (mean l in Zone 2) [m]", "l_star_m", "0.281"),
            ("alpha in Zone 2 [deg]", "alpha_zone2_deg", "about 90"),
            ("push force in Zone 2 [N]", "push_force_zone2_N", "-"),
            ("tip slide, self-displacement [mm]", "slide_mm", "-"),
            ("l at the end of Zone 3 [m]", "l_end_zone3_m", "0")]
    print(f"{'quantity':<36}{'measured':>10}  seed")
    for name, key, seed in rows:
        v = s.get(key)
        print(f"{name:<36}{'-' if v is None else f'{v:.4f}':>10}  {seed}")
    flags = [k for k in ("flipped", "slipped", "contact_lost", "nonfinite") if s.get(k)]
    fail = (f"; failed at {s['fail_time_s']:.2f} s in the {task1.PHASE_NAMES[s['fail_phase']]} phase, "
            f"cause: {s['fail_cause']}"
            if s.get("fail_cause", "none") != "none" else "")
    print("health: " + (", ".join(flags) + fail if flags else "ok (no flip, slip, contact loss or NaN)"))
    print(f"compile {s['compile_s']:.1f} s, run {s['run_s']:.2f} s")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0


def _seed_only(args):
    raise ValueError("--mu-assumed, --no-probe and --margin are the energy posture's: give them with --posture energy")


def _energy(args, params) -> int:
    from aerobull_jax.jobs import common
    from aerobull_jax.jobs import energy_posture as job

    opts = env_opts(args)
    checked(job.check, params, args.mu, args.push_force, args.mu_assumed, args.margin, opts.get("sensor_noise", 1.0))
    if args.no_probe and args.mu_assumed is None:
        checked(_no_probe_needs_mu, args)
    if (args.engine != "mjx" or args.duration is not None or args.video or args.k_alpha != 0.05
            or args.k_alpha_i != 0.085):
        checked(_energy_options, args)
    args.out = "figures/energy_posture" if args.out is None else args.out
    opt = (None if args.mu_assumed is None else
           checked(job.plan, params.ideal() if args.ideal else params, args.push_force, args.mu_assumed, args.margin))
    out = claim_out(args, "task1_energy")
    with common.ProgressBar("simulating") as bar:
        s = job.run(out, params, args.mu, args.push_force, args.mu_assumed, args.margin, sample_hz=args.sample_hz,
                    ideal=args.ideal, env_opts=opts, progress=bar, opt=opt)
    o = s["optimum"]
    if s["mu_assumed"] is None:
        est = ("the probe did not finish" if s["mu_estimate"] is None else
               f"mu measured {'>= ' if s['mu_censored'] else ''}{s['mu_estimate']:.3f} +- {s['mu_sd']:.3f} (sd), "
               f"lower bound {s['mu_lower']:.3f}")
    else:
        est = f"mu assumed {s['mu_assumed']:g}"
    if o is None:
        print(f"posture: none flown ({est}: {s['mu_source']})")
    else:
        print(f"posture: l = {o['l_m']:.4f} m, alpha {o['alpha_deg']:.1f} deg, lean {o['friction_load_N']:.2f} N "
              f"({est}, margin {s['margin']:g}; the wall's mu {s['mu']:g})")
    ok = o is not None and s["lean_started"] and not s["lean_unloaded"] and s.get("fail_cause", "none") == "none"
    vs = "" if o is None else f" (statics optimum {o['power_W']:.0f} W, {100 * s['power_vs_optimum']:+.1f}%)"
    print(f"power {s['power_W']:.0f} W{vs}; "
          f"plate at home {s['power_l0_W']:.0f} W" + (f": saves {s['saving_vs_l0_W']:.0f} W" if ok else ""))
    print(f"friction carried {s['friction_carried_N']:.2f} N; tip travel {s['travel_mm']:.2f} mm"
          + ("" if s["lean_started"] else "; the lean never began (the plate did not reach its posture)")
          + ("; the slip watch took the lean back and sent the plate home" if s["lean_unloaded"] else "")
          + (f"; failed: {s['fail_cause']}" if s.get("fail_cause", "none") != "none" else ""))
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0


def _no_probe_needs_mu(args):
    raise ValueError("--no-probe needs --mu-assumed MU: without the probe the posture must be told the friction")


def _energy_options(args):
    raise ValueError("--posture energy runs on MJX for the whole task at its own plate target: --engine c, "
                     "--duration, --video, --k-alpha and --k-alpha-i are the seed posture's")
