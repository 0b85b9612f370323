"""The pitch attitude loop's gain and phase margins, with the loop broken at the torque command.

The loop, linearized at hover (small pitch angles):
- the controller: ``control.attitude``'s pitch torque, linearized by JAX (``jax.jacfwd`` of the
  torque with respect to the pitch angle, the pitch rate and the integral's state): K_R, K_W and
  the integral K_I with its discrete update ``e_int += e dt``, run every ``T`` s (the controller's
  10 ms on the seed's single-rate stack; the physics step's 2 ms on the two-rate one);
- what it reads: the pitch and its rate ``d`` periods late (``Env.delay`` control ticks on the
  single-rate stack; ``Env.imu_delay`` physics steps on the two-rate one);
- the plant: each rotor's thrust follows its command through the first-order lag ``motor_tau``
  (MuJoCo's filterexact), the torque turns the vehicle's pitch inertia about its CoM (the MJCF's
  bodies, stowed arm, plate at 0), and the command is held over each period (zero-order hold,
  exact discretization).

L(z) = (K_R + K_I T z / (z - 1)) P_theta(z) z^-d + K_W P_omega(z) z^-d. The phase margin is
180 deg + arg L where |L| = 1, the gain margin 1 / |L| where arg L = -180 deg (the first
crossings; "inf" where there is none below the Nyquist frequency). A negative margin is an
unstable loop. Prints a table and writes ``experiments/results/stability_margins.json``.

    python experiments/stability_margins.py
"""

import json
import os

import jax
import jax.numpy as jp
import mujoco
import numpy as np
import scipy.linalg

from aerobull_jax import model
from aerobull_jax.control.attitude import AttitudeGains, attitude
from aerobull_jax.control.types import Measurement
from aerobull_jax.params import G, Params

OUT = os.path.join(os.path.dirname(__file__), "results", "stability_margins.json")
MD = os.path.join(os.path.dirname(__file__), "results", "stability_margins.md")
#: the robustness study's rotor-lag corners and the default (jobs.robust.RANGES, Params.motor_tau)
TAUS = (0.02, 0.03, 0.05)
DELAYS = (0, 1, 2, 3)


def pitch_gains(p: Params):
    """(K_R, K_W, K_I) of the pitch torque, from JAX's Jacobian of ``attitude`` at hover."""
    g = AttitudeGains()

    def tau_y(x):
        th, w, e = x
        R = jp.array([[jp.cos(th), 0.0, jp.sin(th)], [0.0, 1.0, 0.0], [-jp.sin(th), 0.0, jp.cos(th)]])
        meas = Measurement(p=jp.zeros(3), R=R, v=jp.zeros(3), omega=jp.array([0.0, w, 0.0]), alpha=jp.zeros(()),
                           l=jp.zeros(()), f_n=jp.zeros(()), q_arm=jp.zeros(2), qd_arm=jp.zeros(2), f_ee=jp.zeros(()))
        # dt -> 0 isolates the integral state's own gain (the update's dt enters as K_I T below)
        wrench, _ = attitude(g, p, meas, (jp.array([0.0, 0.0, p.m * G]), 0.0), jp.array([0.0, e, 0.0]), dt=0.0)
        return wrench[3]

    J = jax.jacfwd(tau_y)(jp.zeros(3))
    return -float(J[0]), -float(J[1]), -float(J[2])


def pitch_inertia(p: Params) -> float:
    """kg m^2, the whole vehicle's inertia about the pitch axis through its CoM (rigid, as built)."""
    b = model.build(p)
    m, d = b.mj_model, mujoco.MjData(b.mj_model)
    d.qpos[:] = model.stowed_qpos(b, p)
    mujoco.mj_kinematics(m, d)
    bodies = range(1, m.nbody)
    mass = np.array([m.body_mass[i] for i in bodies])
    com = sum(mass[k] * d.xipos[i] for k, i in enumerate(bodies)) / mass.sum()
    I = np.zeros((3, 3))
    for k, i in enumerate(bodies):
        Rb = d.ximat[i].reshape(3, 3)
        r = d.xipos[i] - com
        I += Rb @ np.diag(m.body_inertia[i]) @ Rb.T + mass[k] * (r @ r * np.eye(3) - np.outer(r, r))
    return float(I[1, 1])


def margins(Kr, Kw, Ki, I, tau, T, d, points=20000):
    """(phase margin deg, gain margin dB, crossover rad/s) of the discrete loop."""
    # states (theta, omega, torque); input the torque command; exact ZOH over T
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / I], [0.0, 0.0, -1.0 / tau]]) if tau > 0 else None
    if tau > 0:
        Bc = np.array([[0.0], [0.0], [1.0 / tau]])
        M = scipy.linalg.expm(np.block([[A, Bc], [np.zeros((1, 4))]]) * T)
        Ad, Bd = M[:3, :3], M[:3, 3:]
    else:
        Ad = np.array([[1.0, T], [0.0, 1.0]])
        Bd = np.array([[T * T / (2 * I)], [T / I]])
    n = Ad.shape[0]
    w = np.logspace(-1, np.log10(np.pi / T * 0.999), points)
    z = np.exp(1j * w * T)
    L = np.empty_like(z)
    for k, zk in enumerate(z):
        x = np.linalg.solve(zk * np.eye(n) - Ad, Bd)[:, 0]
        L[k] = ((Kr + Ki * T * zk / (zk - 1.0)) * x[0] + Kw * x[1]) * zk ** (-d)
    mag, ph = np.abs(L), np.unwrap(np.angle(L))
    # low frequencies: the integral over a double integrator, -270 deg; the PD's lead lifts the
    # phase above -180 deg in the middle, and the lag, the hold and the delay take it down again
    ph = ph - 2 * np.pi * np.round((ph[0] + 1.5 * np.pi) / (2 * np.pi))
    cross = np.flatnonzero((mag[:-1] >= 1) & (mag[1:] < 1))
    pm = float(np.degrees(np.pi + ph[cross[0]])) if len(cross) else float("nan")
    wc = float(w[cross[0]]) if len(cross) else float("nan")
    # the gain margin: where the phase falls through -180 deg again, above the middle band; None
    # where it never rises above -180 deg (no gain makes the loop stable)
    pc = np.flatnonzero((ph[:-1] > -np.pi) & (ph[1:] <= -np.pi))
    if len(pc):
        gm = float(-20 * np.log10(mag[pc[0]]))
    else:
        gm = None if ph.max() <= -np.pi else float("inf")
    return pm, gm, wc


def against_the_study(path, Kr, Kw, Ki, I, p: Params):
    """The prediction against a robustness study's table (``aerobull robust``): the share of
    samples that failed before self-displacement (approach or press: free flight and the press,
    where nothing but the attitude loop holds the vehicle) by predicted phase margin. On the
    single-rate stack the loop reads the study's delay (ms, applied in whole ticks, ``axes``); on
    the two-rate stack it reads the IMU, ``Env``'s default delay, and the motion capture's delay
    is outside it. Each sample takes the margin of its delay and of the nearest millisecond of lag.
    Returns (stack name, rows)."""
    from aerobull_jax import axes, sim

    with np.load(path) as z:
        t = {k: z[k] for k in ("motor_tau", "delay", "fail_cause", "fail_phase")}
    with open(os.path.join(os.path.dirname(path), "summary.json")) as f:
        hz = (json.load(f).get("stack") or {}).get("attitude_hz", p.control_hz)
    two = hz == p.physics_hz
    T = p.dt if two else p.control_dt
    d = (np.full(len(t["delay"]), int(sim.Env.make().imu_delay)) if two
         else np.rint(t["delay"] / axes.TICK_MS).astype(int))
    taus = np.round(t["motor_tau"], 3)
    grid = {(tau, k): margins(Kr, Kw, Ki, I, tau, T, k, points=3000)[0]
            for tau in np.unique(taus) for k in np.unique(d)}
    pm = np.array([grid[(tau, k)] for tau, k in zip(taus, d)])
    early = (t["fail_cause"] > 0) & (t["fail_phase"] >= 0) & (t["fail_phase"] < 2)
    bands = (("< 0 (unstable)", pm < 0), ("0 to 10", (pm >= 0) & (pm < 10)), ("10 to 20", (pm >= 10) & (pm < 20)),
             (">= 20", pm >= 20))
    name = f"two-rate ({hz} Hz)" if two else f"single-rate ({hz} Hz)"
    return name, [{"phase_margin_deg": b, "samples": int(m.sum()),
                   "failed_before_sd": float(early[m].mean()) if m.any() else None} for b, m in bands]


def main():
    p = Params()
    Kr, Kw, Ki = pitch_gains(p)
    I = pitch_inertia(p)
    rows = []
    for stack, T, unit in (("single-rate (100 Hz)", p.control_dt, "control ticks of 10 ms"),
                           ("two-rate (500 Hz)", p.dt, "physics steps of 2 ms")):
        for tau in TAUS:
            for d in DELAYS:
                pm, gm, wc = margins(Kr, Kw, Ki, I, tau, T, d)
                rows.append({"stack": stack, "motor_tau_s": tau, "delay": d, "delay_unit": unit,
                             "phase_margin_deg": pm, "gain_margin_dB": gm, "crossover_rad_s": wc})
    lines = [f"# stability margins ({os.path.basename(__file__)})",
             f"Pitch: K_R {Kr:.3f} N m/rad, K_W {Kw:.3f} N m s/rad, K_I {Ki:.3f} N m/(rad s) (JAX's Jacobian of "
             f"control.attitude at hover); inertia {I:.4f} kg m^2 about the CoM.", "",
             "| stack | motor_tau [ms] | delay | phase margin [deg] | gain margin [dB] | crossover [rad/s] |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        gm = "none" if r["gain_margin_dB"] is None else f"{r['gain_margin_dB']:.1f}"
        lines.append(f"| {r['stack']} | {1e3 * r['motor_tau_s']:.0f} | {r['delay']} ({r['delay_unit']}) | "
                     f"{r['phase_margin_deg']:.1f} | {gm} | {r['crossover_rad_s']:.1f} |")
    study = os.path.join(os.path.dirname(__file__), "..", "figures", "robust", "sweep.npz")
    stack, check = against_the_study(study, Kr, Kw, Ki, I, p) if os.path.exists(study) else (None, None)
    if check:
        lines += ["", f"Against the robustness study (`figures/robust`, {stack}, its samples by their predicted "
                  "phase margin): the share that failed before self-displacement.", "",
                  "| phase margin [deg] | samples | failed before self-displacement |", "|---|---|---|"]
        for r in check:
            share = "-" if r["failed_before_sd"] is None else f"{r['failed_before_sd']:.3f}"
            lines.append(f"| {r['phase_margin_deg']} | {r['samples']} | {share} |")
    print("\n".join(lines))
    with open(MD, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        json.dump({"K_R": Kr, "K_W": Kw, "K_I": Ki, "pitch_inertia_kg_m2": I, "rows": rows,
                   "against_figures_robust": check, "study_stack": stack}, f, indent=2)


if __name__ == "__main__":
    from aerobull_jax import devices

    devices.fast_cpu_compile()  # before JAX starts, as the CLI does
    main()
