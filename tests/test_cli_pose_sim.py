"""``compliant simulate`` on full-pose skills (issue 22 §4): a GMM on t → [x, q] and a
QuaternionDMP played on the arm with their orientation tracked, the controls that drop it, the
tank's record, the WAM and a user's MJCF, and the input it refuses."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant.cli import main
from compliant.data import Demonstration, DemoSet, Frame, write_csv
from compliant.manifolds import quat_exp, quat_multiply
from compliant.plots import figure_problems
from compliant.plots.orientation import pose_run_figures
from compliant.sim import pose_skill
from compliant.sim.arm import REPORT_START, TOOL_DOWN
from compliant.sim.pose_skill import ORIENTATION_BOUND, gmm_reference, run_pose_skill
from compliant.sim.pose_tracking import WAM_WRIST_STIFFNESS_MAX
from compliant.skills import load_model

BOUND_DEG = math.degrees(ORIENTATION_BOUND)
#: The carry's turn about the base z [deg] and its spread between demonstrations at the goal.
TURN, SPREAD = 40.0, 8.0


def turning_carry(n_demos: int = 4, seed: int = 0, n: int = 60, duration: float = 3.0) -> DemoSet:
    """The LWR4+'s flange carried 19 cm from its home position, tool down, turning by TURN ±
    SPREAD degrees about the base z (the yaw varies at the goal, the tilt is agreed on), 0.2°
    of orientation noise and signs flipped at random, as recorded streams are."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n)
    s = np.clip(t / (0.85 * duration), 0.0, 1.0)
    s = 3 * s**2 - 2 * s**3
    down = Rotation.from_matrix(TOOL_DOWN)
    demos = []
    for yaw in np.radians(TURN + np.linspace(-SPREAD, SPREAD, n_demos)):
        end = REPORT_START + np.array([0.1, 0.15, 0.05]) + 0.005 * rng.normal(size=3)
        x = REPORT_START + np.outer(s, end - REPORT_START) + 0.001 * rng.normal(size=(n, 3))
        q = (Rotation.from_rotvec(np.outer(s * yaw, [0.0, 0.0, 1.0])) * down).as_quat(
            scalar_first=True
        )
        q = quat_multiply(quat_exp(0.003 * rng.normal(size=(n, 3))), q)
        q *= np.where(rng.random(n) < 0.3, -1.0, 1.0)[:, None]
        demos.append(Demonstration(t, x, quat=q))
    return DemoSet(demos)


def framed_carry(n_demos: int = 4, seed: int = 0, n: int = 60, duration: float = 3.0) -> DemoSet:
    """The flange carried from its home position (frame 0, unrotated) to an object yawed by
    −20° … 20° (frame 1), turning with it, tool down, and placed 5 cm above it."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n)
    s = np.clip(t / (0.85 * duration), 0.0, 1.0)
    s = 3 * s**2 - 2 * s**3
    down = Rotation.from_matrix(TOOL_DOWN)
    demos = []
    for yaw in np.radians(np.linspace(-20.0, 20.0, n_demos)):
        Rz = Rotation.from_euler("z", yaw)
        goal = REPORT_START + [0.1, 0.15, 0.0] + 0.01 * rng.normal(size=3) * [1.0, 1.0, 0.0]
        end = goal + [0.0, 0.0, 0.05]
        x = REPORT_START + np.outer(s, end - REPORT_START) + 0.001 * rng.normal(size=(n, 3))
        turn = Rotation.from_rotvec(np.outer(s * yaw, [0.0, 0.0, 1.0]))
        q = quat_multiply(
            quat_exp(0.003 * rng.normal(size=(n, 3))), (turn * down).as_quat(scalar_first=True)
        )
        frames = [Frame(np.eye(3), REPORT_START.copy()), Frame(Rz.as_matrix(), goal)]
        demos.append(Demonstration(t, x, quat=q, frames=frames))
    return DemoSet(demos)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("pose_sim")
    demos = turning_carry()
    write_csv(demos, d / "carry.csv")
    far = [Demonstration(one.t, one.x + [3.0, 0.0, 0.0], quat=one.quat) for one in demos]
    write_csv(DemoSet(far), d / "far.csv")
    data = str(d / "carry.csv")
    fits = {
        "gmm": ["fit", "gmm", data, "-k", "4", "--fields", "t,x,quat"],
        "no_time": ["fit", "gmm", data, "-k", "3", "--fields", "x,quat"],
        "plain": ["fit", "gmm", data, "-k", "3", "--fields", "t,x"],
        "qdmp": ["fit", "dmp", data, "--fields", "quat"],
        "far": ["fit", "gmm", str(d / "far.csv"), "-k", "2", "--fields", "t,x,quat"],
        "tp": ["fit", "tpgmm", str(d / "framed.npz"), "-k", "4", "--fields", "t,x,quat"],
        "hsmm": ["fit", "tphsmm", str(d / "framed.npz"), "-k", "3", "--fields", "x,quat"],
    }
    framed_carry().save(d / "framed.npz")
    for name, argv in fits.items():
        assert main([*argv, "-o", str(d / f"{name}.npz")]) == 0, name
    return d


def simulate(models, tmp_path, name, *options):
    out = tmp_path / "out"
    code = main(["simulate", str(models / f"{name}.npz"), "--quick", "--out", str(out), *options])
    folder = out / "simulate"
    metrics = json.loads((folder / "metrics.json").read_text()) if folder.exists() else None
    return code, metrics, folder


def test_full_pose_gmm_follows_its_learned_turn_and_the_controls_that_drop_it_do_not(
    models, tmp_path
):
    code, m, folder = simulate(models, tmp_path, "gmm")
    assert code == 0 and not m["diverged"], m["failure"]
    assert m["reference_turn_deg"] > TURN - SPREAD  # the GMR turns by the demonstrations' mean
    assert m["orientation_error_max_deg"] < BOUND_DEG
    assert m["final_position_error_m"] < 0.005
    assert (folder / "orientation.png").stat().st_size > 0
    assert "full-pose GMM skill" in (folder / "report.md").read_text()
    gmm = load_model(models / "gmm.npz")
    # The same model, with its orientation dropped (the first one held, the law before
    # issue 22 §4) or without rotational stiffness: each misses the turn by far more.
    for control in ({"track_orientation": False}, {"rotational_stiffness": 0.0}):
        run = run_pose_skill(gmm, quick=True, **control)
        assert figure_problems(pose_run_figures(run.data)["orientation"]) == []
        assert not run.metrics["diverged"], control
        assert run.metrics["orientation_error_max_deg"] > 4 * BOUND_DEG, control
        assert not run.claims[0].holds and not run.all_claims_hold


def test_rotational_stiffness_is_compliant_about_the_axis_the_demonstrations_varied_on(models):
    ref, _ = gmm_reference(load_model(models / "gmm.npz"), 0.001)
    start, end = ref.K_R[0], ref.K_R[-1]
    # The goal's yaw varies by ±8°: K_R softens about the base z there, not about x or y.
    assert end[2, 2] < 0.6 * start[2, 2]
    np.testing.assert_allclose([end[0, 0], end[1, 1]], start[0, 0], rtol=0.05)
    _, V = np.linalg.eigh(end)
    assert abs(V[2, 0]) > 0.99  # the softest axis is z


def test_quaternion_dmp_tracks_its_rollout_with_the_flange_held_on_each_arm(models, tmp_path):
    code, m, _ = simulate(models, tmp_path, "qdmp")
    assert code == 0, m["failure"]
    assert m["reference_turn_deg"] > 25.0  # the first demonstration's turn
    assert m["orientation_error_max_deg"] < BOUND_DEG
    assert m["position_error_max_m"] < 0.005  # the position held at the home flange
    assert m["settings"]["position_held_m"] == pytest.approx(REPORT_START, abs=1e-6)
    dmp = load_model(models / "qdmp.npz")
    _, Q, _, _ = dmp.rollout(dt=0.001)
    turn = (
        Rotation.from_quat(Q[-1], scalar_first=True)
        * Rotation.from_quat(Q[0], scalar_first=True).inv()
    )
    assert m["reference_turn_deg"] == pytest.approx(math.degrees(turn.magnitude()), abs=1e-6)
    wam = run_pose_skill(dmp, quick=True, robot="wam")
    assert wam.all_claims_hold, wam.metrics["failure"]
    assert wam.metrics["rotational_stiffness_eigenvalue_range_Nm_per_rad"][1] == pytest.approx(
        WAM_WRIST_STIFFNESS_MAX
    )  # the constant 20 N·m/rad times the wrist's factor


@pytest.mark.parametrize("name", ["gmm", "tp"])
def test_the_wam_runs_the_full_pose_gmm_and_tpgmm_at_its_wrists_stiffness(models, name):
    """The full-pose GMM and TP-GMM on the WAM (README: 0.30° on the turning carry): within the
    bound, with K_R's ceiling the map's 20 N·m/rad times the wrist's factor, 15.6 N·m/rad."""
    wam = run_pose_skill(load_model(models / f"{name}.npz"), quick=True, robot="wam")
    assert wam.all_claims_hold and not wam.metrics["diverged"], wam.metrics["failure"]
    assert wam.metrics["orientation_error_max_deg"] < BOUND_DEG
    assert wam.metrics["final_position_error_m"] < 0.005
    k_max = wam.metrics["rotational_stiffness_eigenvalue_range_Nm_per_rad"][1]
    assert k_max == pytest.approx(WAM_WRIST_STIFFNESS_MAX)


@pytest.fixture(scope="module")
def users_arm(tmp_path_factory):
    """The LWR4+'s MJCF copied under another name: loaded as a user's file (--robot ARM.xml)."""
    from compliant.sim import arm as arm_module

    xml = tmp_path_factory.mktemp("users_arm") / "my_arm.xml"
    source = Path(arm_module.__file__).parent / "assets" / "lwr4.xml"
    xml.write_text(source.read_text(encoding="utf-8"), encoding="utf-8")
    return xml


def test_a_users_mjcf_arm_runs_the_quaternion_dmp(models, tmp_path, users_arm):
    code, m, _ = simulate(models, tmp_path, "qdmp", "--robot", str(users_arm))
    assert code == 0, m["failure"]
    assert m["settings"]["robot"] == str(users_arm)


@pytest.mark.parametrize("name", ["gmm", "tp"])
def test_a_users_mjcf_arm_runs_the_full_pose_gmm_and_tpgmm_as_the_lwr4_does(
    models, tmp_path, users_arm, name
):
    code, m, folder = simulate(models, tmp_path, name, "--robot", str(users_arm))
    assert code == 0 and not m["diverged"], m["failure"]
    assert m["settings"]["robot"] == str(users_arm)
    assert m["orientation_error_max_deg"] < BOUND_DEG
    assert m["final_position_error_m"] < 0.005
    assert "arm my_arm.xml" in (folder / "report.md").read_text()
    # The same model file as the built-in LWR4+: the same run, to rounding.
    model = load_model(models / f"{name}.npz")
    lwr4 = run_pose_skill(model, quick=True).metrics
    for key in ("orientation_error_max_deg", "orientation_error_rms_deg", "reference_turn_deg"):
        assert m[key] == pytest.approx(lwr4[key], rel=1e-9), key
    for key in ("final_position_error_m", "position_error_max_m"):
        assert m[key] == pytest.approx(lwr4[key], rel=1e-9, abs=1e-12), key
    # The control: its first orientation held on the user's arm misses the turn (40.7° and,
    # to the first demonstration's object yawed −20°, 19.8°) by about all of it.
    held = run_pose_skill(model, quick=True, robot=str(users_arm), track_orientation=False)
    assert not held.metrics["diverged"], held.metrics["failure"]
    err = held.metrics["orientation_error_max_deg"]
    assert err > 0.9 * m["reference_turn_deg"] and err > 3 * BOUND_DEG
    assert not held.claims[0].holds


def test_the_light_wrist_of_the_wam_fails_the_run_at_the_lwr4s_rotational_gains(
    models, tmp_path, monkeypatch
):
    # Without the WAM's wrist factor its 1.36 N m wrist saturates: the run fails and exits 1.
    monkeypatch.setattr(pose_skill, "WRISTS", {})
    code, m, folder = simulate(models, tmp_path, "qdmp", "--robot", "wam")
    assert code == 1
    assert m["diverged"] and any("saturated" in r for r in m["failure"])
    assert "THE RUN FAILED" in (folder / "report.md").read_text()


def test_tank_on_pays_both_stiffnesses_and_writes_its_record(models, tmp_path):
    code, m, _ = simulate(models, tmp_path, "gmm", "--tank", "on")
    assert code == 0, m["failure"]
    tank = m["tank"]
    assert tank["stiffness_floor_N_per_m"] == 50.0
    assert tank["rotational_stiffness_floor_Nm_per_rad"] == 3.0
    record = tank["run"]
    assert record["refused_ticks"] > 0 and record["energy_filled_J"] > 0.0
    # What it refused fell back to the floor: K_R went below the map's lowest eigenvalue.
    assert m["rotational_stiffness_eigenvalue_range_Nm_per_rad"][0] == pytest.approx(3.0)
    assert m["energy_excess_J"] <= 1e-9
    _, plain, _ = simulate(models, tmp_path / "off", "gmm")
    assert "tank" not in plain


@pytest.mark.parametrize("yaw_deg", [None, 0.0, 35.0])
def test_full_pose_tpgmm_turns_the_flange_to_the_goal_frame_also_beyond_the_demonstrations(
    models, tmp_path, yaw_deg
):
    goal = REPORT_START + [0.1, 0.15, 0.0]
    options = (
        () if yaw_deg is None else ("--goal-pose", f"{goal[0]},{goal[1]},{math.radians(yaw_deg)}")
    )
    code, m, _ = simulate(models, tmp_path, "tp", *options)
    assert code == 0, m["failure"]
    assert m["settings"]["skill"] == "TPGMM" and len(m["settings"]["frames"]) == 2
    # Without a goal pose the first demonstration's frames (its object yawed by −20°).
    yaw = -20.0 if yaw_deg is None else yaw_deg
    expected = Rotation.from_euler("z", yaw, degrees=True) * Rotation.from_matrix(TOOL_DOWN)
    final = Rotation.from_quat(m["final_orientation_wxyz"], scalar_first=True)
    # The demonstrations place the tool turned with the object (0.2° noise a sample); at 35°,
    # 15° beyond them, the product on the manifold still turns it there within 2°.
    assert math.degrees((final * expected.inv()).magnitude()) < 2.0
    assert m["orientation_error_max_deg"] < BOUND_DEG


@pytest.mark.parametrize(
    "name, options, message",
    [
        ("plain", (), "MODEL: simulate runs .* holds a GMM without orientation"),
        ("no_time", (), "MODEL: a full-pose GMM runs on the arm as t → \\[x, quat\\]"),
        ("far", (), "MODEL: the pose at t = 0.00 s .* not reachable by the KUKA LWR4\\+"),
        ("gmm", ("--start", "0,0,0"), "--start: not an option of a full-pose"),
        ("qdmp", ("--impulse", "1,0,0@0.1"), "--impulse: not an option of a full-pose"),
        ("qdmp", ("--partner", "pace=1.4"), "--partner: not an option of a full-pose"),
        ("qdmp", ("--goal-pose", "0,0,0"), "--goal-pose: not an option of a full-pose"),
        ("qdmp", ("--robot", "ur5"), "--robot: expected one of"),
        ("hsmm", (), "MODEL: .* holds a TPHSMM, whose activation does not follow"),
        ("hsmm", ("--robot", "wam"), "MODEL: .* TPHSMM.* fit tpgmm --fields t,x,quat instead"),
        ("tp", ("--goal-pose", "1,2"), "--goal-pose: expected 3 comma-separated numbers"),
        ("tp", ("--start-pose", "0,0,0"), "MODEL: the pose at t = .* s .* not reachable"),
    ],
)
def test_simulate_names_what_is_wrong_with_a_full_pose_run(
    models, tmp_path, capsys, name, options, message
):
    code, _, folder = simulate(models, tmp_path, name, *options)
    assert code == 2 and not folder.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert re.search(message, err[0]), err[0]


@pytest.mark.parametrize("name, kind", [("hsmm", "TPHSMM"), ("plain", "GMM")])
def test_run_pose_on_arm_refuses_a_tphsmm_and_a_gmm_without_orientation(models, name, kind):
    from compliant.skills import run_pose_on_arm

    with pytest.raises(
        ValueError, match=f"^MODEL: expected a full-pose GMM or TP-GMM .* got a {kind}$"
    ):
        run_pose_on_arm(load_model(models / f"{name}.npz"), quick=True)
