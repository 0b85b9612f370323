"""Session fixtures: compiled models and jitted functions are shared across tests,
because JAX compiles are the cost of this suite.

JAX's persistent compilation cache lives in this run's temporary folder (never a
user's own cache): the subprocess tests (CLI runs, resume after SIGKILL, float64
gradient checks) compile the same programs as each other, and load them from it.
"""

import os
import tempfile

# made by this process (the run's first: xdist's workers inherit the variable), and removed at its end
_OWN_CACHE = "AEROBULL_TEST_JAX_CACHE" not in os.environ
if _OWN_CACHE:
    os.environ["AEROBULL_TEST_JAX_CACHE"] = tempfile.mkdtemp(prefix="aerobull-jax-cache-")
_CACHE = os.environ["AEROBULL_TEST_JAX_CACHE"]
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
# for this process and every subprocess a test starts (they inherit the environment)
os.environ["JAX_COMPILATION_CACHE_DIR"] = _CACHE
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"

import pytest  # noqa: E402

from aerobull_jax import devices  # noqa: E402

# one JAX CPU device per core, as the CLI has: the subprocesses then compile the same
# programs as this process, and find them in the cache
devices.expose_cpu_cores()
# and XLA's CPU fusion emitters off, as the CLI has (0.7-0.8 of the compile time)
devices.fast_cpu_compile()

from aerobull_jax import model  # noqa: E402
from aerobull_jax.params import Params  # noqa: E402


#: files that run the same compiled program (chunks of two samples of 13 s, on one device) share a
#: group: on one worker, one after another, the first compiles it and the others load it from the
#: cache (tests/test_sweeps.py's runs are that program too; its group starts later and loads it)
SHARED_GROUPS = {"test_cli": "sweep_2x13s", "test_resume": "sweep_2x13s", "test_readme": "sweep_2x13s",
                 # the forward-mode program (``fwd_tuner``): the tuner's gradient and the sensitivities
                 "test_tuning": "forward", "test_sensitivities": "forward",
                 # jit(mjx.step) on make_data's placement with the model as an argument, and the default
                 # Task 1 rollout (task1_default, which test_tuning uses too: the worker that reaches it first
                 # compiles it, the other loads it from the cache)
                 "test_realism": "task1_physics", "test_implicit": "task1_physics", "test_task1": "task1_physics",
                 "test_model": "task1_physics"}


#: the longest groups first (about 230, 150, 60, 100, 55, 45 and 25 s of a worker on the 2-core
#: machine, 2026-12-23): xdist hands groups out in this order (pyproject's --no-loadscope-reorder
#: keeps it; xdist would otherwise sort them by test count), two to each worker at the start, so
#: the short files fill in at the end (longest-first packing). The 2x13s sweep group comes after
#: task1_physics: by then the forward group has compiled the plain program it shares (a sweep
#: chunk's, conftest's fwd_tuner), and the sweep group loads it instead of compiling it beside it
LONGEST_FIRST = ("forward", "task1_physics", "test_task2", "sweep_2x13s", "test_identify", "test_energy_posture",
                 "test_sweeps")


def pytest_sessionfinish(session, exitstatus):
    """The run's compilation cache goes with the run (each run made one in the temporary folder)."""
    if _OWN_CACHE:
        import shutil

        shutil.rmtree(_CACHE, ignore_errors=True)


def _group(item):
    group = item.module.__name__.rsplit(".", 1)[-1]
    return SHARED_GROUPS.get(group, group)


def pytest_collection_modifyitems(config, items):
    """One xdist group per test file, so that a file's module fixtures (its compiled
    rollouts) are built once, on one worker; the groups in LONGEST_FIRST order."""
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
    rank = {g: i for i, g in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(_group(item), len(rank)))  # stable


@pytest.fixture(scope="session")
def params():
    return Params()


@pytest.fixture(scope="session")
def built(params):
    return model.build(params)


@pytest.fixture(scope="session")
def task1_setup(params, built):
    """One compiled default Task 1 rollout (trace at 20 Hz), shared by the tests."""
    import jax

    from aerobull_jax import sim
    from aerobull_jax.tasks import task1

    cfg = task1.Task1Config()
    policy = task1.make_policy(built.idx, built.mj_model.nu)
    ticks = 5
    n = int(round(cfg.duration * params.control_hz / ticks))
    fn = jax.jit(sim.make_rollout(built, policy, n, ticks))
    return dict(cfg=cfg, policy=policy, ticks=ticks, n=n, fn=fn)


@pytest.fixture(scope="session")
def task1_default(params, built, task1_setup):
    import jax
    import numpy as np

    from aerobull_jax import sim
    from aerobull_jax.tasks import task1

    s = task1_setup
    d0 = task1.initial_data(built, s["cfg"])
    pp = task1.policy_params(params, cfg=s["cfg"])
    # exact sensing in still air, passed as an argument: the noisy runs of tests/test_realism.py
    # then call the same compiled program with another Env
    trace, _ = s["fn"](built.mjx_model, params, pp, d0, task1.Task1State.zero(), sim.Env.quiet())
    return jax.tree.map(np.asarray, trace)


@pytest.fixture(scope="session")
def task1_c(params, built, task1_setup):
    """The default Task 1 on the MuJoCo C engine, same controller, same sampling."""
    import numpy as np

    from aerobull_jax import sim
    from aerobull_jax.tasks import task1

    s = task1_setup
    return sim.rollout_c(built, s["policy"], params, task1.policy_params(params, cfg=s["cfg"]),
                         task1.initial_qpos(built, s["cfg"], params), np.zeros(built.mj_model.nv),
                         task1.Task1State.zero(), s["n"], s["ticks"])


#: The forward-mode program's shape in the suite: two frictions, and a horizon long enough for
#: the gains to matter (4.5 s of approach and press, then the rate-limited ramp of the plate,
#: then the settling they shape) and for l* to settle.
FORWARD_SPEC = dict(table={"mu": [0.35, 0.7]}, duration=13.0)


@pytest.fixture(scope="session")
def fwd_tuner():
    """Forward mode, implicit solver derivative, float32: the objective and gradient that
    ``aerobull tune`` runs, compiled once (2 samples, 13 s, traced at 10 Hz). Its gradient program is the
    forward-mode program of a Task 1 chunk along two directions (``sweeps.derivative``): the
    sensitivity check runs it along two model quantities (``Sweep.like``), and the tuning
    tests run other samples of the same shapes with it (``Tuner.on``)."""
    from aerobull_jax import sweeps, tuning

    # traced at 10 Hz, a sweep's rate (``aerobull tune`` traces at 20): its plain program, the
    # objective's, is then the one of the CLI, resume, README and sweep tests (two samples of 13 s)
    return tuning.Tuner(sweeps.SweepSpec(**FORWARD_SPEC), sample_hz=10.0)
