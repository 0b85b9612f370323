"""The studies' figures: the energy of a push, and the contact gate against the sensor noise."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.plots._common import _label, _save, plt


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
    a1.set_title(f"pushing {push_force:g} N")
    _label(a1, "plate position $l$ [m]", "rotors' electrical power [W]")
    _label(a2, "plate position $l$ [m]", "weight carried by tip friction [%]")
    return _save(fig, os.path.join(out_dir, "energy_push.png"))


def energy_optimal(out_dir, opt):
    """The least-power posture's power over hover (left), plate position (middle) and tilt (right)
    against the wall friction, one colour per push; dashed the plate at home (l = 0), dotted the
    seed's posture (alpha = 90 deg), neither loading friction (``posture.table``)."""
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.6))
    mus, hover = opt["mus"], opt["hover_W"]
    for key in sorted((k for k in opt if k not in ("hover_W", "margin", "mus")), key=float):
        r = opt[key]
        (line,) = axs[0].plot(mus, np.asarray(r["power_W"]) / hover, "-", label=f"{key} N, least")
        c = line.get_color()
        axs[0].axhline(r["l_0"]["power_W"] / hover, color=c, ls="--", lw=1)
        axs[0].axhline(r["alpha_90"]["power_W"] / hover, color=c, ls=":", lw=1)
        axs[1].plot(mus, r["l_m"], "-", color=c, label=f"{key} N")
        axs[2].plot(mus, r["alpha_deg"], "-", color=c, label=f"{key} N")
    axs[0].set_title(f"least (solid), l = 0 (dashed), alpha = 90° (dotted); f <= {opt['margin']:g} mu N", fontsize=9)
    _label(axs[0], r"wall friction $\mu$", "rotors' power / hover")
    _label(axs[1], r"wall friction $\mu$", "plate position $l$ [m]")
    _label(axs[2], r"wall friction $\mu$", r"back tilt $\alpha$ [deg]")
    return _save(fig, os.path.join(out_dir, "energy_optimal.png"))


def gate_noise(out_dir, rows):
    """The contact gate's decision time and false-trigger time against the sensor noise scale."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for gate in ("observer", "load cell"):
        rs = [r for r in rows if r["gate"] == gate]
        s = [r["sensor_noise"] for r in rs]
        a1.plot(s, [np.nan if r["gate_delay_s_median"] is None else r["gate_delay_s_median"] for r in rs], "o-",
                label=gate)
        a2.plot(s, [r["false_gate_s_mean"] for r in rs], "o-", label=gate)
    _label(a1, "sensor noise scale S", "decision time, median [s]")
    _label(a2, "sensor noise scale S", "false-trigger time per run, mean [s]")
    return _save(fig, os.path.join(out_dir, "gate.png"))


def task2_torque_distribution(out_dir, table, limit=None, reference=None):
    """Fig. 10b as a distribution: the peak joint torque of every sample of a Task 2 study
    (histogram), and against the tool mass, coloured by the beams' total length. Failed
    samples (flipped, non-finite, push not reached) are counted in the title, not drawn."""
    tau = np.asarray(table["tau_peak_Nm"], dtype=float)
    held = np.isfinite(tau)
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.6))
    a.hist(tau[held], bins=min(30, max(5, int(held.sum() // 4))), color="tab:blue", alpha=0.8)
    if reference is not None:
        a.axvline(reference, color="tab:red", ls="--", lw=1, label="Task 2 (b), REPORT")
    if limit is not None:
        a.axvline(limit, color="0.3", ls=":", lw=1, label=f"servo limit {limit:g} N m")
    if reference is not None or limit is not None:
        a.legend(fontsize=8)
    a.set_xlabel("peak |joint torque| during the push [N m]")
    a.set_ylabel("samples")
    beams = np.asarray(table["arm_L1"]) + np.asarray(table["arm_L2"])
    sc = b.scatter(np.asarray(table["m_tool"])[held], tau[held], c=beams[held], s=10, cmap="viridis")
    fig.colorbar(sc, ax=b, label=r"$L_1 + L_2$ [m]")
    if limit is not None:
        b.axhline(limit, color="0.3", ls=":", lw=1)
    b.set_xlabel("tool mass [kg]")
    b.set_ylabel("peak |joint torque| [N m]")
    fig.suptitle(f"Task 2 (b) study: {int(held.sum())} of {len(tau)} samples pushed and held", fontsize=10)
    return _save(fig, os.path.join(out_dir, "task2_torque_distribution.png"))


def energy_study(out_dir, rows, pushes):
    """The energy posture with mu measured on board, over walls and pushes (``jobs.energy_study``): the power
    saved against the plate at home and against the seed's posture (%, left), and minutes of pushing per
    battery (right), against the wall's mu, one line per push."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    for push, color in zip(pushes, ("tab:blue", "tab:green", "tab:red")):
        g = [r for r in rows if r["push_N"] == push]
        mu = [r["mu"] for r in g]
        a.plot(mu, [100 * r["saving_vs_l0"] for r in g], "o-", color=color, label=f"{push:g} N, against l = 0")
        a.plot(mu, [100 * r["saving_vs_alpha90"] for r in g], "s--", color=color,
               label=f"{push:g} N, against alpha = 90 deg")
        b.plot(mu, [r["endurance_min"] for r in g], "o-", color=color, label=f"{push:g} N, energy posture")
        b.plot(mu, [r["endurance_l0_min"] for r in g], ":", color=color, label=f"{push:g} N, l = 0")
    a.axhline(0.0, color="k", lw=0.6)
    a.set_xlabel("wall mu (measured on board by the probe)")
    a.set_ylabel("rotor power saved [%]")
    a.legend(fontsize=7)
    b.set_xlabel("wall mu")
    b.set_ylabel("minutes of pushing per battery")
    b.legend(fontsize=7)
    for x in (a, b):
        x.grid(alpha=0.3)
    fig.suptitle("energy posture, closed loop, friction probed on board", fontsize=10)
    return _save(fig, os.path.join(out_dir, "energy_study.png"))


def energy_mc(out_dir, record, points):
    """The energy posture's Monte Carlo (``jobs.energy_mc``): on the held-out draw at the chosen margin,
    the power saved against the plate at home against the wall's mu, each sample and each band's median
    (left); the tip's travel along the wall, with the 2 mm the issue allows (middle); the median
    saving, the leans taken back and the travel within 2 mm against the margin, on the draw that chose
    it (solid) and held out (dotted), with the share of leans taken back the choice allows (right)."""
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(13.5, 4.0))
    pc = lambda x: np.nan if x is None else 100 * x  # noqa: E731 - a group with no finished pair has no median
    ok = ~points["failed"] & ~points["failed_l0"]
    a.plot(points["mu"][ok], 100 * points["saving_vs_l0"][ok], ".", ms=2, alpha=0.4, color="tab:blue",
           label=f"a sample (n = {int(ok.sum())})")
    m = f"{record['margin_chosen']:g}"
    for band in record["heldout"][m][:-1]:
        lo, hi = band["band"]
        if band["saving_vs_l0_median"] is not None:
            a.plot([lo, hi], [pc(band["saving_vs_l0_median"])] * 2, "k-", lw=2)
    a.plot([], [], "k-", lw=2, label="the band's median")
    a.axhline(0.0, color="k", lw=0.6)
    a.set_xlabel("the wall's mu (drawn; the vehicle measures it on board)")
    a.set_ylabel("rotor power saved against l = 0 [%]")
    a.set_title(f"held out, margin {m}", fontsize=9)
    a.legend(fontsize=7)
    te = np.asarray(points["travel_mm"], dtype=float)
    b.hist(te[np.isfinite(te)], bins=40, color="tab:green", alpha=0.8)
    b.axvline(record["travel_max_mm"], color="tab:red", lw=1.0, label=f"{record['travel_max_mm']:g} mm")
    b.set_xlabel("tip travel along the wall since it was loaded [mm]")
    b.set_ylabel("samples")
    b.legend(fontsize=7)
    sweep = record["margin_sweep"]
    ms = [r["margin"] for r in sweep]
    c.plot(ms, [pc(r["saving_vs_l0_median"]) for r in sweep], "o-", color="tab:blue", label="median saving [%]")
    c.plot(ms, [100 * r["lean_unloaded"] / max(r["samples"], 1) for r in sweep], "s-", color="tab:orange",
           label="lean taken back [%]")
    c.plot(ms, [100 * r["travel_within_max"] / max(r["samples"], 1) for r in sweep], "^-", color="tab:green",
           label=f"travel <= {record['travel_max_mm']:g} mm [%]")
    held = [(float(m), rows[-1]) for m, rows in record["heldout"].items()]
    n_held = held[0][1]["samples"]
    for key, color in (("saving_vs_l0_median", "tab:blue"), ("lean_unloaded", "tab:orange"),
                       ("travel_within_max", "tab:green")):
        y = [pc(r[key]) if key == "saving_vs_l0_median" else 100 * r[key] / max(r["samples"], 1) for _, r in held]
        c.plot([m for m, _ in held], y, "x:", color=color)
    c.plot([], [], "kx:", label=f"the same, held out (n = {n_held})")
    c.axhline(100 * record["unload_max"], color="tab:orange", lw=0.6, ls="--")
    c.axvline(record["margin_chosen"], color="k", lw=0.6)
    c.set_xlabel(f"margin (chosen on n = {sweep[0]['samples']} samples each)")
    c.legend(fontsize=7)
    for x in (a, b, c):
        x.grid(alpha=0.3)
    fig.suptitle("energy posture with friction probed on board: Monte Carlo", fontsize=10)
    return _save(fig, os.path.join(out_dir, "energy_mc.png"))
