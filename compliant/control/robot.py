"""The `RobotModel` protocol that every controller talks to, and small kinematic helpers.

Controllers never import a simulator (docs/architecture.md, layer "control"): the MuJoCo arm
(`compliant.sim.MujocoArm`) implements this protocol, and so can a user's real robot (a
Pinocchio model, a vendor SDK).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.linalg import lapack

from compliant.checks import as_float_array

_F64 = np.dtype(np.float64)


@runtime_checkable
class RobotModel(Protocol):
    """Rigid-body model of an n-joint arm, evaluated at a given configuration.

    All quantities in SI units and the robot's base frame; ``frame`` names a point of the
    robot ("flange" by default, "elbow", ...). Implementations may cache on ``q``: a
    controller calls several methods with the same state in one control step.
    """

    n_joints: int

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(q), (n, n) [kg m² for revolute joints], SPD."""
        ...

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques n(q, q̇) = C(q, q̇) q̇ + g(q), (n,) [N m].

        The inverse dynamics at zero acceleration: the robot obeys ``M q̈ + n = τ + τ_ext``.
        """
        ...

    def forward_kinematics(
        self, q: np.ndarray, frame: str = "flange"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and rotation matrix (3, 3) of ``frame`` in the base frame."""
        ...

    def jacobian(self, q: np.ndarray, frame: str = "flange") -> np.ndarray:
        """Geometric Jacobian of ``frame``, (6, n): linear velocity rows first, then angular.

        ``[v; ω] = J(q) q̇`` with v [m/s] the velocity of the frame's origin and ω [rad/s]
        the angular velocity, both in the base frame.
        """
        ...

    def jacobian_dot_qdot(self, q: np.ndarray, qd: np.ndarray, frame: str = "flange") -> np.ndarray:
        """``J̇(q, q̇) q̇``, (6,) [m/s², rad/s²]: the frame's acceleration at q̈ = 0."""
        ...


def check_robot(robot) -> RobotModel:
    """Check that ``robot`` has the methods of :class:`RobotModel`; return it."""
    missing = [
        name
        for name in (
            "mass_matrix",
            "bias",
            "forward_kinematics",
            "jacobian",
            "jacobian_dot_qdot",
        )
        if not callable(getattr(robot, name, None))
    ]
    if missing or not isinstance(getattr(robot, "n_joints", None), int | np.integer):
        what = ", ".join(missing) if missing else "an integer n_joints"
        raise TypeError(
            f"robot: expected a RobotModel (n_joints, mass_matrix, bias, forward_kinematics, "
            f"jacobian, jacobian_dot_qdot), {type(robot).__name__} lacks {what}"
        )
    return robot


def robot_dynamics(robot: RobotModel):
    """A function ``(q, qd, frame) → (x, R, J, M, n)``: what a compiled law reads each tick.

    The robot's own ``dynamics`` method when it has one (an optional fast path beyond the
    protocol: :meth:`compliant.sim.MujocoArm.dynamics` reads them from the simulation's step
    into preallocated arrays); otherwise the five protocol queries, as C-contiguous float64
    arrays: the frame's position (3,) [m] and rotation (3, 3), its Jacobian (6, n), M(q)
    (n, n) [kg m²] and the bias n(q, q̇) (n,) [N m].
    """
    fast = getattr(robot, "dynamics", None)
    if callable(fast):
        return fast

    def dynamics(q, qd, frame):
        x, R = robot.forward_kinematics(q, frame)
        return tuple(
            np.ascontiguousarray(a, dtype=float)
            for a in (x, R, robot.jacobian(q, frame), robot.mass_matrix(q), robot.bias(q, qd))
        )

    return dynamics


def check_rotation(name: str, R, tol: float = 1e-6) -> np.ndarray:
    """Check that ``R`` is a rotation matrix (3, 3): orthonormal with determinant +1."""
    R = as_float_array(name, R, shape=(3, 3))
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    if err > tol or np.linalg.det(R) <= 0.0:
        raise ValueError(
            f"{name}: expected a rotation matrix (orthonormal, det +1), got ‖RRᵀ − I‖ = {err:.2e}"
            f" and det = {np.linalg.det(R):.3f}"
        )
    return R


def orientation_error(R_d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector e (3,) [rad] of ``R_d Rᵀ``, in the base frame.

    ``exp([e]×) R = R_d``: e is the axis times the angle (in [0, π]) that turns the current
    orientation R into the desired one R_d about a base-frame axis, so a torque K e is a
    rotational spring pulling R towards R_d. Exact for any angle, not the small-angle
    approximation ``½ Σ rᵢ × r_dᵢ``, which weakens the spring past 90°.
    """
    # E = R_d Rᵀ, E_ij = (row i of R_d)·(row j of R), on Python floats (faster than numpy
    # at 3×3). sin θ · axis from its skew part, cos θ from its trace: atan2 is accurate at
    # any angle.
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = R_d.ravel().tolist()
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = R.ravel().tolist()
    e01 = a00 * b10 + a01 * b11 + a02 * b12
    e02 = a00 * b20 + a01 * b21 + a02 * b22
    e10 = a10 * b00 + a11 * b01 + a12 * b02
    e12 = a10 * b20 + a11 * b21 + a12 * b22
    e20 = a20 * b00 + a21 * b01 + a22 * b02
    e21 = a20 * b10 + a21 * b11 + a22 * b12
    trace = (a00 * b00 + a01 * b01 + a02 * b02) + (a10 * b10 + a11 * b11 + a12 * b12)
    trace += a20 * b20 + a21 * b21 + a22 * b22
    vx = 0.5 * (e21 - e12)
    vy = 0.5 * (e02 - e20)
    vz = 0.5 * (e10 - e01)
    c = 0.5 * (trace - 1.0)
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    if s < 1e-9:
        if c > 0.0:  # identity up to rounding: e ≈ the skew part itself
            return np.array([vx, vy, vz])
        # θ = π: the axis is the eigenvector of the symmetric part E = 2aaᵀ − I.
        E = R_d @ R.T
        w, V = np.linalg.eigh(0.5 * (E + E.T))
        return math.pi * V[:, int(np.argmax(w))]
    theta = math.atan2(s, c)
    k = theta / s
    return np.array([k * vx, k * vy, k * vz])


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """Rotation (3, 3) by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    a = as_float_array("axis", axis, shape=(3,))
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError("axis: expected a non-zero vector, got [0, 0, 0]")
    a = a / n
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def state_vector(name: str, value, n: int) -> np.ndarray:
    """``value`` as a float array (n,), checked for shape only (finiteness is checked later).

    The common case of the 1 kHz loop, a float64 array of the right shape, costs a few
    attribute look-ups instead of a full :func:`~compliant.checks.as_float_array`.
    """
    if value.__class__ is np.ndarray and value.dtype is _F64 and value.shape == (n,):
        return value
    return as_float_array(name, value, shape=(n,), finite=False)


def gain_matrix(name: str, value, d: int) -> np.ndarray:
    """``value`` as a float array (d, d), checked for shape only (see :func:`state_vector`)."""
    if value.__class__ is np.ndarray and value.dtype is _F64 and value.shape == (d, d):
        return value
    return as_float_array(name, value, shape=(d, d), finite=False)


def solve_spd(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve ``A X = B`` for a symmetric positive definite A by Cholesky (LAPACK ``dposv``).

    About 1 µs for 7×7, against 6–12 µs for ``numpy.linalg.solve`` (its per-call overhead
    dominates at this size). Falls back to least squares when A is singular to working
    precision (a kinematic singularity), so the caller gets a finite minimum-norm answer.
    """
    _, x, info = lapack.dposv(A, B)
    if info != 0:
        return np.linalg.lstsq(A, B, rcond=1e-12)[0]
    return x


def check_spd3(name: str, K, allow_semidefinite: bool = False, tol: float = 1e-9) -> bool:
    """Check that a (3, 3) matrix is symmetric positive (semi-)definite.

    Cheap enough for every 1 ms control step: Sylvester's criterion on Python floats
    (leading principal minors for definiteness; all principal minors for semidefiniteness)
    instead of an eigen-decomposition.

    Returns
    -------
    bool
        False if ``K`` holds NaN or inf (a command to refuse, not a malformed gain), True if
        it is finite and passes.

    Raises
    ------
    ValueError
        If ``K`` is finite but not symmetric or not positive (semi-)definite, naming
        ``name`` and its eigenvalues.
    """
    a, b, c, d, e, f, g, h, i = K.ravel().tolist()
    if not math.isfinite(a + b + c + d + e + f + g + h + i):
        return False
    # Asymmetry relative to the diagonal: the sum of |K − Kᵀ| entries against the sum of
    # |diagonal| entries (cheaper than the two maxima, within a factor 3 of them).
    if abs(b - d) + abs(c - g) + abs(f - h) > tol * (abs(a) + abs(e) + abs(i)) + 1e-12:
        asym = max(abs(b - d), abs(c - g), abs(f - h))
        raise ValueError(f"{name}: expected a symmetric matrix, got max |K − Kᵀ| = {asym:.3e}")
    m2 = a * e - b * b
    det = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
    if a > 0.0 and m2 > 0.0 and det > 0.0:  # definite, so semidefinite too
        return True
    if not allow_semidefinite:
        ok, want = False, "positive definite"
    else:
        # All principal minors ≥ 0, each with a tolerance in its own units (scale^order).
        scale = max(abs(a), abs(e), abs(i), 1e-300)
        t1, t2, t3 = tol * scale, tol * scale * scale, tol * scale**3
        ok = (
            a >= -t1
            and e >= -t1
            and i >= -t1
            and m2 >= -t2
            and a * i - c * c >= -t2
            and e * i - f * f >= -t2
            and det >= -t3
        )
        want = "positive semi-definite"
    if not ok:
        eig = np.linalg.eigvalsh(np.asarray(K))
        raise ValueError(f"{name}: expected a {want} matrix, got eigenvalues {np.round(eig, 6)}")
    return True
