"""The compiled step of the level-tray world against its NumPy form."""

from __future__ import annotations

import numpy as np
import pytest
from tray_world_reference import simulate_reference

from compliant.sim.tray_world import (
    PartnerVariation,
    TrayPose,
    TrayScene,
    hand_target,
    simulate,
    step_pose_error,
)

FIELDS = ("x", "dx", "q", "omega", "f", "torque", "u", "partner_force", "partner_torque")
START = TrayPose(np.array([0.5, -0.2, 0.8]), 0.3)
GOAL = TrayPose(np.array([0.8, 0.25, 0.85]), -0.35)


def holder(scene, pose, k=200.0, k_r=150.0):
    """A hand that holds its grasp of the tray at ``pose`` with a PD law on the full pose."""
    x0, q0 = hand_target(scene, pose)
    target = np.zeros(19)
    target[:3], target[3:7] = x0, q0

    def control(i, zeta):
        e = step_pose_error(zeta, target)
        return np.r_[-k * e[:3] - 2 * np.sqrt(k) * zeta[7:10], -k_r * e[3:6] - 25.0 * zeta[10:13]]

    return control


@pytest.mark.parametrize(
    "partner", [PartnerVariation(), PartnerVariation(yaw_bump=0.2, yaw_end_error=-0.1, lift=4.0)]
)
def test_compiled_tray_matches_numpy_step_to_rounding(partner):
    scene = TrayScene()
    log = simulate(scene, START, GOAL, holder(scene, START), partner)
    ref = simulate_reference(scene, START, GOAL, holder(scene, START), partner)
    assert log.steps == ref.steps == len(log.t) and log.failure == ref.failure == []
    assert float(np.abs(log.partner_torque).max()) > 1.0  # the partner pulls: a real wrench
    for name in FIELDS + ("tilt", "yaw"):
        a, b = getattr(log, name), getattr(ref, name)
        scale = max(float(np.abs(b).max()), 1.0)
        # NumPy's 3×3 products and LAPACK's solve round differently in the last bits:
        # ~1e-14 of the scale here, carried by the partner's stiff grip.
        assert np.abs(a - b).max() <= 1e-10 * scale, name


def test_compiled_tray_fails_where_numpy_step_fails():
    scene = TrayScene()

    def spin(i, zeta):
        return np.array([0.0, 0.0, 0.0, 40.0, 0.0, 0.0])  # rolls the tray off

    log = simulate(scene, START, GOAL, spin)
    ref = simulate_reference(scene, START, GOAL, spin)
    assert 0 < log.steps == ref.steps < len(log.t)
    assert log.failure == ref.failure and "tilted" in log.failure[0]
    assert np.abs(log.q[: log.steps] - ref.q[: ref.steps]).max() <= 1e-12
