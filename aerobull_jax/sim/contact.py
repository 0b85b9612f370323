"""The wall contacts: the sensor model (``measure``) and the wall's forces on the tip and the
end effector, from MJX's contact slots and from the C engine's contacts."""

from __future__ import annotations

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from aerobull_jax._mjx import mjx

from aerobull_jax.control.types import Measurement, quat_to_mat
from aerobull_jax.model import Built, Index


def tip_arm(p) -> jax.Array:
    """(3,) m, the point of the frame at the tip sphere's front, in the body frame from O_B: ``(x_tip, 0,
    h_r)``. The contact sits there when the vehicle is level (``r_tip`` theta from it at a pitch theta),
    and the health flags score the tip's travel on it."""
    return jp.array([p.x_tip, 0.0, p.h_r])


def measure(idx: Index, qpos, qvel, tip_force, ee_force, arm=None) -> Measurement:
    """Sensor model: exact state, the normal forces of the tip and tool load cells, and the tip
    odometer's reading.

    ``tip_force`` and ``ee_force`` are the wall's forces on the frame tip and on
    the end effector, in world axes (N). The wall normal is -x, so a normal
    force is the -x component. ``arm``: (3,) m, the tip's point in the body frame (``tip_arm``),
    whose (y, z) in the world the odometer reads (None: zeros, no odometer).
    """
    r = idx.qpos_root
    w = idx.qvel_root
    a, b = idx.qpos_arm, idx.qvel_arm
    p, R = qpos[r:r + 3], quat_to_mat(qpos[r + 3:r + 7])
    tip = jp.zeros(2, qpos.dtype) if arm is None else (p + R @ arm)[1:]
    return Measurement(
        p=p, R=R, v=qvel[w:w + 3], omega=qvel[w + 3:w + 6],
        alpha=qpos[idx.qpos_tilt], l=qpos[idx.qpos_plate], f_n=jp.maximum(-tip_force[0], 0.0),
        q_arm=qpos[a:a + 2], qd_arm=qvel[b:b + 2], f_ee=jp.maximum(-ee_force[0], 0.0), tip=tip)


def body_attitude(idx: Index, qpos, qvel):
    """The base's true attitude (3, 3) and body rates (3,) rad/s, as ``measure`` reads them."""
    r, w = idx.qpos_root, idx.qvel_root
    return quat_to_mat(qpos[r + 3:r + 7]), qvel[w + 3:w + 6]


#: The two wall contacts every rollout reads: the frame tip and the end effector.
WALL_CONTACTS = (("tip", "wall"), ("ee", "wall"))


def contact_slots(built: Built) -> tuple:
    """Indices of the tip/wall and ee/wall contacts among mjx.Data's (fixed) contacts; (None,
    None) for a free-flight model without wall pairs (``model.build(wall_contacts=False)``)."""
    if built.idx.tip_pair < 0:
        return None, None
    # MJX's contact slots are fixed by the model alone (grouped by collision function and
    # condim), so MJX's collision pass, run eagerly on a fresh Data, lays them out as every
    # step does; a jitted mjx.forward would cost a 30 s compile for the same geom indices
    d = mjx.collision(built.mjx_model, mjx.make_data(built.mjx_model))
    m = built.mj_model
    geoms = [set(g.tolist()) for g in np.asarray(d._impl.contact.geom)]
    slots = []
    for a, b in WALL_CONTACTS:
        want = {m.geom(a).id, m.geom(b).id}
        if want not in geoms:
            raise RuntimeError(f"no {a}/{b} contact slot in the MJX model")
        slots.append(geoms.index(want))
    return tuple(slots)


def _world_force(frame, fc):
    """Contact-frame force -> force on the vehicle (world axes), pointing away from the wall."""
    f = frame.T @ fc
    # The frame's normal may point either way; the wall always pushes toward -x.
    return jp.where(frame[0, 0] > 0, -f, f)


def wall_force_mjx(d: mjx.Data, slot: int, dim: int, *, elliptic: bool):
    """Wall force on the geom of contact ``slot`` (world axes, N).

    ``dim`` is the contact's condim and ``elliptic`` the model's cone (both static; an
    ``Index.elliptic_cone``). A condim-3 contact is 3 rows on an elliptic cone, the normal and
    the two friction forces in the contact frame, and 4 rows on a pyramidal one, its edges'
    forces, decoded into normal and friction; 1 is a frictionless contact of one row. The cone
    has no default: reading one cone's rows as the other's gives a wrong force, not an error.
    A slot of None (no wall pairs) has no force.
    """
    if slot is None:
        return jp.zeros(3, d.qpos.dtype)
    c = d._impl.contact
    addr = jp.maximum(c.efc_address[slot], 0)
    if dim == 1:
        fc = jp.array([d._impl.efc_force[addr], 0.0, 0.0])
    elif elliptic:
        fc = jax.lax.dynamic_slice(d._impl.efc_force, (addr,), (3,))
    else:
        f = jax.lax.dynamic_slice(d._impl.efc_force, (addr,), (4,))
        mu = c.friction[slot]
        fc = jp.array([f.sum(), mu[0] * (f[0] - f[1]), mu[1] * (f[2] - f[3])])
    fc = jp.where(c.efc_address[slot] >= 0, fc, 0.0)
    return _world_force(c.frame[slot], fc)


def contact_dims(built: Built) -> tuple:
    """condim of the tip/wall and ee/wall pairs (static): 3, or 1 for a frictionless wall."""
    m = built.mj_model
    return tuple(int(m.pair_dim[p]) if p >= 0 else 0 for p in (built.idx.tip_pair, built.idx.ee_pair))


def wall_forces_c(m: mujoco.MjModel, d: mujoco.MjData, pairs) -> tuple:
    """Wall forces on the tip and the end effector (world axes, N) from the C engine's
    active contacts; the C twin of ``wall_force_mjx``."""
    out = [np.zeros(3) for _ in pairs]
    buf = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g = {int(c.geom1), int(c.geom2)}
        for k, pair in enumerate(pairs):
            if g == pair:
                mujoco.mj_contactForce(m, d, i, buf)
                out[k] += np.asarray(_world_force(c.frame.reshape(3, 3), buf[:3]))
    return tuple(out)
