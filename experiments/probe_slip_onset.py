"""How far the friction probe's tip slides before the vehicle can know it (issue 25's slide item).

The probe measures mu by loading the tip until it slips (``control.friction_probe``), so its slip is
part of the tip's travel. This asks whether a better slip detector, on the same sensors, would call
the slip sooner. It flies the probe check's 20 flights (``experiments/friction_probe_check.py``: push
10 N, margin 0.8, walls of mu 0.2-0.8, 4 noise seeds each, the realistic vehicle and sensor noise) in
one MJX batch, logging at the control rate, and then replays detectors on what the vehicle measured:

- the probe's own CUSUM on the measured tip velocity ``v + R (omega x r)`` (drift ``K_V``, threshold
  ``H_M``). Its replay must call the slip on the tick the closed loop did, in every flight: the check
  that the replay reads the vehicle's own data;
- variants: the translational part ``v`` low-passed (time constant tau; the gyro's part, about half as
  noisy here, left raw), over a grid of drifts and thresholds.

The family is one: CUSUMs of the measured tip velocity. Other signals (the observer's friction, the
probe's fit residual) are not tried here, and the grid is chosen in-sample on these 20 flights.

Up to the probe's own alarm the flight is the same whatever the detector, so a variant's travel when
it calls the slip earlier is measured exactly; one that would call it later is scored at the probe's
alarm (a lower bound on its travel, and on the median where any is). A variant counts only with no
false alarm: none earlier than 0.05 s before the slip's onset (the first tick with 0.02 mm of the
engine's slide, the friction within 5% of the cone), armed from the phase's start as the probe is, and
none in the hold from ``friction_probe.T_REARM_S`` after the probe's alarm to the phase's end (the
hold as the probe's flight flew it: a detector that fired sooner would have flown another). The
table gives the travel (the engine's, creep included) when each detector calls the slip. It also
gives what the stuck vehicle measures: the tip's velocity should be 0, and its spread is the noise
that any detector on these sensors must beat. Kind: sanity (the model's property, measured).
(2-core CPU: about 3 minutes.)

    python experiments/probe_slip_onset.py [--impratio R]
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import friction_probe_check  # noqa: E402  (its flights)

MUS = friction_probe_check.MUS
SEEDS = 4
#: s, the stuck statistics start this long into the self-displacement phase (after the probe's first load)
ARM_S = 0.5
#: s, an alarm this much before the onset is a false one
EARLY_S = 0.05
TAUS = (0.0, 0.03, 0.1, 0.3)
KS = (0.004, 0.006, 0.008, 0.01, 0.012)  # m/s
HS = (0.0002, 0.0003, 0.0005, 0.0008, 0.0012)  # m


def rot_z(rpy):
    """The world z row of R = Rz(yaw) Ry(pitch) Rx(roll) (``sim.trace.rpy``'s convention), per sample."""
    r, p = rpy[:, 0], rpy[:, 1]
    return np.stack([-np.sin(p), np.cos(p) * np.sin(r), np.cos(p) * np.cos(r)], -1)


def down_velocity(tr, r_tip, dt, tau):
    """m/s, the measured tip's downward velocity, its translational part low-passed over ``tau`` s."""
    v = tr["meas_v"][:, 2]
    if tau > 0:
        a, acc, out = dt / tau, v[0], np.empty_like(v)
        for k, x in enumerate(v):
            acc += a * (x - acc)
            out[k] = acc
        v = out
    rot = np.sum(rot_z(tr["meas_rpy"]) * np.cross(tr["meas_omega"], r_tip), -1)
    return -(v + rot), -rot


def cusum(x, t, t0, t1, k, h, dt):
    """s, the first time in [t0, t1) that a one-sided CUSUM of x (drift k) passes h; NaN if none."""
    s = 0.0
    for j in np.flatnonzero((t >= t0) & (t < t1)):
        s = max(s + (x[j] - k) * dt, 0.0)
        if s > h:
            return float(t[j])
    return float("nan")


def main(impratio=None):
    import jax

    from aerobull_jax.control import friction_probe
    from aerobull_jax.jobs import energy_posture
    from aerobull_jax.params import Params
    from aerobull_jax.tasks import common as tcommon
    from aerobull_jax.tasks import task1

    p = Params()
    dt = p.control_dt
    cfg, cases, rows, b = friction_probe_check.flights(p, 10.0, impratio, SEEDS)
    traces, compile_s, run_s, finals = tcommon.run_cases(cases, p, task1.make_policy(b.idx, b.mj_model.nu),
                                                         task1.Task1State.zero(lean=True), float(p.control_hz),
                                                         finals=True)
    r_tip = np.array([p.x_tip - p.r_tip, 0.0, p.h_r])
    SD = task1.SELF_DISPLACE
    flights, stuck = [], {"tip": [], "rot": [], "v_true": []}
    for r, tr, fin in zip(rows, traces, finals):
        tr = jax.tree.map(np.asarray, tr)
        est = energy_posture.probe_record(fin.lean.probe, float(cfg.duration), bool(fin.lean.unloaded))
        if est["probe_end_s"] is None or est["mu_censored"]:
            raise SystemExit(f"mu {r['mu']} seed {r['seed']}: the probe did not end on a slip ({est['mu_source']})")
        t, sd = tr["t"], tr["phase"] == SD
        trav, slide = 1e3 * tr["travel"][:, SD], 1e3 * tr["slide"][:, SD]
        if not np.any(slide[sd] > 0.02):
            raise SystemExit(f"mu {r['mu']} seed {r['seed']}: the engine shows no slide, so the slip has no onset")
        onset = float(t[sd][np.argmax(slide[sd] > 0.02)])
        x0, rot = down_velocity(tr, r_tip, dt, 0.0)
        replay = cusum(x0, t, float(t[sd][0]), est["probe_end_s"] + 0.5 * dt, friction_probe.K_V, friction_probe.H_M, dt)
        # the probe's alarm on the trace's ticks (its own clock sums float32 ticks, under a tick late)
        alarm = replay
        quiet = (t > t[sd][0] + ARM_S) & (t < onset - 0.3)
        stuck["tip"].append(x0[quiet])
        stuck["rot"].append(rot[quiet])
        stuck["v_true"].append(tr["v"][quiet, 2])
        at = lambda s: float(np.interp(s, t, trav))  # noqa: E731
        pitch = lambda s: float(np.degrees(np.interp(s, t, tr["rpy"][:, 1])))  # noqa: E731  (the true one)
        mid = min(onset + 0.2, alarm)  # the slip's first 0.2 s, then on to the alarm
        flights.append({**r, "onset_s": onset, "alarm_s": alarm, "probe_end_s": est["probe_end_s"],
                        "travel_at_onset_mm": at(onset), "travel_at_alarm_mm": at(alarm),
                        "travel_first_0.2_s_mm": at(mid) - at(onset), "travel_then_to_alarm_mm": at(alarm) - at(mid),
                        "pitch_then_to_alarm_deg": pitch(alarm) - pitch(mid),
                        "travel_end_mm": float(trav[sd][-1]), "tr": tr, "t0": float(t[sd][0]),
                        "t_end": float(t[sd][-1])})
    mismatch = [f for f in flights if not abs(f["alarm_s"] - f["probe_end_s"]) < 0.5 * dt]
    if mismatch:
        raise SystemExit(f"the replay of the probe's CUSUM missed the closed loop's alarm in {len(mismatch)} flights")
    variants = []
    for tau in TAUS:
        xs = [down_velocity(f["tr"], r_tip, dt, tau)[0] for f in flights]
        for k in KS:
            for h in HS:
                early = hold = later = 0
                travel = []
                for f, x in zip(flights, xs):
                    t = f["tr"]["t"]
                    a = cusum(x, t, f["t0"], f["alarm_s"] + 0.5 * dt, k, h, dt)
                    early += bool(a < f["onset_s"] - EARLY_S)  # NaN (none yet) is not early
                    if np.isnan(a):
                        later += 1
                        a = f["alarm_s"]
                    travel.append(float(np.interp(a, t, 1e3 * f["tr"]["travel"][:, SD])))
                    hold += not np.isnan(cusum(x, t, f["alarm_s"] + friction_probe.T_REARM_S, f["t_end"] + 0.5 * dt,
                                               k, h, dt))
                variants.append({"tau_s": tau, "k_m_per_s": k, "h_m": h, "early_alarms": int(early),
                                 "hold_alarms": int(hold), "later": int(later),
                                 "travel_median_mm": float(np.median(travel)), "travel_max_mm": float(np.max(travel))})
    clean = sorted((v for v in variants if v["early_alarms"] == 0 and v["hold_alarms"] == 0),
                   key=lambda v: v["travel_median_mm"])
    own = next((v for v in variants if v["tau_s"] == 0.0 and v["k_m_per_s"] == friction_probe.K_V
                and v["h_m"] == friction_probe.H_M), None)
    if own is None:
        raise SystemExit(f"the grid lacks the probe's own CUSUM (K_V {friction_probe.K_V}, H_M {friction_probe.H_M})")
    sdv = {k: 1e3 * float(np.std(np.concatenate(v))) for k, v in stuck.items()}
    for f in flights:
        del f["tr"]
    n = len(flights)
    ta = np.array([f["travel_at_alarm_mm"] for f in flights])
    te = np.array([f["travel_end_mm"] for f in flights])
    to = np.array([f["travel_at_onset_mm"] for f in flights])
    lag = np.array([f["alarm_s"] - f["onset_s"] for f in flights])
    med = lambda key: float(np.median([f[key] for f in flights]))  # noqa: E731
    exact = [v for v in clean if v["later"] == 0]
    name = "probe_slip_onset" + ("" if impratio is None else f"_impratio{impratio:g}")
    lines = [f"# How far the probe's tip slides before the vehicle can know it (`experiments/{os.path.basename(__file__)}`)",
             "",
             f"The probe check's {n} flights (push 10 N, margin 0.8, walls of mu {', '.join(f'{m:g}' for m in MUS)}, "
             f"{SEEDS} noise seeds each, the realistic vehicle and its sensor noise) in one MJX batch"
             + ("" if impratio is None else f", the contact's impratio {impratio:g} (the MJCF's is 10)")
             + f" (compile {compile_s:.0f} s, run {run_s:.0f} s), logged at the control rate. The replay of the "
             f"probe's own CUSUM called the slip on the closed loop's tick in {n}/{n} flights. Travel: the tip's "
             "(the engine's, creep included). Onset: the friction within 5% of the cone's limit. Kind: sanity.", "",
             "| | median | max |", "|---|---|---|",
             f"| travel at the onset | {np.median(to):.2f} mm | {np.max(to):.2f} mm |",
             f"| time from the onset to the probe's alarm | {np.median(lag):.2f} s | {np.max(lag):.2f} s |",
             f"| travel at the probe's alarm | {np.median(ta):.2f} mm | {np.max(ta):.2f} mm |",
             f"| travel at the push's end | {np.median(te):.2f} mm | {np.max(te):.2f} mm |", "",
             f"Medians of the {n} flights: the tip slid {med('travel_first_0.2_s_mm'):.2f} mm in the slip's first 0.2 s, "
             f"then {med('travel_then_to_alarm_mm'):.2f} mm more by the probe's alarm, while the body's true pitch "
             f"changed by {med('pitch_then_to_alarm_deg'):+.2f} deg.", "",
             f"While the tip sticks (from {ARM_S:g} s into the phase to 0.3 s before the onset, {n} flights), the "
             f"measured tip's downward velocity has a spread of {sdv['tip']:.1f} mm/s, its gyro part "
             f"{sdv['rot']:.1f} mm/s, and the body's true vertical velocity {sdv['v_true']:.1f} mm/s: the stuck "
             "vehicle really pitches about its tip, so the gyro's part alone cannot tell a slip from that.", "",
             f"Detectors replayed on the logged measurements ({len(variants)} variants: tau {', '.join(f'{x:g}' for x in TAUS)} s; "
             f"drift {', '.join(f'{1e3 * x:g}' for x in KS)} mm/s; threshold {', '.join(f'{1e3 * x:g}' for x in HS)} mm). "
             f"{len(clean)} have no false alarm in the {n} flights; the best 8 by median travel, and the probe's own. "
             "A flight in which a variant had not fired by the probe's alarm is scored there (the last column): "
             "where that count is not 0, the row's median and maximum are lower bounds."
             + (f" Of the variants that fired no later than the probe in every flight, the best reads "
                f"{exact[0]['travel_median_mm']:.2f} ({exact[0]['travel_max_mm']:.2f}) mm." if exact else ""), "",
             "| tau | drift | threshold | travel at its alarm, median (max) | flights later than the probe's alarm |",
             "|---|---|---|---|---|"]
    for v in clean[:8] + [dict(own, own=True)]:
        lines.append(f"| {v['tau_s']:g} s | {1e3 * v['k_m_per_s']:g} mm/s | {1e3 * v['h_m']:g} mm | "
                     f"{v['travel_median_mm']:.2f} ({v['travel_max_mm']:.2f}) mm | {v['later']}/{n}"
                     + (" (the probe's own)" if v.get("own") else "") + " |")
    out = {"impratio": impratio, "compile_s": compile_s, "run_s": run_s, "stuck_sd_mm_per_s": sdv,
           "flights": flights, "variants": variants}
    res = os.path.join(os.path.dirname(__file__), "results")
    friction_probe_check.write(res, name, out, lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--impratio", type=float, default=None,
                    help="the contact's friction-to-normal impedance ratio (default: the MJCF's, 10); writes "
                         "probe_slip_onset_impratio<R>.{md,json}")
    a = ap.parse_args()
    if a.impratio is not None and not a.impratio >= 1.0:
        ap.error("--impratio must be >= 1")
    t0 = time.perf_counter()
    main(a.impratio)
    print(f"({time.perf_counter() - t0:.0f} s)")
