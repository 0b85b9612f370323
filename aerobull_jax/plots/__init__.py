"""Figures. Matplotlib with the Agg backend, so it works with no display.

One module per concept (the seed's statics, the tasks, the sweeps, the tuning, the
identification, the studies); every figure is here, so callers keep ``plots.task1_alpha_l``
and the rest. ``_common`` selects the Agg backend before pyplot is imported anywhere.
"""

from aerobull_jax.plots._common import _save
from aerobull_jax.plots.identify import identify_fit
from aerobull_jax.plots.statics import force_arm, force_arm_sim, force_com
from aerobull_jax.plots.studies import (energy_mc, energy_optimal, energy_push, energy_study, gate_noise,
                                       task2_torque_distribution)
from aerobull_jax.plots.sweeps import (_binned, factor_map, factor_spread, failure_causes, sweep_flip_map,
                                       sweep_lstar_hist, sweep_lstar_vs_mu, sweep_sensitivities)
from aerobull_jax.plots.tasks import (_ZONE_COLORS, _ZONE_LABELS, _shade_zones, energy_posture, probe_trace,
                                      task1_alpha_l, task2_joint_torques)
from aerobull_jax.plots.tuning import tune_before_after, tune_loss

__all__ = [
    "_save",
    "energy_posture",
    "energy_study",
    "energy_mc",
    "force_com",
    "force_arm",
    "force_arm_sim",
    "task1_alpha_l",
    "task2_joint_torques",
    "probe_trace",
    "_shade_zones",
    "_ZONE_COLORS",
    "_ZONE_LABELS",
    "sweep_lstar_vs_mu",
    "sweep_flip_map",
    "failure_causes",
    "sweep_lstar_hist",
    "sweep_sensitivities",
    "factor_map",
    "factor_spread",
    "_binned",
    "tune_loss",
    "tune_before_after",
    "identify_fit",
    "energy_push",
    "energy_optimal",
    "gate_noise",
    "task2_torque_distribution",
]
