"""The benchmark's peer (experiments/c_reference.py) commands what the JAX policy commands,
so the speed comparison compares the same closed loop."""

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments"))

import c_reference  # noqa: E402


def test_numpy_port_equals_the_jax_policy():
    assert c_reference.check_against_jax(n=40) < 1e-5  # float32 JAX against float64 NumPy
