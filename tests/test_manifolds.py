"""R^d × S³: quaternions against SciPy's rotations; log, exp and transport against closed forms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from compliant.manifolds import (
    Euclidean,
    Product,
    UnitQuaternion,
    angular_velocity,
    as_product,
    check_unit_quaternions,
    chordal_mean,
    continuous_signs,
    left_matrix,
    manifold_from_spec,
    manifold_spec,
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_log_continuous,
    quat_multiply,
    quat_to_matrix,
    right_jacobian,
    right_jacobian_inverse,
    right_jacobian_rate,
    weighted_mean,
)

S3 = UnitQuaternion()


def random_quats(n, seed):
    return Rotation.random(n, random_state=seed).as_quat(scalar_first=True)


def same_rotation(p, q, atol=1e-12):
    return np.allclose(np.abs(np.sum(p * q, axis=-1)), 1.0, atol=atol)


def test_hamilton_product_composes_rotations_as_scipy_does():
    p, q = random_quats(20, 0), random_quats(20, 1)
    want = (
        Rotation.from_quat(p, scalar_first=True) * Rotation.from_quat(q, scalar_first=True)
    ).as_matrix()
    np.testing.assert_allclose(quat_to_matrix(quat_multiply(p, q)), want, atol=1e-14)


def test_left_matrix_multiplies_on_the_left_and_is_orthogonal():
    p, q = random_quats(10, 2), random_quats(10, 3)
    L = left_matrix(q)
    np.testing.assert_allclose((L @ p[..., None])[..., 0], quat_multiply(q, p), atol=1e-15)
    np.testing.assert_allclose(
        L @ np.swapaxes(L, -1, -2), np.broadcast_to(np.eye(4), L.shape), atol=1e-15
    )


def test_quaternion_log_and_exp_are_scipys_rotation_vectors():
    q = random_quats(50, 4)
    np.testing.assert_allclose(
        quat_log(q), Rotation.from_quat(q, scalar_first=True).as_rotvec(), atol=1e-13
    )
    v = Rotation.from_quat(q, scalar_first=True).as_rotvec()
    assert same_rotation(quat_exp(v), q)


def test_log_takes_the_shorter_way_whatever_the_sign():
    q = random_quats(30, 5)
    np.testing.assert_array_equal(quat_log(q), quat_log(-q))
    assert np.all(np.linalg.norm(quat_log(q), axis=-1) <= np.pi + 1e-12)


def test_log_and_exp_are_accurate_at_tiny_angles():
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for angle in (1e-15, 1e-10, 1e-7, 1e-4):
        v = angle * axis
        np.testing.assert_allclose(quat_log(quat_exp(v)), v, rtol=1e-14, atol=0)


def test_rotation_matrix_round_trip_near_every_pivot():
    # Rotations of π about each axis make each of the four pivots the largest in turn.
    Rs = [Rotation.from_rotvec(np.pi * e).as_matrix() for e in np.eye(3)]
    Rs += list(Rotation.random(30, random_state=6).as_matrix())
    q = quat_from_matrix(np.array(Rs))
    np.testing.assert_allclose(quat_to_matrix(q), Rs, atol=1e-14)
    assert np.all(q[:, 0] >= 0)


def test_exp_of_log_is_the_point_and_log_of_exp_is_the_vector():
    g, q = random_quats(1, 7)[0], random_quats(40, 8)
    assert same_rotation(S3.exp(g, S3.log(g, q)), q)
    v = np.random.default_rng(0).uniform(-1, 1, (40, 3))
    v *= (
        (np.pi - 1e-3)
        * np.random.default_rng(1).uniform(0, 1, (40, 1))
        / np.linalg.norm(v, axis=-1, keepdims=True)
    )
    np.testing.assert_allclose(S3.log(g, S3.exp(g, v)), v, atol=1e-12)


def test_log_is_the_base_frame_rotation_vector_of_the_relative_rotation():
    g, q = random_quats(1, 9)[0], random_quats(10, 10)
    want = (
        Rotation.from_quat(q, scalar_first=True) * Rotation.from_quat(g, scalar_first=True).inv()
    ).as_rotvec()
    np.testing.assert_allclose(S3.log(g, q), want, atol=1e-13)


def test_log_is_continuous_across_antipodal_points():
    g = random_quats(1, 11)[0]
    q = random_quats(1, 12)[0]
    np.testing.assert_array_equal(S3.log(g, q), S3.log(g, -q))
    np.testing.assert_allclose(S3.log(-g, q), S3.log(g, q), atol=1e-15)


def test_the_angular_velocity_is_the_log_over_a_small_step():
    q0, omega, dt = random_quats(1, 13)[0], np.array([0.4, -1.1, 0.7]), 1e-6
    q1 = quat_multiply(quat_exp(omega * dt), q0)
    np.testing.assert_allclose(S3.log(q0, q1) / dt, omega, rtol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000))
def test_transport_keeps_inner_products(seed):
    rng = np.random.default_rng(seed)
    g, h = random_quats(2, seed)
    u, w = rng.normal(size=(2, 3))
    Tu, Tw = S3.transport(g, h, u), S3.transport(g, h, w)
    np.testing.assert_allclose(Tu @ Tw, u @ w, rtol=1e-12, atol=1e-12)


def test_transport_carries_the_geodesics_velocity_to_its_end():
    # Along the geodesic from g to h its velocity log_g(h) arrives as −log_h(g).
    g, h = random_quats(2, 14)
    np.testing.assert_allclose(S3.transport(g, h, S3.log(g, h)), -S3.log(h, g), atol=1e-13)


def test_transport_there_and_back_is_the_identity_and_at_one_point_too():
    g, h = random_quats(2, 15)
    u = np.array([0.2, -0.7, 1.3])
    np.testing.assert_allclose(S3.transport(h, g, S3.transport(g, h, u)), u, atol=1e-14)
    np.testing.assert_allclose(S3.transport_matrix(g, g), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(S3.transport_matrix(g, -g), np.eye(3), atol=1e-15)


def test_transport_is_not_the_identity_between_distinct_rotations():
    # A left/right-trivialised "transport" would be the identity here: the sphere's is not.
    g, h = random_quats(2, 16)
    assert not np.allclose(S3.transport_matrix(g, h), np.eye(3), atol=1e-3)


def test_product_joins_blocks_and_is_exact_on_euclidean_factors():
    M = Product(Euclidean(1), Euclidean(3), UnitQuaternion())
    assert (M.dim, M.tangent_dim) == (8, 7)
    assert M.ambient_slices[2] == slice(4, 8) and M.tangent_slices[2] == slice(4, 7)
    rng = np.random.default_rng(3)
    base = np.concatenate([rng.normal(size=4), random_quats(1, 17)[0]])
    X = np.column_stack([rng.normal(size=(6, 4)), random_quats(6, 18)])
    V = M.log(base, X)
    np.testing.assert_allclose(V[:, :4], X[:, :4] - base[:4], atol=1e-15)
    back = M.exp(base, V)
    np.testing.assert_allclose(back[:, :4], X[:, :4], atol=1e-14)
    assert same_rotation(back[:, 4:], X[:, 4:])
    T = M.transport_matrix(base, X[0])
    np.testing.assert_allclose(T[:4, :4], np.eye(4))
    np.testing.assert_allclose(T[4:, 4:], S3.transport_matrix(base[4:], X[0, 4:]))
    assert not M.is_euclidean and as_product(None, 3).is_euclidean


def test_weighted_mean_of_two_rotations_about_one_axis_is_the_weighted_angle():
    axis = np.array([0.0, 0.0, 1.0])
    q = quat_exp(np.array([0.2 * axis, 1.4 * axis]))
    mu = weighted_mean(S3, q, np.array([3.0, 1.0]))
    np.testing.assert_allclose(quat_log(mu), 0.5 * axis, atol=1e-12)
    X = np.random.default_rng(4).normal(size=(9, 3))
    np.testing.assert_allclose(weighted_mean(Euclidean(3), X, np.ones(9)), X.mean(0), atol=1e-15)


def test_weighted_mean_ignores_the_sign_of_each_sample():
    q = random_quats(8, 19)
    q = quat_multiply(quat_exp(0.3 * np.random.default_rng(5).normal(size=(8, 3))), q[0])
    flipped = q * np.where(np.arange(8) % 2, -1.0, 1.0)[:, None]
    assert same_rotation(weighted_mean(S3, q, np.ones(8)), weighted_mean(S3, flipped, np.ones(8)))


def test_continuous_signs_keeps_rotations_and_counts_the_changes():
    q = quat_multiply(
        quat_exp(np.linspace(0, 1, 20)[:, None] * [0.0, 0.0, 2.0]), random_quats(1, 20)
    )
    flipped = q * np.where((np.arange(20) % 7) == 3, -1.0, 1.0)[:, None]
    fixed, n = continuous_signs(flipped)
    assert n == 3 and same_rotation(fixed, q)  # rows 3, 10 and 17 flipped back
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=-1) >= 0)


def test_a_non_unit_quaternion_is_refused_naming_its_row():
    q = random_quats(5, 21)
    q[3] *= 1.01
    with pytest.raises(ValueError, match=r"quat: row 3 has norm 1\.01"):
        check_unit_quaternions("quat", q)
    with pytest.raises(ValueError, match=r"quat: expected quaternions of shape"):
        check_unit_quaternions("quat", np.ones((4, 3)))
    with pytest.raises(ValueError, match="NaN"):
        check_unit_quaternions("quat", np.full((2, 4), np.nan))


def test_product_refuses_what_is_not_a_manifold():
    with pytest.raises(TypeError, match=r"manifolds\[1\]"):
        Product(Euclidean(2), "S3")
    with pytest.raises(ValueError, match="d: expected a positive integer"):
        Euclidean(0)


def test_conjugate_inverts_a_unit_quaternion():
    q = random_quats(5, 22)
    np.testing.assert_allclose(
        quat_multiply(q, quat_conjugate(q)), np.tile([1.0, 0, 0, 0], (5, 1)), atol=1e-15
    )


# ------------------------------------------------------------------ angular velocity
def uneven_times(n, seed, span=1.0):
    """n strictly increasing times over [0, span], steps varying by ±30 %."""
    steps = np.random.default_rng(seed).uniform(0.7, 1.3, n - 1)
    return np.concatenate([[0.0], np.cumsum(steps)]) * span / steps.sum()


def test_angular_velocity_is_exact_for_an_angle_quadratic_in_time_about_a_fixed_axis():
    # r(s) in the chart at each sample is then quadratic in s: the three-point formulas are
    # exact on any grid, the constant rate (b = 0) included.
    t = uneven_times(40, 0, span=2.0)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    q0 = random_quats(1, 30)[0]
    for a, b in ((1.7, 0.0), (0.7, 1.9)):
        Q = quat_multiply(quat_exp(np.outer(a * t + b * t**2, axis)), q0)
        want = np.outer(a + 2.0 * b * t, axis)
        np.testing.assert_allclose(angular_velocity(t, Q), want, rtol=0, atol=1e-12)
        # The signs of the samples do not matter: the log takes the shorter way.
        signs = np.where(np.arange(40) % 3 == 1, -1.0, 1.0)[:, None]
        np.testing.assert_allclose(angular_velocity(t, signs * Q), want, rtol=0, atol=1e-12)


def test_angular_velocity_of_a_turning_axis_converges_at_second_order():
    # q(t) = Exp(a t e_z) ⊗ Exp(b t e_x): ω(t) = a e_z + R_z(a t) b e_x in the base frame.
    a, b = 1.3, 0.8

    def error(n):
        t = uneven_times(n, 1)
        Q = quat_multiply(
            quat_exp(np.outer(a * t, [0, 0, 1.0])), quat_exp(np.outer(b * t, [1.0, 0, 0]))
        )
        Rz = quat_to_matrix(quat_exp(np.outer(a * t, [0, 0, 1.0])))
        want = a * np.array([0.0, 0.0, 1.0]) + Rz @ np.array([b, 0.0, 0.0])
        return np.abs(angular_velocity(t, Q) - want).max()

    errors = [error(n) for n in (51, 101, 201)]
    assert errors[0] > 1e-6  # not exact: the axis turns
    for coarse, fine in itertools.pairwise(errors):
        assert 3.0 < coarse / fine < 5.0  # halving the steps quarters the error


def test_the_first_order_quotient_would_fail_the_second_order_check():
    # The check above can fail: a one-sided first-order quotient log(q_i, q_{i+1}) / h halves
    # its error with the steps, it does not quarter it.
    def error(n):
        t = np.linspace(0.0, 1.0, n)
        Q = quat_exp(np.outer(t + t**2, [0.0, 0.0, 1.0]))
        forward = S3.log(Q[:-1], Q[1:]) / np.diff(t)[:, None]
        return np.abs(forward - np.outer(1.0 + 2.0 * t[:-1], [0.0, 0.0, 1.0])).max()

    assert 1.5 < error(51) / error(101) < 2.5


def test_angular_velocity_refuses_fewer_than_three_samples_or_mismatched_shapes():
    with pytest.raises(ValueError, match=r"^t: expected at least 3 time steps"):
        angular_velocity([0.0, 1.0], random_quats(2, 0))
    with pytest.raises(ValueError, match=r"^t: "):
        angular_velocity(np.arange(4.0), random_quats(5, 0))


@pytest.mark.parametrize(
    "t", [[0.0, 0.1, 0.1, 0.2], [0.0, -0.1, -0.2, -0.3], [0.0, 0.1, np.nan, 0.3], [0, 1, 2, np.inf]]
)
def test_angular_velocity_refuses_times_that_do_not_increase_or_are_not_finite(t):
    """A repeated time gave NaN with a warning, decreasing times ω of the wrong sign."""
    with pytest.raises(ValueError, match=r"^t: expected .*strictly increasing"):
        angular_velocity(t, random_quats(4, 0))


# ------------------------------------------------- the right Jacobian and the signed log
def random_rotvecs(n, seed, max_angle=np.pi):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    # tiny, series-range and large angles
    angle = np.r_[1e-9, 1e-4, 0.02, 0.049, 0.051, rng.uniform(0.0, max_angle, n - 5)]
    return axis * angle[:, None]


def test_right_jacobian_maps_a_perturbation_of_the_rotation_vector_to_the_body_frame():
    V = random_rotvecs(40, 3, max_angle=6.0)
    h = 1e-6
    J = right_jacobian(V)
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        # Exp(v)* ⊗ Exp(v ± δ) = Exp(± J_r δ) to first order: a central difference.
        plus = quat_log(quat_multiply(quat_conjugate(quat_exp(V)), quat_exp(V + d)))
        minus = quat_log(quat_multiply(quat_conjugate(quat_exp(V)), quat_exp(V - d)))
        np.testing.assert_allclose((plus - minus) / (2 * h), J[:, :, k], atol=1e-8)


def test_right_jacobian_inverse_inverts_it_below_two_pi():
    V = random_rotvecs(40, 4, max_angle=6.0)
    np.testing.assert_allclose(
        right_jacobian(V) @ right_jacobian_inverse(V),
        np.broadcast_to(np.eye(3), (40, 3, 3)),
        atol=1e-12,
    )


def test_right_jacobian_rate_is_the_derivative_along_the_path():
    rng = np.random.default_rng(5)
    V = random_rotvecs(40, 5, max_angle=6.0)
    dV = rng.normal(size=(40, 3))
    h = 1e-6
    fd = np.einsum(
        "nij,nj->ni", (right_jacobian(V + h * dV) - right_jacobian(V - h * dV)) / (2 * h), dV
    )
    np.testing.assert_allclose(right_jacobian_rate(V, dV), fd, atol=1e-8)
    # Along a fixed axis (v̇ ∥ v) the Jacobian does not turn v̇: no rate term.
    np.testing.assert_allclose(right_jacobian_rate(V, 2.0 * V), 0.0, atol=1e-14)


def test_the_angular_velocity_is_minus_the_jacobian_times_the_goal_errors_rate():
    """For q(t) with base-frame ω and the error e = log(g ⊗ q*): ω = −J_r(e) ė — the relation
    the Koutras–Doulgeri orientation DMP is built on."""
    g = random_quats(1, 6)[0]
    omega = np.array([0.7, -1.1, 0.4])
    q0 = random_quats(1, 7)[0]
    dt = 1e-6
    for t in (0.0, 0.5, 1.3):
        q = quat_multiply(quat_exp(omega * t), q0)
        qp = quat_multiply(quat_exp(omega * (t + dt)), q0)
        qm = quat_multiply(quat_exp(omega * (t - dt)), q0)
        err = [quat_log(quat_multiply(g, quat_conjugate(x))) for x in (qm, q, qp)]
        de = (err[2] - err[0]) / (2 * dt)
        np.testing.assert_allclose(-right_jacobian(err[1]) @ de, omega, atol=1e-7)


def test_signed_log_is_the_shorter_way_up_to_pi_and_continuous_beyond():
    Q = random_quats(50, 8)
    Q = np.where(Q[:, :1] < 0, -Q, Q)  # w ≥ 0: the shorter way
    np.testing.assert_allclose(quat_log_continuous(Q), quat_log(Q), atol=1e-15)
    # A turn of 1.9π about one axis, sign-continuous: the signed log grows through π.
    axis = np.array([0.0, 0.6, 0.8])
    angle = np.linspace(0.0, 1.9 * np.pi, 400)
    path = quat_exp(angle[:, None] * axis)  # quat_exp keeps the sign continuous in the angle
    np.testing.assert_allclose(quat_log_continuous(path), angle[:, None] * axis, atol=1e-12)
    assert np.abs(np.diff(quat_log(path), axis=0)).max() > 5.0  # the shorter way jumps at π
    # exp inverts it, sign included; tiny angles of either sign of w
    np.testing.assert_allclose(quat_exp(quat_log_continuous(path)), path, atol=1e-14)
    tiny = quat_exp(np.array([[1e-12, 0.0, 0.0], [0.0, 3e-9, 0.0]]))
    np.testing.assert_allclose(quat_log_continuous(tiny), [[1e-12, 0, 0], [0, 3e-9, 0]])
    assert np.linalg.norm(quat_log_continuous(-tiny), axis=1) == pytest.approx(2 * np.pi)


# ------------------------------------------------------------ additions for the pose models
def embedded_transport_matrix(g, h):
    """The sphere's transport along the shorter geodesic on embedded tangent vectors,
    P(u) = u − ⟨h, u⟩/(1 + ⟨g, h⟩)(g + h) (Absil et al. 2008), in rotation-vector
    coordinates: the reference for the closed form."""
    if g @ h < 0:
        h = -h
    cols = []
    for e in np.eye(3):
        u = 0.5 * quat_multiply(np.concatenate([[0.0], e]), g)
        moved = u - (h @ u) / (1.0 + g @ h) * (g + h)
        cols.append(2.0 * quat_multiply(moved, quat_conjugate(h))[1:])
    return np.column_stack(cols)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_closed_form_transport_is_the_spheres_transport(seed):
    g, h = random_quats(2, seed)
    np.testing.assert_allclose(
        S3.transport_matrix(g, h), embedded_transport_matrix(g, h), atol=1e-14
    )
    np.testing.assert_allclose(
        S3.transport_matrix(g, -h), embedded_transport_matrix(g, h), atol=1e-14
    )


def test_transport_is_the_rotation_by_half_the_relative_rotation():
    g, h = random_quats(2, 23)
    half = quat_exp(0.5 * S3.log(g, h))
    np.testing.assert_allclose(S3.transport_matrix(g, h), quat_to_matrix(half), atol=1e-14)


def test_transport_matrix_broadcasts_over_many_bases():
    G, H = random_quats(12, 24).reshape(3, 4, 4), random_quats(4, 25)
    T = S3.transport_matrix(G, H)
    assert T.shape == (3, 4, 3, 3)
    np.testing.assert_allclose(T[2, 1], embedded_transport_matrix(G[2, 1], H[1]), atol=1e-14)


def test_canonical_signs_keep_the_rotations_with_w_non_negative():
    M = Product(Euclidean(2), UnitQuaternion())
    X = np.column_stack([np.ones((6, 2)), -np.abs(random_quats(6, 26))])
    C = M.canonical(X)
    assert np.all(C[:, 2] >= 0) and same_rotation(C[:, 2:], X[:, 2:])
    np.testing.assert_array_equal(C[:, :2], X[:, :2])


def test_select_maps_ambient_columns_to_tangent_coordinates():
    M = Product(Euclidean(1), Euclidean(3), UnitQuaternion())
    sub, tangent = M.select([2, 4, 5, 6, 7, 0])
    assert sub == Product(Euclidean(1), UnitQuaternion(), Euclidean(1))
    np.testing.assert_array_equal(tangent, [2, 4, 5, 6, 0])
    assert M.select([1, 2, 3])[0] == Product(Euclidean(3))
    with pytest.raises(ValueError, match=r"out_dims: a quaternion's columns 4–7"):
        M.select([4, 5, 6], "out_dims")
    with pytest.raises(ValueError, match=r"dims: a quaternion's columns 4–7"):
        M.select([5, 4, 6, 7])


def test_manifold_spec_round_trips_and_refuses_anything_else():
    M = Product(Euclidean(1), Euclidean(3), UnitQuaternion())
    assert manifold_spec(M) == ["R1", "R3", "S3"]
    assert manifold_from_spec(manifold_spec(M)) == M
    assert manifold_spec(UnitQuaternion()) == ["S3"]
    for bad in (["R0"], ["S2"], "R3", [], ["R²"], [3]):
        with pytest.raises(ValueError, match="manifold"):
            manifold_from_spec(bad)


def test_chordal_mean_ignores_signs_and_starts_next_to_the_frechet_mean():
    q = quat_multiply(
        quat_exp(0.2 * np.random.default_rng(6).normal(size=(9, 3))), random_quats(1, 27)
    )
    w = np.random.default_rng(7).uniform(0.5, 2.0, 9)
    flipped = q * np.where(np.arange(9) % 3 == 1, -1.0, 1.0)[:, None]
    c, cf = chordal_mean(S3, q, w), chordal_mean(S3, flipped, w)
    assert same_rotation(c, cf, atol=1e-15)
    frechet = weighted_mean(S3, q, w)
    assert np.linalg.norm(S3.log(frechet, c)) < 1e-3  # third order in the 0.2 rad spread


def test_batched_weighted_mean_is_the_mean_of_each_batch():
    M = Product(Euclidean(2), UnitQuaternion())
    rng = np.random.default_rng(8)
    X = np.concatenate([rng.normal(size=(3, 5, 2)), random_quats(15, 28).reshape(3, 5, 4)], -1)
    W = rng.uniform(0.1, 1.0, (3, 5))
    batched = weighted_mean(M, X, W)
    for i in range(3):
        one = weighted_mean(M, X[i], W[i])
        np.testing.assert_allclose(batched[i, :2], one[:2], atol=1e-12)
        assert same_rotation(batched[i, 2:], one[2:], atol=1e-12)
    # one data set under K weight sets (the M-step's shape)
    K = weighted_mean(M, X[0], W, base=X[0, :3])
    assert K.shape == (3, 6)
    assert same_rotation(K[1, 2:], weighted_mean(M, X[0], W[1])[2:], atol=1e-12)


def test_check_points_refuses_a_non_unit_quaternion_naming_its_columns():
    M = Product(Euclidean(1), UnitQuaternion())
    X = np.column_stack([np.zeros(4), random_quats(4, 29)])
    X[2, 1:] *= 1.2
    with pytest.raises(ValueError, match=r"X \(columns 1–4\): row 2 has norm 1\.2"):
        M.check_points("X", X)
    with pytest.raises(ValueError, match=r"X: expected 5 columns"):
        M.check_points("X", X[:, :4])
    X[2, 1:] /= 1.2 * (1 + 1e-9)
    np.testing.assert_allclose(
        np.linalg.norm(M.check_points("X", X)[:, 1:], axis=1), 1.0, atol=1e-15
    )
