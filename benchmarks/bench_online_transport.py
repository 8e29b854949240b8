"""One online tick of the collaborative transport (issue 12, item 4), median over ticks.

Measured in one run, on the same demonstrations (6 from the task-space world):

- reference: today's online path with the frames read at the tick — the product of Eq. 1 for
  the frames of now, GMR on t, one Riccati solve and the law
  (``frame_reference`` + ``MinimalIntervention.command``);
- ``TransportSkill`` over the TP-GMM, frames static: the plan solved at ``reset``, indexed by the
  tick (no solve per tick);
- ``TransportSkill`` over a TP-HSMM, frames static: the blend of the per-state gains every tick
  and one filter step every 20 ticks (the model's 50 Hz), so the median tick is the blend and
  the mean includes the filter;
- ``TransportSkill`` over a TP-HSMM with the frames passed at every tick: the product, the
  filter's emissions and the K per-state Riccati solves again at every tick.

Goal of the issue: ≤ 100 µs median for a tick with the frames read at that tick. The
time-free skill's closed loop does not complete the task yet (see ``TransportSkill``): this
measures its cost, not its use.

    python benchmarks/bench_online_transport.py
"""

from __future__ import annotations

import time

import numpy as np

from compliant.gains.minimal_intervention import (
    MinimalIntervention,
    force_input_weight,
    frame_reference,
)
from compliant.models import TPGMM, TPHSMM
from compliant.policies.transport import (
    FIELDS,
    MI_FLOORS,
    STATE_FIELDS,
    TransportSkill,
    frames_for,
)
from compliant.sim.transport import (
    GOAL_BOX,
    MAX_YAW,
    START_BOX,
    TransportScene,
    random_pose,
    record_demonstrations,
)


def ticks(fn, n: int) -> np.ndarray:
    """Wall time of each of ``n`` calls [s]."""
    out = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - start
    return out


def main() -> None:
    scene = TransportScene()
    demos, _ = record_demonstrations(scene, 6, random_state=np.random.default_rng(0))
    lengths = demos.stack(FIELDS)[1]
    tp = TPGMM(n_components=12, reg=1e-5, random_state=0).fit(
        demos.stack(FIELDS)[0], *demos.stack_frames(FIELDS), lengths
    )
    hsmm = TPHSMM(n_components=12, dt=0.02, random_state=0).fit(
        demos.stack(STATE_FIELDS)[0], *demos.stack_frames(STATE_FIELDS), lengths
    )
    r_v, _ = force_input_weight(
        0.01, [d.t for d in demos], [d.dx for d in demos], [d.f for d in demos]
    )
    mi = MinimalIntervention(dim=3, r=0.01, r_v=r_v, reg=MI_FLOORS, couple_force=False)
    rng = np.random.default_rng(1)
    start, goal = random_pose(rng, START_BOX, MAX_YAW), random_pose(rng, GOAL_BOX, MAX_YAW)
    A10, b10 = frames_for(start, goal, FIELDS)
    A9, b9 = frames_for(start, goal, STATE_FIELDS)
    zeta = np.concatenate([demos[0].x[100], demos[0].dx[100], demos[0].f[100]])

    n = 2000
    reference = ticks(
        lambda i: mi.command(zeta, *frame_reference(tp, A10, b10, 2.0 + i * scene.dt)), 300
    )
    driven = TransportSkill(tp, mi, dt=scene.dt, horizon=scene.duration)
    driven.reset(A10, b10)
    t_driven = ticks(lambda i: driven.step(zeta), n)
    free = TransportSkill(hsmm, mi, dt=scene.dt)
    free.reset(A9, b9)
    t_free = ticks(lambda i: free.step(zeta), n)
    moving = TransportSkill(hsmm, mi, dt=scene.dt)
    moving.reset(A9, b9)
    t_moving = ticks(lambda i: moving.step(zeta, A9, b9 + 1e-6 * (i % 7)), 300)

    def line(name, t):
        med, mean = np.median(t) * 1e6, np.mean(t) * 1e6
        ratio = np.median(reference) / np.median(t)
        print(f"{name:52s}: median {med:8.1f} µs, mean {mean:8.1f} µs  ({ratio:6.1f}x reference)")

    line("reference: frame_reference + MinimalIntervention.command", reference)
    line("TransportSkill(TPGMM), static frames (plan indexed)", t_driven)
    line("TransportSkill(TPHSMM), static frames", t_free)
    line("TransportSkill(TPHSMM), frames passed every tick", t_moving)
    print("goal: ≤ 100 µs median for a tick with the frames read at that tick")


if __name__ == "__main__":
    main()
