"""The ``aerobull`` command line: a thin layer over the library.

A user error (a bad value, an unknown option, an unwritable --out) prints one
line on stderr and exits with status 2. Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

EXIT_USAGE = 2


class UserError(Exception):
    """A problem with the user's input, reported as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage dump
        raise UserError(f"{self.prog}: {message} (see {self.prog} --help)")


def _finite_float(text):
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return x


def prepare_out(path: str) -> str:
    """Create the output folder and check it is writable."""
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, ".aerobull_write_test")
        with open(probe, "w") as f:
            f.write("")
        os.remove(probe)
    except OSError as e:
        raise UserError(f"cannot write to output folder {path!r}: {e.strerror or e}") from None
    return path


def write_summary(out_dir: str, summary: dict) -> str:
    path = os.path.join(out_dir, "summary.json")
    with open(path, "w") as f:
        json.dump(summary, f, indent=2, sort_keys=True)
        f.write("\n")
    return path


def checked(make, *a, **kw):
    """Call a library constructor; its ValueError (a bad parameter) becomes a UserError."""
    try:
        return make(*a, **kw)
    except ValueError as e:
        raise UserError(str(e)) from None


def _progress(msg):
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- statics
def run_statics(out, params, G0, T2) -> dict:
    """The statics figures in ``out``; returns the statics summary (with the file names)."""
    from aerobull_jax import plots, statics

    t0 = time.perf_counter()
    s = statics.summary(G0, T2)
    s["L_m"] = params.L
    s["l_ideal_m"] = float(statics.l_ideal(params.L, params.m_S, params.m))
    s["files"] = [os.path.basename(plots.force_com(out, G0, T2)),
                  os.path.basename(plots.force_arm(out, T2))]
    s["run_s"] = time.perf_counter() - t0
    return s


def cmd_statics(args) -> int:
    from aerobull_jax.params import Params

    if args.G0 <= 0 or args.T2 <= 0:
        raise UserError("aerobull statics: --G0 and --T2 must be > 0")
    out = prepare_out(args.out)
    s = run_statics(out, checked(Params), args.G0, args.T2)
    write_summary(out, s)
    print(f"f_c(r_l=0.5) = {s['fc_at_rl_half_N']:.3f} N = {s['fc_over_T2_at_rl_half']:.3f} T2"
          f"   (seed: 0.65 T2)")
    print(f"f_c = 0 at r_l = {s['rl_where_fc_zero']:.3f}   (seed: about 0.7)")
    print(f"f_c(r_l=0)   = {s['fc_at_rl_zero_N']:.3f} N = {s['fc_over_T2_at_rl_zero']:.3f} T2"
          f"   (seed: T2)")
    print(f"ideal plate position l = m L / m_S = {s['l_ideal_m']:.4f} m")
    print(f"wrote {', '.join(s['files'])} and summary.json to {out}")
    return 0


# ----------------------------------------------------------------------------- task 1
def _progress_bar(label):
    """A one-line terminal progress display with an ETA: a ``(done, total)`` callback."""
    start = []

    def show(done, total):
        done = int(done)
        if not start:  # the clock starts at the first report, after compilation
            start.append((time.perf_counter(), done))
        t0, d0 = start[0]
        el = time.perf_counter() - t0
        rate = (done - d0) / el if el > 0 and done > d0 else 0.0
        eta = (total - done) / rate if rate else float("nan")
        bar = "#" * int(30 * done / total)
        end = "\n" if done >= total else ""
        print(f"\r{label} [{bar:<30}] {done}/{total}  {el:5.1f} s, ETA {eta:5.1f} s", end=end,
              file=sys.stderr, flush=True)

    return show


def _positive(name, x):
    if x <= 0:
        raise UserError(f"{name} must be > 0, got {x:g}")


def _check_mu(mu):
    if mu < 0:
        raise UserError(f"--mu (friction) must be >= 0, got {mu:g}")


def _check_sample_hz(hz):
    _positive("--sample-hz", hz)
    if 100.0 % hz:
        raise UserError(f"--sample-hz must divide the 100 Hz control rate, got {hz:g}")


def cmd_task1(args) -> int:
    from aerobull_jax.params import Params

    _check_mu(args.mu)
    for name in ("k_alpha", "k_alpha_i", "push_force"):
        _positive("--" + name.replace("_", "-"), getattr(args, name))
    _check_sample_hz(args.sample_hz)
    if args.duration is not None:
        _positive("--duration", args.duration)
    out = prepare_out(args.out)
    run_task1(args, checked(Params), out)
    return 0


def run_task1(args, params, out) -> dict:
    """Run Task 1 and write its files; returns its summary dict."""
    import numpy as np

    from aerobull_jax import model, plots
    from aerobull_jax.control.cascade import Gains
    from aerobull_jax.tasks import task1

    cfg = task1.Task1Config().replace(f_push=args.push_force)
    duration = cfg.duration if args.duration is None else args.duration
    variant = checked(model.Variant, mu=args.mu)
    gains = Gains().with_sd(args.k_alpha, args.k_alpha_i)
    _progress(f"task 1 on {args.engine}: mu = {args.mu:g}, k_alpha = {args.k_alpha:g} m/rad, "
              f"k_alpha_i = {args.k_alpha_i:g} m/(rad s), {duration:g} s simulated")
    if args.engine == "mjx":
        _progress("compiling the MJX rollout (about 10 s on a CPU)...")
    bar = _progress_bar("simulating")
    run = task1.run(params, variant, gains, cfg, duration=duration, engine=args.engine,
                    sample_hz=args.sample_hz, progress=bar)
    m = run.metrics
    trace = run.trace
    np.savez_compressed(os.path.join(out, "task1_trace.npz"), **trace)
    fig = plots.task1_alpha_l(out, trace, task1.zones(trace), m,
                              title=f"Task 1 ({args.engine}), $\\mu$ = {args.mu:g}")
    files = [os.path.basename(fig), "task1_trace.npz"]
    if args.video:
        v = _video(out, "task1.gif", model.build(params, variant), trace)
        if v:
            files.append(v)
    summary = dict(m, mu=args.mu, k_alpha=args.k_alpha, k_alpha_i=args.k_alpha_i,
                   push_force_N=args.push_force, duration_s=duration, engine=args.engine,
                   compile_s=run.compile_s, run_s=run.run_s,
                   L_m=params.L, l_ideal_m=params.l_ideal, stroke_m=params.stroke, files=files)
    summary = _jsonable(summary)
    write_summary(out, summary)
    _print_task1(m, run)
    print(f"wrote {', '.join(files)} and summary.json to {out}")
    return summary


def _print_task1(m, run):
    rows = [("l at alpha = 89 deg [m]", m["l_at_alpha90_m"], "0.25"),
            ("l* (mean l in Zone 2) [m]", m["l_star_m"], "0.281"),
            ("alpha in Zone 2 [deg]", m["alpha_zone2_deg"], "about 90"),
            ("push force in Zone 2 [N]", m["push_force_zone2_N"], "-"),
            ("l at the end of Zone 3 [m]", m["l_end_zone3_m"], "0")]
    print(f"{'quantity':<30}{'measured':>10}  seed")
    for name, v, seed in rows:
        print(f"{name:<30}{v:>10.4f}  {seed}")
    flags = [k for k in ("flipped", "slipped", "contact_lost", "nonfinite") if m[k]]
    print("health: " + (", ".join(flags) if flags else "ok (no flip, slip, contact loss or NaN)"))
    print(f"compile {run.compile_s:.1f} s, run {run.run_s:.2f} s")


def _jsonable(v):
    """JSON-ready copy: NumPy scalars to Python, NaN and inf to null, recursively."""
    import math

    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _video(out, name, built, trace):
    """Write an animated GIF of a trace, or say why not (and skip only it)."""
    from aerobull_jax import render

    path = os.path.join(out, name)
    try:
        render.animation(built.mj_model, trace["qpos"], trace["t"], path)
    except render.RenderUnavailable as e:
        _progress(f"skipping {name}: {e}")
        return None
    return os.path.basename(path)


def _still(path, built, qpos):
    from aerobull_jax import render

    try:
        render.still(built.mj_model, qpos, path)
    except render.RenderUnavailable as e:
        _progress(f"skipping {os.path.basename(path)}: {e}")
        return None
    return path


# ----------------------------------------------------------------------------- task 2
def _check_l_star(params, l_star):
    from aerobull_jax.tasks import task2

    lo = task2.min_l_star(params)
    if not lo <= l_star <= params.stroke:
        raise UserError(f"--l-star must be within [{lo:.3f}, {params.stroke:.3f}] m: the 0.05 m beams of "
                        f"scenario (a) reach the wall only from there; got {l_star:g}")


def run_task2(args, params, l_star, out):
    """Run Task 2 and write its files; returns its summary dict."""
    import numpy as np

    from aerobull_jax import model, plots
    from aerobull_jax.tasks import task2

    _progress(f"task 2: both scenarios in one vmapped MJX rollout, l* = {l_star:.4f} m, "
              f"arm force {args.force:g} N; compiling (about 15 s on a CPU)...")
    run = task2.run(params, l_star=l_star, f_arm=args.force, mu=args.mu, sample_hz=args.sample_hz)
    np.savez_compressed(os.path.join(out, "task2_trace.npz"),
                        **{f"{k}_{f}": v for k, tr in run.trace.items() for f, v in tr.items()})
    files = [os.path.basename(plots.task2_joint_torques(out, run.trace, task2.PUSH, run.metrics)),
             "task2_trace.npz"]
    sc = task2.scenarios(params, l_star, args.mu)
    built_a = model.build(params, sc["a"][0])
    frame = _still(os.path.join(out, "task2_frame.png"), built_a, run.trace["a"]["qpos"][-1])
    if frame:
        files.append(os.path.basename(frame))
    if args.video:
        for k in task2.SCENARIOS:
            v = _video(out, f"task2_{k}.gif", model.build(params, sc[k][0]), run.trace[k])
            if v:
                files.append(v)
    summary = dict(run.metrics, l_star_m=l_star, force_N=args.force, mu=args.mu,
                   compile_s=run.compile_s, run_s=run.run_s, files=files)
    summary = _jsonable(summary)
    write_summary(out, summary)
    print(f"{'scenario':<26}{'tau1 N m':>9}{'tau2 N m':>9}{'peak N m':>9}{'EE N':>7}{'frame N':>8}{'alpha':>7}")
    for k, name in (("a", "(a) displaced, 0.05 m"), ("b", "(b) non-displaced, 0.2 m")):
        m = summary[k]
        print(f"{name:<26}{m['tau1_Nm']:>9.3f}{m['tau2_Nm']:>9.3f}{m['tau_peak_Nm']:>9.3f}"
              f"{m['ee_force_N']:>7.2f}{m['frame_force_N']:>8.2f}{m['alpha_deg']:>7.1f}")
    ratio = summary["a"]["tau_peak_Nm"] / summary["b"]["tau_peak_Nm"]
    print(f"peak torque (a)/(b) = {ratio:.2f}  (seed: (b) reaches 0.4 N m, (a) far less)")
    sc_a = summary["a"]["statics_check"]
    print(f"eqs. 5-6 in (a): f_C1 + f_C2 = {sc_a['f_C1_plus_f_C2_N']:.2f} N, "
          f"sqrt(T2^2 - f_g^2) = {sc_a['f_h_eq6_N']:.2f} N ({100 * sc_a['rel_diff']:+.1f}%)")
    print(f"compile {run.compile_s:.1f} s, run {run.run_s:.2f} s; wrote {', '.join(files)}, "
          f"summary.json to {out}")
    return summary


def cmd_task2(args) -> int:
    from aerobull_jax.params import Params

    _check_task2_args(args)
    params = checked(Params)
    out = prepare_out(args.out)
    if args.l_star is None:
        l_star = _identify_l_star(args, params)
    else:
        _check_l_star(params, args.l_star)
        l_star = args.l_star
    run_task2(args, params, l_star, out)
    return 0


def _check_task2_args(args):
    _check_mu(args.mu)
    if args.mu == 0:
        raise UserError("--mu 0: Task 2 needs friction at the wall to hold the displaced CoM")
    if not 0 < args.force <= 10:
        raise UserError(f"--force must be in (0, 10] N (the arm servos' limit), got {args.force:g}")
    _check_sample_hz(args.sample_hz)


def _identify_l_star(args, params):
    """Task 1's self-displacement identifies l* (the seed's calibration step)."""
    from aerobull_jax import model
    from aerobull_jax.tasks import task1

    _progress("no --l-star: running Task 1's self-displacement to identify it...")
    run = task1.run(params, checked(model.Variant, mu=args.mu))
    l_star = run.metrics["l_end_zone2_m"]
    if not run.metrics["zone2_reached"] or run.metrics["flipped"]:
        raise UserError("Task 1 did not settle at alpha = 90 deg with these settings; give --l-star")
    _check_l_star(params, l_star)
    _progress(f"Task 1: the plate settled at l* = {l_star:.4f} m")
    return l_star


# ----------------------------------------------------------------------------- sweep
RANGE_OPTS = ("mu", "com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "y0", "z0")
MASS_RANGE_OPTS = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass")
_RANGE_UNITS = {"mu": "-", "com_offset_x": "m", "com_offset_y": "m", "plate_mass_error": "kg",
                "extra_mass": "kg", "y0": "m", "z0": "m"}


def _add_range_options(p, names, help_fmt):
    """One --name LO:HI option per sweep parameter in ``names``."""
    for k in names:
        p.add_argument("--" + k.replace("_", "-"), dest=k, type=_range, default=None, metavar="LO:HI",
                       help=help_fmt.format(k=k, unit=_RANGE_UNITS[k]))
GAIN_NAMES = ("k_alpha", "k_alpha_i", "K_x", "D_x")


def _range(text):
    """'lo:hi' -> (lo, hi); 'x' -> (x, x)."""
    parts = text.split(":")
    if len(parts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"a range is lo:hi or one value, got {text!r}")
    vals = tuple(_finite_float(x) for x in parts)
    return vals * 2 if len(vals) == 1 else vals


def _pairs(text, what):
    out = {}
    for item in filter(None, text.split(",")):
        if "=" not in item:
            raise UserError(f"{what}: expected name=value items, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip().replace("-", "_")] = v.strip()
    return out


def cmd_sweep(args) -> int:
    from aerobull_jax import plots, sweeps
    from aerobull_jax.params import Params

    ranges = {k: getattr(args, k) for k in RANGE_OPTS if getattr(args, k) is not None}
    for k, v in _pairs(args.gains or "", "--gains").items():
        if k not in GAIN_NAMES:
            raise UserError(f"--gains: unknown gain {k!r} (known: {', '.join(GAIN_NAMES)})")
        try:
            ranges[k] = _range(v)
        except argparse.ArgumentTypeError as e:
            raise UserError(f"--gains {k}: {e}") from None
    grid = {}
    for k, v in _pairs(args.grid or "", "--grid").items():
        try:
            grid[k] = int(v)
        except ValueError:
            raise UserError(f"--grid {k}: the number of points must be an integer, got {v!r}") from None
    if args.samples < 1:
        raise UserError(f"--samples must be >= 1, got {args.samples}")
    if args.chunk is not None and args.chunk < 1:
        raise UserError(f"--chunk must be >= 1, got {args.chunk}")
    spec = checked(sweeps.SweepSpec, ranges=ranges, samples=args.samples, grid=grid, seed=args.seed,
                   duration=args.duration)
    out = prepare_out(args.out)
    params = checked(Params)
    _progress(f"sweep: {spec.n} samples over {', '.join(ranges) or 'nothing (all defaults)'}; "
              f"building the batch...")
    sw = sweeps.Sweep(spec, params, chunk=args.chunk)
    n_chunks = -(-spec.n // sw.chunk)
    _progress(f"{n_chunks} chunk(s) of {sw.chunk} on {len(sw.devices)} {sw.devices[0].platform} "
              f"device(s); {sw.steps_per_env} physics steps each; compiling (about 15 s)...")
    bar = _progress_bar("chunks")
    try:
        res = sw.run(out, resume=args.resume, progress=bar)
    except KeyboardInterrupt:
        print(f"\nerror: interrupted; the finished chunks are kept in {os.path.join(out, 'chunks')}; "
              f"run the same command with --resume to go on", file=sys.stderr)
        return 130
    sweeps.write_table(os.path.join(out, "sweep.npz"), os.path.join(out, "sweep.csv"), res.table)
    files = ["sweep.npz", "sweep.csv"]
    files.append(os.path.basename(plots.sweep_lstar_vs_mu(out, res.table, params.l_ideal)))
    files.append(os.path.basename(plots.sweep_flip_map(out, res.table)))
    files.append(os.path.basename(plots.sweep_lstar_hist(out, res.table, params.l_ideal)))
    summary = _jsonable(dict(res.summary, ranges={k: list(v) for k, v in ranges.items()}, grid=grid,
                             files=files))
    write_summary(out, summary)
    q = summary["l_star_quantiles_m"]
    print(f"{summary['count']} samples: flip probability {summary['flip_probability']:.3f}, "
          f"slip probability {summary['slip_probability']:.3f}, "
          f"{summary['nonfinite_count']} non-finite")
    if q:
        print(f"l* quantiles [m]: 5% {q['q05']:.4f}, 25% {q['q25']:.4f}, 50% {q['q50']:.4f}, "
              f"75% {q['q75']:.4f}, 95% {q['q95']:.4f}")
    tput = summary["env_steps_per_s"]
    print(f"compile {summary['compile_s'] or 0:.1f} s, run {summary['run_s']:.1f} s"
          + (f", {tput:,.0f} env-steps/s" if tput else " (every chunk resumed from disk)"))
    print(f"wrote {', '.join(files)} and summary.json to {out}")
    return 0


# ----------------------------------------------------------------------------- tune
def _dist(text):
    """'uniform:lo:hi' or a single value -> (lo, hi)."""
    parts = text.split(":")
    if parts[0] == "uniform" and len(parts) == 3:
        lo, hi = (_finite_float(x) for x in parts[1:])
    elif len(parts) == 1:
        lo = hi = _finite_float(parts[0])
    else:
        raise argparse.ArgumentTypeError(f"a distribution is uniform:LO:HI or one value, got {text!r}")
    return lo, hi


def _gain_pair(text):
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected k_alpha,k_alpha_i, got {text!r}")
    k = tuple(_finite_float(x) for x in parts)
    if min(k) <= 0:
        raise argparse.ArgumentTypeError(f"gains must be > 0, got {text!r}")
    return k


def cmd_tune(args) -> int:
    if args.x64:  # before any array exists
        import jax

        jax.config.update("jax_enable_x64", True)
    import dataclasses

    import numpy as np

    from aerobull_jax import plots, sweeps, tuning
    from aerobull_jax.params import Params

    for name in ("samples", "eval_samples"):
        if getattr(args, name) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.steps < 0:
        raise UserError(f"--steps must be >= 0, got {args.steps}")
    _positive("--lr", args.lr)
    _positive("--clip", args.clip)
    _positive("--fd-h", args.fd_h)
    if args.duration is not None:
        _positive("--duration", args.duration)
    lo, hi = args.mu_dist
    _check_mu(lo)
    ranges = {"mu": (lo, hi)}
    for k in MASS_RANGE_OPTS:
        if getattr(args, k) is not None:
            ranges[k] = getattr(args, k)
    train = checked(sweeps.SweepSpec, ranges=ranges, samples=args.samples, seed=args.seed,
                    duration=args.duration)
    held_out = checked(sweeps.SweepSpec, ranges=ranges, samples=args.eval_samples,
                       seed=args.seed + 1_000_003, duration=args.duration)
    out = prepare_out(args.out)
    params = checked(Params, **({} if args.l_rate is None else {"l_rate": args.l_rate}))
    theta0 = tuning.theta_of(*args.init)
    _progress(f"tune ({args.mode}, {args.solver_grad} solver derivative): {args.samples} training "
              f"samples over {', '.join(ranges)}, "
              f"{args.steps} adam steps; compiling the objective and its gradient...")
    tuner = tuning.Tuner(train, params, mode=args.mode, solver_grad=args.solver_grad)
    t0 = time.perf_counter()
    _, grad0, _ = tuner.value_and_grad(theta0)  # compiles; the FD check reuses this gradient
    compile_s = time.perf_counter() - t0

    def show(step, loss, gains, gn, masked):
        print(f"step {step:3d}  loss {loss:.5f}  k_alpha {gains['k_alpha']:.4f}  "
              f"k_alpha_i {gains['k_alpha_i']:.4f}  |grad| {gn:.3g}"
              + (f"  masked {masked}" if masked else ""), flush=True)

    t0 = time.perf_counter()
    res = tuner.optimize(theta0, steps=args.steps, lr=args.lr, clip=args.clip, progress=show)
    tune_s = time.perf_counter() - t0
    theta1 = res["theta_best"]
    _progress("checking the gradient against central finite differences...")
    fd = tuner.fd_check(theta0, h=args.fd_h, grad=grad0)
    timing = tuning.time_gradient(tuner, theta0, repeats=2)
    initial, tuned = tuning.gains_of(theta0), tuning.gains_of(theta1)
    # held-out evaluation: the same distribution, samples not used in training
    _progress(f"evaluating on {args.eval_samples} held-out samples...")
    ev = tuning.evaluate(held_out, params, [initial, tuned])
    before, after = ev
    # Only the one-iteration physics differs from the sweeps' (the implicit step's is mjx.step's).
    change = tuning.physics_change(train, params, initial) if tuner.iterations == 1 else None
    fig_traces = tuning.before_after_traces(params, [initial, tuned], mus=(lo, 0.5 * (lo + hi), hi),
                                            duration=args.duration)
    files = [os.path.basename(plots.tune_loss(out, res["history"])),
             os.path.basename(plots.tune_before_after(out, fig_traces, initial, tuned))]
    med = lambda x: float(np.nanmedian(x)) if np.isfinite(x).any() else None  # noqa: E731
    summary = {
        "mode": args.mode, "solver_grad": args.solver_grad,
        "solver_iterations": int(tuner.sweep.base.mj_model.opt.iterations),
        "dtype": "float64" if args.x64 else "float32",
        "initial_gains": initial, "tuned_gains": tuned,
        "initial_loss": res["history"]["loss"][0], "final_loss": res["loss_best"],
        "loss_reduction": 1.0 - res["loss_best"] / res["history"]["loss"][0],
        "settle_time_before_s": med(before["settle_time_s"]),
        "settle_time_after_s": med(after["settle_time_s"]),
        "settled_before": int(np.isfinite(before["settle_time_s"]).sum()),
        "settled_after": int(np.isfinite(after["settle_time_s"]).sum()),
        "rise_time_before_s": med(before["rise_time_s"]),
        "rise_time_after_s": med(after["rise_time_s"]),
        "flip_count_eval": int(after["flipped"].sum()),
        "over_displacement_before_m": med(before["max_over_displacement_m"]),
        "over_displacement_after_m": med(after["max_over_displacement_m"]),
        "flip_count_eval_before": int(before["flipped"].sum()),
        "eval_samples": args.eval_samples,
        "grad_fd_rel_err": fd["rel_err"], "grad_fd": fd,
        "grad_eval_s": timing["grad_s"], "loss_eval_s": timing["loss_s"],
        "grad_over_forward": timing["ratio"], "compile_s": compile_s, "tune_s": tune_s,
        "rev_physics_change": change,
        "skipped_steps": res["skipped"], "masked_last": res["history"]["masked"][-1],
        "history": res["history"], "weights": dataclasses.asdict(tuner.weights),
        "l_rate_m_per_s": params.l_rate,
        "train": {"ranges": {k: list(v) for k, v in ranges.items()}, "samples": args.samples,
                  "seed": args.seed, "duration_s": tuner.sweep.n_trace * tuner.sweep.ticks
                  * params.control_dt},
        "files": files,
    }
    summary = _jsonable(summary)
    write_summary(out, summary)
    print(f"loss {summary['initial_loss']:.5f} -> {summary['final_loss']:.5f} "
          f"({100 * summary['loss_reduction']:.0f}% lower); gains k_alpha {initial['k_alpha']:.4f} -> "
          f"{tuned['k_alpha']:.4f}, k_alpha_i {initial['k_alpha_i']:.4f} -> {tuned['k_alpha_i']:.4f}")
    num = lambda x, scale=1.0: "-" if x is None else f"{scale * x:.2f}"  # noqa: E731
    print(f"held-out ({args.eval_samples} samples): median settle time "
          f"{num(summary['settle_time_before_s'])} s -> {num(summary['settle_time_after_s'])} s "
          f"(rise to 88 deg {num(summary['rise_time_before_s'])} s -> {num(summary['rise_time_after_s'])} s), "
          f"flips {summary['flip_count_eval_before']} -> {summary['flip_count_eval']}, median max d - L "
          f"{num(summary['over_displacement_before_m'], 1e3)} -> "
          f"{num(summary['over_displacement_after_m'], 1e3)} mm")
    print(f"gradient vs finite differences: relative error {fd['rel_err']:.2e}; one gradient "
          f"{timing['grad_s']:.2f} s = {timing['ratio']:.2f} x one forward rollout")
    print(f"wrote {', '.join(files)} and summary.json to {out}")
    return 0


# ----------------------------------------------------------------------------- reproduce
def cmd_reproduce(args) -> int:
    """Statics, Task 1 and Task 2, every figure, and figures/REPORT.md."""
    from aerobull_jax import report, statics
    from aerobull_jax.params import Params

    t_start = time.perf_counter()
    out = prepare_out(args.out)
    params = checked(Params)
    st = run_statics(out, params, statics.G0, statics.T2)
    # Task 1 and Task 2 with the defaults of their commands, as a user runs them
    defaults = {name: build_parser().parse_args([name]) for name in ("task1", "task2")}
    s1 = run_task1(defaults["task1"], params, prepare_out(os.path.join(out, "task1")))
    out2 = prepare_out(os.path.join(out, "task2"))
    l_star = s1["l_end_zone2_m"]  # where Task 1's plate settled
    _check_l_star(params, l_star)
    s2 = run_task2(defaults["task2"], params, l_star, out2)
    frame = os.path.join(out2, "task2_frame.png")
    if os.path.exists(frame):
        import shutil

        shutil.copy(frame, os.path.join(out, "task2_frame.png"))
    rows = report.rows(st, s1, s2)
    total_s = time.perf_counter() - t_start
    report.write(os.path.join(out, "REPORT.md"), rows, total_s)
    summary = _jsonable({"statics": st, "task1": s1, "task2": s2,
                         "report": [r._asdict() for r in rows],
                         "all_pass": all(r.passed for r in rows), "wall_s": total_s})
    write_summary(out, summary)
    print()
    print(report.table(rows))
    print(f"\n{sum(r.passed for r in rows)}/{len(rows)} checks pass; total {total_s:.0f} s; "
          f"wrote {os.path.join(out, 'REPORT.md')}")
    return 0 if summary["all_pass"] else 1


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="aerobull",
        description="AEROBULL differentiable simulator (JAX + MuJoCo MJX): "
                    "reproduce the seed paper's statics and tasks.")
    sub = parser.add_subparsers(dest="cmd", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser("statics", help="seed eqs. 1-3 and 5-6: figures and numbers",
                       description="Static wrench analysis of the seed: writes force_com.png "
                                   "(Fig. 3), force_arm.png (Fig. 9) and summary.json.")
    p.add_argument("--G0", type=_finite_float, default=30.0,
                   help="gravity force G0 in N (seed: 30)")
    p.add_argument("--T2", type=_finite_float, default=20.0, help="back thrust T2 in N (seed: 20)")
    p.add_argument("--out", default="figures", help="output folder (default: figures)")
    p.set_defaults(func=cmd_statics)

    p = sub.add_parser("task1", help="seed Task 1: push with the frame, self-displace the CoM",
                       description="Seed Task 1: approach the wall, push with the alignment frame, "
                                   "move the plate with the PI law of eq. 7 until alpha = 90 deg "
                                   "(Zones 1-2), then bring it home (Zone 3). Writes "
                                   "task1_alpha_l.png, task1_trace.npz and summary.json.")
    p.add_argument("--mu", type=_finite_float, default=0.5, help="tip/wall friction (seed: 0.5)")
    p.add_argument("--k-alpha", type=_finite_float, default=0.05,
                   help="proportional gain of eq. 7 in m/rad (default 0.05)")
    p.add_argument("--k-alpha-i", type=_finite_float, default=0.085,
                   help="integral gain of eq. 7 in m/(rad s) (default 0.085)")
    p.add_argument("--push-force", type=_finite_float, default=10.0,
                   help="push set by the impedance set-point inside the wall, in N (default 10)")
    p.add_argument("--duration", type=_finite_float, default=None,
                   help="simulated time in s (default: every phase, 26 s)")
    p.add_argument("--engine", choices=("mjx", "c"), default="mjx",
                   help="physics: MJX (jitted, default) or the MuJoCo C engine (oracle)")
    p.add_argument("--sample-hz", type=_finite_float, default=50.0,
                   help="trace sample rate in Hz (default 50; the controller runs at 100)")
    p.add_argument("--video", action="store_true", help="also write task1.gif (needs offscreen GL)")
    p.add_argument("--out", default="figures/task1", help="output folder (default: figures/task1)")
    p.set_defaults(func=cmd_task1)

    p = sub.add_parser("task2", help="seed Task 2: the arm pushes, displaced vs non-displaced CoM",
                       description="Seed Task 2: contact with the alignment frame, move the plate to l*, "
                                   "and push the wall with the arm. Scenario (a): plate at l*, 0.05 m "
                                   "beams; (b): plate at 0, 0.2 m beams; both in one vmapped rollout. "
                                   "Writes task2_joint_torques.png, task2_trace.npz, task2_frame.png "
                                   "and summary.json.")
    p.add_argument("--force", type=_finite_float, default=5.0, help="normal force of the arm in N (seed: 5)")
    p.add_argument("--l-star", type=_finite_float, default=None,
                   help="plate position of scenario (a) in m (default: identify it with Task 1)")
    p.add_argument("--mu", type=_finite_float, default=0.5, help="wall friction (seed: 0.5)")
    p.add_argument("--sample-hz", type=_finite_float, default=50.0, help="trace sample rate in Hz")
    p.add_argument("--video", action="store_true", help="also write task2_a.gif and task2_b.gif")
    p.add_argument("--out", default="figures/task2", help="output folder (default: figures/task2)")
    p.set_defaults(func=cmd_task2)

    p = sub.add_parser("sweep", help="Monte Carlo or grid sweep of Task 1 over friction, mass and gains",
                       description="Run Task 1's self-displacement for many samples, vmapped and chunked, "
                                   "and report l*, alpha, settle time, over-displacement and the health "
                                   "flags of each. Ranges are lo:hi (uniform) or one value. Writes "
                                   "sweep.npz, sweep.csv, three figures and summary.json.")
    _add_range_options(p, RANGE_OPTS, "range of {k} in {unit}")
    p.add_argument("--gains", default=None, metavar="NAME=LO:HI,...",
                   help="gain ranges: k_alpha, k_alpha_i (eq. 7), K_x, D_x (impedance along x)")
    p.add_argument("--samples", type=int, default=64, help="number of random samples (default 64)")
    p.add_argument("--grid", default=None, metavar="NAME=N,...",
                   help="sample these ranges on a grid of N points each instead (with --samples "
                        "random draws of the other ranges at each grid point)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--chunk", type=int, default=None,
                   help="samples per vmapped chunk (default: 64 per CPU device, 65536 per GPU)")
    p.add_argument("--duration", type=_finite_float, default=None,
                   help="simulated time per sample in s (default: up to the end of Zone 2, 19 s)")
    p.add_argument("--resume", action="store_true", help="keep the chunks already in OUT/chunks")
    p.add_argument("--out", default="figures/sweep", help="output folder (default: figures/sweep)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("tune", help="tune k_alpha, k_alpha_i by gradient descent (optax), robust over friction",
                       description="Gradient-based tuning of the self-displacement gains of eq. 7 with "
                                   "adam: the objective (aerobull_jax/tuning.py) scores Zones 1-2 of Task 1, "
                                   "averaged over a batch of friction and mass-asymmetry samples. Writes "
                                   "tune_loss.png, tune_before_after.png and summary.json.")
    p.add_argument("--mu-dist", type=_dist, default=(0.2, 0.8), metavar="uniform:LO:HI",
                   help="training distribution of the wall friction (default uniform:0.2:0.8)")
    _add_range_options(p, MASS_RANGE_OPTS, "uniform range of {k} in {unit} (default: none)")
    p.add_argument("--samples", type=int, default=16, help="training samples (default 16)")
    p.add_argument("--eval-samples", type=int, default=64, help="held-out samples (default 64)")
    p.add_argument("--steps", type=int, default=50, help="adam steps (default 50)")
    p.add_argument("--lr", type=_finite_float, default=0.05, help="adam step size in log-gain (default 0.05)")
    p.add_argument("--clip", type=_finite_float, default=1.0, help="gradient clipping norm (default 1)")
    p.add_argument("--mode", choices=("fwd", "rev"), default="fwd",
                   help="forward-mode (default) or reverse-mode gradients")
    p.add_argument("--solver-grad", choices=("implicit", "unrolled"), default="implicit",
                   help="derivative of the contact solver: from its optimality condition, full "
                        "iterations, in either mode (default); or through its iterations, where "
                        "reverse mode then runs 1 solver iteration")
    p.add_argument("--init", type=_gain_pair, default=(0.05, 0.085), metavar="K_ALPHA,K_ALPHA_I",
                   help="initial gains (default 0.05,0.085)")
    p.add_argument("--seed", type=int, default=0, help="training-sample seed (default 0)")
    p.add_argument("--duration", type=_finite_float, default=None,
                   help="simulated time per sample in s (default: to the end of Zone 2, 19 s)")
    p.add_argument("--fd-h", type=_finite_float, default=1e-2,
                   help="finite-difference step in log-gain (default 0.01)")
    p.add_argument("--l-rate", type=_finite_float, default=None,
                   help="plate speed limit in m/s (default 0.04; it sets the fastest possible settle)")
    p.add_argument("--x64", action="store_true", help="run in float64 (slower; for gradient checks)")
    p.add_argument("--out", default="figures/tune", help="output folder (default: figures/tune)")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("reproduce", help="the main job: statics, Task 1, Task 2 and REPORT.md",
                       description="Reproduce the seed: the statics figures, Task 1, Task 2 at Task 1's "
                                   "l*, the rendered still, and REPORT.md: each seed number, the measured "
                                   "value, the tolerance and pass/fail. Exits 1 if a check fails.")
    p.add_argument("--out", default="figures", help="output folder (default: figures)")
    p.set_defaults(func=cmd_reproduce)
    return parser


def _join_negative_values(argv):
    """'--com-offset-x -0.01:0.01' -> '--com-offset-x=-0.01:0.01': argparse would take the
    value for an option."""
    opts = {"--" + k.replace("_", "-") for k in RANGE_OPTS} | {"--mu-dist", "--init"}
    out, i = [], 0
    while i < len(argv):
        if argv[i] in opts and i + 1 < len(argv) and argv[i + 1].startswith("-") \
                and argv[i + 1][1:2] in "0123456789.":
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv=None) -> int:
    from aerobull_jax import devices, render

    render.choose_backend()  # before anything imports mujoco
    devices.expose_cpu_cores()  # before JAX starts: a CPU sweep shards over every core
    parser = build_parser()
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
