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



#: XLA's CPU fusion emitters off: the CPU backend emits its fused loops with its elemental
#: emitter instead. On the 2-core machine our programs then compile in about 0.7 to 0.8 of
#: the time and run as fast, and the values move by float32 round-off only
#: (experiments/results/cpu_compile_flags.md). It changes nothing that runs on a GPU.
FAST_COMPILE_FLAG = "--xla_cpu_use_fusion_emitters=false"
#: the jaxlib releases (major, minor) whose XLA was checked to know the flag: XLA aborts the
#: whole process on a flag it does not know, so elsewhere it is left out (a slower compile)
FAST_COMPILE_JAXLIB = ((0, 10),)
#: the flag as its own word of XLA_FLAGS (not a longer flag's name, nor inside another's value)
_EMITTERS = re.compile(r"(?:^|\s)--xla_cpu_use_fusion_emitters(?:=(\S*))?(?=\s|$)")


def _jaxlib_release() -> tuple | None:
    from importlib import metadata

    try:
        return tuple(int(x) for x in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return None


def _backend_started() -> bool:
    """Whether JAX has made a backend in this process: XLA then read XLA_FLAGS already."""
    import sys

    xb = getattr(sys.modules.get("jax._src.xla_bridge"), "_backends", None)
    return bool(xb)


def fast_cpu_compile() -> bool:
    """Turn XLA's CPU fusion emitters off (``FAST_COMPILE_FLAG``), for a faster compile.

    It sets ``XLA_FLAGS``, so it works only before JAX creates its backend; after that it
    changes nothing (and says False), so that ``XLA_FLAGS``, which a sweep's fingerprint records,
    does not claim a setting XLA never read. A setting of ``xla_cpu_use_fusion_emitters``
    already in ``XLA_FLAGS`` is the user's and is kept (the last one counts, as in XLA; set it to
    true for XLA's default). Only on a jaxlib of FAST_COMPILE_JAXLIB. Returns whether this
    process's XLA runs with the emitters off.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    own = _EMITTERS.findall(flags)
    if own:
        return (own[-1] or "true").lower() in ("false", "0")
    if _jaxlib_release() not in FAST_COMPILE_JAXLIB or _backend_started():
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {FAST_COMPILE_FLAG}".strip()
    return True


#: Set to 1 to turn the persistent compilation cache off (as ``aerobull --no-compile-cache`` does).
NO_CACHE_ENV = "AEROBULL_NO_COMPILE_CACHE"


def compile_cache_dir(environ=None) -> str:
    """The folder of JAX's persistent compilation cache for the CLI: ``JAX_COMPILATION_CACHE_DIR``
    if set, else ``$XDG_CACHE_HOME/aerobull-jax/jax`` (``~/.cache/aerobull-jax/jax``)."""
    environ = os.environ if environ is None else environ
    if environ.get("JAX_COMPILATION_CACHE_DIR"):
        return environ["JAX_COMPILATION_CACHE_DIR"]
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "aerobull-jax", "jax")


def use_compile_cache(enabled: bool = True) -> str | None:
    """Turn on JAX's persistent compilation cache, so that a second run of a command loads its
    compiled programs instead of compiling them again (tens of seconds each on a CPU).

    Call it before JAX is imported: it sets JAX's environment variables. JAX keys each
    entry by the program's own text (its HLO, hence every constant and shape in it), the
    compile options, the backend and JAX's version, so a changed program is compiled
    afresh, never served from the cache (tests/test_compile_cache.py). Off when
    ``enabled`` is False or ``AEROBULL_NO_COMPILE_CACHE=1``. Returns the folder, or None
    when off. A folder that cannot be made leaves the cache off, with no error: the
    cache only saves time.
    """
    if not enabled or os.environ.get(NO_CACHE_ENV, "") not in ("", "0"):
        os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
        return None
    path = compile_cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    os.environ["JAX_COMPILATION_CACHE_DIR"] = path
    # programs that compile in under a second are cheaper to compile than to load
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    return path


#: The values of ``MUJOCO_GL`` that MuJoCo accepts on Linux (``mujoco/rendering/classic/gl_context.py``);
#: another value stops ``import mujoco``
GL_BACKENDS = ("egl", "glfw", "osmesa", "glx", "", "enable", "enabled", "on", "true", "1", "disable", "disabled",
               "off", "false", "0")


def check_gl():
    """``MUJOCO_GL`` set to what ``import mujoco`` refuses, as one ``ValueError`` line (call it
    before anything imports mujoco)."""
    gl = os.environ.get("MUJOCO_GL")
    if gl is not None and gl.lower().strip() not in GL_BACKENDS:
        raise ValueError(f"MUJOCO_GL={gl!r} is not one of MuJoCo's rendering backends (egl, glfw, osmesa, glx, or "
                         f"disable): unset it or pick one")


def check_platforms():
    """``JAX_PLATFORMS`` naming a platform this machine lacks, as one ``ValueError`` line. It
    starts JAX's backend: call it after ``use_compile_cache`` and ``expose_cpu_cores``."""
    plats = os.environ.get("JAX_PLATFORMS", "")
    if plats:
        import jax

        try:
            jax.devices()
        except Exception as e:  # noqa: BLE001 - JAX raises RuntimeError, or AssertionError for some platforms
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ValueError(f"JAX_PLATFORMS={plats!r}: JAX cannot start it on this machine ({first[:160]}); "
                             f"unset it or name a platform this machine has (cpu)") from None
