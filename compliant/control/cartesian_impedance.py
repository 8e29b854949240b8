"""Cartesian impedance control with a time-varying full stiffness (report §2.3, Eq. 21–22).

``τ = Jᵀ F + n(q, q̇) + τ_ns`` with the wrench ``F = [K (x_d − x) + D (ẋ_d − ẋ);
K_r e_R − D_r ω]``: the translational stiffness K and damping D are full 3×3 matrices that may
change every step (the learned state-dependent stiffness of Eq. 18 and its damping), the
orientation is held by a constant rotational impedance (K_r, D_r), and τ_ns is a joint-space
posture impedance projected into the null space of the task so that the redundant 7-joint arm
does not drift in its self-motion.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from compliant.checks import as_float_array, check_choice, check_positive
from compliant.control.robot import (
    RobotModel,
    check_robot,
    check_rotation,
    check_spd3,
    gain_matrix,
    orientation_error,
    solve_spd,
    state_vector,
)

# Computed-torque hold used when a command is refused (ω = 10 rad/s, critically damped).
HOLD_KP = 100.0  # 1/s²
HOLD_KD = 20.0  # 1/s


def _matrix3(name: str, value, allow_semidefinite: bool) -> np.ndarray:
    """A scalar, (3,) diagonal or (3, 3) gain as an SPD (or PSD) (3, 3) matrix."""
    arr = as_float_array(name, value, ndim=(0, 1, 2))
    if arr.ndim == 0:
        arr = arr * np.eye(3)
    elif arr.ndim == 1:
        if arr.shape != (3,):
            raise ValueError(f"{name}: expected a scalar, (3,) or (3, 3), got shape {arr.shape}")
        arr = np.diag(arr)
    elif arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a scalar, (3,) or (3, 3), got shape {arr.shape}")
    check_spd3(name, arr, allow_semidefinite=allow_semidefinite)
    return arr


class CommandGuard:
    """Shared refusal logic: count non-finite commands and hold the arm instead.

    The hold is ``τ = n(q, q̇) + M(q) (K_p (q_h − q) − K_d q̇)``: gravity and Coriolis
    compensation plus a computed-torque joint PD towards the configuration ``q_h`` at the
    first refused step (K_p = 100 s⁻², K_d = 20 s⁻¹).
    """

    def __init__(self, robot: RobotModel, owner: str):
        self._robot = robot
        self._owner = owner
        self.n_refused = 0
        self._hold_q: np.ndarray | None = None

    def accept(self) -> None:
        self._hold_q = None

    def hold(self, q: np.ndarray, qd: np.ndarray, reason: str) -> np.ndarray:
        # A non-finite measurement is a broken robot interface, not a command to refuse.
        as_float_array("q", q)
        as_float_array("qd", qd)
        self.n_refused += 1
        if self.n_refused == 1:
            warnings.warn(
                f"{self._owner}: refused a command ({reason}); holding position with gravity "
                "compensation (counted in n_refused)",
                RuntimeWarning,
                stacklevel=3,
            )
        if self._hold_q is None:
            self._hold_q = np.array(q, dtype=float)
        M = self._robot.mass_matrix(q)
        return self._robot.bias(q, qd) + M @ (HOLD_KP * (self._hold_q - q) - HOLD_KD * qd)


class LatchedTargets:
    """What the controllers share: the refused-command count and the posture and orientation
    they latch on their first step (``reset`` forgets them or sets new ones)."""

    @property
    def n_refused(self) -> int:
        return self._guard.n_refused

    def reset(self, posture=None, orientation=None) -> None:
        """Forget the latched posture and orientation (or set new ones)."""
        self.posture = (
            None if posture is None else as_float_array("posture", posture, shape=(self.n,)).copy()
        )
        self.orientation = (
            None if orientation is None else check_rotation("orientation", orientation)
        )
        self._guard.accept()


class CartesianImpedance(LatchedTargets):
    """Torque-level Cartesian impedance law of report Eq. 21–22 for a redundant arm.

    Parameters
    ----------
    robot : RobotModel
    frame : str
        The controlled point (default the flange).
    rotational_stiffness : float, (3,) or (3, 3)
        K_r [N m/rad], SPD, constant: holds the orientation.
    rotational_damping : float, (3,) or (3, 3)
        D_r [N m s/rad], symmetric positive semi-definite.
    nullspace_stiffness, nullspace_damping : float
        Joint-space posture impedance [N m/rad], [N m s/rad] towards ``posture``.
    posture : array_like, shape (n,), optional
        Preferred configuration [rad]; default: the configuration at the first command.
    orientation : array_like, shape (3, 3), optional
        Desired orientation R_d of ``frame``; default: the orientation at the first command.
    nullspace : {"dynamic", "pseudoinverse"}
        Null-space projector of the posture torque. "dynamic" (default):
        ``Nᵀ = I − Jᵀ Λ J M⁻¹`` with ``Λ = (J M⁻¹ Jᵀ)⁻¹`` (Khatib 1987), the dynamically
        consistent projector: the posture torque then causes no acceleration of ``frame``
        (exactly, in the model). "pseudoinverse": ``Nᵀ = I − Jᵀ (J Jᵀ)⁻¹ J``, cheaper, which
        only removes the posture torque's static wrench at the frame.

    Attributes
    ----------
    n_refused : int
        Commands refused because they held NaN or inf (the arm was held instead).
    last_wrench : ndarray, shape (6,)
        F of the last accepted step: force [N] then torque [N m], base frame.

    Notes
    -----
    The report writes Eq. 22 as ``F = K x + D ẋ`` with x the error to the reference
    integrated from the DS; here the error is explicit: ``F = K (x_d − x) + D (ẋ_d − ẋ)``.
    ``n(q, q̇)`` compensates Coriolis, centrifugal and gravity torques (no inertia shaping:
    the arm's own task-space inertia stays, as in the report's law). The rotation error is
    the exact rotation vector of ``R_d Rᵀ`` (:func:`orientation_error`).
    """

    def __init__(
        self,
        robot: RobotModel,
        frame: str = "flange",
        rotational_stiffness=50.0,
        rotational_damping=2.0,
        nullspace_stiffness: float = 10.0,
        nullspace_damping: float = 1.0,
        posture=None,
        orientation=None,
        nullspace: str = "dynamic",
    ):
        self.robot = check_robot(robot)
        self.frame = frame
        self.n = int(robot.n_joints)
        self.K_r = _matrix3("rotational_stiffness", rotational_stiffness, False)
        self.D_r = _matrix3("rotational_damping", rotational_damping, True)
        self.k_ns = check_positive("nullspace_stiffness", nullspace_stiffness, allow_zero=True)
        self.d_ns = check_positive("nullspace_damping", nullspace_damping, allow_zero=True)
        self.nullspace = check_choice("nullspace", nullspace, ("dynamic", "pseudoinverse"))
        self._guard = CommandGuard(robot, "CartesianImpedance")
        self.reset(posture, orientation)
        self.last_wrench = np.zeros(6)
        # Preallocated buffers and views of them. The wrench is one product F = G z with
        # G = [K 0 −D 0; 0 K_r 0 −D_r] (6, 12) and z = [x_d − x; e_R; J q̇ − [ẋ_d; 0]] (12,):
        # fewer small numpy calls than per-block algebra.
        self._G = np.zeros((6, 12))
        self._G[3:, 3:6] = self.K_r
        self._G[3:, 9:] = -self.D_r
        self._G_K, self._G_D = self._G[:3, :3], self._G[:3, 6:9]
        self._z = np.zeros(12)
        self._z_pos, self._z_rot, self._z_vel = self._z[:3], self._z[3:6], self._z[6:]
        self._z_vel_lin = self._z[6:9]
        # Rows [J; τ0] for one solve with M (τ0 is computed in place, in the last row).
        self._rows = np.empty((7, self.n))
        self._rows_J, self._tau0 = self._rows[:6], self._rows[6]
        self._rhs = np.empty((self.n, 7))
        # Optional beyond the RobotModel protocol: M⁻¹ for the rows of B with the robot's
        # own factorisation.
        self._solve_mass = getattr(robot, "solve_mass", None)

    def torque(self, q, qd, x_d, xd_d, K, D) -> np.ndarray:
        """Joint torques (n,) [N m] for one control step.

        Parameters
        ----------
        q, qd : array_like, shape (n,)
            Measured joint positions [rad] and velocities [rad/s].
        x_d : array_like, shape (3,)
            Desired position of ``frame`` [m], base frame.
        xd_d : array_like, shape (3,)
            Desired velocity [m/s].
        K : array_like, shape (3, 3)
            Translational stiffness [N/m], symmetric positive definite; may change every step.
        D : array_like, shape (3, 3)
            Translational damping [N s/m], symmetric positive semi-definite.

        Returns
        -------
        ndarray, shape (n,)
            The command. If x_d, xd_d, K or D hold NaN or inf, the command is refused and the
            hold torque of :class:`CommandGuard` is returned instead (counted in
            :attr:`n_refused`).

        Raises
        ------
        ValueError
            Wrong shapes, or K not SPD / D not PSD (naming which).
        """
        n = self.n
        q = state_vector("q", q, n)
        qd = state_vector("qd", qd, n)
        x_d = state_vector("x_d", x_d, 3)
        xd_d = state_vector("xd_d", xd_d, 3)
        K = gain_matrix("K", K, 3)
        D = gain_matrix("D", D, 3)
        # Non-finite x_d or xd_d propagate into tau (K and D are definite), checked below.
        if not (check_spd3("K", K) and check_spd3("D", D, allow_semidefinite=True)):
            return self._guard.hold(q, qd, "NaN or inf in K or D")

        robot, frame = self.robot, self.frame
        x, R = robot.forward_kinematics(q, frame)
        J = robot.jacobian(q, frame)
        if self.orientation is None:
            self.orientation = R
        if self.posture is None:
            self.posture = q.copy()
        np.subtract(x_d, x, out=self._z_pos)
        self._z_rot[:] = orientation_error(self.orientation, R)
        np.dot(J, qd, out=self._z_vel)
        self._z_vel_lin -= xd_d
        self._G_K[:] = K
        np.negative(D, out=self._G_D)
        F = self._G @ self._z
        tau = robot.bias(q, qd)
        if self.k_ns or self.d_ns:
            # τ = Jᵀ F + n + Nᵀ τ0 with Nᵀ τ0 = τ0 − Jᵀ F0: one product with Jᵀ for both.
            tau0 = np.subtract(self.posture, q, out=self._tau0)
            tau0 *= self.k_ns
            tau0 -= self.d_ns * qd
            tau += tau0
            tau += J.T @ (F - self._task_wrench(q, J))
        else:
            tau += J.T @ F
        # τ·τ is non-finite iff some entry is: one call instead of isfinite + all.
        if not math.isfinite(tau @ tau):
            return self._guard.hold(q, qd, "NaN or inf in the command or the state")
        self._guard.accept()
        self.last_wrench = F
        return tau

    def _task_wrench(self, q, J):
        """F0 (6,) with ``Nᵀ τ0 = τ0 − Jᵀ F0``: the part of τ0 (in ``_rows[6]``) seen by the task.

        "dynamic": ``F0 = Λ J M⁻¹ τ0`` with ``Λ = (J M⁻¹ Jᵀ)⁻¹``; "pseudoinverse":
        ``F0 = (J Jᵀ)⁻¹ J τ0`` (see ``nullspace``).
        """
        tau0 = self._tau0
        if self.nullspace == "pseudoinverse":
            return solve_spd(J @ J.T, J @ tau0)
        # One solve for M⁻¹ [Jᵀ τ0]; JY = (M⁻¹ [Jᵀ τ0])ᵀ Jᵀ (7, 6) then holds J M⁻¹ Jᵀ = Λ⁻¹
        # (symmetric) in rows 0–5 and J M⁻¹ τ0 in row 6, both contiguous for LAPACK.
        if self._solve_mass is not None:  # the robot's own factorisation (MuJoCo: ~1 µs)
            self._rows_J[:] = J
            JY = self._solve_mass(q, self._rows) @ J.T
        else:
            rhs = self._rhs
            rhs[:, :6] = J.T
            rhs[:, 6] = tau0
            JY = solve_spd(self.robot.mass_matrix(q), rhs).T @ J.T
        return solve_spd(JY[:6], JY[6])
