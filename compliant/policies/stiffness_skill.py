"""The SEDS + stiffness skill (report §2.4) made ready for a run on an arm: the DS reference
it follows and the impedance law it feeds every tick.

:func:`seds_reference` integrates ẋ_d = f(x_d) (Eq. 13, through
:class:`~compliant.policies.stiffness.StiffnessPolicy`) at the loop's rate until it has
settled; :func:`impedance_controllers` makes the Cartesian impedance of Eq. 21–22 a run
applies, with or without an energy tank paying its stiffness changes (Ferraguti et al. 2013).
The loop itself is :func:`compliant.sim.seds_on_arm.arm_run`.
"""

from __future__ import annotations

import numpy as np

#: Longest run without ``duration`` [s] (``quick``: the shorter one).
MAX_DURATION, MAX_DURATION_QUICK = 30.0, 10.0
#: The reference counts as settled within this distance of the target [m] ...
SETTLE_DISTANCE = 1e-3
#: ... and the run goes on this long after that [s] (``quick``: the shorter one).
SETTLE_MARGIN, SETTLE_MARGIN_QUICK = 2.0, 0.5


def settle_time(reference: np.ndarray, target: np.ndarray, dt: float) -> float | None:
    """First time [s] from which the reference stays within :data:`SETTLE_DISTANCE` of the
    target, or ``None`` if it never does."""
    far = np.flatnonzero(np.linalg.norm(reference - target, axis=1) > SETTLE_DISTANCE)
    if len(far) == len(reference):
        return None
    return 0.0 if len(far) == 0 else float((far[-1] + 1) * dt)


def seds_reference(seds, smap, start, dt: float, quick=False, duration=None, impulse=None):
    """The DS reference a SEDS skill runs along, and when it settled.

    Explicit Euler of Eq. 13 at the loop's rate ``dt`` [s] from ``start`` (3,) [m], kept
    ``duration`` [s] or, by default, until it has settled within :data:`SETTLE_DISTANCE` of the
    target plus a margin (:data:`SETTLE_MARGIN`, or :data:`SETTLE_MARGIN_QUICK`; at least 1 s,
    at most :data:`MAX_DURATION` or :data:`MAX_DURATION_QUICK`), and past the end of
    ``impulse``.

    Parameters
    ----------
    seds : SEDS
        Fitted.
    smap : StiffnessMap
    start : array_like, shape (d,)
        [m].
    dt : float
        The loop's time step [s].
    quick : bool
        The shorter default horizon.
    duration : float, optional
        The run's length [s]; by default as above.
    impulse : Impulse, optional
        A push during the run (:class:`compliant.sim.seds_on_arm.Impulse`: its ``time`` and
        ``duration`` [s]); the default horizon reaches past its end.

    Returns
    -------
    X_ref : ndarray, shape (T + 1, 3)
        Reference positions [m], one per tick.
    settled : float or None
        Time [s] at which it settled, None if it did not within the limit.
    """
    from compliant.policies.stiffness import StiffnessPolicy

    velocity = StiffnessPolicy(seds, smap).velocity
    limit = duration or (MAX_DURATION_QUICK if quick else MAX_DURATION)
    n_max = round(limit / dt)
    X_ref = np.empty((n_max + 1, seds.n_features_in_))
    x = np.array(start, dtype=float)
    for i in range(n_max + 1):
        X_ref[i] = x
        x = x + dt * velocity(x)
    settled = settle_time(X_ref, seds.target_, dt)
    if duration is None:
        margin = SETTLE_MARGIN_QUICK if quick else SETTLE_MARGIN
        run_time = limit if settled is None else min(limit, max(settled + margin, 1.0))
        if impulse is not None:
            run_time = min(limit, max(run_time, impulse.time + impulse.duration + margin))
    else:
        run_time = duration
    return X_ref[: max(round(run_time / dt), 1) + 1], settled


def impedance_controllers(
    arm, orientation, posture, wrist_gains: dict, tank_floor=None, rotational_floor=None
):
    """What makes the controller of each run of a SEDS skill, and the tanks it made.

    Parameters
    ----------
    arm : MujocoArm
        The arm the law drives (its ``flange`` frame and ``dt``).
    orientation : ndarray, shape (3, 3)
        The flange rotation held.
    posture : ndarray, shape (n_joints,)
        The null-space posture [rad] (the run's start).
    wrist_gains : dict
        :class:`~compliant.control.CartesianImpedance` keywords suited to the arm.
    tank_floor : float, optional
        With it, every stiffness change is paid from a fresh
        :class:`~compliant.control.energy_tank.EnergyTank` per run (fallback stiffness
        ``tank_floor I`` [N/m]), which also pays for the Coriolis compensation, the law's
        other non-passive term; without it the gains are applied as given (the report's law).
    rotational_floor : float, optional
        With ``tank_floor``: the tank also pays every change of a per-tick rotational
        stiffness K_R (fallback ``rotational_floor I`` [N·m/rad]; a learned orientation,
        :mod:`compliant.policies.seds_orientation`).

    Returns
    -------
    make : callable
        ``make()`` → a new controller (``torque``, ``last_wrench``, ``n_refused``).
    tanks : list
        The tanks ``make`` has made, one per run in the order of the runs.
    """
    from compliant.control import CartesianImpedance

    tanks: list = []

    def make():
        ctrl = CartesianImpedance(
            arm, frame="flange", orientation=orientation, posture=posture, **wrist_gains
        )
        if tank_floor is None:
            return ctrl
        from compliant.control.energy_tank import EnergyTank, TankedImpedance

        tanks.append(EnergyTank(tank_floor, dt=arm.dt, rotational_stiffness_floor=rotational_floor))
        return TankedImpedance(ctrl, tanks[-1], coriolis="tank")

    return make, tanks
