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

    ``rows`` are ``task2.statics_study`` cases of kind "fig8"; a case that did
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


def _binned(x, y, bins):
    edges = np.linspace(np.nanmin(x), np.nanmax(x), bins + 1)
    mid, med, lo, hi = [], [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (x >= a) & (x <= b) & np.isfinite(y)
        if m.sum() >= 3:
            mid.append(0.5 * (a + b))
            q = np.quantile(y[m], [0.25, 0.5, 0.75])
            lo.append(q[0]), med.append(q[1]), hi.append(q[2])
    return np.array(mid), np.array(med), np.array(lo), np.array(hi)


def sweep_lstar_vs_mu(out_dir, table, l_ideal):
    """l* of every sample against friction, with the binned median and quartiles."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    x, y = np.asarray(table["mu"]), np.asarray(table["l_star_m"])
    bad = np.asarray(table["flipped"]) | np.asarray(table["nonfinite"])
    ax.scatter(x[~bad], y[~bad], s=6, alpha=0.5, label="samples")
    if bad.any():
        ax.scatter(x[bad], np.where(np.isfinite(y[bad]), y[bad], np.nanmax(y) if np.isfinite(y).any() else 0),
                   s=14, marker="x", color="tab:red", label="flipped / NaN")
    if len(x) >= 12 and np.ptp(x) > 0:
        mid, med, lo, hi = _binned(x[~bad], y[~bad], 10)
        if len(mid):
            ax.fill_between(mid, lo, hi, alpha=0.25, color="tab:orange", label="quartiles")
            ax.plot(mid, med, color="tab:orange", label="median")
    ax.axhline(l_ideal, color="0.4", ls="--", lw=0.8, label=r"$mL/m_S$ (no friction)")
    ax.set_xlabel(r"wall friction $\mu$ [-]")
    ax.set_ylabel(r"$l^*$ (mean $l$ in Zone 2) [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, os.path.join(out_dir, "sweep_lstar_vs_mu.png"))


def sweep_flip_map(out_dir, table, bins=(8, 6)):
    """Flip probability over friction x CoM offset (x_B)."""
    x, y = np.asarray(table["mu"]), np.asarray(table["com_offset_x"])
    f = np.asarray(table["flipped"]).astype(float)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    xe = np.linspace(x.min(), x.max() + 1e-12, bins[0] + 1)
    ye = np.linspace(y.min(), y.max() + 1e-12, bins[1] + 1)
    cnt, _, _ = np.histogram2d(x, y, [xe, ye])
    flips, _, _ = np.histogram2d(x, y, [xe, ye], weights=f)
    with np.errstate(invalid="ignore"):
        prob = np.where(cnt > 0, flips / np.maximum(cnt, 1), np.nan)
    im = ax.pcolormesh(xe, ye * 100, prob.T, vmin=0, vmax=1, cmap="magma_r", shading="flat")
    fig.colorbar(im, ax=ax, label="flip probability")
    ax.set_xlabel(r"wall friction $\mu$ [-]")
    ax.set_ylabel("base CoM offset along $x_B$ [cm]")
    ax.set_title(f"{int(f.sum())} of {len(f)} samples flipped")
    return _save(fig, os.path.join(out_dir, "sweep_flip_map.png"))


def sweep_lstar_hist(out_dir, table, l_ideal):
    y = np.asarray(table["l_star_m"])
    y = y[np.isfinite(y) & ~np.asarray(table["flipped"])]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    if len(y):
        ax.hist(y, bins=min(40, max(5, len(y) // 4)), color="tab:blue", alpha=0.8)
    ax.axvline(l_ideal, color="0.4", ls="--", lw=0.8, label=r"$mL/m_S$")
    ax.set_xlabel(r"$l^*$ [m]")
    ax.set_ylabel("samples")
    ax.set_title(f"{len(y)} samples reached Zone 2 without flipping")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, os.path.join(out_dir, "sweep_lstar_hist.png"))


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


def energy_push(out_dir, rows, push_force):
    """The rotors' steady power (left) and the tip friction's share of the weight (right)
    against the plate position, one line per wall friction, at one push force."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.5, 3.6))
    for mu in sorted({r["mu"] for r in rows}):
        rs = [r for r in rows if r["mu"] == mu and r["held"]]
        l = [r["l_m"] for r in rs]
        a1.plot(l, [r["power_W"] for r in rs], "o-", ms=3, label=rf"$\mu$ = {mu:g}")
        a2.plot(l, [100 * r["friction_share_of_weight"] for r in rs], "o-", ms=3, label=rf"$\mu$ = {mu:g}")
        bad = [r["l_m"] for r in rows if r["mu"] == mu and not r["held"]]
        if bad:
            a1.plot(bad, [a1.get_ylim()[0]] * len(bad), "x", color=a1.lines[-1].get_color())
    a1.set_xlabel("plate position $l$ [m]")
    a1.set_ylabel("rotors' electrical power [W]")
    a1.set_title(f"pushing {push_force:g} N")
    a2.set_xlabel("plate position $l$ [m]")
    a2.set_ylabel("weight carried by tip friction [%]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return _save(fig, os.path.join(out_dir, "energy_push.png"))


def factor_map(out_dir, table, x, y, z, name, label, bins=(8, 6)):
    """The mean of ``z`` (a 0/1 flag or a quantity) over bins of two sweep factors."""
    xs, ys, zs = (np.asarray(table[k], dtype=float) for k in (x, y, z))
    fig, ax = plt.subplots(figsize=(6, 3.8))
    xe = np.linspace(xs.min(), xs.max() + 1e-12, bins[0] + 1)
    ye = np.linspace(ys.min(), ys.max() + 1e-12, bins[1] + 1)
    cnt, _, _ = np.histogram2d(xs, ys, [xe, ye])
    tot, _, _ = np.histogram2d(xs, ys, [xe, ye], weights=np.nan_to_num(zs))
    with np.errstate(invalid="ignore"):
        mean = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    im = ax.pcolormesh(xe, ye, mean.T, cmap="magma_r", shading="flat")
    fig.colorbar(im, ax=ax, label=label)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{len(xs)} samples")
    return _save(fig, os.path.join(out_dir, name))


def factor_spread(out_dir, effects, name="robust_factors.png"):
    """Each factor's share of the variance of l* and of the flips (first-order, binned)."""
    names = list(effects)
    fig, ax = plt.subplots(figsize=(7, 3.4))
    xs = np.arange(len(names))
    ax.bar(xs - 0.2, [100 * effects[n]["l_star"] for n in names], 0.4, label="l* variance")
    ax.bar(xs + 0.2, [100 * effects[n]["flipped"] for n in names], 0.4, label="flip variance")
    ax.set_xticks(xs, names, rotation=20, fontsize=8)
    ax.set_ylabel("share explained by the factor alone [%]")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    return _save(fig, os.path.join(out_dir, name))


def gate_noise(out_dir, rows):
    """The contact gate's decision time and false-trigger time against the sensor noise scale."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for gate in ("observer", "load cell"):
        rs = [r for r in rows if r["gate"] == gate]
        s = [r["sensor_noise"] for r in rs]
        a1.plot(s, [np.nan if r["gate_delay_s_median"] is None else r["gate_delay_s_median"] for r in rs], "o-",
                label=gate)
        a2.plot(s, [r["false_gate_s_mean"] for r in rs], "o-", label=gate)
    a1.set_xlabel("sensor noise scale S")
    a1.set_ylabel("decision time, median [s]")
    a2.set_xlabel("sensor noise scale S")
    a2.set_ylabel("false-trigger time per run, mean [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return _save(fig, os.path.join(out_dir, "gate.png"))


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
    est = ", ".join(f"{k} {v:.4g}" for k, v in ident.estimates.items() if v is not None)
    ax[0].set_title("identify: " + est, fontsize=8)
    return _save(fig, os.path.join(out_dir, "identify_fit.png"))


def sweep_sensitivities(out_dir, table):
    """The forward-mode sensitivities of l*, l at 89 deg and the over-displacement against mu."""
    from aerobull_jax import sweeps
    from aerobull_jax.tasks import task1

    mu = np.asarray(table["mu"])
    units = {"mu": "-", "com_offset_x": "m", "com_offset_y": "m"}
    fig, ax = plt.subplots(len(task1.SENS_METRICS), len(sweeps.SENS_PARAMS), figsize=(9.0, 7.0), sharex=True)
    for a, m in enumerate(task1.SENS_METRICS):
        for b, q in enumerate(sweeps.SENS_PARAMS):
            y = np.asarray(table[f"d_{m}_d_{q}"])
            ax[a, b].scatter(mu, y, s=8)
            ax[a, b].axhline(0, color="0.6", lw=0.8)
            ax[a, b].set_title(f"d {m} / d {q} [m/{units[q]}]", fontsize=8)
            ax[a, b].grid(alpha=0.3)
    for b in range(len(sweeps.SENS_PARAMS)):
        ax[-1, b].set_xlabel(r"wall friction $\mu$")
    return _save(fig, os.path.join(out_dir, "sweep_sensitivities.png"))
