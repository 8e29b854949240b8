"""A user's full-pose skill (issue 22 §4) run on a simulated arm and scored: what
:func:`compliant.skills.run_pose_on_arm` returns (``compliant simulate`` on a full-pose file).

Two kinds of model file become a :class:`~compliant.sim.pose_tracking.PoseReference`, which
:func:`~compliant.sim.pose_tracking.track_pose` plays on the arm at its 1 kHz:

* **A full-pose GMM on time** (``fit gmm --fields t,x,quat``, R¹ × R³ × S³): GMR on t gives
  the position x̄(t), the orientation q̄(t) on S³ and their covariance Σ̂(t) in the tangent
  space at [x̄, q̄] ([x m, θ rad], :class:`~compliant.models.GMR`), on the arm's tick grid over
  the components' time span (μ_t ± √3 σ_t: a time bin of uniform samples). The stiffness
  follows that covariance along the path (:func:`~compliant.gains.stiffness.pose_stiffness`):
  K(t) from the position block through the SEDS skill's map (Eq. 17–20, s ∈ [50, 300] N/m,
  σ rescaled along the path onto [1, 4], :data:`~compliant.sim.seds_on_arm.DEFAULT_STIFFNESS`)
  — indexed by the reference's time, as the model is, where the SEDS skill reads Σ̂_x at the
  measured position — and K_R(t) from the orientation block through
  :class:`~compliant.gains.stiffness.RotationalStiffnessMap` (s ∈ [3, 20] N·m/rad, σ in rad
  on [1°, 10°], not rescaled: stiff about the axes the demonstrations agreed on). The damping
  is track_pose's: 2√K and 2√(K_R I_R). No angular acceleration is fed forward.
* **A QuaternionDMP** (``fit dmp --fields quat``): its rollout from its start to its goal (ω̇
  fed forward) is the orientation; it has no position, so the flange's position is **held**
  at the arm's home flange position. The file stores no rotational stiffness schedule (a
  :class:`~compliant.models.dmp.RotationalStiffnessSystem` is not saved with it), so the
  gains are constants: K = :data:`DMP_STIFFNESS`, K_R = :data:`DMP_ROTATIONAL_STIFFNESS`.

After the reference ends its last pose is held at rest for :data:`HOLD` seconds. With
``tank`` every tick's K and K_R go through an
:class:`~compliant.control.energy_tank.EnergyTank` that pays both (floors: the maps' lowest
stiffnesses, 50 N/m and 3 N·m/rad). The claims — the flange follows the reference's
orientation within :data:`ORIENTATION_BOUND` along the whole run, and ends within
:data:`~compliant.sim.seds_on_arm.GOAL_TOLERANCE` and :data:`FINAL_ORIENTATION_TOLERANCE` of
its last pose — do not hold when the run failed (NaN, MuJoCo warnings, joint limits, torque
saturation, a flange off its path by more than the stated limit).
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from typing import Any

import numpy as np

from compliant.checks import as_float_array
from compliant.gains.stiffness import RotationalStiffnessMap, StiffnessMap, pose_stiffness
from compliant.manifolds import UnitQuaternion, quat_to_matrix
from compliant.models import GMM, TPGMM, QuaternionDMP
from compliant.results import Claim, ExperimentResult, failure_sentence, void_claims

# The bound and the wrists live in pose_tracking, shared with seds_on_arm (which must not
# import this module back); export reads WRISTS here.
from compliant.sim.pose_tracking import (
    ORIENTATION_BOUND,
    WRISTS,
    pose_reference,
    track_pose,
    wrist,
)
from compliant.sim.seds_on_arm import (
    DEFAULT_STIFFNESS,
    GOAL_TOLERANCE,
    N_REACH_CHECKS,
    arm_for,
    rate,
    run_failure,
)

#: Orientation error at the end of the hold for the final-pose claim [rad] (2°).
FINAL_ORIENTATION_TOLERANCE = math.radians(2.0)
#: Seconds the last pose is held at rest after the reference (with ``quick``: the second).
HOLD = (1.0, 0.3)
#: A QuaternionDMP skill's constant gains: K [N/m] (the SEDS map's s_max) and K_R [N·m/rad]
#: (the rotational map's s_max).
DMP_STIFFNESS = DEFAULT_STIFFNESS[1]
DMP_ROTATIONAL_STIFFNESS = RotationalStiffnessMap().s_max
#: Tank bounds [J] and start (those of the SEDS skill's tank).
TANK_ENERGY = (0.01, 1.0, 0.01)
S3 = UnitQuaternion()


def is_pose_skill(model) -> bool:
    """Whether ``model`` is a full-pose skill this module runs: a QuaternionDMP, or a GMM or
    TP-GMM with a unit-quaternion block."""
    if isinstance(model, QuaternionDMP):
        return True
    return isinstance(model, GMM | TPGMM) and bool(model.manifold_.quaternion_blocks)


def run_pose_skill(
    model,
    quick=False,
    robot="lwr4",
    tank=False,
    start=None,
    goal=None,
    track_orientation=True,
    rotational_stiffness=None,
) -> ExperimentResult:
    """The run of :func:`compliant.skills.run_pose_on_arm` (its parameters, result, errors);
    ``track_orientation=False`` (hold the first orientation) and ``rotational_stiffness`` (a
    constant K_R [N·m/rad] instead of the learned one, its damping 2√(K_R I_R)) are controls."""
    if not isinstance(tank, bool):
        raise ValueError(f"tank: expected True or False, got {tank!r}")
    for name, value in (("start_pose", start), ("goal_pose", goal)):
        if value is not None and not isinstance(model, TPGMM):
            raise ValueError(f"{name}: a pose of a full-pose TP-GMM's frame, not of this skill")
    arm, robot_name, _, _, _ = arm_for(robot)
    if isinstance(model, QuaternionDMP):
        ref, skill = dmp_reference(model, arm)
    elif isinstance(model, GMM | TPGMM) and model.manifold_.quaternion_blocks:
        ref, skill = gmm_reference(
            tpgmm_product(model, start, goal) if isinstance(model, TPGMM) else model, arm.dt
        )
    else:
        raise ValueError(
            "MODEL: expected a full-pose GMM or TP-GMM (fit gmm|tpgmm --fields t,x,quat) or a "
            f"QuaternionDMP (fit dmp --fields quat), got a {type(model).__name__}"
        )
    factor, inertia = wrist(robot, WRISTS)  # read here at the call: a test replaces it
    ref = replace(ref, K_R=factor * ref.K_R)
    q0 = reach(arm, ref, robot_name)
    energy_tank = _tank(arm.dt, factor) if tank else None
    hold = HOLD[1] if quick else HOLD[0]
    if not track_orientation and rotational_stiffness is None:
        rotational_stiffness = ref.K_R[0]  # the law before issue 22 §4 had constant gains
    run = track_pose(
        arm,
        ref,
        tank=energy_tank,
        q0=q0,
        hold=hold,
        track_orientation=track_orientation,
        K_R=rotational_stiffness,
        rotational_inertia=inertia,
    )
    failure = run_failure(arm, float(run.position_error.max()))
    metrics, claims = scores(run, failure)
    skill.update(robot=os.fspath(robot), robot_name=robot_name, dt_s=arm.dt, hold_s=hold)
    skill.update(track_orientation=track_orientation, rotational_gain_factor=factor)
    skill.update(rotational_inertia_kg_m2=inertia)
    if rotational_stiffness is not None:
        skill["control_rotational_stiffness"] = np.asarray(rotational_stiffness).tolist()
    metrics["settings"] = skill
    if energy_tank is not None:
        metrics["tank"] = _tank_metrics(energy_tank)
    summary = _summary(skill, metrics)
    return ExperimentResult("simulate", metrics, claims=claims, data=_data(run), summary=summary)


# ----------------------------------------------------------------------- references
def _layout(gmm: GMM) -> tuple[int, list[int], list[int]]:
    """The ambient columns of t, x (3) and the quaternion (4) of a full-pose GMM, from its
    file's ``dims`` (``fit gmm``), else from a manifold R¹ × R³ × S³."""
    dims = (getattr(gmm, "info", None) or {}).get("dims")
    want = ["t", "x_0", "x_1", "x_2", "quat_w", "quat_x", "quat_y", "quat_z"]
    if isinstance(dims, list) and set(want) <= set(dims):
        cols = [dims.index(name) for name in want]
    elif gmm.manifold_.dim == 8 and not dims:
        cols = list(range(8))
    else:
        raise ValueError(
            "MODEL: a full-pose GMM runs on the arm as t → [x, quat]; its layout "
            f"{dims if dims else gmm.manifold_!r} has no t, x and quat (fit gmm --fields "
            "t,x,quat)"
        )
    M = gmm.manifold_
    qa = [a for a, _ in M.quaternion_blocks]
    if not any(a.start == cols[4] for a in qa) or M.tangent_index()[cols[0]] < 0:
        raise ValueError("MODEL: its quat columns are not its manifold's quaternion block")
    return cols[0], cols[1:4], cols[4:]


def gmm_reference(gmm: GMM, dt: float):
    """GMR on time of a full-pose GMM on the tick grid, with K(t) and K_R(t) from its
    covariance (module notes); the reference and the settings that say how it was made."""
    it, xcols, qcols = _layout(gmm)
    t0, t1 = time_span(gmm)
    t = t0 + dt * np.arange(round((t1 - t0) / dt) + 1)
    mean, cov = gmm.regress([it], xcols + qcols).predict(t[:, None])
    smap = StiffnessMap(*DEFAULT_STIFFNESS)
    rmap = RotationalStiffnessMap()
    gains = pose_stiffness(cov, smap, rmap, rescale_translation=True)
    ref = pose_reference(t - t0, mean[:, :3], mean[:, 3:], K=gains.K_trans, K_R=gains.K_rot)
    sigma_rot = np.sqrt(np.maximum(np.linalg.eigvalsh(cov[:, 3:, 3:]), 0.0))
    info = getattr(gmm, "info", None) or {}
    skill = {
        "skill": info.get("from", "GMM"),
        "n_components": len(gmm.priors_),
        "time_span_s": [t0, t1],
        "stiffness_map": repr(smap),
        "rotational_stiffness_map": repr(rmap),
        "orientation_sigma_range_deg": np.degrees([sigma_rot.min(), sigma_rot.max()]).tolist(),
        "source": str(info.get("source", "")),
    }
    if "frames" in info:
        skill["frames"] = info["frames"]
    return ref, skill


def time_span(gmm: GMM) -> tuple[float, float]:
    """The model time [s] the arm plays a full-pose GMM over: the components' μ_t ± √3 σ_t."""
    it = _layout(gmm)[0]
    ti = int(gmm.manifold_.tangent_index()[it])
    mu, sd = gmm.means_[:, it], np.sqrt(gmm.covariances_[:, ti, ti])
    return float((mu - math.sqrt(3) * sd).min()), float((mu + math.sqrt(3) * sd).max())


def pose_gains(cov, sigma_range, smap: StiffnessMap | None = None, rmap=None):
    """K (N, 3, 3) [N/m] and K_R (N, 3, 3) [N·m/rad] of GMR covariances (N, 6, 6) of [x, θ] at
    any time, as :func:`gmm_reference` maps them on its grid: the position σ rescaled by the
    grid's fixed range ``sigma_range`` (lo, hi) [m] (lo → σ_min, hi → σ_max; every σ to σ_min
    when hi ≤ lo, as :meth:`StiffnessMap.rescale`), the orientation σ [rad] as they are.

    On the grid's own covariances it is ``pose_stiffness(cov, smap, rmap,
    rescale_translation=True)`` (a test); off the grid (a time beyond the demonstrations) it is
    what a tick at that time computes, which ``compliant export``'s ``pose_gmm`` kind carries.
    """
    smap = StiffnessMap(*DEFAULT_STIFFNESS) if smap is None else smap
    rmap = RotationalStiffnessMap() if rmap is None else rmap
    cov = np.asarray(cov, dtype=float)
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    E, sigma, _ = smap.decompose(cov[:, :3, :3])
    lo, hi = (float(v) for v in sigma_range)
    if hi <= lo:
        scaled = np.full_like(sigma, smap.sigma_min)
    else:
        scaled = smap.sigma_min + (sigma - lo) * ((smap.sigma_max - smap.sigma_min) / (hi - lo))
    s = smap.eigenvalues(np.maximum(scaled, 0.0))
    K = (E * s[:, None, :]) @ np.swapaxes(E, 1, 2)
    return 0.5 * (K + np.swapaxes(K, 1, 2)), rmap(cov[:, 3:, 3:])


def frame_poses(tp: TPGMM, start, goal) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (rotation (3, 3), position (3,)) of each of a full-pose TP-GMM's frames: the first
    demonstration's (its ``first_demo_frames`` info) where not given; a given ``start`` (frame
    0) or ``goal`` (frame 1) pose x, y, yaw [m, m, rad] is R_z(yaw) at [x, y, z], z the
    recorded frame's height (0 without one). Errors name ``start_pose``/``goal_pose`` or
    ``MODEL``."""
    info = getattr(tp, "info", None) or {}
    recorded = info.get("first_demo_frames") or []
    if not isinstance(recorded, list):
        raise ValueError("MODEL: the file's info entry 'first_demo_frames' is malformed")
    if (start is not None or goal is not None) and tp.n_frames_ != 2:
        raise ValueError(
            f"start_pose: start and goal poses are the frames of a 2-frame TP-GMM; this one has "
            f"{tp.n_frames_}"
        )
    given = {0: ("start_pose", start), 1: ("goal_pose", goal)}
    poses = []
    for j in range(tp.n_frames_):
        name, value = given.get(j, (None, None))
        frame = recorded[j] if j < len(recorded) and isinstance(recorded[j], dict) else None
        try:
            R = None if frame is None else np.asarray(frame["rotation"], dtype=float)
            p = None if frame is None else np.asarray(frame["position"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                "MODEL: the file's info entry 'first_demo_frames' is malformed"
            ) from exc
        if value is not None:
            x, y, yaw = as_float_array(name, value, shape=(3,))
            c, s_ = math.cos(yaw), math.sin(yaw)
            R = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            p = np.array([x, y, 0.0 if frame is None else float(p[2])])
        if R is None:
            raise ValueError(
                f"{name or 'MODEL'}: the model file records no frames of a demonstration; give "
                "the start and goal poses (x, y, yaw)"
            )
        poses.append((R, p))
    return poses


def tpgmm_product(tp: TPGMM, start=None, goal=None) -> GMM:
    """A full-pose TP-GMM in the frames of :func:`frame_poses` (Eq. 1 on the manifold), with
    the TP-GMM's layout and the frames in its ``info``."""
    from compliant.data import Frame

    fields = (getattr(tp, "info", None) or {}).get("fields")
    if not isinstance(fields, list) or not {"t", "x", "quat"} <= set(fields):
        raise ValueError(
            f"MODEL: a full-pose TP-GMM runs on the arm as t → [x, quat]; its layout {fields} "
            "has no t, x and quat (fit tpgmm --fields t,x,quat)"
        )
    poses = frame_poses(tp, start, goal)
    try:
        expanded = [Frame(R, p).expand(fields) for R, p in poses]
        gmm = tp.product(np.stack([f.A for f in expanded]), np.stack([f.b for f in expanded]))
    except ValueError as exc:
        raise ValueError(f"MODEL: its frames do not fit the model ({exc})") from exc
    gmm.info = {
        **tp.info,
        "frames": [{"rotation": R.tolist(), "position": p.tolist()} for R, p in poses],
        "from": "TPGMM",
    }
    return gmm


def dmp_reference(dmp: QuaternionDMP, arm):
    """A QuaternionDMP's rollout at the arm's ticks beside the home flange position, held."""
    t, Q, omega, domega = dmp.rollout(dt=arm.dt)
    x_home = arm.forward_kinematics(arm.home)[0]
    X = np.tile(x_home, (len(t), 1))
    ref = pose_reference(
        t,
        X,
        Q,
        dx=np.zeros_like(X),
        omega=omega,
        domega=domega,
        K=np.broadcast_to(DMP_STIFFNESS * np.eye(3), (len(t), 3, 3)),
        K_R=np.broadcast_to(DMP_ROTATIONAL_STIFFNESS * np.eye(3), (len(t), 3, 3)),
    )
    turn = math.degrees(float(np.linalg.norm(dmp.e0_)))
    skill = {
        "skill": "QuaternionDMP",
        "formulation": dmp.formulation,
        "duration_s": float(dmp.duration_),
        "turn_deg": turn,
        "position_held_m": x_home.tolist(),
        "stiffness": f"constant {DMP_STIFFNESS:g} N/m (the file stores no schedule)",
        "rotational_stiffness": f"constant {DMP_ROTATIONAL_STIFFNESS:g} N m/rad (the file "
        "stores no RotationalStiffnessSystem)",
        "source": str((getattr(dmp, "info", None) or {}).get("source", "")),
    }
    return ref, skill


def reach(arm, ref, robot_name: str) -> np.ndarray:
    """The start configuration, after checking that :data:`N_REACH_CHECKS` poses along the
    reference are in reach (inverse kinematics seeded one from the last); a ``ValueError``
    naming ``MODEL`` and the first pose that is not."""
    idx = np.linspace(0, len(ref.t) - 1, N_REACH_CHECKS).round().astype(int)
    q, first = arm.home.copy(), None
    for i in idx:
        try:
            q = arm.inverse_kinematics(ref.x[i], quat_to_matrix(ref.quat[i]), q0=q, tol=1e-5)
        except ValueError as exc:
            raise ValueError(
                f"MODEL: the pose at t = {ref.t[i]:.2f} s (x = {np.round(ref.x[i], 4).tolist()}"
                f" m, q = {np.round(ref.quat[i], 3).tolist()}) is not reachable by the "
                f"{robot_name} flange; positions and orientations are in the arm's base frame "
                f"({exc})"
            ) from exc
        first = q if first is None else first
    return first


def _tank(dt: float, factor: float):
    from compliant.control.energy_tank import EnergyTank

    lo, hi, start = TANK_ENERGY
    return EnergyTank(
        DEFAULT_STIFFNESS[0],
        energy_min=lo,
        energy_max=hi,
        energy_initial=start,
        dt=dt,
        rotational_stiffness_floor=factor * RotationalStiffnessMap().s_min,
    )


# --------------------------------------------------------------------------- scores
def scores(run, failure: list[str]) -> tuple[dict[str, Any], list[Claim]]:
    """A :class:`~compliant.sim.pose_tracking.PoseTrackingRun`'s metrics and claims."""
    angle = run.orientation_error
    k = np.linalg.eigvalsh(run.stiffness)
    kr = np.linalg.eigvalsh(run.rotational_stiffness)
    metrics: dict[str, Any] = {
        "position_error_max_m": float(run.position_error.max()),
        "position_error_rms_m": float(np.sqrt(np.mean(run.position_error**2))),
        "orientation_error_max_deg": math.degrees(float(angle.max())),
        "orientation_error_rms_deg": math.degrees(float(np.sqrt(np.mean(angle**2)))),
        "final_position_error_m": float(run.position_error[-1]),
        "final_orientation_error_deg": math.degrees(float(angle[-1])),
        "final_orientation_wxyz": run.quat[-1].tolist(),
        "reference_turn_deg": math.degrees(float(angle_between(run.quat_d[0], run.quat_d[-1]))),
        "stiffness_eigenvalue_range_N_per_m": [float(k.min()), float(k.max())],
        "rotational_stiffness_eigenvalue_range_Nm_per_rad": [float(kr.min()), float(kr.max())],
        "energy_excess_J": float(run.energy_excess),
        "duration_s": float(run.t[-1]),
        "diverged": bool(failure),
        "failure": list(failure),
    }
    claims = [
        Claim(
            "the flange follows the learned orientation (largest error along the run ≤ "
            f"{math.degrees(ORIENTATION_BOUND):g}°)",
            f"{metrics['orientation_error_max_deg']:.3g}° (RMS "
            f"{metrics['orientation_error_rms_deg']:.3g}°) over a turn of "
            f"{metrics['reference_turn_deg']:.1f}°",
            bool(angle.max() <= ORIENTATION_BOUND),
        ),
        Claim(
            f"the flange ends at the reference's last pose (≤ {GOAL_TOLERANCE * 1e3:g} mm, ≤ "
            f"{math.degrees(FINAL_ORIENTATION_TOLERANCE):g}°)",
            f"{metrics['final_position_error_m'] * 1e3:.3g} mm, "
            f"{metrics['final_orientation_error_deg']:.3g}°",
            bool(
                run.position_error[-1] <= GOAL_TOLERANCE
                and angle[-1] <= FINAL_ORIENTATION_TOLERANCE
            ),
        ),
    ]
    return metrics, void_claims(claims, failure, "the run")


def angle_between(p: np.ndarray, q: np.ndarray) -> float:
    """The angle [rad] of the rotation between unit quaternions p and q."""
    return float(np.linalg.norm(S3.log(p, q)))


def _tank_metrics(tank) -> dict:
    return {
        "energy_min_J": tank.energy_min,
        "energy_max_J": tank.energy_max,
        "energy_initial_J": tank.energy_initial,
        "stiffness_floor_N_per_m": float(tank.stiffness_floor[0, 0]),
        "rotational_stiffness_floor_Nm_per_rad": float(tank.rotational_stiffness_floor[0, 0]),
        "run": tank.record(),
    }


def _data(run) -> dict:
    """What the figures read (:func:`compliant.plots.orientation.pose_run_figures`)."""
    return {
        "t": run.t,
        "orientation_error": run.orientation_error,
        "position_error": run.position_error,
        "rotational_stiffness_eigenvalues": np.linalg.eigvalsh(run.rotational_stiffness),
        "stiffness_eigenvalues": np.linalg.eigvalsh(run.stiffness),
        # About the reference's first orientation: the turn, away from the log map's cut at π.
        "rotation_vector": S3.log(run.quat_d[0], run.quat),
        "rotation_vector_d": S3.log(run.quat_d[0], run.quat_d),
        "tank_energy": run.tank_energy,
        "orientation_bound": ORIENTATION_BOUND,
    }


def _summary(skill: dict, metrics: dict) -> str:
    if skill["skill"] in ("GMM", "TPGMM"):
        frames = ""
        if skill["skill"] == "TPGMM":
            at = "; ".join(str(np.round(f["position"], 3).tolist()) for f in skill["frames"])
            frames = f" in its frames at {at} m (Eq. 1 on the manifold)"
        what = (
            f"A full-pose {'TP-GMM' if frames else 'GMM'} skill (K = {skill['n_components']}, "
            f"t → [x, q]){frames}: GMR on time gives "
            "the position and orientation reference; K(t) from the position covariance through "
            f"{skill['stiffness_map']} (σ rescaled along the path), K_R(t) from the orientation "
            f"covariance through {skill['rotational_stiffness_map']}"
        )
    else:
        what = (
            f"A QuaternionDMP skill ({skill['formulation']}, a turn of {skill['turn_deg']:.1f}° "
            f"in {skill['duration_s']:.3g} s): its rollout is the orientation reference, the "
            f"flange's position is held at {np.round(skill['position_held_m'], 3).tolist()} m "
            f"(the arm's home); K {skill['stiffness']}, K_R {skill['rotational_stiffness']}"
        )
    if not skill["track_orientation"]:
        what += "; CONTROL: the law holds the first orientation instead of the reference's"
    if "control_rotational_stiffness" in skill:
        what += f"; CONTROL: K_R = {skill['control_rotational_stiffness']} N m/rad, constant"
    factor = skill["rotational_gain_factor"]
    scaled = "" if factor == 1.0 else f", K_R × {factor:g} for this arm's light wrist"
    tank = ""
    if "tank" in metrics:
        m = metrics["tank"]
        tank = (
            " Every change of K and K_R is paid from an energy tank (floors "
            f"{m['stiffness_floor_N_per_m']:g} N/m, {m['rotational_stiffness_floor_Nm_per_rad']:g}"
            f" N m/rad, {m['energy_min_J']:g} J to {m['energy_max_J']:g} J); it refused "
            f"{m['run']['refused_ticks']} ticks."
        )
    return (
        f"{what}{scaled}; D = 2√K, D_R = 2√(K_R · {skill['rotational_inertia_kg_m2']:g} kg m²). "
        "On the simulated "
        f"{skill['robot_name']} at {rate(skill['dt_s'])}, the last pose held "
        f"{skill['hold_s']:g} s.{tank}" + failure_sentence(metrics["failure"])
    )
