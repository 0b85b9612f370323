"""``aerobull reproduce``: the main job (``jobs.reproduce.reproduce``); print its table."""

import os

from aerobull_jax.cli.common import claim_out


def add(sub):
    p = sub.add_parser("reproduce", help="the main job: statics, Task 1, Task 2, eqs. (6)-(7) and REPORT.md",
                       description="Reproduce the seed: the statics figures, Task 1 (on MJX and on the MuJoCo C "
                                   "engine), Task 2 at Task 1's l*, eqs. (6)-(7) and the seed's Fig. 8 by "
                                   "simulation, the rendered still, and REPORT.md: each number with its kind "
                                   "(calibrated, prediction, sanity), tolerance and pass/fail. Exits 1 if a "
                                   "check fails.")
    p.add_argument("--out", default="figures", help="output folder (default: figures)")
    p.set_defaults(func=main)


def main(args) -> int:
    from aerobull_jax import report
    from aerobull_jax.jobs import reproduce as job

    out = claim_out(args, "reproduce", nested=("task1", "task2", "statics_sim"))
    args.publish_codes = (0, 1)  # a failed check is a finished run: its REPORT.md says which failed
    s = job.reproduce(out)
    rows = [report.Row(**r) for r in s["report"]]
    print()
    print(report.table(rows))
    n = sum(r.passed for r in rows)
    print(f"\n{n}/{len(rows)} checks pass; total {s['wall_s']:.0f} s; wrote {os.path.join(args.out, 'REPORT.md')}")
    for k, v in s["errors"].items():
        print(f"stage {k} failed: {v}")
    return 0 if s["all_pass"] else 1
