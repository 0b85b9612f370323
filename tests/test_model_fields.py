"""model_fields: N variants' mjx.Model fields by array arithmetic, against MuJoCo compiles.

Every sample is checked against ``model.build_spec(...).compile()`` + ``mjx.put_model``,
leaf by leaf, in float64: the fields of FIELDS at 1e-6 relative, every other leaf equal
to the nominal model's, and the static metadata equal but for geom_rbound_hfield.
One compiled program serves every test here (one n, one float64 model structure).
"""

import dataclasses
import zlib

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aerobull_jax import model, model_fields
from aerobull_jax._mjx import mjx
from aerobull_jax.params import Params

P = Params()
N = 3  # samples per batch: every call has this n, so the program compiles once
RTOL, ATOL = 1e-6, 1e-12
#: quantity -> (lo, hi) drawn from: about the whole range each allows, jointly valid (the
#: lightest plate, 0.9 - 0.04 - 0.45 - 0.4 kg, is still 0.01 kg; a beam below 0.0155 m has an
#: inertia MuJoCo refuses)
RANGES = {"mu": (0.01, 2.0), "mu_z": (-1.0, 1.5), "com_offset_x": (-0.05, 0.05), "com_offset_y": (-0.05, 0.05),
          "plate_mass_error": (-0.4, 0.6), "extra_mass": (-1.9, 1.5), "motor_tau": (0.002, 0.3),
          "m_tool": (0.01, 0.45), "arm_L1": (0.016, 0.5), "arm_L2": (0.016, 0.5)}
assert set(RANGES) == set(model_fields.QUANTITIES)


@pytest.fixture(scope="module")
def built():
    with jax.enable_x64(True):  # a float64 nominal: the batch comes back in float64
        return model.build(P)


def _reference(values: dict, i: int, **options):
    """Sample i compiled by MuJoCo from its MjSpec, on the device in float64."""
    kw = {k: float(v[i]) for k, v in values.items() if k != "m_tool"}
    p = P.replace(m_tool=float(values["m_tool"][i])) if "m_tool" in values else P
    with jax.enable_x64(True):
        return mjx.put_model(model.build_spec(p, model.Variant(**kw), **options).compile())


def _statics(mx) -> dict:
    out = {}
    for obj, prefix in ((mx, ""), (mx._impl, "_impl.")):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, np.ndarray):
                out[prefix + f.name] = v
    return out


def _check(built, values: dict, **options) -> float:
    """Compare every sample of the batch with its compile; the largest relative error."""
    b = built if not options else _built(options)
    mx, axes = model_fields.batched_model(b, P, values, N)
    nominal = dict(jax.tree_util.tree_flatten_with_path(b.mjx_model)[0])
    leaves = jax.tree_util.tree_flatten_with_path(mx)[0]
    batched = {path for path, a in jax.tree_util.tree_flatten_with_path(
        axes, is_leaf=lambda x: x is None)[0] if a == 0}
    names = {jax.tree_util.keystr(p).lstrip(".") for p in batched}
    assert names == set(model_fields.FIELDS)
    worst = 0.0
    for i in range(N):
        ref = _reference(values, i, **options)
        ref_leaves = dict(jax.tree_util.tree_flatten_with_path(ref)[0])
        assert set(ref_leaves) == {p for p, _ in leaves}
        for path, leaf in leaves:
            want = np.asarray(ref_leaves[path], np.float64)
            if path in batched:
                assert leaf.shape == (N,) + want.shape and leaf.dtype == nominal[path].dtype, path
                got = np.asarray(leaf[i], np.float64)
                np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL, err_msg=f"{path}, sample {i}")
                err = np.abs(got - want) / np.maximum(np.abs(want), ATOL / RTOL)
                worst = max(worst, float(err.max(initial=0.0)))
            else:  # shared: the nominal's leaf, and the compile agrees
                assert leaf is nominal[path]
                np.testing.assert_array_equal(np.asarray(leaf), want, err_msg=f"{path} is not a field of FIELDS")
        # static metadata: identical, but for geom_rbound_hfield of geoms without contacts
        mine, theirs = _statics(b.mjx_model), _statics(ref)
        assert mine.keys() == theirs.keys()
        for k in mine:
            if k == "_impl.geom_rbound_hfield":
                differ = np.flatnonzero(mine[k] != theirs[k])
                assert set(differ) <= {b.mj_model.geom(g).id for g in ("arm_link1", "arm_link2")}
            else:
                np.testing.assert_array_equal(mine[k], theirs[k], err_msg=k)
    return worst


_BUILT = {}


def _built(options: dict):
    key = tuple(sorted(options.items()))
    if key not in _BUILT:
        with jax.enable_x64(True):
            _BUILT[key] = model.build(P, **options)
    return _BUILT[key]


def _draw(rng, names) -> dict:
    return {k: rng.uniform(*RANGES[k], N) for k in names}


@pytest.mark.parametrize("names", [model_fields.QUANTITIES] + [(k,) for k in model_fields.QUANTITIES],
                         ids=["all"] + list(model_fields.QUANTITIES))
def test_matches_compiles(built, names):
    rng = np.random.default_rng(zlib.crc32("+".join(names).encode()))
    worst = _check(built, _draw(rng, names))
    print(f"{'+'.join(names)}: max relative error {worst:.2e}")


@pytest.mark.parametrize("options", [dict(wall_contacts=False), dict(floor_contacts=True, iterations=5)],
                         ids=["free_flight", "floor"])
def test_model_options(built, options):
    _check(built, _draw(np.random.default_rng(1), model_fields.QUANTITIES), **options)


_value = {k: st.floats(*r, allow_nan=False) for k, r in RANGES.items()}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_random_draws(built, data):
    names = data.draw(st.lists(st.sampled_from(model_fields.QUANTITIES), min_size=1, unique=True))
    values = {k: np.asarray(data.draw(st.lists(_value[k], min_size=N, max_size=N))) for k in names}
    _check(built, values)


def test_missing_values_are_nominal(built):
    mx, _ = model_fields.batched_model(built, P, {}, N)
    for f in model_fields.FIELDS:
        got = model_fields.get_field(mx, f)
        want = np.asarray(model_fields.get_field(built.mjx_model, f))
        np.testing.assert_allclose(np.asarray(got), np.broadcast_to(want, got.shape), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("values, match", [
    ({"mu": [0.0, 0.5, 0.5]}, "mu"),
    ({"mu": [np.nan, 0.5, 0.5]}, "finite"),
    ({"motor_tau": [0.03, 0.0, 0.03]}, "motor_tau"),
    ({"arm_L1": [0.6, 0.1, 0.1]}, "arm_L1"),
    ({"arm_L2": [0.1, 0.012, 0.1]}, "arm_L2 = 0.012 m gives a beam"),
    ({"com_offset_y": [0.0, 0.06, 0.0]}, "com_offset_y"),
    ({"extra_mass": [-2.0, 0.0, 0.0]}, "extra_mass"),
    ({"plate_mass_error": [-0.8, 0.0, 0.0]}, "plate_mass_error"),
    ({"m_tool": [0.9, 0.1, 0.1]}, "m_tool"),
    ({"mu": [0.5, 0.5]}, "shape"),
    ({"friction": [0.5, 0.5, 0.5]}, "unknown"),
])
def test_bad_values(built, values, match):
    with pytest.raises(ValueError, match=match):
        model_fields.batched_model(built, P, values, N)


def test_refuses_other_models(built):
    with pytest.raises(ValueError, match="built is not model.build"):
        model_fields.batched_model(built, P.replace(m_tool=0.1), {}, N)
    with pytest.raises(ValueError, match="motor_tau cannot vary"):
        model_fields.batched_model(model.build(P.ideal()), P.ideal(), {"motor_tau": 0.02}, N)
