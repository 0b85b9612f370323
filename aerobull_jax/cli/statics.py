"""``aerobull statics``: parse, check, call ``jobs.statics.run``, print."""

from aerobull_jax.cli.common import claim_out, checked, finite_float


def add(sub):
    p = sub.add_parser("statics", help="seed eqs. (1)-(3) and (6)-(7): figures and numbers",
                       description="Static wrench analysis of the seed: writes force_com.png "
                                   "(Fig. 3), force_arm.png (Fig. 8) and summary.json.")
    p.add_argument("--G0", type=finite_float, default=30.0, help="gravity force G0 in N (seed: 30)")
    p.add_argument("--T2", type=finite_float, default=20.0, help="back thrust T2 in N (seed: 20)")
    p.add_argument("--out", default="figures/statics", help="output folder (default: figures/statics)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import checks
    from aerobull_jax.jobs import statics as job

    checked(checks.statics, args.G0, args.T2)
    out = claim_out(args, "statics")
    s = job.run(out, args.G0, args.T2)
    print(f"f_c(r_l=0.5) = {s['fc_at_rl_half_N']:.3f} N = {s['fc_over_T2_at_rl_half']:.3f} T2   (seed: 0.65 T2)")
    print(f"f_c = 0 at r_l = {s['rl_where_fc_zero']:.3f}   (seed: about 0.7)")
    print(f"f_c(r_l=0)   = {s['fc_at_rl_zero_N']:.3f} N = {s['fc_over_T2_at_rl_zero']:.3f} T2   (seed: T2)")
    print(f"ideal plate position l = m L / m_S = {s['l_ideal_m']:.4f} m (the model's L = {s['L_m']:g} m)")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
