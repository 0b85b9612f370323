"""The simulation's float32 products are traced at full precision (``aerobull_jax.precision``): on a
Hopper GPU XLA's default is TF32, under which the contact solver went non-finite at impratio 100 in
75 of 512 flights. A CPU run cannot show that failure, so the check is on the program itself: every
``dot_general`` in a rollout's jaxpr, the solver's included, carries ``Precision.HIGHEST``."""

import jax
import jax.numpy as jp
from jax.extend import core as jcore


def _dots(jaxpr, out):
    """The precision of every dot_general in ``jaxpr`` and its sub-jaxprs (scan, while, cond, jit)."""
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "dot_general":
            out.append(eqn.params["precision"])
        for v in eqn.params.values():
            for sub in (v if isinstance(v, (tuple, list)) else (v,)):
                if isinstance(sub, jcore.ClosedJaxpr):
                    _dots(sub.jaxpr, out)
                elif isinstance(sub, jcore.Jaxpr):
                    _dots(sub, out)
    return out


def test_every_product_of_a_rollout_is_traced_at_full_precision(params, built):
    from aerobull_jax import sim
    from aerobull_jax.tasks import task1

    cfg = task1.Task1Config()
    policy = task1.make_policy(built.idx, built.mj_model.nu)
    fn = sim.make_rollout(built, policy, 1, 1)
    # traced inside a context of JAX's default precision: the rollout's own context must win over it
    with jax.default_matmul_precision("default"):
        jaxpr = jax.make_jaxpr(fn)(built.mjx_model, params, task1.policy_params(params, cfg=cfg),
                                   task1.initial_data(built, cfg), task1.Task1State.zero(), sim.Env.quiet())
        plain = _dots(jax.make_jaxpr(lambda a: a @ a)(jp.eye(3)).jaxpr, [])
    precs = _dots(jaxpr.jaxpr, [])
    assert len(precs) > 10  # the solver's and the kinematics' products, not an empty walk
    highest = (jax.lax.Precision.HIGHEST, jax.lax.Precision.HIGHEST)
    assert all(p == highest for p in precs), {str(p) for p in precs}
    # the walk tells the two apart: a product traced outside the rollout keeps the context's precision
    assert plain and all(p != highest for p in plain)


def test_a_command_sets_full_products_for_its_process_and_keeps_its_compile_cache(tmp_path):
    # the CLI sets the precision process-wide on a GPU (precision.for_process; on a CPU products are
    # full either way) only after it has set the compile cache's variables: importing JAX before
    # them turned the cache off for every command
    import os
    import subprocess
    import sys

    code = ("import sys\nfrom aerobull_jax.cli import main\n"
            "rc = main(['statics', '--out', sys.argv[1]])\nimport jax\n"
            "print(rc, jax.config.jax_compilation_cache_dir, jax.config.jax_default_matmul_precision, "
            "jax.default_backend())")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "MPLBACKEND": "Agg"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env.pop("AEROBULL_NO_COMPILE_CACHE", None)
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out")], env=env, capture_output=True,
                         text=True, timeout=300)
    rc, cache, prec, backend = out.stdout.strip().splitlines()[-1].split()
    assert rc == "0" and cache == str(tmp_path / "cache" / "aerobull-jax" / "jax"), out.stderr[-500:]
    assert prec == ("None" if backend == "cpu" else "highest")
