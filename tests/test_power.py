"""PoWER (Kober & Peters) and the return transforms that make Eq. 29 usable with it."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from compliant.learn import PoWER, nullspace_reward, return_to_go, transform_returns
from compliant.models import DMP

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


# ------------------------------------------------------------------- return transforms
@settings(max_examples=100, deadline=None)
@given(
    Q=arrays(float, st.tuples(st.integers(1, 12), st.integers(1, 5)), elements=finite),
    method=st.sampled_from(["exp", "shift"]),
)
def test_transform_preserves_the_order_and_gives_non_negative_weights(Q, method):
    W = transform_returns(Q, method)
    assert W.shape == Q.shape and np.all(np.isfinite(W)) and np.all(W >= 0)
    for col in range(Q.shape[1]):
        q, w = Q[:, col], W[:, col]
        i, j = np.triu_indices(len(q), 1)
        # Weak order kept everywhere; strict order kept whenever the returns differ enough
        # for the weights to be distinguishable in floating point.
        assert np.all((w[i] - w[j]) * (q[i] - q[j]) >= 0)
        assert np.all(w[q == q.max()] == w.max())
        if method == "shift":
            assert w.min() == 0.0
        else:
            assert w.max() == 1.0 and w.min() >= np.exp(-10.0) * (1 - 1e-12)


def test_exp_transform_is_invariant_to_shifting_and_to_scaling_rewards_with_the_floor():
    Q = np.array([-3.0, -1.0, 0.5, 2.0])
    np.testing.assert_allclose(transform_returns(Q), transform_returns(Q - 100.0), rtol=1e-12)
    np.testing.assert_allclose(
        transform_returns(Q), transform_returns(7.0 * Q, min_spread=7e-3), rtol=1e-12
    )
    np.testing.assert_allclose(transform_returns([4.0, 4.0, 4.0]), 1.0)
    # Worst and best of a spread of 5 with β = 2: e^{−2·5/(5 + s₀)} and 1.
    np.testing.assert_allclose(
        transform_returns(Q, beta=2.0)[[0, -1]], [np.exp(-10.0 / 5.001), 1.0], rtol=1e-12
    )


def min_max_exp(Q, beta=10.0):
    """PI²'s plain min–max normalisation (the transform of commit 6025b87): jumps at ties."""
    Q = np.asarray(Q, dtype=float)
    span = Q.max(axis=0) - Q.min(axis=0)
    return np.exp(beta * (Q - Q.max(axis=0)) / np.where(span > 0, span, 1.0))


def near_tie_gaps(transform) -> np.ndarray:
    """max |w([0, ε]) − w([0, 0])| for ε = 1e-3 … 1e-15: a continuous transform tends to 0."""
    tie = transform([0.0, 0.0])
    return np.array(
        [np.abs(transform([0.0, eps]) - tie).max() for eps in 10.0 ** -np.arange(3, 16)]
    )


def test_exp_weights_of_near_ties_tend_to_the_weights_of_ties():
    gaps = near_tie_gaps(transform_returns)
    assert np.all(np.diff(gaps) <= 0) and gaps[-1] <= 1e-10
    # The check fails for the transform that jumps: [4.5e-5, 1] however small ε is.
    assert near_tie_gaps(min_max_exp).min() > 0.99


def lipschitz_violation(transform, Q, delta, beta, min_spread) -> float:
    """|w(Q + δ) − w(Q)| − 4β‖δ‖_∞/s₀ (positive where the documented bound is broken)."""
    change = np.abs(transform(Q + delta) - transform(Q)).max()
    return change - 4.0 * beta * np.abs(delta).max() / min_spread


@settings(max_examples=100, deadline=None)
@given(
    Q=arrays(
        float,
        st.tuples(st.integers(1, 8), st.integers(1, 3)),
        elements=st.sampled_from([-2.0, -0.5, 0.0, 1e-9, 0.3, 4.0]),
    ),
    delta=st.floats(-1e-3, 1e-3),
    beta=st.floats(0.5, 20.0),
    min_spread=st.floats(1e-4, 10.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_exp_transform_is_lipschitz_in_the_returns_also_at_ties(Q, delta, beta, min_spread, seed):
    # The values repeat, so many columns hold ties; δ perturbs one entry or all of them.
    rng = np.random.default_rng(seed)
    perturbation = delta * rng.uniform(-1.0, 1.0, Q.shape)

    def transform(X):
        return transform_returns(X, beta=beta, min_spread=min_spread)

    assert lipschitz_violation(transform, Q, perturbation, beta, min_spread) <= 1e-12


def test_the_lipschitz_check_fails_for_the_transform_that_jumps():
    violation = lipschitz_violation(min_max_exp, np.zeros(2), np.array([0.0, 1e-12]), 10.0, 1e-3)
    assert violation > 0.9


def test_power_update_is_continuous_at_tied_returns():
    # Two rollouts whose returns tie or differ by 1e-12: the updates agree. With the jumping
    # transform the tie gave the mean [0.5, 0.5] and the near-tie about [0, 1].
    def mean_after(second_return):
        opt = PoWER(np.zeros(2), 1.0, n_best=2, random_state=0)
        opt.tell([1.0, 0.0], 1.0)
        opt.tell([0.0, 1.0], second_return)
        return opt.mean_

    np.testing.assert_allclose(mean_after(1.0), [0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(mean_after(1.0 + 1e-12), mean_after(1.0), atol=1e-8)


def test_no_transform_refuses_negative_returns_instead_of_clamping():
    with pytest.raises(ValueError, match=r"non-negative returns, got -0.5 \(rollout 1\)"):
        transform_returns([1.0, -0.5, 2.0], "none")
    np.testing.assert_array_equal(transform_returns([1.0, 0.0, 2.0], "none"), [1.0, 0.0, 2.0])


def test_unsafe_branch_of_eq_29_needs_a_transform():
    r = nullspace_reward([0.01, 0.02], [0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [300.0] * 3, d_s=0.1)
    assert np.all(r < 0)
    opt = PoWER(np.zeros(3), 1.0, return_transform="none", random_state=0)
    theta = opt.ask()
    with pytest.raises(ValueError, match="return_transform='exp' or 'shift'"):
        opt.tell(theta, r)
    assert opt.n_rollouts_ == 0 and np.all(opt.mean_ == 0)  # a refused rollout changes nothing
    opt = PoWER(np.zeros(3), 1.0, random_state=0)  # default "exp"
    opt.tell(theta, r)
    np.testing.assert_allclose(opt.mean_, theta)  # one rollout: the mean moves onto it


# ------------------------------------------------------------------------ the updates
def test_simplified_update_is_the_return_weighted_exploration_of_the_best_rollouts():
    """θ' = θ + Σ q ε / Σ q over the n_best best rollouts, ε from the current mean."""
    rng = np.random.default_rng(0)
    opt = PoWER(np.zeros(4), 0.5, n_best=3, return_transform="none", random_state=1)
    thetas, returns = [], []
    for _ in range(6):
        theta = rng.normal(size=4)
        R = float(rng.uniform(0.1, 2.0))
        mean = opt.mean_
        opt.tell(theta, R)
        thetas.append(theta)
        returns.append(R)
        best = np.argsort(returns)[::-1][:3]
        q = np.array(returns)[best]
        eps = np.array(thetas)[best] - mean
        np.testing.assert_allclose(opt.mean_, mean + q @ eps / q.sum(), atol=1e-12)
    np.testing.assert_allclose(opt.returns_, returns)
    assert opt.best_return_ == max(returns)
    np.testing.assert_array_equal(opt.best_theta_, thetas[int(np.argmax(returns))])


def test_per_step_rewards_weight_by_the_mean_return_to_go():
    opt = PoWER(np.zeros(2), 1.0, n_best=5, return_transform="none", random_state=0)
    r1, r2 = np.array([1.0, 0.0, 2.0]), np.array([0.0, 0.0, 0.3])
    opt.tell([1.0, 0.0], r1)
    opt.tell([0.0, 1.0], r2)
    np.testing.assert_allclose(return_to_go(r1), [3.0, 2.0, 2.0])
    q = np.array([7.0 / 3.0, 0.3])
    # After the first tell the mean sits on [1, 0]; the second update is measured from there.
    eps = np.array([[0.0, 0.0], [-1.0, 1.0]])
    np.testing.assert_allclose(opt.mean_, [1.0, 0.0] + q @ eps / q.sum())


def dense_power_step(mean, cov, thetas, Qs, feats):
    """(Σ W Q)⁻¹ Σ W Q ε written out with explicit W_t = φφᵀ/(φᵀΣφ) matrices."""
    A = 0
    b = 0
    for theta, Q, Phi in zip(thetas, Qs, feats, strict=True):
        for t, phi in enumerate(Phi):
            W = np.outer(phi, phi) / (phi @ cov @ phi)
            eps = (theta[t] if theta.ndim == 2 else theta) - mean
            A = A + W * Q[t]
            b = b + W @ eps * Q[t]
    return mean + np.linalg.solve(A, b)


def test_feature_update_matches_the_explicit_w_t_formula():
    rng = np.random.default_rng(3)
    n, T = 5, 12
    M = rng.normal(size=(n, n))
    cov = M @ M.T / n + 0.3 * np.eye(n)
    opt = PoWER(np.zeros(n), cov, n_best=4, return_transform="none", random_state=0)
    told = []
    for k in range(6):
        per_step = k % 2 == 1  # mix constant and per-step exploration
        theta = rng.normal(size=(T, n) if per_step else n)
        r = rng.uniform(0.0, 1.0, T)
        phi = np.abs(rng.normal(size=(T, n)))
        mean = opt.mean_
        opt.tell(theta, r, features=phi)
        told.append((float(return_to_go(r)[0]), theta, return_to_go(r), phi))
        best = sorted(told, key=lambda e: -e[0])[:4]
        expected = dense_power_step(mean, cov, *zip(*[e[1:] for e in best], strict=True))
        np.testing.assert_allclose(opt.mean_, expected, rtol=1e-8, atol=1e-10)


def test_block_features_give_a_block_diagonal_w_t():
    """Features (T, B) for θ (m, B): each DMP dimension updated with its own part of Σ."""
    rng = np.random.default_rng(4)
    m, B, T = 3, 4, 10
    std = rng.uniform(0.5, 2.0, m * B)
    opt = PoWER(np.zeros((m, B)), std, n_best=5, return_transform="none", random_state=0)
    thetas, Qs = [], []
    phi = np.abs(rng.normal(size=(T, B)))
    for _ in range(3):
        theta = rng.normal(size=(m, B))
        r = rng.uniform(0.0, 1.0, T)
        opt.tell(theta, r, features=phi)
        thetas.append(theta)
        Qs.append(return_to_go(r))
    assert opt.mean_.shape == (m, B)
    # Replay the block updates with the dense formula per block.
    mean = np.zeros((m, B))
    for k in range(3):
        order = np.argsort([-q[0] for q in Qs[: k + 1]], kind="stable")
        for d in range(m):
            cov_d = np.diag(std[d * B : (d + 1) * B] ** 2)
            th = [thetas[j][d] for j in order]
            mean_d = dense_power_step(
                mean[d], cov_d, th, [Qs[j] for j in order], [phi] * len(order)
            )
            mean[d] = mean_d
    np.testing.assert_allclose(opt.mean_, mean, rtol=1e-8, atol=1e-10)


def test_scalar_return_with_features_counts_as_a_reward_at_the_last_step():
    rng = np.random.default_rng(5)
    phi = np.abs(rng.normal(size=(6, 3)))
    a = PoWER(np.zeros(3), 1.0, return_transform="none", random_state=0)
    b = PoWER(np.zeros(3), 1.0, return_transform="none", random_state=0)
    for R in (0.5, 2.0, 1.0):
        theta = a.ask()
        b.ask()
        a.tell(theta, R, features=phi)
        b.tell(theta, np.r_[np.zeros(5), R], features=phi)
    np.testing.assert_allclose(a.mean_, b.mean_)


def test_variance_adaptation_is_the_weighted_covariance_and_keeps_a_floor():
    opt = PoWER(
        np.zeros(2),
        [1.0, 1.0],
        n_best=3,
        return_transform="none",
        adapt_sigma=True,
        reg=0.01,
        random_state=0,
    )
    opt.tell([1.0, 0.0], 1.0)
    opt.tell([0.0, 2.0], 3.0)
    q = np.array([3.0, 1.0])
    th = np.array([[0.0, 2.0], [1.0, 0.0]])
    mean = q @ th / q.sum()
    np.testing.assert_allclose(opt.mean_, mean)
    np.testing.assert_allclose(opt.covariance_, np.diag(q @ (th - mean) ** 2 / q.sum() + 0.01))
    for _ in range(30):
        opt.tell(opt.mean_, 5.0)  # no exploration: only the floor remains
    assert np.all(np.diag(opt.covariance_) >= 0.01)
    full = PoWER(np.zeros(2), np.eye(2), adapt_sigma=True, return_transform="none")
    full.tell([1.0, 1.0], 1.0)
    full.tell([-1.0, 1.0], 1.0)
    assert full.covariance_[0, 1] == 0.0 and full.covariance_[0, 0] > 0  # full, symmetric
    full.tell([1.0, 2.0], 1.0)
    assert abs(full.covariance_[0, 1]) > 0


def test_same_random_state_gives_the_same_run():
    def run(seed):
        opt = PoWER(np.ones(4), 0.3, random_state=seed)
        for _ in range(20):
            theta = opt.ask()
            opt.tell(theta, -np.sum((theta - 2.0) ** 2))
        return opt.mean_

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))
    rng = np.random.default_rng(0)
    PoWER(np.ones(4), 0.3, random_state=rng).ask()  # a Generator is accepted too


def test_ask_samples_the_exploration_distribution():
    cov = np.array([[2.0, 0.6], [0.6, 0.5]])
    opt = PoWER([1.0, -1.0], cov, random_state=0)
    samples = np.array([opt.ask() for _ in range(20000)])
    np.testing.assert_allclose(samples.mean(axis=0), [1.0, -1.0], atol=0.05)
    np.testing.assert_allclose(np.cov(samples.T), cov, atol=0.06)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: PoWER(np.zeros(3), [1.0, 1.0]), r"sigma: expected a std"),
        (lambda: PoWER(np.zeros(2), [[1.0, 2.0], [0.0, 1.0]]), "not symmetric"),
        (lambda: PoWER(np.zeros(2), [[1.0, 2.0], [2.0, 1.0]]), "positive semi-definite"),
        (lambda: PoWER(np.zeros(2), -1.0), "non-negative standard deviations"),
        (lambda: PoWER(np.zeros(2), 1.0, n_best=0), "n_best"),
        (lambda: PoWER(np.zeros(2), 1.0, return_transform="clip"), "return_transform"),
        (lambda: PoWER(np.zeros(2), 1.0, min_spread=0.0), "min_spread"),
        (lambda: transform_returns([1.0, 2.0], min_spread=-1.0), "min_spread"),
        (lambda: PoWER(np.zeros(2), 1.0).tell(np.zeros(3), 1.0), r"theta: expected shape \(2,\)"),
        (lambda: PoWER(np.zeros(2), 1.0).tell(np.zeros((4, 2)), np.ones(4)), "need features"),
        (
            lambda: PoWER(np.zeros(4), 1.0).tell(np.zeros(4), np.ones(3), np.ones((3, 3))),
            r"B dividing 4",
        ),
        (
            lambda: PoWER(np.zeros(2), 1.0).tell(np.zeros(2), np.ones(3), np.ones((4, 2))),
            "3 steps but features have T = 4",
        ),
        (lambda: PoWER(np.zeros(2), 1.0).tell(np.zeros(2), [1.0, np.nan]), "rewards"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_features_must_be_given_for_all_rollouts_or_none():
    opt = PoWER(np.zeros(2), 1.0)
    opt.tell(np.zeros(2), 1.0)
    with pytest.raises(ValueError, match="earlier rollouts gave none"):
        opt.tell(np.zeros(2), np.ones(3), features=np.ones((3, 2)))


# ------------------------------------------------------------------ the via-point task
def via_point_task():
    """1-D DMP of a minimum-jerk reach 0 → 1 in 1 s; pass through 0.7 at t = 0.5 s cheaply.

    r_t = exp(−(y(0.5) − 0.7)²/(2·0.05²)) at t = 0.5 s, minus 1e-4 ÿ_t² dt at every step:
    the effort term makes every rollout's return partly negative, so PoWER needs the transform.
    """
    t = np.linspace(0.0, 1.0, 101)
    reach = 10 * t**3 - 15 * t**4 + 6 * t**5
    dmp = DMP(n_dims=1, n_basis=10).imitate(t, reach)
    dt, kv = 0.01, 50

    def rewards(theta):
        _, Y, _, ddY = dmp.rollout(dt=dt, weights=theta)
        r = -1e-4 * ddY[:, 0] ** 2 * dt
        r[kv] += np.exp(-((Y[kv, 0] - 0.7) ** 2) / (2 * 0.05**2))
        return r

    return dmp, rewards, dmp.features(np.arange(101) * dt)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("use_features", [False, True])
def test_power_reaches_95_percent_of_its_final_return_within_200_rollouts(seed, use_features):
    dmp, rewards, phi = via_point_task()
    opt = PoWER(dmp.weights_, sigma=50.0, n_best=10, random_state=seed)
    curve = [rewards(opt.mean_).sum()]
    for _ in range(300):
        theta = opt.ask()
        r = rewards(theta)
        if use_features:
            opt.tell(theta, r, features=phi)
        else:
            opt.tell(theta, r.sum())
        curve.append(rewards(opt.mean_).sum())
    curve = np.array(curve)
    start, final = curve[0], curve[-1]
    assert start < 0.01 and final > 0.95  # the task is learned (the maximum is below 1)
    # 95 % of the way from the initial to the final return of the (noise-free) mean policy.
    reached = int(np.argmax(curve >= start + 0.95 * (final - start)))
    assert reached <= 200, reached
