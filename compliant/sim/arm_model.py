"""The MuJoCo model of an arm: its MJCF compiled with the scene's obstacles, and what a step
reports about contacts (:class:`Obstacle`, :class:`Contact`), for :mod:`compliant.sim.arm`.

Moved out of ``arm.py`` so that the arm's class stays under the house's 1000 lines; both names
are imported from :mod:`compliant.sim.arm` as before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from compliant.checks import as_float_array


@dataclass(frozen=True)
class Obstacle:
    """A static object added to the scene (collides with the arm's links).

    Parameters
    ----------
    name : str
    shape : {"box", "sphere", "capsule", "cylinder"}
    size : sequence of float
        MuJoCo geom sizes [m]: box half-extents (3,), sphere radius (1,), capsule or cylinder
        radius and half-length (2,).
    position : sequence of float, shape (3,)
        Centre in the base frame [m].
    quaternion : sequence of float, shape (4,)
        Orientation (w, x, y, z); capsules and cylinders lie along their local z.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Contact:
    """One active contact of the last completed step.

    Attributes
    ----------
    body1, body2 : str
        Bodies of the two geoms.
    geom1, geom2 : str
    position : ndarray, shape (3,)
        Contact point in the base frame [m].
    normal : ndarray, shape (3,)
        Unit normal, pointing from geom1 towards geom2.
    force : ndarray, shape (3,)
        Force [N] that body1 exerts on body2, base frame (normal plus friction).
    distance : float
        Signed distance [m]; negative means penetration.
    """

    body1: str
    body2: str
    geom1: str
    geom2: str
    position: np.ndarray
    normal: np.ndarray
    force: np.ndarray
    distance: float


def _name(m, objtype, i) -> str:
    return mujoco.mj_id2name(m, objtype, int(i)) or f"#{int(i)}"


def _base_bodies(m, names: tuple[str, ...]) -> tuple[str, ...]:
    """The bodies rigidly at the world frame: world, and children of such bodies with no joint,
    zero offset and the identity orientation (MuJoCo lists a parent before its children)."""
    at_world = [True] + [False] * (m.nbody - 1)
    for i in range(1, m.nbody):
        at_world[i] = bool(
            at_world[int(m.body_parentid[i])]
            and m.body_jntnum[i] == 0
            and not np.any(m.body_pos[i])
            and np.array_equal(m.body_quat[i], [1.0, 0.0, 0.0, 0.0])
        )
    return tuple(name for name, yes in zip(names, at_world, strict=True) if yes)


def _compile(path: Path, obstacles: Sequence[Obstacle]):
    shapes = {
        "box": (mujoco.mjtGeom.mjGEOM_BOX, 3),
        "sphere": (mujoco.mjtGeom.mjGEOM_SPHERE, 1),
        "capsule": (mujoco.mjtGeom.mjGEOM_CAPSULE, 2),
        "cylinder": (mujoco.mjtGeom.mjGEOM_CYLINDER, 2),
    }
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with the parser's message
        raise ValueError(f"model_path: {path} does not parse as MJCF: {exc}") from exc
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, Obstacle):
            raise ValueError(f"obstacles[{i}]: expected an Obstacle, got {type(ob).__name__}")
        if ob.shape not in shapes:
            raise ValueError(
                f"obstacles[{i}].shape: expected one of {list(shapes)}, got {ob.shape!r}"
            )
        gtype, nsize = shapes[ob.shape]
        size = as_float_array(f"obstacles[{i}].size", ob.size, shape=(nsize,))
        if np.any(size <= 0):
            raise ValueError(f"obstacles[{i}].size: expected positive sizes, got {size.tolist()}")
        pos = as_float_array(f"obstacles[{i}].position", ob.position, shape=(3,))
        quat = as_float_array(f"obstacles[{i}].quaternion", ob.quaternion, shape=(4,))
        spec.worldbody.add_geom(
            name=ob.name,
            type=gtype,
            size=list(size) + [0.0] * (3 - nsize),
            pos=list(pos),
            quat=list(quat / np.linalg.norm(quat)),
            contype=0,
            conaffinity=1,
            rgba=[0.4, 0.6, 0.9, 1.0],
        )
    try:
        return spec.compile()
    except Exception as exc:
        raise ValueError(f"model_path: {path} does not compile: {exc}") from exc
