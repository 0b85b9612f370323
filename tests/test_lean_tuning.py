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


def _metrics(power, travel, flipped=False, lost=False, nonfinite=False, lower=0.4):
    a = lambda x, t=float: jp.asarray(np.atleast_1d(x), t)  # noqa: E731
    return {"power_W": a(power), "travel_mm": a(travel), "flipped": a(flipped, bool), "contact_lost": a(lost, bool),
            "nonfinite": a(nonfinite, bool), "mu_lower": a(lower)}


MARGIN, MU = 0.8, 0.5  # a lean asking 0.8 x 0.4 / 0.5 = 0.64 of the wall's friction: no ask penalty


def test_the_objective_is_the_power_ratio_plus_the_travel_past_2_mm_and_a_failure_scores_more():
    pref = 1000.0
    # well under 2 mm the penalty is the softplus's tail: under 1e-3 of the power ratio at 1 mm
    j = float(lt.objective(_metrics(900.0, 1.0), pref, MARGIN, MU)[0])
    assert 0.9 < j < 0.9 + 1e-3
    # well past it, the weight per millimetre over
    j = float(lt.objective(_metrics(900.0, 4.0), pref, MARGIN, MU)[0])
    assert j == pytest.approx(0.9 + lt.TRAVEL_WEIGHT * 2.0, abs=1e-4)
    # NumPy and JAX agree
    m = {k: np.asarray(v) for k, v in _metrics([900.0, 950.0], [1.0, 3.0]).items()}
    on_np = lt.objective(m, pref, MARGIN, MU)
    assert type(on_np) is np.ndarray  # the NumPy branch, for the held-out tables
    assert np.allclose(on_np, np.asarray(lt.objective(_metrics([900.0, 950.0], [1.0, 3.0]), pref, MARGIN, MU)))
    # every failure, and a power that is not finite, scores FAIL: more than a flight that holds at the
    # seed's posture's power with 12 mm of travel
    worst_ok = float(lt.objective(_metrics(1.45 * pref, 12.0, lower=MU / MARGIN), pref, MARGIN, MU)[0])
    for kw in ({"flipped": True}, {"lost": True}, {"nonfinite": True}):
        assert float(lt.objective(_metrics(900.0, 1.0, **kw), pref, MARGIN, MU)[0]) == lt.FAIL > worst_ok
    assert float(lt.objective(_metrics(np.nan, 1.0), pref, MARGIN, MU)[0]) == lt.FAIL
    assert float(lt.objective(_metrics(900.0, np.nan), pref, MARGIN, MU)[0]) == lt.FAIL
    # its derivative by the travel: the weight past the limit, about 0 under it, and a failed flight's
    # NaN power gives no NaN tangent (forward mode takes where()'s chosen branch)
    base = _metrics([900.0, 900.0, np.nan], [0.0, 0.0, 0.0])
    d = jax.jacfwd(lambda t: lt.objective({**base, "travel_mm": t}, pref, MARGIN, MU))(jp.asarray([1.0, 4.0, 4.0]))
    d = np.diag(np.asarray(d))
    assert d[0] < 1e-3 and d[1] == pytest.approx(lt.TRAVEL_WEIGHT, rel=1e-3) and d[2] == 0.0


def test_a_lean_that_asks_the_wall_for_all_its_friction_pays_for_it_and_an_unfinished_probe_asks_nothing():
    pref = 1000.0
    j = lambda lower: float(lt.objective(_metrics(900.0, 1.0, lower=lower), pref, MARGIN, MU)[0])  # noqa: E731
    # asking 0.64 of mu N costs nothing more; asking 1.1 of it (a bound over the wall's mu) the weight per
    # unit of share past ASK_MAX: 2 x 0.15 of the power ratio
    assert j(0.4) < 0.9 + 1e-3
    assert j(1.1 * MU / MARGIN) == pytest.approx(j(0.4) + lt.ASK_WEIGHT * (1.1 - lt.ASK_MAX), abs=1e-3)
    # and its derivative by the bound: the weight times margin / mu, past the share allowed
    d = jax.jacfwd(lambda low: lt.objective({**_metrics(900.0, 1.0), "mu_lower": low}, pref, MARGIN, MU))(
        jp.asarray([0.7]))
    assert float(d[0, 0]) == pytest.approx(lt.ASK_WEIGHT * MARGIN / MU, rel=1e-3)
    # a probe that did not finish (NaN bound) flew no lean: its share is 0, and its objective finite
    assert float(lt.asked_share(_metrics(900.0, 1.0, lower=np.nan), MARGIN, MU)[0]) == 0.0
    assert np.isfinite(j(np.nan))


def test_the_gains_reach_every_flights_configuration_and_come_back_from_their_logs():
    pp = task1.policy_params(Params(), cfg=task1.Task1Config())
    pp = jax.tree.map(lambda x: jp.stack([x, x, x]), pp)
    gains = {"probe_k_lower": 1.5, "probe_unload": 25.0}
    out = lt.with_gains(pp, lt.theta_of(gains))
    assert np.allclose(out.cfg.probe_k_lower, 1.5, rtol=1e-6) and np.allclose(out.cfg.probe_unload, 25.0, rtol=1e-6)
    assert out.cfg.probe_k_lower.shape == (3,) and np.array_equal(out.cfg.margin, pp.cfg.margin)
    assert lt.gains_of(lt.theta_of(gains)) == pytest.approx(gains, rel=1e-6)
    # the axes rows' bounds hold the gains (0.5-6 sd, 1-200 probe rates)
    for bad in ({"probe_k_lower": 0.2, "probe_unload": 25.0}, {"probe_k_lower": 1.0, "probe_unload": np.inf},
                {"probe_k_lower": 1.0, "probe_unload": 250.0}):
        with pytest.raises(ValueError, match="must be within"):
            lt.theta_of(bad)
    lo, hi = lt.theta_bounds()
    assert np.allclose(np.exp(lo), [0.5, 1.0]) and np.allclose(np.exp(hi), [6.0, 200.0])
    # a tuner at its bounds hands back gains that the bounds accept (exp(log(0.5)) < 0.5 in float)
    at = lt.gains_of(lo)
    assert at == {"probe_k_lower": 0.5, "probe_unload": 1.0} and np.allclose(lt.theta_of(at), lo)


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


@pytest.fixture(scope="module")
def tuner():
    from aerobull_jax import sweeps

    table = {"mu": [0.3, 0.5, 0.7], "probe_rate": [0.85] * 3, "margin": [0.8] * 3}
    return lt.LeanTuner(sweeps.SweepSpec(table=table), Params())


def _fake_outputs(args):
    # the plain program's outputs, made from each flight's own configuration: its margin says which it is
    _, pp, _, _ = args
    m = np.asarray(pp.cfg.margin, float)
    z = np.zeros(m.shape, bool)
    return {"power_W": 1000.0 * m, "travel_mm": 10.0 * m, "flipped": z, "contact_lost": z, "nonfinite": z,
            "mu_lower": np.asarray(pp.cfg.probe_k_lower, float) / 10.0, "lean_unloaded": z, "trace": {}}


def test_held_out_flights_come_back_in_their_order_with_the_padding_left_out(tuner, monkeypatch):
    from aerobull_jax import sweeps

    monkeypatch.setattr(tuner.plain, "call", _fake_outputs)
    margins = 0.5 + 0.01 * np.arange(7)  # 7 flights: chunks of the training batch's size, the last one padded
    spec = sweeps.SweepSpec(table={"mu": np.full(7, 0.5), "probe_rate": np.full(7, 0.85), "margin": margins})
    out = tuner.run_spec(spec, {"probe_k_lower": 3.0, "probe_unload": 40.0})
    assert tuner.chunk >= 3 and len(out["power_W"]) == 7
    np.testing.assert_allclose(out["power_W"], 1000.0 * margins, rtol=1e-6)
    # the gains reached every flight, and the objective is each flight's own (its margin, its wall)
    np.testing.assert_allclose(out["mu_lower"], 0.3, rtol=1e-6)
    np.testing.assert_allclose(out["objective"], lt.objective(out, tuner.pref, margins, np.full(7, 0.5)))


def test_adam_stops_at_the_rows_bounds_and_the_best_step_is_the_least_finite_loss(tuner, monkeypatch):
    target = np.log([0.05, 500.0])  # both past their rows' bounds (0.5 sd, 200 probe rates)

    def fake(theta):
        theta = np.asarray(theta, float)
        m = {"power_W": np.full(3, 1000.0), "travel_mm": np.ones(3), "mu_lower": np.full(3, 0.3),
             "lean_unloaded": np.zeros(3, bool), "flipped": np.zeros(3, bool), "contact_lost": np.zeros(3, bool),
             "nonfinite": np.zeros(3, bool)}
        return float(np.sum((theta - target) ** 2)), 2.0 * (theta - target), m

    monkeypatch.setattr(tuner, "value_and_grad", fake)
    hist = tuner.fit({"probe_k_lower": 2.0, "probe_unload": 40.0}, steps=80, lr=0.2)
    last = hist[-1]["gains"]
    assert last["probe_k_lower"] == pytest.approx(0.5, rel=1e-4) and last["probe_unload"] == pytest.approx(200.0, rel=1e-4)
    assert all(0.5 - 1e-6 <= r["gains"]["probe_k_lower"] <= 6.0 + 1e-6 for r in hist)
    assert lt.best(hist)["loss"] == min(r["loss"] for r in hist)
    # the lower bounds over the wall's mu are counted (0.3 is over the 0.3 wall's), and the largest share asked
    assert hist[0]["lower_over_mu"] == 1 and hist[0]["asked_share_max"] == pytest.approx(0.8 * 0.3 / 0.3)
    assert lt.best([{"loss": float("nan")}, {"loss": 2.0}, {"loss": 1.0}])["loss"] == 1.0
