"""Cartesian impedance control with a time-varying full stiffness (report §2.3, Eq. 21–22).

``τ = Jᵀ F + n(q, q̇) + τ_ns`` with the wrench ``F = [K (x_d − x) + D (ẋ_d − ẋ);
K_r e_R − D_r ω]``: the translational stiffness K and damping D are full 3×3 matrices that may
change every step (the learned state-dependent stiffness of Eq. 18 and its damping), the
orientation is held by a constant rotational impedance (K_r, D_r), and τ_ns is a joint-space
posture impedance projected into the null space of the task so that the redundant 7-joint arm
does not drift in its self-motion.
"""

from __future__ import annotations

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
    robot_dynamics,
    state_vector,
)

_ND = np.ndarray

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

    One tick is one Numba-compiled call
    (:func:`compliant.control.law_kernel.cartesian_impedance`) on the robot's x, R, J, M and
    bias, read in one call by
    ``robot.dynamics`` where the robot has it (:meth:`compliant.sim.MujocoArm.dynamics`) and
    by the five RobotModel queries otherwise (:func:`~compliant.control.robot.robot_dynamics`).
    The gains and the null-space mode are read once, here: change them, make a new law.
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
        # The compiled law (Numba, imported here: only a process that runs an arm pays for it)
        # and its constant gains in one flat array, read once: change a gain, make a new law.
        from compliant.control import law_kernel as kern

        self._kern = kern
        self._law = kern.cartesian_impedance
        const = self._const = np.zeros(kern.C_POSTURE + self.n)
        self._posture_set = False
        const[kern.C_KR : kern.C_KR + 9] = self.K_r.ravel()
        const[kern.C_DR : kern.C_DR + 9] = self.D_r.ravel()
        const[kern.C_KNS], const[kern.C_DNS] = self.k_ns, self.d_ns
        if not (self.k_ns or self.d_ns):
            const[kern.C_MODE] = kern.MODE_NONE
        elif self.nullspace == "dynamic":
            const[kern.C_MODE] = kern.MODE_DYNAMIC
        else:
            const[kern.C_MODE] = kern.MODE_PSEUDOINVERSE
        self._e_rot = const[kern.C_EROT : kern.C_EROT + 3]
        self._shape = (self.n,)
        self._guard = CommandGuard(robot, "CartesianImpedance")
        self.reset(posture, orientation)
        self.last_wrench = np.zeros(6)
        self._dynamics = robot_dynamics(robot)

    @property
    def orientation(self) -> np.ndarray | None:
        """R_d (3, 3), or None until the first command latches it."""
        return self._orientation

    @orientation.setter
    def orientation(self, R) -> None:
        self._orientation = R
        if R is not None:
            C = self._kern.C_RD
            self._const[C : C + 9] = np.asarray(R, dtype=float).ravel()

    @property
    def posture(self) -> np.ndarray | None:
        """The null-space posture (n,) [rad], or None until the first command latches it (a
        view of the law's parameters: writing into it changes the law)."""
        return self._const[self._kern.C_POSTURE :] if self._posture_set else None

    @posture.setter
    def posture(self, q) -> None:
        self._posture_set = q is not None
        if q is not None:
            self._const[self._kern.C_POSTURE :] = q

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
        if (
            q.__class__ is _ND
            and qd.__class__ is _ND
            and q.shape == qd.shape == self._shape
            and self._posture_set
            and self._orientation is not None
        ):
            tau = self._law_tick(q, qd, x_d, xd_d, K, D)
            if tau is not None:
                return tau
        return self._checked_tick(q, qd, x_d, xd_d, K, D)

    def _checked_tick(self, q, qd, x_d, xd_d, K, D) -> np.ndarray:
        """The tick with every argument checked and converted first (anything but the loop's
        own float64 arrays), and the first command's latching of posture and orientation."""
        n = self.n
        q = np.ascontiguousarray(state_vector("q", q, n))
        qd = np.ascontiguousarray(state_vector("qd", qd, n))
        x_d = np.ascontiguousarray(state_vector("x_d", x_d, 3))
        xd_d = np.ascontiguousarray(state_vector("xd_d", xd_d, 3))
        K = np.ascontiguousarray(gain_matrix("K", K, 3))
        D = np.ascontiguousarray(gain_matrix("D", D, 3))
        if self._orientation is None or not self._posture_set:
            # The first command latches them, once K and D are known to be gains.
            if not (check_spd3("K", K) and check_spd3("D", D, allow_semidefinite=True)):
                return self._guard.hold(q, qd, "NaN or inf in K or D")
            if self._orientation is None:
                self.orientation = self.robot.forward_kinematics(q, self.frame)[1]
            if not self._posture_set:
                self.posture = q
        return self._law_tick(q, qd, x_d, xd_d, K, D, checked=True)

    def _law_tick(self, q, qd, x_d, xd_d, K, D, checked=False) -> np.ndarray | None:
        """The compiled law on the robot's M, J and bias; None for arguments it does not take
        (not float64 and C-contiguous, or of the wrong shape) unless they were ``checked``:
        the caller checks them."""
        x, R, J, M, bias = self._dynamics(q, qd, self.frame)
        tau = np.empty(self.n)
        F = np.empty(6)
        args = (q, qd, x_d, xd_d, K, D, x, R, J, M, bias, self._const)
        try:
            status = self._law(*args, False, tau, F)
        except TypeError:  # a dtype, dimension or memory layout the signature does not take
            if checked:  # the robot's arrays
                raise
            return None
        return self.settle(status, args, tau, F, checked)

    def settle(self, status: int, args: tuple, tau: np.ndarray, F: np.ndarray, checked=True):
        """The command of a tick whose compiled law returned ``status``: ``tau`` when it is
        OK (and ``F`` becomes :attr:`last_wrench`); the hold torque for a refused command; a
        raise for a gain that is not one; the law again with the rotation error at θ = π;
        None for arguments of the wrong shape unless they were ``checked``.

        Shared with the compiled tick of a whole skill
        (:class:`compliant.policies.stiffness.StiffnessImpedance`), which runs this law inside
        its own kernel. ``args`` are the law's first twelve arguments (q, q̇, x_d, ẋ_d, K, D,
        the robot's x, R, J, M, n and the law's parameters).
        """
        if status:
            kern = self._kern
            q, qd, K, D, R = args[0], args[1], args[4], args[5], args[7]
            if status == kern.BAD_SHAPE:
                if checked:
                    raise ValueError(f"robot: arrays of the wrong shape for {self.n} joints")
                return None
            if status == kern.K_INVALID:
                check_spd3("K", K)  # raises, naming K and its eigenvalues
            if status == kern.D_INVALID:
                check_spd3("D", D, allow_semidefinite=True)
            if status == kern.ROTATION_PI:  # θ = π: the axis from the eigenvector
                self._e_rot[:] = orientation_error(self._orientation, R)
                status = self._law(*args, True, tau, F)
            if status == kern.TAU_NONFINITE:
                return self._guard.hold(q, qd, "NaN or inf in the command or the state")
            if status in (kern.K_NONFINITE, kern.D_NONFINITE):
                return self._guard.hold(q, qd, "NaN or inf in K or D")
            if status:  # the checks above raise for K_INVALID and D_INVALID
                raise AssertionError(f"law_kernel.cartesian_impedance: status {status}")
        self._guard.accept()
        self.last_wrench = F
        return tau
