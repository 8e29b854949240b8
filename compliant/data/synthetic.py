"""Synthetic demonstrations generated in code, reproducible through ``random_state``.

These are kinematic stand-ins shaped like the data of the report's experiments, not physical
simulations: they let models and tests run before (and independently of) the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compliant.checks import as_generator, check_int, check_positive
from compliant.data.demonstration import Demonstration, DemoSet
from compliant.data.frame import Frame
from compliant.manifolds import (
    quat_conjugate,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    quat_to_matrix,
)

GRAVITY = 9.81  # m/s²

#: Boxes (m) the object's initial and target positions are drawn from: rows x, y, z as (low, high).
INITIAL_BOX = np.array([[0.35, 0.65], [-0.55, -0.25], [0.05, 0.15]])
TARGET_BOX = np.array([[0.35, 0.65], [0.25, 0.55], [0.05, 0.15]])
#: Range of the object's rotation about z [rad].
MAX_YAW = np.pi / 4
#: Where the robot's hand grips the object, in the object frame [m].
HANDLE = np.array([0.0, -0.25, 0.0])
#: Pre-grasp (and post-release) hand position relative to the handle, in the object frame [m].
APPROACH = np.array([0.0, -0.12, 0.10])

#: Grip force along the handle axis (−y of the object) [N].
GRIP_FORCE = 2.0
#: Pull of the leading partner per unit of object velocity [N·s/m].
PULL_GAIN = 8.0
#: Standard deviation of the force-sensor noise [N].
FORCE_NOISE = 0.05

# Phase boundaries as fractions of the duration, before timing jitter.
_GRASP, _PLACE, _LOAD_RAMP, _TIMING_JITTER = 0.15, 0.80, 0.05, 0.02


def _min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10u³ − 15u⁴ + 6u⁵ on u clipped to [0, 1]: 0 → 1, C² smooth."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    """Rotations about z, (..., 3, 3) for yaw (...) [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)],
        -2,
    )


def _uniform_in(box: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(box[:, 0], box[:, 1])


@dataclass(frozen=True)
class _Trial:
    """Everything drawn at random for one demonstration (positions in m, times in 0 … 1)."""

    start: np.ndarray  # initial object position (3,)
    goal: np.ndarray  # target object position (3,)
    yaw: np.ndarray  # initial and target rotation about z (2,) [rad]
    grip: np.ndarray  # handle point in the object frame (3,)
    approach: np.ndarray  # pre-grasp point in the initial object frame (3,)
    retreat: np.ndarray  # post-release point in the target object frame (3,)
    bulge: np.ndarray  # mid-path deviation: sideways drift and lift (3,)
    grasp: float  # contact; the load ramps up until grasp + _LOAD_RAMP
    place: float  # end of the carry; the load ramps down until place + _LOAD_RAMP
    warp: float  # time warp of the carry progress, |warp| < 1


def _draw_trial(rng: np.random.Generator) -> _Trial:
    # A human teacher varies by millimetres at the object (grip, approach), centimetres in
    # mid-air (lift height, sideways drift) and a few tenths of a second in timing.
    grip = HANDLE + rng.normal(0.0, 0.002, 3)
    grasp, place = np.array([_GRASP, _PLACE]) + rng.uniform(-_TIMING_JITTER, _TIMING_JITTER, 2)
    return _Trial(
        start=_uniform_in(INITIAL_BOX, rng),
        goal=_uniform_in(TARGET_BOX, rng),
        yaw=rng.uniform(-MAX_YAW, MAX_YAW, size=2),
        grip=grip,
        approach=grip + APPROACH + rng.normal(0.0, 0.004, 3),
        retreat=grip + APPROACH + rng.normal(0.0, 0.004, 3),
        bulge=np.array([*rng.normal(0.0, 0.03, 2), 0.20 + rng.uniform(-0.05, 0.05)]),
        grasp=float(grasp),
        place=float(place),
        warp=float(rng.uniform(-0.3, 0.3)),
    )


def _object_motion(u: np.ndarray, trial: _Trial) -> tuple[np.ndarray, np.ndarray]:
    """Object position (T, 3) and rotation (T, 3, 3): still, carried, still.

    The carried path is a straight line plus a bell (lift in z, drift sideways) that vanishes
    at both ends, so the variability is small near the two frames.
    """
    lift = trial.grasp + _LOAD_RAMP
    v = np.clip((u - lift) / (trial.place - lift), 0.0, 1.0)
    s = _min_jerk(v + trial.warp * np.sin(np.pi * v) / np.pi)  # monotone as |warp| < 1
    centre = trial.start + np.outer(s, trial.goal - trial.start)
    centre += np.outer(np.sin(np.pi * s), trial.bulge)
    return centre, _rot_z(trial.yaw[0] + s * (trial.yaw[1] - trial.yaw[0]))


def _hand_path(u: np.ndarray, trial: _Trial, centre, rotation) -> np.ndarray:
    """Hand position (T, 3): reach in the initial frame, carry, retreat in the target frame."""
    release = trial.place + _LOAD_RAMP
    R0, R1 = _rot_z(trial.yaw[0]), _rot_z(trial.yaw[1])
    reach_progress = _min_jerk(u / trial.grasp)[:, None]
    reach = trial.start + (trial.approach + reach_progress * (trial.grip - trial.approach)) @ R0.T
    leave_progress = _min_jerk((u - release) / (1.0 - release))[:, None]
    leave = trial.goal + (trial.grip + leave_progress * (trial.retreat - trial.grip)) @ R1.T
    carried = centre + rotation @ trial.grip
    return np.where(
        (u < trial.grasp)[:, None], reach, np.where((u > release)[:, None], leave, carried)
    )


def _sensed_force(u, t, trial: _Trial, centre, rotation, mass: float, rng) -> np.ndarray:
    """Force at the hand (T, 3) [N]: half the load, a grip along the handle axis (constant in
    the object frame) and a pull along the motion (the partner leads), plus sensor noise."""
    load = _min_jerk((u - trial.grasp) / _LOAD_RAMP) - _min_jerk((u - trial.place) / _LOAD_RAMP)
    weight = np.array([0.0, 0.0, -mass * GRAVITY / 2.0])
    grip = rotation @ np.array([0.0, -GRIP_FORCE, 0.0])
    pull = PULL_GAIN * np.gradient(centre, t, axis=0)
    return load[:, None] * (weight + grip) + pull + rng.normal(0.0, FORCE_NOISE, (u.size, 3))


def _transport_demo(t: np.ndarray, duration: float, mass: float, rng) -> Demonstration:
    trial = _draw_trial(rng)
    u = t / duration
    centre, rotation = _object_motion(u, trial)
    x = _hand_path(u, trial, centre, rotation)
    f = _sensed_force(u, t, trial, centre, rotation, mass, rng)
    frames = [
        Frame.from_pose(trial.start, _rot_z(trial.yaw[0])),
        Frame.from_pose(trial.goal, _rot_z(trial.yaw[1])),
    ]
    return Demonstration(t, x, f=f, frames=frames)


def two_frame_transport(
    n_demos: int = 6,
    n_steps: int = 200,
    random_state=0,
    *,
    duration: float = 10.0,
    mass: float = 4.0,
) -> DemoSet:
    """Collaborative-transport-like demonstrations in 3-D with two frames (report §1.3).

    A synthetic, kinematic stand-in until a physical simulation of the task is available.
    Each demonstration draws an initial and a target object pose (positions uniformly in
    :data:`INITIAL_BOX` / :data:`TARGET_BOX`, rotation about z uniformly in ±45°). The robot's
    hand then

    1. reaches from a pre-grasp point to the handle (minimum-jerk, in the initial frame),
    2. takes over half the load while holding still (smooth ramp),
    3. carries the object along a bell-shaped path, lifted by about 0.2 m in z, with a
       minimum-jerk, randomly time-warped progress and the object yaw interpolated,
    4. hands the load back while holding still, and
    5. retreats from the handle (minimum-jerk, in the target frame).

    Variability mimics a human teacher: a few millimetres near the two frames (grip and
    approach points), centimetres in mid-path (lift height, sideways drift), and ±0.2 s in the
    grasp and release times (for the default duration).

    Parameters
    ----------
    n_demos : int
        Number of demonstrations.
    n_steps : int
        Time steps per demonstration (≥ 3), uniform over [0, ``duration``].
    random_state : None, int or numpy.random.Generator
        Seed; the same seed gives the same data.
    duration : float
        Length of each demonstration [s].
    mass : float
        Mass of the object [kg]; the hand carries half its weight.

    Returns
    -------
    DemoSet
        Demonstrations with t (T,) [s], x (T, 3) hand position [m], dx (T, 3) [m/s] by
        second-order finite differences (the :class:`Demonstration` default), f (T, 3) sensed
        force [N] and frames ``[initial, target]`` as :meth:`Frame.from_pose`.

    Notes
    -----
    The force is zero before the grasp and after the release and, while carrying, the sum of
    ``-mass * g / 2`` along z, a 2 N grip along the handle axis (−y of the object, rotating
    with it) and a pull of 8 N·s/m times the object velocity, plus 0.05 N sensor noise. Since
    the frames rotate about z only, the vertical load reads the same in every frame.
    """
    n_demos = check_int("n_demos", n_demos)
    n_steps = check_int("n_steps", n_steps, minimum=3)
    duration = check_positive("duration", duration)
    mass = check_positive("mass", mass, allow_zero=True)
    rng = as_generator(random_state)
    t = np.linspace(0.0, duration, n_steps)
    return DemoSet([_transport_demo(t, duration, mass, rng) for _ in range(n_demos)])


# ------------------------------------------------------------------ report §2.4 (Fig. 4 and 5)
#: Start, goal and path offsets (m) of the Fig. 4 analogue: three planar paths that agree at
#: both ends and differ in the middle.
CONSTRAINED_START = np.array([-0.5, 0.1])
CONSTRAINED_GOAL = np.array([0.0, 0.0])
CONSTRAINED_OFFSETS = (-0.12, 0.0, 0.12)

#: Start (mean) and goal of the Fig. 5 analogue, the report's x(0) and g [m].
POINT_TO_POINT_START = np.array([-0.56, -0.42, 0.22])
POINT_TO_POINT_GOAL = np.array([-0.6, 0.18, 0.25])


def _demos_from_paths(t: np.ndarray, paths: list[np.ndarray]) -> DemoSet:
    # Velocity by second-order finite differences, as in the report ("the velocity is
    # computed by numerical differentiation"); the last sample is at rest on the goal.
    demos = []
    for x in paths:
        dx = np.gradient(x, t, axis=0, edge_order=2)
        dx[-1] = 0.0
        demos.append(Demonstration(t, x, dx=dx))
    return DemoSet(demos)


def constrained_ends_2d(
    n_steps: int = 200, random_state=0, *, duration: float = 4.0, start_jitter: float = 0.002
) -> DemoSet:
    """Three planar demonstrations constrained at the start and the end (report Fig. 4).

    Each path goes from near :data:`CONSTRAINED_START` to :data:`CONSTRAINED_GOAL` along the
    straight line plus a sideways offset ``o_i sin²(π s)`` with ``o_i`` in
    :data:`CONSTRAINED_OFFSETS` (±0.12 m and 0), so the demonstrations start almost identical,
    vary in the middle and end identical. The progress s follows a minimum-jerk profile in
    time; the starts get a Gaussian jitter of ``start_jitter`` [m].

    Parameters
    ----------
    n_steps : int
        Samples per demonstration (≥ 3).
    random_state : None, int or numpy.random.Generator
        Seed of the start jitter.
    duration : float
        Length of each demonstration [s].
    start_jitter : float
        Standard deviation of the start points [m].

    Returns
    -------
    DemoSet
        3 demonstrations with t [s], x (T, 2) [m] and dx (T, 2) [m/s] (finite differences).
    """
    n_steps = check_int("n_steps", n_steps, minimum=3)
    duration = check_positive("duration", duration)
    start_jitter = check_positive("start_jitter", start_jitter, allow_zero=True)
    rng = as_generator(random_state)
    t = np.linspace(0.0, duration, n_steps)
    s = _min_jerk(t / duration)[:, None]
    line = CONSTRAINED_GOAL - CONSTRAINED_START
    normal = np.array([-line[1], line[0]]) / np.linalg.norm(line)
    paths = []
    for offset in CONSTRAINED_OFFSETS:
        start = CONSTRAINED_START + rng.normal(0.0, start_jitter, 2)
        x = start + s * (CONSTRAINED_GOAL - start) + offset * np.sin(np.pi * s) ** 2 * normal
        paths.append(x)
    return _demos_from_paths(t, paths)


def point_to_point_3d(
    n_demos: int = 6,
    n_steps: int = 200,
    random_state=0,
    *,
    duration: float = 3.0,
    start_spread: float = 0.04,
    path_spread: float = 0.03,
) -> DemoSet:
    """Point-to-point demonstrations in 3-D, variable at the start, converging at the goal
    (report Fig. 5).

    Demonstration i starts at :data:`POINT_TO_POINT_START` plus an isotropic Gaussian offset
    of ``start_spread`` [m] and reaches :data:`POINT_TO_POINT_GOAL` along
    ``x_i(s) = x_i(0) + s (g − x_i(0)) + b_i sin(π s)(1 − s)`` with ``b_i ~ N(0,
    path_spread² I)``: the spread shrinks steadily to zero at the goal. The progress s is
    minimum-jerk in time.

    Parameters
    ----------
    n_demos : int
    n_steps : int
        Samples per demonstration (≥ 3).
    random_state : None, int or numpy.random.Generator
    duration : float
        Length of each demonstration [s].
    start_spread, path_spread : float
        Standard deviations of the start offsets and of the mid-path deviation [m].

    Returns
    -------
    DemoSet
        Demonstrations with t [s], x (T, 3) [m] and dx (T, 3) [m/s] (finite differences).
    """
    n_demos = check_int("n_demos", n_demos)
    n_steps = check_int("n_steps", n_steps, minimum=3)
    duration = check_positive("duration", duration)
    start_spread = check_positive("start_spread", start_spread, allow_zero=True)
    path_spread = check_positive("path_spread", path_spread, allow_zero=True)
    rng = as_generator(random_state)
    t = np.linspace(0.0, duration, n_steps)
    s = _min_jerk(t / duration)[:, None]
    paths = []
    for _ in range(n_demos):
        start = POINT_TO_POINT_START + rng.normal(0.0, start_spread, 3)
        bulge = rng.normal(0.0, path_spread, 3)
        paths.append(
            start + s * (POINT_TO_POINT_GOAL - start) + np.sin(np.pi * s) * (1.0 - s) * bulge
        )
    return _demos_from_paths(t, paths)


# ------------------------------------------------------------ the full pose (issue 22, §6)
#: Nominal start and goal object positions [m] of :func:`level_tray_transport`, and the hand's
#: grasp point in the object's frame [m].
TRAY_START, TRAY_GOAL = np.array([0.5, -0.3, 0.1]), np.array([0.5, 0.3, 0.1])
TRAY_GRASP = np.array([-0.1, 0.0, 0.05])


def _tray_demo(t, rng, start, start_yaw, goal, goal_yaw) -> Demonstration:
    duration = t[-1]
    s = _min_jerk(np.clip(t / (0.85 * duration), 0.0, 1.0))
    Rs, Rg = _rot_z(np.array(start_yaw)), _rot_z(np.array(goal_yaw))
    x = np.outer(1 - s, start + Rs @ TRAY_GRASP) + np.outer(s, goal + Rg @ TRAY_GRASP)
    x[:, 2] += 0.15 * np.sin(np.pi * s)
    x += 0.002 * rng.standard_normal(x.shape)
    roll = np.array([np.cos(0.05), np.sin(0.05), 0.0, 0.0])  # the hand 0.1 rad in roll
    q0, q1 = (quat_multiply(quat_from_matrix(R), roll) for R in (Rs, Rg))
    q = quat_multiply(quat_exp(s[:, None] * quat_log(quat_multiply(q1, quat_conjugate(q0)))), q0)
    q = quat_multiply(quat_exp(np.deg2rad(0.5) * rng.standard_normal((len(t), 3))), q)
    q *= np.where(rng.random(len(t)) < 0.3, -1.0, 1.0)[:, None]  # recorded sign flips
    carry = np.sin(np.pi * s)[:, None]
    f = carry * [2.0, -1.0, -5.0] + 0.1 * rng.standard_normal((len(t), 3))
    lever = np.einsum("nij,j->ni", quat_to_matrix(q), [0.05, 0.0, 0.0])
    torque = np.cross(lever, f) + 0.01 * rng.standard_normal((len(t), 3))
    frames = [Frame.from_pose(start, Rs), Frame.from_pose(goal, Rg)]
    return Demonstration(t, x, f=f, frames=frames, quat=q, torque=torque)


def level_tray_transport(
    start_yaws=(-0.4, -0.24, -0.08, 0.08, 0.24, 0.4),
    goal_yaws=(0.5, 0.34, 0.18, 0.02, -0.14, -0.3),
    n_steps: int = 60,
    random_state=0,
    *,
    duration: float = 2.0,
) -> DemoSet:
    """Full-pose two-frame transport demonstrations: a tray carried level (issue 22, §5-like).

    A kinematic stand-in for the full-pose model and its online tick (tests, benchmarks).
    Demonstration n takes the hand from its grasp point :data:`TRAY_GRASP` on the start object
    (at :data:`TRAY_START` + 5 cm noise, yawed by ``start_yaws[n]``) to the same point on the goal
    object (:data:`TRAY_GOAL` + 5 cm, ``goal_yaws[n]``) in a minimum-jerk 85 % of the time with a
    15 cm lift, the hand 0.1 rad in roll in the object's frame and its yaw turning with the
    objects' (the rotation interpolated along the geodesic): yaw is where the demonstrations
    differ, roll and pitch agree (0.5° noise per axis). Quaternion signs flip at random (30 % of
    the samples; :class:`Demonstration` makes them continuous). Force: [2, −1, −5] N times
    sin(π s) + 0.1 N noise; torque: a 5 cm lever along the hand's x crossed with it, + 0.01 N·m.

    Parameters
    ----------
    start_yaws, goal_yaws : sequence of float
        The objects' yaws [rad], one per demonstration.
    n_steps : int
        Time steps per demonstration, uniform over [0, ``duration``] [s].
    random_state : None, int or numpy.random.Generator

    Returns
    -------
    DemoSet
        With x, dx, quat (w first), omega (from the quaternions), f, torque and the frames
        ``[start, goal]`` as :meth:`Frame.from_pose`.
    """
    start_yaws = np.asarray(start_yaws, dtype=float)
    goal_yaws = np.asarray(goal_yaws, dtype=float)
    if start_yaws.shape != goal_yaws.shape or start_yaws.ndim != 1:
        raise ValueError(
            f"goal_yaws: expected one per start yaw {start_yaws.shape}, got {goal_yaws.shape}"
        )
    n_steps = check_int("n_steps", n_steps, minimum=3)
    t = np.linspace(0.0, check_positive("duration", duration), n_steps)
    rng = as_generator(random_state)
    demos = []
    for ys, yg in zip(start_yaws, goal_yaws, strict=True):
        start = TRAY_START + 0.05 * rng.standard_normal(3)
        goal = TRAY_GOAL + 0.05 * rng.standard_normal(3)
        demos.append(_tray_demo(t, rng, start, ys, goal, yg))
    return DemoSet(demos)
