"""Minimal intervention on the full pose: Eq. 2–9 in the tangent space at the reference
(issue 22, §3), and the rotational stiffness map of Eq. 16–20."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.linalg as sl
from care_reference import stabilizing_solution
from conftest import random_spd
from scipy.spatial.transform import Rotation

from compliant import (
    GMM,
    MinimalIntervention,
    PoseMinimalIntervention,
    RotationalStiffnessMap,
    StiffnessMap,
    pose_stiffness,
)
from compliant.gains.minimal_intervention import force_input_weight
from compliant.gains.pose_intervention import (
    ROTATION,
    ROTATIONAL_FLOORS,
    TRANSLATION,
    pose_error,
    pose_floors,
    pose_input_weights,
)
from compliant.linalg import care_residual
from compliant.manifolds import (
    Euclidean,
    Product,
    UnitQuaternion,
    angular_velocity,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
)

MI_FLOORS = np.array([1e-6] * 3 + [9e-4] * 3 + [0.04] * 3)  # policies.transport's
FLOORS = pose_floors(MI_FLOORS)
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
#: Standard deviations of [x, e_R, ẋ, ω, f, τ] for the random covariances [m, rad, …].
SCALES = np.array([1e-2] * 3 + [5e-2] * 3 + [5e-2] * 3 + [0.2] * 3 + [1.0] * 3 + [0.1] * 3)


def random_covariances(rng, T):
    return np.stack([random_spd(rng, 18) * np.outer(SCALES, SCALES) for _ in range(T)])


def random_reference(rng, T):
    zeta_bar = np.zeros((T, 19))
    zeta_bar[:, :3] = rng.normal(size=(T, 3))
    zeta_bar[:, 3:7] = Rotation.random(T, random_state=rng).as_quat(scalar_first=True)
    zeta_bar[:, 7:] = rng.normal(size=(T, 12))
    return zeta_bar


def state(x=None, q=IDENTITY, dx=None, omega=None, f=None, torque=None):
    parts = [x, q, dx, omega, f, torque]
    return np.concatenate([np.zeros(3) if p is None else np.asarray(p, float) for p in parts])


def blkdiag_rotation(R, translate: bool = False):
    """T (18, 18) that rotates the rotational quantities by R (and the translational ones
    too with ``translate``)."""
    T = np.eye(18)
    for i in range(6):
        if i % 2 == 1 or translate:
            T[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = R
    return T


# ------------------------------------------------------------------------- the system
def test_system_is_eq3_on_six_axes_of_unit_mass_and_inertia():
    mi = PoseMinimalIntervention()
    eye, Z = np.eye(6), np.zeros((6, 6))
    np.testing.assert_array_equal(mi.A, np.block([[Z, eye, Z], [Z, Z, eye], [Z, Z, Z]]))
    np.testing.assert_array_equal(mi.B, np.block([[Z, Z], [eye, Z], [Z, eye]]))


def test_pose_error_is_the_base_frame_rotation_vector_at_the_reference(rng):
    qbar = Rotation.random(random_state=1).as_quat(scalar_first=True)
    rotvec = np.array([0.3, -0.2, 0.5])
    q = quat_multiply(quat_exp(rotvec), qbar)  # q = R(θ n) q̄: rotated in the base frame
    e = pose_error(state(q=q, omega=[1, 2, 3]), state(q=-qbar, omega=[0.5, 0, 0]))
    np.testing.assert_allclose(e[3:6], rotvec, atol=1e-14)  # the sign of q̄ does not matter
    np.testing.assert_allclose(e[9:12], [0.5, 2, 3], atol=0)


# ----------------------------------------------------------------------- closed forms
def test_diagonal_covariance_gives_each_axis_its_own_riccati_solution():
    """A diagonal Σ̂ decouples the 18 states into 6 axes, each the 3-state (p, v, w) problem
    of its own variances and input weights (checked against an extended-precision CARE)."""
    sd = np.array(
        [0.01, 0.02, 0.005]  # x [m]
        + list(np.deg2rad([1.0, 3.0, 20.0]))  # e_R [rad]
        + [0.03, 0.05, 0.1]  # ẋ [m/s]
        + [0.1, 0.2, 0.4]  # ω [rad/s]
        + [0.5, 2.0, 8.0]  # f [N]
        + [0.02, 0.1, 0.3]  # τ [N·m]
    )
    cov = np.repeat(np.diag(sd**2)[None], 3, 0)
    r_u = [0.01, 0.01, 0.01, 0.002, 0.002, 0.002]
    r_v = [1e-4, 1e-4, 1e-4, 3e-3, 3e-3, 3e-3]
    A3 = np.array([[0.0, 1, 0], [0, 0, 1], [0, 0, 0]])
    B3 = np.array([[0.0, 0], [1, 0], [0, 1]])
    zeta_bar = np.repeat(state()[None], 3, 0)
    for couple in (False, True):
        mi = PoseMinimalIntervention(r_u=r_u, r_v=r_v, reg=0.0, couple_rotation=couple)
        plan = mi.plan(zeta_bar, cov, dt=0.01)
        for axis in range(6):
            idx = [axis, axis + 6, axis + 12]
            Q = np.diag(1.0 / sd[idx] ** 2)
            S = stabilizing_solution(A3, B3, Q, np.diag([r_u[axis], r_v[axis]])).S
            k = S[1] / r_u[axis]  # (Rᵘ)⁻¹ B₁ᵀ S for the axis: [k_p, k_v, k_f]
            got = [plan.KP[0, axis, axis], plan.KV[0, axis, axis], plan.KF[0, axis, axis]]
            np.testing.assert_allclose(got, k, rtol=1e-9)
        for K in (plan.KP, plan.KV, plan.KF):
            np.testing.assert_array_equal(K[0] - np.diag(np.diag(K[0])), 0.0)


@pytest.mark.parametrize("couple_force", [True, False])
def test_translation_block_is_todays_law_bit_for_bit(rng, couple_force):
    T, dt = 12, 0.02
    cov, zeta_bar = random_covariances(rng, T), random_reference(rng, T)
    pose = PoseMinimalIntervention(
        r_v=[3e-4] * 3 + [5e-3] * 3, reg=FLOORS, couple_force=couple_force
    )
    today = MinimalIntervention(dim=3, r_v=3e-4, reg=MI_FLOORS, couple_force=couple_force)
    cols = [0, 1, 2, 7, 8, 9, 13, 14, 15]  # x, ẋ, f of the ambient state
    plan = pose.plan(zeta_bar, cov, dt)
    ref = today.plan(zeta_bar[:, cols], cov[:, TRANSLATION][:, :, TRANSLATION], dt)
    np.testing.assert_array_equal(plan.KP[:, :3, :3], ref.KP)
    np.testing.assert_array_equal(plan.KV[:, :3, :3], ref.KV)
    np.testing.assert_array_equal(plan.KF[:, :3, :3], ref.KF)
    np.testing.assert_array_equal(plan.S[:, TRANSLATION][:, :, TRANSLATION], ref.S)
    np.testing.assert_array_equal(plan.d[:, TRANSLATION], ref.d)
    np.testing.assert_array_equal(plan.u_ff[:, :3], ref.u_ff)
    for K in (plan.KP, plan.KV, plan.KF):  # no coupling to the rotation
        np.testing.assert_array_equal(K[:, :3, 3:], 0.0)
        np.testing.assert_array_equal(K[:, 3:, :3], 0.0)
    zeta = zeta_bar[4].copy()
    zeta[cols] += 0.01 * rng.normal(size=9)
    np.testing.assert_allclose(plan.command(4, zeta)[:3], ref.command(4, zeta[cols]), rtol=1e-12)


@pytest.mark.parametrize("couple_force", [True, False])
def test_decoupled_law_is_two_separate_mi_solves(rng, couple_force):
    """Without the translation/rotation couplings the 18-state law is two 9-state laws: the
    translational one on [x, ẋ, f] and the rotational one on [e_R, ω, τ], each today's
    MinimalIntervention on its own block of Σ̂ with its own weights and floors."""
    T, dt = 8, 0.02
    cov, zeta_bar = random_covariances(rng, T), random_reference(rng, T)
    r_u, r_v = [0.01] * 3 + [0.002] * 3, [3e-4] * 3 + [5e-3] * 3
    mi = PoseMinimalIntervention(r_u=r_u, r_v=r_v, reg=FLOORS, couple_force=couple_force)
    plan = mi.plan(zeta_bar, cov, dt)
    dz = mi.reference_derivative(zeta_bar, dt)
    z = np.zeros((T, 18))
    z[:, :3], z[:, 6:] = zeta_bar[:, :3], zeta_bar[:, 7:]  # the reference in its chart
    for idx, part, ru, rv, floors in (
        (TRANSLATION, slice(0, 3), 0.01, 3e-4, MI_FLOORS),
        (ROTATION, slice(3, 6), 0.002, 5e-3, ROTATIONAL_FLOORS),
    ):
        one = MinimalIntervention(dim=3, r_u=ru, r_v=rv, reg=floors, couple_force=couple_force)
        ref = one.plan(z[:, idx], cov[:, idx][:, :, idx], dt, dzeta_bar=dz[:, idx])
        for got, want in ((plan.KP, ref.KP), (plan.KV, ref.KV), (plan.KF, ref.KF)):
            np.testing.assert_array_equal(got[:, part, part], want)
        np.testing.assert_array_equal(plan.S[:, idx][:, :, idx], ref.S)
        np.testing.assert_array_equal(plan.u_ff[:, part], ref.u_ff)
    np.testing.assert_array_equal(plan.S[:, TRANSLATION][:, :, ROTATION], 0.0)


def test_rotational_block_is_the_translational_law_for_the_same_covariance(rng):
    """Given the rotational states the translational states' Σ̂ (m read as rad) and the same
    weights and floors, the rotational gains are the translational ones: Eq. 2–9 on the
    tangent space is the same equation. A law that reads the orientation's variance from
    another block (here ω's) does not give them."""
    T, dt = 5, 0.05
    cov = random_covariances(rng, T)
    cov[:, ROTATION[:, None], ROTATION] = cov[:, TRANSLATION[:, None], TRANSLATION]
    cov[:, TRANSLATION[:, None], ROTATION] = 0.0
    cov[:, ROTATION[:, None], TRANSLATION] = 0.0
    zeta_bar = np.repeat(state()[None], T, 0)
    dz = np.zeros((T, 18))
    floors = pose_floors(MI_FLOORS, MI_FLOORS)
    for couple in (False, True):
        mi = PoseMinimalIntervention(reg=floors, couple_rotation=couple)
        plan = mi.plan(zeta_bar, cov, dt, dz)
        for K in (plan.KP, plan.KV, plan.KF):
            if couple:  # one 18-state solve: equal to its rounding
                np.testing.assert_allclose(K[:, 3:, 3:], K[:, :3, :3], rtol=1e-9, atol=1e-9)
            else:
                np.testing.assert_array_equal(K[:, 3:, 3:], K[:, :3, :3])
    wrong = cov.copy()
    e_r, omega = ROTATION[:3], ROTATION[3:6]
    wrong[:, e_r[:, None], e_r] = cov[:, omega[:, None], omega]
    plan = PoseMinimalIntervention(reg=floors).plan(zeta_bar, wrong, dt, dz)
    assert np.abs(plan.KP[:, 3:, 3:] - plan.KP[:, :3, :3]).max() > 0.1 * np.abs(plan.KP).max()


def _rotational_stiffness(plan):
    """sym(K^P_R) of each step, (T, 3, 3) [1/s² = N·m/rad per kg·m²]."""
    K = plan.KP[:, 3:, 3:]
    return 0.5 * (K + np.swapaxes(K, 1, 2))


def _softens_with_orientation_variance(law, cov, zeta_bar, factors=(1.0, 3.0, 10.0)):
    """Whether scaling the orientation's standard deviations by √c (the e_R rows and columns
    of Σ̂) lowers the rotational stiffness in the Loewner order, every step, and leaves the
    translational stiffness alone; ``law(cov) → plan``."""
    stiff, trans = [], []
    for c in factors:
        D = np.ones(18)
        D[3:6] = np.sqrt(c)
        plan = law(cov * np.outer(D, D))
        stiff.append(_rotational_stiffness(plan))
        trans.append(plan.KP[:, :3, :3])
    for a, b in itertools.pairwise(stiff):
        if np.linalg.eigvalsh(a - b)[:, 0].min() < -1e-9 * np.abs(a).max():
            return False
        if np.linalg.eigvalsh(b)[:, -1].max() >= np.linalg.eigvalsh(a)[:, -1].max():
            return False  # lower, not merely no higher
    return all(np.allclose(trans[0], t, rtol=1e-9, atol=0) for t in trans[1:])


@pytest.mark.parametrize("couple", [False, True])
def test_larger_orientation_variance_gives_smaller_rotational_stiffness(rng, couple):
    """Q = Σ̂⁻¹: where the orientations varied more the hand is held more softly. The control,
    the same Riccati equation with Q = Σ̂ (the covariance not inverted), holds it harder."""
    T = 6
    cov, zeta_bar = random_covariances(rng, T), random_reference(rng, T)
    dz = np.zeros((T, 18))
    mi = PoseMinimalIntervention(reg=FLOORS, couple_rotation=couple, couple_force=False)
    if couple:  # no cross-covariance, so that the translational block must stay put
        cov[:, TRANSLATION[:, None], ROTATION] = 0.0
        cov[:, ROTATION[:, None], TRANSLATION] = 0.0
    assert _softens_with_orientation_variance(
        lambda c: mi.plan(zeta_bar, c, 0.1, dz), cov, zeta_bar
    )
    # Q = Σ̂: plan on the precision instead of the covariance (floors off, they are variances).
    wrong = PoseMinimalIntervention(reg=0.0, couple_rotation=couple, couple_force=False)
    assert not _softens_with_orientation_variance(
        lambda c: wrong.plan(zeta_bar, np.linalg.inv(c + np.diag(FLOORS)), 0.1, dz), cov, zeta_bar
    )


@pytest.mark.parametrize("couple", [False, True])
def test_riccati_residual_passes_the_solvers_own_check(rng, couple):
    """Each step's S solves Eq. 8 for Q = (Σ̂ + reg)⁻¹ formed here independently: the plan's
    residual is ``care_residual``'s, at most the solver's acceptance level (1e-12), S is the
    extended-precision stabilising solution (tests/care_reference.py) and the closed loop is
    Hurwitz. A plan for another Q (the covariance not inverted) fails the same check."""
    T = 2
    cov, zeta_bar = random_covariances(rng, T), random_reference(rng, T)
    mi = PoseMinimalIntervention(reg=FLOORS, couple_rotation=couple, r_u=[0.01] * 3 + [3e-3] * 3)
    plan = mi.plan(zeta_bar, cov, 0.1, np.zeros((T, 18)))
    C = cov + np.diag(FLOORS)
    if not couple:
        mask = np.zeros((18, 18), bool)
        mask[np.ix_(TRANSLATION, TRANSLATION)] = mask[np.ix_(ROTATION, ROTATION)] = True
        C = np.where(mask, C, 0.0)
    Q = np.linalg.inv(C)
    Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
    res = care_residual(mi.A, mi.B, Q, mi.R, plan.S)
    assert res.max() <= 1e-12 and plan.residual.max() <= 1e-12  # (the plan's: per block)
    G = mi.B @ np.linalg.solve(mi.R, mi.B.T)
    ref = stabilizing_solution(mi.A, mi.B, Q[0], mi.R)  # one step: ~1 s in extended precision
    np.testing.assert_allclose(plan.S[0], ref.S, rtol=1e-8, atol=1e-10 * np.abs(ref.S).max())
    for k in range(T):
        assert np.linalg.eigvals(mi.A - G @ plan.S[k]).real.max() < 0
    other = PoseMinimalIntervention(reg=0.0, couple_rotation=True)
    wrong = other.plan(zeta_bar, Q, 0.1, np.zeros((T, 18)))
    assert care_residual(mi.A, mi.B, Q, mi.R, wrong.S).min() > 1e-3


def test_coupled_law_is_the_18_state_riccati_solution(rng):
    cov = random_covariances(rng, 3)
    mi = PoseMinimalIntervention(couple_rotation=True, r_u=[0.01] * 3 + [0.003] * 3)
    plan = mi.plan(random_reference(rng, 3), cov, dt=0.01)
    for t in range(3):
        Q = np.linalg.inv(cov[t] + 1e-8 * np.eye(18))
        S = sl.solve_continuous_are(mi.A, mi.B, Q, mi.R)
        np.testing.assert_allclose(plan.S[t], S, rtol=1e-7, atol=1e-9 * np.abs(S).max())
        K = (mi.B[:, :6].T @ plan.S[t]) / mi.r_u[:, None]
        np.testing.assert_allclose(plan.K[t], K, rtol=1e-13, atol=1e-13 * np.abs(K).max())
        closed = mi.A - mi.B @ np.linalg.solve(mi.R, mi.B.T) @ plan.S[t]
        assert np.linalg.eigvals(closed).real.max() < 0
        assert np.abs(plan.KP[t, :3, 3:]).max() > 0  # the cross-covariance couples
    assert plan.residual.max() <= 1e-9


def test_coupled_law_without_cross_covariance_is_the_decoupled_law(rng):
    cov = random_covariances(rng, 4)
    mask = np.zeros((18, 18), bool)
    mask[np.ix_(TRANSLATION, TRANSLATION)] = mask[np.ix_(ROTATION, ROTATION)] = True
    cov = np.where(mask, cov, 0.0)
    zeta_bar = random_reference(rng, 4)
    a = PoseMinimalIntervention(couple_rotation=True, reg=FLOORS).plan(zeta_bar, cov, 0.05)
    b = PoseMinimalIntervention(couple_rotation=False, reg=FLOORS).plan(zeta_bar, cov, 0.05)
    np.testing.assert_allclose(a.K, b.K, rtol=1e-8, atol=1e-9 * np.abs(b.K).max())
    np.testing.assert_allclose(a.u_ff, b.u_ff, rtol=1e-8, atol=1e-9 * np.abs(b.u_ff).max())


@pytest.mark.parametrize("couple", [False, True])
def test_rotating_the_reference_rotates_the_rotational_gains(rng, couple):
    """K'(R q̄) = R K Rᵀ on the rotational blocks when the reference's orientation, angular
    velocity and torque and their covariance are rotated by R; the translational block is
    unchanged and the couplings turn on one side."""
    T, dt = 6, 0.05
    cov, zeta_bar = random_covariances(rng, T), random_reference(rng, T)
    R = Rotation.random(random_state=7).as_matrix()
    qR = Rotation.from_matrix(R).as_quat(scalar_first=True)
    Tm = blkdiag_rotation(R)
    turned = zeta_bar.copy()
    turned[:, 3:7] = quat_multiply(qR, zeta_bar[:, 3:7])
    turned[:, 10:13] = zeta_bar[:, 10:13] @ R.T
    turned[:, 16:19] = zeta_bar[:, 16:19] @ R.T
    mi = PoseMinimalIntervention(couple_rotation=couple, reg=FLOORS)
    a = mi.plan(zeta_bar, cov, dt)
    b = mi.plan(turned, Tm @ cov @ Tm.T, dt)
    for Ka, Kb in ((a.KP, b.KP), (a.KV, b.KV), (a.KF, b.KF)):
        scale = np.abs(Ka).max()
        np.testing.assert_allclose(Kb[:, 3:, 3:], R @ Ka[:, 3:, 3:] @ R.T, atol=1e-9 * scale)
        np.testing.assert_allclose(Kb[:, :3, :3], Ka[:, :3, :3], atol=1e-9 * scale)
        np.testing.assert_allclose(Kb[:, :3, 3:], Ka[:, :3, 3:] @ R.T, atol=1e-9 * scale)
        np.testing.assert_allclose(Kb[:, 3:, :3], R @ Ka[:, 3:, :3], atol=1e-9 * scale)
    np.testing.assert_allclose(b.u_ff[:, 3:], a.u_ff[:, 3:] @ R.T, atol=1e-9 * np.abs(a.u_ff).max())
    # The command at a rotated state is the rotated command.
    zeta = zeta_bar[2] + np.r_[0.01 * rng.normal(size=3), np.zeros(4), 0.01 * rng.normal(size=12)]
    zeta[3:7] = quat_multiply(quat_exp([0.1, -0.2, 0.05]), zeta_bar[2, 3:7])
    z_turned = turned[2] + (zeta - zeta_bar[2])
    z_turned[3:7] = quat_multiply(qR, zeta[3:7])
    z_turned[10:13] = R @ zeta[10:13]
    z_turned[16:19] = R @ zeta[16:19]
    ua, ub = a.command(2, zeta), b.command(2, z_turned)
    np.testing.assert_allclose(ub[3:], R @ ua[3:], atol=1e-9 * np.abs(ua).max())
    np.testing.assert_allclose(ub[:3], ua[:3], atol=1e-9 * np.abs(ua).max())


def test_rotating_the_whole_scene_rotates_every_block(rng):
    cov, zeta_bar = random_covariances(rng, 3), random_reference(rng, 3)
    R = Rotation.random(random_state=11).as_matrix()
    Tm = blkdiag_rotation(R, translate=True)
    mi = PoseMinimalIntervention(couple_rotation=True)
    a = mi.plan(zeta_bar, cov, 0.1, dzeta_bar=np.zeros((3, 18)))
    b = mi.plan(zeta_bar, Tm @ cov @ Tm.T, 0.1, dzeta_bar=np.zeros((3, 18)))
    R6 = sl.block_diag(R, R)
    np.testing.assert_allclose(b.KP, R6 @ a.KP @ R6.T, atol=1e-9 * np.abs(a.KP).max())


def test_feedforward_solves_eq9_in_the_reference_chart(rng):
    T, dt = 15, 0.02
    cov, zeta_bar = random_covariances(rng, T), random_reference(rng, T)
    mi = PoseMinimalIntervention(reg=FLOORS, couple_rotation=True)
    plan = mi.plan(zeta_bar, cov, dt)
    dz = mi.reference_derivative(zeta_bar, dt)
    np.testing.assert_array_equal(dz[:, 3:6], zeta_bar[:, 10:13])  # ω̄ is q̄'s rate in its chart
    np.testing.assert_allclose(
        dz[:, 9:12], np.gradient(zeta_bar[:, 10:13], dt, axis=0, edge_order=2)
    )
    z = np.zeros((T, 18))
    z[:, :3], z[:, 6:] = zeta_bar[:, :3], zeta_bar[:, 7:]  # e_R of the reference is 0
    G = mi.B @ np.linalg.solve(mi.R, mi.B.T)
    for k in range(T):
        S, d = plan.S[k], plan.d[k]
        eq9 = -mi.A.T @ d + S @ mi.A @ z[k] + S @ G @ d - S @ dz[k]
        np.testing.assert_allclose(eq9, 0.0, atol=1e-8 * np.abs(S @ dz[k]).max())


def test_online_command_equals_planned_command(rng):
    cov, zeta_bar = random_covariances(rng, 5), random_reference(rng, 5)
    for couple in (False, True):
        mi = PoseMinimalIntervention(reg=FLOORS, couple_rotation=couple)
        plan = mi.plan(zeta_bar, cov, dt=0.05)
        dz = mi.reference_derivative(zeta_bar, 0.05)
        zeta = zeta_bar[2].copy()
        zeta[3:7] = quat_multiply(quat_exp([0.2, 0.1, -0.3]), zeta[3:7])
        zeta[7:] += 0.1 * rng.normal(size=12)
        np.testing.assert_allclose(
            mi.command(zeta, zeta_bar[2], cov[2], dz[2]), plan.command(2, zeta), rtol=1e-8
        )


def test_the_sign_of_the_quaternions_does_not_change_the_law(rng):
    cov, zeta_bar = random_covariances(rng, 4), random_reference(rng, 4)
    flipped = zeta_bar.copy()
    flipped[1::2, 3:7] *= -1.0
    mi = PoseMinimalIntervention(reg=FLOORS)
    a, b = mi.plan(zeta_bar, cov, 0.05), mi.plan(flipped, cov, 0.05)
    np.testing.assert_array_equal(a.K, b.K)
    zeta = zeta_bar[1].copy()
    zeta[3:7] = quat_multiply(quat_exp([0.3, 0.0, 0.1]), zeta[3:7])
    u = a.command(1, zeta)
    np.testing.assert_allclose(b.command(1, zeta), u, rtol=1e-13)
    minus = zeta.copy()
    minus[3:7] *= -1.0
    np.testing.assert_allclose(a.command(1, minus), u, rtol=1e-13)
    # The difference of the quaternions' vector parts is the same error only for one sign:
    # a law on it would be turned back by the other.
    naive = 2.0 * (zeta[4:7] - flipped[1, 4:7])
    assert naive @ pose_error(zeta, zeta_bar[1])[3:6] < 0


# ---------------------------------------------------------------------- on SO(3)
def simulate(plan, zeta0, steps, dt, flip_error=False):
    """ẍ = u_x, ω̇ = u_R with q(t + dt) = Exp(ω dt) ⊗ q (q̇ = ½ ω ⊗ q, base-frame ω); no
    external wrench. Returns the orientation errors [rad] after each tick."""
    x, q, v, w = zeta0[:3].copy(), zeta0[3:7].copy(), zeta0[7:10].copy(), zeta0[10:13].copy()
    errors = np.empty(steps)
    for k in range(steps):
        i = min(k, len(plan.zeta_bar) - 1)
        zeta = np.concatenate([x, q, v, w, np.zeros(6)])
        if flip_error:  # the rotation error taken the other way round: log(q, q̄)
            e = pose_error(zeta, plan.zeta_bar[i])
            e[3:6] *= -1.0
            u = -(plan.K[i] @ e) + plan.u_ff[i]
        else:
            u = plan.command(i, zeta)
        v, w = v + u[:3] * dt, w + u[3:] * dt
        x, q = x + v * dt, quat_multiply(quat_exp(w * dt), q)
        ref = plan.zeta_bar[min(k + 1, len(plan.zeta_bar) - 1), 3:7]
        errors[k] = np.linalg.norm(quat_log(quat_multiply(q, quat_conjugate(ref))))
    return errors


TRACKING_VAR = np.array(
    [0.01**2] * 3
    + [np.deg2rad(5) ** 2] * 3
    + [0.05**2] * 3
    + [0.3**2] * 3
    + [1.0] * 3
    + [0.1**2] * 3
)


@pytest.mark.parametrize("couple", [False, True])
@pytest.mark.parametrize("degrees", [90.0, 170.0])
def test_closed_loop_on_so3_converges_to_the_reference(couple, degrees):
    qbar = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_quat(scalar_first=True)
    axis = np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
    cov = np.diag(TRACKING_VAR)
    cov[3:6, :3] = cov[:3, 3:6] = 0.4 * 0.01 * np.deg2rad(5) * np.eye(3)  # some coupling
    mi = PoseMinimalIntervention(reg=FLOORS, couple_rotation=couple)
    plan = mi.plan(
        state(q=qbar)[None].repeat(2, 0), cov[None].repeat(2, 0), 1e-3, np.zeros((2, 18))
    )
    start = state(x=[0.05, 0, 0], q=quat_multiply(quat_exp(np.deg2rad(degrees) * axis), qbar))
    errors = simulate(plan, start, 3000, 1e-3)
    assert errors[0] > np.deg2rad(degrees) - 0.01
    assert errors[-1] < 2e-3  # 3 s
    assert np.all(np.diff(errors[1000:]) <= 1e-12)  # and it closes monotonically
    wrong = simulate(plan, start, 1000, 1e-3, flip_error=True)
    assert wrong.max() > np.deg2rad(degrees) + 0.1  # the law the other way round turns away


def test_feedforward_carries_the_reference_angular_acceleration():
    """A reference turning with 2 rad/s² about a fixed axis: with Eq. 9 the hand stays on it
    (the error stays below 2 mrad); without, it lags by ~17 mrad."""
    dt, n = 2e-3, 1001
    t = np.arange(n) * dt
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    zeta_bar = np.zeros((n, 19))
    zeta_bar[:, 3:7] = quat_exp(np.outer(t**2, axis))  # angle α t²/2, α = 2 rad/s²
    zeta_bar[:, 10:13] = np.outer(2.0 * t, axis)
    cov = np.repeat(np.diag(TRACKING_VAR)[None], n, 0)
    lag = []
    for ff in (True, False):
        plan = PoseMinimalIntervention(reg=FLOORS, feedforward=ff).plan(zeta_bar, cov, dt)
        lag.append(simulate(plan, zeta_bar[0], n - 1, dt).max())
    assert lag[0] < 2e-3 and lag[0] < 0.1 * lag[1]


# ------------------------------------------------------------------- the couplings
def coupling(KP):
    """ρ = (‖K_xR‖ ‖K_Rx‖ / (‖K_xx‖ ‖K_RR‖))^½, unit-free."""
    n = np.linalg.norm
    return np.sqrt(n(KP[:3, 3:], 2) * n(KP[3:, :3], 2) / (n(KP[:3, :3], 2) * n(KP[3:, 3:], 2)))


def test_few_independent_demonstrations_couple_translation_and_rotation_spuriously():
    """Positions (5 cm) and yaw (15°) that vary independently over N = 6 demonstrations: the
    coupled law couples them anyway (ρ ≈ 0.5), the population covariance does not, and the
    decoupled default never does."""
    sd = np.array(
        [0.05, 0.05, 0.01]
        + list(np.deg2rad([1.0, 1.0, 15.0]))
        + [0.05] * 3
        + [0.1] * 3
        + [2.0] * 3
        + [0.2] * 3
    )
    rng = np.random.default_rng(0)
    zeta_bar = state()[None].repeat(20, 0)
    draws = rng.normal(size=(20, 6, 18)) * sd
    cov = np.stack([np.cov(d.T) for d in draws]) + np.diag(FLOORS)
    coupled = PoseMinimalIntervention(couple_rotation=True, couple_force=False, reg=0.0)
    rho = [coupling(K) for K in coupled.plan(zeta_bar, cov, 0.1, np.zeros((20, 18))).KP]
    assert np.mean(rho) > 0.3
    population = np.repeat(np.diag(sd**2 + FLOORS)[None], 3, 0)
    K = coupled.plan(zeta_bar[:3], population, 0.1, np.zeros((3, 18))).KP[0]
    assert coupling(K) < 1e-9
    decoupled = PoseMinimalIntervention(couple_force=False, reg=0.0)
    assert decoupled.couple_rotation is False  # the default
    for K in decoupled.plan(zeta_bar, cov, 0.1, np.zeros((20, 18))).KP:
        assert coupling(K) == 0.0


def test_a_pivot_couples_translation_and_rotation_when_asked():
    """Demonstrations that turn about a point 0.2 m from the hand: x and θ co-vary by
    δx = −[p]× δθ; the coupled law keeps it (ρ ≈ 1), the decoupled one drops it."""
    rng = np.random.default_rng(1)
    p = np.array([0.2, 0.0, 0.0])
    theta = rng.normal(size=(400, 3)) * np.deg2rad(10.0)
    x = -np.cross(p, theta) + 0.001 * rng.normal(size=(400, 3))
    Z = np.column_stack([x, theta, 0.05 * rng.normal(size=(400, 12))])
    cov = np.repeat(np.cov(Z.T)[None], 2, 0)
    zb, dz = state()[None].repeat(2, 0), np.zeros((2, 18))
    K = PoseMinimalIntervention(couple_rotation=True, reg=FLOORS).plan(zb, cov, 0.1, dz).KP[0]
    assert coupling(K) > 0.5
    K = PoseMinimalIntervention(reg=FLOORS).plan(zb, cov, 0.1, dz).KP[0]
    assert coupling(K) == 0.0


# ------------------------------------------------------------------- from a GMR on S³
@pytest.fixture(scope="module")
def tray_gmr():
    """Six demonstrations of [t, x, q, ẋ, ω, f, τ]: a tool tilted 30° about y, carried along a
    line while it turns slowly about z; roll and pitch agreed to 0.3°, the yaw offset of each
    demonstration drawn in ±25°."""
    rng = np.random.default_rng(0)
    n, t = 60, np.linspace(0.0, 1.0, 60)
    tilt = quat_exp([0.0, np.deg2rad(30.0), 0.0])
    rows = []
    for _ in range(6):
        yaw = np.deg2rad(rng.uniform(-25.0, 25.0))
        wobble = np.deg2rad(0.3) * rng.normal(size=(n, 3))
        q = quat_multiply(quat_exp(np.outer(t, [0, 0, 0.5]) + [0, 0, yaw] + wobble), tilt)
        x = np.outer(t, [0.3, 0.1, 0.0]) + 0.002 * rng.normal(size=(n, 3))
        f = np.array([0.0, 0.0, -5.0]) + 0.3 * rng.normal(size=(n, 3))
        tau = 0.02 * rng.normal(size=(n, 3))
        dx, w = np.gradient(x, t, axis=0), angular_velocity(t, q)
        rows.append(np.column_stack([t, x, q, dx, w, f, tau]))
    M = Product(Euclidean(1), Euclidean(3), UnitQuaternion(), Euclidean(12))
    gmm = GMM(3, manifold=M, init="kbins", random_state=0).fit(np.concatenate(rows), [n] * 6)
    return t, *gmm.regress([0], list(range(1, 20))).predict(t[:, None])


def test_rotational_stiffness_is_high_where_the_orientation_agreed(tray_gmr):
    """The plan takes the GMR's output as it is; its rotational stiffness is soft about the
    base z (where the yaw varied) and stiff about x and y (tilt agreed). In the tool's frame
    the yaw axis is 30° off z, so a covariance read in the wrong frame would miss it."""
    t, mean, cov = tray_gmr
    assert mean.shape == (60, 19) and cov.shape == (60, 18, 18)
    plan = PoseMinimalIntervention(reg=FLOORS, couple_force=False).plan(mean, cov, t[1] - t[0])
    stiff = 0.5 * (plan.KP[:, 3:, 3:] + np.swapaxes(plan.KP[:, 3:, 3:], 1, 2))
    lam, E = np.linalg.eigh(stiff[10:50])
    assert np.all(np.abs(E[:, 2, 0]) > np.cos(np.deg2rad(3.0)))  # the softest is about z
    assert np.all(lam[:, 1] > 5.0 * lam[:, 0])  # the tilt held several times stiffer
    smap = RotationalStiffnessMap(sigma_min=np.deg2rad(0.5), sigma_max=np.deg2rad(8.0))
    K = pose_stiffness(cov[:, :6, :6], StiffnessMap(50, 300, 0.001, 0.01), smap).K_rot
    lam, E = np.linalg.eigh(K[10:50])
    assert np.all(np.abs(E[:, 2, 0]) > np.cos(np.deg2rad(3.0)))
    np.testing.assert_allclose(lam[:, 1:], smap.s_max)  # tilt: agreed below σ_min
    assert np.all(lam[:, 0] < 0.5 * smap.s_max)


# ------------------------------------------------------------------- input weights
def test_pose_input_weights_follow_bryson_rule_on_ramps():
    t = np.linspace(0.0, 2.0, 201)
    a, alpha, c, g = 0.5, 2.0, 40.0, 3.0  # m/s², rad/s², N/s, N·m/s
    z = 0 * t
    dx, omega = np.stack([a * t, z, z], 1), np.stack([z, alpha * t, z], 1)
    f, torque = np.stack([z, z, -c * t], 1), np.stack([g * t, z, z], 1)
    r_u, r_v, info = pose_input_weights(0.01, [t], [dx], [omega], [f], [torque])
    np.testing.assert_allclose(r_u, [0.01] * 3 + [0.01 * (a / alpha) ** 2] * 3, rtol=1e-9)
    np.testing.assert_allclose(r_v[3:], 0.01 * (a / g) ** 2, rtol=1e-9)
    assert r_v[0] == force_input_weight(0.01, [t], [dx], [f])[0]  # bit for bit
    assert info["angular_acceleration_max_radps2"] == pytest.approx(alpha, rel=1e-9)
    assert info["torque_rate_max_Nmps"] == pytest.approx(g, rel=1e-9)


def test_pose_input_weights_refuse_demonstrations_that_never_turn():
    t = np.linspace(0.0, 1.0, 51)
    ramp = np.stack([t, t, t], 1)
    with pytest.raises(ValueError, match="omega: the demonstrations never change"):
        pose_input_weights(0.01, [t], [ramp], [np.zeros((51, 3))], [ramp], [ramp])
    with pytest.raises(ValueError, match=r"torque\[0\]: expected shape \(51, 3\)"):
        pose_input_weights(0.01, [t], [ramp], [ramp], [ramp], [ramp[:, :2]])


# ------------------------------------------------------------------------ bad input
def test_floors_are_stated_in_their_units():
    np.testing.assert_allclose(
        ROTATIONAL_FLOORS, [np.deg2rad(1) ** 2] * 3 + [0.0025] * 3 + [4e-4] * 3
    )
    np.testing.assert_array_equal(FLOORS[TRANSLATION], MI_FLOORS)
    np.testing.assert_array_equal(FLOORS[ROTATION], ROTATIONAL_FLOORS)
    with pytest.raises(ValueError, match="rotational: variances must be non-negative"):
        pose_floors(MI_FLOORS, -ROTATIONAL_FLOORS)


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("nonunit", r"zeta_bar \(columns 3–6\): row 2 has norm"),
        ("columns", r"zeta_bar: expected 19 columns"),
        ("cov_shape", r"cov: expected shape \(\*, 18, 18\)"),
        ("length", "cov: has 3 steps but zeta_bar has 4"),
        ("nan", "zeta_bar: holds NaN"),
        ("nonspd", "cov: matrix at index"),
        ("dz_shape", r"dzeta_bar: expected shape \(4, 18\)"),
        ("r_u", r"r_u: expected shape \(6\), got \(3,\)"),
        ("reg", r"reg: expected shape \(18\), got \(9,\)"),
        ("no_dz", "dzeta_bar_t: required"),
        ("zeta_nonunit", r"zeta \(columns 3–6\): row 0 has norm"),
        ("cov_t", r"cov_t: expected shape \(18, 18\)"),
        ("plan_zeta", r"zeta \(columns 3–6\)"),
        ("translational", r"translational: expected shape \(9\), got \(6,\)"),
    ],
)
def test_bad_input_is_refused_naming_the_argument(rng, case, match):
    cov, zeta_bar = random_covariances(rng, 4), random_reference(rng, 4)
    mi = PoseMinimalIntervention()
    with pytest.raises(ValueError, match=match):
        if case == "nonunit":
            zeta_bar[2, 3:7] *= 1.01
            mi.plan(zeta_bar, cov, 0.1)
        elif case == "columns":
            mi.plan(zeta_bar[:, :18], cov, 0.1)
        elif case == "cov_shape":
            mi.plan(zeta_bar, cov[:, :9, :9], 0.1)
        elif case == "length":
            mi.plan(zeta_bar, cov[:3], 0.1)
        elif case == "nan":
            zeta_bar[1, 8] = np.nan
            mi.plan(zeta_bar, cov, 0.1)
        elif case == "nonspd":
            cov[1] = -cov[1]
            mi.plan(zeta_bar, cov, 0.1)
        elif case == "dz_shape":
            mi.plan(zeta_bar, cov, 0.1, dzeta_bar=np.zeros((4, 19)))
        elif case == "r_u":
            PoseMinimalIntervention(r_u=[0.01] * 3)
        elif case == "reg":
            PoseMinimalIntervention(reg=MI_FLOORS)
        elif case == "no_dz":
            mi.command(zeta_bar[0], zeta_bar[0], cov[0])
        elif case == "zeta_nonunit":
            zeta = zeta_bar[0].copy()
            zeta[3:7] = [1.0, 0.1, 0.0, 0.0]
            mi.command(zeta, zeta_bar[0], cov[0], np.zeros(18))
        elif case == "cov_t":
            mi.command(zeta_bar[0], zeta_bar[0], cov[:1], np.zeros(18))
        elif case == "plan_zeta":
            zeta = zeta_bar[0].copy()
            zeta[3:7] = 0.0
            mi.plan(zeta_bar, cov, 0.1).command(0, zeta)
        elif case == "translational":
            pose_floors(MI_FLOORS[:6])
