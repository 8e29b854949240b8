"""``compliant simulate SEDS.npz --orientation GMM.npz`` (issue 22 §3–4) through the command
line: on a user's MJCF arm (the LWR4+'s file under another name) as on the built-in LWR4+,
with the held orientation failing; pushed (``--impulse``), the pushed run's orientation error
scored and claimed, a push that turns the tool past the bound failing it; and the full-pose
files that are not a GMM on [x, q], refused naming --orientation."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant import skills
from compliant.cli import main
from compliant.data import Demonstration, DemoSet, Frame, write_csv
from compliant.policies.seds_orientation import SedsOrientation
from compliant.sim.arm import REPORT_START, TOOL_DOWN
from compliant.sim.pose_skill import ORIENTATION_BOUND
from compliant.skills import Impulse, load_model

BOUND_DEG = math.degrees(ORIENTATION_BOUND)
#: The tool's turn about the base z along the reach [deg]; the tilt spread about the base x at
#: the start [deg], narrowing to 0 at the target; the reach's decay rate [1/s].
TURN, TILT, RATE = 40.0, 8.0, 3.0
#: The reach's target: 19 cm from the LWR4+'s home flange.
GOAL = REPORT_START + np.array([0.1, 0.15, 0.05])
#: The pushed runs' push: at t = 0.5 s, mid-turn.
PUSH_TIME = 0.5


def turning_reach(seed: int = 0, n: int = 100, duration: float = 2.0) -> DemoSet:
    """Four reaches to GOAL from around the LWR4+'s home flange, x(t) = g + (x₀ − g) e^(−3t)
    (a linear DS: SEDS settles within 1 mm in ~1.9 s), the tool (down) turning by TURN with
    the progress s = 1 − e^(−3t), tilted about x by noise of σ = TILT (1 − s) degrees, the
    quaternion signs flipped at random, as recorded streams are."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, n)
    s = 1.0 - np.exp(-RATE * t)
    down = Rotation.from_matrix(TOOL_DOWN)
    demos = []
    for angle in np.radians([-10.0, -3.0, 3.0, 10.0]):
        offset = Rotation.from_euler("z", angle).apply(REPORT_START - GOAL)
        offset += 0.01 * rng.normal(size=3)
        x = GOAL + np.outer(1.0 - s, offset) + 0.0005 * rng.normal(size=(n, 3))
        tilt = math.radians(TILT) * (1.0 - s) * rng.normal(size=n)
        rv = np.outer(math.radians(TURN) * s, [0.0, 0.0, 1.0]) + np.outer(tilt, [1.0, 0.0, 0.0])
        q = (Rotation.from_rotvec(rv) * down).as_quat(scalar_first=True)
        q *= np.where(rng.random(n) < 0.3, -1.0, 1.0)[:, None]
        demos.append(Demonstration(t, x, quat=q))
    return DemoSet(demos)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from compliant.sim import arm as arm_module

    d = tmp_path_factory.mktemp("seds_orientation_sim")
    write_csv(turning_reach(), d / "reach.csv")
    data = str(d / "reach.csv")
    assert main(["fit", "seds", data, "-k", "2", "--seed", "0", "-o", str(d / "seds.npz")]) == 0
    argv = ["fit", "gmm", data, "-k", "3", "--fields", "x,quat", "--seed", "0"]
    assert main([*argv, "-o", str(d / "gmm.npz")]) == 0
    # The LWR4+'s MJCF copied under another name: loaded as a user's file (--robot ARM.xml).
    source = Path(arm_module.__file__).parent / "assets" / "lwr4.xml"
    (d / "my_arm.xml").write_text(source.read_text(encoding="utf-8"), encoding="utf-8")
    return d


def simulate(files, tmp_path, *options):
    out = tmp_path / "out"
    argv = ["simulate", str(files / "seds.npz"), "--orientation", str(files / "gmm.npz")]
    code = main([*argv, "--quick", "--out", str(out), *options])
    folder = out / "simulate"
    return code, json.loads((folder / "metrics.json").read_text()), folder


def run(files, robot="lwr4", impulse=None, **control):
    seds, gmm = load_model(files / "seds.npz"), load_model(files / "gmm.npz")
    tool = SedsOrientation(gmm, **control)
    return skills.run_seds_on_arm(seds, quick=True, robot=robot, impulse=impulse, orientation=tool)


def test_a_users_mjcf_arm_runs_seds_with_its_learned_orientation_as_the_lwr4_does(files, tmp_path):
    xml = files / "my_arm.xml"
    code, m, folder = simulate(files, tmp_path, "--robot", str(xml))
    assert code == 0 and not m["diverged"], m["failure"]
    assert m["settings"]["robot"] == str(xml)
    o = m["orientation"]
    assert o["reference_turn_deg"] > TURN - 2.0  # q̄(x) turns as the demonstrations did
    assert o["orientation_error_max_deg"] < BOUND_DEG
    assert m["final_error_m"] < 0.005
    assert "arm my_arm.xml" in (folder / "report.md").read_text()
    # The same model file as the built-in LWR4+: the same run, to rounding.
    lwr4 = run(files).metrics
    for key in ("final_error_m", "tracking_error_rms_m", "tracking_error_max_m"):
        assert m[key] == pytest.approx(lwr4[key], rel=1e-9, abs=1e-12), key
    for key in ("orientation_error_max_deg", "orientation_error_rms_deg", "reference_turn_deg"):
        assert o[key] == pytest.approx(lwr4["orientation"][key], rel=1e-9), key
    # The control: the start's orientation held (ω_d = 0) on the user's arm misses the turn.
    held = run(files, robot=str(xml), hold=True)
    assert not held.metrics["diverged"], held.metrics["failure"]
    assert held.metrics["orientation"]["orientation_error_max_deg"] > 4 * BOUND_DEG
    assert held.claims[0].holds and not held.claims[1].holds


def test_a_pushed_run_reports_its_orientation_error_and_a_push_that_turns_the_tool_fails(
    files, tmp_path, capsys
):
    code, m, folder = simulate(files, tmp_path, "--impulse", f"20,0,0@{PUSH_TIME}")
    assert code == 0 and not m["diverged"], m["failure"]
    free, pushed = m["orientation"], m["impulse"]["orientation"]
    assert pushed["orientation_error_max_deg"] < BOUND_DEG
    # The peak is the push's: after it starts and within 0.1 s; the push turned the tool away
    # from the free run, and the run recovered to well below the peak by its end.
    assert PUSH_TIME <= pushed["orientation_error_peak_time_s"] < PUSH_TIME + 0.1
    assert PUSH_TIME <= pushed["orientation_peak_deviation_time_s"] < PUSH_TIME + 0.1
    assert 0.0 < pushed["orientation_peak_deviation_deg"] < pushed["orientation_error_max_deg"]
    assert pushed["orientation_error_final_deg"] < 0.25 * pushed["orientation_error_peak_deg"]
    assert pushed["orientation_error_max_deg"] >= free["orientation_error_max_deg"] - 1e-9
    printed = capsys.readouterr().out
    assert "[holds] after the push the flange still follows the learned orientation" in printed
    assert "Pushed, the flange's orientation error peaked" in (folder / "report.md").read_text()
    # A 500 N push for 5 ms (2.5 N s) turns the tool 5.8° (measured): only that claim fails.
    hard = run(files, impulse=Impulse(np.array([500.0, 0.0, 0.0]), PUSH_TIME))
    assert not hard.metrics["diverged"], hard.metrics["failure"]
    assert hard.metrics["impulse"]["orientation"]["orientation_error_max_deg"] > BOUND_DEG
    assert [c.holds for c in hard.claims] == [True, True, True, False]


@pytest.fixture(scope="module")
def pose_files(files):
    """Full-pose models of the same reaches that are not a GMM on [x, q]: a TP-HSMM and a
    TP-GMM (frames at the start and at the goal), a GMM on t → [x, q], one with ω beside q, a
    QuaternionDMP."""
    framed = DemoSet(
        [
            Demonstration(
                d.t, d.x, quat=d.quat, frames=[Frame(np.eye(3), d.x[0]), Frame(np.eye(3), GOAL)]
            )
            for d in turning_reach()
        ]
    )
    framed.save(files / "framed.npz")
    data, framed = str(files / "reach.csv"), str(files / "framed.npz")
    fits = {
        "tphsmm": ["fit", "tphsmm", framed, "-k", "2", "--fields", "x,quat"],
        "tpgmm": ["fit", "tpgmm", framed, "-k", "2", "--fields", "t,x,quat"],
        "pose_gmm": ["fit", "gmm", data, "-k", "2", "--fields", "t,x,quat"],
        "omega_gmm": ["fit", "gmm", data, "-k", "2", "--fields", "x,quat,omega"],
        "qdmp": ["fit", "dmp", data, "--fields", "quat"],
    }
    for name, argv in fits.items():
        assert main([*argv, "-o", str(files / f"{name}.npz")]) == 0, name
    return files


@pytest.mark.parametrize(
    "name, message",
    [
        ("tphsmm", "expected a fitted GMM on \\[x, quat\\] .* got TPHSMM"),
        ("tpgmm", "expected a fitted GMM on \\[x, quat\\] .* got TPGMM"),
        ("qdmp", "expected a fitted GMM on \\[x, quat\\] .* got QuaternionDMP"),
        ("pose_gmm", "a SEDS skill.s orientation is a GMM on x → quat .* layout is \\['t', 'x_0'"),
        ("omega_gmm", "a SEDS skill.s orientation is a GMM on x → quat .* layout is .*'omega_0'"),
    ],
)
def test_simulate_refuses_an_orientation_that_is_not_a_gmm_on_x_and_quat(
    pose_files, tmp_path, capsys, name, message
):
    out = tmp_path / "out"
    argv = ["simulate", str(pose_files / "seds.npz"), "--orientation"]
    code = main([*argv, str(pose_files / f"{name}.npz"), "--quick", "--out", str(out)])
    assert code == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert re.search(f"--orientation: {message}", err[0]), err[0]
