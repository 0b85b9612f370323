"""The CLI's compile set-up. Its persistent compilation cache: a second run loads its programs, and a changed
program is compiled afresh, never served from the cache. Its XLA flags: set before JAX starts."""

import json
import os
import subprocess
import sys

from aerobull_jax import devices

# One fresh process with its own empty cache folder, so that nothing of this suite's own cache
# (tests/conftest.py) takes part: it compiles a program, loads it back from the cache after
# the in-memory caches are cleared, then compiles a program that differs in one constant.
_SCRIPT = r"""
import json, sys
from aerobull_jax import devices
path = devices.use_compile_cache()
import os
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"  # this program compiles fast
import jax, jax.numpy as jp, numpy as np
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
events = []
jax.monitoring.register_event_listener(lambda name, **kw: events.append(name))

def program(c):
    return jax.jit(lambda x: jp.sin(x) * c + x ** 2)

def run(c):
    before = len(events)
    y = float(program(c)(np.float32(0.5)))
    new = events[before:]
    return y, sum("cache_hits" in e for e in new), sum("cache_misses" in e for e in new)

out = {"dir": path, "first": run(2.0)}
jax.clear_caches()
out["again"] = run(2.0)
jax.clear_caches()
out["changed"] = run(3.0)
out["files"] = len(os.listdir(path))
print(json.dumps(out))
"""


def _run(tmp_path, **env):
    e = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "AEROBULL_NO_COMPILE_CACHE")}
    e.update(XDG_CACHE_HOME=str(tmp_path), JAX_PLATFORMS="cpu", **env)
    r = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env=e, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_a_second_run_loads_the_program_and_a_changed_one_is_compiled_afresh(tmp_path):
    import math

    out = _run(tmp_path)
    assert out["dir"] == os.path.join(str(tmp_path), "aerobull-jax", "jax")
    y1, hits1, misses1 = out["first"]
    y2, hits2, misses2 = out["again"]
    y3, hits3, misses3 = out["changed"]
    assert (hits1, misses1) == (0, 1)  # an empty cache: compiled
    assert (hits2, misses2) == (1, 0) and y2 == y1  # the same program: loaded
    assert (hits3, misses3) == (0, 1)  # one constant changed: compiled, not served
    assert math.isclose(y3, math.sin(0.5) * 3.0 + 0.25, rel_tol=1e-6)
    assert out["files"] >= 2  # both programs are kept


def test_the_cache_can_be_turned_off(tmp_path):
    out = _run(tmp_path, AEROBULL_NO_COMPILE_CACHE="1")
    assert out["dir"] is None
    assert out["again"][1] == 0  # no hit: nothing was stored


def test_the_cli_turns_the_cache_on_before_its_command_runs_and_off_on_request(tmp_path):
    # a refused input (T2 > G0) stops the command right after the cache is set up: no compile
    # and it sets its XLA flags (one CPU device per core, the fusion emitters off) before JAX starts
    # (and whether JAX had started its backend when the flags were set: XLA reads them then)
    code = ("import os, sys; from aerobull_jax import cli, devices; orig = devices.fast_cpu_compile; "
            "devices.fast_cpu_compile = lambda: (print('started' if devices._backend_started() else 'fresh'), "
            "orig())[1]; rc = cli.main(sys.argv[1:]); "
            "print(os.environ.get('JAX_COMPILATION_CACHE_DIR')); print(rc); print(os.environ['XLA_FLAGS'])")
    e = {k: v for k, v in os.environ.items()
         if k not in ("JAX_COMPILATION_CACHE_DIR", "AEROBULL_NO_COMPILE_CACHE", "XLA_FLAGS")}
    e.update(XDG_CACHE_HOME=str(tmp_path))
    bad = ["statics", "--G0", "10", "--T2", "20", "--out", str(tmp_path / "s")]
    on = subprocess.run([sys.executable, "-c", code, *bad], capture_output=True, text=True, env=e, timeout=120)
    lines = on.stdout.splitlines()
    assert lines[:3] == ["fresh", os.path.join(str(tmp_path), "aerobull-jax", "jax"), "2"], on.stderr
    flags = lines[3].split()
    assert f"--xla_force_host_platform_device_count={devices.cpu_cores()}" in flags
    assert (devices.FAST_COMPILE_FLAG in flags) == (devices._jaxlib_release() in devices.FAST_COMPILE_JAXLIB)
    off = subprocess.run([sys.executable, "-c", code, "--no-compile-cache", *bad], capture_output=True, text=True,
                         env=e, timeout=120)
    assert off.stdout.splitlines()[:3] == ["fresh", "None", "2"], off.stderr


def test_the_fusion_emitters_go_off_once_only_on_a_checked_jaxlib_and_a_users_setting_stays(monkeypatch):
    count = "--xla_force_host_platform_device_count=2"
    monkeypatch.setattr(devices, "_jaxlib_release", lambda: devices.FAST_COMPILE_JAXLIB[0])
    monkeypatch.setattr(devices, "_backend_started", lambda: False)  # as in a fresh process
    monkeypatch.setenv("XLA_FLAGS", count)
    assert devices.fast_cpu_compile() and devices.fast_cpu_compile()  # twice: one flag
    assert os.environ["XLA_FLAGS"] == f"{count} {devices.FAST_COMPILE_FLAG}"
    # the user's own setting stays (the last one counts, as in XLA)
    for own, off in (("--xla_cpu_use_fusion_emitters=true", False), ("--xla_cpu_use_fusion_emitters", False),
                     ("--xla_cpu_use_fusion_emitters=False", True),
                     ("--xla_cpu_use_fusion_emitters=false --xla_cpu_use_fusion_emitters=true", False)):
        monkeypatch.setenv("XLA_FLAGS", own)
        assert devices.fast_cpu_compile() is off and os.environ["XLA_FLAGS"] == own, own
    # a longer flag's name, or the words inside another flag's value, are not that setting
    for other in ("--xla_cpu_use_fusion_emitters_x=1", "--xla_dump_to=/tmp/--xla_cpu_use_fusion_emitters=false"):
        monkeypatch.setenv("XLA_FLAGS", other)
        assert devices.fast_cpu_compile() and os.environ["XLA_FLAGS"] == f"{other} {devices.FAST_COMPILE_FLAG}"
    # a jaxlib whose XLA was not checked: XLA would abort on a flag it does not know
    for release in ((0, 99), None):
        monkeypatch.setattr(devices, "_jaxlib_release", lambda: release)
        monkeypatch.setenv("XLA_FLAGS", count)
        assert devices.fast_cpu_compile() is False and os.environ["XLA_FLAGS"] == count


def test_after_jax_started_the_flags_are_left_as_they_are(monkeypatch):
    import jax

    jax.devices()  # this process's backend is up: XLA has read XLA_FLAGS
    assert devices._backend_started()
    monkeypatch.setattr(devices, "_jaxlib_release", lambda: devices.FAST_COMPILE_JAXLIB[0])
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    assert devices.fast_cpu_compile() is False
    assert os.environ["XLA_FLAGS"] == "--xla_force_host_platform_device_count=2"
