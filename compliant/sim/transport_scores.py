"""What one collaborative-transport run measured, in physical units (report §1.3).

Every force here is a force between two bodies: the robot's grasp on its handle (``log.f``,
the sensed force of Eq. 3) or the partner's on theirs (``log.partner_force``), as a magnitude
[N]. The part of the robot's force that the demonstrations did not predict, ‖f − f̄‖, is kept
apart under a name that says so (``unpredicted_peak_force_N``).

Phases, on the scene's clock: *grasp* from the grasp to the lift-off, *carry* from the lift-off
to the placement, *place* from the placement to the release.

The robot's placement error is that of what the robot controls, its handle: the distance from
the object's robot-side handle to where that handle lies when the object is at the goal pose,
measured just before the hands open. The object's own final error also carries the partner's
placement error (the partner puts its end where it believes the target is) and is reported
beside it.
"""

from __future__ import annotations

import numpy as np

from compliant.sim.transport import Pose, TransportLog, TransportScene, handle_points

PHASES = ("grasp", "carry", "place")

#: The numbers :func:`score_transport` gives, kinematic and force; the last two need ζ̄.
SCORE_KEYS = (
    "placement_error_m",
    "object_error_m",
    "object_yaw_error_deg",
    "carry_peak_force_N",
    "carry_rms_force_N",
    "peak_force_N",
    "unpredicted_peak_force_N",
    "tracking_rms_m",
)


def unmeasured(failure: list[str], with_reference: bool = True) -> dict:
    """The scores of a run that failed before anything could be measured (``inf`` each)."""
    keys = SCORE_KEYS if with_reference else SCORE_KEYS[:-2]
    return {"diverged": True, "failure": list(failure), **dict.fromkeys(keys, float("inf"))}


def hold_last(reference: np.ndarray, n: int) -> np.ndarray:
    """The first ``n`` rows of ``reference`` (T, ...), its last row repeated past its end."""
    if len(reference) >= n:
        return reference[:n]
    return np.concatenate([reference, np.repeat(reference[-1:], n - len(reference), axis=0)])


def phase_masks(scene: TransportScene, t: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks (T,) of the phases on the time grid ``t`` [s]."""
    return {
        "grasp": (t >= scene.t_grasp) & (t < scene.t_lift),
        "carry": (t >= scene.t_lift) & (t < scene.t_place),
        "place": (t >= scene.t_place) & (t < scene.t_release),
    }


def _peak(forces: np.ndarray, mask: np.ndarray) -> float:
    return float(np.linalg.norm(forces[mask], axis=1).max()) if mask.any() else 0.0


def score_transport(
    log: TransportLog, scene: TransportScene, goal: Pose, zeta_bar: np.ndarray | None = None
) -> dict:
    """Score one run.

    Parameters
    ----------
    log : TransportLog
        The run (task-space world or arm); its ``timing`` (the partner's) sets the phases.
    scene : TransportScene
        The scene, for the phases of a log that records no timing of its own.
    goal : Pose
        The target pose of the object.
    zeta_bar : ndarray, shape (T_ref, 9), optional
        The robot's reference [x̄, x̄̇, f̄]; gives ``unpredicted_peak_force_N`` and
        ``tracking_rms_m``. A time-driven reference shorter than the run (the partner took
        longer) is held at its last row, as the time-driven controller holds it.

    Returns
    -------
    dict
        ``placement_error_m`` (robot handle, [m]), ``object_error_m``, ``object_yaw_error_deg``
        (object's final pose), ``carry_peak_force_N``, ``carry_rms_force_N`` (robot grasp
        during the carry), ``peak_force_N`` (robot grasp, whole run), ``forces`` (peak
        magnitudes by body ``robot``/``partner`` and phase), ``unpredicted_peak_force_N``
        (max ‖f − f̄‖ while the robot grasps), ``tracking_rms_m`` (RMS ‖x − x̄‖),
        ``diverged``, ``failure``. A run stopped before its end scores ``inf`` everywhere.
    """
    if log.steps < len(log.t):  # stopped early: nothing after the stop was measured
        return {**unmeasured(log.failure, zeta_bar is not None), "diverged": bool(log.diverged)}
    out = {"diverged": bool(log.diverged), "failure": list(log.failure)}
    masks = phase_masks(log.timing or scene, log.t)
    release = int(np.flatnonzero(masks["place"])[-1])
    handle = handle_points(
        scene, log.object_position[release][None], log.object_yaw[release : release + 1], -1.0
    )[0]
    target = handle_points(scene, goal.position[None], np.array([goal.yaw]), -1.0)[0]
    carry = np.linalg.norm(log.f[masks["carry"]], axis=1)
    out.update(
        placement_error_m=float(np.linalg.norm(handle - target)),
        object_error_m=float(np.linalg.norm(log.object_position[-1] - goal.position)),
        object_yaw_error_deg=float(np.rad2deg(abs(log.object_yaw[-1] - goal.yaw))),
        carry_peak_force_N=float(carry.max()),
        carry_rms_force_N=float(np.sqrt(np.mean(carry**2))),
        peak_force_N=float(np.linalg.norm(log.f, axis=1).max()),
        forces={
            body: {p: _peak(forces, masks[p]) for p in PHASES}
            for body, forces in (("robot", log.f), ("partner", log.partner_force))
        },
    )
    if zeta_bar is not None:
        zeta_bar = hold_last(zeta_bar, len(log.t))
        held = log.grasped[:, 0]
        unpredicted = np.linalg.norm(log.f - zeta_bar[:, 6:9], axis=1)
        out["unpredicted_peak_force_N"] = float(unpredicted[held].max()) if held.any() else 0.0
        out["tracking_rms_m"] = float(
            np.sqrt(np.mean(np.sum((log.x - zeta_bar[:, :3]) ** 2, axis=1)))
        )
    return out


def aggregate(scores: list[dict]) -> dict:
    """One controller over several runs of :func:`score_transport`: the mean of every number,
    the worst of each under ``worst``, peak ``forces`` by body and phase (the largest over
    the runs), ``diverged`` if any run failed and the reasons under ``failure``."""
    keys = [k for k in scores[0] if all(isinstance(s.get(k), float) for s in scores)]
    out = {
        **{k: float(np.mean([s[k] for s in scores])) for k in keys},
        "worst": {k: float(max(s[k] for s in scores)) for k in keys},
        "diverged": any(s["diverged"] for s in scores),
        "failure": sorted({r for s in scores for r in s["failure"]}),
    }
    if all("forces" in s for s in scores):
        out["forces"] = {
            body: {p: max(s["forces"][body][p] for s in scores) for p in PHASES}
            for body in scores[0]["forces"]
        }
    return out
