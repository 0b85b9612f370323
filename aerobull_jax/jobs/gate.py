"""``aerobull gate``: the contact gate without a load cell, against sensor noise.

Eq. (5) may move the plate only once the tip has been loaded for 0.3 s. The seed's
vehicle has no force sensor, so the realistic gate reads the momentum observer
(``control.observer``); the ideal tip load cell stays as an option. For each
sensor-noise scale and each gate, Task 1 runs up to the early self-displacement
over a range of frictions, and the summary gives the decision time (from the
tip's true force first passing 2 N to the start of self-displacement) and the
false triggers (time the gate read more than 2 N while the tip touched nothing).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params

NOISE = (0.0, 1.0, 2.0, 4.0)
DURATION_S = 8.0  # s: approach, press, and the first 3.5 s of self-displacement


def run(out: str = "figures/gate", params: Params = Params(), noise=NOISE, samples: int = 16,
        seed: int = 0) -> dict:
    """Write gate.png and summary.json to ``out``; returns the summary (``rows``: one per
    noise scale and gate)."""
    import jax.numpy as jp

    from aerobull_jax import plots, sweeps

    checks.count("--samples", samples)
    common.prepare_out(out)
    mus = np.linspace(0.2, 0.9, samples)
    table = {"mu": np.tile(mus, len(noise)).tolist(), "sensor_noise": np.repeat(noise, samples).tolist()}
    n = len(table["mu"])
    sw = sweeps.Sweep(sweeps.SweepSpec(table=table, duration=DURATION_S, seed=seed), params, chunk=n)
    rows = []
    for gate in ("observer", "load cell"):
        def pp_map(pp, gate=gate):
            return pp.replace(gains=dataclasses.replace(pp.gains, load_cell=jp.full((n,), gate == "load cell")))
        m = sw.run_chunk(np.arange(n), pp_map=pp_map)  # one compile serves both gates
        for j, s in enumerate(noise):
            sel = slice(j * samples, (j + 1) * samples)
            delay = m["gate_delay_s"][sel]
            rows.append({"sensor_noise": s, "gate": gate, "samples": samples,
                         "gate_delay_s_median": float(np.nanmedian(delay)) if np.isfinite(delay).any() else None,
                         "gate_delay_s_max": float(np.nanmax(delay)) if np.isfinite(delay).any() else None,
                         "false_trigger_samples": int(np.sum(m["false_gate_s"][sel] > 0)),
                         "false_gate_s_mean": float(np.mean(m["false_gate_s"][sel])),
                         "flips": int(np.sum(m["flipped"][sel]))})
    fig = plots.gate_noise(out, rows)
    summary = common.jsonable({"rows": rows, "duration_s": DURATION_S, "mus": mus.tolist(),
                               "files": [os.path.basename(fig)]})
    common.write_summary(out, summary)
    return summary
