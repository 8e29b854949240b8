"""A full-pose reference played on an arm: position and orientation tracked (issue 22 §4).

:func:`track_pose` runs :class:`~compliant.control.CartesianImpedance` (optionally behind
:class:`~compliant.control.energy_tank.TankedImpedance`) at every control tick of a
:class:`~compliant.sim.MujocoArm` on a :class:`PoseReference` — positions x_d(t) [m], unit
quaternions q_d(t) [w, x, y, z] with their angular velocity ω_d(t) [rad/s], and optionally a
translational stiffness K(t) [N/m] and a rotational one K_R(t) [N m/rad], full 3×3 each —, for
instance a :class:`~compliant.models.dmp.QuaternionDMP` rollout beside a position path (its
ω̇ fed forward when given). It
records what the run did (:class:`PoseTrackingRun`): the pose, its errors, the law's wrench,
the gains applied, the tank, the element's energy excess
(:func:`~compliant.gains.passivity.pose_energy_excess`) and the arm's failure verdict.

The reference is resampled on the arm's tick grid: positions, velocities and gains linearly
(a convex combination of SPD matrices is SPD), orientations along the geodesic between the
two neighbouring samples (slerp, :class:`~compliant.manifolds.UnitQuaternion`). After the
reference's last sample the run holds its last pose at rest for ``hold`` seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from compliant.checks import as_float_array, check_positive
from compliant.control import CartesianImpedance
from compliant.control.energy_tank import EnergyTank, TankedImpedance
from compliant.control.robot import orientation_error
from compliant.gains.passivity import largest_rise, pose_energy_excess
from compliant.gains.stiffness import RotationalStiffnessMap
from compliant.manifolds import (
    UnitQuaternion,
    angular_velocity,
    check_unit_quaternions,
    continuous_signs,
    quat_from_matrix,
    quat_to_matrix,
)

#: Default gains: K [N/m] (the report's §2.4 range is 50–300 N/m; 500 holds a path within
#: millimetres on the LWR4+), K_R [N m/rad] (CartesianImpedance's default).
DEFAULT_STIFFNESS = 500.0
DEFAULT_ROTATIONAL_STIFFNESS = 50.0
#: The rotational inertia [kg m²] the default rotational damping is critical for:
#: D_R = 2 √(K_R · I_R), which gives CartesianImpedance's D_r = 2 N m s/rad at K_R = 50.
ROTATIONAL_INERTIA = 0.02

#: Largest orientation error along the run for the tracking claim [rad] (5°). Why: the
#: rotational map holds the orientations the demonstrations agree on to within σ_min = 1° at
#: its stiffest and lets go of those varying by σ_max = 10° (RotationalStiffnessMap); an arm
#: that follows the learned orientation stays well inside the variation it was not allowed,
#: half of σ_max, while one that holds its first orientation misses a turn of tens of degrees.
#: The claim of :mod:`compliant.sim.pose_skill` and of a SEDS skill with a learned
#: orientation (:mod:`compliant.sim.seds_on_arm`).
ORIENTATION_BOUND = math.radians(5.0)
#: The WAM's wrist (``assets/wam7.xml``, from Barrett's published figures): the torque limits of
#: J5, J6, J7 [N m] (the motors' continuous torque times the drive ratios) and J7's inertia about
#: its axis with the drive's reflected inertia [kg m²] (the lightest of the three).
WAM_WRIST_TORQUE_LIMITS = (3.37, 3.37, 1.36)
WAM_WRIST_INERTIA = 3.9e-4
#: The highest rotational stiffness [N m/rad] the WAM's wrist renders up to the tracking claim's
#: error: at ORIENTATION_BOUND (5°) the spring asks K_R · 0.0873 rad, which the weakest wrist
#: joint (J7, 1.36 N m) gives up to K_R = 15.6 N m/rad; stiffer, it saturates before the error
#: reaches the bound the claim accepts. The inertia does not bind below it: critically damped,
#: the wrist's loop has √(K_R / I) = 200 rad/s at this K_R, ω_n δt = 0.2 at the arm's 1 ms
#: tick and D_R δt / I = 0.4, well inside the explicit step's stability (< 2).
WAM_WRIST_STIFFNESS_MAX = min(WAM_WRIST_TORQUE_LIMITS) / ORIENTATION_BOUND
#: The rotational map's ceiling the factor scales: RotationalStiffnessMap()'s s_max [N m/rad].
MAP_STIFFNESS_MAX = RotationalStiffnessMap().s_max

#: Rotational gains for a light wrist, by robot name: a factor on K_R and the inertia I_R
#: [kg m²] of its damping 2√(K_R I_R). The WAM's factor takes the map's ceiling (20 N·m/rad) to
#: :data:`WAM_WRIST_STIFFNESS_MAX` (× 0.78: 3–20 N·m/rad become 2.3–15.6); its I_R is
#: :data:`WAM_WRIST_INERTIA`. Other arms: (1, :data:`ROTATIONAL_INERTIA`).
WRISTS = {"wam": (WAM_WRIST_STIFFNESS_MAX / MAP_STIFFNESS_MAX, WAM_WRIST_INERTIA)}


def wrist(robot, wrists=None) -> tuple[float, float]:
    """The factor on K_R and the damping's I_R [kg m²] for ``robot`` in ``wrists`` (default
    :data:`WRISTS`)."""
    wrists = WRISTS if wrists is None else wrists
    if isinstance(robot, str) and robot in wrists:
        return wrists[robot]
    return 1.0, ROTATIONAL_INERTIA


@dataclass(frozen=True)
class PoseReference:
    """A full-pose reference sampled at times t (built by :func:`pose_reference`).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Strictly increasing times [s].
    x, dx : ndarray, shape (N, 3)
        Desired position [m] and velocity [m/s], base frame.
    quat : ndarray, shape (N, 4)
        Desired orientation, unit quaternions [w, x, y, z], sign-continuous.
    omega : ndarray, shape (N, 3)
        Desired angular velocity [rad/s], base frame.
    domega : ndarray, shape (N, 3), or None
        Desired angular acceleration [rad/s²] (fed forward by the law; None: none).
    K, K_R : ndarray, shape (N, 3, 3), or None
        Translational [N/m] and rotational [N m/rad] stiffness schedules (None: constants).
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    quat: np.ndarray
    omega: np.ndarray
    domega: np.ndarray | None = None
    K: np.ndarray | None = None
    K_R: np.ndarray | None = None


def pose_reference(t, x, quat, dx=None, omega=None, domega=None, K=None, K_R=None) -> PoseReference:
    """Check and complete a full-pose reference.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing times [s], N ≥ 3.
    x : array_like, shape (N, 3)
        Positions [m].
    quat : array_like, shape (N, 4)
        Unit quaternions [w, x, y, z]; signs are made continuous (q_t · q_{t−1} ≥ 0, the
        rotations unchanged).
    dx : array_like, shape (N, 3), optional
        Velocities [m/s]; default second-order finite differences of x.
    omega : array_like, shape (N, 3), optional
        Angular velocities [rad/s], base frame; default from the quaternions
        (:func:`~compliant.manifolds.angular_velocity`).
    domega : array_like, shape (N, 3), optional
        Angular accelerations [rad/s²], base frame, fed forward through the task inertia
        (:meth:`CartesianImpedance.torque`'s ``domega_d``); default none (no feed-forward).
    K, K_R : array_like, shape (N, 3, 3), optional
        Stiffness schedules [N/m], [N m/rad] (symmetric; checked by the law at each tick).

    Returns
    -------
    PoseReference

    Raises
    ------
    ValueError
        Wrong shapes, NaN, times not increasing, a quaternion not of unit norm (naming its
        row).
    """
    t = as_float_array("t", t, ndim=1)
    n = t.size
    if n < 3:
        raise ValueError(f"t: expected at least 3 samples, got {n}")
    if not np.all(np.diff(t) > 0.0):
        raise ValueError("t: expected strictly increasing times")
    x = as_float_array("x", x, shape=(n, 3))
    quat = check_unit_quaternions("quat", as_float_array("quat", quat, shape=(n, 4)))
    quat, _ = continuous_signs(quat / np.linalg.norm(quat, axis=1, keepdims=True))
    dx = np.gradient(x, t, axis=0, edge_order=2) if dx is None else dx
    dx = as_float_array("dx", dx, shape=(n, 3))
    omega = angular_velocity(t, quat) if omega is None else omega
    omega = as_float_array("omega", omega, shape=(n, 3))
    domega = None if domega is None else as_float_array("domega", domega, shape=(n, 3))
    K = None if K is None else as_float_array("K", K, shape=(n, 3, 3))
    K_R = None if K_R is None else as_float_array("K_R", K_R, shape=(n, 3, 3))
    return PoseReference(t, x, dx, quat, omega, domega, K, K_R)


@dataclass(frozen=True)
class PoseTrackingRun:
    """What :func:`track_pose` measured, tick by tick (T ticks, T + 1 states).

    Attributes
    ----------
    t : ndarray, shape (T + 1,)
        Time from the start [s].
    x, x_d : ndarray, shape (T + 1, 3)
        Flange position and its reference [m].
    quat, quat_d : ndarray, shape (T + 1, 4)
        Flange orientation and its reference [w, x, y, z].
    position_error : ndarray, shape (T + 1,)
        ‖x − x_d‖ [m].
    orientation_error : ndarray, shape (T + 1,)
        The angle of R_d Rᵀ [rad], in [0, π].
    wrench : ndarray, shape (T, 6)
        The law's wrench [N, N m] at each tick.
    stiffness, rotational_stiffness : ndarray, shape (T + 1, 3, 3)
        K [N/m] and K_R [N m/rad] applied (the last repeated for the final state).
    tank_energy : ndarray, shape (T + 1,), or None
        The tank's energy after each tick's payment [J] (None without a tank).
    energy_excess : float
        :func:`~compliant.gains.passivity.largest_rise` of the element's energy
        (:func:`~compliant.gains.passivity.pose_energy_excess`) [J].
    failure : list of str
        :meth:`MujocoArm.failure_reasons` (empty: the run did not fail).
    tank_record : dict or None
        :meth:`EnergyTank.record`.
    """

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    quat: np.ndarray
    quat_d: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    wrench: np.ndarray
    stiffness: np.ndarray
    rotational_stiffness: np.ndarray
    tank_energy: np.ndarray | None
    energy_excess: float
    failure: list
    tank_record: dict | None

    @property
    def failed(self) -> bool:
        return bool(self.failure)

    def summary(self) -> dict:
        """The run's scalars: largest and RMS errors [m, rad], energy excesses [J], failure."""
        return {
            "position_error_max_m": float(self.position_error.max()),
            "position_error_rms_m": float(np.sqrt(np.mean(self.position_error**2))),
            "orientation_error_max_rad": float(self.orientation_error.max()),
            "orientation_error_rms_rad": float(np.sqrt(np.mean(self.orientation_error**2))),
            "energy_excess_J": self.energy_excess,
            "failed": self.failed,
            "failure": list(self.failure),
            "tank": self.tank_record,
        }


def _resample(ref: PoseReference, dt: float, hold: float):
    """The reference at the ticks k·dt from its first sample, then its last pose held."""
    n_ref = round((ref.t[-1] - ref.t[0]) / dt)
    n = n_ref + round(hold / dt)
    tau = ref.t[0] + dt * np.arange(n + 1)
    inside = np.minimum(tau, ref.t[-1])
    i = np.clip(np.searchsorted(ref.t, inside, side="right") - 1, 0, ref.t.size - 2)
    s = np.clip((inside - ref.t[i]) / (ref.t[i + 1] - ref.t[i]), 0.0, 1.0)

    def lin(a):
        w = s.reshape((-1,) + (1,) * (a.ndim - 1))
        return (1.0 - w) * a[i] + w * a[i + 1]

    S3 = UnitQuaternion()
    quat = S3.exp(ref.quat[i], s[:, None] * S3.log(ref.quat[i], ref.quat[i + 1]))
    after = tau > ref.t[-1] + 0.5 * dt  # the hold: at rest
    dx, omega = lin(ref.dx), lin(ref.omega)
    dx[after], omega[after] = 0.0, 0.0
    domega = None if ref.domega is None else lin(ref.domega)
    if domega is not None:
        domega[after] = 0.0
    K = None if ref.K is None else lin(ref.K)
    K_R = None if ref.K_R is None else lin(ref.K_R)
    return n, lin(ref.x), dx, quat, (omega, domega), K, K_R


def _gain(name: str, value, n: int) -> np.ndarray:
    """A scalar, (3,), (3, 3) or per-state (n, 3, 3) gain as (n, 3, 3)."""
    arr = as_float_array(name, value, ndim=(0, 1, 2, 3))
    if arr.ndim == 0:
        arr = arr * np.eye(3)
    elif arr.ndim == 1:
        if arr.shape != (3,):
            raise ValueError(f"{name}: expected a scalar, (3,), (3, 3) or (T, 3, 3)")
        arr = np.diag(arr)
    if arr.ndim == 2:
        if arr.shape != (3, 3):
            raise ValueError(f"{name}: expected a scalar, (3,), (3, 3) or (T, 3, 3)")
        return np.broadcast_to(arr, (n, 3, 3))
    if arr.shape != (n, 3, 3):
        raise ValueError(f"{name}: expected ({n}, 3, 3), one per state, got {arr.shape}")
    return arr


def _sqrt_psd(A: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (A + np.swapaxes(A, -1, -2)))
    return (V * np.sqrt(np.maximum(w, 0.0))[..., None, :]) @ np.swapaxes(V, -1, -2)


def track_pose(
    arm,
    reference: PoseReference,
    K=None,
    D=None,
    K_R=None,
    D_R=None,
    tank: EnergyTank | None = None,
    q0=None,
    hold: float = 0.0,
    track_orientation: bool = True,
    nullspace_stiffness: float = 10.0,
    nullspace_damping: float = 1.0,
    rotational_inertia: float = ROTATIONAL_INERTIA,
) -> PoseTrackingRun:
    """Play a full-pose reference on ``arm`` with the Cartesian impedance, tick by tick.

    Parameters
    ----------
    arm : MujocoArm
        Reset to ``q0`` at rest; its ``"flange"`` is controlled.
    reference : PoseReference
    K : float, (3,), (3, 3) or (T, 3, 3), optional
        Translational stiffness [N/m]; default the reference's K schedule, else
        :data:`DEFAULT_STIFFNESS`. (T + 1, 3, 3): one per state of the resampled run (T
        ticks of ``arm.dt``; the last is not applied).
    D : same forms, optional
        Translational damping [N s/m]; default 2 √K (matrix square root, per tick).
    K_R : same forms, optional
        Rotational stiffness [N m/rad]; default the reference's K_R schedule, else
        :data:`DEFAULT_ROTATIONAL_STIFFNESS`.
    D_R : same forms, optional
        Rotational damping [N m s/rad]; default 2 √(K_R I_R), I_R = ``rotational_inertia``.
    tank : EnergyTank, optional
        Every tick's gains go through it (:class:`TankedImpedance`); with a
        ``rotational_stiffness_floor`` it pays K_R's changes too. Its ``dt`` must be the
        arm's.
    q0 : array_like, shape (n,), optional
        Start configuration [rad]; default the inverse kinematics of the first pose.
    hold : float
        Seconds [s] the last pose is held after the reference ends.
    track_orientation : bool
        False: the control that holds the first orientation (the law before issue 22 §4:
        constant R_d, ω_d = 0, the first K_R and D_R as constants).
    nullspace_stiffness, nullspace_damping : float
        The posture impedance towards q0 [N m/rad, N m s/rad].
    rotational_inertia : float
        I_R [kg m²] of the default rotational damping (:data:`ROTATIONAL_INERTIA`; a light
        wrist such as the WAM's needs its own).

    Returns
    -------
    PoseTrackingRun

    Raises
    ------
    ValueError
        Bad gains or reference (naming them); a first pose the arm cannot reach.
    """
    if not isinstance(reference, PoseReference):
        raise TypeError(
            f"reference: expected a PoseReference, got {type(reference).__name__} "
            "(build one with pose_reference)"
        )
    hold = check_positive("hold", hold, allow_zero=True)
    rotational_inertia = check_positive("rotational_inertia", rotational_inertia)
    dt = arm.dt
    n, X, V, Q, (W, dW), K_ref, KR_ref = _resample(reference, dt, hold)
    if K is None:
        K = DEFAULT_STIFFNESS if K_ref is None else K_ref
    if K_R is None:
        K_R = DEFAULT_ROTATIONAL_STIFFNESS if KR_ref is None else KR_ref
    Ks, KRs = _gain("K", K, n + 1), _gain("K_R", K_R, n + 1)
    Ds = 2.0 * _sqrt_psd(Ks) if D is None else _gain("D", D, n + 1)
    DRs = 2.0 * _sqrt_psd(KRs * rotational_inertia) if D_R is None else _gain("D_R", D_R, n + 1)
    R0 = quat_to_matrix(Q[0])
    if q0 is None:
        q0 = arm.inverse_kinematics(X[0], R0)
    rotational_tank = tank is not None and tank.rotational_stiffness_floor is not None
    # The rotational gains go to the law at every tick, unless a tank that pays the
    # translational stiffness only stands in front of it: then they must be constants (the
    # controller's), as TankedImpedance refuses a K_R it cannot pay.
    pass_rot_gains = track_orientation and (tank is None or rotational_tank)
    if not pass_rot_gains and not (np.all(KRs == KRs[0]) and np.all(DRs == DRs[0])):
        raise ValueError(
            "K_R: a varying rotational stiffness needs a tank with a "
            "rotational_stiffness_floor (or no tank), and track_orientation"
        )
    arm.reset(q0)
    constants = {} if pass_rot_gains else {"rotational_stiffness": KRs[0]}
    ctrl = CartesianImpedance(
        arm,
        rotational_damping=DRs[0],
        nullspace_stiffness=nullspace_stiffness,
        nullspace_damping=nullspace_damping,
        posture=arm.q.copy(),
        orientation=R0,
        **constants,
    )
    law = ctrl if tank is None else TankedImpedance(ctrl, tank)

    x_meas, R_meas = np.empty((n + 1, 3)), np.empty((n + 1, 3, 3))
    wrench, e_rot = np.empty((n, 6)), np.empty((n + 1, 3))
    K_app, KR_app = np.empty((n + 1, 3, 3)), np.empty((n + 1, 3, 3))
    energy = None if tank is None else np.empty(n + 1)
    for k in range(n + 1):
        q, qd = arm.q, arm.qd
        x_meas[k], R_meas[k] = arm.forward_kinematics(q)
        if k == n:
            break
        rot = {}
        if track_orientation:
            rot = {"quat_d": Q[k], "omega_d": W[k]}
            if dW is not None:
                rot["domega_d"] = dW[k]
            if pass_rot_gains:
                rot.update(K_R=KRs[k], D_R=DRs[k])
        tau = law.torque(q, qd, X[k], V[k], Ks[k], Ds[k], **rot)
        wrench[k], e_rot[k] = law.last_wrench, ctrl.last_orientation_error
        if tank is None:
            K_app[k], KR_app[k] = Ks[k], KRs[k]
        else:
            K_app[k] = law.last_stiffness
            KR_app[k] = law.last_rotational_stiffness if rotational_tank else ctrl.K_r
            energy[k] = tank.energy
        arm.step(tau)
    K_app[n], KR_app[n] = K_app[n - 1], KR_app[n - 1]
    if energy is not None:
        energy[n] = energy[n - 1]
    R_d_last = quat_to_matrix(Q[n]) if track_orientation else R0
    e_rot[n] = orientation_error(R_d_last, R_meas[n])
    quat = quat_from_matrix(R_meas)
    # Judged against the reference, also for the control that holds the first orientation.
    angle = np.linalg.norm(UnitQuaternion().log(Q, quat), axis=1)
    x_err = x_meas - X
    E = pose_energy_excess(x_err, -e_rot, wrench, K_app, KR_app, energy)
    return PoseTrackingRun(
        t=dt * np.arange(n + 1),
        x=x_meas,
        x_d=X,
        quat=quat,
        quat_d=Q,
        position_error=np.linalg.norm(x_err, axis=1),
        orientation_error=angle,
        wrench=wrench,
        stiffness=K_app,
        rotational_stiffness=KR_app,
        tank_energy=energy,
        energy_excess=largest_rise(E),
        failure=arm.failure_reasons(),
        tank_record=None if tank is None else tank.record(),
    )
