"""The level-tray experiment (issue 22, §5) at --quick scale: its claims, and that each fails
for a controller or model that should fail it; the task-space world's physics."""

import numpy as np
import pytest

from compliant.experiments.tray import (
    _simulate_task,
    anisotropy_claim,
    constant_rotation_plan,
    constant_rotational_stiffness_plan,
    demonstration_bounds,
    level_claim,
    mean_scores,
    no_rotation_plan,
    placement_claim,
    rotation_tradeoff_claim,
    run_tray,
    shuffled_rotational_stiffness_plan,
)
from compliant.gains.pose_intervention import pose_error
from compliant.manifolds import quat_exp, quat_multiply
from compliant.plots import figure_problems
from compliant.plots import tray as tray_plots
from compliant.sim.tray_world import (
    TrayLog,
    TrayPose,
    TrayScene,
    hand_target,
    score_tray,
    simulate,
    step_pose_error,
    tilt,
    tray_quaternion,
)


@pytest.fixture(scope="module")
def result():
    return run_tray(quick=True, random_state=0)


def _on_every_reproduction(result, make_plan) -> list[dict]:
    """A plan made from MI's by ``make_plan``, run on every reproduction and scored like MI."""
    scene = result.data["scene"]
    return [
        _simulate_task((scene, r["start"], r["goal"], make_plan(r["plan"]), r["partner"]))
        for r in result.data["runs"]
    ]


# ------------------------------------------------------------------------------ the world
def test_step_pose_error_equals_pose_error():
    rng = np.random.default_rng(0)
    for _ in range(20):
        zeta, ref = rng.standard_normal((2, 19))
        zeta[3:7] /= np.linalg.norm(zeta[3:7])
        ref[3:7] /= np.linalg.norm(ref[3:7])
        np.testing.assert_allclose(step_pose_error(zeta, ref), pose_error(zeta, ref), atol=1e-12)
        zeta[3:7] *= -1.0  # q and −q are one orientation
        np.testing.assert_allclose(step_pose_error(zeta, ref), pose_error(zeta, ref), atol=1e-12)


def test_the_hand_holding_the_tray_level_has_zero_tilt_and_a_rolled_one_its_roll():
    scene = TrayScene()
    _, q = hand_target(scene, TrayPose(np.zeros(3), 0.7))
    assert tilt(tray_quaternion(scene, q)) == pytest.approx(0.0, abs=1e-12)
    rolled = quat_multiply(quat_exp(np.array([0.0, 0.2, 0.0])), q)  # 0.2 rad about base y
    assert tilt(tray_quaternion(scene, rolled)) == pytest.approx(0.2, abs=1e-12)


def test_a_free_tray_keeps_its_angular_momentum():
    """No controller, no partner: Euler's equations with J = 1 kg·m² I + J_tray conserve
    J ω (base frame) to the integrator's first order."""
    scene = TrayScene(
        duration=0.4,
        partner_stiffness=0.0,
        partner_damping=0.0,
        partner_rot_stiffness=0.0,
        partner_rot_damping=0.0,
    )
    start = TrayPose(np.zeros(3), 0.0)
    spin = np.array([0.0, 0.0, 0.0, 0.5, 0.3, -0.8])

    def control(i, zeta):
        # One kick at the first step, then nothing; the demonstrated wrench is cancelled.
        return (spin / scene.dt if i == 0 else 0.0) - np.r_[zeta[13:16], zeta[16:19]]

    log = simulate(scene, start, start, control)
    assert not log.diverged
    from compliant.manifolds import quat_to_matrix

    def momentum(k):
        R = quat_to_matrix(log.q[k])
        return R @ scene.inertia @ R.T @ log.omega[k]

    first, last = momentum(1), momentum(len(log.t) - 1)
    assert np.linalg.norm(first) > 0.5
    np.testing.assert_allclose(last, first, rtol=0.02)


def test_a_failed_run_scores_inf_and_fails_every_claim():
    scene = TrayScene()
    log = TrayLog.zeros(scene.times)
    log.failure.append("the tray tilted by 50°")
    score = score_tray(log, scene, TrayPose(np.zeros(3), 0.0))
    assert score["diverged"] and score["carry_peak_tilt_rad"] == np.inf
    assert not placement_claim([score], 1.0).holds
    assert not level_claim([score], 1.0).holds
    sweep = [
        {
            **score,
            "stiffness": 1.0,
            "diverged": False,
            "carry_peak_tilt_rad": 0.1,
            "partner_carry_peak_torque_Nm": 1.0,
        }
    ] * 2
    assert not rotation_tradeoff_claim(mean_scores([score]), sweep).holds


def test_controls_refuse_a_bad_stiffness(result):
    plan = result.data["runs"][0]["plan"]
    with pytest.raises(ValueError, match="stiffness: expected a finite value > 0"):
        constant_rotation_plan(plan, -1.0, 0.004)
    with pytest.raises(ValueError, match="stiffness"):
        constant_rotational_stiffness_plan(plan, np.nan)


# ------------------------------------------------------------------------- the findings
def test_every_claim_and_check_holds_for_mi(result):
    for claim in [*result.claims, *result.checks]:
        assert claim.holds, (claim.text, claim.measured)


def test_the_bounds_come_from_the_demonstrations(result):
    b = demonstration_bounds(result.data["demos"], result.data["scene"])
    assert b["placement_rad"] == max(b["demo_placement_errors_rad"])
    assert b["tilt_rad"] == np.median(b["demo_peak_tilts_rad"])
    # The recorded noise is 0.5° per axis: the bounds are of that order, not loose.
    assert np.deg2rad(0.5) < b["placement_rad"] < np.deg2rad(3.0)
    assert np.deg2rad(0.5) < b["tilt_rad"] < np.deg2rad(3.0)
    assert result.metrics["bounds"]["tilt_rad"] == b["tilt_rad"]


def test_the_extrapolation_is_beyond_the_demonstrated_yaws(result):
    goal_yaws = result.metrics["demo_yaws_rad"]["goal"]
    assert result.data["runs"][-1]["goal"].yaw > max(goal_yaws) + 0.3


def test_mi_is_stiff_about_roll_and_pitch_and_compliant_about_yaw_mid_carry(result):
    g = result.metrics["gains"]
    assert (
        min(g["roll_stiffness_per_s2"], g["pitch_stiffness_per_s2"])
        > 2.0 * g["yaw_stiffness_per_s2"]
    )


def test_a_model_of_the_start_frame_alone_fails_the_placement_claim(result):
    scores = [r["scores"]["start_only"] for r in result.data["runs"]]
    claim = placement_claim(scores, result.metrics["bounds"]["placement_rad"], who="start frame")
    assert not claim.holds, claim.measured


def test_the_softest_constant_impedance_fails_the_placement_claim(result):
    scores = [r["scores"]["k0"] for r in result.data["runs"]]
    claim = placement_claim(scores, result.metrics["bounds"]["placement_rad"], who="soft")
    assert not claim.holds, claim.measured


def test_no_rotational_feedback_fails_the_level_claim(result):
    scores = _on_every_reproduction(result, no_rotation_plan)
    claim = level_claim(scores, result.metrics["bounds"]["tilt_rad"], who="no K_R")
    assert not claim.holds, claim.measured


def test_a_constant_impedance_in_mis_place_fails_the_tradeoff_claim(result):
    """A sweep point re-run as the candidate (the sweep's own middle stiffness) fails; one
    between two sweep points can lie nearer the utopia point than both (the front is convex:
    at quick scale, seed 0, k = 255 1/s² is at 0.67 like its neighbour), so it is judged the
    other way: added to the sweep, MI still holds the claim against it."""
    sweep = result.metrics["sweep"]
    dt = result.data["scene"].dt
    mid = len(sweep) // 2
    k = sweep[mid]["stiffness"]
    scores = _on_every_reproduction(result, lambda p: constant_rotation_plan(p, k, dt))
    claim = rotation_tradeoff_claim(mean_scores(scores), sweep, who=f"k = {k:.0f}")
    assert not claim.holds, claim.measured
    between = float(np.sqrt(sweep[mid - 1]["stiffness"] * k))
    scores = _on_every_reproduction(result, lambda p: constant_rotation_plan(p, between, dt))
    denser = sorted(
        [*sweep, {**mean_scores(scores), "stiffness": between}], key=lambda p: p["stiffness"]
    )
    claim = rotation_tradeoff_claim(result.metrics["mi"], denser)
    assert claim.holds, claim.measured


def test_mis_rotational_stiffness_shuffled_in_time_fails_the_tradeoff_and_schedule_claims(
    result,
):
    scores = mean_scores(
        _on_every_reproduction(result, lambda p: shuffled_rotational_stiffness_plan(p, 0))
    )
    claim = rotation_tradeoff_claim(scores, result.metrics["sweep"], who="shuffled")
    assert not claim.holds, claim.measured
    claim = anisotropy_claim(scores, result.metrics["own_law_sweep"], who="shuffled")
    assert not claim.holds, claim.measured


def test_the_sweep_trades_tilt_for_the_partners_torque(result):
    """The premise of (c): a stiffer constant K_R tilts less and makes the partner push
    harder; the sweep spans MI's rotational stiffness, log-spaced, critically damped."""
    sweep = result.metrics["sweep"]
    tilt_ = [p["carry_peak_tilt_rad"] for p in sweep]
    torque = [p["partner_carry_peak_torque_Nm"] for p in sweep]
    assert np.all(np.diff(tilt_) < 0) and np.all(np.diff(torque) > 0)
    k = np.array([p["stiffness"] for p in sweep])
    np.testing.assert_allclose(np.diff(np.log(k)), np.log(k[1] / k[0]), rtol=1e-9)
    np.testing.assert_allclose([p["damping"] for p in sweep], 2 * np.sqrt(k))
    eig = np.concatenate(
        [
            np.linalg.eigvalsh(
                0.5 * (r["plan"].KP[:, 3:, 3:] + np.swapaxes(r["plan"].KP[:, 3:, 3:], 1, 2))
            ).ravel()
            for r in result.data["runs"]
        ]
    )
    assert k[0] == pytest.approx(eig.min()) and k[-1] == pytest.approx(eig.max())


def test_the_figures_can_be_read_on_their_own(result):
    import matplotlib.pyplot as plt

    figs = tray_plots.figures(result)
    assert set(figs) == {"orientation", "tradeoff"}
    for fig in figs.values():
        assert figure_problems(fig) == []
        plt.close(fig)


def test_the_extrapolated_reference_turns_as_smoothly_as_the_demonstrations():
    """Beyond the demonstrated yaws (seed 1, quick) the product of the joint components then
    GMR handed over between two components within ~50 ms: q̄ turned 16° in yaw and x̄ moved
    7.5 cm, dq̄/dt reached 17.1 rad/s against GMR's own ω̄ of 0.6 rad/s, and MI tilted the tray
    1.81° (the level claim's bound 1.55°). GMR in each frame then the product keeps each
    frame's time partition: dq̄/dt stays within twice the demonstrations' peak |ω| (the
    extrapolation turns 1.35 rad where they turn at most 0.9; measured 2.18 against 1.20 rad/s)
    and departs from ω̄ by at most the demonstrations' peak times that ratio of turns (1.61
    against 1.81 rad/s), and dx̄/dt from x̄̇ by 0.50 m/s (were 16.5, 4.4). The departure is
    GMR's ω̄ missing the product's hand-over in yaw from the start frame's orientation to the
    goal frame's; with the translation and rotation independent in the product (as in MI's
    gains) that hand-over is sharper than with their sample couplings kept (dq̄/dt 1.55, ω̄
    0.90 rad/s off), while the roll and pitch parts of the departure fell from 0.11 to 0.04
    rad/s (README, "A tray carried level")."""
    from compliant.experiments.tray import (
        GOAL_YAWS,
        START_YAW,
        TraySettings,
        demonstrations,
        extrapolation_poses,
        fit_model,
        reference,
    )
    from compliant.manifolds import angular_velocity

    cfg, scene = TraySettings.quick(), TrayScene()
    demos, _, _ = demonstrations(cfg, scene, np.random.default_rng(1))
    model = fit_model(demos, cfg.n_components, cfg.gmm_reg, 1)
    zeta_bar, _ = reference(model, scene, *extrapolation_poses())
    rate = angular_velocity(scene.times, zeta_bar[:, 3:7])
    peak = max(np.linalg.norm(d.omega, axis=1).max() for d in demos)
    assert np.linalg.norm(rate, axis=1).max() < 2.0 * peak
    start, goal = extrapolation_poses()
    turns = (goal.yaw - start.yaw) / (GOAL_YAWS[1] + START_YAW)  # 1.35 against 0.9 rad
    departure = zeta_bar[:, 10:13] - rate
    assert np.linalg.norm(departure, axis=1).max() < turns * peak
    # the part that tilts the tray, about the horizontal axes, within a tenth of the
    # demonstrations' peak (measured 0.060 rad/s; 0.113 with the sample couplings kept)
    assert np.linalg.norm(departure[:, :2], axis=1).max() < 0.1 * peak
    velocity = np.gradient(zeta_bar[:, :3], scene.dt, axis=0, edge_order=2)
    assert np.linalg.norm(zeta_bar[:, 7:10] - velocity, axis=1).max() < 1.0


def test_beyond_the_demonstrations_the_reference_stays_as_level_as_its_frames_say():
    """Seed 2, full scale, its fourth reproduction: start yaw 0.38 and goal yaw −0.29 rad,
    both beyond that seed's demonstrations (start −0.36…0.25, goal −0.18…0.24), so the frames'
    predictions disagree by up to 0.85 rad in yaw mid-carry. With the product resolving that
    through each frame's sample position–orientation cross-covariances, q̄ moved with the
    frames' positions (0.94° for the goal 10 cm off), tilted 0.88° where each frame's
    prediction tilts at most 0.29°, and MI tilted the tray 1.50° against the level claim's
    1.41°. The translation and the rotation independent in the product, as in MI's gains
    (measured: q̄ 0.46°, MI 0.77°)."""
    from compliant.experiments.tray import (
        TraySettings,
        demonstrations,
        fit_model,
        mi_law,
        plan_controller,
        reference,
        reproductions,
    )

    cfg, scene = TraySettings(), TrayScene()
    rng = np.random.default_rng(2)
    demos, _, _ = demonstrations(cfg, scene, rng)
    model = fit_model(demos, cfg.n_components, cfg.gmm_reg, 2)
    poses, partners = reproductions(cfg, rng)
    (start, goal), partner = poses[3], partners[3]
    assert start.yaw > 0.3 and goal.yaw < -0.25  # the pose the claim failed on
    zeta_bar, cov = reference(model, scene, start, goal)
    moved = TrayPose(goal.position + np.array([0.1, 0.0, 0.0]), goal.yaw)
    zeta_moved, _ = reference(model, scene, start, moved)
    from compliant.manifolds import quat_conjugate, quat_log

    turn = quat_log(quat_multiply(zeta_moved[:, 3:7], quat_conjugate(zeta_bar[:, 3:7])))
    assert np.linalg.norm(turn, axis=1).max() < 1e-9
    plan = mi_law(cfg, demos).plan(zeta_bar, cov, scene.dt)
    score = score_tray(simulate(scene, start, goal, plan_controller(plan), partner), scene, goal)
    bound = demonstration_bounds(demos, scene)["tilt_rad"]
    assert score["carry_peak_tilt_rad"] <= bound, np.rad2deg([score["carry_peak_tilt_rad"], bound])
