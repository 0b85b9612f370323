"""aerobull-jax: a differentiable simulator of the AEROBULL aerial manipulator.

JAX and MuJoCo MJX. The modules, one concept each:

- ``params``: physical parameters (a frozen pytree dataclass), each value's source
- ``model``: the MJCF and its variants (friction, mass asymmetry, arm beams)
- ``statics``: the seed's static wrench analysis, eqs. (1)-(4) and (6)-(7)
- ``control``: impedance, attitude, allocation, eq. (5), the arm's controller
- ``sim``: the closed-loop rollout (one ``lax.scan``), health flags, the C oracle
- ``implicit``: the implicitly differentiated contact solver
- ``tasks``: the seed's Task 1 and Task 2, and the eqs. (6)-(7) study
- ``sweeps``, ``objective``, ``tuning``: batch studies, the tuning objective, gradient tuning
- ``jobs``: each ``aerobull`` command as one library call; ``cli``: the command line

``aerobull_jax.reproduce(out)`` is the main job (``jobs.reproduce.reproduce``). The
package imports nothing heavy until it is used, so ``aerobull --help`` stays fast.
"""

__version__ = "0.5.0"


def __getattr__(name):
    if name == "reproduce":
        from aerobull_jax.jobs.reproduce import reproduce

        return reproduce
    raise AttributeError(f"module 'aerobull_jax' has no attribute {name!r}")
