"""REPORT.md: each checked number, what kind of evidence it is, the tolerance and pass or fail.

Every row has a ``kind``:

- ``calibrated``: a parameter was chosen so that the row holds; ``basis`` names
  the parameter and the seed value it was fitted to. It shows that the
  calibration still holds, not that the model predicts it.
- ``prediction``: nothing was fitted to it, so it can come out wrong; ``basis``
  says where its tolerance comes from (theory or the engines' precision, never
  the value measured).
- ``sanity``: a closed form, an echoed set-point or a health check. These are
  kept under their own heading, apart from the reproduction.
"""

from __future__ import annotations

import datetime
import math
import platform
from typing import NamedTuple

KINDS = ("calibrated", "prediction", "sanity")


class Row(NamedTuple):
    quantity: str
    seed: str
    measured: float | None
    tolerance: str
    passed: bool
    kind: str
    basis: str


def _ok(x) -> bool:
    return x is not None and not (isinstance(x, float) and math.isnan(x))


def _within(x, lo, hi):
    return _ok(x) and lo <= x <= hi


def _get(d, *keys):
    """d[k0][k1]..., or None if any level is missing (a stage that failed)."""
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return None
        d = d[k]
    return d


def rows(st: dict | None, t1: dict | None, t2: dict | None, parity: dict | None,
         study: dict | None, params) -> list[Row]:
    """The checks of ``aerobull reproduce``. A stage that failed is None: its rows FAIL."""
    st, t1, t2, parity, study = (x or {} for x in (st, t1, t2, parity, study))
    a, b = t2.get("a") or {}, t2.get("b") or {}
    ratio = (a["tau_peak_Nm"] / b["tau_peak_Nm"]) if _ok(a.get("tau_peak_Nm")) and _ok(b.get("tau_peak_Nm")) else None
    ok1 = bool(t1) and not any(t1.get(k) for k in ("flipped", "slipped", "nonfinite", "contact_lost"))
    ok2 = bool(a) and bool(b) and not any(s.get(k) for s in (a, b) for k in ("flipped", "nonfinite", "contact_lost"))
    chk = study.get("check") or {}
    e = chk.get("eq67") or {}
    fig8 = study.get("fig8_max_rel_dev")
    budget = a.get("moment_budget_Nm") or {}
    closes = abs(a["residual_Nm"]) / budget["arm"] if _ok(a.get("residual_Nm")) and budget.get("arm") else None
    L12 = 2 * params.L
    R = []
    # ---- the seed, reproduced
    R.append(Row("Task 1: l when alpha first reaches 89 deg [m]", "0.25", t1.get("l_at_alpha90_m"), "+-0.03",
                 _within(t1.get("l_at_alpha90_m"), 0.22, 0.28), "calibrated",
                 f"L = {params.L:g} m was fitted to it (quasi-static: 0.072 m)"))
    R.append(Row("Task 1: l* (mean l in Zone 2) [m]", "0.281", t1.get("l_star_m"), "[0.25, 0.31]",
                 _within(t1.get("l_star_m"), 0.25, 0.31), "calibrated",
                 "k_alpha_i = 0.085 m/(rad s) was chosen in its working window so that the plate "
                 f"settles near it; L0 = {params.L0:g} m lets the stroke reach it"))
    R.append(Row("Task 2 (b): peak joint torque [N m]", "0.4", b.get("tau_peak_Nm"), "+-25%",
                 _within(b.get("tau_peak_Nm"), 0.3, 0.5), "calibrated",
                 f"m_tool = {params.m_tool:g} kg was chosen so that (b) peaks near it"))
    R.append(Row("Task 2: peak torque (a) / (b)", "much less", ratio, "<= 1/3", _within(ratio, 0.0, 1 / 3),
                 "prediction", "nothing was fitted to (a); 1/3: the seed's beams are 3 times shorter in (a), "
                               "and a joint's torque scales with the beams for the same forces and masses"))
    # 1 mm: the engines agree to 1e-5 m until the tip loads the wall, but from Zone 2 on the tip's
    # friction sits at the elliptic cone's edge (the over-displaced CoM held by friction), where
    # round-off grows: MJX in float64 differs from the C engine by 4.8e-4 m, in float32 by 1.3e-4 m
    R.append(Row("Task 1: MJX vs MuJoCo C, max |dl| over the run [m]", "-", parity.get("max_dl_m"), "< 1e-3",
                 _within(parity.get("max_dl_m"), 0.0, 1e-3), "prediction",
                 "the engines' precision (float32 vs float64 over 26 s of closed loop), grown where the tip's "
                 "friction is at the cone's edge (MJX in float64: 4.8e-4 m); a model or controller mismatch "
                 "between them shows as mm"))
    R.append(Row("Task 1: MJX vs MuJoCo C, max |dp| over the run [m]", "-", parity.get("max_dp_m"), "< 1e-3",
                 _within(parity.get("max_dp_m"), 0.0, 1e-3), "prediction", "as above"))
    R.append(Row("Eq. (6): f_g / (f_C1 l_C / (l1+l2)) - 1, frictionless, CoM on the front rotors", "0",
                 e.get("f_g_rel_err"), "+-5%", _within(e.get("f_g_rel_err"), -0.05, 0.05), "prediction",
                 f"statics (l1+l2 = 2L = {L12:g} m, f_C1 = 5 N, l_C = 0.05 m: f_g = 1.64 N); detects 0.08 N, "
                 "a CoM 0.4 mm off the line; f_g = 0 would read -100%"))
    R.append(Row("Eqs. (6)-(7): alpha - arccos(f_g / T2) [deg], same case", "0", e.get("alpha_err_deg"),
                 "+-0.5", _within(e.get("alpha_err_deg"), -0.5, 0.5), "prediction",
                 "statics, T2 measured; f_g = 0 would read +9.3 deg"))
    R.append(Row("Eq. (7): (f_C1 + f_C2) / sqrt(T2^2 - f_g^2) - 1, same case", "0", e.get("f_h_rel_err"),
                 "+-0.5%", _within(e.get("f_h_rel_err"), -0.005, 0.005), "prediction",
                 "statics; f_g = 0 (f_h = T2) would read -1.3%"))
    R.append(Row("Fig. 8 by simulation: largest |f_h / eq. (7) - 1|", "0", fig8, "<= 5%",
                 _within(fig8, 0.0, 0.05), "prediction",
                 "statics, T2 capped at the seed's 20 N, over every case that holds (figures/force_arm_sim.png)"))
    R.append(Row("Task 2 (a): moment budget, |residual| / arm moment", "0", closes, "<= 2%",
                 _within(closes, 0.0, 0.02), "prediction",
                 "the engine's forces on the vehicle at rest: their moments sum to dL/dt ~ 0"))
    # ---- sanity: closed forms, set-points, health
    R.append(Row("statics: f_c / T2 at r_l = 0.5", "0.65", st.get("fc_over_T2_at_rl_half"), "+-0.015",
                 _within(st.get("fc_over_T2_at_rl_half"), 0.635, 0.665), "sanity",
                 "closed form sqrt(1 - 0.75^2) = 0.661 (the seed rounds it)"))
    R.append(Row("statics: r_l where f_c = 0", "about 0.7", st.get("rl_where_fc_zero"), "+-0.04",
                 _within(st.get("rl_where_fc_zero"), 0.66, 0.74), "sanity", "closed form T2/G0 = 2/3"))
    R.append(Row("statics: f_c / T2 at r_l = 0", "1", st.get("fc_over_T2_at_rl_zero"), "+-1e-6",
                 _within(st.get("fc_over_T2_at_rl_zero"), 1 - 1e-6, 1 + 1e-6), "sanity", "closed form: 1"))
    R.append(Row("Task 1: alpha in Zone 2 [deg]", "about 90", t1.get("alpha_zone2_deg"), ">= 88",
                 _within(t1.get("alpha_zone2_deg"), 88.0, 90.5), "sanity",
                 "Zone 2 starts where alpha reaches 89 deg"))
    R.append(Row("Task 1: l at the end of Zone 3 [m]", "0", t1.get("l_end_zone3_m"), "< 0.01",
                 _within(t1.get("l_end_zone3_m"), -0.01, 0.01), "sanity", "the plate is commanded to 0"))
    R.append(Row("Task 2 (a): EE normal force [N]", "5", a.get("ee_force_N"), "+-5%",
                 _within(a.get("ee_force_N"), 4.75, 5.25), "sanity", "the arm's force set-point"))
    R.append(Row("Task 2 (b): EE normal force [N]", "5", b.get("ee_force_N"), "+-5%",
                 _within(b.get("ee_force_N"), 4.75, 5.25), "sanity", "the arm's force set-point"))
    R.append(Row("Task 1: no flip, slip, contact loss or NaN", "-", float(ok1), "= 1", ok1, "sanity", "health"))
    R.append(Row("Task 2: no flip, contact loss or NaN", "-", float(ok2), "= 1", ok2, "sanity", "health"))
    return R


def moved(realistic: list[Row], ideal: list[Row]) -> list[dict]:
    """The Task rows whose value differs between two runs of the rows: the realistic vehicle and
    another (the ideal one, or the seed's single-rate stack); the other's values under "ideal"."""
    out = []
    for r, i in zip(realistic, ideal):
        if _ok(r.measured) and _ok(i.measured) and r.measured != i.measured and r.quantity.startswith("Task"):
            out.append({"quantity": r.quantity, "ideal": i.measured, "realistic": r.measured,
                        "change": r.measured - i.measured, "passed_ideal": i.passed, "passed": r.passed})
    return out


def _fmt(x):
    return "FAILED TO RUN" if not _ok(x) else f"{x:.4g}"


def table(rs: list[Row], kinds=KINDS) -> str:
    lines = ["| quantity | kind | seed | measured | tolerance | pass | basis |", "|---|---|---|---|---|---|---|"]
    cell = lambda x: str(x).replace("|", "\\|")  # noqa: E731  a pipe inside a cell
    for r in rs:
        if r.kind in kinds:
            lines.append(f"| {cell(r.quantity)} | {r.kind} | {r.seed} | {_fmt(r.measured)} | {r.tolerance} | "
                         f"{'pass' if r.passed else '**FAIL**'} | {cell(r.basis)} |")
    return "\n".join(lines)


def _moved_table(f, rows, other: str):
    f.write(f"| quantity | {other} | default | change |\n|---|---|---|---|\n")
    for m in rows:
        f.write(f"| {m['quantity'].replace('|', chr(92) + '|')} | {_fmt(m['ideal'])} | {_fmt(m['realistic'])} | "
                f"{m['change']:+.3g} |\n")
    f.write("\n")


def write(path: str, rs: list[Row], wall_s: float, images: dict, errors: dict | None = None,
          moved_rows: list | None = None, guarded: list | None = None, single_rate: list | None = None,
          pyramidal: list | None = None) -> str:
    """REPORT.md. ``images`` maps each figure actually written to the seed figure it redoes."""
    n = sum(r.passed for r in rs)
    with open(path, "w") as f:
        f.write("# aerobull-jax: the seed's numbers, reproduced\n\n")
        f.write(f"Written by `aerobull reproduce` on {datetime.date.today().isoformat()} "
                f"({platform.machine()}, Python {platform.python_version()}), in {wall_s:.0f} s. "
                f"{n} of {len(rs)} checks pass.\n\n")
        f.write("Kinds: **calibrated**, a parameter was fitted to the row (named under basis); "
                "**prediction**, nothing was fitted to it, and its tolerance comes from theory or the "
                "engines' precision; **sanity**, a closed form, a set-point or a health check.\n\n")
        f.write("## The seed, reproduced\n\n")
        f.write(table(rs, ("calibrated", "prediction")) + "\n\n")
        f.write("## Sanity checks\n\n")
        f.write(table(rs, ("sanity",)) + "\n\n")
        if moved_rows:
            f.write("## Rows that moved from the idealized vehicle\n\n")
            f.write("The realistic vehicle (rotor lag, servo and plate limits, sensor noise, the momentum "
                    "observer for the contact gate) against the first round's ideal one (on the same two-rate "
                    "stack), same seed values. Which part moves which row: `python "
                    "experiments/realism_attribution.py` (the README renders its table).\n\n")
            _moved_table(f, moved_rows, "ideal")
        if single_rate:
            f.write("## Rows that moved from the seed's single-rate stack\n\n")
            f.write("The default vehicle closes its attitude and rate loops at the physics rate (500 Hz) on the "
                    "IMU, 2 ms late (issue 24); the seed's single-rate stack (`--attitude-rate 100`) closes them "
                    "at the controller's 100 Hz on the measurements, as the committed outputs did before. Two "
                    "things differ, and this table does not separate them: the loop itself (five attitude "
                    "updates per tick against the lagging rotors, so the pitch held through the press, which "
                    "sets where eq. (5) stops the plate), and the noise it reads (the IMU's own stream, the "
                    "gyro's std x sqrt(5) per 2 ms sample). Task 2 starts from the l* its own Task 1 reached.\n\n")
            _moved_table(f, single_rate, "single-rate")
        if pyramidal:
            f.write("## Rows that moved from the pyramidal friction cone\n\n")
            f.write("The MJCF's friction cone is elliptic with impratio 10 (issue 24): the pyramidal cone with "
                    "impratio 1, which the committed outputs used before, lets a stuck tip creep about 0.5 mm/s "
                    "per N of tangential load, and it bounds |f_y| + |f_z| rather than the friction's magnitude. "
                    "Here Task 1 and Task 2 are flown again on the pyramidal cone, the rest as the default "
                    "vehicle; the engine-parity rows are the elliptic cone's in both columns.\n\n")
            _moved_table(f, pyramidal, "pyramidal")
        if guarded:
            f.write("## Eq. (5)'s guarded law (beyond the seed)\n\n")
            f.write("Task 1 on the same vehicle with `--sd-law guarded` (`Params.sd_law`): its error is "
                    "alpha_max minus the allocation's unclipped tilt, which changes sign once the CoM is past "
                    "the front rotors, and it latches once Zone 2 is reached. Not a check: the seed's rows "
                    "above are the seed law's.\n\n")
            f.write("| quantity | seed law | guarded law |\n|---|---|---|\n")
            cell = lambda x: "-" if x is None else ("yes" if x else "no") if isinstance(x, bool) else f"{x:.4g}"  # noqa: E731
            for name, a, b in guarded:
                f.write(f"| {name} | {cell(a)} | {cell(b)} |\n")
            f.write("\n")
        if errors:
            f.write("## Stages that failed\n\n")
            for k, v in errors.items():
                f.write(f"- {k}: {v}\n")
            f.write("\n")
        if images:
            f.write("Figures: " + ", ".join(f"`{k}` ({v})" for k, v in images.items()) + ".\n")
    return path
