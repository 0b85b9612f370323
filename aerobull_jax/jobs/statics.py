"""``aerobull statics``: the seed's static wrench analysis, eqs. (1)-(3) and (6)-(7)."""

from __future__ import annotations

import os
import time

from aerobull_jax import statics as st
from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params


def run(out: str = "figures", G0: float = st.G0, T2: float = st.T2, params: Params = Params()) -> dict:
    """Write force_com.png (seed Fig. 3), force_arm.png (Fig. 8) and summary.json to ``out``.

    The seed's own numbers (G0 = 30 N, T2 = 20 N, l1 + l2 = 0.27 m) are the
    defaults; ``l_ideal_m`` is the model's m L / m_S (eq. (4)). Returns the summary.
    """
    from aerobull_jax import plots

    checks.statics(G0, T2)
    common.prepare_out(out)
    t0 = time.perf_counter()
    s = st.summary(G0, T2)
    s["L_m"] = params.L
    s["l_ideal_m"] = float(st.l_ideal(params.L, params.m_S, params.m))
    s["files"] = [os.path.basename(plots.force_com(out, G0, T2)), os.path.basename(plots.force_arm(out, T2))]
    s["run_s"] = time.perf_counter() - t0
    common.write_summary(out, s)
    return s
