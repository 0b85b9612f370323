"""Figures. Matplotlib with the Agg backend, so it works with no display."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from aerobull_jax import statics  # noqa: E402


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def force_com(out_dir, G0=statics.G0, T2=statics.T2):
    """Seed Fig. 3: f_c, T1 and f_g against r_l in [0, 1] (eqs. 1-3)."""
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
    """Seed Fig. 9: f_h against f_C1 for two l_C (eq. 6)."""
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
