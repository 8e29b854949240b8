import numpy as np
import pytest
from conftest import random_spd, rotation_z
from scipy.stats import multivariate_normal

from compliant import GMM, TPGMM


def blkdiag_pose(R: np.ndarray, n_vector_blocks: int) -> np.ndarray:
    """blkdiag(1, R, R, ...) for a layout [t, x, (more vector blocks)]."""
    d = R.shape[0]
    A = np.eye(1 + d * n_vector_blocks)
    for i in range(n_vector_blocks):
        A[1 + i * d : 1 + (i + 1) * d, 1 + i * d : 1 + (i + 1) * d] = R
    return A


def known_two_frame_model(rng, n_per=3000):
    """Data whose local statistics in both frames are known in closed form.

    Layout [t, x, y]. Frame j has a fixed matrix A_j = blkdiag(1, R_j) and an origin
    b_j = [0, p_j] drawn per sample from N(m_j, C_j). Component k is generated in its owner
    frame o: z ~ N(μ_ok, Σ_ok), x = A_o z + b_o. Seen from frame j the same samples are
    Gaussian with mean A_j⁻¹(A_o μ_ok + m_o − m_j) and covariance
    A_j⁻¹(A_o Σ_ok A_oᵀ + C_o + C_j)A_j⁻ᵀ (the two origins are independent).
    """
    A = np.stack(
        [blkdiag_pose(rotation_z(0.4)[:2, :2], 1), blkdiag_pose(rotation_z(-1.1)[:2, :2], 1)]
    )
    m = np.array([[0.0, 1.0, 2.0], [0.0, -3.0, 0.5]])
    C = np.zeros((2, 3, 3))
    C[0, 1:, 1:] = [[0.30, 0.05], [0.05, 0.20]]
    C[1, 1:, 1:] = [[0.25, -0.04], [-0.04, 0.35]]
    owners = [0, 1, 0]
    t_means = [0.2, 0.5, 0.8]
    local_mu = [np.array([t, *rng.normal(size=2)]) for t in t_means]
    local_cov = []
    for _ in owners:
        S = random_spd(rng, 3, scale=0.02)
        S[0, :] *= 0.1  # narrow in time so that components do not overlap
        S[:, 0] *= 0.1
        local_cov.append(S)
    X, bb = [], []
    for k, o in enumerate(owners):
        z = rng.multivariate_normal(local_mu[k], local_cov[k], size=n_per)
        origins = np.stack(
            [
                rng.multivariate_normal(m[j], C[j] + 1e-300 * np.eye(3), size=n_per)
                for j in range(2)
            ],
            axis=1,
        )
        origins[:, :, 0] = 0.0
        X.append(z @ A[o].T + origins[:, o])
        bb.append(origins)
    X = np.concatenate(X)
    b = np.concatenate(bb)
    A_per = np.broadcast_to(A, (len(X), 2, 3, 3))
    true_mu = np.zeros((2, 3, 3))
    true_cov = np.zeros((2, 3, 3, 3))
    for k, o in enumerate(owners):
        for j in range(2):
            Ainv = np.linalg.inv(A[j])
            true_mu[j, k] = Ainv @ (A[o] @ local_mu[k] + m[o] - m[j])
            extra = C[o] + C[j] if j != o else 0.0
            true_cov[j, k] = Ainv @ (A[o] @ local_cov[k] @ A[o].T + extra) @ Ainv.T
    order = np.argsort(X[:, 0], kind="stable")
    return X[order], A_per[order], b[order], true_mu, true_cov


@pytest.mark.parametrize("init", ["kbins", "kmeans"])
def test_tpgmm_recovers_per_frame_parameters_of_known_two_frame_model(rng, init):
    X, A, b, true_mu, true_cov = known_two_frame_model(rng)
    tp = TPGMM(n_components=3, init=init, random_state=0).fit(X, A, b)
    order = np.argsort(tp.means_[0, :, 0])
    np.testing.assert_allclose(tp.priors_[order], 1 / 3, atol=0.01)
    for j in range(2):
        sd = np.sqrt(np.diagonal(true_cov[j], axis1=1, axis2=2))
        # Means within 5 standard errors (n = 3000 per component).
        assert np.all(np.abs(tp.means_[j, order] - true_mu[j]) < 5 * sd / np.sqrt(3000))
        np.testing.assert_allclose(
            tp.covariances_[j, order], true_cov[j], atol=0.1 * np.abs(true_cov[j]).max()
        )


def test_product_equals_brute_force_product_of_transformed_gaussians(rng):
    X, A, b, _, _ = known_two_frame_model(rng, n_per=200)
    tp = TPGMM(n_components=3, random_state=0).fit(X, A, b)
    A_new = np.stack([blkdiag_pose(rotation_z(0.3)[:2, :2], 1), np.diag([1.0, 2.0, 0.5])])
    b_new = np.array([[0.0, 1.0, -1.0], [0.0, 0.3, 0.7]])
    gmm = tp.product(A_new, b_new)
    for k in range(3):
        precisions, info = [], []
        for j in range(2):
            mu = A_new[j] @ tp.means_[j, k] + b_new[j]
            cov = A_new[j] @ tp.covariances_[j, k] @ A_new[j].T
            P = np.linalg.inv(cov)
            precisions.append(P)
            info.append(P @ mu)
        cov_ref = np.linalg.inv(sum(precisions))
        np.testing.assert_allclose(gmm.covariances_[k], cov_ref, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(gmm.means_[k], cov_ref @ sum(info), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(gmm.priors_, tp.priors_)


def test_gmr_in_each_frame_is_the_product_of_each_frames_gmr_seen_through_it(rng):
    """TPGMM.regress_in_frames by brute force: each frame's local mixture regressed on t,
    moved by its A, b, and the Gaussians multiplied at every t."""
    X, A, b, _, _ = known_two_frame_model(rng, n_per=200)
    tp = TPGMM(n_components=3, random_state=0).fit(X, A, b)
    A_new = np.stack([blkdiag_pose(rotation_z(0.3)[:2, :2], 1), np.diag([1.0, 2.0, 0.5])])
    b_new = np.array([[0.0, 1.0, -1.0], [0.0, 0.3, 0.7]])
    t = np.linspace(0.0, 1.0, 7)[:, None]
    mean, cov = tp.regress_in_frames(A_new, b_new, [0], [1, 2], t)
    precision, info = 0.0, 0.0
    for j in range(2):
        local = GMM(3)
        local._set_params(tp.priors_, tp.means_[j], tp.covariances_[j])
        mu, sigma = local.regress([0], [1, 2]).predict(t)
        R, c = A_new[j, 1:, 1:], b_new[j, 1:]
        P = np.linalg.inv(R @ sigma @ R.T)
        precision = precision + P
        info = info + np.einsum("nij,nj->ni", P, mu @ R.T + c)
    cov_ref = np.linalg.inv(precision)
    np.testing.assert_allclose(cov, cov_ref, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(mean, np.einsum("nij,nj->ni", cov_ref, info), atol=1e-12)


def test_gmr_in_each_frame_with_independent_groups_is_the_product_of_each_groups_marginals(rng):
    """``independent``: each output taken alone in the product, i.e. the 1-D products of the
    frames' marginal predictions, by brute force."""
    X, A, b, _, _ = known_two_frame_model(rng, n_per=200)
    tp = TPGMM(n_components=3, random_state=0).fit(X, A, b)
    A_new = np.stack([blkdiag_pose(rotation_z(0.3)[:2, :2], 1), np.diag([1.0, 2.0, 0.5])])
    b_new = np.array([[0.0, 1.0, -1.0], [0.0, 0.3, 0.7]])
    t = np.linspace(0.0, 1.0, 7)[:, None]
    mean, cov = tp.regress_in_frames(A_new, b_new, [0], [1, 2], t, independent=([0], [1]))
    precision, info = 0.0, 0.0
    for j in range(2):
        local = GMM(3)
        local._set_params(tp.priors_, tp.means_[j], tp.covariances_[j])
        mu, sigma = local.regress([0], [1, 2]).predict(t)
        R, c = A_new[j, 1:, 1:], b_new[j, 1:]
        var = np.diagonal(R @ sigma @ R.T, axis1=1, axis2=2)
        precision = precision + 1.0 / var
        info = info + (mu @ R.T + c) / var
    np.testing.assert_allclose(np.diagonal(cov, axis1=1, axis2=2), 1.0 / precision, rtol=1e-9)
    np.testing.assert_array_equal(cov[:, 0, 1], 0.0)
    np.testing.assert_allclose(mean, info / precision, atol=1e-12)


def test_product_params_batches_over_time_steps(rng):
    X, A, b, _, _ = known_two_frame_model(rng, n_per=200)
    tp = TPGMM(n_components=3, random_state=0).fit(X, A, b)
    _, means, covs = tp.product_params(A[:5], b[:5])
    assert means.shape == (5, 3, 3) and covs.shape == (5, 3, 3, 3)
    one = tp.product(A[3], b[3])
    np.testing.assert_allclose(means[3], one.means_, rtol=1e-12)
    np.testing.assert_allclose(covs[3], one.covariances_, rtol=1e-12)


def transport_like_data(rng, n_demos=5, n_steps=100):
    """[t, x(3), ẋ(3), f(3)] demonstrations between two random pose frames."""
    X, A, b = [], [], []
    t = np.linspace(0.0, 1.0, n_steps)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    ds = 30 * t**2 - 60 * t**3 + 30 * t**4
    for _ in range(n_demos):
        R0, R1 = rotation_z(rng.uniform(-0.6, 0.6)), rotation_z(rng.uniform(-0.6, 0.6))
        p0, p1 = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3) + [1.0, 0, 0]
        lift = np.outer(np.sin(np.pi * s), [0, 0, 0.2])
        x = p0 + np.outer(s, p1 - p0) + lift + 0.005 * rng.normal(size=(n_steps, 3))
        dx = np.outer(ds, p1 - p0) + 0.01 * rng.normal(size=(n_steps, 3))
        f = np.outer(np.sin(np.pi * t), [0, 0, -5.0]) + 0.1 * rng.normal(size=(n_steps, 3))
        X.append(np.column_stack([t, x, dx, f]))
        frames_A = np.stack([blkdiag_pose(R0, 3), blkdiag_pose(R1, 3)])
        frames_b = np.zeros((2, 10))
        frames_b[0, 1:4], frames_b[1, 1:4] = p0, p1
        A.append(np.broadcast_to(frames_A, (n_steps, 2, 10, 10)))
        b.append(np.broadcast_to(frames_b, (n_steps, 2, 10)))
    return np.concatenate(X), np.concatenate(A), np.concatenate(b), [n_steps] * n_demos


def test_rigid_motion_of_both_frames_moves_reproduction_by_that_motion(rng):
    X, A, b, lengths = transport_like_data(rng)
    tp = TPGMM(n_components=5, reg=1e-5, random_state=0).fit(X, A, b, lengths)
    frames_A = A[0]
    frames_b = b[0]
    t = np.linspace(0, 1, 50)[:, None]
    mu, sigma = tp.product(frames_A, frames_b).regress([0], list(range(1, 10))).predict(t)

    R, p = rotation_z(0.9) @ rotation_z(0.0), np.array([0.3, -1.2, 0.4])
    T = blkdiag_pose(R, 3)
    moved_A = T[None] @ frames_A
    moved_b = frames_b @ T.T + np.concatenate([[0.0], p, np.zeros(6)])
    mu2, sigma2 = tp.product(moved_A, moved_b).regress([0], list(range(1, 10))).predict(t)

    Tout = T[1:, 1:]
    expected = mu @ Tout.T + np.concatenate([p, np.zeros(6)])
    np.testing.assert_allclose(mu2, expected, atol=1e-9)
    np.testing.assert_allclose(sigma2, Tout @ sigma @ Tout.T, atol=1e-9)


def test_prior_is_counted_once_per_sample_not_once_per_frame(rng):
    X, A, b, _, _ = known_two_frame_model(rng, n_per=100)
    tp = TPGMM(n_components=3, random_state=0).fit(X, A, b)
    tp.priors_ = np.array([0.6, 0.3, 0.1])  # unequal priors make the two rules differ
    tp._set_params(tp.priors_, tp.means_, tp.covariances_)
    local = [np.linalg.solve(A[:, j], (X - b[:, j])[..., None])[..., 0] for j in range(2)]
    dens = np.zeros(len(X))
    for k in range(3):
        like = np.prod(
            [
                multivariate_normal(tp.means_[j, k], tp.covariances_[j, k]).pdf(local[j])
                for j in range(2)
            ],
            axis=0,
        )
        dens += tp.priors_[k] * like
    np.testing.assert_allclose(tp.score_samples(X, A, b), np.log(dens), rtol=1e-9)


def test_em_never_decreases_tpgmm_objective(rng):
    X, A, b, lengths = transport_like_data(rng)
    tp = TPGMM(n_components=5, reg=0.0, tol=0.0, max_iter=40, random_state=0).fit(X, A, b, lengths)
    assert np.diff(tp.log_likelihood_history_).min() >= -1e-10


def test_constant_frames_broadcast_like_per_sample_frames(rng):
    X, A, b, lengths = transport_like_data(rng, n_demos=1)
    a = TPGMM(n_components=3, random_state=0).fit(X, A, b, lengths)
    c = TPGMM(n_components=3, random_state=0).fit(X, A[0], b[0], lengths)
    np.testing.assert_allclose(a.means_, c.means_, rtol=1e-12)


def test_save_load_round_trip_is_exact(rng, tmp_path):
    X, A, b, lengths = transport_like_data(rng)
    tp = TPGMM(n_components=4, random_state=0).fit(X, A, b, lengths)
    tp.save(tmp_path / "tp.npz")
    back = TPGMM.load(tmp_path / "tp.npz")
    np.testing.assert_array_equal(back.means_, tp.means_)
    np.testing.assert_array_equal(back.covariances_, tp.covariances_)
    np.testing.assert_array_equal(back.priors_, tp.priors_)
    with pytest.raises(ValueError, match="holds a 'TPGMM', expected a 'GMM'"):
        GMM.load(tmp_path / "tp.npz")


@pytest.mark.parametrize(
    "case", ["A shape", "b shape", "nan b", "singular", "K > N", "lengths", "frames count"]
)
def test_bad_input_raises_value_error_naming_argument(rng, case):
    X, A, b, lengths = transport_like_data(rng, n_demos=2, n_steps=20)
    kwargs = {"n_components": 3}
    match = {
        "A shape": "A:",
        "b shape": "b:",
        "nan b": "b: holds NaN",
        "singular": "A: frame matrix at .* is singular",
        "K > N": "n_components",
        "lengths": "lengths:",
        "frames count": "b: 1 frames but A has 2",
    }[case]
    A, b = A.copy(), b.copy()
    if case == "A shape":
        A = A[:, :, :9, :9]
    elif case == "b shape":
        b = b[:, :, :9]
    elif case == "nan b":
        b[3, 1, 2] = np.nan
    elif case == "singular":
        A[25, 1, 4] = 0.0
        A[25, 1, 4:7, 4:7] = 0.0
    elif case == "K > N":
        kwargs["n_components"] = 100
    elif case == "lengths":
        lengths = [20, 19]
    elif case == "frames count":
        b = b[:, :1]
    with pytest.raises(ValueError, match=match):
        TPGMM(**kwargs).fit(X, A, b, lengths)


def test_product_refuses_wrong_number_of_frames(rng):
    X, A, b, lengths = transport_like_data(rng, n_demos=2, n_steps=20)
    tp = TPGMM(n_components=3, random_state=0).fit(X, A, b, lengths)
    with pytest.raises(ValueError, match="A: the model has 2 frames, got 1"):
        tp.product(A[0, :1], b[0, :1])
