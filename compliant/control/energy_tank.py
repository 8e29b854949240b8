"""An energy tank that keeps a variable-stiffness Cartesian impedance passive.

A stiffness that changes while the controlled point is away from its set point changes the
spring's stored energy ``½ x̃ᵀ K x̃`` without any work done on the robot: a fast increase at an
offset makes energy appear from nowhere. After Ferraguti, Secchi and Fantuzzi (2013), the
controller keeps a *tank*, a virtual energy store with state x_t and energy ``T = ½ x_t²``,
that the impedance's own damping fills and that every stiffness change must be paid from; a
change the tank cannot pay is not applied and the stiffness falls back to a constant, passive
one. With the storage ``H = ½ ẋᵀ Λ ẋ + ½ x̃ᵀ K(t) x̃ + T`` the closed loop then satisfies
``Ḣ ≤ F_extᵀ ẋ`` (passive with respect to the environment's port).

Bookkeeping used here (per tick, discrete, exact for the jump of a tick)
------------------------------------------------------------------------
At tick k, with x̃_k = x_k − x_d,k (m) and ẋ̃_k = ẋ_k − ẋ_d,k (m/s):

1. **fill**: ``T += η (x̃_k − x̃_{k−1})ᵀ D_{k−1} ẋ̃_{k−1}`` (clipped at zero): the
   energy the damping force of tick k−1, held over the step, took over the error's
   displacement since, a fraction η ∈ (0, 1] of it (the paper's dissipation term
   ``σ ẋ̃ᵀ D ẋ̃``). The displacement, not δt times a velocity, because it is exactly what the
   sampled damper took: an estimate from velocities (tried first: the step's mean velocity)
   over-filled the tank by 0.9 mJ over the 8 s SEDS run, which then showed as energy
   created (:func:`~compliant.gains.passivity.impedance_energy_excess`). η < 1 is a margin
   for what x̃ does not see (the arm's own dynamics between ticks);
2. **pay**: the desired stiffness K_des costs ``e = ½ x̃_kᵀ (K_des − K_{k−1}) x̃_k`` (J), the
   jump of the spring energy at this instant. If ``T − e ≥ T_min`` it is applied and
   ``T −= e`` (a decrease, e < 0, refills the tank). Otherwise the variable part is not
   applied: K falls back to the constant ``K_c`` (the stiffness floor), which costs
   ``½ x̃ᵀ (K_c − K_{k−1}) x̃ ≤ 0`` because every applied K ⪰ K_c; that energy goes to the tank;
3. **cap**: ``T ≤ T_max``; energy above the cap is discarded (H decreases: still passive).

This is the energy form ``½ x̃ᵀ K̇ x̃`` of the non-passive term (the spring's energy change at
constant x̃), not the paper's power port ``ẋ̃ᵀ K_var x̃`` routed through the tank's state
(``w = −K_var x̃ / x_t``): both make the same storage non-increasing, but the energy form pays
a tick's stiffness jump exactly (no integration error in the drain), works with a full
(3, 3) K that changes every tick, and keeps the storage function the experiments measure,
``½ x̃ᵀ K x̃`` with the K applied now (:mod:`compliant.sim.passivity`). The damping D_des is
always applied (a positive semi-definite damping only dissipates, whatever its rate of
change).

:class:`TankedImpedance` puts a tank in front of a :class:`~compliant.control.CartesianImpedance`
(the same ``torque`` call, the gains of every tick through :meth:`EnergyTank.step`);
:class:`TankedNullSpace` in front of the body impedance of a
:class:`~compliant.control.NullSpaceImpedance` (below).

The Coriolis compensation
-------------------------
:class:`~compliant.control.CartesianImpedance` commands ``τ = Jᵀ F + n(q, q̇)`` with the whole
bias ``n = C(q, q̇) q̇ + g(q)`` (MuJoCo's ``qfrc_bias``, :meth:`MujocoArm.bias`; g(q) = n(q, 0),
:meth:`MujocoArm.gravity`). The arm obeys ``M q̈ + C q̇ + g = τ + τ_ext − D_j q̇``, so

    d/dt ½ q̇ᵀ M q̇ = q̇ᵀ M q̈ + ½ q̇ᵀ Ṁ q̇ = q̇ᵀ (τ − g + τ_ext − D_j q̇) + ½ q̇ᵀ (Ṁ − 2C) q̇
                   = q̇ᵀ (τ − g + τ_ext − D_j q̇)

because ``q̇ᵀ (Ṁ − 2C) q̇ = 0`` (Slotine and Li 1991, ch. 9; Ott 2008 — the quadratic form
vanishes for every factorisation C of the Coriolis vector, since the Coriolis and centrifugal
forces do no work). The law's τ holds ``τ_c = n(q, q̇) − g(q) = C q̇``, a torque the passive
law ``τ = Jᵀ F + g(q)`` does not command, and its power

    P_c = q̇ᵀ τ_c = q̇ᵀ (n(q, q̇) − g(q)) = ½ q̇ᵀ Ṁ q̇        [W]

goes into ``½ q̇ᵀ M q̇`` with no work done at the environment's port; it has no sign. Measured
on the LWR4+ (K = 1000 N/m, D = 0, a 5 cm offset, 1 s): ∫ P_c dt = 0.156 J against the energy
balance's gap of 0.155 J, the rest (≤ 2.4e-3 J) the integrator's error
(:mod:`compliant.sim.passivity`, tests/test_passivity.py). On the modelled arm the joints'
viscous damping takes more than that in the runs tried; without it the same law violates the
passivity inequality with no stiffness change at all (0.070 J).

``TankedImpedance(coriolis="tank")`` makes the tank pay for it: every tick, after the
stiffness, it asks :meth:`EnergyTank.pay` for ``δt q̇_kᵀ τ_c,k`` and, when the tank cannot pay,
leaves τ_c out of this tick's torque. That is sound because τ_c, unlike an external force, is
the controller's own term and can be withheld: the law at such a tick is ``Jᵀ F + g(q)``,
which is passive; a negative P_c (τ_c taking energy from the arm) refills the tank. The
estimate uses q̇_k, not the step's mean velocity: an error of O(δt²) a step, unpaid, which
lands in the measured excess (6e-4 J in the frictionless case above, inside
:data:`~compliant.sim.passivity.EXCESS_TOLERANCE`). What it costs is tracking a moving
reference without the Coriolis compensation at the ticks it is withheld. Measured once on the
report's SEDS skill on the LWR4+ (``run_seds_on_arm(tank=True)``, full duration, with the
20 N push; the mode set in :class:`TankedImpedance` by hand, ``run_seds_on_arm`` has no option
for it): with "tank" τ_c is never withheld — over the run it takes 0.023 J from the arm,
refilling the tank — and the motion is the "cancel" one to 1e-5 mm; with "keep" the tracking
error's RMS is 12.136 mm against 12.093 mm (max 45.80 against 45.70 mm; final error 0.010 mm
either way). The default ``coriolis="cancel"`` keeps the controller's law (the experiments'
law), which is not passive with respect to H.

The null-space body impedance
-----------------------------
:class:`TankedNullSpace` puts a tank in front of the body impedance of
:class:`~compliant.control.NullSpaceImpedance` (report Eq. 25): the spring and damper
``F = K_ns (p_d − p) + D_ns (ṗ_d − ṗ)`` at the body point p (the elbow), with
``p_d = p(q_d)`` and ``ṗ_d = J_p(q_d) q̇_d``. The tank measures p̃ = p − p_d and
ṗ̃ = J_p(q) q̇ − ṗ_d there and pays every change of K_ns, exactly as above with x̃ → p̃; the
floor is the schedule's k_min I. Its energy statement is the element's (the virtual force F
before it is mapped by J_pᵀ and projected into the null space), which is what
:func:`~compliant.gains.passivity.impedance_energy_excess` measures. Outside the tank: the
task (end-effector) part of the law, an inverse-dynamics servo ``τ = M q̈ + n`` (Eq. 23–24)
that is not an impedance and has no storage to pay from; the Coriolis term, compensated inside
that inverse dynamics (the ``n`` of τ) and not paid; and the reference's motion (q_d moves, so
p_d does). The tank makes the body *element* passive, not the closed loop.

The rotational element
----------------------
With a ``rotational_stiffness_floor`` the tank also pays the rotational stiffness K_R(t) of
:class:`~compliant.control.CartesianImpedance` (issue 22 §4), the same bookkeeping on the
rotational error in the chart of the exact rotation vector: ẽ = log(R R_dᵀ) = −e_R [rad] (the
rotation that takes R_d to R, base frame, the analogue of x̃ = x − x_d) and ω̃ = ω − ω_d
[rad/s]. The element's torque is ``τ_R = −K_R ẽ − D_R ω̃`` (= K_R e_R + D_R (ω_d − ω), the
law's), its storage ``½ ẽᵀ K_R ẽ`` [J] with the K_R applied now. At each tick
(:meth:`EnergyTank.step_pose`) the fill adds the rotational damper's work
``(ẽ_k − ẽ_{k−1})ᵀ D_R,k−1 ω̃_{k−1}`` to the translational one before the clip at zero, and the
cost adds ``½ ẽ_kᵀ (K_R,des − K_R,k−1) ẽ_k``; the pose's stiffness change is applied whole or
not at all (both fall back to their floors). In the chart of ẽ the spring ``−K_R ẽ`` with a
symmetric K_R is the gradient of its storage exactly, so a constant K_R stores and returns
energy like the translational spring; the damper's displacement ẽ_k − ẽ_{k−1} equals
δt ω̃ only to first order in the angle (the chart's Jacobian), a difference
:func:`~compliant.gains.passivity.pose_energy_excess` measures with the rest.

What it does not cover: the null-space posture torque of
:class:`~compliant.control.CartesianImpedance` (the dynamically consistent null-space torque
is not passive with respect to this storage), the rotational impedance of a tank built
without a rotational floor (then constant gains, not paid from the tank), and a moving set
point (the reference's motion does work on the error dynamics that no tank accounts for:
passivity is stated for a fixed x_d, R_d).

References: J.-J. E. Slotine and W. Li, "Applied Nonlinear Control", Prentice Hall 1991
(the skew-symmetry of Ṁ − 2C); C. Ott, "Cartesian Impedance Control of Redundant and
Flexible-Joint Robots", Springer STAR 49, 2008 (the passive law τ = g(q) + Jᵀ F);
F. Ferraguti, C. Secchi and C. Fantuzzi, "A tank-based approach to impedance
control with variable stiffness", IEEE ICRA 2013 (the tank state with T = ½ x_t², filled by
the damping's dissipation, a lower bound below which the variable stiffness is not applied,
an upper bound on the stored energy). The paper's text was not at hand here: the bookkeeping
above is stated and derived in full rather than copied from its equations.
"""

from __future__ import annotations

import math

import numpy as np

from compliant.checks import as_float_array, check_choice, check_positive
from compliant.control.cartesian_impedance import _NONE, _flat
from compliant.control.nullspace import _sqrt_psd
from compliant.control.robot import (
    check_spd3,
    gain_matrix,
    orientation_error,
    robot_dynamics,
    state_vector,
)

#: Default bounds [J]: the lower bound keeps the tank's state away from x_t = 0 (where the
#: paper's power port is singular); the cap bounds what a long quiet phase can store and later
#: release.
ENERGY_MIN = 0.01  # J
_ZERO3 = np.zeros(3)
ENERGY_MAX = 1.0  # J
#: Default η: the sampled spring creates ½ Δx̃ᵀ K Δx̃ a step (it is held over the step while
#: x̃ moves) and a held damping force sometimes gives energy back; with η = 1 everything the
#: damper took goes to the tank and those small gains show as energy created: 0.47 mJ over the
#: 8 s SEDS run on the LWR4+ (``reproduce stiffness --quick``), none with η = 0.98. 0.95 keeps
#: a margin of 2.5 times that.
FILL_FRACTION = 0.95


class EnergyTank:
    """A tank that pays for the stiffness changes of a Cartesian impedance (module docstring).

    Parameters
    ----------
    stiffness_floor : float, (3,) or (3, 3)
        K_c [N/m], SPD: the constant stiffness applied when the tank cannot pay for the
        desired one. Every desired K must satisfy K ⪰ K_c (checked), e.g. ``s_min I`` of the
        stiffness map.
    energy_min : float
        T_min [J] > 0: the tank is never drawn below it.
    energy_max : float
        T_max [J] > energy_min: the cap.
    energy_initial : float, optional
        T(0) [J] in [energy_min, energy_max]; default energy_min (the tank starts empty and
        fills by the damping's dissipation).
    fill_fraction : float
        η ∈ (0, 1]: the fraction of the damping's work that fills the tank
        (:data:`FILL_FRACTION`).
    dt : float
        Control period [s].
    rotational_stiffness_floor : float, (3,) or (3, 3), optional
        K_R,c [N m/rad], SPD: the rotational stiffness applied when the tank cannot pay for
        the desired one (:meth:`step_pose`; module docstring, "The rotational element").
        None (default): the tank pays the translational stiffness only.

    Attributes
    ----------
    energy : float
        T [J] after the last tick.
    stiffness : ndarray, shape (3, 3)
        The K applied at the last tick [N/m] (K_c before the first).
    rotational_stiffness : ndarray, shape (3, 3) or None
        The K_R applied at the last tick [N m/rad] (K_R,c before the first; None without a
        rotational floor).
    n_refused : int
        Ticks at which the desired stiffness was not applied (fallback to K_c).
    energy_paid, energy_filled : float
        Totals since the last reset [J]: paid for stiffness changes (net, decreases count
        negative) and filled by the damping.
    n_withheld : int
        Calls of :meth:`pay` the tank could not pay (the term was withheld).
    energy_extra : float
        Total paid through :meth:`pay` since the last reset [J] (net).
    """

    def __init__(
        self,
        stiffness_floor,
        energy_min: float = ENERGY_MIN,
        energy_max: float = ENERGY_MAX,
        energy_initial: float | None = None,
        fill_fraction: float = FILL_FRACTION,
        dt: float = 1e-3,
        rotational_stiffness_floor=None,
    ):
        self.stiffness_floor = _matrix3("stiffness_floor", stiffness_floor)
        self.rotational_stiffness_floor = (
            None
            if rotational_stiffness_floor is None
            else _matrix3("rotational_stiffness_floor", rotational_stiffness_floor)
        )
        self.energy_min = check_positive("energy_min", energy_min)
        self.energy_max = check_positive("energy_max", energy_max)
        if not self.energy_max > self.energy_min:
            raise ValueError(
                f"energy_max: expected more than energy_min = {self.energy_min:g} J, "
                f"got {self.energy_max:g} J"
            )
        self.fill_fraction = check_positive("fill_fraction", fill_fraction)
        if self.fill_fraction > 1.0:
            raise ValueError(f"fill_fraction: expected a value in (0, 1], got {fill_fraction:g}")
        self.dt = check_positive("dt", dt)
        self.energy_initial = self._check_energy(energy_initial)
        # check_spd3's test compiled (the same arithmetic; 0 passes): three gains a tick.
        from compliant.control.law_kernel import spd3_status

        self._spd3 = spd3_status
        self.reset()

    def _check_energy(self, energy) -> float:
        if energy is None:
            return self.energy_min
        energy = check_positive("energy_initial", energy)
        if not self.energy_min <= energy <= self.energy_max:
            raise ValueError(
                f"energy_initial: expected a value in [energy_min, energy_max] = "
                f"[{self.energy_min:g}, {self.energy_max:g}] J, got {energy:g} J"
            )
        return energy

    @property
    def state(self) -> float:
        """The paper's tank state x_t = √(2 T) [√J]."""
        return math.sqrt(2.0 * self.energy)

    def record(self) -> dict:
        """What the tank did since :meth:`reset`, for ``metrics.json``: ticks whose stiffness
        change it refused, energy paid and filled and left [J], Coriolis ticks withheld and
        the energy paid for them [J] (:meth:`pay`)."""
        return {
            "refused_ticks": int(self.n_refused),
            "energy_paid_J": float(self.energy_paid),
            "energy_filled_J": float(self.energy_filled),
            "energy_final_J": float(self.energy),
            "coriolis_withheld_ticks": int(self.n_withheld),
            "coriolis_energy_J": float(self.energy_extra),
        }

    def reset(self, energy: float | None = None) -> None:
        """Refill to ``energy`` [J] (default ``energy_initial``); forget the last tick."""
        self.energy = self.energy_initial if energy is None else self._check_energy(energy)
        self.stiffness = self.stiffness_floor.copy()
        self.n_refused = 0
        self.energy_paid = 0.0
        self.energy_filled = 0.0
        self.n_withheld = 0
        self.energy_extra = 0.0
        self._last_damping = np.zeros((3, 3))
        self._last_velocity = np.zeros(3)
        self._last_error: np.ndarray | None = None
        floor = self.rotational_stiffness_floor
        self.rotational_stiffness = None if floor is None else floor.copy()
        self._last_rot_damping = np.zeros((3, 3))
        self._last_rot_velocity = np.zeros(3)
        self._last_rot_error: np.ndarray | None = None

    def step(self, x_err, v_err, K, D) -> tuple[np.ndarray, np.ndarray]:
        """One tick: fill, pay or fall back, cap; the gains to apply.

        Parameters
        ----------
        x_err : array_like, shape (3,)
            x̃ = x − x_d [m] at this tick.
        v_err : array_like, shape (3,)
            ẋ̃ = ẋ − ẋ_d [m/s] at this tick.
        K : array_like, shape (3, 3)
            Desired stiffness [N/m], SPD, K ⪰ ``stiffness_floor``.
        D : array_like, shape (3, 3)
            Desired damping [N s/m], symmetric positive semi-definite.

        Returns
        -------
        K_applied, D_applied : ndarray, shape (3, 3)
            K is K_des or ``stiffness_floor``; D is D_des.

        Raises
        ------
        ValueError
            Wrong shapes, non-finite values, K not SPD or not ⪰ the floor, D not PSD.
        """
        # The fast shape checks of the 1 kHz loop (compliant.control.robot), then finiteness.
        x_err = state_vector("x_err", x_err, 3)
        v_err = state_vector("v_err", v_err, 3)
        K = gain_matrix("K", K, 3)
        D = gain_matrix("D", D, 3)
        for name, vec in (("x_err", x_err), ("v_err", v_err)):
            if not math.isfinite(float(vec @ vec)):
                raise ValueError(f"{name}: expected finite values, got {vec}")
        margin = K - self.stiffness_floor
        spd3 = self._spd3
        if spd3(K, False, 1e-9) or spd3(D, True, 1e-9) or spd3(margin, True, 1e-9):
            # The compiled test found a gain that fails: the Python one names it and raises.
            if not (check_spd3("K", K) and check_spd3("D", D, allow_semidefinite=True)):
                raise ValueError("K, D: expected finite gains, got NaN or inf")
            # Raises, naming "K − stiffness_floor", unless K ⪰ the floor.
            check_spd3("K − stiffness_floor", margin, allow_semidefinite=True)

        # The last tick's damping force over the error's displacement (only ≥ 0 is kept).
        work = 0.0
        if self._last_error is not None:
            work = float((x_err - self._last_error) @ self._last_damping @ self._last_velocity)
        filled = self.fill_fraction * max(work, 0.0)
        self.energy_filled += filled
        energy = self.energy + filled

        cost = 0.5 * float(x_err @ (K - self.stiffness) @ x_err)
        if energy - cost >= self.energy_min:
            applied = K
        else:
            applied = self.stiffness_floor
            cost = 0.5 * float(x_err @ (applied - self.stiffness) @ x_err)  # ≤ 0
            self.n_refused += 1
        self.energy_paid += cost
        self.energy = min(energy - cost, self.energy_max)
        self.stiffness = np.array(applied, dtype=float)
        self._last_damping = D.copy()
        self._last_velocity = v_err.copy()
        self._last_error = x_err.copy()
        return self.stiffness.copy(), D.copy()

    def step_pose(self, x_err, v_err, K, D, rot_err, omega_err, K_R, D_R):
        """One tick of the translational and rotational elements together: fill by both
        dampers, pay both stiffness changes or fall back to both floors, cap (module
        docstring, "The rotational element").

        Parameters
        ----------
        x_err, v_err, K, D
            As :meth:`step`.
        rot_err : array_like, shape (3,)
            ẽ = log(R R_dᵀ) = −e_R [rad] at this tick.
        omega_err : array_like, shape (3,)
            ω̃ = ω − ω_d [rad/s] at this tick.
        K_R : array_like, shape (3, 3)
            Desired rotational stiffness [N m/rad], K_R ⪰ ``rotational_stiffness_floor``.
        D_R : array_like, shape (3, 3)
            Desired rotational damping [N m s/rad], symmetric positive semi-definite.

        Returns
        -------
        K_applied, D_applied, K_R_applied, D_R_applied : ndarray, shape (3, 3)
            K and K_R are the desired ones or both floors; D and D_R the desired ones.

        Raises
        ------
        ValueError
            As :meth:`step`, for the rotational arguments too (naming them); a tank without a
            ``rotational_stiffness_floor``.
        """
        floor = self.rotational_stiffness_floor
        if floor is None:
            raise ValueError(
                "rotational_stiffness_floor: this tank has none, so it cannot pay for a "
                "rotational stiffness; make it with EnergyTank(..., rotational_stiffness_floor=)"
            )
        x_err = state_vector("x_err", x_err, 3)
        v_err = state_vector("v_err", v_err, 3)
        rot_err = state_vector("rot_err", rot_err, 3)
        omega_err = state_vector("omega_err", omega_err, 3)
        K, D = gain_matrix("K", K, 3), gain_matrix("D", D, 3)
        K_R, D_R = gain_matrix("K_R", K_R, 3), gain_matrix("D_R", D_R, 3)
        for name, vec in (("x_err", x_err), ("v_err", v_err), ("rot_err", rot_err)):
            if not math.isfinite(float(vec @ vec)):
                raise ValueError(f"{name}: expected finite values, got {vec}")
        if not math.isfinite(float(omega_err @ omega_err)):
            raise ValueError(f"omega_err: expected finite values, got {omega_err}")
        checks = (
            ("K", K, "stiffness_floor", False),
            ("D", D, None, True),
            ("K_R", K_R, "rotational_stiffness_floor", False),
            ("D_R", D_R, None, True),
        )
        spd3 = self._spd3
        margins = (K - self.stiffness_floor, K_R - floor)
        if (
            spd3(K, False, 1e-9)
            or spd3(D, True, 1e-9)
            or spd3(K_R, False, 1e-9)
            or spd3(D_R, True, 1e-9)
            or spd3(margins[0], True, 1e-9)
            or spd3(margins[1], True, 1e-9)
        ):
            # The compiled test found a gain that fails: the Python one names it and raises.
            for name, gain, low, semi in checks:
                if not check_spd3(name, gain, allow_semidefinite=semi):
                    raise ValueError(f"{name}: expected finite gains, got NaN or inf")
                if low is not None:
                    margin = gain - getattr(self, low)
                    check_spd3(f"{name} − {low}", margin, allow_semidefinite=True)

        work = 0.0
        if self._last_error is not None:
            work = float((x_err - self._last_error) @ self._last_damping @ self._last_velocity)
        if self._last_rot_error is not None:
            work += float(
                (rot_err - self._last_rot_error) @ self._last_rot_damping @ self._last_rot_velocity
            )
        filled = self.fill_fraction * max(work, 0.0)
        self.energy_filled += filled
        energy = self.energy + filled

        def cost(Kt, Kr):
            return 0.5 * float(x_err @ (Kt - self.stiffness) @ x_err) + 0.5 * float(
                rot_err @ (Kr - self.rotational_stiffness) @ rot_err
            )

        paid = cost(K, K_R)
        if energy - paid >= self.energy_min:
            applied, applied_r = K, K_R
        else:
            applied, applied_r = self.stiffness_floor, floor
            paid = cost(applied, applied_r)  # ≤ 0: every applied gain is ⪰ its floor
            self.n_refused += 1
        self.energy_paid += paid
        self.energy = min(energy - paid, self.energy_max)
        self.stiffness = np.array(applied, dtype=float)
        self.rotational_stiffness = np.array(applied_r, dtype=float)
        self._last_damping, self._last_velocity = D.copy(), v_err.copy()
        self._last_error = x_err.copy()
        self._last_rot_damping, self._last_rot_velocity = D_R.copy(), omega_err.copy()
        self._last_rot_error = rot_err.copy()
        return self.stiffness.copy(), D.copy(), self.rotational_stiffness.copy(), D_R.copy()

    def pay(self, energy: float) -> bool:
        """Pay for a non-passive term of this tick that the caller can withhold.

        The term is applied iff the tank can pay for it: ``T − e ≥ T_min``; a negative
        ``e`` (the term takes energy from the arm) is always applied and refills the tank up
        to its cap. Call it after :meth:`step` in the same tick, with the term's estimated
        energy over the coming step (e.g. ``δt q̇ᵀ τ_c`` for the Coriolis compensation
        ``τ_c``, :class:`TankedImpedance`).

        Parameters
        ----------
        energy : float
            e [J], finite.

        Returns
        -------
        bool
            True: paid (apply the term); False: the tank is unchanged and the term must not
            be applied (counted in :attr:`n_withheld`).
        """
        try:
            e = float(energy)
        except (TypeError, ValueError):
            raise ValueError(f"energy: expected a finite number [J], got {energy!r}") from None
        if not math.isfinite(e):
            raise ValueError(f"energy: expected a finite value, got {energy!r}")
        if self.energy - e < self.energy_min and e > 0.0:
            self.n_withheld += 1
            return False
        self.energy_extra += e
        self.energy = min(self.energy - e, self.energy_max)
        return True


def _matrix3(name: str, value) -> np.ndarray:
    """A scalar, (3,) diagonal or (3, 3) SPD gain as a (3, 3) matrix."""
    arr = as_float_array(name, value, ndim=(0, 1, 2))
    if arr.ndim == 0:
        arr = arr * np.eye(3)
    elif arr.ndim == 1 and arr.shape == (3,):
        arr = np.diag(arr)
    elif arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a scalar, (3,) or (3, 3), got shape {arr.shape}")
    check_spd3(name, arr)
    return arr


class TankedImpedance:
    """A :class:`~compliant.control.CartesianImpedance` whose stiffness goes through a tank.

    Drop-in for the controller in a loop: :meth:`torque` has the controller's signature; it
    measures x̃ = x − x_d and ẋ̃ = J_v q̇ − ẋ_d at the controller's frame, asks the tank for
    the gains of this tick (:meth:`EnergyTank.step`), and returns the controller's torque with
    them. With a tank that has a ``rotational_stiffness_floor`` it also measures
    ẽ = log(R R_dᵀ) and ω̃ = ω − ω_d and pays the rotational stiffness K_R with the
    translational one (:meth:`EnergyTank.step_pose`; module docstring, "The rotational
    element"); without one the rotational impedance is the controller's, unpaid, and a
    varying K_R is refused.

    Parameters
    ----------
    controller : CartesianImpedance
    tank : EnergyTank
        Reset here (and by :meth:`reset`).
    coriolis : {"cancel", "tank", "keep"}
        What becomes of the controller's Coriolis compensation τ_c = n(q, q̇) − g(q)
        (module docstring, "The Coriolis compensation"). "cancel" (default, the
        controller's law unchanged): applied and not paid, so the loop is not passive with
        respect to H. "tank": paid from the tank after the stiffness, ``δt q̇ᵀ τ_c`` a tick
        (:meth:`EnergyTank.pay`), withheld at ticks it cannot pay (the law is then
        ``Jᵀ F + g(q)``, passive). "keep": never applied (``Jᵀ F + g(q)`` always, Ott's
        passive law).

    Attributes
    ----------
    last_stiffness, last_damping : ndarray, shape (3, 3)
        The gains applied at the last tick [N/m, N s/m].
    last_rotational_stiffness, last_rotational_damping : ndarray, shape (3, 3) or None
        The rotational gains applied at the last tick [N m/rad, N m s/rad] (None without a
        rotational floor).
    last_rotation_error : ndarray, shape (3,)
        ẽ = log(R R_dᵀ) [rad] the tank saw at the last tick (zeros without a rotational floor).
    last_coriolis_applied : bool
        Whether τ_c was in the last tick's torque.
    """

    def __init__(self, controller, tank: EnergyTank, coriolis: str = "cancel"):
        if not hasattr(controller, "torque") or not hasattr(controller, "frame"):
            raise TypeError(
                f"controller: expected a CartesianImpedance, got {type(controller).__name__}"
            )
        if not isinstance(tank, EnergyTank):
            raise TypeError(f"tank: expected an EnergyTank, got {type(tank).__name__}")
        self.controller, self.tank = controller, tank
        self.coriolis = check_choice("coriolis", coriolis, ("cancel", "tank", "keep"))
        self.robot, self.frame = controller.robot, controller.frame
        self._dynamics = robot_dynamics(self.robot)
        from compliant.control import law_kernel  # Numba: loaded with the controller already

        self._kern = law_kernel
        self._rot_err = np.empty(3)
        self.reset()

    @property
    def n_refused(self) -> int:
        """Commands the controller refused (non-finite), as :class:`CartesianImpedance`."""
        return self.controller.n_refused

    @property
    def last_wrench(self) -> np.ndarray:
        return self.controller.last_wrench

    def reset(self) -> None:
        """Refill the tank (its ``energy_initial``) and forget the last tick."""
        self.tank.reset()
        self.last_stiffness = self.tank.stiffness.copy()
        self.last_damping = np.zeros((3, 3))
        rot = self.tank.rotational_stiffness
        self.last_rotational_stiffness = None if rot is None else rot.copy()
        self.last_rotational_damping = None if rot is None else np.zeros((3, 3))
        self.last_rotation_error = np.zeros(3)
        self.last_coriolis_applied = self.coriolis != "keep"

    def torque(
        self,
        q,
        qd,
        x_d,
        xd_d,
        K,
        D,
        *,
        R_d=None,
        quat_d=None,
        omega_d=None,
        domega_d=None,
        K_R=None,
        D_R=None,
    ) -> np.ndarray:
        """Joint torques (n,) [N m]: :meth:`CartesianImpedance.torque` with the tank's gains.

        Parameters and errors as :meth:`CartesianImpedance.torque`; K must also be ⪰ the
        tank's ``stiffness_floor`` (:meth:`EnergyTank.step`), and K_R (default the
        controller's K_r) ⪰ its ``rotational_stiffness_floor`` when it has one. A gain or a
        rotational target holding NaN or inf goes to the controller as it is, which refuses
        it and holds the arm (counted in :attr:`n_refused`); the tank does not change. The
        feed-forward of ``domega_d`` is the controller's, not paid (a source, like the
        reference's motion).

        Raises
        ------
        ValueError
            Also: K_R or D_R given to a tank without a ``rotational_stiffness_floor``.
        """
        ctrl, rotational = self.controller, self.tank.rotational_stiffness_floor is not None
        if not rotational and (K_R is not None or D_R is not None):
            name = "K_R" if K_R is not None else "D_R"
            raise ValueError(
                f"{name}: this tank pays the translational stiffness only; a varying "
                "rotational impedance needs EnergyTank(..., rotational_stiffness_floor=)"
            )
        given = {"R_d": R_d, "quat_d": quat_d, "omega_d": omega_d, "K_R": K_R, "D_R": D_R}
        given["domega_d"] = domega_d
        targets = given
        K = gain_matrix("K", K, 3)
        D = gain_matrix("D", D, 3)
        finite = math.isfinite(float(K.sum() + D.sum()))
        if rotational:
            K_R = ctrl.K_r if K_R is None else gain_matrix("K_R", K_R, 3)
            D_R = ctrl.D_r if D_R is None else gain_matrix("D_R", D_R, 3)
            omega_d = _ZERO3 if omega_d is None else state_vector("omega_d", omega_d, 3)
            R_d = self._desired_rotation(q, R_d, quat_d)
            finite = (
                finite
                and R_d is not None
                and math.isfinite(float(K_R.sum() + D_R.sum() + omega_d.sum()))
            )
            targets = {"R_d": R_d, "omega_d": omega_d, "K_R": K_R, "D_R": D_R}
            targets["domega_d"] = domega_d
        if not finite:
            # The controller refuses the command and holds (CommandGuard), or raises for a
            # target out of range; the tank is left as it was, since nothing was applied; the
            # warning or the error names the argument given.
            return ctrl.torque(q, qd, x_d, xd_d, K, D, **given)
        # x and J as the controller reads them this tick (the same values as the single
        # queries; MujocoArm keeps them for the controller's own call).
        x, R, J, _, _ = self._dynamics(q, qd, self.frame)
        qd_arr = np.asarray(qd, dtype=float)
        x_err = x - np.asarray(x_d, float)
        v_err = J[:3] @ qd_arr - np.asarray(xd_d, float)
        if rotational:
            rot_err = self._rot_err
            if self._kern.orientation_error(R_d, R, rot_err):
                rot_err = -rot_err
            else:  # θ = π: the axis from the eigenvector
                rot_err = -orientation_error(R_d, R)
            omega_err = J[3:] @ qd_arr - omega_d
            K, D, K_R, D_R = self.tank.step_pose(x_err, v_err, K, D, rot_err, omega_err, K_R, D_R)
            targets["K_R"], targets["D_R"] = K_R, D_R
            self.last_rotational_stiffness, self.last_rotational_damping = K_R, D_R
            self.last_rotation_error = rot_err
        else:
            K, D = self.tank.step(x_err, v_err, K, D)
        self.last_stiffness, self.last_damping = K, D
        refused = ctrl.n_refused
        tau = ctrl.torque(q, qd, x_d, xd_d, K, D, **targets)
        if self.coriolis == "cancel" or self.controller.n_refused != refused:
            # Today's law; or the controller held the arm (its hold torque is not this law's).
            self.last_coriolis_applied = self.coriolis == "cancel"
            return tau
        qd = np.asarray(qd, dtype=float)
        tau_c = self.robot.bias(q, qd) - self.robot.gravity(q)
        applied = self.coriolis == "tank" and self.tank.pay(self.tank.dt * float(qd @ tau_c))
        if not applied:
            tau = tau - tau_c
        self.last_coriolis_applied = applied
        return tau

    def _desired_rotation(self, q, R_d, quat_d) -> np.ndarray | None:
        """R_d (3, 3) the controller will use this tick: the given one, the quaternion's, or
        the held orientation (latched from q when none is yet, as the controller's first
        command does); None for a target the controller refuses or raises for (checked by
        the compiled :func:`~compliant.control.law_kernel.target_rotation`, as it does)."""
        if R_d is not None and quat_d is not None:
            raise ValueError("R_d, quat_d: expected one desired orientation, got both")
        ctrl = self.controller
        if R_d is not None:
            target = _flat("R_d", R_d, (3, 3))
        elif quat_d is not None:
            target = _flat("quat_d", quat_d, (4,))
        else:
            target = _NONE
            if ctrl.orientation is None:
                ctrl.orientation = self.robot.forward_kinematics(q, self.frame)[1]
        out = np.empty(9)
        if self._kern.target_rotation(target, ctrl._held, out) != self._kern.OK:
            return None
        return out.reshape(3, 3)


def body_error(controller, q, qd, q_d, qd_d) -> tuple[np.ndarray, np.ndarray]:
    """p̃ = p(q) − p(q_d) [m] and ṗ̃ = J_p(q) q̇ − J_p(q_d) q̇_d [m/s], each (3,), at the body
    point of a :class:`~compliant.control.NullSpaceImpedance`, as its Eq. 25 computes them.

    Parameters
    ----------
    controller : NullSpaceImpedance
    q, qd : ndarray, shape (n,)
        Measured joint positions [rad] and velocities [rad/s].
    q_d, qd_d : ndarray, shape (n,)
        Null-space joint reference [rad, rad/s].
    """
    # The body point as the controller reads it this tick (kept by MujocoArm for its call).
    p, _, J_p, _, _ = controller._dynamics(q, qd, controller.body_point)
    pd = J_p[:3] @ qd
    # The controller's own (cached) target, so that the tank sees the error the law acts on.
    p_d, pd_d = controller._body_target(q_d, qd_d)
    return p - p_d, pd - pd_d


class TankedNullSpace:
    """A :class:`~compliant.control.NullSpaceImpedance` whose body stiffness goes through a tank.

    Drop-in for the controller: :meth:`torque` has the signature of
    :meth:`NullSpaceImpedance.torque`. Each tick it measures p̃ and ṗ̃ at the body point
    (:func:`body_error`), asks the tank for the gains (:meth:`EnergyTank.step`) and returns
    the controller's torque with the applied K_ns. The task part of the law, the Coriolis
    compensation inside its inverse dynamics and the reference's motion are outside the tank
    (module docstring, "The null-space body impedance").

    The damping of a ``D_ns=None`` call is ``2 √K_ns`` of the *desired* stiffness, the
    controller's default, fixed before the tank decides. Why not of the applied one: the tank
    fills by the dissipation of the damping it is given (:meth:`EnergyTank.step` takes D with
    K and applies it unchanged), so the damping has to be known before the stiffness is; and a
    damping is passive whatever its value, so at a refused tick the floor k_min with the
    desired (larger) damping only dissipates more — an over-damped fallback.

    Parameters
    ----------
    controller : NullSpaceImpedance
    tank : EnergyTank
        Its ``stiffness_floor`` is the fallback K_ns (e.g. k_min I); reset here and by
        :meth:`reset`; its ``dt`` must be the control period.

    Attributes
    ----------
    last_error, last_velocity_error : ndarray, shape (3,)
        p̃ [m] and ṗ̃ [m/s] at the last tick.
    last_stiffness, last_damping : ndarray, shape (3, 3)
        The body gains applied at the last tick [N/m, N s/m].
    """

    def __init__(self, controller, tank: EnergyTank):
        if not all(hasattr(controller, a) for a in ("torque", "body_point", "_body_target")):
            raise TypeError(
                f"controller: expected a NullSpaceImpedance, got {type(controller).__name__}"
            )
        if not isinstance(tank, EnergyTank):
            raise TypeError(f"tank: expected an EnergyTank, got {type(tank).__name__}")
        self.controller, self.tank = controller, tank
        self.robot, self.n = controller.robot, controller.n
        self.reset()

    @property
    def n_refused(self) -> int:
        """Commands the controller refused (non-finite), as :class:`NullSpaceImpedance`."""
        return self.controller.n_refused

    def reset(self, posture=None, orientation=None) -> None:
        """Refill the tank (its ``energy_initial``) and reset the controller's latched targets
        (:meth:`NullSpaceImpedance.reset`)."""
        self.controller.reset(posture=posture, orientation=orientation)
        self.tank.reset()
        self.last_error = np.zeros(3)
        self.last_velocity_error = np.zeros(3)
        self.last_stiffness = self.tank.stiffness.copy()
        self.last_damping = np.zeros((3, 3))

    def torque(self, q, qd, x_d, K_ns, *, D_ns=None, q_d=None, qd_d=None, **kwargs) -> np.ndarray:
        """Joint torques (n,) [N m]: :meth:`NullSpaceImpedance.torque` with the tank's K_ns.

        Parameters and errors as :meth:`NullSpaceImpedance.torque` (the other keywords, R_d,
        xd_d, xdd_d, qdd_d and tau_ext, go to it unchanged); K_ns must also be ⪰ the tank's
        ``stiffness_floor``. A K_ns or D_ns holding NaN or inf goes to the controller as it
        is, which refuses it and holds the arm; the tank does not change.
        """
        ctrl = self.controller
        K = _body_gain("K_ns", K_ns)
        D = _sqrt_psd(K, 2.0) if D_ns is None else _body_gain("D_ns", D_ns)
        if not math.isfinite(float(np.sum(K) + np.sum(D))):
            return ctrl.torque(q, qd, x_d, K, D_ns=D, q_d=q_d, qd_d=qd_d, **kwargs)
        q = state_vector("q", q, self.n)
        qd = state_vector("qd", qd, self.n)
        # The controller's defaults: the posture latched at its first command (q, if this is
        # that command) and a resting reference.
        if q_d is None:
            q_d = q if ctrl.posture is None else ctrl.posture
        q_d = state_vector("q_d", q_d, self.n)
        qd_d = np.zeros(self.n) if qd_d is None else state_vector("qd_d", qd_d, self.n)
        p_err, v_err = body_error(ctrl, q, qd, q_d, qd_d)
        K, D = self.tank.step(p_err, v_err, K, D)
        self.last_error, self.last_velocity_error = p_err, v_err
        self.last_stiffness, self.last_damping = K, D
        return ctrl.torque(q, qd, x_d, K, D_ns=D, q_d=q_d, qd_d=qd_d, **kwargs)


def _body_gain(name: str, value) -> np.ndarray:
    """A (3,) diagonal or (3, 3) body gain as (3, 3), finite or not (the controller judges)."""
    arr = as_float_array(name, value, ndim=(1, 2), finite=False)
    if arr.shape == (3,):
        return np.diag(arr)
    if arr.shape != (3, 3):
        raise ValueError(f"{name}: expected (3,) diagonal or (3, 3), got shape {arr.shape}")
    return arr
