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
alarm about once in e^10 excursions; the alarm comes about 1 mm into a slide) stops the
probe. The slip began when the CUSUM last left zero (its change-time estimate).

**The friction.** The momentum observer (``control.observer``: velocity, thrust commands, mass)
gives the external force: its vertical component less its vertical bias measured in free flight
(the approach, where nothing touches: ``bz``) is the friction the wall carries; its -x component is
the normal force (the probe divides by the larger of it and the push set-point: the observer read
the normal 4% low here, which would overstate mu). While the tip sticks, that friction follows the lean asked (seen through the
observer's first-order lag, with a gain under 1, the altitude loop's P term taking some back, and an
offset, the friction the push had already loaded): the probe fits ``friction = a + b asked`` by
recursive least squares as it goes, with a memory of ``T_MEMORY_S``. Then

    mu_hat = (a + b asked at the slip's start) / normal,

with a standard deviation from the fit's covariance and residual variance, the slip's start
known only to within its CUSUM excursion, and the force estimate's systematic error (``REL_SYS``). The capacity flown from then on is
``margin * max(mu_hat - K_LOWER sd, 0) * push`` (``Task1Config.margin``), reached at ``UNLOAD``
times the probe's rate. A probe that reaches the path's end (the stroke) without a slip reports the
friction there as a lower bound (``censored``).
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
#: m/s and m, the slip CUSUM's drift and threshold on the downward tip velocity
K_V, H_M = 0.01, 0.0005
#: s, the fit's warm-up before a slip can be called, and its memory (a forgetting factor: the slope
#: near the slip, not the probe's start, extrapolates to it)
T_WARM_S, T_MEMORY_S = 1.0, 2.0
#: the estimate's relative systematic error, added to its sd (calibrated: the observer read the
#: normal force 4% under the engine's at the limit, and the push set-point was 3% under it)
REL_SYS = 0.05
#: s, after the probe the slip watch re-anchors on the measured tip for this long, while its
#: low-pass (``Task1Config.lean_tau``, 0.3 s) catches up with the probe's slip
T_SETTLE_S = 1.0
#: the lower bound of mu that the posture trusts: the estimate less this many sd
K_LOWER = 2.0
#: the unload's rate, in the probe's rates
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
    cusum: jax.Array  # () m, the slip CUSUM
    t_done: jax.Array  # () s, how long the probe has been done
    asked0: jax.Array  # () N, the lean asked when the CUSUM last left zero
    stage: jax.Array  # () int32: WAITING, PROBING, DONE
    mu_hat: jax.Array  # () -, the estimate (at the slip, or the path's end)
    mu_sd: jax.Array  # () -, its standard deviation
    censored: jax.Array  # () bool, no slip by the path's end: mu_hat is a lower bound

    @staticmethod
    def zero():
        z = jp.zeros(())
        return ProbeState(bz=z, fric=z, normal=z, ask_o=z, ask=z, asked=z, s=z, theta=jp.array([0.0, 1.0]),
                          P=jp.diag(jp.array([100.0, 1.0])), var=jp.asarray(0.01), t_fit=z, cusum=z, t_done=z, asked0=z,
                          stage=jp.zeros((), jp.int32), mu_hat=z, mu_sd=z, censored=jp.zeros((), bool))

    def lower(self):
        """The lower bound of mu the posture trusts: the estimate less ``K_LOWER`` sd (0 at least)."""
        return jp.maximum(self.mu_hat - K_LOWER * self.mu_sd, 0.0)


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
    probing = stage == PROBING
    warm = st.t_fit >= T_WARM_S
    # the slip: a CUSUM of the tip's downward velocity, and where its excursion began
    down = -tip_velocity(p, meas)[2]
    cusum = jp.where(probing & warm, jp.maximum(st.cusum + (down - K_V) * dt, 0.0), 0.0)
    asked0 = jp.where(st.cusum > 0, st.asked0, st.asked)
    slipped = cusum > H_M
    s_end = cfg.probe_s[-1]
    at_end = probing & (st.s >= s_end)
    finish = probing & (slipped | at_end)
    # the stuck fit (recursive least squares, no forgetting) learns while no excursion runs
    x = jp.array([1.0, ask])
    resid = fric - x @ st.theta
    learn = probing & (cusum <= 0)
    Px = st.P @ x
    lam = 1.0 - dt / T_MEMORY_S
    gain = Px / (lam + x @ Px)
    theta = jp.where(learn, st.theta + gain * resid, st.theta)
    P = jp.where(learn, (st.P - jp.outer(gain, Px)) / lam, st.P)
    var = jp.where(learn, st.var + dt / TAU_VAR_S * (resid ** 2 - st.var), st.var)
    t_fit = jp.where(learn, st.t_fit + dt, st.t_fit)
    # the friction at the slip's start (or at the path's end), from the fit of the asked lean then
    at = jp.where(slipped, asked0, st.asked)
    x0 = jp.array([1.0, at])
    f_hat = x0 @ theta
    # its variance: the fit's, and the start's uncertainty over the excursion (uniform)
    f_var = (x0 @ P @ x0) * var + (theta[1] * (st.asked - at)) ** 2 / 12.0
    # the normal: the larger of the observer's and the push the impedance loop holds, so that an error
    # of either does not overstate mu
    n_safe = jp.maximum(jp.maximum(normal, cfg.f_push), 1.0)
    mu_hat = jp.where(finish, f_hat / n_safe, st.mu_hat)
    mu_sd = jp.where(finish, jp.sqrt(f_var / n_safe ** 2 + (REL_SYS * f_hat / n_safe) ** 2 + 1e-12), st.mu_sd)
    censored = jp.where(finish, ~slipped, st.censored)
    stage = jp.where(finish, DONE, stage)
    # the capacity: up the path while the plate keeps up; once done, to the margin of the lower bound
    _, l_now = path_at(cfg, st.s)
    keeps_up = jp.abs(meas.l - l_now) < PLATE_TOL
    up = jp.minimum(st.s + jp.where(probing & ~finish & keeps_up, cfg.probe_rate * dt, 0.0), s_end)
    new = ProbeState(bz=bz, fric=fric, normal=normal, ask_o=ask_o, ask=ask, asked=st.asked, s=st.s, theta=theta,
                     P=P, var=var, t_fit=t_fit, cusum=cusum,
                     t_done=jp.where(stage == DONE, st.t_done + dt, 0.0), asked0=asked0, stage=stage, mu_hat=mu_hat,
                     mu_sd=mu_sd, censored=censored)
    target = cfg.margin * new.lower() * cfg.f_push
    rate = UNLOAD * cfg.probe_rate * dt
    s = jp.where(stage == DONE, st.s + jp.clip(target - st.s, -rate, rate), up)
    return s, dataclasses.replace(new, s=s)
