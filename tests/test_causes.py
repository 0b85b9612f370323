"""Why a run failed (``sim.causes``) and the robustness study's design and Sobol' indices
(``jobs.robust``), on traces and functions whose answers are known."""

import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax.jobs import robust
from aerobull_jax.sim import causes

L_MAX = 0.314


def _failure(n=10, **events):
    """The failure of a 10-sample trace (0.1 s apart; approach, then self-displacement from sample
    3) in which each flag of ``events`` latches at its sample and ``l`` is the plate's path."""
    tr = {"t": 0.1 * np.arange(n), "phase": np.where(np.arange(n) < 3, 0, 2), "l": events.pop("l", np.zeros(n))}
    for k in ("flipped", "nonfinite", "slipped", "contact_lost"):
        tr[k] = np.arange(n) >= events.pop(k, n)
    assert not events
    out = causes.failure({k: jp.asarray(v) for k, v in tr.items()}, L_MAX)
    return causes.CAUSES[int(out["fail_cause"])], int(out["fail_phase"]), float(out["fail_time_s"])


def test_each_failure_has_the_first_cause_that_holds_when_it_happened():
    at_end = np.where(np.arange(10) >= 4, L_MAX, 0.1)  # the plate at its stroke end from sample 4
    assert _failure() == ("none", -1, pytest.approx(np.nan, nan_ok=True))
    assert _failure(nonfinite=6, l=at_end, slipped=5) == ("nonfinite", 2, pytest.approx(0.6))
    # the plate at its stroke end, then the tip slips and the vehicle goes over: the stroke end
    assert _failure(flipped=7, l=at_end, slipped=5) == ("stroke_end", 2, pytest.approx(0.7))
    # the plate back off its end when it flips still counts: it had been there
    assert _failure(flipped=7, l=np.where(np.arange(10) == 4, L_MAX, 0.2), slipped=5)[0] == "stroke_end"
    assert _failure(flipped=7, l=np.full(10, L_MAX - 0.002), slipped=5)[0] == "slip"  # 2 mm short
    assert _failure(flipped=7, contact_lost=6) == ("contact_loss", 2, pytest.approx(0.7))
    # a slip or a stroke end after the flip is not its cause
    assert _failure(flipped=2, slipped=5, l=at_end) == ("unstable", 0, pytest.approx(0.2))
    # a slip alone is not a failure: the run went on
    assert _failure(slipped=5)[0] == "none"


def test_sobol_indices_of_functions_whose_indices_are_known():
    ranges = {"a": (0.0, 1.0), "b": (0.0, 1.0), "c": (-1.0, 1.0)}
    x = robust.design(ranges, 1024 * 5, seed=0)
    assert len(x["a"]) == 5120 and min(x["c"]) >= -1 and max(x["c"]) <= 1
    # y = a + 2 b: Var 1/12 + 4/12, so S_a = 0.2, S_b = 0.8 and c does nothing, alone or with others
    lin = robust.sobol(ranges, x["a"] + 2 * x["b"], seed=0)
    # a product of the two centred factors: neither acts alone (S1 = 0), each acts only with the other
    # (ST = 1), c not at all
    prod = robust.sobol(ranges, (x["a"] - 0.5) * (x["b"] - 0.5), seed=0)
    for got, want in ((lin, {"a": (0.2, 0.2), "b": (0.8, 0.8), "c": (0.0, 0.0)}),
                      (prod, {"a": (0.0, 1.0), "b": (0.0, 1.0), "c": (0.0, 0.0)})):
        for k, (s1, st) in want.items():
            e = got[k]
            assert abs(e["S1"] - s1) <= max(2 * e["S1_conf"], 0.03), (k, e)
            assert abs(e["ST"] - st) <= max(2 * e["ST_conf"], 0.03), (k, e)
            # an interval, narrow at N = 1024 (and none for c, on which y does not depend at all)
            assert (0 < e["ST_conf"] < 0.1) if st else e["ST"] == e["ST_conf"] == 0, (k, e)
    # the bootstrap is seeded (seed 0 too): the intervals are the same from run to run
    assert robust.sobol(ranges, x["a"] + 2 * x["b"], seed=0) == lin
    assert robust.sobol(ranges, np.zeros(5120), seed=0) is None  # nothing varies: no shares to give
    assert robust.sobol(ranges, np.r_[np.nan, np.ones(5119)], seed=0) is None


def test_the_study_takes_only_a_saltelli_design():
    assert robust.base_samples(4096) == 512 and robust.base_samples(16) == 2
    for n in (100, 8, 24, 4095):
        with pytest.raises(ValueError, match="N x 8 with N a power of 2"):
            robust.base_samples(n)
    # the study's own design: every sample inside its ranges, the delay among them
    x = robust.design(robust.RANGES, 64, seed=3)
    for k, (lo, hi) in robust.RANGES.items():
        assert len(x[k]) == 64 and lo <= x[k].min() and x[k].max() <= hi, k


def test_the_rows_of_a_saltelli_group_read_one_noise_sequence():
    from aerobull_jax import sweeps

    spec = sweeps.SweepSpec(table={"mu": [0.3] * 16}, noise_group=8)
    assert spec.fingerprint() != sweeps.SweepSpec(table={"mu": [0.3] * 16}).fingerprint()
    keys = np.asarray(sweeps.Sweep(spec, chunk=16).batch(np.arange(16)).env.key)
    assert (keys[:8] == keys[0]).all() and (keys[8:] == keys[8]).all() and (keys[0] != keys[8]).any()
    # group g reads the key of sample g of a sweep without groups
    plain = np.asarray(sweeps.Sweep(sweeps.SweepSpec(table={"mu": [0.3] * 2}), chunk=2).batch(np.arange(2)).env.key)
    np.testing.assert_array_equal(keys[[0, 8]], plain)
    with pytest.raises(ValueError, match="noise_group must be >= 1"):
        sweeps.SweepSpec(table={"mu": [0.3]}, noise_group=0)
