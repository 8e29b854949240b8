"""A user's TP-GMM transport skill (report §1.3) run on the simulated LWR4+ by two controllers
side by side, and scored: what :func:`compliant.skills.run_tpgmm_on_arm` returns.

The object's poses come from the caller or the model file's info (:func:`transport_poses`);
the plan for them is :func:`compliant.policies.transport_controllers.transport_plan`; each
controller runs it through :func:`compliant.sim.arm_reproductions.run_transport_on_arm`
(:func:`run_controller`): indexed by the clock (``mi``, the report's time-driven MI) and by
the partner's phase (``timefree``, the skill that follows its partner). The result carries
both runs' scores, the claims (placement within :data:`PLACEMENT_TOLERANCE`, the follower's
carry force against the clock's with a partner who departs from the demonstrations; void
when a run they rest on failed), the figure data and the summary.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from functools import partial
from typing import Any

import numpy as np

from compliant.checks import as_float_array
from compliant.gains.passivity import largest_rise
from compliant.models import TPGMM
from compliant.policies.transport_controllers import (
    partner_follower,
    tanked_transport,
    transport_plan,
)
from compliant.results import Claim, ExperimentResult, failure_sentence, void_claims

#: A transport skill's robot handle must end this close to its target [m]: the transport
#: experiment's arm claim (the grip offsets with which the teacher's hand closed on the handle
#: in the demonstrations spread by about 1 cm).
PLACEMENT_TOLERANCE = 0.01
#: The transport layout a TP-GMM must have to run on the arm.
TRANSPORT_FIELDS = ("t", "x", "dx", "f")
#: The controllers :func:`run_transport_skill` runs side by side, by their metrics key.
TRANSPORT_CONTROLLERS = {
    "mi": "the time-driven MI (the plan indexed by the clock, report §1.2)",
    "timefree": "the skill that follows its partner (the same plan indexed by the partner's phase)",
}


def pose_from_info(model, index: int):
    """Frame ``index`` of the model's ``first_demo_frames`` info as a transport Pose, or None.

    The rotation must be about z (an object standing on the table); its yaw is read off it.
    """
    from compliant.sim.transport import Pose

    info = getattr(model, "info", None) or {}
    frames = info.get("first_demo_frames")
    if frames is None:
        return None
    if not isinstance(frames, list) or len(frames) <= index or not isinstance(frames[index], dict):
        raise ValueError("MODEL: the file's info entry 'first_demo_frames' is malformed")
    try:
        p = as_float_array("position", frames[index].get("position"), shape=(3,))
        R = as_float_array("rotation", frames[index].get("rotation"), shape=(3, 3))
    except ValueError as exc:
        raise ValueError(
            f"MODEL: the file's info entry 'first_demo_frames' is malformed ({exc})"
        ) from exc
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    if np.abs(R - np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])).max() > 1e-6:
        raise ValueError(
            f"MODEL: frame {index} of the first demonstration is not a rotation about z; give "
            "the object poses explicitly"
        )
    return Pose(p, yaw)


def pose(name: str, value):
    """A transport :class:`~compliant.sim.transport.Pose` from ``(x, y, yaw)`` [m, m, rad]."""
    from compliant.sim.transport import Pose

    v = as_float_array(name, value, shape=(3,))
    return Pose(np.array([v[0], v[1], 0.0]), float(v[2]))


def check_transport_model(model: TPGMM) -> None:
    """Raise unless ``model`` is a TP-GMM on [t, x, ẋ, f] (D = 10) in 2 frames."""
    if not isinstance(model, TPGMM) or not hasattr(model, "means_"):
        raise ValueError(f"model: expected a fitted TPGMM, got {model!r}")
    fields = (getattr(model, "info", None) or {}).get("fields")
    if (
        model.n_frames_ != 2
        or model.n_features_in_ != 10
        or (fields is not None and list(fields) != list(TRANSPORT_FIELDS))
    ):
        raise ValueError(
            "MODEL: the arm runs a TP-GMM learned on the transport layout t,x,dx,f (D = 10, "
            f"3-D positions) in 2 frames (initial, target); this one has D = "
            f"{model.n_features_in_}, P = {model.n_frames_}, layout {fields}"
        )


def transport_poses(model, start, goal, names=("start_pose", "goal_pose")):
    """The object's initial and target Poses: as given, or the first demonstration's; errors
    name ``names`` (the arguments, or the CLI's flags)."""
    from compliant.sim.transport import Pose

    poses = []
    for name, value, index in ((names[0], start, 0), (names[1], goal, 1)):
        if value is None:
            value = pose_from_info(model, index)
            if value is None:
                raise ValueError(
                    f"{name}: the model file records no frames of a demonstration; give the "
                    "object's initial and target poses (x, y, yaw)"
                )
        elif not isinstance(value, Pose):
            raise ValueError(f"{name}: expected a Pose, got {type(value).__name__}")
        poses.append(value)
    return poses


def describe_partner(variation, stiffness: float | None = None) -> str:
    """The partner of a run in words: ``"as demonstrated"`` or its departures (its grip
    ``stiffness`` [N/m] too, when it is not the demonstrations' 400 N/m)."""
    from compliant.sim.transport import TransportScene

    parts = []
    if variation.time_scale != 1.0:
        parts.append(f"carry {variation.time_scale:g}× the demonstrated duration")
    if variation.pause > 0:
        parts.append(f"a {variation.pause:g} s pause mid-carry")
    if variation.back > 0:
        parts.append(f"{variation.back * 1e3:g} mm back along the path mid-carry, then on")
    if stiffness is not None and stiffness != TransportScene.partner_stiffness:
        parts.append(f"a grip of {stiffness:g} N/m")
    return ", ".join(parts) if parts else "as demonstrated (its nominal plan)"


def _as_demonstrated(variation) -> bool:
    return variation.time_scale == 1.0 and variation.pause == 0 and variation.back == 0


def run_transport_skill(
    model,
    start=None,
    goal=None,
    quick=False,
    partner=None,
    tank=False,
    partner_stiffness=None,
    follower=partner_follower,
) -> ExperimentResult:
    """The runs of :func:`compliant.skills.run_tpgmm_on_arm` (its parameters, result and
    errors); ``follower(plan, dt=, model=)`` makes the follower's controller without a tank
    (:func:`~compliant.policies.transport_controllers.partner_follower`)."""
    from compliant.policies.transport import mi_controller

    partner, start, goal, scene = _checked(model, start, goal, partner, tank, partner_stiffness)
    zeta_bar, plan, inputs = transport_plan(model, scene, start, goal)
    run = {"start": start, "goal": goal, "zeta_bar": zeta_bar, "plan": plan, "partner": partner}
    lead = tanked_transport(scene.dt, follow=False) if tank else mi_controller
    mi, mi_log, leader = run_controller(model, scene, run, lead, quick)
    if tank:
        follow = tanked_transport(scene.dt, follow=True, model=model)
    else:
        follow = partial(follower, dt=scene.dt, model=model)
    tf, tf_log, made = run_controller(model, scene, run, follow, quick)
    phase = np.asarray(getattr(made, "phases", []), dtype=float)
    if phase.size:
        tf["phase_delay_s"] = float(tf_log.t[len(phase) - 1] + scene.dt - phase[-1])
    failure = [f"mi: {r}" for r in mi["failure"]] + [f"timefree: {r}" for r in tf["failure"]]
    metrics = {**mi, "mi": mi, "timefree": tf, "diverged": bool(failure), "failure": failure}
    metrics["partner"] = {
        "pace": float(partner.time_scale),
        "pause_s": float(partner.pause),
        "back_m": float(partner.back),
        "stiffness_N_per_m": float(scene.partner_stiffness),
        "description": describe_partner(partner, scene.partner_stiffness),
    }
    metrics["input_weights"] = inputs
    if tank:
        metrics["tank"] = transport_tank_metrics(plan, {"mi": leader, "timefree": made})
    metrics["settings"] = _settings(scene, start, goal, partner, mi_log)
    metrics["carry_peak_force_ratio"] = float(
        tf["carry_peak_force_N"] / mi["carry_peak_force_N"]
        if mi["carry_peak_force_N"] > 0
        else float("nan")
    )
    data = _figure_data(scene, start, goal, zeta_bar, mi_log, tf_log, phase)
    claims = transport_claims(mi, tf, mi_log, tf_log, goal, _as_demonstrated(partner))
    summary = _summary(partner, scene, metrics)
    return ExperimentResult("simulate", metrics, claims=claims, data=data, summary=summary)


def _checked(model, start, goal, partner, tank, partner_stiffness):
    """The arguments of :func:`run_transport_skill` checked: the partner (as demonstrated by
    default), the object's poses, and the scene with the partner's grip, both poses in the
    arm's reach."""
    from compliant.sim.transport import TransportScene, Variation

    if not isinstance(tank, bool):
        raise ValueError(f"tank: expected True or False, got {tank!r}")
    check_transport_model(model)
    if partner is None:
        partner = Variation()
    elif not isinstance(partner, Variation):
        raise ValueError(f"partner: expected a Variation, got {type(partner).__name__}")
    start, goal = transport_poses(model, start, goal)
    scene = TransportScene()
    if partner_stiffness is not None:
        if not (isinstance(partner_stiffness, int | float) and partner_stiffness > 0):
            raise ValueError(
                f"partner_stiffness: expected a grip stiffness > 0 N/m, got {partner_stiffness!r}"
            )
        scene = replace(scene, partner_stiffness=float(partner_stiffness))
    _check_reach(scene, start, goal)
    return partner, start, goal, scene


def _check_reach(scene, start, goal) -> None:
    """Raise, naming the pose, unless the robot's hand reaches where it waits before the grasp
    and after the release."""
    from compliant.sim.arm_transport import ArmTransportWorld
    from compliant.sim.transport import pregrasp

    world = ArmTransportWorld(scene)
    for name, p in (("start_pose", start), ("goal_pose", goal)):
        try:
            world.hand_configuration(pregrasp(scene, p, -1.0))
        except ValueError as exc:
            raise ValueError(
                f"{name}: the robot's handle of an object at {np.round(p.position, 3).tolist()} m,"
                f" yaw {math.degrees(p.yaw):.1f}° is out of the arm's reach ({exc})"
            ) from exc


def run_controller(model, scene, run: dict, make, quick: bool) -> tuple[dict, Any, Any]:
    """One controller on the arm (``make(plan)`` builds it): its metrics (those of
    ``run_transport_on_arm`` plus ``wall_time_s``, and ``diverged`` / ``failure`` from the
    log's own verdict), its log and the controller object."""
    from compliant.sim.arm_reproductions import run_transport_on_arm

    made, logs = [], []

    def build(plan):
        made.append(make(plan))
        return made[-1]

    tic = time.perf_counter()
    metrics = run_transport_on_arm(model, scene, [run], quick=quick, logs=logs, controller=build)
    metrics["wall_time_s"] = time.perf_counter() - tic
    log = logs[0] if logs else None
    failure = list(log.report["failure"]) if log is not None else list(metrics["failure"])
    metrics["diverged"], metrics["failure"] = bool(failure), failure
    return metrics, log, made[0] if made else None


def _settings(scene, start, goal, partner, mi_log) -> dict:
    return {
        "robot": "lwr4",
        "start_pose": [*start.position.tolist(), float(start.yaw)],
        "goal_pose": [*goal.position.tolist(), float(goal.yaw)],
        "partner": describe_partner(partner, scene.partner_stiffness),
        "controllers": dict(TRANSPORT_CONTROLLERS),
        "duration_s": float(mi_log.t[-1]) if mi_log is not None else float(scene.duration),
        "dt_s": float(scene.dt),
    }


def _figure_data(scene, start, goal, zeta_bar, mi_log, tf_log, phase) -> dict:
    """``data`` of the result: each controller's log and the reference it followed per tick."""
    data = {"log": mi_log, "scene": scene, "start": start, "goal": goal}
    n = len(mi_log.t) if mi_log is not None else len(zeta_bar)
    data["zeta_bar"] = _held(zeta_bar, np.arange(n))
    n = len(tf_log.t) if tf_log is not None else len(zeta_bar)
    data["timefree"] = {
        **{k: data[k] for k in ("scene", "start", "goal")},
        "log": tf_log,
        "zeta_bar": _held(zeta_bar, _phase_ticks(phase, scene.dt, n)),  # the followed ζ̄
        "phase": phase,
    }
    return data


def _summary(partner, scene, metrics: dict) -> str:
    table = "\n".join(transport_table(metrics))
    return (
        "A TP-GMM + minimal-intervention transport skill on the simulated LWR4+: the model "
        "adapted to the object's initial and target poses (Eq. 1), GMR on time, the MI plan "
        "through the operational-space law. The partner: "
        + describe_partner(partner, scene.partner_stiffness)
        + ". Two controllers on the same plan: "
        + "; ".join(f"`{k}`, {v}" for k, v in TRANSPORT_CONTROLLERS.items())
        + ". The phase delay is how far the follower's phase fell behind the clock by the "
        "end: the time it waited for its partner."
        + (_tank_sentence(metrics["tank"]) if "tank" in metrics else "")
        + failure_sentence(metrics["failure"])
        + "\n\n"
        + table
    )


def transport_table(metrics: dict) -> list[str]:
    """The two controllers of a :func:`run_transport_skill` result side by side, as the lines
    of a Markdown table: placement error [mm], carry peak force [N], phase delay [s], run
    time [s], whether the run failed and why."""
    lines = [
        "| controller | placement error | carry peak force | phase delay | run time | failed |",
        "|---|---|---|---|---|---|",
    ]
    for key, what in (("mi", "time-driven MI"), ("timefree", "follows its partner")):
        run = metrics[key]
        delay = run.get("phase_delay_s")
        lines.append(
            f"| `{key}` ({what}) | {run['placement_error_m'] * 1e3:.1f} mm | "
            f"{run['carry_peak_force_N']:.1f} N | "
            + ("— (the clock)" if delay is None else f"{delay:.2f} s")
            + f" | {run['wall_time_s']:.1f} s | "
            + ("yes: " + "; ".join(run["failure"]) if run["diverged"] else "no")
            + " |"
        )
    return lines


def _phase_ticks(phase: np.ndarray, dt: float, n: int) -> np.ndarray:
    """The plan step a phase-indexed controller used at each of ``n`` ticks (its phase
    before the tick, in steps of ``dt``; the last one held after a stop); the clock when no
    phase was recorded."""
    if not phase.size:
        return np.arange(n)
    ticks = np.round(np.concatenate([[0.0], phase[:-1]]) / dt).astype(int)
    return np.concatenate([ticks, np.full(max(n - len(ticks), 0), ticks[-1])])[:n]


def _held(rows: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``rows`` at ``index`` clipped to its last row: the reference a plan-indexed controller
    used at each tick (a plan's last step is held past its end)."""
    return rows[np.minimum(index, len(rows) - 1)]


def _placement_text(metrics: dict, log, goal) -> str:
    """How far a run placed the robot's handle, or where the object was when it stopped."""
    err = metrics["placement_error_m"]
    if np.isfinite(err):
        return f"{err * 1e3:.1f} mm, carry peak force {metrics['carry_peak_force_N']:.1f} N"
    if log is not None and log.report["steps"]:
        last = log.object_position[log.report["steps"] - 1]
        return (
            f"the object was {np.linalg.norm(last - goal.position) * 1e3:.1f} mm from the target "
            "when the run stopped"
        )
    return "not measured"


def transport_tank_metrics(plan, elements: dict) -> dict:
    """``run_tpgmm_on_arm(tank=True)``'s ``metrics["tank"]``: bounds [J per kg], floor
    [1/s²], and per controller the tank's record and the element's energy excess [J]."""
    from compliant.policies.transport import MI_TANK_ENERGY, mi_stiffness_floor

    out = {
        "energy_min_J": MI_TANK_ENERGY[0],
        "energy_max_J": MI_TANK_ENERGY[1],
        "energy_initial_J": MI_TANK_ENERGY[0],
        "stiffness_floor_per_s2": mi_stiffness_floor(plan)[0],
    }
    for name, element in elements.items():
        if element is None:  # the pose was out of reach: nothing ran
            out[name] = None
            continue
        E = element.energy_excess()
        out[name] = {
            **element.record(),
            "energy_excess_J": largest_rise(E),
        }
    return out


def _tank_sentence(m: dict) -> str:
    runs = {k: m[k] for k in ("mi", "timefree") if m.get(k)}
    return (
        " Both controllers pay every change of their stiffness sym(K^P) and the work of its "
        f"skew part from an energy tank (floor {m['stiffness_floor_per_s2']:.0f} 1/s², "
        f"{m['energy_min_J']:g} to {m['energy_max_J']:g} J per kg), and apply the damper's "
        "drift K^V(x̄̇ − dx̄/dt) only from what the tank discards at its cap; it refused "
        + ", ".join(f"{r['refused_ticks']} ticks ({k})" for k, r in runs.items())
        + "."
    )


def transport_claims(mi, tf, mi_log, tf_log, goal, as_demonstrated: bool) -> list[Claim]:
    """The claims of :func:`run_transport_skill`, each void when a run it rests on failed."""
    tol = f"{PLACEMENT_TOLERANCE * 1e3:g} mm"
    tf_placed, mi_placed = _placement_text(tf, tf_log, goal), _placement_text(mi, mi_log, goal)
    claims = void_claims(
        [
            Claim(
                f"the skill that follows its partner places the robot's handle within {tol} "
                "of its target",
                tf_placed,
                bool(tf["placement_error_m"] <= PLACEMENT_TOLERANCE),
            )
        ],
        tf["failure"],
        "the follower's run",
    )
    if as_demonstrated:
        claim = Claim(
            f"the time-driven MI places the robot's handle within {tol} of its target",
            mi_placed,
            bool(mi["placement_error_m"] <= PLACEMENT_TOLERANCE),
        )
        return claims + void_claims([claim], mi["failure"], "the time-driven MI's run")
    mi_f, tf_f = mi["carry_peak_force_N"], tf["carry_peak_force_N"]
    claim = Claim(
        "with a partner who departs from the demonstrations, following it lowers the carry "
        "peak force below the time-driven MI's",
        f"{tf_f:.1f} N against {mi_f:.1f} N (the time-driven MI places the handle "
        f"{mi['placement_error_m'] * 1e3:.1f} mm off)",
        bool(tf_f < mi_f),
    )
    claim = void_claims([claim], mi["failure"], "the time-driven MI's run")
    return claims + void_claims(claim, tf["failure"], "the follower's run")
