"""Compiled kernels of :class:`~compliant.gains.online.OnlineReference` (issue 12, item 4).

One online tick is ~80 small array operations (9×9 and 10×10 matrices, K = 12 components);
in NumPy each costs a microsecond or two of call overhead whatever its size, which put the
tick at 120–250 µs. These functions do the same arithmetic in loops compiled by Numba, with
every buffer allocated once by the caller; :func:`tick` runs a whole tick in one call
(issue 20, item 7: a chain of compiled calls still paid ~1 µs of Python a call). The
algorithms, and why each is exact, are in :mod:`compliant.gains.online`'s docstring; the
functions here return a status code instead of raising, so that the caller names the argument
at fault (0: done).

Index conventions: a frame's rows and columns are ordered [o, t] (o = [x, ẋ, f], 3d entries;
t last), so that the Cholesky factor of a product's precision holds the conditional of o
given t; ``perm`` maps that order to the model's [t, o].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.linalg_kernel import cholesky as _cholesky
from compliant.linalg_kernel import solve as _solve

#: Frame matrices whose Gram matrices AᵀA are the identity to this (Frobenius norm) are
#: inverted by their transposes; rotations built from cos/sin are orthogonal to ~1e-16.
ORTHO_TOL = 1e-12

#: Status codes of the kernels; SINGULAR_FRAME + j names frame j.
OK, PRODUCT_NOT_PD, COV_NOT_PD, FEEDFORWARD_SINGULAR = 0, 2, 3, 4
NONFINITE_A, NONFINITE_B, NONFINITE_ZETA, SINGULAR_FRAME = 5, 6, 7, 100


@njit(cache=True)
def _lower_inverse(L, n, out) -> None:
    """Inverse of the leading n×n block of the lower-triangular ``L`` into ``out[:n, :n]``.

    Row by row (row i from the rows above it, two at a time), so that each inner loop is an
    independent update along a row of ``out``; each entry's sum runs over the same terms in the
    same order as the column-by-column substitution, so that the answer is the same to the bit
    (0.78 against 1.00 µs for n = 18 here with two rows at a time)."""
    for i in range(n):
        row = out[i]
        for c in range(n):
            row[c] = 0.0
        row[i] = 1.0
        m = 0
        while m + 1 < i:
            l0, l1 = L[i, m], L[i, m + 1]
            o0, o1 = out[m], out[m + 1]
            for c in range(m + 1):
                row[c] = (row[c] - l0 * o0[c]) - l1 * o1[c]
            row[m + 1] -= l1 * o1[m + 1]  # row m of the inverse is zero beyond its diagonal
            m += 2
        if m < i:
            lim = L[i, m]
            om = out[m]
            for c in range(m + 1):
                row[c] -= lim * om[c]
        d = L[i, i]
        for c in range(i + 1):
            row[c] = row[c] / d


@njit(cache=True)
def frame_rows(A, perm, known, rows, stale) -> int:
    """rows_j = (A_j⁻ᵀ)[perm] for each frame j whose matrix differs from ``known[j]`` (or all
    when ``stale`` is set on entry); ``stale[j]`` says on return which were formed, and
    ``known`` is updated; NONFINITE_A when A holds NaN or inf. A_jᵀ's rows when A_j is
    orthogonal to ``ORTHO_TOL``, else the inverse's (LU); SINGULAR_FRAME + j when frame j is
    singular."""
    p, D = A.shape[0], A.shape[1]
    inv = np.empty((D, D))
    for j in range(p):  # all of A checked before anything is kept
        for a in range(D):
            for m in range(D):
                if not np.isfinite(A[j, a, m]):
                    return NONFINITE_A
                if A[j, a, m] != known[j, a, m]:
                    stale[j] = True
    for j in range(p):
        if not stale[j]:
            continue
        known[j] = A[j]
        err = 0.0
        for a in range(D):
            for c in range(D):
                g = -1.0 if a == c else 0.0
                for m in range(D):
                    g += A[j, m, a] * A[j, m, c]
                err += g * g
        if err <= ORTHO_TOL * ORTHO_TOL:
            for r in range(D):
                for c in range(D):
                    rows[j, r, c] = A[j, perm[r], c]  # A⁻ᵀ = A
            continue
        work = A[j].copy()
        inv[:, :] = 0.0
        for a in range(D):
            inv[a, a] = 1.0
        if not _solve(work, inv):
            known[j, 0, 0] = np.nan  # never equal: the next call forms (and refuses) it again
            return SINGULAR_FRAME + j
        for r in range(D):
            for c in range(D):
                rows[j, r, c] = inv[c, perm[r]]  # (A⁻ᵀ)[perm[r], c] = A⁻¹[c, perm[r]]
    return OK


@njit(cache=True)
def frame_information(rows, lam, eta, stale, Y, c) -> None:
    """Y_k^(j) = rows_j Λ_k^(j) rows_jᵀ and c_k^(j) = rows_j η_k^(j) ([o, t] order) for the
    frames whose ``stale[j]`` is set — the frame-dependent halves of Eq. 1 in information form
    (Calinon 2016, Eq. 5), kept while a frame's matrix does not change. Only Y's lower
    triangle is written (it is symmetric, and read so). The zeros of rows_j are skipped: a
    frame of the transport, blkdiag(1, R, R, R), has at most 3 entries a row."""
    p, k, D = lam.shape[0], lam.shape[1], lam.shape[2]
    tmp = np.empty((D, D))
    nz = np.empty((D, D), dtype=np.int64)  # column indices of each row's nonzeros
    count = np.empty(D, dtype=np.int64)
    for j in range(p):
        if not stale[j]:
            continue
        R = rows[j]
        for r in range(D):
            count[r] = 0
            for a in range(D):
                if R[r, a] != 0.0:
                    nz[r, count[r]] = a
                    count[r] += 1
        for q in range(k):
            L = lam[j, q]
            for r in range(D):
                s = 0.0
                for m in range(D):
                    tmp[r, m] = 0.0
                for i in range(count[r]):
                    a = nz[r, i]
                    w = R[r, a]
                    s += w * eta[j, q, a]
                    for m in range(D):
                        tmp[r, m] += w * L[a, m]
                c[j, q, r] = s
            for r in range(D):
                for m in range(r + 1):
                    s = 0.0
                    for i in range(count[m]):
                        a = nz[m, i]
                        s += tmp[r, a] * R[m, a]
                    Y[j, q, r, m] = s


#: A component whose gate weight, relative to the largest, is below e^NEGLIGIBLE_LOG_WEIGHT
#: (1e-25) at t and t ± h is left out of GMR's sums, and its conditional (the inverse factor,
#: Σ^{o|t}, base and W) is not formed: its share of ζ̄ and Σ̂ is below 1e-25 times its
#: distance from ζ̄ (squared, plus its covariance, for Σ̂) — below rounding unless its mean
#: lies ~1e4 times farther than Σ̂ + reg's scale (the transport: means within a metre and
#: 50 N of each other against reg ≥ 1e-6 m² and 0.04 N², a share below 1e-18 of Σ̂ + reg).
NEGLIGIBLE_LOG_WEIGHT = -57.5


@njit(cache=True)
def _lower_inverse_diag(L, n, recip, out) -> None:
    """:func:`_lower_inverse` with the reciprocals ``recip`` of L's diagonal given."""
    for i in range(n):
        row = out[i]
        for c in range(n):
            row[c] = 0.0
        row[i] = 1.0
        for m in range(i):
            lim = L[i, m]
            om = out[m]
            for c in range(m + 1):
                row[c] -= lim * om[c]
        d = recip[i]
        for c in range(i + 1):
            row[c] = row[c] * d


@njit(cache=True)
def product_gmr(Y, c, b, perm, log_prior, phase, h, zeta_bar, cov, dzeta_bar, cond, bw) -> int:
    """Eq. 1 for all K and GMR on t at ``phase`` [s] (and ± ``h`` for the central difference):
    ζ̄, Σ̂ and ζ̄̇ = [x̄̇, d[x̄̇, f̄]/dφ] written into ``zeta_bar``, ``cov``, ``dzeta_bar``.

    Per component, with Λ_k = Σ_j Y_k^(j), η_k = Σ_j (c_k^(j) + Y_k^(j) b_j) in [o, t] order
    and its Cholesky factor L = [[L_oo, 0], [l_to, l_tt]] (Bishop 2006, Eq. 2.73–2.75;
    Calinon 2016, Eq. 10–12): Σ^{o|t} = L_oo⁻ᵀL_oo⁻¹, μ^{o|t} = base + W t with
    base = L_oo⁻ᵀ w_o, W = −L_oo⁻ᵀ l_toᵀ, w = L⁻¹η; Σ^{tt} = 1/l_tt², μ^t = w_t/l_tt. The
    conditional is formed only for the components whose gate weight is not negligible
    (:data:`NEGLIGIBLE_LOG_WEIGHT`). ``cond`` (K, n, n) and ``bw`` (K, 2n) are work buffers.
    NONFINITE_B when b holds NaN or inf, PRODUCT_NOT_PD when a product is not positive
    definite."""
    p, k, D = Y.shape[0], Y.shape[1], Y.shape[2]
    n = D - 1
    lam = np.empty((D, D))
    eta = np.empty(D)
    Ls = np.empty((k, D, D))
    ws = np.empty((k, D))
    Linv = np.empty((D, D))
    recip = np.empty(D)
    bp = np.empty((p, D))
    mu_t = np.empty(k)
    prec = np.empty(k)  # 1 / Σ^{tt} = l_tt²
    gate = np.empty(k)
    for j in range(p):
        for r in range(D):
            if not np.isfinite(b[j, r]):
                return NONFINITE_B
            bp[j, r] = b[j, perm[r]]
    for q in range(k):
        for r in range(D):
            s = 0.0
            for j in range(p):
                s += c[j, q, r]
                for m in range(r + 1):
                    s += Y[j, q, r, m] * bp[j, m]
                for m in range(r + 1, D):
                    s += Y[j, q, m, r] * bp[j, m]  # the lower triangle holds Y
            eta[r] = s
            for m in range(r + 1):
                s = 0.0
                for j in range(p):
                    s += Y[j, q, r, m]
                lam[r, m] = s
        L = Ls[q]
        if not _cholesky(lam, L):
            return PRODUCT_NOT_PD
        w = ws[q]
        for r in range(D):  # w = L⁻¹η
            s = eta[r]
            for m in range(r):
                s -= L[r, m] * w[m]
            w[r] = s / L[r, r]
        l_tt = L[n, n]
        mu_t[q] = w[n] / l_tt
        prec[q] = l_tt * l_tt
        gate[q] = log_prior[q] + np.log(l_tt)
    # Log gate weights at t = phase, phase − h, phase + h; which components count.
    logw = np.empty((3, k))
    need = np.zeros(k, dtype=np.bool_)
    for i in range(3):
        t = phase + (0.0 if i == 0 else (-h if i == 1 else h))
        top = -np.inf
        for q in range(k):
            z = t - mu_t[q]
            v = gate[q] - 0.5 * prec[q] * z * z
            logw[i, q] = v
            if v > top:
                top = v
        for q in range(k):
            logw[i, q] -= top
            if logw[i, q] > NEGLIGIBLE_LOG_WEIGHT:
                need[q] = True
    for q in range(k):
        if not need[q]:
            continue
        L, w = Ls[q], ws[q]
        for r in range(n):
            recip[r] = 1.0 / L[r, r]
        _lower_inverse_diag(L, n, recip, Linv)
        for r in range(n):  # (L_oo⁻ᵀ)[r, ·] = Linv[·, r]
            sb = 0.0
            sw = 0.0
            for m in range(r, n):
                sb += Linv[m, r] * w[m]
                sw -= Linv[m, r] * L[n, m]
            bw[q, r] = sb
            bw[q, n + r] = sw
            for m in range(r + 1):
                s = 0.0
                for a in range(r, n):
                    s += Linv[a, r] * Linv[a, m]
                cond[q, r, m] = s
                cond[q, m, r] = s
    means = np.zeros((3, n))
    weight = np.empty((3, k))
    for i in range(3):
        t = phase + (0.0 if i == 0 else (-h if i == 1 else h))
        total = 0.0
        for q in range(k):
            weight[i, q] = np.exp(logw[i, q])
            total += weight[i, q]
        for q in range(k):
            weight[i, q] /= total
            if not need[q]:
                continue
            for r in range(n):
                means[i, r] += weight[i, q] * (bw[q, r] + bw[q, n + r] * t)
    cov[:, :] = 0.0
    dev = np.empty(n)
    for q in range(k):
        wq = weight[0, q]
        if not need[q] or wq == 0.0:
            continue
        for r in range(n):
            dev[r] = bw[q, r] + bw[q, n + r] * phase - means[0, r]
        for r in range(n):
            for m in range(r + 1):
                cov[r, m] += wq * (cond[q, r, m] + dev[r] * dev[m])
    for r in range(n):
        for m in range(r):
            cov[m, r] = cov[r, m]
        zeta_bar[r] = means[0, r]
    d = n // 3
    inv_2h = 0.5 / h
    for r in range(d):
        dzeta_bar[r] = means[0, d + r]
    for r in range(2 * d):
        dzeta_bar[d + r] = (means[2, d + r] - means[1, d + r]) * inv_2h
    return OK


@njit(cache=True)
def state_cost(cov, reg, block, Q) -> float:
    """Q = ((Σ̂ + reg) ∘ block)⁻¹ (symmetric) into ``Q``; returns 1 / trace(Σ̂ + reg), a lower
    bound of λ_min(Q), or −1 when Σ̂ + reg is not positive definite."""
    n = cov.shape[0]
    a = np.empty((n, n))
    L = np.empty((n, n))
    Linv = np.empty((n, n))
    trace = 0.0
    for r in range(n):
        for m in range(n):
            a[r, m] = (cov[r, m] + reg[r, m]) * block[r, m]
        trace += a[r, r]
    if not _cholesky(a, L):
        return -1.0
    _lower_inverse(L, n, Linv)
    for r in range(n):
        for m in range(r + 1):
            s = 0.0
            for q in range(r, n):
                s += Linv[q, r] * Linv[q, m]
            Q[r, m] = s
            Q[m, r] = s
    return 1.0 / trace


@njit(cache=True)
def residual(S, Amat, half_g, Q, out) -> None:
    # AᵀS + SA − SGS + Q = SN + (SN)ᵀ + Q with N = A − GS/2 (G diagonal, S symmetric).
    # N formed once (not once per term); the sums over q keep their order, so that the answer
    # is the same to the bit, and run along rows of N, three at a time.
    n = S.shape[0]
    N = np.empty((n, n))
    for q in range(n):
        for m in range(n):
            N[q, m] = Amat[q, m] - half_g[q] * S[q, m]
    SN = np.zeros((n, n))
    for r in range(n):
        row = SN[r]
        q = 0
        while q + 2 < n:  # three rows of N at a time: row read and written once for them
            s0, s1, s2 = S[r, q], S[r, q + 1], S[r, q + 2]
            n0, n1, n2 = N[q], N[q + 1], N[q + 2]
            for m in range(n):
                row[m] = ((row[m] + s0 * n0[m]) + s1 * n1[m]) + s2 * n2[m]
            q += 3
        for rest in range(q, n):
            srq = S[r, rest]
            nq = N[rest]
            for m in range(n):
                row[m] += srq * nq[m]
    for r in range(n):
        for m in range(n):
            out[r, m] = SN[r, m] + SN[m, r] + Q[r, m]


@njit(cache=True)
def lu_factor(M, piv) -> bool:
    """M ← its LU factors with partial pivoting (L unit lower, below the diagonal; U on and
    above it); ``piv[c]`` is the row swapped with row c at step c. False when a pivot is zero or
    not finite (M singular), as LAPACK's getrf reports.

    The pivot row is copied to a buffer before the rows below are updated from it: LLVM then
    vectorises the update, which it does not when the row read and the row written may alias
    (8.5 against 17.0 µs for n = 45 here); the same operations in the same order, so the same
    factors to the bit."""
    n = M.shape[0]
    row = np.empty(n)
    for c in range(n):
        p = c
        best = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > best:
                p, best = r, abs(M[r, c])
        if not best > 0.0 or not np.isfinite(best):
            return False
        piv[c] = p
        if p != c:
            for m in range(n):
                M[c, m], M[p, m] = M[p, m], M[c, m]
        inv = 1.0 / M[c, c]
        width = n - c - 1
        for m in range(width):
            row[m] = M[c, c + 1 + m]
        for r in range(c + 1, n):
            f = M[r, c] * inv
            M[r, c] = f
            if f == 0.0:
                continue
            dst = M[r, c + 1 :]
            for m in range(width):
                dst[m] -= f * row[m]
    return True


@njit(cache=True)
def transpose(M) -> None:
    """M ← Mᵀ in place (square)."""
    n = M.shape[0]
    for r in range(n):
        for m in range(r + 1, n):
            M[r, m], M[m, r] = M[m, r], M[r, m]


@njit(cache=True)
def lu_solve(LUt, piv, x) -> None:
    """x ← M⁻¹x for the factors of :func:`lu_factor` stored transposed (``LUt`` = LUᵀ,
    ``piv``). The substitutions run column by column, so that each inner loop is an
    independent update along a contiguous row of ``LUt`` (the row-by-row form is a chain of
    dependent additions: 1.9 against 1.3 µs for n = 45 here), and four columns at a time, so
    that x is read and written once for four (0.72 µs; two at a time 0.97); each x[r] takes its
    updates in the same order as one column at a time would (the same answer to the bit)."""
    n = LUt.shape[0]
    for c in range(n):
        p = piv[c]
        if p != c:
            x[c], x[p] = x[p], x[c]
    m = 0
    while m + 3 < n:  # L (unit lower): column m of L is row m of LUt
        r0, r1, r2, r3 = LUt[m], LUt[m + 1], LUt[m + 2], LUt[m + 3]
        x0 = x[m]
        x1 = x[m + 1] - r0[m + 1] * x0
        x2 = (x[m + 2] - r0[m + 2] * x0) - r1[m + 2] * x1
        x3 = ((x[m + 3] - r0[m + 3] * x0) - r1[m + 3] * x1) - r2[m + 3] * x2
        x[m + 1], x[m + 2], x[m + 3] = x1, x2, x3
        for r in range(m + 4, n):
            x[r] = (((x[r] - r0[r] * x0) - r1[r] * x1) - r2[r] * x2) - r3[r] * x3
        m += 4
    while m < n:
        row = LUt[m]
        for r in range(m + 1, n):
            x[r] -= row[r] * x[m]
        m += 1
    m = n - 1
    while m >= 3:  # U: column m of U is row m of LUt
        r0, r1, r2, r3 = LUt[m], LUt[m - 1], LUt[m - 2], LUt[m - 3]
        x0 = x[m] / r0[m]
        x1 = (x[m - 1] - r0[m - 1] * x0) / r1[m - 1]
        x2 = ((x[m - 2] - r0[m - 2] * x0) - r1[m - 2] * x1) / r2[m - 2]
        x3 = (((x[m - 3] - r0[m - 3] * x0) - r1[m - 3] * x1) - r2[m - 3] * x2) / r3[m - 3]
        x[m], x[m - 1], x[m - 2], x[m - 3] = x0, x1, x2, x3
        for r in range(m - 3):
            x[r] = (((x[r] - r0[r] * x0) - r1[r] * x1) - r2[r] * x2) - r3[r] * x3
        m -= 4
    while m >= 0:
        row = LUt[m]
        xm = x[m] / row[m]
        x[m] = xm
        for r in range(m):
            x[r] -= row[r] * xm
        m -= 1


@njit(cache=True)
def refresh(S, Amat, g, sym_flat, lu, piv) -> bool:
    """LU factors (into ``lu``, transposed for :func:`lu_solve`; ``piv``) of the symmetric
    Lyapunov operator X ↦ AcᵀX + XAc at Ac = A − GS, on the upper triangle of X (see the
    module docstring of :mod:`compliant.gains.online`); :func:`lyapunov_step` applies its
    inverse. False when the operator is singular.

    Row (i, j), i ≤ j, of the operator holds Ac_ki at the column of X_kj and Ac_kj at that of
    X_ik, for every k (``sym_flat``: where X's entries sit in x); at most two terms meet in an
    entry, so the sums do not depend on the order in which they are added."""
    n = S.shape[0]
    ac = np.empty((n, n))
    for r in range(n):
        for m in range(n):
            ac[r, m] = Amat[r, m] - g[r] * S[r, m]
    lu[:, :] = 0.0
    row = 0
    for i in range(n):
        for j in range(i, n):
            out = lu[row]
            for k in range(n):
                out[sym_flat[k * n + j]] += ac[k, i]
            for k in range(n):
                out[sym_flat[i * n + k]] += ac[k, j]
            row += 1
    if not lu_factor(lu, piv):
        return False
    transpose(lu)
    return True


@njit(cache=True)
def lyapunov_step(lu, piv, res, iu_flat, sym_flat, work, x) -> float:
    """x = L⁻¹(Res) flattened (n²,), L the Lyapunov operator whose factors ``lu``, ``piv``
    :func:`refresh` formed, Res (n, n) symmetric (its upper triangle read): the Newton or
    chord correction is −x. Returns ‖x‖_F². ``work`` (n(n+1)/2,) is a buffer."""
    flat = res.ravel()
    size = work.shape[0]
    for m in range(size):
        work[m] = flat[iu_flat[m]]
    lu_solve(lu, piv, work)
    total = 0.0
    for r in range(x.shape[0]):
        v = work[sym_flat[r]]
        x[r] = v
        total += v * v
    return total


@njit(cache=True)
def warm_riccati(
    S,
    Q,
    q_min,
    Amat,
    g,
    lu,
    piv,
    sym_flat,
    iu_flat,
    rtol,
    max_iter,
    refresh2,
    counts,
) -> bool:
    """Chord/Newton iteration on the Riccati map from the prediction ``S`` (overwritten by the
    answer), with the Lyapunov factors ``lu``, ``piv`` of an earlier closed loop, formed again
    at the current S when a correction contracts by less than √``refresh2`` (that step is a
    true Newton step).

    Stops after a correction Δ_j with ‖Δ_j‖_F ≤ rtol‖S‖_F that is a Newton step or at most a
    quarter of the correction before it (the first of a tick: any); the error it leaves is
    ≈ θ‖Δ_j‖ / (1 − θ) ≤ ‖Δ_j‖ for a contraction θ ≤ ½ (module docstring of
    :mod:`compliant.gains.online`). True when it stopped within ``max_iter`` steps and the
    answer is certified stabilizing: S ≻ 0 and ‖Res‖_F < ``q_min`` ≤ λ_min(Q) (Lyapunov).
    ``counts`` += [iterations, refreshes]."""
    n = S.shape[0]
    nn = n * n
    half_g = 0.5 * g
    res = np.empty((n, n))
    x = np.empty(nn)
    work = np.empty(iu_flat.shape[0])
    norm2 = 0.0
    for r in range(n):
        for m in range(n):
            norm2 += S[r, m] * S[r, m]
    tol2 = rtol * rtol * norm2
    last = np.inf
    residual(S, Amat, half_g, Q, res)
    for _ in range(max_iter):
        step2 = lyapunov_step(lu, piv, res, iu_flat, sym_flat, work, x)
        if not np.isfinite(step2):
            return False
        newton = False
        if step2 > refresh2 * last:
            # Contracting too slowly: a true Newton step from here instead.
            if not refresh(S, Amat, g, sym_flat, lu, piv):
                return False
            counts[1] += 1
            step2 = lyapunov_step(lu, piv, res, iu_flat, sym_flat, work, x)
            newton = True
        for r in range(n):
            for m in range(n):
                S[r, m] -= x[r * n + m]
        counts[0] += 1
        residual(S, Amat, half_g, Q, res)
        if step2 <= tol2 and (newton or 16.0 * step2 <= last):
            return certified(S, res, q_min)
        last = step2
    return False


@njit(cache=True)
def predict(hist, weights, count, head, score, preds, S) -> int:
    """Extrapolations of S for this tick from the ring of past solutions ``hist`` (m, n²),
    newest at ``head``, ``count`` of them valid: ``preds[o]`` = ``weights[o + 1, head]`` @
    ``hist``, the polynomial of degree o through the last o + 1 solutions, for each o < count.
    S (n, n) ← the prediction of the order whose ``score`` is lowest (the highest order when
    none is scored yet); returns that order."""
    m, nn = hist.shape
    best, order = np.inf, count - 1
    for o in range(count):
        w = weights[o + 1, head]
        out = preds[o]
        out[:] = 0.0
        for a in range(m):  # entry by entry the sum over a in order, as rows (vectorised)
            if w[a] != 0.0:
                wa = w[a]
                src = hist[a]
                for r in range(nn):
                    out[r] += wa * src[r]
        if score[o] < best:
            best, order = score[o], o
    n = S.shape[0]
    for r in range(n):
        for c in range(n):
            S[r, c] = preds[order, r * n + c]
    return order


@njit(cache=True)
def score_predictions(preds, count, S, score, decay) -> None:
    """score[o] ← the running mean (weight ``decay`` on the past) of ‖preds[o] − S‖²/‖S‖², the
    relative error of order o's prediction, for the ``count`` orders predicted this tick."""
    flat = S.ravel()
    norm2 = flat @ flat
    if not norm2 > 0.0:
        return
    for o in range(count):
        e = 0.0
        for r in range(flat.shape[0]):
            v = preds[o, r] - flat[r]
            e += v * v
        e /= norm2
        score[o] = e if score[o] == np.inf else decay * score[o] + (1.0 - decay) * e


@njit(cache=True)
def certified(S, res, q_min) -> bool:
    """Lyapunov: S ≻ 0 and AcᵀS + SAc = Res − Q − SGS ≺ 0 ⇒ A − GS is Hurwitz; the second
    holds when ‖Res‖₂ ≤ ‖Res‖_F < q_min ≤ λ_min(Q) ≤ λ_min(Q + SGS)."""
    n = S.shape[0]
    norm2 = 0.0
    for r in range(n):
        for m in range(n):
            norm2 += res[r, m] * res[r, m]
    if not np.sqrt(norm2) < q_min:
        return False
    return _cholesky(S, np.empty((n, n)))


@njit(cache=True)
def law(S, zeta, zeta_bar, dzeta_bar, rate, Amat, g, feedforward, r_u, u) -> int:
    """Eq. 7 and 9: u = (Rᵘ)⁻¹B₁ᵀ(S(ζ̄ − ζ) + d) with (SG − Aᵀ) d = S(ζ̄̇ − Aζ̄), into ``u``
    (d,), ``r_u`` the diagonal of Rᵘ (d,), for a reference whose phase moves at ``rate`` ρ:
    its velocity ρ x̄̇ and ζ̄̇ = [ρ x̄̇, ρ² x̄̈, ρ f̄̇] (``zeta_bar``, ``dzeta_bar`` at ρ = 1 are
    not changed). NONFINITE_ZETA when ``zeta`` holds NaN or inf, FEEDFORWARD_SINGULAR when
    the feed-forward system is singular."""
    n = S.shape[0]
    d = u.shape[0]
    for r in range(n):
        if not np.isfinite(zeta[r]):
            return NONFINITE_ZETA
    # Loops, not NumPy's matrix products: at n = 9 each product's call and allocation cost
    # more than its arithmetic.
    ref = np.empty(n)
    rates = np.empty(n)
    for r in range(n):
        ref[r] = zeta_bar[r]
        rates[r] = dzeta_bar[r]
    for r in range(d):
        ref[d + r] *= rate
        rates[r] *= rate
        rates[d + r] *= rate * rate
        rates[2 * d + r] *= rate
    err = np.empty(n)
    for r in range(n):
        err[r] = ref[r] - zeta[r]
        s = rates[r]
        for m in range(n):
            s -= Amat[r, m] * ref[m]
        rates[r] = s  # ζ̄̇ − Aζ̄
    v = np.zeros(n)
    x = np.zeros((n, 1))
    for r in range(n):
        for m in range(n):
            v[r] += S[r, m] * err[m]
            x[r, 0] += S[r, m] * rates[m]
    if feedforward:
        M = np.empty((n, n))
        for r in range(n):
            for m in range(n):
                M[r, m] = S[r, m] * g[m] - Amat[m, r]
        if not _solve(M, x):
            return FEEDFORWARD_SINGULAR
        for r in range(n):
            v[r] += x[r, 0]
    for r in range(d):
        u[r] = v[d + r] / r_u[r]
    return OK


#: Status of :func:`tick` when the warm solve could not answer (no past solution, no
#: convergence or no certificate): the caller solves Eq. 8 cold and finishes the tick.
COLD = 1
#: Slots of the int64 state of :func:`tick`: the ring's count and head, whether ``lu`` holds
#: valid factors; and of its counters.
RING_COUNT, RING_HEAD, LU_VALID = 0, 1, 2
TICKS, ITERATIONS, REFRESHES, SOLVES, FRAME_UPDATES = 0, 1, 2, 3, 4


@njit(cache=True)
def remember(S, hist, state) -> None:
    """Put ``S`` in the ring of past solutions ``hist`` (m, n²) as its newest entry."""
    m = hist.shape[0]
    head = (state[RING_HEAD] + 1) % m
    state[RING_HEAD] = head
    n = S.shape[0]
    for r in range(n):
        for c in range(n):
            hist[head, r * n + c] = S[r, c]
    state[RING_COUNT] = min(state[RING_COUNT] + 1, m)


@njit(cache=True)
def tick(
    A,
    b,
    zeta,
    phase,
    rate,
    model,
    gains,
    index,
    known,
    stale,
    rows,
    Y,
    c,
    zeta_bar,
    cov,
    dzeta_bar,
    cond,
    bw,
    Q,
    S,
    hist,
    score,
    preds,
    lu,
    piv,
    state,
    counts,
    settings,
    out,
) -> int:
    """One tick of :class:`~compliant.gains.online.OnlineReference` in one call: the frames'
    halves of Eq. 1 where their matrices changed, the product and GMR at ``phase``, Q, the
    warm Riccati solve from the best prediction of S, and the law at ``rate``: out (4d,) ←
    [u, ζ̄].

    ``model`` = (lam, eta, log_prior) and ``gains`` = (Amat, g, reg, block, r_u) are the
    constants, ``index`` = (perm, sym_flat, iu_flat, weights) the index tables,
    ``settings`` = (h, rtol, max_iter, refresh2, decay, feedforward) floats; the rest are the
    buffers and state of :func:`frame_rows` … :func:`law`. Returns OK, a status naming the
    argument at fault, or COLD when Eq. 8 must be solved cold: ζ̄, Σ̂, ζ̄̇ and Q are then set
    and the caller solves S, :func:`remember` s it and calls :func:`law`."""
    lam, eta, log_prior = model
    Amat, g, reg, block, r_u = gains
    perm = index[0]
    h, rtol, max_iter, refresh2, decay, feedforward = settings
    status = frame_rows(A, perm, known, rows, stale)
    if status != OK:
        return status
    updates = 0
    for j in range(stale.shape[0]):
        updates += stale[j]
    if updates:
        frame_information(rows, lam, eta, stale, Y, c)
        counts[FRAME_UPDATES] += updates
        stale[:] = False
    status = product_gmr(Y, c, b, perm, log_prior, phase, h, zeta_bar, cov, dzeta_bar, cond, bw)
    if status != OK:
        return status
    q_min = state_cost(cov, reg, block, Q)
    if q_min < 0.0:
        return COV_NOT_PD
    counts[TICKS] += 1
    if not warm_solve(
        Q,
        q_min,
        S,
        hist,
        score,
        preds,
        lu,
        piv,
        state,
        counts,
        Amat,
        g,
        index,
        rtol,
        max_iter,
        refresh2,
        decay,
    ):
        return COLD
    d = r_u.shape[0]
    out[d:] = zeta_bar
    return law(S, zeta, zeta_bar, dzeta_bar, rate, Amat, g, feedforward != 0.0, r_u, out[:d])


@njit(cache=True)
def warm_solve(
    Q,
    q_min,
    S,
    hist,
    score,
    preds,
    lu,
    piv,
    state,
    counts,
    Amat,
    g,
    index,
    rtol,
    max_iter,
    refresh2,
    decay,
) -> bool:
    """S ← the Riccati solution for ``Q`` by the warm iteration of a tick: the best prediction
    from the ring, the Lyapunov factors formed when not valid, :func:`warm_riccati`, the
    predictions scored and S remembered. False when Eq. 8 must be solved cold (no past
    solution, no convergence or no certificate); ``index`` as for :func:`tick`."""
    _, sym_flat, iu_flat, weights = index
    count = state[RING_COUNT]
    if count == 0:
        return False
    predict(hist, weights, count, state[RING_HEAD], score, preds, S)
    if not state[LU_VALID]:
        counts[REFRESHES] += 1
        if not refresh(S, Amat, g, sym_flat, lu, piv):
            return False
        state[LU_VALID] = 1
    if not warm_riccati(
        S,
        Q,
        q_min,
        Amat,
        g,
        lu,
        piv,
        sym_flat,
        iu_flat,
        rtol,
        int(max_iter),
        refresh2,
        counts[ITERATIONS : REFRESHES + 1],
    ):
        return False
    score_predictions(preds, count, S, score, decay)
    remember(S, hist, state)
    return True
