"""The seed's statics figures: Fig. 3 (eqs. (1)-(3)) and Fig. 8 (eq. (7)), by formula and by simulation."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax import statics
from aerobull_jax.plots._common import _save, plt


def force_com(out_dir, G0=statics.G0, T2=statics.T2):
    """Seed Fig. 3: f_c, T1 and f_g against r_l in [0, 1] (eqs. (1)-(3))."""
    r = np.linspace(0.0, 1.0, 401)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.plot(r, np.asarray(statics.f_c(r, G0, T2)), label=r"$f_c = f_h$")
    ax.plot(r, np.asarray(statics.T1(r, G0)), label=r"$T_1$")
    ax.plot(r, np.asarray(statics.f_g(r, G0)), label=r"$f_g$")
    ax.axvline(0.5, color="0.6", ls=":", lw=1)
    ax.axvline(statics.r_l_where_fc_zero(G0, T2), color="0.6", ls="--", lw=1)
    ax.set_xlabel(r"$r_l = l_1/(l_1+l_2)$ [-]")
    ax.set_ylabel("force [N]")
    ax.set_title(f"$G_0$ = {G0:g} N, $T_2$ = {T2:g} N")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, os.path.join(out_dir, "force_com.png"))


def force_arm(out_dir, T2=statics.T2, l_Cs=(0.1, 0.15)):
    """Seed Fig. 8: f_h against f_C1 for two l_C (eq. (7))."""
    f = np.linspace(0.0, 20.0, 401)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for l_C in l_Cs:
        fh = np.asarray(statics.f_h_arm(f, l_C, T2))
        ax.plot(f, fh, label=f"$l_C$ = {l_C:g} m")
    ax.plot(f, f, color="0.5", ls="--", lw=1, label=r"$f_h = f_{C1}$ ($f_{C2}$ = 0)")
    ax.set_xlabel(r"$f_{C1}$ [N]")
    ax.set_ylabel(r"$f_h = f_{C1} + f_{C2}$ [N]")
    ax.set_title(f"$T_2$ = {T2:g} N, $l_1+l_2$ = {statics.L12:g} m")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, os.path.join(out_dir, "force_arm.png"))


def force_arm_sim(out_dir, rows, T2, l12):
    """Seed Fig. 8 by simulation: the measured f_h = f_C1 + f_C2 against the measured f_C1,
    over eq. (7)'s curves for the model's l1 + l2 and the cap T2.

    ``rows`` are ``fig8.statics_study`` cases of kind "fig8"; a case that did
    not hold (flipped) is marked at its f_C1 set-point on the axis.
    """
    fig, ax = plt.subplots(figsize=(6.2, 4.0))
    f = np.linspace(0.0, 9.0, 200)
    colors = {}
    for l_C in sorted({r["l_C_m"] for r in rows}):
        line, = ax.plot(f, np.asarray(statics.f_h_arm(f, l_C, T2, l12)), lw=1.2,
                        label=f"eq. (7), $l_C$ = {l_C:g} m")
        colors[l_C] = line.get_color()
    y_min = float(np.min(statics.f_h_arm(9.0, max(colors), T2, l12))) - 0.6
    held_label = False
    for r in rows:
        c = colors[r["l_C_m"]]
        e = r.get("eq67")
        if e is not None:
            ax.plot(e["f_C1_N"], e["f_h_measured_N"], "o", color=c, ms=5, mfc="none",
                    label=None if held_label else "simulated (MJX)")
            held_label = True
        else:
            ax.plot(r["f_C1_set_N"], y_min + 0.15, "x", color=c, ms=7)
    ax.plot([], [], "kx", label="did not hold (flipped)")
    ax.set_ylim(y_min, T2 + 0.3)
    ax.set_xlabel(r"$f_{C1}$ [N] (measured)")
    ax.set_ylabel(r"$f_h = f_{C1} + f_{C2}$ [N]")
    ax.set_title(f"$T_2$ = {T2:g} N (capped), $l_1+l_2$ = 2L = {l12:g} m, no vertical friction")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower center")
    return _save(fig, os.path.join(out_dir, "force_arm_sim.png"))
