"""Speed of the collaborative transport on the simulated LWR4+ (report §1.3; issue 21 item 5).

One loop step is what :func:`compliant.sim.arm_transport.simulate_on_arm` does every
millisecond for ``compliant simulate`` of a TP-GMM skill and ``compliant reproduce
transport``'s arm reproductions: the grasps' capture test, the hand's state and the wrist
sensor's wrench, the stop tests, the controller's u (the MI plan's Eq. 7: time-driven, or
indexed by the phase of :class:`~compliant.policies.transport.PartnerPhase`), the compiled
operational-space law on the arm's M, J, J̇q̇ and bias, the torque limits, the partner's
impedance, the log, the grasps' spring–dampers and ``mj_step2`` + ``mj_step1`` of the scene
(arm, 4 kg object on a table, the partner's hand).

Setup, as the transport experiment: 6 demonstrations from the task-space world (seed 0),
TP-GMM K = 12, the experiment's MI (r = 0.01, Rᵛ by ``force_input_weight``, floors
``MI_FLOORS``, ``couple_force=False``), one reproduction for the first demonstration's poses,
its whole 10 s (10 001 steps) with the partner as demonstrated.

The reference, measured in the same run: a bare ``mujoco.mj_step`` of the same scene replaying
the loop's own motor torques and applied forces (grasps and partner, ``xfrc_applied``) from the
loop's own start, so that it steps through the same states (contacts, the carried object).
The loop is timed step by step (the interval between consecutive ``mj_step2`` calls, a
timestamp taken there) and the bare step call by call (the timer's own cost subtracted); both
in this thread's CPU time (``time.thread_time``: on a shared machine the wall clock also counts
the other jobs' turns on the CPU, which under a load of several jobs per core is most of it), in
windows of 250 steps, each window's least disturbed of the repeats counting, the per-step time
the mean over the windows. The real-time factor is 1 ms over that CPU time per step: what the
loop gives a core of its own.

Prints, per controller, the loop / bare ratio and the real-time factor (1 ms / loop step;
goal ≥ 10×), and a breakdown of one run (controller, law, scene step, physics). BLAS is
single-threaded: tiny matrices gain nothing from threads.

    python benchmarks/bench_arm_transport.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy loads its BLAS

import copy  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from compliant.control import OperationalSpace  # noqa: E402
from compliant.gains.minimal_intervention import (  # noqa: E402
    MinimalIntervention,
    force_input_weight,
)
from compliant.models import TPGMM  # noqa: E402
from compliant.policies.transport import (  # noqa: E402
    FIELDS,
    MI_FLOORS,
    PartnerPhase,
    mi_controller,
    partner_controller,
    reference,
)
from compliant.sim.arm_transport import ArmTransportWorld, simulate_on_arm  # noqa: E402
from compliant.sim.transport import TransportScene, record_demonstrations  # noqa: E402

WINDOW = 250  # steps per timing window
#: The clock of every timing: this thread's CPU time, so that the time the shared machine's
#: other jobs take the CPU away (several times the step itself on a loaded machine) is not
#: counted; the loop and the reference alike.
CLOCK = time.thread_time
REPEATS = 3


def setup():
    """The scene, the world, one reproduction's poses and MI plan, and the model."""
    scene = TransportScene()
    demos, poses = record_demonstrations(scene, 6, random_state=0)
    X, lengths = demos.stack(FIELDS)
    model = TPGMM(n_components=12, reg=1e-5, random_state=0).fit(
        X, *demos.stack_frames(FIELDS), lengths
    )
    r_v, _ = force_input_weight(
        0.01, [d.t for d in demos], [d.dx for d in demos], [d.f for d in demos]
    )
    start, goal = poses[0]
    zeta_bar, cov = reference(model, scene, start, goal)
    mi = MinimalIntervention(dim=3, r=0.01, r_v=r_v, reg=MI_FLOORS, couple_force=False)
    return scene, ArmTransportWorld(scene), start, goal, mi.plan(zeta_bar, cov, scene.dt), model


class _Stamped:
    """``mujoco.mj_step2`` that records the time of each call (one loop step apart) and,
    when asked, the motor torques and applied forces it steps with."""

    def __init__(self, fn, record: bool = False):
        self.fn, self.record = fn, record
        self.stamps, self.ctrl, self.xfrc, self.first = [], [], [], None

    def __call__(self, m, d):
        self.stamps.append(CLOCK())
        if self.record:
            if self.first is None:
                self.first = copy.copy(d)
            self.ctrl.append(d.ctrl.copy())
            self.xfrc.append(d.xfrc_applied.copy())
        self.fn(m, d)


def run_loop(setting, make, record: bool = False) -> _Stamped:
    """One whole reproduction with ``mj_step2`` stamped (or recording what it steps with)."""
    scene, world, start, goal, plan, _ = setting
    stamped = _Stamped(mujoco.mj_step2, record)
    mujoco.mj_step2 = stamped  # the world looks it up at every step
    try:
        log = simulate_on_arm(scene, start, goal, make(plan), world=world)
    finally:
        mujoco.mj_step2 = stamped.fn
    if log.failure:
        raise RuntimeError(f"the benchmark's run failed: {log.failure}")
    return stamped


def windows(per_step: np.ndarray) -> np.ndarray:
    n = len(per_step) // WINDOW
    return per_step[: n * WINDOW].reshape(n, WINDOW).mean(axis=1)


def loop_time(setting, make) -> float:
    """Seconds per loop step: each window's least disturbed repeat, mean over windows."""
    best = None
    for _ in range(REPEATS):
        w = windows(np.diff(np.asarray(run_loop(setting, make).stamps)))
        best = w if best is None else np.minimum(best, w)
    return float(best.mean())


def timer_overhead() -> float:
    pc, best = CLOCK, np.inf
    for _ in range(REPEATS):
        total = 0.0
        for _ in range(WINDOW * 4):
            t0 = pc()
            total += pc() - t0
        best = min(best, total / (WINDOW * 4))
    return best


def bare_time(setting, recorded: _Stamped) -> float:
    """Seconds per bare ``mj_step`` replaying the loop's torques and applied forces."""
    m = setting[1].model
    pc, step, overhead = CLOCK, mujoco.mj_step, timer_overhead()
    best = None
    for _ in range(REPEATS):
        d = copy.copy(recorded.first)
        per = np.empty(len(recorded.ctrl))
        for i, (ctrl, xfrc) in enumerate(zip(recorded.ctrl, recorded.xfrc, strict=True)):
            d.ctrl[:] = ctrl
            d.xfrc_applied[:] = xfrc
            t0 = pc()
            step(m, d)
            per[i] = pc() - t0 - overhead
        w = windows(per)
        best = w if best is None else np.minimum(best, w)
    return float(best.mean())


class _Timed:
    """A callable that adds its calls' durations to ``total``; ``method()`` the same as a
    function, to replace a class's method."""

    def __init__(self, fn):
        self.fn, self.total = fn, 0.0

    def __call__(self, *args, **kwargs):
        t0 = CLOCK()
        out = self.fn(*args, **kwargs)
        self.total += CLOCK() - t0
        return out

    def method(self):
        def timed(*args, **kwargs):
            return self(*args, **kwargs)

        return timed


def breakdown(setting, make) -> dict:
    """Seconds per step of the loop's parts in one run, each part timed (which adds its own
    cost): the controller, the law, the scene's step and MuJoCo's physics inside it."""
    scene, world, start, goal, plan, _ = setting
    law = _Timed(OperationalSpace.torque)
    step = _Timed(ArmTransportWorld.step)
    s1, s2 = _Timed(mujoco.mj_step1), _Timed(mujoco.mj_step2)
    controller = _Timed(make(plan))
    OperationalSpace.torque, ArmTransportWorld.step = law.method(), step.method()
    mujoco.mj_step1, mujoco.mj_step2 = s1, s2
    try:
        t0 = CLOCK()
        log = simulate_on_arm(scene, start, goal, controller, world=world)
        total = CLOCK() - t0
    finally:
        OperationalSpace.torque, ArmTransportWorld.step = law.fn, step.fn
        mujoco.mj_step1, mujoco.mj_step2 = s1.fn, s2.fn
    n = log.steps
    return {
        "iteration": total / n,
        "controller": controller.total / n,
        "law": law.total / n,
        "step": step.total / n,
        "physics": (s1.total + s2.total) / n,
    }


def main() -> None:
    setting = setup()
    scene, model = setting[0], setting[5]
    controllers = {
        "time-driven MI (mi_controller)": mi_controller,
        "follower (partner_controller, PartnerPhase)": lambda plan: partner_controller(
            plan, PartnerPhase.from_model(model, scene.dt)
        ),
    }
    load = os.getloadavg()[0]
    lines = [
        "Transport on the LWR4+ (1 ms step, 10 s reproduction), µs per step; "
        f"load average {load:.1f} on {os.cpu_count()} CPUs at the start"
    ]
    for name, make in controllers.items():
        run_loop(setting, make)  # load the compiled kernels
        recorded = run_loop(setting, make, record=True)
        t_loop = loop_time(setting, make)
        t_bare = bare_time(setting, recorded)
        part = breakdown(setting, make)
        us = 1e6
        rest = part["iteration"] - part["controller"] - part["law"] - part["step"]
        lines += [
            f"{name}:",
            f"  whole loop step                                       : {t_loop * us:7.2f}",
            f"  reference: bare mj_step replaying its torques, forces : {t_bare * us:7.2f}",
            f"  loop / bare mj_step                                   : {t_loop / t_bare:7.2f}x",
            f"  real-time factor                                      : {1e-3 / t_loop:7.1f}x"
            "   (goal ≥ 10)",
            f"  breakdown of one run, each part timed ({part['iteration'] * us:.1f} µs a step):",
            f"    controller u(i, x, ẋ, f)                            : "
            f"{part['controller'] * us:7.2f}",
            f"    law: OperationalSpace.torque (M, J, J̇q̇, bias reads) : {part['law'] * us:7.2f}",
            f"    scene step: grasps + mj_step2 + mj_step1 + new state: {part['step'] * us:7.2f}",
            f"      of which MuJoCo's mj_step2 + mj_step1             : "
            f"{part['physics'] * us:7.2f}",
            f"    the rest: sensing, stop tests, limits, partner, log : {rest * us:7.2f}",
        ]
    lines.append(f"load average at the end {os.getloadavg()[0]:.1f}")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
