"""The transport's reproductions played on the arm (report §1.3): the learnt behaviour,
torque-controlled, and scored.

The reproductions of :func:`compliant.experiments.transport.run_transport` (TP-GMM learnt in
the task-space world, the minimal-intervention plan for new object poses) are run again with
the MuJoCo LWR4+ as the robot (:mod:`compliant.sim.arm_transport`): the MI command u becomes
the desired hand acceleration ``u + f`` of the operational-space law, and ζ = [x, ẋ, f] is
measured on the arm, f by the wrist force/torque sensor.

``run_transport`` calls it at its end, and ``compliant simulate`` for a TP-GMM skill::

    metrics["arm"] = run_transport_on_arm(model, scene, runs, quick)
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from compliant.gains.minimal_intervention import REPORT_R, MinimalIntervention, MIPlan
from compliant.models import TPGMM
from compliant.policies.transport import MI_FLOORS, mi_controller, reference
from compliant.progress import progress
from compliant.sim.arm_transport import ArmTransportLog, ArmTransportWorld, simulate_on_arm
from compliant.sim.transport import Controller, TransportScene, Variation, pregrasp
from compliant.sim.transport_scores import aggregate, score_transport, unmeasured

#: Reproductions run on the arm at ``quick`` scale: the first ones and the last.
QUICK_REPRODUCTIONS = 3


def run_transport_on_arm(
    model: TPGMM,
    scene: TransportScene,
    runs: Sequence[dict],
    quick: bool = False,
    logs: list | None = None,
    friction_compensation: bool = False,
    r_v: float | None = None,
    controller: Callable[[MIPlan], Controller] = mi_controller,
    partner_change: dict | None = None,
) -> dict:
    """Run reproductions of the transport experiment on the arm and score them.

    Parameters
    ----------
    model : TPGMM
        The model fitted by ``run_transport`` on [t, x, ẋ, f] in the initial and target
        frames; used only for a run that carries no plan.
    scene : TransportScene
    runs : sequence of dict
        ``run_transport``'s ``result.data["runs"]``: each with ``"start"``, ``"goal"``
        (Pose) and, when already computed, ``"zeta_bar"`` (T, 9), ``"cov"`` (T, 9, 9) and
        ``"plan"`` (MIPlan) on the scene's time grid. ``"partner"``, the partner's
        :class:`~compliant.sim.transport.Variation` of that reproduction, makes the partner
        do on the arm what it did in the task-space world; without it the partner follows
        its nominal plan (with a warning). ``"logs"["mi"]``, when present, gives the task-space
        target error for comparison.
    quick : bool
        Run at most :data:`QUICK_REPRODUCTIONS` reproductions (the first ones and the last,
        the extrapolation); all of them otherwise.
    logs : list, optional
        If given, the :class:`~compliant.sim.arm_transport.ArmTransportLog` of every
        reproduction is appended to it (for figures).
    friction_compensation : bool
        Compensate the arm's viscous joint friction (see
        :func:`~compliant.sim.arm_transport.simulate_on_arm`); off by default.
    r_v : float, optional
        Rᵛ of the plans computed here (for runs that carry none); Rᵘ by default.
    controller : callable
        ``controller(plan)`` → the controller of one run: the time-driven
        :func:`~compliant.policies.transport.mi_controller` by default; e.g.
        ``lambda plan: partner_controller(plan, PartnerPhase(scene.dt))`` for the skill that
        follows its partner.
    partner_change : dict, optional
        Fields of :class:`~compliant.sim.transport.Variation` replaced in every run's partner
        (``{"time_scale": 1.4}``, ``{"pause": 2.0}``, ``{"back": 0.05}``): a partner who does
        not follow the script.

    Returns
    -------
    dict
        JSON-serialisable: the scores of
        :func:`~compliant.sim.transport_scores.score_transport` averaged over the
        reproductions (:func:`~compliant.sim.transport_scores.aggregate`:
        ``placement_error_m``, ``carry_peak_force_N``, ..., ``worst``, ``diverged``,
        ``failure``; f from the wrist sensor), ``per_reproduction`` (list of dicts, the same
        scores and the arm's (a controller that records ``phases``, one that follows its
        partner, is scored against the reference at its phase: ``*_at_phase_*``, with the
        clock's as ``*_at_clock_*``): ``orientation_error_max_deg``, ``joint_limit_margin_deg``,
        ``saturated_steps``, ``us_per_step``, ``task_space_placement_error_m``,
        ``partner_variation``), ``torque_saturations`` (steps with a clipped torque, all
        reproductions), ``refused_commands``, ``realtime_factor`` (simulated / wall-clock
        time of the control loops), ``us_per_step``, ``n_reproductions``,
        ``base_position_m``. A pose the arm cannot reach is a failed reproduction.
    """

    runs = list(runs)
    if not runs:
        raise ValueError("runs: expected at least one reproduction, got none")
    for i, run in enumerate(runs):
        missing = [k for k in ("start", "goal") if k not in run]
        if missing:
            raise ValueError(f"runs[{i}]: lacks {missing} (expected run_transport's runs)")
    runs = arm_runs(runs, quick)
    world = ArmTransportWorld(scene)
    planner = MinimalIntervention(dim=3, r=REPORT_R, r_v=r_v, reg=MI_FLOORS, couple_force=False)
    per, nominal, total_steps, total_wall = [], 0, 0, 0.0
    for run in progress(runs, "arm reproductions"):
        unreachable = unreachable_start(world, run["start"])
        if unreachable is not None:
            per.append(unreachable)
            continue
        if "plan" in run and "zeta_bar" in run:
            zeta_bar, plan = run["zeta_bar"], run["plan"]
        else:
            zeta_bar, cov = reference(model, scene, run["start"], run["goal"])
            plan = planner.plan(zeta_bar, cov, scene.dt)
        partner = run.get("partner")
        nominal += partner is None
        if partner_change:
            partner = replace(partner or Variation(), **partner_change)
        label = partner_label(partner, partner_change)
        control = controller(plan)
        score, log = arm_reproduction(
            world,
            run["start"],
            run["goal"],
            zeta_bar,
            control,
            partner,
            label,
            friction_compensation,
        )
        task_score = run.get("scores", {}).get("mi")
        if task_score is not None and controller is mi_controller and not partner_change:
            score["task_space_placement_error_m"] = task_score["placement_error_m"]
        per.append(score)
        total_steps += log.report["steps"]
        total_wall += log.report["wall_time_s"]
        if logs is not None:
            logs.append(log)
    if nominal:
        warnings.warn(
            f"run_transport_on_arm: {nominal} of {len(runs)} runs carry no 'partner' "
            "Variation; the partner followed its nominal plan there",
            RuntimeWarning,
            stacklevel=2,
        )
    return arm_scores(per, total_steps, total_wall, world.dt, world.base)


def arm_runs(runs: Sequence[dict], quick: bool) -> list[dict]:
    """The reproductions :func:`run_transport_on_arm` runs of ``runs`` at ``quick``: all of
    them, or at most :data:`QUICK_REPRODUCTIONS` (the first ones and the last, the
    extrapolation)."""
    runs = list(runs)
    if quick and len(runs) > QUICK_REPRODUCTIONS:
        runs = [*runs[: QUICK_REPRODUCTIONS - 1], runs[-1]]
    return runs


def partner_label(partner: Variation | None, partner_change: dict | None) -> str:
    """What the partner of a run on the arm did, for its score's ``partner_variation``."""
    if partner is None:
        return "nominal"
    return "as in the task space" if not partner_change else str(partner_change)


def unreachable_start(world: ArmTransportWorld, start) -> dict | None:
    """The score of a failed reproduction if the arm of ``world`` cannot reach the pre-grasp
    pose at ``start`` (a pose the arm cannot reach is a failed reproduction, not a crash),
    else ``None``."""
    try:
        world.hand_configuration(pregrasp(world.scene, start, -1.0))
    except ValueError as exc:
        return _unreachable(str(exc))
    return None


def arm_reproduction(
    world: ArmTransportWorld,
    start,
    goal,
    zeta_bar: np.ndarray,
    control: Controller,
    partner: Variation | None,
    label: str,
    friction_compensation: bool = False,
) -> tuple[dict, ArmTransportLog]:
    """One reproduction on the arm from a start it reaches (:func:`unreachable_start`),
    scored: ``(score, log)``. ``control`` is the run's controller
    (built for this run: it keeps its state), ``label`` its score's
    ``partner_variation``; the score is :func:`run_transport_on_arm`'s per reproduction
    (without ``task_space_placement_error_m``)."""
    scene = world.scene
    log: ArmTransportLog = simulate_on_arm(
        scene,
        start,
        goal,
        control,
        partner,
        world=world,
        friction_compensation=friction_compensation,
    )
    rep = log.report
    # A controller indexed by a phase is scored against the reference at that phase.
    score = score_transport(log, scene, goal, zeta_bar, getattr(control, "phases", None))
    done = rep["steps"]
    score.update(
        {
            "orientation_error_max_deg": float(
                np.rad2deg(log.orientation_error[:done].max()) if done else np.nan
            ),
            "joint_limit_margin_deg": rep["joint_limit_margin_deg"],
            "saturated_steps": rep["saturated_steps"],
            "refused_commands": rep["refused_commands"],
            "us_per_step": rep["us_per_step"],
            "partner_variation": label,
        }
    )
    return score, log


def arm_scores(per: list[dict], steps: int, wall: float, dt: float, base) -> dict:
    """:func:`run_transport_on_arm`'s result from its reproductions' scores ``per``, the
    steps they simulated, the wall-clock time [s] of their control loops, the arm world's
    time step ``dt`` [s] and its ``base`` position (3,) [m]."""
    return {
        **aggregate(per),
        "per_reproduction": per,
        "torque_saturations": int(sum(p["saturated_steps"] for p in per)),
        "refused_commands": int(sum(p["refused_commands"] for p in per)),
        "realtime_factor": steps * dt / wall if wall > 0 else 0.0,
        "us_per_step": wall / max(steps, 1) * 1e6,
        "n_reproductions": len(per),
        "base_position_m": [float(v) for v in base],
    }


def _unreachable(reason: str) -> dict:
    return {**unmeasured([f"unreachable: {reason}"]), "saturated_steps": 0, "refused_commands": 0}
