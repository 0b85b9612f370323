"""The sweeps' figures: l* and flips over the sampled factors, and the forward-mode sensitivities."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.plots._common import _save, caption, plt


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


def factor_spread(out_dir, indices, name="robust_factors.png"):
    """Each factor's Sobol' indices of the flips and of the tip's slide: first order (alone) and
    total order (with its interactions), with their bootstrap 95% intervals."""
    outputs = [k for k in ("flipped", "slide_mm") if indices.get(k)]
    fig, axes = plt.subplots(1, max(len(outputs), 1), figsize=(9, 3.4), squeeze=False)
    for ax, out in zip(axes[0], outputs):
        e = indices[out]
        names = list(e)
        xs = np.arange(len(names))
        for dx, m, label in ((-0.2, "S1", "first order"), (0.2, "ST", "total order")):
            ax.bar(xs + dx, [e[n][m] for n in names], 0.4, yerr=[e[n][f"{m}_conf"] for n in names],
                   capsize=2, label=label)
        ax.set_xticks(xs, names, rotation=25, fontsize=8)
        ax.set_title(f"Sobol' indices of {'the flips' if out == 'flipped' else 'the tip slide'}", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("share of the variance")
    return _save(fig, os.path.join(out_dir, name))


def failure_causes(out_dir, table, name="robust_causes.png"):
    """The share of the samples that failed, by cause (``sim.causes``), split by the phase in which
    they failed: before self-displacement (approach, press) or from it on."""
    from aerobull_jax.sim import causes
    from aerobull_jax.tasks.task1 import SELF_DISPLACE

    code, phase = np.asarray(table["fail_cause"]), np.asarray(table["fail_phase"])
    n = max(len(code), 1)
    names = list(causes.CAUSES[1:])
    early = [np.sum((code == k) & (phase < SELF_DISPLACE)) / n for k in range(1, len(causes.CAUSES))]
    late = [np.sum((code == k) & (phase >= SELF_DISPLACE)) / n for k in range(1, len(causes.CAUSES))]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    xs = np.arange(len(names))
    ax.bar(xs, early, 0.6, label="before self-displacement")
    ax.bar(xs, late, 0.6, bottom=early, label="self-displacement and after")
    ax.set_xticks(xs, names, fontsize=8)
    ax.set_ylabel(f"share of the {len(code)} samples")
    ax.set_title("failures by cause", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    return _save(fig, os.path.join(out_dir, name))


def sweep_sensitivities(out_dir, table):
    """The forward-mode sensitivities of l*, l at 89 deg and the over-displacement against mu."""
    from aerobull_jax import sweeps
    from aerobull_jax.tasks import task1

    mu = np.asarray(table["mu"])
    units = {"mu": "-", "com_offset_x": "m", "com_offset_y": "m"}
    # short names: the full ones (l_at_alpha90_m / com_offset_x) run past a panel of a 3-wide grid
    short = {"l_star_m": "l*", "l_at_alpha90_m": "l at 89 deg", "max_over_displacement_m": "over-displ.",
             "mu": "mu", "com_offset_x": "x_c", "com_offset_y": "y_c"}
    fig, ax = plt.subplots(len(task1.SENS_METRICS), len(sweeps.SENS_PARAMS), figsize=(9.0, 7.0), sharex=True)
    for a, m in enumerate(task1.SENS_METRICS):
        for b, q in enumerate(sweeps.SENS_PARAMS):
            y = np.asarray(table[f"d_{m}_d_{q}"])
            ax[a, b].scatter(mu, y, s=8)
            ax[a, b].axhline(0, color="0.6", lw=0.8)
            ax[a, b].set_title(f"d({short[m]}) / d({short[q]}) [m/{units[q]}]", fontsize=8)
            ax[a, b].grid(alpha=0.3)
    for b in range(len(sweeps.SENS_PARAMS)):
        ax[-1, b].set_xlabel(r"wall friction $\mu$")
    caption(fig, "l*: the settled plate position; l at 89 deg: where alpha first reaches 89 deg; over-displ.: "
                 "the largest d - L; x_c, y_c: the CoM offset along the body's x and y (com_offset_x, _y)")
    return _save(fig, os.path.join(out_dir, "sweep_sensitivities.png"))
