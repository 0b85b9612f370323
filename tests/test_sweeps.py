"""Batch studies: a batched chunk equals each sample run alone (chunk-independence, flag
isolation), a sharded chunk places each sample's inputs on its device, and resume. Four
samples, a short horizon (13 s)."""

import os

import jax
import numpy as np
import pytest
from aerobull_jax._mjx import mjx

from aerobull_jax import model, sweeps
from aerobull_jax.params import Params
from aerobull_jax.sim import causes
from aerobull_jax.tasks import task1

P = Params()
# A: grippy. B: slippery, with its real CoM 2 cm ahead of where the controller believes
# it is (base CoM error +3 cm): the plate pushes it well past the friction limit
# (quasi-static mu N L0 / (m g) = 9.8 mm), the tip slides and the vehicle goes over.
# C, D: other mass errors.
TABLE = {"mu": [0.8, 0.1, 0.5, 0.3], "k_alpha_i": [0.3, 0.6, 0.3, 0.3],
         "com_offset_x": [0.0, 0.03, 0.008, -0.005], "extra_mass": [0.0, 0.0, 0.1, 0.05]}
SPEC = sweeps.SweepSpec(table=TABLE, duration=13.0)


def _sweep(spec, devices=1):
    # chunks of two samples of 13 s on one device: the program of tests/test_cli.py,
    # tests/test_resume.py and the README's example (conftest.SHARED_GROUPS), compiled once
    return sweeps.Sweep(spec, P, chunk=2, devices=jax.devices()[:devices])


@pytest.fixture(scope="module")
def batched(tmp_path_factory):
    """The four samples in two chunks, kept on disk: A shares its batch with the flipping B, C with D."""
    out = tmp_path_factory.mktemp("batched")
    sw = _sweep(SPEC)
    return sw, sw.run(str(out)), out


@pytest.fixture(scope="module")
def alone(batched):
    """Each sample alone in its chunk: a chunk of one sample is padded with copies of it, and a
    sample's noise key is its index's, so it runs as in the batch, but with no other sample."""
    sw = batched[0]
    rows = [sw.run_chunk(np.array([i])) for i in range(SPEC.n)]
    return {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}


def test_batched_model_has_each_samples_derived_constants():
    # the chunk's model, as the compiled program gets it (model_fields, by array arithmetic), against
    # each sample's own MuJoCo compile, leaf by leaf (tests/test_model_fields.py: every field, float64)
    sw = _sweep(SPEC)
    mx = sw.inputs(np.arange(1, 3))[0]  # B and C
    assert "body_subtreemass" in sw.fields and "dof_invweight0" in sw.fields
    for j, i in enumerate((1, 2)):
        v = model.Variant(**{k: float(sw.samples[k][i]) for k in ("mu", "com_offset_x", "extra_mass")})
        ref = mjx.put_model(model.build_spec(P, v).compile())
        got = sweeps.take(mx, sw.mx_axes, j)
        for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(ref)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7,
                                       err_msg=jax.tree_util.keystr(path))


def test_batched_run_equals_each_sample_alone_and_a_flip_stays_put(batched, alone):
    sw, res, _ = batched
    assert (sw.chunk, len(sw.devices)) == (2, 1)
    t, t1 = res.table, alone
    # B goes bad: its tip slides off and it flips, and it stays finite (its state freezes); the
    # failure is the slip's, while self-displacing (sim.causes), and nothing else failed
    assert t["flipped"][1] and t["slipped"][1] and not t["nonfinite"][1]
    assert causes.CAUSES[t["fail_cause"][1]] == "slip" and t["fail_phase"][1] == task1.SELF_DISPLACE
    assert 4.5 < t["fail_time_s"][1] < 13.0
    assert list(t["fail_cause"][[0, 2]]) == [0, 0] and list(t["fail_phase"][[0, 2]]) == [-1, -1]
    assert not any(t[k][[0, 2]].any() for k in sweeps.FLAGS)  # (D, at mu = 0.3, slips too)
    # A shared its batch with the flipping B, and equals its run alone; so does every
    # sample where nothing slipped (after a slip the run is chaotic: assert_same_results)
    sweeps.assert_same_results(t, t1)
    assert not any(t1[k][[0, 2]].any() for k in sweeps.FLAGS)
    for i in (0, 2):
        for k in sweeps.METRICS:
            atol = 1e-3 if k.endswith("_mm") else 2e-5  # mm: 1 um of float rounding in a summed path
            np.testing.assert_allclose(t[k][i], t1[k][i], rtol=2e-4, atol=atol, equal_nan=True,
                                       err_msg=f"sample {i} {k}")


def test_a_studys_worst_flip_runs_again_from_its_folder_and_matches_its_row(batched, tmp_path, capsys):
    # aerobull view STUDY --worst flipped: the folder's record makes the sweep again, and B (the
    # only flip) runs again in its chunk beside A, on the program that also records what a view
    # shows; the same arithmetic, so every column equals the stored row exactly
    import json

    from aerobull_jax import cli, viewer

    sw, res, out = batched
    v = tmp_path / "v"
    assert cli.main(["view", str(out), "--worst", "flipped", "--out", str(v)]) == 0
    assert "matches the stored row in all" in capsys.readouterr().out
    s = json.load(open(v / "summary.json"))
    assert s["sample"] == 1 and s["engine"] == "mjx" and s["rerun"]["matches"]
    assert all(c["abs_diff"] == 0.0 for c in s["rerun"]["columns"].values())
    assert set(s["rerun"]["columns"]) == set(sw.metric_names)
    assert s["vehicles"]["vehicle"]["failure"]["cause"] == "slip"
    assert s["vehicles"]["vehicle"]["failure"]["time_s"] == pytest.approx(float(res.table["fail_time_s"][1]))
    name = f"{out.name}_sample1"
    assert (v / f"{name}.rrd").stat().st_size > 0
    with np.load(v / f"{name}_trace.npz") as z:
        trace = {k: z[k] for k in z.files}
    assert set(viewer.FIELDS) <= set(trace) and trace["qpos"].shape == (sw.n_trace, sw.base.mj_model.nq)
    # the trace is B's: its metrics are the table's row (l*, the flip's time, the slide)
    m = task1.metrics(trace, sw.params)
    for k in ("l_star_m", "fail_time_s", "slide_mm"):
        assert float(m[k]) == pytest.approx(float(res.table[k][1]), rel=1e-6), k


def test_a_sharded_chunk_gives_each_device_its_samples_and_every_device_the_shared_fields():
    # The closed loop sharded over two devices equals its samples alone: experiments/sharding_check.py
    # (its own compile; README). Here, what the sweep controls: where each input leaf of a chunk
    # lands, against the vmap axis the program gives it, and what each device holds of it.
    sw = sweeps.Sweep(SPEC, P, chunk=2, devices=jax.devices()[:2])
    args = sw.inputs(np.arange(2))  # A and B, one on each device
    one = _sweep(SPEC).inputs(np.arange(2))  # the same chunk, on one device
    axes = jax.tree.leaves(sw.mx_axes, is_leaf=lambda a: a is None)
    axes = axes + [0] * len(jax.tree.leaves(args[1:]))  # policy parameters, data, env: per sample
    leaves, ref = jax.tree.leaves(args), jax.tree.leaves(one)
    assert len(axes) == len(leaves) == len(ref) and None in axes
    for a, x, r in zip(axes, leaves, ref):
        shards = x.addressable_shards
        assert {s.device for s in shards} == set(jax.devices()[:2])
        for s in shards:
            if a is None:  # shared: every device holds all of it
                assert s.data.shape == x.shape
            else:  # batched: each device holds its own sample
                assert s.data.shape[0] == 1
            np.testing.assert_array_equal(np.asarray(s.data), np.asarray(r)[s.index])
    # and each sample's row is its own: B's friction
    assert float(sweeps.take(args[0], sw.mx_axes, 1).pair_friction[sw.base.idx.tip_pair, 0]) == pytest.approx(0.1)


def test_an_interrupted_sweep_resumes_only_what_is_missing(batched):
    sw, res, out = batched
    # an interrupt after the first chunk keeps it on disk; --resume runs only the rest
    os.remove(out / "chunks" / "chunk_00001.npz")

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sw.run(str(out), progress=stop)  # not resuming: discards the chunks, recomputes chunk 0, stops
    assert sorted(f for f in os.listdir(out / "chunks") if f.startswith("chunk_")) == ["chunk_00000.npz"]
    seen = []
    res_r = sw.run(str(out), resume=True, progress=lambda d, n: seen.append((d, n)))
    assert seen == [(2, 2)]  # chunk 1 ran, chunk 0 came from disk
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
