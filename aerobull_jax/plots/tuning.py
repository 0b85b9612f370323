"""The gradient tuning's figures: the objective and gains per step, the runs before and after."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.plots._common import _save, plt


def tune_loss(out_dir, history):
    """Objective and gains against the adam step."""
    steps = np.arange(len(history["loss"]))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    a1.plot(steps, history["loss"], color="tab:blue")
    a1.set_yscale("log")
    a1.set_xlabel("step")
    a1.set_ylabel("objective J [-]")
    a1.grid(alpha=0.3, which="both")
    a2.plot(steps, history["k_alpha"], label=r"$k_\alpha$ [m/rad]")
    a2.plot(steps, history["k_alpha_i"], label=r"$k_{\alpha,i}$ [m/(rad s)]")
    a2.set_xlabel("step")
    a2.set_ylabel("gain")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    return _save(fig, os.path.join(out_dir, "tune_loss.png"))


def tune_before_after(out_dir, traces, initial, tuned):
    """alpha and l against time at the initial and the tuned gains, one column per mu.

    ``traces`` maps mu -> (trace at the initial gains, trace at the tuned gains).
    """
    mus = sorted(traces)
    fig, axes = plt.subplots(2, len(mus), figsize=(3.6 * len(mus), 5.2), sharex=True, squeeze=False)
    label = lambda g: rf"$k_\alpha$={g['k_alpha']:.3f}, $k_{{\alpha,i}}$={g['k_alpha_i']:.3f}"  # noqa: E731
    for j, mu in enumerate(mus):
        for tr, g, style in zip(traces[mu], (initial, tuned), ("--", "-")):
            name = "initial" if g is initial else "tuned"
            axes[0, j].plot(tr["t"], np.degrees(tr["alpha"]), style, label=f"{name}: {label(g)}")
            axes[1, j].plot(tr["t"], tr["l"], style)
        axes[0, j].axhline(90, color="0.5", lw=0.8, ls=":")
        axes[0, j].set_title(rf"$\mu$ = {mu:.2f}")
        axes[1, j].set_xlabel("t [s]")
        for a in axes[:, j]:
            a.grid(alpha=0.3)
    axes[0, 0].set_ylabel(r"$\alpha$ [deg]")
    axes[1, 0].set_ylabel("l [m]")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    return _save(fig, os.path.join(out_dir, "tune_before_after.png"))
