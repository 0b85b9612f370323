"""Static wrench analysis of the seed (eqs. (1)-(3) and (6)-(7)) and the CoM relation (eq. (4)).

All functions take and return JAX or NumPy arrays in SI units and are
differentiable. Square roots are guarded: where the back thrust cannot even
carry f_g (T2 < f_g), the horizontal force is 0 and so is its gradient, not NaN.
"""

from __future__ import annotations

import jax.numpy as jp

#: Seed values for the statics figures (Sec. II-A): G0 = 30 N, T2 = 20 N, l1 + l2 = 0.27 m.
G0 = 30.0
T2 = 20.0
L12 = 0.27


def _safe_sqrt_pos(x):
    """sqrt(x) for x > 0, else 0, with a finite gradient everywhere."""
    pos = x > 0
    return jp.where(pos, jp.sqrt(jp.where(pos, x, 1.0)), 0.0)


def f_g(r_l, G0=G0):
    """N, back-thrust component opposing gravity, eq. (1): ``f_g = G0 r_l``."""
    return G0 * r_l


def T1(r_l, G0=G0):
    """N, front thrust, eq. (2): ``T1 = G0 (1 - r_l)``."""
    return G0 * (1.0 - r_l)


def f_c(r_l, G0=G0, T2=T2):
    """N, horizontal contact force, eq. (3): ``f_c = f_h = sqrt(T2^2 - f_g^2)``.

    It is 0 where f_g > T2: the back rotors cannot hold that share of the weight.
    """
    fg = f_g(r_l, G0)
    return _safe_sqrt_pos(T2 * T2 - fg * fg)


def r_l_where_fc_zero(G0=G0, T2=T2):
    """-, the r_l at which f_c reaches 0: ``T2 / G0`` (the seed rounds it to 0.7)."""
    return T2 / G0


def r_l_from_d(d, L):
    """-, r_l = l1/(l1 + l2) for a CoM displaced by d (m) from the middle of rotors at +-L (m).

    l1 = L - d is the CoM-to-front-rotor distance, l1 + l2 = 2 L.
    """
    return (L - d) / (2.0 * L)


def f_g_arm(f_C1, l_C, l12=L12):
    """N, back-thrust component opposing gravity with the arm pushing, eq. (6): ``f_C1 l_C/(l1+l2)``."""
    return f_C1 * l_C / l12


def f_h_arm(f_C1, l_C, T2=T2, l12=L12):
    """N, total horizontal push f_C1 + f_C2, eq. (7): ``f_h = sqrt(T2^2 - f_g^2)``."""
    fg = f_g_arm(f_C1, l_C, l12)
    return _safe_sqrt_pos(T2 * T2 - fg * fg)


def f_C2_arm(f_C1, l_C, T2=T2, l12=L12):
    """N, the alignment-frame share of the push, ``f_h - f_C1`` (negative: infeasible)."""
    return f_h_arm(f_C1, l_C, T2, l12) - f_C1


def d_from_l(l, m_S, m):
    """m, CoM displacement for plate position l (m), eq. (4): ``d = (m_S/m) l``."""
    return m_S / m * l


def l_for_d(d, m_S, m):
    """m, plate position for a CoM displacement d (m), the inverse of eq. (4)."""
    return m / m_S * d


def l_ideal(L, m_S, m):
    """m, plate position for the optimal CoM d = L (r_l = 0): ``m L / m_S``."""
    return l_for_d(L, m_S, m)


def summary(G0=G0, T2=T2) -> dict:
    """The statics numbers the seed quotes, computed (never hard-coded)."""
    fc_half = float(f_c(0.5, G0, T2))
    return {
        "G0_N": G0,
        "T2_N": T2,
        "l12_m": L12,
        "fc_at_rl_half_N": fc_half,
        "fc_over_T2_at_rl_half": fc_half / T2,
        "rl_where_fc_zero": float(r_l_where_fc_zero(G0, T2)),
        "fc_at_rl_zero_N": float(f_c(0.0, G0, T2)),
        "fc_over_T2_at_rl_zero": float(f_c(0.0, G0, T2)) / T2,
    }
