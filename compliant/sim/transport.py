"""Task-space world of the collaborative transport (report §1.3, Fig. 1).

A robot hand, a human partner's hand and a rigid object with two handles. The robot hand obeys
the dynamics of the report's Eq. 3, ``ẍ = u + f`` with the sensed force ``f`` at its grasp: an
operational-space controller that renders a unit apparent mass, so u is an acceleration
[m/s²] and f a force [N] acting on 1 kg. During demonstrations the gravity-compensated robot is
guided kinesthetically: the teacher's hand force is the input u. The partner is an impedance
(mass–spring–damper) hand that follows its own minimum-jerk plan and feels the object.

Simplifications, stated: the object stays level (roll and pitch held; it translates and turns
about z), grasps are spring–dampers between a hand and a handle point, and the table is a
unilateral spring–damper with viscous friction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from compliant.checks import as_float_array, as_generator
from compliant.data import Demonstration, DemoSet, Frame
from compliant.sim import transport_kernel as K
from compliant.sim.failure import DEFAULT_LIMITS, FailureLimits, contact_reasons, failure_reasons

GRAVITY = 9.81  # m/s²
#: The partner's hand at its grasp of the object, as an ISO/TS 15066 Annex A body region: the
#: grasp's force on it (``TransportLog.partner_force``) is one contact while the grasp is
#: closed, held to that region's limits (:func:`partner_hand_contacts`).
PARTNER_HAND_REGION = "hand_fingers"

#: Controller of the robot hand: ``u = controller(step, x, dx, f)``, all (3,), u in m/s².
Controller = Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class TransportScene:
    """Physical parameters and the timing of the task (SI units)."""

    object_mass: float = 4.0  # kg
    handle_offset: float = 0.3  # m, robot's handle at −offset, partner's at +offset on object x
    table_height: float = 0.0  # m, height of the object's centre when it rests on the table
    table_stiffness: float = 2.0e4  # N/m
    table_damping: float = 600.0  # N·s/m
    table_friction: float = 60.0  # N·s/m, viscous, in x–y while in contact
    table_yaw_friction: float = 6.0  # N·m·s/rad
    grasp_stiffness: float = 3000.0  # N/m
    grasp_damping: float = 80.0  # N·s/m
    grasp_capture: float = 0.05  # m, a grasp closes only if the hand is this close to its handle
    partner_mass: float = 2.0  # kg
    partner_stiffness: float = 400.0  # N/m
    partner_damping: float = 80.0  # N·s/m
    teacher_stiffness: float = 400.0  # N/m, the teacher's hand on the robot in demonstrations
    teacher_damping: float = 40.0  # N·s/m
    # Where each hand waits before the task, relative to its handle in the object frame, the
    # first coordinate pointing away from the object's centre [m].
    pregrasp_offset: tuple[float, float, float] = (0.15, 0.0, 0.15)
    duration: float = 10.0  # s
    t_grasp: float = 1.5  # both hands close on their handles
    t_lift: float = 2.0  # the carry starts
    t_place: float = 8.0  # the object is back on the table
    t_release: float = 8.5  # both hands open
    lift_height: float = 0.25  # m, apex of the bell-shaped path
    dt: float = 0.001  # s, simulation step (a 1 kHz robot controller)
    force_noise: float = 0.2  # N, standard deviation of the recorded force-sensor noise
    velocity_noise: float = 0.005  # m/s, of the recorded velocity (differentiated encoders)

    @property
    def yaw_inertia(self) -> float:
        """Moment of inertia of a uniform bar between the handles about z [kg·m²]."""
        return self.object_mass * (2 * self.handle_offset) ** 2 / 12.0

    @property
    def times(self) -> np.ndarray:
        """Simulation time grid [s], (T,)."""
        return np.arange(round(self.duration / self.dt) + 1) * self.dt


@dataclass(frozen=True)
class Pose:
    """Object pose on the table: centre position [m] and rotation about z [rad]."""

    position: np.ndarray
    yaw: float

    def rotation(self) -> np.ndarray:
        return rot_z(self.yaw)

    def frame(self) -> Frame:
        return Frame.from_pose(self.position, self.rotation())


@dataclass(frozen=True)
class Variation:
    """How one execution of the task departs from the nominal plan.

    Attributes
    ----------
    bump : ndarray, shape (3,)
        Offset of the object path at mid-carry [m], shaped by sin(πs) so that it vanishes at
        lift-off and placement.
    partner_end_error : ndarray, shape (3,)
        Where the partner puts its handle relative to the target [m] (its imprecision).
    time_scale : float
        Duration of the carry relative to nominal (the pace: 1.4 is a carry 40 % longer).
    start_offset : ndarray, shape (3,)
        Where the teacher placed the robot's hand before the demonstration, relative to the
        nominal pre-grasp pose [m].
    pause : float
        The carry stops at its middle, at rest, for this long [s].
    back : float
        At the middle of the carry the object is moved this far back along its path and then
        on [m].

    Notes
    -----
    The humans place and release the object when their carry is over: placement, release
    and the end of the run move by the carry's extra time (:func:`timeline`).
    """

    bump: np.ndarray = field(default_factory=lambda: np.zeros(3))
    start_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    partner_end_error: np.ndarray = field(default_factory=lambda: np.zeros(3))
    time_scale: float = 1.0
    pause: float = 0.0
    back: float = 0.0

    def __post_init__(self):
        if not self.time_scale > 0:
            raise ValueError(f"time_scale: expected > 0, got {self.time_scale!r}")
        if not self.pause >= 0:
            raise ValueError(f"pause: expected ≥ 0 s, got {self.pause!r}")
        if not self.back >= 0:
            raise ValueError(f"back: expected ≥ 0 m, got {self.back!r}")


#: How long the back-off of :attr:`Variation.back` takes, one way [s].
BACK_DURATION = 1.0


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def min_jerk(u: np.ndarray) -> np.ndarray:
    """10u³ − 15u⁴ + 6u⁵ on u clipped to [0, 1] (Flash & Hogan 1985)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _carry_segments(scene: TransportScene, start: Pose, goal: Pose, variation: Variation):
    """The carry as rest-to-rest minimum-jerk pieces of path progress: (duration [s],
    progress from, progress to) each, a pause being a piece that stays."""
    carry = (scene.t_place - scene.t_lift) * variation.time_scale
    if variation.pause == 0 and variation.back == 0:
        return [(carry, 0.0, 1.0)]
    pieces = [(carry / 2, 0.0, 0.5)]
    if variation.pause > 0:
        pieces.append((variation.pause, 0.5, 0.5))
    if variation.back > 0:
        # Progress per metre along the straight part of the path (the bell's height aside).
        length = max(float(np.linalg.norm(goal.position - start.position)), 1e-6)
        back = min(variation.back / length, 0.5)
        pieces += [(BACK_DURATION, 0.5, 0.5 - back), (BACK_DURATION, 0.5 - back, 0.5)]
    pieces.append((carry / 2, 0.5, 1.0))
    return pieces


#: Fraction of its last piece after which a carry has arrived: min_jerk reaches 0.999 there,
#: within half a millimetre of the end of a 0.5 m path.
ARRIVED = 0.95245


def timeline(scene: TransportScene, variation: Variation) -> TransportScene:
    """The scene with its placement, release and end moved to when the carry arrives.

    The humans put the object down at the planned time ``t_place``, or, if their carry has not
    arrived by then (a slower pace, a pause, a back-off), as soon as it has (progress 0.999,
    :data:`ARRIVED`); release and end move with it. A carry up to 5 % slower than nominal
    arrives in time and moves nothing (the demonstrations' pace varies by 3 %).
    """
    pieces = _carry_segments(scene, Pose(np.zeros(3), 0.0), Pose(np.ones(3), 0.0), variation)
    arrival = scene.t_lift + sum(d for d, _, _ in pieces) - (1.0 - ARRIVED) * pieces[-1][0]
    shift = max(0.0, arrival - scene.t_place)
    if shift == 0:
        return scene
    return replace(
        scene,
        t_place=scene.t_place + shift,
        t_release=scene.t_release + shift,
        duration=scene.duration + shift,
    )


def carry_progress(scene: TransportScene, start: Pose, goal: Pose, variation: Variation):
    """Progress s ∈ [0, 1] along the object's path on the time grid of
    ``timeline(scene, variation)``, (T,): 0 until lift-off, 1 from placement on."""
    timing = timeline(scene, variation)
    t = timing.times
    s = np.zeros_like(t)
    t0 = scene.t_lift
    for duration, a, b in _carry_segments(scene, start, goal, variation):
        inside = t >= t0
        s[inside] = a + (b - a) * min_jerk((t[inside] - t0) / duration)
        t0 += duration
    return s


def object_plan(scene: TransportScene, start: Pose, goal: Pose, variation: Variation):
    """Planned object path: position (T, 3) and yaw (T,) on the time grid of
    ``timeline(scene, variation)``.

    Rests at ``start`` until lift-off, follows a minimum-jerk, bell-shaped path (apex
    ``lift_height``) to ``goal`` — paused or backed off at its middle as the variation says —
    and rests there.
    """
    s = carry_progress(scene, start, goal, variation)
    bell = np.sin(np.pi * s)[:, None]
    p = start.position + s[:, None] * (goal.position - start.position)
    p = p + bell * (np.array([0.0, 0.0, scene.lift_height]) + variation.bump)
    yaw = start.yaw + s * (goal.yaw - start.yaw)
    return p, yaw


def handle_points(scene: TransportScene, position: np.ndarray, yaw: np.ndarray, side: float):
    """Handle positions (T, 3): ``side`` −1 for the robot's handle, +1 for the partner's."""
    offset = side * scene.handle_offset
    return position + offset * np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)


def pregrasp(scene: TransportScene, pose: Pose, side: float) -> np.ndarray:
    """Waiting position of a hand (3,) [m]: ``side`` −1 robot, +1 partner."""
    offset = np.array(scene.pregrasp_offset) * np.array([side, 1.0, 1.0])
    handle = handle_points(scene, pose.position[None], np.array([pose.yaw]), side)[0]
    return handle + pose.rotation() @ offset


def hand_plan(scene: TransportScene, rest, handle: np.ndarray, away: np.ndarray) -> np.ndarray:
    """Desired hand path (T, 3): reach the handle from ``rest`` by the grasp time, follow the
    handle, and after release move by ``away`` (minimum-jerk pieces)."""
    t = scene.times
    rest = np.asarray(rest, dtype=float)
    reach = min_jerk(t / scene.t_grasp)[:, None]
    path = rest + reach * (handle[0] - rest)
    carrying = t >= scene.t_grasp
    path[carrying] = handle[carrying]
    retreat = min_jerk((t - scene.t_release) / (scene.duration - scene.t_release - 0.3))
    return path + retreat[:, None] * away


def load_share(scene: TransportScene) -> np.ndarray:
    """Each human's anticipatory lifting force profile, (T,) [N]: ramps to half the weight over
    grasp → lift and back to zero over place → release."""
    t = scene.times
    up = min_jerk((t - scene.t_grasp) / (scene.t_lift - scene.t_grasp))
    down = 1.0 - min_jerk((t - scene.t_place) / (scene.t_release - scene.t_place))
    return 0.5 * scene.object_mass * GRAVITY * up * down


@dataclass
class TransportLog:
    """What one run records on the simulation grid (T steps).

    Attributes
    ----------
    t : (T,) [s]; x, dx : (T, 3) robot hand [m, m/s]; f : (T, 3) sensed force at the robot's
    grasp [N]; u : (T, 3) robot input [m/s²]; object_position : (T, 3) [m]; object_yaw : (T,)
    [rad]; partner : (T, 3) partner's hand [m]; partner_force : (T, 3) force on the partner's
    hand from its grasp [N]; grasped : (T, 2) bool, robot and partner grasp closed;
    failure : list of str, why the run failed (:mod:`compliant.sim.failure`), empty if it did
    not; diverged : ``bool(failure)``; steps : rows recorded. A run that left a 10 m box or
    became non-finite was stopped there: ``steps < T`` and the rows after it stay zero.
    timing : the scene with the times of this run (:func:`timeline`; the partner's pace,
    pause or back-off move the placement and the release). phase : (steps,) [s], the
    controller's phase at each step when it has one (a skill that follows its partner), else
    None.
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    f: np.ndarray
    u: np.ndarray
    object_position: np.ndarray
    object_yaw: np.ndarray
    partner: np.ndarray
    partner_force: np.ndarray
    grasped: np.ndarray
    diverged: bool = False
    failure: list[str] = field(default_factory=list)
    steps: int = 0
    timing: TransportScene | None = None
    phase: np.ndarray | None = None

    @classmethod
    def zeros(cls, t: np.ndarray, **extra):
        """A log of zeros for the time grid ``t`` (T,); ``extra`` fills a subclass's fields."""
        n = len(t)
        vec = [np.zeros((n, 3)) for _ in range(5)]
        return cls(
            t,
            *vec,
            np.zeros(n),
            np.zeros((n, 3)),
            np.zeros((n, 3)),
            np.zeros((n, 2), dtype=bool),
            **extra,
        )


def partner_plan(scene: TransportScene, start: Pose, goal: Pose, variation: Variation):
    """The partner's own plan: reach its handle, carry it along the planned object path (plus
    its placement error), release and move away.

    Returns
    -------
    path, velocity : ndarray, shape (T, 3)
        Desired hand position [m] and velocity [m/s].
    lift : ndarray, shape (T,)
        Anticipatory lifting force [N].
    """
    p_plan, yaw_plan = object_plan(scene, start, goal, variation)
    handle = handle_points(scene, p_plan, yaw_plan, +1.0)
    handle += carry_progress(scene, start, goal, variation)[:, None] * variation.partner_end_error
    timing = timeline(scene, variation)
    away = np.array([0.15 * np.cos(goal.yaw), 0.15 * np.sin(goal.yaw), 0.15])
    path = hand_plan(timing, pregrasp(scene, start, +1.0), handle, away)
    return path, np.gradient(path, scene.dt, axis=0), load_share(timing)


def simulate(
    scene: TransportScene,
    start: Pose,
    goal: Pose,
    controller: Controller,
    partner_variation: Variation | None = None,
    robot_start=None,
    limits: FailureLimits = DEFAULT_LIMITS,
) -> TransportLog:
    """Run the cooperative transport once.

    Parameters
    ----------
    scene : TransportScene
    start, goal : Pose
        The object's initial pose and the target the partner carries it to.
    controller : callable
        ``u = controller(step, x, dx, f)``: the robot's input of Eq. 3 at this step.
    partner_variation : Variation, optional
        The partner's own departure from the nominal plan (path bump, placement error, timing).
    robot_start : array_like, shape (3,), optional
        Where the robot hand starts at rest [m]; its pre-grasp pose by default.
    limits : FailureLimits
        When the run counts as failed: the object leaving its planned path (the partner's
        plan, bump included) or a grasp force past the bound (see :func:`judge`).

    Returns
    -------
    TransportLog
    """
    var = partner_variation or Variation()
    timing = timeline(scene, var)  # the partner's timing decides when the object is put down
    t = timing.times
    n = len(t)
    partner_path, partner_vel, lift = partner_plan(scene, start, goal, var)

    log = TransportLog.zeros(t, timing=timing)
    st = np.zeros(K.N_STATE)
    x0 = pregrasp(scene, start, -1.0) if robot_start is None else robot_start
    st[K.S_X : K.S_X + 3] = np.asarray(x0, dtype=float)
    st[K.S_H : K.S_H + 3] = pregrasp(scene, start, +1.0)
    st[K.S_P : K.S_P + 3] = start.position
    st[K.S_YAW] = float(start.yaw)
    grip, forces = np.zeros((2, 3)), np.zeros((4, 3))
    consts = _constants(scene)
    plan = np.empty((n, K.N_PLAN))
    plan[:, K.P_PATH : K.P_PATH + 3] = partner_path
    plan[:, K.P_VEL : K.P_VEL + 3] = partner_vel
    plan[:, K.P_LIFT] = lift
    plan[:, K.P_WINDOW] = (timing.t_grasp <= t) & (t < timing.t_release)
    rows = np.zeros((n, K.N_ROW))
    stopped, done = "", 0
    for i in range(n):
        if not K.sense(i, st, grip, forces, consts, plan):
            stopped = f"stopped at t = {t[i]:.3f} s: the state left a 10 m box or became non-finite"
            break
        done = i + 1
        x, v, f = st[K.S_X : K.S_X + 3].copy(), st[K.S_V : K.S_V + 3].copy(), forces[0].copy()
        u = np.asarray(controller(i, x, v, f), dtype=float)
        if u.shape != (3,):
            u = np.broadcast_to(u, (3,))
        K.advance(i, np.ascontiguousarray(u), st, forces, consts, plan, rows)
    _unpack(rows[:done], log)
    log.steps = done
    log.failure = judge(log, object_plan(scene, start, goal, var)[0], done, limits)
    if stopped:
        log.failure.insert(0, stopped)
    log.diverged = bool(log.failure)
    return log


def _constants(scene: TransportScene) -> np.ndarray:
    """The scene's constants in the compiled step's layout (:mod:`transport_kernel`)."""
    c = np.empty(K.N_CONST)
    c[K.C_HANDLE], c[K.C_CAPTURE] = scene.handle_offset, scene.grasp_capture
    c[K.C_KG], c[K.C_DG] = scene.grasp_stiffness, scene.grasp_damping
    c[K.C_WEIGHT] = -scene.object_mass * GRAVITY
    c[K.C_TABLE_H], c[K.C_TABLE_K] = scene.table_height, scene.table_stiffness
    c[K.C_TABLE_D], c[K.C_FRICTION] = scene.table_damping, scene.table_friction
    c[K.C_YAW_FRICTION] = scene.table_yaw_friction
    c[K.C_PARTNER_K], c[K.C_PARTNER_D] = scene.partner_stiffness, scene.partner_damping
    c[K.C_PARTNER_M], c[K.C_OBJECT_M] = scene.partner_mass, scene.object_mass
    c[K.C_YAW_INERTIA], c[K.C_DT] = scene.yaw_inertia, scene.dt
    return c


def _unpack(rows: np.ndarray, log: TransportLog) -> None:
    """The compiled step's log rows (done, 24) into ``log``'s first ``done`` rows."""
    done = len(rows)
    log.x[:done], log.dx[:done] = rows[:, K.L_X : K.L_X + 3], rows[:, K.L_V : K.L_V + 3]
    log.f[:done], log.u[:done] = rows[:, K.L_F : K.L_F + 3], rows[:, K.L_U : K.L_U + 3]
    log.object_position[:done] = rows[:, K.L_P : K.L_P + 3]
    log.object_yaw[:done] = rows[:, K.L_YAW]
    log.partner[:done] = rows[:, K.L_H : K.L_H + 3]
    log.partner_force[:done] = rows[:, K.L_FH : K.L_FH + 3]
    log.grasped[:done] = rows[:, K.L_CLOSED : K.L_CLOSED + 2] != 0.0


def partner_hand_contacts(t: np.ndarray, partner_force: np.ndarray) -> list:
    """The partner's hand's contacts with its handle, held to the ISO/TS 15066 limits of
    :data:`PARTNER_HAND_REGION`: ``t`` (T,) [s], ``partner_force`` (T, 3) [N] the grasp's
    force on the hand (:func:`compliant.safety.assess_contacts`; none for T < 2).

    A grasp held for seconds is one quasi-static contact: its first 0.5 s against the
    transient limit (280 N), the rest against the quasi-static limit (140 N). A simulated
    force below the limit is not a safety certification.
    """
    from compliant.safety import assess_contacts

    if len(t) < 2:
        return []
    return assess_contacts(t, partner_force, PARTNER_HAND_REGION)


def judge(log: TransportLog, object_path: np.ndarray, done: int, limits: FailureLimits):
    """Why the first ``done`` rows of ``log`` make a failed run (empty list if they do not):
    the object farther than ``limits.max_deviation_m`` from ``object_path`` (T, 3) [m], a
    grasp force, the robot's or the partner's, above ``limits.max_force_N``, or the force on
    the partner's hand above its ISO/TS 15066 limit (:func:`partner_hand_contacts`)."""
    if not done:
        return []
    deviation = np.linalg.norm(log.object_position[:done] - object_path[:done], axis=1).max()
    forces = np.concatenate([log.f[:done], log.partner_force[:done]])
    hand = partner_hand_contacts(log.t[:done], log.partner_force[:done])
    return (
        [f"the object {r}" for r in failure_reasons(limits, deviation_m=float(deviation))]
        + [
            f"a grasp: {r}"
            for r in failure_reasons(
                limits, peak_force_N=float(np.linalg.norm(forces, axis=1).max())
            )
        ]
        + contact_reasons(hand, "the partner's hand")
    )


def teacher(scene: TransportScene, start: Pose, goal: Pose, variation: Variation) -> Controller:
    """The teacher's hand guiding the gravity-compensated robot (kinesthetic teaching).

    It pulls the robot's hand with its own impedance toward its plan for the robot's handle
    (same path variation as the partner: the two humans carry together) and lifts half the
    load, so the recorded force is the pattern to be learnt.
    """
    p_plan, yaw_plan = object_plan(scene, start, goal, variation)
    handle = handle_points(scene, p_plan, yaw_plan, -1.0)
    timing = timeline(scene, variation)
    away = np.array([-0.15 * np.cos(goal.yaw), -0.15 * np.sin(goal.yaw), 0.15])
    path = hand_plan(timing, pregrasp(scene, start, -1.0) + variation.start_offset, handle, away)
    vel = np.gradient(path, scene.dt, axis=0)
    lift = load_share(timing)
    k, d = scene.teacher_stiffness, scene.teacher_damping

    def control(i, x, dx, f):
        # Unit apparent mass (Eq. 3): the teacher's force is the acceleration input u.
        return k * (path[i] - x) + d * (vel[i] - dx) + np.array([0.0, 0.0, lift[i]])

    return control


def random_variation(
    rng: np.random.Generator,
    bump_std=(0.0, 0.04, 0.04),
    end_error_std: float = 0.0,
    timing_std: float = 0.0,
    start_std: float = 0.0,
) -> Variation:
    """Human-like variability: a path bump, a placement error and a start offset (standard
    deviations in m) and a timing scale (relative standard deviation)."""
    end = np.zeros(3)
    end[:2] = end_error_std * rng.standard_normal(2)
    return Variation(
        bump=np.asarray(bump_std) * rng.standard_normal(3),
        partner_end_error=end,
        time_scale=float(1.0 + timing_std * rng.standard_normal()),
        start_offset=start_std * rng.standard_normal(3),
    )


def random_pose(rng: np.random.Generator, box: np.ndarray, max_yaw: float) -> Pose:
    """A pose with position uniform in ``box`` (3, 2) [m] and yaw uniform in ±max_yaw [rad]."""
    box = as_float_array("box", box, shape=(3, 2))
    return Pose(rng.uniform(box[:, 0], box[:, 1]), float(rng.uniform(-max_yaw, max_yaw)))


#: Where demonstrations start and end (m): x, y, z ranges of the object's centre.
START_BOX = np.array([[0.55, 0.70], [-0.35, -0.15], [0.0, 0.0]])
GOAL_BOX = np.array([[0.55, 0.70], [0.15, 0.35], [0.0, 0.0]])
MAX_YAW = np.deg2rad(25.0)


def record_demonstrations(
    scene: TransportScene, n_demos: int = 6, sample_every: int = 20, random_state=0
) -> tuple[DemoSet, list[tuple[Pose, Pose]]]:
    """Kinesthetic demonstrations with different initial and target object poses.

    Each demonstration draws a start pose, a goal pose and a shared path variation for the
    teacher and the partner (their pace varies by 3 %, which moves no placement: see
    :func:`timeline`), simulates the transport and records [t, x, ẋ, f] of the robot hand
    every ``sample_every`` simulation steps, with the two object frames (initial, target). The
    target frame is the pose the object was actually put down at.

    Returns
    -------
    demos : DemoSet
    poses : list of (start, goal) pairs
    """
    rng = as_generator(random_state)
    demos, poses = [], []
    for _ in range(n_demos):
        start = random_pose(rng, START_BOX, MAX_YAW)
        goal = random_pose(rng, GOAL_BOX, MAX_YAW)
        var = random_variation(rng, timing_std=0.03, start_std=0.02)
        log = simulate(
            scene,
            start,
            goal,
            teacher(scene, start, goal, var),
            var,
            robot_start=pregrasp(scene, start, -1.0) + var.start_offset,
        )
        if log.diverged:
            raise RuntimeError(f"record_demonstrations: a demonstration failed: {log.failure}")
        placed = Pose(log.object_position[-1].copy(), float(log.object_yaw[-1]))
        k = slice(None, None, sample_every)
        n = len(log.t[k])
        dx = log.dx[k] + scene.velocity_noise * rng.standard_normal((n, 3))
        f = log.f[k] + scene.force_noise * rng.standard_normal((n, 3))
        demo = Demonstration(log.t[k], log.x[k], dx=dx, f=f, frames=[start.frame(), placed.frame()])
        demos.append(demo)
        poses.append((start, placed))
    return DemoSet(demos), poses
