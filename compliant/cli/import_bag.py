"""``compliant import bag``: a robot's recording (a ROS bag) read as demonstrations
(:func:`compliant.data.bag.read_bag`) and saved as a DemoSet ``.npz``."""

from __future__ import annotations

import argparse
import sys

from compliant.cli.arguments import add_output_file, check_output_file, check_suffix, renamed
from compliant.data.bag import MAX_RATE_FACTOR

#: ``import bag``: read_bag's parameter → the argument the user typed.
_IMPORT_OPTIONS = {
    "path": "FILE",
    "joints": "--joints",
    "pose": "--pose",
    "kinematics": "--robot",
    "wrench": "--wrench",
    "frames": "--frames",
    "rate": "--rate",
    "split": "--split",
    "wrench_frame": "--wrench-frame",
    "ignore_joints": "--ignore-joints",
}

#: read_bag's words for its parameters inside a message → the flags' spelling.
_IMPORT_WORDS = {
    r"\bwrench_frame\b": "--wrench-frame",
    r"\bignore_joints\b": "--ignore-joints",
    r"\bsplit (gap|topic)=": r"--split \1=",
    r"already given as (joints|pose|wrench|frames|split)\b": r"already given as --\1",
    r"\bjoints \(a sensor_msgs": "--joints (a sensor_msgs",
    r"\band pose \(a geometry_msgs": "and --pose (a geometry_msgs",
    r"\bgiven with pose\b": "given with --pose",
    r"\bread joints instead\b": "read --joints instead",
    r"\bpass kinematics\b": "pass --robot ARM.xml",
}


def add_parser(sub) -> None:
    imp = sub.add_parser("import", help="read a robot's recording (a ROS bag) as demonstrations")
    imp.add_argument("format", choices=["bag"], help="bag: a ROS 2 bag folder or ROS 1 .bag")
    imp.add_argument(
        "file",
        metavar="FILE",
        help="ROS 2 bag folder (SQLite3 .db3 or MCAP storage, with metadata.yaml) or ROS 1 .bag",
    )
    _add_topic_options(imp)
    imp.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="common sample rate [Hz] (default: the joint or pose stream's median; at most "
        f"{MAX_RATE_FACTOR:g} × the fastest recorded stream's median rate)",
    )
    imp.add_argument(
        "--split",
        metavar="gap=SECONDS|topic=TOPIC",
        help="gap=SECONDS: a new demonstration where the joint (or pose) stream pauses longer; "
        "topic=TOPIC: one at every message on TOPIC, a std_msgs/String 'stop' ends one "
        "(default: one demonstration)",
    )
    imp.add_argument(
        "--ignore-joints", metavar="NAMES", help="comma-separated joint names not the robot's"
    )
    add_output_file(imp, "demonstrations to write (.npz)")
    imp.set_defaults(func=run)


def _add_topic_options(imp: argparse.ArgumentParser) -> None:
    """The recorded topics read, the frame of the wrench, the robot that reads the joints."""
    imp.add_argument(
        "--joints",
        metavar="TOPIC",
        help="sensor_msgs/msg/JointState topic; joints matched to the robot's by name, the "
        "flange placed by its forward kinematics (exactly one of --joints and --pose)",
    )
    imp.add_argument(
        "--pose",
        metavar="TOPIC",
        help="the flange's recorded pose instead of joint states: geometry_msgs/msg/"
        "PoseStamped (or PoseWithCovarianceStamped, TransformStamped) topic in the base frame "
        "(header.frame_id world, base, base_link; empty taken as the base); no --robot needed",
    )
    imp.add_argument(
        "--wrench",
        metavar="TOPIC",
        help="geometry_msgs/msg/WrenchStamped topic of the wrist sensor, in the frame its "
        "header.frame_id names: the base (world, base, base_link, the model's base body) is "
        "kept, the flange or another site of the robot's MJCF is rotated into the base frame "
        "at the same instant (with --pose: by the recorded pose; a site needs --robot); any "
        "other frame is refused. Force [N] and torque [N m, about "
        "the flange origin] are kept in base-frame axes",
    )
    imp.add_argument(
        "--wrench-frame",
        metavar="FRAME",
        help="the frame of wrench messages whose header.frame_id is empty: base, flange or a "
        "site of the robot's MJCF (refused when it contradicts a recorded frame_id)",
    )
    imp.add_argument(
        "--robot",
        help="lwr4 (default with --joints), wam, or your arm's MJCF ARM.xml with a 'flange' "
        "site (with --pose only for a wrench at a sensor site)",
    )
    imp.add_argument(
        "--frames",
        nargs="+",
        metavar="TOPIC",
        help="geometry_msgs/msg/PoseStamped topics in the base frame, one task frame each (the "
        "latest pose at each sample)",
    )


def run(args: argparse.Namespace) -> int:
    """Read a ROS bag into a DemoSet ``.npz`` (:func:`compliant.data.bag.read_bag`); every
    repair it made is printed as a warning."""
    from compliant.data.bag_pose import check_one_source

    try:
        check_one_source(args.joints, args.pose)  # a usage error: before any file is looked at
    except ValueError as exc:
        raise _in_import_words(exc) from exc
    check_suffix(args.out, (".npz",), "a .npz file (a DemoSet)")
    check_output_file(args.out, {"FILE": args.file}, args.force)
    got = _read(args)
    for text in got.repairs:
        print(f"compliant import: warning: {_in_import_words(ValueError(text))}", file=sys.stderr)
    got.demos.save(args.out)
    print(_summary(got, args))
    print(f"wrote {args.out}")
    return 0


def _read(args: argparse.Namespace):
    """``read_bag`` with the command's arguments; its errors in the command's words."""
    import warnings

    from compliant.data.bag import BagRepairWarning, parse_split, read_bag
    from compliant.sim.user_arm import load_arm

    ignore = [n.strip() for n in (args.ignore_joints or "").split(",") if n.strip()]
    try:
        split = None if args.split is None else parse_split(args.split)
        robot = args.robot or ("lwr4" if args.pose is None else None)
        arm = None if robot is None else load_arm(robot, argument="--robot")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BagRepairWarning)  # printed by run, in CLI words
            return read_bag(
                args.file,
                arm,
                args.joints,
                pose=args.pose,
                wrench=args.wrench,
                frames=args.frames or (),
                rate=args.rate,
                split=split,
                wrench_frame=args.wrench_frame,
                ignore_joints=ignore,
            )
    except ImportError as exc:
        raise ValueError(f"import bag: {exc}") from exc
    except ValueError as exc:
        raise _in_import_words(exc) from exc


def _in_import_words(exc: ValueError) -> ValueError:
    """read_bag's message in the command's words: the leading argument and every parameter
    the message mentions as the flag the user types."""
    import re

    text = str(renamed(exc, _IMPORT_OPTIONS))
    for pattern, flag in _IMPORT_WORDS.items():
        text = re.sub(pattern, flag, text)
    return ValueError(text)


def _summary(got, args: argparse.Namespace) -> str:
    """The line that says what was read: how many samples, at what rate, which fields."""
    demos = got.demos
    extras = [f"{demos.n_frames} frames"] if demos.has_frames else []
    if demos.has_force:
        source = (
            f"header.frame_id {got.wrench_frame_id!r}"
            if got.wrench_frame_id
            else "--wrench-frame (header.frame_id empty)"
        )
        extras.insert(
            0,
            f"force and torque in the base frame (measured in {got.wrench_frame!r}, from "
            f"{source}; torque about the flange origin)",
        )
    flips = sum(demo.quat_sign_flips for demo in demos)
    if args.pose is None:
        source = f"by {args.robot or 'lwr4'}'s forward kinematics"
    else:
        frame = repr(got.pose_frame_id) if got.pose_frame_id else "empty: taken as the base"
        source = f"from the poses on {args.pose} (header.frame_id {frame}; slerp between them)"
    return (
        f"read {len(demos)} demonstration(s) of {', '.join(map(str, demos.lengths))} samples at "
        f"{got.rate:g} Hz from {args.file}: flange positions and orientations (quat, w first; "
        f"{flips} sign flip(s) made continuous) {source}" + "".join(f", {e}" for e in extras)
    )
