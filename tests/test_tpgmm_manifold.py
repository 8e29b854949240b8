"""TP-GMM on R^d × S³: frames act on the quaternion block by L(q_R), Eq. 1 is iterated on the
manifold (issue 22, §2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant import TPGMM
from compliant.manifolds import (
    Euclidean,
    Product,
    UnitQuaternion,
    left_matrix,
    quat_exp,
    quat_multiply,
    quat_to_matrix,
)
from compliant.models import riemannian

S3 = UnitQuaternion()
M = Product(Euclidean(1), Euclidean(3), UnitQuaternion())  # [t, x, q]
START = Rotation.from_euler("xyz", [0.3, -0.2, 0.1]).as_quat(scalar_first=True)
END_LOCAL = Rotation.from_euler("xyz", [0.0, 0.5, 0.2]).as_quat(scalar_first=True)
OFFSET = np.array([0.1, 0.0, 0.05])  # the hand's final position in the object frame [m]
N = 60


def angle(p, q):
    """Angles [rad] between the rotations of quaternions p and q (..., 4), by SciPy."""
    rp, rq = (Rotation.from_quat(np.reshape(v, (-1, 4)), scalar_first=True) for v in (p, q))
    return (
        (rp * rq.inv()).magnitude().reshape(np.broadcast_shapes(np.shape(p)[:-1], np.shape(q)[:-1]))
    )


def yaw(theta):
    return Rotation.from_euler("z", theta).as_quat(scalar_first=True)


def frames(theta, goal):
    """P = 2: the start frame (identity) and the object's frame, yawed by ``theta`` at
    ``goal``: A (2, 8, 8), b (2, 8), built as Frame.expand builds them."""
    A, b = np.zeros((2, 8, 8)), np.zeros((2, 8))
    A[:, 0, 0] = 1.0
    A[0, 1:4, 1:4] = np.eye(3)
    A[0, 4:, 4:] = np.eye(4)
    A[1, 1:4, 1:4] = quat_to_matrix(yaw(theta))
    A[1, 4:, 4:] = left_matrix(yaw(theta))
    b[1, 1:4] = goal
    return A, b


def target(theta, goal):
    """Where the hand ends for the object at yaw ``theta``: position [m], quaternion."""
    R = Rotation.from_euler("z", theta)
    q = R * Rotation.from_quat(END_LOCAL, scalar_first=True)
    return goal + R.apply(OFFSET), q.as_quat(scalar_first=True)


def demonstration(rng, theta, goal, noise=0.003):
    """From the origin and START to the target, then held for the last fifth."""
    t = np.linspace(0.0, 1.0, N)
    s = np.clip(t / 0.8, 0.0, 1.0)
    s = 3 * s**2 - 2 * s**3
    x_end, q_end = target(theta, goal)
    x = np.outer(s, x_end) + noise * rng.normal(size=(N, 3))
    q = quat_multiply(quat_exp(s[:, None] * S3.log(START, q_end)), START)
    q = quat_multiply(quat_exp(noise * rng.normal(size=(N, 3))), q)
    q *= np.where(rng.random(N) < 0.3, -1.0, 1.0)[:, None]  # recorded sign flips
    return np.column_stack([t, x, q])


@pytest.fixture(scope="module")
def transport_data():
    """Six demonstrations with the object's yaw in [−30°, 30°]."""
    rng = np.random.default_rng(0)
    X, A, b = [], [], []
    for theta in np.deg2rad(np.linspace(-30, 30, 6)):
        goal = np.array([0.5, 0.1, 0.0]) + 0.05 * rng.normal(size=3)
        X.append(demonstration(rng, theta, goal))
        a, c = frames(theta, goal)
        A.append(np.repeat(a[None], N, axis=0))
        b.append(np.repeat(c[None], N, axis=0))
    return np.concatenate(X), np.concatenate(A), np.concatenate(b), [N] * 6


@pytest.fixture(scope="module")
def pose_tpgmm(transport_data):
    X, A, b, lengths = transport_data
    return TPGMM(8, manifold=M, random_state=0).fit(X, A, b, lengths)


def test_generalises_to_a_frame_rotated_beyond_every_demonstration(pose_tpgmm):
    goal = np.array([0.5, 0.1, 0.0])  # where the demonstrations' objects were, ± 5 cm
    x_end, q_end = target(np.deg2rad(90), goal)
    gmm = pose_tpgmm.product(*frames(np.deg2rad(90), goal))
    mean, cov = gmm.regress([0], range(1, 8)).predict(np.array([[0.0], [1.0]]))
    # the orientation follows the frame: within 0.01 rad of the 90° target (measured 0.002),
    # while the demonstrated end orientations are all ≥ 60° from it
    assert angle(mean[1, 3:], q_end) < 0.01
    demonstrated = [target(th, goal)[1] for th in np.deg2rad(np.linspace(-30, 30, 6))]
    assert min(angle(q, q_end) for q in demonstrated) > np.deg2rad(59)
    assert np.linalg.norm(mean[1, :3] - x_end) < 5e-3  # measured 1.2 mm
    assert angle(mean[0, 3:], START) < 0.01  # and it starts where the start frame says
    assert cov.shape == (2, 6, 6) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_one_frames_product_is_that_frame_acting_on_each_component(pose_tpgmm):
    A, b = frames(np.deg2rad(70), np.array([0.2, -0.1, 0.3]))
    one = TPGMM(8, manifold=M)
    one._set_params(pose_tpgmm.priors_, pose_tpgmm.means_[1:], pose_tpgmm.covariances_[1:], M)
    gmm = one.product(A[1:], b[1:])
    mu, cov = pose_tpgmm.means_[1], pose_tpgmm.covariances_[1]
    np.testing.assert_allclose(gmm.means_[:, :4], mu[:, :4] @ A[1, :4, :4].T + b[1, :4], atol=1e-12)
    assert angle(gmm.means_[:, 4:], quat_multiply(yaw(np.deg2rad(70)), mu[:, 4:])).max() < 1e-12
    R = np.eye(7)
    R[1:4, 1:4] = R[4:, 4:] = quat_to_matrix(yaw(np.deg2rad(70)))
    np.testing.assert_allclose(gmm.covariances_, R @ cov @ R.T, atol=1e-12)


def test_rotating_every_frame_about_the_base_rotates_the_product(pose_tpgmm):
    A, b = frames(np.deg2rad(50), np.array([0.4, 0.3, 0.1]))
    qg = Rotation.random(random_state=2).as_quat(scalar_first=True)
    G = np.eye(8)
    G[1:4, 1:4] = quat_to_matrix(qg)
    G[4:, 4:] = left_matrix(qg)
    a = pose_tpgmm.product(A, b)
    g = pose_tpgmm.product(G @ A, b @ G.T)
    np.testing.assert_allclose(g.means_[:, 1:4], a.means_[:, 1:4] @ quat_to_matrix(qg).T, atol=1e-9)
    assert angle(g.means_[:, 4:], quat_multiply(qg, a.means_[:, 4:])).max() < 1e-9
    R = np.eye(7)
    R[1:4, 1:4] = R[4:, 4:] = quat_to_matrix(qg)
    np.testing.assert_allclose(g.covariances_, R @ a.covariances_ @ R.T, atol=1e-9)


def test_the_product_on_the_manifold_is_its_own_fixed_point(pose_tpgmm):
    # At the returned mean, the Euclidean product in its tangent space has a zero step.
    A, b = frames(np.deg2rad(90), np.array([0.4, 0.3, 0.1]))
    At = riemannian.tangent_frames(M, A[:, None])
    mu, cov = riemannian.transform(
        M, pose_tpgmm.means_, pose_tpgmm.covariances_, A[:, None], b[:, None], At
    )
    mean, sigma, n_iter = riemannian.product(M, mu, cov)
    T = M.transport_matrix(mu, mean[None])
    from compliant import gaussian

    step, again = gaussian.product(M.log(mean[None], mu), T @ cov @ np.swapaxes(T, -1, -2), axis=0)
    assert np.abs(step).max() < 1e-9 and 1 < n_iter < riemannian.PRODUCT_ITER
    np.testing.assert_allclose(again, sigma, atol=1e-9 * np.abs(sigma).max())


def test_the_fit_does_not_depend_on_the_quaternions_signs(transport_data):
    X, A, b, lengths = transport_data
    flipped = X.copy()
    flipped[:, 4:] *= np.where(np.arange(len(X)) % 3 == 0, -1.0, 1.0)[:, None]
    for init in ("kbins", "kmeans"):
        p = TPGMM(4, manifold=M, init=init, max_iter=10, random_state=0).fit(X, A, b, lengths)
        q = TPGMM(4, manifold=M, init=init, max_iter=10, random_state=0).fit(flipped, A, b, lengths)
        np.testing.assert_array_equal(p.means_, q.means_)
        np.testing.assert_array_equal(p.covariances_, q.covariances_)


def test_a_euclidean_manifold_fits_exactly_as_none(transport_data):
    X, A, b, lengths = transport_data
    Xe, Ae, be = X[:, :4], A[:, :, :4, :4], b[:, :, :4]
    p = TPGMM(4, random_state=0).fit(Xe, Ae, be, lengths)
    q = TPGMM(4, manifold=Euclidean(4), random_state=0).fit(Xe, Ae, be, lengths)
    np.testing.assert_array_equal(p.means_, q.means_)
    np.testing.assert_array_equal(p.covariances_, q.covariances_)
    np.testing.assert_array_equal(
        p.product(Ae[0], be[0]).covariances_, q.product(Ae[0], be[0]).covariances_
    )


def test_save_and_load_keep_the_manifold_and_the_product(pose_tpgmm, tmp_path):
    pose_tpgmm.save(tmp_path / "tp.npz")
    back = TPGMM.load(tmp_path / "tp.npz")
    assert back.manifold_ == M
    A, b = frames(0.3, np.array([0.4, 0.3, 0.1]))
    np.testing.assert_array_equal(back.product(A, b).means_, pose_tpgmm.product(A, b).means_)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            lambda A, b: A[1].__setitem__(
                (slice(4, 8), slice(4, 8)), left_matrix(yaw(0.3)).T @ np.diag([1, 1, 1, -1])
            ),
            "not L\\(q\\)",
        ),
        (
            lambda A, b: A[1].__setitem__((slice(4, 8), slice(4, 8)), 1.1 * left_matrix(yaw(0.3))),
            "not L\\(q\\)",
        ),
        (lambda A, b: A[1].__setitem__((1, 5), 0.2), "couples the quaternion columns 4–7"),
        (lambda A, b: b[1].__setitem__(5, 0.1), "b: .* quaternion entries 4–7 are not zero"),
    ],
)
def test_a_frame_that_does_not_rotate_the_quaternion_block_is_refused(
    pose_tpgmm, transport_data, edit, match
):
    A, b = frames(0.3, np.array([0.4, 0.3, 0.1]))
    edit(A, b)
    with pytest.raises(ValueError, match=match):
        pose_tpgmm.product(A, b)
    X, _, _, lengths = transport_data
    with pytest.raises(ValueError, match=match):
        TPGMM(3, manifold=M).fit(X, A, b, lengths)


def test_scores_are_finite_and_parameters_counted_in_the_tangent_space(pose_tpgmm, transport_data):
    X, A, b, _ = transport_data
    assert np.all(np.isfinite(pose_tpgmm.score_samples(X[:50], A[:50], b[:50])))
    assert pose_tpgmm.covariances_.shape == (2, 8, 7, 7)
    assert pose_tpgmm.n_parameters() == 7 + 2 * 8 * (7 + 28)


# ------------------------------------------------------------- GMR in each frame, then product
def test_gmr_in_one_frame_is_that_frames_product_then_gmr(pose_tpgmm):
    """With one frame the two retrievals are one: the frame acts on every component and on
    their GMR alike (an isometry on the orientation)."""
    A, b = frames(np.deg2rad(70), np.array([0.2, -0.1, 0.3]))
    one = TPGMM(8, manifold=M)
    one._set_params(pose_tpgmm.priors_, pose_tpgmm.means_[1:], pose_tpgmm.covariances_[1:], M)
    t = np.linspace(0.0, 1.0, 11)[:, None]
    mean, cov = one.regress_in_frames(A[1:], b[1:], [0], range(1, 8), t)
    ref_mean, ref_cov = one.product(A[1:], b[1:]).regress([0], range(1, 8)).predict(t)
    np.testing.assert_allclose(mean[:, :3], ref_mean[:, :3], atol=1e-10)
    assert angle(mean[:, 3:], ref_mean[:, 3:]).max() < 1e-10
    np.testing.assert_allclose(cov, ref_cov, atol=1e-10)


def test_gmr_in_each_frame_generalises_to_a_frame_rotated_beyond_every_demonstration(
    pose_tpgmm,
):
    goal = np.array([0.5, 0.1, 0.0])
    x_end, q_end = target(np.deg2rad(90), goal)
    t = np.array([[0.0], [1.0]])
    mean, cov = pose_tpgmm.regress_in_frames(*frames(np.deg2rad(90), goal), [0], range(1, 8), t)
    assert angle(mean[1, 3:], q_end) < 0.01  # the goal frame's orientation, 60° beyond
    assert np.linalg.norm(mean[1, :3] - x_end) < 5e-3
    # At the start the goal frame, 90° away, still pulls a little by its precision: measured
    # 0.0104 rad (the product of the joint components: 0.002).
    assert angle(mean[0, 3:], START) < 0.02
    assert cov.shape == (2, 6, 6) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_gmr_in_each_frame_with_independent_groups_keeps_the_orientation_off_the_positions(
    pose_tpgmm,
):
    """With the position and the orientation independent in the product, where the frames'
    positions disagree the orientation retrieved does not move (the frames' orientations
    alone decide it); with every cross-covariance kept, the sample position–orientation
    coupling moves it. The groups' cross-covariances are zero in the result."""
    t = np.linspace(0.0, 1.0, 9)[:, None]
    groups = ([0, 1, 2], [3, 4, 5])  # [x], [e_R] in the outputs' tangent coordinates
    A, b = frames(np.deg2rad(40), np.array([0.5, 0.1, 0.0]))
    far = b.copy()
    far[1, 1:4] += [0.3, -0.2, 0.1]  # the goal frame's position 0.37 m off: they disagree
    kept = [pose_tpgmm.regress_in_frames(A, bb, [0], range(1, 8), t)[0] for bb in (b, far)]
    split = [
        pose_tpgmm.regress_in_frames(A, bb, [0], range(1, 8), t, independent=groups)
        for bb in (b, far)
    ]
    assert angle(split[1][0][:, 3:], split[0][0][:, 3:]).max() < 1e-9
    assert angle(kept[1][:, 3:], kept[0][:, 3:]).max() > 1e-4  # the coupling the groups drop
    np.testing.assert_array_equal(split[0][1][:, :3, 3:], 0.0)
    default = pose_tpgmm.regress_in_frames(A, b, [0], range(1, 8), t, independent=None)[0]
    np.testing.assert_array_equal(default, kept[0])


def test_gmr_in_each_frame_refuses_groups_that_do_not_partition_or_split_a_quaternion(
    pose_tpgmm,
):
    A, b = frames(0.3, np.array([0.5, 0.1, 0.0]))
    t = np.array([[0.5]])
    with pytest.raises(ValueError, match="independent: expected a partition of the outputs' 6"):
        pose_tpgmm.regress_in_frames(A, b, [0], range(1, 8), t, independent=([0, 1], [3, 4, 5]))
    with pytest.raises(ValueError, match="independent: a quaternion's tangent coordinates"):
        pose_tpgmm.regress_in_frames(A, b, [0], range(1, 8), t, independent=([0, 1, 2, 3], [4, 5]))
    with pytest.raises(TypeError, match="independent: expected a sequence of sequences of int"):
        pose_tpgmm.regress_in_frames(A, b, [0], range(1, 8), t, independent=[["x"], [1]])


def test_gmr_in_each_frame_refuses_frames_that_act_on_the_inputs(pose_tpgmm):
    A, b = frames(0.3, np.array([0.5, 0.1, 0.0]))
    t = np.array([[0.5]])
    shifted = b.copy()
    shifted[1, 0] = 0.1  # a frame that moves time
    with pytest.raises(ValueError, match="A, b: each frame must leave the inputs unchanged"):
        pose_tpgmm.regress_in_frames(A, shifted, [0], range(1, 8), t)
    with pytest.raises(ValueError, match="in_dims, out_dims: expected every one of the 8"):
        pose_tpgmm.regress_in_frames(A, b, [0], range(1, 4), t)
