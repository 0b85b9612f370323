"""``aerobull tune``: gradient tuning of eq. (5)'s gains over a training distribution."""

from __future__ import annotations

import dataclasses
import os
import time

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params

MODES = ("fwd", "rev")
SOLVER_GRADS = ("implicit", "unrolled")


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """Everything ``run`` takes besides the output folder (the CLI's options)."""

    ranges: dict = dataclasses.field(default_factory=lambda: {"mu": (0.2, 0.8)})  # training ranges
    samples: int = 16  # training samples
    eval_samples: int = 64  # held-out samples
    steps: int = 50  # adam steps
    lr: float = 0.05  # adam step size in log-gain
    clip: float = 1.0  # gradient clipping norm
    mode: str = "fwd"  # forward- or reverse-mode gradients
    solver_grad: str = "implicit"  # contact-solver derivative
    init: tuple = (0.05, 0.085)  # (k_alpha m/rad, k_alpha_i m/(rad s))
    seed: int = 0
    duration: float | None = None  # s per sample (default: to the end of Zone 2)
    fd_h: float = 1e-2  # finite-difference step in log-gain
    l_rate: float | None = None  # m/s, plate speed limit (default Params.l_rate)
    x64: bool = False  # the dtype actually used is the process's (jax_enable_x64)
    ideal: bool = False  # the idealized vehicle (Params.ideal(), exact sensing, a load cell)
    timing_repeats: int = 2  # (objective, gradient) pairs timed for grad_eval_s (each costs one of both)

    def check(self):
        checks.samples(self.samples)
        checks.samples(self.eval_samples, "--eval-samples")
        checks.count("--steps", self.steps, lo=0)
        checks.count("timing_repeats", self.timing_repeats, lo=1)
        if self.steps > 100000:
            raise ValueError(f"--steps must be at most 100000 (each is a gradient of the whole batch), got {self.steps}")
        checks.positive("--lr", self.lr)
        checks.positive("--clip", self.clip)
        checks.positive("--fd-h", self.fd_h)
        checks.seed(self.seed)
        checks.scored_duration(self.duration)
        if self.mode not in MODES:
            raise ValueError(f"--mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.solver_grad not in SOLVER_GRADS:
            raise ValueError(f"--solver-grad must be one of {', '.join(SOLVER_GRADS)}, got {self.solver_grad!r}")
        if len(self.init) != 2 or min(self.init) <= 0:
            raise ValueError(f"--init gains must be two numbers > 0, got {self.init}")
        if self.l_rate is not None:
            checks.positive("--l-rate", self.l_rate)
        for x in self.ranges.get("mu", ()):
            checks.mu(x, "--mu-dist")
        if "mu" in self.ranges and min(self.ranges["mu"]) <= 0:
            raise ValueError("--mu-dist must stay above 0: a frictionless sample has another contact model")
        from aerobull_jax import sweeps

        sweeps.SweepSpec(ranges=dict(self.ranges), samples=self.samples, seed=self.seed, duration=self.duration)
        if self.ideal and "motor_tau" in self.ranges:
            raise ValueError("--motor-tau cannot be trained on the ideal vehicle (its rotors have no lag)")
        from aerobull_jax import implicit, model

        implicit.check_solver_grad(model.build_spec(self.params()).compile(), self.solver_grad)

    def params(self) -> Params:
        return Params() if self.l_rate is None else Params(l_rate=self.l_rate)


def run(out: str = "figures/tune", cfg: TuneConfig = TuneConfig(), progress=None, tuner=None) -> dict:
    """Tune (k_alpha, k_alpha_i) with adam and write tune_loss.png, tune_before_after.png and
    summary.json to ``out``.

    ``progress(step, loss, gains, grad_norm, n_failed)`` is called after every
    adam step. The summary holds the gains and the objective before and after,
    the held-out metrics (settle and rise times, over-displacement, flips), the
    gradient's check against central finite differences, its cost against one
    forward rollout, and the implicit derivative's validity counts.

    ``tuner``, if given, is a ``tuning.Tuner`` already compiled for the same shapes (as
    many training samples, as long, the same varied model fields, mode, solver derivative,
    Params and vehicle): its programs run this config's samples (``Tuner.on``), with no compile.
    """
    import numpy as np

    from aerobull_jax import plots, sweeps, tuning

    cfg.check()
    params = cfg.params()
    train = sweeps.SweepSpec(ranges=dict(cfg.ranges), samples=cfg.samples, seed=cfg.seed, duration=cfg.duration)
    held_out = sweeps.SweepSpec(ranges=dict(cfg.ranges), samples=cfg.eval_samples,
                                seed=cfg.seed + 1_000_003, duration=cfg.duration)
    if tuner is not None and ((tuner.mode, tuner.solver_grad, tuner.params, tuner.ideal)
                              != (cfg.mode, cfg.solver_grad, params, cfg.ideal)):
        raise ValueError("the tuner was built for another mode, solver derivative, Params or vehicle")
    common.prepare_out(out)
    theta0 = tuning.theta_of(*cfg.init)
    common.log(f"tune ({cfg.mode}, {cfg.solver_grad} solver derivative): {cfg.samples} training samples "
               f"over {', '.join(cfg.ranges)}, {cfg.steps} adam steps; compiling the objective and "
               f"its gradient...")
    if tuner is None:
        tuner = tuning.Tuner(train, params, mode=cfg.mode, solver_grad=cfg.solver_grad, ideal=cfg.ideal)
    else:
        tuner = tuner.on(train)
    t0 = time.perf_counter()
    first = tuner.value_and_grad(theta0)  # compiles; the first adam step and the FD check reuse it
    grad0 = first[1]
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = tuner.optimize(theta0, steps=cfg.steps, lr=cfg.lr, clip=cfg.clip, progress=progress, first=first)
    tune_s = time.perf_counter() - t0
    theta1 = res["theta_best"]
    common.log("checking the gradient against central finite differences...")
    fd = tuner.fd_check(theta0, h=cfg.fd_h, grad=grad0)
    timing = tuning.time_gradient(tuner, theta0, repeats=cfg.timing_repeats, warm=False)  # both ran already
    initial, tuned = tuning.gains_of(theta0), tuning.gains_of(theta1)
    common.log(f"evaluating on {cfg.eval_samples} held-out samples...")
    # the held-out samples and the figure's runs reuse the objective's compiled program
    (before, _), (after, _) = (tuner.run_spec(held_out, g) for g in (initial, tuned))
    # Only the one-iteration physics differs from the sweeps' (the implicit step's is mjx.step's).
    change = tuning.physics_change(train, params, initial, ideal=cfg.ideal) if tuner.iterations == 1 else None
    lo, hi = cfg.ranges.get("mu", (0.5, 0.5))
    mus = (lo, 0.5 * (lo + hi), hi)
    figure = sweeps.SweepSpec(table={"mu": list(mus)}, duration=cfg.duration)
    traces = [tuner.run_spec(figure, g)[1] for g in (initial, tuned)]
    fig_traces = {mu: tuple({k: v[j] for k, v in tr.items()} for tr in traces) for j, mu in enumerate(mus)}
    files = [os.path.basename(plots.tune_loss(out, res["history"])),
             os.path.basename(plots.tune_before_after(out, fig_traces, initial, tuned))]
    med = lambda x: float(np.nanmedian(x)) if np.isfinite(x).any() else None  # noqa: E731
    summary = {
        "mode": cfg.mode, "solver_grad": cfg.solver_grad, "ideal": cfg.ideal,
        "solver_iterations": int(tuner.sweep.base.mj_model.opt.iterations),
        "dtype": str(tuner.args[2].qpos.dtype),
        "initial_gains": initial, "tuned_gains": tuned,
        "initial_loss": res["history"]["loss"][0], "final_loss": res["loss_best"],
        "loss_reduction": 1.0 - res["loss_best"] / res["history"]["loss"][0],
        "failure_penalty": tuner.penalty,
        "settle_time_before_s": med(before["settle_time_s"]),
        "settle_time_after_s": med(after["settle_time_s"]),
        "settled_before": int(np.isfinite(before["settle_time_s"]).sum()),
        "settled_after": int(np.isfinite(after["settle_time_s"]).sum()),
        "rise_time_before_s": med(before["rise_time_s"]),
        "rise_time_after_s": med(after["rise_time_s"]),
        "flip_count_eval_before": int(before["flipped"].sum()),
        "flip_count_eval": int(after["flipped"].sum()),
        "slide_mm_before": med(before["slide_mm"]), "slide_mm_after": med(after["slide_mm"]),
        "over_displacement_before_m": med(before["max_over_displacement_m"]),
        "over_displacement_after_m": med(after["max_over_displacement_m"]),
        "eval_samples": cfg.eval_samples,
        "grad_fd_rel_err": fd["rel_err"], "grad_fd": fd,
        "grad_eval_s": timing["grad_s"], "loss_eval_s": timing["loss_s"],
        "grad_over_forward": timing["ratio"], "compile_s": compile_s, "tune_s": tune_s,
        "rev_physics_change": change,
        "skipped_steps": res["skipped"], "failed_last": res["history"]["failed"][-1],
        "implicit_validity": res.get("validity"),
        "history": res["history"], "weights": dataclasses.asdict(tuner.weights),
        "l_rate_m_per_s": params.l_rate,
        "train": {"ranges": {k: list(v) for k, v in cfg.ranges.items()}, "samples": cfg.samples,
                  "seed": cfg.seed, "duration_s": tuner.sweep.n_trace * tuner.sweep.ticks * params.control_dt},
        "files": files,
    }
    summary = common.jsonable(summary)
    common.write_summary(out, summary)
    return summary
