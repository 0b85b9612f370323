"""Batch studies: a batched, sharded chunk equals each sample run alone (chunk- and
device-independence, flag isolation), and resume. Four samples, a short horizon (12 s)."""

import os

import jax
import numpy as np
import pytest
from aerobull_jax._mjx import mjx

from aerobull_jax import model, sweeps
from aerobull_jax.params import Params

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
    """The four samples in one chunk, sharded over two JAX CPU devices (two each)."""
    assert len(jax.devices()) >= 2, "conftest exposes one JAX CPU device per core"
    sw = sweeps.Sweep(SPEC, P, chunk=4, devices=jax.devices()[:2])
    return sw, sw.run()


@pytest.fixture(scope="module")
def alone(tmp_path_factory):
    """Each sample alone: chunks of one sample on one device, kept on disk (the program of the
    CLI, resume and README tests: conftest.SHARED_GROUPS)."""
    out = tmp_path_factory.mktemp("alone")
    sw = sweeps.Sweep(SPEC, P, chunk=1, devices=jax.devices()[:1])
    return sw, sw.run(str(out)), out


def test_batched_model_has_each_samples_derived_constants(sweep4):
    # the chunk's model, as the compiled program gets it (model_fields, by array arithmetic), against
    # each sample's own MuJoCo compile, leaf by leaf (tests/test_model_fields.py: every field, float64)
    sw, _ = sweep4
    mx = sw.inputs(np.arange(4))[0]
    assert "body_subtreemass" in sw.fields and "dof_invweight0" in sw.fields
    for i in (1, 2):
        v = model.Variant(**{k: float(sw.samples[k][i]) for k in ("mu", "com_offset_x", "extra_mass")})
        ref = mjx.put_model(model.build_spec(P, v).compile())
        got = sweeps.take(mx, sw.mx_axes, i)
        for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(ref)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7,
                                       err_msg=jax.tree_util.keystr(path))


def test_batched_sharded_run_equals_each_sample_alone_and_a_flip_stays_put(sweep4, alone):
    (sw, res), (sw1, res1, _) = sweep4, alone
    assert (sw.chunk, len(sw.devices), sw1.chunk, len(sw1.devices)) == (4, 2, 1, 1)
    t, t1 = res.table, res1.table
    # B goes bad: its tip slides off and it flips, and it stays finite (its state freezes)
    assert t["flipped"][1] and t["slipped"][1] and not t["nonfinite"][1]
    assert not any(t[k][[0, 2]].any() for k in sweeps.FLAGS)  # (D, at mu = 0.3, slips too)
    # A shared a device's batch with the flipping B, and equals its run alone; so does every
    # sample where nothing slipped (after a slip the run is chaotic: assert_same_results)
    sweeps.assert_same_results(t, t1)
    assert not any(t1[k][[0, 2]].any() for k in sweeps.FLAGS)
    for i in (0, 2):
        for k in sweeps.METRICS:
            atol = 1e-3 if k.endswith("_mm") else 2e-5  # mm: 1 um of float rounding in a summed path
            np.testing.assert_allclose(t[k][i], t1[k][i], rtol=2e-4, atol=atol, equal_nan=True,
                                       err_msg=f"sample {i} {k}")


def test_an_interrupted_sweep_resumes_only_what_is_missing(alone):
    sw, res, out = alone
    # an interrupt after the first chunk keeps it on disk; --resume runs only the rest
    os.remove(out / "chunks" / "chunk_00001.npz")

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw.run(str(out), progress=stop)  # not resuming: discards the chunks, recomputes chunk 0, stops
    assert sorted(f for f in os.listdir(out / "chunks") if f.startswith("chunk_")) == ["chunk_00000.npz"]
    seen = []
    res_r = sw.run(str(out), resume=True, progress=lambda d, n: seen.append((d, n)))
    assert seen == [(2, 4), (3, 4), (4, 4)]  # chunks 1 to 3 ran, chunk 0 came from disk
    for k in sweeps.METRICS:
        np.testing.assert_allclose(res_r.table[k], res.table[k], equal_nan=True, err_msg=k)


def test_spec_validation_and_draws():
    with pytest.raises(ValueError, match="unknown quantity"):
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
