"""``aerobull sweep``: Monte Carlo and grid sweeps of a task, vmapped, chunked, resumable."""

from __future__ import annotations

import os
import time

from aerobull_jax.jobs import checks, common
from aerobull_jax.params import Params


def make_spec(ranges: dict, samples: int = 64, grid: dict | None = None, seed: int = 0,
              duration: float | None = None, task: str = "task1"):
    """A checked ``SweepSpec`` of ``task`` (``ValueError`` with one line on bad input)."""
    from aerobull_jax import axes, sweeps

    checks.samples(samples)
    checks.seed(seed)
    if task == "task2":
        from aerobull_jax.tasks import task2_study

        own = task2_study.nominal()
        checks.task2_duration(duration, max(ranges["t_displace"]) if "t_displace" in ranges else own["t_displace"])
    else:
        checks.scored_duration(duration)
    for k in ranges:
        a = axes.get(k)
        if not a.acts_in(task):
            raise ValueError(f"{a.option} does not act in {task} (it acts in {', '.join(a.tasks)})")
    if task == "task2":
        reach(ranges)
        # the alignment frame carries what the vehicle pushes beyond the arm: f_C2 = f_h - f_C1 > 0
        from aerobull_jax.tasks import task1, task2  # their constants: no array is made

        f_arm = max(ranges["f_arm"]) if "f_arm" in ranges else task2.F_ARM_N
        checks.arm_force(f_arm, min(ranges["f_push"]) if "f_push" in ranges else task1.F_PUSH_N, name="--f-arm")
    if "mu" in ranges:
        for x in ranges["mu"]:
            checks.mu(x)
    if task == "energy":
        energy(ranges, duration)
    spec = sweeps.SweepSpec(ranges=ranges, samples=samples, grid=dict(grid or {}), seed=seed,
                            duration=duration)
    if spec.n != samples:
        checks.samples(spec.n, "--samples times the --grid points")
    return spec


def energy(ranges: dict, duration: float | None):
    """The energy study task's limits (``ValueError``, one line, nothing compiled): the slip watch's
    noise, a probe that finishes within the push (its duration is set for ``PROBE_RATE``), and the
    whole push flown."""
    from aerobull_jax.jobs.energy_posture import MAX_NOISE
    from aerobull_jax.tasks import energy_posture as task

    if "sensor_noise" in ranges and max(ranges["sensor_noise"]) > MAX_NOISE:
        raise ValueError(f"the energy posture's slip watch is set for sensor noise up to x{MAX_NOISE:g} (its 2.5 mm "
                         f"threshold against the measured tip's noise): --sensor-noise must stay within 0:{MAX_NOISE:g}")
    if "probe_rate" in ranges:
        lo, hi = ranges["probe_rate"]
        if 0.0 < lo < task.PROBE_RATE or (lo == 0.0 and hi > 0.0):
            raise ValueError(f"--probe-rate: the push lasts for a probe at {task.PROBE_RATE:g} N/s or faster, and 0 "
                             f"is the plate at home: give one value, 0 or in [{task.PROBE_RATE:g}, 0.9], or a range "
                             f"within [{task.PROBE_RATE:g}, 0.9]")
    if duration is not None:  # the push is the probe's path's (posture.path) and the hold after it
        raise ValueError(f"--duration is not the energy task's to set: it flies its whole push, whose last "
                         f"{task.WINDOW_S:g} s give the power")


def reach(ranges: dict, params: Params = Params()):
    """Task 2's arm must reach the wall from every plate position a study draws: the shortest
    beams and the plate nearest home (``task2.min_l_star``); ``ValueError`` otherwise."""
    from aerobull_jax import axes
    from aerobull_jax.tasks import task2, task2_study

    own = task2_study.nominal()
    lo = {k: ranges[k][0] if k in ranges else own[k] if k in own else axes.AXES[k].nominal
          for k in ("arm_L1", "arm_L2", "l_target")}
    need = task2.min_l_star(params, lo["arm_L1"], lo["arm_L2"])
    if lo["l_target"] < need:
        raise ValueError(f"Task 2's arm of beams {lo['arm_L1']:g} + {lo['arm_L2']:g} m reaches the wall only from a "
                         f"plate at l >= {need:.3f} m, and the study draws l_target from {lo['l_target']:g} m: "
                         f"give longer --arm-l1/--arm-l2 or a larger --l-target")


def check_chunks(out: str, resume: bool, fresh: bool):
    """A sweep into ``out`` without --resume would delete the finished chunks there: refused
    (``ValueError``, one line) unless ``fresh`` says to. Cheap: nothing is read but names."""
    from aerobull_jax import sweeps

    if resume and fresh:
        raise ValueError("--resume keeps the finished chunks and --fresh deletes them: give one of them")
    cdir = os.path.join(out, "chunks")
    if os.path.lexists(cdir) and not os.path.isdir(cdir):
        raise ValueError(f"{cdir} is not a folder: remove it or give another --out")
    n = sweeps.finished_chunks(out)
    if n and not resume and not fresh:
        raise ValueError(f"{os.path.join(out, 'chunks')} holds {n} finished chunk(s): add --resume to keep them "
                         f"(if they are this sweep's), or --fresh to delete them and start over")


def run(out: str, spec, params: Params = Params(), chunk: int | None = None, resume: bool = False,
        progress=None, on_start=None, ideal: bool = False, sensitivities: bool = False, task: str = "task1",
        store: str | None = None) -> dict:
    """Run a sweep of ``task`` and write sweep.npz, sweep.csv, its figures and summary.json to ``out``.

    Task 1: l* against friction, the flip map and l*'s histogram. Task 2 (``task2_study``):
    the peak joint torque's distribution (Fig. 10b as a distribution).

    ``sensitivities`` adds the forward-mode derivatives of l*, l at 89 deg and the
    over-displacement by friction and the CoM offsets to every sample
    (``sweeps.sens_columns``), and a fourth figure of them against mu.

    Every finished chunk is kept in ``store/chunks`` (atomically; ``store`` defaults to
    ``out``: the CLI writes the rest into a staging folder, ``outdir``); ``resume=True``
    keeps those of this very sweep and refuses chunks of another
    (``sweeps.StaleChunks``). ``on_start(sweep)`` is called once the batch is
    built, before the compile. Returns the summary, with ``compile_s``,
    ``run_s`` and ``write_s``.
    """
    from aerobull_jax import plots, sweeps, tasks

    if chunk is not None:
        checks.count("--chunk", chunk)
    record = tasks.study_task(task)
    common.prepare_out(out)
    store = out if store is None else store
    sw = sweeps.Sweep(spec, params, chunk=chunk, ideal=ideal, sensitivities=sensitivities, task=record)
    params = sw.params  # the ideal vehicle's, with ideal=True
    if resume:
        sw.kept_chunks = len(sw.check_resume(store))  # StaleChunks before anything is compiled or printed
    if on_start is not None:
        on_start(sw)
    res = sw.run(store, resume=resume, progress=progress)
    t0 = time.perf_counter()
    sweeps.write_table(os.path.join(out, "sweep.npz"), os.path.join(out, "sweep.csv"), res.table)
    # what makes the sweep again, for any of its samples (aerobull view STUDY --sample I: sweeps.rerun)
    from aerobull_jax.sweeps import resume as chunk_store

    chunk_store.write_study(out, chunk_store.study_record(sw), sw.manifest())
    if task == "task1":
        figs = [plots.sweep_lstar_vs_mu(out, res.table, params.l_ideal), plots.sweep_flip_map(out, res.table),
                plots.sweep_lstar_hist(out, res.table, params.l_ideal)]
    elif task == "task2":
        figs = [plots.task2_torque_distribution(out, res.table, limit=params.arm_tau_max)]
    else:  # the energy posture's study draws its own (jobs.energy_mc)
        figs = []
    files = ["sweep.npz", "sweep.csv", chunk_store.STUDY_FILE, *(os.path.basename(f) for f in figs)]
    if sensitivities:
        files.append(os.path.basename(plots.sweep_sensitivities(out, res.table)))
    write_s = time.perf_counter() - t0
    summary = dict(res.summary, ranges={k: list(v) for k, v in spec.ranges.items()}, grid=spec.grid,
                   files=files, write_s=write_s, chunk_asked=sw.chunk_asked, ideal=ideal,
                   sensitivities=sweeps.sens_columns() if sensitivities else [],
                   # the flight stack the samples flew (Params' own choices of the controller)
                   stack={"sd_law": params.sd_law, "attitude_hz": params.attitude_hz or params.control_hz})
    common.write_summary(out, summary)
    return common.jsonable(summary)
