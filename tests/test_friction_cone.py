"""The slip test reads the cone the model uses: MuJoCo's pyramidal cone bounds the tangential
force by |f_y| + |f_z| <= mu f_n, so a tip sliding along a diagonal is at the Coulomb limit at
mu f_n / sqrt(2) of Euclidean force, where a Euclidean test never fires; the elliptic cone (the
MJCF's, impratio 10) bounds the Euclidean norm."""

import dataclasses

import mujoco
import numpy as np
import pytest

from aerobull_jax import model
from aerobull_jax.sim.health import friction_at_limit

MU = 0.5
#: a sphere on three slide joints (it cannot roll; the two along the wall damped, so that a slide
#: stays slow) pressed on a wall (the plane x = 0) by 10 N and pulled along the wall's diagonal
#: (y = z) by 4 N: more than the pyramid holds there (mu f_n / sqrt(2) = 3.54 N), less than the
#: elliptic cone's mu f_n = 5 N
XML = """<mujoco><option timestep="0.002" gravity="0 0 0" cone="{cone}" impratio="{impratio}"/>
<worldbody><geom name="wall" type="plane" size="1 1 .01" zaxis="1 0 0"/>
<body pos="0.05 0 0"><joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 1 0" damping="20"/>
<joint type="slide" axis="0 0 1" damping="20"/><geom name="ball" type="sphere" size="0.05" mass="0.5"/></body>
</worldbody><contact><pair geom1="ball" geom2="wall" condim="3" friction="{mu} {mu}"/></contact></mujoco>"""


def _sliding_force(cone: str, impratio: float = 1.0):
    m = mujoco.MjModel.from_xml_string(XML.format(cone=cone, impratio=impratio, mu=MU))
    d = mujoco.MjData(m)
    push = np.array([-10.0, 4.0 / np.sqrt(2), 4.0 / np.sqrt(2)])
    for _ in range(500):  # 1 s
        d.xfrc_applied[1, :3] = push
        mujoco.mj_step(m, d)
    f = np.zeros(6)
    mujoco.mj_contactForce(m, d, 0, f)
    # the contact frame's normal is the wall's +x; its tangents span the wall (y, z)
    frame = d.contact[0].frame.reshape(3, 3)
    world = frame.T @ f[:3]  # the force on the ball, in the world
    return np.array([-world[0], world[1], world[2]]), d.qvel[1:3].copy()


def test_the_pyramid_holds_the_l1_bound_and_the_test_sees_a_diagonal_slide():
    f, v = _sliding_force("pyramidal")
    f_n = -f[0]  # the tip-force convention: f[0] is minus the normal force
    assert f_n == pytest.approx(10.0, rel=0.02) and np.all(v > 0.005)  # it slides
    ft = np.abs(f[1:])
    # sliding on the pyramid: the L1 norm of the friction is mu f_n, its Euclidean norm 1/sqrt(2) of it
    assert ft.sum() == pytest.approx(MU * f_n, rel=0.03)
    assert np.hypot(*ft) == pytest.approx(MU * f_n / np.sqrt(2), rel=0.03)
    idx = model.build(cone="pyramidal", impratio=1.0).idx
    assert not idx.elliptic_cone
    assert bool(friction_at_limit(idx, f, MU, f_n, 0.95))
    # a Euclidean test would have called this slide stuck
    assert np.hypot(*ft) < 0.95 * MU * f_n


def test_the_elliptic_cone_holds_the_same_pull_and_bounds_the_euclidean_norm():
    f, v = _sliding_force("elliptic", impratio=10.0)
    f_n = -f[0]
    assert np.all(np.abs(v) < 1e-3)  # 4 N is inside mu f_n = 5 N: it sticks
    assert np.hypot(*f[1:]) == pytest.approx(4.0, rel=0.03)
    ell = model.build().idx
    assert ell.elliptic_cone  # the MJCF's cone
    idx = dataclasses.replace(ell, elliptic_cone=False)
    assert not bool(friction_at_limit(ell, f, MU, f_n, 0.95))  # 0.8 of its cone
    assert bool(friction_at_limit(ell, f * np.array([1.0, 1.2, 1.2]), MU, f_n, 0.95))  # 0.96 of it
    # the same force on the pyramid's bound: 1.13 of it
    assert bool(friction_at_limit(idx, f, MU, f_n, 0.95))
