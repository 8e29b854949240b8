"""Cartesian impedance control with a time-varying full stiffness (report §2.3, Eq. 21–22).

``τ = Jᵀ F + n(q, q̇) + τ_ns`` with the wrench ``F = [K (x_d − x) + D (ẋ_d − ẋ);
K_R e_R + D_R (ω_d − ω)]``: the translational stiffness K and damping D are full 3×3 matrices
that may change every step (the learned state-dependent stiffness of Eq. 18 and its damping);
the orientation is held by a constant rotational impedance (K_r, D_r) at a latched R_d, or
tracks a desired orientation R_d(t) (or q_d(t)) with its angular velocity ω_d(t) and a
rotational stiffness K_R(t) and damping D_R(t) that may be full and change every step (issue
22 §4); τ_ns is a joint-space posture impedance projected into the null space of the task so
that the redundant 7-joint arm does not drift in its self-motion.

e_R is the exact rotation vector of ``R_d Rᵀ`` (:func:`~compliant.control.robot.orientation_error`,
any angle up to π), so the rotational spring pulls along the shorter way and does not weaken
past 90°. Without the desired angular acceleration ω̇_d the arm's own task inertia stays, as
in the report's law (which has no ẍ_d either), and a turning reference lags. Measured on the
LWR4+ (:func:`compliant.sim.pose_tracking.track_pose`, K = 500 N/m, K_R = 50 N m/rad,
D_R = 2 N m s/rad, a QuaternionDMP's minimum-jerk turn at a held point): at most 2.1 mrad for
50° in 2.5 s, 3.4 mrad for 60° in 2 s, 8.4 mrad for 60° in 1 s. Given ω̇_d, the law adds the
feed-forward ``Jᵀ Λ [0; ω̇_d]`` (Λ = (J M⁻¹ Jᵀ)⁻¹, the task inertia accelerated along the
turn with no translational acceleration; Khatib 1987), which is not part of the impedance's
wrench (``last_wrench``) nor of its energy (a source, like the reference's motion): 60° in 1 s
then lags by 5.9 mrad and 3.3 mm instead of 8.4 mrad and 6.7 mm
(tests/test_orientation_impedance.py).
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
_F64 = np.dtype(np.float64)
_NONE = np.empty(0)  # an omitted rotational target, for law_kernel.rotation_targets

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
        K_r [N m/rad], SPD: holds the orientation; the K_R of a tick that gives none.
    rotational_damping : float, (3,) or (3, 3)
        D_r [N m s/rad], symmetric positive semi-definite; the D_R of a tick that gives none.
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
    last_orientation_error : ndarray, shape (3,)
        e_R [rad] of the last accepted step: the rotation vector of ``R_d Rᵀ``, base frame.

    Notes
    -----
    The report writes Eq. 22 as ``F = K x + D ẋ`` with x the error to the reference
    integrated from the DS; here the error is explicit: ``F = K (x_d − x) + D (ẋ_d − ẋ)``.
    ``n(q, q̇)`` compensates Coriolis, centrifugal and gravity torques (no inertia shaping:
    the arm's own task-space inertia stays, as in the report's law). The rotation error is
    the exact rotation vector of ``R_d Rᵀ`` (:func:`orientation_error`).

    A tick that gives any of ``R_d``/``quat_d``, ``omega_d``, ``K_R``, ``D_R``
    (:meth:`torque`) uses them for that tick only; what it omits is the held orientation
    (latched or given), ω_d = 0 and the constants K_r, D_r. A tick that gives none is today's
    law with its numbers unchanged. A varying K_R is not passive by itself (its changes move
    energy into the spring with no work done); put the law behind
    :class:`~compliant.control.energy_tank.TankedImpedance` with a rotational floor to pay
    for them.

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
        # The held orientation, K_r and D_r: what a tick that omits a rotational target uses.
        self._held = np.zeros(27)
        self._held[9:18], self._held[18:] = self.K_r.ravel(), self.D_r.ravel()
        self._shape = (self.n,)
        self._guard = CommandGuard(robot, "CartesianImpedance")
        self.reset(posture, orientation)
        self.last_wrench = np.zeros(6)
        self._dynamics = robot_dynamics(robot)

    @property
    def last_wrench(self) -> np.ndarray:
        """F (6,) of the last accepted step: force [N] then torque [N m], base frame."""
        # A compiled skill's tick (compliant.policies.stiffness.StiffnessImpedance) leaves the
        # wrench in its record, which it overwrites only with the next accepted one, and points
        # _wrench_src at it: copied here, when read, instead of at every tick.
        src = self._wrench_src
        if src is not None:
            self._last_wrench, self._wrench_src = src.copy(), None
        return self._last_wrench

    @last_wrench.setter
    def last_wrench(self, F) -> None:
        self._last_wrench, self._wrench_src = F, None

    @property
    def orientation(self) -> np.ndarray | None:
        """R_d (3, 3), or None until the first command latches it."""
        return self._orientation

    @orientation.setter
    def orientation(self, R) -> None:
        self._orientation = R
        if R is not None:
            C = self._kern.C_RD
            self._held[:9] = self._const[C : C + 9] = np.asarray(R, dtype=float).ravel()

    @property
    def last_orientation_error(self) -> np.ndarray:
        """e_R (3,) [rad] of the last tick the law ran: the rotation vector of ``R_d Rᵀ``."""
        return self._e_rot.copy()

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

    def torque(
        self,
        q,
        qd,
        x_d,
        xd_d,
        K,
        D,
        *,
        R_d=None,
        quat_d=None,
        omega_d=None,
        domega_d=None,
        K_R=None,
        D_R=None,
    ) -> np.ndarray:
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
        R_d : array_like, shape (3, 3), optional
            This tick's desired orientation of ``frame`` (a rotation matrix, base frame).
            Default: the held one (:attr:`orientation`).
        quat_d : array_like, shape (4,), optional
            The same as a unit quaternion [w, x, y, z] (either sign); not with ``R_d``.
        omega_d : array_like, shape (3,), optional
            Desired angular velocity [rad/s], base frame; default 0.
        domega_d : array_like, shape (3,), optional
            Desired angular acceleration [rad/s²], base frame: fed forward through the task
            inertia, ``Jᵀ Λ [0; ω̇_d]`` (module docstring); default 0 (none).
        K_R : array_like, shape (3, 3), optional
            Rotational stiffness [N m/rad], symmetric positive semi-definite (0 leaves the
            orientation free); may change every step. Default: ``rotational_stiffness``.
        D_R : array_like, shape (3, 3), optional
            Rotational damping [N m s/rad], symmetric positive semi-definite. Default:
            ``rotational_damping``.

        Returns
        -------
        ndarray, shape (n,)
            The command. If x_d, xd_d, K, D or a rotational target hold NaN or inf, the
            command is refused and the hold torque of :class:`CommandGuard` is returned instead
            (counted in :attr:`n_refused`; the warning names the argument).

        Raises
        ------
        ValueError
            Wrong shapes, K not SPD / D not PSD, R_d not a rotation, quat_d not of unit
            norm, K_R or D_R not symmetric PSD, both R_d and quat_d given (naming which).
        """
        if not (
            R_d is None
            and quat_d is None
            and omega_d is None
            and domega_d is None
            and K_R is None
            and D_R is None
        ):
            rates = _rates(omega_d, domega_d)
            return self._pose_tick(q, qd, x_d, xd_d, K, D, R_d, quat_d, rates, K_R, D_R)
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

    def _checked_tick(self, q, qd, x_d, xd_d, K, D, targets=None) -> np.ndarray:
        """The tick with every argument checked and converted first (anything but the loop's
        own float64 arrays), and the first command's latching of posture and orientation;
        then this tick's rotational ``targets`` (:meth:`_pose_tick`), if any, written."""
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
        if targets is not None:
            hold = self._write_targets(q, qd, targets)
            if hold is not None:
                return hold
        return self._law_tick(q, qd, x_d, xd_d, K, D, checked=True)

    def _pose_tick(self, q, qd, x_d, xd_d, K, D, R_d, quat_d, rates, K_R, D_R):
        """A tick with rotational targets: checked, written into the law's parameters (the
        omitted ones as the held values), the law as for any tick, then the held values
        written back."""
        if R_d is not None and quat_d is not None:
            raise ValueError("R_d, quat_d: expected one desired orientation, got both")
        if R_d is not None:
            target = _flat("R_d", R_d, (3, 3))
        else:
            target = _NONE if quat_d is None else _flat("quat_d", quat_d, (4,))
        targets = (
            target,
            rates,
            _NONE if K_R is None else _flat("K_R", K_R, (3, 3)),
            _NONE if D_R is None else _flat("D_R", D_R, (3, 3)),
        )
        try:
            if not (
                q.__class__ is _ND
                and qd.__class__ is _ND
                and q.shape == qd.shape == self._shape
                and self._posture_set
                and self._orientation is not None
            ):
                return self._checked_tick(q, qd, x_d, xd_d, K, D, targets)
            hold = self._write_targets(q, qd, targets)
            if hold is not None:
                return hold
            tau = self._law_tick(q, qd, x_d, xd_d, K, D)
            return self._checked_tick(q, qd, x_d, xd_d, K, D, targets) if tau is None else tau
        finally:
            # Outside a tick the law's parameters are the held ones again, for whatever reads
            # them next (the next tick, or a compiled skill's tick on this law).
            self._kern.rotation_targets(_NONE, _NONE, _NONE, _NONE, self._held, self._const)

    def _write_targets(self, q, qd, targets) -> np.ndarray | None:
        """Write this tick's rotational targets; the hold torque if one is not finite (a
        refused command), a raise naming it if it is out of range, else None."""
        kern = self._kern
        status = kern.rotation_targets(*targets, self._held, self._const)
        if status == kern.OK:
            return None
        names = {
            kern.RD_NONFINITE: "R_d",
            kern.QD_NONFINITE: "quat_d",
            kern.WD_NONFINITE: "omega_d",
            kern.DWD_NONFINITE: "domega_d",
            kern.KR_NONFINITE: "K_R",
            kern.DR_NONFINITE: "D_R",
        }
        if status in names:
            return self._guard.hold(q, qd, f"NaN or inf in {names[status]}")
        target, _, K_R, D_R = targets
        if status == kern.RD_INVALID:
            check_rotation("R_d", target.reshape(3, 3))
        if status == kern.QD_INVALID:
            from compliant.manifolds import check_unit_quaternions

            check_unit_quaternions("quat_d", target)
        if status == kern.KR_INVALID:
            check_spd3("K_R", K_R.reshape(3, 3), allow_semidefinite=True)
        if status == kern.DR_INVALID:
            check_spd3("D_R", D_R.reshape(3, 3), allow_semidefinite=True)
        # The Python checks agree with the compiled ones, except at the tolerance's edge.
        raise ValueError(f"rotational targets: refused (law_kernel.rotation_targets {status})")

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
                # R_d as the law read it: this tick's target, or the held orientation.
                R_d = args[11][kern.C_RD : kern.C_RD + 9].reshape(3, 3)
                self._e_rot[:] = orientation_error(R_d, R)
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


def _flat(name: str, value, shape: tuple) -> np.ndarray:
    """A rotational target as a C-contiguous float64 array, flattened, checked for shape
    only (the compiled :func:`~compliant.control.law_kernel.rotation_targets` checks its
    values)."""
    if not (value.__class__ is _ND and value.dtype is _F64):
        value = as_float_array(name, value, finite=False)
    if value.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {value.shape}")
    return np.ascontiguousarray(value).reshape(-1)


def _rates(omega_d, domega_d) -> np.ndarray:
    """[ω_d] (3,), [ω_d; ω̇_d] (6,) or nothing (0,), as ``rotation_targets`` takes them."""
    if domega_d is None:
        return _NONE if omega_d is None else _flat("omega_d", omega_d, (3,))
    domega = _flat("domega_d", domega_d, (3,))
    omega = np.zeros(3) if omega_d is None else _flat("omega_d", omega_d, (3,))
    return np.concatenate([omega, domega])
