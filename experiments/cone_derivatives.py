"""The default friction cone's change (issue 24, item 5): does each cone keep the simulator's
two promises, MJX against the MuJoCo C engine and an exact derivative?

For the pyramidal cone (impratio 1, the MJCF's before) and the elliptic one (impratio 10, the MJCF's now):

- the default Task 1 on MJX and on the C engine, the same controller and sensing: the largest
  |dl| and |dp| over the run, in still air without sensor noise (``aerobull reproduce``'s rows,
  with noise, hold them under 1 mm);
- one physics step in Zone 2 (the configuration at t = 12 s of that run, at rest: alpha at 90 deg, the tip pressing): the
  implicit solver derivative (``implicit.step``) against the unrolled solver (``mjx.step``) and
  against central differences of the step (float32, h = 0.01 along the rotors' thrusts and the
  tilt), as relative 2-norm errors of d qvel / d ctrl; and the two steps' primal states.

    python experiments/cone_derivatives.py [--out experiments/results/cone_derivatives.json]
"""

import argparse
import json
import os
import sys
import time
import types

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONES = (("pyramidal", "pyramidal", 1.0), ("elliptic", "elliptic", 10.0))  # both named: the MJCF's is elliptic
H = 1e-2  # central-difference step along du


def check(cone, impratio):
    import jax
    import jax.numpy as jp
    import numpy as np

    from aerobull_jax import implicit, model, sim
    from aerobull_jax._mjx import mjx
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import task1

    p = Params()
    b = model.build(p, cone=cone, impratio=impratio)
    cfg = task1.Task1Config()
    policy = task1.make_policy(b.idx, b.mj_model.nu)
    ticks = 5
    n = int(round(cfg.duration * p.control_hz / ticks))
    pp = task1.policy_params(p, cfg=cfg)
    fn = jax.jit(sim.make_rollout(b, policy, n, ticks))
    tr, _ = fn(b.mjx_model, p, pp, task1.initial_data(b, cfg), task1.Task1State.zero(), sim.Env.quiet())
    tr = jax.tree.map(np.asarray, tr)
    c = sim.rollout_c(b, policy, p, pp, task1.initial_qpos(b, cfg, p), np.zeros(b.mj_model.nv),
                      task1.Task1State.zero(), n, ticks)
    k = min(len(tr["t"]), len(c["t"]))
    out = {"max_dl_m": float(np.max(np.abs(tr["l"][:k] - c["l"][:k]))),
           "max_dp_m": float(np.max(np.abs(tr["p"][:k] - c["p"][:k]))),
           "l_star_mjx_m": float(task1.metrics(tr, p)["l_star_m"]),
           "l_star_c_m": float(task1.metrics(c, p)["l_star_m"])}
    i = int(np.searchsorted(tr["t"], 12.0))
    cmd = types.SimpleNamespace(thrust=jp.asarray(tr["thrust"][i]), alpha=jp.asarray(tr["alpha_ref"][i]),
                                l=jp.asarray(tr["l_ref"][i]))
    d = mjx.make_data(b.mjx_model)
    d = jax.device_put(d.replace(qpos=jp.asarray(tr["qpos"][i]),
                                 ctrl=task1.ctrl_vector(b.idx, b.mj_model.nu, cmd, jp.asarray(tr["tau_arm"][i]))),
                       d.qpos.sharding)
    du = jp.zeros_like(d.ctrl).at[jp.asarray(b.idx.act_rotor)].set(1.0).at[b.idx.act_tilt].set(0.1)
    plain, imp = jax.jit(mjx.step)(b.mjx_model, d), jax.jit(implicit.step)(b.mjx_model, d)
    tip, _ = sim.contact_slots(b)

    def qvel(step):
        return lambda u: step(b.mjx_model, d.replace(ctrl=u)).qvel

    tangent = {name: np.asarray(jax.jit(lambda u, v, s=s: jax.jvp(qvel(s), (u,), (v,))[1])(d.ctrl, du))
               for name, s in (("unrolled", mjx.step), ("implicit", implicit.step))}
    f = jax.jit(qvel(mjx.step))
    fd = (np.asarray(f(d.ctrl + H * du)) - np.asarray(f(d.ctrl - H * du))) / (2 * H)

    def rel(a, b_):
        return float(np.linalg.norm(a - b_) / np.linalg.norm(b_))

    out.update(push_N=-float(sim.wall_force_mjx(plain, tip, 3, elliptic=b.idx.elliptic_cone)[0]),
               primal_max_diff={f_: float(np.max(np.abs(np.asarray(getattr(plain, f_)) - np.asarray(getattr(imp, f_)))))
                                for f_ in ("qpos", "qvel", "qacc")},
               unrolled_finite=bool(np.all(np.isfinite(tangent["unrolled"]))),
               rel_implicit_vs_fd=rel(tangent["implicit"], fd),
               rel_unrolled_vs_fd=rel(tangent["unrolled"], fd) if np.all(np.isfinite(tangent["unrolled"])) else None,
               rel_implicit_vs_unrolled=(rel(tangent["implicit"], tangent["unrolled"])
                                         if np.all(np.isfinite(tangent["unrolled"])) else None))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "experiments", "results", "cone_derivatives.json"))
    a = ap.parse_args(argv)
    sys.path.insert(0, ROOT)
    from aerobull_jax import devices

    devices.expose_cpu_cores()  # as the CLI does
    devices.fast_cpu_compile()  # as the CLI does
    t0 = time.time()
    res = {"h": H, "state": "default Task 1 at t = 12 s (Zone 2)"}
    for name, cone, imp in CONES:
        res[name] = check(cone, imp)
        print(name, json.dumps(res[name]), flush=True)
    res["seconds"] = time.time() - t0
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(res, f, indent=1)
    os.replace(tmp, a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
