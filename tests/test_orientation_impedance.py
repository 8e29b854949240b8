"""The Cartesian impedance tracks a moving orientation with a full, varying K_R (issue 22 §4).

The compiled law against the equations in NumPy, the rotational wrench against SciPy's rotation
vector up to π, the LWR4+ following a QuaternionDMP's turn (and the controls that fail to), the
energy tank paying a K_R schedule, and the refusals of bad rotational targets.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant import QuaternionDMP
from compliant.control import CartesianImpedance, rotation_matrix
from compliant.control.energy_tank import EnergyTank, TankedImpedance
from compliant.control.robot import orientation_error
from compliant.gains.passivity import largest_rise, pose_energy_excess
from compliant.manifolds import quat_exp, quat_from_matrix, quat_multiply, quat_to_matrix
from compliant.sim import MujocoArm
from compliant.sim.arm import REPORT_START, TOOL_DOWN
from compliant.sim.passivity import EXCESS_TOLERANCE
from compliant.sim.pose_tracking import pose_reference, track_pose


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


def _spd(rng, scale):
    V = rotation_matrix(rng.normal(size=3), rng.uniform(0.0, np.pi))
    return V @ np.diag(scale * rng.uniform(0.3, 1.0, 3)) @ V.T


def _reference_torque(ctrl, arm, q, qd, x_d, xd_d, K, D, R_d, omega_d, K_R, D_R, domega_d):
    """Eq. 21–22 with a moving orientation, in NumPy on the arm's single queries:
    F = [K (x_d − x) + D (ẋ_d − v); K_R log(R_d Rᵀ) + D_R (ω_d − ω)],
    τ = Jᵀ (F − F0 + Λ [0; ω̇_d]) + n + τ0 with the dynamically consistent projection of the
    posture torque τ0 and Λ = (J M⁻¹ Jᵀ)⁻¹."""
    x, R = arm.forward_kinematics(q)
    J, M, n = arm.jacobian(q), arm.mass_matrix(q), arm.bias(q, qd)
    v = J @ qd
    e = Rotation.from_matrix(R_d @ R.T).as_rotvec()
    F = np.concatenate([K @ (x_d - x) + D @ (xd_d - v[:3]), K_R @ e + D_R @ (omega_d - v[3:])])
    tau0 = ctrl.k_ns * (ctrl.posture - q) - ctrl.d_ns * qd
    Mi = np.linalg.inv(M)
    F0 = np.linalg.lstsq(J @ Mi @ J.T, J @ Mi @ tau0, rcond=1e-12)[0]
    F_ff = np.linalg.inv(J @ Mi @ J.T) @ np.concatenate([np.zeros(3), domega_d])
    return J.T @ (F - F0 + F_ff) + n + tau0, F


def test_compiled_law_is_eq_21_22_with_a_full_K_R_and_a_moving_quaternion(arm, rng):
    ctrl = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home + 0.2)
    for i in range(6):
        q = arm.home + rng.normal(scale=0.2, size=7)
        qd = rng.normal(scale=0.5, size=7)
        x_d, xd_d = REPORT_START + rng.normal(scale=0.02, size=3), rng.normal(scale=0.1, size=3)
        K, D = _spd(rng, 400.0), _spd(rng, 40.0)
        # q_d(t) turning away from the tool-down pose by up to 2.5 rad, either sign.
        turn = rotation_matrix(rng.normal(size=3), 0.5 * i)
        quat_d = (-1.0) ** i * quat_from_matrix(turn @ TOOL_DOWN)
        omega_d, K_R, D_R = rng.normal(size=3), _spd(rng, 60.0), _spd(rng, 3.0)
        # ω̇_d on every other tick (its feed-forward), none on the others.
        domega_d = rng.normal(size=3) if i % 2 else None
        rot = {"omega_d": omega_d, "K_R": K_R, "D_R": D_R, "domega_d": domega_d}
        tau = ctrl.torque(q, qd, x_d, xd_d, K, D, quat_d=quat_d, **rot)
        R_d = quat_to_matrix(quat_d)
        expected, F = _reference_torque(
            ctrl,
            arm,
            q,
            qd,
            x_d,
            xd_d,
            K,
            D,
            R_d,
            omega_d,
            K_R,
            D_R,
            np.zeros(3) if domega_d is None else domega_d,
        )
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ctrl.last_wrench, F, rtol=1e-9, atol=1e-9)  # no feed-forward
        # The same target as a rotation matrix.
        again = ctrl.torque(q, qd, x_d, xd_d, K, D, R_d=R_d, **rot)
        np.testing.assert_allclose(again, tau, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("angle", [0.0, 0.3, 1.6, 3.0, np.pi - 1e-7, np.pi])
def test_rotational_wrench_is_K_R_times_the_exact_rotation_vector(arm, rng, angle):
    q, qd = arm.home + 0.1, np.zeros(7)
    R = arm.forward_kinematics(q)[1]
    axis = np.array([0.2, -0.7, 0.4]) / np.linalg.norm([0.2, -0.7, 0.4])
    R_d = rotation_matrix(axis, angle) @ R
    K_R = _spd(rng, 80.0)
    ctrl = CartesianImpedance(arm, nullspace_stiffness=0.0, nullspace_damping=0.0, posture=q)
    ctrl.orientation = R  # held elsewhere: the tick's R_d must be the one used
    x = arm.forward_kinematics(q)[0]
    I3 = np.eye(3)
    ctrl.torque(q, qd, x, np.zeros(3), I3, I3, R_d=R_d, K_R=K_R, D_R=np.zeros((3, 3)))
    e = ctrl.last_orientation_error
    np.testing.assert_allclose(np.linalg.norm(e), angle, atol=1e-9)
    if angle < np.pi:  # the axis (and so the sign) is defined
        np.testing.assert_allclose(e, angle * axis, atol=1e-8)
        np.testing.assert_allclose(e, Rotation.from_matrix(R_d @ R.T).as_rotvec(), atol=1e-8)
    else:  # θ = π: ±axis, both the same rotation
        assert min(np.abs(e - np.pi * axis).max(), np.abs(e + np.pi * axis).max()) < 1e-8
    np.testing.assert_allclose(ctrl.last_wrench[3:], K_R @ e, rtol=1e-12, atol=1e-12)


def test_a_tick_without_targets_is_the_held_orientation_law_bit_for_bit(arm, rng):
    q, qd = arm.home + 0.05, rng.normal(scale=0.3, size=7)
    args = (q, qd, REPORT_START, np.zeros(3), 300.0 * np.eye(3), 30.0 * np.eye(3))

    def fresh():
        return CartesianImpedance(arm, rotational_stiffness=[30.0, 50.0, 70.0], posture=arm.home)

    held = fresh().torque(*args)
    ctrl = fresh()
    ctrl.torque(*args, quat_d=quat_from_matrix(TOOL_DOWN), omega_d=np.ones(3), K_R=np.eye(3))
    np.testing.assert_array_equal(ctrl.torque(*args), held)  # omitted: the held values again
    same = ctrl.torque(*args, R_d=ctrl.orientation, omega_d=np.zeros(3), K_R=ctrl.K_r, D_R=ctrl.D_r)
    np.testing.assert_array_equal(same, held)


# --------------------------------------------------------------------------- on the arm
def _turning_reference(angle_deg=50.0, duration=2.5, feedforward=False):
    """A QuaternionDMP taught a minimum-jerk turn of ``angle_deg`` about a tilted axis from the
    tool-down pose, rolled out at 1 ms, beside a held position (with its ω̇ to feed forward)."""
    t = np.linspace(0.0, duration, 251)
    s = t / duration
    angle = np.deg2rad(angle_deg) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    axis = np.array([0.3, -0.4, 1.0]) / np.linalg.norm([0.3, -0.4, 1.0])
    Q = quat_multiply(quat_exp(angle[:, None] * axis), quat_from_matrix(TOOL_DOWN))
    tt, QQ, omega, domega = QuaternionDMP(n_basis=30).imitate(t, Q).rollout(dt=0.001)
    X = np.tile(REPORT_START, (len(tt), 1))
    return pose_reference(tt, X, QQ, omega=omega, domega=domega if feedforward else None)


def test_a_coarse_reference_is_resampled_along_the_geodesic_at_the_ticks():
    from compliant.sim.pose_tracking import _resample

    t = np.array([0.0, 0.01, 0.02])
    Q = quat_exp(np.outer([0.0, 0.4, 1.0], [0.0, 0.0, 1.0]))  # about z: 0, 0.4, 1.0 rad
    Q[1] *= -1.0  # a sign flip: the same rotation
    ref = pose_reference(t, np.outer(t, [1.0, 0.0, 0.0]), Q, K_R=np.ones((3, 1, 1)) * np.eye(3))
    n, X, V, QQ, (W, dW), _, KR = _resample(ref, 0.001, hold=0.003)
    assert dW is None
    assert n == 23
    angle = 2.0 * np.arctan2(QQ[:, 3], QQ[:, 0])  # the turn about z at each tick
    expected = np.interp(np.minimum(np.arange(24) * 1e-3, 0.02), t, [0.0, 0.4, 1.0])
    np.testing.assert_allclose(angle, expected, atol=1e-12)
    np.testing.assert_allclose(X[:21, 0], np.arange(21) * 1e-3, atol=1e-15)
    np.testing.assert_array_equal(W[21:], 0.0)  # the hold is at rest
    np.testing.assert_array_equal(V[21:], 0.0)
    assert KR.shape == (24, 3, 3)


#: Orientation-error bound of the tracking claim [rad] (0.57°): the lag of an impedance
#: without feed-forward of ω̇_d is about Λ_R ω̇_d / K_R ≈ 0.02 kg m² · 0.95 rad/s² / 50 N m/rad
#: = 0.4 mrad, and the measured largest error is 2.1 mrad (K = 500 N/m, K_R = 50 N m/rad,
#: D_R = 2 N m s/rad, a 50° turn in 2.5 s); 0.01 rad leaves a factor of 5 for the coupling
#: with the translational impedance, and is 1% of the turn.
ORIENTATION_BOUND = 0.01  # rad


def test_flange_tracks_a_quaternion_dmp_turn_and_the_controls_do_not(arm):
    ref = _turning_reference()
    assert (
        np.rad2deg(
            np.linalg.norm(
                orientation_error(quat_to_matrix(ref.quat[-1]), quat_to_matrix(ref.quat[0]))
            )
        )
        > 45.0
    )
    run = track_pose(arm, ref, hold=0.2)
    assert not run.failed, run.failure
    assert run.orientation_error.max() < ORIENTATION_BOUND
    assert run.position_error.max() < 0.005
    # Today's law, holding the first orientation, and a law with no rotational stiffness
    # (its damping still pulls towards ω_d) both miss the turn by far more than the bound.
    held = track_pose(arm, ref, hold=0.2, track_orientation=False)
    free = track_pose(arm, ref, hold=0.2, K_R=np.zeros((3, 3)), D_R=2.0)
    for control in (held, free):
        assert not control.failed
        assert control.orientation_error.max() > 5 * ORIENTATION_BOUND


def test_the_angular_acceleration_fed_forward_shrinks_the_lag_of_a_fast_turn(arm):
    # 60° in 1 s (ω̇ up to 2.3 rad/s²): measured 8.4 mrad and 6.7 mm without the feed-forward,
    # 5.9 mrad and 3.3 mm with it.
    plain = track_pose(arm, _turning_reference(60.0, 1.0), hold=0.2)
    fed = track_pose(arm, _turning_reference(60.0, 1.0, feedforward=True), hold=0.2)
    assert not plain.failed and not fed.failed
    assert fed.orientation_error.max() < 0.8 * plain.orientation_error.max()
    assert fed.position_error.max() < 0.6 * plain.position_error.max()


def _pumping_reference(duration=1.0):
    """A held pose 0.35 rad away from the start orientation, with K_R switching between 10 and
    80 N m/rad at 3 Hz: raised while the flange is off its target, which creates energy."""
    t = np.arange(0.0, duration + 1e-9, 0.001)
    R_goal = rotation_matrix([1.0, 0.5, 0.2], 0.35) @ TOOL_DOWN
    k = 10.0 + 70.0 * (np.sin(2 * np.pi * 3.0 * t) > 0.0)
    n = len(t)
    return pose_reference(
        t,
        np.tile(REPORT_START, (n, 1)),
        np.tile(quat_from_matrix(R_goal), (n, 1)),
        omega=np.zeros((n, 3)),
        K_R=k[:, None, None] * np.eye(3),
    )


def test_tank_pays_for_a_rotational_stiffness_schedule(arm):
    ref = _pumping_reference()
    q0 = arm.inverse_kinematics(REPORT_START, TOOL_DOWN)
    bare = track_pose(arm, ref, q0=q0, D_R=2.0)
    tank = EnergyTank(500.0, rotational_stiffness_floor=10.0)
    paid = track_pose(arm, ref, q0=q0, D_R=2.0, tank=tank)
    assert not bare.failed and not paid.failed
    assert bare.energy_excess > 50 * EXCESS_TOLERANCE  # measured 4.3 J
    assert paid.energy_excess < EXCESS_TOLERANCE
    assert paid.tank_record["refused_ticks"] > 0
    assert np.any(paid.rotational_stiffness[:, 0, 0] == 80.0)  # some rises were paid
    # A tank that pays the translation only cannot stand in front of this schedule.
    with pytest.raises(ValueError, match="K_R"):
        track_pose(arm, ref, q0=q0, D_R=2.0, tank=EnergyTank(500.0))


# ------------------------------------------------------------------------- the tank
def test_step_pose_pays_the_rotational_jump_and_falls_back_to_both_floors():
    I3 = np.eye(3)
    tank = EnergyTank(100.0, energy_initial=0.9, rotational_stiffness_floor=5.0)
    rot = np.array([0.2, 0.0, -0.1])
    K, _, K_R, _ = tank.step_pose(
        np.zeros(3), np.zeros(3), 100 * I3, I3, rot, np.zeros(3), 25.0 * I3, I3
    )
    np.testing.assert_array_equal(K_R, 25.0 * I3)
    assert tank.energy == pytest.approx(0.9 - 0.5 * 20.0 * rot @ rot, rel=1e-12)
    # A rise the tank cannot pay: both stiffnesses fall back to their floors, refunded.
    before = tank.energy
    K, _, K_R, _ = tank.step_pose(
        np.full(3, 0.1), np.zeros(3), 2000 * I3, I3, rot, np.zeros(3), 2000.0 * I3, I3
    )
    np.testing.assert_array_equal(K, 100 * I3)
    np.testing.assert_array_equal(K_R, 5.0 * I3)
    assert tank.n_refused == 1
    assert tank.energy == pytest.approx(before + 0.5 * 20.0 * rot @ rot, rel=1e-12)
    # The rotational damper's work over the error's displacement fills the tank.
    before = tank.energy
    tank.step_pose(
        np.full(3, 0.1), np.zeros(3), 100 * I3, I3, rot, np.array([1.0, 0, 0]), 5.0 * I3, 3.0 * I3
    )
    tank.step_pose(
        np.full(3, 0.1),
        np.zeros(3),
        100 * I3,
        I3,
        rot + [0.01, 0, 0],
        np.zeros(3),
        5.0 * I3,
        3.0 * I3,
    )
    assert tank.energy == pytest.approx(before + tank.fill_fraction * 0.01 * 3.0, rel=1e-9)
    with pytest.raises(ValueError, match="K_R − rotational_stiffness_floor"):
        tank.step_pose(np.zeros(3), np.zeros(3), 100 * I3, I3, rot, np.zeros(3), I3, I3)
    with pytest.raises(ValueError, match="rotational_stiffness_floor"):
        EnergyTank(100.0).step_pose(np.zeros(3), np.zeros(3), 100 * I3, I3, rot, rot, I3, I3)


def test_tanked_impedance_pays_K_R_from_the_tank_or_applies_the_floor(arm, rng):
    q, qd = arm.home + rng.normal(scale=0.05, size=7), rng.normal(scale=0.2, size=7)
    x, R = arm.forward_kinematics(q)
    R_d = rotation_matrix([0.0, 1.0, 1.0], 0.15) @ R  # ½ ẽᵀ (K_R − 10) ẽ ≈ 0.6 J to pay
    omega_d = np.array([0.1, 0.0, -0.2])
    K, D, D_R = 200.0 * np.eye(3), 20.0 * np.eye(3), 2.0 * np.eye(3)
    K_R = np.diag([40.0, 60.0, 80.0])
    rot_err = -orientation_error(R_d, R)
    args = (q, qd, x, np.zeros(3), K, D)

    def tanked(energy):
        tank = EnergyTank(
            200.0, energy_max=2.0, energy_initial=energy, rotational_stiffness_floor=10.0
        )
        return TankedImpedance(CartesianImpedance(arm, posture=arm.home), tank)

    def law(K_R_applied):
        return CartesianImpedance(arm, posture=arm.home).torque(
            *args, R_d=R_d, omega_d=omega_d, K_R=K_R_applied, D_R=D_R
        )

    rich = tanked(2.0)
    tau = rich.torque(*args, R_d=R_d, omega_d=omega_d, K_R=K_R, D_R=D_R)
    np.testing.assert_allclose(tau, law(K_R), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rich.last_rotation_error, rot_err, atol=1e-12)
    cost = 0.5 * rot_err @ (K_R - 10.0 * np.eye(3)) @ rot_err
    assert rich.tank.energy == pytest.approx(2.0 - cost, rel=1e-12)
    poor = tanked(0.01)  # an empty tank: the floor's torque, nothing drawn
    tau = poor.torque(*args, R_d=R_d, omega_d=omega_d, K_R=K_R, D_R=D_R)
    np.testing.assert_allclose(tau, law(10.0 * np.eye(3)), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(poor.last_rotational_stiffness, 10.0 * np.eye(3))
    assert poor.tank.n_refused == 1 and poor.tank.energy == 0.01


def test_pose_energy_excess_shows_a_rotational_rise_and_not_a_constant_spring():
    # ẽ turning out and back by 1 rad at constant K_R: the spring returns what it stored (up
    # to the sampling's ½ Δẽᵀ K Δẽ a step); the same path with K_R doubled at the far end
    # creates ½ ẽᵀ ΔK ẽ.
    s = np.concatenate([np.linspace(0.0, 1.0, 5001), np.linspace(1.0, 0.0, 5001)[1:]])
    rot = s[:, None] * np.array([0.0, 0.6, 0.8])
    zeros = np.zeros_like(rot)
    for K_R, expected in (
        (np.full(len(s), 40.0), 0.0),
        (np.where(np.arange(len(s)) >= 5000, 80.0, 40.0), 20.0),
    ):
        KR = K_R[:, None, None] * np.eye(3)
        torque = -np.einsum("tij,tj->ti", KR[:-1], rot[:-1])
        wrench = np.hstack([np.zeros((len(s) - 1, 3)), torque])
        E = pose_energy_excess(zeros, rot, wrench, np.zeros_like(KR), KR)
        # The sampled spring's ½ Δẽᵀ K_R Δẽ over 10⁴ steps of 2e-4 rad: at most 0.016 J.
        assert largest_rise(E) == pytest.approx(expected, abs=0.02)


# -------------------------------------------------------------------------- bad input
def test_bad_rotational_targets_are_refused_naming_the_argument(arm):
    q, qd = arm.home.copy(), np.zeros(7)
    x = arm.forward_kinematics(q)[0]
    args = (q, qd, x, np.zeros(3), 300.0 * np.eye(3), 30.0 * np.eye(3))
    for name, value in (
        ("quat_d", [np.nan, 0, 0, 1.0]),
        ("R_d", np.full((3, 3), np.nan)),
        ("omega_d", [0.0, np.inf, 0.0]),
        ("domega_d", [0.0, 0.0, np.nan]),
        ("K_R", np.full((3, 3), np.nan)),
        ("D_R", np.full((3, 3), np.nan)),
    ):
        ctrl = CartesianImpedance(arm, posture=arm.home)
        with pytest.warns(RuntimeWarning, match=f"NaN or inf in {name}"):
            tau = ctrl.torque(*args, **{name: value})
        assert ctrl.n_refused == 1 and np.isfinite(tau).all()
    ctrl = CartesianImpedance(arm, posture=arm.home)
    for kwargs, match in (
        ({"quat_d": [1.1, 0.0, 0.0, 0.0]}, "quat_d: row"),
        ({"R_d": 2.0 * np.eye(3)}, "R_d: expected a rotation"),
        ({"R_d": np.diag([1.0, 1.0, -1.0])}, "R_d: expected a rotation"),
        ({"K_R": -np.eye(3)}, "K_R: expected a positive semi-definite"),
        ({"K_R": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "K_R: expected a symm"),
        ({"D_R": -np.eye(3)}, "D_R: expected a positive semi-definite"),
        ({"omega_d": np.zeros(4)}, "omega_d: expected shape"),
        ({"domega_d": np.zeros(2)}, "domega_d: expected shape"),
        ({"quat_d": np.eye(3)}, "quat_d: expected shape"),
        ({"R_d": np.eye(3), "quat_d": [1.0, 0, 0, 0]}, "R_d, quat_d"),
    ):
        with pytest.raises(ValueError, match=match):
            ctrl.torque(*args, **kwargs)
    assert ctrl.n_refused == 0
    # Through the tank: NaN is refused by the controller with the tank untouched; a K_R to a
    # tank without a rotational floor is refused.
    tanked = TankedImpedance(
        CartesianImpedance(arm, posture=arm.home),
        EnergyTank(100.0, energy_initial=0.3, rotational_stiffness_floor=5.0),
    )
    with pytest.warns(RuntimeWarning, match="NaN or inf in K_R"):
        tanked.torque(*args, K_R=np.full((3, 3), np.nan))
    assert tanked.tank.energy == 0.3 and tanked.n_refused == 1
    with pytest.raises(ValueError, match="quat_d: row"):
        tanked.torque(*args, quat_d=[0.5, 0.0, 0.0, 0.0])
    plain = TankedImpedance(CartesianImpedance(arm, posture=arm.home), EnergyTank(100.0))
    with pytest.raises(ValueError, match="K_R: this tank pays the translational"):
        plain.torque(*args, K_R=np.eye(3))
    with pytest.raises(ValueError, match="quat: row 1"):
        pose_reference(
            [0.0, 1.0, 2.0], np.zeros((3, 3)), [[1, 0, 0, 0], [2, 0, 0, 0]] * 1 + [[1, 0, 0, 0]]
        )
