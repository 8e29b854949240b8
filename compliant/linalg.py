"""Riccati solvers: the continuous algebraic Riccati equation (CARE) of infinite-horizon LQR.

Part of the numerics layer (docs/architecture.md). The minimal-intervention controller (report
Eq. 2–9) solves one CARE per time step,

    AᵀS + SA − SBR⁻¹BᵀS + Q = 0        (report Eq. 8),

with Q_t = Σ̂_t⁻¹ from GMR, so :func:`solve_care` takes stacks of equations (T, n, n) and solves
them together in vectorised numpy: every step of every iteration is one batched LAPACK call
over the whole stack instead of one SciPy call per time step.

Algorithm
---------
The fast path is the structure-preserving doubling algorithm (SDA) of Chu, Fan & Lin,
"A structure-preserving doubling algorithm for continuous-time algebraic Riccati equations",
Linear Algebra Appl. 396 (2005) 55–80 (see also Huang, Li & Lin, *Structure-Preserving Doubling
Algorithms for Nonlinear Matrix Equations*, SIAM 2018, ch. 3). With G = BR⁻¹Bᵀ and the
Hamiltonian matrix H = [[A, −G], [−Q, −Aᵀ]], whose stable invariant subspace is spanned by
[I; S]:

1. A Cayley transform with shift γ > 0 maps the stable eigenvalues λ of H to
   (λ + γ)/(λ − γ), inside the unit disc. Writing the transformed pencil in standard symplectic
   form gives, with A_γ = A − γI and W = A_γ + G A_γ⁻ᵀ Q,

       E₀ = I + 2γ W⁻¹,   G₀ = 2γ W⁻¹ G A_γ⁻ᵀ,   H₀ = 2γ W⁻ᵀ Q A_γ⁻¹.

   G₀ and H₀ are symmetric positive semi-definite for any γ > 0 (push-through identity), and
   W = (I + G A_γ⁻ᵀQA_γ⁻¹) A_γ is invertible whenever A_γ is.
2. Each doubling step squares the transformed closed-loop matrix:

       M = I + G_k H_k   (eigenvalues real and ≥ 1, hence always invertible),
       E_{k+1} = E_k M⁻¹ E_k,   G_{k+1} = G_k + E_k M⁻¹ G_k E_kᵀ,
       H_{k+1} = H_k + E_kᵀ M⁻ᵀ H_k E_k,

   and H_k → S, E_k → 0 quadratically: the error after k steps is O(ρ^{2^{k+1}}) with
   ρ = max |(λ + γ)/(λ − γ)| over the closed-loop eigenvalues. One n×n inverse and eight n×n
   products per step, versus a 2n×2n inverse for the matrix sign function.
3. The shift is γ = |det H|^{1/(2n)}, the geometric mean of the eigenvalue magnitudes of H
   (the analogue of the determinant scaling of the sign function, Byers 1987): it centres the
   Cayley transform on the spread of the closed-loop poles and makes the method invariant to
   the time unit. If A − γI is ill-conditioned (γ close to an eigenvalue of A), γ is moved.

SDA needs both the CARE and its dual to have stabilizing solutions (true when (A, B) is
stabilizable and (A, Q) detectable, e.g. Q ≻ 0 as in the report).

One small equation, compiled
----------------------------
For a single equation (2-D arguments, n ≤ 64) the NumPy code above costs ~60 calls on n×n
matrices whose overhead, not arithmetic, sets the time. :func:`solve_care` first tries
:func:`compliant.linalg_kernel.care_single`: the same argument checks, shift, doubling and
acceptance test (the residual test and the Lyapunov certificate below) in loops compiled by
Numba. Whatever it cannot accept goes to the NumPy path unchanged, which checks and
reports the arguments, solves, rescues and refuses as described here; an accepted answer is
the one that path would return without a fallback (``tests/test_linalg.py``).

Every answer is tested
----------------------
SDA can also report a false convergence: on ill-conditioned equations (‖S‖ ≫ ‖Q‖, weakly
controllable systems) its stopping test can be met by an H_k that is inaccurate or not even
stabilizing — for 17 % of random 9-state, 1-input systems with cond(Q) = 1e10 a residual above
1e-8 (1000 draws), for 0.2 % one that Newton refinement cannot repair, some with closed-loop
eigenvalues in the right half-plane. So every step's answer, whatever ``check`` says, is
tested: its residual and the closed loop A − GS Hurwitz.

The residual is judged against the sizes of the equation's terms,
ρ = ‖AᵀS + SA − SGS + Q‖ / (‖AᵀS‖ + ‖SA‖ + ‖SGS‖ + ‖Q‖) (:func:`care_residual`), which does
not change when Q and R are scaled together (S scales with them). An answer is accepted as it
is when ρ ≤ min(tol, 1e-12), or when ρ ≤ tol and ρ is within ten times its own rounding level
u·(‖|Aᵀ||S|‖ + ‖|S||A|‖ + ‖|S||G||S|‖ + ‖Q‖) / (‖AᵀS‖ + …), below which no double-precision
answer can be told apart as better (the exact solution rounded to double scores 0.04–1.4
times that level: 86 equations measured against an extended-precision reference). A residual
merely below ``tol`` = 1e-8 is not enough: on a huge-scale Q (Q of a random 4-state system
times 1e16) the doubling answer has ρ = 5.7e-9 — three orders above its rounding level — and
is 1.6e-3 away from S; refined, 2.9e-6 (``tests/test_linalg.py``; forming G = BR⁻¹Bᵀ in double
alone moves S by 1.4e-6 there). Hurwitz is certified cheaply
by Lyapunov's theorem — S ≻ 0 and −((A − GS)ᵀS + S(A − GS)) ≻ 0 (two Cholesky factorisations)
imply every closed-loop eigenvalue has negative real part — and only when the certificate
cannot decide (S singular, or a failing step in the stack) are eigenvalues computed.

Only the steps that fail the test (or did not converge, e.g. unobservable *unstable* modes,
Q = 0 with A unstable) are solved again, in turn by

0. up to two Newton steps on the Riccati equation (Kleinman, below) from a stabilizing
   answer: the common failure on an ill-conditioned equation is an answer that is stabilizing
   but inaccurate, which they repair for two Lyapunov solves;
1. the Newton iteration for the matrix sign function with determinant scaling (Roberts 1980;
   Byers, "Solving the algebraic Riccati equation with the matrix sign function", Linear
   Algebra Appl. 85 (1987) 267–279; Gardiner & Laub, Int. J. Control 44 (1986) 823–832;
   Kenney & Laub, "The matrix sign function", IEEE TAC 40 (1995) 1330–1348), which works
   whenever H has no eigenvalue on the imaginary axis; S then solves the overdetermined
   [W₁₂; W₂₂ + I] S = −[W₁₁ + I; W₂₁] for W = sign(H) (least squares by QR);
2. up to two Newton steps on the Riccati equation itself from the best stabilizing answer
   (Kleinman, IEEE TAC 13 (1968) 114–115; the Lyapunov equation solved by Bartels–Stewart in
   SciPy), which stay stabilizing;
3. the Schur method (Laub, IEEE TAC 24 (1979) 913–921: S = U₂₁U₁₁⁻¹ from the ordered real
   Schur form of H), one equation at a time, and Newton again;

each running only on the steps not yet accepted and each answer replacing the current one only
if it is better (stabilizing first, then a smaller residual). A step left without a
stabilizing, finite answer is refused in every mode, with its cause where the theory gives it:
if the sign iteration converged, H has no eigenvalue on the imaginary axis, and then a
stabilizing solution exists whenever (A, B) is stabilizable (Kučera, IEEE TAC 17 (1972)
344–347; Lancaster & Rodman, *Algebraic Riccati Equations*, 1995), so (A, B) is not; otherwise
H has eigenvalues on the imaginary axis: an uncontrollable or unobservable mode there. A step
whose best answer stays above ``tol`` is refused when ``check`` is true: no method found a
stabilizing solution that accurate. On the report's system no step fails the test (ρ ≤ 5e-14
over the 1000 equations of ``benchmarks/bench_care.py``), so the batched path pays only for
the test itself.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from compliant.checks import as_float_array, check_int, check_positive

__all__ = ["care_residual", "solve_care"]

# Q and R must be symmetric to this relative accuracy (largest |M − Mᵀ| over largest |M|):
# loose enough for a precision matrix computed by a general inverse, tight enough to catch a
# wrong matrix.
_SYM_RTOL = 1e-8
# Q counts as positive semi-definite if its smallest eigenvalue is ≥ −_PSD_RTOL·‖Q‖_F.
_PSD_RTOL = 1e-10
# SDA stops when the last update of H_k is below _SDA_TOL relative to H_k (Frobenius norm).
# The convergence is quadratic, so the remaining error is about the square of that (≈ 1e-13
# in residual on the report's system) and the stop saves the final, redundant step.
_SDA_TOL = 1e-9
# ... and when E_k, which tends to 0 only if the iteration converges to the stabilizing
# solution, is small: a constant H_k with a non-vanishing E_k is not convergence (Q = 0).
_SDA_E_TOL = 1e-4
# A − γI with a larger 1-norm condition number would spoil the initial data of SDA.
_SHIFT_MAX_COND = 1e6
# Shifts tried in turn, relative to γ = |det H|^{1/(2n)}, when A − γI is ill-conditioned.
_SHIFT_FACTORS = (1.0, 2.0, 0.5, 3.7)
# Determinant scaling of the sign iteration is switched off once the relative change drops
# below this, so the last steps converge quadratically (Higham, Functions of Matrices, §5.5).
_SIGN_UNSCALE = 1e-2
_SIGN_TOL = 1e-10
_SIGN_MAX_ITER = 100
# Margin of the Lyapunov certificate, relative to ‖S‖_F and ‖(A − GS)ᵀS‖_F; far above the
# rounding error of forming them, so a successful Cholesky factorisation is a proof.
_CERT_RTOL = 1e-10
_REFINE_STEPS = 4
# An answer is accepted as it is when its relative residual (care_residual) is at most
# min(tol, _ACCURATE), or at most tol and within _LEVEL_FACTOR of the rounding level of the
# residual itself (_rounding_level); otherwise the step is refined or solved again, and
# refused (with check) only if no method brings it within tol. A residual merely below
# tol = 1e-8 can leave S wrong in the third digit where the equation is ill-conditioned; the
# doubling answers on the report's system stay below 5e-14.
_ACCURATE = 1e-12
# The computed residual of the exact solution rounded to double lies between 0.04 and 1.4
# times _rounding_level (86 equations, well- and ill-conditioned, measured with the
# extended-precision reference of tests/care_reference.py): below ten times that level, no
# double-precision answer can be told apart as more accurate.
_LEVEL_FACTOR = 10.0
# A closed-loop eigenvalue with real part above −_ON_AXIS·max|λ| counts as on the imaginary
# axis: rounding cannot place it on the stable side with confidence.
_ON_AXIS = 1e3 * np.finfo(float).eps

# Single equations up to this many states take the compiled path first (_compiled_single).
_COMPILED_MAX_N = 64

_NO_STABILIZING = (
    "(A, B) is not stabilizable or (A, Q) has unobservable modes on the imaginary axis"
)


def solve_care(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    check: bool = True,
    tol: float = 1e-8,
    max_iter: int = 50,
) -> np.ndarray:
    """Stabilizing solution of the continuous algebraic Riccati equation, single or batched.

    Solves ``AᵀS + SA − SBR⁻¹BᵀS + Q = 0`` (report Eq. 8) for the symmetric S that makes the
    closed loop ``A − BR⁻¹BᵀS`` Hurwitz; the LQR gain is then ``K = R⁻¹BᵀS``. Any argument may
    carry a leading step axis of length T (or 1, broadcast); the T equations are solved in one
    vectorised call. The algorithm (structure-preserving doubling; every answer tested, and the
    steps that fail solved again by the sign function, Newton and Schur methods) is described
    in the module docstring.

    Parameters
    ----------
    A : array_like, shape (n, n) or (T, n, n)
        State matrix.
    B : array_like, shape (n, m) or (T, n, m)
        Input matrix.
    Q : array_like, shape (n, n) or (T, n, n)
        State cost, symmetric positive semi-definite (symmetrised after the check).
    R : array_like, shape (m, m) or (T, m, m)
        Input cost, symmetric positive definite.
    check : bool
        Refuse a solution whose :func:`care_residual` stays above ``tol`` after the fallbacks
        (module docstring). ``False`` returns the most accurate stabilizing answer found
        instead; it still refuses a step without a finite, stabilizing answer. Every answer is
        tested and, if it fails, solved again in both modes.
    tol : float
        Largest relative residual accepted at all (with ``check``). An answer is accepted
        without solving the step again only at a residual ≤ min(tol, 1e-12), or ≤ tol and
        within ten times the residual's rounding level (module docstring).
    max_iter : int
        Largest number of doubling steps (quadratic convergence needs about 10 on the report's
        system); steps that do not converge in it go to the fallbacks.

    Returns
    -------
    S : ndarray, shape (n, n), or (T, n, n) if any argument has a step axis
        The stabilizing solution, symmetric positive semi-definite.

    Raises
    ------
    ValueError
        Naming the argument, for inconsistent shapes, NaN or inf, a Q that is not symmetric
        positive semi-definite or an R that is not symmetric positive definite.
    numpy.linalg.LinAlgError
        If a step has no finite stabilizing solution, naming the step, the cause ("(A, B) is
        not stabilizable", or eigenvalues of the Hamiltonian on the imaginary axis) and, where
        an answer was found, its offending closed-loop eigenvalue; with ``check``, also if the
        residual stays above ``tol``. ``LinAlgError`` is a subclass of ``ValueError``.

    Examples
    --------
    The double integrator with unit costs has ``S = [[√3, 1], [1, √3]]``:

    >>> S = solve_care([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    >>> np.round(S, 6)
    array([[1.732051, 1.      ],
           [1.      , 1.732051]])
    """
    tol = check_positive("tol", tol)
    max_iter = check_int("max_iter", max_iter, minimum=1)
    fast = _compiled_single(A, B, Q, R, tol, max_iter)
    if fast is not None:
        return fast
    A_, B_, Q_, R_, batched = _care_arrays(A, B, Q, R)
    A_, G, Q_ = _broadcast_problem(A_, B_, Q_, R_)
    if Q_.shape[0] == 0:  # an empty stack of equations
        return np.zeros_like(Q_)

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        S, ok = _sda(A_, G, Q_, max_iter)
        # The doubling iteration can report a false convergence on ill-conditioned equations
        # (‖S‖ ≫ ‖Q‖): every answer is tested, and only the steps that fail are solved again.
        res = _residual_where(A_, G, Q_, S, ok)
        accepted = _accepted(A_, G, Q_, S, res, tol)
        stable = _stabilizing_where(A_, G, S, accepted)  # the others are solved again anyway
        hyperbolic = np.ones(len(S), dtype=bool)
        retry = np.flatnonzero(~(stable & accepted))
        if retry.size:
            S[retry], res[retry], stable[retry], hyperbolic[retry] = _rescue(
                A_[retry], G[retry], Q_[retry], S[retry], ok[retry], tol
            )
    _refuse_failures(A_, G, S, res, stable, hyperbolic, tol if check else np.inf, batched)
    return S if batched else S[0]


def _compiled_single(A, B, Q, R, tol: float, max_iter: int) -> np.ndarray | None:
    """S of one small equation by the compiled SDA (:func:`compliant.linalg_kernel.care_single`:
    the same checks, iteration and acceptance test as below, without NumPy's call overhead),
    or None where it cannot accept an answer — then the NumPy path checks, solves, rescues and
    reports as for any equation."""
    if not all(
        type(M) is np.ndarray and M.ndim == 2 and M.dtype == np.float64 for M in (A, B, Q, R)
    ):
        return None
    n, m = B.shape
    if A.shape != (n, n) or Q.shape != (n, n) or R.shape != (m, m) or not 0 < n <= _COMPILED_MAX_N:
        return None
    # Imported here: Numba loads only in a process that solves single equations.
    from compliant import linalg_kernel

    S, ok = linalg_kernel.care_single(
        *(np.ascontiguousarray(M) for M in (A, B, Q, R)),
        max_iter,
        tol,
        _ACCURATE,
        _LEVEL_FACTOR,
        _SYM_RTOL,
        _PSD_RTOL,
        _SDA_TOL,
        _SDA_E_TOL,
        _SHIFT_MAX_COND,
        np.array(_SHIFT_FACTORS),
        _CERT_RTOL,
    )
    return S if ok else None


def care_residual(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, S: ArrayLike
) -> np.ndarray | float:
    """Relative residual of a candidate solution of the CARE.

    ``‖AᵀS + SA − SGS + Q‖_F / (‖AᵀS‖_F + ‖SA‖_F + ‖SGS‖_F + ‖Q‖_F)`` with ``G = BR⁻¹Bᵀ``
    (0 where all four terms vanish): the residual relative to the sizes of the terms that
    cancel, a backward-error measure. Scaling Q and R by c (which scales S by c) leaves it
    unchanged. ‖AᵀS‖ and ‖SA‖ count separately because their sum may cancel where the rounding
    error of each does not. The exact solution rounded to double scores ~1e-16 on the report's
    system, but up to 1e-10 on ill-conditioned equations (‖S‖ ≫ ‖Q‖, a huge-scale Q) whose
    products cancel: the rounding of the products (Higham, *Accuracy and Stability of
    Numerical Algorithms*, 2nd ed., 2002, §3.5) then exceeds the terms' sizes times eps
    (measured with the extended-precision reference of ``tests/care_reference.py``).

    Parameters
    ----------
    A, B, Q, R : array_like
        As in :func:`solve_care`, each with an optional leading step axis (length T or 1).
    S : array_like, shape (n, n) or (T, n, n)
        Candidate solution.

    Returns
    -------
    float, or ndarray of shape (T,) if any argument has a step axis
    """
    A_, B_, Q_, R_, batched = _care_arrays(A, B, Q, R, psd=False)
    n = A_.shape[-1]
    S_ = as_float_array("S", S, ndim=(2, 3))
    if S_.shape[-2:] != (n, n):
        raise ValueError(f"S: expected shape ({n}, {n}) or (T, {n}, {n}), got {S_.shape}")
    if S_.ndim == 3:
        _leading_length({"A": A_, "B": B_, "Q": Q_, "R": R_, "S": S_})
        batched = True
    A_, G, Q_ = _broadcast_problem(A_, B_, Q_, R_, extra=S_)
    S_ = np.broadcast_to(S_.reshape((-1, n, n)), Q_.shape)
    res = _relative_residual(A_, G, Q_, S_)
    return res if batched else float(res[0])


# --------------------------------------------------------------------------------------------
# Input checks


def _care_arrays(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, psd: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Checked float arrays of A, B, Q, R (each 2-D or 3-D) and whether any is a stack."""
    A_ = as_float_array("A", A, ndim=(2, 3))
    if A_.shape[-1] != A_.shape[-2] or A_.shape[-1] == 0:
        raise ValueError(f"A: expected a square matrix (n, n) or a stack (T, n, n), got {A_.shape}")
    n = A_.shape[-1]
    B_ = as_float_array("B", B, ndim=(2, 3))
    if B_.shape[-2] != n or B_.shape[-1] == 0:
        raise ValueError(
            f"B: expected shape ({n}, m) or (T, {n}, m) with m ≥ 1, matching the {n} states of "
            f"A, got {B_.shape}"
        )
    m = B_.shape[-1]
    Q_ = as_float_array("Q", Q, ndim=(2, 3))
    if Q_.shape[-2:] != (n, n):
        raise ValueError(f"Q: expected shape ({n}, {n}) or (T, {n}, {n}) like A, got {Q_.shape}")
    R_ = as_float_array("R", R, ndim=(2, 3))
    if R_.shape[-2:] != (m, m):
        raise ValueError(
            f"R: expected shape ({m}, {m}) or (T, {m}, {m}) for the {m} inputs of B, got {R_.shape}"
        )
    arrays = {"A": A_, "B": B_, "Q": Q_, "R": R_}
    batched = _leading_length(arrays) is not None
    Q_ = _checked_symmetric("Q", Q_)
    R_ = _checked_symmetric("R", R_)
    if psd:
        _check_psd("Q", Q_)
    return A_, B_, Q_, R_, batched


def _leading_length(arrays: dict[str, np.ndarray]) -> int | None:
    """Common length T of the step axes (1 broadcasts), or None if every array is 2-D."""
    stacked = {name: a.shape[0] for name, a in arrays.items() if a.ndim == 3}
    if not stacked:
        return None
    T = max(stacked.values())
    ref = next(name for name, length in stacked.items() if length == T)
    for name, length in stacked.items():
        if length not in (1, T):
            raise ValueError(
                f"{name}: leading (step) axis has length {length} but {ref} has {T}; "
                f"expected {T} or 1"
            )
    return T


def _where(index: int, stacked: bool) -> str:
    return f"the matrix at step {index}" if stacked else "the matrix"


def _at(index: int, batched: bool) -> str:
    return f" at step {index}" if batched else ""


def _checked_symmetric(name: str, M: np.ndarray) -> np.ndarray:
    """``(M + Mᵀ)/2`` after checking that ``M`` is symmetric to ``_SYM_RTOL``."""
    Mt = np.swapaxes(M, -1, -2)
    asym = np.abs(M - Mt).max(axis=(-2, -1))
    scale = np.abs(M).max(axis=(-2, -1))
    bad = np.atleast_1d(asym > _SYM_RTOL * scale)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        a, s = np.atleast_1d(asym)[i], np.atleast_1d(scale)[i]
        raise ValueError(
            f"{name}: expected a symmetric matrix, {_where(i, M.ndim == 3)} has "
            f"max |{name} − {name}ᵀ| = {a:.3g} for a largest entry of {s:.3g} "
            f"(relative tolerance {_SYM_RTOL:g})"
        )
    return 0.5 * (M + Mt)


def _check_psd(name: str, M: np.ndarray) -> None:
    """Refuse a symmetric ``M`` with an eigenvalue below ``−_PSD_RTOL·‖M‖_F``."""
    # Cholesky of M + δI succeeds exactly when λ_min(M) > −δ; much cheaper than eigvalsh,
    # which is only computed to describe a failure.
    delta = np.maximum(_PSD_RTOL * np.linalg.norm(M, axis=(-2, -1)), np.finfo(float).tiny)
    shifted = M + delta[..., None, None] * np.eye(M.shape[-1])
    if _is_pd(shifted.reshape((-1, *M.shape[-2:]))):
        return
    lowest = np.atleast_1d(np.linalg.eigvalsh(M)[..., 0])
    i = int(np.argmin(lowest / np.atleast_1d(delta)))
    raise ValueError(
        f"{name}: expected a symmetric positive semi-definite matrix, {_where(i, M.ndim == 3)} "
        f"has eigenvalue {lowest[i]:.3g} (tolerance −{_PSD_RTOL:g}·‖{name}‖_F)"
    )


def _input_weight(B: np.ndarray, R: np.ndarray) -> np.ndarray:
    """G = BR⁻¹Bᵀ, (k, n, n), from the Cholesky factor of R, which also checks R ≻ 0."""
    try:
        L = np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        lowest = np.atleast_1d(np.linalg.eigvalsh(R)[..., 0])
        i = int(np.argmin(lowest))
        raise ValueError(
            f"R: expected a symmetric positive definite matrix, {_where(i, R.ndim == 3)} has "
            f"smallest eigenvalue {lowest[i]:.3g}"
        ) from None
    # G = YᵀY with Y = L⁻¹Bᵀ is symmetric positive semi-definite by construction.
    Y = np.linalg.solve(L, np.swapaxes(B, -1, -2))
    G = np.swapaxes(Y, -1, -2) @ Y
    return 0.5 * (G + np.swapaxes(G, -1, -2))


def _broadcast_problem(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    extra: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, G = BR⁻¹Bᵀ and Q as contiguous stacks (T, n, n) with a common T (1 if unbatched)."""
    n = A.shape[-1]
    G = _input_weight(B, R)
    lengths = [a.shape[0] for a in (A, G, Q, B, R) if a.ndim == 3]
    if extra is not None and extra.ndim == 3:
        lengths.append(extra.shape[0])
    T = max(lengths, default=1)
    shape = (T, n, n)
    return tuple(
        np.ascontiguousarray(np.broadcast_to(a.reshape((-1, n, n)), shape)) for a in (A, G, Q)
    )


# --------------------------------------------------------------------------------------------
# Solvers (all on stacks (k, n, n); callers silence floating-point warnings of failing steps)


def _swap(M: np.ndarray) -> np.ndarray:
    return np.swapaxes(M, -1, -2)


def _hamiltonian(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """H = [[A, −G], [−Q, −Aᵀ]], (k, 2n, 2n)."""
    k, n, _ = A.shape
    H = np.empty((k, 2 * n, 2 * n))
    H[:, :n, :n] = A
    H[:, :n, n:] = -G
    H[:, n:, :n] = -Q
    H[:, n:, n:] = -_swap(A)
    return H


def _norm1(M: np.ndarray) -> np.ndarray:
    """Matrix 1-norm (largest column sum) of each matrix of a stack, (k,)."""
    return np.abs(M).sum(axis=-2).max(axis=-1)


def _shift(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Cayley shift γ = |det H|^{1/(2n)} per step, (k,)."""
    n = A.shape[-1]
    H = _hamiltonian(A, G, Q)
    _, logdet = np.linalg.slogdet(H)
    gamma = np.exp(logdet / (2 * n))
    bad = ~(gamma > 0) | ~np.isfinite(gamma)
    if bad.any():
        # A singular (or under-/overflowing) H has no usable geometric mean; ‖H‖_F/√(2n), an
        # upper bound of the RMS eigenvalue magnitude, is still a valid shift. A true
        # eigenvalue 0 then shows as non-convergence, which is reported.
        size = _fro(H) / np.sqrt(2 * n)
        gamma = np.where(bad, np.where(size > 0, size, 1.0), gamma)
    return gamma


def _shifted_inverse(A: np.ndarray, gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A − γI)⁻¹ with γ moved off the spectrum of A where needed.

    Returns the inverses (k, n, n), the shifts used (k,) and a mask (k,) of the steps for which
    every shift left A − γI ill-conditioned.
    """
    k, n, _ = A.shape
    eye = np.eye(n)
    inverse = np.empty_like(A)
    used = gamma.copy()
    todo = np.arange(k)
    for factor in _SHIFT_FACTORS:
        g = gamma[todo] * factor
        Ab = A[todo] - g[:, None, None] * eye
        try:
            Abi = _inv(Ab)
        except np.linalg.LinAlgError:  # exactly singular somewhere: try the next shift
            continue
        good = _norm1(Ab) * _norm1(Abi) <= _SHIFT_MAX_COND
        inverse[todo[good]] = Abi[good]
        used[todo[good]] = g[good]
        todo = todo[~good]
        if todo.size == 0:
            break
    failed = np.zeros(k, dtype=bool)
    failed[todo] = True
    return inverse, used, failed


def _inv1(M: np.ndarray) -> np.ndarray:
    """Inverse of one matrix (n, n) by LAPACK getrf/getri; ``LinAlgError`` if singular.

    A third of the cost of numpy's stacked wrapper for a small matrix, which matters for the
    online use (one equation per control step).
    """
    lu, piv, info = scipy.linalg.lapack.dgetrf(M)
    if info == 0:
        inv, info = scipy.linalg.lapack.dgetri(lu, piv)
    if info != 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return inv


def _inv(M: np.ndarray) -> np.ndarray:
    """Inverses of a stack (k, n, n); ``LinAlgError`` if one is exactly singular."""
    if M.shape[0] == 1:
        return _inv1(M[0])[None]
    return np.linalg.inv(M)


def _sda(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, max_iter: int
) -> tuple[np.ndarray, np.ndarray]:
    """Structure-preserving doubling (Chu, Fan & Lin 2005) on stacks (k, n, n).

    Returns S (k, n, n) and a mask (k,) of the steps that converged.
    """
    k, n, _ = A.shape
    eye = np.eye(n)
    S = np.zeros_like(A)
    ok = np.zeros(k, dtype=bool)
    Ab_inv, gamma, bad_shift = _shifted_inverse(A, _shift(A, G, Q))
    active = np.flatnonzero(~bad_shift)
    if active.size < k:
        A, G, Q, Ab_inv, gamma = A[active], G[active], Q[active], Ab_inv[active], gamma[active]
    g2 = 2.0 * gamma[:, None, None]
    GA = G @ Ab_inv.transpose(0, 2, 1)  # G A_γ⁻ᵀ
    W_inv = _inv(A - 0.5 * g2 * eye + GA @ Q)
    E = eye + g2 * W_inv
    Gk = g2 * (W_inv @ GA)
    Hk = g2 * (W_inv.transpose(0, 2, 1) @ (Q @ Ab_inv))
    Gk = 0.5 * (Gk + Gk.transpose(0, 2, 1))
    Hk = 0.5 * (Hk + Hk.transpose(0, 2, 1))
    if active.size == 1:
        S1 = _sda_single(E[0], Gk[0], Hk[0], max_iter)
        if S1 is not None:
            S[active[0]] = S1
            ok[active[0]] = True
        return 0.5 * (S + S.transpose(0, 2, 1)), ok
    tol2 = _SDA_TOL**2
    for _ in range(max_iter):
        try:
            M_inv = _inv(eye + Gk @ Hk)
        except np.linalg.LinAlgError:  # only with non-finite iterates: leave to the fallback
            break
        EM = E @ M_inv
        ME = M_inv @ E
        Gk = Gk + EM @ (Gk @ E.transpose(0, 2, 1))
        dH = ME.transpose(0, 2, 1) @ (Hk @ E)
        Hk = Hk + dH
        E = EM @ E
        # Squared Frobenius norms, one call each. A small step alone is not convergence: E_k
        # must vanish too (with Q = 0, H_k stays 0 while E_k tends to 0 or diverges).
        step2 = np.einsum("kij,kij->k", dH, dH)
        size2 = np.einsum("kij,kij->k", Hk, Hk)
        broken = ~(np.isfinite(step2) & np.isfinite(size2))  # E_k overflowed: diverging
        leave = broken | (step2 <= tol2 * size2)
        if leave.any():
            done = leave & ~broken & (np.abs(E).max(axis=(1, 2)) <= _SDA_E_TOL)
            S[active[done]] = Hk[done]
            ok[active[done]] = True
            keep = ~(done | broken)
            active = active[keep]
            if active.size == 0:
                break
            E, Gk, Hk = E[keep], Gk[keep], Hk[keep]
    return 0.5 * (S + S.transpose(0, 2, 1)), ok


def _sda_single(E: np.ndarray, G: np.ndarray, H: np.ndarray, max_iter: int) -> np.ndarray | None:
    """The doubling steps of :func:`_sda` for one equation, on 2-D arrays.

    The same arithmetic as the batched loop with scalar convergence tests: for one matrix the
    cost is numpy's per-call overhead, which this halves. Returns S (n, n) or None.
    """
    eye = np.eye(E.shape[0])
    tol2 = _SDA_TOL**2
    for _ in range(max_iter):
        try:
            M_inv = _inv1(eye + G @ H)
        except np.linalg.LinAlgError:
            return None
        EM = E @ M_inv
        ME = M_inv @ E
        G = G + EM @ (G @ E.T)
        dH = ME.T @ (H @ E)
        H = H + dH
        E = EM @ E
        step2 = float(np.vdot(dH, dH))
        size2 = float(np.vdot(H, H))
        if not (np.isfinite(step2) and np.isfinite(size2)):
            return None
        if step2 <= tol2 * size2 and float(np.abs(E).max()) <= _SDA_E_TOL:
            return H
    return None


def _sign_solve(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matrix-sign-function solution (Byers 1987) on stacks (k, n, n): S (k, n, n), ok (k,)."""
    k, n, _ = A.shape
    two_n = 2 * n
    Z = _hamiltonian(A, G, Q)
    W = np.empty_like(Z)
    ok = np.zeros(k, dtype=bool)
    active = np.arange(k)
    scaled = np.ones(k, dtype=bool)
    previous = np.full(k, np.inf)
    for _ in range(_SIGN_MAX_ITER):
        sign, logdet = np.linalg.slogdet(Z)
        singular = (sign == 0) | ~np.isfinite(logdet)  # eigenvalue 0 of H: no solution
        if singular.any():
            keep = ~singular
            active, Z, scaled, previous = active[keep], Z[keep], scaled[keep], previous[keep]
            logdet = logdet[keep]
            if active.size == 0:
                break
        c = np.where(scaled, np.exp(-logdet / two_n), 1.0)[:, None, None]
        Z_next = 0.5 * (c * Z + np.linalg.inv(Z) / c)
        change = _norm1(Z_next - Z) / _norm1(Z_next)
        Z = Z_next
        scaled &= change > _SIGN_UNSCALE
        # Converged, or stagnating at rounding level (the change no longer halves).
        done = (change <= _SIGN_TOL) | ((change < 1e-6) & (change > 0.5 * previous))
        broken = ~np.isfinite(change)
        previous = change
        leave = done | broken
        if leave.any():
            W[active[done]] = Z[done]
            ok[active[done]] = True
            keep = ~leave
            active, Z, scaled, previous = active[keep], Z[keep], scaled[keep], previous[keep]
            if active.size == 0:
                break
    S = np.zeros_like(A)
    idx = np.flatnonzero(ok)
    if idx.size:
        # (W + I) annihilates the stable subspace [I; S]: [W₁₂; W₂₂ + I] S = −[W₁₁ + I; W₂₁].
        Wk = W[idx]
        eye = np.eye(n)
        lhs = np.concatenate([Wk[:, :n, n:], Wk[:, n:, n:] + eye], axis=1)
        rhs = -np.concatenate([Wk[:, :n, :n] + eye, Wk[:, n:, :n]], axis=1)
        q, r = np.linalg.qr(lhs)
        try:
            X = np.linalg.solve(r, _swap(q) @ rhs)
        except np.linalg.LinAlgError:  # a rank-deficient step: solve each one on its own
            X = np.stack(
                [np.linalg.lstsq(a, b, rcond=None)[0] for a, b in zip(lhs, rhs, strict=True)]
            )
        S[idx] = 0.5 * (X + _swap(X))
        ok[idx] = np.isfinite(S[idx]).all(axis=(1, 2))
    return S, ok


def _schur_solve(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Schur-method solution (Laub 1979) of each equation of a stack (k, n, n): S, ok (k,).

    The ordered real Schur form H = U T Uᵀ with the n stable eigenvalues first gives the stable
    invariant subspace as the first n columns [U₁₁; U₂₁] of U, and S = U₂₁U₁₁⁻¹ (Laub, "A
    Schur method for solving algebraic Riccati equations", IEEE TAC 24 (1979) 913–921). One
    LAPACK call per equation: the last resort for the few steps the other methods missed.
    """
    k, n, _ = A.shape
    S = np.full_like(A, np.nan)
    ok = np.zeros(k, dtype=bool)
    for i, H in enumerate(_hamiltonian(A, G, Q)):
        if not np.isfinite(H).all():
            continue
        _, U, stable_count = scipy.linalg.schur(H, output="real", sort="lhp")
        if stable_count != n:  # eigenvalues on the imaginary axis (or rounded across it)
            continue
        try:
            X = np.linalg.solve(U[:n, :n].T, U[n:, :n].T)  # Sᵀ = U₁₁⁻ᵀU₂₁ᵀ
        except np.linalg.LinAlgError:
            continue
        S[i] = 0.5 * (X + X.T)
        ok[i] = np.isfinite(S[i]).all()
    return S, ok


# --------------------------------------------------------------------------------------------
# Verification


def _fro(M: np.ndarray) -> np.ndarray:
    """Frobenius norm of each matrix of a stack (k, n, n), (k,)."""
    return np.sqrt(np.einsum("kij,kij->k", M, M))


def _relative_residual(A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Relative residual of stacks (k, n, n), (k,); see :func:`care_residual`."""
    AtS, SA = A.transpose(0, 2, 1) @ S, S @ A  # not SA + (SA)ᵀ: S may be asymmetric
    quad = S @ G @ S
    terms = _fro(AtS) + _fro(SA) + _fro(quad) + _fro(Q)
    with np.errstate(invalid="ignore", divide="ignore"):
        res = _fro(AtS + SA - quad + Q) / terms
    # Four zero terms (Q = 0, S = 0) make the residual exactly zero; NaN stays NaN.
    return np.where(terms == 0, 0.0, res)


def _rounding_level(A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Rounding level (k,) of the relative residual of stacks (k, n, n) in double precision.

    u·(‖|Aᵀ||S|‖ + ‖|S||A|‖ + ‖|S||G||S|‖ + ‖Q‖) / (‖AᵀS‖ + ‖SA‖ + ‖SGS‖ + ‖Q‖), u the unit
    roundoff: forming each product, and rounding S itself, leaves errors of order u|X||Y|
    entrywise (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., 2002,
    §3.5), so the computed residual cannot be trusted below about this. It is ~1e-16 where the
    products do not cancel (the report's system) and up to 5e-10 on the ill-conditioned
    equations of the tests (‖S‖ ≫ ‖Q‖, a huge-scale Q). Invariant to scaling Q and R.
    """
    aS = np.abs(S)
    exact = _fro(_swap(A) @ S) + _fro(S @ A) + _fro(S @ G @ S) + _fro(Q)
    bound = _fro(np.abs(_swap(A)) @ aS) + _fro(aS @ np.abs(A)) + _fro(aS @ np.abs(G) @ aS)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 0.5 * np.finfo(float).eps * (bound + _fro(Q)) / exact


def _accepted(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray, res: np.ndarray, tol: float
) -> np.ndarray:
    """Mask (k,) of the steps whose residual ``res`` accepts the answer as it is: at most
    min(tol, _ACCURATE), or at most tol and _LEVEL_FACTOR times its rounding level."""
    accepted = res <= min(tol, _ACCURATE)
    near = np.flatnonzero(~accepted & (res <= tol))  # only these can pass by the level
    if near.size:
        level = _rounding_level(A[near], G[near], Q[near], S[near])
        accepted[near] = res[near] <= _LEVEL_FACTOR * level
    return accepted


def _is_pd(M: np.ndarray) -> bool:
    """Whether every matrix of the stack (k, n, n) has a Cholesky factorisation."""
    if M.shape[0] == 1:  # LAPACK directly: numpy's wrapper costs more than the work here
        return scipy.linalg.lapack.dpotrf(M[0], lower=True)[1] == 0
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        return False
    return True


def _certified_hurwitz(Ac: np.ndarray, S: np.ndarray) -> bool:
    """Lyapunov certificate that every matrix of the stack ``Ac`` is Hurwitz.

    If S ≻ 0 and N = −(AcᵀS + SAc) ≻ 0 then for an eigenpair Ac v = λv,
    2 Re λ · v*Sv = −v*Nv < 0. Both are tested with a margin by Cholesky factorisation; a
    ``False`` only means "undecided" (the batched factorisation stops at the first failure).
    """
    eye = np.eye(S.shape[-1])
    AtS = _swap(Ac) @ S
    N = -(AtS + _swap(AtS))
    margin_S = _CERT_RTOL * _fro(S)[:, None, None]
    margin_N = _CERT_RTOL * _fro(AtS)[:, None, None]
    return _is_pd(S - margin_S * eye) and _is_pd(N - margin_N * eye)


def _newton_step(A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """One Newton step (Kleinman 1968) for each equation of the stack, (k, n, n).

    Returns S + Δ with (A − GS)ᵀΔ + Δ(A − GS) = −(AᵀS + SA − SGS + Q), the Fréchet derivative
    of the Riccati map applied to the correction; the residual then drops to ‖ΔGΔ‖. The
    Lyapunov equations are solved one by one (Bartels–Stewart in SciPy): this only runs for
    the rare steps whose residual exceeds ``tol``.
    """
    out = np.empty_like(S)
    for i, (a, g, q, s) in enumerate(zip(A, G, Q, S, strict=True)):
        ac = a - g @ s
        res = a.T @ s + s @ a - s @ g @ s + q
        delta = scipy.linalg.solve_continuous_lyapunov(ac.T, -res)
        out[i] = s + 0.5 * (delta + delta.T)
    return out


def _stabilizing(A: np.ndarray, G: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Mask (k,) of the finite S of the stack (k, n, n) whose closed loop A − GS is Hurwitz.

    The Lyapunov certificate decides the whole stack at once in the common case; otherwise the
    eigenvalues are computed, and one within rounding of the imaginary axis counts as on it.
    """
    finite = np.isfinite(S).all(axis=(1, 2))
    if not finite.any():
        return finite
    if finite.all():
        Ac = A - G @ S
        if _certified_hurwitz(Ac, S):
            return finite
    else:
        Ac = A[finite] - G[finite] @ S[finite]
    eig = np.linalg.eigvals(Ac)
    scale = np.maximum(np.abs(eig).max(axis=1), np.finfo(float).tiny)
    out = finite.copy()
    out[finite] = eig.real.max(axis=1) < -_ON_AXIS * scale
    return out


def _worst_eigenvalue(Ac: np.ndarray) -> complex:
    """The eigenvalue of largest real part of one matrix (n, n)."""
    eig = np.linalg.eigvals(Ac)
    return complex(eig[np.argmax(eig.real)])


def _residual_where(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray, ok: np.ndarray
) -> np.ndarray:
    """Relative residuals (k,) of the stack, inf where ``ok`` is false or S not finite."""
    res = _relative_residual(A, G, Q, S)
    res[~(ok & np.isfinite(res))] = np.inf
    return res


def _stabilizing_where(A: np.ndarray, G: np.ndarray, S: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """:func:`_stabilizing` of the steps where ``ok`` (k,); false elsewhere."""
    if ok.all():
        return _stabilizing(A, G, S)
    stable = np.zeros(len(S), dtype=bool)
    idx = np.flatnonzero(ok)
    if idx.size:
        stable[idx] = _stabilizing(A[idx], G[idx], S[idx])
    return stable


def _assess(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray, ok: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Relative residual (k,), inf where ``ok`` is false, and the stabilizing mask (k,)."""
    return _residual_where(A, G, Q, S, ok), _stabilizing_where(A, G, S, ok)


def _adopt(
    problem: tuple[np.ndarray, np.ndarray, np.ndarray],
    best: tuple[np.ndarray, np.ndarray, np.ndarray],
    idx: np.ndarray,
    candidate: np.ndarray,
    ok: np.ndarray,
) -> None:
    """Replace, in place, the answers ``best = (S, res, stable)`` of the steps ``idx`` by the
    ``candidate`` answers (len(idx), n, n) that are better: stabilizing first, then a smaller
    residual."""
    A, G, Q = (a[idx] for a in problem)
    S, res, stable = best
    c_res, c_stable = _assess(A, G, Q, candidate, ok)
    better = (c_stable & ~stable[idx]) | ((c_stable == stable[idx]) & (c_res < res[idx]))
    target = idx[better]
    S[target] = candidate[better]
    res[target] = c_res[better]
    stable[target] = c_stable[better]


def _rescue(
    A: np.ndarray,
    G: np.ndarray,
    Q: np.ndarray,
    S: np.ndarray,
    ok: np.ndarray,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve again the steps (k, n, n) whose doubling answer S (converged where ``ok``) failed
    the residual or the stability test: Newton from a stabilizing answer, then the sign
    function, Newton, the Schur method, Newton, each on the steps still failing.

    Newton comes first because the common failure of an ill-conditioned equation is an answer
    that is stabilizing but not accurate, which it repairs for the price of two Lyapunov
    solves. An answer is replaced only by a better one (:func:`_adopt`). Returns S (k, n, n),
    the residuals (k,), the stabilizing mask (k,) and a mask (k,) that is false for the steps
    whose sign iteration did not converge (eigenvalues of H on the imaginary axis).
    """
    problem, best = (A, G, Q), (S.copy(), *_assess(A, G, Q, S, ok))
    hyperbolic = np.ones(len(S), dtype=bool)
    methods = (_newton_candidates, _sign_solve, _newton_candidates, _schur_solve)
    for method in (*methods, _newton_candidates):
        S, res, stable = best
        todo = np.flatnonzero(~(stable & _accepted(A, G, Q, S, res, tol)))
        if todo.size == 0:
            break
        if method is _newton_candidates:
            todo = todo[stable[todo]]  # Newton from a stabilizing S stays stabilizing
            if todo.size == 0:
                continue
            candidate, ok = method(A[todo], G[todo], Q[todo], S[todo], tol)
        else:
            candidate, ok = method(A[todo], G[todo], Q[todo])
            if method is _sign_solve:
                hyperbolic[todo] = ok
        _adopt(problem, best, todo, candidate, ok)
    return (*best, hyperbolic)


def _newton_candidates(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, S: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Up to ``_REFINE_STEPS`` Newton steps from stabilizing S (k, n, n): the iterate of least
    residual (k, n, n) and ok (k,); a step stops once that is accepted (:func:`_accepted`). Each
    step starts from the one before, better or not: near double precision's floor the residual
    need not fall monotonically (2.5e-8, 3.6e-8, 1.5e-9, … at ‖S‖/‖Q‖ = 1.8e9)."""
    res = _relative_residual(A, G, Q, S)
    best, S = S.copy(), S.copy()
    for _ in range(_REFINE_STEPS):
        high = np.flatnonzero(~_accepted(A, G, Q, best, res, tol))
        if high.size == 0:
            break
        try:
            refined = _newton_step(A[high], G[high], Q[high], S[high])
        except (np.linalg.LinAlgError, ValueError):
            break
        finite = np.isfinite(refined).all(axis=(1, 2))
        S[high[finite]] = refined[finite]
        new = _relative_residual(A[high], G[high], Q[high], refined)
        better = new < res[high]
        best[high[better]] = refined[better]
        res[high[better]] = new[better]
    return best, np.isfinite(best).all(axis=(1, 2))


def _refuse_failures(
    A: np.ndarray,
    G: np.ndarray,
    S: np.ndarray,
    res: np.ndarray,
    stable: np.ndarray,
    hyperbolic: np.ndarray,
    tol: float,
    batched: bool,
) -> None:
    """Raise for the first step without a stabilizing answer, then for one above ``tol``."""
    if not stable.all():
        t = int(np.flatnonzero(~stable)[0])
        if hyperbolic[t]:
            # With no eigenvalue of H on the imaginary axis, stabilizability of (A, B) is
            # sufficient for a stabilizing solution (Kučera, IEEE TAC 17 (1972) 344–347;
            # Lancaster & Rodman, Algebraic Riccati Equations, 1995): without one, it is not.
            cause = (
                "(A, B) is not stabilizable (or within rounding of it): a mode of A with "
                "non-negative real part is not reached by B"
            )
        else:
            cause = (
                "the Hamiltonian matrix has eigenvalues on (or within rounding of) the "
                f"imaginary axis: {_NO_STABILIZING}"
            )
        found = ""
        if np.isfinite(S[t]).all():
            lam = _worst_eigenvalue(A[t] - G[t] @ S[t])
            found = f"; the best answer found has closed-loop eigenvalue {lam:.4g}"
        raise np.linalg.LinAlgError(
            f"solve_care: no stabilizing solution{_at(t, batched)}: {cause}{found}"
        )
    high = np.flatnonzero(~(res <= tol))
    if high.size:
        t = int(high[0])
        raise np.linalg.LinAlgError(
            f"solve_care: relative residual {res[t]:.3g}{_at(t, batched)} exceeds tol={tol:g} "
            f"even after the sign-function and Schur solves and Newton refinement; the "
            f"equation is too ill-conditioned for double precision (nearly uncontrollable or "
            f"badly scaled: rescale the states, Q or R)"
        )
