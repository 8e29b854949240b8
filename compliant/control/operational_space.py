"""Operational-space control: a desired task-space acceleration turned into joint torques.

Khatib's law (1987) ``τ = Jᵀ Λ (a − J̇ q̇) + n(q, q̇) − Jᵀ h + Nᵀ τ_posture`` with the
task-space inertia ``Λ = (J M⁻¹ Jᵀ)⁻¹``: in the model, the frame then accelerates exactly at
``a`` whatever the arm's configuration, and if the external wrench h at the frame is
measured and passed in, whatever the contact forces too. This is how the collaborative
transport (report §1, Eq. 3) runs on the arm: the minimal-intervention controller's
acceleration ``u`` (plus ``f / m`` for a rendered mass m) becomes ``a``.
"""

from __future__ import annotations

import numpy as np

from compliant.checks import as_float_array, check_positive
from compliant.control.cartesian_impedance import CommandGuard, LatchedTargets
from compliant.control.robot import (
    RobotModel,
    check_robot,
    orientation_error,
    robot_dynamics,
    solve_spd,
    state_vector,
)


class OperationalSpace(LatchedTargets):
    """Task-space acceleration control of one frame of a redundant arm.

    Parameters
    ----------
    robot : RobotModel
    frame : str
        The controlled point (default the flange).
    orientation : array_like, shape (3, 3), optional
        Orientation held when only a linear acceleration is commanded; default: the
        orientation at the first command.
    rotational_stiffness : float
        k_r [1/s²]: angular acceleration per radian of orientation error (acceleration-level
        gains, so the behaviour does not depend on the arm's inertia).
    rotational_damping : float
        d_r [1/s].
    posture_stiffness, posture_damping : float
        Joint-space posture gains [1/s²], [1/s] towards ``posture``, applied as
        ``Nᵀ M (k (q_p − q) − d q̇)`` with the dynamically consistent null-space projector
        ``Nᵀ = I − Jᵀ Λ J M⁻¹``, so they cause no acceleration of the frame.
    posture : array_like, shape (n,), optional
        Preferred configuration; default: the configuration at the first command.
    singular_damping : float
        λ² added to the diagonal of ``J M⁻¹ Jᵀ`` before inverting it [(m/s²)/N]. Zero
        (default) gives the exact law; a small value bounds the torques near a kinematic
        singularity at the price of acceleration tracking there.

    Attributes
    ----------
    n_refused : int
        Commands refused because they (or the resulting torque) held NaN or inf.
    """

    def __init__(
        self,
        robot: RobotModel,
        frame: str = "flange",
        orientation=None,
        rotational_stiffness: float = 400.0,
        rotational_damping: float = 40.0,
        posture_stiffness: float = 25.0,
        posture_damping: float = 10.0,
        posture=None,
        singular_damping: float = 0.0,
    ):
        self.robot = check_robot(robot)
        self.frame = frame
        self.n = int(robot.n_joints)
        self.k_r = check_positive("rotational_stiffness", rotational_stiffness, allow_zero=True)
        self.d_r = check_positive("rotational_damping", rotational_damping, allow_zero=True)
        self.k_p = check_positive("posture_stiffness", posture_stiffness, allow_zero=True)
        self.d_p = check_positive("posture_damping", posture_damping, allow_zero=True)
        self.singular_damping = check_positive("singular_damping", singular_damping, True)
        # The compiled law (Numba, imported here: only a process that runs an arm pays for it)
        # and its gains in one flat array, read once: change a gain, make a new law.
        from compliant.control import law_kernel as kern

        self._kern = kern
        const = self._const = np.zeros(kern.O_POSTURE + self.n)
        const[kern.O_KR], const[kern.O_DR] = self.k_r, self.d_r
        const[kern.O_KP], const[kern.O_DP] = self.k_p, self.d_p
        const[kern.O_LAMBDA] = self.singular_damping
        self._e_rot = const[kern.O_EROT : kern.O_EROT + 3]
        self._posture_set = False
        self._orientation = None
        self._guard = CommandGuard(robot, "OperationalSpace")
        self.reset(posture, orientation)
        self._dynamics = robot_dynamics(robot)
        self._no_wrench = np.zeros(6)

    @property
    def orientation(self) -> np.ndarray | None:
        """R_d (3, 3), or None until the first linear command latches it."""
        return self._orientation

    @orientation.setter
    def orientation(self, R) -> None:
        self._orientation = R
        if R is not None:
            C = self._kern.O_RD
            self._const[C : C + 9] = np.asarray(R, dtype=float).ravel()

    @property
    def posture(self) -> np.ndarray | None:
        """The posture (n,) [rad], or None until the first command latches it (a view of the
        law's parameters: writing into it changes the law)."""
        return self._const[self._kern.O_POSTURE :] if self._posture_set else None

    @posture.setter
    def posture(self, q) -> None:
        self._posture_set = q is not None
        if q is not None:
            self._const[self._kern.O_POSTURE :] = q

    def task_inertia(self, q) -> np.ndarray:
        """Λ(q) = (J M⁻¹ Jᵀ)⁻¹, (6, 6): the frame's apparent inertia [kg, kg m²]."""
        q = as_float_array("q", q, shape=(self.n,))
        J = self.robot.jacobian(q, self.frame)
        A = J @ solve_spd(self.robot.mass_matrix(q), J.T)
        return solve_spd(A + self.singular_damping * np.eye(6), np.eye(6))

    def torque(self, q, qd, acceleration, wrench=None) -> np.ndarray:
        """Joint torques (n,) [N m] that give ``frame`` the acceleration ``acceleration``.

        One compiled call (:func:`compliant.control.law_kernel.operational_space`) on the
        robot's R, J, M and bias (``robot.dynamics`` where the robot has it, the RobotModel
        queries otherwise, :func:`~compliant.control.robot.robot_dynamics`) and its J̇ q̇.

        Parameters
        ----------
        q, qd : array_like, shape (n,)
            Measured joint positions [rad] and velocities [rad/s].
        acceleration : array_like, shape (3,) or (6,)
            Desired acceleration of the frame, base frame. (3,): linear [m/s²], with the
            orientation held by the rotational gains. (6,): linear [m/s²] then angular
            [rad/s²], nothing held.
        wrench : array_like, shape (3,) or (6,), optional
            Measured external wrench on the frame (force [N], then torque [N m]), e.g.
            ``arm.wrist_wrench()``; the law cancels it, so the frame's acceleration stays
            ``acceleration`` under contact. Default: none.

        Returns
        -------
        ndarray, shape (n,)
            The command; a refused command (NaN or inf) returns the hold torque of
            :class:`~compliant.control.cartesian_impedance.CommandGuard`.
        """
        n = self.n
        q = state_vector("q", q, n)
        qd = state_vector("qd", qd, n)
        acc = _vector("acceleration", acceleration)
        h = self._no_wrench if wrench is None else _vector("wrench", wrench)
        robot, frame = self.robot, self.frame
        _, R, J, M, bias = self._dynamics(q, qd, frame)
        if acc.shape[0] == 3 and self._orientation is None:
            self.orientation = np.array(R, dtype=float).reshape(3, 3)
        if not self._posture_set:
            self.posture = q
        jdqd = robot.jacobian_dot_qdot(q, qd, frame)
        tau = np.empty(n)
        args = (q, qd, acc, h, wrench is not None, R, J, M, bias, jdqd, self._const)
        kern = self._kern
        try:
            status = kern.operational_space(*args, False, tau)
        except TypeError:  # a layout the signature does not take: the robot's arrays copied
            robot_arrays = (np.ascontiguousarray(a, dtype=float) for a in args[5:10])
            args = (*args[:5], *robot_arrays, self._const)
            status = kern.operational_space(*args, False, tau)
        if status == kern.ROTATION_PI:  # θ = π: the axis from the eigenvector
            self._e_rot[:] = orientation_error(self._orientation, R)
            status = kern.operational_space(*args, True, tau)
        if status == kern.TAU_NONFINITE:
            return self._guard.hold(q, qd, "NaN or inf in the command or the state")
        if status:
            raise ValueError(f"robot: arrays of the wrong shape for {n} joints")
        self._guard.accept()
        return tau


def _vector(name: str, value) -> np.ndarray:
    """An acceleration or wrench (3,) or (6,) as float64 (finiteness is the law's check)."""
    v = value
    if not (v.__class__ is np.ndarray and v.dtype == np.float64 and v.ndim == 1):
        v = as_float_array(name, v, ndim=1, finite=False)
    if v.shape not in ((3,), (6,)):
        raise ValueError(f"{name}: expected shape (3,) or (6,), got {v.shape}")
    return v
