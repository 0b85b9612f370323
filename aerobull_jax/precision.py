"""The precision of the simulation's float32 matrix products, on every platform.

XLA's default for a float32 dot on an NVIDIA GPU since Ampere is TF32: its inputs keep a 10-bit
mantissa. Measured on an H100 (jax 0.11.2), a 64 x 64 product then has a largest relative error
of 1.9e-4, against 2.3e-7 at ``"highest"``. MJX's constraint solver forms and factors its Newton
Hessian with such products. On a stiff friction row (impratio 30 or 100) that Hessian does not
survive TF32: in experiments/energy_mc_impratio.py's 512-sample draw, 75 of the flights with the
plate at home failed at impratio 100, and 7 at 30; with full float32 products none failed. The
GPU had also run 4 times slower at impratio 100 (0.29 M env-steps/s, against 1.14 M at 10); with
full products it ran at 1.11 M.
A CPU computes float32 dots in full float32 either way, so this changes nothing there.

The precision is set while a program is traced (``jax.default_matmul_precision`` as a context),
not in JAX's global configuration: a user's other JAX code keeps its own.
"""

from __future__ import annotations

import functools

import jax

#: the matmul precision of every traced simulation step: float32 products in float32
MATMUL = "highest"


def full(fn):
    """``fn``, traced with float32 matrix products at full precision (``MATMUL``)."""
    @functools.wraps(fn)
    def traced(*args, **kwargs):
        with jax.default_matmul_precision(MATMUL):
            return fn(*args, **kwargs)
    return traced
