"""Turn the files of ``experiments/gpu_bench.sh`` into ``experiments/results/gpu_<card>.md``.

    python experiments/gpu_report.py DIR [DIR ...]   # the folders a device-tool call brought back

The README's GPU block is that file (``experiments/readme.py``). Every number here is read
from the JSON the benchmark wrote; the card is named with every table.
"""

from __future__ import annotations

import glob
import json
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _rows(path):
    with open(path) as f:
        return json.load(f)


def table(doc):
    out = [f"Card: {doc['device_kind']} (jax {doc['jax']}); {doc['seconds']:g} s of Task 1 per environment, "
           "compile once, warm-up, then timed" + (f"; XLA_FLAGS `{doc['xla_flags']}`" if doc["xla_flags"] else ""),
           "", "| variant | B | env-steps/s | run s | compile s | XLA program GiB | peak GiB | flipped |",
           "|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        if "error" in r:
            out.append(f"| {r['variant']} {r.get('tag', '')} | {r['B']} | failed: {r['error'][:80]} | | | | | |")
            continue
        gib = lambda x: "-" if x is None else f"{x / 2**30:.2f}"  # noqa: E731
        out.append(f"| {r['variant']} {r.get('tag', '')} | {r['B']} | {r['env_steps_per_s']:,.0f} | {r['run_s']:.2f} | "
                   f"{r['compile_s']:.0f} | {gib(r['program_bytes'])} | {gib(r['peak_bytes'])} | {r['flipped']} |")
    return "\n".join(out)


def main(dirs):
    parts, card = [], "gpu"
    for d in dirs:
        for name in ("gpu_table.json", "gpu_explore.json", "gpu_explore_cmdbuf.json"):
            for path in glob.glob(os.path.join(d, name)):
                doc = _rows(path)
                card = doc["device_kind"].replace(" ", "_")
                parts.append(f"**{name[:-5]}** (`experiments/bench_gpu.py`)\n\n" + table(doc))
        sw = os.path.join(d, "gpu_sweep_summary.json")
        if os.path.exists(sw):
            s = _rows(sw)
            walls, stopped = [], False
            for path in sorted(glob.glob(os.path.join(d, "gpu_sweep*.log"))):  # in the order they ran
                for line in open(path).read().replace("\r", "\n").splitlines():
                    if "non-zero status 124" in line:
                        stopped = True
                    elif line.split(" wall ")[0] in ("sweep", "resume", "resume1", "resume2"):
                        walls.append(line + (" (stopped by its time limit)" if stopped else ""))
                        stopped = False
            if s.get("env_steps_per_s") is None:  # the summary of a resume that ran nothing: the CLI's
                # own line of the run that ran chunks ("compile X s, run Y s, write Z s, N env-steps/s")
                m = [re.match(r"compile ([\d.]+) s, run ([\d.]+) s, write ([\d.]+) s, ([\d,]+) env-steps/s", ln)
                     for path in sorted(glob.glob(os.path.join(d, "gpu_sweep*.log")))
                     for ln in open(path).read().replace("\r", "\n").splitlines()]
                m = [x for x in m if x][-1]
                s = dict(s, compile_s=float(m[1]), run_s=float(m[2]), write_s=float(m[3]),
                         env_steps_per_s=float(m[4].replace(",", "")))
            parts.append(f"**65,536-sample sweep** (`aerobull sweep --mu 0.1:1.0 --com-offset-x -0.01:0.01 "
                         f"--samples 65536 --chunk 16384`): compile {s['compile_s']:.0f} s, run {s['run_s']:.0f} s, "
                         f"write {s['write_s']:.0f} s ({s['env_steps_per_s']:,.0f} env-steps/s, {s['chunks']} chunks on "
                         f"{s['devices']} {s['platform']} device); {'; '.join(walls)}; flip probability "
                         f"{s['flip_probability']:.3f}, slip probability {s['slip_probability']:.3f}. The compile, "
                         f"run and write times are the run that finished the sweep (it resumed the chunks that "
                         f"the stopped run had kept).")
        gr = os.path.join(d, "gpu_grad.json")
        if os.path.exists(gr):
            g = _rows(gr)
            r = g["rows"][0]
            parts.append(f"**One forward-mode gradient over {g['samples']} samples** (`experiments/bench_grad.py`, "
                         f"{g['device']}): {r['grad_s']:.1f} s against {r['loss_s']:.1f} s for one forward rollout "
                         f"({r['ratio']:.2f}x), compile {r['compile_s']:.0f} s, peak "
                         f"{(g['device_peak_mib'] or 0) / 1024:.1f} GiB on the card.")
        tu = os.path.join(d, "gpu_tune_summary.json")
        if os.path.exists(tu):
            t = _rows(tu)
            parts.append(f"**Tuning over {t['train']['samples']} samples**: {len(t['history']['loss']) - 1} adam steps "
                         f"in {t['tune_s']:.0f} s ({t['tune_s'] / max(len(t['history']['loss']), 1):.1f} s a step, each "
                         f"one gradient); compile {t['compile_s']:.0f} s.")
    out = os.path.join(ROOT, "experiments", "results", f"gpu_{card}.md")
    with open(out, "w") as f:
        f.write("\n\n".join(parts) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
