"""How a study's samples are cut into chunks and spread over devices.

On a CPU, vmap throughput collapses past about 64 environments (project notes),
so the automatic chunk there is 64 per device; an accelerator takes as many as
half its memory holds. Every chunk is sharded across the local JAX devices.
Results do not depend on the chunk size.
"""

from __future__ import annotations

#: Bytes an accelerator needs per environment of a chunk, as a multiple of one mjx.Data:
#: the scan carries the Data of a tick and its physics steps, XLA keeps temporaries of
#: the solver and collision, and the model fields a sweep varies are per sample.
BYTES_PER_ENV_FACTOR = 24
#: Largest share of an accelerator's memory a chunk may plan to use.
MEMORY_SHARE = 0.5
#: Samples per accelerator chunk at most (beyond it nothing is gained: the GPU is full).
MAX_PER_ACCELERATOR = 262144


#: numbers per trace sample of each trace field wider than one ("nq", "nu": the model's widths,
#: "phases": sim.N_PHASES); every other field is one number (``trace_bytes``)
TRACE_WIDTHS = {"qpos": "nq", "act_force": "nu", "ctrl": "nu", "thrust": 8, "q_arm": 2, "tau_arm": 2, "f_t": 2,
                "p": 3, "rpy": 3, "v": 3, "f_tip_w": 3, "f_ee_w": 3, "meas_p": 3, "meas_rpy": 3, "meas_v": 3,
                "meas_omega": 3, "slide": "phases", "travel": "phases", "slide_scored": "phases"}
#: chunks whose outputs are alive at once: ``Sweep.run`` starts the next before it reads the last
CHUNKS_IN_FLIGHT = 2


def trace_bytes(fields, n_trace: int, nq: int, nu: int, n_phases: int) -> int:
    """Bytes of one sample's trace output (float32 or int32 numbers, ``TRACE_WIDTHS``), times the
    chunks in flight: what a chunk's outputs hold per environment besides its Data."""
    named = {"nq": nq, "nu": nu, "phases": n_phases}
    width = sum(named.get(TRACE_WIDTHS.get(f, 1), TRACE_WIDTHS.get(f, 1)) for f in fields)
    return CHUNKS_IN_FLIGHT * 4 * n_trace * width


def per_device_chunk(platform: str, bytes_per_env: int | None = None, bytes_limit: int | None = None) -> int:
    """Samples per device in one chunk.

    CPU: 64, where vmap throughput falls off. An accelerator: as many as
    ``MEMORY_SHARE`` of its memory holds at ``bytes_per_env`` each (a multiple of
    1024, at most ``MAX_PER_ACCELERATOR``), or 65536 if either is unknown.
    """
    if platform == "cpu":
        return 64
    if not bytes_per_env or not bytes_limit:
        return 65536
    fit = int(MEMORY_SHARE * bytes_limit // bytes_per_env)
    return int(min(MAX_PER_ACCELERATOR, max(1024, fit // 1024 * 1024)))


def auto_chunk(n: int, n_devices: int, platform: str, bytes_per_env: int | None = None,
               bytes_limit: int | None = None) -> int:
    """Samples per chunk over ``n_devices`` devices (``per_device_chunk`` each), no more than n needs."""
    per = per_device_chunk(platform, bytes_per_env, bytes_limit)
    return max(n_devices, min(per * n_devices, round_up(n, n_devices)))


def device_bytes_limit(device) -> int | None:
    """Bytes the allocator of ``device`` may use, or None (CPU, or no statistics)."""
    try:
        stats = device.memory_stats() or {}
    except Exception:  # noqa: BLE001 - CPU devices and some plugins have none
        return None
    return stats.get("bytes_limit")


def round_up(x, k):
    return -(-x // k) * k


#: Fewest samples per CPU device worth sharding for. MJX's solver is a vmapped
#: while_loop: with the batch sharded, every solver iteration waits for every
#: device, and below about 32 samples a device that wait costs more than the
#: second core gives (2-core CPU: B = 16 on 2 devices ran at 57% of 1 device).
MIN_PER_CPU_DEVICE = 32


def auto_devices(n: int, devices: list) -> list:
    """The local devices a sweep of ``n`` samples shards over: all of them on a GPU; on a
    CPU only as many as get ``MIN_PER_CPU_DEVICE`` samples each (at least one)."""
    if devices[0].platform != "cpu":
        return devices
    return devices[:max(1, min(len(devices), n // MIN_PER_CPU_DEVICE))]


