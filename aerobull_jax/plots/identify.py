"""The identification's figure: the measured channels and the re-run at the estimate."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.plots._common import _save, caption, plt


def identify_fit(out_dir, ident):
    """The measured channels and the closed loop re-run at the estimate, overlaid."""
    from aerobull_jax import identify as idm

    names = idm.CHANNEL_NAMES
    t, meas, fit = ident.t, ident.meas, ident.fitted
    col = {n: i for i, n in enumerate(names)}
    th = slice(col["thrust[0]"], col["thrust[0]"] + 8)
    front, back = [col[f"thrust[{i}]"] for i in (0, 1, 5, 6)], [col[f"thrust[{i}]"] for i in (2, 3, 4, 7)]
    panels = [("z [m]", meas[:, col["meas_p[2]"]], fit[:, col["meas_p[2]"]]),
              ("pitch [deg]", np.degrees(meas[:, col["meas_rpy[1]"]]), np.degrees(fit[:, col["meas_rpy[1]"]])),
              ("roll [deg]", np.degrees(meas[:, col["meas_rpy[0]"]]), np.degrees(fit[:, col["meas_rpy[0]"]])),
              ("front - back thrust [N]", meas[:, front].sum(1) - meas[:, back].sum(1),
               fit[:, front].sum(1) - fit[:, back].sum(1)),
              ("total thrust [N]", meas[:, th].sum(1), fit[:, th].sum(1))]
    fig, ax = plt.subplots(len(panels), 1, figsize=(6.0, 7.6), sharex=True)
    for a, (label, m, f) in zip(ax, panels):
        a.plot(t, m, lw=0.7, color="0.55", label="measured")
        a.plot(t, f, lw=1.2, color="C3", label="re-run at the estimate")
        a.set_ylabel(label, fontsize=8)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[-1].set_xlabel("t [s]")
    ax[0].set_title("identify: the measured log and the closed loop re-run at the estimate", fontsize=9)
    # the estimates in a caption under the panels: a title that long is cut at both ends
    caption(fig, "estimates (SI units): " + ", ".join(f"{k} {v:.4g}" for k, v in ident.estimates.items()
                                                      if v is not None), width=100)
    return _save(fig, os.path.join(out_dir, "identify_fit.png"))
