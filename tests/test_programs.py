"""programs: a traced program is stored, a later one of the same key loads it without tracing
and gives the same bits, and a program that differs in anything its key names is traced afresh;
a damaged store is traced afresh and replaced, with no error."""

import os

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax import programs
from aerobull_jax.sweeps import resume

ARGS = ({"x": np.linspace(0.0, 1.0, 5, dtype=np.float32)}, np.float32(2.0))
PARTS = {"params": "p0", "options": "o0"}


def _program(traces):
    def f(tree, y):
        traces.append(1)  # runs only while JAX traces f
        return {"out": jp.sin(tree["x"]) * 3.0 + y ** 2, "sum": tree["x"].sum()}
    return jax.jit(f)


def test_a_stored_program_is_loaded_without_tracing_and_gives_the_same_bits(tmp_path):
    traces = []
    fn, source = programs.compile(_program(traces), ARGS, PARTS, store=str(tmp_path))
    assert source == "traced" and len(traces) == 1
    assert [f.endswith(".jaxexport") for f in os.listdir(tmp_path)] == [True]
    again, source2 = programs.compile(_program(traces), ARGS, PARTS, store=str(tmp_path))
    assert source2 == "stored" and len(traces) == 1  # loaded: not traced
    direct = _program([])(*ARGS)
    for out in (fn(*ARGS), again(*ARGS)):
        for k in direct:
            np.testing.assert_array_equal(np.asarray(out[k]), np.asarray(direct[k]), err_msg=k)


def test_a_program_that_differs_in_what_its_key_names_is_traced_afresh(tmp_path, monkeypatch):
    store = str(tmp_path)
    programs.compile(_program([]), ARGS, PARTS, store=store)
    base = programs.key(PARTS, ARGS)
    # what the caller names (a sweep: Params, options, sampling, platform...), each argument's
    # shape and dtype, the arguments' tree, and the code, versions and numerics of the run
    others = [programs.key({**PARTS, "params": "p1"}, ARGS),
              programs.key(PARTS, ({"x": np.zeros(6, np.float32)}, ARGS[1])),
              programs.key(PARTS, ({"x": ARGS[0]["x"].astype(np.int32)}, ARGS[1])),
              programs.key(PARTS, ({"z": ARGS[0]["x"]}, ARGS[1]))]
    monkeypatch.setattr(resume, "code_hash", lambda: "another source")
    others.append(programs.key(PARTS, ARGS))
    monkeypatch.undo()
    monkeypatch.setattr(resume, "numerics", lambda: {"x64": True})
    others.append(programs.key(PARTS, ARGS))
    monkeypatch.undo()
    monkeypatch.setattr(programs, "_versions", lambda: {"jax": "0.0"})
    others.append(programs.key(PARTS, ARGS))
    monkeypatch.undo()
    # the same key draws other noise where threefry is partitionable: the sensor noise and the
    # gusts are drawn inside the program
    flag = bool(jax.config.jax_threefry_partitionable)
    try:
        jax.config.update("jax_threefry_partitionable", not flag)
        others.append(programs.key(PARTS, ARGS))
    finally:
        jax.config.update("jax_threefry_partitionable", flag)
    assert programs.key(PARTS, ARGS) == base and len({base, *others}) == len(others) + 1
    traces = []
    _, source = programs.compile(_program(traces), ARGS, {**PARTS, "params": "p1"}, store=store)
    assert source == "traced" and len(traces) == 1 and len(os.listdir(tmp_path)) == 2


def _flipped(blob):
    mid = len(blob) // 2
    return blob[:mid] + bytes(255 - b for b in blob[mid:mid + 16]) + blob[mid + 16:]


@pytest.mark.parametrize("damage", ["truncated", "empty", "foreign", "flipped"])
def test_a_damaged_store_is_traced_afresh_and_replaced(tmp_path, damage):
    store = str(tmp_path)
    programs.compile(_program([]), ARGS, PARTS, store=store)
    path = os.path.join(store, os.listdir(store)[0])
    blob = open(path, "rb").read()
    with open(path, "wb") as f:
        f.write({"truncated": blob[: len(blob) // 2], "empty": b"", "foreign": b"PK\x03\x04" + blob[:64],
                 "flipped": _flipped(blob)}[damage])
    traces = []
    fn, source = programs.compile(_program(traces), ARGS, PARTS, store=store)
    assert source == "traced" and len(traces) == 1
    np.testing.assert_allclose(np.asarray(fn(*ARGS)["sum"]), 2.5, rtol=1e-6)
    assert programs.compile(_program(traces), ARGS, PARTS, store=store)[1] == "stored" and len(traces) == 1


def test_no_store_where_the_cache_is_off_or_the_arguments_have_no_stable_key(tmp_path, monkeypatch):
    monkeypatch.setattr(programs, "folder", lambda: None)
    fn, source = programs.compile(_program([]), ARGS, PARTS)
    assert source == "unstored" and float(fn(*ARGS)["sum"]) == pytest.approx(2.5)

    @jax.tree_util.register_static
    class Opaque:  # a static value known only by its address
        pass

    with pytest.raises(ValueError, match="stable form"):
        programs.key(PARTS, (ARGS[0], Opaque()))
    fn, source = programs.compile(jax.jit(lambda t, o: t["x"] * 2), (ARGS[0], Opaque()), PARTS, store=str(tmp_path))
    assert source == "unstored" and os.listdir(tmp_path) == []


def test_a_program_that_cannot_be_exported_is_compiled_the_plain_way(tmp_path):
    def f(tree, y):
        jax.debug.print("x0 {}", tree["x"][0])  # a host callback: jax.export cannot serialize it
        return tree["x"] * y

    fn, source = programs.compile(jax.jit(f), ARGS, PARTS, store=str(tmp_path))
    assert source == "unstored" and os.listdir(tmp_path) == []
    np.testing.assert_allclose(np.asarray(fn(*ARGS)), ARGS[0]["x"] * 2.0)
