"""The collaborative transport on the arm (report §1.3): scene, grasps, partner, behaviour."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from compliant.control import OperationalSpace
from compliant.experiments.transport import extrapolation_poses
from compliant.models import TPGMM
from compliant.policies.transport import FIELDS
from compliant.sim import MujocoArm
from compliant.sim.arm_reproductions import run_transport_on_arm
from compliant.sim.arm_transport import (
    ARM_BASE,
    GRIP_ORIENTATION,
    ArmTransportWorld,
    partner_plan,
    simulate_on_arm,
)
from compliant.sim.transport import (
    GOAL_BOX,
    GRAVITY,
    MAX_YAW,
    START_BOX,
    Pose,
    TransportScene,
    Variation,
    hand_plan,
    handle_points,
    object_plan,
    pregrasp,
    random_pose,
    random_variation,
    record_demonstrations,
    simulate,
)


@pytest.fixture(scope="module")
def world() -> ArmTransportWorld:
    return ArmTransportWorld()


def hold(x0, k=400.0, d=40.0):
    """Robot controller of Eq. 3 that holds the hand at ``x0``: ẍ = k (x0 − x) − d ẋ."""
    x0 = np.asarray(x0, dtype=float)

    def control(i, x, dx, f):
        return k * (x0 - x) - d * dx - f

    return control


def test_scene_holds_the_arm_the_object_the_partner_and_the_table(world):
    m, d = world.model, world.data
    assert (m.nu, m.nv, m.nq) == (7, 7 + 6 + 3, 7 + 7 + 3)
    body = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("base", "object")}
    np.testing.assert_allclose(m.body_pos[body["base"]], ARM_BASE)
    assert m.body_mass[body["object"]] == pytest.approx(4.0)
    assert m.body_mass[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "partner")] == 2.0
    for name, side in (("robot_handle", -1.0), ("partner_handle", 1.0)):
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
        np.testing.assert_allclose(m.site_pos[site], [0.3 * side, 0.0, 0.0])
    assert world.frames == ("shoulder", "elbow", "wrist", "flange", "grip")
    # The object put on the table at z = 0 stays there (the arm floats, gravity compensated).
    start = Pose(np.array([0.62, -0.25, 0.0]), 0.3)
    q = world.hand_configuration(pregrasp(TransportScene(), start, -1.0))
    world.reset(q, start, np.array([1.2, -0.3, 0.3]))
    for _ in range(500):
        world.step(world.bias(world.q, world.qd), np.zeros(3))
    p, yaw = world.object_pose()
    np.testing.assert_allclose(p, start.position, atol=1e-3)
    assert yaw == pytest.approx(0.3, abs=1e-4)
    assert np.abs(d.qvel[7:13]).max() < 1e-3


def test_arm_block_of_the_scene_is_the_lwr4_moved_to_its_base(world, rng):
    """Mass matrix, bias, Jacobians equal the stand-alone LWR4+'s; positions are shifted."""
    arm = MujocoArm.lwr4()
    for _ in range(3):
        q = arm.home + rng.normal(scale=0.3, size=7)
        qd = rng.normal(scale=0.5, size=7)
        np.testing.assert_allclose(world.mass_matrix(q), arm.mass_matrix(q), atol=1e-12)
        np.testing.assert_allclose(world.bias(q, qd), arm.bias(q, qd), atol=1e-10)
        np.testing.assert_allclose(world.jacobian(q, "wrist"), arm.jacobian(q, "wrist"), atol=1e-12)
        np.testing.assert_allclose(
            world.jacobian_dot_qdot(q, qd), arm.jacobian_dot_qdot(q, qd), atol=1e-10
        )
        p, R = world.forward_kinematics(q)
        p_arm, R_arm = arm.forward_kinematics(q)
        np.testing.assert_allclose(p, p_arm + ARM_BASE, atol=1e-12)
        np.testing.assert_allclose(R, R_arm, atol=1e-12)


def test_hand_reaches_the_whole_path_tool_down_within_the_joint_limits(world):
    """Nominal hand paths between random poses of the demonstrated boxes, and the
    extrapolation of the experiment, are reachable with the tool down, 5° inside the limits."""
    rng = np.random.default_rng(3)
    scene = TransportScene()
    lo, hi = world.joint_limits.T
    poses = [
        (random_pose(rng, START_BOX, MAX_YAW), random_pose(rng, GOAL_BOX, MAX_YAW))
        for _ in range(20)
    ]
    poses.append(extrapolation_poses())
    for start, goal in poses:
        p_obj, yaw = object_plan(scene, start, goal, Variation())
        handle = handle_points(scene, p_obj, yaw, -1.0)
        away = np.array([-0.15 * np.cos(goal.yaw), -0.15 * np.sin(goal.yaw), 0.15])
        path = hand_plan(scene, pregrasp(scene, start, -1.0), handle, away)
        for x in path[::500]:
            q = world.hand_configuration(x)  # checks the model's FK to 1e-6 itself
            p, R = world.forward_kinematics(q, "grip")
            np.testing.assert_allclose(p, x, atol=1e-6)
            np.testing.assert_allclose(R, GRIP_ORIENTATION, atol=1e-6)
            assert np.minimum(q - lo, hi - q).min() > np.deg2rad(5.0)
    with pytest.raises(ValueError, match="out of the arm's reach"):
        world.hand_configuration([1.5, 0.0, 0.0])


def test_free_hand_accelerates_as_commanded_with_unit_apparent_mass(world):
    """Eq. 3 with f = 0: ẍ = u. Exact with the joint friction compensated; without, the
    residual viscous friction only slows the hand as it gains speed."""
    scene = TransportScene()
    start = Pose(np.array([0.62, -0.25, 0.0]), 0.0)
    x0 = pregrasp(scene, start, -1.0)
    a = np.array([0.5, -0.3, 0.2])
    n = 300
    t = scene.times[:n, None]
    for compensated in (True, False):
        log = simulate_on_arm(
            scene,
            start,
            start,
            lambda i, x, dx, f: a,
            world=world,
            robot_start=x0,
            n_steps=n,
            friction_compensation=compensated,
        )
        assert log.orientation_error[:n].max() < 5e-3  # rad
        assert np.abs(log.f[:n]).max() < 1e-2  # only the 1 g tool's inertia
        if compensated:
            np.testing.assert_allclose(log.x[:n], x0 + 0.5 * a * t**2, atol=2e-4)
        else:
            acc = np.gradient(log.dx[:n], scene.dt, axis=0)
            np.testing.assert_allclose(acc[1:6], np.broadcast_to(a, (5, 3)), atol=5e-3)
            assert np.all(np.sign(log.x[n - 1] - x0) == np.sign(a))


def test_grasp_holds_a_static_object_against_gravity_and_the_sensor_reads_it(world):
    """Both hands grasp an object 0.1 m above the table; the robot holds its hand still,
    the partner holds its hand with its impedance and lifts half the weight."""
    scene = world.scene
    obj = Pose(np.array([0.62, 0.0, 0.1]), 0.2)
    robot_handle, partner_handle = (
        handle_points(scene, obj.position[None], np.array([obj.yaw]), s)[0] for s in (-1, 1)
    )
    q0 = world.hand_configuration(robot_handle)
    world.reset(q0, obj, partner_handle)
    osc = OperationalSpace(world, frame="grip", orientation=GRIP_ORIENTATION, posture=q0)
    lift = np.array([0.0, 0.0, 0.5 * scene.object_mass * GRAVITY])
    control = hold(robot_handle)
    f_sensed = []
    for i in range(1500):
        world.update_grasps(True)
        x, dx = world.grip_state()
        wrench = world.wrist_wrench("grip")
        f = wrench[:3]
        tau = osc.torque(world.q, world.qd, control(i, x, dx, f) + f, wrench=wrench)
        h, hv = world.partner_state()
        partner = scene.partner_stiffness * (partner_handle - h) - scene.partner_damping * hv
        world.step(tau, partner + lift)
        f_sensed.append(f)
    assert world.closed == [True, True]
    p, yaw = world.object_pose()
    # It hangs below the hands by the grasp springs' stretch under half its weight each.
    sag = 0.5 * scene.object_mass * GRAVITY / scene.grasp_stiffness
    np.testing.assert_allclose(p, obj.position - [0.0, 0.0, sag], atol=1e-3)
    assert yaw == pytest.approx(obj.yaw, abs=1e-2)
    assert np.abs(world.data.qvel[7:13]).max() < 1e-2
    # The sensed force is the grasp's pull on the hand (task-space sign: down, the object
    # hangs on it), one step late; the robot carries the half the partner does not.
    f = world.wrist_wrench("grip")[:3]
    np.testing.assert_allclose(f, world.robot_grasp_force, atol=0.05)
    assert f[2] == pytest.approx(-0.5 * scene.object_mass * GRAVITY, rel=0.1)
    assert np.abs(f[:2]).max() < 1.0
    assert np.all(np.isfinite(f_sensed))


def test_partner_hand_follows_the_same_plan_as_in_the_task_space_world(world):
    scene = world.scene
    rng = np.random.default_rng(5)
    start, goal = random_pose(rng, START_BOX, MAX_YAW), random_pose(rng, GOAL_BOX, MAX_YAW)
    var = random_variation(rng, end_error_std=0.015)
    x0 = pregrasp(scene, start, -1.0)
    n = int(scene.t_grasp / scene.dt) - 50  # the reach, before any grasp closes
    arm = simulate_on_arm(scene, start, goal, hold(x0), var, world=world, n_steps=n)
    task = simulate(scene, start, goal, hold(x0), var)
    # Same plan, same dynamics (semi-implicit Euler at 1 ms in both): the same hand path.
    np.testing.assert_allclose(arm.partner[:n], task.partner[:n], atol=1e-9)
    path, _, _ = partner_plan(scene, start, goal, var)
    assert np.abs(arm.partner[:n] - path[:n]).max() < 0.01
    assert np.abs(arm.x[:n] - x0).max() < 1e-3  # the robot held its hand meanwhile


def test_learnt_transport_on_the_arm_brings_the_object_to_the_target():
    """One reproduction at --quick scale: TP-GMM from task-space demonstrations, MI plan for
    new poses, run on the arm with the partner's own variation."""
    scene = TransportScene()
    demos, _ = record_demonstrations(scene, 6, random_state=np.random.default_rng(0))
    X, lengths = demos.stack(FIELDS)
    A, b = demos.stack_frames(FIELDS)
    model = TPGMM(n_components=12, reg=1e-5, random_state=0).fit(X, A, b, lengths)
    rng = np.random.default_rng(1)
    run = {
        "start": random_pose(rng, START_BOX, MAX_YAW),
        "goal": random_pose(rng, GOAL_BOX, MAX_YAW),
        "partner": random_variation(rng, end_error_std=0.015),
    }
    logs = []
    metrics = run_transport_on_arm(model, scene, [run], quick=True, logs=logs)
    json.dumps(metrics)
    assert metrics["n_reproductions"] == 1 and not metrics["diverged"]
    assert metrics["placement_error_m"] <= 0.03
    assert 0.0 < metrics["unpredicted_peak_force_N"] < 40.0
    assert metrics["torque_saturations"] == 0 and metrics["refused_commands"] == 0
    # Speed is a benchmark's business (benchmarks/bench_arm_loop.py), not a unit test's: on a
    # loaded machine this run took 0.64x real time. Here only that the figure is reported.
    assert np.isfinite(metrics["realtime_factor"]) and metrics["realtime_factor"] > 0.0
    per = metrics["per_reproduction"][0]
    assert per["orientation_error_max_deg"] < 3.0
    log = logs[0]
    assert log.grasped[:, 0].any() and not log.grasped[-1].any()  # grasped, then released
    assert log.report["failure"] == [] and metrics["failure"] == []
    assert log.report["joint_limit_excess_rad"] == 0.0 and log.report["mujoco_warnings"] == {}


# ------------------------------------------------------------- when a run has failed
def test_a_hold_that_does_nothing_wrong_is_not_a_failure(world):
    scene = TransportScene()
    start = Pose(np.array([0.62, -0.25, 0.0]), 0.0)
    x0 = pregrasp(scene, start, -1.0)
    log = simulate_on_arm(scene, start, start, hold(x0), world=world, n_steps=500)
    assert log.report["failure"] == [] and not log.diverged
    assert log.report["mujoco_warnings"] == {}
    assert log.report["object_deviation_m"] < 1e-3  # the object rests as planned


def test_a_hand_driven_away_fails_by_joint_limits_saturation_and_the_objects_plan(world):
    """A controller that throws the hand upwards and never stops: the arm runs into its
    limits with its motors saturated, and the object, never grasped, stays behind while its
    plan lifts it."""
    scene = TransportScene()
    start = Pose(np.array([0.62, -0.25, 0.0]), 0.0)
    goal = Pose(np.array([0.3, 0.25, 0.0]), 0.0)
    log = simulate_on_arm(scene, start, goal, lambda i, x, dx, f: np.array([0.0, 0.0, 30.0]))
    rep = log.report
    assert log.diverged
    assert rep["joint_limit_excess_rad"] > 0.01 and rep["longest_saturation_s"] > 0.05
    text = " ".join(rep["failure"])
    assert "past its limit" in text and "saturated" in text and "the object left its plan" in text
    assert rep["object_deviation_m"] > 0.25  # the planned lift of the resting object
    json.dumps(rep)


def test_the_stated_limits_decide(world):
    """The same harmless hold fails once the limits are tighter than what it measured."""
    from compliant.sim.failure import FailureLimits

    scene = TransportScene()
    start = Pose(np.array([0.62, -0.25, 0.0]), 0.0)
    x0 = pregrasp(scene, start, -1.0)
    strict = FailureLimits(max_deviation_m=1e-9)
    log = simulate_on_arm(scene, start, start, hold(x0), world=world, n_steps=300, limits=strict)
    assert log.diverged and log.report["failure"][0].startswith("the object left its plan")


def test_the_force_bound_judges_the_partners_grasp_too(world):
    """Both grasps are held to max_force_N, as in the task-space world: here only the
    partner has grasped (the robot waits at its pre-grasp pose), and its grasp fails a 1 N
    bound that the robot's empty grasp passes."""
    from compliant.sim.failure import FailureLimits

    scene = TransportScene()
    start = Pose(np.array([0.62, -0.25, 0.0]), 0.0)
    x0 = pregrasp(scene, start, -1.0)
    tight = FailureLimits(max_force_N=1.0)
    log = simulate_on_arm(scene, start, start, hold(x0), world=world, n_steps=1700, limits=tight)
    rep = log.report
    assert rep["peak_grasp_force_N"] == 0.0 and rep["peak_partner_grasp_force_N"] > 1.0
    assert log.diverged
    assert [r for r in rep["failure"] if r.startswith("the partner's grasp: a force reached")]
    assert not [r for r in rep["failure"] if r.startswith("the robot's grasp")]
