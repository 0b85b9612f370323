"""The precision of the simulation's float32 matrix products, on every platform.

XLA's default for a float32 dot on an NVIDIA GPU since Ampere is TF32: its inputs keep a 10-bit
mantissa. MJX's constraint solver forms and factors its Newton Hessian with such products, and on
a stiff friction row (impratio 30 or 100) that Hessian does not survive TF32: flights go
non-finite, and the GPU runs slower. experiments/precision_check.py flies the same
draw at both precisions side by side on one device (experiments/results/precision_check_*.md);
experiments/results/energy_mc_impratio_tf32.md is the run that found it.
A CPU computes float32 dots in full float32 either way, so this changes nothing there.

The precision is set while a simulation is traced (``full``: ``jax.default_matmul_precision`` as
a context), not in JAX's global configuration, so a user's other JAX code keeps its own. The
``aerobull`` command, which owns its process, also sets it process-wide on a GPU (``for_process``),
so that what a command computes outside a rollout (the posture's BFGS, the C oracle's controller,
the identification's fit) has full products too. A product that names its own precision keeps it
(MJX's convex-convex collision names ``HIGH``; this model's pairs do not reach it).
"""

from __future__ import annotations

import functools

import jax

#: the matmul precision of every traced simulation step: float32 products in float32
MATMUL = "highest"


def for_process() -> None:
    """Every float32 product this process traces, at ``MATMUL`` (JAX's global setting: for the CLI)."""
    jax.config.update("jax_default_matmul_precision", MATMUL)


def full(fn):
    """``fn``, traced with float32 matrix products at full precision (``MATMUL``)."""
    @functools.wraps(fn)
    def traced(*args, **kwargs):
        with jax.default_matmul_precision(MATMUL):
            return fn(*args, **kwargs)
    return traced
