"""Identify the vehicle's physical parameters from a recorded trace, with honest uncertainty.

The model: the recorded manoeuvre is **re-run in closed loop** on MJX (the same
controller, the same set-points, the same start), for candidate parameters, and
compared with what the vehicle logged: its sensors' readings and its thrust
commands. Why not an open-loop replay of the recorded controls: a hovering
multirotor is unstable open loop, so a replay drifts away within a fraction of
a second, and only short windows restarted from noisy measured states can be
fitted (that is what ``mujoco.sysid`` does; ``experiments/identify_peer.py``
compares). In closed loop the controller keeps the simulated vehicle beside the
measured one for the whole trace, and the parameters show where they act on a
real flight: in the thrusts that hold the vehicle level (CoM offsets), in the
mean thrust (mass), and in how both change as the plate moves (plate mass).

A probe trace is also cut into **open-loop windows of its roll axis** (``windows``): the
logged tick-mean controls replayed for 1.2 s from the logged state, as ``mujoco.sysid``
does, where no controller is modelled and a CoM offset shows as a torque. The closed
loop cannot reproduce what the flight's controller did in answer to its own sensor
noise, and on com_offset_y, which only the roll balance shows, that had left it 3 times
less precise than the peer's windows and its interval too narrow (85% coverage).

The fit: Levenberg-Marquardt (``optimistix``) on the weighted residuals, in
scaled parameters, with the Jacobian from forward-mode differentiation of the
whole closed loop (one ``jax.jacfwd`` per step: one tangent per parameter). The
model's dependence on the parameters is made differentiable by an affine map
of the compiled model (``ModelMap``): MuJoCo compiles the variants, so derived
constants stay right, and the map is exact for the fields that are linear in
the parameters (masses, CoM positions, friction, the rotors' time constant). It
is re-centred on the estimate for a second pass (Gauss-Newton, with the windows),
which also re-weights each closed-loop channel by its residual's RMS.

The uncertainty: residuals of a closed loop driven by sensor noise are
correlated in time, so the plain Gauss-Newton (Laplace) covariance
``s^2 (J^T J)^-1`` is too confident. The covariance given is the sandwich
``H^-1 M H^-1`` with ``H = J^T J`` and ``M`` the Newey-West (Bartlett) estimate of
the score's long-run covariance, its bandwidth read from the score's
autocorrelation. Both are reported. A parameter is **identifiable** when the
trace moves it at all (its Jacobian column is not numerically zero) and its 95%
interval is narrower than its ``scale`` (``UNKNOWNS``); otherwise it gets no
estimate, and the report says why. The scaled Jacobian's singular values and
its weakest directions are reported too.
"""

# One module per concept; every name the old ``identify`` module had is here.
from aerobull_jax.identify.model_map import (DEFAULT_UNKNOWNS, UNKNOWNS, ModelMap, Unknown, _compiled_leaves,
                                             _is_float, variant_of)
from aerobull_jax.identify.replay import (REPLAYS, Replay, Replayable, _replay_probe, _replay_task1,
                                          config_record, params_of)
from aerobull_jax.identify.trace_io import CHANNEL_NAMES, CHANNELS, load_trace, measured, save_trace, simulated
from aerobull_jax.identify.stats import Z95, hac_bandwidth, sandwich
from aerobull_jax.identify.fit import ATOL, MAX_STEPS, RTOL, SOLVERS, TOLS, Fitter
from aerobull_jax.identify.windows import WINDOW_TICKS, Windows
from aerobull_jax.identify.identifier import Identification, Identifier, check_names

__all__ = [
    "DEFAULT_UNKNOWNS",
    "UNKNOWNS",
    "ModelMap",
    "Unknown",
    "_compiled_leaves",
    "_is_float",
    "variant_of",
    "REPLAYS",
    "Replay",
    "Replayable",
    "_replay_probe",
    "_replay_task1",
    "config_record",
    "params_of",
    "CHANNEL_NAMES",
    "CHANNELS",
    "load_trace",
    "measured",
    "save_trace",
    "simulated",
    "Z95",
    "hac_bandwidth",
    "sandwich",
    "ATOL",
    "MAX_STEPS",
    "RTOL",
    "SOLVERS",
    "TOLS",
    "WINDOW_TICKS",
    "Windows",
    "Fitter",
    "Identification",
    "Identifier",
    "check_names",
]
