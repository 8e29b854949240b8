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
arc, so it stays with the scene (``compliant.experiments.nullspace.elbow_reference``); no
simulator is imported here.

References: A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor and S. Schaal, "Dynamical
movement primitives: learning attractor models for motor behaviors", Neural Computation 25(2),
2013 (Eq. 26–27); the report's §3.1–3.2 for Eq. 23–25 and 28.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from compliant.checks import as_float_array, check_positive
from compliant.control import NullSpaceImpedance, TankedNullSpace
from compliant.models.dmp import DMP, StiffnessSystem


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
