"""Unit facts of the controllers (no simulation)."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax.control.attitude import AttitudeGains, attitude, desired_rotation
from aerobull_jax.control.impedance import ImpedanceGains, impedance
from aerobull_jax.control.self_displacement import (SelfDisplacementGains, SelfDisplacementState,
                                                    self_displacement)
from aerobull_jax.control.types import NO_CAP, Measurement, Reference
from aerobull_jax.params import G, Params

P = Params()


def meas(alpha=0.5, f_n=10.0, l=0.1, R=None, p=(0.0, 0.0, 1.0)):
    return Measurement(p=jp.asarray(p), R=jp.eye(3) if R is None else R, v=jp.zeros(3),
                       omega=jp.zeros(3), alpha=jp.asarray(alpha), l=jp.asarray(l),
                       f_n=jp.asarray(f_n), q_arm=jp.zeros(2), qd_arm=jp.zeros(2),
                       f_ee=jp.asarray(0.0))


def ref(sd=True, home=False, l_fixed=-1.0, p=(0.0, 0.0, 1.0)):
    return Reference(p=jp.asarray(p), v=jp.zeros(3), yaw=jp.asarray(0.0), sd_enable=jp.asarray(sd),
                     plate_home=jp.asarray(home), l_fixed=jp.asarray(l_fixed),
                     T_back_max=jp.asarray(NO_CAP))


def state(e_int=0.0, t_contact=1.0, l_ref=0.1):
    return SelfDisplacementState(e_int=jp.asarray(e_int), t_contact=jp.asarray(t_contact),
                                 l_ref=jp.asarray(l_ref))


G_SD = SelfDisplacementGains()


def test_pi_law_is_eq_5_through_the_rate_limiter():
    e = P.alpha_max - 0.5
    l_ref, st = self_displacement(G_SD, P, meas(alpha=0.5), ref(), state(e_int=1.0, l_ref=0.3))
    assert float(st.e_int) == pytest.approx(1.0 + e * P.control_dt)
    l_cmd = float(G_SD.k_alpha * e + G_SD.k_alpha_i * 1.0)
    # the command is eq. (5); the plate reference approaches it at the rate limit
    assert float(l_ref) == pytest.approx(max(l_cmd, 0.3 - P.l_rate * P.control_dt), abs=1e-6)


def test_pi_is_gated_on_stable_contact():
    # No load on the tip: no integration, and the plate is sent home.
    l_ref, st = self_displacement(G_SD, P, meas(f_n=0.0), ref(), state(e_int=2.0, l_ref=0.2))
    assert float(st.e_int) == 2.0 and float(st.t_contact) == 0.0
    assert float(l_ref) == pytest.approx(0.2 - P.l_rate * P.control_dt)
    # A fresh contact has to last t_contact before the law runs.
    _, st = self_displacement(G_SD, P, meas(), ref(), state(e_int=2.0, t_contact=0.0))
    assert float(st.e_int) == 2.0


def test_pi_anti_windup_at_the_stroke():
    big = float(P.stroke / G_SD.k_alpha_i) + 10.0  # command well past the stroke
    l_ref, st = self_displacement(G_SD, P, meas(alpha=0.2), ref(), state(e_int=big, l_ref=P.l_max))
    assert float(st.e_int) == pytest.approx(big, rel=1e-6)
    # the command stops at the software limit, l_margin short of the end stop
    assert float(l_ref) == pytest.approx(P.l_max) and P.l_max == pytest.approx(P.stroke - 0.002)


def test_plate_home_resets_and_l_fixed_overrides():
    _, st = self_displacement(G_SD, P, meas(), ref(home=True), state(e_int=3.0))
    assert float(st.e_int) == 0.0
    l_ref, _ = self_displacement(G_SD, P, meas(), ref(l_fixed=0.28), state(l_ref=0.28))
    assert float(l_ref) == pytest.approx(0.28)


def test_pi_gradient_wrt_gains_is_finite():
    def out(k):
        g = SelfDisplacementGains(k_alpha=k[0], k_alpha_i=k[1])
        return self_displacement(g, P, meas(), ref(), state(e_int=0.5, l_ref=0.2))[0]
    g = jax.grad(out)(jp.array([0.05, 0.085]))
    assert np.all(np.isfinite(np.asarray(g)))


def test_impedance_push_equals_stiffness_times_penetration():
    gains = ImpedanceGains()
    F, _ = impedance(gains, P, meas(p=(0.62, 0.0, 1.0)), ref(p=(0.87, 0.0, 1.0)), jp.asarray(0.0))
    assert float(F[0]) == pytest.approx(float(gains.K[0]) * 0.25, rel=1e-5)
    assert float(F[2]) == pytest.approx(P.m * G, rel=1e-5)


def test_attitude_level_hover_needs_no_torque():
    F = jp.array([0.0, 0.0, P.m * G])
    w, _ = attitude(AttitudeGains(), P, meas(), (F, jp.asarray(0.0)), jp.zeros(3))
    np.testing.assert_allclose(np.asarray(w), [0, P.m * G, 0, 0, 0], atol=1e-5)


def test_attitude_rolls_toward_lateral_force_and_keeps_pitch_level():
    Rd = desired_rotation(jp.array([5.0, 3.0, 30.0]), jp.asarray(0.0))
    z = np.asarray(Rd[:, 2])
    assert z[1] > 0 and z[0] == pytest.approx(0.0, abs=1e-7)  # +y tilt only
    # a nose-up error gives a nose-down (positive) pitch torque
    th = 0.1
    R = jp.array([[np.cos(th), 0, -np.sin(th)], [0, 1, 0], [np.sin(th), 0, np.cos(th)]])
    w, _ = attitude(AttitudeGains(), P, meas(R=R), (jp.array([0.0, 0, 30.0]), jp.asarray(0.0)), jp.zeros(3))
    assert float(w[3]) > 0


def test_pi_law_is_eq_5_with_the_rate_limit_inactive():
    # The plate reference already sits at eq. (5)'s command, so the rate limit does not
    # act: a change of alpha moves the command by -k_alpha * dalpha (the P part), and a
    # change of the integral by k_alpha_i * de_int (the I part), exactly.
    alpha, e_int = 1.2, 2.0
    e = P.alpha_max - alpha
    l_cmd = float(G_SD.k_alpha * e + G_SD.k_alpha_i * e_int)
    assert 0 < l_cmd < P.l_max

    def l_ref(alpha, e_int):
        out, st = self_displacement(G_SD, P, meas(alpha=alpha), ref(), state(e_int=e_int, l_ref=l_cmd))
        return float(out), float(st.e_int)

    l0, int0 = l_ref(alpha, e_int)
    assert l0 == pytest.approx(l_cmd, abs=1e-6)  # at the command: no rate-limit step taken
    assert int0 == pytest.approx(e_int + e * P.control_dt, rel=1e-6)  # integrates e_alpha dt
    da = 1e-3  # rad, within one rate-limit step (l_rate dt = 0.4 mm per tick)
    assert (l_ref(alpha + da, e_int)[0] - l0) == pytest.approx(-float(G_SD.k_alpha) * da, rel=1e-3)
    de = 2e-3  # rad s
    assert (l_ref(alpha, e_int + de)[0] - l0) == pytest.approx(float(G_SD.k_alpha_i) * de, rel=1e-3)


GUARD = P.replace(sd_law="guarded")


def latched(e_int=3.0, l_latch=0.25):
    return SelfDisplacementState(e_int=jp.asarray(e_int), t_contact=jp.asarray(1.0), l_ref=jp.asarray(0.25),
                                 latched=jp.asarray(True), l_latch=jp.asarray(l_latch))


def test_the_guarded_law_unwinds_past_the_front_rotors_and_holds_through_a_dip_once_latched():
    dt, at_stop = P.control_dt, P.alpha_max + P.tilt_stop_margin  # the tilt held on its stop
    over = np.radians(95.0)  # the allocation asks past 90 deg: the CoM is past the front rotors
    # the seed's law reads the measured tilt: its error is -margin at most, however far over
    _, s = self_displacement(G_SD, P, meas(alpha=at_stop, l=0.25), ref(), latched(), over)
    assert float(s.e_int) == pytest.approx(3.0 - P.tilt_stop_margin * dt)
    # the guarded law reads the allocation's tilt: it unwinds by all of the over-displacement
    _, s = self_displacement(G_SD, GUARD, meas(alpha=at_stop, l=0.25), ref(), state(e_int=3.0), over)
    assert bool(s.latched)  # the tilt reached Zone 2 while the law ran
    assert float(s.e_int) == pytest.approx(3.0 + (P.alpha_max - over) * dt)
    # it latched on this tick: its ceiling is this tick's command of eq. (5)
    l_raw = float(G_SD.k_alpha) * (P.alpha_max - over) + float(G_SD.k_alpha_i) * 3.0
    assert float(s.l_latch) == pytest.approx(l_raw, rel=1e-6)
    # a gust dips the tilt to 80 deg: the seed's law pushes the plate further out, the latched law
    # holds it at its ceiling (0.25 m: the command when it latched)
    dip = np.radians(80.0)
    _, s = self_displacement(G_SD, P, meas(alpha=dip, l=0.25), ref(), latched(), dip)
    assert float(s.e_int) == pytest.approx(3.0 + (P.alpha_max - dip) * dt)
    l_ref, s = self_displacement(G_SD, GUARD, meas(alpha=dip, l=0.25), ref(), latched(), dip)
    assert float(s.e_int) == 3.0 and bool(s.latched) and float(l_ref) <= 0.25 + 1e-7
    # below its ceiling (after an over-displacement took the plate back) the same dip lets it return
    low = 1.0  # rad s: eq. (5) commands about 0.09 m, under the 0.25 m ceiling
    _, s = self_displacement(G_SD, GUARD, meas(alpha=dip, l=0.1), ref(), latched(e_int=low), dip)
    assert float(s.e_int) == pytest.approx(low + (P.alpha_max - dip) * dt) and float(s.l_latch) == 0.25
    # before the latch it integrates the allocation's tilt error as the seed's law does the measured one
    _, a = self_displacement(G_SD, P, meas(alpha=0.5), ref(), state(e_int=1.0), 0.9)
    _, b = self_displacement(G_SD, GUARD, meas(alpha=0.9), ref(), state(e_int=1.0), 0.5)
    assert not bool(b.latched) and float(b.e_int) == pytest.approx(float(a.e_int))
    # sending the plate home clears the latch
    _, s = self_displacement(G_SD, GUARD, meas(alpha=at_stop), ref(home=True), latched(), over)
    assert not bool(s.latched) and float(s.e_int) == 0.0 and float(s.l_latch) >= 1.0  # and its ceiling


def test_an_unknown_law_is_refused():
    with pytest.raises(ValueError, match="sd_law must be one of seed, guarded"):
        P.replace(sd_law="ratchet")
