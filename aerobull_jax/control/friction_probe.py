"""The friction probe of the energy posture: the vehicle measures the wall's mu itself before it
leans on it (issue 25, part 3; the seed's "identify ... safely" applied to friction).

The probe walks the statics optimum's path (``posture.path``): it asks the wall for a growing
friction capacity ``s`` (N, at ``Task1Config.probe_rate`` N/s), with the plate at the optimum's l for
that capacity and the lean at its friction load (``probe_s``, ``probe_l``, ``probe_f``: the table of
the path), so that the moments balance all along and a slip does not pitch the vehicle. It
advances only while the plate keeps up (``PLATE_TOL``).

**The slip.** At the Coulomb limit the tip starts to slide down the wall, which the vehicle sees
in its own measured velocity: the tip's, ``v + R (omega x r_tip)``. A one-sided CUSUM of the
downward tip velocity (drift ``K_V``, threshold ``H_M``: against the velocity's 0.01 m/s noise a false
alarm about once in e^10 excursions) stops the probe. It sees a slide once it runs faster than
``K_V``: on the engine the slip is slow at first and speeds up as the lean keeps growing past the
limit, and the alarm came 1-4 mm into it (experiments/friction_probe_check.py). The slip began
when the CUSUM last left zero (its change-time estimate), which is late by the slip's slow start:
part of the estimate's bias below. With the tip odometer (``Task1Config.odometer``, on in the
energy posture; an ``axes`` row) the CUSUM runs on the odometer's downward steps instead (``K_ODO``, ``H_ODO``):
its reading's noise is 10 um, not 10 mm/s, so it calls the slip once the tip has gone ``H_ODO``
beyond its drift, and the estimate has its own calibration (``BIAS_ODO``, ``REL_SD_ODO``). After the probe the CUSUM re-arms as the posture's own slip
watch (``slipped_after``), beside the lean's position watch.

**The friction.** The momentum observer (``control.observer``: velocity, thrust commands, mass)
gives the external force: its vertical component less its vertical bias measured in free flight
(the approach, where nothing touches: ``bz``) is the friction the wall carries; its -x component is
the normal force (the probe divides by the larger of it and the push set-point: the observer reads
the normal low, which would overstate mu). While the tip sticks, that friction follows the lean
asked (seen through the observer's first-order lag, with a gain b near 1, the altitude loop's P
term and the pitch taking part, and an offset a, the friction the push had already loaded): the
probe fits ``friction = a + b asked`` by recursive least squares as it goes, with a memory of
``T_MEMORY_S``, learning while the CUSUM is at zero. Then

    mu_hat = (a + b asked at the slip's start) / normal / (1 + BIAS),

``BIAS`` being its calibrated bias (not applied to a censored probe, which had no slip), with a
standard deviation from the fit's covariance and residual variance (scaled by ``CORRELATED``: the
residuals are of low-passed signals), the slip's start known only to within its CUSUM excursion,
and a calibrated relative term (``REL_SD``). The capacity flown from then on is ``margin * max(mu_hat - k sd, 0) * push``
(``Task1Config.margin``; k is ``Task1Config.probe_k_lower``, ``K_LOWER`` by default), reached at
``Task1Config.probe_unload`` (``UNLOAD``) times the probe's rate: the two gains ``lean_tuning`` tunes. The margin is on the lean
asked: the wall carries ``a + b`` times it (``friction_carried_N`` in the job's summary). A probe
that reaches the path's end (the stroke) without a slip reports the friction there as a lower
bound (``censored``); one that the push's end cuts short stays unfinished, and nothing is flown
after it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp

#: points of the path's table (``posture.path``; ``Task1Config``'s default is idle)
PATH_POINTS = 25
#: m, the plate within this of the path's l lets the probe advance
PLATE_TOL = 0.003
#: s, the low-pass of the observer's friction and normal, and of the asked lean seen through its lag
TAU_S = 0.2
#: s, the free-flight bias's low-pass (during the approach)
TAU_BIAS_S = 1.0
#: s, the fit's residual variance's averaging time
TAU_VAR_S = 1.0
#: the residuals are of low-passed signals (TAU_S, and the observer's own lag): neighbouring ones are
#: not independent, and the fit's covariance, which counts them as such, is scaled up by about the
#: ticks per independent residual
CORRELATED = 2.0 * TAU_S / 0.01
#: m/s and m, the slip CUSUM's drift and threshold on the downward tip velocity
K_V, H_M = 0.01, 0.0005
#: m/s and m, the same with the tip odometer (``Task1Config.odometer``), on its downward steps: its
#: reading's 10 um noise does not add up over a CUSUM's excursion (the steps telescope), so the
#: threshold is 7 sd of a difference of two readings; the drift is 7 times the contact's creep at a
#: 4 N hold on the MJCF's contact (0.14 mm/s at impratio 10; 0.02 mm/s at 100; one flight each,
#: experiments/results/contact_creep.md), so that the creep is not called a slip
K_ODO, H_ODO = 0.001, 0.0001
#: s, the fit's memory (a forgetting factor: the slope near the slip, not the probe's start,
#: extrapolates to it)
T_MEMORY_S = 2.0
#: the estimate's relative bias, divided out, and the relative sd of what is left, added to its sd
#: (both calibrated: the mean and the sd of mu_hat / mu - 1 over the 20 flights of
#: experiments/friction_probe_check.py at 10 N, +4.7% and 1.4%, before the correction; the pushes of
#: 5 and 15 N are held out to check them)
BIAS, REL_SD = 0.047, 0.014
#: the same with the tip odometer, fitted the same way to a first run of the same 20 flights flown with
#: it on the contact at impratio 100 (experiments/friction_probe_check.py --odometer --impratio 100, on
#: this project's CPU): -0.86% and 3.07%. The committed run of them (another host, jax 0.11.2) gave
#: -0.95% and 3.09%; on the MJCF's impratio 10 (the contact held out, the walls, seeds and push the
#: same), 17 probes of the 20 finished, at -1.7% and 2.9%. The error trends with mu, from 5-7% under at
#: 0.2 to 1-4% over at 0.8, which REL_SD_ODO counts as scatter over these five walls
BIAS_ODO, REL_SD_ODO = -0.009, 0.031
#: s, after the probe the slip watch re-anchors on the measured tip for this long, while its
#: low-pass (``Task1Config.lean_tau``, 0.3 s) catches up with the probe's slip
T_SETTLE_S = 1.0
#: s, after the probe's alarm the CUSUM re-arms this much later, as the posture's watch (the unload
#: stops the probe's own slip within about 0.1 s)
T_REARM_S = 0.2
#: the lower bound of mu that the posture trusts: the estimate less this many sd (``Task1Config.probe_k_lower``'s
#: default)
K_LOWER = 2.0
#: the unload's rate, in the probe's rates (``Task1Config.probe_unload``'s default)
UNLOAD = 40.0
#: the stages
WAITING, PROBING, DONE = 0, 1, 2


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ProbeState:
    bz: jax.Array  # () N, the observer's vertical force in free flight (its bias), low-passed
    fric: jax.Array  # () N, the friction the wall carries (observer), low-passed
    normal: jax.Array  # () N, the wall's normal force (observer), low-passed
    ask_o: jax.Array  # () N, the lean asked, through the observer's lag
    ask: jax.Array  # () N, the same, low-passed as ``fric``
    asked: jax.Array  # () N, the lean asked last tick (``lean.lean``'s force)
    s: jax.Array  # () N, the friction capacity flown (the path's parameter)
    theta: jax.Array  # (2,) N, -: the stuck fit friction = theta[0] + theta[1] * asked
    P: jax.Array  # (2, 2) the fit's (unscaled) covariance
    var: jax.Array  # () N^2, the fit's residual variance
    t_fit: jax.Array  # () s, time fitted
    cusum: jax.Array  # () m, the slip CUSUM (armed while probing, and again after it, as the posture's watch)
    slipped_after: jax.Array  # () bool, the CUSUM called a slip after the probe (the posture's own; latched)
    t_done: jax.Array  # () s, how long the probe has been done
    asked0: jax.Array  # () N, the lean asked when the CUSUM last left zero
    stage: jax.Array  # () int32: WAITING, PROBING, DONE
    mu_hat: jax.Array  # () -, the estimate (at the slip, or the path's end)
    mu_sd: jax.Array  # () -, its standard deviation
    censored: jax.Array  # () bool, no slip by the path's end: mu_hat is a lower bound
    k_lower: jax.Array  # () sd, the lower bound's distance from the estimate (``Task1Config.probe_k_lower``)
    z_odo: jax.Array  # () m, the tip odometer's z last tick (its steps feed the CUSUM with ``Task1Config.odometer``)

    @staticmethod
    def zero():
        z = jp.zeros(())
        return ProbeState(bz=z, fric=z, normal=z, ask_o=z, ask=z, asked=z, s=z, theta=jp.array([0.0, 1.0]),
                          P=jp.diag(jp.array([100.0, 1.0])), var=jp.asarray(0.01), t_fit=z, cusum=z, slipped_after=jp.zeros((), bool), t_done=z, asked0=z,
                          stage=jp.zeros((), jp.int32), mu_hat=z, mu_sd=z, censored=jp.zeros((), bool),
                          k_lower=jp.asarray(K_LOWER, z.dtype), z_odo=z)

    def lower(self):
        """The lower bound of mu the posture trusts: the estimate less ``k_lower`` sd (0 at least)."""
        return jp.maximum(self.mu_hat - self.k_lower * self.mu_sd, 0.0)


def path_at(cfg, s):
    """(friction load N, plate l m) of the statics optimum for a friction capacity ``s`` (N)."""
    return jp.interp(s, cfg.probe_s, cfg.probe_f), jp.interp(s, cfg.probe_s, cfg.probe_l)


def tip_velocity(p, meas):
    """m/s, the measured velocity (world) of the tip sphere's centre: ``v + R (omega x r)``."""
    r = jp.array([p.x_tip - p.r_tip, 0.0, p.h_r])
    return meas.v + meas.R @ jp.cross(meas.omega, r)


def step(p, cfg, K_o, r, meas, st: ProbeState, free_flight, active):
    """One control tick: (the friction capacity to fly s in N, new ProbeState).

    ``r``: (3,) N, the observer's external force (world); ``meas``: the Measurement (velocity,
    attitude, rates, plate encoder); ``K_o``: 1/s, the observer's bandwidth; ``free_flight``: nothing
    touches yet (the approach); ``active``: the phase that holds the posture (the probe starts with it)."""
    dt = p.control_dt
    a = dt / TAU_S
    bz = jp.where(free_flight, st.bz + dt / TAU_BIAS_S * (r[2] - st.bz), st.bz)
    fric = st.fric + a * (r[2] - bz - st.fric)
    normal = st.normal + a * (-r[0] - st.normal)
    ask_o = st.ask_o + jp.minimum(K_o * dt, 1.0) * (st.asked - st.ask_o)
    ask = st.ask + a * (ask_o - st.ask)
    stage = jp.where(active & (st.stage == WAITING), PROBING, st.stage)
    # only while the posture's phase lasts: a probe the push's end cut short stays unfinished
    probing = (stage == PROBING) & active
    # the slip: a CUSUM of the tip's downward velocity, and where its excursion began; armed from the
    # probe's start (a wall that gives in the fit's warm-up is called too, with the prior's wide sd)
    # (or of the odometer's downward steps, with Task1Config.odometer)
    odo = cfg.odometer > 0.5
    down = jp.where(odo, (st.z_odo - meas.tip[1]) / dt, -tip_velocity(p, meas)[2])
    k_v, h_m = jp.where(odo, K_ODO, K_V), jp.where(odo, H_ODO, H_M)
    watching = probing | ((st.stage == DONE) & active & (st.t_done > T_REARM_S))
    cusum = jp.where(watching, jp.maximum(st.cusum + (down - k_v) * dt, 0.0), 0.0)
    asked0 = jp.where(st.cusum > 0, st.asked0, st.asked)
    slipped = probing & (cusum > h_m)
    slipped_after = st.slipped_after | ((st.stage == DONE) & watching & (cusum > h_m))
    s_end = cfg.probe_s[-1]
    at_end = probing & (st.s >= s_end)
    finish = probing & (slipped | at_end)
    # the stuck fit (recursive least squares with a memory of T_MEMORY_S) learns while the CUSUM is at zero
    x = jp.array([1.0, ask])
    resid = fric - x @ st.theta
    learn = probing & (cusum <= 0)
    Px = st.P @ x
    lam = 1.0 - dt / T_MEMORY_S
    gain = Px / (lam + x @ Px)
    theta = jp.where(learn, st.theta + gain * resid, st.theta)
    P = jp.where(learn, (st.P - jp.outer(gain, Px)) / lam, st.P)
    P = 0.5 * (P + P.T)  # kept symmetric against float32 drift
    var = jp.where(learn, st.var + dt / TAU_VAR_S * (resid ** 2 - st.var), st.var)
    t_fit = jp.where(learn, st.t_fit + dt, st.t_fit)
    # the friction at the slip's start (or at the path's end), from the fit of the asked lean then
    at = jp.where(slipped, asked0, st.asked)
    x0 = jp.array([1.0, at])
    f_hat = x0 @ theta
    # its variance: the fit's, and the start's uncertainty over the excursion (uniform)
    f_var = CORRELATED * jp.maximum(x0 @ P @ x0, 0.0) * var + (theta[1] * (st.asked - at)) ** 2 / 12.0
    # the normal: the larger of the observer's and the push the impedance loop holds, so that an error
    # of either does not overstate mu
    n_safe = jp.maximum(jp.maximum(normal, cfg.f_push), 1.0)
    # the bias is the slip's: a probe that reached the path's end without one is not corrected
    bias = jp.where(slipped, jp.where(odo, BIAS_ODO, BIAS), 0.0)
    rel_sd = jp.where(odo, REL_SD_ODO, REL_SD)
    mu0 = f_hat / n_safe / (1.0 + bias)
    mu_hat = jp.where(finish, mu0, st.mu_hat)
    mu_sd = jp.where(finish, jp.sqrt(f_var / (n_safe * (1.0 + bias)) ** 2 + (rel_sd * mu0) ** 2 + 1e-12), st.mu_sd)
    censored = jp.where(finish, ~slipped, st.censored)
    stage = jp.where(finish, DONE, stage)
    # the capacity: up the path while the plate keeps up; once done, to the margin of the lower bound
    _, l_now = path_at(cfg, st.s)
    keeps_up = jp.abs(meas.l - l_now) < PLATE_TOL
    up = jp.minimum(st.s + jp.where(probing & ~finish & keeps_up, cfg.probe_rate * dt, 0.0), s_end)
    new = ProbeState(bz=bz, fric=fric, normal=normal, ask_o=ask_o, ask=ask, asked=st.asked, s=st.s, theta=theta,
                     P=P, var=var, t_fit=t_fit, cusum=jp.where(finish, 0.0, cusum), slipped_after=slipped_after,
                     t_done=jp.where(stage == DONE, st.t_done + dt, 0.0), asked0=asked0, stage=stage, mu_hat=mu_hat,
                     mu_sd=mu_sd, censored=censored, k_lower=jp.asarray(cfg.probe_k_lower, st.k_lower.dtype),
                     z_odo=meas.tip[1])
    target = cfg.margin * new.lower() * cfg.f_push
    rate = cfg.probe_unload * cfg.probe_rate * dt
    s = jp.where(stage == DONE, st.s + jp.clip(target - st.s, -rate, rate), up)
    return s, dataclasses.replace(new, s=s)
