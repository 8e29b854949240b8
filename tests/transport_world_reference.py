"""The task-space transport world's step in NumPy, as it was before it was compiled: the
oracle of ``tests/test_transport_kernel.py`` (array arithmetic on (3,) vectors, NumPy's own
matrix products and norms)."""

from __future__ import annotations

import math

import numpy as np

from compliant.sim.transport import (
    GRAVITY,
    TransportLog,
    Variation,
    partner_plan,
    pregrasp,
    timeline,
)


def simulate_reference(scene, start, goal, controller, partner_variation=None):
    """:func:`compliant.sim.transport.simulate`'s log (without the judgement): x, ẋ, f, u,
    the object's pose, the partner's hand and force, the grasps, and ``steps``."""
    var = partner_variation or Variation()
    timing = timeline(scene, var)
    t = timing.times
    dt = scene.dt
    partner_path, partner_vel, lift = partner_plan(scene, start, goal, var)
    log = TransportLog.zeros(t, timing=timing)
    x = np.array(pregrasp(scene, start, -1.0), dtype=float)
    v, h, hv = np.zeros(3), pregrasp(scene, start, +1.0), np.zeros(3)
    p, pv = start.position.astype(float).copy(), np.zeros(3)
    yaw, w = float(start.yaw), 0.0
    closed, grip = [False, False], [np.zeros(3), np.zeros(3)]
    weight = np.array([0.0, 0.0, -scene.object_mass * GRAVITY])
    kg, dg, zero, done = scene.grasp_stiffness, scene.grasp_damping, np.zeros(3), 0
    for i in range(len(t)):
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        r_par, rates = scene.handle_offset * R[:, 0], w * R[:, 1]
        hr, hp = p - r_par, p + r_par
        hr_v, hp_v = pv - scene.handle_offset * rates, pv + scene.handle_offset * rates
        window = timing.t_grasp <= t[i] < timing.t_release
        for j, (hand, handle) in enumerate(((x, hr), (h, hp))):
            if not window:
                closed[j] = False
            elif not closed[j] and np.linalg.norm(hand - handle) < scene.grasp_capture:
                closed[j], grip[j] = True, R.T @ (hand - handle)
        f, fh, a_rob, a_par = zero, zero, zero, zero
        if closed[0]:
            anchor = R @ grip[0]
            a_rob = anchor - r_par
            spin = w * np.array([-anchor[1], anchor[0], 0.0])
            f = kg * (hr + anchor - x) + dg * (hr_v + spin - v)
        if closed[1]:
            anchor = R @ grip[1]
            a_par = anchor + r_par
            spin = w * np.array([-anchor[1], anchor[0], 0.0])
            fh = kg * (hp + anchor - h) + dg * (hp_v + spin - hv)
        if not (np.all(np.isfinite(x)) and np.abs(x).max() < 10.0 and np.abs(p).max() < 10.0):
            break
        done = i + 1
        u = np.asarray(controller(i, x, v, f), dtype=float)
        log.x[i], log.dx[i], log.f[i], log.u[i] = x, v, f, u
        log.object_position[i], log.object_yaw[i] = p, yaw
        log.partner[i], log.partner_force[i], log.grasped[i] = h, fh, closed
        force = weight - f - fh
        torque = (a_rob[1] * f[0] - a_rob[0] * f[1]) + (a_par[1] * fh[0] - a_par[0] * fh[1])
        depth = scene.table_height - p[2]
        if depth > 0:
            normal = max(0.0, scene.table_stiffness * depth - scene.table_damping * pv[2])
            force = force + np.array(
                [-scene.table_friction * pv[0], -scene.table_friction * pv[1], normal]
            )
            torque -= scene.table_yaw_friction * w
        partner_force = (
            scene.partner_stiffness * (partner_path[i] - h)
            + scene.partner_damping * (partner_vel[i] - hv)
            + np.array([0.0, 0.0, lift[i]])
            + fh
        )
        v = v + dt * (u + f)
        x = x + dt * v
        hv = hv + dt * partner_force / scene.partner_mass
        h = h + dt * hv
        pv = pv + dt * force / scene.object_mass
        p = p + dt * pv
        w = w + dt * torque / scene.yaw_inertia
        yaw = yaw + dt * w
    log.steps = done
    return log
