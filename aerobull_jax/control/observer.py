"""A momentum observer of the external force on the vehicle: contact sensing without a load cell.

The seed's vehicle has no force sensor ("external force estimation ... is not
applied"), so its contact gate must come from what it knows: its measured
velocity, its own thrust commands and its mass. With p = m v the vehicle's
momentum (world frame), F the rotors' force and W = -m g e_z its weight,

    r(t) = K_o ( p(t) - p(0) - int_0^t (F + W + r) ds )

obeys dr/dt = K_o (F_ext - r): a first-order estimate of the external force
F_ext with bandwidth K_o (De Luca's generalized-momentum observer). The wall's
normal force is then ``max(-r_x, 0)`` (the wall pushes along -x).

The thrusts F are the commanded ones through the rotors' lag as the controller
models it (Params.motor_tau, exact first-order step); the back rotors' direction
comes from the tilt encoder. The plate's own momentum (at most 0.9 kg at
0.04 m/s) is left out: it changes by about 0.04 N s when the plate starts or
stops, a blip far under the 2 N gate. A wrong mass (an unmodelled payload) biases
the vertical estimate, not the wall's normal.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jp
import numpy as np

from aerobull_jax.control.types import Measurement
from aerobull_jax.params import G, Params

#: Rotor numbers 1..8 that tilt (the back group), as a mask over the thrust vector.
# NumPy, not JAX: a module-level JAX array would run (and compile) an op at import
_BACK = np.array([False, False, True, True, True, False, False, True])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ObserverGains:
    K_o: jax.Array = dataclasses.field(default_factory=lambda: jp.array(5.0))  # 1/s, bandwidth


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ObserverState:
    integral: jax.Array  # (3,) N s, p(0) + int (F + W + r)
    r: jax.Array  # (3,) N, the external-force estimate (world)
    thrust: jax.Array  # (8,) N, the modelled rotor thrusts
    started: jax.Array  # bool, the integral holds p(0)

    @staticmethod
    def zero():
        return ObserverState(integral=jp.zeros(3), r=jp.zeros(3), thrust=jp.zeros(8),
                             started=jp.zeros((), bool))


def rotor_force(thrust, alpha, R):
    """N, world force of the rotors: front ones along z_B, back ones tilted by alpha about y_B."""
    back = jp.sum(jp.where(_BACK, thrust, 0.0))
    front = jp.sum(jp.where(_BACK, 0.0, thrust))
    return R @ jp.array([back * jp.sin(alpha), 0.0, front + back * jp.cos(alpha)])


def observe(gains: ObserverGains, p: Params, meas: Measurement, thrust_cmd, st: ObserverState):
    """One control tick of the observer, after the last tick's command ``thrust_cmd`` (8,) N.

    Returns (the wall's normal force estimate in N, the new state).
    """
    dt = p.control_dt
    mom = p.m * meas.v
    # the rotors' thrust over the last tick, through the modelled first-order lag
    a = jp.where(p.motor_tau > 0, jp.exp(-dt / jp.maximum(p.motor_tau, 1e-9)), 0.0)
    thrust = thrust_cmd + a * (st.thrust - thrust_cmd)
    force = rotor_force(0.5 * (st.thrust + thrust), meas.alpha, meas.R)
    weight = jp.array([0.0, 0.0, -p.m * G])
    integral = jp.where(st.started, st.integral + (force + weight + st.r) * dt, mom)
    r = jp.where(st.started, gains.K_o * (mom - integral), 0.0)
    new = ObserverState(integral=integral, r=r, thrust=thrust, started=jp.ones((), bool))
    return jp.maximum(-r[0], 0.0), new
