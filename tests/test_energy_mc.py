"""The energy posture's Monte Carlo (``aerobull energy --posture energy --samples N``, issue 25 part 4):
the study task's power window and probe record, the design that pairs each sample's flights, the
margin's choice, and the committed study's arithmetic. No flight is flown here: the study's program
is the sweep's, and its committed run (``experiments/pipeline.sh energy_study``) is read back."""

import json
import os

import numpy as np
import pytest

from aerobull_jax.jobs import energy_mc
from aerobull_jax.tasks import energy_posture as task

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUDY = os.path.join(ROOT, "figures", "energy_study")


def _tally(power_of_t, t_sd0=5.0, t_sd=10.0, hz=10.0, seconds=20.0):
    """A trace's energy tally (sim.Health's): per phase, cumulative, sampled at ``hz``."""
    from aerobull_jax import sim

    t = np.arange(0.0, seconds, 1.0 / hz)
    T = np.zeros((t.size, sim.N_PHASES))
    E = np.zeros((t.size, sim.N_PHASES))
    fine = np.arange(0.0, seconds, 1e-3)
    in_sd = (fine >= t_sd0) & (fine < t_sd0 + t_sd)
    e_fine = np.cumsum(np.where(in_sd, power_of_t(fine), 0.0)) * 1e-3
    T[:, task.task1.SELF_DISPLACE] = np.clip(t - t_sd0, 0.0, t_sd)
    E[:, task.task1.SELF_DISPLACE] = np.interp(t, fine, e_fine)
    return {"energy": E, "phase_time": T}


def test_the_window_power_is_the_tallys_mean_over_the_pushs_last_seconds():
    # 1000 W, then 800 W for the push's last 3 s: the last 4 s average 850 W; the push before them
    # (a probe at another power) does not count
    p = lambda t: np.where(t < 12.0, 1000.0, 800.0)  # noqa: E731
    assert float(task.window_power(_tally(p))) == pytest.approx(850.0, rel=2e-3)
    q = lambda t: np.where(t < 9.0, 3000.0, 1200.0)  # noqa: E731
    assert float(task.window_power(_tally(q))) == pytest.approx(1200.0, rel=2e-3)
    # a push shorter than the window has no window power
    assert np.isnan(float(task.window_power(_tally(p, t_sd=task.WINDOW_S - 1.0))))


def test_the_probes_record_comes_from_the_final_state():
    import dataclasses

    import jax.numpy as jp

    from aerobull_jax.control import friction_probe
    from aerobull_jax.params import Params

    st = task.task1.Task1State.zero(lean=True)
    m = task.final_metrics(st, Params())
    assert not bool(m["probe_done"]) and np.isnan(float(m["mu_estimate"])) and np.isnan(float(m["mu_lower"]))
    pr = dataclasses.replace(st.lean.probe, stage=jp.asarray(friction_probe.DONE, jp.int32), mu_hat=jp.asarray(0.5),
                             mu_sd=jp.asarray(0.01), censored=jp.asarray(True))
    st = dataclasses.replace(st, lean=dataclasses.replace(st.lean, probe=pr, unloaded=jp.asarray(True)))
    m = task.final_metrics(st, Params())
    assert bool(m["probe_done"]) and bool(m["mu_censored"]) and bool(m["lean_unloaded"])
    assert float(m["mu_lower"]) == pytest.approx(0.5 - friction_probe.K_LOWER * 0.01, rel=1e-6)


def test_probe_rate_zero_is_the_plate_at_home_with_no_lean():
    # the baseline of every sample is the energy task's own configuration with the probe off: ticks of
    # posture_lean in contact, the tip sliding 3 cm/s down the wall, ask nothing of the wall, hold the
    # plate at home and never arm the probe nor the watch
    import jax
    import jax.numpy as jp

    from aerobull_jax.control import friction_probe
    from aerobull_jax.control import lean as lean_mod
    from aerobull_jax.control.types import Measurement
    from aerobull_jax.params import Params

    p = Params()
    cfg = task.probe_config(p)
    assert float(cfg.probe_rate) == pytest.approx(task.PROBE_RATE, rel=1e-6) and float(cfg.l_fixed) == 0.0
    assert float(cfg.odometer) == 1.0 and task.TASK.impratio == task.IMPRATIO == 100.0

    @jax.jit
    def fly(cfg, v):
        def tick(st, k):
            t = k * p.control_dt
            meas = Measurement(p=jp.array([0.0, 0.0, 1.0 - v * t]), R=jp.eye(3), v=jp.array([0.0, 0.0, -v]),
                               omega=jp.zeros(3), alpha=jp.zeros(()), l=jp.zeros(()), f_n=jp.zeros(()),
                               q_arm=jp.zeros(2), qd_arm=jp.zeros(2), f_ee=jp.zeros(()),
                               tip=jp.array([0.0, 1.0 - v * t]))  # the tip odometer (the task's slip sensing)
            f, st, l_target = lean_mod.posture_lean(p, cfg, meas, st, t, jp.ones((), bool),
                                                    jp.array([-10.0, 0.0, 0.0]), 5.0, jp.zeros((), bool))
            return st, (f, l_target)
        return jax.lax.scan(tick, lean_mod.LeanState.zero(), jp.arange(300))

    st, (f, l_target) = fly(cfg.replace(probe_rate=jp.asarray(0.0)), 0.03)
    assert float(jp.max(jp.abs(f))) == 0.0 and float(jp.max(jp.abs(l_target))) == 0.0
    assert int(st.probe.stage) == friction_probe.WAITING and float(st.probe.s) == 0.0 and not bool(st.started)
    assert not bool(st.unloaded) and not bool(st.probe.slipped_after)
    # with the probe on, the same sliding tip is a slip it calls; a stuck tip, a path it walks
    assert int(fly(cfg, 0.03)[0].probe.stage) == friction_probe.DONE
    st_on, (_, l_on) = fly(cfg, 0.0)
    assert float(st_on.probe.s) > 0.3 and float(jp.max(l_on)) > 0.002  # 3 mm of plate at 0.48 N


def _table(margins, rows):
    """A sweep table of ``design``'s layout: rows[i][j] = (power, fail, travel, unloaded, lower[, contact
    lost]) of sample i's flight j (the last one the plate at home)."""
    k = len(margins) + 1
    n = len(rows)
    draw = {"mu": np.linspace(0.3, 0.7, n)}
    t = energy_mc.design({**draw, **{name: np.zeros(n) for name in energy_mc.RANGES if name != "mu"}}, margins)
    assert len(t["mu"]) == n * k
    flat = [f for r in rows for f in r]
    t["power_W"] = np.array([f[0] for f in flat])
    t["fail_cause"] = np.array([f[1] for f in flat])
    t["travel_mm"] = np.array([f[2] for f in flat])
    t["slide_mm"] = 0.5 * t["travel_mm"]  # the slip at the cone's limit: a share of the travel
    t["lean_unloaded"] = np.array([f[3] for f in flat])
    t["mu_lower"] = np.array([f[4] for f in flat])
    t["probe_done"] = np.isfinite(t["mu_lower"])
    t["mu_censored"] = np.zeros(n * k, bool)
    t["contact_lost"] = np.array([len(f) > 5 and f[5] for f in flat])
    return t


def test_the_study_flies_the_tasks_contact_and_the_odometer_unless_told_otherwise():
    # the lean's wall (tasks.energy_posture.IMPRATIO), not the MJCF's, for every sweep of the task; an
    # explicit impratio still wins, and another task keeps the MJCF's
    from aerobull_jax import sweeps, tasks

    spec = sweeps.SweepSpec(table={"mu": np.array([0.4, 0.6])}, seed=0)
    sw = sweeps.Sweep(spec, task=tasks.study_task("energy"))
    assert sw.base.mj_model.opt.impratio == 100.0 and sw.made_with["impratio"] == 100.0
    assert np.all(sw.samples["odometer"] == 1.0)  # the task's nominal: the tip odometer
    assert sweeps.Sweep(spec, task=tasks.study_task("energy"), impratio=10.0).base.mj_model.opt.impratio == 10.0
    assert sweeps.Sweep(spec).base.mj_model.opt.impratio == 10.0


def test_the_design_pairs_each_samples_flights_and_the_margin_is_the_best_safe_one():
    margins = (0.6, 0.9)
    t = _table(margins, [
        [(900.0, 0, 1.0, False, 0.2), (800.0, 0, 3.0, False, 0.35, True), (1000.0, 0, 0.2, False, np.nan)],
        [(950.0, 0, 1.5, False, 0.5), (700.0, 1, 9.0, False, 0.8), (1000.0, 0, 0.2, False, np.nan)],
        [(990.0, 0, 1.5, False, 0.6), (980.0, 2, 1.0, True, 0.6), (1000.0, 3, 0.2, False, np.nan)]])
    # each sample's rows: the margins with the probe on, then the plate at home; one noise group
    np.testing.assert_array_equal(t["probe_rate"][:3], [task.PROBE_RATE, task.PROBE_RATE, 0.0])
    np.testing.assert_array_equal(t["margin"][:3], [0.6, 0.9, task.MARGIN])
    np.testing.assert_array_equal(t["mu"][:3], t["mu"][0])
    p = energy_mc.paired(t, margins, a90_W=1500.0)
    np.testing.assert_allclose(p[0.6]["saving_vs_l0"], [0.1, 0.05, 0.01])
    # the slide at the cone's limit beside the travel, from the margin's own rows (0.5, 0.75, 0.75 mm)
    st = energy_mc.stats(p[0.6], 1500.0)
    assert st["slide_median_mm"] == pytest.approx(0.75) and st["slide_q99_mm"] == pytest.approx(0.75)
    np.testing.assert_allclose(p[0.9]["saving_vs_alpha90"], 1.0 - np.array([800.0, 700.0, 980.0]) / 1500.0)
    # sample 1 flips with the lean and flies without it, sample 0 loses the wall with it: the lean's;
    # sample 2 fails without it too
    np.testing.assert_array_equal(p[0.9]["lean_fail"], [True, True, False])
    np.testing.assert_array_equal(p[0.9]["lower_below_mu"], t["mu_lower"][1::3] < t["mu"][::3])
    s = {m: energy_mc.stats(v, 1500.0) for m, v in p.items()}
    assert s[0.9]["lean_failures"] == 2 and s[0.6]["lean_failures"] == 0 and s[0.9]["contact_lost_with_lean"] == 1
    # the saving's median is over the samples where both flights flew (sample 2's baseline failed)
    assert s[0.6]["n_saving"] == 2 and s[0.6]["saving_vs_l0_median"] == pytest.approx(0.075)
    assert s[0.9]["n_saving"] == 0 and s[0.9]["saving_vs_l0_median"] is None
    assert s[0.6]["travel_within_max"] == 3 and s[0.9]["travel_within_max"] == 1 and s[0.9]["lean_unloaded"] == 1
    # 0.9 would save more (20%), but it failed samples the plate at home flew: 0.6 is chosen
    s[0.9]["saving_vs_l0_median"] = 0.2
    assert energy_mc.choose(s) == (0.6, True)
    s[0.9].update(lean_failures=0, lean_unloaded=0)
    assert energy_mc.choose(s) == (0.9, True)
    # a margin whose lean the watch took back in more than UNLOAD_MAX of the samples is not chosen
    s[0.9]["lean_unloaded"] = int(energy_mc.UNLOAD_MAX * s[0.9]["samples"]) + 1
    assert energy_mc.choose(s) == (0.6, True)
    # where no margin meets the rule, the smallest is reported, and so marked
    s[0.6]["lean_failures"] = 1
    assert energy_mc.choose(s) == (0.6, False)
    bands = energy_mc.by_band(p[0.6], 1500.0)
    assert [b["samples"] for b in bands] == [1, 0, 1, 1, 3]  # mu 0.3, 0.5 and 0.7, the last band closed
    assert bands[1]["saving_vs_l0_median"] is None and bands[-1]["saving_vs_l0_median"] == pytest.approx(0.075)


@pytest.mark.parametrize("kw, words", [
    ({"margins": (0.8, 1.5)}, "each must be in [0.05, 1]"), ({"margins": (0.7, 0.7)}, "each margin once"),
    ({"margins": (0.7, 0.805)}, "in steps of 0.01"), ({"default_margin": 0.75001}, "--margin, with the Monte Carlo"),
    ({"margins": ()}, "at least one margin"), ({"margin_samples": 0}, "--margin-samples must be"),
    ({"samples": 0}, "--samples must be")])
def test_the_study_refuses_what_it_cannot_fly(kw, words):
    args = {"samples": 4, "margin_samples": 2, "margins": energy_mc.MARGINS, "seed": 0, **kw}
    with pytest.raises(ValueError, match=None) as e:
        energy_mc.check(**args)
    assert words in str(e.value)


def _committed():
    path = os.path.join(STUDY, "summary.json")
    with open(path) as f:
        s = json.load(f)
    if "monte_carlo" not in s:
        pytest.fail("the committed energy study has no Monte Carlo (experiments/pipeline.sh energy_study)")
    return s["monte_carlo"]


def test_the_committed_monte_carlo_is_its_own_arithmetic():
    mc = _committed()
    assert mc["samples"] >= 4096 and mc["margin_samples"] >= 256
    a90 = mc["power_alpha90_statics_W"]
    plan = energy_mc.specs(mc["samples"], mc["margin_samples"], mc["margins"], mc["seed"], mc["fixed"],
                           mc["default_margin"])
    assert list(plan["heldout"][0]) == mc["heldout_margins"] and list(plan["margins"][0]) == mc["margins"]
    for name, (margins, spec) in plan.items():
        with np.load(os.path.join(STUDY, name, "sweep.npz")) as z:
            t = {k: z[k] for k in z.files}
        # the table is its draw's design: the same vehicles, walls and pairing, one noise group a sample
        for k, v in spec.table.items():
            np.testing.assert_array_equal(t[k], v, err_msg=k)
        with open(os.path.join(STUDY, name, "study.json")) as f:
            text = f.read()
            assert f'"noise_group": {len(margins) + 1}' in text.replace("\n", " ").replace("  ", " ")
        # flown as the study task flies: the tip odometer, on the task's wall contact
        assert json.loads(text)["record"]["impratio"] == task.IMPRATIO and np.all(t["odometer"] == 1.0)
        p = energy_mc.paired(t, margins, a90)
        if name == "margins":
            sweep = {r["margin"]: r for r in mc["margin_sweep"]}
            per = {m: energy_mc.stats(p[m], a90) for m in margins}
            for m in margins:
                for k in ("saving_vs_l0_median", "n_saving", "lean_failures", "lean_unloaded", "travel_within_max",
                          "lower_below_mu", "samples"):
                    assert per[m][k] == pytest.approx(sweep[m][k]), (m, k)
            assert (mc["margin_chosen"], mc["choice_met"]) == energy_mc.choose(per)
        else:
            for m in margins:
                for a, b in zip(energy_mc.by_band(p[m], a90), mc["heldout"][f"{m:g}"]):
                    assert a["samples"] == b["samples"] and a["lean_failures"] == b["lean_failures"]
                    assert a["saving_vs_l0_median"] == pytest.approx(b["saving_vs_l0_median"])


def test_the_committed_draws_are_whole_studies_their_parent_vouches_for(tmp_path):
    # a draw's own summary has no checksums (outdir.publish writes them into the command's summary):
    # aerobull view takes the parent's, and refuses a draw whose table is not the one its run wrote
    import shutil

    from aerobull_jax.sweeps import rerun

    mc = _committed()
    for name in ("margins", "heldout"):
        _, manifest, where, _ = rerun._stored(os.path.join(STUDY, name))
        assert where == os.path.join(STUDY, name, "study.json") and manifest["platform"] == mc["runs"][name]["platform"]
    copy = tmp_path / "energy_study"
    os.makedirs(copy / "margins")
    shutil.copy(os.path.join(STUDY, "summary.json"), copy / "summary.json")
    for f in ("study.json", "sweep.npz"):
        shutil.copy(os.path.join(STUDY, "margins", f), copy / "margins" / f)
    shutil.copy(os.path.join(STUDY, "margins", "summary.json"), copy / "margins" / "summary.json")
    rerun._stored(str(copy / "margins"))
    with open(copy / "margins" / "sweep.npz", "ab") as f:
        f.write(b"\0")
    with pytest.raises(ValueError, match="is not the file its run wrote"):
        rerun._stored(str(copy / "margins"))
