"""The one table of what a study varies (``axes.AXES``): each row's nominal is the value where it
lives, its ``apply`` sets exactly its own leaf, and the CLI, identify and the model batch are
generated from it."""

import dataclasses

import jax
import numpy as np
import pytest

from aerobull_jax import axes, model_fields
from aerobull_jax.params import Params
from aerobull_jax.sweeps import inputs
from aerobull_jax.tasks import study_task


def _leaves(tree):
    return {jax.tree_util.keystr(p): np.asarray(x) for p, x in jax.tree_util.tree_leaves_with_path(tree)}


@pytest.mark.parametrize("task", ["task1", "task2", "energy"])
def test_each_row_applies_its_nominal_as_a_no_op_and_a_new_value_to_its_leaf_alone(task):
    t = study_task(task)
    pp = t.policy_params(Params(), cfg=t.config())
    n, idx = 3, np.arange(3)
    own = t.nominal()
    base = _leaves(inputs.batch(pp, {}, 0, idx))
    for k in axes.names(task=task):
        a = axes.AXES[k]
        if a.apply is None:
            assert k in model_fields.QUANTITIES, k  # a model row: model_fields computes its fields
            continue
        nominal = own.get(k, a.nominal)
        assert a.lo <= nominal <= a.hi, k
        same = _leaves(inputs.batch(pp, {k: np.full(n, nominal)}, 0, idx))
        assert all(np.array_equal(same[p], base[p]) for p in base), k  # the nominal is where it lives
        v = np.array([a.lo, 0.5 * (a.lo + a.hi), a.hi])
        new = _leaves(inputs.batch(pp, {k: v}, 0, idx))
        moved = [p for p in base if not np.array_equal(new[p], base[p])]
        assert len(moved) == 1, (k, moved)  # one leaf, the row's own
        got = new[moved[0]].reshape(n, -1)
        assert np.any(np.isclose(got, np.rint(v / a.period)[:, None] if a.integer else v[:, None], rtol=1e-6), axis=1).all(), k


def test_the_model_rows_are_what_model_fields_computes_and_nominals_agree():
    assert set(axes.names(axes.MODEL)) <= set(model_fields.QUANTITIES)
    nom = model_fields.nominal(Params())
    # the seed's friction, no modelling error, the documented rotor lag, tool and Task 1's beams
    want = {"mu": 0.5, "com_offset_x": 0.0, "com_offset_y": 0.0, "plate_mass_error": 0.0, "extra_mass": 0.0,
            "motor_tau": 0.03, "m_tool": 0.08, "arm_L1": 0.05, "arm_L2": 0.05}
    assert set(axes.names(axes.MODEL)) == set(want)
    for k in axes.names(axes.MODEL):
        assert axes.AXES[k].nominal == pytest.approx(want[k], abs=1e-12) == nom[k], k


def test_the_cli_identify_and_the_probe_take_the_table():
    from aerobull_jax import cli, identify
    from aerobull_jax.cli import common
    from aerobull_jax.jobs import probe

    # the vehicle's modelling errors and the wall, not the gains, the air or the tasks' settings
    assert set(identify.UNKNOWNS) == set(probe.TRUTH) == {"mu", "com_offset_x", "com_offset_y", "plate_mass_error",
                                                          "extra_mass", "motor_tau"}
    assert identify.UNKNOWNS["com_offset_x"].scale == 0.01 and identify.UNKNOWNS["mu"].unit == "-"
    help_text = cli.build_parser()._subparsers._group_actions[0].choices["sweep"].format_help()
    for k in common.RANGES:
        assert axes.AXES[k].option in help_text, k
    for k in axes.names(axes.GAINS):
        assert axes.AXES[k].option not in help_text  # gains go through --gains
    # a bound of the table is the bound the CLI enforces
    with pytest.raises(ValueError, match=r"within \[-0.05, 0.05\] m"):
        axes.AXES["com_offset_x"].check(0.06)


def test_a_row_is_all_a_new_config_quantity_needs():
    # f_push was added as one row: a study varies it with no other change
    from aerobull_jax import sweeps

    spec = sweeps.SweepSpec(ranges={"f_push": (5.0, 15.0)}, samples=4, seed=1)
    v = spec.draw()["f_push"]
    assert v.min() >= 5.0 and v.max() <= 15.0
    pp = study_task("task1").policy_params(Params(), cfg=study_task("task1").config())
    b = inputs.batch(pp, {"f_push": v}, 0, np.arange(4))
    np.testing.assert_allclose(np.asarray(b.pp.cfg.f_push), v, rtol=1e-6)
    assert dataclasses.is_dataclass(b.pp) and dataclasses.is_dataclass(b.env)



def test_the_delays_periods_are_params_rates():
    # the delay rows take ms and apply whole periods of these; they must be Params' own
    from aerobull_jax import sensing
    from aerobull_jax.params import Params

    p = Params()
    assert axes.TICK_MS == pytest.approx(1e3 * p.control_dt) and axes.STEP_MS == pytest.approx(1e3 * p.dt)
    assert axes.AXES["delay"].nominal == 0.0 and axes.AXES["imu_delay"].nominal == pytest.approx(2.0)
    assert sensing.MAX_IMU_DELAY == axes.MAX_IMU_DELAY
