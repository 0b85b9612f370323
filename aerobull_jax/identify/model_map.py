"""The parameters ``identify`` can estimate (``UNKNOWNS``), and the affine map of the compiled
model in them (``ModelMap``) that makes the model differentiable in the parameters."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax._mjx import mjx
from aerobull_jax.params import Params


@dataclasses.dataclass(frozen=True)
class Unknown:
    """A parameter ``identify`` can estimate: its unit, its scale (the size of error that
    matters, which also sets ``identifiable``), its bounds and the compile step of its
    model tangent."""

    unit: str
    nominal: float
    scale: float
    lo: float
    hi: float
    step: float
    doc: str


#: The parameters ``identify`` can estimate (``model.Variant``'s fields of the same name).
UNKNOWNS = {
    "com_offset_x": Unknown("m", 0.0, 0.01, -0.05, 0.05, 1e-3, "base CoM error along x_B"),
    "com_offset_y": Unknown("m", 0.0, 0.01, -0.05, 0.05, 1e-3, "base CoM error along y_B"),
    "plate_mass_error": Unknown("kg", 0.0, 0.1, -0.5, 0.5, 1e-2, "plate heavier (+) or lighter (-) than m_S"),
    "extra_mass": Unknown("kg", 0.0, 0.1, -0.5, 1.0, 1e-2, "unmodelled payload at the base CoM (< 0: lighter)"),
    "mu": Unknown("-", 0.5, 0.2, 1e-3, 2.0, 1e-2, "tip/wall friction"),
    "motor_tau": Unknown("s", Params().motor_tau, 0.01, 0.005, 0.2, 1e-3, "the rotors' thrust time constant"),
}
DEFAULT_UNKNOWNS = ("com_offset_x", "com_offset_y", "plate_mass_error", "extra_mass", "mu", "motor_tau")


def variant_of(theta: dict, params: Params) -> model_mod.Variant:
    """The compiled variant of parameter values ``theta`` (clipped to where a model exists)."""
    kw = {}
    for k, v in theta.items():
        u = UNKNOWNS[k]
        kw[k] = float(np.clip(v, u.lo, u.hi))
    extra = kw.pop("extra_mass", 0.0)
    if params.is_ideal:
        kw.pop("motor_tau", None)
    # a lighter base (extra_mass < 0) is a base CoM mass error; Variant keeps payloads >= 0
    return model_mod.Variant(**kw, extra_mass=max(extra, 0.0)), min(extra, 0.0)


def _compiled_leaves(params: Params, theta: dict, wall_contacts: bool):
    v, lighter = variant_of(theta, params)
    spec = model_mod.build_spec(params, v, wall_contacts=wall_contacts)
    if lighter:
        base = spec.body("base")
        base.mass = base.mass + lighter
    return jax.tree_util.tree_flatten(mjx.put_model(spec.compile()))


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
