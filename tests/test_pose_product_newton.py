"""The product of Eq. 1 on the manifold in the full-pose tick: Newton steps (the rotation columns
of the derivative by forward differences, applied through a Woodbury gain) reach the fixed point
of the fixed-point iteration in fewer steps where that iteration contracts slowly — the
factors' orientations far apart, at a goal yaw beyond the demonstrations."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from compliant import TPGMM
from compliant.data.synthetic import TRAY_GOAL, TRAY_START, level_tray_transport
from compliant.gains import PoseMinimalIntervention
from compliant.gains import pose_online_kernel as kernel
from compliant.gains.pose_intervention import pose_floors
from compliant.gains.pose_online import POSE_FIELDS, PoseOnlineReference
from compliant.manifolds import Euclidean, Product, UnitQuaternion
from compliant.models.riemannian import PRODUCT_TOL

M = Product(Euclidean(4), UnitQuaternion(), Euclidean(12))
MI_FLOORS = np.array([1e-6] * 3 + [9e-4] * 3 + [0.04] * 3)


@pytest.fixture(scope="module")
def online():
    demos = level_tray_transport(
        np.linspace(-0.4, 0.4, 6), np.linspace(0.5, -0.3, 6), 60, random_state=0, duration=2.0
    )
    X, lengths = demos.stack(POSE_FIELDS)
    tp = TPGMM(6, reg=1e-5, manifold=M, random_state=0).fit(
        X, *demos.stack_frames(POSE_FIELDS), lengths
    )
    mi = PoseMinimalIntervention(r=0.01, reg=pose_floors(MI_FLOORS), couple_force=False)
    return PoseOnlineReference(tp, mi)


def converge(online, c, mu, newton, G):
    """Steps of component c from ``mu`` until one is below PRODUCT_TOL: (μ, step sizes)."""
    fmeans, fprec, *_ = online._product_state
    work = online._product_state[10]
    lam, L, w = np.zeros((19, 19)), np.zeros((19, 19)), np.zeros(19)
    mu = mu.copy()
    steps = []
    while not steps or steps[-1] >= PRODUCT_TOL:
        tail = bool(steps)  # the first step forms Λ and its factor, the later their tail
        steps.append(kernel.product_step(fmeans, fprec, c, mu, lam, L, w, work, G, newton, tail))
        assert steps[-1] >= 0.0 and len(steps) < 50
    return mu, steps


def yaw(theta):
    return Rotation.from_euler("z", theta).as_quat(scalar_first=True)


def test_newton_steps_reach_the_same_product_in_fewer_steps_beyond_the_demonstrations(online):
    pos = np.stack([TRAY_START, TRAY_GOAL])
    quats = np.stack([yaw(0.1), yaw(1.6)])  # the goal 1.1 rad past the demonstrated yaws
    online.command(np.r_[TRAY_START, yaw(0.1), np.zeros(12)], pos, quats, 1.0)
    ps = online._product_state
    c = int(np.flatnonzero(ps[5])[0])  # a component GMR needs here
    start = ps[2][c].copy()
    # where a warm tick starts: 1 mm and 3 mrad off (Newton's quadratic term is large this far
    # from the data, ~10 / rad: from 0.05 rad the fixed-point iteration does better, and the
    # tick drops Newton's steps where one does not halve the step before)
    start[1:4] += 1e-3
    start[4:8] = (
        Rotation.from_rotvec([3e-3, -2e-3, 0.0]) * Rotation.from_quat(start[4:8], scalar_first=True)
    ).as_quat(scalar_first=True)
    fixed, plain = converge(online, c, start, False, np.zeros((19, 3)))
    # the regime where it matters: the fixed-point iteration contracts by more than 1e-2
    assert plain[3] / plain[2] > 1e-2
    # the gain as a tick keeps it: estimated at the product of a tick before
    G = np.zeros((19, 3))
    assert kernel.newton_columns(ps[0], ps[1], c, ps[2][c].copy(), G, ps[10])
    found, newton = converge(online, c, start, True, G)
    assert len(newton) <= len(plain) - 2
    # one fixed point (q and −q one rotation): both stop within ~1e-12 of it
    sign = np.sign(found[4:8] @ fixed[4:8])
    np.testing.assert_allclose(found[4:8] * sign, fixed[4:8], atol=1e-11)
    np.testing.assert_allclose(np.r_[found[:4], found[8:]], np.r_[fixed[:4], fixed[8:]], atol=1e-9)
