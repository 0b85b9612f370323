"""MuJoCo's ``mj_setConst`` at qpos0, for a batch of models, from MJX's own functions.

The compiler ends with ``mj_setConst`` (``engine_setconst.c``): at ``qpos0`` it runs
kinematics, ``comPos`` and the composite rigid body algorithm, and derives from
them ``dof_M0`` (``setM0``), ``body_invweight0``, ``dof_invweight0``,
``actuator_acc0`` and the cameras' and lights' ``poscom0`` (``set0``), and the
statistics (``setStat``). Here ``mjx.kinematics``, ``mjx.com_pos``, ``mjx.crb`` and
``mjx.full_m`` run under ``jax.vmap`` over n models that differ in their masses,
inertias and body and geom geometry, and the same definitions follow in array
arithmetic: ``mj_solveM``'s ``M^-1`` is one batched inverse, a point's Jacobian
is ``mjx.jac``'s formula (cdof over the dofs that move its body). Call it in
float64 (``jax.enable_x64``) for MuJoCo's digits.

Handled: hinge, slide and free joints (ball too), site actuators without a
reference site and joint actuators on hinges and slides, no actuator armature,
no height fields. ``static`` refuses anything else.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import mujoco
import numpy as np

from aerobull_jax._mjx import mjx

#: what this module computes; "stat.x" is ``mx.stat.x``
FIELDS = ("dof_M0", "body_invweight0", "dof_invweight0", "actuator_acc0", "cam_poscom0", "light_poscom0",
          "stat.meaninertia", "stat.meanmass", "stat.meansize", "stat.extent", "stat.center")
#: the model leaves a sample may change (the rest are the nominal's)
INPUTS = ("body_pos", "body_ipos", "body_mass", "body_inertia", "geom_pos", "geom_size", "geom_rbound")


@dataclasses.dataclass(frozen=True)
class Static:
    """What the computation reads off the model's structure (hashable: a jit static argument)."""

    trn: tuple  # each actuator's (dof of its joint or -1, its site or -1, gear)
    eyes: tuple  # ("cam" or "light", body, body whose subtree CoM it keeps its offset to, local pos)


def static(mj: mujoco.MjModel) -> Static:
    """The structure of ``mj``; ValueError where it has what this module does not handle."""
    if np.any(mj.actuator_armature):
        raise ValueError("setconst: actuator armature is not handled (setM0 would count it)")
    if (mj.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD).any() or mj.ntendon or mj.nflex:
        raise ValueError("setconst: height fields, tendons and flexes are not handled")
    trn = []
    hinge = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for typ, (obj, ref), gear in zip(mj.actuator_trntype, mj.actuator_trnid, mj.actuator_gear):
        if typ == int(mujoco.mjtTrn.mjTRN_JOINT) and int(mj.jnt_type[obj]) in hinge:
            trn.append((int(mj.jnt_dofadr[obj]), -1, tuple(map(float, gear))))
        elif typ == int(mujoco.mjtTrn.mjTRN_SITE) and ref < 0:
            trn.append((-1, int(obj), tuple(map(float, gear))))
        else:
            raise ValueError("setconst: only hinge/slide joint and site transmissions are handled")
    eyes = tuple((kind, int(b), int(t if t >= 0 else b), tuple(map(float, x)))
                 for kind in ("cam", "light")
                 for b, t, x in zip(getattr(mj, f"{kind}_bodyid"), getattr(mj, f"{kind}_targetbodyid"),
                                    getattr(mj, f"{kind}_pos")))
    return Static(trn=tuple(trn), eyes=eyes)


def batched(mx, st: Static, d0, f: dict) -> dict:
    """FIELDS of n models: ``mx`` (float64) with the leaves ``f`` ({INPUTS name: (n, ...)})."""
    q0 = jax.vmap(lambda g: _at_qpos0(mx, d0, st, g))(f)
    out = {k: v for k, v in q0.items() if k in FIELDS}
    out.update(_set0(mx, st, q0, f["body_mass"]))
    return out


def _at_qpos0(mx, d0, st: Static, f: dict) -> dict:
    """One model at qpos0 by MJX's functions: M, cdof, the points whose Jacobians set0 needs,
    and what set0 (cameras, lights) and setStat read off directly."""
    m = mx.replace(**f)
    d = mjx.crb(m, mjx.com_pos(m, mjx.kinematics(m, d0)))
    moving = np.flatnonzero(np.asarray(mx.body_weldid) != 0)
    sites = np.asarray([s for _, s, _ in st.trn if s >= 0], dtype=int)
    root = np.asarray(mx.body_rootid)
    gear = np.asarray([g for _, s, g in st.trn if s >= 0]).reshape(-1, 6)
    R = d.site_xmat[sites]
    out = {"M": mjx.full_m(m, d), "cdof": d.cdof,
           # Jacobians are taken about the subtree CoM of the point's root body (as mjx.jac)
           "body_off": d.xipos[moving] - d.subtree_com[root[moving]],
           "site_off": d.site_xpos[sites] - d.subtree_com[root[np.asarray(mx.site_bodyid)[sites]]],
           # a site actuator's unit wrench: its gear turned into the world frame (products as
           # multiply-and-sum: XLA's CPU batched dot of tiny matrices is many times slower)
           "force": jp.sum(R * gear[:, None, :3], -1), "torque": jp.sum(R * gear[:, None, 3:], -1)}
    # set0's cameras and lights, in their fixed mode: offset from the (target) body's subtree CoM
    for kind in ("cam", "light"):
        e = [(b, t, x) for k, b, t, x in st.eyes if k == kind]
        b, t = np.asarray([x[0] for x in e], int), np.asarray([x[1] for x in e], int)
        x = jp.asarray(np.asarray([x[2] for x in e]).reshape(-1, 3))
        out[f"{kind}_poscom0"] = d.xpos[b] + jp.sum(d.xmat[b] * x[:, None, :], -1) - d.subtree_com[t]
    out.update(_stat(m, d))
    return out


def _stat(m, d) -> dict:
    """setStat: the bounding box of the model at qpos0, the bodies' mean size and mass."""
    gtype = np.asarray(m.geom_type)
    # planes have no rbound: a tenth of their largest finite size (0.01 if infinite)
    half = jp.maximum(m.geom_size[:, 0], m.geom_size[:, 1])
    plane = jp.where(half > 0, 0.1 * half, 0.01)
    rb = jp.where(m.geom_rbound > 0, m.geom_rbound, jp.where(gtype == mujoco.mjtGeom.mjGEOM_PLANE, plane, 0.0))
    pts = (d.xpos[1:], d.xipos[1:], d.xanchor, d.site_xpos)
    lo = jp.min(jp.stack([x.min(axis=0) for x in pts] + [(d.geom_xpos - rb[:, None]).min(axis=0)]), axis=0)
    hi = jp.max(jp.stack([x.max(axis=0) for x in pts] + [(d.geom_xpos + rb[:, None]).max(axis=0)]), axis=0)
    extent = jp.where(hi[0] > lo[0], jp.maximum(1e-5, (hi - lo).max()), m.stat.extent)

    # a body's size: its largest CoM-joint distance (its own joints and its children's) and geom
    # reach; one gather of every candidate, then a max over each body's (static) candidates
    jb, gb, parent = np.asarray(m.jnt_bodyid), np.asarray(m.geom_bodyid), np.asarray(m.body_parentid)
    of = np.concatenate([jb, parent[jb], gb])  # the body each candidate sizes
    other = jp.concatenate([d.xanchor, d.xanchor, d.geom_xpos])
    dist = jp.sqrt(jp.sum((d.xipos[of] - other) ** 2, axis=-1))
    rbg, ng = m.geom_rbound, len(gb)
    cand = jp.concatenate([dist[:-ng], jp.where(rbg > 0, rbg + dist[-ng:], 0.0), jp.zeros(1, dist.dtype)])
    rows = [np.flatnonzero(of == b) for b in range(1, m.nbody)]
    idx = np.full((m.nbody - 1, max(1, max(map(len, rows)))), len(of))  # padded with the zero
    for i, r in enumerate(rows):
        idx[i, :len(r)] = r
    sizes = cand[idx].max(axis=1)
    meansize = jp.mean(jp.maximum(sizes, 1e-5))
    return {"stat.center": 0.5 * (lo + hi), "stat.extent": jp.maximum(extent, 2 * meansize),
            "stat.meansize": meansize, "stat.meanmass": jp.mean(m.body_mass[1:])}


def _moves(mx, bodies) -> np.ndarray:
    """(len(bodies), nv) bool: dof v moves body b (its body is b or an ancestor of b)."""
    parent, dof_body = np.asarray(mx.body_parentid), np.asarray(mx.dof_bodyid)
    out = np.zeros((len(bodies), mx.nv), bool)
    for i, b in enumerate(bodies):
        chain = {0}
        while b > 0:
            chain.add(b)
            b = parent[b]
        out[i] = np.isin(dof_body, list(chain))
    return out


def _set0(mx, st: Static, q0: dict, body_mass) -> dict:
    """set0's dof_M0, inverse weights and acceleration gains, and setStat's mean inertia, for n
    samples of ``_at_qpos0`` (q0) and their masses (n, nbody)."""
    M, cdof = q0["M"], q0["cdof"]  # (n, nv, nv), (n, nv, 6): rotation then translation
    n = M.shape[0]
    Minv = jp.linalg.inv(M)
    moving = list(np.flatnonzero(np.asarray(mx.body_weldid) != 0))
    rot, lin = cdof[:, :, None, :3], cdof[:, :, None, 3:]
    # J of a CoM: v + w x off over the dofs that move its body; (n, nv, nb, 6) -> (n, nv, 6 nb)
    jlin = lin + jp.cross(rot, q0["body_off"][:, None])
    jac = jp.concatenate([jlin, jp.broadcast_to(rot, jlin.shape)], axis=-1) * _moves(mx, moving).T[None, :, :, None]
    jac = jac.reshape(n, mx.nv, len(moving) * 6)
    A = jp.sum(jac * (Minv @ jac), axis=1).reshape(n, len(moving), 6)  # diag(J M^-1 J')
    inv_mass = 1 / jp.maximum(mujoco.mjMINVAL, body_mass)
    simple = np.asarray(mx.body_simple) == 2  # bodies of sliders only: M is diagonal there
    zero = jp.zeros(n, M.dtype)
    bw = []
    for b in range(mx.nbody):
        if b not in moving:
            bw.append((zero, zero))
        elif simple[b]:
            bw.append((inv_mass[:, b], zero))
        else:  # the CoM's mean translational and rotational inverse inertia
            i = moving.index(b)
            bw.append((A[:, i, :3].mean(axis=1), A[:, i, 3:].mean(axis=1)))
    out = {"body_invweight0": jp.stack([jp.stack(w, axis=-1) for w in bw], axis=1)}

    # dof_invweight0: M^-1's diagonal, averaged over a free joint's 3 + 3 dofs and a ball's 3
    diag = jp.diagonal(Minv, axis1=1, axis2=2)
    dw = [diag[:, v] for v in range(mx.nv)]
    groups = {int(mujoco.mjtJoint.mjJNT_FREE): ((0, 3), (3, 6)), int(mujoco.mjtJoint.mjJNT_BALL): ((0, 3),)}
    for typ, adr, b in zip(np.asarray(mx.jnt_type), np.asarray(mx.jnt_dofadr), np.asarray(mx.jnt_bodyid)):
        for lo, hi in groups.get(int(typ), ()):
            dw[adr + lo:adr + hi] = [diag[:, adr + lo:adr + hi].mean(axis=1)] * (hi - lo)
        if simple[b]:
            dw[adr] = inv_mass[:, b]
    out["dof_invweight0"] = jp.stack(dw, axis=1)

    # actuator_acc0 = |M^-1 moment|. A site's moment is J' (force, torque):
    # cdof_lin . force + cdof_rot . (off x force + torque); a hinge's or slide's, its gear
    sites = np.asarray([s for _, s, _ in st.trn if s >= 0], dtype=int)
    f, t = q0["force"][:, :, None], (jp.cross(q0["site_off"], q0["force"]) + q0["torque"])[:, :, None]
    site_rows = (jp.sum(cdof[:, None, :, 3:] * f, -1) + jp.sum(cdof[:, None, :, :3] * t, -1)) \
        * _moves(mx, np.asarray(mx.site_bodyid)[sites])[None]  # (n, ns, nv)
    site_acc = jp.sqrt(jp.sum((Minv @ jp.swapaxes(site_rows, 1, 2)) ** 2, axis=1))  # (n, ns)
    col = jp.sqrt(jp.sum(Minv ** 2, axis=1))  # |M^-1 e_v|: a joint's unit moment is one-hot
    acc, k = [], 0
    for dof, site, gear in st.trn:
        if site < 0:
            acc.append(abs(gear[0]) * col[:, dof])
        else:
            acc.append(site_acc[:, k])
            k += 1
    out["actuator_acc0"] = jp.stack(acc, axis=1)
    out["dof_M0"] = jp.diagonal(M, axis1=1, axis2=2)  # setM0: armature + cdof' crb cdof
    out["stat.meaninertia"] = out["dof_M0"].mean(axis=1)
    return out
