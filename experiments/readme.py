"""Write the README's measured numbers from the committed output files, so that none can go stale.

Every number of a measurement in README.md sits in a block between
``<!-- begin NAME -->`` and ``<!-- end NAME -->``, rendered here from the file
that the command which measured it wrote (figures/*/summary.json, figures/REPORT.md,
experiments/results/*). tests/test_readme.py renders each block again and fails if
the README differs, so a re-run that changes a number must also update the README:

    python experiments/readme.py          # rewrite the blocks in README.md
    python experiments/readme.py --check  # exit 1 if any block is stale

Where the outputs are read from (``SOURCE``): rewriting reads the working tree (the
files a maintainer's run just wrote); the check, and tests/test_readme.py, read the
outputs as git has them (its index: what is committed, or staged with ``git add``), so
that a user's own ``aerobull reproduce``, which rewrites ``figures/`` on their machine
with their CPU's timings and round-off, cannot make the suite fail. Outside a git
checkout the check reads the working tree too.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BLOCK = re.compile(r"(<!-- begin (\w+) -->\n)(.*?)(<!-- end \2 -->)", re.S)


#: "worktree": the files on disk; "git": the versions in git's index (see the module docstring)
SOURCE = "worktree"


def _git(*args) -> bytes | None:
    """git's output in ROOT, or None outside a git checkout (or without git)."""
    try:
        r = subprocess.run(["git", "-C", ROOT, *args], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return r.stdout if r.returncode == 0 else None


def _in_git() -> bool:
    return SOURCE == "git" and _git("rev-parse", "--is-inside-work-tree") is not None


def _bytes(rel) -> bytes:
    if _in_git():
        blob = _git("show", f":./{rel}")
        if blob is None:
            raise FileNotFoundError(f"{rel} is not in git's index")
        return blob
    with open(os.path.join(ROOT, rel), "rb") as f:
        return f.read()


def _load(rel):
    text = _bytes(rel).decode()
    return json.loads(text) if rel.endswith(".json") else text


def _load_npz(rel) -> dict:
    import numpy as np

    with np.load(io.BytesIO(_bytes(rel))) as z:
        return {k: z[k] for k in z.files}


def _exists(rel):
    if _in_git():
        return _git("cat-file", "-e", f":{rel}") is not None
    return os.path.exists(os.path.join(ROOT, rel))


def _glob(pattern) -> list:
    """Paths (relative to ROOT) matching ``pattern``, sorted."""
    import fnmatch
    import glob

    if _in_git():
        listed = (_git("ls-files") or b"").decode().splitlines()
        return sorted(p for p in listed if fnmatch.fnmatch(p, pattern))
    return sorted(os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, pattern)))


def f(x, fmt=".3f", none="-"):
    return none if x is None else format(x, fmt)


# ----------------------------------------------------------------------------- blocks
def report():
    text = _load("figures/REPORT.md")
    body = text[text.index("## The seed, reproduced"):text.index("Figures:")].strip()
    return body.replace("## ", "### ") + "\n\nFrom `figures/REPORT.md`, as `aerobull reproduce` wrote it."


def reproduce_time():
    s = _load("figures/summary.json")
    st = s["stage_s"]
    return (f"On this project's 2-core CPU it took {s['wall_s']:.0f} s, compiles included (statics "
            f"{st['statics']:.0f} s, Task 1 {st['task1']:.0f} s, Task 1 on the C engine {st['parity']:.0f} s, "
            f"Task 2 {st['task2']:.0f} s, the eqs. (6)-(7) study {st['statics_sim']:.0f} s"
            + "".join(f", {name} {st[k]:.0f} s" for k, name in (("ideal", "the ideal vehicle"),
                                                                 ("guarded", "the guarded eq. (5)"),
                                                                 ("single_rate", "the single-rate stack"),
                                                                 ("pyramidal", "the pyramidal cone"))
                      if k in st)
            + f"), and {sum(r['passed'] for r in s['report'])} of {len(s['report'])} checks passed.")


def params():
    sys.path.insert(0, ROOT)
    from aerobull_jax.params import Params, field_docs

    p = Params()
    lines = ["| field | value | unit, and where it comes from |", "|---|---|---|"]
    for name, doc in field_docs().items():
        v = getattr(p, name)
        val = f"{v:.6g}" if isinstance(v, float) else str(v)
        lines.append(f"| `{name}` | {val} | {doc} |")
    return "\n".join(lines)


def axes_table():
    sys.path.insert(0, ROOT)
    from aerobull_jax import axes

    return axes.markdown() + "\n\nFrom `aerobull_jax/axes.py` (tasks: where a row acts; `all`: every study task)."


def sweep_task2():
    s = _load("figures/sweep_task2/summary.json")
    q = s["tau_peak_quantiles_Nm"]
    r = {k: tuple(v) for k, v in s["ranges"].items()}
    rng = ", ".join(f"{k} {lo:g} to {hi:g}" for k, (lo, hi) in r.items())
    return (f"`figures/sweep_task2` ({s['count']} samples, `aerobull sweep --task task2 "
            + " ".join(f"--{k.replace('_', '-').lower()} {lo:g}:{hi:g}" for k, (lo, hi) in r.items())
            + f" --samples {s['count']}`; {rng}): {s['held']} of {s['count']} pushed and held (flip probability "
            f"{s['flip_probability']:.3f}, slip probability {s['slip_probability']:.3f}, contact lost "
            f"{s['contact_lost_probability']:.3f}); peak joint torque over those {s['held']}: 5/50/95% "
            f"{q['q05']:.3f} / {q['q50']:.3f} / {q['q95']:.3f} N m; compile {s['compile_s']:.0f} s, run "
            f"{s['run_s']:.0f} s on {s['devices']} CPU device(s).")


def task1():
    s = _load("figures/task1/summary.json")
    c = _load("figures/summary.json")["task1_parity"]
    cm = c["c_metrics"]
    rows = [("l when alpha first reaches 89 deg [m]", "l_at_alpha90_m", "0.25", ".3f"),
            ("l* (mean l in Zone 2) [m]", "l_star_m", "0.281", ".4f"),
            ("l at the end of Zone 2 (where it settles) [m]", "l_end_zone2_m", "0.281", ".4f"),
            ("alpha in Zone 2 [deg]", "alpha_zone2_deg", "about 90", ".2f"),
            ("push force in Zone 2 [N]", "push_force_zone2_N", "-", ".2f"),
            ("rise time to 88 deg [s]", "rise_time_s", "-", ".2f"),
            ("tip slide while self-displacing [mm]", "slide_mm", "-", ".2f"),
            ("tip travel (creep) while self-displacing [mm]", "travel_mm", "-", ".2f"),
            ("l at the end of Zone 3 [m]", "l_end_zone3_m", "0", ".4f")]
    out = ["| quantity (mu = 0.5) | seed | MJX (float32) | MuJoCo C (float64) |", "|---|---|---|---|"]
    for name, k, seed, fmt in rows:
        out.append(f"| {name} | {seed} | {f(s.get(k), fmt)} | {f(cm.get(k), fmt)} |")
    out.append("")
    out.append(f"Over the whole run the two engines differ by at most {1e6 * c['max_dl_m']:.1f} um in l and "
               f"{1e6 * c['max_dp_m']:.1f} um in the base position (REPORT: within 0.1 mm). The MJX run took "
               f"{s['compile_s']:.1f} s to compile and {s['run_s']:.2f} s to simulate {s['duration_s']:.0f} s; the C "
               f"engine, with the same jitted controller called from Python every tick, {c['c_run_s']:.1f} s.")
    return "\n".join(out)


def task2():
    s = _load("figures/task2/summary.json")
    out = ["| scenario | plate l [m] | beams [m] | peak abs(tau) [N m] | steady tau1, tau2 [N m] | EE force [N] "
           "| frame force [N] | alpha [deg] | f_g measured [N] |", "|---|---|---|---|---|---|---|---|---|"]
    for k, name, beams in (("a", "(a) displaced CoM", 0.05), ("b", "(b) non-displaced CoM", 0.2)):
        m = s[k]
        out.append(f"| {name} | {m['l_m']:.3f} | {beams:g} | {m['tau_peak_Nm']:.3f} | {m['tau1_Nm']:.3f}, "
                   f"{m['tau2_Nm']:.3f} | {m['ee_force_N']:.2f} | {m['frame_force_N']:.2f} | {m['alpha_deg']:.1f} | "
                   f"{m['f_g_measured_N']:.2f} |")
    out += ["", "How the arm's moment f_C1 l_C is carried (N m, about the front rotors at the frame tip's "
                "height; `moment_budget_Nm` in `figures/task2/summary.json`):", "",
            "| scenario | arm | back thrust | gravity (CoM offset) | tip friction | other | residual | CoM ahead of the "
            "front rotors [mm] | eq. (6)'s f_g [N] |", "|---|---|---|---|---|---|---|---|---|"]
    for k in ("a", "b"):
        m, b = s[k], s[k]["moment_budget_Nm"]
        out.append(f"| ({k}) | {b['arm']:.3f} | {b['back_thrust']:.3f} | {b['gravity']:.3f} | {b['tip_friction']:.3f} "
                   f"| {b['other']:.3f} | {m['residual_Nm']:+.4f} | {1e3 * m['com_ahead_of_front_rotors_m']:.1f} "
                   f"| {m['eq67']['f_g_eq6_N']:.2f} |")
    ratio = s["a"]["tau_peak_Nm"] / s["b"]["tau_peak_Nm"]
    out += ["", f"The peak torque of (a) is {ratio:.2f} of (b)'s. Tip slides during the push: (a) "
                f"{s['a']['slide_push_mm']:.2f} mm, (b) {s['b']['slide_push_mm']:.2f} mm."]
    return "\n".join(out)


def statics_sim():
    s = _load("figures/statics_sim/summary.json")
    e = s["check"]["eq67"]
    held = [r for r in s["rows"] if r["kind"] == "fig8" and r["eq67"] is not None]
    worst = max(held, key=lambda r: abs(r["eq67"]["f_h_rel_err"]))
    fails = ", ".join(f"(l_C {r['l_C_m']:g} m, f_C1 {r['f_C1_N']:g} N)" for r in s["fig8_not_held"])
    typical = sorted(abs(r["eq67"]["f_h_rel_err"]) for r in held)[len(held) // 2]
    return "\n".join([
        "| the eqs. (6)-(7) case: f_C1 = 5 N at l_C = 0.05 m | eq. (6)-(7) | simulated |", "|---|---|---|",
        f"| f_g, the back thrust's vertical part [N] | {e['f_g_eq6_N']:.4f} | {e['f_g_measured_N']:.4f} "
        f"({100 * e['f_g_rel_err']:+.2f}%) |",
        f"| alpha [deg] | {e['alpha_eq67_deg']:.3f} | {e['alpha_measured_deg']:.3f} |",
        f"| f_h = f_C1 + f_C2 [N] (T2 = {e['T2_N']:.3f} N measured) | {e['f_h_eq7_N']:.4f} | "
        f"{e['f_h_measured_N']:.4f} ({100 * e['f_h_rel_err']:+.3f}%) |",
        f"| f_h if the moment were carried some other way (f_g = 0) | {e['f_h_if_f_g_zero_N']:.4f} | |",
        "",
        f"Fig. 8 by simulation: {s['fig8_held']} of {s['fig8_cases']} cases held, and there the measured f_h is "
        f"within {100 * s['fig8_max_rel_dev']:.2f}% of eq. (7) (the largest, at l_C = {worst['l_C_m']:g} m, "
        f"f_C1 = {worst['eq67']['f_C1_N']:.1f} N; the median {100 * typical:.2f}%). The cases that did not hold: "
        f"{fails}. One rollout of {s['fig8_cases'] + 1} vehicles: {s['compile_s']:.0f} s compile, "
        f"{s['run_s']:.0f} s run."])


def sweep():
    s = _load("figures/sweep/summary.json")
    q = s["l_star_quantiles_m"]
    return (f"`figures/sweep` ({s['count']} samples, `aerobull sweep --mu 0.1:1.0 --com-offset-x -0.01:0.01 "
            f"--samples {s['count']}`): flip probability {s['flip_probability']:.3f}; slip probability "
            f"{s['slip_probability']:.3f} (a tip slide above {s['slip_threshold_mm']:g} mm while self-displacing); "
            f"median onset slide {s['slide_onset_mm_median']:.2f} mm; l* quantiles 5/50/95% {q['q05']:.3f} / "
            f"{q['q50']:.3f} / {q['q95']:.3f} m; {s['env_steps_per_s']:,.0f} env-steps/s on "
            f"{s['devices']} CPU device(s), compile {s['compile_s']:.0f} s.")


def tune():
    out = ["| | initial | tuned (default plate) | initial | tuned (`--l-rate 0.1`) |", "|---|---|---|---|---|"]
    a, b = _load("figures/tune/summary.json"), _load("figures/tune_fast_plate/summary.json")
    g = lambda s, w: f"{s[w]['k_alpha']:.3f}, {s[w]['k_alpha_i']:.3f}"  # noqa: E731
    rows = [("k_alpha [m/rad], k_alpha_i [m/(rad s)]", lambda s: g(s, "initial_gains"), lambda s: g(s, "tuned_gains")),
            ("objective", lambda s: f"{s['initial_loss']:.3f}", lambda s: f"{s['final_loss']:.3f} "
             f"({100 * s['loss_reduction']:.0f}% lower)"),
            ("held-out median settle time [s]", lambda s: f(s["settle_time_before_s"], ".2f"),
             lambda s: f(s["settle_time_after_s"], ".2f")),
            ("held-out median rise time to 88 deg [s]", lambda s: f(s["rise_time_before_s"], ".2f"),
             lambda s: f(s["rise_time_after_s"], ".2f")),
            ("held-out median max d - L [mm]", lambda s: f(1e3 * s["over_displacement_before_m"], ".1f"),
             lambda s: f(1e3 * s["over_displacement_after_m"], ".1f")),
            ("held-out flips", lambda s: str(s["flip_count_eval_before"]), lambda s: str(s["flip_count_eval"]))]
    for name, before, after in rows:
        out.append(f"| {name} | {before(a)} | {after(a)} | {before(b)} | {after(b)} |")
    out.append("")
    for s, name in ((a, "default plate"), (b, "fast plate")):
        v = s["implicit_validity"] or {}
        out.append(f"- {name}: {s['train']['samples']} training samples of {s['train']['duration_s']:.0f} s, "
                   f"{len(s['history']['loss']) - 1} adam steps in {s['tune_s']:.0f} s; {s['eval_samples']} held-out "
                   f"samples; gradient vs central differences {s['grad_fd_rel_err']:.1e}; one gradient "
                   f"{s['grad_over_forward']:.2f} x one forward rollout; failure penalty {s['failure_penalty']:g}; "
                   f"unconverged solver steps {v.get('unconverged_steps_total', '-')}, active-set changes in the last "
                   f"gradient {v.get('active_set_changes', '-')} of {v.get('steps', '-')} steps.")
    return "\n".join(out)


def results(name):
    def render():
        return "```\n" + _load(f"experiments/results/{name}").strip() + "\n```"
    return render


def two_rate_check():
    r = _load("experiments/results/two_rate_check.json")
    e, rows = r["engines"], r["early_flips"]
    single = [x["delay_ticks"] for x in rows if x["single_rate"]["flipped"]]
    two = [x["delay_ticks"] for x in rows if x["two_rate"]["flipped"]]
    ticks = lambda v: ", ".join(map(str, v)) or "none"  # noqa: E731
    return (f"`python experiments/two_rate_check.py` (commit {r['commit']}, `experiments/results/two_rate_check.json`): "
            f"MJX against the C engine on the two-rate stack, the default Task 1 with sensor noise, max |dl| "
            f"{e['max_abs_dl_m']:.2g} m and max |dp| {e['max_abs_dp_m']:.2g} m, l* {e['l_star_mjx_m']:.4f} m on MJX and "
            f"{e['l_star_c_m']:.4f} m on C; with a {1e3 * rows[0]['motor_tau_s']:.0f} ms rotor, the first 8 s of Task 1 "
            f"flip at {ticks(single)} ticks of delay on the single-rate stack and at {ticks(two)} on the two-rate one "
            f"(largest pitch on the two-rate stack {max(x['two_rate']['max_pitch_deg'] for x in rows):.1f} deg over "
            f"{rows[0]['delay_ticks']}-{rows[-1]['delay_ticks']} ticks).{_wind_parity(e.get('wind'))}")


def _wind_parity(w) -> str:
    if w is None:  # a result file from before the wind run was added
        return " MJX against C in wind: not measured in this result file."
    return (f" In wind ({w['wind_sigma_m_s']:g} m/s turbulence, {w['wind_x_m_s']:g} m/s mean along x, the same "
            f"drag on both engines): max |dl| {w['max_abs_dl_m']:.2g} m, max |dp| {w['max_abs_dp_m']:.2g} m, "
            f"flipped {w['flipped_mjx']} on MJX and {w['flipped_c']} on C"
            f"{'' if w['ok'] else ' (beyond the 0.1 mm tolerance)'}.")


def two_rate_robust():
    r = _load("experiments/results/two_rate_robust.json")
    a, b = r["stacks"]["single_rate_100Hz"], r["stacks"]["two_rate_500Hz"]
    causes = ", ".join(f"{c} {a['failure_by_cause'][c]:.3f} against {b['failure_by_cause'][c]:.3f}"
                       for c in a["failure_by_cause"])
    return (f"`python experiments/two_rate_robust.py` (commit {r['commit']}, {r['machine']}): the robustness "
            f"study's distribution on both stacks, the same {r['samples']} samples (Saltelli's design at N = "
            f"{r['sobol_base_samples']}, the same motion-capture noise and wind): flip probability "
            f"{a['flip_probability']:.3f} on the single-rate stack and {b['flip_probability']:.3f} on the two-rate "
            f"one; failed before self-displacement {a['failure_before_sd']:.3f} against {b['failure_before_sd']:.3f}; "
            f"by cause, {causes} (`experiments/results/two_rate_robust.json`). Two things change at once here, the "
            f"loop's rate and which readings `delay` acts on; how much each one does is not measured yet.")


def results_md(name):
    """A committed results table (markdown), without its title line."""
    def render():
        if not _exists(f"experiments/results/{name}"):  # said, not hidden: the README names what to run
            return f"Not measured yet: `python experiments/{name.rsplit('.', 1)[0]}.py` writes it."
        lines = _load(f"experiments/results/{name}").strip().splitlines()
        return "\n".join(lines[1:] if lines and lines[0].startswith("# ") else lines).strip()
    return render


def gpu():
    found = _glob("experiments/results/gpu_*.md")
    if not found:
        return ("Not measured yet: no device machine could be started in any session so far (each try is "
                "listed in the closing notes of issue 14).")
    return "\n\n".join(_load(p).strip() for p in found)


def energy():
    s = _load("figures/energy/summary.json")
    out = [f"Hover takes {s['hover_power_W']:.0f} W (the power model above). Pushing {s['push_force_N']:g} N:", "",
           "| wall mu | power at l = 0 [W] | at l* [W] | l* [m] | W per N of push, l* against l = 0 | "
           "weight on tip friction at l* | least power [W], at l [m] |", "|---|---|---|---|---|---|---|"]
    for mu, r in s["per_mu"].items():
        out.append(f"| {mu} | {r['power_at_l0_W']:.0f} | {r['power_at_l_star_W']:.0f} | {r['l_star_m']:.2f} | "
                   f"{r['watts_per_newton_at_l_star']:+.1f} | {100 * r['friction_share_of_weight']:.1f}% | "
                   f"{r['min_power_W']:.0f}, {r['l_at_min_power_m']:.2f} |")
    return "\n".join(out)


def energy_optimal():
    s = _load("figures/energy/summary.json")
    o = s["optimal_posture"]
    hov = o["hover_W"]
    mus = [0.2, 0.5, 0.8]
    out = [f"Prediction of the planar statics (`aerobull_jax/posture.py`, nothing fitted; ratios to hover, "
           f"which the power model's constants do not change): friction loaded to {o['margin']:g} of mu N.", "",
           "| push [N] | l = 0, no friction load | alpha = 90 deg (the seed's) | "
           + " | ".join(f"least, mu {m:g}: power, l [m], alpha [deg], f [N]" for m in mus) + " |",
           "|---|---|---|" + "---|" * len(mus)]
    for key in sorted((k for k in o if k not in ("hover_W", "margin", "mus")), key=float):
        r = o[key]
        cells = []
        for m in mus:
            i = o["mus"].index(m)
            cells.append(f"{r['power_W'][i] / hov:.2f} x, {r['l_m'][i]:.3f}, {r['alpha_deg'][i]:.1f}, "
                         f"{r['f_N'][i]:.1f}")
        out.append(f"| {key} | {r['l_0']['power_W'] / hov:.2f} x | {r['alpha_90']['power_W'] / hov:.2f} x | "
                   + " | ".join(cells) + " |")
    ten, half = o.get("10"), s["per_mu"].get("0.5")
    if ten and half and s["push_force_N"] == 10.0:
        out += ["", f"The closed loop above agrees with the statics where both fly the same posture (10 N, mu 0.5): "
                    f"{half['power_at_l0_W'] / hov:.3f} x hover at l = 0 against {ten['l_0']['power_W'] / hov:.3f} x, "
                    f"and {half['power_at_l_star_W'] / hov:.3f} x at l* against "
                    f"{ten['alpha_90']['power_W'] / hov:.3f} x "
                    f"at alpha = 90 deg."]
    return "\n".join(out)


def robust():
    s = _load("figures/robust/summary.json")
    by = ", ".join(f"{c} {v:.3f}" for c, v in s["failure_by_cause"].items())
    idx = s["sobol"]
    out = [f"{s['count']} samples on Saltelli's design (N = {s['sobol_base_samples']}; "
           f"{', '.join(f'{k} {v[0]:g}..{v[1]:g}' for k, v in s['study_ranges'].items())}): "
           f"flip probability {s['flip_probability']:.3f}, slip probability {s['slip_probability']:.3f}. "
           f"Failed, by cause (share of the {s['failure_sample_size']} samples): {by}; "
           f"{s['failure_before_sd']:.3f} failed before self-displacement began. "
           f"{s['env_steps_per_s']:,.0f} env-steps/s, run {s['run_s']:.0f} s. The factor that matters most "
           f"(the largest total-order index of the flips): **{s['most_important']}**.", "",
           "Sobol' indices (first order S1, total order ST, each with its bootstrap 95% half-interval, "
           f"{s['sobol_resamples']} resamples):", "",
           "| factor | flips S1 | flips ST | slide S1 | slide ST | median l*, lowest / highest quarter [m] "
           "| flips, lowest / highest quarter |", "|---|---|---|---|---|---|---|"]
    pm = lambda e, m: f"{e[m]:.3f} ± {e[m + '_conf']:.3f}" if e else "-"  # noqa: E731
    for k in s["study_ranges"]:
        f, sl, sp = (idx["flipped"] or {}).get(k), (idx["slide_mm"] or {}).get(k), s["spread_by_factor"][k]
        out.append(f"| {k} | {pm(f, 'S1')} | {pm(f, 'ST')} | {pm(sl, 'S1')} | {pm(sl, 'ST')} | "
                   f"{sp['l_star_low_quarter_m']:.3f} / {sp['l_star_high_quarter_m']:.3f} | "
                   f"{sp['flip_low_quarter']:.3f} / {sp['flip_high_quarter']:.3f} |")
    causes = [c for c in idx if c.startswith("failed_") and idx[c]]
    if causes:
        counts = s["failure_counts"]
        rare = ", ".join(f"{c} {m}" for c, m in counts.items() if m and f"failed_{c}" not in idx)
        share = 100 * s["sobol_min_cause_share"]
        out += ["", "Total-order indices of each failure cause (ST ± its half-interval; n: the samples that "
                f"failed by it; a cause of fewer than {share:.0f}% of the samples is counted, not indexed"
                + (f": {rare}" if rare else "") + "):", "",
                "| factor | " + " | ".join(f"{c[7:]} (n = {counts[c[7:]]})" for c in causes) + " |",
                "|---|" + "---|" * len(causes)]
        for k in s["study_ranges"]:
            out.append(f"| {k} | " + " | ".join(pm(idx[c][k], "ST") for c in causes) + " |")
    return "\n".join(out)


def tune_robust():
    s = _load("figures/tune_robust/summary.json")
    return (f"Over the robustness distribution ({s['train']['samples']} training samples, "
            f"{len(s['history']['loss']) - 1} adam steps in {s['tune_s']:.0f} s): gains "
            f"({s['initial_gains']['k_alpha']:.3f}, {s['initial_gains']['k_alpha_i']:.3f}) -> "
            f"({s['tuned_gains']['k_alpha']:.3f}, {s['tuned_gains']['k_alpha_i']:.3f}), objective "
            f"{s['initial_loss']:.3f} -> {s['final_loss']:.3f}. On {s['eval_samples']} held-out samples: flips "
            f"{s['flip_count_eval_before']} -> {s['flip_count_eval']}, median slide {f(s['slide_mm_before'], '.2f')} -> "
            f"{f(s['slide_mm_after'], '.2f')} mm, median settle time {f(s['settle_time_before_s'], '.2f')} -> "
            f"{f(s['settle_time_after_s'], '.2f')} s, median max d - L {f(1e3 * s['over_displacement_before_m'], '.1f')} "
            f"-> {f(1e3 * s['over_displacement_after_m'], '.1f')} mm. The gradient against central differences "
            f"(h = {s['grad_fd']['h']:g}): relative error {s['grad_fd_rel_err']:.3g}. Over this distribution some "
            f"training samples flip, and a flip is a jump of the objective by the failure penalty, which finite "
            f"differences see and a pathwise gradient (zero on a failed sample) does not: the gradient is that "
            f"of the samples that hold, and the held-out flips are the check.")


def gate():
    s = _load("figures/gate/summary.json")
    out = ["| sensor noise S | gate | median decision time [s] | samples with a false trigger | false-trigger time, "
           "mean [s] | flips |", "|---|---|---|---|---|---|"]
    for r in s["rows"]:
        out.append(f"| {r['sensor_noise']:g} | {r['gate']} | {f(r['gate_delay_s_median'], '.2f')} | "
                   f"{r['false_trigger_samples']} of {r['samples']} | {r['false_gate_s_mean']:.3f} | {r['flips']} |")
    return "\n".join(out)


def attribution():
    rows = _load("experiments/results/realism_attribution.json")
    base = rows["ideal"]
    cols = (("l_at_alpha89_m", "Task 1: l at 89 deg [m]", 1e3, "mm"), ("l_star_m", "Task 1: l* [m]", 1e3, "mm"),
            ("tau_peak_b_Nm", "Task 2 (b): peak torque [N m]", 1.0, "N m"),
            ("tau_peak_a_Nm", "Task 2 (a): peak torque [N m]", 1.0, "N m"))
    out = ["| vehicle | " + " | ".join(c[1] for c in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, r in rows.items():
        cells = []
        for k, _, scale, unit in cols:
            d = scale * (r[k] - base[k])
            cells.append(f"{r[k]:.4f}" if name == "ideal" else f"{r[k]:.4f} ({d:+.{1 if unit == 'mm' else 3}f} {unit})")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n\nFrom `python experiments/realism_attribution.py`: one part of the realism at a time."


def gradcheck_rev():
    c = _load("experiments/results/gradcheck_x64_rev.json")["checks"][0]
    return (f"Reverse mode end to end (`python experiments/gradcheck_x64.py rev`, float64, h = {c['h']:g}, at "
            f"(k_alpha, k_alpha_i) = ({c['gains'][0]:g}, {c['gains'][1]:g})): relative error "
            f"{100 * c['rel_err']:.2f}% against central differences. It is not in the suite: its compile "
            f"alone takes 1.5 minutes of a CI core. The suite checks its one-step derivative (the "
            f"transpose of the forward one, at the full solver iterations).")


def identify():
    v = _load("experiments/results/identify_validation.json")
    s = _load("figures/identify/summary.json")
    t = v["table"]
    out = [f"Validation (`python experiments/identify_validation.py`): {v['vehicles']} vehicles with hidden "
           f"parameters drawn from seed {v['seed']}, each flying the probe on the MuJoCo C engine with the "
           "documented sensor noise in the loop and in the log, each identified on MJX without the truth:", "",
           "| parameter | identifiable | median \\|error\\| | largest \\|error\\| | 95% interval holds the truth | "
           "plain Gauss-Newton interval holds it |", "|---|---|---|---|---|---|"]
    for k, r in t.items():
        unit = s["units"].get(k, "")
        g = lambda x: "-" if x is None else f"{x:.3g} {unit}"  # noqa: E731
        pct = lambda x: "-" if x is None else f"{100 * x:.0f}%"  # noqa: E731
        out.append(f"| {k} | {r['identifiable']} of {r['of']} | {g(r['median_abs_error'])} | "
                   f"{g(r['max_abs_error'])} | {pct(r['coverage_95'])} | {pct(r['coverage_95_laplace'])} |")
    out += ["", f"Pooled over the identifiable parameters, the 95% interval holds the truth "
            f"{100 * v['coverage_95_pooled']:.1f}% of the time; the median CoM-offset error is "
            f"{1e3 * v['com_offset_median_abs_error_m']:.3f} mm (the acceptance asks for 2 mm and 90%). "
            "Friction is reported not identifiable on every probe: nothing touches the wall.", "",
            f"The figure's run (`aerobull identify figures/probe/probe_trace.npz`, alone on this project's 2-core "
            f"CPU): compile {s['compile_s']:.0f} s, fit {s['run_s']:.0f} s "
            f"({s['lm_steps'][0]} Levenberg-Marquardt steps, then {s['lm_steps'][1]} Gauss-Newton; "
            f"{s['windows']['count']} open-loop windows of {s['windows']['ticks']} ticks on the roll axis, "
            f"whose roll residual is {1e3 * s['residual_rms']['window roll [rad]']:.2f} mrad RMS against the "
            f"sensor's 3.5), Newey-West window "
            f"{s['hac_bandwidth_samples']} samples; the whole job {s['job_s']:.0f} s "
            f"({'within' if s['job_s'] <= 120 else 'over'} the 2 minutes the issue allows; the interpreter's "
            "start and the imports before the job add a few seconds)."]
    return "\n".join(out)


def sensitivities():
    import numpy as np

    sys.path.insert(0, ROOT)
    from aerobull_jax.params import Params

    p = Params()
    t = _load_npz("figures/sweep_sensitivities/sweep.npz")
    ok = ~t["flipped"]
    hi, lo = ok & (t["mu"] >= 0.3), ok & (t["mu"] < 0.3)
    med = lambda k, m: float(np.median(t[k][m]))  # noqa: E731
    return (f"On the figure's sweep ({int(ok.sum())} of {len(ok)} samples held; {int(hi.sum())} at mu >= 0.3): "
            f"a millimetre of CoM offset forward along x moves l* back by "
            f"{-med('d_l_star_m_d_com_offset_x', hi):.2f} mm and l at 89 deg by "
            f"{-med('d_l_at_alpha90_m_d_com_offset_x', hi):.2f} mm (medians at mu >= 0.3; the quasi-static ratio "
            f"(m - m_S) / m_S is {(p.m - p.m_S) / p.m_S:.2f}). Friction: d l* / d mu is "
            f"{1e3 * med('d_l_star_m_d_mu', hi):+.1f} mm per unit of mu at mu >= 0.3 and "
            f"{1e3 * med('d_l_star_m_d_mu', lo):+.1f} mm below (medians; measured, not explained here).")


def sensitivity_check():
    s = _load("experiments/results/sensitivity_check.json")
    worst = max(s["checks"], key=lambda c: abs(c["ad"] - c["fd"]) / max(abs(c["fd"]), s["floor"][c["param"]]))
    return (f"`python experiments/sensitivity_check.py` (measured at commit {s['commit']}, {s['machine']}, "
            f"{s['wall_s']:.0f} s): {s['count'] - s['failed']} of {s['count']} derivatives "
            f"({len(s['points'])} points x {', '.join(s['params'])} x 3 metrics, {s['duration_s']:.0f} s runs, "
            f"{s['flipped']} flipped) within 2% of central differences or of the floor; the worst is "
            f"{100 * s['worst_rel_err']:.2f}% (d {worst['metric']} / d {worst['param']} at {tuple(worst['point'])}: "
            f"{worst['ad']:.4g} against {worst['fd']:.4g}).")


def energy_posture():
    a = _load("figures/energy_posture/summary.json")
    b = _load("figures/energy_posture_overestimated/summary.json")
    o = a["optimum"]
    lines = [f"Closed loop (`aerobull task1 --posture energy --push {a['push_N']:g} --mu-assumed {a['mu_assumed']:g}`, "
             f"wall mu {a['mu']:g}, margin {a['margin']:g}; the realistic vehicle, one run each; the slip watch on the "
             f"{a.get('slip_sensor', 'motion capture')}, the wall contact's impratio {a.get('impratio') or 10:g}; power averaged over "
             f"t = {a['power_window_s'][0]:.1f}-{a['power_window_s'][1]:.1f} s, the push's last {a['power_window_s'][1] - a['power_window_s'][0]:.0f} s):",
             "", "| | statics | closed loop |", "|---|---|---|",
             f"| plate at home (l = 0, no lean) [W] | {a['power_l0_statics_W']:.0f} | {a['power_l0_W']:.0f} |",
             f"| energy posture (l = {o['l_m']:.3f} m, alpha {o['alpha_deg']:.1f} deg, lean {o['friction_load_N']:.1f} N) [W] "
             f"| {o['power_W']:.0f} | {a['power_W']:.0f} ({100 * a['power_vs_optimum']:+.1f}%) |",
             f"| saved against l = 0 [W] | {a['power_l0_statics_W'] - o['power_W']:.0f} | {a['saving_vs_l0_W']:.0f} "
             f"({100 * a['saving_share_of_optimum']:.0f}% of the statics' saving) |",
             f"| friction the wall carries [N] | {o['friction_load_N']:.2f} | {a['friction_carried_N']:.2f} |",
             f"| tip travel along the wall, creep included [mm] | - | {a['travel_mm']:.2f} |", "",
             f"With friction overestimated twice (`--mu-assumed {b['mu_assumed']:g}` on the same wall, no probe): the "
             f"posture asks {b['optimum']['friction_load_N']:.1f} N of a wall that holds {b['mu'] * b['push_N']:.1f}; the "
             f"slip watch {'took the lean back' if b['lean_unloaded'] else 'did not act'} and sent the plate home, after "
             f"{b['travel_mm']:.2f} mm of tip travel; "
             + ("no flip, no contact loss." if not (b["flipped"] or b["contact_lost"]) else f"failed: {b['fail_cause']}.")]
    return "\n".join(lines)


def energy_probe():
    """The friction probe: the committed run (figures/energy_posture_probe) and the closed-loop check
    over walls and seeds: at 10 N (where its bias was calibrated), at 5 and 15 N (held out), and at
    10 N with the contact's creep ablated (friction_probe_check*.json)."""
    import numpy as np

    a = _load("figures/energy_posture_probe/summary.json")
    o, t = a["optimum"], a["optimum_true_mu"]
    if o is None:  # the probe did not finish: nothing was flown after it
        out = [f"One run (`aerobull task1 --posture energy --push {a['push_N']:g}`, wall mu {a['mu']:g}): "
               f"{a['mu_source']}.", ""]
    else:
        out = [f"One run (`aerobull task1 --posture energy --push {a['push_N']:g}`, wall mu {a['mu']:g}, margin "
               f"{a['margin']:g}; the slip sensed by the {a.get('slip_sensor', 'motion capture')}, the wall contact's "
               f"impratio {a.get('impratio') or 10:g}): the probe measured mu {a['mu_estimate']:.3f} +- {a['mu_sd']:.3f} (sd), lower bound "
               f"{a['mu_lower']:.3f}, and ended at t = {a['probe_end_s']:.1f} s; the posture then flown (l = {o['l_m']:.3f} m, "
               f"lean {o['friction_load_N']:.2f} N, against {t['friction_load_N']:.2f} N at the wall's true mu) took "
               f"{a['power_W']:.0f} W, {100 * a['power_vs_optimum']:+.1f}% of its statics optimum and "
               f"{100 * (a['power_W'] / t['power_W'] - 1):+.1f}% of the optimum at the true mu; the plate at home took "
               f"{a['power_l0_W']:.0f} W. The tip travelled {a['travel_mm']:.2f} mm along the wall; "
               + ("no flip, no contact loss, the lean held." if a["fail_cause"] == "none" and not a["lean_unloaded"] else
                  f"lean unloaded {a['lean_unloaded']}, failure: {a['fail_cause']}."), ""]
    cal = _load("experiments/results/friction_probe_check.json")
    raw = np.array([r["raw_ratio"] - 1 for r in cal["flights"] if r["raw_ratio"] is not None])
    out += [f"The seed's sensors' probe (the velocity CUSUM, `odometer` 0), calibrated at 10 N: the estimate's "
            f"error before its correction, over the {len(raw)} flights of the first table, was {100 * raw.mean():+.1f}% on average with an sd of {100 * raw.std(ddof=1):.1f}% "
            f"(from {100 * raw.min():+.1f}% to {100 * raw.max():+.1f}%); the probe divides by "
            f"1 + BIAS = {1 + cal['bias']:.3f} and adds REL_SD = {100 * cal['rel_sd']:.1f}% to its sd. "
            "The pushes of 5 and 15 N are held out (prediction).", ""]
    for name, what in (("friction_probe_check", "10 N, the MJCF's contact (impratio 10); calibrated"),
                       ("friction_probe_check_push5", "5 N, held out; prediction"),
                       ("friction_probe_check_push15", "15 N, held out; prediction"),
                       ("friction_probe_check_impratio100", "10 N, the creep's ablation: impratio 100")):
        d = _load(f"experiments/results/{name}.json")
        rows = d["flights"]
        out += [f"{what} ({len(rows)} flights: {d['seeds']} noise seeds on each of walls of mu "
                f"{', '.join(f'{m:g}' for m in sorted({r['mu'] for r in rows}))}):", "",
                "| wall mu | estimate's error, median (range) | lower bound under mu | within 2 sd | travel at the "
                "probe's end, median (max) [mm] | travel at the end, median (max) [mm] | lean unloaded | failed |",
                "|---|---|---|---|---|---|---|---|"]
        for mu in sorted({r["mu"] for r in rows}):
            g = [r for r in rows if r["mu"] == mu]
            # a censored estimate is a lower bound (the wall held the whole path), not an error
            err = [100 * (r["mu_estimate"] / mu - 1) for r in g if r["mu_estimate"] is not None and not r["mu_censored"]]
            cens = [r["mu_estimate"] for r in g if r["mu_censored"]]
            cen = len(cens)
            cov = [r["covered"] for r in g if r["covered"] is not None]
            tp = [r["travel_at_probe_end_mm"] for r in g if r["travel_at_probe_end_mm"] is not None]
            te = [r["travel_mm"] for r in g]
            e = (f"{np.median(err):+.1f}% ({min(err):+.1f} to {max(err):+.1f})" if err else "-") + \
                (f"; {cen} censored: mu >= {min(cens):.3f}" if cen else "")
            tps = f"{np.median(tp):.2f} ({max(tp):.2f})" if tp else "-"
            out.append(f"| {mu:g} | {e} | {sum(r['lower_below_mu'] for r in g)}/{len(g)} | "
                       f"{sum(cov)}/{len(cov)} | {tps} | {np.median(te):.2f} ({max(te):.2f}) | "
                       f"{sum(r['unloaded'] for r in g)}/{len(g)} | {sum(r['fail_cause'] != 'none' for r in g)}/{len(g)} |")
        te = np.array([r["travel_mm"] for r in rows])
        out += ["", f"Travel at the end at most 2 mm: {int(np.sum(te <= 2.0))} of {len(rows)} flights.", ""]
    return "\n".join(out).rstrip()


def energy_study():
    """The energy posture with mu probed on board, over walls and pushes (figures/energy_study)."""
    d = _load("figures/energy_study/summary.json")
    out = [f"`aerobull energy --posture energy`: {d['flights']} flights in one batch (the realistic vehicle, its "
           f"sensor noise; margin {d['margin']:g}; one noise seed; the study task's sensing and contact, as its Monte "
           f"Carlo: {_energy_contact()}). Power averaged over the push's last "
           f"{d['window_s']:g} s; the seed's posture is the statics' (alpha = 90 deg). Minutes of pushing per battery: "
           f"{100 * d['battery_usable']:.0f}% of {d['battery_Wh']:g} Wh drawn. Kind: prediction (the probe's bias "
           "correction is calibrated at 10 N).", "",
           "| push [N] | wall mu | mu probed | power [W] | l = 0 [W] | saved against l = 0 | against alpha = 90 deg | "
           "minutes: energy / l = 0 / alpha = 90 | tip travel [mm] | lean taken back | failed |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        est = "-" if r["mu_estimate"] is None else (">= " if r["mu_censored"] else "") + f"{r['mu_estimate']:.3f}"
        out.append(f"| {r['push_N']:g} | {r['mu']:g} | {est} | {r['power_W']:.0f} | {r['power_l0_W']:.0f} | "
                   f"{100 * r['saving_vs_l0']:+.1f}% | {100 * r['saving_vs_alpha90']:+.1f}% | "
                   f"{r['endurance_min']:.2f} / {r['endurance_l0_min']:.2f} / {r['endurance_alpha90_min']:.2f} | "
                   f"{r['travel_mm']:.2f} | {'yes' if r['lean_unloaded'] else 'no'} | {r['fail_cause']} |")
    return "\n".join(out)


def _energy_contact() -> str:
    """How the committed energy study sensed the slip and which wall contact it flew (its held-out
    sweep's record and table)."""
    import numpy as np

    rec = _load("figures/energy_study/heldout/study.json")["record"]
    z = _load_npz("figures/energy_study/heldout/sweep.npz")
    odo = np.unique(z["odometer"]) if "odometer" in z else np.array([0.0])
    sensed = {(1.0,): "the tip odometer", (0.0,): "the motion capture"}.get(tuple(odo), "the odometer in some samples")
    imp = rec.get("impratio")
    return (f"the slip sensed by {sensed}, on a wall contact of impratio "
            f"{'10 (the MJCF' + chr(39) + 's)' if imp is None else f'{imp:g}'}")


def energy_mc():
    """The energy posture's Monte Carlo: the margin sweep and the held-out draw by mu band
    (figures/energy_study/summary.json's monte_carlo)."""
    d = _load("figures/energy_study/summary.json")["monte_carlo"]
    pct = lambda x: "-" if x is None else f"{100 * x:+.1f}%"  # noqa: E731
    f2 = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
    runs = d["runs"]
    where = {r["platform"] for r in runs.values()}
    ranges = ", ".join(f"{k} [{lo:g}, {hi:g}]" for k, (lo, hi) in d["ranges"].items())
    out = [f"Each sample a vehicle and wall drawn uniformly from {ranges}, pushing {d['push_N']:g} N with the probe "
           f"and the lean, and with the plate at home on the same vehicle, noise and wind; {_energy_contact()}. Run on "
           f"{' and '.join(sorted(where))} ({runs['margins']['count']} + {runs['heldout']['count']} flights; "
           f"{runs['margins']['run_s'] + runs['heldout']['run_s']:.0f} s of running, "
           f"{(runs['margins']['compile_s'] or 0) + (runs['heldout']['compile_s'] or 0):.0f} s of compiling). "
           "Kind: prediction; the margin is calibrated (chosen on the first draw, below, and reported on the "
           "second). A failure (a flip, a non-finite state or the wall lost) is the lean's when the sample fails "
           "with it and flies without it. The saving's statistics are over n, the samples where both flights "
           "flew; the lower bound's over the probes that finished.", "",
           f"**The margin sweep** ({d['margin_samples']} samples, seed {d['seed']}; chosen: {d['choice']}):", "",
           "| margin | saved against l = 0, median (5%-95%) | lower bound under mu | travel <= "
           f"{d['travel_max_mm']:g} mm | travel, median / 99% [mm] | lean taken back | failed by the lean |",
           "|---|---|---|---|---|---|---|"]
    for r in d["margin_sweep"]:
        n = r["samples"]
        mark = " (chosen)" if r["margin"] == d["margin_chosen"] else ""
        out.append(f"| {r['margin']:g}{mark} | {pct(r['saving_vs_l0_median'])} ({pct(r['saving_vs_l0_q05'])} to "
                   f"{pct(r['saving_vs_l0_q95'])}; n {r['n_saving']}) | {r['lower_below_mu']}/{r['probe_done']} | "
                   f"{r['travel_within_max']}/{n} | "
                   f"{f2(r['travel_median_mm'])} / {f2(r['travel_q99_mm'])} | {r['lean_unloaded']}/{n} | "
                   f"{r['lean_failures']}/{n} |")
    out += ["", f"**Held out** ({d['samples']} samples, seed {d['heldout_seed']}), every margin, all bands:", "",
            "| margin | saved against l = 0, median (5%-95%) | lower bound under mu | travel <= "
            f"{d['travel_max_mm']:g} mm | travel, median / 99% [mm] | lean taken back | failed by the lean | "
            "failed without it |", "|---|---|---|---|---|---|---|---|"]
    for m in d["heldout_margins"]:
        b = d["heldout"][f"{m:g}"][-1]
        n = b["samples"]
        mark = " (chosen)" if m == d["margin_chosen"] else ""
        out.append(f"| {m:g}{mark} | {pct(b['saving_vs_l0_median'])} ({pct(b['saving_vs_l0_q05'])} to "
                   f"{pct(b['saving_vs_l0_q95'])}; n {b['n_saving']}) | {b['lower_below_mu']}/{b['probe_done']} | "
                   f"{b['travel_within_max']}/{n} | "
                   f"{f2(b['travel_median_mm'])} / {f2(b['travel_q99_mm'])} | {b['lean_unloaded']}/{n} | "
                   f"{b['lean_failures']}/{n} | {b['failures_l0']}/{n} |")
    m = d["margin_chosen"]
    rows = d["heldout"][f"{m:g}"]
    out += ["", f"**Held out, by wall**, at the chosen margin {m:g}:", "",
            "| wall mu | samples | saved against l = 0, median (5%-95%) | against alpha = 90 deg | minutes: "
            "lean / l = 0 / alpha = 90 | lower bound under mu | travel <= "
            f"{d['travel_max_mm']:g} mm | travel, median / 99% [mm] | beside it, slide at the cone's limit, median / 99% [mm] | "
            "lean taken back | failed by the lean |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for b in rows:
        n = b["samples"]
        band = "all" if b["band"] == "all" else f"{b['band'][0]:g}-{b['band'][1]:g}"
        mins = ("-" if b["endurance_min_median"] is None else
                f"{b['endurance_min_median']:.2f} / {b['endurance_l0_min_median']:.2f} / "
                f"{b['endurance_alpha90_min']:.2f}")
        out.append(f"| {band} | {n} | {pct(b['saving_vs_l0_median'])} ({pct(b['saving_vs_l0_q05'])} to "
                   f"{pct(b['saving_vs_l0_q95'])}; n {b['n_saving']}) | {pct(b['saving_vs_alpha90_median'])} | {mins} | "
                   f"{b['lower_below_mu']}/{b['probe_done']} | {b['travel_within_max']}/{n} | {f2(b['travel_median_mm'])} / "
                   f"{f2(b['travel_q99_mm'])} | {f2(b.get('slide_median_mm'))} / {f2(b.get('slide_q99_mm'))} | "
                   f"{b['lean_unloaded']}/{n} | {b['lean_failures']}/{n} |")
    causes = {}
    for mm_ in d["heldout_margins"]:
        for k, v in d["heldout"][f"{mm_:g}"][-1]["failures_with_lean_by_cause"].items():
            causes[k] = causes.get(k, 0) + v
    out += ["", "Failures with the lean, by cause, over every held-out margin: "
            + (", ".join(f"{k} {v}" for k, v in sorted(causes.items())) if causes else "none") + "."]
    return "\n".join(out)


def identify_claims():
    """What holds against the peer's best window, parameter by parameter (identify_peer.json), and
    where the CoM error comes from (identify_bias.json): the prose's numbers, rendered."""
    d = _load("experiments/results/identify_peer.json")
    b = _load("experiments/results/identify_bias.json")["table"]
    mm, g, ms = (lambda x: f"{1e6 * x:.3g} um"), (lambda x: f"{1e3 * x:.2g} g"), (lambda x: f"{1e3 * x:.2g} ms")
    fmt = {"com_offset_x": mm, "com_offset_y": mm, "plate_mass_error": g, "extra_mass": g, "motor_tau": ms}
    out = ["What holds against the peer's best, parameter by parameter (the table's last column), and nothing "
           "more:", ""]
    for k, f in fmt.items():
        o, p = d["ours"][k], d["peer_best"][k]
        at = "at or below" if o["median_abs_error"] <= p["median_abs_error"] else "above"
        where = f"{p['window']} ticks" + (", the tick-mean controls" if p.get("controls") == "ctrl_mean" else "")
        out.append(f"- `{k}`: ours {f(o['median_abs_error'])}, {at} the peer's best ({f(p['median_abs_error'])} at "
                   f"{where}); the 95% interval holds the truth on {100 * o['coverage_95']:.0f}% of "
                   f"ours (of {o['coverage_n']}) and {100 * p['coverage_95']:.0f}% of the peer's there.")
    t = d["timing"]
    peer_s = t["peer_median_s"]
    best_s = [peer_s[d["peer_best"][k].get("setting", str(d["peer_best"][k]["window"]))] for k in fmt]
    out.append(f"- time per vehicle after the compile: ours {t['ours_median_s']:.1f} s one trace at a time, "
               f"{t['ours_batch_per_vehicle_s']:.1f} s in a batch of {d['vehicles']}; the peer "
               f"{min(peer_s.values()):.1f} to {max(peer_s.values()):.1f} s by setting, {min(best_s):.1f} to "
               f"{max(best_s):.1f} s at the settings of its best. End to end for the "
               f"{d['vehicles']} vehicles, compile included: ours {t['ours_batch_compile_s'] + t['ours_batch_s']:.0f} s "
               f"in one batch; the peer {min(t['peer_total_s'].values()):.0f} to "
               f"{max(t['peer_total_s'].values()):.0f} s by setting (it needs no compile).")
    x, y = b["loop"]["com_offset_x"], b["loop"]["com_offset_y"]
    ex, ey = b["exact"]["com_offset_x"], b["exact"]["com_offset_y"]
    lx, ly = b["log"]["com_offset_x"], b["log"]["com_offset_y"]
    tau, tau_loop = b["exact"]["motor_tau"], b["loop"]["motor_tau"]
    abl = "exact, re-run's IMU without delay"
    tau_nd = b[abl]["motor_tau"]
    nw = b["loop, closed loop only (no windows)"]
    out += ["", "From the three kinds of noise (the table below): under the validation's noise (loop) each CoM "
            f"offset's mean error is {abs(x['mean_error']) / x['mean_error_se']:.1f} and "
            f"{abs(y['mean_error']) / y['mean_error_se']:.1f} of its standard errors from zero; the errors' spread is "
            f"{mm(ex['error_sd'])} and {mm(ey['error_sd'])} (x, y) with no noise at all, {mm(lx['error_sd'])} and "
            f"{mm(ly['error_sd'])} with noise in the log only, and {mm(x['error_sd'])} and {mm(y['error_sd'])} with "
            f"it in the loop. With the flight's IMU delay in the re-run, the rotor lag's error on the exact traces "
            f"is {1e3 * tau['mean_error']:+.2g} ± {1e3 * tau['mean_error_se']:.2g} ms; under the noise in the loop "
            f"it is {1e3 * tau_loop['mean_error']:+.2g} ± {1e3 * tau_loop['mean_error_se']:.2g} ms "
            f"({tau_loop['mean_error'] / tau_loop['mean_error_se']:.1f} standard errors). Re-run with no IMU delay "
            f"(the rows so named), the exact traces' rotor-lag error is {1e3 * tau_nd['mean_error']:+.2g} ± "
            f"{1e3 * tau_nd['mean_error_se']:.2g} ms and the masses' spread "
            f"{g(b[abl]['plate_mass_error']['error_sd'])} and {g(b[abl]['extra_mass']['error_sd'])}, against "
            f"{g(b['exact']['plate_mass_error']['error_sd'])} and {g(b['exact']['extra_mass']['error_sd'])} with it. "
            f"Without the open-loop windows (the closed loop alone, on the validation's traces) com_offset_y's "
            f"errors spread {mm(nw['com_offset_y']['error_sd'])} and its interval holds the truth on "
            f"{100 * nw['com_offset_y']['coverage_95']:.0f}% (of {nw['com_offset_y']['n']}); with them "
            f"{mm(y['error_sd'])} and {100 * y['coverage_95']:.0f}%."]
    return "\n".join(out)


BLOCKS = {"sensitivity_check": sensitivity_check, "bench_inputs": results("bench_inputs_cpu2.txt"), "axes": axes_table, "sweep_task2": sweep_task2, "identify": identify, "energy": energy, "energy_optimal": energy_optimal, "robust": robust, "tune_robust": tune_robust, "gate": gate, "report": report, "reproduce_time": reproduce_time, "params": params, "task1": task1, "task2": task2,
          "statics_sim": statics_sim, "sweep": sweep, "tune": tune, "gpu": gpu, "gradcheck_rev": gradcheck_rev, "attribution": attribution,
          "bench_cpu": results("bench_cpu_2core.txt"), "bench_grad": results("bench_grad_cpu2.txt"),
          "bench_cli": results("bench_cli_cpu2.txt"), "identify_peer": results_md("identify_peer.md"),
          "identify_windows": results_md("identify_windows.md"),
          "identify_bias": results_md("identify_bias.md"), "identify_claims": identify_claims,
          "safe_limit": results_md("safe_limit.md"),
          "identify_compare": results_md("identify_compare.md"), "sensitivities": sensitivities,
          "stability_margins": results_md("stability_margins.md"), "energy_cost": results_md("energy_cost.md"),
          "sd_law_compare": results_md("sd_law_compare.md"), "two_rate_robust": two_rate_robust, "two_rate_check": two_rate_check, "cone_compare": results_md("cone_compare.md"),
          "energy_posture": energy_posture, "energy_probe": energy_probe,
          "energy_study": energy_study, "energy_mc": energy_mc, "lean_tune": results_md("lean_tune.md"),
          "contact_creep": results_md("contact_creep.md"),
          "probe_slip_onset": lambda: results_md("probe_slip_onset.md")() + "\n\nAt impratio 100:\n\n"
          + results_md("probe_slip_onset_impratio100.md")(),
          "odometer_check": lambda: results_md("friction_probe_check_odometer_impratio100.md")() + "\n\nOn the MJCF's "
          "contact (impratio 10), held out:\n\n" + results_md("friction_probe_check_odometer_impratio10.md")(),
          "energy_mc_impratio": results_md("energy_mc_impratio.md"),
          # each run's title (its device) kept, as a bold line
          "precision_check": lambda: "\n\n".join(
              "**" + _load(f"experiments/results/{f}").splitlines()[0][2:] + "**\n\n" + results_md(f)()
              for f in ("precision_check_gpu.md", "precision_check_cpu.md") if _exists(f"experiments/results/{f}"))}


def render(text: str) -> str:
    def sub(m):
        name = m.group(2)
        if name not in BLOCKS:
            raise KeyError(f"README block {name!r} has no renderer")
        return m.group(1) + BLOCKS[name]().rstrip() + "\n" + m.group(4)
    return BLOCK.sub(sub, text)


def main(check=False):
    global SOURCE
    SOURCE = "git" if check else "worktree"
    path = os.path.join(ROOT, "README.md")
    with open(path) as fh:
        text = fh.read()
    new = render(text)
    if check:
        if new != text:
            print("README.md is stale: run python experiments/readme.py", file=sys.stderr)
            return 1
        return 0
    with open(path, "w") as fh:
        fh.write(new)
    print(f"wrote {len(BLOCK.findall(new))} blocks to README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main("--check" in sys.argv[1:]))
