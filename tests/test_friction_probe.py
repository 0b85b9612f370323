"""The friction probe's estimator (``control.friction_probe``, issue 25 part 3), on a wall it can be
checked against: a Coulomb tip that carries what the lean asks, plus an offset, until mu N, and then
slides at 2 cm/s, seen through a first-order observer of bandwidth K_o with its noise, and a velocity
measurement with the sensors' 0.01 m/s noise. The closed loop on the engine is
experiments/friction_probe_check.py's (and the committed figures/energy_posture_probe run, read here).

The probe must call the slip within a few hundredths of mu, report the path's end as a lower bound
where the wall holds all of it, not call a slip that is not there, and then fly the margin of its
lower bound."""

import dataclasses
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

PUSH, K_O, OFFSET, GAIN = 10.0, 5.0, -0.6, 1.1  # N, 1/s, N (the push's own friction), carried per N asked
T_FREE, T_RUN = 1.0, 16.0  # s


def _cfg():
    s = np.linspace(0.0, 9.0, fp.PATH_POINTS)
    # a path whose load is its capacity and whose plate moves 0.03 m per N (posture.path's shape)
    return task1.Task1Config().replace(f_push=PUSH, probe_rate=0.85, probe_s=s, probe_f=s, probe_l=0.03 * s, margin=0.8)


@jax.jit
def _fly(mu, seed):
    """(the final ProbeState, the capacity flown at each tick, the tip's slide in m at each tick)."""
    p, cfg = Params(), _cfg()
    dt = p.control_dt
    n = int(round(T_RUN / dt))

    def tick(carry, k):
        st, r, slide, key = carry
        key, k1, k2 = jax.random.split(key, 3)
        t = k * dt
        free = t < T_FREE
        carried = jp.where(free, 0.0, OFFSET + GAIN * st.asked)
        sliding = ~free & (carried > mu * PUSH)
        friction = jp.minimum(carried, mu * PUSH)
        # the observer: a first-order estimate of the external force, with its noise
        ext = jp.array([jp.where(free, 0.0, -PUSH), 0.0, friction + 0.3])  # 0.3 N: a vertical bias
        r = r + K_O * dt * (ext - r) + 0.02 * jax.random.normal(k1, (3,))
        v = jp.array([0.0, 0.0, jp.where(sliding, -0.02, 0.0)]) + 0.01 * jax.random.normal(k2, (3,))
        slide = slide + jp.where(sliding, 0.02 * dt, 0.0)
        meas = Measurement(p=jp.zeros(3), R=jp.eye(3), v=v, omega=jp.zeros(3), alpha=jp.zeros(()),
                           l=fp.path_at(cfg, st.s)[1], f_n=jp.zeros(()), q_arm=jp.zeros(2), qd_arm=jp.zeros(2),
                           f_ee=jp.zeros(()))
        s, st = fp.step(p, cfg, K_O, r, meas, st, free, ~free)
        st = dataclasses.replace(st, asked=fp.path_at(cfg, s)[0])  # the lean asks the path's load
        return (st, r, slide, key), (s, slide)

    init = (fp.ProbeState.zero(), jp.zeros(3), jp.zeros(()), jax.random.PRNGKey(seed))
    (st, _, _, _), (s, slide) = jax.lax.scan(tick, init, jp.arange(n))
    return st, s, slide


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_the_probe_calls_the_slip_at_mu(mu):
    for seed in range(3):
        st, s, slide = _fly(mu, seed)
        assert int(st.stage) == fp.DONE and not bool(st.censored)
        # the friction at the slip's start over the normal: within 0.03 of mu (the slope fitted from a
        # lagged, noisy observer, and the excursion's few ticks)
        assert abs(float(st.mu_hat) - mu) < 0.03, (seed, float(st.mu_hat))
        # its sd holds the 5% systematic term, and the lower bound is under the truth
        assert float(st.mu_sd) >= fp.REL_SYS * float(st.mu_hat) and float(st.lower()) < mu
        # the alarm came within 2 mm of slide (the CUSUM's 0.5 mm and its drift), and the tip then stuck
        assert float(slide[-1]) < 0.002
        # the capacity then flown is the margin of the lower bound
        assert float(s[-1]) == pytest.approx(0.8 * float(st.lower()) * PUSH, abs=1e-3)


def test_a_wall_that_holds_the_whole_path_is_a_lower_bound_with_no_false_slip():
    # mu 1.2: the path ends at 9 N, under the 12 N the wall holds; 15 s of noise and no slip called
    for seed in range(3):
        st, s, slide = _fly(1.2, seed)
        assert int(st.stage) == fp.DONE and bool(st.censored), seed
        assert float(slide[-1]) == 0.0
        # the friction there over the normal: the offset plus the gain of the path's end
        assert float(st.mu_hat) == pytest.approx((OFFSET + GAIN * 9.0) / PUSH, abs=0.03)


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
