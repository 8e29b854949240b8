"""Speed of the 1 kHz control loop on the simulated KUKA LWR4+, all in Python.

One loop step is what the report's §2 experiment does every millisecond:

1. model query stand-in: a stable linear DS ``ẋ = A (x_r − g)`` integrated one step for the
   reference x_r, and a position covariance that shrinks towards the goal (the place of
   SEDS + Eq. 16, whose own cost is benchmarked with the models);
2. stiffness computation: eigen-decomposition of that covariance and the tanh map of
   Eq. 19–20 on its standard deviations, K = V S Vᵀ and D = V 2√S Vᵀ (Eq. 18, §2.3);
3. control law: :class:`compliant.control.CartesianImpedance` (Eq. 21–22, rotational
   impedance and dynamically consistent null-space posture term included);
4. physics: one 1 ms :meth:`MujocoArm.step` (``mj_step2`` + ``mj_step1``).

Prints µs per stage and per step, the real-time factor (1 ms / step time; goal ≥ 20×, i.e.
≤ 50 µs per step) and, as the reference measured in the same run, a bare ``mujoco.mj_step``
of the same model with the same torques.

The second part times the real loop of ``compliant reproduce stiffness``: the Fig. 5 SEDS
model (K = 2, fitted here with the quick settings; the fit does not change the cost) queried
for ẋ_d at the reference and Σ̂_x (Eq. 16) at the measured position, the stiffness map
(Eq. 17–20, s ∈ [50, 300] N/m, σ rescaled along the reference) and its damping, through
:class:`compliant.policies.stiffness.StiffnessPolicy`; the same queries through the
models' public batched methods (``SEDS.predict``, ``SEDS.position_covariance``,
``StiffnessMap.eigenvalues``, ``StiffnessMap.damping``) are printed as a second reference.

Timings are the minimum over repeats (the least disturbed run); BLAS is single-threaded, as
tiny matrices gain nothing from threads. ``MujocoArm.step`` includes what a run is judged by
(:meth:`MujocoArm.failure_reasons`): the longest torque saturation, counted on saturated steps
only, and the joint-limit excess, measured only on steps where MuJoCo found a joint at its
limit (``MjData.nl``); MuJoCo's warning counters are read once, by ``report()``.

    python benchmarks/bench_arm_loop.py
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy loads its BLAS

import math  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from scipy.linalg import lapack  # noqa: E402

from compliant.control import CartesianImpedance  # noqa: E402
from compliant.policies.stiffness import (  # noqa: E402
    StiffnessPolicy,
    arm_stiffness_map,
    point_to_point_model,
    reference_trajectory,
)
from compliant.sim import MujocoArm  # noqa: E402
from compliant.sim.arm import REPORT_GOAL, REPORT_START, TOOL_DOWN  # noqa: E402

S_MIN, S_MAX, SIGMA_MIN, SIGMA_MAX, K0 = 50.0, 300.0, 1.0, 4.0, 1.0  # report §2.4
P1 = 0.5 * (S_MAX - S_MIN)
P2_GAIN = 2.0 * K0 / S_MAX
P2_OFFSET = P2_GAIN * 0.5 * (SIGMA_MAX + SIGMA_MIN)
COV_SHAPE = np.array([[1.0, 0.3, 0.0], [0.3, 0.8, 0.1], [0.0, 0.1, 0.5]])


class Loop:
    """State of one run of the loop: the arm, the controller and the DS reference."""

    def __init__(self):
        self.arm = MujocoArm.lwr4()
        self.ctrl = CartesianImpedance(self.arm)
        self.A = -2.0 * np.eye(3)
        self.x_r = REPORT_START.copy()
        self.dt = self.arm.dt

    def query(self):
        """Stand-in for the learned model: reference, velocity and covariance (3, 3)."""
        dx = self.x_r - REPORT_GOAL
        xd = self.A @ dx
        self.x_r = self.x_r + self.dt * xd
        r = math.sqrt(dx @ dx)
        # Variance large far from the goal, small near it, with a tilted principal axis.
        return self.x_r, xd, (1.0 + 60.0 * r) * COV_SHAPE

    @staticmethod
    def stiffness(cov):
        """Eq. 18–20: eigenvalues of K from the standard deviations, same eigenvectors.

        s = s_min + p1 (1 − tanh(p2)), p1 = (s_max − s_min)/2, p2 = (2 k0/s_max)(σ − σ_c)
        with σ_c the midpoint (σ_max + σ_min)/2; D has eigenvalues 2√s (report §2.3).
        """
        # LAPACK's dsyev directly: 1 µs for 3×3, against 5 µs through numpy.linalg.eigh.
        w, V, _ = lapack.dsyev(cov)
        s = S_MIN + P1 - P1 * np.tanh(P2_GAIN * np.sqrt(w) - P2_OFFSET)
        return (V * s) @ V.T, (V * np.sqrt(4.0 * s)) @ V.T

    def step(self):
        x_r, xd, cov = self.query()
        K, D = self.stiffness(cov)
        arm = self.arm
        arm.step(self.ctrl.torque(arm.q, arm.qd, x_r, xd, K, D))


class RealLoop:
    """The loop of the arm experiment: SEDS reference, K(x) and D(x) at the measured x."""

    def __init__(self, policy: StiffnessPolicy):
        self.arm = MujocoArm.lwr4()
        self.ctrl = CartesianImpedance(self.arm, orientation=TOOL_DOWN, posture=self.arm.home)
        self.policy = policy
        self.x_d = REPORT_START.copy()
        self.dt = self.arm.dt

    def step(self):
        arm = self.arm
        q, qd = arm.q, arm.qd
        x = arm.forward_kinematics(q)[0]
        v_d, K, D = self.policy(self.x_d, x)
        arm.step(self.ctrl.torque(q, qd, self.x_d, v_d, K, D))
        self.x_d = self.x_d + self.dt * v_d


def public_queries(policy: StiffnessPolicy, x_d, x):
    """The same per-step queries through the models' public (batched, checked) methods."""
    return policy.batch(x_d[None], x[None])


def per_step(fn, n: int, repeat: int = 5) -> float:
    """Seconds per call of ``fn``, the minimum over ``repeat`` rounds of ``n`` calls."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def main() -> None:
    n = 2000
    loop = Loop()
    loop.step()  # latch the controller's posture and orientation
    arm = loop.arm
    x_r, xd, cov = loop.query()
    K, D = loop.stiffness(cov)
    tau = loop.ctrl.torque(arm.q, arm.qd, x_r, xd, K, D)

    t_query = per_step(loop.query, n)
    t_stiff = per_step(lambda: loop.stiffness(cov), n)
    t_ctrl = per_step(lambda: loop.ctrl.torque(arm.q, arm.qd, x_r, xd, K, D), n)

    # The physics step alone, holding the arm with gravity compensation.
    hold = Loop()

    def physics():
        hold.arm.step(hold.arm.gravity(hold.arm.q))

    t_phys = per_step(physics, n)

    # Reference: bare MuJoCo, same model and constant torques, no Python wrapper.
    m = arm.model
    d = mujoco.MjData(m)
    d.qpos[:] = arm.home
    d.ctrl[:] = tau

    def bare():
        mujoco.mj_step(m, d)

    t_bare = per_step(bare, n)

    # The whole loop on a fresh run of the report's motion (3 s of simulated time, timed in
    # windows of 0.3 s; the least disturbed window counts, as for the stages).
    run = Loop()
    t_loop = per_step(run.step, 300, repeat=10)
    err = np.linalg.norm(run.arm.forward_kinematics(run.arm.q)[0] - run.x_r)

    print("1 kHz loop on the LWR4+ (7 joints, 1 ms step), Python, µs per step (min of repeats)")
    print(f"  model query stand-in         : {t_query * 1e6:7.2f}")
    print(f"  stiffness (Eq. 18–20)        : {t_stiff * 1e6:7.2f}")
    print(f"  CartesianImpedance.torque    : {t_ctrl * 1e6:7.2f}")
    print(f"  MujocoArm.step (physics)     : {t_phys * 1e6:7.2f}")
    print(f"  whole loop                   : {t_loop * 1e6:7.2f}   (goal ≤ 50)")
    print(f"  reference: bare mujoco.mj_step: {t_bare * 1e6:6.2f}")
    print(f"real-time factor               : {1e-3 / t_loop:7.1f}x   (goal ≥ 20)")
    print(f"loop / bare mj_step            : {t_loop / t_bare:7.1f}x")
    print(f"tracking error after the runs  : {err * 1e3:7.2f} mm")
    print(f"arm report                     : {run.arm.report()}")
    print(f"failure reasons                : {run.arm.failure_reasons() or 'none'}")

    # ------------------------------------------------------------------ the real loop
    seds = point_to_point_model(quick=True)
    smap = arm_stiffness_map()
    policy = StiffnessPolicy.calibrate(
        seds, smap, reference_trajectory(seds, REPORT_START, arm.dt, 8000)
    )
    x_d = REPORT_START.copy()
    x = x_d + np.array([0.01, -0.005, 0.003])
    t_vel = per_step(lambda: policy.velocity(x_d), n)
    t_pol = per_step(lambda: policy(x_d, x), n)
    t_pub = per_step(lambda: public_queries(policy, x_d, x), n)
    real = RealLoop(policy)
    t_real = per_step(real.step, 300, repeat=10)
    err_real = np.linalg.norm(real.arm.forward_kinematics(real.arm.q)[0] - real.x_d)

    print()
    print("Real loop: Fig. 5 SEDS (K = 2) + StiffnessMap via StiffnessPolicy, µs per step")
    print(f"  reference velocity f(x_d)    : {t_vel * 1e6:7.2f}")
    print(f"  + Σ̂_x(x), K, D at measured x : {(t_pol - t_vel) * 1e6:7.2f}")
    print(f"  policy call (both)           : {t_pol * 1e6:7.2f}")
    print(f"  same via public methods      : {t_pub * 1e6:7.2f}   ({t_pub / t_pol:.1f}x policy)")
    print(f"  whole loop                   : {t_real * 1e6:7.2f}   (goal ≤ 50)")
    print(f"real-time factor               : {1e-3 / t_real:7.1f}x   (goal ≥ 20)")
    print(f"real loop / stand-in loop      : {t_real / t_loop:7.2f}x")
    print(f"real loop / bare mj_step       : {t_real / t_bare:7.1f}x")
    print(f"tracking error after the runs  : {err_real * 1e3:7.2f} mm")
    print(f"arm report                     : {real.arm.report()}")
    print(f"failure reasons                : {real.arm.failure_reasons() or 'none'}")


if __name__ == "__main__":
    main()
