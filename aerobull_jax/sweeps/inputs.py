"""A chunk's inputs for N samples, by array arithmetic: the batched model (``model_fields``),
the policy parameters and the environments (``axes.apply``), and the start states.

Nothing here loops over samples in Python: the model fields come from
``model_fields.batched_model`` (exact, N at once), every other quantity of
``axes.AXES`` is set on a broadcast nominal by its row's ``apply``, and each
sample's PRNG key is folded from the study's seed and the sample's index, so its
noise and gusts do not depend on the chunking.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import axes, model_fields, sim
from aerobull_jax.tasks.base import PolicyParams


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Batch:
    """What the policy and the environment of N samples are, each leaf with a leading axis of N.

    Attributes:
      pp: the task's ``PolicyParams`` (gains, configuration, arm model).
      env: the ``sim.Env`` of each sample (sensing, air, PRNG key).
    """

    pp: PolicyParams
    env: sim.Env


def broadcast(tree, n: int):
    """Every leaf of ``tree`` repeated along a new leading axis of ``n``."""
    return jax.tree.map(lambda x: jp.broadcast_to(jp.asarray(x), (n,) + jp.shape(x)), tree)


def keys(seed: int, idx) -> jax.Array:
    """(n, 2) PRNG keys: sample i's is ``fold_in(PRNGKey(seed), i)``, whatever chunk it is in."""
    return jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(
        jp.asarray(np.asarray(idx), dtype=jp.uint32))


def batch(pp: PolicyParams, values: dict, seed: int, idx, fold: bool = True) -> Batch:
    """The ``Batch`` of samples ``idx``: ``pp`` and a default ``sim.Env`` broadcast over them, each
    non-model quantity of ``values`` (name -> (n,) host array) applied, and each sample's key
    (``fold=False``: every sample reads ``Env.make(seed)``'s key, common random numbers)."""
    n = len(idx)
    env = broadcast(sim.Env.make(seed), n)
    if fold:
        env = dataclasses.replace(env, key=keys(seed, idx))
    return axes.apply(Batch(pp=broadcast(pp, n), env=env), values)


def model_values(values: dict, ideal: bool) -> dict:
    """The model quantities of ``values``: the rows of ``axes.AXES`` that act on the model. The
    ideal vehicle's rotors have no lag, so its motor_tau stays its own (0)."""
    out = {k: v for k, v in values.items() if axes.AXES[k].where == axes.MODEL}
    if ideal:
        out.pop("motor_tau", None)
    return out


def start_qpos(qpos0: np.ndarray, qpos_root: int, p0: np.ndarray) -> np.ndarray:
    """(n, nq) start configurations: ``qpos0`` with the root at each sample's ``p0`` (n, 3)."""
    qpos = np.repeat(np.asarray(qpos0, dtype=np.float64)[None], len(p0), axis=0)
    qpos[:, qpos_root:qpos_root + 3] = p0
    return qpos


def model(built, params, values: dict, n: int, ideal: bool):
    """(batched mjx.Model, its vmap in_axes) of ``values``' model quantities (``model_fields``)."""
    return model_fields.batched_model(built, params, model_values(values, ideal), n)
