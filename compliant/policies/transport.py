"""Per-tick transport policies (report §1.2): a learnt model and its gains → u at every step.

``u = controller(step, x, ẋ, f)`` is the robot's input of Eq. 3 [m/s²], for the task-space
world (:func:`compliant.sim.transport.simulate`) and the arm
(:func:`compliant.sim.arm_transport.simulate_on_arm`) alike.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from compliant.gains.minimal_intervention import MIPlan
from compliant.models import TPGMM

if TYPE_CHECKING:  # the simulation layer is below this one: its types only, duck-typed
    from compliant.sim.transport import Pose, TransportScene

#: The transport data layout: time, hand position, velocity and sensed force.
FIELDS = ("t", "x", "dx", "f")

#: Variances added to Σ̂_t before inversion (Eq. 5) [m², m²/s², N²]: the resolution below
#: which a demonstrated variability is not believed: 1 mm, 3 cm/s and 0.2 N. Hands guided by
#: people differ in speed by more than 3 cm/s between repetitions of the same path; trusting
#: a smaller velocity spread makes K^V several hundred 1/s (see the closing note of issue 3).
MI_FLOORS = np.array([1e-6] * 3 + [9e-4] * 3 + [0.04] * 3)


def frames_for(start: Pose, goal: Pose) -> tuple[np.ndarray, np.ndarray]:
    """Frame arrays of the [t, x, ẋ, f] layout: A (2, 10, 10), b (2, 10)."""
    expanded = [start.frame().expand(FIELDS), goal.frame().expand(FIELDS)]
    return np.stack([f.A for f in expanded]), np.stack([f.b for f in expanded])


def reference(model: TPGMM, scene: TransportScene, start: Pose, goal: Pose):
    """ζ̄_t and Σ̂_t on the simulation grid for new frames: Eq. 1, then GMR on time."""
    A, b = frames_for(start, goal)
    gmr = model.product(A, b).regress([0], list(range(1, 10)))
    return gmr.predict(scene.times[:, None])


def mi_controller(plan: MIPlan):
    """Eq. 7 along a time-driven plan; past the plan's end (a partner slower than the
    demonstrations) its clock has run out and it holds its last step."""
    K, u_ff, zeta_bar = plan.K, plan.u_ff, plan.zeta_bar
    last = len(zeta_bar) - 1

    def control(i, x, dx, f):
        i = min(i, last)
        return -(K[i] @ (np.concatenate([x, dx, f]) - zeta_bar[i])) + u_ff[i]

    return control


def impedance_controller(stiffness: float, zeta_bar: np.ndarray, dt: float):
    """Constant impedance, critically damped for the unit apparent mass of Eq. 3:
    u = −k e − 2√k ė + x̄̈ − f̄, with the reference's acceleration and the expected force as
    feed-forward (what MI's Eq. 9 term reduces to for these references, to 1e-3 m/s²)."""
    damping = 2.0 * np.sqrt(stiffness)
    acc = np.gradient(zeta_bar[:, 3:6], dt, axis=0, edge_order=2)
    ff = acc - zeta_bar[:, 6:9]
    last = len(zeta_bar) - 1

    def control(i, x, dx, f):
        i = min(i, last)
        return -stiffness * (x - zeta_bar[i, :3]) - damping * (dx - zeta_bar[i, 3:6]) + ff[i]

    return control
