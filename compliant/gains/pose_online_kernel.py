"""Compiled kernels of :class:`~compliant.gains.pose_online.PoseOnlineReference` (issue 22, §6).

One full-pose tick in one Numba call (:func:`tick`): the frames from the measured poses, the
product of Eq. 1 on R¹⁶ × S³ for every component (iterated in the tangent space, warm-started
from the last tick's product), GMR at the phase (the compiled GMR of
:func:`compliant.models.gmr_kernel.predict`), the reference's rate, and the warm Riccati solve
and law of :mod:`compliant.gains.online_kernel` for each block of the law. The algorithm, and
why each shortcut is exact, is in :mod:`compliant.gains.pose_online`'s docstring; the functions
return a status code instead of raising, so that the caller names the argument at fault.

Index conventions. The model's ambient columns are [t, x (3), q (4), ẋ, ω, f, τ] (20); here
the tangent coordinates are ordered [o, t] with o = [x, ẋ, ω, f, τ, e_R] (18; :data:`OUT` maps
them to the law's tangent order [x, e_R, ẋ, ω, f, τ]) and t last, so that the Cholesky factor of
a product's precision holds the conditional of o given t (as in
:func:`compliant.gains.online_kernel.product_gmr`). The rotation coordinates e_R (:data:`ROT`)
are the only ones whose rows of the precision move with the estimate (the transport): with them
last but t, the factor's first 15 columns and its t row's first 15 entries are fixed within a
tick, and a product's steps after its first refactor only the rest (:func:`_cholesky_tail`).
Everything up to the reference is computed in the coordinates of frame 0 (its rotation and
origin factored out: the product and GMR are equivariant under a common rigid motion), then
turned back.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.gains.online_kernel import (
    COLD,
    COV_NOT_PD,
    NONFINITE_ZETA,
    OK,
    PRODUCT_NOT_PD,
    _lower_inverse,
    law,
    state_cost,
    warm_solve,
)
from compliant.linalg_kernel import cholesky as _cholesky
from compliant.linalg_kernel import cholesky_columns as _cholesky_columns
from compliant.models.gmr_kernel import _qexp, _qlog_rel, _qmul, _transport
from compliant.models.gmr_kernel import predict as _gmr_predict

#: Status codes besides online_kernel's: a position (or quaternion) of the poses that is not
#: finite, a quaternion whose norm is off 1 by more than the caller's tolerance; arguments of
#: :func:`tick` whose shapes are not the model's or a phase that is not finite (nothing done:
#: the caller's checks name the argument).
NONFINITE_POSE, NOT_UNIT_POSE, NOT_UNIT_ZETA, BAD_ARGUMENTS = 8, 9, 10, 11
#: Tangent coordinates (kernel order) and their ambient columns (the model's order); the first
#: of the three rotation coordinates in the kernel's order.
N_TAN, N_AMB, ROT = 19, 20, 15
#: The state ζ's ambient columns [x, q, ẋ, ω, f, τ] and the law's commands (u, 6).
N_ZETA, N_U = 19, 6
#: The law's tangent position [x, e_R, ẋ, ω, f, τ] of each of the kernel's o coordinates.
OUT = np.array([0, 1, 2, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 3, 4, 5])
#: A component whose gate weight, relative to the largest, is below e^this at φ and φ ± h is
#: left out: its share of the gate is then below 8.6e-17, under the unit roundoff (1.1e-16)
#: of the normalised weights the reference path sums (online_kernel.NEGLIGIBLE_LOG_WEIGHT
#: keeps 1e-25; here each component kept costs its product's iterations on the manifold).
NEGLIGIBLE_LOG_WEIGHT = -37.0
#: Slots of the product's counters: ticks, iterations, ticks on which a component's product
#: stopped at the iteration limit, full passes (every component stepped), estimates of the
#: Newton columns.
P_TICKS, P_ITERATIONS, P_UNCONVERGED, P_FULL, P_NEWTON = 0, 1, 2, 3, 4
#: A warm tick steps only the components whose last gate weight is within
#: NEGLIGIBLE_LOG_WEIGHT − SKIP_MARGIN [nats] of the largest (and one more, in turn), unless a
#: frame's pose relative to frame 0 moved by more than JUMP_ANGLE [rad] or JUMP_SHIFT [m] since
#: the last full pass (pose_online's module docstring).
SKIP_MARGIN, JUMP_ANGLE, JUMP_SHIFT = 20.0, 0.1, 0.05
#: The Newton gain of a component's product (:func:`newton_columns`) is estimated when it needs
#: a third step and has none, or a step shrinks by less than NEWTON_RATE from the step before
#: (at most once a tick), by forward differences of NEWTON_EPS [rad].
NEWTON_RATE, NEWTON_EPS = 1e-2, 1e-5
#: A needed component stops its product on a step below tol / max(w, SHARE_FLOOR), w its
#: largest weighted gate share (1 + |z|) h at φ, φ ± h (h its share, z = (t − μ_t) / σ_t):
#: its error moves GMR's answer by what a step below tol of a full-share component does
#: (pose_online's module docstring, "Which components"); the floor keeps every step it accepts
#: below 10⁴ × tol, where that first-order argument was measured to hold.
SHARE_FLOOR = 1e-4


@njit(cache=True)
def _rotation(q, R) -> None:
    """R (3, 3) of the unit quaternion q (w first)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def check_poses(positions, quats, unit_tol, q_out) -> int:
    """Finite positions (P, 3) and unit quaternions (P, 4) within ``unit_tol``; q_out ← the
    quaternions normalised with w ≥ 0 (q and −q are one rotation). Returns OK,
    NONFINITE_POSE + 16 j or NOT_UNIT_POSE + 16 j for pose j."""
    for j in range(positions.shape[0]):
        s = 0.0
        for i in range(3):
            if not np.isfinite(positions[j, i]):
                return NONFINITE_POSE + 16 * j
        for i in range(4):
            v = quats[j, i]
            if not np.isfinite(v):
                return NONFINITE_POSE + 16 * j
            s += v * v
        norm = np.sqrt(s)
        if abs(norm - 1.0) > unit_tol:
            return NOT_UNIT_POSE + 16 * j
        sign = -1.0 if quats[j, 0] < 0.0 else 1.0
        for i in range(4):
            q_out[j, i] = sign * quats[j, i] / norm
    return OK


@njit(cache=True)
def relative_poses(positions, quats, rel) -> None:
    """rel (P, 7) ← each frame's pose relative to frame 0: [q₀* ⊗ q_j, R₀ᵀ(p_j − p₀)] (frame
    0's the identity exactly, as :func:`factors` takes it)."""
    R0 = np.empty((3, 3))
    q0c = np.empty(4)
    _rotation(quats[0], R0)
    q0c[0] = quats[0, 0]
    for i in range(1, 4):
        q0c[i] = -quats[0, i]
    rel[0, :] = 0.0
    rel[0, 0] = 1.0
    for j in range(1, positions.shape[0]):
        _qmul(q0c, quats[j], rel[j, :4])
        for a in range(3):
            s = 0.0
            for m in range(3):
                s += R0[m, a] * (positions[j, m] - positions[0, m])
            rel[j, 4 + a] = s


@njit(cache=True)
def factors(rel, means, lam, cand, fmeans, fprec) -> None:
    """Each frame's view of the components ``cand`` (K,) marks, in frame 0's coordinates:
    fmeans (P, K, 20) ← the frame's pose relative to frame 0 (``rel``) acting on the local
    means (a point by R p + t, the quaternion by q_rel ⊗ q, the vectors by R), fprec
    (P, K, 19, 19) ← the local precisions turned by blkdiag(R × 6, 1) (both triangles, so that
    :func:`_information` reads its rows). Frame 0's are its local ones, which the caller puts
    there once (its relative pose is the identity)."""
    p, k = means.shape[0], means.shape[1]
    R = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for j in range(1, p):
        _rotation(rel[j, :4], R)
        r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
        r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
        r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
        for c in range(k):
            if not cand[c]:
                continue
            mu = means[j, c]
            out = fmeans[j, c]
            out[0] = mu[0]
            for a in range(3):
                s = rel[j, 4 + a]
                for m in range(3):
                    s += R[a, m] * mu[1 + m]
                out[1 + a] = s
            _qmul(rel[j, :4], mu[4:8], out[4:8])
            for blk in range(4):
                base = 8 + 3 * blk
                for a in range(3):
                    s = 0.0
                    for m in range(3):
                        s += R[a, m] * mu[base + m]
                    out[base + a] = s
            L = lam[j, c]
            P = fprec[j, c]
            # P = Ã L Ãᵀ by 3 × 3 blocks: P_ab = R L_ab Rᵀ (a ≥ b, mirrored), the t row R L_a,t
            # (0.31 against 0.60 µs for the products of the whole matrices' rows)
            for a in range(6):
                ra = 3 * a
                for b in range(a + 1):
                    cb = 3 * b
                    for jj in range(3):  # M = R L_ab, in tmp[:3, :3]
                        x0, x1, x2 = L[ra, cb + jj], L[ra + 1, cb + jj], L[ra + 2, cb + jj]
                        tmp[0, jj] = r00 * x0 + r01 * x1 + r02 * x2
                        tmp[1, jj] = r10 * x0 + r11 * x1 + r12 * x2
                        tmp[2, jj] = r20 * x0 + r21 * x1 + r22 * x2
                    for i in range(3):  # P_ab = M Rᵀ
                        m0, m1, m2 = tmp[i, 0], tmp[i, 1], tmp[i, 2]
                        for jj in range(3 if a != b else i + 1):
                            v = m0 * R[jj, 0] + m1 * R[jj, 1] + m2 * R[jj, 2]
                            P[ra + i, cb + jj] = v
                            P[cb + jj, ra + i] = v
                x0, x1, x2 = L[18, ra], L[18, ra + 1], L[18, ra + 2]
                for i in range(3):
                    v = x0 * R[i, 0] + x1 * R[i, 1] + x2 * R[i, 2]
                    P[18, ra + i] = v
                    P[ra + i, 18] = v
            P[18, 18] = L[18, 18]


@njit(cache=True)
def _log(base, x, e, r) -> None:
    """e (19, kernel order) ← log_base(x) on R¹⁶ × S³ (ambient, the model's order)."""
    for a in range(3):
        e[a] = x[1 + a] - base[1 + a]
    for a in range(12):
        e[3 + a] = x[8 + a] - base[8 + a]
    _qlog_rel(x[4:8], base[4:8], r)
    for a in range(3):
        e[ROT + a] = r[a]
    e[18] = x[0] - base[0]


@njit(cache=True)
def _start(fmeans, traces, c, mu) -> None:
    """mu ← the chordal mean of component c's factors weighted by 1/tr Σ_j (where
    :func:`compliant.models.riemannian.product` starts)."""
    p = fmeans.shape[0]
    mu[:] = 0.0
    total = 0.0
    for j in range(p):
        total += 1.0 / traces[j, c]
    q_ref = fmeans[0, c, 4:8]
    for j in range(p):
        w = 1.0 / traces[j, c] / total
        x = fmeans[j, c]
        dot = 0.0
        for i in range(4):
            dot += x[4 + i] * q_ref[i]
        sign = -1.0 if dot < 0.0 else 1.0
        for a in range(N_AMB):
            mu[a] += w * (sign * x[a] if 4 <= a < 8 else x[a])
    norm = np.sqrt(mu[4] ** 2 + mu[5] ** 2 + mu[6] ** 2 + mu[7] ** 2)
    for i in range(4):
        mu[4 + i] /= norm


@njit(cache=True)
def _cho_solve(L, x) -> None:
    """x ← (LLᵀ)⁻¹x for the lower-triangular L (19, 19)."""
    n = x.shape[0]
    for a in range(n):
        s = x[a]
        for b in range(a):
            s -= L[a, b] * x[b]
        x[a] = s / L[a, a]
    for a in range(n - 1, -1, -1):
        s = x[a]
        for b in range(a + 1, n):
            s -= L[b, a] * x[b]
        x[a] = s / L[a, a]


@njit(cache=True)
def _inverse3(m, out) -> bool:
    """out ← m⁻¹ for a 3 × 3 m by its adjugate; False when m is singular."""
    out[0, 0] = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    out[0, 1] = m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]
    out[0, 2] = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    out[1, 0] = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    out[1, 1] = m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]
    out[1, 2] = m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]
    out[2, 0] = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    out[2, 1] = m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]
    out[2, 2] = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    det = m[0, 0] * out[0, 0] + m[0, 1] * out[1, 0] + m[0, 2] * out[2, 0]
    if not abs(det) > 1e-12 or not np.isfinite(det):
        return False
    for i in range(3):
        for j in range(3):
            out[i, j] /= det
    return True


@njit(cache=True)
def newton_columns(fmeans, fprec, c, mu, G, work) -> bool:
    """G (19, 3) ← Z (I₃ + EᵀZ)⁻¹ with Z = Λ⁻¹C at ``mu`` for component c, so that
    (Λ + C Eᵀ)⁻¹η = δ − G Eᵀδ for δ = Λ⁻¹η (Woodbury; E picks the rotation coordinates).

    C[:, k] = −∂η/∂ε_k − Λ[:, ROT + k] is the part of the derivative of η (:func:`_information`)
    along a rotation ε_k of the estimate that the fixed-point iteration leaves out (the
    transport and the log map's curvature), by forward differences of NEWTON_EPS [rad]. G's
    accuracy sets only how fast :func:`product_step` converges, not where to. False (G then
    not to be used) when Λ or I₃ + EᵀZ is singular."""
    lam, eta = work[0], work[2]
    n = eta.shape[0]
    _information(fmeans, fprec, c, mu, work, lam, False)
    Lb = np.empty((n, n))
    if not _cholesky(lam, Lb):
        return False
    eta0 = eta.copy()
    C = np.empty((n, 3))
    for k in range(3):
        for a in range(n):
            i, j = (a, ROT + k) if a >= ROT + k else (ROT + k, a)
            C[a, k] = lam[i, j]
    moved = mu.copy()
    v = np.zeros(3)
    ex, q = np.empty(4), np.empty(4)
    z = np.empty(n)
    for k in range(3):
        v[:] = 0.0
        v[k] = NEWTON_EPS
        _qexp(v, ex)
        _qmul(ex, mu[4:8], q)
        for i in range(4):
            moved[4 + i] = q[i]
        _information(fmeans, fprec, c, moved, work, lam, False)
        for a in range(n):
            z[a] = -(eta[a] - eta0[a]) / NEWTON_EPS - C[a, k]
        _cho_solve(Lb, z)
        for a in range(n):
            C[a, k] = z[a]  # column k of Z = Λ⁻¹C from here
    m, minv = np.empty((3, 3)), np.empty((3, 3))
    for a in range(3):
        for k in range(3):
            m[a, k] = C[ROT + a, k] + (1.0 if a == k else 0.0)
    if not _inverse3(m, minv):
        return False
    for a in range(n):
        for k in range(3):
            G[a, k] = C[a, 0] * minv[0, k] + C[a, 1] * minv[1, k] + C[a, 2] * minv[2, k]
    return True


@njit(cache=True)
def _information(fmeans, fprec, c, mu, work, lam, tail) -> None:
    """Eq. 1 in the tangent space at ``mu`` (20,) for component c: each factor's mean as
    log_μ(m_j) and its precision transported from T_mj to T_μ (only the rotation rows and
    columns move), summed in information form: ``lam`` (19, 19) ← Λ (the lower triangle),
    ``work[2]`` (19,) ← η = Σ_j P̃_j log_μ(m_j). ``work`` as for :func:`product_step`. With
    ``tail``, only Λ's entries that move with μ are formed (the rotation rows and the t row's
    rotation columns): the rest is what an earlier call for this component left in ``lam``
    with the same factors.

    With T̂ = blkdiag(I₁₅, T_j, 1) (T_j the transport, rows ROT to ROT + 2), P̃_j = T̂ P_j T̂ᵀ
    enters η as T̂ (P_j (T̂ᵀ e_j)) and Λ block by block from P_j: the 16 × 16
    block that does not rotate as it is, the rotation rows by T_j, their 3 × 3 block by
    T_j · T_jᵀ (the same sums as forming P̃_j, ~40 % fewer operations)."""
    p = fmeans.shape[0]
    _, Pt, eta, e, _, T, r, col, _, _ = work
    y, z, TP = Pt[0], Pt[1], Pt[2:5]
    for a in range(N_TAN):
        eta[a] = 0.0
    if tail:
        for a in range(3):
            for b in range(ROT + a + 1):
                lam[ROT + a, b] = 0.0
            lam[18, ROT + a] = 0.0
    else:
        for a in range(N_TAN):
            for b in range(a + 1):
                lam[a, b] = 0.0
    for j in range(p):
        m = fmeans[j, c]
        _log(mu, m, e, r)
        _transport(m[4:8], mu[4:8], T)
        P = fprec[j, c]
        for a in range(N_TAN):  # y = T̂ᵀe
            y[a] = e[a]
        for a in range(3):
            y[ROT + a] = T[0, a] * e[ROT] + T[1, a] * e[ROT + 1] + T[2, a] * e[ROT + 2]
        for a in range(N_TAN):  # z = P y, row by row of the symmetric P (vectorised updates)
            z[a] = 0.0
        for b in range(N_TAN):
            yb = y[b]
            row = P[b]
            for a in range(N_TAN):
                z[a] += row[a] * yb
        for a in range(N_TAN):  # η += T̂ z
            if a < ROT or a > ROT + 2:
                eta[a] += z[a]
        for a in range(3):
            eta[ROT + a] += T[a, 0] * z[ROT] + T[a, 1] * z[ROT + 1] + T[a, 2] * z[ROT + 2]
        if not tail:  # Λ += T̂ P T̂ᵀ (lower triangle). The block that does not rotate:
            for a in range(ROT):
                for b in range(a + 1):
                    lam[a, b] += P[a, b]
            for b in range(ROT):
                lam[18, b] += P[18, b]
            lam[18, 18] += P[18, 18]
        # TP = T P[ROT:ROT + 3, :] (the rotation rows turned)
        for b in range(N_TAN):
            for i in range(3):
                col[i] = P[ROT + i, b]
            for a in range(3):
                TP[a, b] = T[a, 0] * col[0] + T[a, 1] * col[1] + T[a, 2] * col[2]
        for a in range(3):
            row = lam[ROT + a]
            for b in range(ROT):  # the rotation rows, columns 0 to ROT − 1
                row[b] += TP[a, b]
            for b in range(a + 1):  # the rotation block: TP[:, ROT:ROT + 3] Tᵀ
                row[ROT + b] += (
                    TP[a, ROT] * T[b, 0] + TP[a, ROT + 1] * T[b, 1] + TP[a, ROT + 2] * T[b, 2]
                )
        for b in range(3):  # the t row, rotation columns: P[18, ROT:ROT + 3] Tᵀ
            lam[18, ROT + b] += (
                P[18, ROT] * T[b, 0] + P[18, ROT + 1] * T[b, 1] + P[18, ROT + 2] * T[b, 2]
            )


@njit(cache=True)
def _cholesky_tail(a, out) -> bool:
    """``out`` ← the lower Cholesky factor of ``a`` (19, 19), where ``out`` already holds the
    factor of a matrix that differs from ``a`` only in the rotation rows ROT to ROT + 2 and the
    t row's rotation columns (:func:`_information` with ``tail``): the rest of the factor
    depends on neither, so only the rotation rows and the last four columns are formed, each
    entry by the sums of :func:`compliant.linalg_kernel.cholesky` in their order (the same
    factor to the bit). False when ``a`` is not positive definite."""
    for i in range(ROT, ROT + 3):
        ri = out[i]
        for j in range(ROT):
            rj = out[j]
            s = a[i, j]
            for m in range(j):
                s -= ri[m] * rj[m]
            ri[j] = s / rj[j]
    return _cholesky_columns(a, out, ROT)


@njit(cache=True)
def product_step(fmeans, fprec, c, mu, lam, L, w, work, G, newton, tail) -> float:
    """One iteration of Eq. 1 on the manifold for component c at the estimate ``mu`` (20,):
    Λ and η of :func:`_information` at μ, the step δ = H⁻¹η and μ ← exp_μ(δ). H = Λ, the
    fixed-point iteration of :func:`compliant.models.riemannian.product`, or, with ``newton``,
    H ≈ Λ + C Eᵀ, a Newton step: δ = Λ⁻¹η − G Eᵀ Λ⁻¹η with the gain G (19, 3) of
    :func:`newton_columns` (estimated at an earlier estimate, so that the step is Newton's to
    the accuracy with which Λ and C moved since). Both iterations have the fixed point η = 0;
    the second converges in fewer steps when the factors' orientations are far apart (the
    first contracts by ~0.04 a step at the benchmark's goal yaw beyond the demonstrations).
    ``lam`` (19, 19) ← Λ and L (19, 19) ← its Cholesky factor at the old μ, w ← L⁻¹η; with
    ``tail`` only their entries that move with μ (``lam`` and L must then hold this component's
    from a step with the same factors: :func:`_cholesky_tail`). ``work`` = (lam, Pt (19, 19),
    eta, e, delta (19,), T (3, 3), r, col (3,), q, ex (4,)), buffers (its lam is
    :func:`newton_columns`'). Returns ‖δ‖ (−1 when the precision is not positive definite)."""
    _, _, eta, _, delta, _, _, _, q, ex = work
    _information(fmeans, fprec, c, mu, work, lam, tail)
    if not (_cholesky_tail(lam, L) if tail else _cholesky(lam, L)):
        return -1.0
    for a in range(N_TAN):  # w = L⁻¹η, δ = L⁻ᵀw
        s = eta[a]
        for b in range(a):
            s -= L[a, b] * w[b]
        w[a] = s / L[a, a]
    for a in range(N_TAN):
        delta[a] = w[a]
    for a in range(N_TAN - 1, -1, -1):  # by rows of L: contiguous, vectorised updates
        da = delta[a] / L[a, a]
        delta[a] = da
        row = L[a]
        for b in range(a):
            delta[b] -= row[b] * da
    if newton:
        t0, t1, t2 = delta[ROT], delta[ROT + 1], delta[ROT + 2]
        for a in range(N_TAN):
            delta[a] -= G[a, 0] * t0 + G[a, 1] * t1 + G[a, 2] * t2
    # μ ← exp_μ(δ)
    for a in range(3):
        mu[1 + a] += delta[a]
    _qexp(delta[ROT : ROT + 3], ex)
    _qmul(ex, mu[4:8], q)
    norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for i in range(4):
        mu[4 + i] = q[i] / norm
    for a in range(12):
        mu[8 + a] += delta[3 + a]
    mu[0] += delta[18]
    s = 0.0
    for a in range(N_TAN):
        s += delta[a] * delta[a]
    return np.sqrt(s)


@njit(cache=True)
def _gate(log_prior, mu, L, c, t) -> float:
    """log π_c + log N(t | μ_t, Σ_tt) + ½ log 2π of component c (Σ_tt = 1 / l_tt²)."""
    l_tt = L[c, 18, 18]
    z = (t - mu[c, 0]) * l_tt
    return log_prior[c] + np.log(l_tt) - 0.5 * z * z


@njit(cache=True)
def _jumped(rel, rel_full) -> bool:
    """Whether a frame's pose relative to frame 0 moved by more than JUMP_ANGLE [rad] or
    JUMP_SHIFT [m] since ``rel_full`` (the last tick that stepped every component)."""
    for j in range(rel.shape[0]):
        dot = 0.0
        for i in range(4):
            dot += rel[j, i] * rel_full[j, i]
        if 2.0 * np.arccos(min(abs(dot), 1.0)) > JUMP_ANGLE:
            return True
        s = 0.0
        for a in range(3):
            d = rel[j, 4 + a] - rel_full[j, 4 + a]
            s += d * d
        if s > JUMP_SHIFT * JUMP_SHIFT:
            return True
    return False


@njit(cache=True)
def _candidates(log_prior, mu, Ls, phase, h, cycle, cand) -> None:
    """cand ← the components whose gate weight at φ, φ ± h, by their last product (at most K
    ticks old: component ``cycle`` is stepped whatever its weight), is within
    NEGLIGIBLE_LOG_WEIGHT − SKIP_MARGIN of the largest."""
    k = mu.shape[0]
    logw = np.empty(k)
    cand[:] = 0
    cand[cycle] = 1
    for i in range(3):
        t = phase + (0.0 if i == 0 else (-h if i == 1 else h))
        top = -np.inf
        for c in range(k):
            logw[c] = _gate(log_prior, mu, Ls, c, t)
            top = max(top, logw[c])
        for c in range(k):
            if logw[c] - top > NEGLIGIBLE_LOG_WEIGHT - SKIP_MARGIN:
                cand[c] = 1


@njit(cache=True)
def products(rel, model, product_state, phase, h, tol, limit):
    """Eq. 1 on the manifold for the components GMR needs at ``phase`` and ``phase ± h``.

    A full pass (the first tick, or a frame that jumped, :func:`_jumped`) takes one step for
    every component from the chordal start; a warm tick one step, from the last tick's
    product, for the candidates of :func:`_candidates`. Then those whose gate weight is not
    negligible step to convergence (‖δ‖ < ``tol`` / max(w, SHARE_FLOOR) with w the weighted
    gate share of :data:`SHARE_FLOOR`, at most ``limit``). A component's steps are
    Newton steps (:func:`product_step`) once its Newton gain is known: it is estimated
    (:func:`newton_columns`) when the component needs a third step and has none or a step shrinks
    by less than NEWTON_RATE, at most once a tick, and dropped when a Newton step does not halve
    the step before it. ``model`` = (means, lam,
    traces, log_prior); ``product_state`` = (fmeans, fprec, mu (K, 20), Ls (K, 19, 19), ws
    (K, 19), need (K,), cand (K,), warm (2,): [products there, the cycle], rel_full (P, 7),
    counts (5,), work, newton_C (K, 19, 3), newton_ok (K,), lams (K, 19, 19): each component's
    Λ, whose fixed entries a tick's later steps keep). Returns OK or PRODUCT_NOT_PD."""
    means, lam, traces, log_prior = model
    fmeans, fprec, mu, Ls, ws, need, cand, warm, rel_full, cnt, work, nC, n_ok, lams = product_state
    k = mu.shape[0]
    full = warm[0] == 0 or _jumped(rel, rel_full)
    if full:
        cand[:] = 1
        rel_full[:, :] = rel
        cnt[P_FULL] += 1
    else:
        _candidates(log_prior, mu, Ls, phase, h, warm[1], cand)
        warm[1] = (warm[1] + 1) % k
    factors(rel, means, lam, cand, fmeans, fprec)
    steps = np.empty(k)
    for c in range(k):
        if not cand[c]:
            continue
        if full:
            _start(fmeans, traces, c, mu[c])
        steps[c] = product_step(
            fmeans, fprec, c, mu[c], lams[c], Ls[c], ws[c], work, nC[c], n_ok[c], False
        )
        if steps[c] < 0.0:
            warm[0] = 0
            return PRODUCT_NOT_PD
        cnt[P_ITERATIONS] += 1
    logw = np.empty(k)
    share = np.zeros(k)
    need[:] = 0
    for i in range(3):
        t = phase + (0.0 if i == 0 else (-h if i == 1 else h))
        top = -np.inf
        for c in range(k):
            if cand[c]:
                logw[c] = _gate(log_prior, mu, Ls, c, t)
                top = max(top, logw[c])
        total = 0.0
        for c in range(k):
            if cand[c]:
                total += np.exp(logw[c] - top)
        for c in range(k):
            if cand[c] and logw[c] - top > NEGLIGIBLE_LOG_WEIGHT:
                need[c] = 1
                z = (t - mu[c, 0]) * Ls[c, 18, 18]
                share[c] = max(share[c], (1.0 + abs(z)) * np.exp(logw[c] - top) / total)
    unconverged = False
    for c in range(k):
        if not need[c]:
            continue
        n = 1
        estimated = False
        tol_c = tol / max(share[c], SHARE_FLOOR)
        while steps[c] >= tol_c and n < limit:
            last = steps[c]
            newton = n_ok[c] != 0
            steps[c] = product_step(
                fmeans, fprec, c, mu[c], lams[c], Ls[c], ws[c], work, nC[c], newton, True
            )
            if steps[c] < 0.0:
                warm[0] = 0
                return PRODUCT_NOT_PD
            n += 1
            if newton and steps[c] > 0.5 * last:
                n_ok[c] = 0  # not a better iteration here: the fixed-point one again
            elif (
                steps[c] >= tol_c
                and not estimated
                and (steps[c] > NEWTON_RATE * last or n_ok[c] == 0)
            ):
                n_ok[c] = newton_columns(fmeans, fprec, c, mu[c], nC[c], work)
                estimated = True
                cnt[P_NEWTON] += 1
        cnt[P_ITERATIONS] += n - 1
        if steps[c] >= tol_c:
            unconverged = True
        if mu[c, 4] < 0.0:  # canonical, as the reference's product returns it
            for i in range(4):
                mu[c, 4 + i] = -mu[c, 4 + i]
    warm[0] = 1
    cnt[P_TICKS] += 1
    if unconverged:
        cnt[P_UNCONVERGED] += 1
    return OK


@njit(cache=True)
def _conditionals(mu, Ls, need, log_prior, gate_args, W2, b2, mu_out, C) -> int:
    """The GMR arrays of :func:`compliant.models.gmr_kernel.predict` for the needed components
    (the first n rows): the gate of t (centre, L2, l, log π + log_norm), the tangent conditional
    means v = W (t − μ_t) side by side and the conditional covariances C = Λ_oo⁻¹ =
    L_oo⁻ᵀL_oo⁻¹ (Bishop 2006, Eq. 2.73–2.75). Returns n."""
    centre, L2, l_off, log_w0 = gate_args
    k = mu.shape[0]
    n = 0
    total = 0.0
    for c in range(k):
        if need[c]:
            total += mu[c, 0]
            n += 1
    centre[0] = total / n
    Linv = np.empty((18, 18))
    Ck = np.empty((18, 18))
    half = np.sqrt(0.5)
    row = 0
    for c in range(k):
        if not need[c]:
            continue
        L = Ls[c]
        l_tt = L[18, 18]
        L2[0, row] = half * l_tt
        l_off[row] = half * l_tt * (mu[c, 0] - centre[0])
        log_w0[row] = log_prior[c] + np.log(l_tt) - 0.5 * np.log(2.0 * np.pi)
        _lower_inverse(L, 18, Linv)  # L_oo⁻¹
        for a in range(18):  # W = −L_oo⁻ᵀ l_toᵀ, into the law's order
            s = 0.0
            for m in range(a, 18):
                s -= Linv[m, a] * L[18, m]
            W2[0, 18 * row + OUT[a]] = s
            b2[18 * row + OUT[a]] = -s * mu[c, 0]
        # C = L_oo⁻ᵀ L_oo⁻¹: the lower triangle as sums of rows m of L_oo⁻¹, then both
        # triangles of the law's order
        for a in range(18):
            for b in range(a + 1):
                Ck[a, b] = 0.0
        m = 0
        while m + 1 < 18:  # two rows at a time, each entry's terms in the same order
            l0, l1 = Linv[m], Linv[m + 1]
            for a in range(m + 1):
                v0, v1 = l0[a], l1[a]
                ca = Ck[a]
                for b in range(a + 1):
                    ca[b] = (ca[b] + v0 * l0[b]) + v1 * l1[b]
            ca = Ck[m + 1]  # row m + 1 of L_oo⁻¹ is zero beyond its diagonal
            v1 = l1[m + 1]
            for b in range(m + 2):
                ca[b] += v1 * l1[b]
            m += 2
        Cr = C[row]
        for a in range(18):
            oa = OUT[a]
            for b in range(a + 1):
                Cr[oa, OUT[b]] = Cr[OUT[b], oa] = Ck[a, b]
        for a in range(19):
            mu_out[row, a] = mu[c, 1 + a]
        row += 1
    return n


@njit(cache=True)
def _rates(phase, h, n, gate_args, W2, b2, mu_out, dzeta) -> None:
    """dzeta[6:] ← the central difference in φ of the GMR means of [ẋ, ω, f, τ] (Euclidean:
    Σ_k h_k(t) (μ_k,out + W_k t + b_k)), from the gate at φ ± h."""
    centre, L2, l_off, log_w0 = gate_args
    mean = np.zeros((2, 12))
    logw = np.empty(n)
    for i in range(2):
        t = phase - h if i == 0 else phase + h
        top = -np.inf
        for c in range(n):
            z = (t - centre[0]) * L2[0, c] - l_off[c]
            logw[c] = log_w0[c] - z * z
            top = max(top, logw[c])
        total = 0.0
        for c in range(n):
            logw[c] = np.exp(logw[c] - top)
            total += logw[c]
        for c in range(n):
            wc = logw[c] / total
            for a in range(12):
                j = 18 * c + 6 + a
                mean[i, a] += wc * (mu_out[c, 7 + a] + W2[0, j] * t + b2[j])
    for a in range(12):
        dzeta[6 + a] = (mean[1, a] - mean[0, a]) / (2.0 * h)


@njit(cache=True)
def _turn_back(positions, quats, ref, cov_in, zeta_bar, cov, dzeta) -> None:
    """The reference from frame 0's coordinates to the base frame: x̄ = R₀x̄' + p₀,
    q̄ = q₀ ⊗ q̄', every vector (and the rows of ζ̄̇) by R₀, Σ̂ = T Σ̂' Tᵀ with
    T = blkdiag(R₀ × 6)."""
    R0 = np.empty((3, 3))
    _rotation(quats[0], R0)
    for blk in range(5):  # x, ẋ, ω, f, τ of the ambient reference
        base = 0 if blk == 0 else 4 + 3 * blk
        for a in range(3):
            s = positions[0, a] if blk == 0 else 0.0
            for m in range(3):
                s += R0[a, m] * ref[base + m]
            zeta_bar[base + a] = s
    _qmul(quats[0], ref[3:7], zeta_bar[3:7])
    if zeta_bar[3] < 0.0:
        for i in range(4):
            zeta_bar[3 + i] = -zeta_bar[3 + i]
    tmp = np.empty((18, 18))
    v = np.empty(3)
    for blk in range(6):
        for a in range(3):
            s = 0.0
            for m in range(3):
                s += R0[a, m] * dzeta[3 * blk + m]
            v[a] = s
        for a in range(3):
            dzeta[3 * blk + a] = v[a]
    for r in range(18):
        for blk in range(6):
            for a in range(3):
                s = 0.0
                for m in range(3):
                    s += cov_in[r, 3 * blk + m] * R0[a, m]
                tmp[r, 3 * blk + a] = s
    for blk in range(6):
        for a in range(3):
            r = 3 * blk + a
            for m in range(18):
                s = 0.0
                for i in range(3):
                    s += R0[a, i] * tmp[3 * blk + i, m]
                cov[r, m] = s


@njit(cache=True)
def reference(
    positions, quats, phase, model, product_state, gmr_args, layout, settings, zeta_bar, cov, dzeta
) -> int:
    """ζ̄ (19,), Σ̂ (18, 18) and ζ̄̇ (18,) at ``phase`` for the frames of the poses (``quats``
    canonical, :func:`check_poses`): the factors, the products on the manifold, GMR at the
    phase by :func:`compliant.models.gmr_kernel.predict` and the rates, turned back to the base
    frame. ``model`` and ``product_state`` as for :func:`products`; ``gmr_args`` = (centre,
    L2, l, log_w0, W2, b2, mu_out, C, mean (1, 19), cov (1, 18, 18), rel (P, 7)) buffers;
    ``settings`` = (h, product tol, product limit, moment iterations, moment tol)."""
    mu, Ls, need = product_state[2], product_state[3], product_state[5]
    centre, L2, l_off, log_w0, W2, b2, mu_out, C, g_mean, g_cov, rel = gmr_args
    e_amb, e_tan, q_amb, q_tan = layout
    h, tol, limit, moment_iter, moment_tol = settings
    relative_poses(positions, quats, rel)
    status = products(rel, model, product_state, phase, h, tol, int(limit))
    if status != OK:
        return status
    log_prior = model[3]
    gate_args = (centre, L2, l_off, log_w0)
    n = _conditionals(mu, Ls, need, log_prior, gate_args, W2, b2, mu_out, C)
    X = np.empty((1, 1))
    X[0, 0] = phase
    _gmr_predict(
        X,
        centre,
        L2[:, :n],
        l_off[:n],
        log_w0[:n],
        W2[:, : 18 * n],
        b2[: 18 * n],
        mu_out[:n],
        C[:n],
        e_amb,
        e_tan,
        q_amb,
        q_tan,
        False,
        int(moment_iter),
        moment_tol,
        g_mean,
        g_cov,
    )
    ref = g_mean[0]
    for a in range(3):  # the pose part of ζ̄̇: the regressed velocities [x̄̇, ω̄]
        dzeta[a] = ref[7 + a]
        dzeta[3 + a] = ref[10 + a]
    _rates(phase, h, n, gate_args, W2, b2, mu_out, dzeta)
    _turn_back(positions, quats, ref, g_cov[0], zeta_bar, cov, dzeta)
    return OK


@njit(cache=True)
def chart(zeta, zeta_bar, unit_tol, z, zb) -> int:
    """The measured state and the reference in the reference's chart (18,): z ← [x, log(q̄, q),
    ẋ, ω, f, τ], zb ← [x̄, 0, x̄̇, ω̄, f̄, τ̄]. NONFINITE_ZETA or NOT_UNIT_ZETA for a bad
    ``zeta``."""
    s = 0.0
    for a in range(N_ZETA):
        if not np.isfinite(zeta[a]):
            return NONFINITE_ZETA
    for i in range(4):
        s += zeta[3 + i] * zeta[3 + i]
    norm = np.sqrt(s)
    if abs(norm - 1.0) > unit_tol:
        return NOT_UNIT_ZETA
    q = np.empty(4)
    for i in range(4):
        q[i] = zeta[3 + i] / norm
    r = np.empty(3)
    _qlog_rel(q, zeta_bar[3:7], r)
    for a in range(3):
        z[a] = zeta[a]
        zb[a] = zeta_bar[a]
        z[3 + a] = r[a]
        zb[3 + a] = 0.0
    for a in range(12):
        z[6 + a] = zeta[7 + a]
        zb[6 + a] = zeta_bar[7 + a]
    return OK


@njit(cache=True)
def laws(cov, z, zb, dzeta, rate, blocks, riccati, index, settings, cold, u) -> int:
    """For each block b of the law (its tangent indices ``idx[b]``, its commands ``part[b]``):
    Q = ((Σ̂ + reg) ∘ mask)⁻¹ on the block, the warm Riccati solve of
    :func:`compliant.gains.online_kernel.warm_solve` and Eq. 7 and 9 (``online_kernel.law``)
    into u[part[b]]; ``cold[b]`` ← 1 where the warm solve could not answer (Q is then set and
    the caller solves the block cold; the return is then COLD). ``blocks`` = (idx, part,
    Amat, g, reg, mask, r_u), ``riccati`` = (Q, S, hist, score, preds, lu, piv, state,
    counts), ``settings`` = (rtol, max_iter, refresh2, decay, feedforward)."""
    idx, part, Amat, g, reg, mask, r_u = blocks
    Q, S, hist, score, preds, lu, piv, state, counts = riccati
    rtol, max_iter, refresh2, decay, feedforward = settings
    nb, n = idx.shape
    d = part.shape[1]
    cb = np.empty((n, n))
    zz = np.empty(n)
    zzb = np.empty(n)
    dz = np.empty(n)
    ub = np.empty(d)
    result = OK
    for b in range(nb):
        for r in range(n):
            zz[r] = z[idx[b, r]]
            zzb[r] = zb[idx[b, r]]
            dz[r] = dzeta[idx[b, r]]
            for m in range(n):
                cb[r, m] = cov[idx[b, r], idx[b, m]]
        q_min = state_cost(cb, reg[b], mask[b], Q[b])
        if q_min < 0.0:
            return COV_NOT_PD
        counts[b, 0] += 1
        if not warm_solve(
            Q[b],
            q_min,
            S[b],
            hist[b],
            score[b],
            preds[b],
            lu[b],
            piv[b],
            state[b],
            counts[b],
            Amat,
            g[b],
            index,
            rtol,
            max_iter,
            refresh2,
            decay,
        ):
            cold[b] = 1
            result = COLD
            continue
        cold[b] = 0
        status = law(S[b], zz, zzb, dz, rate, Amat, g[b], feedforward != 0.0, r_u[b], ub)
        if status != OK:
            return status
        for a in range(d):
            u[part[b, a]] = ub[a]
    return result


@njit(cache=True)
def tick(
    zeta,
    positions,
    quats_in,
    phase,
    rate,
    unit_tol,
    model,
    product_state,
    gmr_args,
    layout,
    ref_settings,
    buffers,
    blocks,
    riccati,
    index,
    law_settings,
    cold,
    out,
) -> int:
    """One tick of :class:`~compliant.gains.pose_online.PoseOnlineReference` in one call:
    :func:`check_poses`, :func:`reference`, :func:`chart` and :func:`laws` (``buffers`` =
    (quats, zeta_bar, cov, dzeta, z, zb)): out (25,) ← [u, ζ̄]. Returns the first status that
    is not OK (BAD_ARGUMENTS, before anything is done, when ``zeta``, ``positions``,
    ``quats_in`` or ``out`` has another shape than the model's or ``phase`` is not finite);
    blocks left to solve cold are marked in ``cold`` (ζ̄ is then in ``out``)."""
    quats, zeta_bar, cov, dzeta, z, zb = buffers
    p = quats.shape[0]
    if (
        zeta.shape[0] != N_ZETA
        or positions.shape[0] != p
        or positions.shape[1] != 3
        or quats_in.shape[0] != p
        or quats_in.shape[1] != 4
        or out.shape[0] != N_U + N_ZETA
        or not np.isfinite(phase)
    ):
        return BAD_ARGUMENTS
    status = check_poses(positions, quats_in, unit_tol, quats)
    if status != OK:
        return status
    status = reference(
        positions,
        quats,
        phase,
        model,
        product_state,
        gmr_args,
        layout,
        ref_settings,
        zeta_bar,
        cov,
        dzeta,
    )
    if status != OK:
        return status
    for a in range(N_ZETA):
        out[N_U + a] = zeta_bar[a]
    status = chart(zeta, zeta_bar, unit_tol, z, zb)
    if status != OK:
        return status
    return laws(cov, z, zb, dzeta, rate, blocks, riccati, index, law_settings, cold, out[:N_U])
