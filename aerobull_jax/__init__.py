"""aerobull-jax: a differentiable simulator of the AEROBULL aerial manipulator.

JAX and MuJoCo MJX. The modules, one concept each:

- ``params``: physical parameters (a frozen pytree dataclass)
- ``model``: the MJCF and its variants (friction, mass asymmetry)
- ``statics``: the seed's static wrench analysis
- ``plots``: figures
- ``cli``: the ``aerobull`` command
"""

__version__ = "0.1.0"
