"""A user's SEDS + stiffness skill (report §2.4) run on a simulated arm and scored: what
:func:`compliant.skills.run_seds_on_arm` returns.

The DS reference is integrated from the start at the arm's 1 kHz
(:func:`compliant.policies.stiffness_skill.seds_reference`) and checked for reach; every tick
(:func:`arm_run`) the stiffness K(x) follows Σ̂_x (Eq. 16) at the measured flange position
through a :class:`~compliant.gains.StiffnessMap`
(:class:`~compliant.policies.stiffness.StiffnessPolicy`), and the Cartesian impedance law of
Eq. 21–22 (:func:`compliant.policies.stiffness_skill.impedance_controllers`) drives the arm.
With a learned orientation (``orientation``: a GMM on [x, q],
:class:`~compliant.policies.seds_orientation.SedsOrientation`) the law also tracks q̄(x_d) with
ω_d and K_R(x_d) precomputed along the reference (:func:`orientation_ticks`), and the free run's
orientation error to q̄(x_d) is scored and claimed (:func:`orientation_scores`).
A push (:class:`Impulse`) repeats the run beside the free one; with a learned orientation the
pushed run's orientation error is scored too — its peak from the push on, its deviation from
the free run, what it recovered to — and claimed (:func:`pushed_orientation_scores`). The
result carries the metrics, the claims (the flange reaches the target, free and pushed, and
follows the learned orientation, free and pushed; void when a run failed) and the summary.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from compliant.checks import as_float_array, check_positive
from compliant.gains.passivity import impedance_energy_excess, largest_rise
from compliant.gains.stiffness import StiffnessMap
from compliant.models import LPVDS, SEDS, STABLE_DS
from compliant.models.info import info_array, info_paths
from compliant.policies.stiffness_skill import (
    SETTLE_DISTANCE,
    impedance_controllers,
    seds_reference,
)
from compliant.results import Claim, ExperimentResult, failure_sentence, void_claims

#: The report's arm stiffness settings (§2.4): s ∈ [50, 300] N/m, σ rescaled into [1, 4].
DEFAULT_STIFFNESS = (50.0, 300.0, 1.0, 4.0)
#: The flange must end this close to the model's target for the run to count as reaching it.
GOAL_TOLERANCE = 0.005  # m
#: Points of the reference checked for reachability (inverse kinematics, tool down).
N_REACH_CHECKS = 12
#: Steps per timing window of the loop (the fastest window is reported, as in arm_stiffness).
TIMING_WINDOW = 250
#: Duration of a push given without one [s] (the report's 5 ms collision).
DEFAULT_IMPULSE_DURATION = 0.005
#: The arms a SEDS skill runs on, by their :class:`~compliant.sim.MujocoArm` class method: the
#: name and the :class:`~compliant.control.CartesianImpedance` wrist gains that suit it (the
#: WAM's wrist is far lighter and weaker than the LWR4+'s; see ``assets/wam7.xml``).
ROBOTS = {
    "lwr4": ("KUKA LWR4+", {}),
    "wam": ("Barrett WAM", {"rotational_stiffness": 2.0, "rotational_damping": 0.05}),
}
#: What a run's record holds besides its path, in the order the metrics list it.
RUN_KEYS = (
    "saturated_steps",
    "refused_commands",
    "longest_saturation_s",
    "joint_limit_excess_rad",
    "mujoco_warnings",
    "energy_excess_J",
)


@dataclass(frozen=True)
class Impulse:
    """A push on the flange: force [N] (base frame) from ``time`` [s] for ``duration`` [s]."""

    force: np.ndarray
    time: float
    duration: float = DEFAULT_IMPULSE_DURATION

    def __post_init__(self):
        force = as_float_array("impulse", self.force, shape=(3,))
        object.__setattr__(self, "force", force)
        check_positive("impulse", self.time, allow_zero=True)
        check_positive("impulse_duration", self.duration)


@dataclass
class _Skill:
    """One SEDS skill laid out on an arm: what its runs share."""

    seds: SEDS
    smap: StiffnessMap
    start: np.ndarray
    start_from: str
    arm: Any
    robot_name: str
    held: str
    X_ref: np.ndarray
    settled: float | None
    t: np.ndarray
    policy: Any = None


def seds_start(seds: SEDS, start, argument: str) -> tuple[np.ndarray, str]:
    """Where a SEDS skill starts (3,) [m] — ``start`` if given (checked, named ``argument``),
    else the first demonstration's start that ``fit`` recorded — and, in words, which."""
    if start is not None:
        return as_float_array(argument, start, shape=(3,)), "given"
    starts = info_array(seds, "starts", (None, 3))
    if starts is None or len(starts) == 0:
        raise ValueError(
            f"{argument}: the model file records no demonstration start; give one x,y,z [m]"
        )
    return starts[0], "the first demonstration's start"


def run_seds_skill(
    seds,
    smap=None,
    start=None,
    impulse=None,
    duration=None,
    quick=False,
    robot="lwr4",
    tank=False,
    orientation=None,
) -> ExperimentResult:
    """The run of :func:`compliant.skills.run_seds_on_arm` (its parameters, result and errors);
    ``orientation`` a GMM on [x, quat] or a
    :class:`~compliant.policies.seds_orientation.SedsOrientation` (whose controls it obeys)."""
    smap, start, start_from, duration = _checked(seds, smap, start, impulse, duration, tank)
    tool = _tool(orientation)
    arm, robot_name, wrist_gains, orientation, held = arm_for(robot)
    X_ref, settled = seds_reference(seds, smap, start, arm.dt, quick, duration, impulse)
    rot = None
    if tool is not None:
        from compliant.manifolds import quat_to_matrix

        rot = orientation_ticks(tool, X_ref, arm.dt, robot)
        orientation, held = quat_to_matrix(rot["quat_d"][0]), "at its learned orientation"
    t = arm.dt * np.arange(len(X_ref))
    if impulse is not None and impulse.time + impulse.duration > t[-1]:
        raise ValueError(
            f"impulse: the push at t = {impulse.time:g} s for {impulse.duration * 1e3:g} ms ends "
            f"after the run ({t[-1]:.2f} s); push earlier or give a longer duration"
        )
    skill = _Skill(seds, smap, start, start_from, arm, robot_name, held, X_ref, settled, t)
    q0 = start_configuration(skill, orientation)
    from compliant.policies.stiffness import StiffnessPolicy

    skill.policy = StiffnessPolicy.calibrate(seds, smap, X_ref)
    floors = (smap.s_min, None if rot is None else rot["rotational_floor"]) if tank else (None,) * 2
    make, tanks = impedance_controllers(arm, orientation, q0, wrist_gains, *floors)
    free = arm_run(arm, make, skill.policy, X_ref, None, q0, rot)
    metrics, data, claims = _free_scores(skill, free)
    if rot is not None:
        claims = claims + orientation_scores(tool, rot, free, metrics, data)
    windows = free["windows"]
    if impulse is not None:
        pushed = arm_run(arm, make, skill.policy, X_ref, impulse, q0, rot)
        windows = np.concatenate([windows, pushed["windows"]])
        claims = _pushed_scores(skill, impulse, free, pushed, metrics, data, claims)
        if rot is not None:
            claims = claims + pushed_orientation_scores(
                rot, impulse, skill.t, free, pushed, metrics, data
            )
    claims = void_claims(claims, free["failure"], "the free run")
    if tank:
        metrics["tank"] = tank_metrics(tanks, impulse is not None)
    per_step = float(np.nanmin(windows)) if np.isfinite(windows).any() else float("nan")
    metrics["control_us_per_step"] = per_step * 1e6
    metrics["realtime_factor"] = arm.dt / per_step if per_step > 0 else float("nan")
    metrics["settings"] = _settings(skill, robot)
    summary = _summary(skill, impulse, metrics)
    if tool is not None:
        summary += _orientation_summary(tool, metrics)
    return ExperimentResult("simulate", metrics, claims=claims, data=data, summary=summary)


def _orientation_summary(tool, metrics: dict) -> str:
    """The summary's sentences on a learned orientation, free and, if pushed, pushed."""
    m = metrics["orientation"]
    text = (
        f" The tool's orientation is learned as a function of position: q̄(x_d) and K_R = "
        f"{tool.rmap!r}(Σ_q(x_d)) by GMR of a GMM on [x, q] (K = {len(tool.gmm.priors_)}); "
        f"the flange turned {m['reference_turn_deg']:.1f}° with it, "
        f"{m['orientation_error_max_deg']:.2f}° off at most."
    )
    p = metrics.get("impulse", {}).get("orientation")
    if p is not None:
        text += (
            f" Pushed, the flange's orientation error peaked at "
            f"{p['orientation_error_peak_deg']:.2f}° "
            f"(t = {p['orientation_error_peak_time_s']:.3f} s; "
            f"{p['orientation_peak_deviation_deg']:.2f}° from the free run) and ended "
            f"{p['orientation_error_final_deg']:.3f}° off."
        )
    return text


def _tool(orientation):
    """``orientation`` as a :class:`~compliant.policies.seds_orientation.SedsOrientation`
    (None stays None)."""
    if orientation is None:
        return None
    from compliant.policies.seds_orientation import SedsOrientation

    return orientation if isinstance(orientation, SedsOrientation) else SedsOrientation(orientation)


def orientation_ticks(tool, X_ref, dt: float, robot) -> dict:
    """The per-tick orientation commands of ``tool`` along ``X_ref``: ``quat_d``, ``omega_d``,
    ``K_R`` (× the arm's wrist factor, :data:`compliant.sim.pose_tracking.WRISTS`) and
    ``D_R`` = 2√(K_R I_R); with the learned ``quat`` the run is scored against, and the
    ``rotational_floor`` [N·m/rad] a tank falls back to (the map's s_min × the factor)."""
    from compliant.sim.pose_tracking import _sqrt_psd, wrist

    factor, inertia = wrist(robot)
    rot = tool.reference(X_ref, dt)
    rot["K_R"] = factor * rot["K_R"]
    rot["D_R"] = 2.0 * _sqrt_psd(rot["K_R"] * inertia)
    rot["rotational_floor"] = factor * tool.rmap.s_min
    return rot


def orientation_scores(tool, rot, free, metrics, data) -> list:
    """The free run's orientation against the learned q̄(x_d), into ``metrics`` and ``data``;
    its claim (the flange follows it within
    :data:`~compliant.sim.pose_tracking.ORIENTATION_BOUND`)."""
    from compliant.manifolds import UnitQuaternion, quat_from_matrix
    from compliant.sim.pose_tracking import ORIENTATION_BOUND

    quat = quat_from_matrix(free["R"])
    err = np.linalg.norm(UnitQuaternion().log(rot["quat"], quat), axis=1)
    s = np.linalg.eigvalsh(rot["K_R"])
    S3 = UnitQuaternion()
    turn = np.linalg.norm(S3.log(rot["quat"][0], rot["quat"][-1]))
    metrics["orientation"] = {
        "orientation_error_max_deg": float(np.degrees(err.max())),
        "orientation_error_rms_deg": float(np.degrees(np.sqrt(np.mean(err**2)))),
        "orientation_error_final_deg": float(np.degrees(err[-1])),
        "reference_turn_deg": float(np.degrees(turn)),
        "rotational_stiffness_eigenvalue_range_N_m_per_rad": [float(s.min()), float(s.max())],
        "hold": tool.hold,
        "rotational_stiffness": tool.rotational_stiffness,
        "rotational_stiffness_map": repr(tool.rmap),
    }
    data.update(  # what compliant.plots.orientation.pose_run_figures reads, beside the SEDS's
        orientation_error=err,
        rotational_stiffness_eigenvalues=s,
        rotation_vector=S3.log(rot["quat"][0], quat),
        rotation_vector_d=S3.log(rot["quat"][0], rot["quat"]),
        orientation_bound=ORIENTATION_BOUND,
    )
    m = metrics["orientation"]
    return [
        Claim(
            "the flange follows the learned orientation q̄(x_d) "
            f"(error ≤ {np.degrees(ORIENTATION_BOUND):g}° along the run)",
            f"{m['orientation_error_max_deg']:.2f}° at most, turn {m['reference_turn_deg']:.1f}°",
            bool(err.max() <= ORIENTATION_BOUND),
        )
    ]


def pushed_orientation_scores(rot, impulse: Impulse, t, free, pushed, metrics, data) -> list:
    """The pushed run's orientation against the learned q̄(x_d) — the free run's reference: a
    push does not turn it — into ``metrics["impulse"]["orientation"]`` and ``data``; its claim
    (the pushed flange follows q̄(x_d) within
    :data:`~compliant.sim.pose_tracking.ORIENTATION_BOUND` along the whole run), void when the
    pushed run failed.

    From the push's start on: the largest error and when (``orientation_error_peak_deg``,
    ``orientation_error_peak_time_s``), the largest rotation between the pushed and the free
    flange (``orientation_peak_deviation_deg``, the push's own effect) and the error the
    pushed run recovered to at its end (``orientation_error_final_deg``), all [deg] and [s].
    """
    from compliant.manifolds import UnitQuaternion, quat_from_matrix
    from compliant.sim.pose_tracking import ORIENTATION_BOUND

    S3 = UnitQuaternion()
    quat, quat_free = quat_from_matrix(pushed["R"]), quat_from_matrix(free["R"])
    err = np.linalg.norm(S3.log(rot["quat"], quat), axis=1)
    dev = np.linalg.norm(S3.log(quat_free, quat), axis=1)
    i0 = min(round(impulse.time / (t[1] - t[0])), len(t) - 1)
    m = metrics["impulse"]["orientation"] = {
        "orientation_error_max_deg": float(np.degrees(err.max())),
        "orientation_error_peak_deg": float(np.degrees(err[i0:].max())),
        "orientation_error_peak_time_s": float(t[i0 + int(np.argmax(err[i0:]))]),
        "orientation_peak_deviation_deg": float(np.degrees(dev[i0:].max())),
        "orientation_peak_deviation_time_s": float(t[i0 + int(np.argmax(dev[i0:]))]),
        "orientation_error_final_deg": float(np.degrees(err[-1])),
    }
    data["orientation_error_impulse"] = err
    claim = Claim(
        "after the push the flange still follows the learned orientation q̄(x_d) "
        f"(error ≤ {np.degrees(ORIENTATION_BOUND):g}° along the pushed run)",
        f"{m['orientation_error_max_deg']:.2f}° at most; from the push on "
        f"{m['orientation_error_peak_deg']:.2f}° at t = {m['orientation_error_peak_time_s']:.3f} s "
        f"({m['orientation_peak_deviation_deg']:.2f}° from the free run), "
        f"{m['orientation_error_final_deg']:.3f}° at the end",
        bool(err.max() <= ORIENTATION_BOUND),
    )
    return void_claims([claim], pushed["failure"], "the pushed run")


def _checked(seds, smap, start, impulse, duration, tank):
    """The arguments of :func:`run_seds_skill` checked: the map (the report's by default),
    the start and where it came from, the duration."""
    if not isinstance(seds, STABLE_DS) or not hasattr(seds, "A_"):
        raise ValueError(f"seds: expected a fitted SEDS or LPVDS, got {seds!r}")
    d = seds.n_features_in_
    if d != 3:
        raise ValueError(
            f"MODEL: the arm needs a 3-D SEDS (flange positions in the arm's base frame [m]); "
            f"this one is {d}-D"
        )
    smap = StiffnessMap(*DEFAULT_STIFFNESS) if smap is None else smap
    if not isinstance(smap, StiffnessMap):
        raise ValueError(f"smap: expected a StiffnessMap, got {type(smap).__name__}")
    start, start_from = seds_start(seds, start, "start")
    if duration is not None:
        duration = check_positive("duration", duration)
    if impulse is not None and not isinstance(impulse, Impulse):
        raise ValueError(f"impulse: expected an Impulse, got {type(impulse).__name__}")
    if not isinstance(tank, bool):
        raise ValueError(f"tank: expected True or False, got {tank!r}")
    return smap, start, start_from, duration


def start_configuration(skill: _Skill, orientation) -> np.ndarray:
    """The joints at rest at the skill's start (home when the start is the home flange), after
    checking that the reference and the target are in reach at ``orientation``."""
    arm, X_ref, t = skill.arm, skill.X_ref, skill.t
    reach = dict(robot=skill.robot_name, rotation=orientation, held=skill.held)
    home_x = arm.forward_kinematics(arm.home)[0]
    if np.linalg.norm(skill.start - home_x) < 1e-6:
        q0 = arm.home.copy()
    else:
        q0 = reachable(arm, skill.start[None], arm.home, "start", **reach)[0]
    check_idx = np.linspace(0, len(X_ref) - 1, N_REACH_CHECKS).round().astype(int)
    reachable(arm, X_ref[check_idx], q0, "MODEL", times=t[check_idx], **reach)
    target = skill.seds.target_
    if np.linalg.norm(X_ref[-1] - target) > SETTLE_DISTANCE:
        reachable(arm, target[None], q0, "MODEL: the model's target", **reach)
    return q0


def reachable(
    arm,
    points: np.ndarray,
    q0: np.ndarray,
    what: str,
    times=None,
    robot: str = "LWR4+",
    rotation=None,
    held: str = "with the tool pointing down",
) -> np.ndarray:
    """Configurations reaching each point at ``rotation`` (default the tool down), seeded one
    from the last; ``held`` says how the tool is held, for the error."""
    from compliant.sim.arm import TOOL_DOWN

    rotation = TOOL_DOWN if rotation is None else rotation
    qs, q = [], q0
    home = np.round(arm.forward_kinematics(arm.home)[0], 3).tolist()
    for i, p in enumerate(points):
        try:
            q = arm.inverse_kinematics(p, rotation, q0=q, tol=1e-5)
        except ValueError as exc:
            when = "" if times is None else f" (reference at t = {times[i]:.2f} s)"
            raise ValueError(
                f"{what}: {np.round(p, 4).tolist()} m{when} is not reachable by the {robot} "
                f"flange {held}; positions are in the arm's base frame "
                f"[m], the home flange is at {home} ({exc})"
            ) from exc
        qs.append(q)
    return np.array(qs)


def arm_for(robot):
    """The arm ``robot`` names, its display name, wrist gains, the flange orientation held and
    how that orientation reads in a sentence."""
    from compliant.sim.arm import TOOL_DOWN
    from compliant.sim.user_arm import TASK_DOF, load_arm

    if isinstance(robot, str) and robot in ROBOTS:
        name, gains = ROBOTS[robot]
        return load_arm(robot), name, gains, TOOL_DOWN, "with the tool pointing down"
    arm = load_arm(robot, argument="robot", task_dof=TASK_DOF)
    # A user's flange frame has its own convention: hold the orientation it has at home.
    rotation = arm.forward_kinematics(arm.home)[1]
    name = f"arm {Path(os.fspath(robot)).name}"
    return arm, name, {}, rotation, "with the tool at its home orientation"


def arm_run(arm, ctrl_factory, policy, X_ref, impulse: Impulse | None, q0, rot=None):
    """One run at rest from ``q0`` following the reference; flange positions and rotations,
    timing, why the run failed (:func:`run_failure`), and the largest energy the translational
    impedance element created (:func:`~compliant.gains.passivity.impedance_energy_excess`;
    what a tank paid for the Coriolis term counts as the element's work). ``rot``: per-tick
    ``quat_d``, ``omega_d``, ``K_R``, ``D_R`` for the law (:func:`orientation_ticks`)."""
    arm.reset(q0)
    ctrl = ctrl_factory()
    dt = arm.dt
    n_steps = len(X_ref) - 1
    i_imp = round(impulse.time / dt) if impulse is not None else -1
    X = np.empty((n_steps + 1, 3))
    R = np.empty((n_steps + 1, 3, 3))
    F = np.zeros((n_steps, 3))  # the impedance element's force [N], K applied [N/m]
    K_applied = np.zeros((n_steps + 1, 3, 3))
    T = np.zeros(n_steps + 1)  # the tank's energy and what it paid for the Coriolis term [J]
    tank = getattr(ctrl, "tank", None)
    windows = []
    fk, torque, step = arm.forward_kinematics, ctrl.torque, arm.step
    tic = time.perf_counter()
    for i in range(n_steps):
        if i == i_imp:
            arm.apply_wrench("flange", impulse.force, impulse.duration)
        q, qd = arm.q, arm.qd
        x, R[i] = fk(q, "flange")
        # The reference does not depend on the arm (precomputed); K and D at the measured x.
        v_d, K, D = policy(X_ref[i], x)
        if rot is None:
            step(torque(q, qd, X_ref[i], v_d, K, D))
        else:
            kw = {key: rot[key][i] for key in ("quat_d", "omega_d", "K_R", "D_R")}
            step(torque(q, qd, X_ref[i], v_d, K, D, **kw))
        X[i] = x
        F[i] = ctrl.last_wrench[:3]
        if tank is None:
            K_applied[i] = K
        else:
            K_applied[i], T[i] = ctrl.last_stiffness, tank.energy + tank.energy_extra
        if (i + 1) % TIMING_WINDOW == 0:
            toc = time.perf_counter()
            windows.append((toc - tic) / TIMING_WINDOW)
            tic = toc
    X[n_steps], R[n_steps] = fk(arm.q, "flange")
    K_applied[n_steps], T[n_steps] = K_applied[n_steps - 1], T[n_steps - 1]
    record = _run_record(arm, ctrl, X, X_ref, F, K_applied, None if tank is None else T, windows)
    record["R"] = R
    return record


def _run_record(arm, ctrl, X, X_ref, F, K_applied, T, windows) -> dict:
    """What :func:`arm_run` returns, from its traces and the arm's report."""
    report = arm.report()
    deviation = float(np.linalg.norm(X - X_ref, axis=1).max())
    excess = impedance_energy_excess(X - X_ref, F, K_applied, T)
    return {
        "x": X,
        "energy_excess_J": largest_rise(excess),
        "windows": np.array(windows) if windows else np.array([np.nan]),
        "saturated_steps": int(report["saturated_steps"]),
        "refused_commands": int(report["refused_commands"] + ctrl.n_refused),
        "longest_saturation_s": float(report["longest_saturation_s"]),
        "joint_limit_excess_rad": float(report["joint_limit_excess_rad"]),
        "mujoco_warnings": report["mujoco_warnings"],
        "failure": run_failure(arm, deviation, ctrl.n_refused),
    }


def run_failure(arm, deviation_m: float, controller_refused: int = 0, limits=None) -> list[str]:
    """Why a run on ``arm`` failed (:mod:`compliant.sim.failure`); empty if it did not.

    The arm's own verdict (:meth:`~compliant.sim.MujocoArm.failure_reasons`: non-finite
    state, MuJoCo warnings, joint limits, torque saturation, refused commands), the hand's
    largest distance ``deviation_m`` [m] from its reference, and the commands the controller
    refused. A push given by ``--impulse`` is the experiment's input, not a measured contact
    force, so it is not compared with ``limits.max_force_N``.
    """
    from compliant.sim.failure import DEFAULT_LIMITS, failure_reasons

    limits = DEFAULT_LIMITS if limits is None else limits
    reasons = arm.failure_reasons(limits)
    reasons += ["the flange " + r for r in failure_reasons(limits, deviation_m=deviation_m)]
    if controller_refused:
        reasons.append(
            f"the controller refused {controller_refused} non-finite commands (it held instead)"
        )
    return reasons


def _verdict(run: dict) -> dict:
    """A run's record as its metrics list it: the counters, the energy excess and the failure."""
    out = {key: run[key] for key in RUN_KEYS}
    out.update(diverged=bool(run["failure"]), failure=list(run["failure"]))
    return out


def _free_scores(skill: _Skill, free: dict):
    """The free run's metrics, figure data and claim."""
    X_ref, target, t = skill.X_ref, skill.seds.target_, skill.t
    err = np.linalg.norm(free["x"] - X_ref, axis=1)
    _, K, _ = skill.policy.batch(X_ref, free["x"])
    s = np.linalg.eigvalsh(K)
    metrics: dict[str, Any] = {
        "final_error_m": float(np.linalg.norm(free["x"][-1] - target)),
        "final_tracking_error_m": float(err[-1]),
        "tracking_error_rms_m": float(np.sqrt(np.mean(err**2))),
        "tracking_error_max_m": float(err.max()),
        "reference_final_error_m": float(np.linalg.norm(X_ref[-1] - target)),
        "stiffness_eigenvalue_range_N_per_m": [float(s.min()), float(s.max())],
        **_verdict(free),
    }
    data: dict[str, Any] = {
        "t": t,
        "x_d": X_ref,
        "x": free["x"],
        "tracking_error": err,
        "stiffness_eigenvalues": s,
        "target": target.copy(),
        "start": np.array(skill.start, dtype=float),
        "demo_paths": info_paths(skill.seds, 3),
    }
    claim = Claim(
        f"the flange reaches the model's target (final error ≤ {GOAL_TOLERANCE * 1e3:g} mm)",
        f"{metrics['final_error_m'] * 1e3:.3f} mm after {t[-1]:.2f} s",
        bool(metrics["final_error_m"] <= GOAL_TOLERANCE),
    )
    return metrics, data, [claim]


def _pushed_scores(skill: _Skill, impulse: Impulse, free, pushed, metrics, data, claims):
    """The pushed run against the free one, into ``metrics`` and ``data``; the claims with the
    pushed run's (void when that run failed; the free run's failure voids both later)."""
    from compliant.policies.stiffness import acceleration

    dt, t, target = skill.arm.dt, skill.t, skill.seds.target_
    i0 = round(impulse.time / dt)
    i1 = i0 + round(impulse.duration / dt)
    dev = np.linalg.norm(pushed["x"] - free["x"], axis=1)
    da = np.linalg.norm(acceleration(pushed["x"], dt) - acceleration(free["x"], dt), axis=1)
    after = da[i1:] if i1 < len(da) else da[-1:]
    m = metrics["impulse"] = {
        "force_N": impulse.force.tolist(),
        "time_s": float(impulse.time),
        "duration_s": float(impulse.duration),
        "peak_deviation_m": float(dev[i0:].max()),
        "peak_deviation_time_s": float(t[i0 + int(np.argmax(dev[i0:]))]),
        "peak_acceleration_mps2": float(after.max()),
        "final_error_m": float(np.linalg.norm(pushed["x"][-1] - target)),
        **_verdict(pushed),
    }
    data.update(
        x_impulse=pushed["x"],
        deviation=dev,
        impulse=(float(impulse.time), float(impulse.time + impulse.duration)),
        impulse_force=impulse.force.copy(),
    )
    claim = Claim(
        "after the push the flange still reaches the target "
        f"(final error ≤ {GOAL_TOLERANCE * 1e3:g} mm)",
        f"{m['final_error_m'] * 1e3:.3f} mm; peak deviation "
        f"{m['peak_deviation_m'] * 1e3:.2f} mm from the free run",
        bool(m["final_error_m"] <= GOAL_TOLERANCE),
    )
    metrics["failure"] = [f"free run: {r}" for r in free["failure"]] + [
        f"pushed run: {r}" for r in pushed["failure"]
    ]
    metrics["diverged"] = bool(metrics["failure"])
    return claims + void_claims([claim], pushed["failure"], "the pushed run")


def tank_metrics(tanks, pushed: bool) -> dict:
    """What each run's energy tank did (``run_seds_on_arm(tank=True)``), [J] and ticks."""
    first = tanks[0]
    out = {
        "energy_min_J": first.energy_min,
        "energy_max_J": first.energy_max,
        "energy_initial_J": first.energy_initial,
        "stiffness_floor_N_per_m": float(first.stiffness_floor[0, 0]),
    }
    if first.rotational_stiffness_floor is not None:  # a learned orientation's K_R is paid too
        out["rotational_stiffness_floor_Nm_per_rad"] = float(first.rotational_stiffness_floor[0, 0])
    for name, t in zip(("free", "pushed") if pushed else ("free",), tanks, strict=True):
        out[name] = t.record()
    return out


def _settings(skill: _Skill, robot) -> dict:
    seds = skill.seds
    return {
        "robot": os.fspath(robot),
        "start_m": [float(v) for v in skill.start],
        "start_from": skill.start_from,
        "target_m": seds.target_.tolist(),
        "duration_s": float(skill.t[-1]),
        "reference_settle_time_s": skill.settled,
        "dt_s": skill.arm.dt,
        "sigma_range_m": list(skill.policy.sigma_range),
        "stiffness_map": repr(skill.smap),
        "n_components": len(seds.priors_),
        "source": str((getattr(seds, "info", None) or {}).get("source", "")),
    }


def rate(dt: float) -> str:
    """The control rate of a time step [s], as a sentence says it: "1 kHz", "500 Hz"."""
    hz = 1.0 / dt
    return f"{hz / 1e3:g} kHz" if hz >= 1e3 else f"{hz:.4g} Hz"


def _summary(skill: _Skill, impulse: Impulse | None, metrics: dict) -> str:
    smap, seds, start = skill.smap, skill.seds, skill.start
    push = (
        ""
        if impulse is None
        else f" A {np.linalg.norm(impulse.force):g} N push for {impulse.duration * 1e3:g} ms at "
        f"t = {impulse.time:g} s is compared with the free run."
    )
    if "tank" in metrics:
        m = metrics["tank"]
        push += (
            f" Every stiffness change is paid from an energy tank (floor {smap.s_min:g} N/m, "
            f"{m['energy_min_J']:g} J to {m['energy_max_J']:g} J); it refused "
            f"{m['free']['refused_ticks']} of {len(skill.X_ref) - 1} ticks of the free run."
        )
    return (
        f"A {'LPV-DS' if isinstance(seds, LPVDS) else 'SEDS'} + stiffness skill "
        f"(K = {len(seds.priors_)}) on the simulated {skill.robot_name} "
        f"at {rate(skill.arm.dt)} from {np.round(start, 3).tolist()} m ({skill.start_from}) to "
        f"the target {np.round(seds.target_, 3).tolist()} m, tool held "
        f"{skill.held.removeprefix('with the tool ')}; K(x) from Σ̂_x at the measured flange "
        f"position through {smap!r} (σ rescaled along the reference), D with eigenvalues 2√s."
        f"{push}" + failure_sentence(metrics["failure"])
    )
