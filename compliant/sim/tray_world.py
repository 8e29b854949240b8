"""Task-space world of the level-tray transport (issue 22, §5): the hand's full pose.

The robot's hand holds one side of a rigid tray; a simulated partner holds the other. The
hand-and-tray is one rigid body with position x, orientation q (unit quaternion, w first),
velocity ẋ and angular velocity ω (base frame). The robot's operational-space law renders
the unit apparent mass and the unit apparent rotational inertia of the full-pose Eq. 3
(:mod:`compliant.gains.pose_intervention`): u = [linear (3) m/s², angular (3) rad/s²] is an
acceleration, and the hand obeys

    ẍ = u_x + f / (1 kg),     J ω̇ = (1 kg·m²) u_R + τ − ω × J ω,     q̇ = ½ [0, ω] ⊗ q,

with the sensed wrench (f, τ) at the hand. J = 1 kg·m² I + J_tray is the rendered inertia plus
the tray's own about the hand (a uniform plate, :attr:`TrayScene.inertia`), rotated into the
base frame: the controller's model leaves out the tray's inertia and the gyroscopic term, as a
real operational-space law does not cancel them exactly.

The partner
-----------
It applies the demonstrated wrench — :func:`compliant.data.synthetic.level_tray_transport`'s
force ``[2, −1, −5] sin(π s)`` N and its torque about the hand (a 5 cm lever along the hand's
x) — plus its own action: a 6-D impedance of its grip on the tray's far side toward *its own*
plan of the tray's pose (the nominal path, turned in yaw by its bump and placement error), and
an uneven lift (a vertical force at its grip, shaped by sin(π s)). What it feels is its grip's
wrench: the torque ``τ_p = K_pR log(q_p ⊗ q_tray*) + D_pR (ω_p − ω)`` [N·m] and the force of
its translational impedance; the robot senses the partner's action moved to the hand,
``f = f_dem + F_p``, ``τ = τ_dem + τ_p + (h − x) × F_p``.

Simplifications, stated: the tray is rigidly fixed to the hand (no slip, no table: the carry
is all there is, from the demonstrations' start to their end), the partner's grip does not
open, and the partner's arm is a spring–damper (no mass of its own).

The tray's tilt is the angle between its normal (its z axis) and the vertical; its frame is the
hand's turned back by the grasp's roll (the hand holds the tray 0.1 rad rolled, as in the
demonstrations).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from compliant.checks import as_generator
from compliant.data.synthetic import TRAY_GRASP
from compliant.manifolds import (
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    quat_to_matrix,
)
from compliant.sim import tray_kernel as K

#: The demonstrated force pattern [N] (times sin(π s)) and the torque's lever along the hand's
#: x [m] (:func:`compliant.data.synthetic.level_tray_transport`).
DEMO_FORCE = np.array([2.0, -1.0, -5.0])
DEMO_LEVER = np.array([0.05, 0.0, 0.0])

#: Controller of the hand: ``u = controller(step, zeta)`` with ζ = [x, q, ẋ, ω, f, τ] (19,)
#: measured, u (6,) [m/s², rad/s²].
Controller = Callable[[int, np.ndarray], np.ndarray]


# Scalar quaternion helpers for the per-step pose error (the world's own step is compiled,
# :mod:`compliant.sim.tray_kernel`): numpy's vectorised versions cost ~10 µs a call on (4,)
# arrays. Same conventions as compliant.manifolds (w first, base-frame rotation vectors, log
# the shorter way).
def _qmul(p, q) -> np.ndarray:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def _qconj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _qlog(q) -> np.ndarray:
    """Rotation vector of a unit quaternion, the shorter way [rad]."""
    w, x, y, z = q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 / w * (1.0 + s * s / (3.0 * w * w)) if s < 1e-8 else 2.0 * math.atan2(s, w) / s
    return np.array([k * x, k * y, k * z])


def step_pose_error(zeta, zeta_bar) -> np.ndarray:
    """:func:`compliant.gains.pose_intervention.pose_error` of one state (19,) → (18,), on
    the scalar helpers (equal to it to rounding)."""
    out = np.empty(18)
    out[:3] = zeta[:3] - zeta_bar[:3]
    out[3:6] = _qlog(_qmul(zeta[3:7], _qconj(zeta_bar[3:7])))
    out[6:] = zeta[7:] - zeta_bar[7:]
    return out


def rot_z(yaw) -> np.ndarray:
    """Rotation about z by ``yaw`` [rad], (3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def min_jerk(u) -> np.ndarray:
    """10u³ − 15u⁴ + 6u⁵ on u clipped to [0, 1] (Flash & Hogan 1985)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


@dataclass(frozen=True)
class TrayPose:
    """Pose of the tray on its support: centre [m] and yaw [rad] (it rests level)."""

    position: np.ndarray
    yaw: float

    def quaternion(self) -> np.ndarray:
        """The level tray's orientation (4,), w first."""
        return np.array([np.cos(0.5 * self.yaw), 0.0, 0.0, np.sin(0.5 * self.yaw)])


@dataclass(frozen=True)
class TrayScene:
    """Physical parameters and timing (SI units)."""

    duration: float = 4.0  # s, as the demonstrations
    dt: float = 0.004  # s, a 250 Hz controller
    motion_fraction: float = 0.85  # the carry takes this part of the duration, then rests
    lift: float = 0.15  # m, apex of the hand's bell-shaped path
    grasp_roll: float = 0.1  # rad, the hand's roll in the tray's frame
    partner_grip: tuple = (0.3, 0.0, 0.05)  # m, the partner's grip in the tray's frame
    tray_mass: float = 1.5  # kg
    tray_size: tuple = (0.5, 0.35)  # m, the plate's length (tray x) and width (tray y)
    partner_stiffness: float = 500.0  # N/m, the partner's arm at its grip
    partner_damping: float = 40.0  # N·s/m
    partner_rot_stiffness: float = 60.0  # N·m/rad, its two-handed grip on the tray's edge
    partner_rot_damping: float = 4.0  # N·m·s/rad
    carry: tuple = (0.05, 0.95)  # the carry: path progress s within these bounds
    max_tilt: float = np.deg2rad(45.0)  # rad, a run past this failed (the load slid off)

    @property
    def times(self) -> np.ndarray:
        """Time grid [s], (T,)."""
        return np.arange(round(self.duration / self.dt) + 1) * self.dt

    @property
    def progress(self) -> np.ndarray:
        """Path progress s (T,) of the nominal carry: minimum-jerk over the motion part."""
        return min_jerk(self.times / (self.motion_fraction * self.duration))

    @property
    def lever(self) -> np.ndarray:
        """From the hand to the partner's grip in the tray's frame [m], (3,)."""
        return np.asarray(self.partner_grip) - TRAY_GRASP

    @property
    def inertia(self) -> np.ndarray:
        """J in the hand's frame [kg·m²], (3, 3): the rendered 1 kg·m² I plus the tray (a
        uniform plate whose centre is at −TRAY_GRASP from the hand), by the parallel-axis
        theorem; the grasp's 0.1 rad roll is neglected in the plate's axes."""
        m, (a, b) = self.tray_mass, self.tray_size
        plate = m / 12.0 * np.diag([b**2, a**2, a**2 + b**2])
        r = -TRAY_GRASP
        return np.eye(3) + plate + m * (r @ r * np.eye(3) - np.outer(r, r))

    def grasp_quaternion(self) -> np.ndarray:
        """The hand's orientation in the tray's frame (4,): roll about x."""
        return np.array([np.cos(0.5 * self.grasp_roll), np.sin(0.5 * self.grasp_roll), 0, 0])

    def carrying(self) -> np.ndarray:
        """(T,) bool: the steps of the carry."""
        s = self.progress
        return (s >= self.carry[0]) & (s <= self.carry[1])


def tray_quaternion(scene: TrayScene, hand_q: np.ndarray) -> np.ndarray:
    """The tray's orientation (..., 4) from the hand's: q_tray = q_hand ⊗ q_grasp*."""
    return quat_multiply(hand_q, quat_conjugate(scene.grasp_quaternion()))


def tilt(q_tray: np.ndarray) -> np.ndarray:
    """Angle between the tray's normal and the vertical [rad], (...,)."""
    R = quat_to_matrix(np.asarray(q_tray, dtype=float))
    return np.arccos(np.clip(R[..., 2, 2], -1.0, 1.0))


def yaw_of(q_tray: np.ndarray) -> np.ndarray:
    """Heading of the tray's x axis in the horizontal plane [rad], (...,)."""
    R = quat_to_matrix(np.asarray(q_tray, dtype=float))
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def hand_target(scene: TrayScene, pose: TrayPose) -> tuple[np.ndarray, np.ndarray]:
    """Where the hand holds the tray at ``pose``: position (3,) [m] and orientation (4,)."""
    R = rot_z(pose.yaw)
    q = quat_multiply(quat_from_matrix(R), scene.grasp_quaternion())
    return pose.position + R @ TRAY_GRASP, q


def nominal_path(scene: TrayScene, start: TrayPose, goal: TrayPose):
    """The demonstrations' path for these poses (``level_tray_transport`` without its noise):
    hand position (T, 3) [m] and the tray's orientation (T, 4), interpolated on the geodesic."""
    s = scene.progress
    (x0, _), (x1, _) = hand_target(scene, start), hand_target(scene, goal)
    x = np.outer(1 - s, x0) + np.outer(s, x1)
    x[:, 2] += scene.lift * np.sin(np.pi * s)
    q0, q1 = start.quaternion(), goal.quaternion()
    turn = quat_log(quat_multiply(q1, quat_conjugate(q0)))
    return x, quat_multiply(quat_exp(s[:, None] * turn), q0)


@dataclass(frozen=True)
class PartnerVariation:
    """How the partner departs from the nominal carry.

    Attributes
    ----------
    yaw_bump : float
        Its plan of the tray's yaw is off by ``yaw_bump sin(π s)`` [rad] during the carry.
    yaw_end_error : float
        And by ``yaw_end_error · s`` [rad]: where it means to put the tray down.
    lift : float
        Its uneven lift: a vertical force ``lift sin(π s)`` [N] at its grip.
    """

    yaw_bump: float = 0.0
    yaw_end_error: float = 0.0
    lift: float = 0.0


def random_partner(
    rng, yaw_bump=(0.1, 0.2), yaw_end_std: float = np.deg2rad(2.0), lift=(6.0, 12.0)
) -> PartnerVariation:
    """A partner with a yaw bump and an uneven lift of random sign and of magnitude uniform
    in the given ranges [rad], [N], and a Gaussian placement error in yaw [rad]."""
    rng = as_generator(rng)

    def signed(bounds):
        return float(rng.choice([-1.0, 1.0]) * rng.uniform(*bounds))

    return PartnerVariation(
        signed(yaw_bump), float(yaw_end_std * rng.standard_normal()), signed(lift)
    )


def partner_plan(scene: TrayScene, start: TrayPose, goal: TrayPose, var: PartnerVariation):
    """The partner's plan: its grip's position (T, 3) [m] and velocity (T, 3) [m/s], the
    tray's orientation (T, 4) and angular velocity (T, 3) [rad/s] it means, its lift (T,) [N].
    The tray turned about its centre by the partner's yaw offset."""
    s = scene.progress
    x, q_nom = nominal_path(scene, start, goal)
    offset = var.yaw_bump * np.sin(np.pi * s) + var.yaw_end_error * s
    turn = np.stack([np.cos(0.5 * offset), 0 * s, 0 * s, np.sin(0.5 * offset)], -1)
    q = quat_multiply(turn, q_nom)
    R_nom, R = quat_to_matrix(q_nom), quat_to_matrix(q)
    centre = x - R_nom @ TRAY_GRASP
    grip = centre + R @ np.asarray(scene.partner_grip)
    dt = scene.dt
    dq = quat_multiply(q[1:], quat_conjugate(q[:-1]))
    omega = np.zeros_like(x)
    omega[1:] = quat_log(dq) / dt
    return grip, np.gradient(grip, dt, axis=0), q, omega, var.lift * np.sin(np.pi * s)


@dataclass
class TrayLog:
    """What one run records on the time grid (T steps).

    Attributes
    ----------
    t : (T,) [s]; x, dx : (T, 3) hand [m, m/s]; q : (T, 4) hand orientation (w first);
    omega : (T, 3) [rad/s]; f, torque : (T, 3) sensed wrench at the hand [N, N·m];
    u : (T, 6) command [m/s², rad/s²]; partner_force, partner_torque : (T, 3) the wrench of
    the partner's grip, what it feels [N, N·m]; tilt : (T,) the tray's [rad]; yaw : (T,) the
    tray's heading [rad]; steps : rows recorded; failure : why the run failed (empty if it
    did not); diverged : ``bool(failure)``.
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    f: np.ndarray
    torque: np.ndarray
    u: np.ndarray
    partner_force: np.ndarray
    partner_torque: np.ndarray
    tilt: np.ndarray
    yaw: np.ndarray
    steps: int = 0
    failure: list[str] = field(default_factory=list)

    @property
    def diverged(self) -> bool:
        return bool(self.failure)

    @classmethod
    def zeros(cls, t):
        n = len(t)
        v = [np.zeros((n, 3)) for _ in range(2)]
        q = np.zeros((n, 4))
        w = [np.zeros((n, 3)) for _ in range(3)]
        return cls(
            t,
            *v,
            q,
            *w,
            np.zeros((n, 6)),
            np.zeros((n, 3)),
            np.zeros((n, 3)),
            np.zeros(n),
            np.zeros(n),
        )


def simulate(
    scene: TrayScene,
    start: TrayPose,
    goal: TrayPose,
    controller: Controller,
    partner: PartnerVariation | None = None,
) -> TrayLog:
    """Carry the tray once, from the hand's grasp at ``start`` (at rest) toward ``goal``.

    Parameters
    ----------
    scene : TrayScene
    start, goal : TrayPose
        The tray's initial pose and its target (the partner plans toward it).
    controller : callable
        ``u = controller(step, zeta)``, ζ = [x, q, ẋ, ω, f, τ] (19,).
    partner : PartnerVariation, optional
        The partner's own departure from the nominal carry.

    Returns
    -------
    TrayLog
        A run whose state became non-finite, left a 10 m box or tilted the tray past
        ``scene.max_tilt`` is stopped there and failed.
    """
    var = partner or PartnerVariation()
    t = scene.times
    dt = scene.dt
    grip_p, grip_v, q_p, omega_p, lift = partner_plan(scene, start, goal, var)
    log = TrayLog.zeros(t)
    st = np.zeros(K.N_STATE)
    x, q = hand_target(scene, start)
    st[K.S_X : K.S_X + 3], st[K.S_Q : K.S_Q + 4] = x, q
    c = np.zeros(K.N_CONST)
    c[K.C_J : K.C_J + 9] = scene.inertia.ravel()
    c[K.C_LEVER : K.C_LEVER + 3] = scene.lever
    c[K.C_GCONJ : K.C_GCONJ + 4] = quat_conjugate(scene.grasp_quaternion())
    c[K.C_KP], c[K.C_DP] = scene.partner_stiffness, scene.partner_damping
    c[K.C_KR], c[K.C_DR] = scene.partner_rot_stiffness, scene.partner_rot_damping
    c[K.C_FDEM : K.C_FDEM + 3], c[K.C_LDEM : K.C_LDEM + 3] = DEMO_FORCE, DEMO_LEVER
    c[K.C_DT], c[K.C_TILT] = dt, scene.max_tilt
    plan = np.empty((len(t), K.N_PLAN))
    plan[:, K.P_GRIP : K.P_GRIP + 3], plan[:, K.P_GRIP_V : K.P_GRIP_V + 3] = grip_p, grip_v
    plan[:, K.P_Q : K.P_Q + 4], plan[:, K.P_OMEGA : K.P_OMEGA + 3] = q_p, omega_p
    plan[:, K.P_LIFT], plan[:, K.P_S] = lift, scene.progress
    rows = np.zeros((len(t), K.N_ROW))
    zeta = np.empty(19)
    for i in range(len(t)):
        if not K.sense(i, st, c, plan, zeta, rows):
            log.failure.append(
                f"stopped at t = {t[i]:.3f} s: the state left a 10 m box or became non-finite"
            )
            break
        u = np.ascontiguousarray(controller(i, zeta), dtype=float)
        if u.shape != (6,):  # the compiled step reads six numbers
            u = np.ascontiguousarray(np.broadcast_to(u, (6,)))
        log.steps = i + 1
        if not K.advance(i, u, st, c, zeta, rows):
            log.failure.append(
                f"the tray tilted by {np.rad2deg(rows[i, K.L_TILT]):.0f}° at t = {t[i]:.3f} s "
                f"(limit {np.rad2deg(scene.max_tilt):.0f}°): the load slid off"
            )
            break
    _unpack(rows[: log.steps], log)
    return log


def _unpack(rows: np.ndarray, log: TrayLog) -> None:
    """The compiled step's log rows (steps, 33) into ``log``'s first rows."""
    n = len(rows)
    for name, col, width in (
        ("x", K.L_X, 3), ("dx", K.L_V, 3), ("q", K.L_Q, 4), ("omega", K.L_W, 3),
        ("f", K.L_F, 3), ("torque", K.L_TAU, 3), ("u", K.L_U, 6),
        ("partner_force", K.L_FP, 3), ("partner_torque", K.L_TAUP, 3),
    ):  # fmt: skip
        getattr(log, name)[:n] = rows[:, col : col + width]
    log.tilt[:n], log.yaw[:n] = rows[:, K.L_TILT], rows[:, K.L_YAW]


def score_tray(log: TrayLog, scene: TrayScene, goal: TrayPose) -> dict:
    """The run's numbers, SI units.

    Returns
    -------
    dict
        ``placement_orientation_error_rad`` (angle between the tray's orientation at the end
        and the level tray at the goal's yaw), ``placement_error_m`` (the hand from its place
        at the goal), ``carry_peak_tilt_rad``, ``carry_rms_tilt_rad`` (over the carry),
        ``partner_carry_peak_torque_Nm``, ``partner_carry_rms_torque_Nm`` (the torque the
        partner's grip feels, over the carry), ``partner_carry_peak_force_N``, ``diverged``,
        ``failure``. A failed run's numbers are inf.
    """
    if log.diverged or log.steps < len(log.t):
        inf = float("inf")
        keys = (
            "placement_orientation_error_rad",
            "placement_error_m",
            "carry_peak_tilt_rad",
            "carry_rms_tilt_rad",
            "partner_carry_peak_torque_Nm",
            "partner_carry_rms_torque_Nm",
            "partner_carry_peak_force_N",
        )
        return {**dict.fromkeys(keys, inf), "diverged": True, "failure": list(log.failure)}
    carry = scene.carrying()
    x_goal, q_goal = hand_target(scene, goal)
    err = quat_log(quat_multiply(log.q[-1], quat_conjugate(q_goal)))
    torque = np.linalg.norm(log.partner_torque[carry], axis=1)
    return {
        "placement_orientation_error_rad": float(np.linalg.norm(err)),
        "placement_error_m": float(np.linalg.norm(log.x[-1] - x_goal)),
        "carry_peak_tilt_rad": float(log.tilt[carry].max()),
        "carry_rms_tilt_rad": float(np.sqrt(np.mean(log.tilt[carry] ** 2))),
        "partner_carry_peak_torque_Nm": float(torque.max()),
        "partner_carry_rms_torque_Nm": float(np.sqrt(np.mean(torque**2))),
        "partner_carry_peak_force_N": float(np.linalg.norm(log.partner_force[carry], axis=1).max()),
        "diverged": False,
        "failure": [],
    }
