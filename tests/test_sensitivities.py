"""sweep --sensitivities: the forward-mode derivatives of l*, l at 89 deg and the
over-displacement by mu and the CoM offset along x agree with central finite differences of
the same closed loop, at a point where every derivative is well above its tolerance, within 2%.

This is the smaller size of ``experiments/sensitivity_check.py`` (3 points, the friction
where the tip sticks included, all three quantities of ``sweeps.SENS_PARAMS``, 14 s; its committed
result is in the README): here two
directions on the program that the tuner's gradient runs (conftest's ``fwd_tuner``), so the
suite compiles it once."""

import jax
import jax.numpy as jp
import numpy as np
import pytest

from aerobull_jax import sweeps
from aerobull_jax.tasks import task1

NAMES = ("mu", "com_offset_x")
# (mu, com_offset_x, com_offset_y); a CoM behind O_B would put l* at the plate's end stop,
# where it is clipped and has no derivative
# (one point, where friction still moves l: each further one costs the suite two chunks of the 13 s
# closed loop for the finite differences; the sticking tip's derivative, about 0 at mu 0.6, and
# the offsets off the axis are experiments/sensitivity_check.py's)
POINTS = [(0.35, 0.0, 0.0)]
# central-difference steps: on the elliptic cone l(com_offset_x) bends within a millimetre (the
# secant over +-1 mm is 9% off the derivative of l at 89 deg, over +-0.1 mm 1.1%), and float32
# rounding of l (1e-7 m) costs 0.1% at 0.1 mm
H = {"mu": 0.02, "com_offset_x": 0.0001}
FLOOR = {"mu": 0.05, "com_offset_x": 0.2}  # m per unit of the parameter


def _spec(rows):
    table = {k: [r[k] for r in rows] for k in ("mu", "com_offset_x", "com_offset_y")}
    # without sensor noise: with it, a closed loop this long wanders off along a different
    # noise-driven path for each parameter step, and finite differences measure that
    table["sensor_noise"] = [0.0] * len(rows)
    return sweeps.SweepSpec(table=table, duration=13.0)


@pytest.fixture(scope="module")
def checked(fwd_tuner, params):
    centres = [dict(zip(("mu", "com_offset_x", "com_offset_y"), pt)) for pt in POINTS]
    # the finite differences first: the same closed loop on the objective's plain program, the
    # program of the CLI, resume and README tests too (the other worker's sweep_2x13s group), which
    # then loads it from the compilation cache instead of compiling it beside this one
    steps = [{**c, q: c[q] + s * H[q]} for c in centres for q in NAMES for s in (-1, 1)]
    metrics, traces = fwd_tuner.run_spec(_spec(steps), {"k_alpha": 0.05, "k_alpha_i": 0.085})
    sw = fwd_tuner.sweep.like(_spec(centres), forward=NAMES)
    ad = sw.run().table
    smooth = np.asarray(jax.vmap(lambda tr: task1.sensitivity_metrics(tr, params))(
        {k: jp.asarray(traces[k]) for k in ("phase", "l", "alpha")}))
    return sw, ad, metrics, smooth


def test_sensitivities_match_central_differences(checked):
    sw, ad, metrics, smooth = checked
    assert sw.forward == NAMES and sw.chunk == 2 and len(ad["l_star_m"]) == len(POINTS)
    assert not np.any(ad["flipped"]) and not np.any(metrics["flipped"])
    rows, bad = [], []
    for p in range(len(POINTS)):
        for b, q in enumerate(NAMES):
            lo, hi = 2 * (p * len(NAMES) + b), 2 * (p * len(NAMES) + b) + 1
            for a, m in enumerate(task1.SENS_METRICS):
                fd = (smooth[hi, a] - smooth[lo, a]) / (2 * H[q])
                d = ad[f"d_{m}_d_{q}"][p]
                # 2% of the derivative, or of FLOOR, the least derivative that matters (1 mm of l
                # per 0.02 of friction, or per 5 mm of CoM offset), below which it is ~0 (friction,
                # where the tip sticks)
                tol = 0.02 * max(abs(fd), FLOOR[q])
                rows.append((POINTS[p], q, m, float(d), float(fd), tol))
                if not abs(d - fd) <= tol:
                    bad.append(rows[-1])
    assert not bad, "\n".join(map(str, rows))
    # each quantity has a derivative over 3 times its tolerance: a zero tangent would fail
    for q in NAMES:
        assert any(abs(r[3]) > 3 * r[5] for r in rows if r[1] == q), q


def test_the_smoothed_metrics_are_the_sampled_ones(checked, params):
    # the differentiated forms equal the table's metrics to within a sample's plate motion: the
    # sampled l at 89 deg is the first trace sample past it, up to one sample (0.1 s, fwd_tuner's
    # 10 Hz, at l_rate) late
    _, ad, _, _ = checked
    for m in ("l_star_m", "l_at_alpha90_m"):
        np.testing.assert_allclose(ad[f"smooth_{m}"], ad[m], atol=params.l_rate / 10.0, err_msg=m)


def test_a_sweep_like_the_program_refuses_what_it_cannot_run(fwd_tuner):
    sw = fwd_tuner.sweep
    two = _spec([dict(mu=0.5, com_offset_x=0.0, com_offset_y=0.0)] * 2)
    with pytest.raises(ValueError, match="along 2 directions, not 3"):
        sw.like(two, forward=sweeps.SENS_PARAMS)
    with pytest.raises(ValueError, match="distinct names"):
        sw.like(two, forward=("mu", "mu"))
    with pytest.raises(ValueError, match="as long as this sweep's"):
        sw.like(sweeps.SweepSpec(table={"mu": [0.3, 0.4]}, duration=10.0))
    with pytest.raises(ValueError, match="does not act in task1"):
        sw.like(sweeps.SweepSpec(table={"f_arm": [1.0, 2.0]}, duration=13.0))
    # nothing of the refused ones is kept: the program still runs the tuner's own directions
    assert sw.forward == sweeps.GAINS
