"""REPORT.md: each number of the seed, our measured value, the tolerance, pass or fail."""

from __future__ import annotations

import datetime
import math
import platform
from typing import NamedTuple


class Row(NamedTuple):
    quantity: str
    seed: str
    measured: float
    tolerance: str
    passed: bool


def _within(x, lo, hi):
    return x is not None and not (isinstance(x, float) and math.isnan(x)) and lo <= x <= hi


def rows(st: dict, t1: dict, t2: dict) -> list[Row]:
    """The checks of ``aerobull reproduce`` from the statics, Task 1 and Task 2 summaries."""
    a, b = t2["a"], t2["b"]
    ratio = a["tau_peak_Nm"] / b["tau_peak_Nm"]
    ok1 = not (t1["flipped"] or t1["slipped"] or t1["nonfinite"] or t1["contact_lost"])
    ok2 = not any(s[k] for s in (a, b) for k in ("flipped", "nonfinite", "contact_lost"))
    sc = a["statics_check"]
    return [
        Row("statics: f_c / T2 at r_l = 0.5", "0.65", st["fc_over_T2_at_rl_half"], "+-0.015 (seed rounds)",
            _within(st["fc_over_T2_at_rl_half"], 0.635, 0.665)),
        Row("statics: r_l where f_c = 0", "about 0.7", st["rl_where_fc_zero"], "+-0.04 (exact: T2/G0)",
            _within(st["rl_where_fc_zero"], 0.66, 0.74)),
        Row("statics: f_c / T2 at r_l = 0", "1", st["fc_over_T2_at_rl_zero"], "+-1e-6",
            _within(st["fc_over_T2_at_rl_zero"], 1 - 1e-6, 1 + 1e-6)),
        Row("Task 1: l when alpha first reaches 89 deg [m]", "0.25", t1["l_at_alpha90_m"], "+-0.03",
            _within(t1["l_at_alpha90_m"], 0.22, 0.28)),
        Row("Task 1: l* (mean l in Zone 2) [m]", "0.281", t1["l_star_m"], "[0.25, 0.31]",
            _within(t1["l_star_m"], 0.25, 0.31)),
        Row("Task 1: alpha in Zone 2 [deg]", "about 90", t1["alpha_zone2_deg"], ">= 88",
            _within(t1["alpha_zone2_deg"], 88.0, 90.5)),
        Row("Task 1: l at the end of Zone 3 [m]", "0", t1["l_end_zone3_m"], "< 0.01",
            _within(t1["l_end_zone3_m"], -0.01, 0.01)),
        Row("Task 1: no flip, slip, contact loss or NaN", "-", float(ok1), "= 1", ok1),
        Row("Task 2 (b): peak joint torque [N m]", "0.4", b["tau_peak_Nm"], "+-25%",
            _within(b["tau_peak_Nm"], 0.3, 0.5)),
        Row("Task 2: peak torque (a) / (b)", "much less", ratio, "<= 1/3", _within(ratio, 0.0, 1 / 3)),
        Row("Task 2 (a): EE normal force [N]", "5", a["ee_force_N"], "+-5%", _within(a["ee_force_N"], 4.75, 5.25)),
        Row("Task 2 (b): EE normal force [N]", "5", b["ee_force_N"], "+-5%", _within(b["ee_force_N"], 4.75, 5.25)),
        Row("Task 2 (a): f_C1 + f_C2 vs eq. 6, rel. diff", "0", sc["rel_diff"], "+-10%",
            _within(sc["rel_diff"], -0.10, 0.10)),
        Row("Task 2: no flip, contact loss or NaN", "-", float(ok2), "= 1", ok2),
    ]


def table(rs: list[Row]) -> str:
    lines = ["| quantity | seed | measured | tolerance | pass |", "|---|---|---|---|---|"]
    for r in rs:
        lines.append(f"| {r.quantity} | {r.seed} | {r.measured:.4g} | {r.tolerance} | "
                     f"{'pass' if r.passed else '**FAIL**'} |")
    return "\n".join(lines)


def write(path: str, rs: list[Row], wall_s: float) -> str:
    n = sum(r.passed for r in rs)
    with open(path, "w") as f:
        f.write("# aerobull-jax: the seed's numbers, reproduced\n\n")
        f.write(f"Written by `aerobull reproduce` on {datetime.date.today().isoformat()} "
                f"({platform.machine()}, Python {platform.python_version()}), in {wall_s:.0f} s. "
                f"{n} of {len(rs)} checks pass.\n\n")
        f.write(table(rs) + "\n\n")
        f.write("Figures: `force_com.png` (seed Fig. 3), `force_arm.png` (Fig. 9), "
                "`task1/task1_alpha_l.png` (Fig. 6), `task2/task2_joint_torques.png` (Fig. 8b), "
                "`task2_frame.png` (Fig. 1).\n")
    return path
