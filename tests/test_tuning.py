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

from aerobull_jax import sweeps, tuning
from aerobull_jax.tasks import task1

HERE = os.path.dirname(os.path.abspath(__file__))


def _trace(task1_default):
    return {k: jp.asarray(task1_default[k]) for k in ("t", "alpha", "l", "phase", "f_n")}


def test_settle_term_is_a_soft_settle_time(params, task1_default):
    # The default run settles; the settle term is its settle time over the phase length.
    tr = _trace(task1_default)
    m = task1.metrics(task1_default, params)
    T = float((task1_default["phase"] == task1.SELF_DISPLACE).sum()) * float(tr["t"][1] - tr["t"][0])
    w = tuning.Weights()
    terms = tuning.objective_terms(tr, params, 0.5, w)
    assert float(terms["settle"]) == pytest.approx(m["settle_time_s"] / T, abs=0.02)
    np.testing.assert_allclose(float(terms["total"]), sum(float(terms[k]) for k in
                                                          ("alpha", "settle", "over", "safe", "effort")),
                               rtol=1e-6)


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


@pytest.mark.parametrize("mode", ["fwd", "rev"])
def test_gradient_matches_finite_differences_in_float64(mode):
    r = subprocess.run([sys.executable, os.path.join(HERE, "gradcheck_x64.py"), mode],
                       capture_output=True, text=True, env=dict(os.environ, JAX_PLATFORMS="cpu"))
    assert r.returncode == 0, r.stderr[-2000:]
    for c in json.loads(r.stdout.strip().splitlines()[-1]):
        assert c["dtype"] == "float64"
        assert np.all(np.isfinite(c["grad"])), c
        # the integral gain shapes the settling at every point checked
        assert abs(c["grad_fd"][1]) > 1e-3, c
        assert c["rel_err"] <= 0.05, c


def test_a_nonfinite_sample_is_masked_out_of_loss_and_gradient():
    spec = sweeps.SweepSpec(table={"mu": [0.5, 0.5]}, duration=8.0)
    tuner = tuning.Tuner(spec)
    th = tuning.theta_of(0.05, 0.085)
    clean = tuner.evaluate(th)
    mx, pp, d0 = tuner.args
    tuner.args = (mx, pp, d0.replace(qpos=d0.qpos.at[1, 0].set(jp.nan)))  # sample 1 blows up
    loss, g, aux = tuner.value_and_grad(th)
    assert list(aux["ok"]) == [True, False]
    assert np.all(np.isfinite(g)) and np.isfinite(loss)
    assert loss == pytest.approx(float(clean["terms"]["total"][0]), rel=1e-5)


@pytest.mark.parametrize("argv, msg", [
    (["--samples", "0"], "--samples must be >= 1"),
    (["--mu-dist", "uniform:0.8"], "uniform:LO:HI"),
    (["--mu-dist", "uniform:-0.2:0.5"], "friction"),
    (["--init", "0.05"], "k_alpha,k_alpha_i"),
    (["--init", "-0.05,0.1"], "gains must be > 0"),
    (["--mode", "sideways"], "invalid choice"),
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
    assert s["final_loss"] <= s["initial_loss"]
    assert len(s["history"]["loss"]) == 2 and s["grad_eval_s"] > 0
    assert (out / "tune_loss.png").stat().st_size > 0 and (out / "tune_before_after.png").stat().st_size > 0
    assert "step   1" in r.stdout
