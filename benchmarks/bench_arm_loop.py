"""Speed of the 1 kHz control loop of ``compliant reproduce stiffness`` on the simulated LWR4+.

One loop step is what the report's §2.4 experiment does every millisecond
(:mod:`compliant.experiments.arm_stiffness`): the Fig. 5 SEDS model (K = 2, fitted here with
the quick settings; the fit does not change the cost) asked for ẋ_d = f(x_d) at the reference,
Σ̂_x (Eq. 16) at the measured flange position and the stiffness map (Eq. 17–20, s ∈ [50, 300]
N/m, σ rescaled along the reference) with its damping; the Cartesian impedance law
(Eq. 21–22, rotational impedance and dynamically consistent null-space posture term) on the
arm's M, J and bias; the Euler step of the reference; and one 1 ms :meth:`MujocoArm.step`
(``mj_step2`` + ``mj_step1``, with what a run is judged by: the torque limits and saturation
count, contacts, the joint-limit excess, MuJoCo's warning counters read by ``report()``).
The policy and the law are one compiled call (:class:`StiffnessImpedance`), as the experiment
runs them; so is the step while nothing touches the arm (:func:`compliant.sim.arm_kernel.advance`:
the command's check, MuJoCo's own ``mj_step2`` and ``mj_step1`` called by address, and the
next tick's J and M by ``mj_jacSite`` and ``mj_fullM``).

The reference, measured in the same run: a bare ``mujoco.mj_step`` of the same model
replaying the loop's own torques from the loop's own start, so that it steps through the same
states (the physics costs more while the arm moves than at rest). Both are timed over the same
3 s of simulated time in windows of 50 steps, the loop's run and the reference's replay in
turn at every repeat (so that both meet the same load of a shared machine); each window's
least disturbed repeat counts, and the per-step time is the mean over the windows. The bare
step is timed call by call (``perf_counter`` around ``mj_step`` alone, the timer's own cost
subtracted), so the torque writes of the replay are not in it.

Prints the loop / bare ratio (goal ≤ 3×), the breakdown (the compiled tick, ``MujocoArm.step``
with its compiled call and its Python bookkeeping; policy and law apart), and the real-time factor
(1 ms / step time; goal ≥ 20×). BLAS is single-threaded: tiny matrices gain nothing from
threads.

    python benchmarks/bench_arm_loop.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy loads its BLAS

import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from compliant.control import CartesianImpedance  # noqa: E402
from compliant.policies.stiffness import (  # noqa: E402
    StiffnessImpedance,
    StiffnessPolicy,
    arm_stiffness_map,
    point_to_point_model,
    reference_trajectory,
)
from compliant.sim import MujocoArm  # noqa: E402
from compliant.sim.arm import REPORT_START, TOOL_DOWN  # noqa: E402

N_STEPS = 3000  # 3 s of simulated time
WINDOW = 50  # steps per timing window
REPEATS = 7


class RealLoop:
    """One run of the experiment's loop: a fresh arm at home, the law, the compiled tick."""

    def __init__(self, arm: MujocoArm, policy: StiffnessPolicy):
        arm.reset()
        self.arm = arm
        self.ctrl = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.home)
        self.tick = StiffnessImpedance(policy, self.ctrl, REPORT_START)

    def run(self, n: int) -> None:
        arm, torque, step = self.arm, self.tick.torque, self.arm.step
        for _ in range(n):
            step(torque(arm.q, arm.qd))


def loop_windows(arm: MujocoArm, policy: StiffnessPolicy, repeats: int = REPEATS) -> np.ndarray:
    """Seconds per step of each window, the least disturbed of ``repeats`` fresh runs."""
    best = np.full(N_STEPS // WINDOW, np.inf)
    for _ in range(repeats):
        loop = RealLoop(arm, policy)
        for w in range(len(best)):
            t0 = time.perf_counter()
            loop.run(WINDOW)
            best[w] = min(best[w], (time.perf_counter() - t0) / WINDOW)
    return best


def loop_torques(arm: MujocoArm, policy: StiffnessPolicy) -> np.ndarray:
    """The motor commands (N_STEPS, n) the loop applied, from an untimed run (the loop is
    deterministic: every timed run applies the same)."""
    loop = RealLoop(arm, policy)
    out = np.empty((N_STEPS, arm.n_joints))
    for i in range(N_STEPS):
        loop.run(1)
        out[i] = arm.data.ctrl
    return out


def timer_overhead() -> float:
    """Seconds that ``t0 = perf_counter(); ...; perf_counter() - t0`` adds around nothing."""
    pc, best = time.perf_counter, np.inf
    for _ in range(REPEATS):
        total = 0.0
        for _ in range(WINDOW * 4):
            t0 = pc()
            total += pc() - t0
        best = min(best, total / (WINDOW * 4))
    return best


def bare_windows(arm: MujocoArm, torques: np.ndarray, repeats: int = REPEATS) -> np.ndarray:
    """Seconds per bare ``mj_step`` of each window, replaying ``torques`` from the loop's
    start (qpos = home, at rest), the least disturbed of ``repeats`` replays."""
    m, pc = arm.model, time.perf_counter
    overhead = timer_overhead()
    best = np.full(N_STEPS // WINDOW, np.inf)
    for _ in range(repeats):
        d = mujoco.MjData(m)
        d.qpos[:] = arm.home
        mujoco.mj_forward(m, d)
        ctrl, step = d.ctrl, mujoco.mj_step
        for w in range(len(best)):
            total = 0.0
            for i in range(w * WINDOW, (w + 1) * WINDOW):
                ctrl[:] = torques[i]
                t0 = pc()
                step(m, d)
                total += pc() - t0
            best[w] = min(best[w], total / WINDOW - overhead)
    return best


class _Timed:
    """A function that adds its call's duration to ``total`` (for the breakdown)."""

    def __init__(self, fn):
        self.fn, self.total = fn, 0.0

    def __call__(self, *args):
        t0 = time.perf_counter()
        out = self.fn(*args)
        self.total += time.perf_counter() - t0
        return out


def segments(arm: MujocoArm, policy: StiffnessPolicy) -> dict:
    """Median seconds per tick of the loop's parts inside one run of it (timer cost
    subtracted): the compiled tick and ``MujocoArm.step``, with the step's compiled call
    (``arm_kernel.advance``: the command's check, MuJoCo's ``mj_step2`` and ``mj_step1``, J
    and M for the next tick) timed inside it, and the bindings' ``mj_step2``/``mj_step1``
    where the step calls them instead; then the same ticks through the split path (the
    policy's call, then ``CartesianImpedance.torque``) in a run of their own, and the policy's
    queries through the models' public batched methods."""
    pc, overhead = time.perf_counter, timer_overhead()
    loop = RealLoop(arm, policy)
    t_tick, t_step, t_phys, t_iter = (np.empty(N_STEPS) for _ in range(4))
    step1, step2 = _Timed(mujoco.mj_step1), _Timed(mujoco.mj_step2)
    advance = _Timed(arm._advance_kernel)
    mujoco.mj_step1, mujoco.mj_step2 = step1, step2  # the arm looks them up at every step
    arm._advance_kernel = advance
    try:
        for i in range(N_STEPS):
            before = step1.total + step2.total + advance.total
            t0 = pc()
            tau = loop.tick.torque(arm.q, arm.qd)
            t1 = pc()
            arm.step(tau)
            t2 = pc()
            t_phys[i] = step1.total + step2.total + advance.total - before
            t_tick[i], t_step[i], t_iter[i] = t1 - t0, t2 - t1, pc() - t0
    finally:
        mujoco.mj_step1, mujoco.mj_step2 = step1.fn, step2.fn
        arm._advance_kernel = advance.fn
    split = RealLoop(arm, policy)
    t_policy, t_law = np.empty(N_STEPS), np.empty(N_STEPS)
    x_d, dt = REPORT_START.copy(), arm.dt
    for i in range(N_STEPS):
        q, qd = arm.q, arm.qd
        x = arm.forward_kinematics(q)[0]
        t0 = pc()
        v_d, K, D = policy(x_d, x)
        t1 = pc()
        tau = split.ctrl.torque(q, qd, x_d, v_d, K, D)
        t2 = pc()
        arm.step(tau)
        x_d = x_d + dt * v_d
        t_policy[i], t_law[i] = t1 - t0, t2 - t1
    out = {
        name: float(np.median(v)) - overhead
        for name, v in (
            ("tick", t_tick),
            ("step", t_step),
            ("iteration", t_iter),
            ("policy", t_policy),
            ("law", t_law),
        )
    }
    out["physics"] = float(np.median(t_phys)) - overhead  # one timed call a step, mostly
    x = REPORT_START + np.array([0.01, -0.005, 0.003])
    best = np.inf
    for _ in range(REPEATS):
        t0 = pc()
        for _ in range(200):
            policy.batch(REPORT_START[None], x[None])
        best = min(best, (pc() - t0) / 200)
    out["public"] = best
    return out


def main() -> None:
    seds = point_to_point_model(quick=True)
    arm = MujocoArm.lwr4()
    policy = StiffnessPolicy.calibrate(
        seds, arm_stiffness_map(), reference_trajectory(seds, REPORT_START, arm.dt, 8000)
    )
    RealLoop(arm, policy).run(10)  # load the compiled kernels
    torques = loop_torques(arm, policy)
    # Loop and reference in turn, one run of each per repeat, so that both meet the same load
    # of a shared machine (whose speed changes by 2× from one minute to the next).
    loop, bare = np.full(N_STEPS // WINDOW, np.inf), np.full(N_STEPS // WINDOW, np.inf)
    for _ in range(REPEATS):
        loop = np.minimum(loop, loop_windows(arm, policy, repeats=1))
        bare = np.minimum(bare, bare_windows(arm, torques, repeats=1))
    t_loop, t_bare = float(loop.mean()), float(bare.mean())
    seg = segments(arm, policy)
    report = arm.report()

    us = 1e6
    rest = seg["iteration"] - seg["tick"] - seg["step"]
    lines = [
        "1 kHz loop of `reproduce stiffness` on the LWR4+ (7 joints, 1 ms step), µs per step",
        f"  whole loop: SEDS + stiffness map + impedance + mj_step    : {t_loop * us:6.2f}",
        f"  reference: bare mujoco.mj_step replaying the loop's torques: {t_bare * us:6.2f}",
        f"loop / bare mj_step                                         : {t_loop / t_bare:6.2f}x"
        "   (goal ≤ 3)",
        f"real-time factor                                            : {1e-3 / t_loop:6.1f}x"
        "   (goal ≥ 20)",
        "Breakdown, median per tick inside one run of the loop, each part timed (which adds",
        f"its own cost: {seg['iteration'] * us:.2f} µs a tick in all):",
        f"  policy + law (M/J/bias read), one compiled call           : {seg['tick'] * us:6.2f}",
        f"  MujocoArm.step                                            : {seg['step'] * us:6.2f}",
        f"    compiled: limits check, mj_step2, mj_step1, J and M     : {seg['physics'] * us:6.2f}",
        f"    bookkeeping: contacts, joint limits, new state          : "
        f"{(seg['step'] - seg['physics']) * us:6.2f}",
        f"  the Python loop (the tick's time minus the two above)      : {rest * us:6.2f}",
        "The same ticks through the split path (a run of its own):",
        f"  policy: StiffnessPolicy call, ẋ_d and K, D at x           : {seg['policy'] * us:6.2f}"
        f"   (the models' public batched methods: {seg['public'] * us:.1f})",
        f"  law: CartesianImpedance.torque, its M/J/bias reads incl.  : {seg['law'] * us:6.2f}",
        f"failure reasons of the last run                             : "
        f"{arm.failure_reasons() or 'none'} ({report['steps']} steps)",
    ]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
