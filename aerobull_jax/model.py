"""MJCF variants of AEROBULL, built with ``mujoco.MjSpec`` and compiled by MuJoCo, so that the
derived constants (``body_subtreemass``, ``dof_invweight0``, ...) match the masses; a batch of N
variants' fields is computed by array arithmetic in ``model_fields``, checked against this."""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import pathlib

import jax
import mujoco
import numpy as np
from aerobull_jax._mjx import mjx

from aerobull_jax import axes
from aerobull_jax.params import Params, concrete_values

#: Rotor number -> (front?, side y sign, top layer?, spin sigma: +1 CCW).
#: The layout is written out in mjcf/aerobull.xml.
ROTORS = {
    1: (True, -1, True, +1),
    2: (True, +1, True, -1),
    3: (False, +1, True, +1),
    4: (False, -1, True, -1),
    5: (False, -1, False, +1),
    6: (True, -1, False, -1),
    7: (True, +1, False, +1),
    8: (False, +1, False, -1),
}
FRONT = (1, 2, 6, 7)
BACK = (3, 4, 5, 8)
#: MuJoCo's friction cones by name (``build_spec``'s ``cone``)
CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
#: Contact pairs against the wall; a variant's mu is their friction.
WALL_PAIRS = ("tip_wall", "ee_wall")
#: -, the smallest friction coefficient of a cone (MuJoCo's mjMINMU)
MU_MIN = 1e-5
#: Landing-gear pairs against the floor, kept only with ``floor_contacts=True``.
FLOOR_PAIRS = tuple(f"foot{i}_floor" for i in range(1, 5))
#: kg, the lightest base a negative extra_mass (a lighter base than Params') may leave
MIN_BASE_MASS = 0.1
_DEFAULT_BASE_MASS = Params().m_base  # kg, Variant's bound: build_spec checks its own params


def mjcf_path() -> str:
    """Path of ``aerobull.xml``: the installed package's copy, or the checkout's ``mjcf/``.

    An installed wheel maps the top-level ``mjcf/`` to ``aerobull_jax.mjcf``. Run
    from a source checkout, ``aerobull_jax`` has no such subpackage, and the file
    is beside the package instead.
    """
    try:
        return str(importlib.resources.files("aerobull_jax.mjcf").joinpath("aerobull.xml"))
    except ModuleNotFoundError:
        return str(pathlib.Path(__file__).resolve().parent.parent / "mjcf" / "aerobull.xml")


@functools.lru_cache(maxsize=1)
def _xml_text() -> str:
    with open(mjcf_path()) as f:
        return f.read()


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Variant:
    """What distinguishes one simulated vehicle/world from the nominal one.

    The controllers never see these values: they are the modelling errors and
    environment conditions that self-displacement has to cope with.
    """

    mu: float = 0.5  # -, tip/wall friction coefficient
    # -, friction along the wall's vertical (the seed's x-z plane) if >= 0; < 0: mu. A wall with
    # mu_z = 0 and lateral friction mu is frictionless in the plane of seed eqs. (1)-(7).
    mu_z: float = -1.0
    com_offset_x: float = 0.0  # m, base CoM error along x_B
    com_offset_y: float = 0.0  # m, base CoM error along y_B
    extra_mass: float = 0.0  # kg, unmodelled payload at the base CoM (< 0: a lighter base)
    plate_mass_error: float = 0.0  # kg, plate heavier (+) or lighter (-) than m_S
    motor_tau: float | None = None  # s, the rotors' true thrust time constant; None: Params.motor_tau
    arm_L1: float = 0.05  # m, first arm beam (seed Task 2: 0.05 in scenario a, 0.2 in b)
    arm_L2: float = 0.05  # m, second arm beam

    def __post_init__(self):
        vals = concrete_values(self, "Variant", optional=("motor_tau",))
        if vals is None:
            return
        if self.motor_tau is not None and self.motor_tau < 0:
            raise ValueError(f"Variant.motor_tau must be >= 0 s (None: Params'), got {self.motor_tau}")
        if self.mu < 0:
            raise ValueError(f"Variant.mu (friction) must be >= 0, got {self.mu}")
        if self.mu == 0 and self.mu_z > 0:
            raise ValueError("Variant.mu_z needs lateral friction: mu = 0 is a frictionless contact")
        # negative: a lighter base than Params'; build_spec checks it against its own params
        if _DEFAULT_BASE_MASS + self.extra_mass < MIN_BASE_MASS:
            raise ValueError(f"Variant.extra_mass must be >= {MIN_BASE_MASS - _DEFAULT_BASE_MASS:g} kg "
                             f"(a base of {MIN_BASE_MASS} kg), got {self.extra_mass}")
        for name in ("arm_L1", "arm_L2"):
            axes.AXES[name].check(vals[name], f"Variant.{name}")
        for name in ("com_offset_x", "com_offset_y"):
            axes.AXES[name].check(vals[name], f"Variant.{name}")


@dataclasses.dataclass(frozen=True)
class Index:
    """Static addresses into qpos/qvel/ctrl and the contact arrays."""

    qpos_root: int
    qvel_root: int
    qpos_tilt: int
    qvel_tilt: int
    qpos_plate: int
    qvel_plate: int
    act_rotor: tuple  # actuator ids of rotors 1..8, in rotor-number order
    act_tilt: int
    act_plate: int
    qpos_arm: int  # first of the two arm hinges (q1, q2 are adjacent)
    qvel_arm: int
    act_arm: tuple  # actuator ids of the arm motors (q1, q2)
    tip_pair: int  # pair id of the frame tip against the wall
    ee_pair: int  # pair id of the end effector against the wall
    base_body: int
    plate_body: int
    # the friction cone of the model (MJCF option ``cone``): elliptic, the default, bounds the
    # tangential force by |f_t| <= mu f_n; pyramidal by |f_y| + |f_z| <= mu f_n (its 4 edges' hull)
    elliptic_cone: bool = True


def index(model: mujoco.MjModel) -> Index:
    def jnt(name):
        return model.joint(name)

    def act(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    return Index(
        qpos_root=int(jnt("root").qposadr[0]),
        qvel_root=int(jnt("root").dofadr[0]),
        qpos_tilt=int(jnt("tilt").qposadr[0]),
        qvel_tilt=int(jnt("tilt").dofadr[0]),
        qpos_plate=int(jnt("plate").qposadr[0]),
        qvel_plate=int(jnt("plate").dofadr[0]),
        act_rotor=tuple(act(f"rotor{i}") for i in range(1, 9)),
        act_tilt=act("tilt"),
        act_plate=act("plate"),
        qpos_arm=int(jnt("arm_q1").qposadr[0]),
        qvel_arm=int(jnt("arm_q1").dofadr[0]),
        act_arm=(act("arm_q1"), act("arm_q2")),
        tip_pair=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, "tip_wall"),
        ee_pair=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PAIR, "ee_wall"),
        base_body=model.body("base").id,
        plate_body=model.body("plate").id,
        elliptic_cone=bool(model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC),
    )


def _rotor_pos(p: Params, i: int):
    """Rotor i's centre: in the base frame (front) or the tilt frame (back)."""
    front, side, top, _ = ROTORS[i]
    z = (0.5 if top else -0.5) * p.coax_gap
    if front:
        return [p.L, side * p.W, p.h_r + z]
    return [0.0, side * p.W, z]


def build_spec(params: Params = Params(), variant: Variant = Variant(),
               iterations: int | None = None, ls_iterations: int | None = None,
               floor_contacts: bool = False, tolerance: float | None = None,
               wall_contacts: bool = True, cone: str | None = None,
               impratio: float | None = None) -> mujoco.MjSpec:
    """The vehicle and world for ``params``, with ``variant``'s errors applied.

    ``floor_contacts`` keeps the four foot/floor pairs of the MJCF. Every task
    starts in hover and never lands, so by default they are dropped: MJX
    evaluates every pair on every step, whether or not it touches, and these
    four were 16 of the 28 constraint rows, about 30% of a CPU step. A run
    that falls toward the floor is flagged instead (``sim.Health.floor_z``).
    """
    p, v = params, variant
    spec = mujoco.MjSpec.from_string(_xml_text())
    if not floor_contacts:
        for name in FLOOR_PAIRS:
            spec.delete(spec.pair(name))
    # a free-flight model (``wall_contacts=False``, the probe's replay): nothing can touch the
    # wall, so its two pairs would only be collision work on every step
    if not wall_contacts:
        for name in WALL_PAIRS:
            spec.delete(spec.pair(name))
    # a model with no contact pairs has no cone to choose, and MJX 3.17's elliptic-cone solver
    # indexes with an empty float array when there are no contacts (a TypeError when traced)
    if not wall_contacts and not floor_contacts:
        spec.option.cone = CONES["pyramidal"]
    spec.option.timestep = p.dt
    if iterations is not None:
        spec.option.iterations = int(iterations)
    if ls_iterations is not None:
        spec.option.ls_iterations = int(ls_iterations)
    if tolerance is not None:
        spec.option.tolerance = float(tolerance)
    # the friction cone (None: the MJCF's elliptic one, impratio 10), for the cone comparison
    if cone is not None:
        if cone not in CONES:
            raise ValueError(f"cone must be one of {', '.join(CONES)}, got {cone!r}")
        spec.option.cone = CONES[cone]
    if impratio is not None:
        if not impratio >= 1.0:
            raise ValueError(f"impratio must be >= 1, got {impratio}")
        spec.option.impratio = float(impratio)

    # Geometry, from Params.
    L, W, h = p.L, p.W, p.h_r
    spec.geom("rail_left").fromto = [-L, W, h, L, W, h]
    spec.geom("rail_right").fromto = [-L, -W, h, L, -W, h]
    spec.geom("cross").fromto = [L, -W, h, L, W, h]
    spec.geom("spine").fromto = [-L, 0, h, L, 0, h]
    spec.geom("frame").fromto = [L, 0, h, p.x_tip - p.r_tip, 0, h]
    spec.geom("tip").pos = [p.x_tip - p.r_tip, 0, h]
    spec.geom("tip").size = [p.r_tip, 0, 0]
    spec.site("tip").pos = [p.x_tip, 0, h]
    spec.body("tilt_frame").pos = [-L, 0, h]
    spec.geom("tilt_bar").fromto = [0, -W, 0, 0, W, 0]
    for i in range(1, 9):
        pos = _rotor_pos(p, i)
        spec.site(f"rotor{i}").pos = pos
        spec.geom(f"prop{i}").pos = pos
        spec.geom(f"prop{i}").size = [p.r_rotor, spec.geom(f"prop{i}").size[1], 0]
        a = spec.actuator(f"rotor{i}")
        a.gear = [0, 0, 1, 0, 0, -ROTORS[i][3] * p.k_tau]
        a.ctrlrange = [0, p.u_max]
        # the rotor's lag: thrust (act) follows ctrl with time constant motor_tau, integrated
        # exactly by the engine (MuJoCo's filterexact, the same in MJX and C); 0 is no lag. A
        # variant's own tau is the true vehicle's; the controller keeps Params.motor_tau.
        _set_lag(a, p.motor_tau if v.motor_tau is None else v.motor_tau)
    # The arm: beams of variant length, light links and a heavy tool.
    mount = [p.arm_mount_x, 0, p.arm_mount_z]
    spec.site("arm_mount").pos = mount
    spec.body("arm_link1").pos = mount
    L1, L2 = v.arm_L1, v.arm_L2
    for name, Ln in (("arm_link1", L1), ("arm_link2", L2)):
        b = spec.body(name)
        b.mass = p.m_link
        b.ipos = [0.5 * Ln, 0, 0]
        b.inertia = [1e-6, p.m_link * Ln * Ln / 12 + 1e-7, p.m_link * Ln * Ln / 12 + 1e-7]
        spec.geom(name).fromto = [0, 0, 0, Ln, 0, 0]
    spec.body("arm_link2").pos = [L1, 0, 0]
    spec.body("tool").pos = [L2, 0, 0]
    spec.body("tool").mass = p.m_tool
    spec.geom("ee").size = [p.r_ee, 0, 0]
    for name in ("arm_q1", "arm_q2"):
        spec.actuator(name).ctrlrange = [-p.arm_tau_max, p.arm_tau_max]

    # Actuators of the tilt and the plate.
    tilt = spec.joint("tilt")
    # the stops sit beyond the servo's range, so that alpha = alpha_max is held by the servo
    tilt.range = [p.alpha_min - p.tilt_stop_margin, p.alpha_max + p.tilt_stop_margin]
    tilt.armature = p.servo_armature
    spec.actuator("tilt").ctrlrange = [p.alpha_min, p.alpha_max]
    _set_position_gains(spec.actuator("tilt"), p.servo_kp, p.servo_kv)
    _set_force_limit(spec.actuator("tilt"), p.servo_tau_max)
    plate = spec.joint("plate")
    plate.range = [0, p.stroke]
    plate.armature = p.plate_armature
    spec.actuator("plate").ctrlrange = [0, p.stroke]
    _set_position_gains(spec.actuator("plate"), p.plate_kp, p.plate_kv)
    _set_force_limit(spec.actuator("plate"), p.plate_f_max)

    # Masses. The base ipos balances the tilt frame so that the nominal CoM is
    # at O_B with l = 0 (seed: the CoM coincides with the CoG in free flight).
    m_base = p.m_base + v.extra_mass
    if m_base < MIN_BASE_MASS:
        raise ValueError(f"Variant.extra_mass leaves a base of {m_base} kg (at least {MIN_BASE_MASS})")
    base = spec.body("base")
    x_nom = p.m_tilt * L / p.m_base
    z_nom = -p.m_tilt * h / p.m_base
    # The payload sits at the nominal base CoM; the offset moves the whole base CoM.
    base.mass = m_base
    base.ipos = [x_nom + v.com_offset_x, v.com_offset_y, z_nom]
    base.inertia = [p.I_base_xx, p.I_base_yy, p.I_base_zz]
    spec.body("tilt_frame").mass = p.m_tilt
    # m_S counts the plate and the arm. The plate body's CoM is offset so that
    # plate + stowed arm have their CoM at x_B = l (seed eq. (4) then holds exactly).
    m_plate = p.m_S - p.m_arm + v.plate_mass_error
    if m_plate <= 0:
        raise ValueError(f"Variant.plate_mass_error leaves a plate of {m_plate} kg")
    pb = spec.body("plate")
    pb.mass = m_plate
    pb.ipos = [-p.m_arm * stowed_arm_com_x(p, L1, L2) / (p.m_S - p.m_arm), 0, 0]
    pb.inertia = _box_inertia(m_plate, p.l_S, 0.10, 0.02)

    # The contact frame's tangents are world +y, then -z (the wall's normal is -x), so
    # friction[1] is the vertical one. A pyramidal cone with one coefficient at 0 is
    # degenerate; MuJoCo's floor for it is mjMINMU = 1e-5, a force of 1e-4 N per 10 N.
    mu_z = v.mu if v.mu_z < 0 else max(v.mu_z, MU_MIN)
    for name in WALL_PAIRS if wall_contacts else ():
        spec.pair(name).friction = [v.mu, mu_z, 0.005, 0.0001, 0.0001]
    # mu = 0 is a frictionless contact, condim 1. A pyramidal cone with mu = 0 is
    # degenerate: MJX then loses the contact, and the C engine silently floors mu.
    # A condim-1 model has fewer constraint rows, so it cannot be stacked in
    # one batch with models that have friction.
    if v.mu == 0 and wall_contacts:
        for name in WALL_PAIRS:
            spec.pair(name).condim = 1
        # without friction there is no cone, and MJX has condim 1 on the pyramidal one only
        spec.option.cone = CONES["pyramidal"]
    return spec


def arm_points(q1, q2, L1, L2):
    """Plate-frame (x, z) of the elbow and the end effector, relative to the shoulder.

    Both hinges turn about +y_B, so angle q takes a beam from +x_B toward -z_B.
    """
    e = np.array([L1 * np.cos(q1), -L1 * np.sin(q1)])
    return e, e + np.array([L2 * np.cos(q1 + q2), -L2 * np.sin(q1 + q2)])


def stowed_arm_com_x(p: Params, L1: float, L2: float) -> float:
    """m, x_B of the stowed arm's CoM relative to the plate CoG."""
    elbow, ee = arm_points(p.q_stow1, p.q_stow2, L1, L2)
    x = p.m_link * 0.5 * elbow[0] + p.m_link * 0.5 * (elbow[0] + ee[0]) + p.m_tool * ee[0]
    return p.arm_mount_x + x / p.m_arm


def stowed_qpos(built: "Built", p: Params) -> np.ndarray:
    """qpos0 with the arm folded in its stowed pose (the free-flight configuration)."""
    qpos = np.array(built.mj_model.qpos0, dtype=np.float64)
    qpos[built.idx.qpos_arm:built.idx.qpos_arm + 2] = [p.q_stow1, p.q_stow2]
    return qpos


def _set_lag(act, tau):
    """A first-order lag of time constant tau (s) from ctrl to the actuator's input; 0: none."""
    if tau > 0:
        act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
        act.dynprm[0] = tau
        act.actlimited = False
    else:
        act.dyntype = mujoco.mjtDyn.mjDYN_NONE
        act.dynprm[0] = 1.0


def _set_force_limit(act, f_max):
    """Clamp the actuator's force to +-f_max (N or N m); 0: no limit."""
    if f_max > 0:
        act.forcelimited = True
        act.forcerange = [-f_max, f_max]
    else:
        act.forcelimited = False
        act.forcerange = [0.0, 0.0]


def _set_position_gains(act, kp, kv):
    act.gainprm[0] = kp
    act.biasprm[1] = -kp
    act.biasprm[2] = -kv


def _box_inertia(m, a, b, c):
    return [m / 12 * (b * b + c * c), m / 12 * (a * a + c * c), m / 12 * (a * a + b * b)]


@dataclasses.dataclass(frozen=True)
class Built:
    """One compiled variant: the C model, its MJX twin, and static addresses."""

    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    idx: Index


def build(params: Params = Params(), variant: Variant = Variant(), *,
          iterations: int | None = None, ls_iterations: int | None = None,
          floor_contacts: bool = False, tolerance: float | None = None, wall_contacts: bool = True,
          cone: str | None = None, impratio: float | None = None) -> Built:
    """Compile a variant with MuJoCo and put it on the JAX device (see ``build_spec``)."""
    spec = build_spec(params, variant, iterations, ls_iterations, floor_contacts, tolerance, wall_contacts,
                      cone, impratio)
    mj_model = spec.compile()
    return Built(mj_model, mjx.put_model(mj_model), index(mj_model))
