"""The compiled step of the task-space transport world against its NumPy form."""

from __future__ import annotations

import numpy as np
import pytest
from transport_world_reference import simulate_reference

from compliant.sim.transport import (
    Pose,
    TransportScene,
    Variation,
    handle_points,
    object_plan,
    simulate,
)

FIELDS = ("x", "dx", "f", "u", "object_position", "object_yaw", "partner", "partner_force")
START = Pose(np.array([0.5, -0.2, 0.0]), 0.3)
GOAL = Pose(np.array([0.9, 0.3, 0.0]), -0.4)


def follower(scene, start, goal, var, k=300.0):
    """A hand that follows its handle along the object's planned path with a PD law."""
    handle = handle_points(scene, *object_plan(scene, start, goal, var), -1.0)

    def control(i, x, dx, f):
        return -k * (x - handle[min(i, len(handle) - 1)]) - 2.0 * np.sqrt(k) * dx

    return control


@pytest.mark.parametrize(
    "var", [Variation(), Variation(time_scale=1.4, bump=np.array([0.0, 0.05, 0.02]))]
)
def test_compiled_world_matches_numpy_step_to_rounding(var):
    scene = TransportScene()
    log = simulate(scene, START, GOAL, follower(scene, START, GOAL, var), var)
    ref = simulate_reference(scene, START, GOAL, follower(scene, START, GOAL, var), var)
    assert log.steps == ref.steps == len(log.t)
    assert np.array_equal(log.grasped, ref.grasped)
    assert log.grasped[:, 0].any() and log.grasped[:, 1].any()  # both grasps closed
    for name in FIELDS:
        a, b = getattr(log, name), getattr(ref, name)
        scale = max(float(np.abs(b).max()), 1.0)
        # The two differ only where NumPy's 3×3 products round differently (last bit),
        # which the grasp springs (3000 N/m) carry along: ~1e-13 of the scale.
        assert np.abs(a - b).max() <= 1e-10 * scale, name


def test_compiled_world_stops_where_numpy_step_stops():
    scene = TransportScene()

    def runaway(i, x, dx, f):
        return 1e3 * np.ones(3)

    log = simulate(scene, START, GOAL, runaway)
    ref = simulate_reference(scene, START, GOAL, runaway)
    assert 0 < log.steps == ref.steps < len(log.t)
    assert log.diverged and "left a 10 m box" in log.failure[0]
    assert np.array_equal(log.x[: log.steps], ref.x[: ref.steps])


def test_controller_gets_its_own_arrays():
    """The controller may keep x, ẋ, f: the step does not overwrite what it was given."""
    scene = TransportScene()
    kept = []
    control = follower(scene, START, GOAL, Variation())

    def keeping(i, x, dx, f):
        kept.append((x, dx, f))
        return control(i, x, dx, f)

    log = simulate(scene, START, GOAL, keeping)
    got = np.array([np.concatenate(k) for k in kept[: log.steps]])
    want = np.hstack([log.x, log.dx, log.f])[: log.steps]
    assert np.array_equal(got, want)
