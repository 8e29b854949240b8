"""Collaborative transport (report §1.3, Fig. 1–2): TP-GMM + minimal-intervention control.

A teacher guides the robot's hand while a simulated partner carries an object with it; the
robot learns [t, x, ẋ, f] in the frames of the object's initial and target poses, and
reproduces the cooperation for new poses, one of them outside the demonstrated range, with the
partner following its own plan. The minimal-intervention (MI) controller is compared with a
sweep of constant, critically damped impedances over the range of stiffness MI used, on the
same reproductions.

The report's claim, stated so that it can fail: MI combines the accuracy of a stiff robot where
the demonstrations agree (the placement) with the compliance of a soft one where they vary (the
carry). On the plane (robot handle's placement error, peak grasp force during the carry) no
constant impedance of the sweep is better than MI on both axes, and MI lies nearer the utopia
point (the sweep's best value on each axis) than every sweep point does, distances normalised
by the sweep's range on each axis (:func:`tradeoff`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import spearmanr

from compliant.experiments.transport_arm import ArmJob, arm_jobs, arm_metrics, run_arm_job
from compliant.gains.minimal_intervention import (
    REPORT_R,
    MinimalIntervention,
    MIPlan,
    force_input_weight,
)
from compliant.models import TPGMM
from compliant.policies.transport import (
    FIELDS,
    MI_FLOORS,
    PartnerPhase,
    impedance_controller,
    mi_controller,
    partner_controller,
    reference,
)
from compliant.progress import progress
from compliant.results import Claim, ExperimentResult
from compliant.sim.failure import DEFAULT_LIMITS
from compliant.sim.transport import (
    GOAL_BOX,
    MAX_YAW,
    PARTNER_HAND_REGION,
    START_BOX,
    Pose,
    TransportLog,
    TransportScene,
    random_pose,
    random_variation,
    record_demonstrations,
    simulate,
)
from compliant.sim.transport_scores import aggregate, score_transport

#: Partners who do not follow the script (issue 12): carry pace relative to the demonstrated
#: one, a 2 s pause at mid-carry, a 5 cm back-off along the path; on top of each
#: reproduction's own bump and placement error.
PARTNER_VARIATIONS = {
    "pace_0.7": {"time_scale": 0.7},
    "pace_1.0": {},
    "pace_1.4": {"time_scale": 1.4},
    "pause_2": {"pause": 2.0},
    "back_0.05": {"back": 0.05},
}

#: The controllers run with every partner: the report's time-driven MI, and the same plan
#: indexed by the partner's phase (:class:`~compliant.policies.transport.PartnerPhase`).
PARTNER_CONTROLLERS = ("mi", "timefree")
#: Partner variations where the time-free skill must at least halve the time-driven MI's carry
#: peak force (the partners the clock cannot wait for), and the bound on its own carry peak
#: force at every variation relative to its own at the demonstrated pace.
OUTPACED = ("pace_1.4", "pause_2")
OWN_PACE_RATIO = 1.5
#: Reproductions of each partner variation on the arm (the first ones; the arm runs cost
#: ~2 s each).
ARM_PARTNER_REPRODUCTIONS = {True: 1, False: 3}

#: The arm claim's bound on the robot handle's placement error [m]: the spread of the grip
#: offsets with which the teacher's hand closed on the handle in the demonstrations is ~1 cm.
ARM_PLACEMENT_TOLERANCE = 0.01


@dataclass(frozen=True)
class TransportSettings:
    """Sizes of one run of the experiment."""

    n_demos: int = 8
    n_components: int = 12
    n_reproductions: int = 5  # the last one is the extrapolation
    gmm_reg: float = 1e-5  # variance units of [t, x, ẋ, f]: s², m², m²/s², N²
    r: float = REPORT_R  # Rᵘ = r I, as in the report
    partner_end_error: float = 0.015  # m, std of the partner's placement error
    n_sweep: int = 8  # constant impedances, log-spaced over the K^P range MI used

    @classmethod
    def quick(cls) -> TransportSettings:
        return cls(n_demos=6, n_reproductions=3)


def extrapolation_poses() -> tuple[Pose, Pose]:
    """A start and a goal outside the demonstrated boxes and yaw range."""
    start = Pose(np.array([START_BOX[0, 1] + 0.05, START_BOX[1, 0] - 0.05, 0.0]), -MAX_YAW - 0.15)
    goal = Pose(np.array([GOAL_BOX[0, 0] - 0.05, GOAL_BOX[1, 1] + 0.08, 0.0]), MAX_YAW + 0.15)
    return start, goal


def tradeoff(point, sweep) -> dict:
    """Where a controller stands against a sweep on the plane (placement error, carry force).

    Parameters
    ----------
    point : array_like, shape (2,)
        The controller's (placement error [m], carry peak force [N]).
    sweep : array_like, shape (n, 2)
        The same for each constant impedance of the sweep.

    Returns
    -------
    dict
        ``dominated_by`` (indices of sweep points at least as good on both axes and better on
        one), ``distance`` (the point's normalised distance to the utopia point),
        ``sweep_distances`` (n,), ``holds`` (not dominated and strictly nearer the utopia point
        than every sweep point). The utopia point is the sweep's best value on each axis; each
        axis is divided by the sweep's range on it, and a coordinate better than the utopia
        point counts as zero.
    """
    point = np.asarray(point, dtype=float)
    sweep = np.asarray(sweep, dtype=float)
    best, worst = sweep.min(axis=0), sweep.max(axis=0)
    span = np.where(worst > best, worst - best, 1.0)

    def distance(q):
        return float(np.linalg.norm(np.maximum(q - best, 0.0) / span))

    dominated = [int(i) for i, q in enumerate(sweep) if np.all(q <= point) and np.any(q < point)]
    d_sweep = [distance(q) for q in sweep]
    d = distance(point)
    holds = bool(np.isfinite(point).all() and not dominated and d < min(d_sweep))
    return {"dominated_by": dominated, "distance": d, "sweep_distances": d_sweep, "holds": holds}


def tradeoff_claim(mi: dict, sweep: list[dict], who: str = "MI") -> Claim:
    """The report's claim on MI against the sweep (see the module docstring)."""
    axes = ("placement_error_m", "carry_peak_force_N")
    failed = mi["diverged"] or any(p["diverged"] for p in sweep)
    at = tradeoff([mi[a] for a in axes], [[p[a] for a in axes] for p in sweep])
    i = int(np.argmin(at["sweep_distances"]))
    nearest = sweep[i]
    measured = (
        f"{who}: {mi['placement_error_m'] * 1e3:.1f} mm, {mi['carry_peak_force_N']:.1f} N, "
        f"distance {at['distance']:.2f}; nearest sweep point k = {nearest['stiffness']:.0f} "
        f"1/s²: {nearest['placement_error_m'] * 1e3:.1f} mm, "
        f"{nearest['carry_peak_force_N']:.1f} N, distance {at['sweep_distances'][i]:.2f}"
    )
    if at["dominated_by"]:
        ks = ", ".join(f"{sweep[j]['stiffness']:.0f}" for j in at["dominated_by"])
        measured += f"; dominated by k = {ks}"
    if failed:
        measured += "; a run failed"
    return Claim(
        f"{who} is stiff where the demonstrations agree and compliant where they vary: no "
        f"constant impedance of the sweep ({len(sweep)} stiffnesses over the range {who} used, "
        "critically damped) has both a smaller placement error of the robot's handle and a "
        f"smaller carry peak force (means over the reproductions), and {who} is nearer the "
        "utopia point than every sweep point",
        measured,
        at["holds"] and not failed,
    )


def constant_stiffness_plan(plan: MIPlan, stiffness: float) -> MIPlan:
    """A control that must fail :func:`tradeoff_claim`: ``plan`` with K^P = k I [1/s²] at
    every step and MI's own K^V, K^F, feed-forward and reference.

    What it isolates: the claim is about K^P following the demonstrations' variability, not
    about MI's damping, force gains or feed-forward, so MI's law with a constant stiffness
    must not pass it. Measured (quick, seed 0, k = 826 1/s², the log-midpoint of the sweep):
    distance 0.66 against the nearest sweep point's 0.33 (MI: 0.07); on the first
    reproduction alone 0.50 against 0.20 (MI: 0.00)."""
    stiffness = float(stiffness)
    if not (np.isfinite(stiffness) and stiffness > 0.0):
        raise ValueError(f"stiffness: expected a finite value > 0 [1/s²], got {stiffness!r}")
    d = plan.KP.shape[-1]
    return replace(plan, KP=np.broadcast_to(stiffness * np.eye(d), plan.KP.shape).copy())


def shuffled_stiffness_plan(plan: MIPlan, random_state=None) -> MIPlan:
    """A control that must fail :func:`tradeoff_claim`: ``plan`` with its steps' K^P
    permuted in time (the same stiffnesses, at the wrong moments) and MI's own K^V, K^F,
    feed-forward and reference; ``random_state`` seeds the permutation.

    What it isolates: that MI's stiffnesses help *when* they are applied, not by their
    distribution. Measured (quick, seed 0, permutation seed 0): distance 0.46 against the
    nearest sweep point's 0.33 (MI: 0.07); on the first reproduction alone 0.75, dominated by
    three sweep points."""
    order = np.random.default_rng(random_state).permutation(len(plan.KP))
    return replace(plan, KP=plan.KP[order])


def failure_claim(scores: dict, n_runs: int, who: str = "MI") -> Claim:
    """No run of ``who`` failed; ``scores`` as :func:`aggregate` gives them."""
    return Claim(
        f"{who}'s reproductions do not fail (the object stays within "
        f"{DEFAULT_LIMITS.max_deviation_m:g} m of its plan, grasp forces stay below "
        f"{DEFAULT_LIMITS.max_force_N:g} N)",
        "; ".join(scores["failure"]) if scores["diverged"] else f"{n_runs} of {n_runs} completed",
        not scores["diverged"],
    )


def arm_claim(arm: dict) -> Claim:
    """MI on the LWR4+: no run fails and the handle is placed within the tolerance."""
    worst = arm["worst"]["placement_error_m"]
    measured = f"worst {worst * 1e3:.1f} mm; carry peak force {arm['carry_peak_force_N']:.1f} N"
    if arm["diverged"]:
        measured += "; failed: " + "; ".join(arm["failure"])
    return Claim(
        "On the LWR4+ (MI acceleration through the operational-space law, f from the wrist "
        "sensor) no reproduction fails and the robot's handle is placed within "
        f"{ARM_PLACEMENT_TOLERANCE * 1e3:g} mm of its target in every one",
        measured,
        not arm["diverged"] and worst <= ARM_PLACEMENT_TOLERANCE,
    )


def partner_claims(partner: dict, where: str, placement: str = "worst") -> list[Claim]:
    """The claims on the partner who does not follow the script (issue 12).

    ``partner[variation][controller]`` as :func:`aggregate` gives them, for the variations of
    :data:`PARTNER_VARIATIONS` and the controllers of :data:`PARTNER_CONTROLLERS`; ``where``
    names the world ("task space", "LWR4+"). Three claims on the time-free skill: its carry
    peak force at every variation is at most :data:`OWN_PACE_RATIO` × its own at pace 1.0;
    at the variations of :data:`OUTPACED` at most half the time-driven MI's; it places the
    robot's handle within :data:`ARM_PLACEMENT_TOLERANCE` at every variation and no run fails.
    ``placement`` says which placement error: ``"worst"`` over the reproductions (the arm
    claim's) or their ``"mean"`` (the task-space claim's: there the partner's own placement
    error, σ = 1.5 cm, moves the object and with it the robot's handle; the time-driven MI's
    worst exceeds 10 mm in some seeds too). A failed run voids the claims (its numbers are
    not measurements).
    """
    free = {name: partner[name]["timefree"] for name in PARTNER_VARIATIONS}
    failed = [name for name, p in free.items() if p["diverged"]]
    own = free["pace_1.0"]["carry_peak_force_N"]
    ratios = {name: p["carry_peak_force_N"] / own for name, p in free.items()}
    halves = {
        name: free[name]["carry_peak_force_N"] / partner[name]["mi"]["carry_peak_force_N"]
        for name in OUTPACED
    }
    if placement not in ("worst", "mean"):
        raise ValueError(f"placement: expected 'worst' or 'mean', got {placement!r}")
    placed = {
        name: (p["worst"] if placement == "worst" else p)["placement_error_m"]
        for name, p in free.items()
    }
    note = f"; failed: {', '.join(failed)}" if failed else ""
    return [
        Claim(
            f"{where}: the time-free skill's carry peak force at every partner variation (pace "
            f"0.7, 1.0, 1.4; a 2 s pause; a 5 cm back-off) is at most {OWN_PACE_RATIO:g}× its "
            "own at the demonstrated pace",
            ", ".join(f"{n} {r:.2f}×" for n, r in ratios.items()) + note,
            not failed and max(ratios.values()) <= OWN_PACE_RATIO,
        ),
        Claim(
            f"{where}: with a partner the clock cannot wait for ({', '.join(OUTPACED)}) the "
            "time-free skill's carry peak force is at most half the time-driven MI's",
            ", ".join(
                f"{n} {free[n]['carry_peak_force_N']:.1f} N vs "
                f"{partner[n]['mi']['carry_peak_force_N']:.1f} N ({h:.2f})"
                for n, h in halves.items()
            )
            + note
            + "".join(
                f"; the time-driven MI failed at {n}"
                for n in OUTPACED
                if partner[n]["mi"]["diverged"]
            ),
            not failed
            and bool(np.all(np.isfinite(list(halves.values()))))
            and max(halves.values()) <= 0.5,
        ),
        Claim(
            f"{where}: with every partner variation the time-free skill places the robot's "
            f"handle within {ARM_PLACEMENT_TOLERANCE * 1e3:g} mm of its target ({placement} over "
            "the reproductions) and no run fails",
            f"{placement} " + ", ".join(f"{n} {w * 1e3:.1f} mm" for n, w in placed.items()) + note,
            not failed and max(placed.values()) <= ARM_PLACEMENT_TOLERANCE,
        ),
    ]


def sweep_stiffnesses(plans: list[MIPlan], n: int) -> np.ndarray:
    """``n`` stiffnesses [1/s²], log-spaced from the smallest to the largest eigenvalue of the
    symmetric part of K^P over all steps of all ``plans``."""
    eig = np.concatenate(
        [np.linalg.eigvalsh(0.5 * (p.KP + np.swapaxes(p.KP, 1, 2))) for p in plans]
    )
    return np.geomspace(max(float(eig.min()), 1e-3), float(eig.max()), n)


def _run_job(job):
    """One run of the experiment, in the task space or on the arm (module level, so that a
    process pool can run it)."""
    return run_arm_job(job) if isinstance(job, ArmJob) else _simulate_task(job)


def _simulate_task(task) -> TransportLog:
    """One run of the task-space world; ``task`` = (scene, start, goal, controller, ζ̄,
    partner) with the controller an :class:`MIPlan` (time-driven MI), ``("timefree",
    plan, chord_span)`` (the plan indexed by the partner's phase, recorded in ``log.phase``;
    the span [s] of :class:`PartnerPhase`, from the model) or a constant stiffness [1/s²]
    (module level, so that a process pool can run it)."""
    scene, start, goal, spec, zeta_bar, partner = task
    if isinstance(spec, MIPlan):
        control = mi_controller(spec)
    elif isinstance(spec, tuple):
        control = partner_controller(spec[1], PartnerPhase(scene.dt, chord_span=spec[2]))
    else:
        control = impedance_controller(spec, zeta_bar, scene.dt)
    log = simulate(scene, start, goal, control, partner)
    if isinstance(spec, tuple):
        log.phase = np.asarray(control.phases)
    return log


#: The partner's hand at its grasp of the object (ISO/TS 15066 Annex A region).
GRASP_BODY_REGION = PARTNER_HAND_REGION
#: The runs whose grasp on the partner's hand is held to its limit: the report's MI with the
#: partner as demonstrated, and both controllers with the partners the clock cannot wait for.
GRASP_RUNS = (
    "mi",
    "partner:pace_1.4:mi",
    "partner:pace_1.4:timefree",
    "partner:pause_2:mi",
    "partner:pause_2:timefree",
)


def grasp_safety(runs: list[dict]) -> dict:
    """The force on the partner's hand at its grasp against ISO/TS 15066, for metrics.json.

    The partner's grasp stands for a person's hand (:data:`GRASP_BODY_REGION`); its force
    (``TransportLog.partner_force``, the grasp's force on the hand) is one contact while the
    grasp is closed — seconds, so quasi-static, held to the hand's quasi-static limit
    (:func:`compliant.safety.assess_contacts`). A simulated force below the limit is not a
    safety certification.

    Parameters
    ----------
    runs : list of dict
        The reproductions, each with ``logs`` holding the :data:`GRASP_RUNS`.

    Returns
    -------
    dict
        ``region``; per run of :data:`GRASP_RUNS` (``"mi"``, ``"pace_1.4 / mi"``, …) the worst
        contact over the reproductions (highest ratio to its limit:
        :meth:`~compliant.safety.ContactRecord.as_dict`, with ``exceeds_limit``) and
        ``diverged`` (any of them failed, a contact above its limit included).
    """
    from compliant.safety import assess_contacts, worst_contact

    out: dict = {"region": GRASP_BODY_REGION}
    for key in GRASP_RUNS:
        records, diverged = [], False
        for run in runs:
            log = run["logs"][key]
            steps = log.steps or len(log.t)
            records += assess_contacts(log.t[:steps], log.partner_force[:steps], GRASP_BODY_REGION)
            diverged = diverged or bool(log.diverged)
        worst = worst_contact(records)
        name = key.removeprefix("partner:").replace(":", " / ")
        # A contact above its limit fails the run (its log says so too: simulate's judge).
        diverged = diverged or any(r.exceeds_limit for r in records)
        out[name] = {**(worst.as_dict() if worst else {}), "diverged": diverged}
    return out


def tank_sentence(passivity: dict) -> str:
    """One sentence: what the tank on the MI element did and what it cost on the arm."""
    runs = passivity["runs"]
    if not runs:
        return "The tank was not measured (no reproduction ran on the arm)."

    def worst(variant):
        return max(r[variant]["energy_excess_J"] for r in runs.values())

    refused = sum(r["with_tank"]["tank"]["refused_ticks"] for r in runs.values())
    withheld = sum(r["with_tank"]["tank"]["skew_withheld_ticks"] for r in runs.values())
    drift = max(r["with_tank"]["terms_mps2"]["drift"]["rms_mps2"] for r in runs.values())
    planned = max(r["with_tank"]["terms_mps2"]["drift_planned"]["rms_mps2"] for r in runs.values())
    cost = max(r["tracking_cost_m"] for r in runs.values())
    failed = [
        n for n, r in runs.items() if r["with_tank"]["diverged"] or r["without_tank"]["diverged"]
    ]
    return (
        f"An energy tank on the MI element ({'on' if passivity['tank'] else 'off'} for the arm "
        f"claims; {len(runs)} reproduction(s) of MI as demonstrated run both ways): the most "
        "energy the element created over an interval fell from "
        f"{worst('without_tank'):.3g} J/kg to {worst('with_tank'):.3g} J/kg; it refused "
        f"{refused} stiffness changes and withheld the skew part of K^P at {withheld} ticks; "
        "the damper's drift K^V(x̄̇ − dx̄/dt), paid only from what the tank discards at its "
        f"cap, was applied at an RMS of at most {drift:.3g} m/s² (planned: up to {planned:.3g} "
        "m/s² RMS); "
        f"tracking cost at most {cost * 1e3:+.2f} mm RMS"
        + (f" (failed: {', '.join(failed)})" if failed else "")
        + "."
    )


def run_transport(
    quick: bool = False, random_state: int = 0, map_fn=map, tank: bool = False
) -> ExperimentResult:
    """Run the collaborative-transport experiment.

    Parameters
    ----------
    quick : bool
        Fewer demonstrations and reproductions.
    random_state : int
        Seed of the demonstrations, the new poses and the partner's variability.
    map_fn : callable
        ``map``-like; runs the task-space simulations (every controller on every
        reproduction), e.g. in parallel with :func:`compliant.parallel.parallel_map`.
    tank : bool
        The MI runs on the arm that the claims are judged on (``arm``, MI as demonstrated,
        and ``arm.partner``, both controllers with every partner) pay their element's
        stiffness from an energy tank (:class:`~compliant.policies.transport.MIElement`).
        Either way the arm's MI as demonstrated is run with and without it
        (``passivity``). Default off: the report's law as printed.

    Returns
    -------
    ExperimentResult
        ``name="transport"``; metrics ``mi`` (scores of :func:`score_transport` averaged over
        the reproductions, by :func:`aggregate`: ``placement_error_m``,
        ``carry_peak_force_N``, ``carry_rms_force_N``, ``peak_force_N``,
        ``unpredicted_peak_force_N``, ``object_error_m``, ..., ``worst``, ``diverged``,
        ``failure``, ``per_reproduction``), ``sweep`` (a list, one entry per constant
        stiffness: ``stiffness`` [1/s²], ``damping`` [1/s] and the same scores), ``tradeoff``
        (:func:`tradeoff` of MI against the sweep), ``coupled`` (Eq. 5 with the full
        covariance, every reproduction: the same scores, ``failed_reproductions``,
        ``kf_max_eigenvalue``), ``gain_variability_correlation``,
        ``care_residual_max``, ``plan_us_per_step``, ``arm`` (its ``partner`` as below, on
        the arm), ``partner`` (per variation of :data:`PARTNER_VARIATIONS`, ``{"mi":
        scores, "timefree": scores}``: the time-driven MI and the plan indexed by the
        partner's phase, with that partner), ``passivity`` (the element's energy excess,
        tracking error and the tank's record with and without the tank:
        :func:`~compliant.experiments.transport_arm.arm_metrics`; ``arm.passivity_extra``
        its numbers outside that shape: the partner's hand's peak force, the tank's floor,
        how far K^P is from symmetric),
        ``arm.tank`` (whether ``arm`` and ``arm.partner`` ran with the tank).
    """
    if not isinstance(tank, bool):
        raise ValueError(f"tank: expected True or False, got {tank!r}")
    cfg = TransportSettings.quick() if quick else TransportSettings()
    rng = np.random.default_rng(random_state)
    scene = TransportScene()
    demos, demo_poses = record_demonstrations(scene, cfg.n_demos, random_state=rng)
    X, lengths = demos.stack(FIELDS)
    A, b = demos.stack_frames(FIELDS)
    start_fit = time.perf_counter()
    model = TPGMM(n_components=cfg.n_components, reg=cfg.gmm_reg, random_state=random_state)
    model.fit(X, A, b, lengths)
    fit_s = time.perf_counter() - start_fit

    poses = [
        (random_pose(rng, START_BOX, MAX_YAW), random_pose(rng, GOAL_BOX, MAX_YAW))
        for _ in range(cfg.n_reproductions - 1)
    ]
    poses.append(extrapolation_poses())
    partners = [random_variation(rng, end_error_std=cfg.partner_end_error) for _ in poses]
    r_v, inputs = force_input_weight(
        cfg.r, [d.t for d in demos], [d.dx for d in demos], [d.f for d in demos]
    )
    mi = MinimalIntervention(dim=3, r=cfg.r, r_v=r_v, reg=MI_FLOORS, couple_force=False)
    coupled = MinimalIntervention(dim=3, r=cfg.r, r_v=r_v, reg=MI_FLOORS, couple_force=True)

    runs, plan_time, plan_steps = [], 0.0, 0
    for start, goal in poses:
        zeta_bar, cov = reference(model, scene, start, goal)
        tic = time.perf_counter()
        plan = mi.plan(zeta_bar, cov, scene.dt)
        plan_time += time.perf_counter() - tic
        plan_steps += len(zeta_bar)
        runs.append({"start": start, "goal": goal, "zeta_bar": zeta_bar, "cov": cov, "plan": plan})
    stiffnesses = sweep_stiffnesses([r["plan"] for r in runs], cfg.n_sweep)

    span = PartnerPhase.from_model(model, scene.dt).chord_span
    tasks, keys = [], []
    for n, (run, partner) in enumerate(zip(runs, partners, strict=True)):
        # Eq. 5 verbatim: it can make the rigid grasp diverge (see MinimalIntervention).
        full = coupled.plan(run["zeta_bar"], run["cov"], scene.dt)
        run.update(partner=partner, kf_max_coupled=float(np.linalg.eigvals(full.KF).real.max()))
        specs = {"mi": run["plan"], "coupled": full}
        specs.update({f"k{j}": float(k) for j, k in enumerate(stiffnesses)})
        for name, spec in specs.items():
            tasks.append((scene, run["start"], run["goal"], spec, run["zeta_bar"], partner))
            keys.append((n, name))
        # Partners who do not follow the script: the time-driven MI (its clock is the limit
        # of §1.3) and the same plan indexed by the partner's phase.
        for name, change in PARTNER_VARIATIONS.items():
            varied = replace(partner, **change)
            for who, spec in (("mi", run["plan"]), ("timefree", ("timefree", run["plan"], span))):
                if who == "mi" and not change:
                    continue  # the partner as it is: that is the "mi" run, not run twice
                tasks.append((scene, run["start"], run["goal"], spec, run["zeta_bar"], varied))
                keys.append((n, f"partner:{name}:{who}"))
    # The runs on the arm (report §1.3 on the LWR4+), the longest, go first, and beside the
    # task-space runs: one map keeps every core busy to its end.
    jobs = arm_jobs(
        scene, runs, quick, tank, span, ARM_PARTNER_REPRODUCTIONS[quick], PARTNER_VARIATIONS
    )
    # Counted as they come back, not as they are handed out (a pool takes them all at once).
    results = list(
        progress(map_fn(_run_job, [*jobs, *tasks]), "transport runs", total=len(jobs) + len(tasks))
    )
    arm_results, logs = results[: len(jobs)], results[len(jobs) :]
    for (n, name), log in zip(keys, logs, strict=True):
        runs[n].setdefault("logs", {})[name] = log
    for run in runs:
        for name, change in PARTNER_VARIATIONS.items():
            if not change:
                run["logs"][f"partner:{name}:mi"] = run["logs"]["mi"]
        run["scores"] = {  # each against the reference its controller followed
            k: score_transport(v, scene, run["goal"], run["zeta_bar"], v.phase)
            for k, v in run["logs"].items()
        }

    metrics = {"mi": aggregate([r["scores"]["mi"] for r in runs])}
    metrics["partner"] = {
        name: {
            who: aggregate([r["scores"][f"partner:{name}:{who}"] for r in runs])
            for who in PARTNER_CONTROLLERS
        }
        for name in PARTNER_VARIATIONS
    }
    metrics["mi"]["per_reproduction"] = [r["scores"]["mi"] for r in runs]
    metrics["sweep"] = [
        {
            "stiffness": float(k),
            "damping": float(2.0 * np.sqrt(k)),
            **aggregate([r["scores"][f"k{j}"] for r in runs]),
        }
        for j, k in enumerate(stiffnesses)
    ]
    axes = ("placement_error_m", "carry_peak_force_N")
    metrics["tradeoff"] = tradeoff(
        [metrics["mi"][a] for a in axes], [[p[a] for a in axes] for p in metrics["sweep"]]
    )
    kf_full = max(r["kf_max_coupled"] for r in runs)
    metrics["coupled"] = {
        **aggregate([r["scores"]["coupled"] for r in runs]),
        "failed_reproductions": [
            i for i, r in enumerate(runs) if r["scores"]["coupled"]["diverged"]
        ],
        "kf_max_eigenvalue": kf_full,
    }

    metrics["safety"] = grasp_safety(runs)

    residuals = [float(r["plan"].residual.max()) for r in runs]
    rho = float(
        spearmanr(
            np.concatenate(
                [np.sqrt(np.diagonal(r["cov"][:, :3, :3], axis1=1, axis2=2)).ravel() for r in runs]
            ),
            np.concatenate([np.diagonal(r["plan"].KP, axis1=1, axis2=2).ravel() for r in runs]),
        ).statistic
    )
    metrics.update(
        {
            "gain_variability_correlation": rho,
            "input_weights": inputs,
            "care_residual_max": max(residuals),
            "plan_us_per_step": plan_time / plan_steps * 1e6,
            "fit_time_s": fit_s,
            "n_demos": cfg.n_demos,
            "n_components": cfg.n_components,
            "n_reproductions": len(runs),
            "extrapolation_index": len(runs) - 1,
            "em_iterations": model.n_iter_,
        }
    )
    on_arm = arm_metrics(jobs, arm_results, runs, tank)
    metrics["passivity"] = {"tank": tank, **on_arm["passivity"]}
    arm = metrics["arm"] = on_arm["arm"]
    arm["tank"] = tank
    arm["passivity_extra"] = on_arm["extra"]
    arm["partner"] = on_arm["partner"]
    claims = [
        tradeoff_claim(metrics["mi"], metrics["sweep"]),
        failure_claim(metrics["mi"], len(runs)),
        arm_claim(arm),
        *partner_claims(metrics["partner"], "Task space", placement="mean"),
        *partner_claims(arm["partner"], "LWR4+"),
    ]
    checks = [
        Claim(
            "The stiffness follows the variability: Spearman ρ(σ_x, diag K^P) ≤ −0.5 (Q_t = "
            "Σ̂_t⁻¹ makes this so unless the solver or the floors are wrong)",
            f"ρ = {rho:.2f}",
            rho <= -0.5,
        ),
        Claim(
            "The Riccati equation is solved to a relative residual ≤ 1e-9",
            f"{max(residuals):.1e}",
            max(residuals) <= 1e-9,
        ),
    ]
    sweep = metrics["sweep"]
    summary = (
        f"{cfg.n_demos} kinesthetic demonstrations of a {scene.object_mass:g} kg object carried "
        f"with a simulated partner, TP-GMM with K = {cfg.n_components} in the initial and target "
        f"frames, {len(runs)} reproductions for new poses (the last outside the demonstrated "
        f"range) with the partner following its own plan (path bump, placement error "
        f"σ = {cfg.partner_end_error * 1000:.0f} mm). MI gains from Eq. 4–9 with Rᵘ = "
        f"{cfg.r:g} I and Rᵛ = Rᵘ (a_max/ḟ_max)² = {r_v:.2g} I by Bryson's rule (a_max = "
        f"{inputs['acceleration_max_mps2']:.2f} m/s², ḟ_max = {inputs['force_rate_max_Nps']:.0f} "
        "N/s in the demonstrations; with Rᵛ = Rᵘ = 0.01 in SI units the force gains K^F stay "
        "near 1 and the robot cancels the partner's forces); the kinematic–force "
        "cross-covariance is left out of Q_t "
        f"(couple_force=False): Eq. 5 verbatim gives force gains with eigenvalues up to "
        f"{kf_full:.1f}"
        + f"; it failed in {len(metrics['coupled']['failed_reproductions'])} of {len(runs)} "
        "reproductions"
        + (
            ": " + "; ".join(metrics["coupled"]["failure"])
            if metrics["coupled"]["diverged"]
            else ""
        )
        + f". Baselines: {len(sweep)} constant impedances k = {sweep[0]['stiffness']:.0f} … "
        f"{sweep[-1]['stiffness']:.0f} 1/s² (log-spaced over the eigenvalues of K^P that MI "
        "used), damping 2√k, the same feed-forward of the reference's acceleration and expected "
        "force. Placement error = distance of the robot's handle from its place at the goal "
        "pose, just before release; carry peak force = largest magnitude of the force at the "
        "robot's grasp between lift-off and placement (it includes the robot's share of the "
        "weight); unpredicted force = ‖f − f̄‖. On the arm (MuJoCo LWR4+, base at "
        f"{arm['base_position_m']} m) MI's command u + f is a desired acceleration of the grip "
        "point, realised by the operational-space law; the object is a free 4 kg body on a "
        "table and f comes from the wrist F/T sensor."
    )

    def partner_row(partner: dict, name: str) -> str:
        def one(p):
            text = f"{p['placement_error_m'] * 1e3:.1f} mm / {p['carry_peak_force_N']:.1f} N"
            return text + (" (failed)" if p["diverged"] else "")

        row = partner[name]
        return f"{name} {one(row['mi'])} vs {one(row['timefree'])}"

    follower = PartnerPhase.from_model(model, scene.dt)
    summary += (
        " Partners who do not follow the script (pace = the carry's duration relative to the "
        "demonstrations, a 2 s pause at mid-carry, a 5 cm back-off along the path): the "
        "time-driven MI, whose clock is the limit the report names in §1.3, against the same "
        "plan indexed by the partner's phase (time-free: a passive admittance on the phase's "
        "rate, driven by the force the demonstrations did not predict along the chord of the "
        f"reference over ±{follower.chord_span:.2f} s, beyond 3 standard deviations of the "
        f"demonstrated force; F₀ = {follower.push_scale:g} N beyond that stops it). Handle "
        "placement error / carry "
        "peak force, time-driven vs time-free, task space: "
        + "; ".join(partner_row(metrics["partner"], n) for n in PARTNER_VARIATIONS)
        + f"; LWR4+ ({len(runs[: ARM_PARTNER_REPRODUCTIONS[quick]])} reproduction(s)): "
        + "; ".join(partner_row(arm["partner"], n) for n in PARTNER_VARIATIONS)
        + ". "
        + tank_sentence(metrics["passivity"])
    )
    return ExperimentResult(
        "transport",
        metrics,
        claims,
        checks=checks,
        data={
            "demos": demos,
            "demo_poses": demo_poses,
            "runs": runs,
            "scene": scene,
            "model": model,
            "partner_variations": PARTNER_VARIATIONS,
        },
        summary=summary,
    )
