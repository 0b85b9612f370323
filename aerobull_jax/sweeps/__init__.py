"""Monte Carlo and grid studies of any task, vmapped and chunked: one concept per module.

- ``spec``: what a study samples (``SweepSpec``, over ``axes.AXES``)
- ``inputs``: a chunk's inputs for N samples, by array arithmetic
- ``plan``: chunk sizes and devices
- ``resume``: fingerprints and the chunk files on disk
- ``sweep``: the compiled runner (``Sweep``)
- ``derivative``: its forward-mode program (sensitivities, the tuner's gradient)
- ``table``: the table's columns, comparison and files
"""

from aerobull_jax.sweeps.plan import (BYTES_PER_ENV_FACTOR, MAX_PER_ACCELERATOR, MEMORY_SHARE, MIN_PER_CPU_DEVICE,
                                      auto_chunk, auto_devices, device_bytes_limit, per_device_chunk, round_up)
from aerobull_jax.sweeps.resume import StaleChunks, code_hash, finished_chunks, source_files
from aerobull_jax.sweeps.spec import SweepSpec
from aerobull_jax.sweeps.derivative import GAINS, SENS_PARAMS, Directions, sens_columns, shift_model
from aerobull_jax.sweeps.sweep import Sweep, SweepResult, take
from aerobull_jax.sweeps.table import FLAGS, METRICS, assert_same_results, write_table

__all__ = ["finished_chunks", "BYTES_PER_ENV_FACTOR", "MAX_PER_ACCELERATOR", "MEMORY_SHARE", "MIN_PER_CPU_DEVICE", "auto_chunk",
           "auto_devices", "device_bytes_limit", "per_device_chunk", "round_up", "StaleChunks", "code_hash",
           "source_files", "SweepSpec", "SENS_PARAMS", "GAINS", "Directions", "Sweep", "SweepResult", "sens_columns", "shift_model",
           "take", "FLAGS", "METRICS", "assert_same_results", "write_table"]
