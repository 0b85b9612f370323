"""JAX device setup for batch runs on a CPU.

XLA runs one computation per device at a time, and a vmapped MJX chunk keeps
about one core busy. Exposing each core as its own JAX CPU device lets a
sweep shard its chunk across them (``sweeps.Sweep`` uses every local device):
on the 2-core CI machine that is 31% more env-steps/s than one device.
"""

from __future__ import annotations

import os
import re

_FLAG = "--xla_force_host_platform_device_count"


def cpu_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def expose_cpu_cores(n: int | None = None) -> int:
    """Make JAX's CPU platform show ``n`` devices (default: one per core).

    It sets ``XLA_FLAGS``, so it works only before JAX creates its CPU backend
    (the first computation or ``jax.devices()`` call); a count already in
    ``XLA_FLAGS`` is left alone. On a GPU machine it changes nothing that a
    sweep uses: ``jax.devices()`` lists the GPUs. Returns the count in effect.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    m = re.search(_FLAG + r"=(\d+)", flags)
    if m:
        return int(m.group(1))
    n = cpu_cores() if n is None else int(n)
    if n < 1:
        raise ValueError(f"the number of CPU devices must be >= 1, got {n}")
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}={n}".strip()
    return n
