"""An independent reference for the CARE: the stabilizing solution in extended precision.

The oracle of the Riccati tests must not be a library that may refuse (SciPy 1.17 returns no
accurate answer on some of the ill-conditioned equations SciPy 1.15 solved), nor the solver
under test. :func:`stabilizing_solution` computes S of AᵀS + SA − SGS + Q = 0, G = BR⁻¹Bᵀ, with
mpmath at ``dps`` significant digits (50 by default) and *proves* what it returns:

1. A start from the stable invariant subspace of the Hamiltonian H = [[A, −G], [−Q, −Aᵀ]] in
   double precision (``numpy.linalg.eig``: the n eigenvectors [U; V] of the eigenvalues with
   negative real part, S₀ = V U⁻¹; Laub, IEEE TAC 24 (1979) 913–921, with eigenvectors for
   Schur vectors).
2. Newton–Kleinman steps (Kleinman, IEEE TAC 13 (1968) 114–115), S ← S + Δ with
   (A − GS)ᵀΔ + Δ(A − GS) = −F(S), in which F(S) is formed and S updated in extended precision
   and only the correction Δ is solved in double precision (mixed-precision iterative
   refinement: each step divides the error by about 1/(κ ε), κ the condition number of the
   Lyapunov operator; Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed.,
   2002, ch. 12). Where that stalls (κ ε ≳ 1) the correction is solved in extended precision.
3. The verification, which alone makes the answer a reference whatever the start: the
   relative residual ‖F(S)‖ / (‖AᵀS‖ + ‖SA‖ + ‖SGS‖ + ‖Q‖), all in extended precision, is at
   most 10^(15 − dps), and the closed loop Ac = A − GS is Hurwitz — proved by Lyapunov's
   theorem, S ≻ 0 and −(AcᵀS + SAc) ≻ 0 by Cholesky factorisations in extended precision, or,
   where S is singular, by the eigenvalues of Ac in extended precision. The stabilizing
   solution is unique, so the result is it, to ‖F(S)‖ / sep(Ac) (first-order perturbation
   bound; Byers, Contemp. Math. 47 (1985) 35–49).

The result is rounded to double precision; its error is then one rounding of each entry.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mpmath
import numpy as np

DPS = 50


@dataclass(frozen=True)
class Reference:
    """The stabilizing solution, rounded to double, and the evidence for it.

    Attributes
    ----------
    S : ndarray, shape (n, n)
        The stabilizing solution rounded to double precision.
    residual : float
        ‖F(S)‖ / (‖AᵀS‖ + ‖SA‖ + ‖SGS‖ + ‖Q‖) of the extended-precision S, in extended
        precision.
    max_real_eig : float
        Largest real part of the closed-loop eigenvalues (from the rounded S, double precision;
        the proof of stability is the Lyapunov certificate).
    steps : int
        Newton steps taken.
    """

    S: np.ndarray
    residual: float
    max_real_eig: float
    steps: int


def stabilizing_solution(A, B, Q, R, dps: int = DPS) -> Reference:
    """Stabilizing solution of the CARE in extended precision, verified (module docstring).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, m)
    Q : array_like, shape (n, n), symmetric positive semi-definite
    R : array_like, shape (m, m), symmetric positive definite
    dps : int
        Significant decimal digits of the extended precision.

    Returns
    -------
    Reference

    Raises
    ------
    AssertionError
        If the answer cannot be verified (no stabilizing solution, or the refinement failed).
    """
    arrays = [np.ascontiguousarray(M, dtype=float) for M in (A, B, Q, R)]
    return _cached(*(M.tobytes() for M in arrays), *(M.shape for M in arrays), dps)


@functools.lru_cache(maxsize=64)
def _cached(a, b, q, r, sa, sb, sq, sr, dps) -> Reference:
    A, B, Q, R = (np.frombuffer(x).reshape(s) for x, s in ((a, sa), (b, sb), (q, sq), (r, sr)))
    with mpmath.workdps(dps):
        return _solve(A, B, Q, R, dps)


def _mp(M: np.ndarray) -> mpmath.matrix:
    return mpmath.matrix(M.tolist())  # a double converts to mpf exactly


def _to_double(M: mpmath.matrix) -> np.ndarray:
    return np.array(M.tolist(), dtype=float)


def _fro(M: mpmath.matrix):
    return mpmath.mnorm(M, "f")


def _start(A, B, Q, R) -> np.ndarray:
    """S₀ = V U⁻¹ from the stable eigenvectors of H, in double precision."""
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    eigvals, vectors = np.linalg.eig(np.block([[A, -G], [-Q, -A.T]]))
    stable = np.flatnonzero(eigvals.real < 0)
    assert stable.size == n, f"the Hamiltonian has {stable.size} stable eigenvalues, not {n}"
    U, V = vectors[:n, stable], vectors[n:, stable]
    # U singular: the stable subspace is not the graph of an S (an unstabilizable mode).
    assert np.linalg.cond(U) < 1e14, "the stable eigenvectors of H give no S: U is singular"
    S0 = np.real(np.linalg.solve(U.T, V.T).T)  # V U⁻¹
    return 0.5 * (S0 + S0.T)


def _lyapunov_double(Ac: mpmath.matrix, F: mpmath.matrix) -> mpmath.matrix:
    """Δ with AcᵀΔ + ΔAc = −F, solved in double precision (Kronecker form), exact in mp."""
    ac, f = _to_double(Ac), _to_double(F)
    n = ac.shape[0]
    eye = np.eye(n)
    # vec(AcᵀΔ + ΔAc) = (I ⊗ Acᵀ + Acᵀ ⊗ I) vec(Δ), column-major vec.
    L = np.kron(eye, ac.T) + np.kron(ac.T, eye)
    delta = np.linalg.solve(L, -f.reshape(-1, order="F")).reshape(n, n, order="F")
    return _mp(0.5 * (delta + delta.T))


def _lyapunov_extended(Ac: mpmath.matrix, F: mpmath.matrix) -> mpmath.matrix:
    """Δ with AcᵀΔ + ΔAc = −F in extended precision, on the n(n+1)/2 entries of a symmetric Δ
    (slow: for equations whose Lyapunov operator is too ill-conditioned for double)."""
    n = Ac.rows
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    index = {}
    for u, (i, j) in enumerate(pairs):
        index[i, j] = index[j, i] = u
    M = mpmath.zeros(len(pairs), len(pairs))
    rhs = mpmath.matrix(len(pairs), 1)
    for row, (i, j) in enumerate(pairs):
        rhs[row] = -F[i, j]
        for p in range(n):
            M[row, index[p, j]] += Ac[p, i]  # (AcᵀΔ)_ij = Σ_p Ac_pi Δ_pj
            M[row, index[i, p]] += Ac[p, j]  # (ΔAc)_ij = Σ_p Δ_ip Ac_pj
    x = mpmath.lu_solve(M, rhs)
    delta = mpmath.matrix(n, n)
    for u, (i, j) in enumerate(pairs):
        delta[i, j] = delta[j, i] = x[u]
    return delta


def _residual(A, G, Q, S):
    """F(S) and its relative size ‖F‖ / (‖AᵀS‖ + ‖SA‖ + ‖SGS‖ + ‖Q‖), in extended precision."""
    AtS, SA, SGS = A.T * S, S * A, S * G * S
    F = AtS + SA - SGS + Q
    terms = _fro(AtS) + _fro(SA) + _fro(SGS) + _fro(Q)
    return F, (_fro(F) / terms if terms else mpmath.mpf(0))


def _positive_definite(M: mpmath.matrix) -> bool:
    try:
        mpmath.cholesky(M)
    except ValueError:
        return False
    return True


def _hurwitz(Ac: mpmath.matrix, S: mpmath.matrix) -> bool:
    """Lyapunov's certificate (S ≻ 0, −(AcᵀS + SAc) ≻ 0), else the eigenvalues of Ac."""
    if _positive_definite(S) and _positive_definite(-(Ac.T * S + S * Ac)):
        return True
    return max(mpmath.re(lam) for lam in mpmath.eig(Ac, left=False, right=False)) < 0


def _solve(A, B, Q, R, dps: int) -> Reference:
    Am, Bm, Qm, Rm = (_mp(M) for M in (A, B, Q, R))
    Gm = Bm * mpmath.inverse(Rm) * Bm.T
    goal = mpmath.mpf(10) ** (15 - dps)
    S = _mp(_start(A, B, Q, R))
    F, res = _residual(Am, Gm, Qm, S)
    solve, steps = _lyapunov_double, 0
    best, best_res = S, res
    while best_res > goal:
        assert steps < 40, f"the refinement did not converge (relative residual {best_res})"
        candidate = S + solve(Am - Gm * S, F)
        candidate = (candidate + candidate.T) / 2
        F_new, res_new = _residual(Am, Gm, Qm, candidate)
        steps += 1
        if res_new > res / 100 and solve is _lyapunov_double:
            solve = _lyapunov_extended  # the double correction no longer gains two digits
        # Newton goes on from its own iterate, better or not (its residual need not fall
        # monotonically: ill_conditioned_system(rng(9089), 9, 1, 8) stalled at 1.7e-11 when a
        # step that did not lower it was dropped and the same step repeated); the best is kept.
        S, F, res = candidate, F_new, res_new
        if res < best_res:
            best, best_res = S, res
    S, res = best, best_res
    assert _hurwitz(Am - Gm * S, S), "the refined solution is not stabilizing"
    S_double = _to_double(S)
    G = B @ np.linalg.solve(R, B.T)
    return Reference(
        S=0.5 * (S_double + S_double.T),
        residual=float(res),
        max_real_eig=float(np.linalg.eigvals(A - G @ S_double).real.max()),
        steps=steps,
    )
