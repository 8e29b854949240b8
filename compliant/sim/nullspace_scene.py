"""The null-space impedance scene of report §3.3 (Fig. 8–9): the stroke, the tool and the post.

Scene constants and geometry shared by :mod:`compliant.experiments.nullspace` (which builds
the scene for its settings and runs the rollouts) and :mod:`compliant.plots.nullspace`
(which draws the post): the wiping stroke's start, direction and length, the tilted tool
orientation, the post (a capsule standing on the floor, :func:`post_obstacle`), and the
elbow's self-motion on the LWR4+ (:class:`SwivelKinematics`). The stated scene is described
in :mod:`compliant.experiments.nullspace`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from compliant.control.robot import orientation_error
from compliant.sim.arm import TOOL_DOWN, MujocoArm, Obstacle

#: Start of the stroke [m]: 0.62 m from the base axis at the azimuth of the report's x(0).
STROKE_START = np.array([-0.496, -0.372, 0.22])
#: Stroke direction (unit, horizontal) and length [m]: 30 cm sideways, perpendicular to the
#: radial direction at the start.
STROKE_DIRECTION = np.array([-0.6, 0.8, 0.0])
STROKE_LENGTH = 0.30
#: Tool orientation: TOOL_DOWN tilted by 50° about a horizontal axis (base frame).
TOOL_TILT_DEG = 50.0
TOOL_TILT_AXIS = np.array([-0.2272, -0.9739, 0.0])
#: The post: a vertical capsule (radius, half-length of its cylinder) [m] whose rounded top is
#: at POST_TOP; only its top matters, its foot is below the floor.
POST_XY = np.array([-0.384, -0.032])
POST_RADIUS = 0.04
POST_TOP = 0.421
POST_NAME = "post"


def tool_rotation() -> np.ndarray:
    """The tool orientation R_d (3, 3) held along the stroke."""
    axis = TOOL_TILT_AXIS / np.linalg.norm(TOOL_TILT_AXIS)
    tilt = Rotation.from_rotvec(math.radians(TOOL_TILT_DEG) * axis).as_matrix()
    return tilt @ TOOL_DOWN


def post_obstacle(xy=POST_XY) -> Obstacle:
    """The post as an :class:`~compliant.sim.arm.Obstacle` (a capsule standing on the floor).

    Parameters
    ----------
    xy : array_like, shape (2,)
        Horizontal position of its axis [m]; default the scene's, on the elbow's path.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.shape != (2,) or not np.isfinite(xy).all():
        raise ValueError(f"xy: expected 2 finite coordinates [m], got {xy!r}")
    half = 0.5 * (POST_TOP - POST_RADIUS)  # cylinder half-length: the foot reaches z = 0 − r
    return Obstacle(
        POST_NAME,
        "capsule",
        (POST_RADIUS, half),
        (float(xy[0]), float(xy[1]), POST_TOP - POST_RADIUS - half),
    )


class SwivelKinematics:
    """The elbow's self-motion of a 7-joint S-R-S arm (the LWR4+) and its inverse kinematics.

    With the flange pose fixed the shoulder S and wrist W are fixed, and the elbow E can only
    move on the circle of centre C and radius h about the line S–W (link lengths
    a = |SE|, b = |EW|). Its swivel φ is measured from the upward direction v (the base z
    axis made orthogonal to S–W) towards w = u × v, u the unit vector from S to W.

    Uses its own ``MjData``: the simulation's state is never touched.

    Parameters
    ----------
    arm : MujocoArm
        Any LWR4+ model (with or without obstacles).
    margin : float
        Joint-limit margin [rad] of the reachable swivel arc.
    """

    def __init__(self, arm: MujocoArm, margin: float = math.radians(2.0)):
        m = self.model = arm.model
        self.data = mujoco.MjData(m)
        self._site = {
            n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n)
            for n in ("shoulder", "elbow", "wrist", "flange")
        }
        self.lower = arm.joint_limits[:, 0] + margin
        self.upper = arm.joint_limits[:, 1] - margin
        self.set(np.zeros(m.nq))
        pos = {n: self.data.site_xpos[i].copy() for n, i in self._site.items()}
        self.shoulder = pos["shoulder"]
        self.a = float(np.linalg.norm(pos["elbow"] - pos["shoulder"]))
        self.b = float(np.linalg.norm(pos["wrist"] - pos["elbow"]))
        self.hand = float(np.linalg.norm(pos["flange"] - pos["wrist"]))
        # The arm's collision geoms (link capsules and the tool); obstacles are world geoms.
        self.links = [g for g in range(m.ngeom) if m.geom_contype[g] and m.geom_bodyid[g] > 0]
        self._J = np.zeros((9, m.nv))
        self._fromto = np.zeros(6)

    def set(self, q: np.ndarray) -> None:
        """Forward kinematics of the private data at ``q``."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)

    def site(self, name: str) -> np.ndarray:
        return self.data.site_xpos[self._site[name]]

    def circle(self, x: np.ndarray, R: np.ndarray):
        """Centre C (3,), radius h [m] and the unit vectors u, v, w of the swivel circle."""
        wrist = x - self.hand * R[:, 2]
        u = wrist - self.shoulder
        c = float(np.linalg.norm(u))
        u = u / c
        along = (self.a**2 + c**2 - self.b**2) / (2.0 * c)
        h = math.sqrt(max(self.a**2 - along**2, 0.0))
        v = np.array([0.0, 0.0, 1.0]) - u[2] * u
        v /= np.linalg.norm(v)
        return self.shoulder + along * u, h, u, v, np.cross(u, v)

    def elbow_at(self, x, R, phi: float) -> np.ndarray:
        C, h, _, v, w = self.circle(x, R)
        return C + h * (math.cos(phi) * v + math.sin(phi) * w)

    def swivel_of(self, x, R, point) -> float:
        """Swivel [rad] of the circle point closest to ``point`` (3,)."""
        C, _, _, v, w = self.circle(x, R)
        e = point - C
        return math.atan2(e @ w, e @ v)

    def solve(self, x, R, elbow, q, iters: int = 30, tol: float = 1e-10):
        """Joints putting the flange at (x, R) and the elbow at ``elbow`` (Gauss–Newton).

        Returns the configuration and the largest residual [m or rad].
        """
        m, d, J = self.model, self.data, self._J
        fl, el = self._site["flange"], self._site["elbow"]
        q = np.array(q, dtype=float)
        err = np.inf
        for _ in range(iters):
            self.set(q)
            r = np.concatenate(
                [
                    x - d.site_xpos[fl],
                    orientation_error(R, d.site_xmat[fl].reshape(3, 3)),
                    elbow - d.site_xpos[el],
                ]
            )
            err = float(np.abs(r).max())
            if err < tol:
                break
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, J[:3], J[3:6], fl)
            mujoco.mj_jacSite(m, d, J[6:9], None, el)
            q += np.linalg.lstsq(J, r, rcond=None)[0]
        return q, err

    def feasible(self, q, err: float) -> bool:
        return err < 1e-7 and bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def clearance(self, q, obstacle_geom: int) -> float:
        """Smallest signed distance [m] between the arm's link geoms and one obstacle geom."""
        self.set(q)
        return min(
            mujoco.mj_geomDistance(self.model, self.data, g, obstacle_geom, 1.0, self._fromto)
            for g in self.links
        )
