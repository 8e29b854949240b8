"""Compiled kernels of the numerics layer: small dense factorisations and the single-equation
fast path of :func:`compliant.linalg.solve_care`.

For one small equation (n = 9 in the report) the cost of :func:`~compliant.linalg.solve_care`'s
NumPy code is call overhead, not arithmetic: ~60 calls on 9×9 matrices. :func:`care_single`
does the same doubling (SDA) and the same acceptance test in loops compiled by Numba; whatever
it cannot accept on its own (an argument check that fails, a shift it cannot use, no
convergence, a residual the acceptance test refuses, a closed loop the Lyapunov certificate
cannot prove Hurwitz) it hands back to the NumPy path, which checks, reports and rescues as
before. The algorithm and its references are in :mod:`compliant.linalg`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)


@njit(cache=True)
def cholesky(a, out) -> bool:
    """Lower Cholesky factor of the symmetric ``a`` (its lower triangle read) into ``out``;
    False when ``a`` is not positive definite (a pivot ≤ 0 or not finite)."""
    return cholesky_columns(a, out, 0)


@njit(cache=True)
def cholesky_columns(a, out, start) -> bool:
    """Columns ``start`` to n − 1 of the lower Cholesky factor of ``a`` into ``out``, whose
    columns before ``start`` already hold the factor's (``start`` = 0: the whole factor).

    Four rows of a column at a time: each entry's sum runs over m in order, as one row at a
    time would (the same factor to the bit), but four independent sums hide the latency of
    the additions (0.74 against 0.84 µs for n = 19 here)."""
    n = a.shape[0]
    for j in range(start, n):
        rj = out[j]
        s = a[j, j]
        for m in range(j):
            s -= rj[m] * rj[m]
        if not s > 0.0 or not np.isfinite(s):
            return False
        d = np.sqrt(s)
        rj[j] = d
        i = j + 1
        while i + 3 < n:
            r0, r1, r2, r3 = out[i], out[i + 1], out[i + 2], out[i + 3]
            s0, s1, s2, s3 = a[i, j], a[i + 1, j], a[i + 2, j], a[i + 3, j]
            for m in range(j):
                v = rj[m]
                s0 -= r0[m] * v
                s1 -= r1[m] * v
                s2 -= r2[m] * v
                s3 -= r3[m] * v
            r0[j], r1[j], r2[j], r3[j] = s0 / d, s1 / d, s2 / d, s3 / d
            i += 4
        for rest in range(i, n):
            ri = out[rest]
            s = a[rest, j]
            for m in range(j):
                s -= ri[m] * rj[m]
            ri[j] = s / d
        for i in range(j):
            out[i, j] = 0.0
    return True


@njit(cache=True)
def solve(M, X) -> bool:
    """X ← M⁻¹X by Gaussian elimination with partial pivoting (M is overwritten); False when a
    pivot is zero or not finite (M singular), as LAPACK's getrf reports."""
    n, k = M.shape[0], X.shape[1]
    for c in range(n):
        piv = c
        best = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > best:
                piv, best = r, abs(M[r, c])
        if not best > 0.0 or not np.isfinite(best):
            return False
        if piv != c:
            for m in range(n):
                M[c, m], M[piv, m] = M[piv, m], M[c, m]
            for m in range(k):
                X[c, m], X[piv, m] = X[piv, m], X[c, m]
        inv = 1.0 / M[c, c]
        for r in range(c + 1, n):
            f = M[r, c] * inv
            if f == 0.0:
                continue
            for m in range(c + 1, n):
                M[r, m] -= f * M[c, m]
            for m in range(k):
                X[r, m] -= f * X[c, m]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / M[c, c]
        for m in range(k):
            s = X[c, m]
            for q in range(c + 1, n):
                s -= M[c, q] * X[q, m]
            X[c, m] = s * inv
    return True


@njit(cache=True)
def _inverse(M, out) -> bool:
    """``out`` ← M⁻¹ (M unchanged); False when M is singular."""
    n = M.shape[0]
    out[:, :] = 0.0
    for i in range(n):
        out[i, i] = 1.0
    return solve(M.copy(), out)


@njit(cache=True)
def _log_abs_det(M) -> float:
    """log |det M| from the LU factors :func:`solve` leaves (M unchanged); −inf when M is
    singular."""
    U = M.copy()
    n = U.shape[0]
    if not solve(U, np.empty((n, 0))):
        return -np.inf
    out = 0.0
    for c in range(n):
        out += np.log(abs(U[c, c]))
    return out


@njit(cache=True)
def _norm1(M) -> float:
    n = M.shape[0]
    top = 0.0
    for c in range(M.shape[1]):
        s = 0.0
        for r in range(n):
            s += abs(M[r, c])
        top = max(top, s)
    return top


@njit(cache=True)
def _fro(M) -> float:
    return np.sqrt(np.sum(M * M))


@njit(cache=True)
def _symmetric(M, rtol) -> bool:
    """Whether max |M − Mᵀ| ≤ rtol · max |M| (``solve_care``'s test), all entries finite."""
    n = M.shape[0]
    asym = 0.0
    scale = 0.0
    for r in range(n):
        for c in range(n):
            v = M[r, c]
            if not np.isfinite(v):
                return False
            scale = max(scale, abs(v))
            asym = max(asym, abs(v - M[c, r]))
    return asym <= rtol * scale


@njit(cache=True)
def _certified_pd(M, margin) -> bool:
    n = M.shape[0]
    shifted = M.copy()
    for i in range(n):
        shifted[i, i] -= margin
    return cholesky(shifted, np.empty((n, n)))


@njit(cache=True)
def care_single(
    A,
    B,
    Q,
    R,
    max_iter,
    tol,
    accurate,
    level_factor,
    sym_rtol,
    psd_rtol,
    sda_tol,
    sda_e_tol,
    shift_max_cond,
    shift_factors,
    cert_rtol,
):
    """The stabilizing solution S (n, n) of AᵀS + SA − SBR⁻¹BᵀS + Q = 0 for one equation, and
    whether it is accepted: every argument check of ``solve_care`` passed (finite, Q and R
    symmetric, Q ⪰ 0, R ≻ 0), SDA converged, the relative residual (``care_residual``'s,
    against the sizes of the terms) is ≤ min(``tol``, ``accurate``) or ≤ ``tol`` and
    ``level_factor`` times its rounding level (``compliant.linalg._accepted``), and the
    Lyapunov certificate proves A − GS Hurwitz. When not accepted, S is meaningless and the
    caller takes the general path. The constants are ``compliant.linalg``'s."""
    n, m = B.shape[0], B.shape[1]
    S = np.zeros((n, n))
    if not (np.isfinite(A).all() and np.isfinite(B).all()):
        return S, False
    if not (_symmetric(Q, sym_rtol) and _symmetric(R, sym_rtol)):
        return S, False
    Qs = 0.5 * (Q + Q.T)
    Rs = 0.5 * (R + R.T)
    delta = max(psd_rtol * _fro(Qs), 2.2250738585072014e-308)
    if not _certified_pd(Qs, -delta):
        return S, False
    L = np.empty((m, m))
    if not cholesky(Rs, L):
        return S, False
    # G = YᵀY with Y = L⁻¹Bᵀ (forward substitution), symmetric positive semi-definite.
    Y = np.empty((m, n))
    for c in range(n):
        for r in range(m):
            s = B[c, r]
            for q in range(r):
                s -= L[r, q] * Y[q, c]
            Y[r, c] = s / L[r, r]
    G = Y.T @ Y
    G = 0.5 * (G + G.T)
    H = np.empty((2 * n, 2 * n))
    H[:n, :n] = A
    H[:n, n:] = -G
    H[n:, :n] = -Qs
    H[n:, n:] = -A.T
    logdet = _log_abs_det(H)
    gamma = np.exp(logdet / (2 * n))
    if not (gamma > 0.0 and np.isfinite(gamma)):
        return S, False
    eye = np.eye(n)
    Abi = np.empty((n, n))
    found = False
    for factor in shift_factors:
        g = gamma * factor
        Ab = A - g * eye
        if _inverse(Ab, Abi) and _norm1(Ab) * _norm1(Abi) <= shift_max_cond:
            gamma = g
            found = True
            break
    if not found:
        return S, False
    g2 = 2.0 * gamma
    GA = G @ Abi.T
    W_inv = np.empty((n, n))
    if not _inverse(A - gamma * eye + GA @ Qs, W_inv):
        return S, False
    E = eye + g2 * W_inv
    Gk = g2 * (W_inv @ GA)
    Hk = g2 * (W_inv.T @ (Qs @ Abi))
    Gk = 0.5 * (Gk + Gk.T)
    Hk = 0.5 * (Hk + Hk.T)
    M_inv = np.empty((n, n))
    tol2 = sda_tol * sda_tol
    converged = False
    for _ in range(max_iter):
        if not _inverse(eye + Gk @ Hk, M_inv):
            return S, False
        EM = E @ M_inv
        ME = M_inv @ E
        Gk = Gk + EM @ (Gk @ E.T)
        dH = ME.T @ (Hk @ E)
        Hk = Hk + dH
        E = EM @ E
        step2 = np.sum(dH * dH)
        size2 = np.sum(Hk * Hk)
        if not (np.isfinite(step2) and np.isfinite(size2)):
            return S, False
        if step2 <= tol2 * size2 and np.abs(E).max() <= sda_e_tol:
            converged = True
            break
    if not converged:
        return S, False
    S = 0.5 * (Hk + Hk.T)
    AtS = A.T @ S
    SA = S @ A
    quad = S @ G @ S
    # care_residual's measure: against the sizes of the four terms, 0 where all vanish (Q = 0
    # on a stable A gives S = 0; the certificate below then hands it back to NumPy).
    terms = _fro(AtS) + _fro(SA) + _fro(quad) + _fro(Qs)
    res = _fro(AtS + SA - quad + Qs) / terms if terms > 0.0 else 0.0
    if not res <= min(tol, accurate):
        # Accepted all the same within level_factor of the residual's rounding level
        # (compliant.linalg._rounding_level), if within tol.
        if not res <= tol:
            return S, False
        aS = np.abs(S)
        bound = _fro(np.abs(A.T) @ aS) + _fro(aS @ np.abs(A)) + _fro(aS @ np.abs(G) @ aS)
        level = 0.5 * 2.220446049250313e-16 * (bound + _fro(Qs)) / terms
        if not res <= level_factor * level:
            return S, False
    Ac = A - G @ S
    AcS = Ac.T @ S
    N = -(AcS + AcS.T)
    ok = _certified_pd(S, cert_rtol * _fro(S)) and _certified_pd(N, cert_rtol * _fro(AcS))
    return S, ok


@njit(cache=True)
def eigh_jacobi(a, w, V) -> None:
    """Eigen-decomposition of the symmetric ``a`` (n, n) by cyclic Jacobi rotations:
    eigenvalues ascending into ``w`` (n,), the orthonormal eigenvectors as the columns of
    ``V`` (n, n); ``a`` is not changed.

    Each rotation zeroes one off-diagonal pair with the smaller root t of t² + 2θt − 1 = 0,
    θ = (a_qq − a_pp) / (2 a_pq) (Golub and Van Loan, Matrix Computations, 4th ed., §8.5);
    sweeps stop once the off-diagonal mass is below the unit roundoff squared times the
    matrix's (at most 60 sweeps: NaN in, NaN out). For the small matrices of the 1 kHz loop
    (3×3, 6×6) this is a few hundred flops and as accurate as LAPACK's tridiagonal QR.
    """
    n = a.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = a[i, j]
            V[i, j] = 1.0 if i == j else 0.0
    total = 0.0
    for i in range(n):
        for j in range(n):
            total += A[i, j] * A[i, j]
    for _ in range(60):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if not off > 1.2e-32 * total:  # (2⁻⁵³)² times the mass; also when total is 0
            break
        for p in range(n):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:  # θ² would overflow: t ≈ 1/(2θ)
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A ← A G, then Gᵀ A; V ← V G
                    akp, akq = A[k, p], A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(n):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(n):
        w[i] = A[i, i]
    for i in range(1, n):  # insertion sort of the pairs, ascending
        j = i
        while j > 0 and w[j - 1] > w[j]:
            w[j - 1], w[j] = w[j], w[j - 1]
            for k in range(n):
                V[k, j - 1], V[k, j] = V[k, j], V[k, j - 1]
            j -= 1


@njit(cache=True)
def solve_symmetric_lstsq(a, B, rcond) -> None:
    """B ← the minimum-norm least-squares solution of a X = B for a symmetric ``a`` (n, n),
    B (n, k): ``V diag(1/λ) Vᵀ B`` over the eigenvalues with |λ| > rcond · max |λ| (for a
    symmetric matrix its singular values are the |λ|, so this is LAPACK's ``gelsd`` answer
    with that ``rcond``). The fallback of the loop's SPD solves at a singularity."""
    n, k = a.shape[0], B.shape[1]
    w = np.empty(n)
    V = np.empty((n, n))
    eigh_jacobi(a, w, V)
    top = 0.0
    for i in range(n):
        top = max(top, abs(w[i]))
    C = np.zeros((n, k))  # Vᵀ B, scaled by 1/λ where λ is kept
    for i in range(n):
        if not abs(w[i]) > rcond * top:
            continue
        for c in range(k):
            s = 0.0
            for m in range(n):
                s += V[m, i] * B[m, c]
            C[i, c] = s / w[i]
    for r in range(n):
        for c in range(k):
            s = 0.0
            for i in range(n):
                s += V[r, i] * C[i, c]
            B[r, c] = s
