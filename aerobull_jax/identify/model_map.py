"""The parameters ``identify`` can estimate (``UNKNOWNS``), and the affine map of the compiled
model in them (``ModelMap``) that makes the model differentiable in the parameters."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import axes
from aerobull_jax import model as model_mod
from aerobull_jax.params import Params


#: The parameters ``identify`` can estimate: the rows of ``axes.AXES`` with a scale (the size of
#: error that matters, which also sets ``identifiable``), with their units, nominals, bounds and
#: the step of their model tangents.
UNKNOWNS = axes.identifiable()
Unknown = axes.Axis  # a row of that table
DEFAULT_UNKNOWNS = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "mu", "motor_tau")


def variant_of(theta: dict, params: Params) -> model_mod.Variant:
    """The variant of parameter values ``theta`` (clipped to where a model exists); a negative
    extra_mass is a lighter base."""
    kw = {k: float(np.clip(v, UNKNOWNS[k].lo, UNKNOWNS[k].hi)) for k, v in theta.items()}
    if params.is_ideal:
        kw.pop("motor_tau", None)
    return model_mod.Variant(**kw)


@functools.lru_cache(maxsize=4)
def _nominal(params: Params, wall_contacts: bool) -> model_mod.Built:
    return model_mod.build(params, wall_contacts=wall_contacts)


def _compiled_leaves(params: Params, theta: dict, wall_contacts: bool):
    """The leaves of the model at parameter values ``theta`` (clipped to where a model exists),
    by ``model_fields``' array arithmetic: the same fields as a MuJoCo compile of that variant."""
    from aerobull_jax import model_fields

    values = {k: [float(np.clip(v, UNKNOWNS[k].lo, UNKNOWNS[k].hi))] for k, v in theta.items()}
    if params.is_ideal:
        values.pop("motor_tau", None)
    mx, ax = model_fields.batched_model(_nominal(params, wall_contacts), params, values, 1)
    one = jax.tree.map(lambda a, x: x if a is None else x[0], ax, mx, is_leaf=lambda a: a is None)
    return jax.tree_util.tree_flatten(one)


@dataclasses.dataclass(frozen=True)
class ModelMap:
    """mx(theta) = mx(c) + sum_i (theta_i - c_i) T_i, over the model leaves that vary.

    ``T_i`` is the central difference of MuJoCo-compiled models at ``c +- step_i``:
    exact for fields linear in theta (``body_mass``, ``body_ipos``, ``pair_friction``,
    ``actuator_dynprm``, the subtree masses), first order for the others (the
    inverse weights of the constraint solver, which only contacts use).
    """

    treedef: object
    leaves: tuple  # every leaf of mx(c)
    varying: tuple  # indices of the leaves that vary
    names: tuple

    @staticmethod
    def build(params: Params, names, center: dict, wall_contacts: bool = True) -> tuple["ModelMap", tuple, tuple]:
        """(map, varying leaves at c, their tangents (p, *shape) each)."""
        leaves0, treedef = _compiled_leaves(params, center, wall_contacts)
        tans = []
        for k in names:
            u = UNKNOWNS[k]
            h = u.step
            lo, hi = dict(center), dict(center)
            # one-sided at a bound, where a model on the far side does not exist
            a = max(center[k] - h, u.lo)
            b = min(center[k] + h, u.hi)
            lo[k], hi[k] = a, b
            la, _ = _compiled_leaves(params, lo, wall_contacts)
            lb, _ = _compiled_leaves(params, hi, wall_contacts)
            tans.append([(np.asarray(y, np.float64) - np.asarray(x, np.float64)) / (b - a)
                         if _is_float(x) else None for x, y in zip(la, lb)])
        varying = tuple(i for i, x in enumerate(leaves0) if _is_float(x)
                        and any(np.any(t[i] != 0) for t in tans))
        base = tuple(jp.asarray(leaves0[i]) for i in varying)
        tangents = tuple(jp.asarray(np.stack([t[i] for t in tans]), dtype=jp.asarray(leaves0[i]).dtype)
                         for i in varying)
        return ModelMap(treedef, tuple(leaves0), varying, tuple(names)), base, tangents

    def apply(self, base, tangents, dtheta):
        leaves = list(self.leaves)
        for i, b, t in zip(self.varying, base, tangents):
            leaves[i] = b + jp.tensordot(dtheta.astype(t.dtype), t, axes=1)
        return jax.tree_util.tree_unflatten(self.treedef, leaves)


def _is_float(x) -> bool:
    return hasattr(x, "dtype") and np.issubdtype(np.asarray(x).dtype, np.floating)
