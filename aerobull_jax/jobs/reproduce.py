"""``aerobull reproduce``: the main job. The seed's statics, Task 1, Task 2 and eqs. (6)-(7),
every figure, and REPORT.md with each number's kind (calibrated, prediction or sanity)."""

from __future__ import annotations

import os
import shutil
import time
import traceback

from aerobull_jax.jobs import common
from aerobull_jax.params import Params

#: Figures of a reproduce run and the seed figure each one redoes.
IMAGES = {"force_com.png": "seed Fig. 3", "force_arm.png": "Fig. 8, the seed's statics",
          "force_arm_sim.png": "Fig. 8 by simulation", "task1/task1_alpha_l.png": "Fig. 9",
          "task2/task2_joint_torques.png": "Fig. 10b", "task2_frame.png": "Fig. 1"}
#: Trace rate of the Task 1 runs compared between the engines, Hz.
PARITY_HZ = 50.0


def task1_parity(out1: str, params: Params) -> dict:
    """Task 1 on the MuJoCo C engine (float64) against the MJX run in ``out1`` (float32).

    Both run the same jitted controller, sensing and noise (the same keys); the
    largest differences over the whole run of the plate position l and the base
    position p.
    """
    import numpy as np

    from aerobull_jax import model
    from aerobull_jax.tasks import task1

    with np.load(os.path.join(out1, "task1_trace.npz")) as z:
        mjx_tr = {k: z[k] for k in ("t", "l", "p")}
    t0 = time.perf_counter()
    c = task1.run(params, model.Variant(), engine="c", sample_hz=PARITY_HZ)
    n = min(len(mjx_tr["t"]), len(c.trace["t"]))
    return {"max_dl_m": float(np.max(np.abs(mjx_tr["l"][:n] - c.trace["l"][:n]))),
            "max_dp_m": float(np.max(np.abs(mjx_tr["p"][:n] - c.trace["p"][:n]))),
            "samples": int(n), "c_metrics": common.jsonable(c.metrics), "c_run_s": time.perf_counter() - t0}


def statics_sim(out: str, params: Params) -> dict:
    """Eqs. (6)-(7) under their own assumptions and the seed's Fig. 8, by simulation
    (``fig8.statics_study``); writes force_arm_sim.png and statics_sim/summary.json."""
    from aerobull_jax import plots
    from aerobull_jax.tasks.fig8 import FIG8_T2, statics_study

    st = statics_study(params)
    fig8 = [r for r in st.rows if r["kind"] == "fig8"]
    held = [r for r in fig8 if r["eq67"] is not None]
    dev = max(abs(r["eq67"]["f_h_rel_err"]) for r in held) if held else None
    plots.force_arm_sim(out, fig8, FIG8_T2, 2 * params.L)
    summary = {"fig8_max_rel_dev": dev, "fig8_cases": len(fig8), "fig8_held": len(held),
               "fig8_not_held": [{"l_C_m": r["l_C_m"], "f_C1_N": r["f_C1_set_N"]} for r in fig8
                                 if r["eq67"] is None],
               "check": st.check, "rows": st.rows, "T2_cap_N": FIG8_T2, "l1_plus_l2_m": 2 * params.L,
               "compile_s": st.compile_s, "run_s": st.run_s}
    summary = common.jsonable(summary)
    common.prepare_out(os.path.join(out, "statics_sim"))
    common.write_summary(os.path.join(out, "statics_sim"), summary)
    return summary


def _task_rows(params: Params, **kw):
    """Task 1, then Task 2 at the l* its Task 1 reached, on ``params`` (``kw``: their gains and env):
    the metrics REPORT sets beside the default's rows."""
    from aerobull_jax import model
    from aerobull_jax.tasks import task1, task2

    r1 = task1.run(params, model.Variant(), **kw)
    r2 = task2.run(params, l_star=r1.metrics["l_end_zone2_m"], **kw)
    return common.jsonable(r1.metrics), common.jsonable(r2.metrics)


def ideal_rows(params: Params):
    """Task 1 and Task 2 on the idealized vehicle (``Params.ideal()``, exact sensing, a load cell)."""
    from aerobull_jax import sim
    from aerobull_jax.control.cascade import Gains

    return _task_rows(params.ideal(), gains=Gains().with_gate(load_cell=True), env=sim.Env.quiet())


def single_rate_rows(params: Params):
    """Task 1 and Task 2 on the seed's single-rate stack (``attitude_hz`` the controller's rate),
    the rest as the default vehicle."""
    return _task_rows(params.replace(attitude_hz=params.control_hz))


def pyramidal_rows(params: Params):
    """Task 1 and Task 2 on MuJoCo's pyramidal friction cone with impratio 1 (the MJCF's before
    issue 24 switched it to the elliptic one with impratio 10), the rest as the default vehicle."""
    return _task_rows(params, model_opts={"cone": "pyramidal", "impratio": 1.0})


#: Task 1's metrics that REPORT shows for the seed's eq. (5) and the guarded one, and their units
GUARDED_ROWS = (("l at alpha = 89 deg", "l_at_alpha90_m", "m"), ("l* (mean l in Zone 2)", "l_star_m", "m"),
                ("l at the end of Zone 2", "l_end_zone2_m", "m"), ("alpha in Zone 2", "alpha_zone2_deg", "deg"),
                ("largest d - L", "max_over_displacement_m", "m"), ("tip slide, self-displacement", "slide_mm", "mm"),
                ("flipped", "flipped", "-"))


def guarded_task1(params: Params) -> dict:
    """Task 1 on the default vehicle with eq. (5)'s guarded law (``Params.sd_law``, beyond the
    seed): the metrics REPORT sets beside the seed law's."""
    from aerobull_jax import model
    from aerobull_jax.tasks import task1

    return common.jsonable(task1.run(params.replace(sd_law="guarded"), model.Variant()).metrics)


def reproduce(out: str = "figures", params: Params = Params()) -> dict:
    """Run every stage, write every figure, REPORT.md and summary.json; return the summary.

    The stages: the statics figures; Task 1 on MJX; Task 1 on the MuJoCo C engine
    (engine parity); Task 2 at the l* where Task 1's plate settled; the eqs.
    (6)-(7) and Fig. 8 study; the ideal vehicle, the guarded eq. (5), the seed's
    single-rate stack and the pyramidal friction cone, which REPORT sets beside the default's rows. A stage that fails is recorded (its rows FAIL, its
    error is listed in REPORT.md) and the others still run. ``all_pass`` is
    False if any row fails.
    """
    from aerobull_jax import report
    from aerobull_jax.jobs import statics as statics_job
    from aerobull_jax.jobs import task1 as task1_job
    from aerobull_jax.jobs import task2 as task2_job

    t_start = time.perf_counter()
    common.prepare_out(out)
    results, errors, times = {}, {}, {}

    def stage(name, fn):
        t0 = time.perf_counter()
        try:
            results[name] = fn()
        except Exception as e:  # noqa: BLE001 - a failed stage is reported, not raised
            results[name] = None
            errors[name] = f"{type(e).__name__}: {e}".splitlines()[0][:300]
            common.log(f"reproduce: stage {name} failed: {errors[name]}")
            common.log("".join(traceback.format_exception(e))[-1500:])
        times[name] = time.perf_counter() - t0

    out1, out2 = os.path.join(out, "task1"), os.path.join(out, "task2")
    stage("statics", lambda: statics_job.run(out, params=params))
    stage("task1", lambda: task1_job.run(out1, params=params))
    stage("parity", lambda: task1_parity(out1, params))

    def task2():
        s1 = results["task1"]
        if not s1 or s1.get("l_end_zone2_m") is None:
            raise RuntimeError("Task 1 did not reach Zone 2, so there is no l* for Task 2")
        return task2_job.run(out2, params=params, l_star=s1["l_end_zone2_m"])

    stage("task2", task2)
    stage("statics_sim", lambda: statics_sim(out, params))
    stage("ideal", lambda: ideal_rows(params))
    stage("guarded", lambda: guarded_task1(params))
    if params.two_rate:
        stage("single_rate", lambda: single_rate_rows(params))
    stage("pyramidal", lambda: pyramidal_rows(params))
    frame = os.path.join(out2, "task2_frame.png")
    if os.path.exists(frame) and results.get("task2") and "task2_frame.png" in results["task2"]["files"]:
        shutil.copy(frame, os.path.join(out, "task2_frame.png"))
    elif os.path.exists(os.path.join(out, "task2_frame.png")):
        os.remove(os.path.join(out, "task2_frame.png"))  # an old image must not pass for this run's
    rows = report.rows(results["statics"], results["task1"], results["task2"], results["parity"],
                       results["statics_sim"], params)
    moved = report.moved(rows, report.rows(results["statics"], *(results["ideal"] or (None, None)),
                                           results["parity"], results["statics_sim"], params))
    single = None
    if results.get("single_rate"):
        single = report.moved(rows, report.rows(results["statics"], *results["single_rate"], results["parity"],
                                                results["statics_sim"], params))
    pyramidal = None
    if results.get("pyramidal"):
        pyramidal = report.moved(rows, report.rows(results["statics"], *results["pyramidal"], results["parity"],
                                                   results["statics_sim"], params))
    images = {k: v for k, v in IMAGES.items() if os.path.exists(os.path.join(out, k))
              and _written_now(os.path.join(out, k), t_start)}
    total_s = time.perf_counter() - t_start
    guarded = None
    if results.get("task1") and results.get("guarded"):
        guarded = [(f"{name} [{unit}]", results["task1"].get(key), results["guarded"].get(key))
                   for name, key, unit in GUARDED_ROWS]
    report.write(os.path.join(out, "REPORT.md"), rows, total_s, images, errors, moved, guarded, single, pyramidal)
    summary = {"statics": results["statics"], "task1": results["task1"], "task2": results["task2"],
               "task1_parity": results["parity"],
               "statics_sim": {k: v for k, v in (results["statics_sim"] or {}).items() if k != "rows"},
               "report": [r._asdict() for r in rows], "all_pass": all(r.passed for r in rows),
               "moved_from_ideal": moved, "moved_from_single_rate": single, "moved_from_pyramidal": pyramidal,
               "task1_guarded_law": results.get("guarded"),
               "errors": errors, "stage_s": times, "wall_s": total_s, "images": images}
    summary = common.jsonable(summary)
    common.write_summary(out, summary)
    return summary


def _written_now(path, since):
    """The file was written by this run (an old figure of another run must not be listed)."""
    return os.path.getmtime(path) >= since - 1.0
