"""Compiled step of the task-space transport world (:func:`compliant.sim.transport.simulate`).

The world's per-step physics — the object's pose and rates, the two grasps' springs, the table,
the partner's impedance hand, the semi-implicit Euler step — in one compiled call per step
around the controller, which stays a Python callable. In NumPy the step was some sixty
operations on arrays of three, ~60 µs; the transport experiment runs a hundred such runs of
10 001 steps. The arithmetic is the NumPy code's, operation for operation and in its order;
the rotations of the grasp offsets (3×3 products) are summed in index order, where NumPy's
matrix product may round differently in the last bit.

Layouts (``S_*``, ``C_*``, ``P_*``, ``L_*`` are column indices):

- state ``st`` (22,): x, ẋ (robot hand), h, ḣ (partner's hand), p, ṗ (object centre), yaw,
  ω (its rate about z), and whether each grasp is closed (0 or 1);
- ``grip`` (2, 3): each grasp's rest offset, in the object frame;
- ``forces`` (4, 3): f (the robot's grasp force on its hand), f_h (the partner's), and the
  lever arms from the object's centre to each grasp point;
- ``c`` (16,): the scene's constants; ``plan`` (T, 8): the partner's path, its velocity, its
  lifting force, whether the grasp window is open; ``rows`` (T, 24): the log, a row per step.
"""

from __future__ import annotations

import math

from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)

S_X, S_V, S_H, S_HV, S_P, S_PV, S_YAW, S_W, S_CLOSED = 0, 3, 6, 9, 12, 15, 18, 19, 20
(
    C_HANDLE,
    C_CAPTURE,
    C_KG,
    C_DG,
    C_WEIGHT,
    C_TABLE_H,
    C_TABLE_K,
    C_TABLE_D,
    C_FRICTION,
    C_YAW_FRICTION,
    C_PARTNER_K,
    C_PARTNER_D,
    C_PARTNER_M,
    C_OBJECT_M,
    C_YAW_INERTIA,
    C_DT,
) = range(16)
P_PATH, P_VEL, P_LIFT, P_WINDOW = 0, 3, 6, 7
L_X, L_V, L_F, L_U, L_P, L_YAW, L_H, L_FH, L_CLOSED = 0, 3, 6, 9, 12, 15, 16, 19, 22
N_STATE, N_CONST, N_PLAN, N_ROW = 22, 16, 8, 24


@njit(cache=True)
def sense(i, st, grip, forces, c, plan) -> bool:
    """The grasps at step ``i`` (closing a grasp whose hand touches its handle, opening both
    outside the window) and their forces into ``forces``; True while the state is finite and
    within a 10 m box."""
    ho = c[C_HANDLE]
    cy, sy = math.cos(st[S_YAW]), math.sin(st[S_YAW])
    w = st[S_W]
    # R = [[c, −s, 0], [s, c, 0], [0, 0, 1]]: the handle axis R[:, 0], its rate w R[:, 1].
    r_par = (ho * cy, ho * sy, ho * 0.0)
    rates = (w * -sy, w * cy, w * 0.0)
    window = plan[i, P_WINDOW] != 0.0
    for j in range(2):
        hand = S_X if j == 0 else S_H
        sign = -1.0 if j == 0 else 1.0
        if not window:
            st[S_CLOSED + j] = 0.0
            continue
        if st[S_CLOSED + j] != 0.0:
            continue
        d0 = st[hand] - (st[S_P] + sign * r_par[0])
        d1 = st[hand + 1] - (st[S_P + 1] + sign * r_par[1])
        d2 = st[hand + 2] - (st[S_P + 2] + sign * r_par[2])
        if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) < c[C_CAPTURE]:
            # The hand grips the handle where it touches it: the rest offset Rᵀ (hand − handle),
            # in the object frame so that it turns along.
            st[S_CLOSED + j] = 1.0
            grip[j, 0] = cy * d0 + sy * d1 + 0.0 * d2
            grip[j, 1] = -sy * d0 + cy * d1 + 0.0 * d2
            grip[j, 2] = 0.0 * d0 + 0.0 * d1 + 1.0 * d2
    for j in range(2):
        for k in range(3):
            forces[j, k] = 0.0
            forces[2 + j, k] = 0.0
        if st[S_CLOSED + j] == 0.0:
            continue
        hand = S_X if j == 0 else S_H
        # The handle hr = p − r_par (robot) or hp = p + r_par (partner); its velocity likewise.
        g0, g1, g2 = grip[j, 0], grip[j, 1], grip[j, 2]
        anchor = (
            cy * g0 + -sy * g1 + 0.0 * g2,
            sy * g0 + cy * g1 + 0.0 * g2,
            0.0 * g0 + 0.0 * g1 + 1.0 * g2,
        )
        spin = (-anchor[1], anchor[0], 0.0)
        for k in range(3):
            if j == 0:
                handle = st[S_P + k] - r_par[k]
                handle_v = st[S_PV + k] - ho * rates[k]
                forces[2, k] = anchor[k] - r_par[k]
            else:
                handle = st[S_P + k] + r_par[k]
                handle_v = st[S_PV + k] + ho * rates[k]
                forces[3, k] = anchor[k] + r_par[k]
            forces[j, k] = c[C_KG] * (handle + anchor[k] - st[hand + k]) + c[C_DG] * (
                handle_v + w * spin[k] - st[hand + 3 + k]
            )
    for k in range(3):  # NaN fails the comparisons too
        if not (math.isfinite(st[S_X + k]) and abs(st[S_X + k]) < 10.0 and abs(st[S_P + k]) < 10.0):
            return False
    return True


@njit(cache=True)
def advance(i, u, st, forces, c, plan, rows) -> None:
    """Log step ``i`` into ``rows[i]`` and advance the world by one semi-implicit Euler step
    under the robot's input ``u`` (3,) [m/s²] and the forces of :func:`sense`."""
    row = rows[i]
    for k in range(3):
        row[L_X + k] = st[S_X + k]
        row[L_V + k] = st[S_V + k]
        row[L_F + k] = forces[0, k]
        row[L_U + k] = u[k]
        row[L_P + k] = st[S_P + k]
        row[L_H + k] = st[S_H + k]
        row[L_FH + k] = forces[1, k]
    row[L_YAW] = st[S_YAW]
    row[L_CLOSED] = st[S_CLOSED]
    row[L_CLOSED + 1] = st[S_CLOSED + 1]
    f, fh, a_rob, a_par = forces[0], forces[1], forces[2], forces[3]
    dt, w = c[C_DT], st[S_W]
    # Object: grasp reactions (−f, −f_h), weight, table support and friction.
    force = (0.0 - f[0] - fh[0], 0.0 - f[1] - fh[1], c[C_WEIGHT] - f[2] - fh[2])
    torque = (a_rob[1] * f[0] - a_rob[0] * f[1]) + (a_par[1] * fh[0] - a_par[0] * fh[1])
    depth = c[C_TABLE_H] - st[S_P + 2]
    if depth > 0:
        normal = c[C_TABLE_K] * depth - c[C_TABLE_D] * st[S_PV + 2]
        if not normal > 0.0:  # max(0, ·) as Python's max takes it (NaN and −0 give 0)
            normal = 0.0
        force = (
            force[0] + -c[C_FRICTION] * st[S_PV],
            force[1] + -c[C_FRICTION] * st[S_PV + 1],
            force[2] + normal,
        )
        torque -= c[C_YAW_FRICTION] * w
    lift = (0.0, 0.0, plan[i, P_LIFT])
    for k in range(3):
        partner_force = (
            c[C_PARTNER_K] * (plan[i, P_PATH + k] - st[S_H + k])
            + c[C_PARTNER_D] * (plan[i, P_VEL + k] - st[S_HV + k])
            + lift[k]
            + fh[k]
        )
        # Velocities first, then positions with the new velocities.
        st[S_V + k] = st[S_V + k] + dt * (u[k] + f[k])
        st[S_X + k] = st[S_X + k] + dt * st[S_V + k]
        st[S_HV + k] = st[S_HV + k] + dt * partner_force / c[C_PARTNER_M]
        st[S_H + k] = st[S_H + k] + dt * st[S_HV + k]
        st[S_PV + k] = st[S_PV + k] + dt * force[k] / c[C_OBJECT_M]
        st[S_P + k] = st[S_P + k] + dt * st[S_PV + k]
    st[S_W] = w + dt * torque / c[C_YAW_INERTIA]
    st[S_YAW] = st[S_YAW] + dt * st[S_W]
