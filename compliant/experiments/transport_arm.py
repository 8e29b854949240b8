"""The transport experiment's reproductions on the arm (report §1.3 on the LWR4+), as jobs.

Every run on the arm that :func:`~compliant.experiments.transport.run_transport` makes is one
:class:`ArmJob`: the time-driven MI as demonstrated with and without an energy tank on its
element (the passivity block), MI as printed (the arm claim; with ``tank`` the tank's runs are
judged instead), and both partner controllers with every partner variation. A job is
picklable and a pure function of its fields: the experiment hands them to its ``map_fn``
beside the task-space runs, so they run on every core (they are the experiment's longest
runs, ~2 s each), and each worker builds the job's controller and its own arm world
(:class:`~compliant.sim.arm_transport.ArmTransportWorld`, kept per process: a run resets it).
:func:`arm_metrics` assembles the results into the metrics the experiment reports, in the
shapes :func:`~compliant.sim.arm_reproductions.run_transport_on_arm` gives.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from compliant.gains.minimal_intervention import MIPlan
from compliant.gains.passivity import kronander_billard, largest_rise, passivity_run
from compliant.policies.transport import (
    MIElement,
    PartnerPhase,
    mi_controller,
    mi_stiffness_floor,
    mi_tank,
    partner_controller,
)
from compliant.sim.arm_reproductions import (
    arm_reproduction,
    arm_runs,
    arm_scores,
    partner_label,
    unreachable_start,
)
from compliant.sim.arm_transport import ArmTransportWorld
from compliant.sim.transport import Pose, TransportScene, Variation

#: What the passivity block says the numbers are for (metrics["passivity"]["element"]).
PASSIVITY_ELEMENT = (
    "the minimal-intervention hand impedance per unit apparent mass (J per kg): spring "
    "K^P (storage ½ x̃ᵀ sym(K^P) x̃) and damper K^V on x̃ = x − x̄ at the grip, on the LWR4+"
)
#: The passivity block's two variants: the element without and with its tank.
VARIANTS = ("without_tank", "with_tank")


@dataclass(frozen=True)
class ArmJob:
    """One reproduction on the arm.

    ``group`` names the result it belongs to (:func:`arm_metrics`): a variant of
    :data:`VARIANTS`, ``"arm"``, or ``"partner:<variation>:<controller>"``; ``index`` is the
    reproduction's index in the experiment's runs. The controller is ``"mi"`` (time-driven)
    or ``"timefree"`` (indexed by a :class:`PartnerPhase` of ``chord_span`` [s]), as an
    :class:`MIElement` when ``element`` (with :func:`mi_tank` when ``tank``); ``record``
    asks for the element's numbers and, with ``certify``, the Kronander–Billard certificate
    of the plan's schedule.
    """

    group: str
    index: int
    scene: TransportScene
    start: Pose
    goal: Pose
    zeta_bar: np.ndarray
    plan: MIPlan
    partner: Variation | None
    label: str
    controller: str = "mi"
    element: bool = False
    tank: bool = False
    chord_span: float | None = None
    record: bool = False
    certify: bool = False
    beside_task_space: bool = False


def arm_jobs(
    scene: TransportScene,
    runs: list[dict],
    quick: bool,
    tank: bool,
    chord_span: float,
    partner_runs: int,
    variations: dict[str, dict],
) -> list[ArmJob]:
    """The experiment's runs on the arm, as jobs.

    Parameters
    ----------
    scene : TransportScene
    runs : list of dict
        The experiment's reproductions (``start``, ``goal``, ``zeta_bar``, ``plan``,
        ``partner``); those :func:`~compliant.sim.arm_reproductions.arm_runs` keeps at
        ``quick`` run as demonstrated, the first ``partner_runs`` with every partner.
    quick : bool
    tank : bool
        The arm claim's runs are the tank's (no separate run of MI as printed) and both
        partner controllers pay their element's stiffness from a tank.
    chord_span : float
        :attr:`PartnerPhase.chord_span` [s] of the time-free controller (from the model).
    partner_runs : int
    variations : dict
        Partner variation name → the :class:`Variation` fields it replaces.
    """
    index = {id(r): n for n, r in enumerate(runs)}

    def job(group: str, run: dict, change: dict | None = None, **kind) -> ArmJob:
        partner = run.get("partner")
        if change:
            partner = replace(partner or Variation(), **change)
        label = partner_label(partner, change)
        fields = (run["start"], run["goal"], run["zeta_bar"], run["plan"], partner, label)
        beside = kind.get("controller", "mi") == "mi" and not kind.get("element") and not change
        return ArmJob(
            group, index[id(run)], scene, *fields, chord_span=chord_span,
            beside_task_space=beside, **kind,
        )  # fmt: skip

    shown = arm_runs(runs, quick)
    jobs = [
        job(v, r, element=True, tank=v == "with_tank", record=True, certify=v == "with_tank")
        for v in VARIANTS
        for r in shown
    ]
    if not tank:
        jobs += [job("arm", r) for r in shown]
    for name, change in variations.items():
        for who in ("mi", "timefree"):
            jobs += [
                job(f"partner:{name}:{who}", r, change, controller=who, element=tank, tank=tank)
                for r in runs[:partner_runs]
            ]
    return jobs


_WORLDS: dict[TransportScene, ArmTransportWorld] = {}


def _world(scene: TransportScene) -> ArmTransportWorld:
    """This process's arm world for ``scene`` (compiled once; every run resets it)."""
    world = _WORLDS.get(scene)
    if world is None:
        world = _WORLDS[scene] = ArmTransportWorld(scene)
    return world


def _controller(job: ArmJob):
    """The job's controller, fresh (it keeps the run's state)."""
    dt, plan = job.scene.dt, job.plan
    phase = PartnerPhase(dt, chord_span=job.chord_span) if job.controller == "timefree" else None
    if job.element:
        return MIElement(plan, dt, mi_tank(plan, dt) if job.tank else None, phase)
    return mi_controller(plan) if phase is None else partner_controller(plan, phase)


def run_arm_job(job: ArmJob) -> dict:
    """Run one job (module level, for a process pool): ``score`` (the run's scores, those of a
    failed reproduction if the arm cannot reach the start), ``steps`` and ``wall`` [s] of its
    control loop, whether the arm ``reached`` the start, the world's ``dt`` and ``base``, and
    with ``record`` the element's numbers (``element``; ``partner_peak_force_N``, and
    ``certificate`` with ``certify``)."""
    world = _world(job.scene)
    out = {"steps": 0, "wall": 0.0, "dt": world.dt, "base": world.base.copy(), "reached": False}
    unreachable = unreachable_start(world, job.start)
    if unreachable is not None:
        return {**out, "score": unreachable}
    control = _controller(job)
    score, log = arm_reproduction(
        world, job.start, job.goal, job.zeta_bar, control, job.partner, job.label
    )
    out.update(score=score, steps=log.report["steps"], wall=log.report["wall_time_s"], reached=True)
    if job.record:
        out["element"] = _element_numbers(control, log)
        if job.tank:
            out["element"]["tank"] = control.record()
        out["partner_peak_force_N"] = _peak(log.partner_force[: log.steps])
    if job.certify:
        out["certificate"] = kronander_billard(
            _sym(job.plan.KP), _sym(job.plan.KV), job.scene.dt, mass=1.0
        )
    return out


def _element_numbers(element: MIElement, log) -> dict:
    """One run's entry of the passivity block (without the tank's record)."""
    return {
        "energy_excess_J": largest_rise(element.energy_excess()),
        "tracking_error_rms_m": element.tracking_error_rms(),
        "diverged": bool(log.diverged),
        "reference_work_J": largest_rise(element.reference_work()),
        "terms_mps2": element.term_sizes(),
    }


def arm_metrics(jobs: list[ArmJob], results: list[dict], runs: list[dict], tank: bool) -> dict:
    """The metrics of the jobs' results (in the jobs' order).

    Returns
    -------
    dict
        ``passivity``: the block ``{"element", "runs"}`` of ``metrics["passivity"]`` (one
        entry ``"mi:rep<n>"`` per reproduction run both ways, the caller adds ``"tank"``);
        ``variants``: each variant's scores, as
        :func:`~compliant.sim.arm_reproductions.run_transport_on_arm` gives them; ``arm``:
        the arm claim's scores (MI as printed, or the tank's runs with ``tank``; the
        task-space placement error of each reproduction beside MI's as printed); ``extra``:
        per run the partner's hand's peak force [N] per variant, the tank's floor [1/s²] and
        the plan's largest ‖skew K^P‖ / ‖K^P‖ (Frobenius); ``partner``: ``{variation:
        {controller: scores}}``.
    """
    groups: dict[str, list[tuple[ArmJob, dict]]] = {}
    for job, res in zip(jobs, results, strict=True):
        groups.setdefault(job.group, []).append((job, res))
        task_score = runs[job.index].get("scores", {}).get("mi")
        if job.beside_task_space and task_score is not None and res["reached"]:
            res["score"]["task_space_placement_error_m"] = task_score["placement_error_m"]
    dt, base = results[0]["dt"], results[0]["base"]

    def scores(group):
        pairs = groups[group]
        per = [res["score"] for _, res in pairs]
        steps = sum(res["steps"] for _, res in pairs)
        return arm_scores(per, steps, sum(res["wall"] for _, res in pairs), dt, base)

    variants = {v: scores(v) for v in VARIANTS}
    block, extra = {"element": PASSIVITY_ELEMENT, "runs": {}}, {}
    without = {job.index: res for job, res in groups["without_tank"] if "element" in res}
    for job, tanked in groups["with_tank"]:
        n = job.index
        if "element" not in tanked or n not in without:
            continue  # the arm could not reach this reproduction's start
        name = f"mi:rep{n}"
        pair = {"without_tank": without[n], "with_tank": tanked}
        block["runs"][name] = passivity_run(
            without[n]["element"], tanked["element"], tanked["certificate"], job.scene.dt
        )
        plan = job.plan
        skew = np.linalg.norm(plan.KP - _sym(plan.KP), axis=(1, 2))
        extra[name] = {
            "stiffness_floor_per_s2": mi_stiffness_floor(plan)[0],
            "skew_fraction_max": float((skew / np.linalg.norm(plan.KP, axis=(1, 2))).max()),
        }
        for v, res in pair.items():
            extra[name][v] = {"partner_peak_force_N": res["partner_peak_force_N"]}
    arm = variants["with_tank"] if tank else scores("arm")
    partner: dict[str, dict] = {}
    for group in groups:
        if group.startswith("partner:"):
            _, name, who = group.split(":")
            partner.setdefault(name, {})[who] = scores(group)
    return {
        "passivity": block,
        "variants": variants,
        "arm": arm,
        "extra": extra,
        "partner": partner,
    }


def _sym(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def _peak(force: np.ndarray) -> float:
    return float(np.linalg.norm(force, axis=1).max()) if len(force) else 0.0
