"""The compiled 1 kHz loop (issue 21, item 5) computes what its equations say.

The laws (``compliant/control/law_kernel.py``), the SEDS stiffness tick
(``compliant/policies/stiffness_kernel.py``) and the arm's reads (``MujocoArm.dynamics``) are
checked against the equations evaluated here in NumPy, on the arm's own single queries.
"""

from __future__ import annotations

import numpy as np
import pytest

from compliant.control import CartesianImpedance, NullSpaceImpedance, rotation_matrix
from compliant.control.energy_tank import EnergyTank, TankedImpedance
from compliant.control.robot import orientation_error
from compliant.linalg_kernel import eigh_jacobi, solve_symmetric_lstsq
from compliant.policies.stiffness import (
    StiffnessImpedance,
    StiffnessPolicy,
    arm_stiffness_map,
    point_to_point_model,
    reference_trajectory,
)
from compliant.sim import MujocoArm
from compliant.sim.arm import REPORT_START, TOOL_DOWN


@pytest.fixture(scope="module")
def arm() -> MujocoArm:
    return MujocoArm.lwr4()


@pytest.fixture(scope="module")
def policy(arm) -> StiffnessPolicy:
    seds = point_to_point_model(quick=True)
    reference = reference_trajectory(seds, REPORT_START, arm.dt, 3000)
    return StiffnessPolicy.calibrate(seds, arm_stiffness_map(), reference)


def _spd(rng, scale):
    V = rotation_matrix(rng.normal(size=3), rng.uniform(0.0, np.pi))
    return V @ np.diag(scale * rng.uniform(0.3, 1.0, 3)) @ V.T


# ----------------------------------------------------------------------------- the reads
def test_dynamics_reads_what_the_single_queries_give(arm, rng):
    arm.reset()
    for _ in range(3):
        arm.step(arm.gravity(arm.q) + rng.normal(scale=2.0, size=7))
        for frame in ("flange", "elbow"):
            x, R, J, M, n = arm.dynamics(arm.q, arm.qd, frame)
            x1, R1 = arm.forward_kinematics(arm.q, frame)
            np.testing.assert_array_equal(x, x1)
            np.testing.assert_array_equal(R, R1)
            np.testing.assert_array_equal(J, arm.jacobian(arm.q, frame))
            np.testing.assert_array_equal(M, arm.mass_matrix(arm.q))
            np.testing.assert_array_equal(n, arm.bias(arm.q, arm.qd))
    # Elsewhere than the current state: the scratch data, the simulation untouched.
    q, qd = arm.home + rng.normal(scale=0.2, size=7), rng.normal(size=7)
    state = arm.q.copy()
    x, R, J, M, n = (a.copy() for a in arm.dynamics(q, qd, "elbow"))
    np.testing.assert_array_equal(arm.q, state)
    np.testing.assert_array_equal(x, arm.forward_kinematics(q, "elbow")[0])
    np.testing.assert_array_equal(J, arm.jacobian(q, "elbow"))
    np.testing.assert_array_equal(M, arm.mass_matrix(q))
    np.testing.assert_array_equal(n, arm.bias(q, qd))
    with pytest.raises(ValueError, match="frame"):
        arm.dynamics(arm.q, arm.qd, "nose")


def test_dynamics_follows_the_state_from_step_to_step(arm):
    arm.reset()
    J0 = arm.dynamics(arm.q, arm.qd)[2].copy()
    arm.step(arm.gravity(arm.q) + 5.0)
    J1 = arm.dynamics(arm.q, arm.qd)[2]
    assert np.abs(J1 - J0).max() > 0.0  # read again after the step, not the last one's
    np.testing.assert_array_equal(J1, arm.jacobian(arm.q))


# ---------------------------------------------------------------------------- the laws
def _cartesian_reference(ctrl, arm, q, qd, x_d, xd_d, K, D):
    """Eq. 21–22 with the posture torque projected by Nᵀ, in NumPy on the single queries."""
    x, R = arm.forward_kinematics(q)
    J, M, n = arm.jacobian(q), arm.mass_matrix(q), arm.bias(q, qd)
    v = J @ qd
    F = np.concatenate(
        [
            K @ (x_d - x) + D @ (xd_d - v[:3]),
            ctrl.K_r @ orientation_error(ctrl.orientation, R) - ctrl.D_r @ v[3:],
        ]
    )
    tau0 = ctrl.k_ns * (ctrl.posture - q) - ctrl.d_ns * qd
    if ctrl.nullspace == "dynamic":
        Mi = np.linalg.inv(M)
        A, b = J @ Mi @ J.T, J @ Mi @ tau0
    else:
        A, b = J @ J.T, J @ tau0
    F0 = np.linalg.lstsq(A, b, rcond=1e-12)[0]
    return J.T @ (F - F0) + n + tau0, F


@pytest.mark.parametrize("nullspace", ["dynamic", "pseudoinverse"])
def test_cartesian_law_is_eq_21_22_with_its_null_space_projector(arm, rng, nullspace):
    ctrl = CartesianImpedance(arm, nullspace=nullspace, orientation=TOOL_DOWN)
    ctrl.posture = arm.home + 0.3
    for _ in range(5):
        q = arm.home + rng.normal(scale=0.2, size=7)
        qd = rng.normal(scale=0.5, size=7)
        args = (REPORT_START + rng.normal(scale=0.02, size=3), rng.normal(scale=0.1, size=3))
        K, D = _spd(rng, 400.0), _spd(rng, 40.0)
        tau = ctrl.torque(q, qd, *args, K, D)
        expected, F = _cartesian_reference(ctrl, arm, q, qd, *args, K, D)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(ctrl.last_wrench, F, rtol=1e-12, atol=1e-12)


def test_cartesian_law_at_a_singularity_is_the_least_squares_projection(arm):
    # All joints at zero: the LWR4+ stretched upright, J of rank 5, J M⁻¹ Jᵀ singular.
    q, qd = np.zeros(7), np.full(7, 0.1)
    assert np.linalg.matrix_rank(arm.jacobian(q), tol=1e-9) < 6
    ctrl = CartesianImpedance(arm, orientation=np.eye(3), posture=arm.home)
    K, D = 300.0 * np.eye(3), 30.0 * np.eye(3)
    args = (arm.forward_kinematics(q)[0] + 0.01, np.zeros(3))
    tau = ctrl.torque(q, qd, *args, K, D)
    expected, _ = _cartesian_reference(ctrl, arm, q, qd, *args, K, D)
    assert np.all(np.isfinite(tau))
    np.testing.assert_allclose(tau, expected, rtol=1e-6, atol=1e-6)


def test_cartesian_law_takes_lists_and_strided_arrays(arm, rng):
    ctrl = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home)
    q, qd = arm.home + 0.1, np.full(7, 0.2)
    K = np.asfortranarray(_spd(rng, 300.0))  # a Fortran-ordered gain, a strided reference
    x_d = np.stack([REPORT_START, REPORT_START + 0.01], axis=1)[:, 1]
    D = 35.0 * np.eye(3)
    tau = ctrl.torque(q, qd, x_d, np.zeros(3), K, D)
    again = ctrl.torque(q.tolist(), qd.tolist(), x_d.tolist(), [0, 0, 0], K.tolist(), D.tolist())
    np.testing.assert_array_equal(again, tau)
    np.testing.assert_array_equal(tau, ctrl.torque(q, qd, x_d.copy(), np.zeros(3), K.copy(), D))
    with pytest.raises(ValueError, match="x_d: expected shape"):
        ctrl.torque(q, qd, np.zeros(2), np.zeros(3), K, K)


def _nullspace_reference(ctrl, arm, q, qd, x_d, K, D, xd_d, xdd_d, q_d, qd_d, qdd_d, tau_ext):
    """Eq. 23–25 in NumPy on the single queries (the generalised inverse written out)."""
    x, R = arm.forward_kinematics(q)
    J, M, n = arm.jacobian(q), arm.mass_matrix(q), arm.bias(q, qd)
    e = np.concatenate([x_d - x, orientation_error(ctrl.orientation, R)])
    xdd_c = xdd_d + ctrl.D_ee @ (xd_d - J @ qd) + ctrl.K_ee @ e
    p, Jp = arm.forward_kinematics(q, "elbow")[0], arm.jacobian(q, "elbow")[:3]
    p_d = arm.forward_kinematics(q_d, "elbow")[0]
    pd_d = arm.jacobian(q_d, "elbow")[:3] @ qd_d
    tau_body = Jp.T @ (K @ (p_d - p) + D @ (pd_d - Jp @ qd))
    qdd_ns = qdd_d + np.linalg.solve(M, tau_body + tau_ext)
    if ctrl.inverse == "dynamic":
        MiJt = np.linalg.solve(M, J.T)
        J_pinv = MiJt @ np.linalg.inv(J @ MiJt)
    else:
        J_pinv = np.linalg.pinv(J)
    N = np.eye(7) - J_pinv @ J
    qdd = J_pinv @ (xdd_c - arm.jacobian_dot_qdot(q, qd)) + N @ qdd_ns
    return M @ qdd + n - tau_ext


@pytest.mark.parametrize("inverse", ["dynamic", "pseudoinverse"])
def test_nullspace_law_is_eq_23_25(arm, rng, inverse):
    ctrl = NullSpaceImpedance(arm, inverse=inverse)
    ctrl.reset(posture=arm.home, orientation=TOOL_DOWN)
    for full in (False, True):
        q = arm.home + rng.normal(scale=0.2, size=7)
        qd = rng.normal(scale=0.5, size=7)
        K = _spd(rng, 200.0) if full else np.diag(rng.uniform(50.0, 300.0, 3))
        w, V = np.linalg.eigh(K)
        D = (V * (2.0 * np.sqrt(w))) @ V.T  # the default D_ns = 2 √K_ns
        ref = {
            "xd_d": rng.normal(scale=0.1, size=6),
            "xdd_d": rng.normal(scale=0.5, size=6),
            "q_d": arm.home + rng.normal(scale=0.1, size=7),
            "qd_d": rng.normal(scale=0.2, size=7),
            "qdd_d": rng.normal(scale=0.2, size=7),
            "tau_ext": rng.normal(scale=1.0, size=7),
        }
        x_d = REPORT_START + rng.normal(scale=0.02, size=3)
        K_ns = K if full else np.diag(K)  # a full matrix, or the (3,) diagonal
        tau = ctrl.torque(q, qd, x_d, K_ns, **ref)
        expected = _nullspace_reference(ctrl, arm, q, qd, x_d, K, D, *ref.values())
        np.testing.assert_allclose(tau, expected, rtol=1e-8, atol=1e-8)


def test_nullspace_law_with_linear_twists_and_no_measured_torque(arm, rng):
    ctrl = NullSpaceImpedance(arm)
    ctrl.reset(posture=arm.home, orientation=TOOL_DOWN)
    q, qd = arm.home + 0.05, np.full(7, 0.1)
    xd, xdd = rng.normal(size=3), rng.normal(size=3)
    K = np.array([100.0, 200.0, 300.0])
    tau = ctrl.torque(q, qd, REPORT_START, K, xd_d=xd, xdd_d=xdd)
    expected = _nullspace_reference(
        ctrl,
        arm,
        q,
        qd,
        REPORT_START,
        np.diag(K),
        np.diag(2.0 * np.sqrt(K)),
        np.concatenate([xd, np.zeros(3)]),
        np.concatenate([xdd, np.zeros(3)]),
        arm.home,
        np.zeros(7),
        np.zeros(7),
        np.zeros(7),
    )
    np.testing.assert_allclose(tau, expected, rtol=1e-8, atol=1e-8)


# ------------------------------------------------------------------ the skill's tick
def _split_run(arm, policy, ctrl, n, gains=None):
    """The tick as three calls: the policy, the law, the Euler step (the loop before)."""
    arm.reset()
    x_d, out = REPORT_START.copy(), []
    for _ in range(n):
        q, qd = arm.q, arm.qd
        x = arm.forward_kinematics(q)[0]
        v_d, K, D = policy(x_d, x) if gains is None else (policy.velocity(x_d), *gains)
        tau = ctrl.torque(q, qd, x_d, v_d, K, D)
        out.append((tau, x, x_d, v_d, K, ctrl.last_wrench, q))
        arm.step(tau)
        x_d = x_d + arm.dt * v_d
    return out, x_d


def _tick_run(arm, policy, ctrl, n, gains=None):
    arm.reset()
    tick, out = StiffnessImpedance(policy, ctrl, REPORT_START, gains=gains), []
    for _ in range(n):
        q = arm.q
        tau = tick.torque(q, arm.qd)
        f = tick.fields(tick.row[None].copy())
        out.append((tau, f["x"][0], f["x_d"][0], f["v_d"][0], f["K"][0], f["F"][0], f["q"][0]))
        arm.step(tau)
    return out, tick.x_d


@pytest.mark.parametrize("constant", [False, True])
def test_compiled_tick_is_the_policy_then_the_law_then_the_euler_step(arm, policy, constant):
    gains = (300.0 * np.eye(3), 2.0 * np.sqrt(300.0) * np.eye(3)) if constant else None

    def controller():
        return CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home)

    split, x_split = _split_run(arm, policy, controller(), 300, gains)
    fused, x_fused = _tick_run(arm, policy, controller(), 300, gains)
    for a, b in zip(split, fused, strict=True):
        for u, v in zip(a, b, strict=True):
            np.testing.assert_allclose(v, u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x_fused, x_split, rtol=1e-12, atol=1e-15)


def test_a_tanked_tick_is_the_tank_law_and_records_the_applied_stiffness(arm, policy):
    def controller():
        law = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home)
        return TankedImpedance(law, EnergyTank(50.0, dt=arm.dt), coriolis="tank")

    split, _ = _split_run(arm, policy, controller(), 200)
    ctrl = controller()
    fused, _ = _tick_run(arm, policy, ctrl, 200)
    for a, b in zip(split, fused, strict=True):
        np.testing.assert_array_equal(b[0], a[0])  # the same calls: the same bits
    # The record holds what the tank applied, not what the map asked for.
    np.testing.assert_array_equal(fused[-1][4], ctrl.last_stiffness)
    assert ctrl.tank.n_refused > 0  # an empty tank at the start refuses the rises


def test_compiled_tick_follows_a_given_reference_and_refuses_non_finite_ones(arm, policy):
    arm.reset()
    ctrl = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home)
    tick = StiffnessImpedance(policy, ctrl, REPORT_START)
    start = tick.x_d.copy()
    given = REPORT_START + 0.01
    tau = tick.torque(arm.q, arm.qd, given)
    np.testing.assert_array_equal(tick.x_d, start)  # not advanced
    v_d, K, D = policy(given, arm.forward_kinematics(arm.q)[0])
    expected = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home).torque(
        arm.q, arm.qd, given, v_d, K, D
    )
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    F = ctrl.last_wrench.copy()
    with pytest.warns(RuntimeWarning, match="refused"):
        held = tick.torque(arm.q, arm.qd, np.full(3, np.nan))
    assert ctrl.n_refused == 1 and np.all(np.isfinite(held))
    np.testing.assert_array_equal(tick.fields(tick.row[None])["F"][0], F)  # the last accepted


def test_last_wrench_is_each_accepted_ticks_own_and_an_array_read_keeps_its_value(arm, policy):
    """The compiled tick leaves F in its record and the law copies it only when read: what a
    reader sees must still be the last accepted wrench, whoever computed it."""
    arm.reset()
    ctrl = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home)
    tick = StiffnessImpedance(policy, ctrl, REPORT_START)
    seen = []
    for _ in range(5):
        arm.step(tick.torque(arm.q, arm.qd))
        F = ctrl.last_wrench
        np.testing.assert_array_equal(F, tick.fields(tick.row[None])["F"][0])
        seen.append((F, F.copy()))
    for F, value in seen:
        np.testing.assert_array_equal(F, value)  # later ticks did not write into it
    assert not np.array_equal(seen[0][1], seen[-1][1])
    with pytest.warns(RuntimeWarning, match="refused"):
        tick.torque(arm.q, arm.qd, np.full(3, np.nan))
    np.testing.assert_array_equal(ctrl.last_wrench, seen[-1][1])  # the last accepted one
    x = arm.forward_kinematics(arm.q)[0]
    ctrl.torque(arm.q, arm.qd, x + 0.01, np.zeros(3), 100.0 * np.eye(3), 10.0 * np.eye(3))
    direct = ctrl.last_wrench.copy()
    assert not np.array_equal(direct, seen[-1][1])
    np.testing.assert_array_equal(ctrl.last_wrench, direct)  # the law's own tick, not the record
    tick.torque(arm.q, arm.qd)
    np.testing.assert_array_equal(ctrl.last_wrench, tick.fields(tick.row[None])["F"][0])


def test_policy_takes_lists_and_strided_points(policy, rng):
    X = REPORT_START[:, None] + rng.normal(scale=0.05, size=(3, 2))  # columns: strided
    for x in X.T:
        expected = policy(x.copy(), x.copy())
        for got, want in zip(policy(x, x.tolist()), expected, strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(policy.velocity(x), expected[0])
    with pytest.raises(ValueError, match="x: expected shape"):
        policy(REPORT_START, np.zeros(2))


# ------------------------------------------------------------------------ the numerics
def test_jacobi_eigendecomposition_matches_lapack(rng):
    cases = [rng.normal(size=(n, n)) for n in (3, 6, 7) for _ in range(5)]
    cases = [0.5 * (A + A.T) for A in cases]
    cases += [np.diag([2.0, 2.0, 1.0]), np.zeros((3, 3)), np.eye(6) * 1e-300]
    for A in cases:
        n = A.shape[0]
        w, V = np.empty(n), np.empty((n, n))
        eigh_jacobi(A, w, V)
        scale = max(np.abs(A).max(), 1e-300)
        np.testing.assert_allclose(w, np.linalg.eigvalsh(A), atol=1e-14 * scale)
        np.testing.assert_allclose(V.T @ V, np.eye(n), atol=1e-14)
        np.testing.assert_allclose((V * w) @ V.T, A, atol=1e-14 * scale)
    w, V = np.empty(3), np.empty((3, 3))
    eigh_jacobi(np.full((3, 3), np.nan), w, V)  # NaN in, NaN out: it stops
    assert np.isnan(w).any()


def test_symmetric_least_squares_is_the_minimum_norm_solution(rng):
    B = rng.normal(size=(6, 4))
    A = B @ B.T  # rank 4
    rhs = rng.normal(size=(6, 2))
    X = rhs.copy()
    solve_symmetric_lstsq(A, X, 1e-12)
    np.testing.assert_allclose(X, np.linalg.lstsq(A, rhs, rcond=1e-12)[0], rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------- the step
def test_step_takes_lists_and_strided_torques_and_refuses_wrong_shapes(arm):
    arm.reset()
    g = arm.gravity(arm.q)
    arm.step(g.tolist())
    arm.step(np.stack([g, g], axis=1)[:, 0])
    arm.step(np.round(g).astype(int))
    assert arm.report()["steps"] == 3
    with pytest.raises(ValueError, match="tau: expected shape"):
        arm.step(np.zeros(6))
