"""``aerobull task2``: parse, check, call ``jobs.task2.run``, print."""

from aerobull_jax.cli.common import claim_out, add_vehicle_options, checked, env_opts, finite_float


def add(sub):
    p = sub.add_parser("task2", help="seed Task 2: the arm pushes, displaced vs non-displaced CoM",
                       description="Seed Task 2: contact with the alignment frame, move the plate to l*, and "
                                   "push the wall with the arm. Scenario (a): plate at l*, 0.05 m beams; (b): "
                                   "plate at 0, 0.2 m beams; both in one vmapped rollout. Writes "
                                   "task2_joint_torques.png (seed Fig. 10b), task2_trace.npz, task2_frame.png "
                                   "and summary.json (with each scenario's moment budget).")
    p.add_argument("--f-arm", type=finite_float, default=5.0, help="normal force of the arm in N (seed: 5)")
    p.add_argument("--l-star", type=finite_float, default=None,
                   help="plate position of scenario (a) in m (default: identify it with Task 1)")
    p.add_argument("--mu", type=finite_float, default=0.5, help="wall friction (seed: 0.5)")
    p.add_argument("--sample-hz", type=finite_float, default=50.0, help="trace sample rate in Hz")
    p.add_argument("--video", action="store_true", help="also write task2_a.gif and task2_b.gif")
    add_vehicle_options(p)
    p.add_argument("--out", default="figures/task2", help="output folder (default: figures/task2)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks
    from aerobull_jax.jobs import task2 as job
    from aerobull_jax.params import Params

    params = Params()
    checked(job.check, params, args.l_star, args.f_arm, args.mu, args.sample_hz)
    opts = env_opts(args)
    checked(checks.seed, opts.pop("seed"))
    checked(checks.env, **opts)
    out = claim_out(args, "task2")
    s = checked(job.run, out, params, args.l_star, args.f_arm, args.mu, args.sample_hz, args.video,
                args.ideal, env_opts(args))
    print_summary(s)
    print(f"compile {s['compile_s']:.1f} s, run {s['run_s']:.2f} s; wrote {', '.join(s['files'])}, "
          f"summary.json to {args.out}")
    return 0


def print_summary(s):
    print(f"{'scenario':<26}{'tau1 N m':>9}{'tau2 N m':>9}{'peak N m':>9}{'EE N':>7}{'frame N':>8}{'alpha':>7}"
          f"{'f_g N':>7}")
    for k, name in (("a", "(a) displaced, 0.05 m"), ("b", "(b) non-displaced, 0.2 m")):
        m = s[k]
        if m.get("tau1_Nm") is None:
            print(f"{name:<26} did not reach a steady push (flipped {m['flipped']})")
            continue
        print(f"{name:<26}{m['tau1_Nm']:>9.3f}{m['tau2_Nm']:>9.3f}{m['tau_peak_Nm']:>9.3f}{m['ee_force_N']:>7.2f}"
              f"{m['frame_force_N']:>8.2f}{m['alpha_deg']:>7.1f}{m['f_g_measured_N']:>7.2f}")
    for k in ("a", "b"):
        b = s[k].get("moment_budget_Nm")
        if b:
            print(f"({k}) the arm's {b['arm']:.3f} N m is carried by: back thrust {b['back_thrust']:+.3f}, "
                  f"gravity {b['gravity']:+.3f}, tip friction {b['tip_friction']:+.3f}, other {b['other']:+.3f} "
                  f"(residual {s[k]['residual_Nm']:+.4f}) N m")
    if s["a"].get("tau_peak_Nm") and s["b"].get("tau_peak_Nm"):
        print(f"peak torque (a)/(b) = {s['a']['tau_peak_Nm'] / s['b']['tau_peak_Nm']:.2f}  "
              f"(seed: (b) reaches 0.4 N m, (a) far less)")
