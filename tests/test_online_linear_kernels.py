"""The small dense kernels of the online ticks: each compiled loop equals the textbook
one-entry-at-a-time algorithm to the bit (their docstrings say why their loops are arranged as
they are), and the Lyapunov operator they factor is AcᵀX + XAc."""

import numpy as np
import pytest

from compliant.gains import online_kernel as ok
from compliant.gains.online import lyapunov_tables
from compliant.linalg_kernel import cholesky


def plain_lu(M):
    """Doolittle's elimination with partial pivoting, one entry at a time (float64 scalars)."""
    M = M.copy()
    n = M.shape[0]
    piv = np.zeros(n, dtype=np.int64)
    for c in range(n):
        p = c + int(np.argmax(np.abs(M[c:, c])))
        piv[c] = p
        M[[c, p]] = M[[p, c]]
        inv = 1.0 / M[c, c]
        for r in range(c + 1, n):
            f = M[r, c] * inv
            M[r, c] = f
            if f != 0.0:
                for m in range(c + 1, n):
                    M[r, m] = M[r, m] - f * M[c, m]
    return M, piv


def plain_solve(LU, piv, b):
    x = b.copy()
    n = x.shape[0]
    for c in range(n):
        x[[c, piv[c]]] = x[[piv[c], c]]
    for m in range(n):
        for r in range(m + 1, n):
            x[r] = x[r] - LU[r, m] * x[m]
    for m in range(n - 1, -1, -1):
        x[m] = x[m] / LU[m, m]
        for r in range(m):
            x[r] = x[r] - LU[r, m] * x[m]
    return x


def plain_cholesky(a):
    n = a.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for m in range(j):
            s = s - L[j, m] * L[j, m]
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = a[i, j]
            for m in range(j):
                s = s - L[i, m] * L[j, m]
            L[i, j] = s / L[j, j]
    return L


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 10, 45])
def test_lu_factors_and_solve_equal_the_textbook_elimination_to_the_bit(n):
    rng = np.random.default_rng(n)
    M = rng.standard_normal((n, n))
    M[rng.random((n, n)) < 0.3] = 0.0  # zero multipliers are skipped by both
    M += np.eye(n)
    b = rng.standard_normal(n)
    ref, ref_piv = plain_lu(M)
    got, piv = M.copy(), np.zeros(n, dtype=np.int64)
    assert ok.lu_factor(got, piv)
    assert np.array_equal(got, ref) and np.array_equal(piv, ref_piv)
    ok.transpose(got)
    x = b.copy()
    ok.lu_solve(got, piv, x)
    assert np.array_equal(x, plain_solve(ref, ref_piv, b))
    assert np.allclose(M @ x, b, rtol=0.0, atol=1e-9 * np.abs(b).max() * np.linalg.cond(M))


def test_lu_factor_refuses_a_singular_matrix():
    M = np.ones((4, 4))
    assert not ok.lu_factor(M, np.zeros(4, dtype=np.int64))


@pytest.mark.parametrize("n", [1, 4, 5, 9, 19, 23])
def test_cholesky_equals_the_entry_by_entry_factor_to_the_bit(n):
    rng = np.random.default_rng(n)
    X = rng.standard_normal((n, n + 2))
    a = X @ X.T
    a[np.triu_indices(n, 1)] = np.nan  # the upper triangle is not read
    out = np.full((n, n), 7.0)
    assert cholesky(a, out)
    assert np.array_equal(out, plain_cholesky(np.tril(a)))


def test_cholesky_refuses_what_is_not_positive_definite():
    a = np.eye(3)
    a[2, 2] = -1e-300
    assert not cholesky(a, np.empty((3, 3)))
    a[2, 2] = np.nan
    assert not cholesky(a, np.empty((3, 3)))


def test_the_factored_operator_solves_the_lyapunov_equation_of_the_closed_loop():
    # refresh builds X ↦ AcᵀX + XAc on X's upper triangle at Ac = A − GS; lyapunov_step then
    # returns X with AcᵀX + XAc = Res for a symmetric Res.
    n = 9
    rng = np.random.default_rng(0)
    A = np.kron(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), np.eye(3))
    g = np.r_[np.zeros(3), np.full(3, 100.0), np.full(3, 0.9)]
    Y = rng.standard_normal((n, n))
    S = Y @ Y.T + n * np.eye(n)
    sym_flat, iu_flat = lyapunov_tables(n)
    size = iu_flat.shape[0]
    lu, piv = np.zeros((size, size)), np.zeros(size, dtype=np.int64)
    assert ok.refresh(S, A, g, sym_flat, lu, piv)
    Res = rng.standard_normal((n, n))
    Res = Res + Res.T
    x = np.empty(n * n)
    norm2 = ok.lyapunov_step(lu, piv, Res, iu_flat, sym_flat, np.empty(size), x)
    X = x.reshape(n, n)
    Ac = A - g[:, None] * S
    assert np.array_equal(X, X.T)
    assert np.isclose(norm2, np.sum(X * X), rtol=1e-14)
    assert np.allclose(Ac.T @ X + X @ Ac, Res, rtol=0.0, atol=1e-11 * np.abs(Res).max())


def test_predictions_are_the_ring_weights_times_the_past_solutions():
    rng = np.random.default_rng(1)
    m, nn = 4, 81
    hist = rng.standard_normal((m, nn))
    weights = rng.standard_normal((m + 1, m, m))
    weights[rng.random(weights.shape) < 0.3] = 0.0
    preds, S = np.zeros((m, nn)), np.zeros((9, 9))
    score = np.array([0.3, 0.1, 0.2, 0.4])
    order = ok.predict(hist, weights, 3, 2, score, preds, S)
    assert order == 1  # the lowest score of the three orders predicted
    for o in range(3):
        expect = np.zeros(nn)
        for a in range(m):  # the sum over a in order, zero weights left out
            if weights[o + 1, 2, a] != 0.0:
                expect = expect + weights[o + 1, 2, a] * hist[a]
        assert np.array_equal(preds[o], expect)
    assert np.array_equal(S.ravel(), preds[1])


def test_the_products_tail_factor_equals_a_whole_new_factor_to_the_bit():
    # A product's later steps move only Λ's rotation rows and its t row's rotation columns
    # (pose_online_kernel._information with tail): refactoring just what depends on them gives
    # the factor a whole Cholesky factorisation gives.
    from compliant.gains.pose_online_kernel import ROT, _cholesky_tail

    rng = np.random.default_rng(2)
    X = rng.standard_normal((19, 25))
    a = X @ X.T
    before = np.zeros((19, 19))
    assert cholesky(a, before)
    moved = a.copy()
    E = 0.1 * rng.standard_normal((19, 19))
    moved[ROT : ROT + 3, :] += E[:3]
    moved[:, ROT : ROT + 3] += E[:3].T
    moved[18, ROT : ROT + 3] += E[3, :3]
    moved[ROT : ROT + 3, 18] += E[3, :3]
    assert np.all(np.linalg.eigvalsh(moved) > 0.0)
    whole = np.zeros((19, 19))
    assert cholesky(moved, whole)
    tail = before.copy()
    assert _cholesky_tail(moved, tail)
    assert np.array_equal(tail, whole)
    assert not np.array_equal(before[ROT:], whole[ROT:])  # something did move
    moved[ROT + 1, ROT + 1] = -1.0
    assert not _cholesky_tail(moved, before.copy())


@pytest.mark.parametrize("n", [1, 2, 3, 9, 18])
def test_the_lower_inverse_equals_the_substitution_entry_by_entry_to_the_bit(n):
    rng = np.random.default_rng(n)
    X = rng.standard_normal((n + 1, n + 4))
    L = plain_cholesky(X @ X.T)  # an (n + 1)-square factor; its leading n × n block inverted
    expect = np.zeros((n, n))
    for i in range(n):  # row i of L⁻¹ from the rows above it, over m in order
        row = np.zeros(n)
        row[i] = 1.0
        for m in range(i):
            for c in range(m + 1):
                row[c] = row[c] - L[i, m] * expect[m, c]
        expect[i] = row / L[i, i]
    out = np.full((n + 1, n + 1), 7.0)
    ok._lower_inverse(L, n, out)
    assert np.array_equal(out[:n, :n], expect)
    assert np.allclose(out[:n, :n] @ L[:n, :n], np.eye(n), atol=1e-12 * np.linalg.cond(L[:n, :n]))
