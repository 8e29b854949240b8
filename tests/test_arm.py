"""The MuJoCo arm: RobotModel quantities against MuJoCo and finite differences, stepping, loads."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from compliant.control.robot import RobotModel, orientation_error
from compliant.sim import MujocoArm
from compliant.sim.arm import REPORT_GOAL, REPORT_START, TOOL_DOWN, Obstacle


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


@pytest.fixture(scope="module", params=["lwr4", "wam"])
def any_arm(request) -> MujocoArm:
    """Each built-in model, for the properties every RobotModel must have."""
    return getattr(MujocoArm, request.param)()


def random_states(arm, rng, n=5, spread=0.4):
    """Configurations around home (inside the limits, clear of the floor), random velocities."""
    lo, hi = arm.joint_limits.T
    d = mujoco.MjData(arm.model)
    done = 0
    while done < n:
        q = np.clip(arm.home + rng.normal(scale=spread, size=7), lo + 0.1, hi - 0.1)
        d.qpos[:] = q
        mujoco.mj_forward(arm.model, d)
        if d.ncon == 0:  # a link in the floor would add contact forces to inverse dynamics
            done += 1
            yield q, rng.normal(scale=1.0, size=7)


def test_lwr4_model_has_the_published_limits_and_frames(arm):
    assert isinstance(arm, RobotModel)
    assert arm.n_joints == 7 and arm.dt == pytest.approx(1e-3)
    assert arm.model_path.name == "lwr4.xml" and arm.model_path.is_file()
    np.testing.assert_allclose(
        np.rad2deg(arm.joint_limits[:, 1]), [170, 120, 170, 120, 170, 120, 170], atol=1e-3
    )
    np.testing.assert_allclose(arm.torque_limits, [176, 176, 100, 100, 100, 38, 38])
    assert {"flange", "elbow", "wrist", "shoulder"} <= set(arm.frames)
    # Stretched arm: 0.31 + 0.4 + 0.39 + 0.078 m straight up.
    x, R = arm.forward_kinematics(np.zeros(7))
    np.testing.assert_allclose(x, [0, 0, 1.178], atol=1e-12)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(arm.forward_kinematics(np.zeros(7), "elbow")[0], [0, 0, 0.71])
    masses = arm.model.body_mass[[arm.model.body(f"link{i}").id for i in range(1, 8)]]
    np.testing.assert_allclose(masses, [2.7, 2.7, 2.7, 2.7, 1.7, 1.6, 0.3])


def test_wam_model_has_the_published_masses_limits_and_geometry():
    arm = MujocoArm.wam()
    assert isinstance(arm, RobotModel) and arm.n_joints == 7 and arm.dt == pytest.approx(1e-3)
    masses = arm.model.body_mass[[arm.model.body(f"link{i}").id for i in range(1, 8)]]
    np.testing.assert_allclose(masses, [10.768, 3.875, 1.802, 2.400, 0.124, 0.418, 0.069])
    # Continuous motor torque times drive ratio; reflected drive inertia as armature.
    ratios = np.array([42.0, 28.25, 28.25, 18.0, 9.48, 9.48, 14.93])
    motor = np.array([1.49] * 4 + [0.356] * 2 + [0.091])
    np.testing.assert_allclose(arm.torque_limits, motor * ratios, rtol=2e-3)
    np.testing.assert_allclose(
        arm.model.dof_armature, [0.2052, 0.0944, 0.0944, 0.0346, 0.00158, 0.00164, 0.000318]
    )
    # Straight up at q = 0: shoulder 0.346 m, elbow axis 0.045 m in front at 0.896 m, wrist
    # 0.3 m above the elbow on the arm's line, flange 0.06 m beyond.
    zero = np.zeros(7)
    np.testing.assert_allclose(arm.forward_kinematics(zero, "shoulder")[0], [0, 0, 0.346])
    np.testing.assert_allclose(arm.forward_kinematics(zero, "elbow")[0], [0.045, 0, 0.896])
    np.testing.assert_allclose(arm.forward_kinematics(zero, "wrist")[0], [0, 0, 1.196])
    x, R = arm.forward_kinematics(zero)
    np.testing.assert_allclose(x, [0, 0, 1.256], atol=1e-12)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    # Home: tool pointing down in front of the robot, clear of the floor.
    x, R = arm.forward_kinematics(arm.home)
    np.testing.assert_allclose(R, TOOL_DOWN, atol=1e-6)
    assert x[0] > 0.4 and x[2] > 0.3 and arm.data.ncon == 0


def test_mass_matrix_is_symmetric_positive_definite(any_arm, rng):
    arm = any_arm
    for q, _ in random_states(arm, rng, n=10, spread=1.0):
        M = arm.mass_matrix(q)
        assert M.shape == (7, 7)
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 1e-4


def test_bias_forces_equal_inverse_dynamics_at_zero_acceleration(any_arm, rng):
    arm = any_arm
    d = mujoco.MjData(arm.model)
    for q, qd in random_states(arm, rng):
        d.qpos[:], d.qvel[:], d.qacc[:] = q, qd, 0.0
        mujoco.mj_inverse(arm.model, d)
        # mj_inverse also returns the joint damping torque D q̇, which n(q, q̇) excludes.
        expected = d.qfrc_inverse - arm.model.dof_damping * qd
        np.testing.assert_allclose(arm.bias(q, qd), expected, atol=1e-10)
    np.testing.assert_allclose(arm.gravity(q), arm.bias(q, np.zeros(7)))


def test_jacobian_matches_finite_differences_of_forward_kinematics(any_arm, rng):
    arm = any_arm
    h = 1e-6
    for frame in ("flange", "elbow", "wrist"):
        for q, _ in random_states(arm, rng, n=3):
            J = arm.jacobian(q, frame)
            assert J.shape == (6, 7)
            J_fd = np.empty((6, 7))
            for i in range(7):
                dq = np.zeros(7)
                dq[i] = h
                xp, Rp = arm.forward_kinematics(q + dq, frame)
                xm, Rm = arm.forward_kinematics(q - dq, frame)
                J_fd[:3, i] = (xp - xm) / (2 * h)
                J_fd[3:, i] = orientation_error(Rp, Rm) / (2 * h)
            np.testing.assert_allclose(J, J_fd, atol=1e-8)


def test_jacobian_dot_qdot_matches_finite_differences(any_arm, rng):
    arm = any_arm
    h = 1e-6
    for frame in ("flange", "elbow"):
        for q, qd in random_states(arm, rng, n=3):
            fd = (arm.jacobian(q + h * qd, frame) - arm.jacobian(q - h * qd, frame)) @ qd / (2 * h)
            np.testing.assert_allclose(arm.jacobian_dot_qdot(q, qd, frame), fd, atol=1e-7)


@pytest.mark.parametrize(("model", "speed"), [("lwr4", 0.3), ("wam", 0.5)])
def test_energy_is_conserved_with_gravity_compensated_and_no_damping(model, speed):
    arm = getattr(MujocoArm, model)()
    arm.model.dof_damping[:] = 0.0
    rng = np.random.default_rng(0)
    arm.reset(arm.home, rng.normal(scale=speed, size=7))  # [rad/s]
    zero = np.zeros(7)

    def kinetic():
        return 0.5 * arm.qd @ arm.mass_matrix(arm.q) @ arm.qd

    e0, energies = kinetic(), []
    for _ in range(1000):
        arm.step(arm.bias(arm.q, zero))  # cancels gravity: only kinetic energy remains
        assert arm.data.nefc == 0  # no joint limit or contact took energy away
        energies.append(kinetic())
    assert e0 > 0.01
    assert np.abs(np.array(energies) - e0).max() / e0 < 1e-3


def test_queries_at_other_configurations_leave_the_simulation_untouched(any_arm, rng):
    arm = any_arm
    arm.reset()
    q_state = arm.q.copy()
    M_state = arm.mass_matrix(arm.q)
    for q, qd in random_states(arm, rng, n=2):
        arm.mass_matrix(q)
        arm.bias(q, qd)
        arm.jacobian_dot_qdot(q, qd, "elbow")
    np.testing.assert_array_equal(arm.q, q_state)
    np.testing.assert_allclose(arm.mass_matrix(arm.q), M_state, atol=0)
    # A copy of the state gives the same answers as the state itself.
    np.testing.assert_allclose(arm.bias(arm.q.copy(), arm.qd.copy()), arm.bias(arm.q, arm.qd))
    with pytest.raises(ValueError):
        arm.q[0] = 1.0  # read-only


def test_home_reaches_the_report_start_and_the_segment_is_reachable(arm):
    x, R = arm.forward_kinematics(arm.home)
    np.testing.assert_allclose(x, REPORT_START, atol=1e-5)
    np.testing.assert_allclose(R, TOOL_DOWN, atol=1e-5)
    lo, hi = arm.joint_limits.T
    q_prev = arm.home
    shoulder = arm.forward_kinematics(arm.home, "shoulder")[0]
    for s in np.linspace(0.0, 1.0, 7):
        target = (1 - s) * REPORT_START + s * REPORT_GOAL
        q = arm.inverse_kinematics(target, TOOL_DOWN, q0=q_prev)
        x, R = arm.forward_kinematics(q)
        np.testing.assert_allclose(x, target, atol=1e-5)
        assert np.abs(orientation_error(TOOL_DOWN, R)).max() < 1e-5
        # Comfortable: 15° inside every limit, elbow up, a continuous path.
        assert np.all(q > lo + np.deg2rad(15)) and np.all(q < hi - np.deg2rad(15))
        assert arm.forward_kinematics(q, "elbow")[0][2] > shoulder[2] + 0.1
        assert np.abs(q - q_prev).max() < 0.3
        q_prev = q


def test_inverse_kinematics_position_only(arm):
    target = np.array([0.3, 0.4, 0.5])
    q = arm.inverse_kinematics(target)
    np.testing.assert_allclose(arm.forward_kinematics(q)[0], target, atol=1e-5)


def test_start_outside_the_workspace_is_refused(arm):
    with pytest.raises(ValueError, match="outside the workspace"):
        arm.inverse_kinematics([2.0, 0.0, 0.3], TOOL_DOWN)
    with pytest.raises(ValueError, match="rotation"):
        arm.inverse_kinematics(REPORT_START, 2 * np.eye(3))
    with pytest.raises(ValueError, match="frame"):
        arm.inverse_kinematics(REPORT_START, frame="nose")


def test_configuration_beyond_joint_limits_is_refused(arm):
    q = arm.home.copy()
    q[3] = np.deg2rad(125.0)
    with pytest.raises(ValueError, match=r"joint 3 \(a4\)"):
        arm.reset(q)
    with pytest.raises(ValueError, match="shape"):
        arm.reset(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        arm.reset(np.full(7, np.nan))


def test_model_file_that_does_not_parse_is_refused(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body name='a'><joint type='hinge'/></worldbody>")
    with pytest.raises(ValueError, match="does not parse"):
        MujocoArm(bad)
    with pytest.raises(ValueError, match="no such MJCF file"):
        MujocoArm(tmp_path / "missing.xml")
    free = tmp_path / "free.xml"
    free.write_text(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="hinge or slide"):
        MujocoArm(free)


def test_nan_torque_is_refused_and_the_arm_holds_its_position():
    arm = MujocoArm.lwr4()
    q0 = arm.q.copy()
    with pytest.warns(RuntimeWarning, match="refused"):
        for _ in range(500):
            arm.step(np.full(7, np.nan))
    arm.step(np.array([np.inf, 0, 0, 0, 0, 0, 0]))
    assert np.abs(arm.q - q0).max() < 1e-3
    assert np.all(np.isfinite(arm.qd))
    assert arm.report()["refused_commands"] == 501


def test_torque_saturation_is_counted_and_clipped():
    arm = MujocoArm.lwr4()
    tau = arm.gravity(arm.q)
    tau[5] = 500.0  # joint 6: limit 38 N m
    arm.step(tau)
    np.testing.assert_allclose(arm.data.ctrl[5], 38.0)
    rep = arm.report()
    assert rep["saturated_steps"] == 1 and rep["saturated_per_joint"] == [0, 0, 0, 0, 0, 1, 0]
    arm.step(arm.gravity(arm.q))
    assert arm.report()["saturated_steps"] == 1
    with pytest.raises(ValueError, match="tau"):
        arm.step(np.zeros(3))


def test_external_wrench_lasts_its_duration(arm):
    arm.reset()
    elbow = arm.model.body("link4").id
    # The report's collision: 20 N along x for 5 ms.
    arm.apply_wrench("flange", [20.0, 0, 0], duration=0.005)
    forces = []
    for _ in range(8):
        arm.step(arm.gravity(arm.q))
        forces.append(arm.data.xfrc_applied[arm.model.body("tool").id, 0])
    assert forces == [20.0] * 5 + [0.0] * 3
    arm.apply_wrench("link4", np.array([0, 0, 5.0, 0, 0, 0]), duration=0.002)
    arm.step(arm.gravity(arm.q))
    assert arm.data.xfrc_applied[elbow, 2] == 5.0
    with pytest.raises(ValueError, match="target"):
        arm.apply_wrench("nowhere", [1, 0, 0], 0.1)
    with pytest.raises(ValueError, match="duration"):
        arm.apply_wrench("elbow", [1, 0, 0], -1.0)
    with pytest.raises(ValueError, match="wrench"):
        arm.apply_wrench("elbow", [1, 0], 0.1)


def test_force_at_a_site_acts_at_the_site(arm):
    """A force at the elbow site gives τ = J_elbowᵀ f (through xfrc_applied at the COM)."""
    arm.reset()
    f = np.array([3.0, -2.0, 1.0])
    q = arm.q
    arm.apply_wrench("elbow", f, duration=0.001)
    M, n = arm.mass_matrix(q), arm.bias(q, arm.qd)
    arm.step(n)
    qdd = (arm.qd - 0.0) / arm.dt
    tau_ext = arm.jacobian(q, "elbow")[:3].T @ f
    # Euler: q̇⁺ = q̇ + dt M̃⁻¹(τ − n + τ_ext) with the joint damping treated implicitly.
    M_tilde = M + arm.dt * np.diag(arm.model.dof_damping)
    np.testing.assert_allclose(M_tilde @ qdd, tau_ext, atol=1e-8)


def test_wrist_wrench_reads_the_force_on_the_tool(arm):
    arm.reset()
    for _ in range(3):
        arm.step(arm.gravity(arm.q))
    assert np.abs(arm.wrist_wrench()).max() < 1e-6  # held at rest, no contact: zero
    f = np.array([4.0, -3.0, 10.0])
    arm.apply_wrench("flange", f, duration=0.01)
    for _ in range(3):
        arm.step(arm.gravity(arm.q))
    w = arm.wrist_wrench()
    np.testing.assert_allclose(w[:3], f, atol=0.05)
    assert np.abs(w[3:]).max() < 1e-3
    R = arm.forward_kinematics(arm.q)[1]
    np.testing.assert_allclose(arm.wrist_wrench("sensor")[:3], R.T @ w[:3])


def test_contact_forces_against_an_obstacle():
    table = Obstacle("table", "box", (0.2, 0.2, 0.05), (-0.56, -0.42, 0.10))
    arm = MujocoArm.lwr4(obstacles=[table])
    # Tool tip (sphere of 2 cm, 2 cm out of the flange) is 5 cm above the table top (0.15 m).
    assert arm.contact_forces() == ()
    push = np.array([0.0, 0.0, -15.0])
    for _ in range(1500):
        arm.apply_wrench("flange", push, duration=0.001)
        tau = arm.gravity(arm.q) - 5.0 * arm.mass_matrix(arm.q) @ arm.qd
        arm.step(tau)
    contacts = arm.contact_forces()
    assert contacts and {c.body1 for c in contacts} | {c.body2 for c in contacts} >= {"tool"}
    on_tool = sum(c.force if c.body2 == "tool" else -c.force for c in contacts)
    np.testing.assert_allclose(on_tool, -push, atol=0.5)  # the table holds the push
    assert all(c.distance < 1e-3 for c in contacts)
    np.testing.assert_allclose(arm.wrist_wrench()[:3], push + on_tool, atol=0.5)


def test_bad_obstacles_are_refused():
    with pytest.raises(ValueError, match=r"obstacles\[0\].shape"):
        MujocoArm.lwr4(obstacles=[Obstacle("x", "cone", (0.1,), (0, 0, 0))])
    with pytest.raises(ValueError, match=r"obstacles\[0\].size"):
        MujocoArm.lwr4(obstacles=[Obstacle("x", "box", (0.1, 0.1), (0, 0, 0))])


def test_bad_frame_is_refused(arm):
    with pytest.raises(ValueError, match="frame: expected one of"):
        arm.jacobian(arm.q, "hand")


# ------------------------------------------------------------- when a run has failed
def _hold(arm, n_steps: int, tau_extra=None, joint: int = 0) -> None:
    """Gravity compensation for ``n_steps``, plus ``tau_extra`` [N m] on ``joint``."""
    for _ in range(n_steps):
        tau = arm.gravity(arm.q)
        if tau_extra is not None:
            tau[joint] += tau_extra
        arm.step(tau)


def test_a_gravity_compensated_hold_is_no_failure():
    arm = MujocoArm.lwr4()
    _hold(arm, 500)
    rep = arm.report()
    assert rep["mujoco_warnings"] == {} and rep["finite"]
    assert rep["joint_limit_excess_rad"] == 0.0 and rep["longest_saturation_s"] == 0.0
    assert arm.failure_reasons() == []


def test_an_unstable_integration_is_a_failure_even_after_mujocos_reset():
    """A 1 MN push: MuJoCo warns, resets its state silently and the arm looks fine again."""
    arm = MujocoArm.lwr4()
    arm.apply_wrench("flange", [1e6, 0.0, 0.0], duration=0.005)
    _hold(arm, 200)
    assert np.all(np.isfinite(arm.q))  # nothing in the state shows it ...
    assert arm.report()["mujoco_warnings"].get("mjWARN_BADQACC", 0) >= 1  # ... the counter does
    assert any("BADQACC" in r for r in arm.failure_reasons())
    arm.reset()
    assert arm.report()["mujoco_warnings"] == {} and arm.failure_reasons() == []


def test_a_joint_driven_past_its_limit_is_a_failure():
    from compliant.sim.failure import joint_limit_excess

    arm = MujocoArm.lwr4()
    Q = []
    for _ in range(2000):
        _hold(arm, 1, tau_extra=60.0, joint=0)  # 60 N m on joint 1, within its 176 N m
        Q.append(arm.q)
    excess = arm.report()["joint_limit_excess_rad"]
    assert excess > 0.01
    assert excess == pytest.approx(joint_limit_excess(Q, arm.joint_limits), rel=1e-12)
    assert any("past its limit" in r for r in arm.failure_reasons())
    assert arm.report()["saturated_steps"] == 0  # the limit alone fails it


def test_longest_saturation_counts_consecutive_steps_only():
    arm = MujocoArm.lwr4()
    # 40 saturated steps, a break, 40 more: never longer than the 50 ms limit.
    for _ in range(2):
        _hold(arm, 40, tau_extra=500.0, joint=5)
        _hold(arm, 5)
    rep = arm.report()
    assert rep["saturated_steps"] == 80
    assert rep["longest_saturation_s"] == pytest.approx(0.040)
    assert not any("saturated" in r for r in arm.failure_reasons())
    _hold(arm, 60, tau_extra=500.0, joint=5)
    assert arm.report()["longest_saturation_s"] == pytest.approx(0.060)
    assert any("saturated for 0.06 s" in r for r in arm.failure_reasons())


def test_refused_commands_make_a_run_failed():
    arm = MujocoArm.lwr4()
    with pytest.warns(RuntimeWarning, match="refused"):
        arm.step(np.full(7, np.nan))
    assert any("refused" in r for r in arm.failure_reasons())


@pytest.mark.parametrize("which", ["lwr4", "wam", "three-joint user MJCF"])
def test_dynamics_at_the_state_is_mujocos_own_jacobian_and_mass_bit_for_bit(which, tmp_path, rng):
    """The loop's reads of J and M go through one compiled call of MuJoCo's C functions by
    address (``arm_kernel``); they must be what the bindings' ``mj_jacSite``/``mj_fullM`` give
    at every step, for every site, on a user's arm too."""
    from conftest import THREE_JOINT_ARM

    if which == "lwr4":
        arm = MujocoArm.lwr4()
    elif which == "wam":
        arm = MujocoArm.wam()
    else:
        path = tmp_path / "three_joints.xml"
        path.write_text(THREE_JOINT_ARM)
        arm = MujocoArm(path)
    assert all(p is not None for p in arm._dyn_ptrs)  # the compiled path, not the fallback
    m, d, n = arm.model, arm.data, arm.n_joints
    lim = np.minimum(arm.torque_limits, 20.0)
    J, M = np.empty((6, n)), np.empty((n, n))
    for _ in range(25):
        for frame in arm.frames:
            _, _, J_arm, M_arm, bias = arm.dynamics(arm.q, arm.qd, frame)
            mujoco.mj_jacSite(m, d, J[:3], J[3:], arm.frames.index(frame))
            mujoco.mj_fullM(m, d, M)
            np.testing.assert_array_equal(J_arm, J)
            np.testing.assert_array_equal(M_arm, M)
            np.testing.assert_array_equal(bias, d.qfrc_bias)
        tau = np.clip(arm.bias(arm.q, arm.qd) + rng.normal(scale=2.0, size=n), -lim, lim)
        arm.step(tau)
    assert np.abs(arm.q - arm.home).max() > 1e-3  # the states changed between the reads


def _bindings_only(arm: MujocoArm) -> MujocoArm:
    """The arm stepped and read through MuJoCo's Python bindings only (the fallback path)."""
    arm._step_ptrs = None
    arm._dyn_ptrs = [None] * len(arm._dyn_ptrs)
    return arm


def _same_state(a: MujocoArm, b: MujocoArm) -> None:
    for name in ("qpos", "qvel", "qacc", "ctrl", "qfrc_bias", "sensordata"):
        np.testing.assert_array_equal(getattr(a.data, name), getattr(b.data, name), err_msg=name)
    for c, e in zip(a.contact_forces(), b.contact_forces(), strict=True):
        assert (c.body1, c.body2, c.distance) == (e.body1, e.body2, e.distance)
        np.testing.assert_array_equal(c.force, e.force)
        np.testing.assert_array_equal(c.position, e.position)
    assert a.report() == b.report()


def test_compiled_step_is_the_bindings_step_bit_for_bit_through_contact_and_a_reset():
    """``step`` runs MuJoCo's mj_step2/mj_step1 (and the loop's J, M) in one compiled call
    while nothing touches the arm: the same states, contacts and report as the bindings give,
    while the tool is pushed into a table and released, for zero commands, and when MuJoCo
    resets the simulation inside mj_step2 (a bad acceleration)."""
    from compliant.control import CartesianImpedance

    table = Obstacle("table", "box", (0.2, 0.2, 0.05), (-0.56, -0.42, 0.10))
    fast = MujocoArm.lwr4(obstacles=[table])
    slow = _bindings_only(MujocoArm.lwr4(obstacles=[table]))
    assert fast._step_ptrs is not None
    laws = [CartesianImpedance(a, orientation=TOOL_DOWN, posture=a.home) for a in (fast, slow)]
    x0 = fast.forward_kinematics(fast.q)[0]
    K, D = 300.0 * np.eye(3), 35.0 * np.eye(3)
    touched = False
    for i in range(700):
        x_d = x0 - [0.0, 0.0, 0.1] if i < 400 else x0  # into the table, then back up
        for arm, law in zip((fast, slow), laws, strict=True):
            arm.step(law.torque(arm.q, arm.qd, x_d, np.zeros(3), K, D))
        _same_state(fast, slow)
        touched |= bool(fast.contact_forces())
    assert touched and not fast.contact_forces()  # both paths were taken
    for arm in (fast, slow):  # zero commands: mj_step1 left to the bindings
        arm.step(np.zeros(7))
    _same_state(fast, slow)
    for arm in (fast, slow):  # Coriolis accelerations past MuJoCo's bound: mj_step2 resets
        arm.reset(qd=np.full(7, 1e6))
        arm.step(np.full(7, 1.0))
    _same_state(fast, slow)
    assert "mjWARN_BADQACC" in fast.report()["mujoco_warnings"]
