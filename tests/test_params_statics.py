import numpy as np
import jax
import jax.numpy as jp
import pytest

from aerobull_jax import statics
from aerobull_jax.params import Params


def test_seed_statics_values():
    s = statics.summary()
    # seed: f_c = 0.65 T2 at r_l = 0.5 (exactly sqrt(1 - 0.75^2) = 0.661)
    assert s["fc_over_T2_at_rl_half"] == pytest.approx(0.65, abs=0.015)
    assert s["fc_over_T2_at_rl_half"] == pytest.approx(np.sqrt(1 - 0.75**2), rel=1e-6)
    # seed: f_c approaches 0 at r_l = 0.7; the exact zero is T2/G0 = 2/3
    assert s["rl_where_fc_zero"] == pytest.approx(0.7, abs=0.04)
    assert float(statics.f_c(s["rl_where_fc_zero"] - 1e-6)) < 0.1
    assert float(statics.f_c(s["rl_where_fc_zero"] + 1e-3)) == 0.0
    # seed: f_c = T2 at r_l = 0, and T1 + f_g = G0 everywhere (vertical balance)
    assert s["fc_at_rl_zero_N"] == pytest.approx(statics.T2)
    r = np.linspace(0, 1, 11)
    np.testing.assert_allclose(statics.T1(r) + statics.f_g(r), statics.G0)


def test_arm_statics_eqs_5_6():
    # eqs. (6)-(7): with l_C = 0 all of T2 pushes; a longer l_C leaves less push.
    assert float(statics.f_h_arm(5.0, 0.0)) == pytest.approx(statics.T2)
    f1 = np.linspace(0.5, 15, 30)
    assert np.all(statics.f_h_arm(f1, 0.15) < statics.f_h_arm(f1, 0.10))
    fg = 10.0 * 0.1 / 0.27
    assert float(statics.f_h_arm(10.0, 0.1)) == pytest.approx(np.sqrt(400 - fg**2))


def test_statics_gradients_are_finite_past_the_zero():
    g = jax.grad(lambda r: statics.f_c(r))(jp.array(0.9))
    assert np.isfinite(g) and g == 0.0
    g = jax.grad(lambda r: statics.f_c(r))(jp.array(0.5))
    # d/dr sqrt(T2^2 - (G0 r)^2) = -G0^2 r / f_c
    assert float(g) == pytest.approx(-30.0**2 * 0.5 / np.sqrt(400 - 225), rel=1e-5)


def test_com_relation_and_ideal_plate_position():
    p = Params()
    assert statics.d_from_l(0.25, p.m_S, p.m) == pytest.approx(0.0721, abs=1e-4)
    assert p.l_ideal == pytest.approx(statics.l_ideal(p.L, p.m_S, p.m))
    # the chosen L puts alpha = 90 deg near the seed's l = 0.25 m
    assert p.l_ideal == pytest.approx(0.25, abs=0.03)
    # the stroke admits the seed's l* = 0.281 m
    assert p.stroke >= 0.281


@pytest.mark.parametrize("kw, field", [
    (dict(m_S=3.12), "m_S"),
    (dict(m_S=4.0), "m_S"),
    (dict(m_S=0.0), "m_S"),
    (dict(m_S=-0.1), "m_S"),
    (dict(L0=0.1), "L0"),
    (dict(L=-0.07), "L"),
    (dict(W=-0.1), "W"),
    (dict(l_S=0.0), "l_S"),
    (dict(motor_tau=-0.01), "motor_tau"),
    (dict(m_tool=float("nan")), "m_tool"),
    (dict(dt=0.003), "dt"),
])
def test_params_validation_names_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        Params(**kw)


def test_params_is_a_pytree():
    p = Params()
    leaves = jax.tree.leaves(p)
    assert len(leaves) > 20
    doubled = jax.tree.map(lambda x: 2 * jp.asarray(x), p)
    assert doubled.L == pytest.approx(2 * p.L)
    # vmapping over a batch of params works (traced values skip validation)
    batch = jax.tree.map(lambda x: jp.stack([x, x]), p)
    out = jax.vmap(lambda q: q.m_S / q.m * q.L)(batch)
    assert out.shape == (2,)
