"""MJCF models of AEROBULL, packaged as aerobull_jax.mjcf (see pyproject.toml)."""
