"""Gain tuning: the objective's terms are the physical quantities they claim, the
gradients match central finite differences in float64, flagged samples are masked,
and the CLI validates its input and writes what it promises."""

import json
import os
import subprocess
import sys

import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax import tuning
from aerobull_jax.tasks import task1

HERE = os.path.dirname(os.path.abspath(__file__))


def _trace(task1_default):
    return {k: jp.asarray(task1_default[k]) for k in ("t", "alpha", "l", "phase", "f_n")}


def test_rise_term_is_a_soft_rise_time(params, task1_default):
    # The default run reaches 88 deg; the rise term is its rise time over the phase length.
    tr = _trace(task1_default)
    m = task1.metrics(task1_default, params)
    T = float((task1_default["phase"] == task1.SELF_DISPLACE).sum()) * float(tr["t"][1] - tr["t"][0])
    w = tuning.Weights()
    terms = tuning.objective_terms(tr, params, 0.5, w)
    assert float(terms["rise"]) == pytest.approx(m["rise_time_s"] / T, abs=0.02)
    np.testing.assert_allclose(float(terms["total"]), sum(float(terms[k]) for k in
                                                          ("alpha", "rise", "over", "safe", "effort")),
                               rtol=1e-6)


def _synthetic(params, l_of_t, alpha_deg_of_t, T=14.0, hz=20.0):
    t = np.arange(0.0, T, 1.0 / hz)
    return {"t": t, "alpha": np.radians(alpha_deg_of_t(t)), "l": l_of_t(t),
            "phase": np.full(t.shape, task1.SELF_DISPLACE), "f_n": np.full(t.shape, 10.0),
            **{k: np.zeros(t.shape, bool) for k in ("flipped", "slipped", "contact_lost", "nonfinite")}}


def test_rise_and_settle_times_of_a_plate_that_overshoots(params):
    # alpha reaches 88 deg at 5.8 s; the plate ramps to 0.30 m by 7 s and comes back to
    # 0.28 m by 9 s: it settles when |l - 0.28| <= 2 % of 0.28 m, at 8.44 s.
    alpha = lambda t: np.minimum(30.0 + 10.0 * t, 90.0)  # noqa: E731
    l = lambda t: np.interp(t, [0.0, 7.0, 9.0, 14.0], [0.0, 0.30, 0.28, 0.28])  # noqa: E731
    m = task1.metrics(_synthetic(params, l, alpha), params)
    assert m["rise_time_s"] == pytest.approx(5.8, abs=0.051)
    assert m["settle_time_s"] == pytest.approx(7.0 + 2.0 * (0.02 - 0.0056) / 0.02, abs=0.051)
    # Without the overshoot the plate has settled when alpha has.
    m = task1.metrics(_synthetic(params, lambda t: np.interp(t, [0.0, 5.0, 14.0], [0.0, 0.28, 0.28]),
                                 alpha), params)
    assert m["settle_time_s"] == pytest.approx(5.8, abs=0.051)
    # Still moving at the end: no settle time, though alpha has risen.
    m = task1.metrics(_synthetic(params, lambda t: 0.02 * t, alpha), params)
    assert np.isnan(m["settle_time_s"]) and m["rise_time_s"] == pytest.approx(5.8, abs=0.051)


def test_safety_term_follows_the_friction_limit(params, task1_default):
    # The default run ends a few mm past L: well inside what mu = 0.5 holds (quasi-static
    # mu N L0 / (m g) with half the cone is about 2.5 cm), so no safety cost. With almost
    # no friction nothing past L is held, and the same trace is penalized.
    tr = _trace(task1_default)
    m = task1.metrics(task1_default, params)
    assert 0.0 < m["max_over_displacement_m"] < 0.01
    w = tuning.Weights()
    assert float(tuning.objective_terms(tr, params, 0.5, w)["safe"]) == 0.0
    assert float(tuning.objective_terms(tr, params, 0.5, w)["over"]) > 0.0
    assert float(tuning.objective_terms(tr, params, 1e-3, w)["safe"]) > 0.0


def test_gains_stay_positive_by_parameterization():
    th = tuning.theta_of(0.05, 0.085)
    g = tuning.gains_of(th - 100.0)  # any theta maps to positive gains
    assert g["k_alpha"] > 0 and g["k_alpha_i"] > 0
    assert tuning.gains_of(th) == pytest.approx({"k_alpha": 0.05, "k_alpha_i": 0.085})
    with pytest.raises(ValueError, match="positive"):
        tuning.theta_of(-0.1, 0.085)


@pytest.fixture(scope="module")
def x64_checks():
    """tests/gradcheck_x64.py in forward and reverse mode (implicit solver derivative, full
    solver iterations), two float64 processes side by side."""
    procs = {mode: subprocess.Popen([sys.executable, os.path.join(HERE, "gradcheck_x64.py"), mode],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    env=dict(os.environ, JAX_PLATFORMS="cpu"))
             for mode in ("fwd", "rev")}
    out = {}
    for mode, p in procs.items():
        stdout, err = p.communicate()
        assert p.returncode == 0, err[-2000:]
        out[mode] = json.loads(stdout.strip().splitlines()[-1])
    return out


def test_gradient_matches_finite_differences_in_float64(x64_checks):
    # each mode at the default gains and two other points
    grads = {}
    for mode, r in x64_checks.items():
        assert len(r["checks"]) == 3
        for c in r["checks"]:
            assert c["dtype"] == "float64"
            assert np.all(np.isfinite(c["grad"])), c
            # the integral gain shapes the settling at every point checked
            assert abs(c["grad_fd"][1]) > 1e-3, c
            assert c["rel_err"] <= 0.05, (mode, c)
        grads[mode] = np.array([c["grad"] for c in r["checks"]])
    # one linearization, two ways of applying it
    np.testing.assert_allclose(grads["rev"], grads["fwd"], rtol=1e-6, atol=1e-9)


def test_a_nonfinite_sample_is_masked_out_of_loss_and_gradient(x64_checks):
    m = x64_checks["fwd"]["mask"]
    assert m["ok"] == [True, False]
    assert np.all(np.isfinite(m["grad"])) and np.isfinite(m["loss"])
    assert m["loss"] == pytest.approx(m["clean_total_0"], rel=1e-9)


@pytest.mark.parametrize("argv, msg", [
    (["--samples", "0"], "--samples must be >= 1"),
    (["--mu-dist", "uniform:0.8"], "uniform:LO:HI"),
    (["--mu-dist", "uniform:-0.2:0.5"], "friction"),
    (["--init", "0.05"], "k_alpha,k_alpha_i"),
    (["--init", "-0.05,0.1"], "gains must be > 0"),
    (["--mode", "sideways"], "invalid choice"),
    (["--solver-grad", "magic"], "invalid choice"),
    (["--lr", "0"], "--lr must be > 0"),
    (["--out", "/proc/no/such"], "cannot write"),
])
def test_tune_cli_rejects_bad_input(argv, msg, capsys):
    from aerobull_jax import cli

    assert cli.main(["tune", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err and len(err.splitlines()) == 1


def test_tune_cli_writes_its_summary_and_figures(tmp_path):
    out = tmp_path / "tune"
    r = subprocess.run([sys.executable, "-m", "aerobull_jax.cli", "tune", "--samples", "2",
                        "--eval-samples", "2", "--steps", "1", "--duration", "8", "--out", str(out)],
                       capture_output=True, text=True, env=dict(os.environ, JAX_PLATFORMS="cpu"))
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    for k in ("initial_gains", "tuned_gains", "initial_loss", "final_loss", "settle_time_before_s",
              "settle_time_after_s", "flip_count_eval", "grad_fd_rel_err", "grad_eval_s"):
        assert k in s, k
    assert s["solver_grad"] == "implicit" and s["rev_physics_change"] is None
    assert s["rise_time_before_s"] is None or s["rise_time_before_s"] > 0
    assert s["final_loss"] <= s["initial_loss"]
    assert len(s["history"]["loss"]) == 2 and s["grad_eval_s"] > 0
    assert (out / "tune_loss.png").stat().st_size > 0 and (out / "tune_before_after.png").stat().st_size > 0
    assert "step   1" in r.stdout
