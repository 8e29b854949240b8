"""Null-space impedance control (report §3.1, Eq. 23–25).

The end-effector pose is servoed at the acceleration level while the robot's body (the point
p closest to an obstacle, by default the elbow) behaves as a Cartesian impedance inside the
null space of the task:

    q̈    = J⁺ (ẍ_c − J̇ q̇) + N q̈_ns                                        (23)
    ẍ_c  = ẍ_d + D_ee (ẋ_d − ẋ) + K_ee (x_d − x)                           (24)
    q̈_ns = q̈_d + M⁻¹ (J_pᵀ [K_ns (p_d − p) + D_ns (ṗ_d − ṗ)] + τ_ext)       (25)
    τ    = M q̈ + n(q, q̇) − τ_ext

Choices, stated:

- **x is the full pose**: ẍ_c, ẋ, x are 6-vectors (position, then orientation as the rotation
  vector of ``R_d Rᵀ``), so the 7-joint arm keeps one degree of redundancy (the elbow's
  self-motion about the shoulder–wrist line).
- **J⁺ and N**: by default the dynamically consistent generalised inverse
  ``J⁺ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹`` and ``N = I − J⁺ J`` (Khatib 1987; the choice of the
  null-space compliance controller of the report's ref. [12], Sadeghian et al. 2014). With it
  ``N M⁻¹`` is symmetric, so the null-space stiffness acts as a potential and the projected
  body impedance is passive. ``inverse="pseudoinverse"`` gives the Moore–Penrose
  ``J⁺ = Jᵀ (J Jᵀ)⁻¹`` that the report's wording names. Both make the task exact: J N = 0
  and J J⁺ = I, so with τ = M q̈ + n the end-effector acceleration does not depend on q̈_ns.
- **K_ns is Cartesian** (Eq. 25 with K_ns = diag(k_x, k_y, k_z) as in Eq. 28): a
  stiffness [N/m] at the body point p, mapped to joint torques with p's Jacobian J_p; the
  desired body point is ``p_d = p(q_d)``, ``ṗ_d = J_p(q_d) q̇_d``.
- **Sign of τ_ext**: here τ_ext is the joint torque that the environment applies to the
  robot, the physical convention of the simulator (``M q̈ + n = τ + τ_ext``; for a force f on
  the body at p, ``τ_ext = J_pᵀ f``). The report (following [12], whose dynamics read
  ``M q̈ + C q̇ + g = τ − τ_ext``, τ_ext there being the torque the robot exerts on the
  environment) writes ``−τ_ext`` in Eq. 25: the same law with the opposite sign convention.
- **External torque compensation**: a measured τ_ext is also removed from the command
  (the ``− τ_ext`` in τ), as [12] does, so that the task acceleration stays exactly ẍ_c under
  contact while the body yields with the impedance (M, D_ns, K_ns) projected into the null
  space. Without a measurement (``tau_ext=None``) the law is ``τ = M q̈ + n``: the body yields
  the same way (the physical external torque enters N q̈), and the task sees the disturbance
  J M⁻¹ τ_ext, which K_ee and D_ee reject.
"""

from __future__ import annotations

import numpy as np

from compliant.checks import as_float_array, check_choice
from compliant.control.cartesian_impedance import CommandGuard, LatchedTargets
from compliant.control.robot import (
    RobotModel,
    check_robot,
    check_rotation,
    check_spd3,
    orientation_error,
    robot_dynamics,
    solve_spd,
    state_vector,
)

_ND = np.ndarray


def _gain6(name: str, value) -> np.ndarray:
    """Scalar, (2,) [translational, rotational], (6,) diagonal or (6, 6) SPD gain."""
    arr = as_float_array(name, value, ndim=(0, 1, 2))
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    elif arr.shape == (2,):
        arr = np.repeat(arr, 3)
    if arr.ndim == 1:
        if arr.shape != (6,) or np.any(arr <= 0):
            raise ValueError(
                f"{name}: expected a positive scalar, (2,), (6,) or an SPD (6, 6), got "
                f"{np.round(arr, 6).tolist()}"
            )
        return np.diag(arr)
    if arr.shape != (6, 6):
        raise ValueError(f"{name}: expected a scalar, (2,), (6,) or (6, 6), got shape {arr.shape}")
    if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(0.5 * (arr + arr.T)).min() <= 0:
        raise ValueError(f"{name}: expected a symmetric positive definite (6, 6) matrix")
    return arr


def _cartesian3(name: str, value, default=None) -> np.ndarray:
    """(3,) diagonal or (3, 3) matrix, symmetric positive semi-definite, finite or not."""
    if value is None:
        return default
    arr = as_float_array(name, value, ndim=(1, 2), finite=False)
    if arr.shape == (3,):
        arr = np.diag(arr)
    elif arr.shape != (3, 3):
        raise ValueError(f"{name}: expected (3,) diagonal or (3, 3), got shape {arr.shape}")
    return arr


class NullSpaceImpedance(LatchedTargets):
    """End-effector pose servo with a Cartesian body impedance in the null space (Eq. 23–25).

    Parameters
    ----------
    robot : RobotModel
    frame : str
        The end-effector frame (default "flange").
    body_point : str
        The body point p whose Cartesian impedance K_ns, D_ns acts in the null space
        (default "elbow", the point of the LWR closest to the report's obstacle).
    task_stiffness : float, (2,), (6,) or (6, 6)
        K_ee [1/s²] of Eq. 24 (acceleration per metre, per radian). (2,) gives the
        translational and rotational values.
    task_damping : float, (2,), (6,) or (6, 6)
        D_ee [1/s].
    inverse : {"dynamic", "pseudoinverse"}
        J⁺ and N; see the module docstring.
    compensate_external : bool
        Remove a measured τ_ext from the command (module docstring).

    Attributes
    ----------
    n_refused : int
        Commands refused because they held NaN or inf.

    Notes
    -----
    One tick is one Numba-compiled call
    (:func:`compliant.control.law_kernel.nullspace_impedance`) on x, R, J at the frame, p and
    J_p at the body point, M, the bias and J̇ q̇ (read by ``robot.dynamics`` where the robot
    has it, the RobotModel queries otherwise); the body target p(q_d), J_p(q_d) q̇_d comes
    from the robot's queries at q_d, kept while q_d and q̇_d do not change. The gains are read
    once, here.
    """

    def __init__(
        self,
        robot: RobotModel,
        frame: str = "flange",
        body_point: str = "elbow",
        task_stiffness=400.0,
        task_damping=40.0,
        inverse: str = "dynamic",
        compensate_external: bool = True,
    ):
        self.robot = check_robot(robot)
        self.frame = frame
        self.body_point = body_point
        self.n = int(robot.n_joints)
        self.K_ee = _gain6("task_stiffness", task_stiffness)
        self.D_ee = _gain6("task_damping", task_damping)
        self.inverse = check_choice("inverse", inverse, ("dynamic", "pseudoinverse"))
        self.compensate_external = bool(compensate_external)
        self._guard = CommandGuard(robot, "NullSpaceImpedance")
        self.reset()
        self._e = np.zeros(6)
        self._twist = np.zeros(6)
        self._acc = np.zeros(6)
        self._zeros = np.zeros(self.n)
        self._zeros3 = np.zeros(3)
        self._no_d = np.zeros((1, 3))  # D_ns not given
        self._shape = (self.n,)
        self._e_rot = np.zeros(3)
        self._pd_cache: tuple | None = None
        self._pd_table: dict = {}  # prepare_posture's targets, by their rows' bytes
        # The compiled law (Numba, imported here) and its constant gains, read once.
        from compliant.control import law_kernel as kern

        self._kern, self._law = kern, kern.nullspace_impedance
        const = self._const = np.zeros(kern.N_SIZE)
        const[kern.N_KEE : kern.N_KEE + 36] = self.K_ee.ravel()
        const[kern.N_DEE : kern.N_DEE + 36] = self.D_ee.ravel()
        const[kern.N_MODE] = (
            kern.MODE_DYNAMIC if self.inverse == "dynamic" else kern.MODE_PSEUDOINVERSE
        )
        const[kern.N_COMPENSATE] = float(self.compensate_external)
        self._dynamics = robot_dynamics(robot)

    def projectors(self, q) -> tuple[np.ndarray, np.ndarray]:
        """J⁺ (n, 6) and N (n, n) of Eq. 23 at ``q`` (see ``inverse``)."""
        q = as_float_array("q", q, shape=(self.n,))
        J = self.robot.jacobian(q, self.frame)
        M = self.robot.mass_matrix(q)
        J_pinv = self._pinv(J, M)
        return J_pinv, np.eye(self.n) - J_pinv @ J

    def _pinv(self, J, M):
        if self.inverse == "pseudoinverse":
            return J.T @ solve_spd(J @ J.T, np.eye(6))
        MiJt = solve_spd(M, J.T)
        return MiJt @ solve_spd(J @ MiJt, np.eye(6))

    def torque(
        self,
        q,
        qd,
        x_d,
        K_ns,
        *,
        R_d=None,
        xd_d=None,
        xdd_d=None,
        D_ns=None,
        q_d=None,
        qd_d=None,
        qdd_d=None,
        tau_ext=None,
    ) -> np.ndarray:
        """Joint torques (n,) [N m] for one control step of Eq. 23–25.

        Parameters
        ----------
        q, qd : array_like, shape (n,)
            Measured joint positions [rad] and velocities [rad/s].
        x_d : array_like, shape (3,)
            Desired end-effector position [m].
        K_ns : array_like, shape (3,) or (3, 3)
            Body stiffness at ``body_point`` [N/m]: diag(k_x, k_y, k_z) or a full matrix,
            symmetric positive semi-definite; may change every step (Eq. 28).
        R_d : array_like, shape (3, 3), optional
            Desired end-effector orientation; default: the orientation at the first command.
        xd_d, xdd_d : array_like, shape (3,) or (6,), optional
            Desired twist [m/s, rad/s] and acceleration [m/s², rad/s²]; (3,) is linear only
            (angular part zero). Default zero.
        D_ns : array_like, shape (3,) or (3, 3), optional
            Body damping [N s/m]; default ``2 √K_ns`` (per eigen-direction: critical damping
            of a 1 kg point, the convention d = 2√s of report §2.3).
        q_d, qd_d, qdd_d : array_like, shape (n,), optional
            Desired null-space motion [rad, rad/s, rad/s²]: the body target is
            ``p_d = p(q_d)``. Default: ``q_d`` = the configuration at the first command
            (see :meth:`reset`), ``qd_d = qdd_d = 0``.
        tau_ext : array_like, shape (n,), optional
            Measured external joint torque applied *to* the robot [N m] (sign convention in
            the module docstring). Default: not measured.

        Returns
        -------
        ndarray, shape (n,)
            The command; a refused command (NaN or inf) returns the hold torque of
            :class:`~compliant.control.cartesian_impedance.CommandGuard`.
        """
        if (
            q.__class__ is _ND
            and qd.__class__ is _ND
            and q.shape == qd.shape == self._shape
            and R_d is None
            and self.orientation is not None
            and self.posture is not None
        ):
            tau = self._law_tick(q, qd, x_d, K_ns, D_ns, xd_d, xdd_d, q_d, qd_d, qdd_d, tau_ext)
            if tau is not None:
                return tau
        rest = (xd_d, xdd_d, D_ns, q_d, qd_d, qdd_d, tau_ext)
        return self._checked_tick(q, qd, x_d, K_ns, R_d, *rest)

    def _checked_tick(self, q, qd, x_d, K_ns, R_d, xd_d, xdd_d, D_ns, q_d, qd_d, qdd_d, tau_ext):
        """The tick with every argument checked and converted first, and the first command's
        latching of posture and orientation (then the compiled law)."""
        n, robot, frame = self.n, self.robot, self.frame
        q = np.ascontiguousarray(state_vector("q", q, n))
        qd = np.ascontiguousarray(state_vector("qd", qd, n))
        x_d = np.ascontiguousarray(state_vector("x_d", x_d, 3))
        K = np.ascontiguousarray(_cartesian3("K_ns", K_ns))
        if not check_spd3("K_ns", K, allow_semidefinite=True):
            return self._guard.hold(q, qd, "NaN or inf in K_ns")
        D = _cartesian3("D_ns", D_ns)
        if D is None:
            D = _sqrt_psd(K, 2.0)
        elif not check_spd3("D_ns", D, allow_semidefinite=True):
            return self._guard.hold(q, qd, "NaN or inf in D_ns")
        if self.orientation is None:
            self.orientation = robot.forward_kinematics(q, frame)[1]
        if self.posture is None:
            self.posture = q.copy()
        R_d = None if R_d is None else np.ascontiguousarray(check_rotation("R_d", R_d))
        vectors = [
            None if v is None else np.ascontiguousarray(state_vector(name, v, n))
            for name, v in (("q_d", q_d), ("qd_d", qd_d), ("qdd_d", qdd_d), ("tau_ext", tau_ext))
        ]
        xd_d, xdd_d = (
            None if v is None else np.array(self._six(name, v, np.zeros(6)))
            for name, v in (("xd_d", xd_d), ("xdd_d", xdd_d))
        )
        D = np.ascontiguousarray(D)
        return self._law_tick(q, qd, x_d, K, D, xd_d, xdd_d, *vectors, R_d=R_d, checked=True)

    def _law_tick(
        self,
        q,
        qd,
        x_d,
        K_ns,
        D_ns,
        xd_d,
        xdd_d,
        q_d,
        qd_d,
        qdd_d,
        tau_ext,
        R_d=None,
        checked=False,
    ):
        """The compiled law on the robot's M, J, J_p, J̇ q̇ and bias; None for arguments it does
        not take (wrong type, memory layout or shape) unless they were ``checked``."""
        robot, frame, zeros = self.robot, self.frame, self._zeros
        if q_d is None:
            q_d = self.posture
        if qd_d is None:
            qd_d = zeros
        try:
            K = K_ns if K_ns.ndim == 2 else K_ns.reshape(1, -1)
            D = self._no_d if D_ns is None else D_ns if D_ns.ndim == 2 else D_ns.reshape(1, -1)
            p_d, pd_d = self._body_target(q_d, qd_d)
        except (AttributeError, ValueError):  # not arrays, or of the wrong shape
            if checked:
                raise
            return None
        x, R, J, M, bias = self._dynamics(q, qd, frame)
        p, _, Jb, _, _ = self._dynamics(q, qd, self.body_point)
        jdqd = robot.jacobian_dot_qdot(q, qd, frame)
        tau = np.empty(self.n)
        args = (
            q,
            qd,
            x_d,
            K,
            D,
            D_ns is not None,
            self.orientation if R_d is None else R_d,
            self._zeros3 if xd_d is None else xd_d,
            self._zeros3 if xdd_d is None else xdd_d,
            zeros if qdd_d is None else qdd_d,
            zeros if tau_ext is None else tau_ext,
            tau_ext is not None,
            x,
            R,
            J,
            p,
            Jb,
            M,
            bias,
            jdqd,
            p_d,
            pd_d,
            self._const,
        )
        try:
            status = self._law(*args, self._e_rot, False, tau)
        except TypeError:
            if checked:
                raise
            return None
        if status:
            status = self._resolve(status, args, K, tau, checked)
            if status is None:
                return None
            if status == self._kern.TAU_NONFINITE:
                return self._guard.hold(q, qd, "NaN or inf in the command or the state")
            if status == self._kern.K_NONFINITE:
                return self._guard.hold(q, qd, "NaN or inf in K_ns")
            if status == self._kern.D_NONFINITE:
                return self._guard.hold(q, qd, "NaN or inf in D_ns")
        self._guard.accept()
        return tau

    def _resolve(self, status, args, K, tau, checked):
        """Act on a status of the compiled law (see :meth:`_law_tick`): None for the caller's
        checks, a raise for a gain that is not one, the law again with D_ns = 2 √K_ns for a
        full K_ns or with the rotation error at θ = π; else the status of a command to refuse."""
        kern = self._kern
        if status == kern.BAD_SHAPE:
            if checked:
                raise ValueError(f"robot: arrays of the wrong shape for {self.n} joints")
            return None
        K3 = np.diag(K[0]) if K.shape[0] == 1 else K
        if status == kern.K_INVALID:
            check_spd3("K_ns", K3, allow_semidefinite=True)  # raises, naming K_ns
        if status == kern.D_INVALID:
            D = args[4]
            check_spd3("D_ns", np.diag(D[0]) if D.shape[0] == 1 else D, allow_semidefinite=True)
        if status in (kern.K_INVALID, kern.D_INVALID):
            raise AssertionError("law_kernel.spd3_status and check_spd3 disagree")
        if status == kern.NEED_DAMPING:
            args = (*args[:4], np.ascontiguousarray(_sqrt_psd(K3, 2.0)), True, *args[6:])
            status = self._law(*args, self._e_rot, False, tau)
        if status == kern.ROTATION_PI:
            self._e_rot[:] = orientation_error(args[6], args[13])
            status = self._law(*args, self._e_rot, True, tau)
        return status

    @staticmethod
    def _six(name: str, value, buf: np.ndarray) -> np.ndarray:
        """A (3,) or (6,) desired twist/acceleration as (6,) (None → zero)."""
        buf[:] = 0.0
        if value is None:
            return buf
        arr = as_float_array(name, value, ndim=1, finite=False)
        if arr.shape not in ((3,), (6,)):
            raise ValueError(f"{name}: expected shape (3,) or (6,), got {arr.shape}")
        buf[: arr.shape[0]] = arr
        return buf

    def prepare_posture(self, q_d, qd_d) -> None:
        """Compute the body targets p(q_d) and J_p(q_d) q̇_d of a posture reference known in
        advance, q_d and q̇_d (T, n) each, in one pass; the ticks that pass one of its rows
        (the same bytes) read them instead of computing them. Through the robot's optional
        ``point_velocities`` (:meth:`compliant.sim.MujocoArm.point_velocities`: the same
        MuJoCo calls and numbers without a Python round trip per query); a robot without it
        keeps computing them tick by tick. A later call replaces the table."""
        q_d = np.ascontiguousarray(as_float_array("q_d", q_d, shape=(None, self.n)))
        qd_d = np.ascontiguousarray(as_float_array("qd_d", qd_d, shape=(len(q_d), self.n)))
        batch = getattr(self.robot, "point_velocities", None)
        if not callable(batch):
            self._pd_table = {}
            return
        P, V = batch(q_d, qd_d, self.body_point)
        self._pd_table = {
            (q.tobytes(), v.tobytes()): (p, pv) for q, v, p, pv in zip(q_d, qd_d, P, V, strict=True)
        }

    def _body_target(self, q_d: np.ndarray, qd_d: np.ndarray):
        """p(q_d) and J_p(q_d) q̇_d, cached while q_d and q̇_d do not change (and read from
        :meth:`prepare_posture`'s table for its rows)."""
        key = (q_d.tobytes(), qd_d.tobytes())  # bit for bit: one comparison of bytes
        c = self._pd_cache
        if c is not None and c[0] == key:
            return c[1], c[2]
        found = self._pd_table.get(key)
        if found is not None:
            p_d, pd_d = found
        else:
            robot = self.robot
            p_d = np.ascontiguousarray(robot.forward_kinematics(q_d, self.body_point)[0])
            pd_d = robot.jacobian(q_d, self.body_point)[:3] @ qd_d
        self._pd_cache = (key, p_d, pd_d)
        return p_d, pd_d


def _sqrt_psd(K: np.ndarray, scale: float) -> np.ndarray:
    """``scale · K^{1/2}`` for a symmetric PSD (3, 3) K (diagonal fast path)."""
    if not (K[0, 1] or K[0, 2] or K[1, 2] or K[1, 0] or K[2, 0] or K[2, 1]):
        return np.diag(scale * np.sqrt(np.maximum(np.diag(K), 0.0)))
    w, V = np.linalg.eigh(0.5 * (K + K.T))
    return (V * (scale * np.sqrt(np.maximum(w, 0.0)))) @ V.T
