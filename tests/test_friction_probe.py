"""The friction probe's estimator (``control.friction_probe``, issue 25 part 3), on a wall it can be
held to: a Coulomb tip that carries an offset plus a gain times the lean asked (the push's own
friction, and the altitude loop's share: far from 0 and 1, so that a probe without its fit is
wrong), until mu N; past that it slides at a speed that grows with the excess, as on the engine.
The observer is first order (bandwidth K_o) with its noise, and the velocity has the sensors'
0.01 m/s noise. The closed loop on the engine is experiments/friction_probe_check.py's, and the
committed figures/energy_posture_probe run is read here.

The probe must fit the stuck tip's line, call the slip at mu or a little over it, never under (before its
calibrated bias correction, which is the engine's), report the path's end as a lower bound where the wall holds all
of it, call no slip that is not there, fly the margin of its lower bound, stay unfinished when the
push ends first, and watch the posture's own slip after it."""

import dataclasses
import functools
import json
import os

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax.control import friction_probe as fp
from aerobull_jax.control.types import Measurement
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1

PUSH, K_O, OFFSET, GAIN = 10.0, 5.0, -1.5, 1.3  # N, 1/s, N (the push's own friction), carried per N asked
SLIP_SPEED = 0.05  # m/s per N of excess over mu N (the engine's slip speeds up as the lean grows past it)
T_FREE, T_RUN = 1.0, 18.0  # s


ODO_SD = 1e-5  # m, the tip odometer's noise (sensing.SensorNoise.tip)


def _cfg(odometer=False):
    s = np.linspace(0.0, 9.0, fp.PATH_POINTS)
    # a path whose load is its capacity and whose plate moves 0.03 m per N (posture.path's shape)
    return task1.Task1Config().replace(f_push=PUSH, probe_rate=0.85, probe_s=s, probe_f=s, probe_l=0.03 * s, margin=0.8,
                                       odometer=float(odometer))


@functools.partial(jax.jit, static_argnames="odometer")
def _fly(mu, seed, t_active=T_RUN, t_slide=1e9, odometer=False):
    """(the final ProbeState, the capacity flown at each tick, the tip's slide in m at each tick).
    The push ends at ``t_active`` s; from ``t_slide`` s the tip is made to slide at 2 cm/s. With
    ``odometer`` the probe reads the tip odometer (its reading: the slide down the wall, with its noise)."""
    p, cfg = Params(), _cfg(odometer)
    dt = p.control_dt
    n = int(round(T_RUN / dt))

    def tick(carry, k):
        st, r, slide, key = carry
        key, k1, k2, k3 = jax.random.split(key, 4)
        t = k * dt
        free = t < T_FREE
        carried = jp.where(free, 0.0, OFFSET + GAIN * st.asked)
        speed = jp.where(free, 0.0, jp.clip(SLIP_SPEED * (carried - mu * PUSH), 0.0, 0.05))
        speed = jp.where(t >= t_slide, 0.02, speed)
        friction = jp.minimum(carried, mu * PUSH)
        # the observer: a first-order estimate of the external force, with its noise
        ext = jp.array([jp.where(free, 0.0, -PUSH), 0.0, friction + 0.3])  # 0.3 N: a vertical bias
        r = r + K_O * dt * (ext - r) + 0.02 * jax.random.normal(k1, (3,))
        v = jp.array([0.0, 0.0, -speed]) + 0.01 * jax.random.normal(k2, (3,))
        slide = slide + speed * dt
        meas = Measurement(p=jp.zeros(3), R=jp.eye(3), v=v, omega=jp.zeros(3), alpha=jp.zeros(()),
                           l=fp.path_at(cfg, st.s)[1], f_n=jp.zeros(()), q_arm=jp.zeros(2), qd_arm=jp.zeros(2),
                           f_ee=jp.zeros(()), tip=jp.array([0.0, -slide]) + ODO_SD * jax.random.normal(k3, (2,)))
        s, st = fp.step(p, cfg, K_O, r, meas, st, free, ~free & (t < t_active))
        st = dataclasses.replace(st, asked=fp.path_at(cfg, s)[0])  # the lean asks the path's load
        return (st, r, slide, key), (s, slide)

    init = (fp.ProbeState.zero(), jp.zeros(3), jp.zeros(()), jax.random.PRNGKey(seed))
    (st, _, _, _), (s, slide) = jax.lax.scan(tick, init, jp.arange(n))
    return st, s, slide


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_the_probe_fits_the_stuck_tip_and_calls_the_slip_at_mu(mu):
    raws = []
    for seed in range(6):
        st, s, slide = _fly(mu, seed)
        assert int(st.stage) == fp.DONE and not bool(st.censored) and not bool(st.slipped_after)
        # the friction at the slip's start over the normal, before the engine's bias correction: the
        # CUSUM calls a slip that starts slower than its drift late, by up to 0.5 N of this wall's excess,
        # and never early
        raw = float(st.mu_hat) * (1.0 + fp.BIAS)
        assert -0.01 <= raw - mu <= 0.05, (seed, raw)
        raws.append(raw - mu)
        # the sd: REL_SD and the fit's share (at most five times as much), and a lower bound under mu
        assert fp.REL_SD * float(st.mu_hat) <= float(st.mu_sd) <= 6.0 * fp.REL_SD * float(st.mu_hat)
        assert float(st.lower()) < mu
        # the alarm came within 4 mm of slide (as on the engine: the slip is slower than the CUSUM's
        # drift at first), and then the tip stuck
        assert float(slide[-1]) < 0.004, float(slide[-1])
        # the capacity then flown is the margin of the lower bound
        assert float(s[-1]) == pytest.approx(0.8 * float(st.lower()) * PUSH, abs=1e-3)
    # over the seeds: a little over mu, as the late call makes it, and not by more than 0.03
    assert 0.0 <= np.median(raws) <= 0.03, raws


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_with_the_odometer_the_probe_calls_the_slip_within_a_fifth_of_a_mm(mu):
    # the same wall read by the tip odometer (10 um of noise): the CUSUM of its downward steps calls the
    # slip once the tip runs past 1 mm/s and has gone 0.1 mm further: the estimate before its bias
    # correction (BIAS_ODO) within 0.015 of mu either way (its noise moves the slip's start by a few ticks),
    # and the slide under 0.2 mm (the velocity CUSUM's test above allows 4 mm)
    for seed in range(6):
        st, s, slide = _fly(mu, seed, odometer=True)
        assert int(st.stage) == fp.DONE and not bool(st.censored) and not bool(st.slipped_after)
        raw = float(st.mu_hat) * (1.0 + fp.BIAS_ODO)
        assert abs(raw - mu) <= 0.015, (seed, raw)
        assert float(slide[-1]) < 0.0002, float(slide[-1])
        assert float(st.lower()) < mu


@pytest.mark.parametrize("odometer", [False, True])
def test_a_wall_that_holds_the_whole_path_is_a_lower_bound_with_no_false_slip(odometer):
    # mu 1.2: the path ends at 9 N, where the tip carries 10.2 N of the 12 N the wall holds; 15 s of
    # noise and no slip called, during the probe or after it (on either sensor)
    for seed in range(3):
        st, s, slide = _fly(1.2, seed, odometer=odometer)
        assert int(st.stage) == fp.DONE and bool(st.censored) and not bool(st.slipped_after), seed
        assert float(slide[-1]) == 0.0
        # the stuck tip's line, seen through the observer's lag: its gain within 3%, and its offset within
        # 0.3 N (what 1 s of the free-flight bias's 1 s low-pass leaves of the 0.3 N bias, 0.11 N, and the
        # observer's lag against the asked lean's)
        theta = np.asarray(st.theta)
        assert theta[1] == pytest.approx(GAIN, rel=0.03) and abs(theta[0] - OFFSET) < 0.3, theta
        # no slip, so no bias correction: the friction at the path's end over the normal
        assert float(st.mu_hat) == pytest.approx((OFFSET + GAIN * 9.0) / PUSH, rel=0.02)


def test_a_probe_the_push_cut_short_stays_unfinished():
    from aerobull_jax.jobs import energy_posture

    st, s, _ = _fly(0.6, 0, t_active=4.0)  # 3 s of probe, about 2.5 N of the 6 N it needs
    assert int(st.stage) == fp.PROBING
    rec = energy_posture.probe_record(st, T_RUN)
    assert rec["mu_estimate"] is None and rec["mu_lower"] is None and 2.0 < rec["probe_capacity_N"] < 3.0


@pytest.mark.parametrize("odometer", [False, True])
def test_after_the_probe_its_cusum_watches_the_postures_own_slip(odometer):
    st, _, slide = _fly(0.6, 0, t_slide=15.0, odometer=odometer)
    assert int(st.stage) == fp.DONE and bool(st.slipped_after)


def test_the_committed_probe_run_measured_its_wall():
    # experiments/pipeline.sh's energy_posture_probe stage: aerobull task1 --posture energy --push 10 on
    # the mu 0.5 wall, with the probe
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "figures",
                        "energy_posture_probe", "summary.json")
    with open(path) as f:
        s = json.load(f)
    assert s["mu_assumed"] is None and s["mu"] == 0.5 and not s["mu_censored"]
    assert s["mu_lower"] < s["mu"] < s["mu_estimate"] + 2 * s["mu_sd"]
    assert s["lean_started"] and not s["lean_unloaded"] and s["fail_cause"] == "none"
    assert s["saving_vs_l0_W"] > 0.8 * (s["power_l0_statics_W"] - s["optimum"]["power_W"])


def test_the_lean_unloads_on_the_probes_later_slip_and_its_watch_acts_only_in_its_phase():
    from aerobull_jax.control import lean as lean_mod

    p = Params()
    cfg = _cfg()
    meas = Measurement(p=jp.array([0.0, 0.0, 1.0]), R=jp.eye(3), v=jp.zeros(3), omega=jp.zeros(3), alpha=jp.zeros(()),
                       l=jp.zeros(()), f_n=jp.zeros(()), q_arm=jp.zeros(2), qd_arm=jp.zeros(2), f_ee=jp.zeros(()))
    tip = lean_mod.tip_on_wall(p, meas)
    base = dataclasses.replace(lean_mod.LeanState.zero(), tip=tip, primed=jp.ones((), bool), started=jp.ones((), bool),
                               level=jp.ones(()), tip0=tip)
    r = jp.array([-PUSH, 0.0, 0.0])

    def one(st, active):
        return lean_mod.posture_lean(p, cfg, meas, st, 10.0, jp.asarray(active), r, K_O, jp.zeros((), bool))

    # the probe done, its re-armed CUSUM having called the posture's own slip: the lean goes, the plate home
    done = dataclasses.replace(base.probe, stage=jp.asarray(fp.DONE, jp.int32), t_done=jp.asarray(5.0),
                               slipped_after=jp.ones((), bool))
    _, st, l_target = one(dataclasses.replace(base, probe=done), True)
    assert bool(st.unloaded) and float(l_target) == 0.0
    # a tip 4 mm from where the posture's watch was anchored: it unloads in the phase (2.5 mm), not after it
    moved = dataclasses.replace(base, tip0=tip + jp.array([0.0, 0.004]),
                                probe=dataclasses.replace(done, slipped_after=jp.zeros((), bool)))
    assert bool(one(moved, True)[1].unloaded) and not bool(one(moved, False)[1].unloaded)
    # while the probe runs, the same 4 mm is its measurement, not a slide (the watch allows twice 2.5 mm)
    probing = dataclasses.replace(moved, probe=dataclasses.replace(base.probe, stage=jp.asarray(fp.PROBING, jp.int32)))
    assert not bool(one(probing, True)[1].unloaded)


def test_with_the_odometer_the_watch_counts_the_travel_since_the_lean_began_probe_included():
    from aerobull_jax.control import lean as lean_mod

    p = Params()
    cfg = _cfg(odometer=True)
    limit = lean_mod.ODO_SLIDE_MAX_M

    def meas(z):  # the odometer reads the tip z m down the wall; the motion capture sees nothing move
        return Measurement(p=jp.array([0.0, 0.0, 1.0]), R=jp.eye(3), v=jp.zeros(3), omega=jp.zeros(3),
                           alpha=jp.zeros(()), l=jp.zeros(()), f_n=jp.zeros(()), q_arm=jp.zeros(2),
                           qd_arm=jp.zeros(2), f_ee=jp.zeros(()), tip=jp.array([0.0, -z]))

    zero = jp.zeros(2)
    base = dataclasses.replace(lean_mod.LeanState.zero(), tip=zero, primed=jp.ones((), bool),
                               started=jp.ones((), bool), level=jp.ones(()), tip0=zero)
    r = jp.array([-PUSH, 0.0, 0.0])

    def settle(st, z, stage, t_done=0.0):
        # 0.5 s at the reading z (ten of the watch's low-pass times), the probe held at ``stage``
        for _ in range(50):
            st = dataclasses.replace(st, probe=dataclasses.replace(
                st.probe, stage=jp.asarray(stage, jp.int32), t_done=jp.asarray(t_done)))
            _, st, _ = lean_mod.posture_lean(p, cfg, meas(z), st, 10.0, jp.asarray(True), r, K_O,
                                             jp.zeros((), bool))
        return st

    # while the probe runs the threshold is not doubled: past it the lean goes, under it it stays
    assert bool(settle(base, 1.2 * limit, fp.PROBING).unloaded)
    assert not bool(settle(base, 0.8 * limit, fp.PROBING).unloaded)
    # once the probe is done the anchor stays where the lean began (no re-anchoring while it settles,
    # T_SETTLE_S): the probe's 0.8 of the limit and 0.4 more after it add up, and the lean goes, on the
    # position watch alone (the probe's CUSUM is not re-armed yet, T_REARM_S)
    assert 0.1 < fp.T_REARM_S < fp.T_SETTLE_S
    st = settle(base, 0.8 * limit, fp.PROBING)
    after = settle(st, 1.2 * limit, fp.DONE, t_done=0.1)
    assert bool(after.unloaded) and not bool(after.probe.slipped_after)


def test_the_committed_odometer_checks_kept_the_travel_and_the_lower_bound():
    # experiments/friction_probe_check.py --odometer, at impratio 100 (where BIAS_ODO and REL_SD_ODO were
    # calibrated) and at the MJCF's 10 (held out): every flight ends within 2 mm of travel, and every
    # finished probe's lower bound is under the wall's mu
    root = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments", "results")
    for name, worst_mm in (("friction_probe_check_odometer_impratio100", 1.0), ("friction_probe_check_odometer_impratio10", 2.0)):
        with open(os.path.join(root, name + ".json")) as f:
            d = json.load(f)
        assert d["odometer"] and len(d["flights"]) == 20 and d["bias"] == fp.BIAS_ODO and d["rel_sd"] == fp.REL_SD_ODO
        assert max(r["travel_mm"] for r in d["flights"]) <= worst_mm, name
        done = [r for r in d["flights"] if r["mu_lower"] is not None]
        assert done and all(r["mu_lower"] < r["mu"] for r in done), name
        assert all(r["fail_cause"] == "none" for r in d["flights"]), name
