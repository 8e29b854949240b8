"""``compliant simulate``: a learned skill run on the simulated arm — a SEDS skill with its
stiffness map (pushed, from a start, on the user's own arm), a TP-GMM transport with a
partner, or a full-pose skill (a GMM or TP-GMM on t → [x, quat], a QuaternionDMP) with its
orientation tracked — into one output folder."""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import numpy as np

from compliant.cli.arguments import (
    POSE_OPTIONS,
    add_model_argument,
    add_pose_options,
    add_stiffness_option,
    command_record,
    loaded,
    object_poses,
    renamed,
    stiffness_map,
    vector,
)
from compliant.report import result_lines, staged_output, tally, write_result

#: Longest ``simulate --duration`` [s]: 300 000 ticks at 1 kHz, 10× the longest default run.
#: Measured on the 2-core machine: about 0.4 s of wall time and 1 MB of logs per simulated
#: second (twice both with --impulse, which runs twice), so about 2 min and 0.3 GB here; the
#: reference is allocated for the whole run before it starts.
MAX_SIMULATE_DURATION = 300.0

#: simulate's Python argument names → its options, for the errors of compliant.skills.
_SIMULATE_OPTIONS = {
    "start": "--start",
    "impulse": "--impulse",
    "impulse_duration": "--impulse-duration",
    "duration": "--duration",
    **POSE_OPTIONS,
    "partner": "--partner",
    "robot": "--robot",
    "tank": "--tank",
    "orientation": "--orientation",
}

#: ``simulate --partner``'s keys: the :class:`~compliant.sim.transport.Variation` field each
#: sets (``stiffness``: the scene's ``TransportScene.partner_stiffness``), its range (bounded so
#: that a run stays a few seconds to a minute) and its meaning.
PARTNER_KEYS = {
    "pace": ("time_scale", 0.25, 4.0, "the carry's duration relative to the demonstrations"),
    "pause": ("pause", 0.0, 30.0, "a pause at mid-carry [s]"),
    "back": ("back", 0.0, 0.3, "how far the partner moves back along the path mid-carry [m]"),
    "stiffness": ("stiffness", 50.0, 10000.0, "the partner's grip stiffness [N/m]"),
}


def add_parser(sub) -> None:
    sim = sub.add_parser("simulate", help="run a learned skill on the simulated arm")
    add_model_argument(
        sim,
        "a SEDS, LPVDS or TPGMM .npz written by compliant fit, or a full-pose skill: a GMM fitted "
        "with --fields t,x,quat or a QuaternionDMP (fit dmp --fields quat)",
    )
    sim.add_argument(
        "--robot",
        default="lwr4",
        help="lwr4: the built-in KUKA LWR4+ (default); for seds, lpvds and full-pose skills also "
        "wam (the Barrett "
        "WAM) or ARM.xml, your own MJCF arm (a site named 'flange', a torque motor and limits "
        "on every joint, home: the keyframe 'home', else qpos0)",
    )
    sim.add_argument("--out", default="out", help="output folder (default: out)")
    sim.add_argument("--quick", action="store_true", help="shorter run")
    _add_seds_options(sim)
    sim.add_argument(
        "--tank",
        choices=("on", "off"),
        help="seds: on pays every stiffness change from an energy tank that the damping fills "
        "(Ferraguti et al. 2013), falling back to SMIN when it is empty; tpgmm: the same on "
        "the MI impedance of both controllers, falling back to the plan's smallest stiffness; "
        "full-pose skills: the same on K and K_R (floors 50 N/m and 3 N m/rad); "
        "default off, the report's law as printed",
    )
    add_pose_options(sim)
    sim.add_argument(
        "--partner",
        help="tpgmm: the partner departs from the demonstrations, comma-separated key=value: "
        "pace=1.4 (the carry takes 1.4× as long), pause=2 (a 2 s pause mid-carry), back=0.05 "
        "(5 cm back along the path mid-carry, then on), stiffness=1200 (the partner's grip "
        "stiffness [N/m], default 400); default as demonstrated",
    )
    sim.set_defaults(func=run)


def _add_seds_options(sim: argparse.ArgumentParser) -> None:
    sim.add_argument(
        "--impulse",
        help="seds: push the flange with FX,FY,FZ [N] at T [s], e.g. 20,0,0@0.5 (a second run "
        "beside the free one; with --orientation its orientation error is scored too)",
    )
    sim.add_argument(
        "--impulse-duration", type=float, help="seds: duration of the push [s] (default 0.005)"
    )
    sim.add_argument(
        "--start",
        help="seds: start x,y,z [m] in the arm's base frame (default: first demonstration's)",
    )
    sim.add_argument(
        "--duration",
        type=float,
        help="seds: simulated time [s] (default: until the reference settles, + 2 s)",
    )
    add_stiffness_option(sim)
    sim.add_argument(
        "--orientation",
        help="seds: GMM.npz fitted with --fields x,quat on the same demonstrations: the tool's "
        "orientation q̄(x) and rotational stiffness K_R(x) = RotationalStiffnessMap(Σ_q(x)) by "
        "GMR along the reference (with --tank on the tank pays K_R too, floor 3 N m/rad); default "
        "the tool held pointing down",
    )


def run(args: argparse.Namespace) -> int:
    """Run a skill into ``--out``/simulate as one run (``compliant.report.staged_output``)."""
    from compliant.skills import load_model

    model = loaded("MODEL", load_model, args.path)
    try:
        job = _simulation(args, model)  # every option checked before the output or the run
    except ValueError as exc:
        raise renamed(exc, _SIMULATE_OPTIONS) from exc
    started = time.perf_counter()
    with staged_output(args.out, ("simulate",), inputs=[args.path]) as stage:
        try:
            result = job()
        except ValueError as exc:
            raise renamed(exc, _SIMULATE_OPTIONS) from exc
        write_result(result, stage, _simulate_figures(result), run=command_record(args, None))
    folder = Path(args.out) / result.name
    print(f"simulate: {time.perf_counter() - started:.1f} s, wrote {folder}")
    if "timefree" in result.metrics:  # a transport skill: its two controllers side by side
        from compliant.skills import transport_table

        print(f"partner: {result.metrics['partner']['description']}")
        print("\n".join(transport_table(result.metrics)))
    print("\n".join(result_lines(result)))
    print(f"{tally([result])}.")
    return 0 if result.all_claims_hold else 1


def _simulate_figures(result) -> dict:
    """``simulate``'s figures: those of the run and, for a transport skill, those of the skill
    that follows its partner beside them (``<name>_timefree``)."""
    from compliant.plots.models import simulation_figures
    from compliant.results import ExperimentResult

    figures = simulation_figures(result)
    follower = result.data.get("timefree")
    if follower is not None:
        note = "The skill here is the time-free one, whose phase follows the partner's force."
        other = simulation_figures(ExperimentResult(result.name, {}, data=follower), note)
        figures.update({f"{key}_timefree": fig for key, fig in other.items()})
    return figures


def _simulation(args: argparse.Namespace, model):
    """The simulation ``simulate`` runs, as a function of no argument, after checking every
    option against the model's kind (SEDS or LPV-DS, TP-GMM, or a full-pose skill)."""
    from compliant.models import STABLE_DS, TPGMM, TPHSMM
    from compliant.skills import is_pose_skill

    if is_pose_skill(model):
        return _pose_job(args, model)
    if isinstance(model, TPHSMM):
        # The HSMM's activation does not follow a partner in closed loop (TransportSkill).
        instead = (
            "fit tpgmm --fields t,x,quat instead: simulate runs it as a full-pose skill, its "
            "orientation tracked"
            if getattr(model, "manifold_", None) is not None and model.manifold_.quaternion_blocks
            else "fit tpgmm instead: its simulate runs the time-driven MI and the skill that "
            "follows its partner"
        )
        raise ValueError(
            f"MODEL: {args.path!r} holds a TPHSMM, whose activation does not follow a partner "
            f"in closed loop, so it is not runnable on the simulator; {instead}"
        )
    if isinstance(model, STABLE_DS):
        return _seds_job(args, model)
    if isinstance(model, TPGMM):
        return _transport_job(args, model)
    raise ValueError(
        "MODEL: simulate runs a SEDS or LPV-DS (+ stiffness), a TP-GMM, a full-pose GMM "
        f"(fit gmm --fields t,x,quat) or a QuaternionDMP skill; {args.path!r} holds a "
        f"{type(model).__name__}"
        + (" without orientation" if type(model).__name__ == "GMM" else "")
    )


def _pose_job(args: argparse.Namespace, model):
    """``skills.run_pose_on_arm`` with simulate's options, checked: --robot, --tank, --quick
    and, for a TP-GMM, --start-pose and --goal-pose."""
    from compliant import skills
    from compliant.models import TPGMM
    from compliant.sim.user_arm import TASK_DOF, load_arm

    others = ("impulse", "impulse_duration", "start", "duration", "stiffness", "partner")
    others += ("orientation",)
    poses = () if isinstance(model, TPGMM) else tuple(POSE_OPTIONS)
    for option in (*others, *poses):
        if getattr(args, option) is not None:
            flag = _SIMULATE_OPTIONS.get(option, f"--{option.replace('_', '-')}")
            raise ValueError(f"{flag}: not an option of a full-pose GMM or QuaternionDMP skill")
    load_arm(args.robot, argument="--robot", task_dof=TASK_DOF)
    start, goal = (vector(flag, getattr(args, o), 3) for o, flag in POSE_OPTIONS.items())
    return partial(
        skills.run_pose_on_arm,
        model,
        quick=args.quick,
        robot=args.robot,
        tank=args.tank == "on",
        start=start,
        goal=goal,
    )


def _seds_job(args: argparse.Namespace, model):
    """``skills.run_seds_on_arm`` with simulate's SEDS options, checked (an LPV-DS runs the
    same skill: the same gate, A_k, target and Eq. 16 covariances)."""
    from compliant import skills
    from compliant.sim.user_arm import TASK_DOF, load_arm

    for option in ("start_pose", "goal_pose", "partner"):
        if getattr(args, option) is not None:
            raise ValueError(
                f"{_SIMULATE_OPTIONS[option]}: an option of a TP-GMM skill, not of SEDS"
            )
    # A user's MJCF checked before the run, with the joints the Cartesian impedance needs.
    load_arm(args.robot, argument="--robot", task_dof=TASK_DOF)
    impulse = _impulse(args.impulse, args.impulse_duration)
    start = vector("--start", args.start, 3)
    _check_duration(args.duration)
    smap = stiffness_map(args.stiffness)
    orientation = None
    if args.orientation is not None:
        from compliant.policies.seds_orientation import SedsOrientation

        gmm = loaded("--orientation", skills.load_model, args.orientation)
        orientation = SedsOrientation(gmm)  # checked before the run
    return partial(
        skills.run_seds_on_arm,
        model,
        smap,
        start=start,
        impulse=impulse,
        duration=args.duration,
        quick=args.quick,
        robot=args.robot,
        tank=args.tank == "on",
        orientation=orientation,
    )


def _transport_job(args: argparse.Namespace, model):
    """``skills.run_tpgmm_on_arm`` with simulate's transport options, checked."""
    from compliant import skills

    if args.robot != "lwr4":
        raise ValueError(
            f"--robot: the transport scene is built around the LWR4+; {args.robot!r} runs "
            "SEDS skills only"
        )
    for option in ("impulse", "start", "stiffness", "duration", "impulse_duration", "orientation"):
        if getattr(args, option) is not None:
            raise ValueError(
                f"--{option.replace('_', '-')}: an option of a SEDS skill, not of a TP-GMM"
            )
    start_pose, goal_pose = object_poses(args)
    partner, stiffness = _partner(args.partner)
    return partial(
        skills.run_tpgmm_on_arm,
        model,
        start_pose,
        goal_pose,
        quick=args.quick,
        partner=partner,
        partner_stiffness=stiffness,
        tank=args.tank == "on",
    )


def _impulse(text: str | None, duration: float | None):
    from compliant.skills import DEFAULT_IMPULSE_DURATION, Impulse

    if text is None:
        if duration is not None:
            raise ValueError("--impulse-duration: given without --impulse")
        return None
    force, at, when = text.partition("@")
    if not at:
        raise ValueError(f"--impulse: expected FX,FY,FZ@T (force [N] at time [s]), got {text!r}")
    f = vector("--impulse", force, 3)
    try:
        t = float(when)
    except ValueError:
        t = float("nan")
    if not (np.isfinite(t) and t >= 0):
        raise ValueError(f"--impulse: expected a time T ≥ 0 [s] after '@', got {when!r}")
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"--impulse-duration: expected a positive time [s], got {duration!r}")
    return Impulse(f, t, DEFAULT_IMPULSE_DURATION if duration is None else duration)


def _check_duration(duration: float | None) -> None:
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"--duration: expected a positive time [s], got {duration!r}")
    if duration is not None and duration > MAX_SIMULATE_DURATION:
        raise ValueError(
            f"--duration: at most {MAX_SIMULATE_DURATION:g} s (300 000 ticks at 1 kHz, about "
            f"2 minutes and 0.3 GB here; split a longer run), got {duration:g}"
        )


def _partner(text: str | None):
    """``--partner pace=1.4,pause=2,back=0.05,stiffness=1200`` → (a transport ``Variation`` or
    None, the partner's grip stiffness [N/m] or None); (None, None) without it."""
    if text is None:
        return None, None
    from compliant.sim.transport import Variation

    fields = {}
    for item in text.split(","):
        key, value = _partner_key(item, text)
        if key in fields:
            raise ValueError(f"--partner: {key} given twice in {text!r}")
        fields[key] = (PARTNER_KEYS[key][0], _partner_number(key, value))
    stiffness = fields.pop("stiffness", (None, None))[1]
    return (Variation(**dict(fields.values())) if fields else None), stiffness


def _partner_key(item: str, text: str) -> tuple[str, str]:
    """One ``key=value`` item of ``--partner`` (all of it ``text``): its known key and value."""
    key, eq, value = (part.strip() for part in item.partition("="))
    if not eq or key not in PARTNER_KEYS:
        expected = "comma-separated key=value items with keys " + ", ".join(
            f"{k} ({lo:g}–{hi:g}: {what})" for k, (_, lo, hi, what) in PARTNER_KEYS.items()
        )
        raise ValueError(f"--partner: expected {expected}; got {item.strip()!r} in {text!r}")
    return key, value


def _partner_number(key: str, value: str) -> float:
    """The value of ``--partner``'s ``key``, checked against its range."""
    _, lo, hi, what = PARTNER_KEYS[key]
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not (np.isfinite(number) and lo <= number <= hi):
        raise ValueError(
            f"--partner: {key} is {what}; expected a number in [{lo:g}, {hi:g}], got {value!r}"
        )
    return number
