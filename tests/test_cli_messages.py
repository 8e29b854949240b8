"""Every subcommand's errors in the user's words: a bad value of any flag or positional exits 2
with one line on stderr that names the flag as typed (``--jobs``, ``--components``, ``DATA``),
no traceback, and nothing written; bad output paths (missing folder, a folder where a file is
expected, read-only, full disk, ``/proc``) alike."""

import errno
import os
from pathlib import Path

import pytest
from conftest import THREE_JOINT_ARM

from compliant.cli import MAX_SIMULATE_DURATION, build_parser, main
from compliant.data import two_frame_transport, write_csv
from compliant.data.synthetic import point_to_point_3d
from compliant.models import GMM, TPGMM
from compliant.skills import fit_dmp, fit_lpvds, fit_seds

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Inputs of every command, written once: demonstrations (with and without frames) and a
    model file of each kind."""
    d = tmp_path_factory.mktemp("inputs")
    demos = point_to_point_3d(random_state=0)
    write_csv(demos, d / "demos.csv")
    framed = two_frame_transport(n_demos=3, n_steps=40, random_state=1)
    write_csv(framed, d / "framed.csv")
    report = fit_seds(demos, n_components=2, max_iter=20)
    report.model.save(d / "seds.npz", info=report.info)
    lpv = fit_lpvds(demos, n_components=2)
    lpv.model.save(d / "lpvds.npz", info=lpv.info)
    dmp = fit_dmp(demos)
    dmp.model.save(d / "dmp.npz", info=dmp.info)
    X, lengths = framed.stack(("x",))
    GMM(2).fit(X, lengths).save(d / "gmm.npz")
    fields = ("t", "x", "dx", "f")
    X, lengths = framed.stack(fields)
    A, b = framed.stack_frames(fields)
    TPGMM(2).fit(X, A, b, lengths).save(d / "tp.npz", info={"fields": list(fields)})
    (d / "not_npz.npz").write_text("hello", encoding="utf-8")
    (d / "garbage.bag").write_bytes(bytes([0xA5]) * 64 + bytes(range(256)))  # not even UTF-8
    _write_reach_bag(d / "reach")
    (d / "folder").mkdir()
    for name in ("dir.csv", "dir.npz", "arm_dir.xml"):  # folders where a file is expected
        (d / name).mkdir()
    (d / "three_joints.xml").write_text(THREE_JOINT_ARM)
    # The bundled example's first two rows: the arm at rest, velocities of noise.
    rows = (ROOT / "examples" / "point_to_point.csv").read_text().splitlines()[:3]
    (d / "two.csv").write_text("\n".join(rows) + "\n")
    (d / "existing.npz").write_bytes(b"keep me")
    _write_bad_orientations(d)
    return d


def _write_bad_orientations(d: Path) -> None:
    """CSV files whose orientation columns are wrong: a quaternion off the unit sphere, three
    of its four columns, an angular velocity without it, a NaN in it."""
    head = "t,x_0,x_1,x_2,quat_w,quat_x,quat_y,quat_z"
    rows = [f"{k},0,0,0,1,0,0,0" for k in range(4)]
    (d / "nonunit_quat.csv").write_text("\n".join([head, *rows[:3], "3,0,0,0,1.1,0,0,0"]) + "\n")
    partial = "t,x_0,x_1,x_2,quat_w,quat_x,quat_y"
    (d / "partial_quat.csv").write_text("\n".join([partial, *(r[:-2] for r in rows)]) + "\n")
    omega = "t,x_0,x_1,x_2,omega_0,omega_1,omega_2"
    (d / "omega_only.csv").write_text("\n".join([omega, *(r[:-2] for r in rows)]) + "\n")
    (d / "nan_quat.csv").write_text("\n".join([head, *rows[:3], "3,0,0,0,nan,0,0,0"]) + "\n")
    (d / "pose.csv").write_text("\n".join([head, *rows]) + "\n")
    spin = [f"{r},{1e200 if k == 2 else 0},0,0" for k, r in enumerate(rows)]
    (d / "fast_spin.csv").write_text("\n".join([f"{head},omega_0,omega_1,omega_2", *spin]) + "\n")
    _write_bad_pose_sets(d)


def _write_bad_pose_sets(d: Path) -> None:
    """A turn of 359.5° about z (a full circle from its goal: no orientation DMP), and a set
    whose second frame is a shear (no rotation to turn a quaternion by)."""
    import numpy as np

    from compliant.data import Demonstration, DemoSet, Frame
    from compliant.manifolds import quat_exp

    t = np.linspace(0.0, 1.0, 20)
    turn = quat_exp(np.outer(np.radians(359.5) * t, [0.0, 0.0, 1.0]))
    write_csv(DemoSet([Demonstration(t, np.zeros((20, 3)), quat=turn)]), d / "full_turn.csv")
    shear = Frame(np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))
    level = np.tile([1.0, 0.0, 0.0, 0.0], (20, 1))
    frames = [Frame.identity(3), shear]
    demos = [Demonstration(t, np.outer(t, [0.1, 0.0, 0.0]), quat=level, frames=frames)] * 2
    DemoSet(demos).save(d / "sheared_pose.npz")


def _write_reach_bag(path: Path) -> None:
    """A ROS 2 bag of 21 joint states at 100 Hz on the LWR4+ (home) and a flange wrench."""
    import numpy as np
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from compliant.sim.user_arm import load_arm

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    types = typestore.types
    arm = load_arm("lwr4")
    v = types["geometry_msgs/msg/Vector3"]
    messages = {"/joint_states": [], "/ft": []}
    for k in range(21):
        stamp = 5_000_000_000 + k * 10_000_000
        header = types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=5, nanosec=k * 10_000_000),
            frame_id="flange",
        )
        joints = types["sensor_msgs/msg/JointState"](
            header=header,
            name=list(arm.joint_names),
            position=arm.home + 0.01 * k,
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        wrench = types["geometry_msgs/msg/Wrench"](force=v(1.0, 2.0, 3.0), torque=v(0.1, 0, 0))
        messages["/joint_states"].append((stamp, joints))
        messages["/ft"].append(
            (stamp, types["geometry_msgs/msg/WrenchStamped"](header=header, wrench=wrench))
        )
    with Writer(path, version=9) as writer:
        for topic, items in messages.items():
            msgtype = type(items[0][1]).__msgtype__
            connection = writer.add_connection(topic, msgtype, typestore=typestore)
            for stamp, msg in items:
                writer.write(connection, stamp, typestore.serialize_cdr(msg, msgtype))


#: (argv, what the one line must name[, what else it must say]). ``{name}`` is a file of the
#: ``files`` fixture, ``{out}`` a fresh output path that must not exist afterwards.
CASES = [
    # fit
    ("fit gmm {demos.csv} -k 2 -o {out} --seed -1", "--seed"),
    ("fit gmm {demos.csv} -k x -o {out}", "--components"),
    ("fit gmm {demos.csv} -k 0 -o {out}", "--components"),
    ("fit gmm {demos.csv} -k 500 -o {out}", "--components"),
    ("fit gmm {demos.csv} -o {out}", "--components"),
    ("fit gmm {demos.csv} -k 2 -o {out} --reg -1", "--reg"),
    ("fit gmm {demos.csv} -k 2 -o {out} --reg x", "--reg"),
    ("fit gmm {demos.csv} -k 2 -o {out} --max-iter 0", "--max-iter"),
    ("fit gmm {demos.csv} -k 2 -o {out} --max-iter 1.5", "--max-iter"),
    ("fit gmm {demos.csv} -k 2 -o {out} --init x", "--init"),
    ("fit gmm {demos.csv} -k 2 -o {out} --fields x,q", "--fields"),
    ("fit gmm {demos.csv} -k 2 -o {out} --fields t,x,quat", "--fields", "no orientation"),
    (
        "fit gmm {nonunit_quat.csv} -k 2 -o {out}",
        "DATA",
        "row 4 (line 5), columns quat_w, quat_x, quat_y, quat_z: norm 1.1 is not 1 within 1e-06",
    ),
    ("fit gmm {partial_quat.csv} -k 2 -o {out}", "DATA", "missing quat_z"),
    ("fit gmm {omega_only.csv} -k 2 -o {out}", "DATA", "without the orientation columns"),
    ("fit gmm {nan_quat.csv} -k 2 -o {out}", "DATA", "column 'quat_w': 'nan' is not finite"),
    ("fit gmm {pose.csv} -k 2 -o {out} --fields t,quat,quat", "--fields", "quat more than once"),
    (
        "fit gmm {fast_spin.csv} -k 2 -o {out} --fields t,quat,omega",
        "DATA",
        "column omega_0 holds values up to 1e+200",
    ),
    (
        "fit tpgmm {sheared_pose.npz} -k 2 -o {out} --fields t,x,quat",
        "DATA",
        "demonstration 0: frames[1]: layout: block 'quat' needs the frame's A to be a rotation",
    ),
    ("fit tphsmm {sheared_pose.npz} -k 2 -o {out} --fields x,quat", "DATA", "frames[1]"),
    ("fit gmm {demos.csv} -k 2 -o {out} --seed x", "--seed"),
    ("fit tpgmm {demos.csv} -k 2 -o {out}", "DATA"),
    ("fit seds {demos.csv} -o {out} --target 1,2", "--target"),
    ("fit lpvds {demos.csv} -o {out} --target 1,2", "--target"),
    ("fit lpvds {demos.csv} -o {out} --target 5,5,5", "--target", "do not converge to it"),
    ("fit lpvds {demos.csv} -o {out} --max-components 0", "--max-components"),
    ("fit lpvds {demos.csv} -k 500 -o {out}", "--components", "at most"),
    ("fit lpvds {demos.csv} -k x -o {out}", "--components"),
    ("fit lpvds {demos.csv} -o {out} --reg -1", "--reg"),
    ("fit lpvds {demos.csv} -o {out} --objective mse", "--objective", "not an option of fit lpvds"),
    ("fit lpvds {demos.csv} -o {out} --init kmeans", "--init", "not an option of fit lpvds"),
    ("fit lpvds {demos.csv} -o {out} --max-iter 5", "--max-iter", "not an option of fit lpvds"),
    ("fit lpvds {two.csv} -o {out}", "DATA", "too few for LPV-DS"),
    ("fit seds {demos.csv} -o {out} --objective x", "--objective"),
    ("fit seds {demos.csv} -o {out} --max-components 0", "--max-components"),
    ("fit seds {demos.csv} -k 500 -o {out}", "--components"),
    ("fit seds {demos.csv} -o {out} --basis 3", "--basis"),
    ("fit dmp {demos.csv} -o {out} --basis 0", "--basis"),
    ("fit dmp {demos.csv} -o {out} --demo -1", "--demo"),
    ("fit dmp {demos.csv} -o {out} -k 2", "--components"),
    ("fit dmp {demos.csv} -o {out} --fields quat", "--fields", "DATA has no orientation"),
    ("fit dmp {pose.csv} -o {out} --fields x,quat", "--fields", "imitates one field"),
    ("fit dmp {pose.csv} -o {out} --fields omega", "--fields", "x (positions: a DMP) or quat"),
    ("fit dmp {pose.csv} -o {out} --fields quat --demo 1", "--demo", "out of range for 1"),
    ("fit dmp {pose.csv} -o {out} --fields quat --basis 0", "--basis"),
    (
        "fit dmp {full_turn.csv} -o {out} --fields quat",
        "DATA",
        "demonstration 0's orientation: row 0 is",
    ),
    ("fit tphsmm {framed.csv} -k 2 -o {out} --dt -1", "--dt"),
    ("fit tphsmm {framed.csv} -k 2 -o {out} --fields t,x", "--fields"),
    ("fit gmm missing.csv -k 2 -o {out}", "DATA"),
    ("fit gmm {not_npz.npz} -k 2 -o {out}", "DATA"),
    ("fit gmm data.txt -k 2 -o {out}", "DATA"),
    ("fit nope {demos.csv} -o {out}", "model"),
    ("fit gmm {demos.csv} -k 2", "--out"),
    ("fit gmm {demos.csv} -k 2 -o {demos.csv} --force", "--out"),
    ("fit gmm {demos.csv} -k 2 -o {existing.npz}", "--out"),
    ("fit gmm {demos.csv} -k 2 -o {folder}", "--out"),
    ("fit gmm {demos.csv} -k 2 -o nowhere/m.npz", "--out"),
    ("fit gmm {demos.csv} -k 2 -o /proc/m.npz", "--out"),
    ("fit gmm {dir.csv} -k 2 -o {out}", "DATA", "'{dir.csv}' is a folder, not a file"),
    ("fit seds {dir.npz} -o {out}", "DATA", "is a folder, not a file"),
    ("fit seds {two.csv} -o {out}", "DATA", "2 samples (lengths [2]) are too few for SEDS"),
    ("fit seds {two.csv} -k 50 -o {out}", "--components", "too few for SEDS with K = 50"),
    # show
    ("show missing.npz", "FILE"),
    ("show missing.csv", "FILE"),
    ("show {not_npz.npz}", "FILE"),
    ("show", "FILE"),
    ("show {dir.csv}", "FILE", "'{dir.csv}' is a folder, not a file"),
    # plot
    ("plot {seds.npz} -o {out}.txt", "--out"),
    ("plot {seds.npz} -o nowhere/f.png", "--out"),
    ("plot {seds.npz} -o /proc/f.png", "--out"),
    ("plot {seds.npz} -o {out}.png --start 1,2", "--start"),
    ("plot {lpvds.npz} -o {out}.png --start 1,2", "--start"),
    ("plot {gmm.npz} -o {out}.png --start 1,2,3", "--start"),
    ("plot {gmm.npz} -o {out}.png --no-stiffness", "--no-stiffness"),
    ("plot missing.npz -o {out}.png", "MODEL"),
    # simulate (every one refused before the run)
    (f"simulate {{seds.npz}} --out {{out}} --duration {MAX_SIMULATE_DURATION * 2:g}", "--duration"),
    ("simulate {seds.npz} --out {out} --duration 1e9", "--duration"),
    ("simulate {seds.npz} --out {out} --duration -1", "--duration"),
    ("simulate {seds.npz} --out {out} --duration x", "--duration"),
    ("simulate {seds.npz} --out {out} --impulse 1,2,3", "--impulse"),
    ("simulate {seds.npz} --out {out} --impulse 1,2,3@-1", "--impulse"),
    (
        "simulate {seds.npz} --out {out} --impulse 1,2,3@0.1 --impulse-duration 0",
        "--impulse-duration",
    ),
    ("simulate {seds.npz} --out {out} --impulse-duration 0.1", "--impulse-duration"),
    ("simulate {seds.npz} --out {out} --stiffness 5,1", "--stiffness"),
    ("simulate {seds.npz} --out {out} --start 1,2", "--start"),
    ("simulate {lpvds.npz} --out {out} --start 1,2", "--start"),
    ("simulate {lpvds.npz} --out {out} --partner pace=1.4", "--partner", "not of SEDS"),
    ("simulate {seds.npz} --out {out} --robot nope", "--robot"),
    ("simulate {seds.npz} --out {out} --robot nope.xml", "--robot"),
    ("simulate {seds.npz} --out {out} --robot {arm_dir.xml}", "--robot", "is a folder, not a"),
    ("simulate {seds.npz} --out {out} --robot {three_joints.xml}", "--robot", "has 3 joints"),
    ("simulate {seds.npz} --out {out} --partner pace=1.4", "--partner"),
    ("simulate {seds.npz} --out {out} --start-pose 1,2,3", "--start-pose"),
    ("simulate {tp.npz} --out {out} --partner pace=9", "--partner"),
    ("simulate {tp.npz} --out {out} --partner speed=1", "--partner"),
    ("simulate {tp.npz} --out {out} --start-pose 1,2", "--start-pose"),
    ("simulate {tp.npz} --out {out} --goal-pose x", "--goal-pose"),
    ("simulate {tp.npz} --out {out} --impulse 1,2,3@0.1", "--impulse"),
    ("simulate {tp.npz} --out {out} --robot wam", "--robot"),
    ("simulate {seds.npz} --out {out} --tank yes", "--tank"),
    ("simulate {seds.npz} --out {out} --orientation missing.npz", "--orientation"),
    (
        "simulate {seds.npz} --out {out} --orientation {gmm.npz}",
        "--orientation",
        "a SEDS skill's orientation is a GMM on x → quat",
    ),
    ("simulate {tp.npz} --out {out} --orientation {gmm.npz}", "--orientation"),
    ("simulate {tp.npz} --out {out} --tank yes", "--tank"),
    ("simulate {gmm.npz} --out {out}", "MODEL", "holds a GMM without orientation"),
    ("simulate missing.npz --out {out}", "MODEL"),
    ("simulate {seds.npz} --out /proc/o", "--out"),
    ("simulate {seds.npz} --out {demos.csv}", "--out"),
    # reproduce (refused before the first experiment)
    ("reproduce transport --out {out} --seed -1", "--seed"),
    ("reproduce transport --out {out} --jobs 0", "--jobs"),
    ("reproduce transport --out {out} --jobs x", "--jobs"),
    ("reproduce transport --out {out} --backend nope", "--backend"),
    ("reproduce transport --out {out} --address auto", "--address"),
    ("reproduce transport --out {out} --tank yes", "--tank"),
    ("reproduce stiffness --out {out} --model sedz", "--model"),
    ("reproduce transport --out {out} --model lpvds", "--model", "only the stiffness experiment"),
    ("reproduce nope --out {out}", "experiment"),
    ("reproduce transport --out /proc/o", "--out"),
    ("reproduce transport --out {demos.csv}", "--out"),
    # bench (refused before the data set is looked for)
    ("bench lasa --out {out} --seed -1", "--seed"),
    ("bench lasa --out {out} --repetitions 0", "--repetitions"),
    ("bench lasa --out {out} -k 0", "--components"),
    ("bench lasa --out {out} --shapes Nope", "--shapes"),
    ("bench lasa --out {out} --jobs 0", "--jobs"),
    ("bench lasa --out {out} --k-rule x", "--k-rule"),
    ("bench lasa --out {out} --backend ray", "--backend"),
    ("bench lasa --out {out} --model sedz", "--model"),
    ("bench nope", "benchmark"),
    # export
    ("export {seds.npz} -o {out}.txt", "--out"),
    ("export {seds.npz} -o nowhere/s.json", "--out"),
    ("export {seds.npz} -o /proc/s.json", "--out"),
    ("export {seds.npz} -o {folder}", "--out"),
    ("export {seds.npz} -o {out}.json --stiffness 1", "--stiffness"),
    ("export {lpvds.npz} -o {out}.json --stiffness 1", "--stiffness"),
    ("export {lpvds.npz} -o {out}.json --start 1,2", "--start"),
    ("export {seds.npz} -o {out}.json --stiffness 5,1", "--stiffness"),
    ("export {seds.npz} -o {out}.json --start 1,2", "--start"),
    ("export {seds.npz} -o {out}.json --start-pose 1,2,3", "--start-pose"),
    ("export {dmp.npz} -o {out}.json --stiffness 1,2", "--stiffness"),
    ("export {tp.npz} -o {out}.json --goal-pose 1,2", "--goal-pose"),
    ("export {gmm.npz} -o {out}.json", "MODEL"),
    ("export missing.npz -o {out}.json", "MODEL"),
    ("export {seds.npz}", "--out"),
    ("export {seds.npz} -o {out}.json --tank on", "--tank"),
    ("export {seds.npz} -o {out}.json --quick", "--quick"),
    ("export {seds.npz} -o {out}.json --orientation missing.npz", "--orientation"),
    (
        "export {seds.npz} -o {out}.json --orientation {gmm.npz}",
        "--orientation",
        "a SEDS skill's orientation is a GMM on x → quat",
    ),
    ("export {dmp.npz} -o {out}.json --orientation {gmm.npz}", "--orientation"),
    # import
    ("import bag missing -o {out}", "--joints"),
    ("import bag missing --joints /j -o {out}.npz", "FILE"),
    ("import bag missing --joints /j -o {out}.npz --rate -1", "--rate"),
    ("import bag missing --joints /j -o {out}.npz --split bogus", "--split"),
    ("import bag missing --joints /j -o {out}.npz --robot nope", "--robot"),
    ("import bag missing --joints /j -o {out}.npz --wrench-frame x", "--wrench-frame"),
    ("import bag {garbage.bag} --joints /j -o {out}.npz", "FILE: "),
    ("import bag {reach} --joints /joint_states -o {out}.npz --rate 1e6", "--rate: "),
    (
        "import bag {reach} --joints /joint_states -o {out}.npz --wrench /joint_states",
        "--wrench: topic '/joint_states' is already given as --joints",
    ),
    ("import bag {reach} --joints /joint_states -o {out}.npz --wrench /none", "--wrench: "),
    (
        "import bag {reach} --joints /joint_states -o {out}.npz --wrench /ft --wrench-frame base",
        "--wrench-frame: 'base' contradicts header.frame_id 'flange'",
    ),
    ("import bag {reach} --joints /joint_states -o {out}.npz --frames /ft", "--frames: "),
    ("import bag {reach} --joints /joint_states -o {out}.npz --ignore-joints a1", "--ignore-"),
    ("import bag missing --joints /j -o {out}.txt", "--out"),
    ("import bag missing --joints /j --pose /p -o {out}.npz", "--pose: expected exactly one"),
    ("import bag {reach} --pose /joint_states -o {out}.npz", "--pose: topic"),
    ("import bag missing --joints /j -o /proc/d.npz", "--out"),
    ("import nope missing --joints /j -o {out}.npz", "format"),
]


def _argv(template: str, files: Path, out: Path) -> list[str]:
    argv = []
    for part in template.split():
        part = part.replace("{out}", str(out))
        for path in files.iterdir():
            part = part.replace("{" + path.name + "}", str(path))
        argv.append(part)
    return argv


def _one_line_naming(capsys, name: str) -> str:
    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err and "Traceback" not in captured.out
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert name in lines[0], lines[0]
    assert lines[0].startswith("compliant"), lines[0]
    return lines[0]


@pytest.mark.parametrize(
    ("template", "name", "says"), [(*c, "")[:3] for c in CASES], ids=[c[0] for c in CASES]
)
def test_a_bad_value_exits_2_with_one_line_naming_the_flag(
    template, name, says, files, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "result"
    before = sorted(p.name for p in files.iterdir())
    assert main(_argv(template, files, out)) == 2
    line = _one_line_naming(capsys, name)
    assert " ".join(_argv(says, files, out)) in line, line
    assert sorted(p.name for p in files.iterdir()) == before
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a staging folder
    assert (files / "existing.npz").read_bytes() == b"keep me"


#: Flags without a value that could be bad.
NO_BAD_VALUE = {"--help", "--force", "--quick", "--video"}


def test_every_subcommand_and_flag_has_a_case():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    commands = {c[0].split()[0] for c in CASES}
    tokens = {(c[0].split()[0], t) for c in CASES for t in c[0].split()}
    missing = []
    for command, subparser in sub.choices.items():
        assert command in commands, command
        for action in subparser._actions:
            flags = set(action.option_strings)
            if flags and not flags & NO_BAD_VALUE and not {(command, f) for f in flags} & tokens:
                missing.append(f"{command} {sorted(flags)}")
    assert not missing, missing


def test_a_full_disk_exits_2_in_one_line_and_keeps_the_existing_file(
    files, tmp_path, capsys, monkeypatch
):
    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("compliant.data.io.os.fsync", full)
    kept = tmp_path / "kept"
    for argv in [
        ["fit", "gmm", str(files / "demos.csv"), "-k", "2", "-o", str(kept) + ".npz"],
        ["plot", str(files / "seds.npz"), "-o", str(kept) + ".png"],
        ["export", str(files / "dmp.npz"), "-o", str(kept) + ".json"],
    ]:
        target = Path(argv[-1])
        target.write_bytes(b"the user's file")
        assert main([*argv, "--force"]) == 2
        line = _one_line_naming(capsys, "--out")
        assert os.strerror(errno.ENOSPC) in line
        assert target.read_bytes() == b"the user's file"
        assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]  # no temporary
        target.unlink()


def test_a_folder_that_refuses_writes_is_named_before_any_work(files, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        if os.access(locked, os.W_OK):  # root writes anywhere: the probe write is the check
            pytest.skip("running as root: a read-only folder is writable")
        argv = ["fit", "gmm", str(files / "demos.csv"), "-k", "2", "-o", str(locked / "m.npz")]
        assert main(argv) == 2
        _one_line_naming(capsys, "--out")
    finally:
        locked.chmod(0o755)


def test_a_folder_whose_writes_fail_is_refused_by_the_probe_write(
    files, tmp_path, capsys, monkeypatch
):
    # What access() cannot tell (a read-only mount, a quota): the probe write fails first.
    import tempfile

    def refused(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    argv = ["export", str(files / "dmp.npz"), "-o", str(tmp_path / "s.json")]
    assert main(argv) == 2
    assert os.strerror(errno.EROFS) in _one_line_naming(capsys, "--out")


def test_the_duration_limit_is_stated_with_its_reason(files, tmp_path, capsys):
    argv = ["simulate", str(files / "seds.npz"), "--duration", "1e9", "--out", str(tmp_path)]
    assert main(argv) == 2  # not a MemoryError: 1e9 s at 1 kHz would be 22 TiB of reference
    line = _one_line_naming(capsys, "--duration")
    assert f"at most {MAX_SIMULATE_DURATION:g} s" in line and "0.3 GB" in line


@pytest.mark.parametrize(
    ("argv", "start", "says"),
    [
        (
            ["export", "m.npz", "-o", "s.json", "--tank", "on"],
            "compliant export: error: --tank:",
            "energy_tank",
        ),
        (
            ["fit", "gmm", "d.csv", "-k", "2", "-o", "m.npz", "--quick"],
            "compliant fit: error: --quick:",
            "reproduce and simulate",
        ),
        (["show", "m.npz", "--bogus"], "compliant show: error: --bogus: not an option of show", ""),
    ],
)
def test_an_option_the_command_lacks_is_reported_by_that_command(argv, start, says, capsys):
    assert main(argv) == 2
    line = _one_line_naming(capsys, argv[-1] if argv[-1].startswith("-") else argv[-2])
    assert line.startswith(start) and says in line, line
