"""`solve_care` is never wrong: ill-conditioned equations, false convergence, refusals.

The oracle is the stabilizing solution in extended precision (``care_reference.py``: mpmath at
50 digits, verified by its residual and a Lyapunov certificate there), which cannot refuse;
SciPy is a comparison only where it answers (SciPy 1.17 returns no accurate answer on some of
these equations that 1.15 solved). The property-based tests take SciPy's answer where it is
accurate and stabilizing, because it is fast, and the reference on the other draws.

The comparison with a reference is by a first-order perturbation bound instead of a fixed relative
tolerance, so it also holds where the equation is ill-conditioned (cond(Q) up to 1e12,
‖S‖ ≫ ‖Q‖). For Δ = S − S_ref, with F the Riccati map and Ac = A − GS_ref,

    F(S) − F(S_ref) = AcᵀΔ + ΔAc − ΔGΔ,

so ‖Δ‖_F ≤ (‖F(S)‖_F + ‖F(S_ref)‖_F) / sep(Ac) to first order, where sep(Ac) is the smallest
singular value of the Lyapunov operator I ⊗ Acᵀ + Acᵀ ⊗ I (Byers, "Numerical condition of the
algebraic Riccati equation", Contemp. Math. 47 (1985) 35–49). A solution with a small residual
that is not the stabilizing one (another root of the CARE) violates it by orders of magnitude.
"""

import numpy as np
import pytest
import scipy.linalg
from care_reference import stabilizing_solution
from hypothesis import example, given, settings, target
from hypothesis import strategies as st

from compliant import linalg
from compliant.linalg import care_residual, solve_care

# Draws of ill_conditioned_system(rng(seed), 9, 1, 10) on which the doubling iteration reports a
# false convergence (found by a search over seeds 0..5343 on the solver of commit 6025b87, which
# refused both with check=True; with check=False it returned a wrong S): 5343 with closed-loop
# eigenvalue +0.37 (residual 0.2), 64 stabilizing but with residual 0.07. SciPy 1.15 solved both
# to a relative residual below 1e-10; SciPy 1.17 gives none for 5343.
FALSE_CONVERGENCE_SEEDS = (5343, 64)


def ill_conditioned_system(rng: np.random.Generator, n: int, m: int, log_cond: float, r=1.0):
    """Random A (n, n), B (n, m), Q (n, n) with eigenvalues 10^−log_cond … 1, R = r·I (m, m)."""
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    Q = U @ np.diag(np.logspace(-log_cond, 0, n)) @ U.T
    return A, B, 0.5 * (Q + Q.T), r * np.eye(m)


def riccati(A, G, Q, S):
    return A.T @ S + S @ A - S @ G @ S + Q


def perturbation_bound(A, B, Q, R, S, S_ref):
    """First-order bound (module docstring) on ‖S − S_ref‖_F, with the rounding of F."""
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    Ac = A - G @ S_ref
    lyapunov = np.kron(np.eye(n), Ac.T) + np.kron(Ac.T, np.eye(n))
    sep = np.linalg.svd(lyapunov, compute_uv=False)[-1]
    terms = sum(np.linalg.norm(M) for M in (A.T @ S_ref, S_ref @ G @ S_ref, Q))
    residuals = np.linalg.norm(riccati(A, G, Q, S)) + np.linalg.norm(riccati(A, G, Q, S_ref))
    return (residuals + 10 * n * np.finfo(float).eps * terms) / sep


def is_the_stabilizing_solution(A, B, Q, R, S, S_ref, tol=1e-8) -> bool:
    """S is accurate (relative residual ≤ tol), stabilizing and S_ref's within the bound.

    The factor 2 covers the neglected ΔGΔ; over 6000 random draws of the regime the largest
    ratio of ‖S − S_ref‖_F to the bound was 0.64.
    """
    G = B @ np.linalg.solve(R, B.T)
    return bool(
        np.isfinite(S).all()
        and care_residual(A, B, Q, R, S) <= tol
        and np.linalg.eigvals(A - G @ S).real.max() < 0
        and np.linalg.norm(S - S_ref) <= 2.0 * perturbation_bound(A, B, Q, R, S, S_ref)
    )


def assert_solved_or_refused_at_the_floor(A, B, Q, R, S_ref) -> None:
    """``solve_care`` with and without its check gives the stabilizing solution (symmetric),
    held to the tolerance 1e-8, except where double precision cannot: where the reference
    itself, rounded to double, leaves a residual above 1e-9 (within a factor 10 of the
    tolerance), or ten times the residual's rounding level exceeds the tolerance, no answer can
    be held to it. There, with ``check=True``, solve_care may refuse ("too ill-conditioned for
    double precision") and an answer it returns meets the tolerance;
    with ``check=False`` it returns, as documented, its most accurate stabilizing answer, which
    must be the stabilizing solution to the accuracy its own residual implies (the perturbation
    bound) — its residual is not promised. Found by hypothesis's ``target``: ‖S‖/‖Q‖ = 4.5e8
    (the rounded reference's residual 6.0e-9, solve_care's 1.18e-8) and 5.4e8 (3.4e-9 and
    3.5e-8, 41 from the reference in Frobenius norm where the bound allows 1.2e12)."""
    G = B @ np.linalg.solve(R, B.T)
    if np.linalg.eigvals(A - G @ S_ref).real.max() >= 0:
        # The stabilizing solution rounded to double is not stabilizing there (‖S‖/‖Q‖ =
        # 2.4e11: closed-loop eigenvalue +0.47): no double answer can be shown stabilizing,
        # and solve_care must say so or return one that is.
        for check in (True, False):
            try:
                S = solve_care(A, B, Q, R, check=check)
            except np.linalg.LinAlgError as exc:
                assert "no stabilizing solution" in str(exc) and "within rounding" in str(exc)
                continue
            assert np.linalg.eigvals(A - G @ S).real.max() < 0
        return
    # The floor: the rounded reference's own residual, or ten times the rounding level of
    # the residual where that exceeds the tolerance (below it, no double answer can be told
    # apart as more accurate: linalg._LEVEL_FACTOR). ‖S‖/‖Q‖ = 1.4e10 (found by ``target``):
    # the rounded reference's residual 4.4e-10 by luck, the level 4.8e-9, Newton's iterates
    # near S wandering between 5e-9 and 1.3e-7.
    floor = care_residual(A, B, Q, R, S_ref)
    level = linalg._rounding_level(A[None], G[None], Q[None], S_ref[None])[0]
    at_the_floor = floor > 1e-9 or linalg._LEVEL_FACTOR * level > 1e-8
    for check in (True, False):
        try:
            S = solve_care(A, B, Q, R, check=check)
        except np.linalg.LinAlgError as exc:
            assert check and at_the_floor and "too ill-conditioned" in str(exc)
            continue
        tol = np.inf if at_the_floor and not check else 1e-8
        assert is_the_stabilizing_solution(A, B, Q, R, S, S_ref, tol=tol)
        np.testing.assert_array_equal(S, S.T)


def scipy_solution(A, B, Q, R):
    """SciPy's S, or None where SciPy itself is not accurate (residual > 1e-10) or fails."""
    try:
        S = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return None
    stable = np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T) @ S).real.max() < 0
    return S if stable and care_residual(A, B, Q, R, S) <= 1e-10 else None


def reference_solution(A, B, Q, R):
    """The stabilizing S in extended precision, rounded to double (``care_reference.py``)."""
    return stabilizing_solution(A, B, Q, R).S


def oracle(A, B, Q, R):
    """SciPy's S where it is accurate and stabilizing (fast), else the extended-precision one."""
    S = scipy_solution(A, B, Q, R)
    return reference_solution(A, B, Q, R) if S is None else S


def compare_with_scipy(A, B, Q, R, S, what: str) -> None:
    """Assert that S agrees with SciPy's answer where SciPy gives an accurate one; where it gives
    none, skip the test saying so (the test's own oracle has been checked before)."""
    S_scipy = scipy_solution(A, B, Q, R)
    if S_scipy is None:
        pytest.skip(
            f"SciPy {scipy.__version__} returns no accurate stabilizing solution for {what}: "
            f"the comparison with it is skipped (the extended-precision reference was checked)"
        )
    assert is_the_stabilizing_solution(A, B, Q, R, S, S_scipy)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 9),
    m=st.integers(1, 3),
    log_cond=st.floats(0.0, 12.0),
    log_r=st.floats(-2.0, 2.0),
    seed=st.integers(0, 2**31 - 1),
)
# ‖S‖/‖Q‖ = 1.8e9, the rounded reference's residual 6.7e-10: the first Newton step raised the
# residual (2.5e-8 → 3.6e-8) and the refinement stopped there, refusing an equation double
# precision solves (the next steps reach 2.9e-10).
@example(n=9, m=1, log_cond=3.74591885774554, log_r=1.0, seed=2)
# ‖S‖/‖Q‖ = 1.4e10: the rounded reference's residual 4.4e-10, the residual's rounding level
# 4.8e-9 (the floor counts ten times the level).
@example(n=9, m=1, log_cond=4.788255851518157, log_r=1.7882558515181564, seed=15762428)
def test_solve_care_is_the_stabilizing_solution_across_ill_conditioned_q(
    n, m, log_cond, log_r, seed
):
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(seed), n, m, log_cond, 10.0**log_r)
    S_ref = oracle(A, B, Q, R)
    target(float(np.log10(np.linalg.norm(S_ref) / np.linalg.norm(Q))), label="log10 ‖S‖/‖Q‖")
    assert_solved_or_refused_at_the_floor(A, B, Q, R, S_ref)


@settings(max_examples=60, deadline=None)
@given(log_cond=st.floats(8.0, 12.0), seed=st.integers(0, 2**31 - 1))
@example(log_cond=8.0, seed=116529265)  # ‖S‖/‖Q‖ = 4.5e8: at double precision's floor
@example(log_cond=8.0, seed=85869)  # ‖S‖/‖Q‖ = 5.4e8: the unchecked answer at 10.4× the floor
@example(log_cond=8.0, seed=9089)  # ‖S‖/‖Q‖ = 2.4e11: S rounded to double is not stabilizing
def test_solve_care_is_the_stabilizing_solution_for_nine_states_and_one_input(log_cond, seed):
    # The hardest corner of the regime above, where draws are weakly controllable and
    # ‖S‖/‖Q‖ reaches 1e5..1e7: about 10 % of these made the doubling iteration stop at a wrong or
    # inaccurate answer on the solver of commit 6025b87.
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(seed), 9, 1, log_cond)
    S_ref = oracle(A, B, Q, R)
    target(float(np.log10(np.linalg.norm(S_ref) / np.linalg.norm(Q))), label="log10 ‖S‖/‖Q‖")
    assert_solved_or_refused_at_the_floor(A, B, Q, R, S_ref)


@pytest.mark.parametrize("seed", FALSE_CONVERGENCE_SEEDS)
def test_doubling_false_convergence_is_caught_and_solved_again(seed):
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(seed), 9, 1, 10)
    S_ref = reference_solution(A, B, Q, R)
    # The premise: the doubling iteration alone says it converged, to a wrong answer.
    G = (B @ B.T)[None]
    S_sda, converged = linalg._sda(A[None], G, Q[None], 50)
    assert converged[0]
    assert not is_the_stabilizing_solution(A, B, Q, R, S_sda[0], S_ref)
    for check in (True, False):
        assert is_the_stabilizing_solution(A, B, Q, R, solve_care(A, B, Q, R, check=check), S_ref)


@pytest.mark.parametrize("seed", FALSE_CONVERGENCE_SEEDS)
def test_the_false_convergence_answer_agrees_with_scipy_where_scipy_answers(seed):
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(seed), 9, 1, 10)
    S = solve_care(A, B, Q, R)
    compare_with_scipy(A, B, Q, R, S, f"ill_conditioned_system(rng({seed}), 9, 1, 10)")


def test_the_comparison_rejects_another_root_of_the_riccati_equation():
    # The anti-stabilizing solution S₊ (from the unstable invariant subspace of H) solves the
    # CARE to rounding but is not S: the comparison must tell them apart.
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(1), 4, 2, 2.0)
    S_ref = reference_solution(A, B, Q, R)
    n = A.shape[0]
    H = np.block([[A, -B @ B.T], [-Q, -A.T]])
    _, U, _ = scipy.linalg.schur(H, output="real", sort="rhp")
    S_plus = U[n:, :n] @ np.linalg.inv(U[:n, :n])
    S_plus = 0.5 * (S_plus + S_plus.T)
    assert care_residual(A, B, Q, R, S_plus) <= 1e-8
    assert not is_the_stabilizing_solution(A, B, Q, R, S_plus, S_ref)
    assert is_the_stabilizing_solution(A, B, Q, R, solve_care(A, B, Q, R), S_ref)


@pytest.mark.parametrize("check", [True, False])
def test_unstabilizable_system_is_refused_naming_the_cause_with_or_without_check(check):
    # x₁ (eigenvalue +1) is not reached by B; H has no imaginary-axis eigenvalue, so the sign
    # iteration converges, to a subspace that is not the graph of a stabilizing S.
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ValueError, match=r"not stabilizable.*closed-loop eigenvalue 1\+0j"):
        solve_care(A, B, np.eye(2), np.eye(1), check=check)


def test_unobservable_mode_on_the_imaginary_axis_is_refused_without_check():
    # An undamped oscillator with Q = 0: H has eigenvalues ±i, no stabilizing S exists.
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    with pytest.raises(ValueError, match="no stabilizing solution: the Hamiltonian"):
        solve_care(A, np.array([[1.0], [0.0]]), np.zeros((2, 2)), np.eye(1), check=False)


def test_a_non_finite_answer_is_refused_without_check(monkeypatch):
    def converged_to_nan(A, G, Q, *args):
        return np.full_like(A, np.nan), np.ones(len(A), dtype=bool)

    def not_converged(A, G, Q):
        return np.full_like(A, np.nan), np.zeros(len(A), dtype=bool)

    monkeypatch.setattr(linalg, "_compiled_single", lambda *args: None)  # the NumPy path's SDA
    monkeypatch.setattr(linalg, "_sda", converged_to_nan)
    monkeypatch.setattr(linalg, "_sign_solve", not_converged)
    monkeypatch.setattr(linalg, "_schur_solve", converged_to_nan)
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(2), 3, 1, 0.0)
    with pytest.raises(ValueError, match="no stabilizing solution"):
        solve_care(A, B, Q, R, check=False)


def test_batched_fallback_solves_again_only_the_steps_that_failed(monkeypatch):
    rng = np.random.default_rng(20)
    systems = [ill_conditioned_system(rng, 9, 1, 4) for _ in range(7)]
    systems.insert(3, ill_conditioned_system(np.random.default_rng(5343), 9, 1, 10))
    A, B, Q, R = (np.stack(parts) for parts in zip(*systems, strict=True))
    sizes = []
    sign_solve = linalg._sign_solve

    def counting_sign_solve(A, G, Q):
        sizes.append(len(A))
        return sign_solve(A, G, Q)

    monkeypatch.setattr(linalg, "_sign_solve", counting_sign_solve)
    S = solve_care(A, B, Q, R)
    assert sizes == [1]
    for system, S_t in zip(systems, S, strict=True):
        assert is_the_stabilizing_solution(*system, S_t, reference_solution(*system))


def test_schur_method_solves_what_the_doubling_and_sign_iterations_miss(monkeypatch):
    A, B, Q, R = ill_conditioned_system(np.random.default_rng(5343), 9, 1, 10)
    monkeypatch.setattr(
        linalg, "_sign_solve", lambda A, G, Q: (np.zeros_like(A), np.zeros(len(A), bool))
    )
    S_ref = reference_solution(A, B, Q, R)
    assert is_the_stabilizing_solution(A, B, Q, R, solve_care(A, B, Q, R), S_ref)
