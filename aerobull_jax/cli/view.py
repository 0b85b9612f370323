"""``aerobull view``: parse, check, write the recording (``viewer``), then serve or open it. Given a
study's folder, it first runs one of its samples again (``sweeps.rerun``)."""

import os
import socket
import sys

from aerobull_jax.cli.common import UserError, checked, claim_out, finite_float, integer


def add(sub):
    p = sub.add_parser("view", help="replay a trace in 3D beside its signals (a Rerun recording)",
                       description="Write TRACE's Rerun recording (OUT/<trace name>.rrd): the vehicle's bodies "
                                   "at every trace sample, the wall's forces on the tip and the end effector and "
                                   "each rotor's thrust as arrows, and alpha, l, d, the normal force, the slide, "
                                   "the power, the phase and the failure's cause on the same timeline. Needs "
                                   "pip install 'aerobull-jax[view]'.")
    p.add_argument("trace", metavar="TRACE|STUDY",
                   help="a trace written by 'aerobull task1' (task1_trace.npz), 'aerobull task2' "
                        "(task2_trace.npz: both scenarios side by side) or 'aerobull probe' (probe_trace.npz); or "
                        "the folder of a study that 'aerobull sweep' or 'aerobull robust' wrote, with --sample or "
                        "--worst: that sample is run again from the study's stored inputs and viewed")
    pick = p.add_mutually_exclusive_group()
    pick.add_argument("--sample", type=integer, default=None, metavar="I",
                      help="with a study: run sample I again (its stored chunk, at the chunk's shape) and view it; "
                           "its re-run row must match the stored one")
    pick.add_argument("--worst", default=None, metavar="KIND",
                      help="with a study: the worst sample by KIND: flipped (the earliest flip), slide (the largest "
                           "tip slide) or over_displacement (the largest, Task 1)")
    p.add_argument("--engine", choices=("mjx", "c"), default=None,
                   help="with a study: the engine of the re-run, mjx (the study's, default) or c (the MuJoCo C "
                        "engine, float64: it differs from the row by the engines' round-off)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--serve", action="store_true",
                     help="then serve Rerun's web viewer on http://127.0.0.1:PORT (until Ctrl-C)")
    how.add_argument("--spawn", action="store_true", help="then open Rerun's native viewer (needs a display)")
    p.add_argument("--frame", type=finite_float, default=None, metavar="T",
                   help="also write OUT/<trace name>_frame.png: the (first) vehicle at the trace sample nearest "
                        "T s, drawn by MuJoCo's offscreen renderer")
    p.add_argument("--port", type=integer, default=None, help="the web viewer's port with --serve (default 9090)")
    p.add_argument("--out", default="figures/view", help="output folder (default: figures/view)")
    p.set_defaults(func=main, publish_codes=())  # main publishes before it serves


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def check(args):
    import json

    from aerobull_jax import model, viewer

    viewer.rerun()  # one line if the extra is missing
    if args.port is not None and not args.serve:
        raise ValueError("--port is the web viewer's: give it with --serve")
    port = 9090 if args.port is None else args.port
    if not 1024 <= port <= 65535:
        raise ValueError(f"--port must be in [1024, 65535], got {port}")
    if args.serve:
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                raise ValueError(f"--port {port} is in use on this machine; give another") from None
    if args.serve or args.spawn:
        viewer.rerun_binary()
    if args.spawn and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError("--spawn needs a display (no DISPLAY or WAYLAND_DISPLAY here); use --serve instead")
    # the recording never goes beside its trace: publishing would replace that task's summary.json
    # (and, with --force, remove the trace itself)
    if os.path.isfile(args.trace) and os.path.realpath(os.path.dirname(args.trace) or ".") == os.path.realpath(args.out):
        raise ValueError(f"--out {args.out} is the trace's own folder; give another (default figures/view)")
    summary = os.path.join(args.out, "summary.json")
    if os.path.isfile(summary) and not args.force:
        try:
            with open(summary) as f:
                owner = json.load(f).get("command")
        except (OSError, ValueError, AttributeError):
            owner = None
        if owner != "view":
            raise ValueError(f"--out {args.out} holds another run's results (its summary.json is not a view's); "
                             "give another folder, or --force to replace them")
    if os.path.isdir(args.trace):  # nor inside a study's folder, --force or not: it would replace the study's files
        study, out = os.path.realpath(args.trace), os.path.realpath(args.out)
        if os.path.commonpath([study, out]) == study:
            raise ValueError(f"--out {args.out} is inside the study's folder {args.trace}; give another "
                             "(default figures/view)")
        return _check_study(args, port)
    if args.sample is not None or args.worst is not None or args.engine is not None:
        raise ValueError("--sample, --worst and --engine run a sample of a study: give the study's folder, "
                         f"not the file {args.trace}")
    # the C model only: no MJX model is made, and nothing is compiled before these checks pass
    mj = model.build_spec().compile()
    task, runs = viewer.load(args.trace, mj.nq, mj.nu)
    from aerobull_jax.jobs import view_sample

    view_sample.check_frame(args.frame, next(iter(runs.values()))["t"])
    return mj, task, runs, port


def _check_study(args, port):
    """The study made again and the sample picked (``jobs.view_sample.prepare``): nothing is compiled yet."""
    from aerobull_jax.jobs import view_sample

    picked = view_sample.prepare(args.trace, args.sample, args.worst, args.frame, args.engine or "mjx")
    return picked.built.mj_model, picked.study.sweep.task.name, picked, port

def main(args) -> int:
    from aerobull_jax import outdir, viewer
    from aerobull_jax.jobs import common, view_sample
    from aerobull_jax.params import Params

    mj, task, runs, port = checked(check, args)
    out = claim_out(args, "view")
    params, extra = Params(), {}
    if isinstance(runs, view_sample.Picked):  # a study's sample: run it again first
        picked = runs
        runs, params, extra = view_sample.run(picked, args.engine or "mjx", out)
        name = extra.pop("name") + ".rrd"
    else:
        name = os.path.splitext(os.path.basename(args.trace))[0] + ".rrd"
    phase_names = _phase_names(task, runs)
    s = viewer.record(os.path.join(out, name), runs, mj, params, phase_names, name=f"aerobull {task}")
    s.update({"trace": args.trace, "task": task, "recording": name, "files": [name], **extra})
    if args.frame is not None:
        s["frame"] = _frame(out, name, mj, runs, args.frame)
        s["files"] += [s["frame"]["file"]] if s["frame"]["file"] else []
    if "trace_file" in s:
        s["files"].append(s["trace_file"])
    common.write_summary(out, s)
    outdir.publish(args.claim)
    outdir.release(args.claim)
    args.claim = None
    rrd = os.path.join(args.out, name)
    for v, r in s["vehicles"].items():
        fail = r["failure"]
        print(f"{v}: {r['samples']} samples to t = {r['t_end_s']:g} s; "
              + ("no failure" if fail is None else f"failed: {fail['cause']} at t = {fail['time_s']:g} s"))
    print(f"wrote {rrd} and summary.json ({len(s['entities']['bodies'])} body poses, "
          f"{len(s['entities']['signals'])} signals; open it with: rerun {rrd})")
    if "rerun" in s and not view_sample.report(s):
        return 1  # not served: the recording is not the study's sample
    if args.serve or args.spawn:
        exe = viewer.rerun_binary()
        cmd = [exe, rrd]
        if args.serve:
            grpc = _free_port()
            cmd[1:1] = ["--serve-web", "--web-viewer-port", str(port), "--port", str(grpc)]
            print(f"serving Rerun's web viewer: open http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1"
                  f"%3A{grpc}%2Frelay (Ctrl-C stops it)", flush=True)
        sys.stdout.flush()
        try:
            os.execv(exe, cmd)  # the viewer replaces this process: stopping it stops the viewer
        except OSError as e:
            raise UserError(f"could not start Rerun's viewer ({exe}): {e}") from None
    return 0


def _frame(out, name, mj, runs, t) -> dict:
    """The first vehicle at the trace sample nearest ``t``, rendered (skipped, with a note, where
    no offscreen GL exists)."""
    import numpy as np

    from aerobull_jax import render

    tr = next(iter(runs.values()))
    i = int(np.argmin(np.abs(tr["t"] - t)))
    png = name[:-len(".rrd")] + "_frame.png"
    try:
        render.still(mj, np.asarray(tr["qpos"][i], np.float64), os.path.join(out, png))
    except render.RenderUnavailable as e:
        print(f"skipping {png}: {e}", file=sys.stderr)
        png = None
    return {"file": png, "t_s": float(tr["t"][i]), "sample": i}


def _phase_names(task: str, runs: dict) -> tuple:
    from aerobull_jax.tasks import probe, task1, task2

    if task == "task2":  # a trace's two scenarios, or a study's sample
        return task2.PHASE_NAMES
    return {"probe": probe.PHASE_NAMES, "task1": task1.PHASE_NAMES, "task1_energy": task1.PHASE_NAMES}.get(task, ())
