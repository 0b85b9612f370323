"""Property tests of the pure functions (hypothesis): the allocation inverts the rotor
geometry over random CoM displacements and tilts, the statics identities hold for any
r_l, and Params refuses invalid values by name."""

import math

import jax
import jax.numpy as jp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from aerobull_jax import statics
from aerobull_jax.control.allocation import allocate, allocation_matrix, wrench_of
from aerobull_jax.control.types import NO_CAP
from aerobull_jax.params import Params

P = Params()
_alloc = jax.jit(lambda w, d: allocate(P, w, d, jp.asarray(NO_CAP)))
_wrench = jax.jit(lambda u, a, d: wrench_of(P, u, a, d))
_matrix = jax.jit(lambda d, v: allocation_matrix(d, P) @ v)


@settings(max_examples=60, deadline=None)
@given(d=st.floats(0.0, 0.07), alpha=st.floats(0.0, math.radians(85)), T_b=st.floats(4.0, 20.0),
       F_f=st.floats(12.0, 28.0), F_roll=st.floats(-1.0, 1.0), delta=st.floats(-0.5, 0.5))
def test_allocation_round_trip(d, alpha, T_b, F_f, F_roll, delta):
    # Virtual inputs inside every rotor's range give a wrench; allocating that wrench gives
    # thrusts and a tilt that make it again (the model's own per-rotor geometry).
    v = jp.array([F_f, T_b * math.cos(alpha), T_b * math.sin(alpha), F_roll, delta])
    w = _matrix(d, v)
    a = _alloc(w, d)
    assert float(a.alpha) == pytest.approx(alpha, abs=1e-4)
    assert np.all(np.asarray(a.thrust) > 0) and np.all(np.asarray(a.thrust) < P.u_max)
    np.testing.assert_allclose(np.asarray(_wrench(a.thrust, a.alpha, d)), np.asarray(w), rtol=1e-4, atol=1e-3)


_alloc_at = jax.jit(lambda w, d, a: allocate(P, w, d, jp.asarray(NO_CAP), a))


@settings(max_examples=60, deadline=None)
@given(d=st.floats(0.0, 0.07), alpha=st.floats(0.0, math.radians(90)), T_b=st.floats(4.0, 20.0),
       F_f=st.floats(12.0, 28.0), tau_x=st.floats(-0.2, 0.2), tau_z=st.floats(-0.3, 0.3))
def test_allocation_with_back_yaw_delivers_the_wrench_at_its_tilt(d, alpha, T_b, F_f, tau_x, tau_z):
    # At the tilt it is told the back rotors have, the allocation with the back pairs' yaw makes
    # the asked wrench again (whatever of it the rotors' range allows), by the per-rotor geometry.
    w = _matrix(d, jp.array([F_f, T_b * math.cos(alpha), T_b * math.sin(alpha), 0.0, 0.0])).at[2].set(tau_x)
    w = w.at[4].set(tau_z)
    a = _alloc_at(w, d, jp.asarray(alpha))
    assert float(a.alpha) == pytest.approx(alpha, abs=1e-4)
    u = np.asarray(a.thrust)
    # where a rotor saturates the wrench cannot be whole; assume(), not an if: hypothesis fails the
    # test (a health check) if too few cases are left to check, instead of passing on none
    assume(np.all(u > 0) and np.all(u < P.u_max))
    np.testing.assert_allclose(np.asarray(_wrench(a.thrust, a.alpha, d)), np.asarray(w), rtol=1e-4, atol=1e-3)


@settings(max_examples=40, deadline=None)
@given(d=st.floats(0.0, 0.07), H=st.floats(5.0, 30.0), tau_y=st.floats(-0.3, 0.3), T_max=st.floats(8.0, 20.0))
def test_the_back_thrust_cap_keeps_the_moment(d, H, tau_y, T_max):
    # Capped, the back group gives at most T_max and the lift asked. Where T_max can also make
    # the pitch moment asked, it is made and the push gets the rest; where even no push leaves
    # too little (the back group's share of the weight exceeds T_max), the push is 0.
    Fz = P.m * 9.81
    w = jp.array([H, Fz, 0.0, tau_y, 0.0])
    a = allocate(P, w, d, jp.asarray(T_max))
    F_f, V_b, H_c = (float(x) for x in a.virtual[:3])
    assert math.hypot(H_c, V_b) <= T_max * (1 + 1e-5)
    np.testing.assert_allclose(F_f + V_b, Fz, rtol=1e-5)
    aa, b = (tau_y + (P.L - d) * Fz) / (2 * P.L), P.h_r / (2 * P.L)
    uncapped = np.asarray(jp.linalg.solve(allocation_matrix(d, P), w))
    if math.hypot(uncapped[2], uncapped[1]) <= T_max:
        np.testing.assert_allclose(np.asarray(a.virtual), uncapped, rtol=1e-5, atol=1e-5)
    elif (aa * b) ** 2 - (1 + b * b) * (aa * aa - T_max ** 2) > 1e-6:
        np.testing.assert_allclose(float(_matrix(d, a.virtual)[3]), tau_y, atol=1e-4)
        assert math.hypot(H_c, V_b) == pytest.approx(T_max, rel=1e-5)
    else:
        assert H_c == 0.0 and abs(V_b) == pytest.approx(T_max, rel=1e-6)


@settings(max_examples=100, deadline=None)
@given(r=st.floats(0.0, 1.0), G0=st.floats(5.0, 100.0), ratio=st.floats(0.05, 1.0))
def test_statics_identities(r, G0, ratio):
    T2 = ratio * G0
    # vertical balance (eqs. (1)-(2)) and the thrust split (eq. (3)) where f_c > 0
    assert float(statics.T1(r, G0) + statics.f_g(r, G0)) == pytest.approx(G0, rel=1e-6)
    fc, fg = float(statics.f_c(r, G0, T2)), float(statics.f_g(r, G0))
    if fg < T2:
        assert fc ** 2 + fg ** 2 == pytest.approx(T2 ** 2, rel=1e-5)
    else:
        assert fc == 0.0
    # eqs. (6)-(7): more arm force or a longer lever leaves less push
    assert float(statics.f_h_arm(2.0, 0.1, T2)) >= float(statics.f_h_arm(3.0, 0.1, T2))
    assert float(statics.f_h_arm(2.0, 0.1, T2)) >= float(statics.f_h_arm(2.0, 0.15, T2))


POSITIVE = ("m", "m_S", "L", "W", "L0", "l_S", "u_max", "alpha_rate", "l_rate", "servo_kp", "plate_kp")


@settings(max_examples=50, deadline=None)
@given(name=st.sampled_from(POSITIVE), x=st.one_of(st.floats(-10.0, 0.0), st.just(math.nan), st.just(math.inf)))
def test_params_refuse_invalid_values_by_name(name, x):
    with pytest.raises(ValueError, match=name):
        Params(**{name: x})
