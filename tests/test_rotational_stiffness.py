"""The stiffness map of Eq. 16–20 for rotations: a rotational stiffness [N·m/rad] from the
orientation covariance of a GMR on R³ × S³ (issue 22, §3)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.linalg as sl
from conftest import random_spd
from scipy.spatial.transform import Rotation

from compliant import RotationalStiffnessMap, StiffnessMap, pose_stiffness
from compliant.gains import RotationalStiffnessMap as FromGains
from compliant.gains.stiffness import ROTATIONAL_STIFFNESS

DEG = math.pi / 180.0


def orientation_covariances(rng, n, scale_deg=(0.3, 15.0)):
    """n random orientation covariances (n, 3, 3) [rad²]: random axes, σ log-uniform in
    ``scale_deg`` degrees."""
    R = Rotation.random(n, random_state=rng).as_matrix()
    sd = np.exp(rng.uniform(*np.log(scale_deg), size=(n, 3))) * DEG
    return (R * sd[:, None, :] ** 2) @ np.swapaxes(R, 1, 2)


def test_the_map_is_stiffness_maps_continuous_form_in_its_units():
    smap = RotationalStiffnessMap()
    assert FromGains is RotationalStiffnessMap and isinstance(smap, StiffnessMap)
    assert smap.form == "continuous" and smap.centre == "report"
    assert (smap.s_min, smap.s_max, smap.sigma_min, smap.sigma_max) == ROTATIONAL_STIFFNESS
    assert smap.k0 == pytest.approx(255.0, abs=0.5)  # 2 s_max / (σ_max − σ_min), N·m/rad²
    same = StiffnessMap(*ROTATIONAL_STIFFNESS)
    sigma = np.linspace(0.0, 20.0, 401) * DEG
    np.testing.assert_array_equal(smap.eigenvalues(sigma), same.eigenvalues(sigma))
    assert repr(smap).startswith("RotationalStiffnessMap(s_min=3, s_max=20")


def _softer_each_time(stiffnesses) -> bool:
    """Whether each (N, 3, 3) stack is below the previous one in the Loewner order, and
    strictly somewhere on every matrix (its trace lower)."""
    for a, b in itertools.pairwise(stiffnesses):
        if np.linalg.eigvalsh(a - b)[:, 0].min() < -1e-12 * np.abs(a).max():
            return False
        if not np.all(np.trace(a - b, axis1=1, axis2=2) > 0):
            return False
    return True


def test_stiffness_is_monotone_in_the_orientation_variance(rng):
    """A larger orientation covariance (in the Loewner order, same axes) never gives a stiffer
    hand, and a softer one inside the range; the covariance given in deg² instead of rad²
    (σ 57× too large, every direction saturated at s_min) is never softer."""
    smap = RotationalStiffnessMap()
    C = orientation_covariances(rng, 50, (0.5, 8.0))
    factors = (1.0, 1.5, 3.0)
    assert _softer_each_time([smap(c * C) for c in factors])
    assert not _softer_each_time([smap(c * C / DEG**2) for c in factors])
    sigma = np.linspace(0.0, 15.0, 1501) * DEG
    s = smap.eigenvalues(sigma)
    inside = (sigma > 1.01 * DEG) & (sigma < 9.99 * DEG)
    assert np.all(np.diff(s) <= 0) and np.all(np.diff(s[inside]) < 0)


def test_stiffness_stays_within_its_bounds_and_saturates_outside_the_range(rng):
    smap = RotationalStiffnessMap(2.0, 30.0, 0.5 * DEG, 12.0 * DEG)
    lam = np.linalg.eigvalsh(smap(orientation_covariances(rng, 200, (0.01, 90.0))))
    assert lam.min() >= 2.0 - 1e-12 and lam.max() <= 30.0 + 1e-12
    np.testing.assert_array_equal(smap.eigenvalues([0.0, 0.2 * DEG, 0.5 * DEG]), 30.0)
    np.testing.assert_array_equal(smap.eigenvalues([12.0 * DEG, 40.0 * DEG, 3.0]), 2.0)


@pytest.mark.parametrize("form", ["continuous", "report"])
def test_stiffness_is_continuous_in_the_covariance(form):
    """Along a path of covariances whose σ sweep through both saturations (axes fixed, σ₃ = 2σ₁,
    steps of 1e-4° in σ₁) K moves by at most the continuous form's slope bound
    (s_max − s_min) g / (T(σ_max) − T(σ_min)) times the largest step of a σ; the printed
    Eq. 19 (form="report") steps at σ_min by p₁(1 + T(σ_min)) = 0.72 N·m/rad with these
    defaults, hundreds of times that."""
    smap = RotationalStiffnessMap(form=form)
    R = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix()
    step = 1e-4 * DEG
    sigma = np.arange(0.0, 12.0 * DEG, step)
    diag = np.stack([sigma, np.full_like(sigma, 3 * DEG), 2.0 * sigma], 1) ** 2
    K = smap((R * diag[:, None, :]) @ R.T)
    jump = np.linalg.norm(np.diff(K, axis=0), ord=2, axis=(1, 2)).max()
    g, c = smap.gain, smap.sigma_centre
    spread = np.tanh(g * (smap.sigma_max - c)) - np.tanh(g * (smap.sigma_min - c))
    bound = (smap.s_max - smap.s_min) * g / spread * 2.0 * step
    if form == "continuous":
        assert jump <= 1.01 * bound
    else:
        printed = 0.5 * (smap.s_max - smap.s_min) * (1 + np.tanh(g * (smap.sigma_min - c)))
        assert printed == pytest.approx(0.72, abs=0.01)
        assert jump > 100.0 * bound and jump == pytest.approx(printed, rel=1e-3)


def test_stiffness_and_damping_are_symmetric_positive_definite(rng):
    """SPD for any PSD orientation covariance — also a singular one (a rotation that never
    varied about one axis) — and the damping shares the stiffness's axes."""
    smap = RotationalStiffnessMap()
    C = orientation_covariances(rng, 100)
    v = rng.normal(size=(20, 3))
    C[:20] = 1e-3 * v[:, :, None] * v[:, None, :]  # rank one
    K = smap(C)
    np.testing.assert_array_equal(K, np.swapaxes(K, 1, 2))
    assert np.linalg.eigvalsh(K)[:, 0].min() >= smap.s_min - 1e-12 > 0
    D = smap.damping(K)
    np.testing.assert_allclose(D @ K, K @ D, atol=1e-9 * smap.s_max**1.5)
    assert np.linalg.eigvalsh(D)[:, 0].min() > 0


def test_stiffness_is_soft_about_the_axis_the_orientation_varied_on():
    """A yaw that varied by 12° and a tilt agreed to 0.5°: s_min about the yaw axis, s_max
    about the others, whatever the axes are in the base frame."""
    R = Rotation.from_euler("xyz", [0.0, 30.0, 0.0], degrees=True).as_matrix()
    axis = R[:, 2]
    C = R @ np.diag(np.deg2rad([0.5, 0.5, 12.0]) ** 2) @ R.T
    K = RotationalStiffnessMap()(C)
    np.testing.assert_allclose(K @ axis, 3.0 * axis, atol=1e-12)
    np.testing.assert_allclose(K, 20.0 * np.eye(3) - 17.0 * np.outer(axis, axis), atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "cov", "match"),
    [
        ({"sigma_max": 4.0}, None, "sigma_max: expected an angle below π"),
        ({"sigma_min": 0.2, "sigma_max": 0.1}, None, "sigma_min: expected sigma_min < sigma_max"),
        ({"s_min": 30.0}, None, "s_min: expected s_min < s_max"),
        ({"form": "jump"}, None, "form"),
        ({}, np.eye(6), r"cov: expected covariances of the rotation vector \[rad²\]"),
        ({}, np.diag([1e-3, 1e-3, -1e-3]), "cov: expected positive semi-definite"),
        ({}, np.triu(np.ones((3, 3))) * 1e-3, "cov: expected symmetric"),
        ({}, np.full((3, 3), np.nan), "cov"),
    ],
)
def test_bad_input_is_refused_naming_the_argument(kwargs, cov, match):
    with pytest.raises(ValueError, match=match):
        RotationalStiffnessMap(**kwargs)(np.eye(3) * 1e-4 if cov is None else cov)


# ------------------------------------------------------------------ R³ × S³ together
def test_rotational_map_maps_diagonal_eigenvalues_as_the_1d_map():
    smap = RotationalStiffnessMap()
    assert (smap.s_min, smap.s_max) == (3.0, 20.0)
    np.testing.assert_allclose([smap.sigma_min, smap.sigma_max], np.deg2rad([1.0, 10.0]))
    sd_rot = np.deg2rad([0.5, 4.0, 12.0])
    sd_x = np.array([0.002, 0.01, 0.03])
    cov = np.diag(np.r_[sd_x, sd_rot] ** 2)
    trans = StiffnessMap(50, 300, 0.005, 0.02)
    out = pose_stiffness(cov, trans, inertia=0.04, mass=2.0)
    np.testing.assert_allclose(out.K_rot, np.diag(smap.eigenvalues(sd_rot)), atol=1e-12)
    np.testing.assert_allclose(out.K_trans, np.diag(trans.eigenvalues(sd_x)), atol=1e-10)
    np.testing.assert_allclose(out.D_rot, np.diag(2 * np.sqrt(0.04 * smap.eigenvalues(sd_rot))))
    np.testing.assert_allclose(out.D_trans, np.diag(2 * np.sqrt(2.0 * trans.eigenvalues(sd_x))))
    assert out.K_rot[0, 0] == 20.0 and out.K_rot[2, 2] == 3.0  # saturated beyond the range


def test_rotated_orientation_covariance_rotates_the_rotational_stiffness(rng):
    C = random_spd(rng, 6) * 1e-3
    R = Rotation.random(random_state=5).as_matrix()
    T = sl.block_diag(np.eye(3), R)
    trans = StiffnessMap(50, 300, 0.005, 0.05)
    a = pose_stiffness(np.stack([C, C]), trans)
    b = pose_stiffness(np.stack([T @ C @ T.T] * 2), trans)
    np.testing.assert_allclose(b.K_rot, R @ a.K_rot @ R.T, atol=1e-10)
    np.testing.assert_allclose(b.D_rot, R @ a.D_rot @ R.T, atol=1e-10)
    np.testing.assert_allclose(b.K_trans, a.K_trans, atol=1e-10)
    # The cross-covariance is not used; unit mass: the StiffnessMap's own damping, exactly.
    D = C.copy()
    D[:3, 3:] = D[3:, :3] = 0.0
    np.testing.assert_array_equal(pose_stiffness(D, trans).K_rot, a.K_rot[0])
    np.testing.assert_array_equal(a.D_trans, trans.damping(a.K_trans))


@pytest.mark.parametrize(
    ("args", "kwargs", "exc", "match"),
    [
        ((np.eye(3),), {}, ValueError, r"cov: expected covariances of \[x \(3\) m"),
        ((np.diag([-1.0, 1, 1, 1, 1, 1]),), {}, ValueError, "cov: expected positive semi"),
        ((np.triu(np.ones((6, 6))),), {}, ValueError, "cov: expected symmetric"),
        ((np.eye(6),), {"mass": 0.0}, ValueError, "mass"),
        ((np.eye(6),), {"inertia": -1.0}, ValueError, "inertia"),
        (
            (np.eye(6),),
            {"rotational": (3, 20)},
            TypeError,
            "rotational: expected a RotationalStiffnessMap",
        ),
    ],
)
def test_pose_stiffness_refuses_bad_input(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        pose_stiffness(*args, StiffnessMap(50, 300, 0.01, 0.1), **kwargs)


def test_rescaling_maps_each_block_over_its_own_range(rng):
    """With rescale_*, the least-varied direction of each block over the whole array gets
    s_max and the most-varied s_min, whatever the other block's units; the swapped maps
    (σ in m read as rad) are refused rather than rescaled silently."""
    C = np.stack([random_spd(rng, 6) for _ in range(10)])
    scale = np.r_[[1e-2] * 3, [0.1] * 3]  # m and rad: the blocks on different scales
    C = C * np.outer(scale, scale)
    trans, rot = StiffnessMap(50, 300, 0.005, 0.05), RotationalStiffnessMap()
    out = pose_stiffness(C, trans, rot, rescale_translation=True, rescale_rotation=True)
    for K, smap in ((out.K_trans, trans), (out.K_rot, rot)):
        lam = np.linalg.eigvalsh(K)
        assert lam.min() == pytest.approx(smap.s_min) and lam.max() == pytest.approx(smap.s_max)
    with pytest.raises(TypeError, match="translational: expected a StiffnessMap"):
        pose_stiffness(C, rot, rot)
