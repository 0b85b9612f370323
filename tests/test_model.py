import mujoco
import numpy as np
import jax
import jax.numpy as jp
import pytest
from aerobull_jax._mjx import mjx

from aerobull_jax import model, sim
from aerobull_jax.control.allocation import allocate, wrench_of
from aerobull_jax.params import G


def _ctrl(idx, nu, thrust, alpha, l):
    ctrl = np.zeros(nu)
    ctrl[list(idx.act_rotor)] = thrust
    ctrl[idx.act_tilt] = alpha
    ctrl[idx.act_plate] = l
    return ctrl


def _settle_rotors(m, d):
    """With the rotors' lag, their force is their state (act): a steady state has act = ctrl."""
    for a in range(m.nu):
        if m.actuator_actadr[a] >= 0:
            d.act[m.actuator_actadr[a]] = d.ctrl[a]


def test_xml_matches_params_defaults(params):
    # The packaged XML and the builder agree: the defaults of Params are in the file.
    raw = mujoco.MjModel.from_xml_path(model.mjcf_path())
    m = model.build(params, floor_contacts=True).mj_model
    assert m.opt.disableflags == raw.opt.disableflags
    for name in ("body_mass", "body_ipos", "body_inertia", "body_pos", "site_pos", "geom_pos",
                 "geom_size", "jnt_range", "actuator_gear", "actuator_ctrlrange",
                 "actuator_gainprm", "actuator_biasprm", "actuator_dyntype", "actuator_dynprm",
                 "actuator_forcerange", "actuator_forcelimited", "pair_friction", "dof_armature"):
        np.testing.assert_allclose(getattr(m, name), getattr(raw, name), atol=1e-9, err_msg=name)


def test_masses(built, params):
    m = built.mj_model
    assert m.body_subtreemass[built.idx.base_body] == pytest.approx(3.12)
    # the plate with its arm and tool is m_S
    assert m.body_subtreemass[built.idx.plate_body] == pytest.approx(0.9)
    assert m.body_mass[m.body("tool").id] == pytest.approx(params.m_tool)
    assert params.m == 3.12 and params.m_S == 0.9


#: one jitted forward for the module's tests (the same shapes: one compile)
#: the suite's one jitted mjx.step (tests/test_realism.py, tests/test_implicit.py; conftest's
#: task1_physics group): a step's data hold what mj_forward computes at the state it starts from
#: (qacc, the contacts), then the integrated state
_step = jax.jit(mjx.step)


def test_loads_in_mjx(built):
    d = mjx.make_data(built.mjx_model)
    d = _step(built.mjx_model, d)
    assert np.all(np.isfinite(np.asarray(d.qacc)))
    # the wall contacts' slots, read off the model without a compile, are the full pass's
    geoms = np.asarray(d._impl.contact.geom)
    m = built.mj_model
    for slot, (a, b) in zip(sim.contact_slots(built), sim.WALL_CONTACTS):
        assert set(geoms[slot].tolist()) == {m.geom(a).id, m.geom(b).id}


def _hover_qacc_c(built, params):
    m = built.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = model.stowed_qpos(built, params)
    a = allocate(params, jp.array([0.0, params.m * G, 0, 0, 0]), 0.0)
    d.ctrl[:] = _ctrl(built.idx, m.nu, np.asarray(a.thrust), 0.0, 0.0)
    _settle_rotors(m, d)
    mujoco.mj_forward(m, d)
    # the arm servos hold the stowed arm against gravity
    arm = slice(built.idx.qvel_arm, built.idx.qvel_arm + 2)
    d.ctrl[list(built.idx.act_arm)] = d.qfrc_bias[arm]
    mujoco.mj_forward(m, d)
    return np.asarray(a.thrust), d


def test_hover_thrust_balances_weight_in_c(built, params):
    thrust, d = _hover_qacc_c(built, params)
    assert thrust.sum() == pytest.approx(params.m * G, rel=1e-5)
    # A level vehicle with the hover thrusts does not accelerate or rotate.
    np.testing.assert_allclose(d.qacc, 0.0, atol=1e-4)


def test_hover_thrust_balances_weight_in_mjx(built, params):
    thrust, d_c = _hover_qacc_c(built, params)
    dx = mjx.make_data(built.mjx_model)
    # placed as make_data's arrays are: an uncommitted input would lower (and compile) another program
    put = lambda x: jax.device_put(np.asarray(x, np.float32), dx.qpos.sharding)  # noqa: E731
    dx = dx.replace(ctrl=put(d_c.ctrl), act=put(d_c.act), qpos=put(d_c.qpos))
    dx = _step(built.mjx_model, dx)
    np.testing.assert_allclose(np.asarray(dx.qacc)[:6], 0.0, atol=5e-3)
    np.testing.assert_allclose(np.asarray(dx.qacc), d_c.qacc, atol=5e-3)


def test_tilt_90_turns_back_thrust_into_plus_x(built, params):
    m = built.mj_model
    d = mujoco.MjData(m)
    d.qpos[built.idx.qpos_tilt] = np.pi / 2
    thrust = np.zeros(8)
    thrust[[2, 3, 4, 7]] = 3.0  # rotors 3, 4, 5, 8
    d.ctrl[:] = _ctrl(built.idx, m.nu, thrust, np.pi / 2, 0.0)
    _settle_rotors(m, d)
    mujoco.mj_forward(m, d)
    f = d.qfrc_actuator[:3]  # world force on the free base (vehicle is level)
    np.testing.assert_allclose(f, [12.0, 0.0, 0.0], atol=1e-6)
    for i in (3, 4, 5, 8):
        zaxis = d.site(f"rotor{i}").xmat.reshape(3, 3)[:, 2]
        np.testing.assert_allclose(zaxis, [1, 0, 0], atol=1e-9)


@pytest.mark.parametrize("l", [0.1, 0.25])
def test_plate_moves_com_by_mS_over_m(built, params, l):
    # m_S counts the plate and the stowed arm (seed: the arm is on the plate).
    m = built.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = model.stowed_qpos(built, params)
    d.qpos[built.idx.qpos_plate] = l
    mujoco.mj_forward(m, d)
    com = d.subtree_com[built.idx.base_body] - d.xpos[built.idx.base_body]
    # eq. (4) is along x_B. The arm on its shoulder post raises the CoM by a few mm;
    # the seed ignores the vertical offset, and so may the controllers.
    np.testing.assert_allclose(com[:2], [params.m_S / params.m * l, 0], atol=1e-9)
    assert abs(com[2]) < 5e-3


def test_allocation_inverts_the_rotor_geometry(params):
    rng = np.random.default_rng(0)
    for _ in range(20):
        d = rng.uniform(0, 0.04)
        w = np.array([rng.uniform(0, 8), rng.uniform(26, 32), rng.uniform(-.3, .3),
                      rng.uniform(-.15, .15), rng.uniform(-.05, .05)])
        a = allocate(params, jp.asarray(w), d)
        assert np.all(np.asarray(a.thrust) > 0) and np.all(np.asarray(a.thrust) < params.u_max)
        np.testing.assert_allclose(wrench_of(params, a.thrust, a.alpha, d), w, atol=1e-4)


def test_allocation_at_d_equal_L_tilts_to_90(params):
    # Seed: with the CoM on the front rotors, the back thrust is all horizontal.
    a = allocate(params, jp.array([10.0, params.m * G, 0, params.h_r * 10.0, 0]), params.L)
    assert float(a.alpha) == pytest.approx(np.pi / 2, abs=1e-4)
    assert float(a.thrust[jp.array([2, 3, 4, 7])].sum()) == pytest.approx(10.0, rel=1e-4)


def test_the_back_pairs_yaw_the_vehicle_once_tilted(params):
    # Pushing at alpha = 90 deg with the CoM on the front rotors, a yaw moment of 0.4 N m (what
    # about 1 N of lateral drag makes about the tip) is beyond the front pairs' drag torque alone;
    # the back pairs' left-right difference makes it, and the wrench is delivered whole.
    w = jp.array([10.0, params.m * G, 0.0, params.h_r * 10.0, 0.4])
    front_only = allocate(params, w, params.L)
    made = np.asarray(wrench_of(params, front_only.thrust, front_only.alpha, params.L))
    assert made[4] < 0.3  # saturated: the front pairs cannot
    a = allocate(params, w, params.L, alpha_now=jp.asarray(np.pi / 2))
    assert np.all(np.asarray(a.thrust) > 0) and np.all(np.asarray(a.thrust) < params.u_max)
    np.testing.assert_allclose(wrench_of(params, a.thrust, a.alpha, params.L), w, atol=1e-4)
    left, right = (float(a.thrust[jp.array(ix)].sum()) for ix in ([2, 7], [3, 4]))  # rotors 3, 8 | 4, 5
    # the least-squares share of the two levers (W against 4 k_tau per N): most of it, here
    a_f, b_y = 4 * params.k_tau, -params.W
    assert left - right == pytest.approx(b_y * 0.4 / (a_f ** 2 + b_y ** 2), rel=1e-4)
    assert b_y ** 2 / (a_f ** 2 + b_y ** 2) > 0.8
    # in hover the back pairs cannot yaw (their thrust is vertical): nothing changes
    h = jp.array([0.0, params.m * G, 0.0, 0.0, 0.05])
    np.testing.assert_array_equal(np.asarray(allocate(params, h, 0.0, alpha_now=jp.zeros(())).thrust),
                                  np.asarray(allocate(params, h, 0.0).thrust))


def test_allocation_gradient_is_finite_at_zero_wrench(params):
    g = jax.grad(lambda w: allocate(params, w, 0.0).alpha)(jp.zeros(5))
    assert np.all(np.isfinite(np.asarray(g)))


def test_variant_friction_and_asymmetry(params):
    v = model.Variant(mu=0.8, com_offset_x=0.01, com_offset_y=-0.005, extra_mass=0.2)
    b = model.build(params, v)
    m = b.mj_model
    assert m.pair_friction[b.idx.tip_pair, 0] == pytest.approx(0.8)
    assert m.body_mass[b.idx.base_body] == pytest.approx(params.m_base + 0.2)
    nominal = model.build(params).mj_model
    np.testing.assert_allclose(m.body_ipos[b.idx.base_body] - nominal.body_ipos[b.idx.base_body],
                               [0.01, -0.005, 0.0], atol=1e-12)
    # Derived constants match a model edited by hand and re-derived by mj_setConst,
    # and differ from the stale ones that editing body_mass alone would leave.
    fresh = model.build(params).mj_model
    fresh.body_mass[b.idx.base_body] += 0.2
    fresh.body_ipos[b.idx.base_body] = m.body_ipos[b.idx.base_body]
    stale_subtree = fresh.body_subtreemass.copy()
    stale_invweight = fresh.dof_invweight0.copy()
    d = mujoco.MjData(fresh)
    mujoco.mj_setConst(fresh, d)
    for name in ("body_subtreemass", "dof_invweight0", "body_invweight0"):
        np.testing.assert_allclose(getattr(m, name), getattr(fresh, name), rtol=1e-9, err_msg=name)
    assert not np.allclose(stale_subtree, m.body_subtreemass)
    assert not np.allclose(stale_invweight, m.dof_invweight0)
    # and the mjx twin carries them
    np.testing.assert_allclose(np.asarray(b.mjx_model.body_subtreemass), m.body_subtreemass, rtol=1e-6)


@pytest.mark.parametrize("kw, field", [
    (dict(mu=-0.1), "mu"), (dict(extra_mass=-2.5), "extra_mass"), (dict(com_offset_x=0.2), "com_offset_x")])
def test_variant_validation(kw, field):
    with pytest.raises(ValueError, match=field):
        model.Variant(**kw)


def test_only_intended_contacts(built):
    m = built.mj_model
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    pairs = {frozenset((m.geom(int(m.pair_geom1[i])).name, m.geom(int(m.pair_geom2[i])).name))
             for i in range(m.npair)}
    wall = {frozenset(("tip", "wall")), frozenset(("ee", "wall"))}
    assert pairs == wall  # the tasks fly: no floor pairs unless asked for
    m = model.build(floor_contacts=True).mj_model
    pairs = {frozenset((m.geom(int(m.pair_geom1[i])).name, m.geom(int(m.pair_geom2[i])).name))
             for i in range(m.npair)}
    assert pairs == wall | {frozenset((f"foot{i}", "floor")) for i in range(1, 5)}


@pytest.mark.parametrize("L", [0.05, 0.2])
def test_arm_beam_variants(params, L):
    b = model.build(params, model.Variant(arm_L1=L, arm_L2=L))
    m = b.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = model.stowed_qpos(b, params)
    d.qpos[b.idx.qpos_arm:b.idx.qpos_arm + 2] = 0.0  # arm straight along +x_B
    mujoco.mj_forward(m, d)
    reach = d.site("ee").xpos - d.site("arm_mount").xpos
    np.testing.assert_allclose(reach, [2 * L, 0, 0], atol=1e-9)
    # the stowed CoM of plate + arm stays at l = 0 for either beam length
    d.qpos[:] = model.stowed_qpos(b, params)
    mujoco.mj_forward(m, d)
    com = d.subtree_com[b.idx.plate_body] - d.xpos[b.idx.base_body]
    assert com[0] == pytest.approx(0.0, abs=1e-9)


def test_model_builds_from_a_source_checkout():
    # Run from the repository root, Python imports the source tree, whose MJCF is in
    # the top-level mjcf/ rather than the installed aerobull_jax.mjcf.
    import os
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, "-c", "from aerobull_jax import model; model.build()"],
                       cwd=root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-500:]


def test_no_two_rotor_discs_overlap_at_any_tilt_and_the_energy_model_uses_their_radius(built, params):
    # one radius: the MJCF's discs are Params.r_rotor, and so is the energy model's rotor
    from aerobull_jax import energy

    m, idx = built.mj_model, built.idx
    R = float(m.geom("prop1").size[0])
    assert R == params.r_rotor == energy.PowerModel().radius
    d = mujoco.MjData(m)
    for alpha in np.linspace(params.alpha_min, params.alpha_max, 13):
        d.qpos[:] = model.stowed_qpos(built, params)
        d.qpos[idx.qpos_tilt] = alpha
        mujoco.mj_kinematics(m, d)
        c = {i: d.geom_xpos[m.geom(f"prop{i}").id].copy() for i in range(1, 9)}
        n = {i: d.geom_xmat[m.geom(f"prop{i}").id].reshape(3, 3)[:, 2] for i in range(1, 9)}
        half = float(m.geom("prop1").size[1])
        for i in range(1, 9):
            for j in range(i + 1, 9):
                coaxial = model.ROTORS[i][:2] == model.ROTORS[j][:2]
                if coaxial:
                    # one axis, parallel discs: apart along it by the coaxial gap, beyond their thickness
                    gap = abs(float(n[i] @ (c[j] - c[i])))
                    assert abs(float(n[i] @ n[j])) > 1 - 1e-9 and gap > 2 * half + 0.02, (i, j, alpha)
                else:
                    # the discs' bounding spheres are apart: the discs cannot touch, whatever the tilt
                    assert np.linalg.norm(c[j] - c[i]) > 2 * R, (i, j, alpha)
    # a radius that would overlap the front and back discs is refused
    with pytest.raises(ValueError, match="no two rotor discs overlap"):
        params.replace(r_rotor=params.L + 0.001)


def test_the_cone_option_builds_that_cone_and_the_slip_test_reads_it(params):
    # the cone comparison's models (experiments/cone_compare.py): the engine's cone and impratio, and
    # the Index the slip test reads
    e = model.build(params, cone="pyramidal", impratio=1.0)
    assert e.mj_model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and e.mj_model.opt.impratio == 1.0
    d = model.build(params)  # the MJCF's: elliptic, impratio 10
    assert d.mj_model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and d.mj_model.opt.impratio == 10.0
    assert d.idx.elliptic_cone and not e.idx.elliptic_cone
    for kw, msg in ((dict(cone="round"), "cone must be one of"), (dict(impratio=0.5), "impratio must be >= 1")):
        with pytest.raises(ValueError, match=msg):
            model.build(params, **kw)
