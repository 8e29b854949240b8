"""ROS bags whose flange pose is recorded (``read_bag(..., pose=TOPIC)``, ``import bag --pose``):
no joint states, no forward kinematics. Bags written with rosbags' own writer."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("rosbags")

from scipy.spatial.transform import Rotation, Slerp
from test_bag_import import (
    NS,
    TYPES,
    _header,
    joint_messages,
    sensor_force,
    sensor_torque,
    trajectory,
    wrench_messages,
    write_bag,
)

from compliant.cli import main
from compliant.data import read_bag
from compliant.data.bag import BagRepairWarning
from compliant.data.bag_pose import slerp
from compliant.manifolds import continuous_signs, quat_to_matrix
from compliant.sim.user_arm import load_arm


@pytest.fixture(scope="module")
def arm():
    return load_arm("lwr4")


def _pose(position, xyzw):
    p = TYPES.types["geometry_msgs/msg/Point"](*map(float, position))
    q = TYPES.types["geometry_msgs/msg/Quaternion"](*map(float, xyzw))
    return TYPES.types["geometry_msgs/msg/Pose"](p, q)


def pose_msg(stamp_ns, position, xyzw, frame_id="base", kind="PoseStamped"):
    """A pose message of ``kind`` (quaternion in ROS order x, y, z, w)."""
    header = _header(stamp_ns, frame_id)
    if kind == "PoseStamped":
        return TYPES.types["geometry_msgs/msg/PoseStamped"](header, _pose(position, xyzw))
    if kind == "PoseWithCovarianceStamped":
        with_cov = TYPES.types["geometry_msgs/msg/PoseWithCovariance"](
            _pose(position, xyzw), np.zeros(36)
        )
        return TYPES.types["geometry_msgs/msg/PoseWithCovarianceStamped"](header, with_cov)
    v = TYPES.types["geometry_msgs/msg/Vector3"](*map(float, position))
    q = TYPES.types["geometry_msgs/msg/Quaternion"](*map(float, xyzw))
    transform = TYPES.types["geometry_msgs/msg/Transform"](v, q)
    return TYPES.types["geometry_msgs/msg/TransformStamped"](header, "tool0", transform)


def pose_messages(stamps, X, Q_wxyz, frame_id="base", kind="PoseStamped"):
    xyzw = np.roll(np.asarray(Q_wxyz, dtype=float), -1, axis=1)
    return [(s, pose_msg(s, x, q, frame_id, kind)) for s, x, q in zip(stamps, X, xyzw, strict=True)]


def flange_poses(arm, Q, flip_every=7):
    """The flange's positions and w-first quaternions by forward kinematics of Q, the sign of
    every ``flip_every``-th quaternion negated (as drivers' streams flip) and of the first."""
    from compliant.manifolds import quat_from_matrix

    fk = [arm.forward_kinematics(q) for q in Q]
    X = np.array([x for x, _ in fk])
    quat = quat_from_matrix(np.array([R for _, R in fk]))
    sign = np.where(np.arange(len(Q)) % flip_every == 0, -1.0, 1.0)
    return X, quat * sign[:, None]


def read(path, kinematics=None, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error", BagRepairWarning)  # a repair must be asked for
        return read_bag(path, kinematics, **kwargs)


def same_rotations(P, Q, atol):
    """Quaternions (N, 4) equal up to one common sign."""
    sign = np.sign(np.sum(P[0] * Q[0]))
    np.testing.assert_allclose(P, sign * Q, rtol=0, atol=atol)


# --------------------------------------------------------------- the pose read as recorded
@pytest.mark.parametrize("kind", ["PoseStamped", "PoseWithCovarianceStamped", "TransformStamped"])
def test_a_recorded_pose_gives_the_demonstrations_the_joint_states_give(tmp_path, arm, kind):
    stamps, Q, _ = trajectory(arm)
    X, quat = flange_poses(arm, Q)
    bag = write_bag(
        tmp_path / "bag",
        {
            "/joint_states": joint_messages(arm, stamps, Q),
            "/tool_pose": pose_messages(stamps, X, quat, kind=kind),
            "/ft": wrench_messages(stamps),
            "/object": pose_messages(stamps[:1] - NS, [[0.5, 0.1, 0.2]], [[0.8, 0, 0, 0.6]]),
        },
    )
    by_joints = read(bag, arm, joints="/joint_states", wrench="/ft", frames=["/object"])
    by_pose = read(bag, pose="/tool_pose", wrench="/ft", frames=["/object"])  # no robot
    (a,), (b,) = by_joints.demos, by_pose.demos
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    same_rotations(b.quat, a.quat, atol=1e-12)
    np.testing.assert_allclose(b.omega, a.omega, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.dx, a.dx, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.f, a.f, rtol=0, atol=1e-12)  # the flange wrench turned by R
    np.testing.assert_allclose(b.torque, a.torque, rtol=0, atol=1e-12)
    assert np.abs(b.torque).max() > 0.3 and np.abs(b.omega).max() > 0.3
    # The recorded signs are kept and made continuous by the Demonstration, which counts them.
    recorded = int(np.sum(np.sum(quat[1:] * quat[:-1], axis=1) < 0))
    assert b.quat_sign_flips == recorded > 20
    np.testing.assert_allclose(by_pose.rotations[0], by_joints.rotations[0], atol=1e-12)
    (fa,), (fb,) = a.frames, b.frames
    np.testing.assert_array_equal(fb.A, fa.A)
    np.testing.assert_array_equal(fb.b, [0.5, 0.1, 0.2])
    assert by_pose.q == () and by_pose.pose_frame_id == "base" and by_pose.repairs == ()


def test_the_ros_quaternion_order_x_y_z_w_is_read_as_w_first(tmp_path):
    turn = Rotation.from_euler("zyx", [0.7, -0.4, 1.1])
    xyzw = turn.as_quat()  # scipy's order is ROS's: x, y, z, w
    stamps = NS + np.arange(5, dtype=np.int64) * 10_000_000
    topic = [(s, pose_msg(s, [0.1, 0.2, 0.3], xyzw)) for s in stamps]
    (demo,) = read(write_bag(tmp_path / "bag", {"/p": topic}), pose="/p").demos
    np.testing.assert_allclose(demo.quat, [[xyzw[3], *xyzw[:3]]] * 5, rtol=0, atol=1e-15)
    np.testing.assert_allclose(quat_to_matrix(demo.quat[0]), turn.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(demo.omega, 0.0, atol=1e-12)
    np.testing.assert_allclose(demo.x, [[0.1, 0.2, 0.3]] * 5)


def test_orientations_are_slerped_between_the_recorded_poses(tmp_path):
    # Poses at 10 Hz turning 1.5 rad between messages about changing axes, one sign flipped;
    # resampled at 11 Hz every sample lies between two messages.
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(5, 3))
    steps = Rotation.from_rotvec(1.5 * axes / np.linalg.norm(axes, axis=1, keepdims=True))
    turns = [Rotation.identity()]
    for step in steps[1:]:
        turns.append(step * turns[-1])
    turns = Rotation.concatenate(turns)
    xyzw = turns.as_quat()
    xyzw[2] *= -1.0  # the same rotation
    stamps = NS + np.arange(5, dtype=np.int64) * 100_000_000
    X = np.outer(np.arange(5), [0.1, -0.2, 0.05])
    topic = [(s, pose_msg(s, x, q)) for s, x, q in zip(stamps, X, xyzw, strict=True)]
    (demo,) = read(write_bag(tmp_path / "bag", {"/p": topic}), pose="/p", rate=11.0).demos
    t = demo.t
    assert t.size == 5 and np.all((t[1:] * 10) % 1 > 0.05)  # between messages
    want = Slerp((stamps - stamps[0]) * 1e-9, turns)(t).as_matrix()
    np.testing.assert_allclose(quat_to_matrix(demo.quat), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(demo.x, t[:, None] * 10 * [0.1, -0.2, 0.05], atol=1e-12)
    # Componentwise interpolation (then normalised) is off by 0.013 here (measured): the test
    # tells it from slerp by ten orders of magnitude.
    k = np.minimum((t * 10).astype(int), 3)
    s = (t * 10 - k)[:, None]
    Q = np.roll(xyzw, 1, axis=1)
    Q[2] *= -1.0
    lerp = (1 - s) * Q[k] + s * Q[k + 1]
    lerp /= np.linalg.norm(lerp, axis=1, keepdims=True)
    assert np.abs(quat_to_matrix(lerp) - want).max() > 1e-3


def test_slerp_holds_the_recorded_quaternion_at_its_stamp():
    Q = Rotation.random(4, random_state=1).as_quat()[:, [3, 0, 1, 2]] * (1 + 3e-7)  # not unit
    stamps = np.array([0, 10, 20, 30], dtype=np.int64)
    np.testing.assert_array_equal(slerp(stamps, Q, stamps), Q)


def test_a_ros1_motion_capture_bag_reads_like_a_ros2_one(tmp_path, arm):
    # A ROS 1 tracker's PoseStamped, its frame named the ROS 1 way ("/world").
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.typesys import Stores, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    kind = "geometry_msgs/msg/PoseStamped"
    stamps, Q, _ = trajectory(arm, n=21)
    X, quat = flange_poses(arm, Q)
    path = tmp_path / "mocap.bag"
    with Writer1(path) as writer:
        connection = writer.add_connection("/tracker/pose", kind, typestore=ros1)
        for s, x, q in zip(stamps, X, np.roll(quat, -1, axis=1), strict=True):
            stamp = ros1.types["builtin_interfaces/msg/Time"](sec=int(s // NS), nanosec=int(s % NS))
            header = ros1.types["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="/world")
            pose = ros1.types["geometry_msgs/msg/Pose"](
                ros1.types["geometry_msgs/msg/Point"](*x),
                ros1.types["geometry_msgs/msg/Quaternion"](*q),
            )
            msg = ros1.types[kind](header, pose)
            writer.write(connection, int(s), ros1.serialize_ros1(msg, kind))
    ros2 = write_bag(tmp_path / "bag", {"/tracker/pose": pose_messages(stamps, X, quat)})
    a, b = read(path, pose="/tracker/pose"), read(ros2, pose="/tracker/pose")
    np.testing.assert_array_equal(a.demos[0].x, b.demos[0].x)
    np.testing.assert_array_equal(a.demos[0].quat, b.demos[0].quat)
    assert a.pose_frame_id == "/world"


# -------------------------------------------------------------------------- the wrench
def test_a_wrench_at_a_sensor_site_is_placed_by_its_fixed_offset_from_the_flange(tmp_path):
    from test_bag_import import SENSOR_MOUNT, pushed_at_the_tip

    from compliant.sim.arm import ASSETS

    flange = '<site name="flange" pos="0 0 0"/>'
    path = tmp_path / "arm.xml"
    path.write_text((ASSETS / "lwr4.xml").read_text().replace(flange, flange + SENSOR_MOUNT))
    sensor_arm = load_arm(str(path))
    stamps, Q, t = trajectory(sensor_arm, n=21)
    readings, force, moment = pushed_at_the_tip(sensor_arm, Q, t, "ft_sensor")
    X, quat = flange_poses(sensor_arm, Q)
    ft = [
        (s, TYPES.types["geometry_msgs/msg/WrenchStamped"](_header(s, "ft_sensor"), _wrench(w)))
        for s, w in zip(stamps, readings, strict=True)
    ]
    bag = write_bag(tmp_path / "bag", {"/p": pose_messages(stamps, X, quat), "/ft": ft})
    demo = read(bag, sensor_arm, pose="/p", wrench="/ft").demos[0]
    np.testing.assert_allclose(demo.f, force, atol=1e-9)
    np.testing.assert_allclose(demo.torque, moment, atol=1e-9)
    with pytest.raises(ValueError, match=r"^wrench: topic '/ft' is in frame 'ft_sensor'.*kinemat"):
        read(bag, pose="/p", wrench="/ft")  # no robot: the site is unknown


def _wrench(w):
    v = TYPES.types["geometry_msgs/msg/Vector3"]
    return TYPES.types["geometry_msgs/msg/Wrench"](force=v(*w[:3]), torque=v(*w[3:]))


def test_a_wrench_at_a_site_that_moves_against_the_flange_is_refused_with_a_pose(tmp_path, arm):
    stamps, Q, _ = trajectory(arm, n=11)
    X, quat = flange_poses(arm, Q)
    topics = {
        "/p": pose_messages(stamps, X, quat),
        "/ft": wrench_messages(stamps, frame_id="wrist"),
    }
    with pytest.raises(ValueError, match=r"^wrench: .*'wrist', a site of the robot that moves"):
        read(write_bag(tmp_path / "bag", topics), arm, pose="/p", wrench="/ft")


def test_a_base_frame_wrench_is_kept_with_a_pose(tmp_path, arm):
    stamps, Q, t = trajectory(arm, n=11)
    X, quat = flange_poses(arm, Q)
    topics = {
        "/p": pose_messages(stamps, X, quat),
        "/ft": wrench_messages(stamps, frame_id="world"),
    }
    demo = read(write_bag(tmp_path / "bag", topics), pose="/p", wrench="/ft").demos[0]
    np.testing.assert_allclose(demo.f, sensor_force(t), atol=1e-12)
    np.testing.assert_allclose(demo.torque, sensor_torque(t) - np.cross(X, demo.f), atol=1e-12)
    # An unset frame_id with wrench_frame: "flange" turns it by the recorded orientation.
    topics["/ft"] = wrench_messages(stamps, frame_id="")
    bag = write_bag(tmp_path / "unset", topics)
    demo = read(bag, pose="/p", wrench="/ft", wrench_frame="flange").demos[0]
    R = quat_to_matrix(quat)
    np.testing.assert_allclose(demo.f, np.einsum("tij,tj->ti", R, sensor_force(t)), atol=1e-12)
    with pytest.raises(ValueError, match=r"^wrench_frame: .*'ft_sensor'; a sensor site needs kin"):
        read(bag, pose="/p", wrench="/ft", wrench_frame="ft_sensor")


# ---------------------------------------------------------------------------- bad input
@pytest.fixture()
def pose_bag(tmp_path, arm):
    """A bag with joint states and the same motion's flange pose: the stamps, poses, topics."""
    stamps, Q, _ = trajectory(arm, n=11)
    X, quat = flange_poses(arm, Q)
    return stamps, X, quat, {"/joint_states": joint_messages(arm, stamps, Q)}


def test_exactly_one_of_joints_and_pose_is_required(tmp_path, arm):
    with pytest.raises(ValueError, match=r"^pose: expected exactly one of joints .* got both"):
        read_bag(tmp_path / "x", arm, "/joint_states", pose="/p")
    with pytest.raises(ValueError, match=r"^pose: expected exactly one of joints .* got neither"):
        read_bag(tmp_path / "x", arm)
    with pytest.raises(ValueError, match=r"^kinematics: joints need the robot's forward kin"):
        read_bag(tmp_path / "x", joints="/joint_states")
    with pytest.raises(ValueError, match=r"^ignore_joints: \['finger'\] given with pose"):
        read_bag(tmp_path / "x", pose="/p", ignore_joints=["finger"])


def test_a_pose_topic_of_another_message_type_is_refused(tmp_path, pose_bag):
    *_, topics = pose_bag
    with pytest.raises(
        ValueError,
        match=r"^pose: topic '/joint_states' holds sensor_msgs/msg/JointState, expected "
        r"geometry_msgs/msg/PoseStamped",
    ):
        read(write_bag(tmp_path / "bag", topics), pose="/joint_states")


@pytest.mark.parametrize("norm, index", [(1.01, 4), (0.0, 6)])
def test_a_quaternion_far_from_unit_is_refused_naming_topic_and_message(
    tmp_path, pose_bag, norm, index
):
    stamps, X, quat, topics = pose_bag
    quat = quat.copy()
    quat[index] *= norm
    topics["/p"] = pose_messages(stamps, X, quat)
    with pytest.raises(
        ValueError, match=rf"^pose: message {index} on topic '/p' has an orientation quaternion"
    ) as info:
        read(write_bag(tmp_path / "bag", topics), pose="/p")
    assert ("all zeros" in str(info.value)) == (norm == 0.0)


def test_a_slightly_off_unit_quaternion_is_normalised_and_the_repair_stated(tmp_path, pose_bag):
    stamps, X, quat, topics = pose_bag
    typed = np.round(quat, 4)  # a pose typed with four digits: |‖q‖ − 1| up to ~1e-4
    assert np.abs(np.linalg.norm(typed, axis=1) - 1).max() > 1e-5
    topics["/p"] = pose_messages(stamps, X, typed)
    bag = write_bag(tmp_path / "bag", topics)
    with pytest.warns(BagRepairWarning, match=r"^pose: \d+ of 11 messages on topic '/p' have"):
        got = read_bag(bag, pose="/p")
    assert "normalised" in got.repairs[0]
    np.testing.assert_allclose(np.linalg.norm(got.demos[0].quat, axis=1), 1.0, atol=1e-15)
    # float32-rounded quaternions (a driver's single precision) are within 1e-6: kept as sent.
    topics["/p"] = pose_messages(stamps, X, quat.astype(np.float32).astype(float))
    got = read(write_bag(tmp_path / "f32", topics), pose="/p")
    assert got.repairs == ()
    single = continuous_signs(quat.astype(np.float32).astype(float))[0]
    np.testing.assert_array_equal(got.demos[0].quat, single)


def test_a_task_frames_quaternion_off_unit_is_repaired_stated_or_refused_like_the_flanges(
    tmp_path, pose_bag
):
    """`--frames` poses normalised their quaternions within 1e-3 of unit without a word; they
    follow the flange's rule: kept within 1e-6, normalised and stated up to 1e-3, else refused
    naming ``frames``, the topic and the message."""
    stamps, X, quat, topics = pose_bag
    object_q = np.array([[0.9, 0.1, -0.3, 0.2]])
    object_q /= np.linalg.norm(object_q)
    topics["/p"] = pose_messages(stamps, X, quat)
    topics["/object"] = pose_messages(stamps[:1], [[0.5, 0.0, 0.2]], np.round(object_q, 4))
    with pytest.warns(BagRepairWarning, match=r"^frames: 1 of 1 messages on topic '/object'"):
        got = read_bag(write_bag(tmp_path / "typed", topics), pose="/p", frames=["/object"])
    (frame,) = got.demos[0].frames
    np.testing.assert_allclose(frame.A[:3, :3], quat_to_matrix(object_q[0]), atol=1e-4)
    np.testing.assert_allclose(np.linalg.det(frame.A[:3, :3]), 1.0, atol=1e-14)
    topics["/object"] = pose_messages(stamps[:1], [[0.5, 0.0, 0.2]], 1.01 * object_q)
    with pytest.raises(
        ValueError, match=r"^frames: message 0 on topic '/object' has an orientation quaternion"
    ):
        read(write_bag(tmp_path / "off", topics), pose="/p", frames=["/object"])


@pytest.mark.parametrize("frame_id", ["map", "flange", "tool0", "panda_link0"])
def test_a_pose_in_a_frame_other_than_the_base_is_refused_naming_topic_and_frame(
    tmp_path, pose_bag, frame_id
):
    stamps, X, quat, topics = pose_bag
    topics["/p"] = pose_messages(stamps, X, quat, frame_id=frame_id)
    with pytest.raises(ValueError, match=rf"^pose: topic '/p' is in frame '{frame_id}'"):
        read(write_bag(tmp_path / "bag", topics), pose="/p")


def test_pose_frames_base_names_empty_and_two_frames(tmp_path, pose_bag, arm):
    stamps, X, quat, topics = pose_bag
    for frame_id in ("world", "/base_link"):
        topics["/p"] = pose_messages(stamps, X, quat, frame_id=frame_id)
        got = read(write_bag(tmp_path / frame_id.strip("/"), topics), arm, pose="/p")
        assert got.pose_frame_id == frame_id
    topics["/p"] = pose_messages(stamps, X, quat, frame_id="")
    with pytest.warns(BagRepairWarning, match=r"leave header\.frame_id empty; taken as the base"):
        read_bag(write_bag(tmp_path / "empty", topics), pose="/p")
    topics["/p"] = pose_messages(stamps[:5], X[:5], quat[:5]) + pose_messages(
        stamps[5:], X[5:], quat[5:], frame_id="world"
    )
    with pytest.raises(ValueError, match=r"^pose: the messages on topic '/p' name 2 frames"):
        read(write_bag(tmp_path / "two", topics), pose="/p")


def test_a_pose_holding_nan_is_refused_naming_the_message(tmp_path, pose_bag):
    stamps, X, quat, topics = pose_bag
    X = X.copy()
    X[3, 1] = np.nan
    topics["/p"] = pose_messages(stamps, X, quat)
    with pytest.raises(ValueError, match=r"^pose: message 3 on topic '/p' holds NaN or inf"):
        read(write_bag(tmp_path / "bag", topics), pose="/p")


def test_a_pose_stream_that_drops_out_is_refused(tmp_path, arm):
    stamps, Q, _ = trajectory(arm, n=60)
    X, quat = flange_poses(arm, Q)
    keep = np.r_[0:20, 40:60]
    topics = {"/p": pose_messages(stamps[keep], X[keep], quat[keep])}
    with pytest.raises(
        ValueError, match=r"^pose: topic '/p' has no message for 0\.210 s .*first pose"
    ):
        read(write_bag(tmp_path / "bag", topics), pose="/p")
    got = read(write_bag(tmp_path / "split", topics), pose="/p", split="gap=0.1")
    assert len(got.demos) == 2


# ------------------------------------------------------------------------ command line
def test_import_bag_with_pose_needs_no_robot_and_says_where_the_pose_came_from(
    tmp_path, pose_bag, capsys
):
    stamps, X, quat, topics = pose_bag
    topics = {"/p": pose_messages(stamps, X, quat), "/ft": wrench_messages(stamps)}
    out = tmp_path / "d.npz"
    argv = ["import", "bag", str(write_bag(tmp_path / "bag", topics)), "--pose", "/p"]
    assert main([*argv, "--wrench", "/ft", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "from the poses on /p (header.frame_id 'base'; slerp between them)" in printed
    assert "forward kinematics" not in printed and out.exists()


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--joints", "/joint_states", "--pose", "/p"], "got both"),
        ([], "got neither"),
        (
            ["--pose", "/p", "--ignore-joints", "finger"],
            "--ignore-joints: ['finger'] given with --pose",
        ),
        (["--pose", "/p", "--wrench", "/ft"], "is in frame 'ft_sensor'"),
        (["--pose", "/joint_states"], "--pose: topic '/joint_states' holds sensor_msgs"),
    ],
)
def test_import_bag_pose_errors_exit_2_with_one_line_naming_the_flags(
    tmp_path, pose_bag, capsys, extra, words
):
    stamps, X, quat, topics = pose_bag
    topics["/p"] = pose_messages(stamps, X, quat)
    topics["/ft"] = wrench_messages(stamps, frame_id="ft_sensor")
    out = tmp_path / "d.npz"
    argv = ["import", "bag", str(write_bag(tmp_path / "bag", topics)), *extra]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("compliant import: error: --") and err.count("\n") == 1, err
    assert words in err and not out.exists()
    if "got" in words:
        assert "--joints (a sensor_msgs" in err and "--pose (a geometry_msgs" in err
    if "ft_sensor" in words:
        assert "--robot" in err
