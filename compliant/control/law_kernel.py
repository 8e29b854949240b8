"""Compiled kernels of the torque laws: one 1 kHz tick of a law in one call (issue 21, item 5).

A tick of :class:`~compliant.control.CartesianImpedance` is about thirty small array
operations (3×3, 6×7, 7×7); in NumPy each costs a microsecond of call overhead whatever its
size, which put the law at 40–90 µs a tick against 9 µs for MuJoCo's whole physics step. These
functions do the same arithmetic in loops compiled by Numba, on the robot's M, J and bias as
arrays (read once per tick by the caller: :meth:`MujocoArm.dynamics` for the simulated arm, the
RobotModel protocol for any other robot), so a law never imports a simulator. They return a
status code instead of raising, so that the caller names the argument at fault and keeps its
refusal logic (0: done). Numba is imported with this module, and this module only where a law
is made.

Every formula is the one its class documents; the order of the operations follows the NumPy
code it replaces, except the solves with M, which are a dense Cholesky factorisation here
(MuJoCo's sparse LDLᵀ before): the torques agree to rounding (tested).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.linalg_kernel import cholesky as _cholesky
from compliant.linalg_kernel import solve_symmetric_lstsq as _lstsq

# Explicit signatures: inputs read-only, so that one compiled version takes the arm's
# read-only state and the caller's writable arrays alike; the robot's arrays C-contiguous, the
# caller's references and gains in any memory layout (a row of a Fortran-ordered schedule is
# not contiguous). Another dtype or dimension is a TypeError, which the caller answers by
# checking and converting its arguments.
_IN1 = types.Array(types.float64, 1, "C", readonly=True)
_IN2 = types.Array(types.float64, 2, "C", readonly=True)
_ANY1 = types.Array(types.float64, 1, "A", readonly=True)
_ANY2 = types.Array(types.float64, 2, "A", readonly=True)
_OUT1 = types.Array(types.float64, 1, "C")
_OUTA1 = types.Array(types.float64, 1, "A")
# Helpers with one signature each, so that every caller shares one compiled version (the
# first use in a fresh install compiles every version a caller's types ask for).

#: Status codes. K_* and D_* say which gain failed Sylvester's test (the caller raises with
#: :func:`~compliant.control.robot.check_spd3`'s message); NONFINITE_* are commands to refuse.
OK, K_NONFINITE, K_INVALID, D_NONFINITE, D_INVALID, ROTATION_PI, TAU_NONFINITE = range(7)
#: An argument of the wrong shape: the caller checks them and names it.
BAD_SHAPE = 7

#: Layout of the law's parameters of :func:`cartesian_impedance` (one flat array): R_d, K_r,
#: D_r (row-major 3×3 each), k_ns, d_ns, the null-space mode, the rotation error e_R (written
#: by the law, read after a ROTATION_PI status), the desired angular velocity ω_d [rad/s] and
#: acceleration ω̇_d [rad/s²] (zero for a held orientation), then the posture (n,). R_d, K_r,
#: D_r, ω_d and ω̇_d are this tick's rotational targets (:func:`rotation_targets` writes them).
C_RD, C_KR, C_DR, C_KNS, C_DNS, C_MODE, C_EROT, C_WD, C_DWD = 0, 9, 18, 27, 28, 29, 30, 33, 36
C_POSTURE = 39
#: ``C_MODE`` values: no null-space term, the dynamically consistent projector, the
#: pseudoinverse one (:class:`~compliant.control.CartesianImpedance`'s ``nullspace``).
MODE_NONE, MODE_DYNAMIC, MODE_PSEUDOINVERSE = 0.0, 1.0, 2.0


@njit(types.int64(_ANY2, types.boolean, types.float64), cache=True)
def spd3_status(K, allow_semidefinite, tol) -> int:
    """:func:`~compliant.control.robot.check_spd3` without the message: 0 passes, 1 holds NaN
    or inf, 2 fails (not symmetric, or not positive (semi-)definite). The same arithmetic, in
    the same order, as the Python function."""
    a, b, c = K[0, 0], K[0, 1], K[0, 2]
    d, e, f = K[1, 0], K[1, 1], K[1, 2]
    g, h, i = K[2, 0], K[2, 1], K[2, 2]
    if not math.isfinite(a + b + c + d + e + f + g + h + i):
        return 1
    if abs(b - d) + abs(c - g) + abs(f - h) > tol * (abs(a) + abs(e) + abs(i)) + 1e-12:
        return 2
    m2 = a * e - b * b
    det = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
    if a > 0.0 and m2 > 0.0 and det > 0.0:
        return 0
    if not allow_semidefinite:
        return 2
    scale = max(abs(a), abs(e), abs(i), 1e-300)
    t1, t2, t3 = tol * scale, tol * scale * scale, tol * scale**3
    ok = (
        a >= -t1
        and e >= -t1
        and i >= -t1
        and m2 >= -t2
        and a * i - c * c >= -t2
        and e * i - f * f >= -t2
        and det >= -t3
    )
    return 0 if ok else 2


@njit(types.boolean(_ANY2, _ANY2, _OUTA1), cache=True)
def orientation_error(Rd, R, out) -> bool:
    """:func:`~compliant.control.robot.orientation_error` of ``Rd Rᵀ`` into ``out`` (3,), the
    same arithmetic; False (``out`` untouched) at θ = π, where the axis is an eigenvector
    that the caller takes from the Python function."""
    a00, a01, a02 = Rd[0, 0], Rd[0, 1], Rd[0, 2]
    a10, a11, a12 = Rd[1, 0], Rd[1, 1], Rd[1, 2]
    a20, a21, a22 = Rd[2, 0], Rd[2, 1], Rd[2, 2]
    b00, b01, b02 = R[0, 0], R[0, 1], R[0, 2]
    b10, b11, b12 = R[1, 0], R[1, 1], R[1, 2]
    b20, b21, b22 = R[2, 0], R[2, 1], R[2, 2]
    e01 = a00 * b10 + a01 * b11 + a02 * b12
    e02 = a00 * b20 + a01 * b21 + a02 * b22
    e10 = a10 * b00 + a11 * b01 + a12 * b02
    e12 = a10 * b20 + a11 * b21 + a12 * b22
    e20 = a20 * b00 + a21 * b01 + a22 * b02
    e21 = a20 * b10 + a21 * b11 + a22 * b12
    trace = (a00 * b00 + a01 * b01 + a02 * b02) + (a10 * b10 + a11 * b11 + a12 * b12)
    trace += a20 * b20 + a21 * b21 + a22 * b22
    vx = 0.5 * (e21 - e12)
    vy = 0.5 * (e02 - e20)
    vz = 0.5 * (e10 - e01)
    c = 0.5 * (trace - 1.0)
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    if s < 1e-9:
        if c > 0.0:
            out[0], out[1], out[2] = vx, vy, vz
            return True
        return False
    k = math.atan2(s, c) / s
    out[0], out[1], out[2] = k * vx, k * vy, k * vz
    return True


#: Status codes of :func:`rotation_targets`, one per argument at fault (NONFINITE: a command
#: to refuse; INVALID: a value out of its range, which the caller raises for).
(
    RD_NONFINITE,
    RD_INVALID,
    QD_NONFINITE,
    QD_INVALID,
    WD_NONFINITE,
    KR_NONFINITE,
    KR_INVALID,
    DR_NONFINITE,
    DR_INVALID,
    DWD_NONFINITE,
) = range(11, 21)
#: Largest |‖q_d‖ − 1| and max |R_d R_dᵀ − I| taken (those of
#: :func:`~compliant.manifolds.check_unit_quaternions` and
#: :func:`~compliant.control.robot.check_rotation`).
UNIT_TOL = 1e-6


@njit(types.int64(_IN1, _IN1, _OUT1), cache=True)
def target_rotation(target, held, Rd) -> int:
    """R_d (9,) row-major of a target (9,) rotation, (4,) unit quaternion or (0,) nothing (the
    first 9 of ``held``), checked as :func:`rotation_targets` checks it: OK, RD_*, QD_* or
    BAD_SHAPE."""
    nt = target.shape[0]
    if not (nt == 0 or nt == 4 or nt == 9) or Rd.shape[0] != 9:
        return BAD_SHAPE
    if nt == 9:
        s = 0.0
        for i in range(9):
            Rd[i] = target[i]
            s += target[i]
        if not math.isfinite(s):
            return RD_NONFINITE
        err = 0.0
        for r in range(3):
            for c in range(3):
                d = Rd[3 * r] * Rd[3 * c] + Rd[3 * r + 1] * Rd[3 * c + 1]
                d += Rd[3 * r + 2] * Rd[3 * c + 2]
                err = max(err, abs(d - (1.0 if r == c else 0.0)))
        det = (
            Rd[0] * (Rd[4] * Rd[8] - Rd[5] * Rd[7])
            - Rd[1] * (Rd[3] * Rd[8] - Rd[5] * Rd[6])
            + Rd[2] * (Rd[3] * Rd[7] - Rd[4] * Rd[6])
        )
        if err > UNIT_TOL or det <= 0.0:
            return RD_INVALID
    elif nt == 4:
        w, x, y, z = target[0], target[1], target[2], target[3]
        if not math.isfinite(w + x + y + z):
            return QD_NONFINITE
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > UNIT_TOL:
            return QD_INVALID
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        # quat_to_matrix of compliant.manifolds, term by term.
        Rd[0] = 1.0 - 2.0 * (y * y + z * z)
        Rd[1] = 2.0 * (x * y - w * z)
        Rd[2] = 2.0 * (x * z + w * y)
        Rd[3] = 2.0 * (x * y + w * z)
        Rd[4] = 1.0 - 2.0 * (x * x + z * z)
        Rd[5] = 2.0 * (y * z - w * x)
        Rd[6] = 2.0 * (x * z - w * y)
        Rd[7] = 2.0 * (y * z + w * x)
        Rd[8] = 1.0 - 2.0 * (x * x + y * y)
    else:
        for i in range(9):
            Rd[i] = held[i]
    return OK


@njit(types.int64(_IN1, _IN1, _IN1, _IN1, _IN1, _OUT1), cache=True)
def rotation_targets(target, omega_d, K_R, D_R, held, const) -> int:
    """Check this tick's rotational targets and write them into the law's parameters.

    Parameters
    ----------
    target : (9,), (4,) or (0,)
        R_d row-major, or the unit quaternion q_d [w, x, y, z] (normalised, then turned into
        R_d; q and −q give one R_d), or nothing: the held orientation.
    omega_d : (6,), (3,) or (0,)
        ω_d [rad/s] then ω̇_d [rad/s²], base frame; (3,): ω_d alone (ω̇_d = 0); nothing: 0.
    K_R, D_R : (9,) or (0,)
        K_R [N m/rad] and D_R [N m s/rad], row-major, symmetric positive semi-definite;
        nothing: the law's constants.
    held : (27,)
        The held orientation, K_r and D_r (row-major each): what an omitted target is.
    const : (C_POSTURE + n,)
        Written (R_d, K_r, D_r, ω_d, ω̇_d) only when every target passes.

    Returns
    -------
    int
        OK, or the first of RD_*, QD_*, WD_NONFINITE, DWD_NONFINITE, KR_*, DR_* that fails
        (checked in that order); BAD_SHAPE for a length not listed.
    """
    nt, nw, nk, nd = target.shape[0], omega_d.shape[0], K_R.shape[0], D_R.shape[0]
    if not (
        (nt == 0 or nt == 4 or nt == 9)
        and (nw == 0 or nw == 3 or nw == 6)
        and (nk == 0 or nk == 9)
        and (nd == 0 or nd == 9)
    ):
        return BAD_SHAPE
    Rd = np.empty(9)
    st = target_rotation(target, held, Rd)
    if st != OK:
        return st
    if nw >= 3 and not math.isfinite(omega_d[0] + omega_d[1] + omega_d[2]):
        return WD_NONFINITE
    if nw == 6 and not math.isfinite(omega_d[3] + omega_d[4] + omega_d[5]):
        return DWD_NONFINITE
    if nk == 9:
        st = spd3_status(K_R.reshape(3, 3), True, 1e-9)
        if st != 0:
            return KR_NONFINITE if st == 1 else KR_INVALID
    if nd == 9:
        st = spd3_status(D_R.reshape(3, 3), True, 1e-9)
        if st != 0:
            return DR_NONFINITE if st == 1 else DR_INVALID
    for i in range(9):
        const[C_RD + i] = Rd[i]
        const[C_KR + i] = K_R[i] if nk == 9 else held[9 + i]
        const[C_DR + i] = D_R[i] if nd == 9 else held[18 + i]
    for i in range(3):
        const[C_WD + i] = omega_d[i] if nw >= 3 else 0.0
        const[C_DWD + i] = omega_d[3 + i] if nw == 6 else 0.0
    return OK


@njit(cache=True)
def _solve_spd_or_lstsq(A, b, out) -> None:
    """``out`` ← A⁻¹ b for a symmetric positive definite A (Cholesky of its lower triangle);
    the minimum-norm least-squares answer (rcond 1e-12) when A is singular to working
    precision, as :func:`~compliant.control.robot.solve_spd`."""
    n = A.shape[0]
    L = np.empty((n, n))
    if _cholesky(A, L):
        for i in range(n):
            s = b[i]
            for m in range(i):
                s -= L[i, m] * out[m]
            out[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = out[i]
            for m in range(i + 1, n):
                s -= L[m, i] * out[m]
            out[i] = s / L[i, i]
        return
    x = np.empty((n, 1))
    for i in range(n):
        x[i, 0] = b[i]
    _lstsq(A, x, 1e-12)
    for i in range(n):
        out[i] = x[i, 0]


@njit(cache=True)
def _task_inertia_times(J, M, a, out) -> None:
    """``out`` ← Λ a with Λ = (J M⁻¹ Jᵀ)⁻¹ the task-space inertia (6×6): Λ⁻¹ from the
    Cholesky factor of M (least squares where M or Λ⁻¹ is singular to working precision)."""
    n = J.shape[1]
    Z = np.empty((n, 6))
    for i in range(n):
        for c in range(6):
            Z[i, c] = J[c, i]
    L = np.empty((n, n))
    Mw = M.copy()
    A = np.empty((6, 6))
    if _cholesky(Mw, L):
        for i in range(n):  # Z ← L⁻¹ Jᵀ, then Λ⁻¹ = Zᵀ Z
            for m in range(i):
                f = L[i, m]
                for c in range(6):
                    Z[i, c] -= f * Z[m, c]
            f = 1.0 / L[i, i]
            for c in range(6):
                Z[i, c] *= f
        for r in range(6):
            for c in range(r, 6):
                s = 0.0
                for m in range(n):
                    s += Z[m, r] * Z[m, c]
                A[r, c] = A[c, r] = s
    else:
        _lstsq(Mw, Z, 1e-12)  # Z ← M⁻¹ Jᵀ
        for r in range(6):
            for c in range(6):
                s = 0.0
                for m in range(n):
                    s += J[r, m] * Z[m, c]
                A[r, c] = s
    _solve_spd_or_lstsq(A, a, out)


@njit(cache=True)
def _task_wrench(J, M, tau0, mode, F0) -> None:
    """F0 (6,) with ``Nᵀ τ0 = τ0 − Jᵀ F0`` (``CartesianImpedance._task_wrench``): the
    dynamically consistent ``Λ J M⁻¹ τ0`` (Λ = (J M⁻¹ Jᵀ)⁻¹) or ``(J Jᵀ)⁻¹ J τ0``."""
    n = J.shape[1]
    A = np.empty((6, 6))
    b = np.empty(6)
    if mode == MODE_PSEUDOINVERSE:
        for r in range(6):
            s = 0.0
            for m in range(n):
                s += J[r, m] * tau0[m]
            b[r] = s
            for c in range(6):
                s = 0.0
                for m in range(n):
                    s += J[r, m] * J[c, m]
                A[r, c] = s
        _solve_spd_or_lstsq(A, b, F0)
        return
    # With M = L Lᵀ and Z = L⁻¹ [Jᵀ τ0] (n, 7), one forward substitution: Λ⁻¹ = J M⁻¹ Jᵀ is
    # Z₆ᵀ Z₆ (symmetric by construction) and J M⁻¹ τ0 = Z₆ᵀ z₇. Row operations, so the inner
    # loops run along contiguous rows.
    L = np.empty((n, n))
    Z = np.empty((n, 7))
    for i in range(n):
        for c in range(6):
            Z[i, c] = J[c, i]
        Z[i, 6] = tau0[i]
    Mw = M.copy()  # writable, as every other caller of the helpers passes
    if _cholesky(Mw, L):
        for i in range(n):
            for m in range(i):
                f = L[i, m]
                for c in range(7):
                    Z[i, c] -= f * Z[m, c]
            f = 1.0 / L[i, i]
            for c in range(7):
                Z[i, c] *= f
        for r in range(6):
            for c in range(r, 7):
                s = 0.0
                for m in range(n):
                    s += Z[m, r] * Z[m, c]
                if c == 6:
                    b[r] = s
                else:
                    A[r, c] = A[c, r] = s
    else:  # M not positive definite to working precision: M⁻¹ by least squares
        _lstsq(Mw, Z, 1e-12)  # Z ← M⁻¹ [Jᵀ τ0]
        for r in range(6):
            s = 0.0
            for m in range(n):
                s += J[r, m] * Z[m, 6]
            b[r] = s
            for c in range(6):
                s = 0.0
                for m in range(n):
                    s += J[r, m] * Z[m, c]
                A[r, c] = s
    _solve_spd_or_lstsq(A, b, F0)


@njit(
    types.int64(
        *(_ANY1, _ANY1, _ANY1, _ANY1, _ANY2, _ANY2),  # q, qd, x_d, xd_d, K, D
        *(_IN1, _IN2, _IN2, _IN2, _IN1),  # x, R, J, M, bias
        *(_OUT1, types.boolean, _OUT1, _OUT1),  # the law's parameters, e_R given, tau, F
    ),
    cache=True,
)
def cartesian_impedance(q, qd, x_d, xd_d, K, D, x, R, J, M, bias, const, rot_given, tau, F) -> int:
    """One tick of :class:`~compliant.control.CartesianImpedance` (Eq. 21–22).

    ``τ = n + τ0 + Jᵀ (F − F0 + Λ [0; ω̇_d])`` with
    ``F = [K (x_d − x) − D (v − ẋ_d); K_r e_R − D_r (ω − ω_d)]``, Λ = (J M⁻¹ Jᵀ)⁻¹ (the
    feed-forward computed only for a non-zero ω̇_d),
    ``[v; ω] = J q̇``, the posture torque ``τ0 = k_ns (q_p − q) − d_ns q̇`` and F0 its part seen
    by the task (``_task_wrench``); ``τ = n + Jᵀ F`` without a null-space term.

    Parameters
    ----------
    q, qd : (n,)
    x_d, xd_d : (3,)
    K, D : (3, 3)
    x, R, J, M, bias : (3,), (3, 3), (6, n), (n, n), (n,)
        The robot at (q, q̇).
    const : (C_POSTURE + n,)
        R_d, K_r, D_r, k_ns, d_ns, the null-space mode, e_R, ω_d, ω̇_d and the posture
        (``C_*``).
        e_R is read when ``rot_given`` (after a ROTATION_PI status), else written.
    tau, F : (n,), (6,)
        Out: the torque [N m] and the impedance's wrench F [N, N m] (without the
        feed-forward).

    Returns
    -------
    int
        OK; BAD_SHAPE (q, qd, x_d, xd_d, K or D); K_NONFINITE, K_INVALID, D_NONFINITE,
        D_INVALID (checked in this order, as
        ``check_spd3("K", K) and check_spd3("D", D, allow_semidefinite=True)``); ROTATION_PI
        (θ = π: give ``e_rot``); TAU_NONFINITE. Out arrays are meaningful only on OK.
    """
    n = M.shape[0]
    if not (
        const.shape[0] == C_POSTURE + n
        and q.shape[0] == n
        and qd.shape[0] == n
        and x_d.shape[0] == 3
        and xd_d.shape[0] == 3
        and K.shape[0] == 3
        and K.shape[1] == 3
        and D.shape[0] == 3
        and D.shape[1] == 3
    ):
        return BAD_SHAPE
    st = spd3_status(K, False, 1e-9)
    if st != 0:
        return K_NONFINITE if st == 1 else K_INVALID
    st = spd3_status(D, True, 1e-9)
    if st != 0:
        return D_NONFINITE if st == 1 else D_INVALID
    Rd = const[C_RD : C_RD + 9].reshape(3, 3)
    e_rot = const[C_EROT : C_EROT + 3]
    posture = const[C_POSTURE : C_POSTURE + n]
    if not rot_given and not orientation_error(Rd, R, e_rot):
        return ROTATION_PI
    Kr = const[C_KR : C_KR + 9].reshape(3, 3)
    Dr = const[C_DR : C_DR + 9].reshape(3, 3)
    # The twist error [v − ẋ_d; ω] and the wrench.
    w = np.empty(6)
    for r in range(6):
        s = 0.0
        for m in range(n):
            s += J[r, m] * qd[m]
        w[r] = s
    wd = const[C_WD : C_WD + 3]
    for r in range(3):
        w[r] -= xd_d[r]
        # ω − ω_d: exactly ω for a held orientation (ω_d = 0), today's numbers.
        w[3 + r] -= wd[r]
    for r in range(3):
        F[r] = (
            K[r, 0] * (x_d[0] - x[0])
            + K[r, 1] * (x_d[1] - x[1])
            + K[r, 2] * (x_d[2] - x[2])
            - (D[r, 0] * w[0] + D[r, 1] * w[1] + D[r, 2] * w[2])
        )
        F[3 + r] = (
            Kr[r, 0] * e_rot[0]
            + Kr[r, 1] * e_rot[1]
            + Kr[r, 2] * e_rot[2]
            - (Dr[r, 0] * w[3] + Dr[r, 1] * w[4] + Dr[r, 2] * w[5])
        )
    k_ns, d_ns, mode = const[C_KNS], const[C_DNS], const[C_MODE]
    dF = np.empty(6)
    dwd = const[C_DWD : C_DWD + 3]
    feedforward = dwd[0] != 0.0 or dwd[1] != 0.0 or dwd[2] != 0.0
    if mode != MODE_NONE:
        tau0 = np.empty(n)
        for i in range(n):
            tau0[i] = k_ns * (posture[i] - q[i]) - d_ns * qd[i]
        F0 = np.empty(6)
        _task_wrench(J, M, tau0, mode, F0)
        for r in range(6):
            dF[r] = F[r] - F0[r]
        for i in range(n):
            tau[i] = bias[i] + tau0[i]
    else:
        for r in range(6):
            dF[r] = F[r]
        for i in range(n):
            tau[i] = bias[i]
    if feedforward:  # Λ [0; ω̇_d]: the task inertia accelerated along the turn (not in F)
        acc = np.zeros(6)
        for r in range(3):
            acc[3 + r] = dwd[r]
        F_ff = np.empty(6)
        _task_inertia_times(J, M, acc, F_ff)
        for r in range(6):
            dF[r] += F_ff[r]
    total = 0.0
    for i in range(n):
        s = 0.0
        for r in range(6):
            s += J[r, i] * dF[r]
        tau[i] += s
        total += tau[i] * tau[i]
    if not math.isfinite(total):
        return TAU_NONFINITE
    return OK


#: Layout of the constant gains of :func:`nullspace_impedance`: K_ee and D_ee (6×6 each,
#: row-major), the inverse (``MODE_DYNAMIC`` or ``MODE_PSEUDOINVERSE``), whether a measured
#: τ_ext is removed from the command.
N_KEE, N_DEE, N_MODE, N_COMPENSATE, N_SIZE = 0, 36, 72, 73, 74
#: Status of :func:`nullspace_impedance` for a full (not diagonal) K_ns without a D_ns: the
#: caller gives D_ns = 2 √K_ns (its eigen-decomposition) and runs the law again.
NEED_DAMPING = 8


@njit(cache=True)
def _chol_solve(L, B) -> None:
    """B ← (L Lᵀ)⁻¹ B in place for the lower Cholesky factor L (n, n) and B (n, k)."""
    n, k = B.shape[0], B.shape[1]
    for i in range(n):
        for m in range(i):
            f = L[i, m]
            for c in range(k):
                B[i, c] -= f * B[m, c]
        f = 1.0 / L[i, i]
        for c in range(k):
            B[i, c] *= f
    for i in range(n - 1, -1, -1):
        for m in range(i + 1, n):
            f = L[m, i]
            for c in range(k):
                B[i, c] -= f * B[m, c]
        f = 1.0 / L[i, i]
        for c in range(k):
            B[i, c] *= f


@njit(
    types.int64(
        *(_ANY1, _ANY1, _ANY1, _ANY2, _ANY2, types.boolean),  # q, qd, x_d, K_ns, D_ns, given
        *(_ANY2, _ANY1, _ANY1, _ANY1, _ANY1, types.boolean),  # R_d, ẋ_d, ẍ_d, q̈_d, τ_ext, given
        *(_IN1, _IN2, _IN2, _IN1, _IN2, _IN2, _IN1, _IN1),  # x, R, J, p, J_p, M, n, J̇q̇
        *(_IN1, _IN1, _IN1, _OUT1, types.boolean, _OUT1),  # p_d, ṗ_d, const, e_rot, ..., τ
    ),
    cache=True,
)
def nullspace_impedance(
    q,
    qd,
    x_d,
    K,
    D,
    d_given,
    R_d,
    xd_d,
    xdd_d,
    qdd_d,
    t_ext,
    ext_given,
    x,
    R,
    J,
    p,
    Jb,
    M,
    bias,
    jdqd,
    p_d,
    pd_d,
    const,
    e_rot,
    rot_given,
    tau,
) -> int:
    """One tick of :class:`~compliant.control.NullSpaceImpedance` (Eq. 23–25).

    ``ẍ_c = ẍ_d + D_ee (ẋ_d − J q̇) + K_ee e`` (Eq. 24, e = [x_d − x; e_R]);
    ``q̈_ns = q̈_d + M⁻¹ (J_pᵀ [K_ns (p_d − p) + D_ns (ṗ_d − J_p q̇)] + τ_ext)`` (Eq. 25);
    ``q̈ = J⁺ (ẍ_c − J̇ q̇ − J q̈_ns) + q̈_ns`` (Eq. 23, N q̈_ns = q̈_ns − J⁺ J q̈_ns) with the
    dynamically consistent ``J⁺ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹`` or ``Jᵀ (J Jᵀ)⁻¹``;
    ``τ = M q̈ + n`` (− τ_ext when measured and compensated).

    Parameters
    ----------
    K, D : (3, 3), or (1, 3) for a diagonal
        K_ns and D_ns [N/m, N s/m]; D is read only when ``d_given`` (else 2 √K_ns for a
        diagonal K_ns, NEED_DAMPING for a full one).
    xd_d, xdd_d : (3,) or (6,)
        Desired twist and acceleration (a (3,) one is linear, the angular part zero).
    x, R, J : the end-effector frame at q; p, Jb : the body point's position and its (6, n)
        Jacobian (rows 0–2 used); M, bias, jdqd : M(q), n(q, q̇) and the frame's J̇ q̇ (6,).
    p_d, pd_d : (3,)
        The body target p(q_d) and J_p(q_d) q̇_d.
    const : (N_SIZE,)

    Returns
    -------
    int
        OK; BAD_SHAPE; K_NONFINITE, K_INVALID (K_ns symmetric PSD), D_NONFINITE, D_INVALID;
        NEED_DAMPING; ROTATION_PI; TAU_NONFINITE.
    """
    n = M.shape[0]
    kd = K.shape[0] == 1
    dd = D.shape[0] == 1
    if not (
        q.shape[0] == n
        and qd.shape[0] == n
        and x_d.shape[0] == 3
        and K.shape[1] == 3
        and (kd or K.shape[0] == 3)
        and D.shape[1] == 3
        and (dd or D.shape[0] == 3)
        and (xd_d.shape[0] == 3 or xd_d.shape[0] == 6)
        and (xdd_d.shape[0] == 3 or xdd_d.shape[0] == 6)
        and qdd_d.shape[0] == n
        and t_ext.shape[0] == n
    ):
        return BAD_SHAPE
    Kf = np.zeros((3, 3))
    Df = np.zeros((3, 3))
    for r in range(3):
        for c in range(3):
            if kd:
                Kf[r, c] = K[0, r] if r == c else 0.0
            else:
                Kf[r, c] = K[r, c]
    st = spd3_status(Kf, True, 1e-9)
    if st != 0:
        return K_NONFINITE if st == 1 else K_INVALID
    if d_given:
        for r in range(3):
            for c in range(3):
                if dd:
                    Df[r, c] = D[0, r] if r == c else 0.0
                else:
                    Df[r, c] = D[r, c]
        st = spd3_status(Df, True, 1e-9)
        if st != 0:
            return D_NONFINITE if st == 1 else D_INVALID
    else:
        if Kf[0, 1] != 0.0 or Kf[0, 2] != 0.0 or Kf[1, 2] != 0.0:
            return NEED_DAMPING
        if Kf[1, 0] != 0.0 or Kf[2, 0] != 0.0 or Kf[2, 1] != 0.0:
            return NEED_DAMPING
        for r in range(3):
            Df[r, r] = 2.0 * math.sqrt(max(Kf[r, r], 0.0))
    if not rot_given and not orientation_error(R_d, R, e_rot):
        return ROTATION_PI
    Kee = const[N_KEE : N_KEE + 36].reshape(6, 6)
    Dee = const[N_DEE : N_DEE + 36].reshape(6, 6)
    # Eq. 24.
    e = np.empty(6)
    for r in range(3):
        e[r] = x_d[r] - x[r]
        e[3 + r] = e_rot[r]
    vel = np.zeros(6)  # ẋ_d − J q̇
    acc = np.zeros(6)
    for r in range(xd_d.shape[0]):
        vel[r] = xd_d[r]
    for r in range(xdd_d.shape[0]):
        acc[r] = xdd_d[r]
    for r in range(6):
        s = 0.0
        for m in range(n):
            s += J[r, m] * qd[m]
        vel[r] -= s
    u = np.empty(6)  # ẍ_c − J̇ q̇, then − J q̈_ns
    for r in range(6):
        sd = 0.0
        sk = 0.0
        for c in range(6):
            sd += Dee[r, c] * vel[c]
            sk += Kee[r, c] * e[c]
        u[r] = (acc[r] + sd) + sk - jdqd[r]
    # Eq. 25: the body wrench mapped by J_pᵀ, plus τ_ext; then M⁻¹.
    dv = np.empty(3)  # ṗ_d − J_p q̇
    for r in range(3):
        s = 0.0
        for m in range(n):
            s += Jb[r, m] * qd[m]
        dv[r] = pd_d[r] - s
    w = np.empty(3)
    for r in range(3):
        s0 = 0.0
        s1 = 0.0
        for c in range(3):
            s0 += Kf[r, c] * (p_d[c] - p[c])
            s1 += Df[r, c] * dv[c]
        w[r] = s0 + s1
    L = np.empty((n, n))
    Mw = M.copy()  # writable, as every other caller of the helpers passes
    chol = _cholesky(Mw, L)
    # B = [τ_body + τ_ext | Jᵀ] (n, 7): one solve with M for q̈_ns and M⁻¹ Jᵀ.
    B = np.empty((n, 7))
    for i in range(n):
        s = 0.0
        for r in range(3):
            s += Jb[r, i] * w[r]
        B[i, 0] = s + t_ext[i]
        for c in range(6):
            B[i, 1 + c] = J[c, i]
    if chol:
        _chol_solve(L, B)
    else:  # M not positive definite to working precision: least squares
        _lstsq(Mw, B, 1e-12)
    qdd_ns = np.empty(n)
    for i in range(n):
        qdd_ns[i] = qdd_d[i] + B[i, 0]
    for r in range(6):
        s = 0.0
        for m in range(n):
            s += J[r, m] * qdd_ns[m]
        u[r] -= s
    # A = J M⁻¹ Jᵀ (dynamic) or J Jᵀ; q̈ = W A⁻¹ u + q̈_ns with W = M⁻¹ Jᵀ or Jᵀ.
    A = np.empty((6, 6))
    dynamic = const[N_MODE] == MODE_DYNAMIC
    for r in range(6):
        for c in range(6):
            s = 0.0
            for m in range(n):
                s += J[r, m] * (B[m, 1 + c] if dynamic else J[c, m])
            A[r, c] = s
    for r in range(6):  # symmetrise the rounding
        for c in range(r + 1, 6):
            A[r, c] = A[c, r] = 0.5 * (A[r, c] + A[c, r])
    y = np.empty(6)
    _solve_spd_or_lstsq(A, u, y)
    qdd = np.empty(n)
    for i in range(n):
        s = 0.0
        for c in range(6):
            s += (B[i, 1 + c] if dynamic else J[c, i]) * y[c]
        qdd[i] = s + qdd_ns[i]
    total = 0.0
    compensate = const[N_COMPENSATE] != 0.0 and ext_given
    for i in range(n):
        s = 0.0
        for m in range(n):
            s += M[i, m] * qdd[m]
        tau[i] = s + bias[i]
        if compensate:
            tau[i] -= t_ext[i]
        total += tau[i] * tau[i]
    if not math.isfinite(total):
        return TAU_NONFINITE
    return OK


#: Layout of the parameters of :func:`operational_space` (one flat array): R_d (row-major
#: 3×3), k_r, d_r, k_p, d_p, the singular damping λ², the rotation error e_R (written by the
#: law, read after a ROTATION_PI status), then the posture (n,).
O_RD, O_KR, O_DR, O_KP, O_DP, O_LAMBDA, O_EROT, O_POSTURE = 0, 9, 10, 11, 12, 13, 14, 17


@njit(
    types.int64(
        *(_ANY1, _ANY1, _ANY1, _ANY1, types.boolean),  # q, qd, acceleration, wrench, given
        *(_IN2, _IN2, _IN2, _IN1, _IN1),  # R, J, M, bias, J̇q̇
        *(_OUT1, types.boolean, _OUT1),  # the law's parameters, e_R given, tau
    ),
    cache=True,
)
def operational_space(q, qd, acc, h, h_given, R, J, M, bias, jdqd, const, rot_given, tau) -> int:
    """One tick of :class:`~compliant.control.OperationalSpace` (Khatib 1987).

    ``τ = Jᵀ (Λ (a − J̇ q̇) − h) + n + Nᵀ τ_p`` with ``Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹``, the posture
    torque ``τ_p = M (k_p (q_p − q) − d_p q̇)`` and ``Nᵀ τ_p = τ_p − Jᵀ Λ J M⁻¹ τ_p``; a (3,)
    acceleration is the linear part, the angular part ``k_r e_R − d_r ω`` holding R_d. The
    operations in the order of the NumPy code it replaces: one solve with M for
    ``M⁻¹ [Jᵀ τ_p]`` and one with Λ⁻¹ for both right-hand sides.

    Parameters
    ----------
    q, qd : (n,)
    acc : (3,) or (6,)
        Desired acceleration of the frame [m/s², rad/s²].
    h : (3,) or (6,)
        The measured wrench to cancel [N, N m], read only when ``h_given``.
    R, J, M, bias, jdqd : (3, 3), (6, n), (n, n), (n,), (6,)
        The robot at (q, q̇): the frame's rotation and Jacobian, M(q), n(q, q̇), J̇ q̇.
    const : (O_POSTURE + n,)
        R_d, the gains, λ², e_R and the posture (``O_*``).
    tau : (n,)
        Out: the torque [N m].

    Returns
    -------
    int
        OK; BAD_SHAPE; ROTATION_PI (θ = π with a (3,) acceleration: give e_R);
        TAU_NONFINITE. ``tau`` is meaningful only on OK.
    """
    n = M.shape[0]
    na, nh = acc.shape[0], h.shape[0]
    if not (
        const.shape[0] == O_POSTURE + n
        and q.shape[0] == n
        and qd.shape[0] == n
        and (na == 3 or na == 6)
        and (not h_given or nh == 3 or nh == 6)
    ):
        return BAD_SHAPE
    e_rot = const[O_EROT : O_EROT + 3]
    R_d = const[O_RD : O_RD + 9].reshape(3, 3)
    if na == 3 and not rot_given and not orientation_error(R_d, R, e_rot):
        return ROTATION_PI
    a = np.empty(6)
    if na == 3:
        k_r, d_r = const[O_KR], const[O_DR]
        for r in range(3):
            a[r] = acc[r]
            s = 0.0
            for m in range(n):
                s += J[3 + r, m] * qd[m]
            a[3 + r] = k_r * e_rot[r] - d_r * s
    else:
        for r in range(6):
            a[r] = acc[r]
    k_p, d_p = const[O_KP], const[O_DP]
    posture = const[O_POSTURE : O_POSTURE + n]
    tp = np.empty(n)  # τ_p = M (k_p (q_p − q) − d_p q̇)
    g = np.empty(n)
    for i in range(n):
        g[i] = k_p * (posture[i] - q[i]) - d_p * qd[i]
    for i in range(n):
        s = 0.0
        for m in range(n):
            s += M[i, m] * g[m]
        tp[i] = s
    # Y = M⁻¹ [Jᵀ τ_p] (n, 7)
    Y = np.empty((n, 7))
    for i in range(n):
        for c in range(6):
            Y[i, c] = J[c, i]
        Y[i, 6] = tp[i]
    L = np.empty((n, n))
    Mw = M.copy()
    if _cholesky(Mw, L):
        _chol_solve(L, Y)
    else:  # M not positive definite to working precision: least squares
        _lstsq(Mw, Y, 1e-12)
    # J Y: Λ⁻¹ = J M⁻¹ Jᵀ in its first six columns, J M⁻¹ τ_p in the last.
    A = np.empty((6, 6))
    B = np.empty((6, 2))
    lam = const[O_LAMBDA]
    for r in range(6):
        for c in range(7):
            s = 0.0
            for m in range(n):
                s += J[r, m] * Y[m, c]
            if c < 6:
                A[r, c] = s
            else:
                B[r, 1] = s
        A[r, r] += lam
        B[r, 0] = a[r] - jdqd[r]
    for r in range(6):  # its upper triangle, as LAPACK's dposv reads it
        for c in range(r):
            A[r, c] = A[c, r]
    Lc = np.empty((6, 6))
    if _cholesky(A, Lc):
        _chol_solve(Lc, B)
    else:
        _lstsq(A, B, 1e-12)
    F = np.empty(6)
    for r in range(6):
        F[r] = B[r, 0]
    if h_given:
        for r in range(nh):
            F[r] -= h[r]
    total = 0.0
    for i in range(n):
        s = 0.0
        for r in range(6):
            s += J[r, i] * (F[r] - B[r, 1])
        tau[i] = s + tp[i] + bias[i]
        total += tau[i] * tau[i]
    if not math.isfinite(total):
        return TAU_NONFINITE
    return OK
