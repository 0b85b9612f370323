"""Turn the files of ``experiments/gpu_bench.sh`` into ``experiments/results/gpu_<card>.md``, and the
README's GPU block (``experiments/readme.py``'s ``gpu`` block: every ``gpu_*.md`` of the results).

    python experiments/gpu_report.py DIR [DIR ...]   # the folders device-tool calls brought back

Every number is read from the JSON and logs the benchmark wrote; the card is named with every
table. Ratios are between rows measured in the same device call.
"""

from __future__ import annotations

import glob
import json
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(path):
    with open(path) as f:
        return json.load(f)


def _gib(x):
    return "-" if x is None else f"{x / 2**30:.2f}"


def _rate(r):
    return f"{r['env_steps_per_s'] / 1e6:.2f}M"


def _runs(r):
    return ", ".join(f"{t:.2f}" for t in r.get("runs_s", []))


def _card(doc):
    return f"{doc['device_kind']} (jax {doc['jax']}, mujoco {doc.get('mujoco', '?')})"


def _lines(path):
    return open(path).read().replace("\r", "\n").splitlines()


# ----------------------------------------------------------------------------- whole episodes
def full_table(doc):
    """The whole-episode table: per B the sweep's closed loop, the recording closed loop and the
    bare replay, the bare step's rate over the closed loop's, and the memory of each."""
    rows = [r for r in doc["rows"]]
    out = [f"Card: {_card(doc)}. Whole Task 1 episodes: {rows[0]['steps'] if rows else '?'} physics steps (at 2 ms: "
           "approach, press, self-displacement) over the study of the 100,000-sample sweep (mu 0.1..1, "
           "com_offset_x +-1 cm, motor_tau 0.01..0.08 s, sensor_noise 0..3). Each program compiled once; calls "
           "under 20 s got a warm-up and the median of 2 timed calls, longer ones one timed call, no warm-up.",
           "",
           "| B | row | env-steps/s | timed calls s | compile s | XLA program GiB | peak GiB | flipped |",
           "|---|---|---|---|---|---|---|---|"]
    names = {"closed": "closed loop (the sweep's program)", "record": "closed loop recording its controls",
             "bare": "`mjx.step` replaying those controls"}
    for B in sorted({r["B"] for r in rows}):
        for role in ("closed", "record", "bare"):
            for r in [r for r in rows if r["B"] == B and r.get("role") == role]:
                if "error" in r or "skipped" in r:
                    out.append(f"| {B} | {names[role]} | {r.get('error') or r.get('skipped')} | | | | | |")
                    continue
                peak = _gib(r["peak_bytes"]) + ("" if r.get("peak_isolated") else " (process so far)")
                out.append(f"| {B} | {names[role]} | {r['env_steps_per_s']:,.0f} | {_runs(r)} | {r['compile_s']:.0f} | "
                           f"{_gib(r['program_bytes'])} | {peak} | {r.get('flipped', r.get('done', ''))} |")
    out.append("")
    out.append("| B | closed loop env-steps/s | bare env-steps/s | closed / bare | replay: final base within 1 mm "
               "(1 cm) of the recorded run | closed-loop flips | samples reaching Zone 2 |")
    out.append("|---|---|---|---|---|---|---|")
    for B in sorted({r["B"] for r in rows}):
        c = next((r for r in rows if r["B"] == B and r.get("role") == "closed" and "run_s" in r), None)
        b = next((r for r in rows if r["B"] == B and r.get("role") == "bare" and "run_s" in r), None)
        if c is None:
            continue
        rep = b.get("replay") if b else None
        rep_s = (f"{100 * rep['within_1mm']:.1f}% ({100 * rep['within_1cm']:.1f}%) of {rep['compared']}; median "
                 f"{1e3 * rep['dp_median_m']:.3g} mm, max {1e3 * rep['dp_max_m']:.3g} mm") if rep and rep["compared"] else "-"
        out.append(f"| {B} | {c['env_steps_per_s']:,.0f} | {'-' if b is None else format(b['env_steps_per_s'], ',.0f')} | "
                   f"{'-' if b is None else format(c['env_steps_per_s'] / b['env_steps_per_s'], '.2f')} | {rep_s} | "
                   f"{c['flipped']} | {c.get('zone2', '-')} |")
    return "\n".join(out)


def short_table(doc):
    """Issue 14's table (4 s episodes), as its results file has it."""
    out = [f"Card: {doc['device_kind']} (jax {doc['jax']}); {doc['seconds']:g} s of Task 1 per environment, "
           "compile once, warm-up, then timed" + (f"; XLA_FLAGS `{doc['xla_flags']}`" if doc["xla_flags"] else ""),
           "", "| variant | B | env-steps/s | run s | compile s | XLA program GiB | peak GiB | flipped |",
           "|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        if "error" in r or "skipped" in r:
            out.append(f"| {r['variant']} {r.get('tag', '')} | {r['B']} | failed: {(r.get('error') or r.get('skipped'))[:80]} "
                       "| | | | | |")
            continue
        out.append(f"| {r['variant']} {r.get('tag', '')} | {r['B']} | {r['env_steps_per_s']:,.0f} | {r['run_s']:.2f} | "
                   f"{r['compile_s']:.0f} | {_gib(r['program_bytes'])} | {_gib(r['peak_bytes'])} | {r['flipped']} |")
    return "\n".join(out)


# ----------------------------------------------------------------------------- explore
WHAT = {"default": "baseline (Newton, 20 iterations, 10 line-search steps, tolerance 1e-8)",
        "ls4": "4 line-search iterations", "it4": "at most 4 solver iterations", "it1": "1 solver iteration",
        "tol6": "tolerance 1e-6", "unroll5": "the 5 physics steps of a tick unrolled",
        "floor": "the 4 foot/floor pairs kept (what pruning them saves)",
        "quiet": "the realistic program, sensor noise 0 (still drawn)",
        "ideal": "the idealized vehicle's own program"}


def explore_table(doc):
    rows = [r for r in doc["rows"]]
    base = next((r for r in rows if r.get("baseline") and "run_s" in r), None)
    out = [f"Card: {_card(doc)}. Whole episodes ({rows[0].get('steps', '?') if rows else '?'} steps) at B = {rows[0]['B'] if rows else '?'}, one timed call a "
           "row (no warm-up), each against the first baseline row of the same call. Statistics: the change of the "
           "flip probability and of l*'s mean over the same samples, against 2 sigma of their Monte Carlo error "
           "for a 256-sample sweep (and for these samples).",
           "", "| change | env-steps/s | ratio to baseline | compile s | flipped | d flip p | d mean l* mm | "
               "within 2 sigma (256) | (all) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        name = WHAT.get(r["variant"], r["variant"]) + (f", XLA_FLAGS {r['tag']}" if r.get("tag") else "")
        if "error" in r or "skipped" in r:
            out.append(f"| {name} | {(r.get('error') or r.get('skipped'))[:90]} | | | | | | | |")
            continue
        v = r.get("vs_baseline", {})
        ratio = "1 (baseline)" if r.get("baseline") else (f"{r['env_steps_per_s'] / base['env_steps_per_s']:.2f}"
                                                          if base else "-")
        dl = v.get("d_l_star_mean_m")
        out.append(f"| {name} | {r['env_steps_per_s']:,.0f} | {ratio} | "
                   f"{'reused' if r.get('compile_reused') else format(r['compile_s'], '.0f')} | {r['flipped']} | "
                   f"{v.get('d_flip_p', 0):+.4f} | {'-' if dl is None else format(1e3 * dl, '+.3f')} | "
                   f"{'-' if r.get('baseline') else ('yes' if v.get('within_256') else 'no')} | "
                   f"{'-' if r.get('baseline') else ('yes' if v.get('within_n') else 'no')} |")
    return "\n".join(out)


# ----------------------------------------------------------------------------- the sweep
def sweep_part(d):
    s = _load(os.path.join(d, "gpu_sweep_summary.json"))
    log = _lines(os.path.join(d, "gpu_sweep.log")) if os.path.exists(os.path.join(d, "gpu_sweep.log")) else []
    walls = {m[1]: float(m[2]) for m in (re.match(r"(sweep|resume) wall ([\d.]+) s", ln) for ln in log) if m}
    k = _load(os.path.join(d, "gpu_sweep_kernel.json")) if os.path.exists(os.path.join(d, "gpu_sweep_kernel.json")) else None
    def find(tag):  # a line of the script's own, maybe after a progress bar's unfinished line
        return next((tag + ln.split(tag, 1)[1] for ln in log if tag in ln), None)
    stopped, kept, same = find("stopped run"), find("kept after the stop"), find("resumed table")
    timeout = any("non-zero status 124" in ln for ln in log)
    r = _load(os.path.join(d, "gpu_resume_summary.json")) if os.path.exists(os.path.join(d, "gpu_resume_summary.json")) else None
    rng = ", ".join(f"{q} {v[0]:g}..{v[1]:g}" for q, v in s["ranges"].items())
    card = k["device_kind"] if k else s["platform"]
    out = [f"**{s['count']:,}-sample sweep of whole episodes** (`aerobull sweep` over {rng}, `--chunk {s['chunk']}`, "
           f"{s['chunks']} chunks, {s['steps_per_env']} steps each; {card}; a cold compile cache):", ""]
    if "sweep" in walls:
        out.append(f"- wall {walls['sweep']:.1f} s, start to finish (the process, its compile and its files), "
                   + ("stopped by its time limit; " if timeout else "")
                   + f"the CLI's own account: compile {s['compile_s']:.1f} s, run {s['run_s']:.1f} s "
                   f"({s['env_steps_per_s']:,.0f} env-steps/s), write {s['write_s']:.1f} s.")
    if k:
        per = "; ".join(f"chunk {c['chunk']}: inputs {c['prepare_s']:.1f} s, kernel {c['kernel_s']:.1f} s"
                        for c in k["chunks"])
        ident = k.get("cli_table", {}).get("identical", {})
        out.append(f"- kernel time of the same samples: {k['kernel_s']:.1f} s ({k['env_steps_per_s']:,.0f} env-steps/s; "
                   f"the sweep's program on each chunk with its inputs ready; {per}; the program loaded from the "
                   f"cache in {k['compile_s']:.1f} s)" + (f"; its metrics equal the sweep's table: "
                                                          f"{all(ident.values())}" if ident else "") + ".")
        if "sweep" in walls:
            out.append(f"- wall / kernel: {walls['sweep'] / k['kernel_s']:.2f}.")
    out.append(f"- flip probability {s['flip_probability']:.4f}, slip probability {s['slip_probability']:.4f}, "
               f"{s['nonfinite_count']} non-finite; l* quantiles (m) "
               + ", ".join(f"{q} {v:.4f}" for q, v in s.get("l_star_quantiles_m", {}).items()) + ".")
    if stopped or r:
        out.append(f"- stop and resume: a second run was stopped with SIGTERM once its first chunk was on disk "
                   f"({stopped.split(': ', 1)[1] if stopped else '?'}; {kept.split(': ', 1)[1].strip() if kept else '?'} "
                   f"kept); `--resume` then ran {r['chunks'] - r['resumed_chunks'] if r else '?'} of "
                   f"{r['chunks'] if r else '?'} chunks in {walls.get('resume', float('nan')):.1f} s wall (compile "
                   f"{(r or {}).get('compile_s') or 0:.1f} s from the cache)" + (f"; {same.split(': ', 1)[1]}" if same else "")
                   + ".")
    return "\n".join(out)


def old_sweep_part(d):
    """Issue 14's 65,536-sample sweep (four calls, logs gpu_sweep*.log), as its results file has it."""
    s = _load(os.path.join(d, "gpu_sweep_summary.json"))
    walls, stopped = [], False
    for path in sorted(glob.glob(os.path.join(d, "gpu_sweep*.log"))):  # in the order they ran
        for line in _lines(path):
            if "non-zero status 124" in line:
                stopped = True
            elif line.split(" wall ")[0] in ("sweep", "resume", "resume1", "resume2"):
                walls.append(line + (" (stopped by its time limit)" if stopped else ""))
                stopped = False
    if s.get("env_steps_per_s") is None:  # the summary of a resume that ran nothing: the CLI's
        # own line of the run that ran chunks ("compile X s, run Y s, write Z s, N env-steps/s")
        m = [re.match(r"compile ([\d.]+) s, run ([\d.]+) s, write ([\d.]+) s, ([\d,]+) env-steps/s", ln)
             for path in sorted(glob.glob(os.path.join(d, "gpu_sweep*.log"))) for ln in _lines(path)]
        m = [x for x in m if x][-1]
        s = dict(s, compile_s=float(m[1]), run_s=float(m[2]), write_s=float(m[3]),
                 env_steps_per_s=float(m[4].replace(",", "")))
    return (f"**65,536-sample sweep** (`aerobull sweep --mu 0.1:1.0 --com-offset-x -0.01:0.01 "
            f"--samples 65536 --chunk 16384`): compile {s['compile_s']:.0f} s, run {s['run_s']:.0f} s, "
            f"write {s['write_s']:.0f} s ({s['env_steps_per_s']:,.0f} env-steps/s, {s['chunks']} chunks on "
            f"{s['devices']} {s['platform']} device); {'; '.join(walls)}; flip probability "
            f"{s['flip_probability']:.3f}, slip probability {s['slip_probability']:.3f}. The compile, "
            f"run and write times are the run that finished the sweep (it resumed the chunks that "
            f"the stopped run had kept).")


def main(dirs):
    parts, card = [], "gpu"
    for d in dirs:
        for path in glob.glob(os.path.join(d, "gpu_table.json")):
            doc = _load(path)
            card = doc["device_kind"].replace(" ", "_")
            if doc.get("episode") == "full":
                parts.append("**Whole episodes: the closed loop and the bare step on the same episodes** "
                             "(`experiments/gpu_bench.sh table`)\n\n" + full_table(doc))
            else:
                parts.append("**gpu_table** (`experiments/bench_gpu.py`)\n\n" + short_table(doc))
        for path in glob.glob(os.path.join(d, "gpu_explore.json")):
            doc = _load(path)
            card = doc["device_kind"].replace(" ", "_")
            parts.append("**One change at a time** (`experiments/gpu_bench.sh explore`)\n\n" + explore_table(doc))
        if os.path.exists(os.path.join(d, "gpu_sweep_kernel.json")) or os.path.exists(os.path.join(d, "gpu_resume_summary.json")):
            parts.append(sweep_part(d))
            k = os.path.join(d, "gpu_sweep_kernel.json")
            if os.path.exists(k):
                card = _load(k)["device_kind"].replace(" ", "_")
        elif os.path.exists(os.path.join(d, "gpu_sweep_summary.json")):
            parts.append(old_sweep_part(d))
        gr = os.path.join(d, "gpu_grad.json")
        if os.path.exists(gr):
            g = _load(gr)
            r = g["rows"][0]
            parts.append(f"**One forward-mode gradient over {g['samples']} samples** (`experiments/bench_grad.py`, "
                         f"{g['device']}): {r['grad_s']:.1f} s against {r['loss_s']:.1f} s for one forward rollout "
                         f"({r['ratio']:.2f}x), compile {r['compile_s']:.0f} s, peak "
                         f"{(g['device_peak_mib'] or 0) / 1024:.1f} GiB on the card.")
        tu = os.path.join(d, "gpu_tune_summary.json")
        if os.path.exists(tu):
            t = _load(tu)
            walls = [ln for ln in _lines(os.path.join(d, "gpu_tune.log")) if ln.startswith("tune wall")] \
                if os.path.exists(os.path.join(d, "gpu_tune.log")) else []
            parts.append(f"**Tuning over {t['train']['samples']} samples**: {len(t['history']['loss']) - 1} adam steps "
                         f"in {t['tune_s']:.0f} s ({t['tune_s'] / max(len(t['history']['loss']), 1):.1f} s a step, each "
                         f"one gradient); compile {t['compile_s']:.0f} s" + (f"; {walls[-1]}" if walls else "") + ".")
    out = os.path.join(ROOT, "experiments", "results", f"gpu_{card}.md")
    with open(out, "w") as f:
        f.write("\n\n".join(parts) + "\n")
    print(f"wrote {out}")
    readme_block()


def readme_block():
    """Rewrite the README's ``gpu`` block (every ``experiments/results/gpu_*.md``), nothing else."""
    sys.path.insert(0, os.path.join(ROOT, "experiments"))
    import readme

    path = os.path.join(ROOT, "README.md")
    text = open(path).read()
    new = readme.BLOCK.sub(lambda m: m.group(1) + readme.gpu().rstrip() + "\n" + m.group(4)
                           if m.group(2) == "gpu" else m.group(0), text)
    if new != text:
        with open(path, "w") as f:
            f.write(new)
        print(f"rewrote the gpu block of {path}")


if __name__ == "__main__":
    main(sys.argv[1:])
