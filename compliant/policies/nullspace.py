"""The null-space impedance skill of report §3 as a per-tick policy (Eq. 23–28).

A policy ``(θ_tra, θ_sti)`` of the null-space experiment is, at every control tick i,

* the task reference x_d, ẋ_d, ẍ_d of the end-effector DMP (Eq. 26–27) at t_i;
* the null-space joint reference q_d, q̇_d, q̈_d: a clamped cubic spline through the joint
  positions ``q_knots`` that realise the elbow DMP's output (with θ_tra) at the knots;
* the null-space stiffness diag(k_x, k_y, k_z) of the stiffness system (Eq. 28, with θ_sti)
  at t_i;

all fed to :meth:`compliant.control.NullSpaceImpedance.torque` with the measured (q, q̇).
:class:`NullspacePolicy` computes the three schedules once, before the run (they do not
depend on the arm's state), and returns the command of tick i. Turning the elbow DMP's
Cartesian output into ``q_knots`` needs the arm's kinematics and the scene's reachable swivel
arc, so it stays with the scene (``compliant.sim.nullspace_rollout.elbow_reference``); no
simulator is imported here.

:class:`BodyLog` records the policy's body element (the spring and damper at the elbow of
Eq. 25) at every tick of a run, and measures the energy it created
(:func:`compliant.gains.passivity.impedance_energy_excess`).

References: A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor and S. Schaal, "Dynamical
movement primitives: learning attractor models for motor behaviors", Neural Computation 25(2),
2013 (Eq. 26–27); the report's §3.1–3.2 for Eq. 23–25 and 28.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from compliant.checks import as_float_array, check_positive
from compliant.control import NullSpaceImpedance, TankedNullSpace
from compliant.control.energy_tank import body_error
from compliant.gains.passivity import impedance_energy_excess, largest_rise
from compliant.models.dmp import DMP, StiffnessSystem
from compliant.safety import largest_inertia

#: The element :class:`BodyLog` records, in words (``metrics["passivity"]["element"]``).
BODY_ELEMENT = (
    "the null-space body impedance K_ns, D_ns = 2√K_ns at the elbow: the virtual force "
    "K_ns (p_d − p) + D_ns (ṗ_d − ṗ) before J_pᵀ and the null-space projection; tracking "
    "error |p − p_d| of the elbow"
)


class NullspacePolicy:
    """The schedules of one null-space policy and its command at every tick.

    Parameters
    ----------
    controller : NullSpaceImpedance or TankedNullSpace
        Eq. 23–25 on the robot the policy drives; a ``TankedNullSpace`` pays the body
        stiffness's changes from its energy tank.
    task : DMP
        Fitted, 3-D: the end-effector positions [m]; rolled out from its own start to its
        own goal over its own duration.
    knots : array_like, shape (K,)
        Knot times [s] of the null-space reference, increasing, K ≥ 2.
    q_knots : array_like, shape (K, n)
        Joint reference [rad] at the knots (n = the controller's joints).
    stiffness : StiffnessSystem
        Eq. 28, 3-D [N/m].
    theta_sti : array_like, shape (3, n_basis)
        Stiffness weights [N/m] (Eq. 28).
    k0 : float
        Initial null-space stiffness [N/m].
    orientation : array_like, shape (3, 3)
        The end-effector orientation R_d held along the run.
    dt : float
        Control step [s].
    horizon : float
        Length of the run [s]: ``round(horizon / dt)`` ticks.

    Attributes
    ----------
    t : ndarray, shape (T + 1,)
        Tick times [s].
    x_d, xd_d, xdd_d : ndarray, shape (T + 1, 3)
        Task reference [m, m/s, m/s²].
    q_d, qd_d, qdd_d : ndarray, shape (T + 1, n)
        Null-space joint reference [rad, rad/s, rad/s²].
    K : ndarray, shape (T + 1, 3)
        Null-space stiffness [N/m].
    """

    def __init__(
        self,
        controller: NullSpaceImpedance,
        task: DMP,
        knots,
        q_knots,
        stiffness: StiffnessSystem,
        theta_sti,
        k0: float,
        orientation,
        dt: float,
        horizon: float,
    ):
        if not isinstance(controller, NullSpaceImpedance | TankedNullSpace):
            raise TypeError(
                "controller: expected a NullSpaceImpedance or a TankedNullSpace, got "
                f"{type(controller).__name__}"
            )
        if not isinstance(task, DMP) or task.n_dims != 3:
            raise ValueError(f"task: expected a fitted 3-D DMP, got {task!r}")
        if not isinstance(stiffness, StiffnessSystem):
            raise TypeError(
                f"stiffness: expected a StiffnessSystem, got {type(stiffness).__name__}"
            )
        knots = as_float_array("knots", knots, shape=(None,))
        if knots.size < 2 or not np.all(np.diff(knots) > 0.0):
            raise ValueError(f"knots: expected at least 2 increasing times [s], got {knots!r}")
        q_knots = as_float_array("q_knots", q_knots, shape=(knots.size, controller.n))
        self.controller = controller
        self.orientation = as_float_array("orientation", orientation, shape=(3, 3))
        dt = check_positive("dt", dt)
        horizon = check_positive("horizon", horizon)
        _, self.x_d, self.xd_d, self.xdd_d = task.rollout(dt=dt)
        self.t = np.arange(round(horizon / dt) + 1) * dt
        spline = CubicSpline(knots, q_knots, bc_type="clamped")
        self.q_d, self.qd_d, self.qdd_d = spline(self.t), spline(self.t, 1), spline(self.t, 2)
        _, self.K = stiffness.rollout(k0, dt=dt, duration=horizon, weights=theta_sti)
        # The elbow's target along q_d is known before the run: computed once, not per tick.
        body = controller.controller if isinstance(controller, TankedNullSpace) else controller
        body.prepare_posture(self.q_d, self.qd_d)
        if len(self.x_d) != len(self.t):  # the task reference must cover every tick, no more
            raise ValueError(
                f"horizon: expected the task DMP's duration ({task.duration_:g} s), got "
                f"{horizon:g} s"
            )

    @property
    def n_steps(self) -> int:
        """Control ticks of the run (T)."""
        return len(self.t) - 1

    def reset(self) -> None:
        """Start a run: the controller's latched targets, with the orientation R_d."""
        self.controller.reset(orientation=self.orientation)

    def torque(self, i: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The command (n,) [N m] of tick i at the measured q (n,) [rad], q̇ (n,) [rad/s]."""
        return self.controller.torque(
            q,
            qd,
            self.x_d[i],
            self.K[i],
            xd_d=self.xd_d[i],
            xdd_d=self.xdd_d[i],
            q_d=self.q_d[i],
            qd_d=self.qd_d[i],
            qdd_d=self.qdd_d[i],
        )


class BodyLog:
    """A :class:`NullspacePolicy`'s body impedance at every control tick of a run.

    The element is the spring and damper at the elbow of Eq. 25, ``F = K_ns (p_d − p) +
    D_ns (ṗ_d − ṗ)`` with the gains applied at each tick (the tank's, with a
    ``TankedNullSpace``), the virtual force before it is mapped by J_pᵀ and projected into
    the null space.

    Parameters
    ----------
    policy : NullspacePolicy
        The policy of the run (its controller's robot is the one measured).
    n_samples : int
        How many times :meth:`log_inertia` is called over the run.
    """

    def __init__(self, policy: NullspacePolicy, n_samples: int):
        n = policy.n_steps + 1
        self.policy = policy
        ctrl = policy.controller
        self._body = ctrl.controller if isinstance(ctrl, TankedNullSpace) else ctrl
        self.error = np.zeros((n, 3))
        self.velocity_error = np.zeros((n, 3))
        self.stiffness = np.zeros((n, 3, 3))
        self.damping = np.zeros((n, 3, 3))
        self.desired = np.zeros((n, 3))
        self.tank_energy = np.full(n, np.nan)
        self.inertia = np.zeros(n_samples)

    def log(self, i: int, q: np.ndarray, qd: np.ndarray) -> None:
        """Tick i's p̃, ṗ̃ and applied gains at the measured q, q̇ (after its command; i = T:
        the final state)."""
        policy, ctrl = self.policy, self.policy.controller
        tanked = isinstance(ctrl, TankedNullSpace)
        final = i == len(self.error) - 1
        self.desired[i] = policy.K[i]
        if tanked and not final:
            self.error[i], self.velocity_error[i] = ctrl.last_error, ctrl.last_velocity_error
            self.stiffness[i], self.damping[i] = ctrl.last_stiffness, ctrl.last_damping
        else:
            self.error[i], self.velocity_error[i] = body_error(
                self._body, q, qd, policy.q_d[i], policy.qd_d[i]
            )
            if final:  # no command at T: the last applied gains stand
                self.stiffness[i], self.damping[i] = self.stiffness[i - 1], self.damping[i - 1]
            else:  # the controller's default damping, 2 √K_ns
                self.stiffness[i] = np.diag(policy.K[i])
                self.damping[i] = np.diag(2.0 * np.sqrt(policy.K[i]))
        if tanked:
            self.tank_energy[i] = ctrl.tank.energy

    def log_inertia(self, j: int, q: np.ndarray) -> None:
        """Sample j of the largest eigenvalue [kg] of the body point's Cartesian inertia at q,
        on the range of J_p (:func:`~compliant.safety.largest_inertia`: the LWR4+'s elbow
        moves on a sphere about the shoulder, J_p has rank 2). It is the free arm's, not the
        inertia the elbow shows with the task held (larger: the null space leaves it one
        direction)."""
        robot = self._body.robot
        self.inertia[j] = largest_inertia(
            robot.jacobian(q, self._body.body_point)[:3], robot.mass_matrix(q)
        )

    def result(self, dt: float) -> dict:
        """The element's energy and tracking over the run.

        Returns
        -------
        dict
            ``dt`` [s]; per control tick (T + 1 rows): ``error`` p̃ = p − p_d (T + 1, 3) [m],
            ``stiffness_applied`` and ``stiffness_desired`` (T + 1, 3) [N/m] (diagonals),
            ``tank_energy`` (T + 1,) [J] or None, ``energy_excess`` (T + 1,) [J]
            (:func:`~compliant.gains.passivity.impedance_energy_excess`, the tank's energy in
            the storage); ``energy_excess_max_J`` (the most it created over any interval,
            :func:`~compliant.gains.passivity.largest_rise`), ``tracking_error_rms_m`` (RMS of
            |p̃|) and ``inertia_max_kg`` (the largest of :meth:`log_inertia`'s samples).
        """
        force = -np.einsum("tij,tj->ti", self.stiffness[:-1], self.error[:-1]) - np.einsum(
            "tij,tj->ti", self.damping[:-1], self.velocity_error[:-1]
        )
        tanked = bool(np.isfinite(self.tank_energy).any())
        excess = impedance_energy_excess(
            self.error, force, self.stiffness, self.tank_energy if tanked else None
        )
        distance = np.linalg.norm(self.error, axis=1)
        return {
            "dt": dt,
            "error": self.error,
            "stiffness_applied": np.einsum("tii->ti", self.stiffness),
            "stiffness_desired": self.desired,
            "tank_energy": self.tank_energy if tanked else None,
            "energy_excess": excess,
            "energy_excess_max_J": largest_rise(excess),
            "tracking_error_rms_m": float(np.sqrt(np.mean(distance**2))),
            "inertia_max_kg": float(self.inertia.max()),
        }
