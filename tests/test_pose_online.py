"""PoseOnlineReference: the full-pose online tick from measured poses, against the uncompiled
path (frames by Frame.expand, TP-GMM's product on the manifold, GMR,
PoseMinimalIntervention.command), within the first-order budget of pose_law_sensitivity."""

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

from compliant import TPGMM
from compliant.data.frame import Frame
from compliant.data.synthetic import TRAY_GOAL, TRAY_START, level_tray_transport
from compliant.gains import PoseMinimalIntervention
from compliant.gains.pose_intervention import pose_error, pose_floors
from compliant.gains.pose_online import (
    POSE_FIELDS,
    PoseOnlineReference,
    law_blocks,
    pose_frame_reference,
    pose_law_sensitivity,
)
from compliant.linalg import solve_care
from compliant.manifolds import (
    Euclidean,
    Product,
    UnitQuaternion,
    quat_to_matrix,
)

M = Product(Euclidean(4), UnitQuaternion(), Euclidean(12))  # [t, x, q, ẋ, ω, f, τ]
MI_FLOORS = np.array([1e-6] * 3 + [9e-4] * 3 + [0.04] * 3)  # policies.transport's
DURATION, N = 2.0, 60
#: The objects' yaws of the demonstrations [rad]: start in ±0.4, goal in [−0.3, 0.5].
START_YAWS, GOAL_YAWS = np.linspace(-0.4, 0.4, 6), np.linspace(0.5, -0.3, 6)


def yaw(theta):
    return Rotation.from_euler("z", theta).as_quat(scalar_first=True)


def expanded(positions, quats):
    """The reference path's frames: Frame.from_pose(p, R(q)).expand(POSE_FIELDS)."""
    fr = [
        Frame.from_pose(p, quat_to_matrix(q)).expand(POSE_FIELDS)
        for p, q in zip(positions, quats, strict=True)
    ]
    return np.stack([f.A for f in fr]), np.stack([f.b for f in fr])


@pytest.fixture(scope="module")
def model():
    demos = level_tray_transport(START_YAWS, GOAL_YAWS, N, random_state=0, duration=DURATION)
    X, lengths = demos.stack(POSE_FIELDS)
    return TPGMM(6, reg=1e-5, manifold=M, random_state=0).fit(
        X, *demos.stack_frames(POSE_FIELDS), lengths
    )


def law(couple_rotation=False):
    return PoseMinimalIntervention(
        r=0.01, reg=pose_floors(MI_FLOORS), couple_force=False, couple_rotation=couple_rotation
    )


def random_poses(rng, beyond=False):
    """Both objects' poses; with ``beyond``, the goal's yaw 0.9–1.5 rad from the demonstrated
    range's nearest end (the goal yaws were within [−0.3, 0.5])."""
    pos = np.stack([TRAY_START, TRAY_GOAL]) + 0.05 * rng.standard_normal((2, 3))
    goal_yaw = 0.5 + rng.uniform(0.9, 1.5) if beyond else rng.uniform(-0.3, 0.5)
    return pos, np.stack([yaw(rng.uniform(-0.4, 0.4)), yaw(goal_yaw)])


def measured_state(rng, zeta_bar):
    """A state near the reference: 1 cm, up to ~0.15 rad, velocities and wrenches off."""
    zeta = zeta_bar.copy()
    zeta[:3] += 0.01 * rng.standard_normal(3)
    turn = Rotation.from_rotvec(0.08 * rng.standard_normal(3))
    zeta[3:7] = (turn * Rotation.from_quat(zeta_bar[3:7], scalar_first=True)).as_quat(
        scalar_first=True
    )
    zeta[7:] += rng.standard_normal(12) * np.repeat([0.05, 0.1, 1.0, 0.1], 3)
    return zeta


def exact_riccati(mi, Q):
    """S of Eq. 8 to rounding: solve_care refined by Newton steps, each Lyapunov equation by
    SciPy's Bartels–Stewart solver (independent of the online kernels)."""
    S = solve_care(mi.A, mi.B, Q, mi.R)
    G = mi.B @ np.linalg.solve(mi.R, mi.B.T)
    for _ in range(2):
        res = mi.A.T @ S + S @ mi.A - S @ G @ S + Q
        S = S + scipy.linalg.solve_continuous_lyapunov((mi.A - G @ S).T, -res)
        S = 0.5 * (S + S.T)
    return S


def budgets(mi, rtol, zeta, u, own, ref):
    """Per block of the law: |Δu_b| of a tick's u against the reference path's, its
    first-order budget (S* the exact Riccati solution of the reference's Q, the tick's S
    promised to ``rtol``; its ζ̄ and ζ̄̇ as they differ, the orientation by log(q̄_ref, q̄))
    and |u_ref,b|."""
    zb, cov, dz = own
    zb_ref, cov_ref, dz_ref = ref
    laws, idx, part = law_blocks(mi)
    stars = []
    extra = []
    for law_b, i in zip(laws, idx, strict=True):
        Q_ref, S_ref = law_b._solve(cov_ref[np.ix_(i, i)][None])
        Q_own, _ = law_b._solve(cov[np.ix_(i, i)][None])
        star = exact_riccati(law_b, Q_ref[0])
        stars.append(star)
        # the reference's own solve error, and how far S* moves with the tick's Σ̂
        extra.append(
            np.linalg.norm(S_ref[0] - star) + np.linalg.norm(exact_riccati(law_b, Q_own[0]) - star)
        )
    sens = pose_law_sensitivity(mi, zeta, zb_ref, dz_ref, np.stack(stars))
    dref, drate = pose_error(zb, zb_ref), dz - dz_ref
    u_ref = mi.command(zeta, zb_ref, cov_ref, dz_ref)
    out = []
    for b, (i, p) in enumerate(zip(idx, part, strict=True)):
        s_S, s_ref, s_rate = sens[b]
        norm = np.linalg.norm(stars[b])
        budget = (
            s_S * (rtol * norm + extra[b])
            + s_ref * np.linalg.norm(dref[i])
            + s_rate * np.linalg.norm(drate[i])
        )
        out.append((np.linalg.norm(u[p] - u_ref[p]), budget, np.linalg.norm(u_ref[p])))
    return out


def _relative(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("couple_rotation", [False, True], ids=["decoupled", "coupled"])
def test_tick_equals_the_reference_path_for_random_poses_and_a_yaw_beyond_the_demonstrations(
    model, couple_rotation
):
    mi = law(couple_rotation)
    online = PoseOnlineReference(model, mi)
    rng = np.random.default_rng(1)
    for trial in range(8):
        pos, quats = random_poses(rng, beyond=trial % 2 == 1)
        phase = rng.uniform(0.0, DURATION)
        ref = pose_frame_reference(model, *expanded(pos, quats), phase)
        own = online.reference(pos, quats, phase)
        # ζ̄, Σ̂, ζ̄̇ to the product's tolerance (two iterations to one fixed point)
        for got, want in zip(own, ref, strict=True):
            assert _relative(got, want) < 1e-8
        zeta = measured_state(rng, ref[0])
        u = online.command(zeta, pos, quats, phase)
        for du, budget, size in budgets(mi, online.rtol, zeta, u, own, ref):
            assert du <= budget + 1e-13 * size  # the first-order budget, rounding besides
            assert du <= 1e-8 * size
    assert online.stats["product_unconverged"] == 0


def test_warm_ticks_along_a_turning_goal_stay_within_the_budget(model):
    # The goal slides 5 cm and turns by 0.3 rad past the demonstrated range while the phase runs
    # at 1 kHz: every tick a warm product and warm Riccati solves.
    mi = law()
    online = PoseOnlineReference(model, mi)
    rng = np.random.default_rng(2)
    pos, quats = random_poses(rng)
    zeta = measured_state(rng, pose_frame_reference(model, *expanded(pos, quats), 0.5)[0])
    n = 300
    for i in range(n):
        p = pos + [[0.0, 0.0, 0.0], [0.0, 0.05 * i / n, 0.0]]
        q = quats.copy()
        q[1] = yaw(0.5 + 0.3 * i / n)
        phase = 0.5 + i * 1e-3
        u = online.command(zeta, p, q, phase)
        if i % 60 == 0 or i == n - 1:
            own = (online.last_reference, online._cov.copy(), online._dzeta.copy())
            ref = pose_frame_reference(model, *expanded(p, q), phase)
            for du, budget, size in budgets(mi, online.rtol, zeta, u, own, ref):
                assert du <= budget + 1e-13 * size
    stats = online.stats
    assert stats["solves"] == 2  # the first tick, cold for both blocks
    # a full pass (every component stepped) on the first tick and per 0.1 rad the goal turned
    # relative to the start (measured 3), warm products otherwise
    assert stats["full_passes"] <= 4
    assert stats["product_unconverged"] == 0


def test_noisy_warm_ticks_keep_the_reference_paths_answer_to_the_products_tolerance(model):
    # Poses read with 5 mm / 2° of noise, the goal's yaw 0.8 rad beyond the demonstrations: a
    # component with a small gate share stops its product on a step below tol / its weighted
    # share (pose_online_kernel.SHARE_FLOOR), yet ζ̄, Σ̂ and ζ̄̇ stay as close to the reference
    # path's as when every needed component stopped below tol (1.09e-11 both ways; a floor of
    # 1e-6 leaves 2.2e-11); stopping them all at 100 × tol (1e-8) instead leaves 1.4e-10.
    mi = law()
    online = PoseOnlineReference(model, mi)
    rng = np.random.default_rng(4)
    pos = np.stack([TRAY_START, TRAY_GOAL])
    zeta = None
    worst = 0.0
    for i in range(200):
        p = pos + 5e-3 * rng.standard_normal((2, 3))
        noise = 0.035 * rng.standard_normal(2)
        q = np.stack([yaw(0.1 + noise[0]), yaw(1.3 + noise[1])])
        phase = 0.3 + i * 1e-3
        if zeta is None:
            zeta = measured_state(rng, pose_frame_reference(model, *expanded(p, q), phase)[0])
        online.command(zeta, p, q, phase)
        if i % 20 == 19:
            ref = pose_frame_reference(model, *expanded(p, q), phase)
            own = (online.last_reference, online._cov, online._dzeta)
            worst = max(worst, *(_relative(a, b) for a, b in zip(own, ref, strict=True)))
    assert worst <= 3e-11
    assert online.stats["product_unconverged"] == 0


def test_the_previous_ticks_reference_would_fail_the_budget(model):
    # What a tick that kept the last reference (no product, no GMR for the poses of now) would
    # command: the budget above rejects it.
    mi = law()
    online = PoseOnlineReference(model, mi)
    rng = np.random.default_rng(3)
    pos, quats = random_poses(rng)
    stale = pose_frame_reference(model, *expanded(pos, quats), 1.0)
    moved = quats.copy()
    moved[1] = yaw(np.arctan2(quats[1, 3], quats[1, 0]) * 2 + 0.02)  # the goal turned 0.02 rad
    zeta = measured_state(rng, stale[0])
    ref = pose_frame_reference(model, *expanded(pos, moved), 1.0)
    fresh = online.command(zeta, pos, moved, 1.0)
    assert all(du <= b + 1e-13 * s for du, b, s in budgets(mi, 1e-11, zeta, fresh, ref, ref))
    kept = mi.command(zeta, *stale)
    worst = max(du / b for du, b, _ in budgets(mi, 1e-11, zeta, kept, ref, ref))
    assert worst > 10.0


def test_the_quaternions_sign_does_not_change_u(model):
    mi = law()
    plus, minus = PoseOnlineReference(model, mi), PoseOnlineReference(model, mi)
    rng = np.random.default_rng(4)
    for trial in range(5):
        pos, quats = random_poses(rng, beyond=trial == 4)
        phase = rng.uniform(0.0, DURATION)
        zeta = measured_state(rng, pose_frame_reference(model, *expanded(pos, quats), phase)[0])
        flipped = zeta.copy()
        flipped[3:7] *= -1.0
        signs = np.array([[1.0], [-1.0]]) if trial % 2 else np.array([[-1.0], [-1.0]])
        u = plus.command(zeta, pos, quats, phase)
        v = minus.command(flipped, pos, signs * quats, phase)
        np.testing.assert_array_equal(u, v)
        assert np.linalg.norm(u) > 1.0  # a command, not zero for both


def test_arguments_of_another_type_or_layout_give_the_same_tick(model):
    # The compiled tick admits only C-contiguous writeable float64 arrays; anything else takes
    # the checked path, which converts it, instead of compiling a specialisation for it.
    from compliant.gains import pose_tick_kernel

    mi = law()
    rng = np.random.default_rng(8)
    pos, quats = random_poses(rng)
    zeta = measured_state(rng, pose_frame_reference(model, *expanded(pos, quats), 1.0)[0])
    frozen = zeta.copy()
    frozen.flags.writeable = False
    strided = np.empty((19, 2))
    strided[:, 0] = zeta
    variants = [
        (zeta.tolist(), pos.tolist(), quats.tolist(), 1),
        (frozen, np.asfortranarray(pos), quats, np.float32(1.0)),
        (strided[:, 0], pos, np.array(quats, order="F"), np.array(1.0)),
    ]
    u = PoseOnlineReference(model, mi).command(zeta, pos, quats, 1.0)
    for args in variants:
        online = PoseOnlineReference(model, mi)
        np.testing.assert_array_equal(online.command(*args), u)
        zeta_bar = online.reference(pos, quats, 1.0)[0]
        np.testing.assert_allclose(online.last_reference, zeta_bar, rtol=1e-12, atol=1e-12)
    assert pose_tick_kernel.packed_tick.signatures == [pose_tick_kernel.SIGNATURE]


def test_rate_scales_the_reference_velocities_and_rates(model):
    mi = law()
    online = PoseOnlineReference(model, mi)
    rng = np.random.default_rng(5)
    pos, quats = random_poses(rng)
    zb, cov, dz = pose_frame_reference(model, *expanded(pos, quats), 1.2)
    zeta = measured_state(rng, zb)
    rho = 0.4
    zs, ds = zb.copy(), dz.copy()
    zs[7:13] *= rho  # x̄̇, ω̄
    ds[:6] *= rho
    ds[6:12] *= rho**2  # x̄̈, ω̄̇
    ds[12:] *= rho  # f̄̇, τ̄̇
    u = online.command(zeta, pos, quats, 1.2, rate=rho)
    assert _relative(u, mi.command(zeta, zs, cov, ds)) < 1e-8
    assert _relative(u, mi.command(zeta, zb, cov, dz)) > 1e-3


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda a: a.update(quaternions=a["quaternions"] * [[1.0], [1.01]]), "quaternions: row 1"),
        (lambda a: a["zeta"].__setitem__(3, 0.9 * a["zeta"][3]), r"zeta \(columns 3–6\)"),
        (lambda a: a.update(positions=a["positions"][0]), "positions"),
        (lambda a: a.update(quaternions=a["quaternions"][:, :3]), "quaternions"),
        (lambda a: a.update(zeta=a["zeta"][:18]), "zeta"),
        (lambda a: a["positions"].__setitem__((1, 2), np.nan), "pose 1 holds NaN"),
        (lambda a: a["zeta"].__setitem__(10, np.inf), "zeta: holds NaN or inf"),
        (lambda a: a.update(phase=np.nan), "phase"),
    ],
    ids=[
        "non-unit pose quaternion",
        "non-unit state quaternion",
        "positions shape",
        "quaternions shape",
        "zeta shape",
        "NaN position",
        "inf in zeta",
        "NaN phase",
    ],
)
def test_bad_input_is_refused_naming_the_argument(model, change, match):
    online = PoseOnlineReference(model, law())
    rng = np.random.default_rng(6)
    pos, quats = random_poses(rng)
    zeta = measured_state(rng, pose_frame_reference(model, *expanded(pos, quats), 1.0)[0])
    args = {"zeta": zeta, "positions": pos, "quaternions": quats, "phase": 1.0}
    change(args)
    with pytest.raises(ValueError, match=match):
        online.command(**args)


def test_a_model_or_law_that_is_not_the_full_pose_is_refused(model):
    flat = TPGMM(2, random_state=0).fit(
        np.random.default_rng(0).standard_normal((40, 4)), np.eye(4)[None], np.zeros((1, 4))
    )
    with pytest.raises(ValueError, match="model: expected a TPGMM on the full pose"):
        PoseOnlineReference(flat, law())
    with pytest.raises(TypeError, match="mi: expected a PoseMinimalIntervention"):
        PoseOnlineReference(model, object())


def test_level_tray_transport_varies_yaw_and_keeps_the_tray_level():
    demos = level_tray_transport(START_YAWS, GOAL_YAWS, N, random_state=0, duration=DURATION)
    ends = np.stack(
        [Rotation.from_quat(d.quat[-1], scalar_first=True).as_euler("xyz") for d in demos]
    )
    # roll and pitch agree (the hand's 0.1 rad roll, 0.5° noise), yaw follows the goal object
    assert np.ptp(ends[:, 0]) < np.deg2rad(3) and np.ptp(ends[:, 1]) < np.deg2rad(3)
    np.testing.assert_allclose(ends[:, 2], GOAL_YAWS, atol=np.deg2rad(3))
    assert sum(d.quat_sign_changes for d in demos) > 0  # recorded flips, made continuous
    with pytest.raises(ValueError, match="goal_yaws"):
        level_tray_transport(START_YAWS, GOAL_YAWS[:3])
