"""Session fixtures: compiled models and jitted functions are shared across tests,
because JAX compiles are the cost of this suite."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from aerobull_jax import model  # noqa: E402
from aerobull_jax.params import Params  # noqa: E402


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

    from aerobull_jax.tasks import task1

    s = task1_setup
    d0 = task1.initial_data(built, s["cfg"])
    pp = task1.policy_params(params, cfg=s["cfg"])
    trace, _ = s["fn"](built.mjx_model, params, pp, d0, task1.Task1State.zero())
    return jax.tree.map(np.asarray, trace)
