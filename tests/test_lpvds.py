"""LPV-DS (compliant.models.lpvds): stable with respect to its learned Lyapunov function on any
data, convergent from far away, and able to follow what SEDS cannot."""

import numpy as np
import pytest

from compliant.models.lpvds import (
    LPVDS,
    LPVDSStabilityError,
    check_stability,
    dilate_covariances,
    lyapunov_eigenvalues,
    lyapunov_rate,
)
from compliant.models.seds import SEDS


def random_demos(rng, d=2, n_demos=3, n=120, target=None):
    """Random smooth curves that end at the target: a random start, a random wiggle that
    fades out, and their numerical velocities (nothing makes them follow any DS)."""
    target = rng.normal(size=d) if target is None else np.asarray(target, float)
    s = np.linspace(0.0, 1.0, n)[:, None]
    T = 2.0
    out = []
    for _ in range(n_demos):
        x0 = target + rng.normal(scale=3.0, size=d)
        freq = rng.uniform(0.5, 2.0, size=d)
        amp = rng.normal(scale=1.5, size=d)
        x = target + (1.0 - s) ** 2 * (x0 - target + amp * np.sin(np.pi * freq * s))
        out.append((x, np.gradient(x, T / (n - 1), axis=0)))
    return out


def ellipse_demos(a=0.5, w=2.0, ax=3.0, by=0.5, n=150, phases=(0.0, 0.3, 0.6)):
    """Demonstrations of ẋ = A x with A = −aI + w [[0, −ax/by], [by/ax, 0]]: elliptic spirals
    into 0 whose distance to it grows by a factor ~ax/by every half turn — a retreat SEDS
    (V = |x|²) cannot follow, stable with respect to V = xᵀ diag(1/ax², 1/by²) x."""
    t = np.linspace(0.0, 6.0, n)
    A = -a * np.eye(2) + w * np.array([[0.0, -ax / by], [by / ax, 0.0]])
    demos = []
    for p in phases:
        e = np.exp(-a * t)
        x = np.c_[ax * e * np.cos(w * t + p), by * e * np.sin(w * t + p)]
        demos.append((x, x @ A.T))
    return demos


def stacked(demos):
    X = np.vstack([x for x, _ in demos])
    V = np.vstack([v for _, v in demos])
    return X, V, [len(x) for x, _ in demos]


@pytest.mark.parametrize("seed, d", [(0, 2), (1, 2), (2, 3)])
def test_lyapunov_decreases_everywhere_off_target_on_random_data(seed, d):
    rng = np.random.default_rng(seed)
    X, V, lengths = stacked(random_demos(rng, d=d))
    eps = 0.05
    ds = LPVDS(n_components=3, eps=eps).fit(X, V, lengths)
    # The LMI: every A_kᵀP + P A_k negative definite, with at least the margin asked for.
    assert np.all(lyapunov_eigenvalues(ds.A_, ds.P_) < 0)
    assert np.all(ds.lyapunov_eigenvalues_ < 0)
    assert ds.stability_rate_ >= eps * (1 - 1e-4)
    assert np.linalg.eigvalsh(ds.P_).min() > 0
    # Samples: inside the data and far outside it (30× its spread), dV/dt < 0.
    span = np.ptp(X, axis=0).max()
    Y = ds.target_ + rng.uniform(-30 * span, 30 * span, size=(20000, d))
    Y = np.vstack([Y, X[np.linalg.norm(X - ds.target_, axis=1) > 0]])
    vdot = ds.lyapunov_derivative(Y)
    assert np.all(vdot < 0)
    # ... at least at the guaranteed exponential rate: dV/dt ≤ −2ε V.
    assert np.all(vdot <= -2 * eps * ds.lyapunov(Y) * (1 - 1e-4))


def test_converges_from_random_starts_far_outside_the_data():
    rng = np.random.default_rng(3)
    X, V, lengths = stacked(random_demos(rng, d=2))
    ds = LPVDS(n_components=3, eps=0.2).fit(X, V, lengths)
    span = np.ptp(X, axis=0).max()
    starts = ds.target_ + 20 * span * rng.standard_normal((25, 2))
    # dt below 1/|λ| of the fastest A_k so that explicit Euler is faithful.
    fastest = max(np.abs(np.linalg.eigvals(a)).max() for a in ds.A_)
    dt = 0.2 / fastest
    traj = ds.simulate(starts, dt=dt, n_steps=int(60 / (ds.stability_rate_ * dt)), tol=1e-300)
    start_v = ds.lyapunov(starts)
    end_v = ds.lyapunov(traj[:, -1])
    assert np.all(end_v < 1e-8 * start_v)
    assert np.all(np.isfinite(traj))


def test_follows_a_retreating_demonstration_that_seds_cannot():
    demos = ellipse_demos()
    X, V, lengths = stacked(demos)
    r = np.linalg.norm(X[:150], axis=1)
    assert np.max(np.maximum.accumulate(r[::-1])[::-1] - r) > 1.0  # it does retreat
    lpv = LPVDS(n_components=3).fit(X, V, lengths)
    seds = SEDS(n_components=3, objective="mse", max_iter=60)
    with pytest.warns(UserWarning):  # it stops at max_iter: its best is no better
        seds.fit(X, V, lengths)
    rmse = {
        name: float(np.sqrt(np.mean((m.predict(X) - V) ** 2)))
        for name, m in [("lpv", lpv), ("seds", seds)]
    }
    assert rmse["lpv"] < 0.2 * rmse["seds"]
    # The reproduction from the first demonstration's start follows it (mean distance).
    x = demos[0][0]
    traj = lpv.simulate(x[0], dt=6.0 / 149, n_steps=149, tol=1e-300)[0]
    seds_traj = seds.simulate(x[0], dt=6.0 / 149, n_steps=149, tol=1e-300)[0]
    err = np.linalg.norm(traj - x, axis=1).mean()
    seds_err = np.linalg.norm(seds_traj - x, axis=1).mean()
    assert err < 0.3 * seds_err
    # The learned P approaches the ellipse's metric diag(1/ax², 1/by²) (trace-normalised).
    assert lpv.P_[1, 1] / lpv.P_[0, 0] > 10


def test_unconstrained_least_squares_fails_the_stability_check():
    # The control: the same responsibilities, A_k by plain least squares (no LMI).
    X, V, lengths = stacked(ellipse_demos())
    lpv = LPVDS(n_components=3).fit(X, V, lengths)
    h = lpv.responsibilities(X)
    G = (h[:, :, None] * (X - lpv.target_)[:, None, :]).reshape(len(X), -1)
    W = np.linalg.lstsq(G, V, rcond=None)[0]
    A_ls = np.swapaxes(W.reshape(3, 2, 2), 1, 2)
    with pytest.raises(LPVDSStabilityError, match="not negative definite"):
        check_stability(A_ls, lpv.P_)
    with pytest.raises(LPVDSStabilityError, match="not negative definite"):
        check_stability(A_ls, np.eye(2))
    assert lyapunov_rate(A_ls, lpv.P_) < 0
    # And the fitted model passes the same check.
    assert np.all(check_stability(lpv.A_, lpv.P_) < 0)


def test_check_refuses_a_p_that_is_not_positive_definite():
    A = -np.eye(2)[None]
    with pytest.raises(LPVDSStabilityError, match="positive definite"):
        check_stability(A, np.diag([1.0, -1.0]))
    with pytest.raises(LPVDSStabilityError, match="symmetric"):
        check_stability(A, np.array([[1.0, 0.5], [0.0, 1.0]]))


def test_auto_components_chosen_at_the_bic_minimum_or_its_elbow():
    from compliant.models.seds import bic_elbow

    rng = np.random.default_rng(4)
    X, V, lengths = stacked(random_demos(rng, n=80))
    ds = LPVDS(max_components=6).fit(X, V, lengths)
    assert ds.bic_.shape == (6,)
    assert len(ds.priors_) == int(np.argmin(ds.bic_)) + 1
    elbow = LPVDS(max_components=6, k_rule="elbow").fit(X, V, lengths)
    assert len(elbow.priors_) == bic_elbow(elbow.bic_)[0]


def test_dilation_widens_only_thin_covariances_keeping_axes_and_length():
    rng = np.random.default_rng(5)
    Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    thin = Q @ np.diag([0.01, 0.2, 4.0]) @ Q.T
    round_ = np.diag([1.0, 2.0, 3.0])
    out = dilate_covariances(np.stack([thin, round_]), 0.25)
    np.testing.assert_allclose(out[0], Q @ np.diag([1.0, 1.0, 4.0]) @ Q.T, atol=1e-12)
    np.testing.assert_allclose(out[1], round_, atol=1e-12)  # ratio 1/3 ≥ 0.25: unchanged
    np.testing.assert_allclose(dilate_covariances(thin[None], 0.0)[0], thin, atol=1e-12)


def test_gate_covariances_have_the_stated_variance_ratio():
    rng = np.random.default_rng(6)
    X, V, lengths = stacked(random_demos(rng, n=80))
    plain = LPVDS(n_components=4, min_variance_ratio=0.0).fit(X, V, lengths)
    ds = LPVDS(n_components=4).fit(X, V, lengths)
    w = np.linalg.eigvalsh(ds.covariances_)
    assert np.all(w[:, 0] >= 0.25 * w[:, -1] * (1 - 1e-9))
    w0 = np.linalg.eigvalsh(plain.covariances_)
    assert np.any(w0[:, 0] < 0.25 * w0[:, -1])  # EM alone leaves thin ones: the test can fail
    np.testing.assert_allclose(w[:, -1], w0[:, -1], rtol=1e-9)
    np.testing.assert_allclose(ds.means_, plain.means_, rtol=1e-12)
    assert np.all(ds.lyapunov_eigenvalues_ < 0)
    # Only the gate is dilated: Eq. 16's Σ_x^k (the stiffness map's input) stay EM's.
    np.testing.assert_allclose(ds.position_covariances_, plain.covariances_, rtol=1e-12)
    assert not np.allclose(ds.position_covariances_, ds.covariances_)


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    X, V, lengths = stacked(random_demos(rng))
    ds = LPVDS(n_components=2).fit(X, V, lengths)
    path = tmp_path / "m.npz"
    ds.save(path, info={"source": "test"})
    back = LPVDS.load(path)
    np.testing.assert_array_equal(back.predict(X), ds.predict(X))
    np.testing.assert_array_equal(back.P_, ds.P_)
    np.testing.assert_array_equal(back.b_, ds.b_)
    np.testing.assert_array_equal(back.position_covariance(X), ds.position_covariance(X))
    np.testing.assert_array_equal(back.position_covariances_, ds.position_covariances_)
    assert back.info == {"source": "test"}
    assert back.speed_scale_ == ds.speed_scale_


def test_load_refuses_an_unstable_file(tmp_path):
    from compliant.data.io import load_npz, save_npz

    rng = np.random.default_rng(6)
    X, V, lengths = stacked(random_demos(rng))
    path = tmp_path / "m.npz"
    LPVDS(n_components=2).fit(X, V, lengths).save(path)
    arrays, meta = load_npz(path)
    arrays["A"] = -arrays["A"]  # every A_k now unstable
    bad = tmp_path / "bad.npz"
    save_npz(bad, "LPVDS", 1, arrays, meta)
    with pytest.raises(ValueError, match=r"invalid LPV-DS parameters.*not negative definite"):
        LPVDS.load(bad)


def test_save_refuses_non_finite_parameters(tmp_path):
    rng = np.random.default_rng(7)
    X, V, lengths = stacked(random_demos(rng))
    ds = LPVDS(n_components=2).fit(X, V, lengths)
    ds.A_ = ds.A_.copy()
    ds.A_[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="A hold NaN"):
        ds.save(tmp_path / "m.npz")
    assert not (tmp_path / "m.npz").exists()


@pytest.mark.parametrize(
    "params, data, match",
    [
        ({"n_components": "many"}, None, "n_components: expected an integer ≥ 1 or 'auto'"),
        ({"n_components": 0}, None, "n_components"),
        ({"n_components": 500}, None, "n_components: 500 components need more data"),
        ({"eps": -1.0}, None, "eps"),
        ({"p_min": 1.5}, None, "p_min: expected a value in"),
        ({"min_variance_ratio": 1.5}, None, "min_variance_ratio: expected a value in"),
        ({"min_variance_ratio": -0.1}, None, "min_variance_ratio"),
        ({}, "shape", "dX: expected shape"),
        ({}, "nan", "X"),
        ({}, "huge", "X: holds values up to"),
        ({}, "still", "dX: all velocities are zero"),
        ({"target": [50.0, 50.0]}, None, "target: demonstration 0 ends"),
        ({}, "flipped", "dX: the velocities of demonstration"),
    ],
)
def test_bad_input_is_named(params, data, match):
    rng = np.random.default_rng(8)
    X, V, lengths = stacked(random_demos(rng, n=60))
    if data == "shape":
        V = V[:-1]
    elif data == "nan":
        X = X.copy()
        X[3, 0] = np.nan
    elif data == "huge":
        X = X * 1e160
    elif data == "still":
        V = np.zeros_like(V)
    elif data == "flipped":
        V = -V
    with pytest.raises(ValueError, match=match):
        LPVDS(**{"n_components": 2, **params}).fit(X, V, lengths)


def test_queries_before_fit_are_refused():
    with pytest.raises(ValueError, match="not fitted"):
        LPVDS().predict(np.zeros((1, 2)))
