"""Manifolds of the data: positions in R^d, orientations on the unit-quaternion sphere S³.

Each manifold maps its points (``dim`` ambient columns) to and from the tangent space at a
base point (``tangent_dim`` coordinates) and moves tangent vectors between tangent spaces by
parallel transport. Models estimate means and covariances through these maps: a covariance
lives in the tangent space at its mean, and moves to another tangent space by parallel
transport (Zeestraten et al. 2017; Calinon 2020).

Unit quaternions are scalar-first, ``[w, x, y, z]`` (MuJoCo's order), and q and −q are one
rotation: every map here takes the shorter way (the sign of ``X`` that makes its dot product
with the base non-negative), so ``log`` is continuous across ±q.

The tangent coordinates of :class:`UnitQuaternion` at a base g are the **rotation vector of
q ⊗ g*, in the base (world) frame, in radians**: ``log(g, q) = θ n`` for ``q = R(θ, n) g``.
That is the sphere's Riemannian log scaled by 2 (the sphere's geodesic angle is half the
rotation angle), so the metric is 4× the sphere's: geodesics and parallel transport are the
sphere's, and a tangent vector is an angular displacement, so that a covariance of it is in
rad² and a stiffness on it in N·m/rad. For ``q(t)`` with angular velocity ω in the base frame
(q̇ = ½ (0, ω) ⊗ q), ``log(q(t), q(t + dt)) = ω dt + O(dt²)``.

References
----------
Zeestraten, M. J. A., Havoutis, I., Silvério, J., Calinon, S., & Caldwell, D. G. (2017). An
approach for imitation learning on Riemannian manifolds. IEEE Robotics and Automation Letters
2(3), 1240–1247.
Calinon, S. (2020). Gaussians on Riemannian manifolds: applications for robot learning and
adaptive control. IEEE Robotics and Automation Magazine 27(2), 33–45.
Absil, P.-A., Mahony, R., & Sepulchre, R. (2008). Optimization Algorithms on Matrix Manifolds.
Princeton University Press (the sphere's exponential map and parallel transport, §4–5, §8).
"""

from __future__ import annotations

import numpy as np

from compliant.checks import as_float_array

#: Largest | ‖q‖ − 1 | accepted for a unit quaternion at the public boundary.
UNIT_TOL = 1e-6
#: Below this angle [rad] the series of sin(x)/x is used (its error is then below 1e-17).
_SMALL = 1e-8


# ----------------------------------------------------------------------- quaternion algebra
def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton products p ⊗ q of quaternions (..., 4), w first; broadcasts."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """q* (..., 4): the inverse of a unit quaternion."""
    out = np.array(q, dtype=float, copy=True)
    out[..., 1:] *= -1.0
    return out


def left_matrix(q: np.ndarray) -> np.ndarray:
    """L(q) (..., 4, 4) with ``L(q) p = q ⊗ p``: the 4×4 block by which a frame's rotation acts
    on a quaternion column (orthogonal for a unit q)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    rows = [
        [w, -x, -y, -z],
        [x, w, -z, y],
        [y, z, w, -x],
        [z, -y, x, w],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_exp(v: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of rotation vectors ``v`` (..., 3) [rad]: rotation by ‖v‖
    about v/‖v‖, w ≥ 0 for ‖v‖ ≤ π."""
    v = np.asarray(v, dtype=float)
    half = 0.5 * np.linalg.norm(v, axis=-1)
    # sin(h)/h → 1 − h²/6 near 0 (no 0/0)
    small = half < _SMALL
    safe = np.where(small, 1.0, half)
    scale = np.where(small, 1.0 - half * half / 6.0, np.sin(safe) / safe)
    return np.concatenate([np.cos(half)[..., None], (0.5 * scale)[..., None] * v], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] of unit quaternions (..., 4), the shorter way: angle in
    [0, π] whatever the sign of q."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    half = np.arctan2(s, q[..., 0])  # in [0, π/2]: well conditioned at both ends
    small = s < _SMALL
    safe = np.where(small, 1.0, s)
    # 2·half/s → 2/w (1 + s²/(3w²)) near s = 0
    factor = np.where(
        small, 2.0 / q[..., 0] * (1.0 + s * s / (3.0 * q[..., 0] ** 2)), 2.0 * half / safe
    )
    return factor[..., None] * q[..., 1:]


def quat_log_continuous(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] of unit quaternions (..., 4) taken **with their sign**:
    angle ``2 atan2(‖v‖, w)`` in [0, 2π], not the shorter way.

    ``quat_exp`` inverts it for angles below 2π (sign included: ``quat_exp(quat_log_continuous
    (q)) = q``), so along a path made sign-continuous (:func:`continuous_signs`) it is
    continuous through a rotation by π, where :func:`quat_log` jumps from θ n to −(2π − θ) n.
    At q = −1 (a full turn) the axis is undefined and 0 is returned.
    """
    q = np.asarray(q, dtype=float)
    w = q[..., 0]
    s = np.linalg.norm(q[..., 1:], axis=-1)
    half = np.arctan2(s, w)  # in [0, π]
    small = (s < _SMALL) & (w > 0.0)
    safe = np.where(s == 0.0, 1.0, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        series = 2.0 / w * (1.0 + s * s / (3.0 * w * w))
    factor = np.where(small, series, 2.0 * half / safe)
    return factor[..., None] * q[..., 1:]


def _jacobian_coefficients(v: np.ndarray):
    """θ = ‖v‖ and the coefficients a = (1 − cos θ)/θ², b = (θ − sin θ)/θ³ of the right
    Jacobian, and a'(θ)/θ, b'(θ)/θ of its rate; series below θ = 0.05 (no cancellation)."""
    th2 = np.sum(v * v, axis=-1)
    th = np.sqrt(th2)
    small = th < 0.05
    t = np.where(small, 1.0, th)
    t2 = t * t
    sn, cs = np.sin(t), np.cos(t)
    half = np.sin(0.5 * t) / t
    a = np.where(small, 0.5 - th2 / 24.0 + th2 * th2 / 720.0, 2.0 * half * half)
    b = np.where(small, 1 / 6 - th2 / 120.0 + th2 * th2 / 5040.0, (t - sn) / (t2 * t))
    da = np.where(
        small, -1 / 12 + th2 / 180.0 - th2 * th2 / 6720.0, (t * sn - 2.0 * (1.0 - cs)) / (t2 * t2)
    )
    db = np.where(
        small,
        -1 / 60 + th2 / 1260.0 - th2 * th2 / 60480.0,
        (t * (1.0 - cs) - 3.0 * (t - sn)) / (t2 * t2 * t),
    )
    return th, a, b, da, db


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(v, -1, 0)
    o = np.zeros_like(x)
    return np.stack(
        [np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2
    )


def right_jacobian(v: np.ndarray) -> np.ndarray:
    """The right Jacobian J_r(v) (..., 3, 3) of the rotation-vector exponential:
    ``Exp(v + δ) = Exp(v) ⊗ Exp(J_r(v) δ) + O(δ²)``, so the body angular velocity of
    ``Exp(v(t))`` is ``J_r(v) v̇``.

    ``J_r(v) = I − (1 − cos θ)/θ² [v]× + (θ − sin θ)/θ³ [v]×²`` (θ = ‖v‖; Chirikjian 2012,
    *Stochastic Models, Information Theory, and Lie Groups* vol. 2, §10.6.2); J_l(v) = J_r(−v).
    """
    v = np.asarray(v, dtype=float)
    _, a, b, _, _ = _jacobian_coefficients(v)
    E = _skew(v)
    return np.eye(3) - a[..., None, None] * E + b[..., None, None] * (E @ E)


def right_jacobian_inverse(v: np.ndarray) -> np.ndarray:
    """J_r(v)⁻¹ (..., 3, 3) for ‖v‖ < 2π (singular at 2π):
    ``I + ½ [v]× + (1/θ² − (1 + cos θ)/(2θ sin θ)) [v]×²``."""
    v = np.asarray(v, dtype=float)
    th2 = np.sum(v * v, axis=-1)
    th = np.sqrt(th2)
    small = th < 0.05
    t = np.where(small, 1.0, th)
    c = np.where(
        small,
        1 / 12 + th2 / 720.0 + th2 * th2 / 30240.0,
        1.0 / (t * t) - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)),
    )
    E = _skew(v)
    return np.eye(3) + 0.5 * E + c[..., None, None] * (E @ E)


def right_jacobian_rate(v: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """``(d/dt J_r(v(t))) v̇`` (..., 3) for ``v̇ = dv``: the term that turns the rotation
    vector's second derivative into an angular acceleration,
    ``d/dt (J_r(v) v̇) = J_r(v) v̈ + right_jacobian_rate(v, v̇)``.

    With c = v × v̇ and θ̇ θ = v·v̇: ``−(a'/θ)(v·v̇) c + (b'/θ)(v·v̇) v × c + b v̇ × c`` (the
    terms of d/dt of J_r's coefficients and of [v]×²; [v̇]× v̇ = 0).
    """
    v, dv = np.broadcast_arrays(np.asarray(v, dtype=float), np.asarray(dv, dtype=float))
    _, _, b, da, db = _jacobian_coefficients(v)
    c = np.cross(v, dv)
    vv = np.sum(v * dv, axis=-1)[..., None]
    return (
        -da[..., None] * vv * c
        + db[..., None] * vv * np.cross(v, c)
        + b[..., None] * np.cross(dv, c)
    )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4), w first."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w ≥ 0, of rotation matrices (..., 3, 3).

    The largest of the four candidates 4w², 4x², 4y², 4z² is taken as pivot, so no branch
    divides by a small number (Shepperd 1978).
    """
    R = np.asarray(R, dtype=float)
    t = np.stack(
        [
            1 + R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2],
            1 + R[..., 0, 0] - R[..., 1, 1] - R[..., 2, 2],
            1 - R[..., 0, 0] + R[..., 1, 1] - R[..., 2, 2],
            1 - R[..., 0, 0] - R[..., 1, 1] + R[..., 2, 2],
        ],
        axis=-1,
    )
    pivot = np.argmax(t, axis=-1)
    d21, d02, d10 = (
        R[..., 2, 1] - R[..., 1, 2],
        R[..., 0, 2] - R[..., 2, 0],
        R[..., 1, 0] - R[..., 0, 1],
    )
    s01, s02, s12 = (
        R[..., 0, 1] + R[..., 1, 0],
        R[..., 0, 2] + R[..., 2, 0],
        R[..., 1, 2] + R[..., 2, 1],
    )
    cand = np.stack(
        [
            np.stack([t[..., 0], d21, d02, d10], axis=-1),
            np.stack([d21, t[..., 1], s01, s02], axis=-1),
            np.stack([d02, s01, t[..., 2], s12], axis=-1),
            np.stack([d10, s02, s12, t[..., 3]], axis=-1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(cand, pivot[..., None, None], axis=-2)[..., 0, :]
    # The norm summed element by element, left to right (not np.linalg.norm's reduction, whose
    # order is NumPy's to choose): data.frame.pose_frames repeats these operations on Python
    # floats and must give the same bits.
    w, x, y, z = np.moveaxis(q, -1, 0)
    q = q / np.sqrt(w * w + x * x + y * y + z * z)[..., None]
    return np.where(q[..., :1] < 0.0, -q, q)


def check_unit_quaternions(name: str, Q, tol: float = UNIT_TOL) -> np.ndarray:
    """``Q`` as a float array (..., 4) of unit quaternions, refused (naming ``name`` and the
    first bad row) where a norm is off 1 by more than ``tol`` or a value is not finite."""
    Q = as_float_array(name, Q)
    if Q.ndim == 0 or Q.shape[-1] != 4:
        raise ValueError(
            f"{name}: expected quaternions of shape (..., 4) [w, x, y, z], got {Q.shape}"
        )
    err = np.abs(np.linalg.norm(Q, axis=-1) - 1.0)
    if np.any(err > tol):
        bad = np.unravel_index(int(np.argmax(err > tol)), err.shape)
        row = bad[0] if len(bad) == 1 else tuple(int(i) for i in bad)
        raise ValueError(
            f"{name}: row {row} has norm {np.linalg.norm(Q[bad]):.9g}, expected a unit "
            f"quaternion (|‖q‖ − 1| ≤ {tol:g})"
        )
    return Q


def continuous_signs(Q: np.ndarray) -> tuple[np.ndarray, int]:
    """Quaternions (N, 4) with each sign chosen so that q_t · q_{t−1} ≥ 0 (the rotations
    unchanged; the first sample keeps its sign), and how many signs were changed."""
    Q = np.array(Q, dtype=float, copy=True)
    if len(Q) < 2:
        return Q, 0
    flips = np.sum(Q[1:] * Q[:-1], axis=-1) < 0.0
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    return Q * sign[:, None], int(np.count_nonzero(sign < 0))


def angular_velocity(t: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Angular velocities ω (N, 3) [rad/s] in the base frame of unit quaternions Q (N, 4)
    sampled at times t (N,), by second-order finite differences in the tangent space.

    At each sample i the neighbours are read in the chart at q_i, r(s) = log(q_i, q(s))
    (the base-frame rotation vector of q(s) ⊗ q_i*, :meth:`UnitQuaternion.log`). That chart
    has r(t_i) = 0 and dr/ds(t_i) = ω(t_i) exactly (q̇ = ½ (0, ω) ⊗ q), so ω_i is the
    derivative of r at t_i by the three-point formulas ``np.gradient(..., edge_order=2)``
    uses for non-uniform steps: with h₁ = t_i − t_{i−1}, h₂ = t_{i+1} − t_i,

        ω_i = −h₂ / (h₁ (h₁ + h₂)) log(q_i, q_{i−1}) + h₁ / (h₂ (h₁ + h₂)) log(q_i, q_{i+1}),

    and one-sided at the two ends (in the chart at q_0 and at q_{N−1}, from the next two
    samples). Each formula is exact when r is quadratic in s — a rotation about a fixed axis
    whose angle is quadratic in time — and its error is O(h₁ h₂) otherwise. The log takes the
    shorter way, so the signs of Q do not matter; the samples must be dense enough that the
    rotation between two neighbours (two at the ends) stays below π.

    Raises
    ------
    ValueError
        ``t``: fewer than 3 samples, not one per row of ``Q``, or not finite and strictly
        increasing.
    """
    t = np.asarray(t, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if t.ndim != 1 or t.size < 3 or Q.shape != (t.size, 4):
        raise ValueError(
            f"t: expected at least 3 time steps, one per quaternion of Q (N, 4); got t "
            f"{t.shape} and Q {Q.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0)):
        raise ValueError("t: expected finite, strictly increasing times [s]")
    S3 = UnitQuaternion()
    h1, h2 = np.diff(t)[:-1, None], np.diff(t)[1:, None]  # around each interior sample
    before, after = S3.log(Q[1:-1], Q[:-2]), S3.log(Q[1:-1], Q[2:])
    inner = -h2 / (h1 * (h1 + h2)) * before + h1 / (h2 * (h1 + h2)) * after
    a, b = h1[0], h2[0]  # t_1 − t_0, t_2 − t_1
    first = (a + b) / (a * b) * S3.log(Q[0], Q[1]) - a / (b * (a + b)) * S3.log(Q[0], Q[2])
    a, b = h1[-1], h2[-1]  # t_{N−2} − t_{N−3}, t_{N−1} − t_{N−2}
    last = b / (a * (a + b)) * S3.log(Q[-1], Q[-3]) - (a + b) / (a * b) * S3.log(Q[-1], Q[-2])
    return np.concatenate([first[None], inner, last[None]])


# ------------------------------------------------------------------------------- manifolds
def _with_width(name: str, values, width: int, what: str) -> np.ndarray:
    """``values`` as floats whose last axis has ``width`` entries, else a ValueError naming
    ``name`` (a point or tangent vector of the wrong size was silently sliced or broadcast)."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 0 or values.shape[-1] != width:
        raise ValueError(f"{name}: expected shape (..., {width}) ({what}), got {values.shape}")
    return values


def _unit(name: str, Q: np.ndarray) -> np.ndarray:
    """``Q`` (..., 4) as it is when every row is a finite unit quaternion, else the ValueError
    of :func:`check_unit_quaternions` naming ``name`` and the row (one cheap test first: the
    maps are called in the models' inner loops)."""
    sq = np.einsum("...i,...i->...", Q, Q)
    if not np.all(np.abs(sq - 1.0) <= 2.0 * UNIT_TOL):  # NaN and inf fail it too
        check_unit_quaternions(name, Q)
    return Q


def _finite(name: str, V: np.ndarray) -> np.ndarray:
    """``V`` as it is when finite, else the ValueError of ``as_float_array`` naming ``name``."""
    if not np.all(np.isfinite(V)):
        as_float_array(name, V)
    return V


class Euclidean:
    """R^d: ``log(b, x) = x − b``, ``exp(b, v) = b + v``, transport the identity."""

    def __init__(self, d: int):
        if not (isinstance(d, int | np.integer) and d >= 1):
            raise ValueError(f"d: expected a positive integer, got {d!r}")
        self.dim = self.tangent_dim = int(d)

    def __repr__(self) -> str:
        return f"Euclidean({self.dim})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Euclidean) and other.dim == self.dim

    def log(self, base: np.ndarray, X: np.ndarray) -> np.ndarray:
        what = f"points of R^{self.dim}"
        return _with_width("X", X, self.dim, what) - _with_width("base", base, self.dim, what)

    def exp(self, base: np.ndarray, V: np.ndarray) -> np.ndarray:
        return _with_width("base", base, self.dim, f"points of R^{self.dim}") + _with_width(
            "V", V, self.dim, f"tangent vectors of R^{self.dim}"
        )

    def transport(self, src: np.ndarray, dst: np.ndarray, V: np.ndarray) -> np.ndarray:
        return np.asarray(V, dtype=float)

    def transport_matrix(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """The transport's matrix (..., d, d): the identity."""
        shape = np.broadcast_shapes(np.shape(src)[:-1], np.shape(dst)[:-1])
        return np.broadcast_to(np.eye(self.dim), (*shape, self.dim, self.dim)).copy()

    # A Product's factors, its points checked (the same maps: R^d has nothing more to check).
    _log, _exp, _transport_matrix = log, exp, transport_matrix

    def project(self, X: np.ndarray) -> np.ndarray:
        return np.asarray(X, dtype=float)

    def canonical(self, X: np.ndarray) -> np.ndarray:
        """The points themselves (one representative each already)."""
        return np.asarray(X, dtype=float)

    @property
    def token(self) -> str:
        """``"R<d>"``, how files name this factor (:func:`manifold_spec`)."""
        return f"R{self.dim}"


class UnitQuaternion:
    """S³ with q ≡ −q (rotations), w-first; tangent coordinates are rotation vectors in the
    base frame [rad] (module notes).

    ``log(g, q) = rotvec(q ⊗ g*)`` (shorter way), ``exp(g, v) = Exp(v) ⊗ g``, and the
    transport from g to h is the sphere's along the shorter geodesic,
    ``P(u) = u − ⟨h, u⟩/(1 + ⟨g, h⟩) (g + h)`` on the embedded tangent vector u (Absil et al.
    2008), which keeps inner products.
    """

    dim = 4
    tangent_dim = 3

    def __repr__(self) -> str:
        return "UnitQuaternion()"

    def __eq__(self, other) -> bool:
        return isinstance(other, UnitQuaternion)

    def log(self, base: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Rotation vectors (..., 3) [rad] of X ⊗ base*, in the base frame (``base`` and
        ``X`` finite unit quaternions, within :data:`UNIT_TOL`, else a ValueError naming it)."""
        X = _unit("X", _with_width("X", X, 4, "quaternions [w, x, y, z]"))
        base = _unit("base", _with_width("base", base, 4, "quaternions [w, x, y, z]"))
        return self._log(base, X)

    @staticmethod
    def _log(base: np.ndarray, X: np.ndarray) -> np.ndarray:
        """:meth:`log` of points already checked (a :class:`Product`'s)."""
        return quat_log(quat_multiply(X, quat_conjugate(base)))

    def exp(self, base: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Exp(V) ⊗ base (..., 4), with the sign of ``base``'s side (continuous in V)."""
        V = _finite("V", _with_width("V", V, 3, "rotation vectors [rad]"))
        base = _unit("base", _with_width("base", base, 4, "quaternions [w, x, y, z]"))
        return self._exp(base, V)

    @staticmethod
    def _exp(base: np.ndarray, V: np.ndarray) -> np.ndarray:
        """:meth:`exp` of a point already checked."""
        return quat_multiply(quat_exp(V), base)

    def transport_matrix(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """The parallel transport's matrix (..., 3, 3) from T_src to T_dst in rotation-vector
        coordinates (orthogonal; the identity when src ≡ dst).

        In these coordinates the sphere's transport along the shorter geodesic is the rotation
        by **half** the relative rotation r = dst ⊗ src* (w ≥ 0):
        ``T = r_w I + [r_v]× + r_v r_vᵀ / (1 + r_w)`` — Rodrigues' formula for the angle θ/2
        of r, from ``P(u) = u − ⟨h, u⟩/(1 + ⟨g, h⟩)(g + h)`` with u = ½ (0, e) ⊗ g (class notes;
        a test checks it against that embedded formula).
        """
        src = _unit("src", _with_width("src", src, 4, "quaternions [w, x, y, z]"))
        dst = _unit("dst", _with_width("dst", dst, 4, "quaternions [w, x, y, z]"))
        return self._transport_matrix(src, dst)

    @staticmethod
    def _transport_matrix(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """:meth:`transport_matrix` of points already checked."""
        r = quat_multiply(dst, quat_conjugate(src))
        r = np.where(r[..., :1] < 0.0, -r, r)  # the shorter way
        w, x, y, z = np.moveaxis(r, -1, 0)
        c = 1.0 / (1.0 + w)
        rows = [
            [w + c * x * x, c * x * y - z, c * x * z + y],
            [c * x * y + z, w + c * y * y, c * y * z - x],
            [c * x * z - y, c * y * z + x, w + c * z * z],
        ]
        return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)

    def transport(self, src: np.ndarray, dst: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Tangent vectors V (..., 3) at ``src`` moved to ``dst``."""
        V = _finite("V", _with_width("V", V, 3, "rotation vectors [rad]"))
        return (self.transport_matrix(src, dst) @ V[..., None])[..., 0]

    def project(self, X: np.ndarray) -> np.ndarray:
        """Points normalised to the unit sphere (against the drift of rounding)."""
        X = np.asarray(X, dtype=float)
        return X / np.linalg.norm(X, axis=-1, keepdims=True)

    def canonical(self, X: np.ndarray) -> np.ndarray:
        """Each quaternion's representative with w ≥ 0 (the same rotations): a model's means
        then do not depend on the signs of the data it was fitted to."""
        X = np.asarray(X, dtype=float)
        return np.where(X[..., :1] < 0.0, -X, X)

    token = "S3"


class Product:
    """The product M₁ × M₂ × …: ambient columns and tangent coordinates side by side.

    ``Product(Euclidean(1), Euclidean(3), UnitQuaternion())`` is time, position and
    orientation: ``dim`` 8, ``tangent_dim`` 7.
    """

    def __init__(self, *manifolds):
        if not manifolds:
            raise ValueError("manifolds: expected at least one manifold")
        for i, m in enumerate(manifolds):
            if not hasattr(m, "tangent_dim") or isinstance(m, Product):
                raise TypeError(
                    f"manifolds[{i}]: expected Euclidean or UnitQuaternion, got {type(m).__name__}"
                )
        self.manifolds = tuple(manifolds)
        self.dim = sum(m.dim for m in manifolds)
        self.tangent_dim = sum(m.tangent_dim for m in manifolds)
        a = np.cumsum([0] + [m.dim for m in manifolds])
        t = np.cumsum([0] + [m.tangent_dim for m in manifolds])
        self.ambient_slices = tuple(slice(a[i], a[i + 1]) for i in range(len(manifolds)))
        self.tangent_slices = tuple(slice(t[i], t[i + 1]) for i in range(len(manifolds)))

    def __repr__(self) -> str:
        return "Product(" + ", ".join(repr(m) for m in self.manifolds) + ")"

    def __eq__(self, other) -> bool:
        return isinstance(other, Product) and other.manifolds == self.manifolds

    @property
    def is_euclidean(self) -> bool:
        return all(isinstance(m, Euclidean) for m in self.manifolds)

    def _points(self, name: str, X) -> np.ndarray:
        """``X`` (..., dim) checked: its width, and each quaternion block finite and unit
        (refused naming ``name`` and the block's columns)."""
        X = _with_width(name, X, self.dim, f"points of {self!r}")
        for a, _ in self.quaternion_blocks:
            _unit(f"{name} (columns {a.start}–{a.stop - 1})", X[..., a])
        return X

    def log(self, base: np.ndarray, X: np.ndarray) -> np.ndarray:
        base, X = self._points("base", base), self._points("X", X)
        parts = [
            m._log(base[..., a], X[..., a])
            for m, a in zip(self.manifolds, self.ambient_slices, strict=True)
        ]
        return _side_by_side(parts)

    def exp(self, base: np.ndarray, V: np.ndarray) -> np.ndarray:
        base = self._points("base", base)
        V = _finite("V", _with_width("V", V, self.tangent_dim, f"tangent vectors of {self!r}"))
        parts = [
            m._exp(base[..., a], V[..., t])
            for m, a, t in zip(
                self.manifolds, self.ambient_slices, self.tangent_slices, strict=True
            )
        ]
        return _side_by_side(parts)

    def transport_matrix(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Block-diagonal (..., t, t) of the factors' transport matrices."""
        src, dst = self._points("src", src), self._points("dst", dst)
        shape = np.broadcast_shapes(src.shape[:-1], dst.shape[:-1])
        out = np.zeros((*shape, self.tangent_dim, self.tangent_dim))
        for m, a, t in zip(self.manifolds, self.ambient_slices, self.tangent_slices, strict=True):
            out[..., t, t] = m._transport_matrix(src[..., a], dst[..., a])
        return out

    def transport(self, src: np.ndarray, dst: np.ndarray, V: np.ndarray) -> np.ndarray:
        V = _finite("V", _with_width("V", V, self.tangent_dim, f"tangent vectors of {self!r}"))
        return (self.transport_matrix(src, dst) @ V[..., None])[..., 0]

    def project(self, X: np.ndarray) -> np.ndarray:
        X = np.array(X, dtype=float, copy=True)
        for m, a in zip(self.manifolds, self.ambient_slices, strict=True):
            X[..., a] = m.project(X[..., a])
        return X

    def canonical(self, X: np.ndarray) -> np.ndarray:
        """Every factor's representative (quaternions with w ≥ 0), (..., dim)."""
        X = np.array(X, dtype=float, copy=True)
        for m, a in zip(self.manifolds, self.ambient_slices, strict=True):
            X[..., a] = m.canonical(X[..., a])
        return X

    @property
    def quaternion_blocks(self) -> tuple[tuple[slice, slice], ...]:
        """(ambient slice, tangent slice) of every :class:`UnitQuaternion` factor."""
        return tuple(
            (a, t)
            for m, a, t in zip(
                self.manifolds, self.ambient_slices, self.tangent_slices, strict=True
            )
            if isinstance(m, UnitQuaternion)
        )

    def tangent_index(self) -> np.ndarray:
        """For each ambient column, the tangent coordinate it maps to (dim,): a Euclidean
        column its own, a quaternion column −1 (its block maps to three coordinates)."""
        out = np.full(self.dim, -1)
        for m, a, t in zip(self.manifolds, self.ambient_slices, self.tangent_slices, strict=True):
            if isinstance(m, Euclidean):
                out[a] = np.arange(t.start, t.stop)
        return out

    def select(self, dims, name: str = "dims") -> tuple[Product, np.ndarray]:
        """The sub-manifold of the ambient columns ``dims`` and its tangent coordinates.

        Parameters
        ----------
        dims : sequence of int
            Distinct ambient column indices; a quaternion's four columns all or none, in
            their order and side by side.
        name : str
            Names the argument in errors.

        Returns
        -------
        sub : Product
            The columns' manifold, in the order of ``dims`` (Euclidean columns side by side
            join one Euclidean factor).
        tangent : ndarray of int, shape (sub.tangent_dim,)
            Their tangent coordinates in this manifold, in the same order.

        Raises
        ------
        ValueError
            ``name``: part of a quaternion's columns, or its columns out of order.
        """
        dims = [int(d) for d in np.atleast_1d(dims)]
        euclid = self.tangent_index()
        factors: list = []
        tangent: list[int] = []
        i = 0
        while i < len(dims):
            d = dims[i]
            if euclid[d] >= 0:
                if factors and isinstance(factors[-1], Euclidean):
                    factors[-1] = Euclidean(factors[-1].dim + 1)
                else:
                    factors.append(Euclidean(1))
                tangent.append(int(euclid[d]))
                i += 1
                continue
            a, t = next((a, t) for a, t in self.quaternion_blocks if a.start <= d < a.stop)
            if dims[i : i + 4] != list(range(a.start, a.stop)):
                raise ValueError(
                    f"{name}: a quaternion's columns {a.start}–{a.stop - 1} must be taken all "
                    f"four, in order, side by side; got {dims}"
                )
            factors.append(UnitQuaternion())
            tangent.extend(range(t.start, t.stop))
            i += 4
        return Product(*factors), np.array(tangent, dtype=int)

    def check_points(self, name: str, X) -> np.ndarray:
        """``X`` (..., dim) as floats with its quaternion columns checked unit (refused naming
        ``name``, the columns and the row) and normalised against rounding."""
        X = as_float_array(name, X)
        if X.ndim == 0 or X.shape[-1] != self.dim:
            raise ValueError(
                f"{name}: expected {self.dim} columns for {self!r}, got shape {X.shape}"
            )
        blocks = self.quaternion_blocks
        if not blocks:
            return X
        X = X.copy()
        for a, _ in blocks:
            check_unit_quaternions(f"{name} (columns {a.start}–{a.stop - 1})", X[..., a])
            X[..., a] = X[..., a] / np.linalg.norm(X[..., a], axis=-1, keepdims=True)
        return X


def _side_by_side(parts: list[np.ndarray]) -> np.ndarray:
    """Blocks (..., k_i) broadcast over their leading axes and joined along the last."""
    shape = np.broadcast_shapes(*(p.shape[:-1] for p in parts))
    return np.concatenate([np.broadcast_to(p, (*shape, p.shape[-1])) for p in parts], axis=-1)


def manifold_spec(manifold) -> list[str]:
    """How files write a manifold: one token per factor, ``"R<d>"`` or ``"S3"``."""
    return [m.token for m in as_product(manifold).manifolds]


def manifold_from_spec(spec, name: str = "manifold") -> Product:
    """The :class:`Product` that :func:`manifold_spec` wrote; ``ValueError`` naming ``name``
    for anything else."""
    if not isinstance(spec, list) or not spec:
        raise ValueError(f"{name}: expected a non-empty list of factors, got {spec!r}")
    factors = []
    for token in spec:
        if token == "S3":
            factors.append(UnitQuaternion())
        elif (
            isinstance(token, str)
            and token[:1] == "R"
            and token[1:].isascii()
            and token[1:].isdigit()
            and token[1] != "0"
        ):
            factors.append(Euclidean(int(token[1:])))
        else:
            raise ValueError(f"{name}: unknown factor {token!r} (expected 'R<d>' or 'S3')")
        if factors[-1].dim > 100_000:
            raise ValueError(f"{name}: factor {token!r} is implausibly large")
    return Product(*factors)


def as_product(manifold, dim: int | None = None) -> Product:
    """``manifold`` as a :class:`Product` (a single factor wrapped); ``None`` → R^dim."""
    if manifold is None:
        if dim is None:
            raise ValueError("dim: needed when manifold is None")
        return Product(Euclidean(dim))
    if isinstance(manifold, Product):
        return manifold
    if isinstance(manifold, Euclidean | UnitQuaternion):
        return Product(manifold)
    raise TypeError(
        f"manifold: expected Euclidean, UnitQuaternion or Product, got {type(manifold).__name__}"
    )


def chordal_mean(manifold, X: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """A cheap start for :func:`weighted_mean`: the weighted extrinsic (chordal) mean.

    Euclidean factors: the weighted mean (already the Fréchet mean). Quaternion factors: each
    sample's sign aligned with the sample of largest weight, the weighted sum normalised — the
    Fréchet mean to third order in the samples' spread, and independent of their signs.

    Parameters
    ----------
    X : ndarray, shape (..., N, dim)
    weights : ndarray, shape (..., N)
        Non-negative, a positive sum per batch (not checked here).

    Returns
    -------
    ndarray, shape (..., dim)
    """
    M = as_product(manifold, np.shape(X)[-1])
    X = np.asarray(X, dtype=float)
    w = np.asarray(weights, dtype=float)
    w = w / w.sum(axis=-1, keepdims=True)
    mean = (w[..., None, :] @ X)[..., 0, :]
    blocks = M.quaternion_blocks
    if not blocks:
        return mean
    lead = np.broadcast_shapes(X.shape[:-2], w.shape[:-1])
    Xb = np.broadcast_to(X, (*lead, *X.shape[-2:]))
    heaviest = np.argmax(np.broadcast_to(w, (*lead, w.shape[-1])), axis=-1)[..., None, None]
    for a, _ in blocks:
        Q = Xb[..., a]
        ref = np.take_along_axis(Q, heaviest, axis=-2)  # (..., 1, 4)
        sign = np.where(np.sum(Q * ref, axis=-1) < 0.0, -1.0, 1.0)
        q = ((w * sign)[..., None, :] @ Q)[..., 0, :]
        mean[..., a] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return mean


def weighted_mean(
    manifold,
    X: np.ndarray,
    weights: np.ndarray,
    base: np.ndarray | None = None,
    max_iter: int = 50,
    tol: float = 1e-12,
) -> np.ndarray:
    """The weighted Fréchet mean of points X (N, dim) by Gauss–Newton in the tangent space:
    μ ← exp_μ(Σ w_i log_μ(x_i) / Σ w_i) until the step is below ``tol`` (tangent units).

    Batched: X (..., N, dim), weights (..., N) and base (..., dim) broadcast over their
    leading axes, and the result is (..., dim); the iteration stops when every batch's step is
    below ``tol``.

    ``base`` starts the iteration (default: the point of largest weight). Euclidean factors
    converge in one step (their mean); the iteration's fixed point is where the weighted
    tangent residuals sum to zero (Pennec 2006; Zeestraten et al. 2017, Eq. 5).

    Raises
    ------
    ValueError
        ``weights``: negative, or summing to zero.
    """
    M = as_product(manifold, np.shape(X)[-1])
    X = np.asarray(X, dtype=float)
    w = np.asarray(weights, dtype=float)
    total = w.sum(axis=-1, keepdims=True)
    if np.any(w < 0) or not np.all(total > 0):
        raise ValueError("weights: expected non-negative weights with a positive sum")
    w = w / total
    if base is None:
        lead = np.broadcast_shapes(X.shape[:-2], w.shape[:-1])
        Xb = np.broadcast_to(X, (*lead, *X.shape[-2:]))
        first = np.argmax(np.broadcast_to(w, (*lead, w.shape[-1])), axis=-1)
        mu = np.take_along_axis(Xb, first[..., None, None], axis=-2)[..., 0, :]
    else:
        mu = np.asarray(base, dtype=float)
    for _ in range(max_iter):
        step = (w[..., None, :] @ M.log(mu[..., None, :], X))[..., 0, :]
        mu = M.project(M.exp(mu, step))
        if np.max(np.linalg.norm(step, axis=-1)) <= tol:
            break
    return mu
