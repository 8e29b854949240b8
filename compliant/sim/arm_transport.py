"""The collaborative transport of report §1.3 with the MuJoCo LWR4+ as the robot.

The task-space world (:mod:`compliant.sim.transport`) gives the robot hand the dynamics of
Eq. 3, ``ẍ = u + f``, by assumption. Here that hand is the tool of the torque-controlled arm:
the robot's command u becomes the desired acceleration ``ẍ_d = u + f`` of the hand point, the
operational-space law (:class:`~compliant.control.OperationalSpace`) turns it into joint
torques, cancelling the measured wrist wrench so that the arm's own inertia is hidden (a unit
apparent mass, as Eq. 3 is written), and f is read from the wrist force/torque sensor. The
object and the partner's hand are bodies of the same MuJoCo scene.

Scene (``assets/lwr4_transport.xml``, built by :func:`build_scene`):

- **World frame = the task-space world's frame**, so the TP-GMM learnt there applies as is.
  The arm's base is at :data:`ARM_BASE` = (−0.10, 0, −0.45) m with its axes along the world's
  (a pure translation): on a pedestal behind the table, 0.35 m below the table top, so that
  the hand's whole path (x 0.10…0.50 m, |y| ≤ 0.3 m, z 0…0.4 m for the demonstrated boxes)
  keeps the elbow between about 50° and 110° with the tool pointing down.
- **Hand point** x: the site "grip" on the arm's tool body, 0.02 m along the flange z axis.
  The flange is held at :data:`~compliant.sim.arm.TOOL_DOWN` (z down, x along −x of the world)
  by the operational-space law's rotational gains; the object's yaw is free in the grasp.
- **Object**: a free 4 kg body, handles at ±0.3 m along its x axis, resting on a table box
  (MuJoCo contact, Coulomb friction 0.6) with its centre at the table height z = 0.
- **Partner's hand**: a 2 kg body on three slide joints, gravity compensated; its impedance
  towards the same minimum-jerk plan as in the task-space world (same :class:`Variation`,
  same anticipatory lifting force) is applied each step as an external force.
- **Grasps**: explicit spring–dampers, the task-space world's model made three-dimensional.
  A grasp closes, during the grasp window, when the hand is within ``grasp_capture`` of its
  handle, anchored where it touches; the force ``k (a − x) + c (ȧ − ẋ)`` with the scene's
  ``grasp_stiffness`` k and ``grasp_damping`` c acts on the hand and its opposite on the
  object at the anchor a. Each grasp also keeps the handle upright in the hand (a tilt
  spring–damper, :data:`GRASP_TILT_STIFFNESS`, about the horizontal axes of the object only:
  the handle turns freely about its vertical axis); without it the object could spin freely
  about the line through its two point grasps. Equality constraints were not used: their
  softness depends on the effective mass MuJoCo computes, and the reference of the learnt
  behaviour is this spring–damper.
- **Sensor**: the LWR4+'s flange F/T sensor. MuJoCo reports the force the tool transmits to
  the arm; :meth:`ArmTransportWorld.wrist_wrench` flips its sign and removes the 1 g tool's
  weight, so ``f`` is the force the object exerts on the robot's hand, as in the task-space
  world. It is the reading of the last completed step (one step, 1 ms, old).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from compliant.checks import as_float_array
from compliant.control.operational_space import OperationalSpace
from compliant.sim import arm_transport_kernel as _kernel
from compliant.sim.arm import ASSETS, TOOL_DOWN
from compliant.sim.failure import (
    DEFAULT_LIMITS,
    FailureLimits,
    contact_reasons,
    failure_reasons,
    joint_limit_excess,
    longest_run_s,
    mujoco_warnings,
)
from compliant.sim.transport import (
    Pose,
    TransportLog,
    TransportScene,
    Variation,
    object_plan,
    partner_hand_contacts,
    partner_plan,
    pregrasp,
    timeline,
)

SCENE_PATH = ASSETS / "lwr4_transport.xml"
#: World position of the arm's base [m]; its axes are the world's.
ARM_BASE = np.array([-0.10, 0.0, -0.45])
#: Height of the room floor [m] (lwr4.xml's floor plane is moved there).
FLOOR_HEIGHT = -0.80
#: The hand point (site "grip") lies this far along the flange z axis [m].
GRIP_OFFSET = 0.02
#: Constant flange orientation during the task: the tool points down.
GRIP_ORIENTATION = TOOL_DOWN
#: Tilt spring and damper of a grasp [N·m/rad], [N·m·s/rad]: roll and pitch of the handle in
#: the hand. The object's roll inertia (0.017 kg m²) on two of them rings at 49 rad/s with a
#: damping ratio of 0.4, well inside the 1 ms step.
GRASP_TILT_STIFFNESS = 20.0
GRASP_TILT_DAMPING = 0.5

#: Controller of the robot hand: ``u = controller(step, x, dx, f)``, all (3,), u in m/s².
Controller = Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray]

# The LWR4+ kinematics (lwr4.xml) used by the closed-form start configuration; checked
# against the compiled model by ArmTransportWorld.hand_configuration.
_SHOULDER_HEIGHT = 0.31  # m, base to the A2 axis
_UPPER_ARM = 0.40  # m, A2 to A4
_FOREARM = 0.39  # m, A4 to A6
_WRIST_TO_FLANGE = 0.078  # m, A6 to the flange
_N_ARM = 7
_ARM_JOINTS = ("a1", "a2", "a3", "a4", "a5", "a6", "a7")


def build_scene(scene: TransportScene | None = None, base=ARM_BASE) -> mujoco.MjModel:
    """Compile the transport scene with the LWR4+ (see the module docstring).

    Parameters
    ----------
    scene : TransportScene, optional
        Object mass, handle offset, table height and partner mass are taken from it.
    base : array_like, shape (3,)
        World position of the arm's base [m] (no rotation).

    Returns
    -------
    mujoco.MjModel
    """
    scene = scene or TransportScene()
    base = as_float_array("base", base, shape=(3,))
    spec = mujoco.MjSpec.from_file(str(SCENE_PATH))
    # The edits MJCF's <include> cannot make (see the header of lwr4_transport.xml).
    spec.body("base").pos = base
    spec.geom("floor").pos = [0.0, 0.0, FLOOR_HEIGHT]
    spec.body("tool").add_site(name="grip", pos=[0.0, 0.0, GRIP_OFFSET], size=[0.012] * 3)
    spec.delete(spec.key("home"))
    pedestal = spec.geom("pedestal")
    half = 0.5 * (base[2] - FLOOR_HEIGHT)
    if half <= 0:
        raise ValueError(f"base: must lie above the floor at z = {FLOOR_HEIGHT} m, got {base}")
    pedestal.pos = [base[0], base[1], FLOOR_HEIGHT + half]
    pedestal.size = [0.1, half, 0.0]

    obj = spec.body("object")
    box = spec.geom("object_box")
    half_height = float(box.size[2])
    table = spec.geom("table")
    top = scene.table_height - half_height
    table.pos = [table.pos[0], table.pos[1], 0.5 * (top + FLOOR_HEIGHT)]
    table.size = [table.size[0], table.size[1], 0.5 * (top - FLOOR_HEIGHT)]
    length = 2.0 * scene.handle_offset
    box.size = [scene.handle_offset, box.size[1], half_height]
    width, height = 2.0 * box.size[1], 2.0 * half_height
    m = scene.object_mass
    obj.mass = m
    obj.inertia = [
        m * (width**2 + height**2) / 12.0,
        m * (length**2 + height**2) / 12.0,
        m * (length**2 + width**2) / 12.0,
    ]
    obj.pos = [0.6, -0.25, scene.table_height]
    spec.site("robot_handle").pos = [-scene.handle_offset, 0.0, 0.0]
    spec.site("partner_handle").pos = [scene.handle_offset, 0.0, 0.0]
    spec.body("partner").mass = scene.partner_mass
    return spec.compile()


@dataclass
class ArmTransportLog(TransportLog):
    """:class:`~compliant.sim.transport.TransportLog` of a run on the arm, plus the arm's side.

    ``x, dx`` are the hand point (site "grip"), ``f`` the wrist sensor's force as the
    controller read it (world frame, the force of the object on the hand). Extra attributes:

    Attributes
    ----------
    q : ndarray, shape (T, 7)
        Joint positions [rad].
    tau : ndarray, shape (T, 7)
        Applied joint torques [N m] (after clipping to the torque limits).
    orientation_error : ndarray, shape (T,)
        Angle between the flange's orientation and :data:`GRIP_ORIENTATION` [rad].
    object_tilt : ndarray, shape (T,)
        Angle between the object's z axis and the vertical [rad] (its roll and pitch, which
        the task-space world holds at zero).
    grasp_force : ndarray, shape (T, 3)
        The robot grasp's spring–damper force on the hand at the step [N], without the
        sensor's delay and the tool's inertia.
    report : dict
        ``steps``, ``saturated_steps`` (steps with at least one clipped torque),
        ``saturated_per_joint``, ``joint_limit_margin_deg`` (smallest distance of a joint to
        its limit), ``wall_time_s``, ``us_per_step``, ``realtime_factor``, and what the run
        is judged by (:mod:`compliant.sim.failure`): ``object_deviation_m`` (largest
        distance of the object's centre from its planned path), ``peak_grasp_force_N``
        (largest robot grasp force), ``joint_limit_excess_rad``, ``longest_saturation_s``,
        ``mujoco_warnings`` and ``failure`` (list of str: why the run failed, empty if it
        did not; also ``log.failure``, and ``diverged`` is set exactly when it is not empty).
    """

    q: np.ndarray = field(default_factory=lambda: np.zeros((0, _N_ARM)))
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, _N_ARM)))
    orientation_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    object_tilt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    grasp_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    report: dict = field(default_factory=dict)


class ArmTransportWorld:
    """The compiled transport scene, its state, the grasps, and the arm as a RobotModel.

    The arm's 7 joints are the first degrees of freedom of the scene; the object (free joint)
    and the partner's hand (3 slide joints) are separate kinematic trees, so the arm's mass
    matrix is the leading 7×7 block of the scene's and its bias forces the first 7 entries.
    Like :class:`~compliant.sim.arm.MujocoArm`, the model queries at the current state read
    what ``mj_step1`` computed; queries at another configuration use a scratch ``MjData``.

    Parameters
    ----------
    scene : TransportScene, optional
    base : array_like, shape (3,)
        World position of the arm's base [m].

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    n_joints : int
        7.
    dt : float
        Time step [s] (1 ms).
    frames : tuple of str
        The arm's sites, accepted by ``frame=``: shoulder, elbow, wrist, flange, grip.
    torque_limits : ndarray, shape (7,)
        [N m].
    joint_limits : ndarray, shape (7, 2)
        [rad].
    closed : list of bool
        Robot's and partner's grasp closed.
    """

    def __init__(self, scene: TransportScene | None = None, base=ARM_BASE):
        self.scene = scene or TransportScene()
        self.base = as_float_array("base", base, shape=(3,)).copy()
        m = self.model = build_scene(self.scene, self.base)
        self.data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        self.n_joints = _N_ARM
        self.dt = float(m.opt.timestep)
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in _ARM_JOINTS]
        if [int(m.jnt_dofadr[j]) for j in ids] != list(range(_N_ARM)):
            raise ValueError("scene: the arm's joints must be the first 7 degrees of freedom")
        self.joint_limits = np.array([m.jnt_range[j] for j in ids])
        self.torque_limits = np.abs(m.actuator_ctrlrange[:, 1]).copy()

        def sid(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)

        def bid(name):
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        arm_bodies = set()
        b = bid("tool")
        while b > 0:
            arm_bodies.add(b)
            b = int(m.body_parentid[b])
        self.frames = tuple(
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i)
            for i in range(m.nsite)
            if int(m.site_bodyid[i]) in arm_bodies
        )
        self._site_id = {name: sid(name) for name in self.frames}
        self._site_body = {name: int(m.site_bodyid[i]) for name, i in self._site_id.items()}
        self._grip, self._flange = sid("grip"), sid("flange")
        self._tool, self._object, self._partner = bid("tool"), bid("object"), bid("partner")
        self._tool_mass = float(m.body_subtreemass[self._tool])
        fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "flange_force")
        tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "flange_torque")
        self._f_adr, self._t_adr = int(m.sensor_adr[fid]), int(m.sensor_adr[tid])
        oj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object")
        self._oq, self._ov = int(m.jnt_qposadr[oj]), int(m.jnt_dofadr[oj])
        pj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "partner_x")
        self._pq, self._pv = int(m.jnt_qposadr[pj]), int(m.jnt_dofadr[pj])

        nv = m.nv
        self._M = np.zeros((nv, nv))
        self._jp, self._jr = np.zeros((3, nv)), np.zeros((3, nv))
        self._vel6 = np.zeros(6)
        self._rne = np.zeros(nv)
        self._dyn_J, self._dyn_M = np.zeros((6, _N_ARM)), np.zeros((_N_ARM, _N_ARM))
        # Views of MjData's arrays, whose memory MuJoCo never moves.
        d = self.data
        self._qpos_arm, self._qvel_arm = d.qpos[:_N_ARM], d.qvel[:_N_ARM]
        self._ctrl, self._partner_xfrc = d.ctrl, d.xfrc_applied[self._partner, :3]
        self._bias_arm = d.qfrc_bias[:_N_ARM]
        self.closed = [False, False]
        self._anchor = np.zeros((2, 3))  # grasp rest offsets, object frame [m]
        self._forces = np.zeros((2, 3))  # the grasps' forces on the hands [N]
        self.robot_grasp_force, self.partner_grasp_force = self._forces
        self._tick = self._vel_tick = 0  # the state's count, and that of _vel6
        sc = self.scene
        self._grasp_ids = np.array(
            [self._object, self._ov, self._grip, self._flange, self._tool, self._partner]
            + [self._pq, self._pv],
            dtype=np.int64,
        )
        self._grasp_gains = np.array(
            [sc.grasp_stiffness, sc.grasp_damping, GRASP_TILT_STIFFNESS, GRASP_TILT_DAMPING]
        )
        self._sensor_ids = np.array(
            [self._flange, self._grip, self._f_adr, self._t_adr], dtype=np.int64
        )
        self.reset(np.zeros(_N_ARM), Pose(np.array([0.6, -0.25, 0.0]), 0.0), np.zeros(3))

    # ------------------------------------------------------------------ state
    def reset(self, q, object_pose: Pose, partner_position) -> None:
        """Arm at rest in ``q`` [rad], object at rest at ``object_pose``, partner's hand at
        rest at ``partner_position`` (3,) [m]; grasps open, no external force.

        The state is "ready" as after :meth:`step`: the sensors hold the reading of the arm
        holding itself up with its gravity torques.
        """
        m, d = self.model, self.data
        q = as_float_array("q", q, shape=(_N_ARM,))
        lo, hi = self.joint_limits.T
        if np.any(q < lo) or np.any(q > hi):
            j = int(np.flatnonzero((q < lo) | (q > hi))[0])
            raise ValueError(f"q: joint a{j + 1} = {q[j]:.4f} rad is beyond its limits")
        mujoco.mj_resetData(m, d)
        d.qpos[:_N_ARM] = q
        o = self._oq
        d.qpos[o : o + 3] = as_float_array("object_pose.position", object_pose.position, shape=(3,))
        half = 0.5 * float(object_pose.yaw)
        d.qpos[o + 3 : o + 7] = [math.cos(half), 0.0, 0.0, math.sin(half)]
        d.qpos[self._pq : self._pq + 3] = as_float_array(
            "partner_position", partner_position, shape=(3,)
        )
        self.closed = [False, False]
        self.robot_grasp_force[:] = 0.0
        self.partner_grasp_force[:] = 0.0
        mujoco.mj_forward(m, d)
        # Sensors as if the arm had been holding itself up: a first reading without the
        # jolt of a zero-torque start.
        d.ctrl[:] = d.qfrc_bias[:_N_ARM]
        mujoco.mj_forward(m, d)
        self._publish()

    def _publish(self):
        self._tick += 1
        # Read-only copies (frombuffer of bytes), the cheapest at 1 kHz.
        self.q = np.frombuffer(self._qpos_arm.tobytes())
        self.qd = np.frombuffer(self._qvel_arm.tobytes())

    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return float(self.data.time)

    def grip_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Hand point position (3,) [m] and velocity (3,) [m/s], world frame."""
        return self.data.site_xpos[self._grip].copy(), self._grip_velocity()[3:].copy()

    def _grip_velocity(self) -> np.ndarray:
        """[ω; v] (6,) of the grip site, world frame, computed once per state."""
        if self._vel_tick != self._tick:
            mujoco.mj_objectVelocity(
                self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._grip, self._vel6, 0
            )
            self._vel_tick = self._tick
        return self._vel6

    def object_pose(self) -> tuple[np.ndarray, float]:
        """Object centre (3,) [m] and yaw [rad] in (−π, π]."""
        d = self.data
        R = d.xmat[self._object]
        return d.xpos[self._object].copy(), math.atan2(R[3], R[0])

    def partner_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Partner's hand position (3,) [m] and velocity (3,) [m/s]."""
        p, v = self._pq, self._pv
        return self.data.qpos[p : p + 3].copy(), self.data.qvel[v : v + 3].copy()

    def wrist_wrench(self, about: str = "flange") -> np.ndarray:
        """Wrench (6,) the environment exerts on the tool, world frame, from the F/T sensor.

        Parameters
        ----------
        about : {"flange", "grip"}
            Point the torque is taken about: the sensor's origin, or the hand point (where
            the operational-space law expects the wrench of its controlled frame).

        Returns
        -------
        ndarray, shape (6,)
            Force [N], then torque [N m]. MuJoCo's sensor gives the force the tool transmits
            to the arm in the flange frame: rotated to the world, sign flipped and the 1 g
            tool's weight removed, as :meth:`MujocoArm.wrist_wrench`. The reading of the last
            completed step.
        """
        if about not in ("flange", "grip"):
            raise ValueError(f"about: expected 'flange' or 'grip', got {about!r}")
        d, out = self.data, np.empty(6)
        _kernel.wrist_wrench(
            d.site_xmat,
            d.site_xpos,
            d.sensordata,
            self.model.opt.gravity,
            self._tool_mass,
            self._sensor_ids,
            about == "grip",
            out,
        )
        return out

    def _sensing(self, scene: TransportScene) -> tuple:
        """The first arguments of :func:`~compliant.sim.arm_transport_kernel.sense`: the
        MjData arrays it reads, their indices and the constants (``scene``'s partner)."""
        d = self.data
        ids = np.array(
            [self._flange, self._grip, self._f_adr, self._t_adr, self._object, self._pq]
            + [self._pv],
            dtype=np.int64,
        )
        consts = np.concatenate(
            [
                self.model.opt.gravity,
                [self._tool_mass, scene.partner_stiffness, scene.partner_damping],
                GRIP_ORIENTATION.ravel(),
            ]
        )
        arrays = (d.site_xpos, d.site_xmat, d.xpos, d.xmat, d.qpos, d.qvel, d.sensordata)
        return tuple(np.asarray(a, dtype=float) for a in arrays), ids, consts

    # ------------------------------------------------------------------ grasps
    def update_grasps(self, window: bool) -> None:
        """Open both grasps outside the grasp window; inside it, close each open grasp whose
        hand is within ``grasp_capture`` of its handle, anchored where the hand is."""
        if not window:
            self.closed = [False, False]
            return
        if self.closed[0] and self.closed[1]:
            return
        d, sc = self.data, self.scene
        R = d.xmat[self._object].reshape(3, 3)
        p = d.xpos[self._object]
        hands = (d.site_xpos[self._grip], d.qpos[self._pq : self._pq + 3])
        for j, side in enumerate((-1.0, 1.0)):
            if self.closed[j]:
                continue
            handle = p + side * sc.handle_offset * R[:, 0]
            if np.linalg.norm(hands[j] - handle) < sc.grasp_capture:
                self.closed[j] = True
                self._anchor[j] = R.T @ (hands[j] - p)  # object frame, handle offset included

    def _apply_grasps(self) -> None:
        """Grasp forces and torques of the current state into ``xfrc_applied``."""
        d = self.data
        closed = (bool(self.closed[0]), bool(self.closed[1]))
        _kernel.grasp_wrenches(
            d.xmat,
            d.xpos,
            d.xipos,
            d.qpos,
            d.qvel,
            d.site_xpos,
            d.site_xmat,
            self._grip_velocity() if closed[0] else self._vel6,
            closed,
            self._anchor,
            self._grasp_ids,
            self._grasp_gains,
            d.xfrc_applied,
            self._forces,
        )

    def step(self, tau, partner_force) -> None:
        """Apply joint torques ``tau`` (7,) [N m] (not clipped here) and the partner's own
        force (3,) [N] for one step, with the grasp forces of the current state."""
        d = self.data
        self._apply_grasps()
        self._partner_xfrc += partner_force
        self._ctrl[:] = tau
        mujoco.mj_step2(self.model, d)
        mujoco.mj_step1(self.model, d)
        self._publish()

    # -------------------------------------------------------------- RobotModel
    def _data_at(self, q, qd=None, mass: bool = False):
        if (q is self.q or np.array_equal(q, self.q)) and (
            qd is None or qd is self.qd or np.array_equal(qd, self.qd)
        ):
            return self.data  # mj_step1 computed everything at the current state
        m, s = self.model, self._scratch
        q = as_float_array("q", q, shape=(_N_ARM,))
        s.qpos[:] = self.data.qpos
        s.qpos[:_N_ARM] = q
        s.qvel[:] = self.data.qvel
        if qd is not None:
            s.qvel[:_N_ARM] = as_float_array("qd", qd, shape=(_N_ARM,))
        mujoco.mj_kinematics(m, s)
        mujoco.mj_comPos(m, s)
        if mass:
            mujoco.mj_makeM(m, s)
        mujoco.mj_comVel(m, s)
        return s

    def _frame(self, frame: str) -> int:
        try:
            return self._site_id[frame]
        except KeyError:
            raise ValueError(f"frame: expected one of {list(self.frames)}, got {frame!r}") from None

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia of the arm (7, 7) [kg m²], armature included."""
        d = self._data_at(q, mass=True)
        mujoco.mj_fullM(self.model, d, self._M)
        return self._M[:_N_ARM, :_N_ARM].copy()

    def bias(self, q, qd) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques of the arm (7,) [N m]."""
        d = self._data_at(q, qd)
        if d is self.data:
            return d.qfrc_bias[:_N_ARM].copy()
        mujoco.mj_rne(self.model, d, 0, self._rne)
        return self._rne[:_N_ARM].copy()

    def dynamics(self, q, qd, frame: str = "flange"):
        """What a torque law reads at (q, q̇), in one call: x, R, J, M and n of the arm.

        The fast path of the compiled laws (:func:`~compliant.control.robot.robot_dynamics`,
        as :meth:`MujocoArm.dynamics <compliant.sim.arm.MujocoArm.dynamics>`): at the current
        state MuJoCo's own results of the step, ``mj_jacSite`` and ``mj_fullM`` into
        preallocated arrays; elsewhere the scratch data, as the single queries.

        Returns
        -------
        x, R, J, M, n : ndarray, shapes (3,), (3, 3), (6, 7), (7, 7), (7,)
            As :meth:`forward_kinematics`, :meth:`jacobian`, :meth:`mass_matrix` and
            :meth:`bias`. The world's own arrays, not copies: they hold these values until
            the next :meth:`step`, :meth:`reset` or :meth:`dynamics` call.
        """
        sid = self._frame(frame)
        m, d = self.model, self._data_at(q, qd, mass=True)
        jp, jr, J, M = self._jp, self._jr, self._dyn_J, self._dyn_M
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        mujoco.mj_fullM(m, d, self._M)
        _kernel.arm_block(jp, jr, self._M, _N_ARM, J, M)
        if d is self.data:
            bias = self._bias_arm
        else:
            mujoco.mj_rne(m, d, 0, self._rne)
            bias = self._rne[:_N_ARM]
        return d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3), J, M, bias

    def forward_kinematics(self, q, frame: str = "flange") -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and rotation (3, 3) of ``frame`` in the world frame."""
        sid = self._frame(frame)
        d = self._data_at(q)
        return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()

    def jacobian(self, q, frame: str = "flange") -> np.ndarray:
        """Geometric Jacobian of ``frame`` (6, 7): linear rows [m/rad], then angular."""
        sid = self._frame(frame)
        d = self._data_at(q)
        mujoco.mj_jacSite(self.model, d, self._jp, self._jr, sid)
        return np.concatenate([self._jp[:, :_N_ARM], self._jr[:, :_N_ARM]])

    def jacobian_dot_qdot(self, q, qd, frame: str = "flange") -> np.ndarray:
        """``J̇ q̇`` (6,) of ``frame`` [m/s², rad/s²]."""
        sid = self._frame(frame)
        d = self._data_at(q, qd)
        jp, jr, out = self._jp, self._jr, np.empty(6)
        mujoco.mj_jacDot(self.model, d, jp, jr, d.site_xpos[sid], self._site_body[frame])
        _kernel.rows_times(jp, jr, d.qvel, _N_ARM, out)
        return out

    # --------------------------------------------------------- start configuration
    def hand_configuration(self, position) -> np.ndarray:
        """Joint positions (7,) that put the hand point at ``position`` (3,) [m, world] with
        the flange at :data:`GRIP_ORIENTATION`, in closed form.

        The arm stays in the vertical plane through its base and the wrist (q3 = q5 = 0),
        elbow up; joint 7 undoes joint 1 so that the flange keeps its orientation.

        Raises
        ------
        ValueError
            If the position is out of reach or needs a joint beyond its limits.
        """
        x = as_float_array("position", position, shape=(3,))
        flange = x - self.base - GRIP_ORIENTATION[:, 2] * GRIP_OFFSET
        v = flange - GRIP_ORIENTATION[:, 2] * _WRIST_TO_FLANGE - [0.0, 0.0, _SHOULDER_HEIGHT]
        r, h = math.hypot(v[0], v[1]), v[2]
        a, b = _UPPER_ARM, _FOREARM
        c4 = (r * r + h * h - a * a - b * b) / (2.0 * a * b)
        if not -1.0 < c4 < 1.0:
            raise ValueError(
                f"position: {np.round(x, 4).tolist()} is out of the arm's reach "
                f"(wrist {math.hypot(r, h):.3f} m from the shoulder, reach {a + b:.3f} m)"
            )
        q1 = math.atan2(v[1], v[0])
        q4 = math.acos(c4)  # bend of the elbow
        tilt = math.atan2(r, h) - math.atan2(b * math.sin(q4), a + b * math.cos(q4))
        q2 = -tilt  # joint 2 turns about −y: a negative angle leans the upper arm forward
        q6 = tilt + q4 - math.pi  # the flange's z axis ends up pointing down
        q = np.array([q1, q2, 0.0, q4, 0.0, q6, q1])
        lo, hi = self.joint_limits.T
        if np.any(q < lo) or np.any(q > hi):
            j = int(np.flatnonzero((q < lo) | (q > hi))[0])
            raise ValueError(
                f"position: {np.round(x, 4).tolist()} needs joint a{j + 1} = "
                f"{np.rad2deg(q[j]):.1f}° beyond its limits"
            )
        got, R = self.forward_kinematics(q, "grip")
        if np.abs(got - x).max() > 1e-6 or np.abs(R - GRIP_ORIENTATION).max() > 1e-6:
            raise ValueError("position: the closed-form configuration does not match the model")
        return q


def simulate_on_arm(
    scene: TransportScene,
    start: Pose,
    goal: Pose,
    controller: Controller,
    partner_variation: Variation | None = None,
    robot_start=None,
    world: ArmTransportWorld | None = None,
    n_steps: int | None = None,
    rotational_stiffness: float = 400.0,
    rotational_damping: float = 40.0,
    friction_compensation: bool = False,
    limits: FailureLimits = DEFAULT_LIMITS,
) -> ArmTransportLog:
    """Run the cooperative transport once with the arm as the robot.

    Each step: read the hand point's x, ẋ and the wrist force f; ``u = controller(step, x,
    ẋ, f)``; joint torques from the operational-space law for the hand acceleration
    ``u + f`` (Eq. 3 with a unit apparent mass), cancelling the measured wrist wrench and
    holding the flange at :data:`GRIP_ORIENTATION`; torques clipped to the limits (counted).

    Parameters
    ----------
    scene : TransportScene
    start, goal : Pose
        The object's initial pose and the target the partner carries it to.
    controller : callable
        ``u = controller(step, x, dx, f)`` [m/s²], as for
        :func:`compliant.sim.transport.simulate`.
    partner_variation : Variation, optional
        The partner's departure from the nominal plan.
    robot_start : array_like, shape (3,), optional
        Where the hand starts at rest [m]; its pre-grasp pose by default.
    world : ArmTransportWorld, optional
        A scene to reuse (it is reset); built for ``scene`` by default.
    n_steps : int, optional
        Stop after this many steps (default the whole grid, ``len(scene.times)``).
    rotational_stiffness, rotational_damping : float
        Orientation gains of the operational-space law [1/s²], [1/s].
    friction_compensation : bool
        Add the model's viscous joint damping ``D q̇`` to the torque. Off by default: in
        lwr4.xml that damping stands for the friction the robot's joint torque controller
        leaves, a disturbance the MI feedback has to absorb (it slows a free hand moving at
        0.1 m/s by up to ~0.3 m/s² in z); on, the hand renders Eq. 3 to the integration error.
    limits : FailureLimits
        When the run counts as failed (:mod:`compliant.sim.failure`): the object's centre
        farther than ``max_deviation_m`` from its planned path (:func:`object_plan`, with
        the partner's variation), a grasp force, the robot's or the partner's, above
        ``max_force_N``, the force on the partner's hand above its ISO/TS 15066 limit
        (:func:`~compliant.sim.transport.partner_hand_contacts`), a joint past its
        range by more than ``joint_limit_tolerance_rad``, the torque saturated for longer
        than ``max_saturation_s``, any MuJoCo warning. (The robot hand's own plan is its
        controller's business, not known here.)

    Returns
    -------
    ArmTransportLog
        ``log.report["failure"]`` lists why the run failed and ``log.diverged`` is True when
        it is not empty. The run stops early when the state leaves a 10 m box, becomes
        non-finite or MuJoCo reports an unstable integration (``mjWARN_BADQACC``, after
        which MuJoCo resets its state); the rows after that stay zero.
    """
    world = world or ArmTransportWorld(scene)
    if world.scene != scene:
        raise ValueError("world: built for another TransportScene than scene")
    var = partner_variation or Variation()
    timing = timeline(scene, var)  # the partner's timing decides when the object is put down
    t = timing.times
    n = len(t) if n_steps is None else min(int(n_steps), len(t))
    partner_path, partner_vel, lift = partner_plan(scene, start, goal, var)
    x0 = pregrasp(scene, start, -1.0) if robot_start is None else robot_start
    q0 = world.hand_configuration(x0)
    world.reset(q0, start, partner_path[0])
    osc = OperationalSpace(
        world,
        frame="grip",
        orientation=GRIP_ORIENTATION,
        rotational_stiffness=rotational_stiffness,
        rotational_damping=rotational_damping,
        posture=q0,
    )

    T = len(t)
    log = ArmTransportLog.zeros(
        t,
        q=np.zeros((T, _N_ARM)),
        tau=np.zeros((T, _N_ARM)),
        orientation_error=np.zeros(T),
        object_tilt=np.zeros(T),
        grasp_force=np.zeros((T, 3)),
        timing=timing,
    )
    d = world.data
    lim = world.torque_limits
    damping = world.model.dof_damping[:_N_ARM].copy() if friction_compensation else None
    saturated = np.zeros(_N_ARM, dtype=int)
    n_saturated = 0
    raw_yaw = np.zeros(T)
    saturated_at = np.zeros(T, dtype=bool)
    bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
    stopped = ""
    tic = time.perf_counter()
    done = 0
    X, DX, F, P = log.x, log.dx, log.f, log.object_position
    sensed = world._sensing(scene)
    wrench, partner_force = np.empty(6), np.empty(3)
    unstable = d.warning[bad_qacc]  # a live view of MuJoCo's counter
    for i in range(n):
        world.update_grasps(timing.t_grasp <= t[i] < timing.t_release)
        # The state into this step's log rows: x, dx and f are views of them.
        x, dx, f, p_obj = X[i], DX[i], F[i], P[i]
        ok, raw_yaw[i], log.object_tilt[i], log.orientation_error[i] = _kernel.sense(
            *sensed,
            world._grip_velocity(),
            (partner_path[i], partner_vel[i], lift[i]),
            (x, dx, f, p_obj, log.partner[i]),
            wrench,
            partner_force,
        )
        if not (ok and unstable.number == 0):
            stopped = _stop_reason(x, p_obj, t[i])
            break
        log.u[i] = controller(i, x, dx, f)
        tau = osc.torque(world.q, world.qd, log.u[i] + f, wrench=wrench)
        if damping is not None:
            tau = tau + damping * world.qd
        if _kernel.saturate(tau, lim, saturated):  # clipped in place, per joint counted
            n_saturated += 1
            saturated_at[i] = True
        log.grasped[i] = world.closed
        log.q[i], log.tau[i] = world.q, tau
        world.step(tau, partner_force)
        log.partner_force[i] = world.partner_grasp_force
        log.grasp_force[i] = world.robot_grasp_force
        done = i + 1
    wall = time.perf_counter() - tic
    # Yaw continuous from the start's (atan2 wraps at ±π).
    yaw = np.unwrap(raw_yaw[:done])
    if done:
        yaw += 2.0 * np.pi * np.round((start.yaw - yaw[0]) / (2.0 * np.pi))
    log.object_yaw[:done] = yaw
    lo, hi = world.joint_limits.T
    qs = log.q[:done]
    margin = float(np.minimum(qs - lo, hi - qs).min()) if done else float("nan")
    p_plan, _ = object_plan(scene, start, goal, var)
    judged = {
        "object_deviation_m": float(
            np.linalg.norm(log.object_position[:done] - p_plan[:done], axis=1).max()
            if done
            else 0.0
        ),
        "peak_grasp_force_N": float(
            np.linalg.norm(log.grasp_force[:done], axis=1).max() if done else 0.0
        ),
        "peak_partner_grasp_force_N": float(
            np.linalg.norm(log.partner_force[:done], axis=1).max() if done else 0.0
        ),
        "joint_limit_excess_rad": joint_limit_excess(qs, world.joint_limits),
        "longest_saturation_s": longest_run_s(saturated_at[:done], world.dt),
        "mujoco_warnings": mujoco_warnings(d),
    }
    reasons = [
        "the object " + r for r in failure_reasons(limits, deviation_m=judged["object_deviation_m"])
    ]
    # Both grasps, as the task-space world judges them (compliant.sim.transport.judge).
    for who, key in (("robot", "peak_grasp_force_N"), ("partner", "peak_partner_grasp_force_N")):
        reasons += [
            f"the {who}'s grasp: " + r for r in failure_reasons(limits, peak_force_N=judged[key])
        ]
    reasons += contact_reasons(
        partner_hand_contacts(log.t[:done], log.partner_force[:done]), "the partner's hand"
    )
    reasons += failure_reasons(
        limits,
        warnings=judged["mujoco_warnings"],
        joint_limit_excess_rad=judged["joint_limit_excess_rad"],
        longest_saturation_s=judged["longest_saturation_s"],
    )
    if stopped:
        reasons.insert(0, stopped)
    if osc.n_refused:
        reasons.append(f"{osc.n_refused} non-finite commands were refused (the arm held instead)")
    log.diverged = bool(reasons)
    log.failure, log.steps = reasons, done
    log.report = {
        "steps": done,
        "saturated_steps": n_saturated,
        "saturated_per_joint": saturated.tolist(),
        "refused_commands": osc.n_refused,
        "joint_limit_margin_deg": float(np.rad2deg(margin)),
        "wall_time_s": wall,
        "us_per_step": wall / max(done, 1) * 1e6,
        "realtime_factor": done * world.dt / wall if wall > 0 else float("inf"),
        **judged,
        "failure": reasons,
    }
    return log


def _stop_reason(x: np.ndarray, p_obj: np.ndarray, t: float) -> str:
    """Why the loop stopped at time ``t`` [s]: a non-finite state or one beyond 10 m."""
    if not (np.isfinite(x).all() and np.isfinite(p_obj).all()):
        return f"stopped at t = {t:.3f} s: a state became non-finite"
    if max(np.abs(x).max(), np.abs(p_obj).max()) >= 10.0:
        return f"stopped at t = {t:.3f} s: the hand or the object left the 10 m box"
    return f"stopped at t = {t:.3f} s: MuJoCo reported an unstable integration"
