"""Points and tangent vectors of the wrong size through the manifolds' public maps (issue 22,
§7): a ValueError naming the argument, where a quaternion of three columns used to fail deep
in NumPy ("not enough values to unpack") and a point of a Product one column too wide was
silently cut to the product's columns."""

from __future__ import annotations

import numpy as np
import pytest

from compliant.manifolds import Euclidean, Product, UnitQuaternion

S3 = UnitQuaternion()
M = Product(Euclidean(1), UnitQuaternion())  # [t, q]: 5 columns, 4 tangent coordinates
Q = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
P = np.array([[0.5, 1.0, 0.0, 0.0, 0.0]])

CASES = {
    "S3 log, X of 3 columns": (lambda: S3.log(Q[0], Q[:, :3]), r"^X: expected shape \(\.\.\., 4\)"),
    "S3 log, base of 3": (lambda: S3.log(Q[0, :3], Q), r"^base: expected shape \(\.\.\., 4\)"),
    "S3 log, a scalar X": (lambda: S3.log(Q[0], 1.0), r"^X: expected shape \(\.\.\., 4\)"),
    "S3 exp, V of 4": (lambda: S3.exp(Q[0], np.zeros((2, 4))), r"^V: expected shape \(\.\.\., 3\)"),
    "S3 exp, base of 5": (lambda: S3.exp(np.ones(5), np.zeros(3)), r"^base: expected"),
    "S3 transport, V of 4": (lambda: S3.transport(Q[0], Q[1], np.zeros(4)), r"^V: expected"),
    "S3 transport, dst of 3": (lambda: S3.transport_matrix(Q[0], Q[1, :3]), r"^dst: expected"),
    "R3 log, X of 2": (lambda: Euclidean(3).log(np.zeros(3), np.zeros(2)), r"^X: expected"),
    "R3 exp, V of 4": (lambda: Euclidean(3).exp(np.zeros(3), np.zeros(4)), r"^V: expected"),
    "product log, X too wide": (
        lambda: M.log(P[0], np.c_[P, 0.0]),
        r"^X: expected shape \(\.\.\., 5\) \(points of Product\(Euclidean\(1\), UnitQuaternion",
    ),
    "product exp, V of 5": (lambda: M.exp(P[0], np.zeros(5)), r"^V: expected shape \(\.\.\., 4\)"),
    "product transport, src of 4": (
        lambda: M.transport(P[0, :4], P[0], np.zeros(4)),
        r"^src: expected shape \(\.\.\., 5\)",
    ),
}


@pytest.mark.parametrize("call, match", CASES.values(), ids=CASES.keys())
def test_a_point_or_tangent_vector_of_the_wrong_size_is_refused_naming_it(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_maps_still_broadcast_points_against_bases():
    # The models call log with (K, 1, D) bases against (1, N, D) points: shapes unchanged.
    bases = np.repeat(P, 3, axis=0)[:, None, :]
    V = M.log(bases, np.repeat(P, 4, axis=0)[None])
    assert V.shape == (3, 4, 4)
    np.testing.assert_allclose(M.exp(bases, V), np.broadcast_to(P, (3, 4, 5)), atol=1e-15)


NOT_UNIT = {
    "S3 log, X not unit": (lambda: S3.log(Q[0], 2.0 * Q), r"^X: row 0 has norm 2"),
    "S3 log, base not unit": (lambda: S3.log(0.5 * Q[0], Q), r"^base: row \(\) has norm 0\.5"),
    "S3 log, X NaN": (lambda: S3.log(Q[0], np.array([np.nan, 0, 0, 1.0])), r"^X: holds NaN"),
    "S3 exp, base not unit": (lambda: S3.exp(3.0 * Q[1], np.zeros(3)), r"^base: row \(\)"),
    "S3 transport, src zero": (lambda: S3.transport_matrix(0.0 * Q[0], Q[1]), r"^src: row"),
    "S3 transport, dst inf": (
        lambda: S3.transport(Q[0], np.array([np.inf, 0, 0, 0]), np.zeros(3)),
        r"^dst:",
    ),
    "product log, quaternion not unit": (
        lambda: M.log(P[0], np.array([0.5, 1.1, 0.0, 0.0, 0.0])),
        r"^X \(columns 1–4\): row \(\) has norm 1\.1",
    ),
}


@pytest.mark.parametrize("call, match", NOT_UNIT.values(), ids=NOT_UNIT.keys())
def test_a_quaternion_that_is_not_unit_or_not_finite_is_refused_naming_it(call, match):
    """log(g, 2q) was silently the log of q (the norm dropped) and NaN went through as NaN."""
    with pytest.raises(ValueError, match=match):
        call()


def test_a_quaternion_off_unit_by_rounding_is_taken_as_it_is():
    q = np.array([1.0 + 1e-9, 0.0, 0.0, 0.0])
    assert np.array_equal(S3.exp(q, np.zeros(3)), q)  # checked, not normalised
