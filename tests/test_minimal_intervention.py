import numpy as np
import pytest
import scipy.linalg as sl
from conftest import random_spd
from hypothesis import given, settings
from hypothesis import strategies as st

from compliant import MinimalIntervention


def test_system_matrices_are_exactly_eq3():
    mi = MinimalIntervention(dim=3)
    eye, Z = np.eye(3), np.zeros((3, 3))
    np.testing.assert_array_equal(mi.A, np.block([[Z, eye, Z], [Z, Z, eye], [Z, Z, Z]]))
    np.testing.assert_array_equal(mi.B, np.block([[Z, Z], [eye, Z], [Z, eye]]))


def random_covariances(rng, T):
    scales = np.array([1e-2] * 3 + [5e-2] * 3 + [1.0] * 3)
    return np.stack([random_spd(rng, 9) * np.outer(scales, scales) for _ in range(T)])


def test_gains_are_input_weighted_riccati_solution(rng):
    cov = random_covariances(rng, 4)
    mi = MinimalIntervention(r=0.01)
    plan = mi.plan(np.zeros((4, 9)), cov, dt=0.01)
    for t in range(4):
        Q = np.linalg.inv(cov[t] + 1e-8 * np.eye(9))
        S = sl.solve_continuous_are(mi.A, mi.B, Q, 0.01 * np.eye(6))
        K = (mi.B[:, :3].T @ S) / 0.01
        np.testing.assert_allclose(plan.K[t], K, rtol=1e-7)
        np.testing.assert_allclose(plan.KP[t], K[:, :3], rtol=1e-7)
        np.testing.assert_allclose(plan.KF[t], K[:, 6:], rtol=1e-7)
    assert plan.residual.max() <= 1e-9


def test_closed_loop_with_full_input_matrix_is_stable(rng):
    cov = random_covariances(rng, 3)
    mi = MinimalIntervention()
    plan = mi.plan(np.zeros((3, 9)), cov, dt=0.01)
    for S in plan.S:
        closed = mi.A - mi.B @ np.linalg.solve(mi.R, mi.B.T) @ S
        assert np.linalg.eigvals(closed).real.max() < 0


def test_stiffness_falls_as_positional_variance_grows():
    mi = MinimalIntervention()
    stiffness = []
    for sd in (0.001, 0.01, 0.1):
        cov = np.diag([sd**2] * 3 + [0.05**2] * 3 + [1.0] * 3)[None].repeat(3, 0)
        stiffness.append(np.linalg.eigvalsh(mi.plan(np.zeros((3, 9)), cov, 0.01).KP[0]).min())
    assert stiffness[0] > stiffness[1] > stiffness[2] > 0


def test_feedforward_solves_eq9(rng):
    T = 20
    cov = random_covariances(rng, T)
    t = np.linspace(0, 1, T)
    zeta_bar = np.column_stack(
        [np.outer(t**2, [1, 2, 3]), np.outer(2 * t, [1, 2, 3]), np.outer(np.sin(t), [0, 0, -5])]
    )
    mi = MinimalIntervention()
    plan = mi.plan(zeta_bar, cov, dt=t[1] - t[0])
    dz = mi.reference_derivative(zeta_bar, t[1] - t[0])
    G = mi.B @ np.linalg.solve(mi.R, mi.B.T)
    for k in range(T):
        S, d = plan.S[k], plan.d[k]
        eq9 = -mi.A.T @ d + S @ mi.A @ zeta_bar[k] + S @ G @ d - S @ dz[k]
        np.testing.assert_allclose(eq9, 0.0, atol=1e-8 * np.abs(S @ dz[k]).max())


def test_feedforward_switch_zeroes_d(rng):
    cov = random_covariances(rng, 5)
    zeta_bar = rng.normal(size=(5, 9))
    plan = MinimalIntervention(feedforward=False).plan(zeta_bar, cov, dt=0.1)
    np.testing.assert_array_equal(plan.d, 0.0)
    np.testing.assert_array_equal(plan.u_ff, 0.0)


def test_online_command_equals_planned_command(rng):
    cov = random_covariances(rng, 6)
    zeta_bar = rng.normal(size=(6, 9))
    mi = MinimalIntervention()
    plan = mi.plan(zeta_bar, cov, dt=0.05)
    dz = mi.reference_derivative(zeta_bar, 0.05)
    zeta = zeta_bar[3] + 0.01 * rng.normal(size=9)
    np.testing.assert_allclose(
        mi.command(zeta, zeta_bar[3], cov[3], dz[3]), plan.command(3, zeta), rtol=1e-8, atol=1e-10
    )


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_decoupled_force_gains_stay_within_unit_interval(seed):
    rng = np.random.default_rng(seed)
    cov = random_covariances(rng, 3)
    plan = MinimalIntervention(couple_force=False).plan(np.zeros((3, 9)), cov, dt=0.1)
    eig = np.linalg.eigvals(plan.KF)
    assert np.all(eig.real > -1e-9) and np.all(eig.real < 1 + 1e-9)


@pytest.mark.parametrize(
    ("kwargs", "call", "match"),
    [
        ({"r": 0.0}, None, "r: expected a finite positive"),
        ({"r": -1.0}, None, "r:"),
        ({"r_u": [1.0, -1.0, 1.0]}, None, "r_u"),
        ({}, "nonspd", "cov: matrix at index"),
        ({}, "asym", "cov: covariance at step 0 is not symmetric"),
        ({}, "nan", "zeta_bar: holds NaN"),
        ({}, "shape", r"cov: expected shape \(\*, 9, 9\)"),
        ({}, "length", "cov: has 3 steps but zeta_bar has 4"),
        ({}, "nodz", "dzeta_bar_t: required"),
    ],
)
def test_bad_input_raises_value_error(rng, kwargs, call, match):
    cov = random_covariances(rng, 4)
    zeta_bar = np.zeros((4, 9))
    with pytest.raises(ValueError, match=match):
        mi = MinimalIntervention(**kwargs)
        if call == "nonspd":
            cov[2] = -cov[2]
            mi.plan(zeta_bar, cov, 0.1)
        elif call == "asym":
            cov[0, 0, 1] += 1.0
            mi.plan(zeta_bar, cov, 0.1)
        elif call == "nan":
            zeta_bar[1, 2] = np.nan
            mi.plan(zeta_bar, cov, 0.1)
        elif call == "shape":
            mi.plan(zeta_bar, cov[:, :6, :6], 0.1)
        elif call == "length":
            mi.plan(zeta_bar, cov[:3], 0.1)
        elif call == "nodz":
            mi.command(np.zeros(9), np.zeros(9), cov[0])


def test_transport_layout_of_a_demonstration_without_force_is_refused():
    from compliant import Demonstration, DemoSet

    t = np.linspace(0, 1, 10)
    demo = Demonstration(t, np.column_stack([t, t, t]))
    with pytest.raises(ValueError, match="f"):
        DemoSet([demo]).stack(("t", "x", "dx", "f"))


def test_frames_of_the_wrong_shape_are_refused_by_the_product(rng):
    from compliant import TPGMM

    X = rng.normal(size=(60, 4))
    A = np.broadcast_to(np.eye(4), (2, 4, 4))
    tp = TPGMM(n_components=2, random_state=0).fit(X, A, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="A:"):
        tp.product(np.eye(3)[None].repeat(2, 0), np.zeros((2, 3)))


def test_force_input_weight_matches_bryson_rule_on_ramps():
    from compliant.gains.minimal_intervention import force_input_weight

    t = np.linspace(0.0, 2.0, 201)
    a, c = 0.5, 40.0  # m/s², N/s
    dx = np.stack([a * t, 0 * t, 0 * t], 1)
    f = np.stack([0 * t, 0 * t, -c * t], 1)
    r_v, info = force_input_weight(0.01, [t], [dx], [f])
    assert info["acceleration_max_mps2"] == pytest.approx(a, rel=1e-9)
    assert info["force_rate_max_Nps"] == pytest.approx(c, rel=1e-9)
    assert r_v == pytest.approx(0.01 * (a / c) ** 2, rel=1e-9)


def test_force_input_weight_refuses_demonstrations_without_motion():
    from compliant.gains.minimal_intervention import force_input_weight

    t = np.linspace(0.0, 1.0, 51)
    with pytest.raises(ValueError, match="neither accelerate"):
        force_input_weight(0.01, [t], [np.zeros((51, 3))], [np.zeros((51, 3))])


def _force_gain(sigma_x, sigma_f, r_v):
    cov = np.tile(np.diag([sigma_x**2] * 3 + [0.03**2] * 3 + [sigma_f**2] * 3), (3, 1, 1))
    mi = MinimalIntervention(r=0.01, r_v=r_v, couple_force=False)
    return float(mi.plan(np.zeros((3, 9)), cov, dt=0.1).KF[0, 0, 0])


@pytest.mark.parametrize("sigma_f", [0.2, 2.0, 10.0, 50.0])
def test_equal_input_weights_make_the_robot_cancel_sensed_forces(sigma_f):
    """R = r I in SI units: K^F ≥ 0.87 whatever the force varied (the transport finding)."""
    assert _force_gain(0.04, sigma_f, r_v=0.01) >= 0.87


def test_bryson_weighted_force_input_lets_the_robot_yield_to_unexpected_force():
    r_v = 0.01 * (0.9 / 57.0) ** 2  # the transport demonstrations' peaks
    agreed, varied = _force_gain(0.04, 0.2, r_v), _force_gain(0.04, 10.0, r_v)
    # K^F still grows with the force variance, from a robot that yields (K^F ≈ 0.1) where
    # the demonstrations' force agreed to one that cancels most of a force they varied in.
    assert agreed < 0.15 and 0.5 < varied < 0.87
