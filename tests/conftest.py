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
