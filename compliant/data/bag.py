"""ROS bags in: joint states, a wrist wrench and task frames recorded on a robot → demonstrations.

:func:`read_bag` reads a ROS 2 bag (a folder with ``metadata.yaml`` and SQLite3 ``.db3`` or MCAP
``.mcap`` storage) or a ROS 1 ``.bag`` file with the pure-Python ``rosbags`` package (the
``compliant[ros]`` extra; no ROS installation), and turns it into a :class:`DemoSet` in the
robot's base frame:

- ``sensor_msgs/msg/JointState`` → joint positions, matched **by name** to the robot's joints
  (the message's order does not matter) → flange positions x and rotations R through the
  robot's forward kinematics, which the caller passes in (:class:`Kinematics`, e.g. a
  ``MujocoArm`` from ``compliant.sim.user_arm.load_arm("lwr4" | "wam" | "ARM.xml")``: the data
  layer does not load the simulator itself). The orientation R becomes the demonstration's
  ``quat`` (unit quaternions w-first, :func:`compliant.manifolds.quat_from_matrix`, signs made
  continuous as every ``quat`` input is). Velocities dx and angular velocities ω are
  second-order finite differences of the resampled x and quat (:class:`Demonstration`); the
  messages' own ``velocity`` field is not read.
- ``geometry_msgs/msg/WrenchStamped`` → force f [N] and torque τ [N m] as the sensor reports
  them (no sign change), in the frame its ``header.frame_id`` names (the ROS message's
  "reference coordinate frame"; the torque is about that frame's origin):

  - the robot's base frame — a name in :data:`BASE_FRAME_NAMES` (``world``, ``base``,
    ``base_link``) or a body of the robot at the base (:attr:`Kinematics.base_bodies`: the
    built-in arms' ``world`` and ``base``) — is taken as it is: the force is not rotated;
  - a frame of the robot (a site of its MJCF: ``flange``, or a sensor mount such as
    ``ft_sensor``) with pose (p_s, R_s) from forward kinematics at the same instant:
    ``f = R_s f_s`` and ``τ = R_s τ_s + (p_s − p_flange) × f`` (the moment of a wrench moved
    from point p_s to the flange origin);
  - any other name (another robot's link, a tf frame the model lacks) is refused, naming the
    topic and the frame: there is no tf tree to look it up in. A URDF link's name becomes
    known by adding a site of that name to the MJCF where the link's frame is.

  The torque kept is about the **flange origin, in base-frame axes** (a base-frame wrench's
  torque, about the base origin, is moved there the same way, with p_s = 0; a driver that
  publishes base-frame axes with the torque about its tool point instead departs from the
  message's convention: its force is read right, its torque off by −p_tool × f). A leading
  ``/`` of a ROS 1 frame name is dropped. ``wrench_frame`` says the frame of messages whose
  ``frame_id`` is empty (some drivers leave it unset); one that contradicts a recorded
  ``frame_id`` is refused, and a wrench without either is refused.
  The messages of one topic must name one frame.
- or, with ``pose`` instead of ``joints``, the flange's recorded pose (``PoseStamped``,
  ``PoseWithCovarianceStamped`` or ``TransformStamped``, in the base frame) → x and quat with
  no forward kinematics (:mod:`compliant.data.bag_pose`: frames, quaternion order and norm,
  slerp); a wrench in the flange frame is turned by that pose, one at a sensor site needs the
  robot (its MJCF site's fixed offset from the flange).
- ``geometry_msgs/msg/PoseStamped`` → task-parameter :class:`Frame` (report §1.1), the pose in
  the base frame (``header.frame_id`` not interpreted): at every sample the latest pose at or
  before it (held, not interpolated); a frame constant over a demonstration is a constant
  ``Frame``, otherwise a moving one.

Clock: every stream is timed by its messages' ``header.stamp``. Stamps out of order are sorted
(a stated repair); a repeated stamp keeps the first message (a stated repair); a stream whose
stamps are all zero (a driver that leaves them unset) is timed by the bag's log time (a stated
repair); headerless marker messages (``std_msgs/msg/Empty``, ``String``) are timed by the log
time, taken to be the same clock. Resampling: the joint positions (or the recorded pose:
positions linearly, orientations by slerp) and the wrench are linearly interpolated onto one
grid at ``rate`` Hz (default: the joint or pose stream's median rate) over the span every
stream covers (a demonstration trimmed by more than one period of a stream at its start or end
is a stated repair); a stream silent for more than :data:`DROPOUT_PERIODS` of its median
periods inside a demonstration has dropped out, and that is refused rather than filled in.

Splitting: ``split=("gap", s)`` starts a new demonstration where the joint (or pose) stream
pauses for more than s seconds; ``split=("topic", name)`` starts one at every message on that
topic, except a ``std_msgs/msg/String`` whose data is "stop", which ends the current one
(joint states or poses before the first start or after a stop are dropped, a stated repair).
Every repair is returned in :attr:`BagDemos.repairs` and issued as a :class:`BagRepairWarning`.

The flange rotations and joint positions are returned beside the demonstrations
(:attr:`BagDemos.rotations`, :attr:`BagDemos.q`); a DemoSet file has no field for joint
positions, so ``compliant import bag`` writes positions, velocities, orientations, angular
velocities, force, torque and frames.

Rate: ``rate`` is at most :data:`MAX_RATE_FACTOR` times the fastest recorded stream's median
rate (joint states, wrench or poses); faster resampling would only interpolate.

The message definitions are those of ROS 2 (``sensor_msgs/msg/JointState``: ``header``,
``name``, ``position``, ...; ``geometry_msgs/msg/WrenchStamped``: ``header``, ``wrench.force``,
``wrench.torque``;
``PoseStamped``: ``pose.position``, ``pose.orientation`` as a unit quaternion x, y, z, w) —
https://docs.ros2.org/latest/api/sensor_msgs/msg/JointState.html and the geometry_msgs pages.
"""

from __future__ import annotations

import itertools
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from compliant.checks import check_positive
from compliant.data import bag_pose
from compliant.data.bag_pose import quaternion_matrix
from compliant.data.demonstration import Demonstration, DemoSet
from compliant.data.frame import Frame
from compliant.manifolds import quat_from_matrix, quat_to_matrix

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
POSE = "geometry_msgs/msg/PoseStamped"

#: A stream silent for longer than this many of its median periods inside a demonstration has
#: dropped out (a sensor that stopped); resampling does not fill such a gap.
DROPOUT_PERIODS = 5.0

#: Largest number of samples one demonstration may have after resampling (a guard against a
#: ``rate`` in kHz over hours, which would exhaust memory before failing).
MAX_SAMPLES = 5_000_000

#: How far [rad or m] a joint may read beyond the robot's limits (a real arm's encoders can
#: pass a soft limit slightly); further, the bag is not of this robot or not in radians.
JOINT_LIMIT_MARGIN = 0.02


#: ``rate`` may exceed the fastest recorded stream's median rate by this factor at most (room
#: for jitter in its stamps). Faster resampling only interpolates between the recorded samples
#: — it adds no information — and ``rate=1e6`` filled 3.6 GB before it failed.
MAX_RATE_FACTOR = 1.1

#: ``header.frame_id`` values taken as the robot's base frame (the frame forward kinematics
#: reports in) besides the robot's own :attr:`Kinematics.base_bodies`: the names ROS drivers
#: give it. One that is a body of the robot away from the base does not count.
BASE_FRAME_NAMES = ("world", "base", "base_link")

_NS = 1_000_000_000


class BagRepairWarning(UserWarning):
    """A repair :func:`read_bag` made to the recording (sorted stamps, trimmed ends, ...)."""


class Kinematics(Protocol):
    """What :func:`read_bag` needs of a robot: its joint names and the flange's pose.

    Attributes
    ----------
    joint_names : tuple of str
        The n joint names, in the order ``forward_kinematics`` takes them.
    frames : tuple of str, optional
        The names ``forward_kinematics`` takes as ``frame`` (a wrench's ``header.frame_id`` and
        ``wrench_frame`` are checked against them; without it only ``"flange"`` is known).
    bodies, base_bodies : tuple of str, optional
        The robot's body names, and those whose frame is the base frame (a ``MujocoArm``'s
        ``"world"`` and ``"base"``); a ``frame_id`` among ``base_bodies`` or
        :data:`BASE_FRAME_NAMES` (but not another of ``bodies``) is the base frame.
    joint_limits : ndarray, shape (n, 2), optional
        Lower and upper joint positions [rad]; when present, readings beyond them (by more
        than :data:`JOINT_LIMIT_MARGIN`) are refused.
    """

    joint_names: tuple[str, ...]

    def forward_kinematics(self, q, frame: str = "flange") -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and rotation (3, 3) of ``frame`` in the base frame at q (n,)."""


@dataclass(frozen=True)
class BagDemos:
    """What :func:`read_bag` read.

    Attributes
    ----------
    demos : DemoSet
        t (T,) [s] from each demonstration's start, x (T, 3) flange position [m], dx (T, 3)
        [m/s], quat (T, 4) flange orientation (w first, base frame), omega (T, 3) [rad/s]
        (base frame), frames (with frame topics) and, with a wrench topic, f (T, 3) force [N]
        in base-frame axes and torque (T, 3) [N m] about the flange origin in base-frame axes.
    q : tuple of ndarray, shape (T, n)
        Joint positions [rad] on the same grid, in the order of ``kinematics.joint_names``;
        empty with ``pose`` (no joints recorded).
    rotations : tuple of ndarray, shape (T, 3, 3)
        Flange rotations in the base frame.
    start_s : ndarray, shape (n_demos,)
        Each demonstration's first sample on the bag's clock [s] (header stamps).
    rate : float
        The common sample rate [Hz].
    repairs : tuple of str
        Every repair made, in words (also issued as :class:`BagRepairWarning`).
    wrench_frame : str or None
        The frame the wrench was measured in: ``"base"`` or a frame (site) of the robot;
        ``None`` without a wrench topic.
    wrench_frame_id : str or None
        The messages' ``header.frame_id`` as recorded (``""`` when the driver left it empty
        and ``wrench_frame`` said the frame); ``None`` without a wrench topic.
    pose_frame_id : str or None
        With ``pose``: its messages' ``header.frame_id`` as recorded (``""``: taken as the
        base); ``None`` with ``joints``.
    """

    demos: DemoSet
    q: tuple[np.ndarray, ...]
    rotations: tuple[np.ndarray, ...]
    start_s: np.ndarray
    rate: float
    repairs: tuple[str, ...]
    wrench_frame: str | None = None
    wrench_frame_id: str | None = None
    pose_frame_id: str | None = None


@dataclass
class _Stream:
    """One topic's messages in stamp order: stamps [ns] (N,) int64 and values (N, k)."""

    topic: str
    argument: str
    stamps: np.ndarray
    values: np.ndarray

    def period_ns(self) -> float:
        steps = np.diff(self.stamps)
        return float(np.median(steps)) if steps.size else np.inf


def parse_split(text: str) -> tuple[str, float | str]:
    """``"gap=SECONDS"`` → ``("gap", seconds)``, ``"topic=TOPIC"`` → ``("topic", name)``.

    Raises
    ------
    ValueError
        Naming ``split`` and the two accepted forms.
    """
    kind, sep, value = str(text).partition("=")
    if sep and kind == "gap":
        try:
            return "gap", check_positive("split", value)
        except ValueError:
            pass
    if sep and kind == "topic" and value.strip():
        return "topic", value.strip()
    raise ValueError(
        f"split: expected gap=SECONDS (a positive number) or topic=TOPIC, got {text!r}"
    )


def read_bag(
    path: str | os.PathLike,
    kinematics: Kinematics | None = None,
    joints: str | None = None,
    wrench: str | None = None,
    frames: Sequence[str] = (),
    rate: float | None = None,
    split: tuple[str, float | str] | str | None = None,
    wrench_frame: str | None = None,
    ignore_joints: Sequence[str] = (),
    pose: str | None = None,
) -> BagDemos:
    """Demonstrations from a ROS bag (module docstring: frames, clock, repairs).

    Parameters
    ----------
    path : path-like
        A ROS 2 bag folder (SQLite3 or MCAP storage), its one ``.db3`` or ``.mcap`` file, or a
        ROS 1 ``.bag`` file.
    kinematics : Kinematics, optional
        The robot: joint names and flange forward kinematics, e.g. the ``MujocoArm`` of
        ``compliant.sim.user_arm.load_arm("lwr4")``. Required with ``joints``; with ``pose``
        only for a wrench at a sensor site (and its base bodies name the base frame).
    joints : str
        Topic of ``sensor_msgs/msg/JointState``; every joint of the robot must be named in
        every message, its position within the robot's limits. Exactly one of ``joints`` and
        ``pose`` is given.
    pose : str
        Topic of the flange's pose (``geometry_msgs/msg/PoseStamped``,
        ``PoseWithCovarianceStamped`` or ``TransformStamped``) in the base frame, instead of
        ``joints`` (:mod:`compliant.data.bag_pose`).
    wrench : str, optional
        Topic of ``geometry_msgs/msg/WrenchStamped``, in the frame its ``header.frame_id``
        names (module docstring: the base, a frame of the robot, nothing else).
    frames : sequence of str
        Topics of ``geometry_msgs/msg/PoseStamped``, one task-parameter frame each.
    rate : float, optional
        The common sample rate [Hz]; default the joint (or pose) stream's median rate; at most
        :data:`MAX_RATE_FACTOR` × the fastest stream's median rate.
    split : ("gap", seconds) or ("topic", name) or str, optional
        How the recording is cut into demonstrations (``"gap=0.5"``, ``"topic=/start"``; on a
        marker topic a ``std_msgs/msg/String`` "stop" ends a demonstration); default one.
    wrench_frame : str, optional
        The frame of wrench messages whose ``header.frame_id`` is empty: ``"base"`` (or
        another base name), ``"flange"`` or another frame (an MJCF site) of ``kinematics``.
        Where ``frame_id`` is recorded it decides, and a ``wrench_frame`` naming another frame
        is refused.
    ignore_joints : sequence of str
        Names in the joint messages that are not the robot's (e.g. a gripper's) and are to be
        ignored; any other unknown name is refused. A message that names only ignored joints
        (another publisher on the same topic) is skipped, a stated repair.

    Returns
    -------
    BagDemos

    Raises
    ------
    ValueError
        Naming the argument (``path``, ``kinematics``, ``joints``, ``pose``, ``wrench``,
        ``frames``, ``rate``, ``split``, ``wrench_frame``, ``ignore_joints``): both or neither
        of joints and pose, a pose not in the base frame or not a unit quaternion (beyond
        :data:`~compliant.data.bag_pose.POSE_QUATERNION_TOL`), a missing or unreadable bag, a
        missing topic or one of another message type, a topic in two roles, joint names
        missing from or unknown to the robot, a wrench in an unknown frame (or in a frame
        ``wrench_frame`` contradicts, or in none; at a sensor site with pose: without
        kinematics, or on a body that moves against the flange), a rate above what the
        recording holds, a stream that dropped out, a frame with no pose before a
        demonstration, no demonstration left.
    ImportError
        If ``rosbags`` is not installed (``pip install 'compliant[ros]'``).
    """
    rate = None if rate is None else check_positive("rate", rate)
    split = _check_split(split)
    lead = bag_pose.check_lead(kinematics, joints, pose, ignore_joints)
    frames = _check_topics(lead, wrench, frames, split)
    if wrench_frame is not None:
        _check_wrench_frame(wrench_frame, kinematics, wrench)
    if joints is not None:
        names = tuple(kinematics.joint_names)
        ignore = _check_ignore(ignore_joints, names)
    repairs: list[str] = []
    wanted = {lead[1]: (lead[0], (JOINT_STATE,) if joints else bag_pose.POSE_TYPES)}
    if wrench is not None:
        wanted[wrench] = ("wrench", (WRENCH,))
    for topic in frames:
        wanted[topic] = ("frames", (POSE,))
    if split is not None and split[0] == "topic":
        wanted.setdefault(split[1], ("split", None))
    raw = _read_messages(path, wanted)
    if joints is not None:
        lead_stream = _joint_stream(joints, raw[joints], names, ignore, repairs)
        _check_limits(lead_stream, names, getattr(kinematics, "joint_limits", None))
        frame_id = None
    else:
        lead_stream, frame_id = _pose_stream(pose, raw[pose], kinematics, repairs)
    streams = [lead_stream]
    sensor = None
    if wrench is not None:
        streams.append(_stream(wrench, "wrench", raw[wrench], _wrench, repairs))
        sensor = _sensor_frame(wrench, raw[wrench], wrench_frame, kinematics)
    poses = [_frame_stream(topic, raw[topic], repairs) for topic in frames]
    rate = _check_rate(rate, [*streams, *poses])
    segments = _segments(lead_stream, split, raw, repairs)
    result = _resample(segments, streams, poses, kinematics, rate, sensor, repairs)
    for text in repairs:
        warnings.warn(text, BagRepairWarning, stacklevel=2)
    return replace(
        result,
        repairs=tuple(repairs),
        wrench_frame=None if sensor is None else sensor[0],
        wrench_frame_id=None if sensor is None else sensor[1],
        pose_frame_id=frame_id,
    )


def _pose_stream(topic, messages, kinematics, repairs) -> tuple[_Stream, str]:
    """The flange's recorded poses (N, 7) [x, w, qx, qy, qz] and their frame_id (bag_pose)."""
    frame_id, repair = bag_pose.pose_frame(topic, messages, _base_names(kinematics))
    repairs.extend([repair] if repair else [])
    stamps = _timed(topic, "pose", messages, repairs)
    values, repair = bag_pose.pose_values(topic, messages)
    repairs.extend([repair] if repair else [])
    return _ordered(topic, "pose", stamps, values, repairs, minimum=3), frame_id


# ---------------------------------------------------------------------------- arguments
def _check_wrench_frame(wrench_frame, kinematics, wrench) -> str:
    """``wrench_frame`` as ``"base"`` or a frame of the robot."""
    if not isinstance(wrench_frame, str) or not wrench_frame:
        raise ValueError(f"wrench_frame: expected a frame name, got {wrench_frame!r}")
    if wrench is None:
        raise ValueError(
            f"wrench_frame: {wrench_frame!r} given without a wrench topic; it says the frame "
            "of the wrench messages"
        )
    resolved = _resolve_frame(wrench_frame, kinematics)
    if resolved is None:
        site = "; a sensor site needs kinematics" if kinematics is None else ""
        raise ValueError(
            f"wrench_frame: expected 'base' or a frame of the robot {_known(kinematics)}, "
            f"got {wrench_frame!r}{site}"
        )
    return resolved


def _check_ignore(ignore_joints, names) -> tuple[str, ...]:
    if isinstance(ignore_joints, str) or not all(isinstance(n, str) for n in ignore_joints):
        raise ValueError(f"ignore_joints: expected a list of joint names, got {ignore_joints!r}")
    own = [n for n in ignore_joints if n in names]
    if own:
        raise ValueError(
            f"ignore_joints: {own} are joints of the robot, which its forward kinematics needs; "
            "expected names in the messages that are not the robot's (e.g. a gripper's)"
        )
    return tuple(ignore_joints)


def _check_rate(rate, streams) -> float:
    """The resampling rate: default the joint stream's; at most MAX_RATE_FACTOR × the fastest
    stream's median rate (a pose topic of one message has none)."""
    joints = streams[0]
    if rate is None:
        return _NS / joints.period_ns()
    fastest = max(streams, key=lambda s: -s.period_ns())
    limit = MAX_RATE_FACTOR * _NS / fastest.period_ns()
    if rate > limit:
        raise ValueError(
            f"rate: {rate:g} Hz is more than the recording holds: its fastest stream, topic "
            f"{fastest.topic!r}, has a median rate of {_NS / fastest.period_ns():.6g} Hz; "
            f"expected at most {limit:.6g} Hz ({MAX_RATE_FACTOR:g} × that; a faster grid "
            "would only interpolate between the recorded samples)"
        )
    return rate


# ------------------------------------------------------------------------ wrench frames
def _known(kinematics) -> list[str]:
    return [*_base_names(kinematics), *_frames(kinematics)]


def _frames(kinematics) -> tuple[str, ...]:
    frames = getattr(kinematics, "frames", None)
    return ("flange",) if frames is None else tuple(frames)


def _base_names(kinematics) -> tuple[str, ...]:
    """The names of the base frame: the robot's base bodies, then BASE_FRAME_NAMES that are
    not bodies of the robot elsewhere."""
    bodies = set(getattr(kinematics, "bodies", ()))
    at_base = tuple(getattr(kinematics, "base_bodies", ()))
    usual = tuple(n for n in BASE_FRAME_NAMES if n not in bodies or n in at_base)
    return tuple(dict.fromkeys(at_base + usual))


def _resolve_frame(name: str, kinematics) -> str | None:
    """``"base"``, the frame (site) of the robot ``name`` is, or None. A leading ``/`` (ROS 1
    tf names) is dropped; a site of the robot wins over a base name."""
    name = name.lstrip("/")
    if name in _frames(kinematics):
        return name
    if name in _base_names(kinematics):
        return "base"
    return None


def _sensor_frame(topic, messages, wrench_frame, kinematics) -> tuple[str, str]:
    """(``"base"`` or the robot's frame the wrench is in, the recorded ``frame_id``)."""
    frame_id = bag_pose.recorded_frame_id(
        topic, messages, "wrench", "a sensor reports in one frame"
    )
    override = None if wrench_frame is None else _resolve_frame(wrench_frame, kinematics)
    if not frame_id:
        if override is None:
            raise ValueError(
                f"wrench: the messages on topic {topic!r} leave header.frame_id empty; say the "
                f"frame the sensor reports in with wrench_frame (one of {_known(kinematics)})"
            )
        return override, frame_id
    resolved = _resolve_frame(frame_id, kinematics)
    if resolved is None and kinematics is None:
        raise ValueError(
            f"wrench: topic {topic!r} is in frame {frame_id!r} (header.frame_id), which is "
            f"neither the base {list(_base_names(None))} nor 'flange' (the recorded pose's "
            "frame); a sensor's frame needs the robot's MJCF with a site of that name rigidly "
            "attached to the flange: pass kinematics"
        )
    if resolved is None:
        raise ValueError(
            f"wrench: topic {topic!r} is in frame {frame_id!r} (header.frame_id), which is "
            f"neither the robot's base {list(_base_names(kinematics))} nor one of its frames "
            f"{list(_frames(kinematics))}; add a site of that name to the robot's MJCF where "
            "the sensor's frame is (there is no tf tree to look it up in)"
        )
    if override is not None and override != resolved:
        raise ValueError(
            f"wrench_frame: {wrench_frame!r} contradicts header.frame_id {frame_id!r} of the "
            f"messages on topic {topic!r}; the recorded frame decides, leave wrench_frame out "
            "(it is for messages whose frame_id is empty)"
        )
    return resolved, frame_id


def _check_split(split):
    if split is None:
        return None
    if isinstance(split, str):
        return parse_split(split)
    if (
        isinstance(split, tuple)
        and len(split) == 2
        and (split[0] == "gap" or (split[0] == "topic" and isinstance(split[1], str)))
    ):
        if split[0] == "gap":
            return "gap", check_positive("split", split[1])
        return split
    raise ValueError(f"split: expected ('gap', seconds) or ('topic', name), got {split!r}")


def _check_topics(lead, wrench, frames, split) -> tuple[str, ...]:
    if wrench is not None and (not isinstance(wrench, str) or not wrench):
        raise ValueError(f"wrench: expected a topic name, got {wrench!r}")
    if isinstance(frames, str) or not all(isinstance(f, str) and f for f in frames):
        raise ValueError(f"frames: expected a list of topic names, got {frames!r}")
    frames = tuple(frames)
    roles = [lead] + ([("wrench", wrench)] if wrench else [])
    roles += [("frames", topic) for topic in frames]
    if split is not None and split[0] == "topic":
        roles.append(("split", split[1]))
    first: dict[str, str] = {}
    for argument, topic in roles:
        if topic in first:
            # Named after the later argument: the one that repeats a topic already in use.
            raise ValueError(
                f"{argument}: topic {topic!r} is already given as {first[topic]}; each topic "
                "may serve one purpose"
            )
        first[topic] = argument
    return frames


# ------------------------------------------------------------------------------ reading
def _read_messages(path, wanted: dict) -> dict[str, list[tuple[int, int, object]]]:
    """{topic: [(header stamp or None, log time, message)]} for the wanted topics."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise ImportError(
            "reading ROS bags needs the rosbags package: pip install 'compliant[ros]'"
        ) from exc
    path = Path(os.fspath(path))
    if not path.exists():
        raise ValueError(f"path: no such bag {str(path)!r}")
    ros1 = path.is_file() and path.suffix == ".bag"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    out: dict[str, list] = {topic: [] for topic in wanted}
    problem = None
    try:
        with AnyReader([path], default_typestore=store) as reader:
            present = {c.topic: c.msgtype for c in reader.connections}
            problem = _missing(path, wanted, present)
            if problem is None:
                _collect(reader, wanted, out)
    except Exception as exc:
        # A damaged or foreign file fails deep in rosbags with many types (its ReaderErrors,
        # UnicodeDecodeError, ValueError, KeyError, ...: found by mutating bags' bytes); all
        # of them mean the same to the caller.
        raise ValueError(
            f"path: {str(path)!r} is not a readable ROS bag (a ROS 1 .bag file, or a ROS 2 "
            f"bag folder or its .db3/.mcap file): {type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:200]}"
        ) from exc
    if problem is not None:
        raise problem
    return out


def _collect(reader, wanted: dict, out: dict[str, list]) -> None:
    # An empty connection list would mean every topic to rosbags: ``wanted`` is never empty.
    connections = [c for c in reader.connections if c.topic in wanted]
    for connection, log_time, data in reader.messages(connections=connections):
        msg = reader.deserialize(data, connection.msgtype)
        header = getattr(msg, "header", None)
        stamp = None if header is None else _stamp_ns(header.stamp)
        out[connection.topic].append((stamp, int(log_time), msg))


def _missing(path, wanted: dict, present: dict[str, str]) -> ValueError | None:
    """The error for the first wanted topic absent from the bag or of another type, if any."""
    for topic, (argument, types) in wanted.items():
        if topic not in present:
            listed = ", ".join(f"{t} ({m})" for t, m in sorted(present.items())) or "none"
            return ValueError(
                f"{argument}: the bag {str(path)!r} has no topic {topic!r}; its topics: {listed}"
            )
        if types is not None and present[topic] not in types:
            return ValueError(
                f"{argument}: topic {topic!r} holds {present[topic]}, expected {' or '.join(types)}"
            )
    return None


def _stamp_ns(stamp) -> int:
    # ROS 2 builtin_interfaces/Time has sec/nanosec; ROS 1 time (as rosbags reads it) the same.
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def _timed(topic: str, argument: str, messages: list, repairs: list[str]) -> np.ndarray:
    """The stamps [ns] (N,) of a topic's messages: header stamps, or log times (stated)."""
    if not messages:
        raise ValueError(f"{argument}: topic {topic!r} has no messages")
    stamps = [s for s, _, _ in messages]
    if all(s is None or s == 0 for s in stamps):
        if any(s == 0 for s in stamps):
            repairs.append(
                f"{argument}: topic {topic!r} has no header stamps (all zero); timed by the "
                "bag's log time instead"
            )
        return np.array([t for _, t, _ in messages], dtype=np.int64)
    zero = sum(1 for s in stamps if s == 0)
    if zero:
        raise ValueError(
            f"{argument}: {zero} of {len(stamps)} messages on topic {topic!r} have a zero header "
            "stamp and the others do not; their time is unknown"
        )
    return np.array(stamps, dtype=np.int64)


def _ordered(topic, argument, stamps, values, repairs: list[str], minimum: int = 2) -> _Stream:
    """The messages in stamp order, repeated stamps dropped (both stated); a stream needs
    ``minimum`` distinct stamps (a rate, for a sensor)."""
    steps = np.diff(stamps)
    if np.any(steps < 0):
        repairs.append(
            f"{argument}: {int(np.sum(steps < 0))} of {stamps.size} messages on topic "
            f"{topic!r} came out of header-stamp order; sorted by stamp"
        )
        order = np.argsort(stamps, kind="stable")
        stamps, values = stamps[order], values[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0])
    if not keep.all():
        repairs.append(
            f"{argument}: {int(np.sum(~keep))} messages on topic {topic!r} repeat the stamp of "
            "the message before; kept the first of each"
        )
        stamps, values = stamps[keep], values[keep]
    if stamps.size < minimum:
        raise ValueError(
            f"{argument}: topic {topic!r} has {stamps.size} message(s) with distinct stamps, "
            f"expected at least {minimum}"
        )
    return _Stream(topic, argument, stamps, values)


def _stream(topic, argument, messages, decode, repairs, minimum: int = 2) -> _Stream:
    stamps = _timed(topic, argument, messages, repairs)
    values = np.array([decode(topic, argument, m) for _, _, m in messages], dtype=float)
    if not np.all(np.isfinite(values)):
        i = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise ValueError(f"{argument}: message {i} on topic {topic!r} holds NaN or inf")
    return _ordered(topic, argument, stamps, values, repairs, minimum)


def _wrench(topic, argument, msg) -> list[float]:
    f, tau = msg.wrench.force, msg.wrench.torque
    return [f.x, f.y, f.z, tau.x, tau.y, tau.z]


def _frame_stream(topic, messages, repairs) -> _Stream:
    """A task frame's poses (N, 7) [x, qx, qy, qz, w] (ROS order, what `_frame` reads), their
    quaternions' norms checked and repaired (stated) by the flange's rule."""
    stamps = _timed(topic, "frames", messages, repairs)
    values, repair = bag_pose.pose_values(topic, messages, "frames")
    repairs.extend([repair] if repair else [])
    values = values[:, [0, 1, 2, 4, 5, 6, 3]]
    return _ordered(topic, "frames", stamps, values, repairs, minimum=1)


def _joint_stream(topic, messages, names, ignore, repairs) -> _Stream:
    """Joint positions (N, n) in the robot's order, matched by name; messages that name only
    ignored joints (another publisher on the topic, e.g. a gripper's) are skipped (stated)."""
    index = {name: i for i, name in enumerate(names)}
    columns: dict[tuple, np.ndarray] = {}
    rows, kept = [], []
    for k, entry in enumerate(messages):
        msg = entry[2]
        key = tuple(msg.name)
        if key and set(key) <= set(ignore):
            continue
        if key not in columns:
            columns[key] = _joint_columns(topic, k, key, index, ignore)
        position = np.asarray(msg.position, dtype=float)
        if position.size != len(key):
            raise ValueError(
                f"joints: message {k} on topic {topic!r} names {len(key)} joints but holds "
                f"{position.size} positions"
            )
        rows.append(position[columns[key]])
        kept.append(entry)
    if len(kept) < len(messages):
        repairs.append(
            f"joints: {len(messages) - len(kept)} of {len(messages)} messages on topic "
            f"{topic!r} name only ignored joints; skipped"
        )
    stamps = _timed(topic, "joints", kept, repairs)
    values = np.array(rows).reshape(len(rows), len(names))
    if not np.all(np.isfinite(values)):
        i = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise ValueError(f"joints: message {i} on topic {topic!r} holds NaN or inf positions")
    return _ordered(topic, "joints", stamps, values, repairs, minimum=3)


def _check_limits(stream: _Stream, names, limits) -> None:
    """Refuse joint positions beyond the robot's limits (by more than JOINT_LIMIT_MARGIN):
    the bag was recorded on another robot, or not in radians (metres for slide joints)."""
    if limits is None:
        return
    limits = np.asarray(limits, dtype=float)
    lo, hi = limits[:, 0] - JOINT_LIMIT_MARGIN, limits[:, 1] + JOINT_LIMIT_MARGIN
    bad = (stream.values < lo) | (stream.values > hi)
    if not bad.any():
        return
    k, j = (int(v) for v in np.argwhere(bad)[0])
    raise ValueError(
        f"joints: joint {names[j]!r} reads {stream.values[k, j]:.4g} on topic {stream.topic!r} "
        f"({_seconds(stream.stamps[k], int(stream.stamps[0])):.3f} s after the first joint "
        f"state), beyond the robot's limits [{limits[j, 0]:.4g}, {limits[j, 1]:.4g}] in "
        f"{int(bad.sum())} reading(s); was the bag recorded on this robot, in radians?"
    )


def _joint_columns(topic, k, key, index, ignore) -> np.ndarray:
    """Where each robot joint sits in a message naming ``key``."""
    repeated = sorted({n for n in key if key.count(n) > 1})
    missing = [n for n in index if n not in key]
    unknown = [n for n in key if n not in index and n not in ignore]
    if repeated or missing or unknown:
        parts = []
        if missing:
            parts.append(f"lacks the robot's joints {missing}")
        if unknown:
            parts.append(f"names joints the robot does not have {unknown}")
        if repeated:
            parts.append(f"repeats {repeated}")
        raise ValueError(
            f"joints: message {k} on topic {topic!r} {' and '.join(parts)}; the robot's joints "
            f"are {list(index)} (matched by name; name others in ignore_joints to skip them)"
        )
    return np.array([key.index(n) for n in index], dtype=int)


# ----------------------------------------------------------------------------- splitting
def _segments(joints: _Stream, split, raw, repairs) -> list[tuple[int, int]]:
    """(first, last) indices into the joint stream of each demonstration."""
    n = joints.stamps.size
    if split is None:
        return [(0, n - 1)]
    if split[0] == "gap":
        cuts = np.flatnonzero(np.diff(joints.stamps) > split[1] * _NS) + 1
        bounds = np.concatenate([[0], cuts, [n]])
        return [(int(a), int(b) - 1) for a, b in itertools.pairwise(bounds)]
    return _marked_segments(joints, split[1], raw[split[1]], repairs)


def _marked_segments(joints: _Stream, topic, messages, repairs) -> list[tuple[int, int]]:
    """Every marker starts a demonstration, except a ``std_msgs/String`` "stop", which ends
    the current one; joint states outside every demonstration are dropped (stated)."""
    times = _timed(topic, "split", messages, repairs)
    stops = np.array([_is_stop(msg) for _, _, msg in messages], dtype=bool)
    order = np.argsort(times, kind="stable")
    if stops.all():
        raise ValueError(f"split: topic {topic!r} holds only 'stop' markers, no start")
    n = joints.stamps.size
    segments, start = [], None
    for k in order:
        at = int(np.searchsorted(joints.stamps, times[k], side="left"))
        if start is not None and at > start:
            segments.append((start, at - 1))
        start = None if stops[k] else at
    if start is not None and start < n:
        segments.append((start, n - 1))
    outside = n - sum(b - a + 1 for a, b in segments)
    if outside:
        repairs.append(
            f"split: {outside} of {n} {_NOUN[joints.argument]}s lie outside every demonstration "
            f"marked on {topic!r} (before the first start or after a 'stop'); dropped"
        )
    return segments


def _is_stop(msg) -> bool:
    data = getattr(msg, "data", None)
    return isinstance(data, str) and data.strip().lower() == "stop"


# ---------------------------------------------------------------------------- resampling
def _resample(segments, streams, poses, kinematics, rate, sensor, repairs) -> BagDemos:
    lead = streams[0]
    origin, noun = int(lead.stamps[0]), _NOUN[lead.argument]
    demos, qs, rotations, starts = [], [], [], []
    for i, (a, b) in enumerate(segments):
        lo, hi = _span(i, lead.stamps[a], lead.stamps[b], streams[1:], origin, noun, repairs)
        grid = _grid(i, lo, hi, rate, origin, noun, repairs)
        if grid is None:
            continue
        for stream in streams:
            _check_dropout(stream, i, lo, hi, origin, noun)
        x, R, quat, q = _flange(lead, grid, kinematics)
        f = torque = None
        if sensor is not None:
            wrench = _interpolate(streams[1], grid)
            f, torque = _wrench_at_flange(wrench, sensor[0], x, R, q, kinematics, streams[1])
        frame_list = [_frame(p, grid, i, origin, noun) for p in poses] or None
        t = (grid - grid[0]) * 1e-9
        demos.append(Demonstration(t, x, f=f, frames=frame_list, quat=quat, torque=torque))
        qs.extend([] if q is None else [q])
        rotations.append(R)
        starts.append(grid[0] * 1e-9)
    if not demos:
        raise ValueError(
            f"split: no demonstration of at least 3 samples is left in the recording at {rate:g} Hz"
        )
    return BagDemos(DemoSet(demos), tuple(qs), tuple(rotations), np.array(starts), rate, ())


#: What one message of the stream that places the flange is called in messages.
_NOUN = {"joints": "joint state", "pose": "pose"}


def _flange(lead: _Stream, grid, kinematics):
    """Flange positions x (T, 3), rotations R (T, 3, 3), quaternions (T, 4) and joint
    positions (T, n) (None with a pose stream) on the grid: forward kinematics of the
    interpolated joints, or the recorded pose (positions interpolated, orientations slerped)."""
    if lead.argument == "pose":
        x = _interpolate(replace(lead, values=lead.values[:, :3]), grid)
        quat = bag_pose.slerp(lead.stamps, lead.values[:, 3:], grid)
        return x, quat_to_matrix(quat), quat, None
    q = _interpolate(lead, grid)
    fk = [kinematics.forward_kinematics(row) for row in q]
    x = np.array([p for p, _ in fk], dtype=float)
    R = np.array([r for _, r in fk], dtype=float)
    return x, R, quat_from_matrix(R), q


def _wrench_at_flange(wrench, frame, x, R, q, kinematics, stream) -> tuple[np.ndarray, ...]:
    """Force (T, 3) and torque about the flange origin (T, 3), both in base-frame axes, of a
    wrench (T, 6) [f, τ] measured about the origin of ``frame`` in its axes.

    With the frame's pose (p_s, R_s): f = R_s f_s, τ = R_s τ_s + (p_s − x) × f (the moment
    about the flange origin x of a force through p_s; the base frame has p_s = 0, R_s = I).
    Without joints (q None) a site's pose is its fixed offset from the recorded flange pose.
    """
    if frame == "base":
        p, S = np.zeros_like(x), None
    elif frame == "flange":
        p, S = x, R
    elif q is None:
        d, Rd = bag_pose.site_offset(kinematics, frame, stream.topic)
        p, S = x + R @ d, R @ Rd
    else:
        pose = [kinematics.forward_kinematics(row, frame=frame) for row in q]
        p = np.array([v for v, _ in pose], dtype=float)
        S = np.array([r for _, r in pose], dtype=float)
    f, tau = wrench[:, :3], wrench[:, 3:]
    if S is not None:
        f, tau = np.einsum("tij,tj->ti", S, f), np.einsum("tij,tj->ti", S, tau)
    return f, tau + np.cross(p - x, f)


def _seconds(stamp, origin) -> float:
    return (int(stamp) - origin) * 1e-9


def _span(i, lo, hi, others, origin, noun, repairs) -> tuple[int, int]:
    """The part of [lo, hi] every stream covers; trimming more than one period is stated.

    A stream covers an instant between two of its messages at most :data:`DROPOUT_PERIODS`
    periods apart, so a message across a pause of the recording (before a demonstration's
    start or after its end) does not count.
    """
    lo, hi = int(lo), int(hi)
    for stream in others:
        first, last = _covered(stream, lo, hi)
        if first is None:
            raise ValueError(
                f"{stream.argument}: topic {stream.topic!r} has no message during demonstration "
                f"{i} ({_seconds(lo, origin):.3f}–{_seconds(hi, origin):.3f} s after the first "
                f"{noun}); the sensor was not recording"
            )
        period = stream.period_ns()
        if first - lo > period or hi - last > period:
            repairs.append(
                f"{stream.argument}: topic {stream.topic!r} starts {(first - lo) * 1e-9:.3f} s "
                f"later and ends {(hi - last) * 1e-9:.3f} s earlier than the {noun}s of "
                f"demonstration {i}; the demonstration is trimmed to the span both cover"
            )
        lo, hi = first, last
    return lo, hi


def _covered(stream: _Stream, lo: int, hi: int) -> tuple[int | None, int | None]:
    """First and last instant of [lo, hi] the stream covers (None, None when it has no
    message in [lo, hi])."""
    stamps, reach = stream.stamps, DROPOUT_PERIODS * stream.period_ns()
    a = int(np.searchsorted(stamps, lo, side="left"))
    b = int(np.searchsorted(stamps, hi, side="right")) - 1
    if a > b:
        return None, None
    first = lo if a > 0 and stamps[a] - stamps[a - 1] <= reach else int(stamps[a])
    last = hi if b + 1 < stamps.size and stamps[b + 1] - stamps[b] <= reach else int(stamps[b])
    return first, last


def _grid(i, lo, hi, rate, origin, noun, repairs) -> np.ndarray | None:
    step = _NS / rate
    n = int(np.floor((hi - lo) / step + 1e-9)) + 1
    if n > MAX_SAMPLES:
        raise ValueError(
            f"rate: {rate:g} Hz gives demonstration {i} {n} samples, more than {MAX_SAMPLES}"
        )
    if n < 3:
        repairs.append(
            f"split: demonstration {i} ({_seconds(lo, origin):.3f}–{_seconds(hi, origin):.3f} s "
            f"after the first {noun}) has {n} sample(s) at {rate:g} Hz, fewer than 3; "
            "dropped"
        )
        return None
    return lo + np.round(np.arange(n) * step).astype(np.int64)


def _check_dropout(stream: _Stream, i, lo, hi, origin, noun) -> None:
    """Refuse a stream silent for more than DROPOUT_PERIODS periods inside [lo, hi]."""
    a = max(int(np.searchsorted(stream.stamps, lo, side="right")) - 1, 0)
    b = int(np.searchsorted(stream.stamps, hi, side="left"))
    inside = stream.stamps[a : b + 1]
    if inside.size < 2:
        return
    gaps = np.diff(inside)
    period = stream.period_ns()
    k = int(np.argmax(gaps))
    if gaps[k] > DROPOUT_PERIODS * period:
        start, stop = _seconds(inside[k], origin), _seconds(inside[k + 1], origin)
        raise ValueError(
            f"{stream.argument}: topic {stream.topic!r} has no message for {gaps[k] * 1e-9:.3f} s"
            f" ({start:.3f}–{stop:.3f} s after the first {noun}, "
            f"{gaps[k] / period:.0f} of its median periods) inside demonstration {i}: the "
            "stream dropped out, and compliant does not fill it in; split the recording there "
            "(split gap=SECONDS, or split topic=TOPIC at markers) or leave the topic out"
        )


def _interpolate(stream: _Stream, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column onto the grid (stamps [ns] as exact offsets)."""
    ref = int(grid[0])
    t = (stream.stamps - ref).astype(float)
    g = (grid - ref).astype(float)
    return np.column_stack([np.interp(g, t, column) for column in stream.values.T])


def _frame(stream: _Stream, grid, i, origin, noun) -> Frame:
    """The latest pose at or before each sample, as a constant or moving Frame."""
    idx = np.searchsorted(stream.stamps, grid, side="right") - 1
    if idx[0] < 0:
        raise ValueError(
            f"frames: topic {stream.topic!r} has no pose at or before the start of "
            f"demonstration {i} ({_seconds(grid[0], origin):.3f} s after the first {noun}); "
            "publish the frame before the demonstration starts"
        )
    held = stream.values[idx]
    R = quaternion_matrix(held[:, 3:])
    if np.all(held == held[0]):
        return Frame.from_pose(held[0, :3], R[0])
    return Frame.from_pose(held[:, :3], R)
