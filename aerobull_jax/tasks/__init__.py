"""Tasks of the seed: phase logic (pure, jittable), runners and metrics."""
