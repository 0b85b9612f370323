"""The lean's gain tuning (``aerobull_jax.lean_tuning``, issue 25 part 4), without a rollout: the
objective's failure penalty, the gains reaching the policy, and the probe flying them (the lower
bound's distance and the unload's rate). Its closed-loop gradient, against central differences of
the same batch, and what the tuning buys on held-out flights are experiments/lean_tune.py's."""

import dataclasses

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax import lean_tuning as lt
from aerobull_jax.control import friction_probe as fp
from aerobull_jax.control.types import Measurement
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1


def _metrics(power, travel, flipped=False, lost=False, nonfinite=False):
    a = lambda x, t=float: jp.asarray(np.atleast_1d(x), t)  # noqa: E731
    return {"power_W": a(power), "travel_mm": a(travel), "flipped": a(flipped, bool), "contact_lost": a(lost, bool),
            "nonfinite": a(nonfinite, bool)}


def test_the_objective_is_the_power_ratio_plus_the_travel_past_2_mm_and_a_failure_scores_more():
    pref = 1000.0
    # well under 2 mm the penalty is the softplus's tail: under 1e-3 of the power ratio at 1 mm
    j = float(lt.objective(_metrics(900.0, 1.0), pref)[0])
    assert 0.9 < j < 0.9 + 1e-3
    # well past it, the weight per millimetre over
    j = float(lt.objective(_metrics(900.0, 4.0), pref)[0])
    assert j == pytest.approx(0.9 + lt.TRAVEL_WEIGHT * 2.0, abs=1e-4)
    # NumPy and JAX agree
    m = {k: np.asarray(v) for k, v in _metrics([900.0, 950.0], [1.0, 3.0]).items()}
    assert np.allclose(lt.objective(m, pref), np.asarray(lt.objective(_metrics([900.0, 950.0], [1.0, 3.0]), pref)))
    # every failure, and a power that is not finite, scores FAIL: more than a flight that holds at the
    # seed's posture's power with 12 mm of travel
    worst_ok = float(lt.objective(_metrics(1.45 * pref, 12.0), pref)[0])
    for kw in ({"flipped": True}, {"lost": True}, {"nonfinite": True}):
        assert float(lt.objective(_metrics(900.0, 1.0, **kw), pref)[0]) == lt.FAIL > worst_ok
    assert float(lt.objective(_metrics(np.nan, 1.0), pref)[0]) == lt.FAIL
    # its derivative by the travel: the weight past the limit, about 0 under it, and a failed flight's
    # NaN power gives no NaN tangent (forward mode takes where()'s chosen branch)
    base = _metrics([900.0, 900.0, np.nan], [0.0, 0.0, 0.0])
    d = jax.jacfwd(lambda t: lt.objective({**base, "travel_mm": t}, pref))(jp.asarray([1.0, 4.0, 4.0]))
    d = np.diag(np.asarray(d))
    assert d[0] < 1e-3 and d[1] == pytest.approx(lt.TRAVEL_WEIGHT, rel=1e-3) and d[2] == 0.0


def test_the_gains_reach_every_flights_configuration_and_come_back_from_their_logs():
    pp = task1.policy_params(Params(), cfg=task1.Task1Config())
    pp = jax.tree.map(lambda x: jp.stack([x, x, x]), pp)
    gains = {"probe_k_lower": 1.5, "probe_unload": 25.0}
    out = lt.with_gains(pp, lt.theta_of(gains))
    assert np.allclose(out.cfg.probe_k_lower, 1.5, rtol=1e-6) and np.allclose(out.cfg.probe_unload, 25.0, rtol=1e-6)
    assert out.cfg.probe_k_lower.shape == (3,) and np.array_equal(out.cfg.margin, pp.cfg.margin)
    assert lt.gains_of(lt.theta_of(gains)) == pytest.approx(gains, rel=1e-6)
    for bad in ({"probe_k_lower": 0.0, "probe_unload": 25.0}, {"probe_k_lower": 1.0, "probe_unload": np.inf}):
        with pytest.raises(ValueError, match="positive and finite"):
            lt.theta_of(bad)


@pytest.mark.parametrize("k_lower, unload", [(fp.K_LOWER, fp.UNLOAD), (0.5, 10.0)])
def test_a_finished_probe_flies_the_lower_bound_of_its_k_and_unloads_at_its_rate(k_lower, unload):
    p = Params()
    s0 = np.linspace(0.0, 9.0, fp.PATH_POINTS)
    cfg = task1.Task1Config().replace(f_push=10.0, probe_rate=0.85, probe_s=s0, probe_f=s0, probe_l=0.03 * s0,
                                      margin=0.8, probe_k_lower=k_lower, probe_unload=unload)
    st = dataclasses.replace(fp.ProbeState.zero(), stage=jp.asarray(fp.DONE, jp.int32), mu_hat=jp.asarray(0.5),
                             mu_sd=jp.asarray(0.02), s=jp.asarray(6.0), t_done=jp.asarray(0.5))
    meas = Measurement(p=jp.zeros(3), R=jp.eye(3), v=jp.zeros(3), omega=jp.zeros(3), alpha=jp.zeros(()),
                       l=jp.asarray(0.18), f_n=jp.zeros(()), q_arm=jp.zeros(2), qd_arm=jp.zeros(2), f_ee=jp.zeros(()))
    step = jax.jit(lambda st: fp.step(p, cfg, 5.0, jp.array([-10.0, 0.0, 3.0]), meas, st, False, True))
    lower = 0.5 - k_lower * 0.02
    target = 0.8 * lower * 10.0
    s, new = step(st)
    # the record's lower bound is the flown k's, and one tick moves the capacity by the unload's rate
    assert float(new.lower()) == pytest.approx(lower, rel=1e-6)
    assert 6.0 - float(s) == pytest.approx(min(unload * 0.85 * p.control_dt, 6.0 - target), rel=1e-5)
    for _ in range(int(np.ceil((6.0 - target) / (unload * 0.85 * p.control_dt))) + 1):
        s, st = step(dataclasses.replace(new, s=s))
        new = st
    assert float(s) == pytest.approx(target, rel=1e-5)
