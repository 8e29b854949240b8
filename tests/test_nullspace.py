"""Null-space impedance (report §3.1, Eq. 23–25): exact task, compliant elbow."""

from __future__ import annotations

import numpy as np
import pytest

from compliant.control import NullSpaceImpedance
from compliant.control.robot import orientation_error
from compliant.sim import MujocoArm


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


def self_motion_direction(arm, q):
    """Unit direction (3,) in which the elbow moves when the arm moves in its null space."""
    null = np.linalg.svd(arm.jacobian(q))[2][-1]
    u = arm.jacobian(q, "elbow")[:3] @ null
    return u / np.linalg.norm(u)


@pytest.mark.parametrize("inverse", ["dynamic", "pseudoinverse"])
def test_projectors_are_a_generalised_inverse_and_its_null_space(arm, rng, inverse):
    q = arm.home + rng.normal(scale=0.2, size=7)
    J_pinv, N = NullSpaceImpedance(arm, inverse=inverse).projectors(q)
    J = arm.jacobian(q)
    np.testing.assert_allclose(J @ J_pinv, np.eye(6), atol=1e-10)
    assert np.abs(J @ N).max() < 1e-10
    np.testing.assert_allclose(N @ N, N, atol=1e-10)
    if inverse == "dynamic":  # N M⁻¹ symmetric: the projected body impedance is passive
        NMi = N @ np.linalg.inv(arm.mass_matrix(q))
        np.testing.assert_allclose(NMi, NMi.T, atol=1e-10)
    else:
        np.testing.assert_allclose(J_pinv, np.linalg.pinv(J), atol=1e-10)


@pytest.mark.parametrize("inverse", ["dynamic", "pseudoinverse"])
def test_null_space_torque_changes_the_end_effector_acceleration_by_at_most_1e_9(arm, rng, inverse):
    ctrl = NullSpaceImpedance(arm, inverse=inverse)
    for _ in range(4):
        q = arm.home + rng.normal(scale=0.2, size=7)
        qd = rng.normal(scale=0.5, size=7)
        x_d = arm.forward_kinematics(q)[0] + rng.normal(scale=0.01, size=3)
        common = dict(R_d=np.eye(3), xd_d=rng.normal(size=6), xdd_d=rng.normal(size=6))
        soft = ctrl.torque(q, qd, x_d, [50.0, 50.0, 50.0], q_d=arm.home, **common)
        stiff = ctrl.torque(
            q,
            qd,
            x_d,
            [2000.0, 500.0, 900.0],
            q_d=arm.home + 0.4,
            qd_d=np.ones(7),
            qdd_d=rng.normal(size=7),
            **common,
        )
        d_tau = stiff - soft
        assert np.abs(d_tau).max() > 0.1
        acc = arm.jacobian(q) @ np.linalg.solve(arm.mass_matrix(q), d_tau)
        assert np.abs(acc).max() <= 1e-9


def test_task_acceleration_is_exact_in_the_model(arm, rng):
    """Eq. 23 with τ = M q̈ + n: the flange accelerates at ẍ_c of Eq. 24."""
    ctrl = NullSpaceImpedance(arm, task_stiffness=[300.0, 100.0], task_damping=[35.0, 20.0])
    q = arm.home + rng.normal(scale=0.2, size=7)
    qd = rng.normal(scale=0.5, size=7)
    x_d, R_d = np.array([-0.5, -0.3, 0.3]), np.eye(3)
    xd_d, xdd_d = rng.normal(size=6), rng.normal(size=6)
    tau = ctrl.torque(q, qd, x_d, [100.0] * 3, R_d=R_d, xd_d=xd_d, xdd_d=xdd_d)
    x, R = arm.forward_kinematics(q)
    J = arm.jacobian(q)
    e = np.concatenate([x_d - x, orientation_error(R_d, R)])
    K, D = np.diag([300.0] * 3 + [100.0] * 3), np.diag([35.0] * 3 + [20.0] * 3)
    expected = xdd_d + D @ (xd_d - J @ qd) + K @ e
    acc = J @ np.linalg.solve(arm.mass_matrix(q), tau - arm.bias(q, qd))
    acc += arm.jacobian_dot_qdot(q, qd)
    np.testing.assert_allclose(acc, expected, atol=1e-8)
    # A measured external torque on the robot is compensated: the task stays exact under it.
    tau_ext = rng.normal(scale=3.0, size=7)
    tau = ctrl.torque(q, qd, x_d, [100.0] * 3, R_d=R_d, xd_d=xd_d, xdd_d=xdd_d, tau_ext=tau_ext)
    acc = J @ np.linalg.solve(arm.mass_matrix(q), tau + tau_ext - arm.bias(q, qd))
    np.testing.assert_allclose(acc + arm.jacobian_dot_qdot(q, qd), expected, atol=1e-8)


@pytest.mark.parametrize("measured", [True, False])
def test_elbow_yields_in_proportion_to_the_inverse_stiffness_while_the_task_holds(measured):
    arm = MujocoArm.lwr4()
    u = self_motion_direction(arm, arm.home)
    f = 5.0 * u  # a constant push on the elbow, in the direction it can yield
    yields = {}
    for k in (250.0, 1000.0):
        arm.reset()
        ctrl = NullSpaceImpedance(arm)
        x0 = arm.forward_kinematics(arm.q)[0]
        p0 = arm.forward_kinematics(arm.q, "elbow")[0]
        arm.apply_wrench("elbow", f, duration=2.0)
        worst = 0.0
        for _ in range(2000):
            tau_ext = arm.jacobian(arm.q, "elbow")[:3].T @ f if measured else None
            arm.step(ctrl.torque(arm.q, arm.qd, x0, [k, k, k], tau_ext=tau_ext))
            worst = max(worst, np.linalg.norm(arm.forward_kinematics(arm.q)[0] - x0))
        assert worst < (2e-4 if measured else 1e-3)
        dp = arm.forward_kinematics(arm.q, "elbow")[0] - p0
        yields[k] = float(dp @ u)
        np.testing.assert_allclose(yields[k], 5.0 / k, rtol=0.05)  # |f| / k along u
    assert yields[250.0] / yields[1000.0] == pytest.approx(4.0, rel=0.05)


def test_body_stiffness_can_change_every_step_and_be_zero(arm):
    arm.reset()
    ctrl = NullSpaceImpedance(arm)
    x0 = arm.forward_kinematics(arm.q)[0]
    for i in range(200):
        k = max(0.0, 300.0 - 2.0 * i)  # PoWER may drive the stiffness to zero (Eq. 28)
        arm.step(ctrl.torque(arm.q, arm.qd, x0, [k, 0.5 * k, k]))
    assert np.linalg.norm(arm.forward_kinematics(arm.q)[0] - x0) < 1e-4
    assert ctrl.n_refused == 0


def test_bad_inputs_are_refused(arm):
    ctrl = NullSpaceImpedance(arm)
    x0 = arm.forward_kinematics(arm.q)[0]
    with pytest.raises(ValueError, match="K_ns: expected a positive semi-definite"):
        ctrl.torque(arm.q, arm.qd, x0, [100.0, -1.0, 100.0])
    with pytest.raises(ValueError, match="K_ns: expected"):
        ctrl.torque(arm.q, arm.qd, x0, np.eye(2))
    with pytest.raises(ValueError, match="R_d"):
        ctrl.torque(arm.q, arm.qd, x0, [1.0] * 3, R_d=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="xd_d"):
        ctrl.torque(arm.q, arm.qd, x0, [1.0] * 3, xd_d=np.zeros(4))
    with pytest.raises(ValueError, match="task_stiffness"):
        NullSpaceImpedance(arm, task_stiffness=-1.0)
    with pytest.raises(ValueError, match="inverse"):
        NullSpaceImpedance(arm, inverse="transpose")
    with pytest.warns(RuntimeWarning, match="refused"):
        tau = ctrl.torque(arm.q, arm.qd, x0, [np.nan, 1.0, 1.0])
    assert np.all(np.isfinite(tau)) and ctrl.n_refused == 1


class _ProtocolOnly:
    """The arm seen through the RobotModel protocol alone (no ``point_velocities``)."""

    def __init__(self, arm):
        self._arm = arm
        self.n_joints, self.dt = arm.n_joints, arm.dt

    def __getattr__(self, name):
        if name in ("point_velocities", "dynamics"):
            raise AttributeError(name)
        return getattr(self._arm, name)


def test_prepared_posture_targets_are_the_per_tick_ones_bit_for_bit(arm, rng):
    """`prepare_posture` computes p(q_d), J_p(q_d) q̇_d of a known reference in one pass: the
    ticks read exactly what they would have computed, through the fast path or without it."""
    q_d = arm.home + rng.normal(0.0, 0.2, (40, arm.n_joints))
    qd_d = rng.normal(0.0, 0.5, (40, arm.n_joints))
    expected = []
    for robot in (arm, _ProtocolOnly(arm)):
        ctrl = NullSpaceImpedance(robot)
        ctrl.prepare_posture(q_d, qd_d)
        assert len(ctrl._pd_table) == (40 if robot is arm else 0)
        rows = list(zip(q_d, qd_d, strict=True))
        got = [tuple(np.copy(a) for a in ctrl._body_target(q, v)) for q, v in rows]
        fresh = NullSpaceImpedance(robot)  # nothing prepared: computed tick by tick
        want = [tuple(np.copy(a) for a in fresh._body_target(q, v)) for q, v in rows]
        for (p, pv), (p0, pv0) in zip(got, want, strict=True):
            assert np.array_equal(p, p0) and np.array_equal(pv, pv0)
        expected.append(want)
    for (p, pv), (p0, pv0) in zip(*expected, strict=True):  # the protocol's own numbers
        assert np.array_equal(p, p0) and np.array_equal(pv, pv0)
    ctrl = NullSpaceImpedance(arm)
    with pytest.raises(ValueError, match="qd_d"):
        ctrl.prepare_posture(q_d, qd_d[:5])
