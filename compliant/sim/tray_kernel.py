"""Compiled step of the level-tray world (:func:`compliant.sim.tray_world.simulate`).

The world's per-step physics — the hand-and-tray's pose, the partner's grip wrench and the
demonstrated wrench moved to the hand, the tilt, the semi-implicit Euler step of the rigid
body — in two compiled calls per step around the controller, which stays a Python callable.
The arithmetic is :mod:`compliant.sim.tray_world`'s scalar helpers', operation for operation;
the 3×3 products are summed in index order and J ω̇ = b is solved by Gaussian elimination
with partial pivoting, where NumPy's matrix product and LAPACK's ``dgesv`` may round
differently in the last bits.

Layouts (column indices):

- state ``st`` (13,): x, q (w first), ẋ, ω;
- ``c`` (34,): J_body (9, row-major), the lever to the partner's grip (3), the grasp's
  conjugate quaternion (4), the partner's K, D, K_R, D_R, the demonstrated force (3) and its
  lever (3), δt, the tilt limit, and the base-frame rotation R of the hand (9, written by
  :func:`sense` for :func:`advance`);
- ``plan`` (T, 15): the partner's grip position, velocity, orientation (4), angular velocity,
  lift, and the carry's progress s;
- ``row`` (T, 33): the log, a row per step (x, ẋ, q, ω, f, τ, u (6), the partner's force and
  torque, tilt, yaw).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)

S_X, S_Q, S_V, S_W, N_STATE = 0, 3, 7, 10, 13
C_J, C_LEVER, C_GCONJ, C_KP, C_DP, C_KR, C_DR, C_FDEM, C_LDEM, C_DT, C_TILT, C_R = (
    0, 9, 12, 16, 17, 18, 19, 20, 23, 26, 27, 28,
)  # fmt: skip
N_CONST = 37
P_GRIP, P_GRIP_V, P_Q, P_OMEGA, P_LIFT, P_S, N_PLAN = 0, 3, 6, 10, 13, 14, 15
L_X, L_V, L_Q, L_W, L_F, L_TAU, L_U, L_FP, L_TAUP, L_TILT, L_YAW, N_ROW = (
    0, 3, 6, 10, 13, 16, 19, 25, 28, 31, 32, 33,
)  # fmt: skip


@njit(cache=True)
def _qmul(p, q, out) -> None:
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@njit(cache=True)
def _qmat(q, R) -> None:
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)


@njit(cache=True)
def _qlog(q, out) -> None:
    """Rotation vector of a unit quaternion, the shorter way [rad]."""
    if q[0] >= 0.0:
        w, x, y, z = q[0], q[1], q[2], q[3]
    else:
        w, x, y, z = -q[0], -q[1], -q[2], -q[3]
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 / w * (1.0 + s * s / (3.0 * w * w)) if s < 1e-8 else 2.0 * math.atan2(s, w) / s
    out[0], out[1], out[2] = k * x, k * y, k * z


@njit(cache=True)
def _cross(a, b, out) -> None:
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _matvec(A, v, out) -> None:
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]


@njit(cache=True)
def _solve3(A, b, out) -> None:
    """x of A x = b (3 × 3) by Gaussian elimination with partial pivoting."""
    M = A.copy()
    y = b.copy()
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(M[i, k]) > abs(M[p, k]):
                p = i
        if p != k:
            for j in range(3):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            y[k], y[p] = y[p], y[k]
        for i in range(k + 1, 3):
            m = M[i, k] / M[k, k]
            for j in range(k + 1, 3):
                M[i, j] -= m * M[k, j]
            y[i] -= m * y[k]
    for i in range(2, -1, -1):
        s = y[i]
        for j in range(i + 1, 3):
            s -= M[i, j] * out[j]
        out[i] = s / M[i, i]


@njit(cache=True)
def sense(i, st, c, plan, zeta, row) -> bool:
    """The sensed wrench, the partner's, the tilt and the yaw at step ``i`` into ``row``, ζ =
    [x, q, ẋ, ω, f, τ] into ``zeta`` and the hand's rotation into ``c``; False if the state is
    not finite or left a 10 m box (then nothing is written but the rotation)."""
    x, q, v, w = st[S_X : S_X + 3], st[S_Q : S_Q + 4], st[S_V : S_V + 3], st[S_W : S_W + 3]
    R = c[C_R : C_R + 9].reshape(3, 3)
    _qmat(q, R)
    q_tray, R_tray = np.empty(4), np.empty((3, 3))
    _qmul(q, c[C_GCONJ : C_GCONJ + 4], q_tray)
    _qmat(q_tray, R_tray)
    r, rw, tau_p = np.empty(3), np.empty(3), np.empty(3)
    _matvec(R_tray, c[C_LEVER : C_LEVER + 3], r)  # hand → partner's grip
    _cross(w, r, rw)
    g = plan[i]
    F_p = np.empty(3)
    for k in range(3):
        F_p[k] = c[C_KP] * (g[P_GRIP + k] - (x[k] + r[k])) + c[C_DP] * (
            g[P_GRIP_V + k] - (v[k] + rw[k])
        )
    F_p[2] += g[P_LIFT]
    q_conj = np.empty(4)
    q_conj[0], q_conj[1], q_conj[2], q_conj[3] = q_tray[0], -q_tray[1], -q_tray[2], -q_tray[3]
    q_err = np.empty(4)
    _qmul(g[P_Q : P_Q + 4], q_conj, q_err)
    _qlog(q_err, tau_p)
    for k in range(3):
        tau_p[k] = c[C_KR] * tau_p[k] + c[C_DR] * (g[P_OMEGA + k] - w[k])
    sine = math.sin(math.pi * g[P_S])
    f_dem, lever, a, b = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for k in range(3):
        f_dem[k] = c[C_FDEM + k] * sine
    _matvec(R, c[C_LDEM : C_LDEM + 3], lever)
    _cross(lever, f_dem, a)
    _cross(r, F_p, b)
    tilt = math.acos(min(1.0, max(-1.0, R_tray[2, 2])))
    for k in range(3):  # NaN fails the comparisons too
        if not (math.isfinite(x[k]) and abs(x[k]) < 10.0):
            return False
    for k in range(4):
        if not math.isfinite(q[k]):
            return False
    for k in range(3):
        zeta[k], zeta[7 + k], zeta[10 + k] = x[k], v[k], w[k]
        zeta[13 + k] = f_dem[k] + F_p[k]
        zeta[16 + k] = a[k] + tau_p[k] + b[k]
        row[i, L_FP + k], row[i, L_TAUP + k] = F_p[k], tau_p[k]
    for k in range(4):
        zeta[3 + k] = q[k]
    row[i, L_TILT] = tilt
    row[i, L_YAW] = math.atan2(R_tray[1, 0], R_tray[0, 0])
    return True


@njit(cache=True)
def advance(i, u, st, c, zeta, row) -> bool:
    """Log step ``i`` (ζ of :func:`sense` and the command u (6,)), then, unless the tray tilted
    past the limit (False: the step is not taken), one semi-implicit Euler step: the
    velocities first, then the pose with the new velocities."""
    out = row[i]
    for k in range(3):
        out[L_X + k], out[L_V + k], out[L_W + k] = zeta[k], zeta[7 + k], zeta[10 + k]
        out[L_F + k], out[L_TAU + k] = zeta[13 + k], zeta[16 + k]
    for k in range(4):
        out[L_Q + k] = zeta[3 + k]
    for k in range(6):
        out[L_U + k] = u[k]
    if out[L_TILT] > c[C_TILT]:
        return False
    R = c[C_R : C_R + 9].reshape(3, 3)
    J_body = c[C_J : C_J + 9].reshape(3, 3)
    RJ, J = np.empty((3, 3)), np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            RJ[a, b] = R[a, 0] * J_body[0, b] + R[a, 1] * J_body[1, b] + R[a, 2] * J_body[2, b]
    for a in range(3):
        for b in range(3):
            J[a, b] = RJ[a, 0] * R[b, 0] + RJ[a, 1] * R[b, 1] + RJ[a, 2] * R[b, 2]
    dt = c[C_DT]
    x, q, v, w = st[S_X : S_X + 3], st[S_Q : S_Q + 4], st[S_V : S_V + 3], st[S_W : S_W + 3]
    Jw, gyro, rhs, dw = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    _matvec(J, w, Jw)
    _cross(w, Jw, gyro)
    for k in range(3):
        rhs[k] = u[3 + k] + zeta[16 + k] - gyro[k]
    _solve3(J, rhs, dw)
    for k in range(3):
        v[k] = v[k] + dt * (u[k] + zeta[13 + k])
        w[k] = w[k] + dt * dw[k]
        x[k] = x[k] + dt * v[k]
    # q ← exp(ω δt) ⊗ q, normalised.
    wd = np.empty(3)
    for k in range(3):
        wd[k] = w[k] * dt
    h = 0.5 * math.sqrt(wd[0] * wd[0] + wd[1] * wd[1] + wd[2] * wd[2])
    s = 0.5 * (1.0 - h * h / 6.0) if h < 1e-8 else 0.5 * math.sin(h) / h
    e = np.empty(4)
    e[0], e[1], e[2], e[3] = math.cos(h), s * wd[0], s * wd[1], s * wd[2]
    qn = np.empty(4)
    _qmul(e, q, qn)
    norm = math.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
    for k in range(4):
        q[k] = qn[k] / norm
    return True
