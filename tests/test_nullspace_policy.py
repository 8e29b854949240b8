"""The null-space skill's per-tick policy (compliant.policies.nullspace): its schedules."""

from __future__ import annotations

import numpy as np
import pytest

from compliant.control import NullSpaceImpedance
from compliant.models.dmp import DMP, StiffnessSystem
from compliant.policies.nullspace import NullspacePolicy
from compliant.sim import MujocoArm

HORIZON, DT = 1.0, 0.002  # s
K_MIN, K_MAX, K0 = 20.0, 1000.0, 600.0  # N/m


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


def make_policy(arm, rng, horizon=HORIZON, theta_sti=None):
    t = np.linspace(0.0, HORIZON, 501)
    s = np.clip(t / HORIZON, 0.0, 1.0)
    x0 = arm.forward_kinematics(arm.home)[0]
    path = x0 + 0.1 * (s**3 * (10 - 15 * s + 6 * s**2))[:, None] * np.array([0.0, 1.0, 0.0])
    task = DMP(n_dims=3, n_basis=20).imitate(t, path)
    knots = np.linspace(0.0, HORIZON, 11)
    q_knots = arm.home + 0.1 * np.sin(np.pi * knots)[:, None] * rng.normal(size=7)
    stiffness = StiffnessSystem(3, 6, 20.0, K_MIN, K_MAX)
    if theta_sti is None:
        theta_sti = rng.normal(scale=300.0, size=(3, 6))
    policy = NullspacePolicy(
        NullSpaceImpedance(arm),
        task,
        knots,
        q_knots,
        stiffness,
        theta_sti,
        K0,
        arm.forward_kinematics(arm.home)[1],
        DT,
        horizon,
    )
    return policy, knots, q_knots


def test_nullspace_policy_joint_reference_passes_the_knots_and_starts_and_ends_at_rest(arm, rng):
    policy, knots, q_knots = make_policy(arm, rng)
    at_knots = np.round(knots / DT).astype(int)
    np.testing.assert_allclose(policy.q_d[at_knots], q_knots, atol=1e-12)
    np.testing.assert_allclose(policy.qd_d[[0, -1]], 0.0, atol=1e-12)  # clamped spline


def test_nullspace_policy_stiffness_stays_in_range_even_for_extreme_weights(arm, rng):
    policy, _, _ = make_policy(arm, rng, theta_sti=np.full((3, 6), 1e6))
    assert policy.K.shape == (policy.n_steps + 1, 3)
    assert policy.K.min() >= K_MIN and policy.K.max() <= K_MAX
    assert policy.K[-1].min() > 0.99 * K_MAX  # the weights do drive it to the upper bound
    np.testing.assert_allclose(policy.K[0], K0)


def test_nullspace_policy_command_at_a_tick_is_the_controller_torque_of_that_tick(arm, rng):
    policy, _, _ = make_policy(arm, rng)
    policy.reset()
    i = policy.n_steps // 3
    q, qd = arm.home + 0.01, np.zeros(7)
    expected = NullSpaceImpedance(arm)
    expected.reset(orientation=policy.orientation)
    tau = expected.torque(
        q,
        qd,
        policy.x_d[i],
        policy.K[i],
        xd_d=policy.xd_d[i],
        xdd_d=policy.xdd_d[i],
        q_d=policy.q_d[i],
        qd_d=policy.qd_d[i],
        qdd_d=policy.qdd_d[i],
    )
    np.testing.assert_array_equal(policy.torque(i, q, qd), tau)


def test_nullspace_policy_refuses_a_horizon_other_than_the_task_dmp_duration(arm, rng):
    with pytest.raises(ValueError, match="horizon"):
        make_policy(arm, rng, horizon=0.5 * HORIZON)


def test_nullspace_policy_names_a_bad_argument(arm, rng):
    policy, knots, q_knots = make_policy(arm, rng)
    with pytest.raises(TypeError, match="controller"):
        NullspacePolicy("ctrl", None, knots, q_knots, None, None, K0, np.eye(3), DT, HORIZON)
    with pytest.raises(ValueError, match="q_knots"):
        NullspacePolicy(
            policy.controller,
            DMP(n_dims=3, n_basis=5).imitate(np.linspace(0, 1, 11), np.zeros((11, 3))),
            knots,
            q_knots[:, :6],
            StiffnessSystem(3, 6, 20.0, K_MIN, K_MAX),
            np.zeros((3, 6)),
            K0,
            np.eye(3),
            DT,
            HORIZON,
        )
