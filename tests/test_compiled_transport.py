"""The compiled transport on the arm (issue 21, item 5) computes what its equations say.

The operational-space law (``law_kernel.operational_space``), the scene's grasps and wrist
sensor (``sim/arm_transport_kernel.py``) and the scene's reads (``ArmTransportWorld.dynamics``)
are checked against the equations evaluated here in NumPy, on the single queries.
"""

from __future__ import annotations

import numpy as np
import pytest

from compliant.control import OperationalSpace
from compliant.control.robot import orientation_error
from compliant.sim import MujocoArm
from compliant.sim.arm_transport import (
    GRASP_TILT_DAMPING,
    GRASP_TILT_STIFFNESS,
    ArmTransportWorld,
)
from compliant.sim.transport import Pose, TransportScene


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


@pytest.fixture(scope="module")
def world() -> ArmTransportWorld:
    return ArmTransportWorld(TransportScene())


def khatib(arm, q, qd, a, R_d, k_r, d_r, k_p, d_p, posture, lam=0.0, h=None):
    """Khatib's law in NumPy: τ = Jᵀ(Λ(a − J̇q̇) − h) + n + (I − JᵀΛJM⁻¹) M(k_p(q_p − q) − d_p q̇)."""
    J, M = arm.jacobian(q), arm.mass_matrix(q)
    a = np.asarray(a, dtype=float)
    if a.shape == (3,):
        R = arm.forward_kinematics(q)[1]
        w = (J @ qd)[3:]
        a = np.concatenate([a, k_r * orientation_error(R_d, R) - d_r * w])
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T + lam * np.eye(6))
    tp = M @ (k_p * (posture - q) - d_p * qd)
    F = Lam @ (a - arm.jacobian_dot_qdot(q, qd))
    if h is not None:
        F[: len(h)] -= h
    return J.T @ F + arm.bias(q, qd) + tp - J.T @ Lam @ J @ Minv @ tp


@pytest.mark.parametrize("dim", [3, 6])
def test_operational_space_law_is_khatibs(arm, rng, dim):
    posture = arm.home + 0.3
    for lam in (0.0, 0.05):
        q, qd = arm.home + rng.normal(scale=0.2, size=7), rng.normal(scale=0.5, size=7)
        a, h = rng.normal(size=dim), rng.normal(size=6)
        osc = OperationalSpace(
            arm,
            orientation=np.eye(3),
            rotational_stiffness=300.0,
            rotational_damping=30.0,
            posture_stiffness=20.0,
            posture_damping=8.0,
            posture=posture,
            singular_damping=lam,
        )
        want = khatib(arm, q, qd, a, np.eye(3), 300.0, 30.0, 20.0, 8.0, posture, lam, h)
        got = osc.torque(q, qd, a, wrench=h)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_operational_space_latches_posture_and_orientation_at_the_first_command(arm, rng):
    q, qd = arm.home + rng.normal(scale=0.2, size=7), np.zeros(7)
    osc = OperationalSpace(arm)
    tau = osc.torque(q, qd, np.zeros(3))
    R = arm.forward_kinematics(q)[1]
    np.testing.assert_array_equal(osc.posture, q)
    np.testing.assert_array_equal(osc.orientation, R)
    want = khatib(arm, q, qd, np.zeros(3), R, 400.0, 40.0, 25.0, 10.0, q)
    np.testing.assert_allclose(tau, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_operational_space_refuses_a_non_finite_command(arm):
    osc = OperationalSpace(arm)
    with pytest.warns(RuntimeWarning, match="refused"):
        tau = osc.torque(arm.home, np.zeros(7), np.array([np.nan, 0.0, 0.0]))
    assert np.isfinite(tau).all() and osc.n_refused == 1


def _carrying(world):
    """The world with both grasps closed on an object held off the table, moving."""
    scene = world.scene
    start = Pose(np.array([0.6, -0.05, 0.0]), 0.2)
    x0 = start.position + scene.handle_offset * np.array([-np.cos(0.2), -np.sin(0.2), 0.0])
    q0 = world.hand_configuration(x0)
    partner = start.position + scene.handle_offset * np.array([np.cos(0.2), np.sin(0.2), 0.0])
    world.reset(q0, start, partner)
    world.update_grasps(True)
    assert world.closed == [True, True]
    rng = np.random.default_rng(3)
    for _ in range(30):
        world.step(world.data.qfrc_bias[:7] + rng.normal(scale=3.0, size=7), rng.normal(size=3))
    return world


def test_dynamics_reads_what_the_single_queries_give(world):
    _carrying(world)
    for frame in ("grip", "flange", "elbow"):
        x, R, J, M, n = world.dynamics(world.q, world.qd, frame)
        x1, R1 = world.forward_kinematics(world.q, frame)
        np.testing.assert_array_equal(x, x1)
        np.testing.assert_array_equal(R, R1)
        np.testing.assert_array_equal(J, world.jacobian(world.q, frame))
        np.testing.assert_array_equal(M, world.mass_matrix(world.q))
        np.testing.assert_array_equal(n, world.bias(world.q, world.qd))
    q, qd = world.q + 0.1, world.qd + 0.2  # elsewhere: the scratch data
    x, R, J, M, n = world.dynamics(q, qd, "grip")
    np.testing.assert_array_equal(J, world.jacobian(q, "grip"))
    np.testing.assert_array_equal(M, world.mass_matrix(q))
    np.testing.assert_array_equal(n, world.bias(q, qd))


def test_grasp_wrenches_are_the_spring_dampers_of_both_grasps(world):
    """xfrc_applied of the tool, the partner's hand and the object: each grasp's force
    k (a − x) + c (ȧ − ẋ) on its hand at the hand, its opposite on the object at the anchor,
    and the tilt spring–damper about the object's horizontal axes."""
    _carrying(world)
    d, sc = world.data, world.scene
    R = d.xmat[world._object].reshape(3, 3)
    p, v = d.xpos[world._object], d.qvel[world._ov : world._ov + 3]
    w = R @ d.qvel[world._ov + 3 : world._ov + 6]
    z = R[:, 2]
    vel = world._grip_velocity().copy()
    flange_z = d.site_xmat[world._flange].reshape(3, 3)[:, 2]
    partner = d.qpos[world._pq : world._pq + 3], d.qvel[world._pv : world._pv + 3]
    hands = [
        (d.site_xpos[world._grip], vel[3:], vel[:3], -flange_z, world._tool),
        (*partner, np.zeros(3), np.array([0.0, 0.0, 1.0]), world._partner),
    ]
    want = np.zeros_like(d.xfrc_applied)
    forces = []
    for j, (hand, hand_v, hand_w, up, body) in enumerate(hands):
        r = R @ world._anchor[j]
        force = sc.grasp_stiffness * (p + r - hand) + sc.grasp_damping * (
            v + np.cross(w, r) - hand_v
        )
        rel = (hand_w - w) - ((hand_w - w) @ z) * z
        tilt = GRASP_TILT_STIFFNESS * np.cross(z, up) + GRASP_TILT_DAMPING * rel
        want[body, :3] += force
        want[body, 3:] += np.cross(hand - d.xipos[body], force) - tilt
        want[world._object, :3] -= force
        want[world._object, 3:] += np.cross(r, -force) + tilt
        forces.append(force)
    world._apply_grasps()
    scale = np.abs(want).max()
    np.testing.assert_allclose(d.xfrc_applied, want, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(world.robot_grasp_force, forces[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(world.partner_grasp_force, forces[1], rtol=1e-12, atol=1e-12)
    assert np.abs(forces[0]).max() > 0.1 and np.abs(forces[1]).max() > 0.1  # not vacuous


def test_wrist_wrench_is_the_sensor_rotated_to_the_world_about_the_grip(world):
    _carrying(world)
    d, m = world.data, world.model
    R = d.site_xmat[world._flange].reshape(3, 3)
    fa, ta = world._f_adr, world._t_adr
    force = -(R @ d.sensordata[fa : fa + 3]) - world._tool_mass * m.opt.gravity
    torque = -(R @ d.sensordata[ta : ta + 3])
    np.testing.assert_allclose(world.wrist_wrench(), np.r_[force, torque], rtol=1e-12, atol=1e-12)
    lever = d.site_xpos[world._grip] - d.site_xpos[world._flange]
    about_grip = np.r_[force, torque - np.cross(lever, force)]
    np.testing.assert_allclose(world.wrist_wrench("grip"), about_grip, rtol=1e-12, atol=1e-12)
    assert np.abs(force).max() > 0.1
    with pytest.raises(ValueError, match="about"):
        world.wrist_wrench("elbow")
