"""An offline stability certificate for a stiffness and damping schedule K(t), D(t).

For the impedance ``M ẍ + D(t) ẋ + K(t) x = 0`` (x the error to a fixed set point, M
constant SPD, K(t) SPD, D(t) PSD, differentiable), Kronander and Billard (2016) give a
sufficient condition for stability of a variable impedance: there is an α > 0 such that, for
all t,

    (i)   α M − D(t) ⪯ 0,
    (ii)  K̇(t) + α Ḋ(t) − 2 α K(t) ≺ 0.

It rests on the Lyapunov function ``V = ½ (ẋ + α x)ᵀ M (ẋ + α x) + ½ xᵀ (K + α D − α² M) x``
(positive definite when (i) holds and K ≻ 0), whose derivative along the system is

    V̇ = ẋᵀ (α M − D) ẋ + ½ xᵀ (K̇ + α Ḋ − 2 α K) x,

which (i) and (ii) make negative. The paper's text was not at hand here: the conditions are
its sufficient condition as recalled, and the derivation above, which does not depend on the
recollection, is what this module rests on (and the tests check on hand computations).
A stiffness may therefore grow, but no faster than ``2 α K − α Ḋ`` with α at most the
smallest eigenvalue of M⁻¹D: in 1-D with constant damping, ``k̇ < 2 (d/m) k`` at best.

:func:`kronander_billard` evaluates both conditions at every step of a sampled schedule,
the derivatives by finite differences (:func:`numpy.gradient`, second-order in the interior),
for one α (given, or the one that satisfies the most steps), and reports where they hold, as
well as every step's own interval of feasible α. The condition is sufficient, not necessary:
a schedule that fails it somewhere is not shown unstable. For a robot, M is the task-space
inertia Λ(q), which is not constant; the certificate is then for the impedance model with the
M given (e.g. the largest Λ along the path for condition (i)), not for the arm itself.

:func:`impedance_energy_excess` and :func:`largest_rise` measure the energy a sampled
element created over a run (:func:`pose_energy_excess` for a translational and a rotational
element together, the rotation in the chart of its exact rotation vector);
:func:`passivity_run` puts one run's numbers without and with a tank, and its certificate,
in the shape every experiment's ``metrics["passivity"]`` shares.

Reference: K. Kronander and A. Billard, "Stability considerations for variable impedance
control", IEEE Transactions on Robotics, 2016.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compliant.checks import as_float_array, check_positive

_GOLDEN_ITERATIONS = 80  # brackets shrink by 0.618 each: 80 reach 1e-17 of the start
_BISECT_ITERATIONS = 60


@dataclass(frozen=True)
class Certificate:
    """Where the Kronander–Billard condition holds along a schedule.

    Attributes
    ----------
    alpha : float
        The α [1/s] the conditions were evaluated with (NaN if no step admits any α).
    holds : ndarray of bool, shape (T,)
        Both conditions at step t with ``alpha``.
    damping_ok, stiffness_ok : ndarray of bool, shape (T,)
        Condition (i) and condition (ii) alone, with ``alpha``.
    alpha_interval : ndarray, shape (T, 2)
        Per step, the α [1/s] for which both hold: ``lo < α ≤ hi`` (NaN, NaN when none).
    stiffness_margin : ndarray, shape (T,)
        λ_max(K̇ + α Ḋ − 2 α K) [N/(m s)] with ``alpha``: negative where (ii) holds.
    """

    alpha: float
    holds: np.ndarray
    damping_ok: np.ndarray
    stiffness_ok: np.ndarray
    alpha_interval: np.ndarray
    stiffness_margin: np.ndarray

    @property
    def certified(self) -> bool:
        """True if both conditions hold at every step with one α: the schedule is stable."""
        return bool(self.holds.all())

    @property
    def fraction(self) -> float:
        """The fraction of steps where both hold."""
        return float(self.holds.mean())

    def failing_steps(self) -> np.ndarray:
        """Indices of the steps where they do not hold, (n,) int."""
        return np.flatnonzero(~self.holds)

    def failing_intervals(self, dt: float) -> list[list[float]]:
        """Where they do not hold, as ``[start, end]`` times [s] of runs of consecutive
        failing steps (step i at ``i dt``; end is the last failing step's time)."""
        dt = check_positive("dt", dt)
        bad = np.flatnonzero(~self.holds)
        if bad.size == 0:
            return []
        breaks = np.flatnonzero(np.diff(bad) > 1)
        starts = np.concatenate([[bad[0]], bad[breaks + 1]])
        ends = np.concatenate([bad[breaks], [bad[-1]]])
        return [[float(a * dt), float(b * dt)] for a, b in zip(starts, ends, strict=True)]


def kronander_billard(K, D, dt: float, mass=1.0, alpha: float | None = None) -> Certificate:
    """Check the sufficient stability condition of Kronander & Billard (2016) step by step.

    Parameters
    ----------
    K : array_like, shape (T,), (T, d) or (T, d, d)
        Stiffness [N/m] per step: scalar (1-D), diagonal, or full symmetric; T ≥ 2.
    D : array_like, same shape as K
        Damping [N s/m].
    dt : float
        Sampling period [s].
    mass : float, (d,) or (d, d)
        Constant inertia M [kg], SPD.
    alpha : float, optional
        α [1/s] > 0. Default: an α satisfying both conditions at the most steps (the largest
        overlap of the per-step intervals).

    Returns
    -------
    Certificate

    Raises
    ------
    ValueError
        Wrong shapes, non-finite values, fewer than 2 steps, K not symmetric, M not SPD.
    """
    K = _as_matrices("K", K)
    D = _as_matrices("D", D)
    if D.shape != K.shape:
        raise ValueError(f"D: expected the shape of K {K.shape}, got {D.shape}")
    if K.shape[0] < 2:
        raise ValueError(f"K: expected at least 2 steps to differentiate, got {K.shape[0]}")
    dt = check_positive("dt", dt)
    d = K.shape[1]
    M = _as_mass(mass, d)
    for name, A in (("K", K), ("D", D)):
        if not np.allclose(A, np.swapaxes(A, 1, 2), rtol=1e-9, atol=1e-12):
            raise ValueError(f"{name}: expected symmetric matrices")
    Kdot = np.gradient(K, dt, axis=0)
    Ddot = np.gradient(D, dt, axis=0)

    # (i) ⟺ α ≤ λ_min(L⁻¹ D L⁻ᵀ), M = L Lᵀ.
    Linv = np.linalg.inv(np.linalg.cholesky(M))
    a_max = np.linalg.eigvalsh(Linv @ D @ Linv.T)[:, 0]
    interval = _stiffness_intervals(Kdot, Ddot - 2.0 * K, np.maximum(a_max, 0.0))

    alpha = _best_alpha(interval) if alpha is None else check_positive("alpha", alpha)
    if np.isfinite(alpha):
        damping_ok = a_max >= alpha * (1.0 - 1e-12)
        margin = _lambda_max(Kdot + alpha * (Ddot - 2.0 * K))
    else:
        damping_ok = np.zeros(len(K), dtype=bool)
        margin = np.full(len(K), np.nan)
    stiffness_ok = margin < 0.0
    return Certificate(
        alpha=float(alpha),
        holds=damping_ok & stiffness_ok,
        damping_ok=damping_ok,
        stiffness_ok=stiffness_ok,
        alpha_interval=interval,
        stiffness_margin=margin,
    )


def _lambda_max(A: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, -1, -2)))[..., -1]


def _stiffness_intervals(Kdot, B, a_max) -> np.ndarray:
    """Per step, the α in (0, a_max] with λ_max(K̇ + α B) < 0, as (lo, hi) (NaN when none).

    g(α) = λ_max(K̇ + α B) is convex in α (a maximum of affine functions), so the set is an
    interval: its minimum on [0, a_max] by golden section, then each end by bisection.
    """
    T = len(Kdot)

    def g(a):
        return _lambda_max(Kdot + a[:, None, None] * B)

    lo, hi = np.zeros(T), a_max.copy()
    r = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(_GOLDEN_ITERATIONS):
        c, e = hi - r * (hi - lo), lo + r * (hi - lo)
        left = g(c) < g(e)
        hi = np.where(left, e, hi)
        lo = np.where(left, lo, c)
    a_best = 0.5 * (lo + hi)
    feasible = (g(a_best) < 0.0) & (a_best > 0.0)

    # Left end: the largest α in [0, a_best] with g ≥ 0 (0 if g(0) < 0 already).
    left_lo, left_hi = np.zeros(T), a_best.copy()
    right_lo, right_hi = a_best.copy(), a_max.copy()
    for _ in range(_BISECT_ITERATIONS):
        m = 0.5 * (left_lo + left_hi)
        neg = g(m) < 0.0
        left_hi = np.where(neg, m, left_hi)
        left_lo = np.where(neg, left_lo, m)
        m = 0.5 * (right_lo + right_hi)
        neg = g(m) < 0.0
        right_lo = np.where(neg, m, right_lo)
        right_hi = np.where(neg, right_hi, m)
    start = np.where(g(np.zeros(T)) < 0.0, 0.0, left_lo)
    end = np.where(g(a_max) < 0.0, a_max, right_lo)
    out = np.stack([start, end], axis=1)
    out[~feasible] = np.nan
    return out


def _best_alpha(interval: np.ndarray) -> float:
    """An α covered by the most intervals (lo, hi] (NaN if every one is empty)."""
    ok = np.isfinite(interval[:, 0])
    if not ok.any():
        return float("nan")
    lo, hi = np.sort(interval[ok, 0]), np.sort(interval[ok, 1])
    # α is covered by (lo, hi] iff lo < α and not hi < α (hi < α implies lo < α): the count
    # is a difference of two ranks. The best α is a right end or between two ends.
    ends = np.unique(np.concatenate([lo, hi]))
    candidates = np.concatenate([hi, 0.5 * (ends[1:] + ends[:-1])])
    counts = np.searchsorted(lo, candidates, "left") - np.searchsorted(hi, candidates, "left")
    return float(candidates[int(np.argmax(counts))])


def _as_matrices(name: str, value) -> np.ndarray:
    arr = as_float_array(name, value, ndim=(1, 2, 3))
    if arr.ndim == 1:
        return arr[:, None, None]
    if arr.ndim == 2:
        return arr[:, :, None] * np.eye(arr.shape[1])
    if arr.shape[1] != arr.shape[2]:
        raise ValueError(f"{name}: expected (T, d, d) matrices, got shape {arr.shape}")
    return arr


def _as_mass(mass, d: int) -> np.ndarray:
    M = as_float_array("mass", mass, ndim=(0, 1, 2))
    if M.ndim == 0:
        M = M * np.eye(d)
    elif M.ndim == 1:
        if M.shape != (d,):
            raise ValueError(f"mass: expected a scalar, ({d},) or ({d}, {d}), got {M.shape}")
        M = np.diag(M)
    elif M.shape != (d, d):
        raise ValueError(f"mass: expected a scalar, ({d},) or ({d}, {d}), got {M.shape}")
    if not np.allclose(M, M.T) or np.linalg.eigvalsh(M)[0] <= 0.0:
        raise ValueError("mass: expected a symmetric positive definite inertia")
    return M


# ------------------------------------------------------------------- the element's energy
def impedance_energy_excess(x_err, force, stiffness, tank_energy=None) -> np.ndarray:
    """The energy a sampled impedance element created, tick by tick [J].

    The element is the spring and damper between the controlled point x and its reference
    x_d: a two-port whose force on the robot is ``F = −K x̃ − D ẋ̃`` (x̃ = x − x_d), held
    over each control period (zero-order hold), with the storage ``S = ½ x̃ᵀ K_sym x̃ + T``
    (K_sym the symmetric part of the K applied at that tick, T a tank's energy). Over one
    step the element gives the robot ``F_i·(x_{i+1} − x_i)`` and takes ``F_i·(x_{d,i+1} −
    x_{d,i})`` from whatever moves the reference, so the energy it created up to tick k is

        E_k = Σ_{i<k} F_iᵀ (x̃_{i+1} − x̃_i) + S_k − S_0                      [J]

    A passive element keeps ``E_k − E_j ≤ 0`` for every j ≤ k (:func:`largest_rise`): a
    constant spring returns what it stored (up to the sampling's ``½ Δx̃ᵀ K Δx̃`` a step, a
    real property of a sampled spring, which the damper's ``δt ẋ̃ᵀ D ẋ̃`` exceeds for
    ``D > K δt / 2``), the damper only takes. What makes
    E grow is what is not a spring or damper: a stiffness raised while x̃ ≠ 0 (the jump
    ½ x̃ᵀ ΔK x̃ appears in S with no work done), a K that is not symmetric (its skew part
    does work that no potential stores), a negative damping. A tank that pays every
    stiffness change from T keeps the jumps out of S + T
    (:class:`~compliant.control.energy_tank.EnergyTank`).

    The element's view does not depend on the arm: it is exact for the sampled law whatever
    the integrator, and says nothing of the arm's own terms (the Coriolis compensation, the
    null-space torque: :mod:`compliant.sim.passivity` measures the closed loop). Forces that
    are not the element's (feed-forward, force feedback) are sources by design and are not
    passed in.

    Parameters
    ----------
    x_err : array_like, shape (T + 1, d)
        x̃ at the ticks [m].
    force : array_like, shape (T, d)
        The element's force on the robot at ticks 0 … T − 1 [N] (per kg: [m/s²] for a unit
        apparent mass, then E is in J per kg).
    stiffness : array_like, shape (T + 1, d, d)
        The K applied at each tick [N/m] (repeat the last for tick T).
    tank_energy : array_like, shape (T + 1,), optional
        T at each tick after its payment [J].

    Returns
    -------
    ndarray, shape (T + 1,)
        E_k [J], E_0 = 0.
    """
    x_err = as_float_array("x_err", x_err, ndim=2)
    n, d = x_err.shape
    force = as_float_array("force", force, shape=(n - 1, d))
    K = as_float_array("stiffness", stiffness, shape=(n, d, d))
    K_sym = 0.5 * (K + np.swapaxes(K, 1, 2))
    storage = 0.5 * np.einsum("ti,tij,tj->t", x_err, K_sym, x_err)
    if tank_energy is not None:
        storage = storage + as_float_array("tank_energy", tank_energy, shape=(n,))
    work = np.concatenate([[0.0], np.cumsum(np.einsum("ti,ti->t", force, np.diff(x_err, axis=0)))])
    return work + storage - storage[0]


def pose_energy_excess(
    x_err, rot_err, wrench, stiffness, rotational_stiffness, tank_energy=None
) -> np.ndarray:
    """The energy a sampled pose impedance (a translational and a rotational element) created,
    tick by tick [J]: :func:`impedance_energy_excess` on the stacked error ``[x̃; ẽ]``.

    The rotational element is the one of
    :class:`~compliant.control.CartesianImpedance`: its torque on the robot
    ``τ = K_R e_R + D_R (ω_d − ω) = −K_R ẽ − D_R ω̃`` with ẽ = log(R R_dᵀ) = −e_R [rad], the
    exact rotation vector that takes R_d to R (base frame), and its storage ``½ ẽᵀ K_R ẽ``
    with the K_R applied at that tick. Its work is counted along the chart of ẽ,
    ``τ_iᵀ (ẽ_{i+1} − ẽ_i)``: there the spring with a symmetric K_R is the gradient of its
    storage, so a constant K_R creates nothing but the sampled spring's ``½ Δẽᵀ K_R Δẽ`` a
    step, exactly as a translational spring (whatever the angle, up to π), while a K_R raised
    at ẽ ≠ 0 shows its jump ``½ ẽᵀ ΔK_R ẽ``; the damper's displacement in the chart is
    δt ω̃ to first order in the angle. The translational and rotational parts of E add
    (block-diagonal storage), and a tank's energy (one tank paying both,
    :meth:`~compliant.control.energy_tank.EnergyTank.step_pose`) is counted once.

    Parameters
    ----------
    x_err : array_like, shape (T + 1, 3)
        x̃ = x − x_d [m] at the ticks.
    rot_err : array_like, shape (T + 1, 3)
        ẽ = log(R R_dᵀ) [rad] at the ticks (``−last_orientation_error`` of the law).
    wrench : array_like, shape (T, 6)
        The element's force [N] and torque [N m] on the robot at ticks 0 … T − 1 (the law's
        ``last_wrench``: without the null-space term or any feed-forward).
    stiffness : array_like, shape (T + 1, 3, 3)
        The K applied at each tick [N/m].
    rotational_stiffness : array_like, shape (T + 1, 3, 3)
        The K_R applied at each tick [N m/rad].
    tank_energy : array_like, shape (T + 1,), optional
        T at each tick after its payment [J].

    Returns
    -------
    ndarray, shape (T + 1,)
        E_k [J], E_0 = 0; :func:`largest_rise` of it is what the element created.
    """
    x_err = as_float_array("x_err", x_err, ndim=2)
    n = x_err.shape[0]
    if x_err.shape != (n, 3):
        raise ValueError(f"x_err: expected shape (T + 1, 3), got {x_err.shape}")
    rot_err = as_float_array("rot_err", rot_err, shape=(n, 3))
    wrench = as_float_array("wrench", wrench, shape=(n - 1, 6))
    K = as_float_array("stiffness", stiffness, shape=(n, 3, 3))
    K_R = as_float_array("rotational_stiffness", rotational_stiffness, shape=(n, 3, 3))
    blocks = np.zeros((n, 6, 6))
    blocks[:, :3, :3], blocks[:, 3:, 3:] = K, K_R
    return impedance_energy_excess(np.hstack([x_err, rot_err]), wrench, blocks, tank_energy)


def largest_rise(E) -> float:
    """The most energy an element created over any interval of a run [J]:
    ``max_k (E_k − min_{j ≤ k} E_j)`` for E of :func:`impedance_energy_excess`.

    Passivity holds from every instant, not only from the start: a passive element has
    ``E_k − E_j ≤ 0`` for all j ≤ k. The running E's own maximum would hide an injection
    that follows a larger dissipation (measured on the transport's extrapolated
    reproduction, the MI element's spring and damper without the drift of its damper's
    reference, which it now counts: E's maximum 0 J, an injection of 18.8 J/kg in 50 ms).
    0 for a run whose E never rises; NaN for an empty one.
    """
    E = as_float_array("E", E, ndim=1)
    return float((E - np.minimum.accumulate(E)).max()) if E.size else float("nan")


def passivity_run(
    without_tank: dict, with_tank: dict, certificate: Certificate | None, dt: float
) -> dict:
    """One run's entry of an experiment's ``metrics["passivity"]``: the same element run
    without and with its energy tank, and the certificate of its schedule.

    Parameters
    ----------
    without_tank, with_tank : dict
        Each variant's numbers, at least ``tracking_error_rms_m`` [m] (and, by the block's
        convention, ``energy_excess_J`` from :func:`largest_rise`, ``diverged``, and with the
        tank its record).
    certificate : Certificate or None
        :func:`kronander_billard` of the schedule; None where none is stated for the run.
    dt : float
        The schedule's sample spacing [s].

    Returns
    -------
    dict
        ``without_tank``, ``with_tank``, ``tracking_cost_m`` (the tank's: with minus
        without [m]), ``kronander_billard_fraction`` and ``kronander_billard_failing_s``
        (:meth:`Certificate.failing_intervals`; both None without a certificate).
    """
    return {
        "without_tank": without_tank,
        "with_tank": with_tank,
        "tracking_cost_m": with_tank["tracking_error_rms_m"] - without_tank["tracking_error_rms_m"],
        "kronander_billard_fraction": None if certificate is None else certificate.fraction,
        "kronander_billard_failing_s": (
            None if certificate is None else certificate.failing_intervals(dt)
        ),
    }
