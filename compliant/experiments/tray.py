"""A tray carried level (issue 22, §5): the transport of report §1.3 where orientation matters.

The object's yaw at the start and at the goal varies across the demonstrations; roll and pitch
are what they agree on (the tray is carried level). The skill learns the hand's full pose and
wrench, [t, x, q, ẋ, ω, f, τ], with a TP-GMM on R⁴ × S³ × R¹² in the frames of the tray's
initial and target poses (:func:`compliant.data.synthetic.level_tray_transport`), retrieves
the reference by GMR in each frame then the product (:func:`reference`), and reproduces the
carry for new poses — the last with a goal yaw beyond the demonstrated range —
with minimal intervention on the full pose (:class:`~compliant.gains.PoseMinimalIntervention`,
decoupled translation/rotation) in the task-space world of :mod:`compliant.sim.tray_world`,
where a partner holding the other side applies the demonstrated wrench plus its own: a yaw
plan of its own and an uneven lift.

The claims, stated so that they can fail
----------------------------------------
(a) *Placement.* The tray's orientation at the end is within the demonstrations' own worst
    final orientation error (each demonstration's last orientation against its goal frame's
    level tray; the recorded orientation noise is 0.5° per axis) in every reproduction,
    extrapolation included.
(b) *Level.* The tray's peak tilt during the carry stays within the median over the
    demonstrations of their own peak carry tilt (as level as a typical demonstration) in
    every reproduction.
(c) *The trade-off.* On the plane (carry peak tilt, carry peak torque the partner feels), means
    over the reproductions, no constant rotational impedance of a sweep over the range of
    rotational stiffness MI used (K_R = k I, critically damped, the reference's angular
    acceleration and expected torque fed forward, MI's translational law unchanged) is better
    than MI on both axes, and MI is nearer the utopia point than every sweep point
    (:func:`compliant.experiments.transport.tradeoff`, the translational claim's test). MI is
    stiff about the tray's roll and pitch axes, where the demonstrations agree, and compliant
    about yaw mid-carry, where they differ; a constant impedance is one or the other.
(d) *The schedule.* The same test against MI's own law with K^P_R = k I over the same
    stiffnesses (its damping, torque gains K^F_R and feed-forward kept): MI's advantage in (c)
    is not its torque gains alone (:func:`anisotropy_claim` says what it does not isolate).

The claims' failing controls (``tests/test_experiment_tray.py``): a TP-GMM of the start frame
alone fails (a); MI's translational law with no rotational feedback fails (b); a constant
impedance between two sweep points fails (c); MI's K^P_R permuted in time fails (c) and (d).
The level claim (b) is weak: every constant impedance of the sweep passes it too (their worst
peak tilt at quick scale, seed 0, 0.76° against the 1.35° bound: the sweep spans the
stiffnesses MI uses); (c) is what separates MI from them.

At seeds 0–5 every claim holds at ``--quick``; at full scale every claim but seed 4's (c)
(README: MI lies on the sweep's front but at its stiff end). With the product of the joint
components then GMR (the report's order) seed 1 failed (b) on the extrapolation at
``--quick``; with the frames' position–orientation cross-covariances kept in the product,
seed 2 failed (b) and (c) and seed 4 (c) at full scale (:func:`reference` says why).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from compliant.data.frame import Frame
from compliant.data.synthetic import TRAY_GOAL, TRAY_START, level_tray_transport
from compliant.experiments.transport import tradeoff
from compliant.gains.pose_intervention import (
    ROTATION,
    TRANSLATION,
    PoseMinimalIntervention,
    PoseMIPlan,
    pose_floors,
    pose_input_weights,
)
from compliant.gains.pose_online import POSE_FIELDS
from compliant.manifolds import (
    Euclidean,
    Product,
    UnitQuaternion,
    quat_conjugate,
    quat_log,
    quat_multiply,
    quat_to_matrix,
)
from compliant.models import TPGMM
from compliant.policies.transport import MI_FLOORS
from compliant.results import Claim, ExperimentResult
from compliant.sim.tray_world import (
    TrayPose,
    TrayScene,
    hand_target,
    random_partner,
    rot_z,
    score_tray,
    simulate,
    step_pose_error,
    tilt,
    tray_quaternion,
)

#: The manifold of [t, x, q, ẋ, ω, f, τ].
MANIFOLD = Product(Euclidean(4), UnitQuaternion(), Euclidean(12))
#: The demonstrated yaws [rad]: start uniform in ±START_YAW, goal in GOAL_YAWS.
START_YAW = 0.4
GOAL_YAWS = (-0.3, 0.5)
#: The extrapolation's goal yaw [rad]: 0.35 rad (20°) beyond the demonstrated range.
EXTRAPOLATION_YAW = GOAL_YAWS[1] + 0.35
#: The axes of the trade-off claim.
AXES = ("carry_peak_tilt_rad", "partner_carry_peak_torque_Nm")


@dataclass(frozen=True)
class TraySettings:
    """Sizes of one run."""

    n_demos: int = 8
    n_steps: int = 80  # samples per demonstration
    n_components: int = 6
    n_reproductions: int = 5  # the last is the extrapolation
    gmm_reg: float = 1e-5  # in the tangent units of [t, x, q, ẋ, ω, f, τ]
    r: float = 0.01  # Rᵘ of the linear and the angular acceleration
    n_sweep: int = 8

    @classmethod
    def quick(cls) -> TraySettings:
        return cls(n_reproductions=3, n_sweep=6)


def demonstrations(cfg: TraySettings, scene: TrayScene, rng):
    """The run's demonstrations (:func:`level_tray_transport`, yaws drawn from ``rng`` first)
    and their start and goal yaws [rad], (n_demos,) each."""
    start_yaws = rng.uniform(-START_YAW, START_YAW, cfg.n_demos)
    goal_yaws = rng.uniform(*GOAL_YAWS, cfg.n_demos)
    demos = level_tray_transport(
        start_yaws, goal_yaws, cfg.n_steps, random_state=rng, duration=scene.duration
    )
    return demos, start_yaws, goal_yaws


def fit_model(demos, n_components: int, reg: float, random_state=0, frames=(0, 1)) -> TPGMM:
    """TP-GMM on [t, x, q, ẋ, ω, f, τ] in the demonstrations' ``frames`` (indices)."""
    X, lengths = demos.stack(POSE_FIELDS)
    A, b = demos.stack_frames(POSE_FIELDS)
    idx = list(frames)
    model = TPGMM(n_components, reg=reg, manifold=MANIFOLD, random_state=random_state)
    return model.fit(X, A[:, idx], b[:, idx], lengths)


def reference(model: TPGMM, scene: TrayScene, start: TrayPose, goal: TrayPose, frames=(0, 1)):
    """ζ̄ (T, 19) and Σ̂ (T, 18, 18) on the scene's time grid for these poses: GMR on t in each
    frame, then the product of the frames' predictions (:meth:`TPGMM.regress_in_frames`).

    Why not :meth:`TPGMM.product` then GMR (the report's order, which the translational
    transport keeps): beyond the demonstrated yaws the frames disagree, and the product of the
    joint components moves and narrows their time marginals (seed 1, quick: the extrapolated
    pose's time standard deviations 0.047–0.097 s, the means pulled apart around t = 2 s), so
    their GMR hands over within ~50 ms — q̄ turned 16° in yaw and x̄ 7.5 cm, dq̄/dt
    reached 10–23 rad/s at seeds 0–5 against the demonstrations' peak of 1.0–1.4 rad/s, while
    GMR's ω̄ stayed near 0.6 rad/s — and MI, pulled by q̄ and held back by ω̄, tilted the tray
    there (seed 1: 1.81° against the level claim's 1.55°).
    In each frame the time partition is the demonstrations': dq̄/dt peaks at 1.9–2.3 rad/s
    on the same poses (the extrapolation turns 1.35 rad, the demonstrations at most 0.9).

    Why the translation and the rotation are independent in the product (``independent``): where
    the frames disagree by several standard deviations, the product resolves the disagreement
    through each frame's cross-covariances, and eight demonstrations give position–orientation
    couplings of order 1/√8 the task does not have — the couplings MI's gains drop for that
    reason (``couple_rotation=False``). Kept, they moved q̄ with the frames' positions (seed 2,
    full, its fourth pose: 0.94° for the goal 10 cm off) and off level (0.88° where each frame's
    prediction tilts at most 0.29°), ω̄'s roll and pitch off q̄'s by 0.10 rad/s, and MI tilted
    the tray 1.50° against the level claim's 1.41°. Dropped, that reference tilts 0.46° (ω̄ 0.05
    rad/s off) and MI 0.77°; at the 30 poses of seeds 0–5 (full) the references' carry peak
    tilts are 0.11–0.70° against 0.12–0.88°, lower at 25, higher at 2 (seed 4's third and its
    extrapolation). What it costs: the product hands over in yaw from the start frame's
    orientation to the goal frame's faster at the extrapolation (dq̄/dt 1.9–2.3 rad/s against
    1.5–2.1; GMR's ω̄ off it by 1.4–1.7 rad/s against 0.9–1.5, in yaw).

    Both velocity references stay GMR's outputs, x̄̇ and ω̄, as in the translational transport
    (:meth:`~compliant.gains.PoseMinimalIntervention.reference_derivative`). Deriving them from
    the product's mean instead (the exact derivative, the frames' changing precisions included,
    by central differences of this retrieval along t) makes the hand follow that hand-over: at
    full scale seeds 2 and 4 then hold (b) (peak tilts ≤ 0.88°) but fail (c), the partner's mean
    peak torque rising from 8.8 to 10.3 N·m (seed 2) and from 8.1 to 8.8 (seed 4); with the
    independence above from 8.1 to 10.3–10.4 and from 8.6 to 9.0. With the product of the joint
    components (seed 1, quick) it had risen from 9.4 to 32 N·m.
    """
    poses = [start, goal]
    fr = [
        Frame.from_pose(poses[j].position, rot_z(poses[j].yaw)).expand(POSE_FIELDS) for j in frames
    ]
    A, b = np.stack([f.A for f in fr]), np.stack([f.b for f in fr])
    return model.regress_in_frames(
        A, b, [0], list(range(1, 20)), scene.times[:, None], independent=(TRANSLATION, ROTATION)
    )


def plan_controller(plan: PoseMIPlan):
    """Eq. 7 of a plan as the world's controller ``u(step, zeta)``."""
    K, zeta_bar, u_ff = plan.K, plan.zeta_bar, plan.u_ff

    def control(i, zeta):
        return -(K[i] @ step_pose_error(zeta, zeta_bar[i])) + u_ff[i]

    return control


def constant_rotation_plan(plan: PoseMIPlan, stiffness: float, dt: float) -> PoseMIPlan:
    """A sweep point: MI's translational law, and on rotation a constant impedance K_R = k I
    [1/s²], D_R = 2√k I, no torque gain, the reference's angular acceleration and expected
    torque fed forward (u_R = ω̄̇ − τ̄ on the reference: with ω̇ = u_R + τ it then moves
    with it)."""
    k = _check_stiffness(stiffness)
    KP, KV, KF, u_ff = (a.copy() for a in (plan.KP, plan.KV, plan.KF, plan.u_ff))
    KP[:, 3:, 3:] = k * np.eye(3)
    KV[:, 3:, 3:] = 2.0 * np.sqrt(k) * np.eye(3)
    KF[:, 3:, 3:] = 0.0
    zb = plan.zeta_bar
    u_ff[:, 3:] = np.gradient(zb[:, 10:13], dt, axis=0) - zb[:, 16:19]
    return replace(plan, KP=KP, KV=KV, KF=KF, u_ff=u_ff)


def constant_rotational_stiffness_plan(plan: PoseMIPlan, stiffness: float) -> PoseMIPlan:
    """A control that must fail the trade-off claim: ``plan`` with K^P_R = k I at every step
    and MI's own K^V, K^F, feed-forward and translational law (it isolates K^P_R following
    the orientation's variability, axis by axis)."""
    k = _check_stiffness(stiffness)
    KP = plan.KP.copy()
    KP[:, 3:, 3:] = k * np.eye(3)
    return replace(plan, KP=KP)


def isotropic_rotation_plan(plan: PoseMIPlan) -> PoseMIPlan:
    """MI's rotational stiffness made isotropic at its smallest eigenvalue at each step
    (compliant about every axis where the demonstrations varied about one: yaw), MI's other
    gains unchanged: what the anisotropy buys (``metrics["isotropic"]``). It passes the level
    claim (quick, seed 0: peak tilts 0.43°, 0.42°, 0.30° within 1.35°) and the anisotropy
    claim (:func:`anisotropy_claim`); it is not one of the claims' failing controls."""
    KP = plan.KP.copy()
    sym = 0.5 * (KP[:, 3:, 3:] + np.swapaxes(KP[:, 3:, 3:], 1, 2))
    KP[:, 3:, 3:] = np.linalg.eigvalsh(sym)[:, :1, None] * np.eye(3)
    return replace(plan, KP=KP)


def _check_stiffness(stiffness) -> float:
    k = float(stiffness)
    if not (np.isfinite(k) and k > 0.0):
        raise ValueError(f"stiffness: expected a finite value > 0 [1/s²], got {stiffness!r}")
    return k


def rotational_sweep(plans, n: int) -> np.ndarray:
    """``n`` stiffnesses [1/s²] log-spaced over the eigenvalues of MI's K^P_R (symmetric
    part) at every step of every plan."""
    eig = np.concatenate(
        [
            np.linalg.eigvalsh(0.5 * (p.KP[:, 3:, 3:] + np.swapaxes(p.KP[:, 3:, 3:], 1, 2)))
            for p in plans
        ]
    )
    return np.geomspace(max(float(eig.min()), 1e-3), float(eig.max()), n)


def demonstration_bounds(demos, scene: TrayScene) -> dict:
    """The bounds of claims (a) and (b) from the demonstrations themselves [rad].

    ``placement``: the largest angle between a demonstration's last hand orientation and the
    level tray at its goal frame's yaw (held as the hand holds it); ``tilt``: the median over
    the demonstrations of their peak tray tilt during the carry (progress within
    ``scene.carry``, on each demonstration's own time grid).
    """
    place, peaks = [], []
    for d in demos:
        goal = d.frames[1]
        R = goal.A
        target = TrayPose(goal.b, float(np.arctan2(R[1, 0], R[0, 0])))
        _, q_goal = hand_target(scene, target)
        place.append(
            float(np.linalg.norm(quat_log(quat_multiply(d.quat[-1], quat_conjugate(q_goal)))))
        )
        s = np.clip(d.t / (scene.motion_fraction * d.t[-1]), 0.0, 1.0)
        s = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
        carry = (s >= scene.carry[0]) & (s <= scene.carry[1])
        peaks.append(float(tilt(tray_quaternion(scene, d.quat[carry])).max()))
    return {
        "placement_rad": max(place),
        "tilt_rad": float(np.median(peaks)),
        "demo_placement_errors_rad": place,
        "demo_peak_tilts_rad": peaks,
    }


def mean_scores(scores: list[dict]) -> dict:
    """Means over reproductions, the worst of each, and whether any failed."""
    keys = [k for k, v in scores[0].items() if isinstance(v, float)]
    failed = [f for s in scores for f in s["failure"]]
    return {
        **{k: float(np.mean([s[k] for s in scores])) for k in keys},
        "worst": {k: float(np.max([s[k] for s in scores])) for k in keys},
        "diverged": bool(failed),
        "failure": failed,
    }


def placement_claim(scores: list[dict], bound: float, who: str = "MI") -> Claim:
    """(a): every reproduction's placement orientation error ≤ ``bound`` [rad]."""
    worst = max(s["placement_orientation_error_rad"] for s in scores)
    failed = any(s["diverged"] for s in scores)
    return Claim(
        f"{who} places the tray within {np.rad2deg(bound):.2f}° of the level tray at the goal's "
        "yaw (the demonstrations' own worst final orientation error) in every reproduction, "
        "the one with a goal yaw beyond the demonstrated range included",
        ", ".join(f"{np.rad2deg(s['placement_orientation_error_rad']):.2f}°" for s in scores)
        + ("; a run failed" if failed else ""),
        not failed and worst <= bound,
    )


def level_claim(scores: list[dict], bound: float, who: str = "MI") -> Claim:
    """(b): every reproduction's carry peak tilt ≤ ``bound`` [rad]."""
    worst = max(s["carry_peak_tilt_rad"] for s in scores)
    failed = any(s["diverged"] for s in scores)
    return Claim(
        f"{who} carries the tray level: its peak tilt during the carry is within "
        f"{np.rad2deg(bound):.2f}° (the median of the demonstrations' own peak tilts) in every "
        "reproduction",
        ", ".join(f"{np.rad2deg(s['carry_peak_tilt_rad']):.2f}°" for s in scores)
        + ("; a run failed" if failed else ""),
        not failed and worst <= bound,
    )


def rotation_tradeoff_claim(mi: dict, sweep: list[dict], who: str = "MI") -> Claim:
    """(c): ``mi`` (means over the reproductions) against the sweep's, on :data:`AXES`."""
    failed = mi["diverged"] or any(p["diverged"] for p in sweep)
    at = tradeoff([mi[a] for a in AXES], [[p[a] for a in AXES] for p in sweep])
    i = int(np.argmin(at["sweep_distances"]))
    near = sweep[i]
    measured = (
        f"{who}: {np.rad2deg(mi[AXES[0]]):.2f}°, {mi[AXES[1]]:.2f} N·m, distance "
        f"{at['distance']:.2f}; nearest sweep point k = {near['stiffness']:.0f} 1/s²: "
        f"{np.rad2deg(near[AXES[0]]):.2f}°, {near[AXES[1]]:.2f} N·m, distance "
        f"{at['sweep_distances'][i]:.2f}"
    )
    if at["dominated_by"]:
        measured += "; dominated by k = " + ", ".join(
            f"{sweep[j]['stiffness']:.0f}" for j in at["dominated_by"]
        )
    if failed:
        measured += "; a run failed"
    return Claim(
        f"{who}'s rotational gains beat constant rotational impedances: no constant K_R = k I "
        f"of the sweep ({len(sweep)} stiffnesses over the range {who} used, critically damped) "
        "has both a smaller carry peak tilt and a smaller carry peak torque felt by the "
        f"partner (means over the reproductions), and {who} is nearer the utopia point than "
        "every sweep point",
        measured,
        at["holds"] and not failed,
    )


def anisotropy_claim(mi: dict, own_sweep: list[dict], who: str = "MI") -> Claim:
    """(d): ``mi`` against MI's own law with K^P_R = k I over the sweep's stiffnesses (its
    K^V, K^F and feed-forward kept), on :data:`AXES`: that MI's stiffness schedule wins, not
    its damping or torque gains alone.

    What it does not isolate: the anisotropy. MI's stiffness made isotropic at its smallest
    eigenvalue at each step (:func:`isotropic_rotation_plan`: its schedule in time kept, its
    axes lost) passes it too (quick, seed 0: distance 0.55 against MI's 0.19 and the nearest
    k's 0.56); the anisotropy is what lowers the tilt from that control's at the same
    partner torque (``metrics["isotropic"]``)."""
    failed = mi["diverged"] or any(p["diverged"] for p in own_sweep)
    at = tradeoff([mi[a] for a in AXES], [[p[a] for a in AXES] for p in own_sweep])
    i = int(np.argmin(at["sweep_distances"]))
    near = own_sweep[i]
    measured = (
        f"{who}: {np.rad2deg(mi[AXES[0]]):.2f}°, {mi[AXES[1]]:.2f} N·m, distance "
        f"{at['distance']:.2f}; nearest: K^P_R = {near['stiffness']:.0f} I: "
        f"{np.rad2deg(near[AXES[0]]):.2f}°, {near[AXES[1]]:.2f} N·m, distance "
        f"{at['sweep_distances'][i]:.2f}"
    )
    if at["dominated_by"]:
        measured += "; dominated by K^P_R = " + ", ".join(
            f"{own_sweep[j]['stiffness']:.0f} I" for j in at["dominated_by"]
        )
    if failed:
        measured += "; a run failed"
    return Claim(
        f"{who}'s rotational stiffness schedule beats a constant one: "
        f"against {who}'s own law with a constant K^P_R = k I over the same stiffnesses (its "
        "damping, torque gains and feed-forward kept), no k has both a smaller carry peak "
        f"tilt and a smaller carry peak torque felt by the partner, and {who} is nearer the "
        "utopia point than every k",
        measured,
        at["holds"] and not failed,
    )


def shuffled_rotational_stiffness_plan(plan: PoseMIPlan, random_state=None) -> PoseMIPlan:
    """A control that must fail the anisotropy claim: MI's K^P_R permuted in time (the same
    stiffnesses at the wrong moments), its other gains unchanged."""
    order = np.random.default_rng(random_state).permutation(len(plan.KP))
    KP = plan.KP.copy()
    KP[:, 3:, 3:] = plan.KP[order, 3:, 3:]
    return replace(plan, KP=KP)


def extrapolation_poses() -> tuple[TrayPose, TrayPose]:
    """A start and a goal beyond the demonstrated yaws (the goal by 20°), positions 8 cm off."""
    return (
        TrayPose(TRAY_START + np.array([0.08, -0.08, 0.0]), -START_YAW - 0.1),
        TrayPose(TRAY_GOAL + np.array([-0.08, 0.08, 0.0]), EXTRAPOLATION_YAW),
    )


def mi_law(cfg: TraySettings, demos) -> PoseMinimalIntervention:
    """Full-pose MI of the run: decoupled, Rᵘ = r I, Rᵛ by Bryson's rule."""
    _, r_v, _ = pose_input_weights(
        cfg.r,
        [d.t for d in demos],
        [d.dx for d in demos],
        [d.omega for d in demos],
        [d.f for d in demos],
        [d.torque for d in demos],
    )
    # Rᵘ = r on the angular acceleration too: Bryson's rule prices it by the demonstrations'
    # peak (6.7 rad/s² against 1.06 m/s²), r (a/α)² = r/40, which makes every rotational
    # stiffness √40 ≈ 6× stiffer (measured: 1.3–3.4e3 1/s², beyond an arm's wrist). Rᵛ, the
    # force and torque rates' prices, stays Bryson's (K^F_R ≈ 0.3–0.45).
    return PoseMinimalIntervention(
        r=cfg.r, r_u=np.full(6, cfg.r), r_v=r_v, reg=pose_floors(MI_FLOORS), couple_force=False
    )


def reproductions(cfg: TraySettings, rng) -> tuple[list, list]:
    """The run's new (start, goal) poses — ``n_reproductions − 1`` drawn from ``rng`` (positions
    5 cm about the nominal ones, yaws in the demonstrated ranges), then
    :func:`extrapolation_poses` — and one :func:`random_partner` for each."""
    poses = [
        (
            TrayPose(
                TRAY_START + 0.05 * rng.standard_normal(3), rng.uniform(-START_YAW, START_YAW)
            ),
            TrayPose(TRAY_GOAL + 0.05 * rng.standard_normal(3), rng.uniform(*GOAL_YAWS)),
        )
        for _ in range(cfg.n_reproductions - 1)
    ]
    poses.append(extrapolation_poses())
    return poses, [random_partner(rng) for _ in poses]


def _simulate_task(task):
    """(scene, start, goal, plan, partner) → score (module level, for a process pool)."""
    return _simulate_logged(task)[0]


def _simulate_logged(task):
    """(scene, start, goal, plan, partner) → (score, log)."""
    scene, start, goal, plan, partner = task
    log = simulate(scene, start, goal, plan_controller(plan), partner)
    return score_tray(log, scene, goal), log


def run_tray(quick: bool = False, random_state: int = 0, map_fn=map) -> ExperimentResult:
    """Run the level-tray experiment.

    Parameters
    ----------
    quick : bool
        Fewer reproductions and sweep points.
    random_state : int
        Seed of the demonstrations, the new poses and the partner's variation.
    map_fn : callable
        ``map``-like, runs the simulations (e.g. :func:`compliant.parallel.parallel_map`).

    Returns
    -------
    ExperimentResult
        ``name="tray"``; metrics ``mi`` (:func:`mean_scores` of :func:`score_tray` over the
        reproductions, ``per_reproduction``), ``sweep`` (one entry per constant K_R:
        ``stiffness`` [1/s²], ``damping`` [1/s] and the same means), ``tradeoff``, ``bounds``
        (:func:`demonstration_bounds`), ``start_frame_only`` (a model of the start frame
        alone, the placement claim's control), ``care_residual_max``, ``gains`` (MI's
        rotational stiffness about the tray's axes mid-carry).
    """
    cfg = TraySettings.quick() if quick else TraySettings()
    rng = np.random.default_rng(random_state)
    scene = TrayScene()
    demos, start_yaws, goal_yaws = demonstrations(cfg, scene, rng)
    tic = time.perf_counter()
    model = fit_model(demos, cfg.n_components, cfg.gmm_reg, random_state)
    fit_s = time.perf_counter() - tic
    start_only = fit_model(demos, cfg.n_components, cfg.gmm_reg, random_state, frames=(0,))
    mi = mi_law(cfg, demos)
    poses, partners = reproductions(cfg, rng)
    runs = []
    for (start, goal), partner in zip(poses, partners, strict=True):
        zeta_bar, cov = reference(model, scene, start, goal)
        plan = mi.plan(zeta_bar, cov, scene.dt)
        zb0, cov0 = reference(start_only, scene, start, goal, frames=(0,))
        runs.append(
            {
                "start": start,
                "goal": goal,
                "partner": partner,
                "plan": plan,
                "start_only_plan": mi.plan(zb0, cov0, scene.dt),
            }
        )
    stiffnesses = rotational_sweep([r["plan"] for r in runs], cfg.n_sweep)
    tasks, keys = [], []
    for n, run in enumerate(runs):
        specs = {"mi": run["plan"], "start_only": run["start_only_plan"]}
        for j, k in enumerate(stiffnesses):
            specs[f"k{j}"] = constant_rotation_plan(run["plan"], k, scene.dt)
            specs[f"own{j}"] = constant_rotational_stiffness_plan(run["plan"], k)
        specs["isotropic"] = isotropic_rotation_plan(run["plan"])
        for name, plan in specs.items():
            tasks.append((scene, run["start"], run["goal"], plan, run["partner"]))
            keys.append((n, name))
    for (n, name), (score, log) in zip(keys, map_fn(_simulate_logged, tasks), strict=True):
        runs[n].setdefault("scores", {})[name] = score
        if name in ("mi", "k0"):  # MI's runs and the softest sweep point's, for the figures
            runs[n].setdefault("logs", {})[name] = log

    bounds = demonstration_bounds(demos, scene)
    mi_scores = [r["scores"]["mi"] for r in runs]
    metrics = {"mi": {**mean_scores(mi_scores), "per_reproduction": mi_scores}}
    metrics["sweep"] = [
        {
            "stiffness": float(k),
            "damping": float(2.0 * np.sqrt(k)),
            **mean_scores([r["scores"][f"k{j}"] for r in runs]),
        }
        for j, k in enumerate(stiffnesses)
    ]
    metrics["own_law_sweep"] = [
        {"stiffness": float(k), **mean_scores([r["scores"][f"own{j}"] for r in runs])}
        for j, k in enumerate(stiffnesses)
    ]
    metrics["tradeoff"] = tradeoff(
        [metrics["mi"][a] for a in AXES], [[p[a] for a in AXES] for p in metrics["sweep"]]
    )
    metrics["own_law_tradeoff"] = tradeoff(
        [metrics["mi"][a] for a in AXES],
        [[p[a] for a in AXES] for p in metrics["own_law_sweep"]],
    )
    metrics["isotropic"] = mean_scores([r["scores"]["isotropic"] for r in runs])
    metrics["start_frame_only"] = mean_scores([r["scores"]["start_only"] for r in runs])
    metrics["bounds"] = bounds
    residual = max(float(r["plan"].residual.max()) for r in runs)
    metrics.update(
        {
            "care_residual_max": residual,
            "gains": mid_carry_gains(runs, scene),
            "fit_time_s": fit_s,
            "n_demos": cfg.n_demos,
            "n_components": cfg.n_components,
            "n_reproductions": len(runs),
            "extrapolation_index": len(runs) - 1,
            "demo_yaws_rad": {"start": start_yaws.tolist(), "goal": goal_yaws.tolist()},
        }
    )
    claims = [
        placement_claim(mi_scores, bounds["placement_rad"]),
        level_claim(mi_scores, bounds["tilt_rad"]),
        rotation_tradeoff_claim(metrics["mi"], metrics["sweep"]),
        anisotropy_claim(metrics["mi"], metrics["own_law_sweep"]),
    ]
    checks = [
        Claim(
            "The Riccati equation is solved to a relative residual ≤ 1e-9",
            f"{residual:.1e}",
            residual <= 1e-9,
        )
    ]
    g = metrics["gains"]
    sweep = metrics["sweep"]
    summary = (
        f"{cfg.n_demos} demonstrations of a tray carried level (level_tray_transport: start "
        f"yaw in ±{START_YAW:g} rad, goal yaw in [{GOAL_YAWS[0]:g}, {GOAL_YAWS[1]:g}] rad, roll "
        "and pitch agreed to 0.5°, quaternion signs flipped at random in the recording), "
        f"TP-GMM with K = {cfg.n_components} on R⁴×S³×R¹² in the initial and target frames, "
        f"{len(runs)} reproductions for new poses (the last with a goal yaw of "
        f"{EXTRAPOLATION_YAW:.2f} rad, {np.rad2deg(EXTRAPOLATION_YAW - GOAL_YAWS[1]):.0f}° "
        "beyond the demonstrated range) in a task-space world (unit apparent mass and "
        "inertia plus the tray's own, J = 1 kg·m² I + J_tray) with a partner who applies the "
        "demonstrated wrench plus a yaw plan of its own (a bump of 0.1–0.2 rad, a placement "
        "error σ = 2°) and an uneven lift (6–12 N at its grip, 0.4 m from the hand), gripping "
        f"with {scene.partner_stiffness:g} N/m and {scene.partner_rot_stiffness:g} N·m/rad. "
        f"Full-pose MI (Eq. 2–9 on ζ = [x, e_R, ẋ, ω, f, τ], decoupled, Rᵘ = {cfg.r:g} I) is "
        "stiff about the tray's roll and pitch "
        f"({g['roll_stiffness_per_s2']:.0f}, {g['pitch_stiffness_per_s2']:.0f} 1/s² mid-carry) "
        f"and compliant about its yaw ({g['yaw_stiffness_per_s2']:.0f} 1/s²). Baselines: "
        f"{len(sweep)} constant rotational impedances k = {sweep[0]['stiffness']:.0f} … "
        f"{sweep[-1]['stiffness']:.0f} 1/s², damping 2√k, MI's translational law. A TP-GMM of "
        "the start frame alone places the tray "
        f"{np.rad2deg(metrics['start_frame_only']['placement_orientation_error_rad']):.1f}° off "
        "on average (it cannot know the goal's yaw). MI's stiffness made isotropic at its "
        "softest axis (its schedule in time kept) tilts the tray "
        f"{np.rad2deg(metrics['isotropic']['carry_peak_tilt_rad']):.2f}° against MI's "
        f"{np.rad2deg(metrics['mi']['carry_peak_tilt_rad']):.2f}° at a partner torque of "
        f"{metrics['isotropic']['partner_carry_peak_torque_Nm']:.2f} against "
        f"{metrics['mi']['partner_carry_peak_torque_Nm']:.2f} N·m (means)."
    )
    return ExperimentResult(
        "tray",
        metrics,
        claims,
        checks=checks,
        data={"demos": demos, "runs": runs, "scene": scene, "model": model},
        summary=summary,
    )


def mid_carry_gains(runs, scene: TrayScene) -> dict:
    """MI's rotational stiffness about the tray's own axes at mid-carry [1/s²], averaged over
    the reproductions (the diagonal of R_trayᵀ K^P_R R_tray)."""
    i = int(np.argmin(np.abs(scene.progress - 0.5)))
    diag = []
    for r in runs:
        plan = r["plan"]
        q = tray_quaternion(scene, plan.zeta_bar[i, 3:7])
        R = quat_to_matrix(q)
        diag.append(np.diag(R.T @ plan.KP[i, 3:, 3:] @ R))
    roll, pitch, yaw = np.mean(diag, axis=0)
    return {
        "roll_stiffness_per_s2": float(roll),
        "pitch_stiffness_per_s2": float(pitch),
        "yaw_stiffness_per_s2": float(yaw),
    }


def no_rotation_plan(plan: PoseMIPlan) -> PoseMIPlan:
    """A control that must fail the level claim: MI's translational law and feed-forward with
    no rotational feedback (K^P_R = K^V_R = K^F_R = 0): a skill that learned where to carry
    the tray but not how to hold it, the partner's grip alone keeping it up."""
    KP, KV, KF = (a.copy() for a in (plan.KP, plan.KV, plan.KF))
    for gain in (KP, KV, KF):
        gain[:, 3:, :] = 0.0
        gain[:, :, 3:] = 0.0
    return replace(plan, KP=KP, KV=KV, KF=KF)
