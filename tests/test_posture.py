"""The posture of least rotor power for a push (aerobull_jax/posture.py): it balances forces
and moments within its limits, no posture of a dense grid over (alpha, f) does better, and
it reproduces a planar hand estimate (issue 25's, checked by hand here)."""

import math

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax import energy, posture
from aerobull_jax.params import G, Params

P = Params()
MG = P.m * G
CASES = [(5.0, 0.5), (10.0, 0.2), (10.0, 0.5), (10.0, 0.8), (15.0, 0.5), (15.0, 1.0)]


@pytest.fixture(scope="module")
def best():
    pushes, mus = (jp.asarray([c[i] for c in CASES]) for i in (0, 1))
    out = jax.jit(jax.vmap(lambda f, mu: posture.optimal(P, f, mu)))(pushes, mus)
    return jax.tree.map(np.asarray, out)


def test_the_optimum_balances_forces_and_moments_within_its_limits(best):
    for i, (push, mu) in enumerate(CASES):
        a, F, T, f, d = (float(getattr(best, k)[i]) for k in ("alpha", "F", "T", "f", "d"))
        assert bool(best.feasible[i])
        assert T * math.sin(a) == pytest.approx(push, abs=1e-4)  # x: the push
        assert F + T * math.cos(a) + f == pytest.approx(MG, abs=1e-4)  # z: the weight
        # moments about the CoM (the rotors and the tip at one height: the push makes none)
        assert (P.L - d) * F - (P.L + d) * T * math.cos(a) + (P.L + P.L0 - d) * f == pytest.approx(0.0, abs=1e-4)
        assert abs(f) <= posture.MARGIN * mu * push + 1e-5 and d == pytest.approx(P.m_S / P.m * best.l[i], rel=1e-5)
        assert 0 <= F <= 4 * P.u_max and T <= 4 * P.u_max and 0 <= best.l[i] <= P.l_max + 1e-6


def test_no_posture_of_a_dense_grid_does_better(best):
    # every (alpha, f) on a 2000 x 401 grid, f anywhere in the friction cone's allowed share (not
    # only at the largest f, which the optimiser assumes): none beats the optimum, and the best of
    # them comes within 0.2% of it (the optimiser finds the optimum, not a worse point)
    alpha = np.linspace(0.02, math.pi / 2, 2000)[:, None]
    for i, (push, mu) in enumerate(CASES):
        f = np.linspace(-1, 1, 401)[None, :] * posture.MARGIN * mu * push
        grid = posture.at(P, push, jp.asarray(alpha), jp.asarray(f))
        power = np.where(np.asarray(grid.feasible), np.asarray(grid.power), np.inf)
        assert power.min() >= best.power[i] * (1 - 1e-5), (push, mu)
        assert power.min() <= best.power[i] * 1.002, (push, mu)


def test_the_hand_estimate_of_a_10_N_push():
    # by hand, momentum-theory power per group, 4 rotors each: l = 0 with no friction load is
    # tan(alpha) = 2 N / m g and F = T cos(alpha) = m g / 2, 1.15 x hover; alpha = 90 deg is
    # F = m g, T = N, 1.68 x; at mu = 0.5 with 4 N of friction load (0.8 of mu N) the best tilt
    # is about 34 deg, 0.97 x hover, with d = 43 mm (l = 0.15 m); at mu = 0.8, 0.87 x (l = 0.25 m)
    hover = energy.hover_power(energy.PowerModel(), MG)
    ref = posture.postures(P, 10.0)
    assert float(ref["l_0"].power) / hover == pytest.approx(1.153, abs=2e-3)
    assert float(ref["l_0"].l) == pytest.approx(0, abs=1e-6)
    assert float(ref["alpha_90"].power) / hover == pytest.approx(1.678, abs=2e-3)
    assert float(ref["alpha_90"].d) == pytest.approx(P.L, rel=1e-5)  # the CoM on the front rotors
    half = posture.optimal(P, 10.0, 0.5)
    assert float(half.power) / hover == pytest.approx(0.969, abs=2e-3)
    assert float(half.f) == pytest.approx(4.0, rel=1e-5) and float(half.d) == pytest.approx(0.043, abs=1e-3)
    assert float(posture.optimal(P, 10.0, 0.8).power) / hover == pytest.approx(0.868, abs=2e-3)


def test_the_ratios_to_hover_do_not_depend_on_the_power_models_constants():
    # the power is k T^(3/2) per rotor: k (radius, FM, eta, k_coax) scales every posture alike
    other = energy.PowerModel(eta=0.5, figure_of_merit=0.7)
    for model in (energy.PowerModel(), other):
        hover = energy.hover_power(model, MG)
        assert float(posture.optimal(P, 10.0, 0.5, model=model).power) / hover == pytest.approx(0.969, abs=2e-3)


def test_without_friction_the_best_posture_is_the_plate_at_home():
    # on a frictionless wall (a tiny mu) moving the CoM forward saves nothing: the best posture
    # is the plate at home, tan(alpha) = 2 N / m g (the closed loop's energy study finds its least
    # power at l = 0 too)
    best, home = posture.optimal(P, 10.0, 1e-6), posture.postures(P, 10.0)["l_0"]
    assert bool(best.feasible) and abs(float(best.f)) < 1e-4
    assert float(best.power) == pytest.approx(float(home.power), rel=1e-5)
    assert float(best.l) == pytest.approx(0.0, abs=1e-4)
    assert float(best.alpha) == pytest.approx(float(home.alpha), abs=1e-3)
