"""sweep --sensitivities: the forward-mode derivatives of l*, l at 89 deg and the
over-displacement by mu and the CoM offsets agree with central finite differences of the
same closed loop, at 3 points, within 2%."""

import numpy as np
import pytest

from aerobull_jax import sweeps
from aerobull_jax.tasks import task1

# (mu, com_offset_x, com_offset_y); a CoM behind O_B would put l* at the plate's end stop,
# where it is clipped and has no derivative
POINTS = [(0.35, 0.0, 0.0), (0.6, 0.008, -0.005), (0.9, 0.004, 0.006)]
H = {"mu": 0.02, "com_offset_x": 0.001, "com_offset_y": 0.001}
FLOOR = {"mu": 0.05, "com_offset_x": 0.2, "com_offset_y": 0.2}  # m per unit of the parameter


@pytest.fixture(scope="module")
def swept():
    rows = []
    for pt in POINTS:
        base = dict(zip(sweeps.SENS_PARAMS, pt))
        rows.append(base)
        for q in sweeps.SENS_PARAMS:
            for s in (-1, 1):
                rows.append({**base, q: base[q] + s * H[q]})
    table = {k: [r[k] for r in rows] for k in sweeps.SENS_PARAMS}
    # without sensor noise: with it, a closed loop this long wanders off along a different
    # noise-driven path for each parameter step, and finite differences measure that
    table["sensor_noise"] = [0.0] * len(rows)
    sw = sweeps.Sweep(sweeps.SweepSpec(table=table, duration=14.0), sensitivities=True)
    return sw.run().table


def test_sensitivities_match_central_differences_at_3_points(swept):
    t = swept
    stride = 1 + 2 * len(sweeps.SENS_PARAMS)
    assert not np.any(t["flipped"])
    rows, bad = [], []
    for p in range(len(POINTS)):
        c = p * stride
        for b, q in enumerate(sweeps.SENS_PARAMS):
            lo, hi = c + 1 + 2 * b, c + 2 + 2 * b
            for m in task1.SENS_METRICS:
                fd = (t[f"smooth_{m}"][hi] - t[f"smooth_{m}"][lo]) / (2 * H[q])
                ad = t[f"d_{m}_d_{q}"][c]
                # 2% of the derivative, or of FLOOR, the least derivative that matters (1 mm of l
                # per 0.02 of friction, or per 5 mm of CoM offset), below which it is ~0 (by
                # symmetry, d/d com_offset_y; friction, where the tip sticks)
                tol = 0.02 * max(abs(fd), FLOOR[q])
                rows.append((POINTS[p], q, m, float(ad), float(fd), tol))
                if not abs(ad - fd) <= tol:
                    bad.append(rows[-1])
    assert not bad, "\n".join(map(str, rows))
