"""The level-tray world's step in NumPy, as it was before it was compiled: the oracle of
``tests/test_tray_kernel.py`` (scalar quaternion helpers, NumPy's matrix products and
``numpy.linalg.solve``)."""

from __future__ import annotations

import math

import numpy as np

from compliant.manifolds import quat_conjugate
from compliant.sim.tray_world import (
    DEMO_FORCE,
    DEMO_LEVER,
    Controller,
    PartnerVariation,
    TrayLog,
    TrayPose,
    TrayScene,
    _qconj,
    _qlog,
    _qmul,
    hand_target,
    partner_plan,
)


def _cross(a, b) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _qexp(v) -> np.ndarray:
    h = 0.5 * math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    k = 0.5 * (1.0 - h * h / 6.0) if h < 1e-8 else 0.5 * math.sin(h) / h
    return np.array([math.cos(h), k * v[0], k * v[1], k * v[2]])


def _qmat(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def simulate_reference(
    scene: TrayScene,
    start: TrayPose,
    goal: TrayPose,
    controller: Controller,
    partner: PartnerVariation | None = None,
) -> TrayLog:
    """:func:`compliant.sim.tray_world.simulate` in NumPy, as it was before it was compiled."""
    var = partner or PartnerVariation()
    t = scene.times
    dt = scene.dt
    grip_p, grip_v, q_p, omega_p, lift = partner_plan(scene, start, goal, var)
    s = scene.progress
    log = TrayLog.zeros(t)
    x, q = hand_target(scene, start)
    x, q = x.astype(float), q.astype(float)
    v, w = np.zeros(3), np.zeros(3)
    J_body = scene.inertia
    lever = scene.lever
    g_conj = quat_conjugate(scene.grasp_quaternion())
    kp, dp = scene.partner_stiffness, scene.partner_damping
    kr, dr = scene.partner_rot_stiffness, scene.partner_rot_damping
    zeta = np.empty(19)
    for i in range(len(t)):
        R = _qmat(q)
        q_tray = _qmul(q, g_conj)
        R_tray = _qmat(q_tray)
        r = R_tray @ lever  # hand → partner's grip
        h, hv = x + r, v + _cross(w, r)
        F_p = kp * (grip_p[i] - h) + dp * (grip_v[i] - hv)
        F_p[2] += lift[i]
        tau_p = kr * _qlog(_qmul(q_p[i], _qconj(q_tray))) + dr * (omega_p[i] - w)
        f_dem = DEMO_FORCE * math.sin(math.pi * s[i])
        f = f_dem + F_p
        tau = _cross(R @ DEMO_LEVER, f_dem) + tau_p + _cross(r, F_p)
        tilt_i = math.acos(min(1.0, max(-1.0, R_tray[2, 2])))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(q)) and np.abs(x).max() < 10.0):
            log.failure.append(
                f"stopped at t = {t[i]:.3f} s: the state left a 10 m box or became non-finite"
            )
            break
        zeta[:3], zeta[3:7], zeta[7:10], zeta[10:13], zeta[13:16], zeta[16:] = x, q, v, w, f, tau
        u = np.asarray(controller(i, zeta), dtype=float)
        log.x[i], log.dx[i], log.q[i], log.omega[i] = x, v, q, w
        log.f[i], log.torque[i], log.u[i] = f, tau, u
        log.partner_force[i], log.partner_torque[i] = F_p, tau_p
        log.tilt[i] = tilt_i
        log.yaw[i] = math.atan2(R_tray[1, 0], R_tray[0, 0])
        log.steps = i + 1
        if tilt_i > scene.max_tilt:
            log.failure.append(
                f"the tray tilted by {np.rad2deg(tilt_i):.0f}° at t = {t[i]:.3f} s (limit "
                f"{np.rad2deg(scene.max_tilt):.0f}°): the load slid off"
            )
            break
        # Semi-implicit Euler: velocities first, then the pose with the new velocities.
        J = R @ J_body @ R.T
        v = v + dt * (u[:3] + f)
        w = w + dt * np.linalg.solve(J, u[3:] + tau - _cross(w, J @ w))
        x = x + dt * v
        q = _qmul(_qexp(w * dt), q)
        q /= math.sqrt(q @ q)
    return log
