"""The posture of least rotor power for a push (aerobull_jax/posture.py): it balances moments
within its limits, no posture of a dense grid over (alpha, f) does better, and it matches the
planar statics written out again in NumPy, the reference postures' closed forms, and issue
25's hand estimate."""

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


def test_the_optimum_balances_moments_within_its_limits(best):
    # at() builds T and F from the x and z balances; the moment about the CoM is checked here with
    # the d it reports, and every limit, the friction cone's share included
    for i, (push, mu) in enumerate(CASES):
        a, F, T, f, d, l = (float(getattr(best, k)[i]) for k in ("alpha", "F", "T", "f", "d", "l"))
        assert bool(best.feasible[i])
        assert (P.L - d) * F - (P.L + d) * T * math.cos(a) + (P.L + P.L0 - d) * f == pytest.approx(0.0, abs=1e-4)
        assert abs(f) <= posture.MARGIN * mu * push + 1e-5
        assert 0 <= F <= 4 * P.u_max and T <= 4 * P.u_max and -1e-6 <= l <= P.l_max + 1e-6 and a <= P.alpha_max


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


def _by_hand(push, mu, margin=posture.MARGIN, n=200001):
    """The same statics written out again in NumPy (not posture's code): power over hover of
    the tilt scan's best, f at the largest value its limits allow, and that tilt and f."""
    mg, k = MG, 1.0  # k cancels in the ratio to hover
    a = np.linspace(math.asin(push / (4 * P.u_max)), math.pi / 2, n)
    cot = 1 / np.tan(a)
    T = push / np.sin(a)
    # d = (L mg - 2 L N cot a + L0 f) / mg from the moment balance; l = d m / m_S <= l_max; F >= 0
    f = np.minimum.reduce([np.full_like(a, margin * mu * push),
                           (P.l_max * P.m_S / P.m * mg - P.L * mg + 2 * P.L * push * cot) / P.L0, mg - push * cot])
    F = mg - push * cot - f
    d = (P.L * mg - 2 * P.L * push * cot + P.L0 * f) / mg
    ok = (F >= 0) & (F <= 4 * P.u_max) & (d >= 0)
    power = np.where(ok, 4 * k * (F / 4) ** 1.5 + 4 * k * (T / 4) ** 1.5, np.inf)
    i = int(np.argmin(power))
    return power[i] / (8 * k * (mg / 8) ** 1.5), a[i], f[i]


def test_the_optimum_matches_the_planar_closed_form_within_1_percent(best):
    # the acceptance: against the planar statics written out by hand; and the two reference
    # postures in closed form: l = 0 with no friction load is F = T cos(alpha) = m g / 2, alpha = 90 deg
    # is F = m g, T = N
    hover = energy.hover_power(energy.PowerModel(), MG)
    for i, (push, mu) in enumerate(CASES):
        ratio, a, f = _by_hand(push, mu)
        assert float(best.power[i]) / hover == pytest.approx(ratio, rel=1e-2), (push, mu)
        assert float(best.power[i]) / hover <= ratio * (1 + 1e-4), (push, mu)  # and no worse than the scan
    for push in (5.0, 10.0, 15.0):
        ref = posture.postures(P, push)
        T0 = math.hypot(MG / 2, push)
        home = (4 * (MG / 8) ** 1.5 + 4 * (T0 / 4) ** 1.5) / (8 * (MG / 8) ** 1.5)  # F / 4 = m g / 8
        seed = (4 * (MG / 4) ** 1.5 + 4 * (push / 4) ** 1.5) / (8 * (MG / 8) ** 1.5)
        assert float(ref["l_0"].power) / hover == pytest.approx(home, rel=1e-4)
        assert float(ref["alpha_90"].power) / hover == pytest.approx(seed, rel=1e-4)
        assert float(ref["l_0"].l) == pytest.approx(0, abs=1e-6)
        assert float(ref["alpha_90"].d) == pytest.approx(P.L, rel=1e-5)  # the CoM on the front rotors
    # the issue's own estimate for 10 N, to its two digits: 1.15 x, 1.68 x, and 0.97 x at mu 0.5 with
    # d = 43 mm (l = 0.15 m), 0.87 x at mu 0.8
    half = posture.optimal(P, 10.0, 0.5)
    assert round(float(half.power) / hover, 2) == 0.97 and round(float(half.d), 3) == 0.043
    assert round(float(posture.optimal(P, 10.0, 0.8).power) / hover, 2) == 0.87


def test_more_friction_never_costs_more():
    # the friction cone only widens the feasible set: the least power cannot rise with mu
    mus = jp.linspace(0.1, 1.0, 10)
    power = np.asarray(jax.vmap(lambda mu: posture.optimal(P, 10.0, mu).power)(mus))
    assert np.all(np.diff(power) <= 1e-3) and power[-1] < power[0] - 50.0


def test_without_friction_the_best_posture_is_the_plate_at_home():
    # on a frictionless wall (a tiny mu) moving the CoM forward saves nothing: the best posture
    # is the plate at home, tan(alpha) = 2 N / m g, held there by the l >= 0 stop (the plate
    # cannot go behind its home; the closed loop's energy study finds its least power at l = 0 too)
    best, home = posture.optimal(P, 10.0, 1e-6), posture.postures(P, 10.0)["l_0"]
    assert bool(best.feasible) and abs(float(best.f)) < 1e-4
    assert float(best.power) == pytest.approx(float(home.power), rel=1e-5)
    assert float(best.l) == pytest.approx(0.0, abs=1e-4)
    assert float(best.alpha) == pytest.approx(float(home.alpha), abs=1e-3)
