"""Controllers: pure, jittable functions (gains, measurement, reference, state) -> (command, state)."""
