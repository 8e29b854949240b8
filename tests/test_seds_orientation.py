"""A SEDS skill on the arm with its tool orientation learned as a function of position
(issue 22 §3): ``run_seds_on_arm(seds, orientation=gmm)`` with q̄(x) and K_R(x) by GMR of a GMM
on [x, q] ∈ R³ × S³, against the controls that hold the orientation or drop K_R."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant import skills
from compliant.data import Demonstration, DemoSet
from compliant.data.synthetic import POINT_TO_POINT_GOAL, point_to_point_3d
from compliant.manifolds import Euclidean, Product, UnitQuaternion
from compliant.models import GMM
from compliant.policies.seds_orientation import SedsOrientation
from compliant.policies.stiffness import point_to_point_model
from compliant.sim.arm import REPORT_START, TOOL_DOWN
from compliant.sim.pose_skill import ORIENTATION_BOUND

#: The tool's turn about the base z along the path [deg] and the tilt spread about the base x
#: at the start [deg], narrowing linearly to 0 at the target.
TURN, TILT = 40.0, 8.0


def turning_tool(demos: DemoSet, seed: int = 0) -> DemoSet:
    """The Fig. 5 demonstrations with the tool (down) turning by TURN about z with the
    progress s = 1 − |x − g| / |x(0) − g|, tilted about x by noise of σ = TILT (1 − s) degrees
    (not predictable from x: a spread), the quaternion signs flipped at random."""
    rng = np.random.default_rng(seed)
    down = Rotation.from_matrix(TOOL_DOWN)
    out = []
    for d in demos:
        dist = np.linalg.norm(d.x - POINT_TO_POINT_GOAL, axis=1)
        s = 1.0 - dist / dist[0]
        tilt = math.radians(TILT) * (1.0 - s) * rng.normal(size=len(s))
        rv = np.outer(math.radians(TURN) * s, [0.0, 0.0, 1.0]) + np.outer(tilt, [1.0, 0, 0])
        q = (Rotation.from_rotvec(rv) * down).as_quat(scalar_first=True)
        q *= np.where(rng.random(len(q)) < 0.3, -1.0, 1.0)[:, None]
        out.append(Demonstration(d.t, d.x, quat=q))
    return DemoSet(out)


@pytest.fixture(scope="module")
def skill():
    demos = turning_tool(point_to_point_3d(random_state=0))
    X = np.vstack([np.hstack([d.x, d.quat]) for d in demos])
    gmm = GMM(4, random_state=0, manifold=Product(Euclidean(3), UnitQuaternion())).fit(X)
    return point_to_point_model(quick=True), gmm


def run(skill, **control):
    seds, gmm = skill
    tool = SedsOrientation(gmm, **control) if control else gmm
    return skills.run_seds_on_arm(seds, start=REPORT_START, quick=True, orientation=tool)


def test_the_flange_follows_the_learned_turn_and_the_controls_that_drop_it_do_not(skill):
    learned = run(skill)
    m = learned.metrics
    assert not m["diverged"], m["failure"]
    assert m["orientation"]["reference_turn_deg"] > TURN - 2.0  # q̄(x) turns as they did
    assert m["orientation"]["orientation_error_max_deg"] < math.degrees(ORIENTATION_BOUND)
    assert m["final_error_m"] < 0.005 and learned.all_claims_hold
    # Orientation held at the start's (the law before), or no rotational stiffness: each
    # misses the turn by far more than the bound, and its claim fails.
    for control in ({"hold": True}, {"rotational_stiffness": 0.0}):
        r = run(skill, **control)
        assert not r.metrics["diverged"], control
        err = r.metrics["orientation"]["orientation_error_max_deg"]
        assert err > 4 * math.degrees(ORIENTATION_BOUND), control
        assert not r.claims[-1].holds and not r.all_claims_hold


def test_on_the_wam_the_flange_follows_the_learned_turn_at_its_wrists_stiffness(skill, monkeypatch):
    """The WAM's K_R is the map's scaled to the stiffness its weakest wrist joint renders up
    to the claim's bound (J7: 1.36 N m at 5°, 15.6 N m/rad): it follows the 39.7° turn within
    2.25° (measured). The former factor 0.1 (K_R 0.6–2 N m/rad) let the light wrist lag by
    13.5°: the translational force at the flange, 0.06 m off the wrist's axes, turns the tool
    against a spring that soft. Kept here as the control that fails the claim."""
    from compliant.sim import pose_tracking
    from compliant.sim.pose_tracking import WAM_WRIST_STIFFNESS_MAX, WAM_WRIST_TORQUE_LIMITS

    seds, gmm = skill
    torque_at_bound = WAM_WRIST_STIFFNESS_MAX * ORIENTATION_BOUND  # [N m]
    assert torque_at_bound == pytest.approx(min(WAM_WRIST_TORQUE_LIMITS))
    wam = skills.run_seds_on_arm(seds, start=REPORT_START, quick=True, orientation=gmm, robot="wam")
    m = wam.metrics
    assert not m["diverged"], m["failure"]
    lo, hi = m["orientation"]["rotational_stiffness_eigenvalue_range_N_m_per_rad"]
    assert hi == pytest.approx(WAM_WRIST_STIFFNESS_MAX) and lo > 0.2 * hi
    assert m["orientation"]["orientation_error_max_deg"] < math.degrees(ORIENTATION_BOUND)
    assert wam.all_claims_hold
    monkeypatch.setitem(pose_tracking.WRISTS, "wam", (0.1, pose_tracking.WAM_WRIST_INERTIA))
    soft = skills.run_seds_on_arm(
        seds, start=REPORT_START, quick=True, orientation=gmm, robot="wam"
    )
    assert not soft.metrics["diverged"]
    assert soft.metrics["orientation"]["orientation_error_max_deg"] > 2 * math.degrees(
        ORIENTATION_BOUND
    )
    assert not soft.claims[-1].holds


def test_rotational_stiffness_is_stiffer_where_the_demonstrations_agree(skill):
    tool = SedsOrientation(skill[1])
    _, K_R = tool.learned(np.array([REPORT_START, POINT_TO_POINT_GOAL]))
    start, target = K_R
    # The tilt about x spreads by 8° at the start and not at the target: K_R softens about x
    # there, while z (the turn, agreed on) and y stay stiff.
    assert start[0, 0] < 0.5 * target[0, 0]
    assert start[2, 2] > 0.9 * target[2, 2]
    assert np.linalg.eigvalsh(target).min() > 0.9 * tool.rmap.s_max


def test_without_an_orientation_the_run_has_no_orientation_metrics(skill):
    r = skills.run_seds_on_arm(skill[0], start=REPORT_START, quick=True)
    assert "orientation" not in r.metrics and len(r.claims) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"orientation": "gmm.npz"}, "orientation: expected a fitted GMM"),
        ({"orientation": GMM(2)}, "orientation: expected a fitted GMM"),
    ],
)
def test_run_seds_on_arm_names_a_bad_orientation(skill, kwargs, match):
    kwargs = {"orientation": skill[1], **kwargs}
    with pytest.raises(ValueError, match=match):
        skills.run_seds_on_arm(skill[0], start=REPORT_START, quick=True, **kwargs)


def test_with_the_tank_the_learned_orientation_is_paid_for_and_still_followed(skill):
    seds, gmm = skill
    r = skills.run_seds_on_arm(seds, start=REPORT_START, quick=True, orientation=gmm, tank=True)
    assert not r.metrics["diverged"], r.metrics["failure"]
    tank = r.metrics["tank"]
    assert tank["rotational_stiffness_floor_Nm_per_rad"] == SedsOrientation(gmm).rmap.s_min
    assert tank["energy_min_J"] <= tank["free"]["energy_final_J"] <= tank["energy_max_J"]
    assert r.metrics["orientation"]["orientation_error_max_deg"] < math.degrees(ORIENTATION_BOUND)
    assert r.all_claims_hold


@pytest.mark.parametrize("dt", [0.0, -0.001, float("nan"), "0.001"])
def test_the_reference_names_a_time_step_that_is_not_positive(dt):
    """dt = 0 gave NaN with a warning and a negative dt ω_d of the wrong sign."""
    t = np.linspace(0.0, 1.0, 40)
    X = np.c_[
        np.outer(t, [0.1, 0.0, 0.0]),
        Rotation.from_rotvec(np.outer(t, [0, 0, 1])).as_quat(scalar_first=True),
    ]
    tool = SedsOrientation(
        GMM(2, random_state=0, manifold=Product(Euclidean(3), UnitQuaternion())).fit(X)
    )
    with pytest.raises(ValueError, match=r"^dt: expected"):
        tool.reference(X[:5, :3], dt)


def test_an_orientation_gmm_without_x_and_quat_is_refused():
    X = np.random.default_rng(0).normal(size=(50, 3))
    with pytest.raises(ValueError, match="orientation: a SEDS skill's orientation"):
        SedsOrientation(GMM(2, random_state=0).fit(X))


def test_simulate_runs_a_seds_skill_with_its_learned_orientation(skill, tmp_path):
    from compliant.cli import main
    from compliant.data import write_csv

    write_csv(turning_tool(point_to_point_3d(random_state=0)), tmp_path / "turn.csv")
    gmm_file, seds_file = tmp_path / "gmm.npz", tmp_path / "seds.npz"
    fit = ["fit", "gmm", str(tmp_path / "turn.csv"), "-k", "4", "--fields", "x,quat"]
    assert main([*fit, "-o", str(gmm_file)]) == 0
    skill[0].save(seds_file, info={"starts": [REPORT_START.tolist()]})
    out = tmp_path / "out"
    argv = ["simulate", str(seds_file), "--quick", "--orientation", str(gmm_file)]
    assert main([*argv, "--out", str(out)]) == 0
    folder = out / "simulate"
    m = json.loads((folder / "metrics.json").read_text())
    assert m["orientation"]["orientation_error_max_deg"] < math.degrees(ORIENTATION_BOUND)
    assert (folder / "orientation.png").stat().st_size > 0
    assert (folder / "path.png").stat().st_size > 0
    assert "learned as a function of position" in (folder / "report.md").read_text()
