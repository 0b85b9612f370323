"""``aerobull tune``: parse, check, call ``jobs.tune.run``, print."""

import argparse

from aerobull_jax.cli.common import claim_out, TRAIN_RANGES, add_range_options, checked, finite_float, integer


def _dist(text):
    """'uniform:lo:hi' or a single value -> (lo, hi)."""
    parts = text.split(":")
    if parts[0] == "uniform" and len(parts) == 3:
        lo, hi = (finite_float(x) for x in parts[1:])
    elif len(parts) == 1:
        lo = hi = finite_float(parts[0])
    else:
        raise argparse.ArgumentTypeError(f"a distribution is uniform:LO:HI or one value, got {text!r}")
    if lo > hi:
        raise argparse.ArgumentTypeError(f"uniform:LO:HI needs LO <= HI, got {text!r}")
    return lo, hi


def _gain_pair(text):
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected k_alpha,k_alpha_i, got {text!r}")
    k = tuple(finite_float(x) for x in parts)
    if min(k) <= 0:
        raise argparse.ArgumentTypeError(f"gains must be > 0, got {text!r}")
    return k


def add(sub):
    p = sub.add_parser("tune", help="tune k_alpha, k_alpha_i by gradient descent (optax), robust over friction",
                       description="Gradient-based tuning of the self-displacement gains of eq. (5) with adam: "
                                   "the objective (aerobull_jax/tuning.py) scores Zones 1-2 of Task 1, averaged "
                                   "over a batch of friction and mass-asymmetry samples; a sample that flips "
                                   "scores a fixed penalty. Writes tune_loss.png, tune_before_after.png and "
                                   "summary.json.")
    p.add_argument("--mu-dist", type=_dist, default=(0.2, 0.8), metavar="uniform:LO:HI",
                   help="training distribution of the wall friction (default uniform:0.2:0.8)")
    add_range_options(p, TRAIN_RANGES, "; uniform (default: the nominal)")
    p.add_argument("--samples", type=integer, default=16, help="training samples (default 16)")
    p.add_argument("--eval-samples", type=integer, default=64, help="held-out samples (default 64)")
    p.add_argument("--steps", type=integer, default=50, help="adam steps (default 50)")
    p.add_argument("--lr", type=finite_float, default=0.05, help="adam step size in log-gain (default 0.05)")
    p.add_argument("--clip", type=finite_float, default=1.0, help="gradient clipping norm (default 1)")
    p.add_argument("--mode", choices=("fwd", "rev"), default="fwd", help="forward-mode (default) or reverse-mode")
    p.add_argument("--solver-grad", choices=("implicit", "unrolled"), default="implicit",
                   help="derivative of the contact solver: from its optimality condition, full iterations, "
                        "in either mode (default); or through its iterations, where reverse mode then runs "
                        "1 solver iteration")
    p.add_argument("--init", type=_gain_pair, default=(0.05, 0.085), metavar="K_ALPHA,K_ALPHA_I",
                   help="initial gains (default 0.05,0.085)")
    p.add_argument("--seed", type=integer, default=0, help="training-sample seed, >= 0 (default 0)")
    p.add_argument("--duration", type=finite_float, default=None,
                   help="simulated time per sample in s (default: to the end of Zone 2, 19 s; at least 5.5)")
    p.add_argument("--fd-h", type=finite_float, default=1e-2, help="finite-difference step in log-gain")
    p.add_argument("--l-rate", type=finite_float, default=None,
                   help="plate speed limit in m/s (default 0.04; it sets the fastest possible settle)")
    p.add_argument("--x64", action="store_true", help="run in float64 (slower; for gradient checks)")
    p.add_argument("--ideal", action="store_true", help="tune the idealized vehicle (exact sensing, load cell)")
    p.add_argument("--out", default="figures/tune", help="output folder (default: figures/tune)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax.jobs import tune as job

    ranges = {"mu": args.mu_dist}
    for k in TRAIN_RANGES:
        if getattr(args, k) is not None:
            ranges[k] = getattr(args, k)
    cfg = job.TuneConfig(ranges=ranges, samples=args.samples, eval_samples=args.eval_samples, steps=args.steps,
                         lr=args.lr, clip=args.clip, mode=args.mode, solver_grad=args.solver_grad, init=args.init,
                         seed=args.seed, duration=args.duration, fd_h=args.fd_h, l_rate=args.l_rate, x64=args.x64,
                         ideal=args.ideal)
    checked(cfg.check)
    out = claim_out(args, "tune")
    if args.x64:  # before any array exists
        import jax

        jax.config.update("jax_enable_x64", True)

    def show(step, loss, gains, gn, failed):
        print(f"step {step:3d}  loss {loss:.5f}  k_alpha {gains['k_alpha']:.4f}  k_alpha_i {gains['k_alpha_i']:.4f}"
              f"  |grad| {gn:.3g}" + (f"  failed samples {failed}" if failed else ""), flush=True)

    s = job.run(out, cfg, progress=show)
    i, t = s["initial_gains"], s["tuned_gains"]
    print(f"loss {s['initial_loss']:.5f} -> {s['final_loss']:.5f} ({100 * s['loss_reduction']:.0f}% lower); gains "
          f"k_alpha {i['k_alpha']:.4f} -> {t['k_alpha']:.4f}, k_alpha_i {i['k_alpha_i']:.4f} -> {t['k_alpha_i']:.4f}")
    num = lambda x, scale=1.0: "-" if x is None else f"{scale * x:.2f}"  # noqa: E731
    print(f"held-out ({args.eval_samples} samples): median settle time {num(s['settle_time_before_s'])} s -> "
          f"{num(s['settle_time_after_s'])} s (rise to 88 deg {num(s['rise_time_before_s'])} s -> "
          f"{num(s['rise_time_after_s'])} s), flips {s['flip_count_eval_before']} -> {s['flip_count_eval']}, "
          f"median max d - L {num(s['over_displacement_before_m'], 1e3)} -> "
          f"{num(s['over_displacement_after_m'], 1e3)} mm")
    fd = s["grad_fd"]
    check = ("no effect at this duration (the gradient and the finite differences are both zero: no check)"
             if fd.get("no_effect") else f"relative error {fd['rel_err']:.2e}")
    print(f"gradient vs finite differences: {check}; one gradient "
          f"{s['grad_eval_s']:.2f} s = {s['grad_over_forward']:.2f} x one forward rollout")
    v = s.get("implicit_validity")
    if v:
        print(f"implicit solver derivative: {v['unconverged_steps']} unconverged and {v['active_set_changes']} "
              f"active-set-changing physics steps of {v['steps']} (last gradient)")
    print(f"wrote {', '.join(s['files'])} and summary.json to {args.out}")
    return 0
