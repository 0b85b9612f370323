"""Batch studies: batched equals single, chunk- and device-independence, flag isolation,
resume. Small batches (4) and a short horizon (12 s)."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from mujoco import mjx

from aerobull_jax import model, sim, sweeps
from aerobull_jax.params import Params
from aerobull_jax.tasks import task1

P = Params()
# A: grippy. B: slippery, with its real CoM 2 cm ahead of where the controller believes
# it is (base CoM error +3 cm): the plate pushes it well past the friction limit
# (quasi-static mu N L0 / (m g) = 9.8 mm), the tip slides and the vehicle goes over.
# C, D: other mass errors.
TABLE = {"mu": [0.8, 0.1, 0.5, 0.3], "k_alpha_i": [0.3, 0.6, 0.3, 0.3],
         "com_offset_x": [0.0, 0.03, 0.008, -0.005], "extra_mass": [0.0, 0.0, 0.1, 0.05]}
SPEC = sweeps.SweepSpec(table=TABLE, duration=12.0)


@pytest.fixture(scope="module")
def sweep4():
    sw = sweeps.Sweep(SPEC, P, chunk=4)
    return sw, sw.run()


def _single(i, sw):
    """Sample i alone: its own MjModel, mjx.put_model, an un-vmapped rollout."""
    s = sw.samples
    v = model.Variant(mu=s["mu"][i], com_offset_x=s["com_offset_x"][i], extra_mass=s["extra_mass"][i])
    b = model.build(P, v)
    gains = task1.Gains().with_sd(s["k_alpha"][i], s["k_alpha_i"][i])
    pp = task1.policy_params(P, v, gains, sw.cfg)
    fn = jax.jit(sim.make_rollout(b, task1.make_policy(b.idx, b.mj_model.nu), sw.n_trace, sw.ticks,
                                  fields=task1.METRIC_FIELDS))
    trace, _ = fn(b.mjx_model, P, pp, task1.initial_data(b, sw.cfg, P), task1.Task1State.zero())
    return b, {k: np.asarray(v) for k, v in task1.metrics_jax(trace, P).items()}


def test_batched_model_has_each_samples_derived_constants(sweep4):
    sw, _ = sweep4
    mx, axes = sweeps.batch_models(sw.base, P, sw._variants(range(4)), sw.fields)
    assert "body_subtreemass" in sw.fields and "dof_invweight0" in sw.fields
    for i in (1, 2):
        v = sw._variants([i])[0]
        ref = mjx.put_model(model.build_spec(P, v).compile())
        got = sweeps.take(mx, axes, i)
        for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(ref)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7,
                                       err_msg=jax.tree_util.keystr(path))


def test_batched_run_equals_single_runs_and_a_flip_stays_put(sweep4):
    sw, res = sweep4
    t = res.table
    # B goes bad and is flagged; it stays finite (its state freezes if it flips)
    assert t["slipped"][1] and not t["nonfinite"][1]
    assert not any(t[k][[0, 2]].any() for k in sweeps.FLAGS)  # (D, at mu = 0.3, slips too)
    for i in (0, 2):  # A and C shared a batch with the flipping B
        _, single = _single(i, sw)
        for k in sweeps.METRICS:
            np.testing.assert_allclose(t[k][i], single[k], rtol=2e-4, atol=2e-5, equal_nan=True,
                                       err_msg=f"sample {i} {k}")


def test_results_do_not_depend_on_the_chunk_size(sweep4, tmp_path):
    _, res4 = sweep4
    sw2 = sweeps.Sweep(SPEC, P, chunk=2)
    res2 = sw2.run(str(tmp_path))
    sweeps.assert_same_results(res2.table, res4.table)
    # resume: an interrupt after the first chunk keeps it on disk; --resume runs only the rest
    os.remove(tmp_path / "chunks" / "chunk_00001.npz")
    calls = []

    def stop(done, total):
        calls.append(done)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw2.run(str(tmp_path), progress=stop)  # not resuming: recomputes chunk 0, then stops
    assert (tmp_path / "chunks" / "chunk_00000.npz").exists()
    assert not (tmp_path / "chunks" / "chunk_00001.npz").exists()
    seen = []
    res_r = sw2.run(str(tmp_path), resume=True, progress=lambda d, n: seen.append((d, n)))
    assert seen == [(2, 2)]  # only chunk 1 ran
    for k in sweeps.METRICS:
        np.testing.assert_allclose(res_r.table[k], res2.table[k], equal_nan=True, err_msg=k)


def test_sharded_runs_on_1_2_and_4_devices_agree(tmp_path):
    # 4 JAX CPU devices (on any number of cores); the 4-sample chunk is sharded 4, 2 and 1 ways
    code = r"""
import json, sys, numpy as np, jax
from aerobull_jax import sweeps
assert len(jax.devices()) == 4
spec = sweeps.SweepSpec(table=json.loads(sys.argv[1]), duration=12.0)
one = sweeps.Sweep(spec, chunk=4, devices=jax.devices()[:1]).run().table
for n in (2, 4):
    sweeps.assert_same_results(sweeps.Sweep(spec, chunk=4, devices=jax.devices()[:n]).run().table, one)
print("ok")
"""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", code, json.dumps(TABLE)], env=env, capture_output=True,
                       text=True)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr[-1500:]


def test_spec_validation_and_draws():
    with pytest.raises(ValueError, match="unknown sweep parameter"):
        sweeps.SweepSpec(ranges={"bogus": (0, 1)})
    with pytest.raises(ValueError, match="mu"):
        sweeps.SweepSpec(ranges={"mu": (-0.1, 0.5)})
    with pytest.raises(ValueError, match="samples"):
        sweeps.SweepSpec(ranges={"mu": (0.1, 0.5)}, samples=0)
    with pytest.raises(ValueError, match="lo <= hi"):
        sweeps.SweepSpec(ranges={"mu": (0.9, 0.5)})
    a = sweeps.SweepSpec(ranges={"mu": (0.1, 1.0)}, samples=50, seed=3).draw()
    b = sweeps.SweepSpec(ranges={"mu": (0.1, 1.0)}, samples=50, seed=3).draw()
    np.testing.assert_array_equal(a["mu"], b["mu"])
    assert a["mu"].min() >= 0.1 and a["mu"].max() <= 1.0 and np.all(a["k_alpha"] == 0.05)
    g = sweeps.SweepSpec(ranges={"mu": (0.2, 0.8), "com_offset_x": (-0.01, 0.01)},
                         grid={"mu": 3, "com_offset_x": 2}).draw()
    assert len(g["mu"]) == 6 and set(np.round(g["mu"], 6)) == {0.2, 0.5, 0.8}


def test_small_cpu_sweeps_use_fewer_devices():
    class Dev:
        def __init__(self, platform):
            self.platform = platform

    cpus, gpus = [Dev("cpu")] * 4, [Dev("gpu")] * 4
    assert len(sweeps.auto_devices(16, cpus)) == 1  # too small to pay for the solver's syncs
    assert len(sweeps.auto_devices(64, cpus)) == 2
    assert len(sweeps.auto_devices(1024, cpus)) == 4
    assert len(sweeps.auto_devices(1, gpus)) == 4
