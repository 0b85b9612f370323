"""The studies' figures: the energy of a push, and the contact gate against the sensor noise."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.plots._common import _save, plt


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
