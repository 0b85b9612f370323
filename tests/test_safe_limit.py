"""The safe plate limit: its quasi-static positions against closed forms, and its margin."""

import pytest

from aerobull_jax import safe_limit
from aerobull_jax.params import G


def test_nominal_l90_is_eq_4s_ideal_plate_position(params):
    pos = safe_limit.plate_positions(params, {}, mu_min=0.3, push_N=10.0)
    assert pos["l_90"] == pytest.approx(params.l_ideal, abs=1e-6)  # m L / m_S
    # d_max - L = mu N L0 / (m g), in plate terms times m / m_S
    excess = 0.3 * 10.0 * params.L0 / (params.m * G)
    assert pos["l_dmax"] - pos["l_90"] == pytest.approx(excess * params.m / params.m_S, rel=1e-6)


def test_a_forward_com_offset_moves_l90_by_the_mass_ratio(params):
    dx = 0.01
    a = safe_limit.plate_positions(params, {}, 0.3, 10.0)["l_90"]
    b = safe_limit.plate_positions(params, {"com_offset_x": dx}, 0.3, 10.0)["l_90"]
    # the base (m - m_S - m_tilt) moves dx: the plate must make up its moment
    assert a - b == pytest.approx(dx * params.m_base / params.m_S, rel=1e-6)


def test_the_limit_shrinks_with_the_uncertainty(params):
    est = {"com_offset_x": 0.005, "plate_mass_error": 0.0}
    tight = safe_limit.limit(params, est, {"com_offset_x": 1e-5, "plate_mass_error": 1e-4}, 0.3)
    loose = safe_limit.limit(params, est, {"com_offset_x": 1e-3, "plate_mass_error": 1e-2}, 0.3)
    assert tight["l_limit"] < tight["l_dmax"] - safe_limit.MARGIN_M + 1e-12
    assert loose["l_limit"] < tight["l_limit"] - 1e-3
