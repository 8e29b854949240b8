"""Compiled per-step work of the transport scene on the arm (issue 21, item 5).

A step of :func:`~compliant.sim.arm_transport.simulate_on_arm` besides the law and MuJoCo is
some forty operations on 3-vectors (the two grasps' spring–dampers, the wrist sensor's
wrench); in NumPy each costs a microsecond of call overhead, which made them the largest part
of the step. These functions do the same arithmetic, in the same order, in loops compiled by
Numba on MuJoCo's own arrays (``MjData`` fields passed whole, with the indices of the bodies,
sites and joints), so a step allocates nothing. Numba is imported with this module, and this
module only where a scene is built.
"""

from __future__ import annotations

import math

from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)


@njit(cache=True)
def _cross_into(a0, a1, a2, b0, b1, b2, out) -> None:
    out[0] = a1 * b2 - a2 * b1
    out[1] = a2 * b0 - a0 * b2
    out[2] = a0 * b1 - a1 * b0


@njit(cache=True)
def wrist_wrench(site_xmat, site_xpos, sensordata, gravity, tool_mass, ids, about_grip, out):
    """The F/T sensor's reading as the wrench (6,) the environment exerts on the tool, world
    frame (:meth:`~compliant.sim.arm_transport.ArmTransportWorld.wrist_wrench`).

    ``ids`` = (flange site, grip site, force sensor address, torque sensor address).
    ``out[:3] = −R s_f − m g``, ``out[3:] = −R s_t``, and about the grip point
    ``out[3:] −= (x_grip − x_flange) × out[:3]``.
    """
    fl, gr, fa, ta = ids[0], ids[1], ids[2], ids[3]
    R = site_xmat[fl]
    for r in range(3):
        sf = R[3 * r] * sensordata[fa] + R[3 * r + 1] * sensordata[fa + 1]
        sf += R[3 * r + 2] * sensordata[fa + 2]
        st = R[3 * r] * sensordata[ta] + R[3 * r + 1] * sensordata[ta + 1]
        st += R[3 * r + 2] * sensordata[ta + 2]
        out[r] = -sf - tool_mass * gravity[r]
        out[3 + r] = -st
    if about_grip:
        l0 = site_xpos[gr, 0] - site_xpos[fl, 0]
        l1 = site_xpos[gr, 1] - site_xpos[fl, 1]
        l2 = site_xpos[gr, 2] - site_xpos[fl, 2]
        c0 = l1 * out[2] - l2 * out[1]
        c1 = l2 * out[0] - l0 * out[2]
        c2 = l0 * out[1] - l1 * out[0]
        out[3] -= c0
        out[4] -= c1
        out[5] -= c2


@njit(cache=True)
def grasp_wrenches(
    xmat,
    xpos,
    xipos,
    qpos,
    qvel,
    site_xpos,
    site_xmat,
    grip_vel,
    closed,
    anchor,
    ids,
    gains,
    xfrc,
    forces,
) -> None:
    """The grasps' forces and torques of the current state into ``xfrc`` (nbody, 6)
    (:meth:`~compliant.sim.arm_transport.ArmTransportWorld._apply_grasps`).

    Parameters
    ----------
    xmat, xpos, xipos, qpos, qvel, site_xpos, site_xmat : MjData's arrays
    grip_vel : (6,)
        The grip site's velocity [ω; v], world frame (``mj_objectVelocity``).
    closed : (2,) bool
        Robot's and partner's grasp closed.
    anchor : (2, 3)
        Grasp rest offsets in the object frame [m].
    ids : (8,) int
        Object body, its free joint's dof address, grip site, flange site, tool body,
        partner body, the partner's qpos and dof addresses.
    gains : (4,)
        Grasp stiffness [N/m] and damping [N s/m], tilt stiffness [N m/rad] and damping
        [N m s/rad].
    xfrc : (nbody, 6)
        Out: zeroed, then the grasps' wrenches.
    forces : (2, 3)
        Out: each grasp's spring–damper force on its hand [N] (zero when open).
    """
    xfrc[:, :] = 0.0
    forces[:, :] = 0.0
    if not (closed[0] or closed[1]):
        return
    ob, ov, grip, fl, tool, partner, pq, pv = (
        ids[0],
        ids[1],
        ids[2],
        ids[3],
        ids[4],
        ids[5],
        ids[6],
        ids[7],
    )
    kg, dg, kt, dt = gains[0], gains[1], gains[2], gains[3]
    R = xmat[ob]
    p0, p1, p2 = xpos[ob, 0], xpos[ob, 1], xpos[ob, 2]
    v0, v1, v2 = qvel[ov], qvel[ov + 1], qvel[ov + 2]
    wl0, wl1, wl2 = qvel[ov + 3], qvel[ov + 4], qvel[ov + 5]
    w0 = R[0] * wl0 + R[1] * wl1 + R[2] * wl2  # free joint: angular velocity is local
    w1 = R[3] * wl0 + R[4] * wl1 + R[5] * wl2
    w2 = R[6] * wl0 + R[7] * wl1 + R[8] * wl2
    z0, z1, z2 = R[2], R[5], R[8]
    c = forces[0].copy()  # scratch (3,), zero
    for j in range(2):
        if not closed[j]:
            continue
        a0, a1, a2 = anchor[j, 0], anchor[j, 1], anchor[j, 2]
        r0 = R[0] * a0 + R[1] * a1 + R[2] * a2
        r1 = R[3] * a0 + R[4] * a1 + R[5] * a2
        r2 = R[6] * a0 + R[7] * a1 + R[8] * a2
        _cross_into(w0, w1, w2, r0, r1, r2, c)
        av0, av1, av2 = v0 + c[0], v1 + c[1], v2 + c[2]
        if j == 0:
            h0, h1, h2 = site_xpos[grip, 0], site_xpos[grip, 1], site_xpos[grip, 2]
            hv0, hv1, hv2 = grip_vel[3], grip_vel[4], grip_vel[5]
            hw0, hw1, hw2 = grip_vel[0], grip_vel[1], grip_vel[2]
            F = site_xmat[fl]
            u0, u1, u2 = -F[2], -F[5], -F[8]  # the tool points down
            body = tool
        else:
            h0, h1, h2 = qpos[pq], qpos[pq + 1], qpos[pq + 2]
            hv0, hv1, hv2 = qvel[pv], qvel[pv + 1], qvel[pv + 2]
            hw0, hw1, hw2 = 0.0, 0.0, 0.0
            u0, u1, u2 = 0.0, 0.0, 1.0
            body = partner
        f0 = kg * (p0 + r0 - h0) + dg * (av0 - hv0)  # on the hand
        f1 = kg * (p1 + r1 - h1) + dg * (av1 - hv1)
        f2 = kg * (p2 + r2 - h2) + dg * (av2 - hv2)
        e0, e1, e2 = hw0 - w0, hw1 - w1, hw2 - w2
        s = e0 * z0 + e1 * z1 + e2 * z2
        e0, e1, e2 = e0 - s * z0, e1 - s * z1, e2 - s * z2  # free about the handle's axis
        _cross_into(z0, z1, z2, u0, u1, u2, c)
        t0, t1, t2 = kt * c[0] + dt * e0, kt * c[1] + dt * e1, kt * c[2] + dt * e2
        xfrc[body, 0] += f0
        xfrc[body, 1] += f1
        xfrc[body, 2] += f2
        _cross_into(h0 - xipos[body, 0], h1 - xipos[body, 1], h2 - xipos[body, 2], f0, f1, f2, c)
        xfrc[body, 3] += c[0] - t0
        xfrc[body, 4] += c[1] - t1
        xfrc[body, 5] += c[2] - t2
        xfrc[ob, 0] -= f0
        xfrc[ob, 1] -= f1
        xfrc[ob, 2] -= f2
        _cross_into(r0, r1, r2, -f0, -f1, -f2, c)
        xfrc[ob, 3] += c[0] + t0
        xfrc[ob, 4] += c[1] + t1
        xfrc[ob, 5] += c[2] + t2
        forces[j, 0], forces[j, 1], forces[j, 2] = f0, f1, f2


@njit(cache=True)
def in_box(x, p, half) -> bool:
    """Whether the hand ``x`` and the object ``p`` (3,) are finite and inside the box
    |·|∞ < ``half`` [m] (the loop's stop test)."""
    s = 0.0
    for r in range(3):
        s += x[r] * x[r]
    t = 0.0
    for r in range(3):
        t += p[r] * p[r]
    if not math.isfinite(s + t):
        return False
    inside = True
    for r in range(3):
        inside = inside and abs(x[r]) < half and abs(p[r]) < half
    return inside


@njit(cache=True)
def saturate(tau, limits, counts) -> bool:
    """Clip ``tau`` (n,) to ±``limits`` in place, adding one to ``counts`` (n,) for each joint
    clipped; whether any was."""
    any_over = False
    for i in range(tau.shape[0]):
        if abs(tau[i]) > limits[i]:
            counts[i] += 1
            any_over = True
    if any_over:
        for i in range(tau.shape[0]):
            tau[i] = min(max(tau[i], -limits[i]), limits[i])
    return any_over


@njit(cache=True)
def sense(d_arrays, ids, consts, grip_vel, partner_ref, rows, wrench, partner_force):
    """What a step of the loop reads of the state, into the log's rows (issue 21 item 5).

    Parameters
    ----------
    d_arrays : tuple
        MjData's site_xpos, site_xmat, xpos, xmat, qpos, qvel and sensordata.
    ids : (7,) int
        Flange site, grip site, force and torque sensor addresses (as :func:`wrist_wrench`),
        object body, the partner's qpos and dof addresses.
    consts : (15,)
        Gravity (3,), the tool's mass [kg], the partner's stiffness [N/m] and damping
        [N s/m], and the flange's desired rotation (9,, row-major).
    grip_vel : (6,)
        The grip site's [ω; v] (``mj_objectVelocity``).
    partner_ref : tuple
        The partner's planned position (3,), velocity (3,) and lifting force [N] at the step.
    rows : tuple
        Out: the hand point x (3,), its velocity (3,), the sensed force f (3,), the object's
        position (3,) and the partner's hand (3,).
    wrench, partner_force : (6,), (3,)
        Out: the wrist wrench about the grip point (:func:`wrist_wrench`) and the partner's
        own force ``k_p (x_p − h) + c_p (ẋ_p − ḣ) + [0, 0, lift]``.

    Returns
    -------
    ok : bool
        The hand and the object finite and within 10 m (:func:`in_box`).
    yaw, tilt, angle : float
        The object's raw yaw atan2(R₁₀, R₀₀) and tilt acos(R₂₂) [rad], and the angle between
        the flange's rotation and the desired one [rad].
    """
    site_xpos, site_xmat, xpos, xmat, qpos, qvel, sensordata = d_arrays
    x, dx, f, p_obj, h = rows
    fl, grip, ob, pq, pv = ids[0], ids[1], ids[4], ids[5], ids[6]
    wrist_wrench(site_xmat, site_xpos, sensordata, consts[0:3], consts[3], ids, True, wrench)
    for r in range(3):
        x[r] = site_xpos[grip, r]
        dx[r] = grip_vel[3 + r]
        f[r] = wrench[r]
        p_obj[r] = xpos[ob, r]
        h[r] = qpos[pq + r]
    path, vel, lift = partner_ref
    kp, kd = consts[4], consts[5]
    for r in range(3):
        partner_force[r] = kp * (path[r] - h[r]) + kd * (vel[r] - qvel[pv + r])
    partner_force[2] += lift
    R = xmat[ob]
    yaw = math.atan2(R[3], R[0])
    tilt = math.acos(max(-1.0, min(1.0, R[8])))
    F = site_xmat[fl]
    s = 0.0
    for k in range(9):
        s += consts[6 + k] * F[k]
    angle = math.acos(max(-1.0, min(1.0, 0.5 * (s - 1.0))))
    return in_box(x, p_obj, 10.0), yaw, tilt, angle


@njit(cache=True)
def arm_block(jp, jr, M_full, n, J, M) -> None:
    """The arm's part of the scene's Jacobian rows (3, nv) each and mass matrix (nv, nv):
    ``J`` (6, n) ← [jp; jr][:, :n] and ``M`` (n, n) ← M_full[:n, :n] (the arm's joints are the
    scene's first n degrees of freedom)."""
    for c in range(n):
        for r in range(3):
            J[r, c] = jp[r, c]
            J[3 + r, c] = jr[r, c]
        for r in range(n):
            M[r, c] = M_full[r, c]


@njit(cache=True)
def rows_times(jp, jr, qd, n, out) -> None:
    """``out`` (6,) ← [jp; jr][:, :n] q̇[:n]: J̇ q̇ from ``mj_jacDot``'s rows."""
    for r in range(3):
        s = 0.0
        t = 0.0
        for c in range(n):
            s += jp[r, c] * qd[c]
            t += jr[r, c] * qd[c]
        out[r] = s
        out[3 + r] = t
