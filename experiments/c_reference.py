"""The peer for the throughput benchmark: Task 1 on the MuJoCo C engine, with NumPy controllers.

This is the closed loop that a user of the C engine writes: the same mission, the
cascade (impedance, SO(3) attitude, allocation), seed eq. (5) and the arm's PD, in
NumPy, called from Python at 100 Hz, with ``mujoco.mj_step`` in between. It is a
port of ``aerobull_jax.control`` and ``aerobull_jax.tasks.task1``, written for
speed on the CPU. ``check_against_jax()`` proves that it commands the same thing
(tests/test_c_reference.py).

    python experiments/c_reference.py  # steps/s of one process
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from aerobull_jax import model as model_mod
from aerobull_jax import sim
from aerobull_jax.control.cascade import CascadeState, Gains
from aerobull_jax.control.observer import ObserverState
from aerobull_jax.control.self_displacement import SelfDisplacementState
from aerobull_jax.params import G, Params
from aerobull_jax.tasks import task1
from aerobull_jax.tasks.base import PolicyParams


class NumpyTask1:
    """Task 1's policy tick in NumPy. State is a small dict of floats and arrays."""

    def __init__(self, p: Params, gains: Gains, cfg: task1.Task1Config, arm, idx, nu):
        f = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731
        self.p, self.idx, self.nu = p, idx, nu
        gi, ga, gs, gm = gains.impedance, gains.attitude, gains.sd, gains.arm
        self.K, self.D, self.K_iz, self.iz_max = f(gi.K), f(gi.D), float(gi.K_iz), float(gi.iz_max)
        self.K_R, self.K_W, self.K_I, self.i_max, self.J = (f(ga.K_R), f(ga.K_W), f(ga.K_I),
                                                            float(ga.i_max), f(ga.J))
        self.k_a, self.k_ai = float(gs.k_alpha), float(gs.k_alpha_i)
        self.f_c, self.t_c = float(gs.f_contact), float(gs.t_contact)
        self.omega, self.zeta, self.tau_max = float(gm.omega), float(gm.zeta), float(gm.tau_max)
        self.cfg = {k: f(getattr(cfg, k)) for k in ("p0", "gap", "t_approach", "t_press", "t_stable",
                                                     "f_push", "t_sd", "t_return", "yaw", "l_fixed")}
        self.L1, self.L2, self.m_link, self.m_tool = (float(arm.L1), float(arm.L2), float(arm.m_link),
                                                      float(arm.m_tool))
        L, W, h, k = p.L, p.W, p.h_r, p.k_tau
        self._A_const = (W, h, k, L)
        self.stow = np.array([p.q_stow1, p.q_stow2])

    @staticmethod
    def zero():
        return dict(phase=0, t_sd_start=0.0, t_contact=0.0, z_int=0.0, e_int=np.zeros(3), alpha_ref=0.0,
                    sd_e_int=0.0, sd_t_contact=0.0, l_ref=0.0)

    def __call__(self, t, qpos, qvel, f_tip, f_ee, st):
        p, c, i = self.p, self.cfg, self.idx
        dt = p.control_dt
        r, w = i.qpos_root, i.qvel_root
        pos, q, v, om = qpos[r:r + 3], qpos[r + 3:r + 7], qvel[w:w + 3], qvel[w + 3:w + 6]
        R = _quat_to_mat(q)
        alpha, l = qpos[i.qpos_tilt], qpos[i.qpos_plate]
        f_n = max(-f_tip[0], 0.0)
        q_arm, qd_arm = qpos[i.qpos_arm:i.qpos_arm + 2], qvel[i.qvel_arm:i.qvel_arm + 2]
        # --- mission (task1.reference)
        x_contact = p.x_wall - p.x_tip
        p_pre = np.array([x_contact - c["gap"], c["p0"][1], c["p0"][2]])
        s = min(max(t / c["t_approach"], 0.0), 1.0)
        mj, dmj = s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2
        pressing = st["phase"] >= task1.PRESS
        if pressing:
            ramp = min(max((t - c["t_approach"]) / c["t_press"], 0.0), 1.0)
            depth = c["gap"] + c["f_push"] / self.K[0]
            p_ref, v_ref = p_pre + np.array([depth * ramp, 0.0, 0.0]), np.zeros(3)
        else:
            p_ref = c["p0"] + mj * (p_pre - c["p0"])
            v_ref = dmj / c["t_approach"] * (p_pre - c["p0"])
        t_contact = st["t_contact"] + dt if f_n > self.f_c else 0.0
        stable = t >= c["t_approach"] + c["t_press"] and t_contact >= c["t_stable"]
        phase = st["phase"]
        go = ((phase == task1.APPROACH and t >= c["t_approach"]) or (phase == task1.PRESS and stable))
        t_sd_start = st["t_sd_start"]
        if phase == task1.PRESS and stable:
            t_sd_start = t
        phase = phase + int(go)
        if phase == task1.SELF_DISPLACE and st["phase"] == task1.SELF_DISPLACE and t >= t_sd_start + c["t_sd"]:
            phase += 1
        sd_enable, home = phase == task1.SELF_DISPLACE, phase == task1.RETURN
        # --- impedance
        e = p_ref - pos
        F = self.K * e + self.D * (v_ref - v)
        z_int = min(max(st["z_int"] + self.K_iz * e[2] * dt, -self.iz_max), self.iz_max)
        F[2] += p.m * G + z_int
        # --- attitude (level pitch, roll for F_y)
        yaw = float(c["yaw"])
        cy, sy = math.cos(yaw), math.sin(yaw)
        Fy = -sy * F[0] + cy * F[1]
        Fz = max(F[2], 1e-3)
        phi = 0.0 if Fy * Fy + Fz * Fz < 1e-12 else math.atan2(-Fy, Fz)
        cp, sp = math.cos(phi), math.sin(phi)
        Rd = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
            [[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
        S = Rd.T @ R - R.T @ Rd
        e_R = 0.5 * np.array([S[2, 1], S[0, 2], S[1, 0]])
        lim = self.i_max / np.maximum(self.K_I, 1e-6)
        e_int = np.clip(st["e_int"] + e_R * dt, -lim, lim)
        tau = -self.K_R * e_R - self.K_W * om - self.K_I * e_int + np.cross(om, self.J * om)
        fb = R.T @ F
        wrench = np.array([fb[0], fb[2], tau[0], tau[1], tau[2]])
        # --- allocation (control.allocation.allocation_matrix)
        W, h, k, L = self._A_const
        d = p.m_S / p.m * l
        A = np.array([[0, 0, 1, 0, 0], [1, 1, 0, 0, 0], [0, 0, 0, W, 0], [-(L - d), L + d, h, 0, 0],
                      [0, 0, 0, 0, 4 * k]], dtype=np.float64)
        # the back pairs take yaw at the tilt last sent to the servo (control.allocation.back_yaw)
        b_y = -W * math.sin(st["alpha_ref"])
        Y_b = b_y * wrench[4] / (16 * k * k + b_y * b_y)
        wrench = wrench + np.array([0.0, 0.0, -W * math.cos(st["alpha_ref"]) * Y_b, 0.0, -b_y * Y_b])
        F_f, V_b, H, F_roll, delta = np.linalg.solve(A, wrench)
        a_cmd = 0.0 if H * H + V_b * V_b < 1e-9 else math.atan2(H, V_b)
        a_cmd = min(max(a_cmd, p.alpha_min), p.alpha_max)
        T_b = max(H * math.sin(a_cmd) + V_b * math.cos(a_cmd), 0.0)
        F_f = F_f + V_b - T_b * math.cos(a_cmd)
        back, y = 0.25 * T_b, 0.25 * Y_b
        Fl, Fr = 0.5 * (F_f + F_roll), 0.5 * (F_f - F_roll)
        thrust = np.clip([0.5 * Fr - delta, 0.5 * Fl + delta, back + y, back - y, back - y, 0.5 * Fr + delta,
                          0.5 * Fl - delta, back + y], 0.0, p.u_max)
        step = p.alpha_rate * dt
        alpha_ref = st["alpha_ref"] + min(max(a_cmd - st["alpha_ref"], -step), step)
        # --- self-displacement, eq. (5)
        sd_tc = st["sd_t_contact"] + dt if f_n > self.f_c else 0.0
        active = sd_enable and sd_tc >= self.t_c and not home
        ea = p.alpha_max - alpha
        l_raw = self.k_a * ea + self.k_ai * st["sd_e_int"]
        winding = (l_raw >= p.l_max and ea > 0) or (l_raw <= 0.0 and ea < 0)
        sd_e = st["sd_e_int"] + ea * dt if active and not winding else st["sd_e_int"]
        if home:
            sd_e = 0.0
        if c["l_fixed"] >= 0:
            l_raw = float(c["l_fixed"])
        l_cmd = min(max(l_raw, 0.0), p.l_max) if active else 0.0
        lstep = p.l_rate * dt
        l_ref = st["l_ref"] + min(max(l_cmd - st["l_ref"], -lstep), lstep)
        # --- arm: joint PD to the stowed pose, with gravity compensation
        tau_arm = self._arm_pd(q_arm, qd_arm, R)
        ctrl = np.zeros(self.nu)
        ctrl[list(i.act_rotor)] = thrust
        ctrl[i.act_tilt], ctrl[i.act_plate] = alpha_ref, l_ref
        ctrl[list(i.act_arm)] = tau_arm
        new = dict(phase=phase, t_sd_start=t_sd_start, t_contact=t_contact, z_int=z_int, e_int=e_int,
                   alpha_ref=alpha_ref, sd_e_int=sd_e, sd_t_contact=sd_tc, l_ref=l_ref)
        return ctrl, new

    def _arm_pd(self, q, qd, R):
        L1, L2, ml, mt = self.L1, self.L2, self.m_link, self.m_tool
        gb = R.T @ np.array([0.0, 0.0, -G])
        hold = -np.array([gb[0], gb[2]])
        q1, q12 = q[0], q[0] + q[1]
        d1 = np.array([-math.sin(q1), -math.cos(q1)])
        d2 = np.array([-math.sin(q12), -math.cos(q12)])
        J1 = np.stack([0.5 * L1 * d1, np.zeros(2)], axis=1)
        J2 = np.stack([L1 * d1 + 0.5 * L2 * d2, 0.5 * L2 * d2], axis=1)
        J3 = np.stack([L1 * d1 + L2 * d2, L2 * d2], axis=1)
        tau_g = ml * J1.T @ hold + ml * J2.T @ hold + mt * J3.T @ hold
        elbow = L1 * np.array([math.cos(q1), -math.sin(q1)])
        ee = elbow + L2 * np.array([math.cos(q12), -math.sin(q12)])
        mid2 = elbow + 0.5 * (ee - elbow)
        M = np.array([ml * (0.5 * L1) ** 2 + ml * mid2 @ mid2 + mt * ee @ ee,
                      ml * (0.5 * L2) ** 2 + mt * L2 ** 2]) + 1e-4
        tau = self.omega ** 2 * M * (self.stow - q) - 2 * self.zeta * self.omega * M * qd + tau_g
        return np.clip(tau, -self.tau_max, self.tau_max)


def _quat_to_mat(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


#: The peer models the first round's idealized vehicle: no rotor lag, exact sensing, a tip
#: load cell for the contact gate (the momentum observer and the noise are JAX-only), on the
#: seed's single-rate stack (the attitude loop at the controller's 100 Hz; the default is two-rate).
IDEAL = Params(attitude_hz=100).ideal()


def run(mu: float = 0.5, seconds: float = 2.0, params: Params = IDEAL) -> dict:
    """One Task 1 run on the C engine with the NumPy controllers; returns steps/s and the end state."""
    built = model_mod.build(params, model_mod.Variant(mu=mu))
    m = built.mj_model
    d = mujoco.MjData(m)
    cfg = task1.Task1Config()
    d.qpos[:] = task1.initial_qpos(built, cfg, params)
    mujoco.mj_forward(m, d)
    pol = NumpyTask1(params, Gains().with_gate(load_cell=True), cfg,
                     task1.arm_model(params, model_mod.Variant(mu=mu)), built.idx, m.nu)
    pairs = [{m.geom(a).id, m.geom(b).id} for a, b in sim.WALL_CONTACTS]
    st = pol.zero()
    ticks = int(round(seconds * params.control_hz))
    t0 = time.perf_counter()
    for k in range(ticks):
        f_tip, f_ee = sim.wall_forces_c(m, d, pairs)
        ctrl, st = pol(k * params.control_dt, d.qpos, d.qvel, f_tip, f_ee, st)
        d.ctrl[:] = ctrl
        for _ in range(params.substeps):
            mujoco.mj_step(m, d)
    el = time.perf_counter() - t0
    steps = ticks * params.substeps
    return {"steps": steps, "seconds": el, "steps_per_s": steps / el, "qpos": d.qpos.copy(), "state": st}


def check_against_jax(n: int = 200, seed: int = 0, params: Params = IDEAL) -> float:
    """Largest |ctrl difference| between this port and the JAX policy over random states."""
    import jax
    import jax.numpy as jp

    built = model_mod.build(params)
    m = built.mj_model
    cfg = task1.Task1Config()
    gains = Gains().with_gate(load_cell=True)
    arm = task1.arm_model(params, model_mod.Variant())
    pol_np = NumpyTask1(params, gains, cfg, arm, built.idx, m.nu)
    pol_jx = jax.jit(task1.make_policy(built.idx, m.nu))
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        qpos = task1.initial_qpos(built, cfg, params)
        qpos[:3] += rng.normal(0, [0.3, 0.05, 0.05])
        qpos[3:7] = _unit(np.array([1.0, *rng.normal(0, 0.05, 3)]))
        qpos[built.idx.qpos_tilt] = rng.uniform(-0.2, 1.5)
        qpos[built.idx.qpos_plate] = rng.uniform(0, 0.3)
        qvel = rng.normal(0, 0.1, m.nv)
        f_tip = np.array([-rng.uniform(0, 12), 0.0, rng.normal(0, 1)])
        t = float(rng.uniform(0, 20))
        phase = int(rng.integers(0, 4))
        st_np = dict(NumpyTask1.zero(), phase=phase, t_contact=rng.uniform(0, 1), l_ref=rng.uniform(0, 0.3),
                     sd_e_int=rng.uniform(0, 3), sd_t_contact=rng.uniform(0, 1), alpha_ref=rng.uniform(0, 1.5),
                     t_sd_start=min(t, 5.0))
        ctrl_np, _ = pol_np(t, qpos, qvel, f_tip, np.zeros(3), st_np)
        st_jx = task1.Task1State(
            phase=jp.asarray(phase, jp.int32), t_sd_start=jp.asarray(st_np["t_sd_start"]),
            t_contact=jp.asarray(st_np["t_contact"]),
            cascade=CascadeState(
                z_int=jp.asarray(0.0), e_int=jp.zeros(3), alpha_ref=jp.asarray(st_np["alpha_ref"]),
                sd=SelfDisplacementState(e_int=jp.asarray(st_np["sd_e_int"]),
                                               t_contact=jp.asarray(st_np["sd_t_contact"]),
                                               l_ref=jp.asarray(st_np["l_ref"])),
                obs=ObserverState.zero(), thrust_prev=jp.zeros(8)))
        meas = sim.measure(built.idx, jp.asarray(qpos), jp.asarray(qvel), jp.asarray(f_tip), jp.zeros(3))
        ctrl_jx, _, _ = pol_jx(PolicyParams(gains, cfg, arm), params, jp.asarray(t), meas, st_jx)
        worst = max(worst, float(np.max(np.abs(ctrl_np - np.asarray(ctrl_jx)))))
    return worst


def _unit(q):
    return q / np.linalg.norm(q)


if __name__ == "__main__":
    print(f"max |ctrl(NumPy) - ctrl(JAX)| over random states: {check_against_jax():.2e}")
    r = run()
    print(f"MuJoCo C + NumPy, one process: {r['steps_per_s']:,.0f} steps/s ({r['steps']} steps)")
