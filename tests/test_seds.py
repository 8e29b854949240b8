import warnings

import numpy as np
import pytest
from scipy.optimize import check_grad

from compliant.models import SEDS
from compliant.models.seds import (
    SEDSConvergenceWarning,
    _Problem,
    bic_elbow,
    select_components,
)


def linear_demos(A, target, starts, n_steps=300, dt=0.02):
    """Exact trajectories of ẋ = A (x − x*) from each start, stacked."""
    from scipy.linalg import expm

    step = expm(A * dt)
    X, dX, lengths = [], [], []
    for x0 in starts:
        u = [np.asarray(x0, float) - target]
        for _ in range(n_steps - 1):
            u.append(step @ u[-1])
        u = np.array(u)
        X.append(u + target)
        dX.append(u @ A.T)
        lengths.append(n_steps)
    return np.vstack(X), np.vstack(dX), lengths


def curved_demos(rng, n_demos=4, n_steps=120):
    """Curved planar reaching motions ending at (1, 2) with zero velocity."""
    t = np.linspace(0.0, 1.0, n_steps)
    s = t**3 * (10 - 15 * t + 6 * t**2)
    X, dX = [], []
    for _ in range(n_demos):
        start = np.array([-3.0, 1.0]) + rng.normal(0, 0.2, 2)
        bend = 1.0 + rng.normal(0, 0.1)
        x = start + np.outer(s, np.array([1.0, 2.0]) - start)
        x[:, 1] += bend * np.sin(np.pi * s)
        X.append(x)
        dX.append(np.gradient(x, t, axis=0))
        dX[-1][-1] = 0.0
    return np.vstack(X), np.vstack(dX), [n_steps] * n_demos


def fit(X, dX, lengths, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SEDSConvergenceWarning)
        return SEDS(**kwargs).fit(X, dX, lengths)


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
@pytest.mark.parametrize("d", [1, 2, 3])
def test_analytic_gradient_matches_finite_differences(rng, objective, d):
    problem = _Problem(
        rng.normal(size=(150, d)), rng.normal(size=(150, d)), 3, 0.05, 1e-2, 1e-2, objective
    )
    theta = 0.3 * rng.normal(size=problem.size)
    err = check_grad(problem.value, lambda t: problem.value_and_grad(t)[1], theta, epsilon=1e-7)
    scale = np.linalg.norm(problem.value_and_grad(theta)[1])
    assert err <= 1e-5 * max(scale, 1.0), (err, scale)


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
@pytest.mark.parametrize("k", [1, 3, 5])
def test_every_fitted_model_has_negative_definite_symmetric_parts(rng, objective, k):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=k, objective=objective, max_iter=150)
    top = np.linalg.eigvalsh(ds.A_ + np.swapaxes(ds.A_, 1, 2)).max()
    assert top < 0
    assert top <= -2 * ds.eps * (1 - 1e-9)
    np.testing.assert_allclose(ds.b_, -np.einsum("kij,j->ki", ds.A_, ds.target_))


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
def test_trajectories_from_a_grid_around_the_data_converge_to_the_target(rng, objective):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=4, objective=objective, max_iter=200)
    lo, hi = X.min(axis=0) - 2.0, X.max(axis=0) + 2.0
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 7), np.linspace(lo[1], hi[1], 7))
    starts = np.column_stack([gx.ravel(), gy.ravel()])
    # Continuous-time convergence checked with steps small against the fastest rate.
    traj = ds.simulate(starts, dt=0.01, n_steps=20000, tol=1e-6)
    dist = np.linalg.norm(traj[:, -1] - ds.target_, axis=1)
    assert dist.max() < 1e-3 * np.linalg.norm(hi - lo), dist.max()
    # V = |x − x*|² is a Lyapunov function: dV/dt = 2 (x − x*)ᵀ f(x) ≤ −2ε V.
    u = starts - ds.target_
    dv = np.einsum("nd,nd->n", u, ds.predict(starts))
    assert np.all(dv <= -ds.eps * np.einsum("nd,nd->n", u, u))


@pytest.mark.parametrize("objective", ["likelihood", "mse"])
def test_fit_recovers_a_known_linear_stable_system(objective):
    A = np.array([[-1.0, 2.0], [-1.5, -0.8]])  # A + Aᵀ ≺ 0, spiralling
    target = np.array([0.5, -1.0])
    starts = [[3.0, 2.0], [-2.0, 3.0], [2.5, -3.0]]
    X, dX, lengths = linear_demos(A, target, starts)
    ds = fit(X, dX, lengths, n_components=1, objective=objective, max_iter=500, target=target)
    np.testing.assert_allclose(ds.A_[0], A, atol=1e-3)
    np.testing.assert_allclose(ds.predict(X), dX, atol=1e-3 * np.abs(dX).max())
    ds2 = fit(X, dX, lengths, n_components=2, objective=objective, max_iter=500, target=target)
    np.testing.assert_allclose(ds2.A_ - A, 0.0, atol=0.1)
    np.testing.assert_allclose(ds2.predict(X), dX, atol=2e-2 * np.abs(dX).max())


def test_target_defaults_to_the_mean_end_point(rng):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=2, max_iter=20)
    ends = np.cumsum(lengths) - 1
    np.testing.assert_allclose(ds.target_, X[ends].mean(axis=0))


def test_gmr_of_the_joint_gmm_is_the_dynamical_system(rng):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=3, max_iter=100)
    mean = ds.regress().predict(X, return_cov=False)
    np.testing.assert_allclose(mean, ds.predict(X), atol=1e-8 * np.abs(dX).max())
    h = ds.responsibilities(X)
    np.testing.assert_allclose(h, ds.gmm().regress([0, 1], [2, 3]).responsibilities(X))
    assert ds.priors_.shape == (3,) and ds.means_.shape == (3, 4)
    assert ds.covariances_.shape == (3, 4, 4)
    np.linalg.cholesky(ds.covariances_)


def test_position_covariance_weights_component_covariances_by_squared_responsibility(rng):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=3, max_iter=100)
    Q = X[::37]
    h = ds.responsibilities(Q)
    expected = np.einsum("nk,kij->nij", h**2, ds.position_covariances_)
    np.testing.assert_allclose(ds.position_covariance(Q), expected)
    np.testing.assert_allclose(ds.position_covariances_, ds.covariances_[:, :2, :2])


def test_mse_objective_reestimates_position_covariances_from_the_data(rng):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=3, objective="mse", max_iter=200)
    np.linalg.cholesky(ds.position_covariances_)
    h = ds.responsibilities(X)
    mu = ds.means_[:, :2]
    D = X[None] - mu[:, None]
    expected = np.einsum("nk,kni,knj->kij", h, D, D) / h.sum(axis=0)[:, None, None]
    expected += ds.reg * np.eye(2)
    np.testing.assert_allclose(ds.position_covariances_, expected, rtol=1e-6, atol=1e-9)
    np.linalg.cholesky(ds.conditional_velocity_covariances_)


def test_save_and_load_give_the_same_system(rng, tmp_path):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=2, max_iter=50)
    path = tmp_path / "seds.npz"
    ds.save(path, info={"units": "m"})
    back = SEDS.load(path)
    np.testing.assert_allclose(back.predict(X), ds.predict(X), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back.position_covariance(X), ds.position_covariance(X))
    np.testing.assert_allclose(back.A_, ds.A_)
    assert back.info == {"units": "m"}
    # An unstable A in the file is refused.
    data = dict(np.load(path, allow_pickle=False))
    data["A"] = -data["A"]
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(ValueError, match="negative definite"):
        SEDS.load(tmp_path / "bad.npz")


def test_simulate_stops_early_and_reports_lengths(rng):
    X, dX, lengths = curved_demos(rng)
    ds = fit(X, dX, lengths, n_components=2, max_iter=100)
    starts = X[[0, lengths[0]]]
    traj, n = ds.simulate(starts, dt=0.01, n_steps=5000, tol=1e-2, patience=4, return_lengths=True)
    assert traj.shape[0] == 2 and traj.shape[2] == 2
    assert traj.shape[1] < 5001 and traj.shape[1] == n.max()
    np.testing.assert_allclose(traj[:, 0], starts)
    speed = np.linalg.norm(ds.predict(traj[np.arange(2), n - 1]), axis=1)
    assert np.all(speed < 1e-2)
    assert ds.simulate(starts[0], n_steps=3).shape == (1, 4, 2)


def test_select_components_prefers_more_components_for_curved_data(rng):
    X, dX, lengths = curved_demos(rng)
    k, bic = select_components(X, dX, lengths, max_components=6)
    assert bic.shape == (6,) and 1 <= k <= 6 and bic[k - 1] == bic.min()
    assert k > 1
    k2, bic2 = select_components(X, dX, lengths, max_components=2, method="seds", max_iter=30)
    assert bic2.shape == (2,) and k2 in (1, 2)


def test_select_components_elbow_rule_reads_the_elbow_of_the_same_bic_curve(rng):
    X, dX, lengths = curved_demos(rng)
    k_min, bic_min = select_components(X, dX, lengths, max_components=6, rule="minimum")
    k_elbow, bic_elbow_curve = select_components(X, dX, lengths, max_components=6, rule="elbow")
    np.testing.assert_array_equal(bic_min, bic_elbow_curve)
    assert k_min == int(np.argmin(bic_min)) + 1
    assert k_elbow == bic_elbow(bic_min)[0]
    with pytest.raises(ValueError, match="rule: expected one of"):
        select_components(X, dX, lengths, max_components=3, rule="knee")


def two_slope_curve(kink, n=15, steep=40.0, shallow=3.0):
    """BIC falling by ``steep`` per component up to ``kink``, by ``shallow`` after it."""
    k = np.arange(1, n + 1, dtype=float)
    return 1e4 - steep * np.minimum(k, kink) - shallow * np.maximum(k - kink, 0.0)


@pytest.mark.parametrize("kink", [3, 5, 9])
def test_bic_elbow_of_a_two_slope_curve_is_one_past_the_kink(kink):
    # Farthest from the chord is the kink; the backward second difference c_k − 2c_{k−1} +
    # c_{k−2} is steep − shallow at k = kink + 1 and 0 elsewhere past k = 2, so K = kink + 1.
    c = two_slope_curve(kink)
    assert bic_elbow(c) == (kink + 1, kink, kink + 1)
    # Neither the units nor the offset of the BIC change the choice.
    assert bic_elbow(250.0 * c - 3e6) == (kink + 1, kink, kink + 1)


@pytest.mark.parametrize("tau", [1.5, 2.5, 4.0])
def test_bic_elbow_of_an_exponential_decay_is_where_the_slope_matches_the_chord(tau):
    n = 15
    k = np.arange(1, n + 1, dtype=float)
    c = 5e3 * np.exp(-k / tau)
    # The distance from the chord peaks where c'(k) equals the chord's slope m:
    # −e^{−k/τ}/τ · 5e3 = m, i.e. k° = −τ ln(−m τ / 5e3).
    m = (c[-1] - c[0]) / (n - 1)
    k_star = -tau * np.log(-m * tau / 5e3)
    k_chosen, k_line, k_peak = bic_elbow(c)
    assert k_line in (int(np.floor(k_star)), int(np.ceil(k_star)))
    # Δ²c_k = c_k (1 − e^{1/τ})² falls with k from k = 3 on, and Δ²c_2 = c_2 − c_1 < 0.
    assert k_peak == 3
    assert k_chosen == max(k_line, k_peak)


def test_bic_elbow_without_a_second_difference_peak_takes_the_line_candidate():
    assert bic_elbow([7.0]) == (1, 1, 1)
    assert bic_elbow([7.0, 5.0]) == (1, 1, 1)
    straight = 100.0 - 7.0 * np.arange(10)  # Δ² = 0 past k = 2: no peak, no distance
    assert bic_elbow(straight) == (1, 1, 1)
    with pytest.raises(ValueError, match="bic: holds NaN"):
        bic_elbow([3.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="bic: expected the BIC of at least one"):
        bic_elbow([])


def test_bad_input_raises_clear_value_errors(rng):
    X, dX, lengths = curved_demos(rng)
    with pytest.raises(ValueError, match=r"dX: expected shape \(480, 2\)"):
        SEDS(2).fit(X, dX[:, :1], lengths)
    with pytest.raises(ValueError, match="all velocities are zero"):
        SEDS(2).fit(X, np.zeros_like(dX), lengths)
    with pytest.raises(ValueError, match="do not converge"):
        SEDS(2, target=[10.0, 10.0]).fit(X, dX, lengths)
    with pytest.raises(ValueError, match="do not converge"):  # ends disagree, no target
        SEDS(2).fit(np.vstack([X[:120], X[120:240] + 5.0]), dX[:240], [120, 120])
    with pytest.raises(ValueError, match="n_components: 200 components need more data"):
        SEDS(200).fit(X, dX, lengths)
    with pytest.raises(ValueError, match="objective"):
        SEDS(2, objective="nope").fit(X, dX, lengths)
    with pytest.raises(ValueError, match="not fitted"):
        SEDS(2).predict(X)
    ds = fit(X, dX, lengths, n_components=2, max_iter=20)
    with pytest.raises(ValueError, match="X: expected shape"):
        ds.predict(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="x0"):
        ds.simulate(np.zeros((2, 3)))
