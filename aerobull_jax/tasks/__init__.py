"""Tasks of the seed: phase logic (pure, jittable), runners and metrics.

- ``base``: the contract (``PolicyParams``, ``PolicyInfo``, ``Task``)
- ``common``: the flight and arm helpers every task uses
- ``task1``, ``task2``, ``probe``: the tasks; ``task2_study``: Task 2 as a study
- ``energy_posture``: Task 1 at the posture of least power, with the friction probe, as a study
- ``fig8``: the eqs. (6)-(7) and Fig. 8 statics study
"""

#: The tasks a study can run: name -> (module, attribute of its ``base.Task`` record).
STUDY_TASKS = {"task1": ("aerobull_jax.tasks.task1", "TASK"), "task2": ("aerobull_jax.tasks.task2_study", "TASK"),
               "energy": ("aerobull_jax.tasks.energy_posture", "TASK")}


def study_task(name: str):
    """The ``base.Task`` record of a study task; ``ValueError`` naming the known ones otherwise."""
    import importlib

    if name not in STUDY_TASKS:
        raise ValueError(f"unknown task {name!r} (known: {', '.join(STUDY_TASKS)})")
    mod, attr = STUDY_TASKS[name]
    return getattr(importlib.import_module(mod), attr)
