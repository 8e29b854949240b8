"""A torque-controlled arm simulated by MuJoCo, implementing :class:`~compliant.control.RobotModel`.

The built-in models are the KUKA LWR4+ (``assets/lwr4.xml``) and the Barrett WAM
(``assets/wam7.xml``), provenance in their headers. Torques go in through one motor per joint;
:meth:`MujocoArm.step` advances the simulation by one 1 ms step.

The control loop is kept thin: MuJoCo's ``mj_step`` is split into ``mj_step1`` (positions and
velocities: kinematics, mass matrix, bias forces, collisions) and ``mj_step2`` (forces,
accelerations, integration). After every :meth:`reset` and :meth:`step` the state is "ready":
``mj_step1`` has run, so the model queries at the current state (``arm.q``, ``arm.qd``) read
MuJoCo's results instead of recomputing them; :meth:`MujocoArm.dynamics` hands a compiled law
everything it reads in one call (the site's pose, ``mj_jacSite`` and ``mj_fullM`` into
preallocated arrays once a step, ``qfrc_bias``). Queries at any other configuration use a
second ``MjData`` and leave the simulation untouched.

While nothing touches the arm (no contact, no applied wrench), a step is one compiled call
(:mod:`compliant.sim.arm_kernel`): the command's check against the torque limits, MuJoCo's own
``mj_step2`` and ``mj_step1`` and, for the site the loop read last, ``mj_jacSite`` and
``mj_fullM`` — the C functions called by address, so the same numbers as through the
bindings, bit for bit (tested) — and the Python around it only reads the joint limits and
publishes the state. Otherwise the bindings are called as before; what a run is judged by
(saturation, refused commands, contacts, the joint-limit excess, MuJoCo's warning counters,
read by :meth:`MujocoArm.report`) is the same on both paths.

Rendering is optional: only :meth:`MujocoArm.render` touches OpenGL, nothing at import.
"""

from __future__ import annotations

import itertools
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from compliant.checks import as_float_array, check_positive
from compliant.control.robot import check_rotation, orientation_error
from compliant.sim.arm_model import Contact, Obstacle, _base_bodies, _compile, _name
from compliant.sim.failure import DEFAULT_LIMITS, FailureLimits, mujoco_warnings
from compliant.sim.failure import failure_reasons as _failure_reasons

ASSETS = Path(__file__).resolve().parent / "assets"
_F64 = np.dtype(np.float64)

# Report §2.4: the point-to-point motion goes from x(0) to g (base frame) at constant
# orientation. The built-in home configuration reaches x(0) with the tool pointing down.
REPORT_START = np.array([-0.56, -0.42, 0.22])  # m
REPORT_GOAL = np.array([-0.6, 0.18, 0.25])  # m
#: Flange orientation of the home pose: tool pointing down (flange z along −z of the base,
#: flange x along −x); with it, joint 7 mirrors joint 1 along the report's segment.
TOOL_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])

# Joint-space hold used when a command is refused: computed-torque PD with these
# accelerations gains (ω = 10 rad/s, critically damped), so it holds any model equally well.
_HOLD_KP = 100.0  # 1/s²
_HOLD_KD = 20.0  # 1/s


class MujocoArm:
    """An n-joint torque-controlled arm simulated by MuJoCo; a :class:`RobotModel`.

    Parameters
    ----------
    model_path : str or path
        MJCF file. Every degree of freedom must be a hinge or slide joint (no free or ball
        joints); torques enter through one ``motor`` actuator per joint (or, if the model has
        no actuator, directly as generalised forces without limits).
    obstacles : sequence of Obstacle
        Static objects added to the world body before compiling.
    home : array_like, shape (n,), optional
        Configuration used by :meth:`reset` without argument [rad]; default: the model's
        keyframe "home" if it has one, else zeros.

    Attributes
    ----------
    model_path : pathlib.Path
    model, data : mujoco.MjModel, mujoco.MjData
        The simulation; read freely, but change the state only through :meth:`reset`.
    n_joints : int
    dt : float
        Time step [s].
    joint_limits : ndarray, shape (n, 2)
        Lower and upper joint positions [rad or m] (±inf when unlimited).
    torque_limits : ndarray, shape (n,)
        Largest torque magnitude per joint [N m] (inf when unlimited).
    frames : tuple of str
        Names accepted by ``frame=``: the model's sites.
    bodies : tuple of str
        The model's body names (``"world"`` first).
    base_bodies : tuple of str
        The bodies whose frame is the world frame forward kinematics reports in: ``"world"``
        and every body welded to it (no joint on the way) at zero offset and rotation, such as
        the LWR4+'s and the WAM's ``"base"``.
    joint_names : tuple of str
        The joints' names in the order of ``q`` (one degree of freedom each).
    home_source : str
        Where :attr:`home` came from: ``"given"``, ``"keyframe 'home'"`` or ``"zeros"``
        (``"qpos0"`` for a user's arm loaded by :func:`compliant.sim.user_arm.load_user_arm`,
        the constructor for a user's MJCF file, which checks it first).
    """

    def __init__(self, model_path, obstacles: Sequence[Obstacle] = (), home=None):
        self.model_path = Path(os.fspath(model_path))
        if not self.model_path.is_file():
            raise ValueError(f"model_path: no such MJCF file: {self.model_path}")
        self.model = _compile(self.model_path, obstacles)
        m = self.model
        self._check_structure()
        self.data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)  # for queries at other configurations
        n = self.n_joints = int(m.nv)
        self.dt = float(m.opt.timestep)
        self.frames = tuple(_name(m, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(m.nsite))
        self._site_id = {name: i for i, name in enumerate(self.frames)}
        self._site_body = {name: int(m.site_bodyid[i]) for name, i in self._site_id.items()}
        self.bodies = tuple(_name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(m.nbody))
        self.base_bodies = _base_bodies(m, self.bodies)

        lim = np.full((n, 2), [-np.inf, np.inf])
        for j in range(m.njnt):
            if m.jnt_limited[j]:
                lim[m.jnt_dofadr[j]] = m.jnt_range[j]
        self.joint_limits = lim
        self._joint_lo_hi = (lim[:, 0].copy(), lim[:, 1].copy())
        self._setup_actuators()
        self._setup_sensor()
        self._tau_shape = (n,)
        from compliant.sim import arm_kernel  # Numba, loaded with the first arm

        self._command = arm_kernel.command

        self.joint_names = tuple(
            _name(m, mujoco.mjtObj.mjOBJ_JOINT, m.dof_jntid[i]) for i in range(n)
        )
        self.home_source = "given"
        if home is None:
            key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
            home = m.key_qpos[key].copy() if key >= 0 else np.zeros(n)
            self.home_source = "keyframe 'home'" if key >= 0 else "zeros"
        self.home = self._check_q("home", home)

        # Preallocated buffers for the loop, and views of the simulation's site poses (MjData
        # arrays stay valid for the life of the MjData; a view saves an index per query).
        self._jdot = np.zeros((6, n))
        self._jac = np.zeros((6, n))
        self._jac_rows = (self._jac[:3], self._jac[3:])
        d = self.data
        self._site_pose = [(d.site_xpos[i], d.site_xmat[i].reshape(3, 3)) for i in range(m.nsite)]
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._vec = np.zeros(n)
        # dynamics(): per site, J (6, n) with its row views, and x, R, M, n for queries at
        # other configurations; the state id of the step they were last filled at.
        self._dyn_J = [np.zeros((6, n)) for _ in range(m.nsite)]
        self._dyn_rows = [(J[:3], J[3:]) for J in self._dyn_J]
        self._dyn_tick = [-1] * m.nsite
        self._dyn_M = np.zeros((n, n))
        self._dyn_M_tick = -1
        self._dyn_x = [np.zeros(3) for _ in range(m.nsite)]
        self._dyn_R = [np.zeros((3, 3)) for _ in range(m.nsite)]
        self._dyn_bias = np.zeros(n)
        # ... and the addresses through which one compiled call runs MuJoCo's mj_jacSite and
        # mj_fullM into them (None: the bindings are called instead; arm_kernel).
        self._dyn_ptrs = [
            arm_kernel.dynamics_pointers(m, d, i, self._dyn_J[i], self._dyn_M)
            for i in range(m.nsite)
        ]
        self._jacobian_and_mass = arm_kernel.jacobian_and_mass
        # step(): the compiled step while nothing touches the arm (None: the bindings'), and
        # the site whose J the loop read last (-1: none since the reset), filled by the step.
        self._step_ptrs = self._dyn_ptrs if m.nsite and self._dyn_ptrs[0] is not None else None
        self._advance_kernel = arm_kernel.advance
        self._dyn_site = -1
        self._qfrc_bias = d.qfrc_bias
        self._state_id = 0  # counts published states (steps and resets)
        # The configuration (and velocities) the scratch data holds, as the bytes of their
        # float64 arrays (None: nothing valid), and whether its M and LDLᵀ factor are up to date.
        self._s_key: bytes | None = None
        self._s_vkey: bytes | None = None
        self._s_mass = False
        self._s_factor = False  # and its LDLᵀ factor
        self._perturbations: list[list] = []  # [body, site or None, wrench (6,), steps left]
        self._contacts: tuple[Contact, ...] = ()
        self._renderer = None
        self.reset()

    # ------------------------------------------------------------------ construction
    @classmethod
    def lwr4(cls, obstacles: Sequence[Obstacle] = (), home=None) -> MujocoArm:
        """The built-in KUKA LWR4+ (7 joints, 1 ms step); see ``assets/lwr4.xml``."""
        return cls(ASSETS / "lwr4.xml", obstacles=obstacles, home=home)

    @classmethod
    def wam(cls, obstacles: Sequence[Obstacle] = (), home=None) -> MujocoArm:
        """The built-in Barrett WAM (7 joints, 1 ms step); see ``assets/wam7.xml``.

        Its wrist is light and weak (J5–J7 limited to 3.4, 3.4, 1.4 N m): give controllers
        wrist gains to match, e.g. ``CartesianImpedance(arm, rotational_stiffness=2.0,
        rotational_damping=0.05)``.
        """
        return cls(ASSETS / "wam7.xml", obstacles=obstacles, home=home)

    def _check_structure(self):
        m = self.model
        bad = [
            j
            for j in range(m.njnt)
            if m.jnt_type[j] in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL)
        ]
        if bad or m.nq != m.nv or m.nv == 0:
            raise ValueError(
                f"model_path: {self.model_path.name} must have only hinge or slide joints "
                f"(got nq={m.nq}, nv={m.nv}, free or ball joints {bad})"
            )

    def _setup_actuators(self):
        m, n = self.model, self.n_joints
        self._act_identity = False
        if m.nu == 0:
            self._act_dof = None
            self.torque_limits = np.full(n, np.inf)
            return
        dof = np.full(m.nu, -1)
        for a in range(m.nu):
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                dof[a] = m.jnt_dofadr[m.actuator_trnid[a, 0]]
        is_motor = (m.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED) & (
            m.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE
        )
        if m.nu != n or np.any(dof < 0) or len(set(dof.tolist())) != n or not is_motor.all():
            raise ValueError(
                f"model_path: {self.model_path.name} must have exactly one motor actuator per "
                f"joint ({n} joints, {m.nu} actuators)"
            )
        gear = m.actuator_gear[:, 0] * m.actuator_gainprm[:, 0]
        self._act_dof = dof
        self._act_gear = gear.copy()
        self._act_identity = bool(np.array_equal(dof, np.arange(n)) and np.all(gear == 1.0))
        limits = np.full(n, np.inf)
        limited = m.actuator_ctrllimited.astype(bool)
        ctrl_max = np.minimum(
            np.abs(m.actuator_ctrlrange[:, 0]), np.abs(m.actuator_ctrlrange[:, 1])
        )
        limits[dof[limited]] = (ctrl_max * np.abs(gear))[limited]
        self.torque_limits = limits

    def _setup_sensor(self):
        m = self.model
        self._ft_adr = None
        fid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "flange_force")
        tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "flange_torque")
        if fid >= 0 and tid >= 0:
            site = int(m.sensor_objid[fid])
            body = int(m.site_bodyid[site])
            self._ft_adr = (int(m.sensor_adr[fid]), int(m.sensor_adr[tid]))
            self._ft_site = site
            # The sensor measures the joint force between the tool body and its parent, so it
            # also carries the weight of the bodies outboard of it: removed in wrist_wrench().
            self._ft_mass = float(m.body_subtreemass[body])

    # ----------------------------------------------------------------------- state
    @property
    def q(self) -> np.ndarray:
        """Joint positions (n,) [rad]; read-only, a new array after every step."""
        return self._q

    @property
    def qd(self) -> np.ndarray:
        """Joint velocities (n,) [rad/s]; read-only, a new array after every step."""
        return self._qd

    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return float(self.data.time)

    def reset(self, q=None, qd=None) -> None:
        """Put the arm at rest (or moving at ``qd``) in configuration ``q``; clear all loads.

        Parameters
        ----------
        q : array_like, shape (n,), optional
            Joint positions [rad]; default :attr:`home`. Must lie within the joint limits.
        qd : array_like, shape (n,), optional
            Joint velocities [rad/s]; default zero.

        Raises
        ------
        ValueError
            If ``q`` lies beyond a joint limit (naming the joint) or has the wrong shape.
        """
        m, d = self.model, self.data
        q = self.home if q is None else self._check_q("q", q)
        qd = np.zeros(self.n_joints) if qd is None else self._check_vec("qd", qd)
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q
        d.qvel[:] = qd
        self._perturbations.clear()
        self._xfrc_dirty = False
        self._contacts = ()
        self._n_steps = 0
        self._n_saturated_steps = 0
        self._saturated = np.zeros(self.n_joints, dtype=int)
        self._sat_last = -2  # step index of the last saturated step
        self._sat_run_start = 0  # and of the first step of its run
        self._sat_longest = 0  # longest run of consecutive saturated steps
        self._limit_excess = 0.0  # worst excursion past a joint limit [rad]
        self._n_refused = 0
        self._hold_q = None
        self._dyn_site = -1
        mujoco.mj_forward(m, d)  # everything, so sensors and contacts are valid at t = 0
        self._read_contacts()
        self._publish_state()

    def _publish_state(self):
        self._state_id += 1
        # Read-only copies: an array over an immutable bytes object is made read-only at
        # half the cost of a copy and a flag change.
        self._q = np.frombuffer(self._qpos.tobytes())
        self._qd = np.frombuffer(self._qvel.tobytes())

    # ---------------------------------------------------------------------- stepping
    def step(self, tau) -> None:
        """Apply joint torques ``tau`` for one time step and advance the simulation.

        Parameters
        ----------
        tau : array_like, shape (n,)
            Commanded joint torques [N m]. Torques beyond :attr:`torque_limits` are clipped
            and counted (see :meth:`report`). A command holding NaN or inf is refused: the arm
            then holds the position it had at the first refused step with gravity
            compensation and a joint PD (and a warning is issued once per reset).
        """
        d = self.data
        lim = self.torque_limits
        if self._act_identity:
            if self._step_ptrs is not None and not (
                self._perturbations or self._xfrc_dirty or self._contacts or d.ncon
            ):
                # The loop's case, touching nothing, in one compiled call: the command checked
                # and written as below, MuJoCo's mj_step2 and mj_step1 (and J and M for the
                # site the loop reads: dynamics()) by address (arm_kernel.advance).
                sid = self._dyn_site  # -1: J and M for no site (the last one's addresses)
                try:
                    done = self._advance_kernel(
                        tau, lim, self._ctrl, self._step_ptrs[sid], sid >= 0
                    )
                except TypeError:  # not a C-contiguous float64 array, as the signature wants
                    done = 0
                if done:
                    self._hold_q = None
                    if done == 1:  # arm_kernel.STEP1_LEFT: ctrl zero, perhaps MuJoCo's reset
                        if d.ncon:
                            self._read_contacts()
                        mujoco.mj_step1(self.model, d)
                    if d.nl:
                        self._measure_limit_excess()
                    self._n_steps += 1
                    tick = self._state_id = self._state_id + 1
                    if done == 2 and sid >= 0:  # arm_kernel.STEPPED: J and M are the new state's
                        self._dyn_tick[sid] = self._dyn_M_tick = tick
                    self._q = np.frombuffer(self._qpos.tobytes())
                    self._qd = np.frombuffer(self._qvel.tobytes())
                    return
            # In contact, under a load (or without MuJoCo's library by address): the command in
            # one compiled call, a float64 array (n,) within the limits and finite (NaN fails
            # the test too) written to the motors, then the bindings; anything else is checked
            # and handled below.
            try:
                written = self._command(tau, lim, self._ctrl)
            except TypeError:  # not a C-contiguous float64 array, as the signature wants
                written = False
            if written:
                self._hold_q = None
                self._advance(d)
                return
        if not (tau.__class__ is np.ndarray and tau.dtype is _F64):
            tau = np.asarray(tau, dtype=float)
        if tau.shape != self._tau_shape:
            raise ValueError(f"tau: expected shape ({self.n_joints},), got {tau.shape}")
        if False in (np.abs(tau) <= lim).tolist():
            if np.isfinite(tau).all():
                self._hold_q = None
            else:
                tau = self._refuse()
            over = np.abs(tau) > lim
            if over.any():
                self._count_saturation(over)
                tau = np.clip(tau, -lim, lim)
        else:
            self._hold_q = None
        if self._act_dof is None:
            d.qfrc_applied[:] = tau
        elif self._act_identity:
            self._ctrl[:] = tau
        else:
            d.ctrl[:] = tau[self._act_dof] / self._act_gear
        self._advance(d)

    def _advance(self, d) -> None:
        """Apply the pending wrenches, step the physics (``mj_step2`` then ``mj_step1``), read
        the contacts and the joint-limit excess, publish the new state."""
        if self._perturbations or self._xfrc_dirty:
            self._apply_perturbations()
        mujoco.mj_step2(self.model, d)
        if d.ncon or self._contacts:
            self._read_contacts()
        mujoco.mj_step1(self.model, d)
        if d.nl:  # a joint-limit constraint is active: mj_step1 found a joint at its limit
            self._measure_limit_excess()
        self._n_steps += 1
        self._publish_state()

    def _count_saturation(self, over: np.ndarray) -> None:
        """Count a step whose torque is clipped (``over``: (n,) bool, joints past the limit)."""
        self._saturated += over
        self._n_saturated_steps += 1
        i = self._n_steps
        if self._sat_last != i - 1:
            self._sat_run_start = i
        self._sat_last = i
        self._sat_longest = max(self._sat_longest, i - self._sat_run_start + 1)

    def _measure_limit_excess(self) -> None:
        lo, hi = self._joint_lo_hi
        q = self._qpos
        excess = max(float((lo - q).max()), float((q - hi).max()))
        if excess > self._limit_excess:
            self._limit_excess = excess

    def run(self, controller, n_steps: int) -> None:
        """Step ``n_steps`` times with ``tau = controller(arm)``; a convenience loop."""
        for _ in range(int(n_steps)):
            self.step(controller(self))

    def _refuse(self) -> np.ndarray:
        d = self.data
        self._n_refused += 1
        if self._n_refused == 1:
            warnings.warn(
                "MujocoArm.step: refused a non-finite torque command; holding position with "
                "gravity compensation (counted in report()['refused_commands'])",
                RuntimeWarning,
                stacklevel=3,
            )
        if self._hold_q is None:
            self._hold_q = d.qpos.copy()
        acc = _HOLD_KP * (self._hold_q - d.qpos) - _HOLD_KD * d.qvel
        mujoco.mj_mulM(self.model, d, self._vec, acc)
        return self._vec + d.qfrc_bias

    def report(self) -> dict:
        """Counters since the last reset: steps, torque saturation, refused commands, and what
        :meth:`failure_reasons` judges a run by.

        Returns
        -------
        dict
            ``steps`` (int), ``saturated_steps`` (steps with at least one clipped torque),
            ``saturated_per_joint`` (list of n ints), ``longest_saturation_s`` (longest run of
            consecutive saturated steps [s]), ``refused_commands`` (non-finite commands
            replaced by the hold), ``joint_limit_excess_rad`` (farthest a joint went past its
            range [rad], 0 if none did), ``mujoco_warnings`` (MuJoCo's warning counters that
            fired, e.g. ``{"mjWARN_BADQACC": 1}``: an unstable integration, after which MuJoCo
            reset the state), ``finite`` (the state is finite now), ``time`` [s].
        """
        return {
            "steps": self._n_steps,
            "saturated_steps": self._n_saturated_steps,
            "saturated_per_joint": self._saturated.tolist(),
            "longest_saturation_s": self._sat_longest * self.dt,
            "refused_commands": self._n_refused,
            "joint_limit_excess_rad": self._limit_excess,
            "mujoco_warnings": mujoco_warnings(self.data),
            "finite": bool(np.isfinite(self._qpos).all() and np.isfinite(self._qvel).all()),
            "time": self.time,
        }

    def failure_reasons(self, limits: FailureLimits = DEFAULT_LIMITS) -> list[str]:
        """Why the run since the last reset failed, by :mod:`compliant.sim.failure`'s limits.

        Judged on what the arm alone knows: a non-finite state, MuJoCo's warnings, a joint
        past its range by more than ``limits.joint_limit_tolerance_rad``, the torque saturated
        for longer than ``limits.max_saturation_s``, and refused (non-finite) commands. The
        deviation from a plan and contact forces belong to the scene: its owner adds them.

        Returns
        -------
        list of str
            Empty for a run that did not fail.
        """
        r = self.report()
        reasons = _failure_reasons(
            limits,
            finite=r["finite"],
            warnings=r["mujoco_warnings"],
            joint_limit_excess_rad=r["joint_limit_excess_rad"],
            longest_saturation_s=r["longest_saturation_s"],
        )
        if r["refused_commands"]:
            reasons.append(
                f"{r['refused_commands']} non-finite torque commands were refused (the arm "
                "held its position instead)"
            )
        return reasons

    # ------------------------------------------------------------- external loads
    def apply_wrench(self, target: str, wrench, duration: float) -> None:
        """Apply an external wrench to a body or at a site for ``duration`` seconds.

        Parameters
        ----------
        target : str
            A frame (site, e.g. "flange", "elbow"): the force acts at the site's origin. Or a
            body name: the force acts at the body's origin.
        wrench : array_like, shape (6,) or (3,)
            Force [N] then torque [N m] in the base frame; a (3,) array is a pure force.
        duration : float
            Seconds from now; rounded to whole steps, at least one.
        """
        w = as_float_array("wrench", wrench, ndim=1)
        if w.shape not in ((3,), (6,)):
            raise ValueError(f"wrench: expected shape (6,) or (3,), got {w.shape}")
        w = np.concatenate([w, np.zeros(3)]) if w.shape == (3,) else w.copy()
        duration = check_positive("duration", duration)
        steps = max(1, round(duration / self.dt))
        if target in self._site_id:
            body, site = self._site_body[target], self._site_id[target]
        else:
            body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, target)
            site = None
            if body <= 0:
                raise ValueError(
                    f"target: expected a frame {list(self.frames)} or a moving body name, "
                    f"got {target!r}"
                )
        self._perturbations.append([body, site, w, steps])

    def clear_wrenches(self) -> None:
        """Remove every external wrench."""
        self._perturbations.clear()
        self._xfrc_dirty = False
        self.data.xfrc_applied[:] = 0.0

    def _apply_perturbations(self):
        d = self.data
        xfrc = d.xfrc_applied
        xfrc[:] = 0.0
        for p in self._perturbations:
            body, site, w, _ = p
            point = d.site_xpos[site] if site is not None else d.xpos[body]
            # xfrc_applied acts at the body's centre of mass: move the force's line of action.
            xfrc[body, :3] += w[:3]
            xfrc[body, 3:] += w[3:] + np.cross(point - d.xipos[body], w[:3])
            p[3] -= 1
        # Applied this step; the next step clears xfrc_applied if nothing is left.
        self._xfrc_dirty = bool(self._perturbations)
        self._perturbations = [p for p in self._perturbations if p[3] > 0]

    def wrist_wrench(self, frame: str = "world") -> np.ndarray:
        """Wrench (6,) that the environment exerts on the tool, from the flange F/T sensor.

        Parameters
        ----------
        frame : {"world", "sensor"}
            Express force [N] and torque [N m] (about the flange origin) in the base frame or
            in the flange site's frame.

        Notes
        -----
        The reading of the last completed step. MuJoCo's sensor gives the force the tool
        body transmits to the arm; its sign is flipped and the static weight of the 1 g tool
        is removed, so the result is zero at rest without contact. The tool's inertial force
        (≤ 1 g × its acceleration) is not removed.
        """
        if self._ft_adr is None:
            raise ValueError("frame: this model has no flange_force/flange_torque sensors")
        if frame not in ("world", "sensor"):
            raise ValueError(f"frame: expected 'world' or 'sensor', got {frame!r}")
        d = self.data
        fa, ta = self._ft_adr
        R = d.site_xmat[self._ft_site].reshape(3, 3)
        f = -(R @ d.sensordata[fa : fa + 3]) - self._ft_mass * self.model.opt.gravity
        t = -(R @ d.sensordata[ta : ta + 3])
        w = np.concatenate([f, t])
        if frame == "sensor":
            w = np.concatenate([R.T @ f, R.T @ t])
        return w

    def contact_forces(self) -> tuple[Contact, ...]:
        """Active contacts of the last completed step, with their forces; see :class:`Contact`."""
        return self._contacts

    def _read_contacts(self):
        m, d = self.model, self.data
        out = []
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            mujoco.mj_contactForce(m, d, i, f6)
            frame = c.frame.reshape(3, 3)  # rows: normal, tangent 1, tangent 2
            g1, g2 = int(c.geom1), int(c.geom2)
            out.append(
                Contact(
                    body1=_name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g1]),
                    body2=_name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g2]),
                    geom1=_name(m, mujoco.mjtObj.mjOBJ_GEOM, g1),
                    geom2=_name(m, mujoco.mjtObj.mjOBJ_GEOM, g2),
                    position=c.pos.copy(),
                    normal=frame[0].copy(),
                    force=frame.T @ f6[:3],
                    distance=float(c.dist),
                )
            )
        self._contacts = tuple(out)

    # ------------------------------------------------------------- RobotModel queries
    def _data_at(self, q, qd=None, mass: bool = False):
        """MjData holding kinematics (and M, velocities) for q (and qd)."""
        if (q is self._q or _same(q, self._q)) and (
            qd is None or qd is self._qd or _same(qd, self._qd)
        ):
            return self.data  # ready: mj_step1 computed all of it for the current state
        m, d = self.model, self._scratch
        if self._s_key is None or not _same_bytes(q, self._s_key):
            q = self._check_vec("q", q)
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            self._s_key = q.tobytes()
            self._s_mass = False
            self._s_factor = False
            self._s_vkey = None
        if mass and not self._s_mass:
            mujoco.mj_makeM(m, d)
            self._s_mass = True
            self._s_factor = False
        if qd is not None and (self._s_vkey is None or not _same_bytes(qd, self._s_vkey)):
            qd = self._check_vec("qd", qd)
            d.qvel[:] = qd
            mujoco.mj_comVel(m, d)
            self._s_vkey = qd.tobytes()
        return d

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia M(q), (n, n) [kg m²]; symmetric positive definite."""
        d = self._data_at(q, mass=True)
        M = np.empty((self.n_joints, self.n_joints))
        mujoco.mj_fullM(self.model, d, M)
        return M

    def bias(self, q, qd) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques n(q, q̇), (n,) [N m].

        Inverse dynamics at zero acceleration (joint damping and contacts excluded): the arm
        obeys ``M q̈ + n = τ + τ_ext − D q̇``.
        """
        d = self._data_at(q, qd)
        if d is self.data:
            return d.qfrc_bias.copy()
        out = np.empty(self.n_joints)
        mujoco.mj_rne(self.model, d, 0, out)
        return out

    def solve_mass(self, q, B) -> np.ndarray:
        """``M(q)⁻¹ Bᵀ`` transposed back: solves ``M X = B`` for the rows of ``B``.

        Optional fast path beyond the RobotModel protocol (controllers use it when present):
        MuJoCo's own sparse LDLᵀ factor, about 1 µs instead of a dense Cholesky.

        Parameters
        ----------
        q : array_like, shape (n,)
        B : ndarray, shape (k, n)
            k right-hand sides, one per row (C-contiguous float64).

        Returns
        -------
        ndarray, shape (k, n)
            Row i is ``M⁻¹ B[i]``.
        """
        d = self._data_at(q, mass=True)
        if d is self._scratch and not self._s_factor:
            mujoco.mj_factorM(self.model, d)
            self._s_factor = True
        if not (B.__class__ is np.ndarray and B.dtype is _F64 and B.flags.c_contiguous):
            B = np.ascontiguousarray(B, dtype=float)
        if B.ndim != 2 or B.shape[1] != self.n_joints:
            raise ValueError(f"B: expected shape (k, {self.n_joints}), got {B.shape}")
        X = np.empty_like(B)
        mujoco.mj_solveM(self.model, d, X, B)
        return X

    def dynamics(self, q, qd, frame: str = "flange"):
        """What a torque law reads at (q, q̇), in one call: x, R, J, M and n.

        Optional fast path beyond the RobotModel protocol (the compiled laws of
        :mod:`compliant.control` use it when present). At the current state (``arm.q``,
        ``arm.qd`` themselves) it reads MuJoCo's own results of the step: the site's pose,
        ``mj_jacSite`` and ``mj_fullM`` into preallocated arrays (once per step and frame, in
        one compiled call, or by the step itself for the frame read at the step before) and
        ``qfrc_bias``; elsewhere it computes them on the scratch data, as the single queries do.

        Parameters
        ----------
        q, qd : ndarray, shape (n,)
            Joint positions [rad] and velocities [rad/s].
        frame : str

        Returns
        -------
        x : ndarray, shape (3,)
            Position of ``frame`` [m], base frame.
        R : ndarray, shape (3, 3)
            Its rotation.
        J : ndarray, shape (6, n)
            Its geometric Jacobian (linear rows, then angular), as :meth:`jacobian`.
        M : ndarray, shape (n, n)
            :meth:`mass_matrix` [kg m²].
        n : ndarray, shape (n,)
            :meth:`bias` [N m].

        Notes
        -----
        The arrays are the arm's own, not copies: they hold these values until the next
        :meth:`step`, :meth:`reset` or :meth:`dynamics` call; copy what must outlive that.
        """
        try:
            sid = self._site_id[frame]
        except (KeyError, TypeError):
            sid = self._site(frame)  # raises, naming the frames
        if q is self._q and qd is self._qd:  # the loop's case: the simulation's own state
            tick = self._state_id
            self._dyn_site = sid  # the next step fills J and M for it
            jac, mass = self._dyn_tick[sid] != tick, self._dyn_M_tick != tick
            if jac or mass:
                ptrs = self._dyn_ptrs[sid]
                if ptrs is not None:  # MuJoCo's own functions, in one compiled call
                    self._jacobian_and_mass(ptrs, jac, mass)
                else:
                    if jac:
                        mujoco.mj_jacSite(self.model, self.data, *self._dyn_rows[sid], sid)
                    if mass:
                        mujoco.mj_fullM(self.model, self.data, self._dyn_M)
                self._dyn_tick[sid] = self._dyn_M_tick = tick
            x, R = self._site_pose[sid]
            return x, R, self._dyn_J[sid], self._dyn_M, self._qfrc_bias
        m, d = self.model, self._data_at(q, qd, mass=True)
        J, x, R = self._dyn_J[sid], self._dyn_x[sid], self._dyn_R[sid]
        self._dyn_tick[sid] = self._dyn_M_tick = -1  # the buffers no longer hold the state's
        mujoco.mj_jacSite(m, d, *self._dyn_rows[sid], sid)
        mujoco.mj_fullM(m, d, self._dyn_M)
        x[:] = d.site_xpos[sid]
        R.flat[:] = d.site_xmat[sid]
        if d is self.data:
            self._dyn_bias[:] = d.qfrc_bias
        else:
            mujoco.mj_rne(m, d, 0, self._dyn_bias)
        return x, R, J, self._dyn_M, self._dyn_bias

    def gravity(self, q) -> np.ndarray:
        """Gravity torques g(q) = n(q, 0), (n,) [N m]."""
        return self.bias(q, np.zeros(self.n_joints))

    def _site(self, frame: str) -> int:
        try:
            return self._site_id[frame]
        except KeyError:
            raise ValueError(f"frame: expected one of {list(self.frames)}, got {frame!r}") from None

    def forward_kinematics(self, q, frame: str = "flange") -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and rotation (3, 3) of ``frame`` in the base frame."""
        sid = self._site(frame)
        if q is self._q:  # the loop's case, first: the simulation's own poses
            x, R = self._site_pose[sid]
            return x.copy(), R.copy()
        d = self._data_at(q)
        return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()

    def jacobian(self, q, frame: str = "flange") -> np.ndarray:
        """Geometric Jacobian of ``frame``, (6, n): linear rows [m/rad] then angular [1]."""
        sid = self._site(frame)
        mujoco.mj_jacSite(self.model, self._data_at(q), *self._jac_rows, sid)
        return self._jac.copy()

    def point_velocities(self, Q, Qd, frame: str = "flange") -> tuple[np.ndarray, np.ndarray]:
        """Position (T, 3) [m] and J(q) q̇ (T, 3) [m/s] of ``frame`` at the rows of Q, Qd (T, n):
        :meth:`forward_kinematics` and :meth:`jacobian` row by row, the same MuJoCo calls
        and numbers without their per-query checks (an optional fast path)."""
        sid, m, d, jac = self._site(frame), self.model, self._scratch, self._jac
        self._s_key = None  # the scratch data no longer hold the state they held
        P, V = np.empty((len(Q), 3)), np.empty((len(Q), 3))
        for i in range(len(Q)):
            d.qpos[:] = Q[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            P[i] = d.site_xpos[sid]
            mujoco.mj_jacSite(m, d, *self._jac_rows, sid)
            V[i] = jac[:3] @ Qd[i]
        return P, V

    def jacobian_dot_qdot(self, q, qd, frame: str = "flange") -> np.ndarray:
        """``J̇ q̇``, (6,): linear [m/s²] then angular [rad/s²] acceleration of ``frame`` at q̈ = 0."""
        sid = self._site(frame)
        d = self._data_at(q, qd)
        jd = self._jdot
        mujoco.mj_jacDot(self.model, d, jd[:3], jd[3:], d.site_xpos[sid], self._site_body[frame])
        return jd @ (qd if d is self._scratch else d.qvel)

    # ------------------------------------------------------------ inverse kinematics
    def inverse_kinematics(
        self,
        position,
        rotation=None,
        q0=None,
        frame: str = "flange",
        tol: float = 1e-6,
        max_iter: int = 200,
    ) -> np.ndarray:
        """Joint positions that put ``frame`` at ``position`` (and ``rotation``).

        Damped least squares (Levenberg–Marquardt with an adaptive damping) from ``q0``, with
        a weak pull towards ``q0`` in the null space and the joints kept 2° inside their
        limits. Several seeds are tried if the first one fails.

        Parameters
        ----------
        position : array_like, shape (3,)
            Target position of the frame [m], base frame.
        rotation : array_like, shape (3, 3), optional
            Target orientation; ``None`` solves for the position only.
        q0 : array_like, shape (n,), optional
            Seed and preferred posture [rad]; default :attr:`home`.
        tol : float
            Largest position error [m] (and orientation error [rad]) accepted.

        Returns
        -------
        ndarray, shape (n,)

        Raises
        ------
        ValueError
            If the target lies outside the workspace (beyond the arm's reach, or no
            solution within the joint limits), naming the target and the residual.
        """
        x_t = as_float_array("position", position, shape=(3,))
        R_t = None if rotation is None else check_rotation("rotation", rotation)
        q0 = self.home if q0 is None else self._check_q("q0", q0)
        sid = self._site(frame)
        reach = self._reach(frame)
        base = self._chain_base()
        if np.linalg.norm(x_t - base) > reach + 1e-9:
            raise ValueError(
                f"position: {np.round(x_t, 4).tolist()} is outside the workspace of frame "
                f"{frame!r}: {np.linalg.norm(x_t - base):.3f} m from the first joint, reach "
                f"{reach:.3f} m"
            )
        rng = np.random.default_rng(0)
        seeds = [q0, self.home] + [
            np.clip(q0 + rng.normal(scale=0.5, size=self.n_joints), *self._inner_limits().T)
            for _ in range(6)
        ]
        best = (np.inf, None)
        for seed in seeds:
            q, err = self._solve_ik(x_t, R_t, seed, q0, sid, tol, max_iter)
            if err <= tol:
                return q
            best = min(best, (err, q), key=lambda b: b[0])
        raise ValueError(
            f"position: {np.round(x_t, 4).tolist()}"
            + ("" if R_t is None else " with the given rotation")
            + f" is outside the workspace of frame {frame!r} within the joint limits "
            f"(best residual {best[0]:.2e} after {len(seeds)} seeds)"
        )

    def _solve_ik(self, x_t, R_t, q, q_pref, sid, tol, max_iter):
        m, d = self.model, self._scratch
        lo, hi = self._inner_limits().T
        q = np.clip(np.array(q, dtype=float), lo, hi)
        rows = 3 if R_t is None else 6
        J = np.zeros((6, self.n_joints))
        lam = 1e-2

        def residual(q):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            e = x_t - d.site_xpos[sid]
            if R_t is not None:
                e = np.concatenate([e, orientation_error(R_t, d.site_xmat[sid].reshape(3, 3))])
            return e

        e = residual(q)
        err = float(np.abs(e).max())
        for _ in range(max_iter):
            if err <= tol:
                break
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, J[:3], J[3:], sid)
            A = J[:rows]
            H = A @ A.T
            step = A.T @ np.linalg.solve(H + lam * np.eye(rows), e)
            # Secondary task: drift towards the preferred posture inside the null space.
            N = np.eye(self.n_joints) - np.linalg.pinv(A) @ A
            step += 0.05 * N @ (q_pref - q)
            q_new = np.clip(q + step, lo, hi)
            e_new = residual(q_new)
            err_new = float(np.abs(e_new).max())
            if err_new < err:
                q, e, err = q_new, e_new, err_new
                lam = max(lam * 0.3, 1e-8)
            else:
                lam *= 10.0
                residual(q)  # restore the scratch data at q
                if lam > 1e6:
                    break
        self._s_key = None  # the scratch data no longer matches its cache
        return q, err

    def _inner_limits(self) -> np.ndarray:
        margin = np.deg2rad(2.0)
        lim = self.joint_limits.copy()
        lim[:, 0] += margin
        lim[:, 1] -= margin
        return lim

    def _chain_base(self) -> np.ndarray:
        d = self._scratch
        d.qpos[:] = 0.0
        mujoco.mj_kinematics(self.model, d)
        self._s_key = None
        j0 = int(np.argmin(self.model.jnt_dofadr))
        return d.xanchor[j0].copy()

    def _reach(self, frame: str) -> float:
        """Upper bound of the distance from the first joint to ``frame`` [m]."""
        m, d = self.model, self._scratch
        d.qpos[:] = 0.0
        mujoco.mj_kinematics(m, d)
        self._s_key = None
        body = self._site_body[frame]
        chain = []
        while body > 0:
            chain.extend(j for j in range(m.njnt) if m.jnt_bodyid[j] == body)
            body = int(m.body_parentid[body])
        pts = [d.site_xpos[self._site(frame)]] + [d.xanchor[j] for j in chain]
        return sum(float(np.linalg.norm(a - b)) for a, b in itertools.pairwise(pts))

    # ------------------------------------------------------------------- checks
    def _check_vec(self, name: str, v) -> np.ndarray:
        return as_float_array(name, v, shape=(self.n_joints,))

    def _check_q(self, name: str, q) -> np.ndarray:
        q = self._check_vec(name, q)
        lo, hi = self.joint_limits.T
        bad = np.flatnonzero((q < lo) | (q > hi))
        if bad.size:
            j = int(bad[0])
            jname = _name(self.model, mujoco.mjtObj.mjOBJ_JOINT, self.model.dof_jntid[j])
            raise ValueError(
                f"{name}: joint {j} ({jname}) = {q[j]:.4f} rad is beyond its limits "
                f"[{lo[j]:.4f}, {hi[j]:.4f}] rad"
            )
        return q.copy()

    # ------------------------------------------------------------------ rendering
    def render(self, width: int = 640, height: int = 480, camera: str | int = -1) -> np.ndarray:
        """An RGB image (height, width, 3) of the current state; needs an OpenGL context.

        Optional: nothing else in the package renders. Set ``MUJOCO_GL=egl`` or ``osmesa``
        for headless machines.
        """
        if self._renderer is None or (self._renderer.width, self._renderer.height) != (
            width,
            height,
        ):
            try:
                self._renderer = mujoco.Renderer(self.model, height=height, width=width)
            except Exception as exc:  # no display or GL library: say what to do
                raise RuntimeError(
                    f"render: could not create an OpenGL context ({exc}); set MUJOCO_GL to "
                    "'egl' or 'osmesa' on a headless machine"
                ) from exc
        self._renderer.update_scene(self.data, camera=camera)
        return self._renderer.render()


def _same(a, b: np.ndarray) -> bool:
    """Whether ``a`` equals the float64 array ``b`` entry by entry (bit for bit when ``a`` is a
    float64 array too: one bytes comparison, a third of NumPy's ``array_equal`` at this size)."""
    if a.__class__ is np.ndarray and a.dtype is _F64 and a.shape == b.shape:
        return a.tobytes() == b.tobytes()
    return bool(np.array_equal(a, b))


def _same_bytes(a, key: bytes) -> bool:
    """Whether ``a`` is the float64 array whose bytes are ``key`` (False for anything else)."""
    return a.__class__ is np.ndarray and a.dtype is _F64 and a.tobytes() == key
