"""``aerobull view STUDY --sample I``: run one sample of a study again (``sweeps.rerun``) and hand
its trace to the viewer, with the comparison of its row against the stored one."""

from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np


@dataclasses.dataclass(frozen=True)
class Picked:
    """A study's sample to run again.

    Attributes:
      study: the study made again (``sweeps.rerun.Study``).
      sample: its index.
      why: how it was picked, in words.
      built: the sample's own vehicle (``model.Built``, compiled by MuJoCo).
    """

    study: object
    sample: int
    why: str
    built: object


def check_frame(frame, t):
    """``--frame`` must be a time within the trace's times ``t`` (s); a one-line ``ValueError``."""
    if frame is not None and not t[0] <= frame <= t[-1]:
        raise ValueError(f"--frame must be a time within the trace, [{t[0]:g}, {t[-1]:g}] s, got {frame:g}")


def prepare(folder: str, sample, worst, frame, engine: str = "mjx") -> Picked:
    """The study in ``folder`` made again (``sweeps.rerun.load``) and its sample picked, with the
    sample's own vehicle; one-line ``ValueError``s, and nothing compiled."""
    from aerobull_jax.sweeps import rerun
    from aerobull_jax.sweeps import resume as store

    if not (os.path.isdir(os.path.join(folder, "chunks")) or os.path.isfile(os.path.join(folder, store.STUDY_FILE))):
        raise ValueError(f"{folder} is a folder, not a trace file nor a study's folder (it has no {store.STUDY_FILE} and "
                         "no chunks/): give a trace, or the folder of a study that 'aerobull sweep' or 'aerobull robust' "
                         "wrote")
    if sample is None and worst is None:
        raise ValueError(f"{folder} is a folder: give --sample I or --worst KIND to view one of its samples")
    if worst is not None and worst not in rerun.WORST:  # before the study is made again
        raise ValueError(f"--worst must be one of {', '.join(rerun.WORST)}, got {worst!r}")
    study = rerun.load(folder, engine)
    i, why = rerun.pick(study, sample, worst)
    sw = study.sweep
    # the trace's times: the last tick of each sample (sim.make_rollout)
    check_frame(frame, (np.array([1, sw.n_trace]) * sw.ticks - 1) / sw.params.control_hz)
    return Picked(study, i, why, rerun.sample_model(study, i))


#: the columns the one-line comparison names, where the task has them
HEADLINE = ("l_star_m", "max_over_displacement_m", "slide_mm", "fail_time_s", "tau_peak_Nm", "slide_push_mm")


def run(picked: Picked, engine: str, out: str) -> tuple:
    """({"vehicle": trace}, the sweep's Params, the summary's entries) of the re-run on ``engine``
    ("mjx" or "c"). Its trace is kept too, as ``<name>_trace.npz``, for plots of one's own."""
    from aerobull_jax.sweeps import rerun

    st, i = picked.study, picked.sample
    sw = st.sweep
    if engine == "mjx":
        print(f"running {picked.why} again: its chunk of {min(sw.chunk, sw.spec.n)} samples, on MJX "
              f"(the study's program, loaded where it is stored, else compiled)", file=sys.stderr, flush=True)
        row, trace = rerun.run_mjx(st, i)
    else:
        print(f"running {picked.why} again, alone, on the MuJoCo C engine", file=sys.stderr, flush=True)
        row, trace = rerun.run_c(st, i, picked.built)
    cmp = rerun.compare(row, st.rows, i)
    name = f"{os.path.basename(os.path.realpath(st.folder)) or 'study'}_sample{i}" + ("_c" if engine == "c" else "")
    trace = {k: np.asarray(v) for k, v in trace.items()}
    np.savez(os.path.join(out, f"{name}_trace.npz"), **trace)
    values = {k: float(v[0]) for k, v in sw.values([i]).items()}
    extra = {"name": name, "study": st.folder, "sample": i, "picked": picked.why, "engine": engine,
             "sample_values": values, "rerun": cmp, "notes": list(st.notes),
             # the MJX re-run is the study's program: it must match (but for a forward-mode study's
             # primal); the C engine's is compared only
             "match_required": engine == "mjx" and st.match_required, "match_rtol": rerun.MATCH_RTOL, "match_atol": rerun.MATCH_ATOL,
             "chunk": int(sw.chunk), "devices": len(sw.devices), "trace_file": f"{name}_trace.npz"}
    return {"vehicle": trace}, sw.params, extra


def report(s: dict) -> bool:
    """Print the re-run's comparison with the stored row; False where a required match fails."""
    cols = s["rerun"]["columns"]
    shown = [k for k in HEADLINE if k in cols]
    line = ", ".join(f"{k} {cols[k]['rerun']:.6g} (stored {cols[k]['stored']:.6g})" for k in shown)
    for n in s["notes"]:
        print(f"note: {n}")
    if s["rerun"]["matches"]:
        print(f"the re-run matches the stored row in all {len(cols)} columns ({s['engine']}): {line}")
        return True
    bad = [k for k, c in cols.items() if not c["match"]]
    worst = bad[0]
    msg = (f"{len(bad)} of {len(cols)} columns differ from the stored row ({s['engine']}), e.g. {worst}: "
           f"{cols[worst]['rerun']} against {cols[worst]['stored']}; {line}")
    if s["match_required"]:
        print(f"error: the MJX re-run does NOT match the study: {msg}", file=sys.stderr)
        return False
    print(f"the {'C engine' if s['engine'] == 'c' else 'MJX'} re-run (compared, not required to match): {msg}")
    return True
