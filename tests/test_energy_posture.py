"""``aerobull task1 --posture energy`` (issue 25, part 2): the closed loop at the statics optimum.

At a known friction (mu 0.5, 10 N, margin 0.8) the closed loop's power is within 3% of the
statics optimum and saves at least 80% of what the optimum saves against the plate at home,
with the tip's real travel (creep included) under 2 mm. With friction overestimated twice over
and no probe, the slip watch takes the lean back within 5 mm of travel, and the vehicle neither
flips nor loses the wall (the committed run). Each run flies both postures on one program
(``energy_posture.run``)."""

import numpy as np
import pytest

from aerobull_jax.params import Params

@pytest.fixture(scope="module")
def known(tmp_path_factory):
    from aerobull_jax.jobs import energy_posture

    out = tmp_path_factory.mktemp("ep")
    s = energy_posture.run(str(out), Params(), mu=0.5, push=10.0, mu_assumed=0.5, margin=0.8)
    with np.load(out / "task1_trace.npz") as z:
        return s, {k: z[k] for k in ("t", "rpy", "p", "phase", "l")}


def test_at_a_known_friction_the_closed_loop_holds_the_statics_optimum(known):
    s, _ = known
    assert s["optimum"]["feasible"] and s["optimum"]["friction_load_N"] == pytest.approx(0.8 * 0.5 * 10.0, rel=1e-4)
    assert abs(s["power_vs_optimum"]) <= 0.03, s["power_W"]
    assert s["saving_share_of_optimum"] >= 0.8, s
    # the plate at home, closed loop, against its own statics (rotor lag, noise, attitude control)
    assert s["power_l0_W"] == pytest.approx(s["power_l0_statics_W"], rel=0.03)
    assert s["travel_mm"] <= 2.0 and s["lean_started"] and not s["lean_unloaded"] and s["fail_cause"] == "none"
    # the task's own contact and sensing, in the single flight as in the study (tasks.energy_posture)
    assert s["impratio"] == 100.0 and s["slip_sensor"] == "tip odometer"
    # the wall carries most of the lean (the rest is what the P term of altitude takes back)
    assert 0.8 * s["optimum"]["friction_load_N"] <= s["friction_carried_N"] <= 1.05 * s["optimum"]["friction_load_N"]


def test_the_lean_moment_is_fed_forward_so_the_vehicle_stays_level(known):
    # the friction at the tip, (x_tip - d) ahead of the CoM, pitches the vehicle unless its moment is
    # cancelled (control.lean.lean_moment): without it this run pitched 8.6 deg and sank 5 cm as the
    # lean came on, until the attitude integral caught up
    import jax.numpy as jp

    from aerobull_jax.control.lean import lean_moment

    p = Params()
    tau = np.asarray(lean_moment(p, jp.eye(3), 0.04, 4.0))
    np.testing.assert_allclose(tau, [0.0, (p.x_tip - 0.04) * 4.0, 0.0], atol=1e-6)  # posture.py's balance
    s, tr = known
    # from the plate at its posture (where the lean begins) to the push's end
    held = (tr["phase"] == 2) & (np.abs(tr["l"] - s["optimum"]["l_m"]) < 0.002)
    assert held.sum() > 200  # 4 s and more at 50 Hz
    assert np.max(np.abs(np.degrees(tr["rpy"][held, 1]))) < 2.0
    assert np.ptp(tr["p"][held, 2]) < 0.01


def test_friction_overestimated_twice_the_slip_watch_takes_the_lean_back():
    # the committed run (experiments/pipeline.sh's energy_posture_overestimated stage: the same job
    # at --mu-assumed 1.0 on a mu 0.5 wall), read rather than flown again: a second flight would
    # cost the suite a trace and a lowering of the program (about 17 s of its 5 minutes)
    import json
    import os

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "figures",
                        "energy_posture_overestimated", "summary.json")
    with open(path) as f:
        s = json.load(f)
    assert s["mu"] == 0.5 and s["mu_assumed"] == 1.0 and s["push_N"] == 10.0
    assert s["optimum"]["friction_load_N"] > s["mu"] * s["push_N"]  # more than the wall can hold
    assert s["lean_started"] and s["lean_unloaded"]
    assert s["travel_mm"] <= 5.0
    assert not s["flipped"] and not s["contact_lost"] and s["fail_cause"] == "none"


@pytest.mark.parametrize("kw, words", [
    (dict(mu_assumed=-0.1), "mu-assumed"),
    (dict(mu_assumed=0.0), "--mu-assumed must be > 0"),
    (dict(margin=1.5), "--margin must be in (0, 1]"),
    (dict(sensor_noise=2.0), "set for sensor noise up to"),
])
def test_the_energy_posture_refuses_what_it_cannot_fly(kw, words):
    from aerobull_jax.jobs import energy_posture

    args = dict(mu=0.5, push=10.0, mu_assumed=0.5, margin=0.8) | kw
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace("]", r"\]")):
        energy_posture.check(Params(), **args)


def test_the_committed_study_over_walls_and_pushes_is_its_own_arithmetic_and_saves_where_the_lean_held():
    # experiments/pipeline.sh's energy_study stage (aerobull energy --posture energy), read, not flown
    import json
    import os

    from aerobull_jax.jobs import energy_study

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "figures", "energy_study",
                        "summary.json")
    with open(path) as f:
        s = json.load(f)
    rows = s["rows"]
    assert {(r["push_N"], r["mu"]) for r in rows} == {(f, m) for f in energy_study.PUSHES for m in energy_study.MUS}
    for r in rows:
        assert r["saving_vs_l0"] == pytest.approx(1.0 - r["power_W"] / r["power_l0_W"], rel=1e-9)
        assert r["endurance_min"] == pytest.approx(60 * 0.8 * 111.0 / r["power_W"], rel=1e-9)
        assert r["fail_cause"] == "none"
        if not r["lean_unloaded"]:
            # where the lean held, it saved against the plate at home, and more against the seed's posture
            assert 0.0 < r["saving_vs_l0"] < r["saving_vs_alpha90"], r
