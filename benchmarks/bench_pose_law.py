"""Speed of the Cartesian impedance's tick with a moving orientation (issue 22 §4) on the LWR4+.

The tick :meth:`CartesianImpedance.torque` at the arm's own state, along a full-pose run:
the flange held at the report's start point while its orientation follows a QuaternionDMP's
50° turn in 2.5 s (the turn of tests/test_orientation_impedance.py), K = 500 N/m,
K_R = diag(40, 50, 60) N m/rad full after a rotation, D_R = 2 N m s/rad. Three laws, each in a
run of its own over the same 3000 ticks, the median per tick (the timer's cost subtracted):

- held: the tick without rotational targets (the law before issue 22 §4, its numbers);
- pose: the same tick given q_d, ω_d, K_R and D_R (their checks and the compiled
  ``rotation_targets`` added);
- pose + ω̇_d: with the DMP's ω̇_d too (its feed-forward Jᵀ Λ [0; ω̇_d]: Λ⁻¹ = J M⁻¹ Jᵀ from
  M's Cholesky factor and one 6×6 solve, compiled);
- tanked held: the held tick behind ``TankedImpedance`` whose tank pays the translational
  stiffness only (the tank before issue 22 §4);
- tanked pose: the pose tick behind ``TankedImpedance`` with a rotational floor (the tank's
  bookkeeping in Python, ``EnergyTank.step_pose``).

The reference, in the same run: MuJoCo's physics of the step (``MujocoArm.step``) of the held
run. Prints each in µs and pose / held.

    python benchmarks/bench_pose_law.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy loads its BLAS

import time  # noqa: E402

import numpy as np  # noqa: E402

from compliant import QuaternionDMP  # noqa: E402
from compliant.control import CartesianImpedance, rotation_matrix  # noqa: E402
from compliant.control.energy_tank import EnergyTank, TankedImpedance  # noqa: E402
from compliant.manifolds import quat_exp, quat_from_matrix, quat_multiply  # noqa: E402
from compliant.sim import MujocoArm  # noqa: E402
from compliant.sim.arm import REPORT_START, TOOL_DOWN  # noqa: E402

N_STEPS = 3000


def turn() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The QuaternionDMP's 50° turn at 1 ms: quaternions (T, 4), ω and ω̇ (T, 3)."""
    t = np.linspace(0.0, 2.5, 251)
    s = t / 2.5
    angle = np.deg2rad(50.0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    axis = np.array([0.3, -0.4, 1.0]) / np.linalg.norm([0.3, -0.4, 1.0])
    Q = quat_multiply(quat_exp(angle[:, None] * axis), quat_from_matrix(TOOL_DOWN))
    _, QQ, omega, domega = QuaternionDMP(n_basis=30).imitate(t, Q).rollout(dt=0.001)
    return QQ, omega, domega


def run(arm: MujocoArm, mode: str, Q, W, dW) -> tuple[float, float]:
    """Median seconds per law tick and per ``MujocoArm.step`` of one run in ``mode``."""
    arm.reset(arm.inverse_kinematics(REPORT_START, TOOL_DOWN))
    ctrl = CartesianImpedance(arm, orientation=TOOL_DOWN, posture=arm.q.copy())
    law = ctrl
    if mode == "tanked":
        law = TankedImpedance(ctrl, EnergyTank(500.0, rotational_stiffness_floor=10.0))
    elif mode == "tanked held":
        law = TankedImpedance(ctrl, EnergyTank(500.0))
    V = rotation_matrix([1.0, 2.0, 0.5], 0.4)
    K, D = 500.0 * np.eye(3), 2.0 * np.sqrt(500.0) * np.eye(3)
    K_R, D_R = V @ np.diag([40.0, 50.0, 60.0]) @ V.T, 2.0 * np.eye(3)
    x_d, v_d = REPORT_START.copy(), np.zeros(3)
    pc = time.perf_counter
    t_law, t_step = np.empty(N_STEPS), np.empty(N_STEPS)
    for k in range(N_STEPS):
        i = min(k, len(Q) - 1)
        q, qd = arm.q, arm.qd
        t0 = pc()
        if mode in ("held", "tanked held"):
            tau = law.torque(q, qd, x_d, v_d, K, D)
        elif mode == "feedforward":
            tau = law.torque(
                q, qd, x_d, v_d, K, D, quat_d=Q[i], omega_d=W[i], domega_d=dW[i], K_R=K_R, D_R=D_R
            )
        else:
            tau = law.torque(q, qd, x_d, v_d, K, D, quat_d=Q[i], omega_d=W[i], K_R=K_R, D_R=D_R)
        t1 = pc()
        arm.step(tau)
        t_step[k], t_law[k] = pc() - t1, t1 - t0
    overhead = timer_overhead()
    return float(np.median(t_law)) - overhead, float(np.median(t_step)) - overhead


def timer_overhead() -> float:
    pc, best = time.perf_counter, np.inf
    for _ in range(5):
        total = 0.0
        for _ in range(1000):
            t0 = pc()
            total += pc() - t0
        best = min(best, total / 1000)
    return best


def main() -> None:
    arm = MujocoArm.lwr4()
    Q, W, dW = turn()
    modes = ("held", "pose", "feedforward", "tanked held", "tanked")
    for mode in modes:  # load the compiled kernels
        run(arm, mode, Q[:50], W[:50], dW[:50])
    best = {}
    for _ in range(3):  # the least disturbed of three runs each (the machine is shared)
        for mode in modes:
            law, step = run(arm, mode, Q, W, dW)
            prev = best.get(mode, (np.inf, np.inf))
            best[mode] = (min(prev[0], law), min(prev[1], step))
    us = 1e6
    held, pose, tanked = best["held"][0], best["pose"][0], best["tanked"][0]
    tanked_held, ff = best["tanked held"][0], best["feedforward"][0]
    print(
        "\n".join(
            [
                "CartesianImpedance tick on the LWR4+ (7 joints), median µs per tick, "
                f"{N_STEPS} ticks",
                f"  held orientation (no rotational targets)     : {held * us:6.2f}",
                f"  moving q_d, ω_d, full K_R, D_R               : {pose * us:6.2f}"
                f"   ({pose / held:.2f}x held)",
                f"  the same with ω̇_d fed forward               : {ff * us:6.2f}"
                f"   ({ff / held:.2f}x held)",
                f"  held behind TankedImpedance (translation)    : {tanked_held * us:6.2f}"
                f"   ({tanked_held / held:.2f}x held)",
                f"  moving behind TankedImpedance (rot. floor)   : {tanked * us:6.2f}"
                f"   ({tanked / held:.2f}x held)",
                f"  reference: MujocoArm.step of the held run    : {best['held'][1] * us:6.2f}",
            ]
        )
    )


if __name__ == "__main__":
    main()
