"""Passivity of a variable-stiffness Cartesian impedance on the MuJoCo arm, measured.

A run holds the flange at a fixed set point x_d with the Cartesian impedance
``τ = Jᵀ F + g(q)``, ``F = [K(t) (x_d − x) − D(t) ẋ; k_r e_R − D_r ω]`` (the wrench of
:class:`~compliant.control.CartesianImpedance`, without its null-space posture torque, and
with gravity compensation only, see below) while the translational stiffness follows a
given schedule, optionally through an :class:`~compliant.control.energy_tank.EnergyTank`.
At every step it records the storage

    H = ½ q̇ᵀ M(q) q̇ + ½ x̃ᵀ K x̃ + ½ k_r θ² + T        [J]

(kinetic energy with the rotor armature, the translational spring with the K applied now,
the rotational spring, θ the angle of R_d Rᵀ, and the tank's energy T, zero without a tank)
and the work the environment did on the arm,

    W(t) = Σ δt ½ (q̇_i + q̇_{i+1})ᵀ (J_siteᵀ w_i + τ_constraint,i)    [J]

(the applied wrenches w at their sites — MuJoCo's ``xfrc_applied`` — and the generalised
constraint forces ``qfrc_constraint``: contacts and joint limits; in one step of δt a
generalised force f changes the kinetic energy by δt f · (q̇_i + q̇_{i+1})/2). Passivity
with respect to the environment's port is ``H(t) − H(0) ≤ W(t)``; the run reports the
*excess* ``H(t) − H(0) − W(t)`` [J], its largest value, and the energy balance's residual
(the excess plus what the dampings took).

Gravity is compensated exactly (``g(q)`` is MuJoCo's own, of the state it steps), so H holds
no gravitational potential energy. The joints' viscous damping and the impedance's damping
only dissipate.

Coriolis: :class:`~compliant.control.CartesianImpedance` adds the whole bias ``n(q, q̇)``,
Coriolis and centrifugal torques included. With the skew-symmetry ``q̇ᵀ (Ṁ − 2C) q̇ = 0`` its
Coriolis compensation ``τ_c = n(q, q̇) − g(q) = C q̇`` injects the power
``P_c = q̇ᵀ τ_c = ½ q̇ᵀ Ṁ q̇`` into ``½ q̇ᵀ M q̇`` (derivation in
:mod:`compliant.control.energy_tank`, "The Coriolis compensation"), which has no sign. The
passive law (Ott 2008, Cartesian impedance with gravity compensation) keeps C;
:func:`run_passivity` uses it by default and measures the project's law with
``coriolis=True``, recording the work of τ_c (``injected``, τ_c over the step at the mean
velocity, like every other force here) and leaving it out of the residual. Measured
(K = 1000 N/m, D = 0, 5 cm offset, 1 s): the energy balance's gap is 0.155 J, ∫ P_c dt =
0.156 J, and the residual with it counted ≤ 2.4e-3 J, the passive law's size (≤ 2e-3 J);
tests/test_passivity.py. On the LWR4+ as modelled the joints' viscous damping (0.1–0.5 N m
s/rad) takes more than τ_c injects in the runs tried (60 random offsets up to 10 cm and pushes
of 20–60 N, K = 100 to 1000 N/m, D = 0, 0.6 s): no run without clipped torques had an
excess above the tolerance. Without joint damping it does not: K = 1000 N/m,
D = 0, a 5 cm offset along z, 0.5 s gives an excess of 0.070 J (> :data:`EXCESS_TOLERANCE`,
the passive law 2e-4 J) with no stiffness change at all. With ``tank_pays_coriolis`` the
tank pays ``δt q̇ᵀ τ_c`` a tick and τ_c is withheld when it cannot: 6e-4 J there.

Numerical tolerance: with constant gains the passive law is a spring-damper to a fixed point,
so the energy balance's residual of a constant-stiffness run is the error of the 1 kHz
semi-implicit Euler step (and of the bookkeeping). Measured on the LWR4+ over 0.5 s (K = 100,
300, 1000 N/m; D = 2√K or 0; offsets of 5 and 5.4 cm; an 18 N push for 50 ms): the residual
lies in [−0.0104, +0.0065] J, the largest positive value at K = 1000 N/m with D = 0. Pressing
the tool onto a table (set point 7 and 9 cm past where the tool meets it, K = 300 and
1000 N/m, 0.6 s) it lies in
[−0.028, +0.0034] J: the soft contact takes more energy than the bookkeeping counts, the safe
side. Only a positive residual can make a passive run look non-passive:
:data:`EXCESS_TOLERANCE` = 0.02 J is three times the largest one measured. The designed
violation below is 0.92 J (free) and 2.1–3.6 J (on the table). The tolerance holds for that
range of motion only: the step's error grows with speed, and with set points 17–20 cm from
the flange (K = 1000 N/m, D = 0, 0.5 s) the passive law's residual reaches 0.050–0.053 J.
Such runs on the modelled arm still show no excess (the joints' damping takes more), but a
check of faster motions needs a smaller step or a tolerance measured for them.

Not covered: the null-space posture impedance (its dynamically consistent projection
``Nᵀ τ0`` is not passive with respect to this storage; runs here use none, so the
self-motion is damped by the joints' damping alone, fine over the short runs) and a moving
set point (the reference's motion does work on the error dynamics).

Reference: C. Ott, "Cartesian Impedance Control of Redundant and Flexible-Joint Robots",
Springer STAR 49, 2008 (the passivity of ``τ = g(q) + Jᵀ F`` with the storage above).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from compliant.checks import as_float_array, check_int, check_positive
from compliant.control import CartesianImpedance
from compliant.control.energy_tank import EnergyTank
from compliant.control.robot import orientation_error

#: Tolerance on the energy excess [J]: three times the largest positive residual of the
#: constant-stiffness runs of the module docstring (0.0065 J; tests/test_passivity.py
#: measures it again).
EXCESS_TOLERANCE = 0.02  # J

FRAME = "flange"


@dataclass(frozen=True)
class Push:
    """A wrench applied at a site for a while (base frame).

    Attributes
    ----------
    wrench : ndarray, shape (6,) or (3,)
        Force [N] (then torque [N m]).
    start, duration : float
        From ``start`` [s] for ``duration`` [s].
    site : str
        The frame it acts at (default the flange).
    """

    wrench: np.ndarray
    start: float
    duration: float
    site: str = FRAME


@dataclass
class PassivityRun:
    """What one run measured, every array (n_steps + 1,) at the states t_i = i δt.

    Attributes
    ----------
    t : ndarray
        Time [s].
    kinetic, spring, rotational, tank : ndarray
        The parts of H [J].
    storage : ndarray
        H [J].
    work : ndarray
        W(t) [J], the environment's work since t = 0.
    dissipated : ndarray
        The energy the dampings took since t = 0 [J]: the impedance's D and D_r and the
        joints' viscous damping (MuJoCo's implicit one, at q̇_{i+1}), each force over the
        step's displacement.
    excess : ndarray
        H(t) − H(0) − W(t) [J].
    injected : ndarray
        The work of the Coriolis compensation τ_c = n(q, q̇) − g(q) at the ticks it was
        applied, since t = 0 [J] (module docstring; zeros for ``coriolis=False``).
    residual : ndarray
        H(t) − H(0) − W(t) + dissipated(t) − injected(t) [J]: the energy balance's error.
        Zero for exact integration with a constant stiffness and no tank; its size there is
        the numerical error that :data:`EXCESS_TOLERANCE` covers. (With a tank the damping's
        energy also fills T, and what the tank paid for τ_c left T, so the residual then
        counts them twice: read ``excess`` instead.)
    stiffness : ndarray, shape (n_steps + 1, 3, 3)
        The K applied at each tick [N/m] (the last row repeats the last tick's).
    refused : int
        Ticks at which the tank did not apply the desired stiffness (0 without a tank).
    withheld : int
        Ticks at which the tank could not pay for τ_c, which was left out (0 unless
        ``tank_pays_coriolis``).
    saturated_steps : int
        Steps with a clipped torque (the energy bookkeeping assumes none).
    """

    t: np.ndarray
    kinetic: np.ndarray
    spring: np.ndarray
    rotational: np.ndarray
    tank: np.ndarray
    work: np.ndarray
    dissipated: np.ndarray
    stiffness: np.ndarray
    injected: np.ndarray
    refused: int = 0
    withheld: int = 0
    saturated_steps: int = 0
    storage: np.ndarray = field(init=False)
    excess: np.ndarray = field(init=False)
    residual: np.ndarray = field(init=False)

    def __post_init__(self):
        self.storage = self.kinetic + self.spring + self.rotational + self.tank
        self.excess = self.storage - self.storage[0] - self.work
        self.residual = self.excess + self.dissipated - self.injected

    @property
    def max_excess(self) -> float:
        """The largest H(t) − H(0) − W(t) [J]."""
        return float(self.excess.max())

    def holds(self, tol: float = EXCESS_TOLERANCE) -> bool:
        """Whether H(t) − H(0) ≤ W(t) + tol at every step (and no torque was clipped)."""
        return self.max_excess <= tol and self.saturated_steps == 0


def run_passivity(
    arm,
    K,
    D,
    set_point,
    tank: EnergyTank | None = None,
    pushes: Sequence[Push] = (),
    q0=None,
    rotational_stiffness: float = 50.0,
    rotational_damping: float = 2.0,
    coriolis: bool = False,
    tank_pays_coriolis: bool = False,
) -> PassivityRun:
    """Hold the flange at ``set_point`` under a stiffness schedule and measure H and W.

    Parameters
    ----------
    arm : MujocoArm
        Reset to ``q0`` (default its home) at rest; its orientation there is held.
    K, D : array_like, shape (n_steps, 3, 3)
        Desired translational stiffness [N/m] (SPD) and damping [N s/m] (PSD) per tick.
    set_point : array_like, shape (3,)
        x_d [m], base frame, fixed.
    tank : EnergyTank, optional
        Reset, then asked for the gains of every tick. None: the schedule is applied as is.
    pushes : sequence of Push
        External wrenches.
    q0 : array_like, shape (n,), optional
        Start configuration [rad].
    rotational_stiffness, rotational_damping : float
        k_r [N m/rad] (isotropic: the rotational spring then has the potential ½ k_r θ²) and
        D_r [N m s/rad].
    coriolis : bool
        False (default): ``τ = Jᵀ F + g(q)``, the passive law. True: the project's
        ``τ = Jᵀ F + n(q, q̇)`` (Coriolis and centrifugal torques cancelled; module docstring).
    tank_pays_coriolis : bool
        With ``coriolis=True`` and a tank: the tank pays ``δt q̇ᵀ τ_c`` a tick for the
        Coriolis compensation τ_c = n(q, q̇) − g(q) after the stiffness, and τ_c is left out
        at the ticks it cannot (as ``TankedImpedance(coriolis="tank")``).

    Returns
    -------
    PassivityRun
    """
    K = as_float_array("K", K, ndim=3)
    n_steps = check_int("K", K.shape[0]) if K.ndim == 3 else 0
    if K.shape[1:] != (3, 3):
        raise ValueError(f"K: expected shape (n_steps, 3, 3), got {K.shape}")
    D = as_float_array("D", D, shape=K.shape)
    x_d = as_float_array("set_point", set_point, shape=(3,))
    k_r = check_positive("rotational_stiffness", rotational_stiffness)
    for p in pushes:
        if not isinstance(p, Push):
            raise TypeError(f"pushes: expected Push items, got {type(p).__name__}")
    if tank_pays_coriolis and (tank is None or not coriolis):
        raise ValueError(
            "tank_pays_coriolis: expected coriolis=True and a tank, got "
            f"coriolis={coriolis!r}, tank={'None' if tank is None else 'given'}"
        )
    arm.reset(q0)
    dt = arm.dt
    R_d = arm.forward_kinematics(arm.q, FRAME)[1]
    ctrl = CartesianImpedance(
        arm,
        frame=FRAME,
        rotational_stiffness=k_r,
        rotational_damping=rotational_damping,
        nullspace_stiffness=0.0,
        nullspace_damping=0.0,
        orientation=R_d,
    )
    if tank is not None:
        tank.reset()
    starts = {round(p.start / dt): [] for p in pushes}
    for p in pushes:
        starts[round(p.start / dt)].append(p)
    active: list[list] = []  # [site, wrench (6,), steps left]
    zero = np.zeros(3)

    out = {
        k: np.zeros(n_steps + 1)
        for k in ("kinetic", "spring", "rotational", "tank", "work", "dissipated", "injected")
    }
    applied = np.empty((n_steps + 1, 3, 3))
    data = arm.data
    joint_damping = np.asarray(arm.model.dof_damping, dtype=float)
    D_r = ctrl.D_r
    for i in range(n_steps + 1):
        q, qd = arm.q, arm.qd
        x, R = arm.forward_kinematics(q, FRAME)
        x_err = x - x_d
        if i < n_steps:
            Ki, Di = K[i], D[i]
            if tank is not None:
                v_err = arm.jacobian(q, FRAME)[:3] @ qd
                Ki, Di = tank.step(x_err, v_err, Ki, Di)
            applied[i] = Ki
        else:
            applied[i] = applied[i - 1]
        theta = float(np.linalg.norm(orientation_error(R_d, R)))
        out["kinetic"][i] = 0.5 * qd @ arm.mass_matrix(q) @ qd
        out["spring"][i] = 0.5 * x_err @ applied[i] @ x_err
        out["rotational"][i] = 0.5 * k_r * theta * theta
        out["tank"][i] = 0.0 if tank is None else tank.energy
        if i == n_steps:
            break
        for p in starts.get(i, ()):
            w = as_float_array("wrench", p.wrench, ndim=1)
            w = np.concatenate([w, zero]) if w.shape == (3,) else w
            arm.apply_wrench(p.site, w, p.duration)
            active.append([p.site, w, max(1, round(p.duration / dt))])
        tau_ext = np.zeros(arm.n_joints)
        for a in active:
            tau_ext += arm.jacobian(q, a[0]).T @ a[1]
            a[2] -= 1
        active = [a for a in active if a[2] > 0]
        J = arm.jacobian(q, FRAME)
        v = J @ qd  # the velocities the impedance's damping of this tick acts on
        tau = ctrl.torque(q, qd, x_d, zero, Ki, Di)
        tau_c = arm.bias(q, qd) - arm.gravity(q)  # C(q, q̇) q̇, the law's Coriolis part
        if tank_pays_coriolis and not tank.pay(dt * float(qd @ tau_c)):
            coriolis_on = False
        else:
            coriolis_on = coriolis
        if not coriolis_on:
            tau -= tau_c
        arm.step(tau)
        qd1 = arm.qd
        # Each force over the step at the mean velocity: the kinetic energy's change in the
        # step is exactly δt (q̇_i + q̇_{i+1})/2 · (the generalised forces).
        qd_mean = 0.5 * (qd + qd1)
        v_mean = J @ qd_mean
        tau_ext = tau_ext + data.qfrc_constraint
        out["work"][i + 1] = out["work"][i] + dt * float(qd_mean @ tau_ext)
        damping_power = (
            v_mean[:3] @ Di @ v[:3] + v_mean[3:] @ D_r @ v[3:] + qd_mean @ (joint_damping * qd1)
        )
        out["dissipated"][i + 1] = out["dissipated"][i] + dt * float(damping_power)
        out["injected"][i + 1] = out["injected"][i] + (
            dt * float(qd_mean @ tau_c) if coriolis_on else 0.0
        )
    return PassivityRun(
        t=dt * np.arange(n_steps + 1),
        stiffness=applied,
        refused=0 if tank is None else tank.n_refused,
        withheld=0 if tank is None else tank.n_withheld,
        saturated_steps=int(arm.report()["saturated_steps"]),
        **out,
    )


# ------------------------------------------------------------------------- schedules
def damping_for(K) -> np.ndarray:
    """D = 2 √K (matrix square root) per tick, (…, 3, 3) [N s/m]: the report's §2.3 rule."""
    w, E = np.linalg.eigh(np.asarray(K, dtype=float))
    return (E * (2.0 * np.sqrt(np.maximum(w, 0.0)))[..., None, :]) @ np.swapaxes(E, -1, -2)


def step_schedule(
    n_steps: int, dt: float, k_low: float, k_high: float, t_jump: float, ramp: float
) -> np.ndarray:
    """K(t) = k I rising linearly from ``k_low`` to ``k_high`` [N/m] over ``ramp`` [s] from
    ``t_jump`` [s]: the designed schedule of a fast stiffness increase, (n_steps, 3, 3)."""
    t = dt * np.arange(n_steps)
    k = k_low + (k_high - k_low) * np.clip((t - t_jump) / max(ramp, dt), 0.0, 1.0)
    return k[:, None, None] * np.eye(3)


def random_schedule(
    n_steps: int,
    dt: float,
    k_range: tuple[float, float],
    period: float,
    ramp: float,
    random_state: np.random.Generator,
) -> np.ndarray:
    """Full SPD stiffnesses with eigenvalues uniform in ``k_range`` [N/m] and random
    eigenvectors, a new one every ``period`` [s] reached linearly over ``ramp`` [s],
    (n_steps, 3, 3)."""
    lo, hi = k_range
    n_knots = int(np.ceil(n_steps * dt / period)) + 1
    knots = np.empty((n_knots, 3, 3))
    for j in range(n_knots):
        Q, _ = np.linalg.qr(random_state.standard_normal((3, 3)))
        knots[j] = (Q * random_state.uniform(lo, hi, 3)) @ Q.T
    t = dt * np.arange(n_steps)
    j = np.minimum((t // period).astype(int), n_knots - 2)
    a = np.clip((t - j * period) / ramp, 0.0, 1.0)[:, None, None]
    return (1.0 - a) * knots[j] + a * knots[j + 1]


# ------------------------------------------------------------------ the reported check
#: The designed violation: 100 → 1000 N/m in 10 ms from t = 0.1 s, the set point 5 cm from
#: the flange at home along x, D = 2√K, 0.5 s (about 1.1 J appear without a tank).
DESIGNED = {"k_low": 100.0, "k_high": 1000.0, "t_jump": 0.1, "ramp": 0.01, "duration": 0.5}
DESIGNED_OFFSET = (0.05, 0.0, 0.0)  # m
#: The tank of the reported check [J]: floor 100 N/m (the schedule's lowest), starting empty.
DESIGNED_TANK = {"energy_min": 0.01, "energy_max": 0.5}


def designed_check(arm, tank: bool = True, n_random: int = 3, random_state: int = 0) -> dict:
    """The designed stiffness rise without and with the tank, and random schedules.

    The rise of :data:`DESIGNED` at the :data:`DESIGNED_OFFSET` is run with the schedule as
    is and through an :class:`~compliant.control.energy_tank.EnergyTank` (floor 100 N/m,
    :data:`DESIGNED_TANK`); then ``n_random`` random schedules (:func:`random_schedule`,
    eigenvalues in [100, 1000] N/m, a new one every 50 ms reached in 5 ms, a random offset of
    up to 5 cm per axis and a push of up to 15 N per axis for 30 ms) likewise. Passive law
    ``τ = Jᵀ F + g(q)`` at a fixed set point (module docstring).

    Parameters
    ----------
    arm : MujocoArm
    tank : bool
        False runs the "with tank" runs without one too (for the tests: the check must then
        fail).
    n_random : int
        Random schedules (≥ 0).
    random_state : int
        Seed of the random schedules.

    Returns
    -------
    dict
        ``designed``: ``without_tank`` and ``with_tank``, each ``max_excess_J``,
        ``saturated_steps``, ``holds`` (excess ≤ :data:`EXCESS_TOLERANCE`, no clipped
        torque), ``refused_ticks``; ``random``: the same per schedule; ``tolerance_J``.
    """
    n_random = check_int("n_random", n_random, minimum=0)
    n = round(DESIGNED["duration"] / arm.dt)
    x0 = arm.forward_kinematics(arm.home, FRAME)[0]
    rng = np.random.default_rng(random_state)

    def both(K, x_d, pushes=()):
        D = damping_for(K)
        runs = {}
        for key, with_tank in (("without_tank", False), ("with_tank", tank)):
            t = EnergyTank(100.0, dt=arm.dt, **DESIGNED_TANK) if with_tank else None
            r = run_passivity(arm, K, D, x_d, tank=t, pushes=pushes)
            runs[key] = {
                "max_excess_J": r.max_excess,
                "saturated_steps": r.saturated_steps,
                "holds": r.holds(),
                "refused_ticks": r.refused,
            }
        return runs

    rise = {k: DESIGNED[k] for k in ("k_low", "k_high", "t_jump", "ramp")}
    out = {
        "designed": both(step_schedule(n, arm.dt, **rise), x0 + np.array(DESIGNED_OFFSET)),
        "random": [],
        "tolerance_J": EXCESS_TOLERANCE,
        "tank": bool(tank),
    }
    for _ in range(n_random):
        K = random_schedule(n, arm.dt, (100.0, 1000.0), 0.05, 0.005, rng)
        offset = rng.uniform(-0.05, 0.05, 3)
        push = Push(rng.uniform(-15.0, 15.0, 3), rng.uniform(0.05, 0.4), 0.03)
        out["random"].append(both(K, x0 + offset, [push]))
    return out
