"""The flange's recorded pose in a ROS bag: :func:`compliant.data.read_bag` with ``pose=TOPIC``.

A robot whose driver publishes its tool pose (a Panda's or a UR's Cartesian state), or a
motion-capture system tracking a hand-held tool, records no joint states; the flange's
position and orientation are then read from the pose messages themselves, with no forward
kinematics:

- message types: ``geometry_msgs/msg/PoseStamped`` (``pose.position``, ``pose.orientation``),
  ``PoseWithCovarianceStamped`` (``pose.pose``; the covariance is not read) and
  ``TransformStamped`` (``transform.translation``, ``transform.rotation``; ``header.frame_id``
  is the parent frame, ``child_frame_id`` is not read).
- ``header.frame_id`` names the base frame — a name in ``BASE_FRAME_NAMES`` (``world``,
  ``base``, ``base_link``) or, when a robot is given, one of its bodies at the base — and the
  messages of one topic name one frame. Any other frame is refused, naming the topic and the
  frame: there is no tf tree to move a pose from it. An empty ``frame_id`` (a driver that leaves
  it unset) is taken as the base frame, a stated repair. A leading ``/`` is dropped.
- the quaternion is read in ROS order x, y, z, w and stored w first (compliant's order). A norm
  within :data:`compliant.manifolds.UNIT_TOL` (1e-6, the Demonstration's tolerance) of 1 is
  kept as recorded; one off by more, up to :data:`POSE_QUATERNION_TOL` (1e-3), is normalised, a
  stated repair (a driver's float32 arithmetic stays within 1e-6; a pose typed with three or
  four digits, ``0.707 0 0 0.707``, is off by 1.5e-4); one off by more, or all zeros (an unset
  orientation), is refused naming the topic and the message. Signs are left as recorded: the
  :class:`Demonstration` makes them continuous and counts the flips.
- resampling: positions linearly, orientations by spherical linear interpolation (slerp,
  Shoemake 1985, "Animating rotation with quaternion curves", SIGGRAPH) between the two
  messages around each sample, the shorter way whatever their signs.
- a wrench in the flange's frame is turned by the recorded orientation at the same instant; in
  another frame (a sensor mount) it needs the robot's MJCF with a site of that name rigidly
  attached to the flange's body, whose fixed offset from the flange places it.
"""

from __future__ import annotations

import numpy as np

from compliant.manifolds import UNIT_TOL, quat_conjugate, quat_exp, quat_log, quat_multiply

POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
)

#: Largest | ‖q‖ − 1 | of a recorded flange quaternion that is normalised (a stated repair);
#: beyond it the pose is refused. Below :data:`compliant.manifolds.UNIT_TOL` it is kept.
POSE_QUATERNION_TOL = 1e-3

#: How far [m, and in each rotation-matrix entry] a site's offset from the flange may vary
#: over the robot's joint range for the site to count as rigidly attached to the flange.
RIGID_TOL = 1e-9


def check_one_source(joints, pose) -> None:
    """Refuse both or neither of ``joints`` and ``pose``: one stream places the flange."""
    if (joints is None) == (pose is None):
        raise ValueError(
            f"pose: expected exactly one of joints (a sensor_msgs/msg/JointState topic, through "
            f"the robot's forward kinematics) and pose (a geometry_msgs/msg/PoseStamped topic "
            f"of the flange), got {'both' if joints else 'neither'}"
        )


def check_lead(kinematics, joints, pose, ignore_joints) -> tuple[str, str]:
    """("joints" or "pose", its topic): the stream that places the flange, exactly one."""
    for argument, topic in (("joints", joints), ("pose", pose)):
        if topic is not None and (not isinstance(topic, str) or not topic):
            raise ValueError(f"{argument}: expected a topic name, got {topic!r}")
    check_one_source(joints, pose)
    if joints is not None and kinematics is None:
        raise ValueError(
            "kinematics: joints need the robot's forward kinematics (e.g. load_arm('lwr4')); "
            "without a robot, read the flange's pose with pose"
        )
    if pose is not None and ignore_joints:
        raise ValueError(
            f"ignore_joints: {list(ignore_joints)!r} given with pose; it names joints of "
            "joint-state messages, which pose does not read"
        )
    return ("joints", joints) if joints else ("pose", pose)


def pose_values(
    topic: str, messages: list, argument: str = "pose"
) -> tuple[np.ndarray, str | None]:
    """Positions and quaternions (N, 7) [x, y, z, w, qx, qy, qz] of the messages (w first),
    and the repair made to their norms (None when none was needed). The flange's poses
    (``pose``) and the task frames' (``frames``) are read by the same rule.

    Raises
    ------
    ValueError
        Naming ``argument``, the topic and the message: a value not finite, a quaternion that
        is zero or off unit by more than :data:`POSE_QUATERNION_TOL`.
    """
    values = np.array([_decode(msg) for _, _, msg in messages], dtype=float).reshape(-1, 7)
    if not np.all(np.isfinite(values)):
        k = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise ValueError(f"{argument}: message {k} on topic {topic!r} holds NaN or inf")
    norm = np.linalg.norm(values[:, 3:], axis=1)
    off = np.abs(norm - 1.0)
    if np.any(off > POSE_QUATERNION_TOL):
        k = int(np.argmax(off > POSE_QUATERNION_TOL))
        unset = " (all zeros: an unset orientation)" if norm[k] == 0.0 else ""
        raise ValueError(
            f"{argument}: message {k} on topic {topic!r} has an orientation quaternion of norm "
            f"{norm[k]:.9g}{unset}, expected a unit quaternion (|‖q‖ − 1| ≤ "
            f"{POSE_QUATERNION_TOL:g}; compliant does not guess an orientation)"
        )
    fixed = off > UNIT_TOL
    if not fixed.any():
        return values, None
    values[fixed, 3:] /= norm[fixed, None]
    return values, (
        f"{argument}: {int(fixed.sum())} of {len(values)} messages on topic {topic!r} have an "
        f"orientation quaternion whose norm is off 1 by up to {off.max():.3g} (more than "
        f"{UNIT_TOL:g}, at most {POSE_QUATERNION_TOL:g}); normalised"
    )


def _decode(msg) -> list[float]:
    """[position, w, x, y, z] of a PoseStamped, PoseWithCovarianceStamped or TransformStamped."""
    if hasattr(msg, "transform"):
        p, o = msg.transform.translation, msg.transform.rotation
    else:
        pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
        p, o = pose.position, pose.orientation
    return [p.x, p.y, p.z, o.w, o.x, o.y, o.z]  # ROS's x, y, z, w → w first


def recorded_frame_id(topic: str, messages: list, argument: str, why: str) -> str:
    """The one ``header.frame_id`` the messages of ``topic`` name ("" if unset); more than
    one is refused, naming ``argument`` and what the one frame is (``why``)."""
    ids = sorted({str(getattr(msg.header, "frame_id", "")) for _, _, msg in messages})
    if len(ids) > 1:
        raise ValueError(
            f"{argument}: the messages on topic {topic!r} name {len(ids)} frames in "
            f"header.frame_id {ids}; expected one ({why})"
        )
    return ids[0] if ids else ""


def pose_frame(topic: str, messages: list, base_names) -> tuple[str, str | None]:
    """The recorded ``header.frame_id`` of the pose messages, checked to be the base frame,
    and the repair made (an empty one taken as the base), if any."""
    frame_id = recorded_frame_id(
        topic, messages, "pose", "the base frame the flange's pose is given in"
    )
    if not frame_id:
        return frame_id, (
            f"pose: the messages on topic {topic!r} leave header.frame_id empty; taken as the "
            "base frame"
        )
    if frame_id.lstrip("/") not in base_names:
        raise ValueError(
            f"pose: topic {topic!r} is in frame {frame_id!r} (header.frame_id), expected the "
            f"robot's base frame (one of {list(base_names)}); there is no tf tree to move a "
            "pose from another frame"
        )
    return frame_id, None


def slerp(stamps: np.ndarray, Q: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Unit quaternions (T, 4) at the instants ``grid`` (T,) [ns] by spherical linear
    interpolation of the recorded ``Q`` (N, 4), w first, at ``stamps`` (N,) [ns], increasing.

    Between the messages k and k + 1 around a sample, q = q_k ⊗ exp(s log(q_k* ⊗ q_{k+1})) with
    s ∈ [0, 1] the sample's fraction of the interval: rotation at constant angular velocity
    along the shorter arc (the log's shorter way: the signs of q_k, q_{k+1} do not matter; q
    takes q_k's sign). A sample at a stamp is that message's quaternion exactly; outside the
    stamps the nearest is held, as ``np.interp`` does for positions.
    """
    ref = int(grid[0])
    t = (np.asarray(stamps) - ref).astype(float)
    g = (np.asarray(grid) - ref).astype(float)
    k = np.clip(np.searchsorted(t, g, side="right") - 1, 0, t.size - 1)
    after = np.minimum(k + 1, t.size - 1)  # at or past the last stamp: that message, s = 0
    span = np.where(after > k, t[after] - t[k], 1.0)
    s = np.clip((g - t[k]) / span, 0.0, 1.0) * (after > k)
    relative = quat_multiply(quat_conjugate(Q[k]), Q[after])
    return quat_multiply(Q[k], quat_exp(s[:, None] * quat_log(relative)))


def site_offset(kinematics, frame: str, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """The pose (d (3,) [m], R_d (3, 3)) of the robot's site ``frame`` in the flange's frame,
    checked constant over the joint range (the site rigidly attached to the flange's body):
    with a recorded flange pose (x, R), the site is at x + R d, turned R R_d."""
    if kinematics is None:
        raise ValueError(
            f"wrench: topic {topic!r} is in frame {frame!r}, neither the base nor the flange; "
            "placing a sensor's frame needs the robot's MJCF with a site of that name: pass "
            "kinematics"
        )
    offsets = []
    for q in _joint_samples(kinematics):
        x, R = kinematics.forward_kinematics(q)
        p, S = kinematics.forward_kinematics(q, frame=frame)
        offsets.append((R.T @ (p - x), R.T @ S))
    (d, Rd), rest = offsets[0], offsets[1:]
    if any(np.abs(e - d).max() > RIGID_TOL or np.abs(E - Rd).max() > RIGID_TOL for e, E in rest):
        raise ValueError(
            f"wrench: topic {topic!r} is in frame {frame!r}, a site of the robot that moves "
            "relative to its flange (a joint between them); with pose the joints are not "
            "recorded, so its pose is unknown (read joints instead)"
        )
    return d, Rd


def _joint_samples(kinematics) -> list[np.ndarray]:
    """Home (or the middle of the limits) and two postures across the joint range."""
    limits = np.asarray(getattr(kinematics, "joint_limits", None), dtype=float)
    n = len(kinematics.joint_names)
    if limits.shape != (n, 2):
        limits = np.tile([-1.0, 1.0], (n, 1))
    lo, hi = limits.T
    home = getattr(kinematics, "home", None)
    home = 0.5 * (lo + hi) if home is None else np.asarray(home, dtype=float)
    return [home, lo + 0.3 * (hi - lo), hi - 0.2 * (hi - lo)]


def quaternion_matrix(quaternion) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in ROS order x, y, z, w.

    The standard formula R = (w² − vᵀv) I + 2 v vᵀ + 2 w [v]ₓ for q = (v, w).
    """
    q = np.asarray(quaternion, dtype=float)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
