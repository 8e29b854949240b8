"""Cartesian impedance (report Eq. 21–22) on the simulated LWR4+."""

from __future__ import annotations

import numpy as np
import pytest

from compliant.control import CartesianImpedance, rotation_matrix
from compliant.control.robot import orientation_error
from compliant.sim import MujocoArm
from compliant.sim.arm import REPORT_GOAL, REPORT_START


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


def minimum_jerk(t, T, a, b):
    s = np.clip(t / T, 0.0, 1.0)
    pos = a + (10 * s**3 - 15 * s**4 + 6 * s**5) * (b - a)
    vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / T * (b - a)
    return pos, vel


def spd_from_axes(angle, eigenvalues):
    V = rotation_matrix([1.0, 2.0, 0.5], angle)
    return V @ np.diag(eigenvalues) @ V.T


def test_torque_is_jacobian_transpose_wrench_plus_bias(arm, rng):
    ctrl = CartesianImpedance(
        arm, nullspace_stiffness=0.0, nullspace_damping=0.0, orientation=np.eye(3)
    )
    q = arm.home + rng.normal(scale=0.1, size=7)
    qd = rng.normal(scale=0.3, size=7)
    K = spd_from_axes(0.4, [50.0, 120.0, 300.0])
    D = spd_from_axes(0.4, 2 * np.sqrt([50.0, 120.0, 300.0]))
    x_d, xd_d = np.array([-0.5, -0.4, 0.3]), np.array([0.1, 0.0, -0.05])
    tau = ctrl.torque(q, qd, x_d, xd_d, K, D)
    x, R = arm.forward_kinematics(q)
    J = arm.jacobian(q)
    v = J @ qd
    F = np.concatenate(
        [
            K @ (x_d - x) + D @ (xd_d - v[:3]),
            ctrl.K_r @ orientation_error(np.eye(3), R) - ctrl.D_r @ v[3:],
        ]
    )
    np.testing.assert_allclose(tau, J.T @ F + arm.bias(q, qd), atol=1e-10)
    np.testing.assert_allclose(ctrl.last_wrench, F)


@pytest.mark.parametrize("nullspace", ["dynamic", "pseudoinverse"])
def test_posture_term_stays_in_the_null_space(arm, rng, nullspace):
    q = arm.home + rng.normal(scale=0.2, size=7)
    qd = rng.normal(scale=0.3, size=7)
    args = (q, qd, REPORT_START, np.zeros(3), 200 * np.eye(3), 20 * np.eye(3))
    posture = arm.home + 0.5
    with_ns = CartesianImpedance(arm, nullspace=nullspace, posture=posture).torque(*args)
    without = CartesianImpedance(arm, nullspace_stiffness=0, nullspace_damping=0).torque(*args)
    d_tau = with_ns - without
    assert np.abs(d_tau).max() > 0.1
    J, M = arm.jacobian(q), arm.mass_matrix(q)
    if nullspace == "dynamic":  # no acceleration of the flange, in the model
        assert np.abs(J @ np.linalg.solve(M, d_tau)).max() < 1e-9
    else:  # no static wrench at the flange
        assert np.abs(np.linalg.pinv(J.T) @ d_tau).max() < 1e-9


def test_static_deflection_is_the_inverse_stiffness_times_the_force():
    """F_imp + f_ext = 0 at rest (dynamically consistent posture term): Δx = K⁻¹ f."""
    arm = MujocoArm.lwr4()
    K = spd_from_axes(0.7, [150.0, 400.0, 800.0])
    D = spd_from_axes(0.7, 2 * np.sqrt([150.0, 400.0, 800.0]))
    ctrl = CartesianImpedance(arm)
    x0 = arm.forward_kinematics(arm.q)[0]
    f = np.array([6.0, -4.0, 3.0])
    for _ in range(3000):
        arm.apply_wrench("flange", f, duration=0.001)
        arm.step(ctrl.torque(arm.q, arm.qd, x0, np.zeros(3), K, D))
    dx = arm.forward_kinematics(arm.q)[0] - x0
    np.testing.assert_allclose(dx, np.linalg.solve(K, f), rtol=0.03, atol=2e-4)
    assert (
        np.abs(orientation_error(ctrl.orientation, arm.forward_kinematics(arm.q)[1])).max() < 5e-3
    )


def test_tracks_the_report_segment_with_a_stiffness_changing_every_step():
    arm = MujocoArm.lwr4()
    ctrl = CartesianImpedance(arm)
    T, errors = 2.0, []
    for i in range(3000):
        t = i * arm.dt
        x_d, xd_d = minimum_jerk(t, T, REPORT_START, REPORT_GOAL)
        # Full matrices whose principal axes turn and whose eigenvalues grow (50 → 300 N/m).
        s = np.array([50.0, 100.0, 150.0]) + 150.0 * min(t / T, 1.0)
        K = spd_from_axes(3.0 * t, s)
        D = spd_from_axes(3.0 * t, 2 * np.sqrt(s))
        arm.step(ctrl.torque(arm.q, arm.qd, x_d, xd_d, K, D))
        errors.append(np.linalg.norm(arm.forward_kinematics(arm.q)[0] - x_d))
    assert max(errors) < 0.06  # low stiffness early: a few cm, as in the report's Fig. 6
    assert errors[-1] < 2e-3
    assert (
        np.abs(orientation_error(ctrl.orientation, arm.forward_kinematics(arm.q)[1])).max() < 1e-2
    )
    report = arm.report()
    assert report["saturated_steps"] == 0 and report["refused_commands"] == 0


def test_impulse_deviates_more_with_low_stiffness():
    """Report Fig. 7: 20 N along x for 5 ms at t = 0.5 s; compliant ⇒ larger deviation."""
    deviation = {}
    for s in (50.0, 300.0):
        arm = MujocoArm.lwr4()
        ctrl = CartesianImpedance(arm)
        x0 = arm.forward_kinematics(arm.q)[0]
        K, D = s * np.eye(3), 2 * np.sqrt(s) * np.eye(3)
        worst = 0.0
        for i in range(1500):
            if i == 500:
                arm.apply_wrench("flange", [20.0, 0.0, 0.0], duration=0.005)
            arm.step(ctrl.torque(arm.q, arm.qd, x0, np.zeros(3), K, D))
            worst = max(worst, abs(arm.forward_kinematics(arm.q)[0][0] - x0[0]))
        deviation[s] = worst
    assert deviation[50.0] > 1.5 * deviation[300.0] > 0


def test_nan_command_is_refused_and_the_arm_holds():
    arm = MujocoArm.lwr4()
    ctrl = CartesianImpedance(arm)
    q0 = arm.q.copy()
    K, D = 300 * np.eye(3), 35 * np.eye(3)
    x0 = arm.forward_kinematics(q0)[0]
    with pytest.warns(RuntimeWarning, match="refused"):
        for i in range(400):
            x_d = np.full(3, np.nan) if i % 2 else x0
            K_i = np.full((3, 3), np.inf) if i % 3 == 0 else K
            arm.step(ctrl.torque(arm.q, arm.qd, x_d, np.zeros(3), K_i, D))
    assert ctrl.n_refused > 200
    assert np.abs(arm.q - q0).max() < 2e-3
    assert arm.report()["refused_commands"] == 0  # the arm itself got finite torques


@pytest.mark.parametrize(
    ("K", "D", "match"),
    [
        (np.diag([100.0, -5.0, 100.0]), np.eye(3), "K: expected a positive definite"),
        (
            np.array([[100.0, 5.0, 0], [0, 100.0, 0], [0, 0, 100.0]]),
            np.eye(3),
            "K: expected a symmetric",
        ),
        (np.zeros((3, 3)), np.eye(3), "K: expected a positive definite"),
        (100 * np.eye(3), -np.eye(3), "D: expected a positive semi-definite"),
        (100 * np.eye(2), np.eye(3), r"K: expected shape \(3, 3\)"),
    ],
)
def test_stiffness_that_is_not_spd_is_refused(arm, K, D, match):
    ctrl = CartesianImpedance(arm)
    with pytest.raises(ValueError, match=match):
        ctrl.torque(arm.q, arm.qd, REPORT_START, np.zeros(3), K, D)


def test_bad_constructor_arguments_are_refused(arm):
    with pytest.raises(ValueError, match="rotational_stiffness"):
        CartesianImpedance(arm, rotational_stiffness=-1.0)
    with pytest.raises(ValueError, match="nullspace"):
        CartesianImpedance(arm, nullspace="random")
    with pytest.raises(ValueError, match="orientation"):
        CartesianImpedance(arm, orientation=np.ones((3, 3)))
    with pytest.raises(TypeError, match="RobotModel"):
        CartesianImpedance(object())
    with pytest.raises(ValueError, match="q: expected shape"):
        CartesianImpedance(arm).torque(
            np.zeros(6), arm.qd, REPORT_START, np.zeros(3), np.eye(3), np.eye(3)
        )


class ProtocolOnly:
    """The arm seen through the RobotModel protocol alone (no ``solve_mass`` fast path)."""

    def __init__(self, arm):
        self._arm = arm
        self.n_joints = arm.n_joints

    def mass_matrix(self, q):
        return self._arm.mass_matrix(q)

    def bias(self, q, qd):
        return self._arm.bias(q, qd)

    def forward_kinematics(self, q, frame="flange"):
        return self._arm.forward_kinematics(q, frame)

    def jacobian(self, q, frame="flange"):
        return self._arm.jacobian(q, frame)

    def jacobian_dot_qdot(self, q, qd, frame="flange"):
        return self._arm.jacobian_dot_qdot(q, qd, frame)


def test_protocol_only_robot_gets_the_same_torque_as_the_mass_factorisation(arm, rng):
    q = arm.home + rng.normal(scale=0.2, size=7)
    qd = rng.normal(scale=0.3, size=7)
    K = spd_from_axes(0.3, [80.0, 200.0, 300.0])
    args = (q, qd, REPORT_START, np.array([0.05, 0.0, 0.1]), K, 2 * np.sqrt(200.0) * np.eye(3))
    posture = arm.home + 0.3
    fast = CartesianImpedance(arm, posture=posture).torque(*args)
    generic = CartesianImpedance(ProtocolOnly(arm), posture=posture).torque(*args)
    np.testing.assert_allclose(generic, fast, rtol=1e-10, atol=1e-9)


def _wam_point_to_point(rotational_stiffness, rotational_damping):
    """10 cm down and 15 cm sideways in 1.5 s on the WAM, then 1.5 s of holding."""
    wam = MujocoArm.wam()
    ctrl = CartesianImpedance(
        wam, rotational_stiffness=rotational_stiffness, rotational_damping=rotational_damping
    )
    x0 = wam.forward_kinematics(wam.q)[0]
    goal = x0 + np.array([0.0, 0.15, -0.1])
    K, D = 300.0 * np.eye(3), 2.0 * np.sqrt(300.0) * np.eye(3)
    for i in range(3000):
        x_d, xd_d = minimum_jerk(i * wam.dt, 1.5, x0, goal)
        wam.step(ctrl.torque(wam.q, wam.qd, x_d, xd_d, K, D))
    x, R = wam.forward_kinematics(wam.q)
    return float(np.linalg.norm(x - goal)), R, ctrl.orientation, wam.report()


def test_wam_reaches_a_point_with_wrist_gains_of_its_size():
    error, R, R_d, report = _wam_point_to_point(2.0, 0.05)
    assert error < 1e-3
    assert np.linalg.norm(orientation_error(R_d, R)) < 0.01
    assert report["saturated_steps"] == 0


def test_wam_wrist_saturates_with_the_lwr4_wrist_gains():
    """The documented caveat of MujocoArm.wam: 50 N m/rad, 2 N m s/rad overwhelm its wrist."""
    error, _, _, report = _wam_point_to_point(50.0, 2.0)
    assert report["saturated_steps"] > 1000 and error > 0.01
