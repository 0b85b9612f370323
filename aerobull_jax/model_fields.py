"""Batched ``mjx.Model`` fields of N vehicle variants, by array arithmetic instead of N compiles.

``model.build_spec`` + ``MjSpec.compile`` costs about 3 ms a variant. Here the
fields that a variant's quantities (QUANTITIES) move are computed for N samples
at once, in a jitted float64 program (blocks of a fixed size: one program for every
N), then cast to the nominal model's dtypes:

* closed forms of what ``build_spec`` writes and the compiler copies (masses, CoM
  positions, inertias, rotor lag, the arm's geometry) and of the subtree masses
  (``setFixed`` of MuJoCo's ``engine_setconst.c``); the wall friction in NumPy;
* ``mj_setConst``'s quantities at qpos0 (``set0``, ``setStat``) from MJX's own
  kinematics and composite rigid bodies, under ``jax.vmap`` (``setconst``).

Which quantity moves which field (found by comparing every leaf of ``mjx.put_model``
of compiled variants with the nominal one; ``tests/test_model_fields.py`` checks it):

=================  ============================================================
``mu``, ``mu_z``   ``pair_friction`` (the wall pairs' rows, columns 0 and 1)
``motor_tau``      ``actuator_dynprm`` (the rotors' rows, column 0)
``com_offset_*``   ``body_ipos``; and the set0/setStat group below
``extra_mass``     ``body_mass``, ``body_subtreemass``, ``stat.meanmass``; set0/setStat
``plate_mass_*``   ``body_mass``, ``body_inertia``, ``body_subtreemass``, ``stat.meanmass``;
                   set0/setStat
``m_tool``         ``body_mass``, ``body_ipos``, ``body_inertia``, ``body_subtreemass``;
                   set0/setStat (m_S is kept: the plate is lighter by what the tool gains)
``arm_L1``, ``L2`` ``body_pos``, ``body_ipos``, ``body_inertia``, ``geom_pos``, ``geom_size``,
                   ``geom_rbound``, ``geom_aabb``, ``stat.extent``, ``stat.center``; set0/setStat
set0/setStat       ``dof_M0``, ``body_invweight0``, ``dof_invweight0``, ``actuator_acc0``,
                   ``cam_poscom0``, ``light_poscom0``, ``stat.meaninertia``, ``stat.meansize``
=================  ============================================================

Static metadata: MJX keeps some fields as NumPy arrays in the pytree's structure, so
one batch cannot hold different values of them. Of those, only
``_impl.geom_rbound_hfield`` (a copy of ``geom_rbound``) moves, with the arm's beam
lengths. MJX reads it only to size height-field collisions; the beams take part in
no contact, so the batch keeps the nominal copy (``batched_model`` checks that
those geoms are in no pair and collide with nothing). ``body_sameframe`` would flip
if a CoM came within 1e-6 m of its body's frame; such a sample is refused.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jp
import mujoco
import numpy as np

from aerobull_jax import axes as table  # the quantities' bounds (this module's axes() is vmap's)
from aerobull_jax import model as model_mod
from aerobull_jax import setconst
from aerobull_jax._mjx import mjx
from aerobull_jax.params import Params

#: The quantities a study may vary per sample: Variant's fields (mu > 0 and mu_z, unitless, mu_z < 0
#: meaning mu; com_offset_x/_y within +-0.05 m; plate_mass_error and extra_mass in kg, leaving a plate
#: of positive mass and a base of at least model.MIN_BASE_MASS; motor_tau > 0 s; arm_L1/_L2 within
#: [0.01, 0.5] m) and Params.m_tool (kg, > 0, the arm lighter than m_S).
QUANTITIES = ("mu", "mu_z", "com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass",
              "motor_tau", "m_tool", "arm_L1", "arm_L2")
#: Every mjx.Model field they can move; "stat.x" is ``mx.stat.x``. Always batched, all of them.
FIELDS = ("pair_friction", "actuator_dynprm", "body_pos", "body_ipos", "body_mass", "body_inertia",
          "body_subtreemass", "geom_pos", "geom_size", "geom_rbound", "geom_aabb", "dof_M0",
          "body_invweight0", "dof_invweight0", "actuator_acc0", "cam_poscom0", "light_poscom0",
          "stat.meaninertia", "stat.meanmass", "stat.meansize", "stat.extent", "stat.center")
#: samples per block of the compiled program: a sweep of at most SMALL samples runs one block of
#: SMALL, any other one blocks of CHUNK (padded), so two programs serve every sample count
CHUNK = 1024
SMALL = 8
#: m, MuJoCo's kSameFrameEps: a CoM this close to its body frame makes the body "sameframe"
_SAMEFRAME_EPS = 1e-6
_BEAMS = ("arm_link1", "arm_link2")


def nominal(params: Params) -> dict:
    """Quantity -> its nominal value: Variant()'s default, Params' tool mass and rotor lag."""
    v = model_mod.Variant()
    out = {k: float(getattr(v, k)) for k in QUANTITIES if k not in ("m_tool", "motor_tau")}  # mu_z < 0: mu's
    out["motor_tau"] = float(params.motor_tau)
    out["m_tool"] = float(params.m_tool)
    return out


def check_values(params: Params, values: dict, n: int) -> dict:
    """Quantity -> (n,) float64 array, missing ones at ``nominal``; ValueError on a bad value."""
    if int(n) < 1:
        raise ValueError(f"model_fields: n must be >= 1, got {n}")
    unknown = sorted(set(values) - set(QUANTITIES))
    if unknown:
        raise ValueError(f"model_fields: unknown quantities {unknown} (known: {', '.join(QUANTITIES)})")
    q = {}
    for k, default in nominal(params).items():
        a = np.asarray(values.get(k, default), dtype=np.float64)
        try:
            q[k] = np.broadcast_to(a, (n,))
        except ValueError:
            raise ValueError(f"model_fields: {k} has shape {a.shape}, not ({n},)") from None
        if not np.isfinite(q[k]).all():
            raise ValueError(f"model_fields: {k} must be finite")
    m_arm = 2 * params.m_link + q["m_tool"]
    if params.motor_tau <= 0 and "motor_tau" in values:
        raise ValueError("model_fields: motor_tau cannot vary: the nominal rotors have no lag (Params.motor_tau = 0)")
    rules = (("mu", q["mu"] > 0, "> 0 (mu = 0 is a frictionless model of its own)"),
             ("motor_tau", (q["motor_tau"] > 0) | (params.motor_tau <= 0),
              "> 0 s (0 is a rotor without lag: a model of its own)"),
             ("m_tool", (q["m_tool"] > 0) & (m_arm < params.m_S), f"in (0, m_S - 2 m_link) = (0, "
              f"{params.m_S - 2 * params.m_link:g}) kg"),
             *((k, (q[k] >= table.AXES[k].lo) & (q[k] <= table.AXES[k].hi),
                f"within [{table.AXES[k].lo:g}, {table.AXES[k].hi:g}] m") for k in ("com_offset_x", "com_offset_y")),
             ("extra_mass", params.m_base + q["extra_mass"] >= model_mod.MIN_BASE_MASS,
              f">= {model_mod.MIN_BASE_MASS - params.m_base:g} kg (a base of {model_mod.MIN_BASE_MASS} kg)"),
             ("plate_mass_error", params.m_S - m_arm + q["plate_mass_error"] > 0,
              "> -(m_S - m_arm) kg (a plate of positive mass)"),
             *((k, (q[k] >= table.AXES[k].lo) & (q[k] <= table.AXES[k].hi),
                f"within [{table.AXES[k].lo:g}, {table.AXES[k].hi:g}] m") for k in ("arm_L1", "arm_L2")))
    for k, ok, what in rules:
        if not ok.all():
            bad = q[k][~ok][0]
            raise ValueError(f"model_fields: {k} must be {what}, got {bad}")
    return q


@dataclasses.dataclass(frozen=True)
class _Layout:
    """Static addresses of the nominal model (hashable: a jit static argument)."""

    base: int
    plate: int
    links: tuple  # bodies of the two beams
    tool: int
    beam_geoms: tuple
    rotors: tuple  # actuator ids of the rotors
    lag: bool  # the rotors have a lag (dynprm[0] is their tau)
    const: setconst.Static
    dtypes: tuple  # (field, dtype name) of the nominal mjx.Model's FIELDS but pair_friction


def _layout(kin: mujoco.MjModel, built: model_mod.Built, params: Params) -> _Layout:
    mj = built.mj_model
    geoms = tuple(kin.geom(n).id for n in _BEAMS)
    in_pairs = set(mj.pair_geom1.tolist()) | set(mj.pair_geom2.tolist())
    if in_pairs & set(geoms) or (mj.geom_contype[list(geoms)] | mj.geom_conaffinity[list(geoms)]).any():
        # their geom_rbound_hfield is static in MJX: only geoms without contacts may differ
        raise ValueError("model_fields: the arm's beams collide in this model; their rbound is static in MJX")
    return _Layout(base=kin.body("base").id, plate=kin.body("plate").id,
                   links=tuple(kin.body(n).id for n in _BEAMS), tool=kin.body("tool").id, beam_geoms=geoms,
                   rotors=tuple(int(a) for a in built.idx.act_rotor), lag=params.motor_tau > 0,
                   const=setconst.static(kin),
                   dtypes=tuple((f, np.dtype(get_field(built.mjx_model, f).dtype).name) for f in FIELDS
                                if f != "pair_friction"))


def get_field(mx, f: str):
    """The array of field ``f`` of FIELDS in ``mx`` (an mjx.Model or a MjModel); "stat.x" is mx.stat.x."""
    return getattr(mx.stat, f[5:]) if f.startswith("stat.") else getattr(mx, f)


def _columns(params: Params, q: dict) -> dict:
    """build_spec's per-sample scalars, float64 (n,) each: its formulas, vectorized."""
    p = params.replace(m_tool=q["m_tool"])  # an array field: Params skips its checks, its formulas broadcast
    m_arm = p.m_arm
    return {
        "tau": q["motor_tau"],
        "m_base": p.m_base + q["extra_mass"],
        "base_x": p.m_tilt * p.L / p.m_base + q["com_offset_x"],
        "base_y": q["com_offset_y"],
        "m_plate": p.m_S - m_arm + q["plate_mass_error"],
        # m_S is kept: a heavier tool moves the plate's CoM so that plate + stowed arm stay at x_B = l
        "plate_x": -m_arm * model_mod.stowed_arm_com_x(p, q["arm_L1"], q["arm_L2"]) / (p.m_S - m_arm),
        "m_tool": q["m_tool"],
        "L1": q["arm_L1"],
        "L2": q["arm_L2"],
    }


def _friction(mj: mujoco.MjModel, q: dict) -> np.ndarray:
    """(n, npair, 5) pair_friction: the wall pairs' mu and mu_z (build_spec), the rest nominal."""
    n = q["mu"].shape[0]
    pf = np.repeat(mj.pair_friction[None], n, axis=0)
    for name in model_mod.WALL_PAIRS:
        i = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_PAIR, name)
        if i >= 0:  # a free-flight model has none
            pf[:, i, 0] = q["mu"]
            # a pyramidal cone needs mu_z > 0: build_spec floors it at MuJoCo's mjMINMU
            pf[:, i, 1] = np.where(q["mu_z"] < 0, q["mu"], np.maximum(q["mu_z"], model_mod.MU_MIN))
    return pf


def _assign(nominal, n: int, entries: dict):
    """(n, *nominal.shape): the nominal array, but entries {index: (n,) values} per sample.

    Elementwise selects with static masks: XLA fuses them into one loop, where
    ``.at[].set`` would be a scatter (slow on the CPU).
    """
    out = jp.broadcast_to(nominal, (n,) + nominal.shape)
    for idx, v in entries.items():
        mask = np.zeros(nominal.shape, bool)
        mask[idx] = True
        out = jp.where(mask, jp.reshape(v, (n,) + (1,) * nominal.ndim), out)
    return out


def _beam_inertia(I0, m, L0, L) -> tuple:
    """kg m^2, a beam's (x, y, z) inertia at length L (m) from its nominal I0 at L0: a thin rod of
    mass m about its centre has m L^2 / 12 across it (build_spec's formula)."""
    d = m * (L * L - L0 * L0) / 12
    return I0[0] + 0 * d, I0[1] + d, I0[2] + d


def _closed_forms(mx, lay: _Layout, c: dict, n: int) -> dict:
    """The fields build_spec writes and the compiler copies (or sums: setFixed's subtree masses)."""
    out = {"actuator_dynprm": _assign(mx.actuator_dynprm, n, {(a, 0): c["tau"] for a in lay.rotors}
                                      if lay.lag else {})}
    out["body_mass"] = _assign(mx.body_mass, n, {lay.base: c["m_base"], lay.plate: c["m_plate"],
                                                  lay.tool: c["m_tool"]})
    ipos = {(lay.base, 0): c["base_x"], (lay.base, 1): c["base_y"], (lay.plate, 0): c["plate_x"]}
    # a box of fixed size: the plate's inertia scales with its mass
    inertia = {(lay.plate, k): mx.body_inertia[lay.plate, k] * c["m_plate"] / mx.body_mass[lay.plate]
               for k in range(3)}
    pos, gpos, gsize, rbound, aabb = {}, {}, {}, {}, {}
    # each beam is a capsule from its body's origin along +x; the next body sits at its end
    for b, g, L, child in zip(lay.links, lay.beam_geoms, (c["L1"], c["L2"]), (lay.links[1], lay.tool)):
        ipos[b, 0] = 0.5 * L
        _, inertia[b, 1], inertia[b, 2] = _beam_inertia(mx.body_inertia[b], mx.body_mass[b], 2 * mx.body_ipos[b, 0], L)
        pos[child, 0] = L
        gpos[g, 0] = gsize[g, 1] = 0.5 * L
        # a capsule's bounding sphere and its half-height along its axis
        rbound[g] = aabb[g, 5] = mx.geom_size[g, 0] + 0.5 * L
    out.update(body_ipos=_assign(mx.body_ipos, n, ipos), body_inertia=_assign(mx.body_inertia, n, inertia),
               body_pos=_assign(mx.body_pos, n, pos), geom_pos=_assign(mx.geom_pos, n, gpos),
               geom_size=_assign(mx.geom_size, n, gsize), geom_rbound=_assign(mx.geom_rbound, n, rbound),
               geom_aabb=_assign(mx.geom_aabb, n, aabb))
    # setFixed: a body's subtree mass sums its descendants' masses
    parent = np.asarray(mx.body_parentid)
    desc = [[b] for b in range(mx.nbody)]
    for i in range(mx.nbody - 1, 0, -1):
        desc[parent[i]] += desc[i]
    out["body_subtreemass"] = jp.stack([out["body_mass"][:, d].sum(axis=1) for d in desc], axis=1)
    return out


@functools.partial(jax.jit, static_argnums=(1,))
def _fields(mx, lay: _Layout, cols: dict) -> dict:
    """Every field of FIELDS but pair_friction, for one block of samples (cols: (block,) each)."""
    d0 = mjx.make_data(mx)  # at qpos0; made while tracing (make_data costs 0.1 s a call)
    f = _closed_forms(mx, lay, cols, cols["tau"].shape[0])
    f.update(setconst.batched(mx, lay.const, d0, {k: f[k] for k in setconst.INPUTS}))
    return {k: f[k].astype(dt) for k, dt in lay.dtypes}


def axes(mx) -> object:
    """vmap in_axes of a ``batched_model``: 0 for every field of FIELDS, None elsewhere."""
    ax = jax.tree.map(lambda _: None, mx)
    ax = ax.replace(**{f: 0 for f in FIELDS if not f.startswith("stat.")})
    return ax.replace(stat=ax.stat.replace(**{f[5:]: 0 for f in FIELDS if f.startswith("stat.")}))


def batched_model(built: model_mod.Built, params: Params, values: dict, n: int):
    """(mx, in_axes): ``built.mjx_model`` with every field of FIELDS stacked for n samples.

    ``built`` is the nominal ``model.build(params, ...)``, with any of its options;
    ``values`` maps a name of QUANTITIES to an (n,) array (or a scalar) in its SI
    unit (kg, m, s; friction is unitless). Missing ones take ``nominal(params)``.
    Every other leaf is shared: in_axes is 0 for FIELDS, None elsewhere.
    """
    n = int(n)
    q = check_values(params, values, n)
    cols = _columns(params, q)
    # the set0/setStat program reads no contact pair nor solver option: it runs on the pair-free
    # twin of built, so that one compiled program serves every option of model.build
    kin = model_mod.build_spec(params, model_mod.Variant(), wall_contacts=False).compile()
    _check_nominal(built, kin, params)
    lay = _layout(kin, built, params)
    _check_sameframe(kin, lay, cols)
    _check_beams(kin, lay, cols)
    mx = built.mjx_model
    with jax.enable_x64(True):  # float64 throughout, then the model's own dtypes
        # blocks of CHUNK samples (SMALL for a small sweep): the temporaries stay small (the page
        # faults of fresh gigabyte buffers cost a third of the time), and the compiled program
        # does not depend on n; the last block is padded with its edge
        block = SMALL if n <= SMALL else CHUNK
        k = -(-n // block)
        padded = {c: np.pad(v, (0, k * block - n), mode="edge") for c, v in cols.items()}
        km = mjx.put_model(kin)
        parts = [_fields(km, lay, {c: jp.asarray(v[i * block:(i + 1) * block]) for c, v in padded.items()})
                 for i in range(k)]
        # joined and cut on the host: eager jnp ops compile a kernel for each field's shape (100 of
        # them, 4 s in a fresh process); the device copy back compiles nothing
        out = {f: jax.device_put((np.asarray(parts[0][f]) if k == 1 else
                                  np.concatenate([np.asarray(p[f]) for p in parts]))[:n]) for f in parts[0]}
        out["pair_friction"] = jp.asarray(_friction(built.mj_model, q), dtype=mx.pair_friction.dtype)
    top = {k: v for k, v in out.items() if not k.startswith("stat.")}
    stat = mx.stat.replace(**{k[5:]: v for k, v in out.items() if k.startswith("stat.")})
    return mx.replace(**top, stat=stat), axes(mx)


def _check_nominal(built: model_mod.Built, kin: mujoco.MjModel, params: Params):
    """``built`` must be Variant() of ``params``: the batch rewrites only what the quantities move."""
    mj = built.mj_model
    same = ("qpos0", "body_pos", "body_ipos", "body_mass", "body_inertia", "geom_pos", "geom_size",
            "site_pos", "actuator_gear", "actuator_dynprm", "dof_M0", "body_invweight0")
    for f in same:
        a, b = getattr(mj, f), getattr(kin, f)
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-12, atol=0):
            raise ValueError(f"model_fields: built is not model.build(params): its {f} differs")


def _check_beams(kin: mujoco.MjModel, lay: _Layout, cols: dict):
    """MuJoCo's compiler refuses an inertia that breaks A + B >= C: a beam too short for its fixed
    axial inertia (below about 0.0155 m for the nominal m_link)."""
    for name, b, L in zip(("arm_L1", "arm_L2"), lay.links, (cols["L1"], cols["L2"])):
        Ix, Iy, Iz = _beam_inertia(kin.body_inertia[b], kin.body_mass[b], 2 * kin.body_ipos[b, 0], L)
        bad = (Ix + Iy < Iz) | (Ix + Iz < Iy) | (Iy + Iz < Ix)
        if bad.any():
            raise ValueError(f"model_fields: {name} = {L[bad][0]:g} m gives a beam whose inertia MuJoCo "
                             "refuses (A + B < C): no such model compiles")


def _check_sameframe(kin: mujoco.MjModel, lay: _Layout, cols: dict):
    for b, x, y in ((lay.base, cols["base_x"], cols["base_y"]), (lay.plate, cols["plate_x"], 0 * cols["plate_x"])):
        near = (np.abs(x) < _SAMEFRAME_EPS) & (np.abs(y) < _SAMEFRAME_EPS) & (abs(kin.body_ipos[b, 2]) < _SAMEFRAME_EPS)
        if (near != (kin.body_sameframe[b] == mujoco.mjtSameFrame.mjSAMEFRAME_BODY)).any():
            raise ValueError(f"model_fields: a sample puts body {kin.body(b).name}'s CoM on its frame "
                             "(body_sameframe is static in MJX)")


def stack_models(models) -> mjx.Model:
    """Stack ``mjx.Model``s of one structure along a new leading batch axis.

    Use it with ``jax.vmap(..., in_axes=(0, ...))``: each sample keeps the
    derived constants MuJoCo compiled for it.

    MJX keeps some NumPy arrays as static metadata. Those must agree, or the
    batch would run every sample with the first one's. The one exception is
    ``geom_rbound_hfield`` of geoms that take part in no contact: it is used only
    for culling collisions, so variants whose arm beams differ can share a batch.
    """
    models = list(models)
    flat = [jax.tree_util.tree_flatten(m) for m in models]
    treedef = flat[0][1]
    for m, (_, td) in zip(models[1:], flat[1:]):
        if td != treedef:
            _check_static_compatible(models[0], m)
    leaves = [jp.stack(xs) for xs in zip(*(f[0] for f in flat))]
    return jax.tree_util.tree_unflatten(treedef, leaves)


def _check_static_compatible(a: mjx.Model, b: mjx.Model):
    ia, ib = a._impl, b._impl
    for f in dataclasses.fields(ia):
        va, vb = getattr(ia, f.name), getattr(ib, f.name)
        if not isinstance(va, np.ndarray) or np.array_equal(va, vb):
            continue
        if f.name == "geom_rbound_hfield":
            in_pairs = set(np.asarray(a.pair_geom1).tolist()) | set(np.asarray(a.pair_geom2).tolist())
            differ = set(np.flatnonzero(va != vb).tolist())
            collides = (np.asarray(a.geom_contype) | np.asarray(a.geom_conaffinity)) != 0
            if not differ & in_pairs and not collides[list(differ)].any():
                continue
        raise ValueError(f"cannot batch these models: their static field {f.name} differs")
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray) and not np.array_equal(va, vb):
            raise ValueError(f"cannot batch these models: their static field {f.name} differs")
