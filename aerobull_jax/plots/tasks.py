"""The tasks' figures: Task 1's alpha and l (Fig. 9), Task 2's joint torques (Fig. 10b), the probe."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.plots._common import _save, plt


_ZONE_COLORS = {"zone1": "#fde9c9", "zone2": "#d6ecd2", "zone3": "#d9e4f5"}
_ZONE_LABELS = {"zone1": "Zone 1", "zone2": "Zone 2", "zone3": "Zone 3"}


def _shade_zones(ax, t, zones):
    for name, mask in zones.items():
        if not np.any(mask):
            continue
        idx = np.flatnonzero(mask)
        ax.axvspan(t[idx[0]], t[idx[-1]], color=_ZONE_COLORS[name], zorder=0,
                   label=_ZONE_LABELS[name])


def task1_alpha_l(out_dir, trace, zones, metrics, title=None):
    """Seed Fig. 9: alpha (deg, left) and l (m, right) against time, Zones 1-3 shaded."""
    t = np.asarray(trace["t"])
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    _shade_zones(ax, t, zones)
    ax.plot(t, np.degrees(np.asarray(trace["alpha"])), color="tab:blue", label=r"$\alpha$")
    ax.axhline(90.0, color="tab:blue", ls=":", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"tilt angle $\alpha$ [deg]", color="tab:blue")
    ax.set_ylim(-10, 100)
    ax2 = ax.twinx()
    ax2.plot(t, np.asarray(trace["l"]), color="tab:red", label="$l$")
    l_star = metrics.get("l_star_m")
    if l_star is not None and np.isfinite(l_star):
        ax2.axhline(l_star, color="tab:red", ls="--", lw=0.8, label=f"$l^*$ = {l_star:.3f} m")
    ax2.set_ylabel("plate position $l$ [m]", color="tab:red")
    ax2.set_ylim(-0.01, 0.35)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8, ncol=2)
    ax.set_title(title or "Task 1: CoM self-displacement")
    ax.grid(alpha=0.3)
    return _save(fig, os.path.join(out_dir, "task1_alpha_l.png"))


def task2_joint_torques(out_dir, traces, push_phase, metrics):
    """Seed Fig. 10b: |tau_1| and |tau_2| of both scenarios while the arm pushes."""
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    styles = {"a": ("tab:green", "(a) displaced CoM, $L_1=L_2$ = 0.05 m"),
              "b": ("tab:purple", "(b) non-displaced CoM, $L_1=L_2$ = 0.2 m")}
    for k, tr in traces.items():
        t = np.asarray(tr["t"])
        push = np.asarray(tr["phase"]) >= push_phase - 1  # from the arm's unfolding on
        t0 = t[np.asarray(tr["phase"]) == push_phase][0] if np.any(np.asarray(tr["phase"]) == push_phase) else t[0]
        tau = np.abs(np.asarray(tr["tau_arm"]))
        color, label = styles[k]
        ax.plot(t[push] - t0, tau[push, 0], color=color, label=label + r", $\tau_1$")
        ax.plot(t[push] - t0, tau[push, 1], color=color, ls="--", label=r"$\tau_2$")
    ax.axvline(0.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("time from the start of the push [s]")
    ax.set_ylabel("joint torque magnitude [N m]")
    ax.set_title(r"Task 2: the arm pushes 5 N ($\tau$ peak: "
                 f"(a) {metrics['a']['tau_peak_Nm']:.3f}, (b) {metrics['b']['tau_peak_Nm']:.3f} N m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    return _save(fig, os.path.join(out_dir, "task2_joint_torques.png"))


def probe_trace(out_dir, trace):
    """The probe: altitude, plate, pitch and roll, and the front/back thrust difference."""
    t = trace["t"]
    th = trace["thrust"]
    fig, ax = plt.subplots(4, 1, figsize=(6.0, 6.4), sharex=True)
    ax[0].plot(t, trace["meas_p"][:, 2], lw=0.6, color="0.6", label="measured")
    ax[0].plot(t, trace["p"][:, 2], label="true")
    ax[0].set_ylabel("z [m]")
    ax[0].legend(fontsize=8)
    ax[1].plot(t, trace["l"], label="l")
    ax[1].plot(t, trace["l_ref"], ls="--", label="command")
    ax[1].set_ylabel("plate l [m]")
    ax[1].legend(fontsize=8)
    ax[2].plot(t, np.degrees(trace["meas_rpy"][:, 1]), lw=0.6, color="0.6")
    ax[2].plot(t, np.degrees(trace["rpy"][:, 1]), label="pitch")
    ax[2].plot(t, np.degrees(trace["rpy"][:, 0]), label="roll")
    ax[2].set_ylabel("angle [deg]")
    ax[2].legend(fontsize=8)
    front, back = th[:, [0, 1, 5, 6]].sum(axis=1), th[:, [2, 3, 4, 7]].sum(axis=1)
    ax[3].plot(t, front - back, label="front - back")
    ax[3].plot(t, th.sum(axis=1) - th.sum(axis=1).mean(), label="total - mean")
    ax[3].set_ylabel("thrust cmd [N]")
    ax[3].set_xlabel("t [s]")
    ax[3].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].set_title("probe: free flight, plate out and home")
    return _save(fig, os.path.join(out_dir, "probe.png"))


def energy_posture(out_dir, traces, act_rotor, s):
    """The energy posture against the plate at home, same push: the rotors' power (W, top) and
    the friction the wall carries along +z (N, bottom) against time."""
    from aerobull_jax import energy

    fig, (a, b) = plt.subplots(2, 1, figsize=(7.5, 5.0), sharex=True)
    o = s["optimum"]
    posture = "energy posture" + ("" if o is None else f" (l = {o['l_m']:.3f} m, lean {o['friction_load_N']:.1f} N)")
    for name, color, label in (("energy", "tab:green", posture),
                               ("l0", "tab:gray", "plate at home (l = 0, no lean)")):
        tr = traces[name]
        t = np.asarray(tr["t"])
        thrust = np.asarray(tr["act_force"])[:, list(act_rotor)]
        a.plot(t, np.asarray(energy.rotor_power(energy.PowerModel(), thrust)).sum(axis=1), color=color, label=label)
        b.plot(t, np.asarray(tr["f_t"])[:, 1], color=color, label=label)
    if o is not None:
        a.axhline(o["power_W"], color="tab:green", ls=":", label="statics optimum")
    a.axvspan(*s["power_window_s"], color="#eeeeee", zorder=0, label="averaged")
    a.set_ylabel("rotor power [W]")
    a.grid(alpha=0.3)
    a.legend(fontsize=7)
    if o is not None:
        b.axhline(o["friction_load_N"], color="tab:green", ls=":", label="lean asked")
    b.axhline(s["mu"] * s["push_N"], color="tab:red", ls="--", lw=0.8, label="the wall's mu x push")
    if s.get("probe_end_s") is not None:
        for x in (a, b):
            x.axvline(s["probe_end_s"], color="tab:purple", lw=0.8, label="probe ends" if x is b else None)
    b.set_xlabel("t [s]")
    b.set_ylabel("tip friction along +z [N]")
    b.grid(alpha=0.3)
    b.legend(fontsize=7)
    if s["mu_assumed"] is not None:
        known = f"assumed {s['mu_assumed']:g}"
    elif s.get("mu_estimate") is None:
        known = "the probe did not finish"
    else:
        known = f"probed {s['mu_estimate']:.3f} (lower {s['mu_lower']:.3f})"
    a.set_title(f"{s['push_N']:g} N push, wall mu {s['mu']:g}, {known}: "
                f"{s['power_W']:.0f} W against {s['power_l0_W']:.0f} W at l = 0", fontsize=9)
    return _save(fig, os.path.join(out_dir, "energy_posture.png"))
