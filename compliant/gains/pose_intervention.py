"""Minimal intervention on the full pose: Eq. 2–9 in the tangent space at the reference
(issue 22, §3).

The state of the hand is its pose and wrench, written like the output of a GMR over time on
R³ × S³ × R¹² (:class:`~compliant.models.GMM` with ``manifold=Product(Euclidean(1),
Euclidean(3), UnitQuaternion(), Euclidean(12))``, regressed on column 0):

    ambient (19,)  [x (3) m, q (4) w-first, ẋ (3) m/s, ω (3) rad/s, f (3) N, τ (3) N·m],
    tangent (18,)  [x, e_R, ẋ, ω, f, τ] with e_R = log(q̄, q) [rad],

ω and τ in the base frame, e_R the rotation vector of q ⊗ q̄* in the base frame
(:meth:`compliant.manifolds.UnitQuaternion.log`, the shorter way: q and −q are one
orientation). The GMR returns the mean on the manifold and the covariance Σ̂ in the tangent
space at that mean, which is the chart of e_R: Q = Σ̂⁻¹ needs no transport.

The system (Eq. 3, for each of the 6 axes)
------------------------------------------
In the chart at the reference the error is modelled as a double integrator per axis, driven by
the robot's command and by the sensed wrench:

    ẍ = u_x + f,      ė_R = ω − ω̄,  ω̇ = u_R + τ,      ḟ = v_f,  τ̇ = v_τ,

that is Eq. 3 with d = 6 — a **unit apparent mass** (1 kg) and a **unit apparent rotational
inertia** (1 kg·m², isotropic) — so ζ̇ = Aζ + Bν with A, B the blocks of Eq. 3 on 6-vectors and
ν = [u (6), v (6)]: u = [linear acceleration (m/s²), angular acceleration (rad/s²)] is the
robot's command, v the partner's modelled action on the sensed force and torque. K^P then reads
N/m per kg on its translational block and N·m/rad per kg·m² on its rotational one.

The model leaves out what the rotation of the chart adds: exactly,
``ė_R = J_l(e_R)⁻¹ (ω − R(e_R) ω̄) = (ω − ω̄) + ω̄ × e_R + O(|e_R|²)`` (the reference's tangent
space turns with it at ω̄). The term vanishes at e_R = 0, so e_R = 0, ω = ω̄ is an equilibrium
of the true closed loop; it is a perturbation of relative size |ω̄| / √λ(K^P_R) (the closed
loop's natural frequency): for a hand turning at 1 rad/s, 0.04 when the orientation agreed
(K^P_R = 573 1/s² at the 1° floor, r = 0.01) to 0.16 where it varied by 15° (38 1/s²).
Zeestraten et al. (2017) and Calinon (2020) linearise in the same way (a linear system in the
tangent space of the reference, re-linearised each step); they express the error
at the current point, log_q(q̄), which is −(transport of log_q̄(q)) along the geodesic: the
same quadratic cost, an isometry apart.

The gains (Eq. 4–8)
-------------------
Q = (Σ̂ + reg)⁻¹ on the 18 tangent coordinates, R = diag(Rᵘ, Rᵛ), and the Riccati equation of
Eq. 8 on 18 states — or, with the translation/rotation couplings dropped, on two 9-state blocks
(the same equation as :class:`~compliant.gains.minimal_intervention.MinimalIntervention`'s, so
the translational block is then *bit for bit* today's law). K = (Rᵘ)⁻¹B₁ᵀS gives the 6×6
K^P, K^V, K^F: translational and rotational stiffness, damping and force/torque gains, and their
couplings.

Which couplings are kept
------------------------
Always kept: the couplings among the three axes within each group (K^P_R is a full 3×3
matrix: an orientation that varied about a tilted axis is held softly about that axis,
whatever the base frame's axes), and those between a group's pose, velocity and wrench
(Eq. 5 within [x, ẋ, f] and within [e_R, ω, τ]; the wrench's only with ``couple_force``).
``couple_rotation`` (default **False**): whether the cross-covariances between the
translational group [x, ẋ, f] and the rotational group [e_R, ω, τ] enter Q. Kept, a deviation
of the position makes the robot turn and one of the orientation makes it push, in the ratio the
demonstrations co-varied. Dropped, the law is two decoupled 9-state laws (block-diagonal 6×6
gains) — the default, for three reasons:

* *Few demonstrations.* Demonstrations whose position and orientation vary independently
  still show sample cross-covariances of order 1/√N, and the coupled law turns them into
  couplings the task does not have. Measured by the unit-free ratio
  ρ = (‖K^P_xR‖ ‖K^P_Rx‖ / (‖K^P_xx‖ ‖K^P_RR‖))^½ (spectral norms; 0 without coupling), on
  sample covariances of N independent draws (positions 5 cm, yaw 15°, roll and pitch 1°, the
  velocities 5 cm/s and 0.1 rad/s, forces 2 N, torques 0.2 N·m, the floors below,
  ``couple_force=False``; 200 draws for each N in turn from seed 0): ρ = 0.55 on average for
  N = 6, 0.44 for N = 10, 0.30 for N = 20, 0.04 for N = 1000: with six demonstrations the
  cross-gains (a position error that turns the hand, an orientation error that pushes it)
  are half the geometric mean of the direct ones (``tests/test_pose_intervention.py`` checks
  a smaller run). With the couplings dropped ρ = 0.
* *The arm.* The Cartesian impedance the gains drive takes a translational and a rotational
  stiffness (issue 22, §4) and the stiffness map of Eq. 16–20 maps each block in its own unit
  (:func:`compliant.gains.stiffness.pose_stiffness`); a mixed m·rad eigen-direction has no σ
  in one unit.
* *Stability* does not decide it: every SPD Q gives a stabilising law for the model, coupled or
  not, and both converge on SO(3) from a 90° error (the tests).

Where the demonstrations rotate about a point away from the hand (a pivot), position and
orientation co-vary for a reason, and ``couple_rotation=True`` (Eq. 5 verbatim on the tangent
space) keeps it.

``couple_force`` is :class:`MinimalIntervention`'s switch on the 6-D wrench: False inverts the
kinematic block [x, e_R, ẋ, ω] and the wrench block [f, τ] separately. The argument is the same
for torques as for forces: a torque gain above 1 + I_robot/I_object makes a rigid grasp of the
object act as a negative apparent inertia. The default is True, as there (Eq. 5 verbatim); the
transport uses False.

Input weights
-------------
Rᵘ weighs [(m/s²)², (rad/s²)²] and Rᵛ [(N/s)², (N·m/s)²]: one number for all four means a
different thing in every unit system. :func:`pose_input_weights` prices them by Bryson's rule
like :func:`~compliant.gains.minimal_intervention.force_input_weight`.

Variance floors
---------------
``reg`` is added to Σ̂ before inversion, in the variance unit of each state
[m², rad², m²/s², rad²/s², N², N²·m²]. :data:`ROTATIONAL_FLOORS` are the rotational ones —
1° (3.05e-4 rad²: a hand guided by a person does not hold its tilt better), 0.05 rad/s
(2.5e-3 rad²/s², ≈ 3°/s: the rotational counterpart of the 3 cm/s of the translational floor
at a 0.6 m lever) and 0.02 N·m (4e-4 N²·m²: the force floor of 0.2 N at a 10 cm lever, above
the ~3 mN·m resolution of a 6-axis sensor); :func:`pose_floors` joins them with the
translational ones (e.g. :data:`compliant.policies.transport.MI_FLOORS`).

The feed-forward (Eq. 9)
------------------------
In the chart at q̄_t the reference is ζ̄ = [x̄, 0, x̄̇, ω̄, f̄, τ̄] and moves at
ζ̄̇ = [x̄̇, ω̄, x̄̈, ω̄̇, f̄̇, τ̄̇] (``log(q̄(t), q̄(t + dt)) = ω̄ dt + O(dt²)``), so Eq. 9 is solved
as in :class:`MinimalIntervention`: d = (S B R⁻¹ Bᵀ − Aᵀ)⁻¹ S (ζ̄̇ − A ζ̄). Its orientation
entries cancel in ζ̄̇ − Aζ̄ (ω̄ − ω̄); what is left is the reference's linear and angular
accelerations against the expected force and torque, and the expected wrench's rates.

The online tick
---------------
:meth:`PoseMinimalIntervention.command` solves one step in NumPy (a cold Riccati solve per
block). The compiled tick for frames that move is
:class:`~compliant.gains.pose_online.PoseOnlineReference`: from the measured poses of the
objects, the product of Eq. 1 iterated on the manifold, the manifold GMR at the phase, each
block's warm-started Riccati solve (the 9-state kernel of
:class:`~compliant.gains.online.OnlineReference` applied twice when ``couple_rotation=False``,
once on 18 states otherwise) and this law in one call, equal to this command within a stated
first-order budget.

References
----------
Zeestraten, M. J. A., Havoutis, I., Silvério, J., Calinon, S., & Caldwell, D. G. (2017). An
approach for imitation learning on Riemannian manifolds. IEEE RA-L 2(3), 1240–1247.
Calinon, S. (2020). Gaussians on Riemannian manifolds: applications for robot learning and
adaptive control. IEEE Robotics and Automation Magazine 27(2), 33–45.
Bryson, A. E., & Ho, Y.-C. (1975). Applied Optimal Control, §5.2.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from compliant import gaussian
from compliant.checks import as_float_array, check_positive
from compliant.gains.minimal_intervention import MinimalIntervention, peak_rates
from compliant.linalg import care_residual, solve_care
from compliant.manifolds import check_unit_quaternions, quat_conjugate, quat_log, quat_multiply

#: Ambient columns of the pose state [x, q, ẋ, ω, f, τ] and its tangent coordinates.
AMBIENT_DIM, TANGENT_DIM = 19, 18
#: The quaternion's ambient columns.
QUAT = slice(3, 7)
#: Tangent coordinates of the translational group [x, ẋ, f] and the rotational [e_R, ω, τ].
TRANSLATION = np.array([0, 1, 2, 6, 7, 8, 12, 13, 14])
ROTATION = TRANSLATION + 3
#: Variance floors of the rotational states [rad², rad²/s², N²·m²] (module docstring):
#: 1°, 0.05 rad/s and 0.02 N·m.
ROTATIONAL_FLOORS = np.array([np.deg2rad(1.0) ** 2] * 3 + [0.05**2] * 3 + [0.02**2] * 3)


def pose_floors(translational, rotational=ROTATIONAL_FLOORS) -> np.ndarray:
    """The 18 variance floors of ``PoseMinimalIntervention(reg=...)``, in tangent order.

    Parameters
    ----------
    translational : array_like, shape (9,)
        [x (3) m², ẋ (3) m²/s², f (3) N²], e.g. ``policies.transport.MI_FLOORS``.
    rotational : array_like, shape (9,)
        [e_R (3) rad², ω (3) rad²/s², τ (3) N²·m²]; :data:`ROTATIONAL_FLOORS` by default.

    Returns
    -------
    ndarray, shape (18,)
        [x, e_R, ẋ, ω, f, τ] floors.
    """
    tr = as_float_array("translational", translational, shape=(9,))
    rot = as_float_array("rotational", rotational, shape=(9,))
    for name, v in (("translational", tr), ("rotational", rot)):
        if np.any(v < 0):
            raise ValueError(f"{name}: variances must be non-negative, got {v.tolist()}")
    out = np.empty(TANGENT_DIM)
    out[TRANSLATION], out[ROTATION] = tr, rot
    return out


def pose_error(zeta, zeta_bar) -> np.ndarray:
    """ζ − ζ̄ in the tangent space at the reference, (..., 18).

    Parameters
    ----------
    zeta, zeta_bar : ndarray, shape (..., 19)
        [x, q, ẋ, ω, f, τ] (not checked here; :class:`PoseMinimalIntervention` checks).

    Returns
    -------
    ndarray, shape (..., 18)
        [x − x̄, log(q̄, q), ẋ − x̄̇, ω − ω̄, f − f̄, τ − τ̄]; log(q̄, q) is the base-frame
        rotation vector of q ⊗ q̄* the shorter way [rad] (discontinuous only at a 180° error).
    """
    zeta, zeta_bar = np.asarray(zeta, dtype=float), np.asarray(zeta_bar, dtype=float)
    shape = np.broadcast_shapes(zeta.shape[:-1], zeta_bar.shape[:-1])
    out = np.empty((*shape, TANGENT_DIM))
    out[..., :3] = zeta[..., :3] - zeta_bar[..., :3]
    out[..., 3:6] = quat_log(quat_multiply(zeta[..., QUAT], quat_conjugate(zeta_bar[..., QUAT])))
    out[..., 6:] = zeta[..., 7:] - zeta_bar[..., 7:]
    return out


def tangent_reference(zeta_bar) -> np.ndarray:
    """The reference in its own chart, (..., 18): [x̄, 0, x̄̇, ω̄, f̄, τ̄] (what Eq. 9 reads)."""
    zeta_bar = np.asarray(zeta_bar, dtype=float)
    out = np.zeros((*zeta_bar.shape[:-1], TANGENT_DIM))
    out[..., :3] = zeta_bar[..., :3]
    out[..., 6:] = zeta_bar[..., 7:]
    return out


@dataclass
class PoseMIPlan:
    """Gains and feed-forward of a whole time-driven full-pose reproduction (T steps).

    Attributes
    ----------
    KP, KV, KF : ndarray, shape (T, 6, 6)
        Stiffness, damping and wrench gains over [translation (3), rotation (3)]: rows are the
        command [m/s², rad/s²], columns the error [m, rad], [m/s, rad/s], [N, N·m]. The
        diagonal blocks are the translational K^P [1/s² = N/m per kg] and the rotational K^P
        [1/s² = N·m/rad per kg·m²]; the off-diagonal blocks are the couplings (zero when
        ``couple_rotation=False``).
    S : ndarray, shape (T, 18, 18)
        Riccati solutions of Eq. 8 in the tangent coordinates [x, e_R, ẋ, ω, f, τ].
    d : ndarray, shape (T, 18)
        Feed-forward terms of Eq. 9 (zero when disabled).
    u_ff : ndarray, shape (T, 6)
        (Rᵘ)⁻¹B₁ᵀd_t [m/s², rad/s²].
    zeta_bar : ndarray, shape (T, 19)
        The reference [x̄, q̄, x̄̇, ω̄, f̄, τ̄] (quaternions normalised).
    residual : ndarray, shape (T,)
        Relative residual of Eq. 8 at each step (the larger of the two blocks' when
        decoupled).
    covariance : ndarray, shape (T, 18, 18)
        Σ̂_t as given (symmetrised, before the floors).
    """

    KP: np.ndarray
    KV: np.ndarray
    KF: np.ndarray
    S: np.ndarray
    d: np.ndarray
    u_ff: np.ndarray
    zeta_bar: np.ndarray
    residual: np.ndarray
    covariance: np.ndarray

    @cached_property
    def K(self) -> np.ndarray:
        """[K^P K^V K^F] side by side, (T, 6, 18) (formed once)."""
        return np.concatenate([self.KP, self.KV, self.KF], axis=2)

    def command(self, step: int, zeta) -> np.ndarray:
        """Eq. 7 at ``step``: ``u = −K_t ζ̃ + (Rᵘ)⁻¹B₁ᵀd_t`` with ζ̃ = :func:`pose_error`
        (ζ, ζ̄_t); ``zeta`` (19,) measured [x, q, ẋ, ω, f, τ] → u (6,) [m/s², rad/s²]."""
        zeta = _check_state("zeta", zeta)
        return -(self.K[step] @ pose_error(zeta, self.zeta_bar[step])) + self.u_ff[step]


class PoseMinimalIntervention:
    """LQR gains from the GMR covariance of the full pose ζ = [x, q, ẋ, ω, f, τ] (module
    docstring: the system, the couplings kept, the floors and the feed-forward).

    Parameters
    ----------
    r : float
        Control weight: Rᵘ = Rᵛ = r·I unless given (the report's r = 0.01).
    r_u : float or array_like of shape (6,), optional
        Diagonal of Rᵘ over [linear (3) 1/(m/s²)², angular (3) 1/(rad/s²)²].
    r_v : float or array_like of shape (6,), optional
        Diagonal of Rᵛ over [force rate (3) 1/(N/s)², torque rate (3) 1/(N·m/s)²].
    reg : float or array_like of shape (18,)
        Added to Σ̂ before inversion, in [m², rad², m²/s², rad²/s², N², N²·m²]
        (:func:`pose_floors`).
    feedforward : bool
        Include d_t of Eq. 9.
    couple_force : bool
        True: Q = Σ̂⁻¹ over the kinematic states and the wrench together (Eq. 5); False
        drops their cross-covariance (see :class:`MinimalIntervention`).
    couple_rotation : bool
        True: keep the cross-covariance between translation [x, ẋ, f] and rotation
        [e_R, ω, τ] (one 18-state Riccati equation); False (default) drops it (two 9-state
        equations; block-diagonal gains).

    Notes
    -----
    The law is rotation-equivariant: rotating the whole scene by R (positions, orientations,
    velocities, wrenches, so Σ̂ ↦ TΣ̂Tᵀ with T = blkdiag(R, …, R)) maps every 3×3 block of
    K^P, K^V, K^F to R K Rᵀ when Rᵘ and Rᵛ are isotropic within each group; rotating only the
    rotational quantities (T = blkdiag(I, R, I, R, I, R)) rotates the rotational blocks.
    """

    def __init__(
        self,
        r: float = 0.01,
        r_u=None,
        r_v=None,
        reg=1e-8,
        feedforward: bool = True,
        couple_force: bool = True,
        couple_rotation: bool = False,
    ):
        self.r = check_positive("r", r)
        self.couple_rotation = bool(couple_rotation)
        self.couple_force = bool(couple_force)
        self.feedforward = bool(feedforward)
        # The 18-state law on the tangent coordinates is Eq. 3 with d = 6 ([x, e_R] are its
        # "positions"): MinimalIntervention checks the weights and floors and solves it.
        self.full = MinimalIntervention(
            dim=6,
            r=r,
            r_u=r_u,
            r_v=r_v,
            reg=reg,
            feedforward=feedforward,
            couple_force=couple_force,
        )
        self.r_u, self.r_v, self.reg = self.full.r_u, self.full.r_v, self.full.reg
        self.A, self.B, self.R = self.full.A, self.full.B, self.full.R
        self.blocks = tuple(
            MinimalIntervention(
                dim=3,
                r=r,
                r_u=self.r_u[part],
                r_v=self.r_v[part],
                reg=self.reg[idx],
                feedforward=feedforward,
                couple_force=couple_force,
            )
            for part, idx in ((slice(0, 3), TRANSLATION), (slice(3, 6), ROTATION))
        )

    def __repr__(self) -> str:
        return (
            f"PoseMinimalIntervention(r={self.r:g}, couple_force={self.couple_force}, "
            f"couple_rotation={self.couple_rotation}, feedforward={self.feedforward})"
        )

    # ------------------------------------------------------------------------- checks
    def _check_cov(self, cov, name="cov"):
        cov = as_float_array(name, cov, ndim=3, shape=(None, TANGENT_DIM, TANGENT_DIM))
        return self.full._check_cov(cov, name)

    # ------------------------------------------------------------------------- core
    def _gains(self, cov, zeta_bar, dzeta_bar, single: bool = False):
        """KP, KV, KF (T, 6, 6), S (T, 18, 18), d (T, 18), u_ff (T, 6), residual (T,);
        ``single``: one step (T = 1) for :meth:`command`, solved on the compiled path, its
        residual not formed (None)."""
        z = tangent_reference(zeta_bar)
        if self.couple_rotation:
            mi = self.full
            Q, S = _solve(mi, cov, single)
            d = mi._feedforward(S, z, dzeta_bar)
            KP, KV, KF, u_ff = mi._split(S, d)
            res = None if single else np.atleast_1d(care_residual(mi.A, mi.B, Q, mi.R, S))
            return KP, KV, KF, S, d, u_ff, res
        T = len(cov)
        KP, KV, KF = (np.zeros((T, 6, 6)) for _ in range(3))
        S, d = np.zeros((T, 18, 18)), np.zeros((T, 18))
        u_ff, res = np.zeros((T, 6)), np.zeros(T)
        parts = (TRANSLATION, ROTATION), (slice(0, 3), slice(3, 6))
        for mi, idx, part in zip(self.blocks, *parts, strict=True):
            Qb, Sb = _solve(mi, cov[:, idx[:, None], idx[None, :]], single)
            db = mi._feedforward(Sb, z[:, idx], dzeta_bar[:, idx])
            kp, kv, kf, ub = mi._split(Sb, db)
            KP[:, part, part], KV[:, part, part], KF[:, part, part] = kp, kv, kf
            S[:, idx[:, None], idx[None, :]], d[:, idx], u_ff[:, part] = Sb, db, ub
            if not single:
                res = np.maximum(res, care_residual(mi.A, mi.B, Qb, mi.R, Sb))
        return KP, KV, KF, S, d, u_ff, res

    # --------------------------------------------------------------------- public
    def reference_derivative(self, zeta_bar, dt: float) -> np.ndarray:
        """ζ̄̇ in the reference's chart for Eq. 9, (T, 18): [x̄̇, ω̄, x̄̈, ω̄̇, f̄̇, τ̄̇].

        The pose part is the regressed velocity x̄̇ and angular velocity ω̄ themselves (GMR
        regresses q̄ and ω̄ independently, as x̄ and x̄̇: differentiating q̄ would turn their
        disagreement, times the velocity gains, into a spurious feed-forward); the rest are
        second-order finite differences of [x̄̇, ω̄, f̄, τ̄] (all base-frame vectors).
        """
        zeta_bar = _check_state("zeta_bar", zeta_bar, ndim=2)
        if len(zeta_bar) < 3:
            raise ValueError("zeta_bar: needs at least 3 steps to differentiate; pass dzeta_bar")
        rates = np.gradient(zeta_bar[:, 7:], check_positive("dt", dt), axis=0, edge_order=2)
        return np.concatenate([zeta_bar[:, 7:10], zeta_bar[:, 10:13], rates], axis=1)

    def plan(self, zeta_bar, cov, dt: float, dzeta_bar=None) -> PoseMIPlan:
        """Gains for a whole time-driven reproduction, all T steps in one batch.

        Takes the output of a GMR over [t] → [x, q, ẋ, ω, f, τ] as it is:
        ``mean, cov = gmm.regress([0], range(1, 20)).predict(t[:, None])``.

        Parameters
        ----------
        zeta_bar : array_like, shape (T, 19)
            Reference [x̄, q̄, x̄̇, ω̄, f̄, τ̄]; unit quaternions (any sign), w first.
        cov : array_like, shape (T, 18, 18)
            Its covariance in the tangent space at the reference (SPD), [x, e_R, ẋ, ω, f, τ].
        dt : float
            Time step [s], for ζ̄̇ (:meth:`reference_derivative`) when ``dzeta_bar`` is not given.
        dzeta_bar : array_like, shape (T, 18), optional
            ζ̄̇ in the reference's chart [x̄̇, ω̄, x̄̈, ω̄̇, f̄̇, τ̄̇].

        Returns
        -------
        PoseMIPlan

        Raises
        ------
        ValueError
            Naming the argument: shapes, NaN, quaternions off the unit sphere (the row), a
            covariance that is not symmetric positive definite (the step), too few steps.
        """
        zeta_bar = _check_state("zeta_bar", zeta_bar, ndim=2)
        cov = self._check_cov(cov)
        if len(cov) != len(zeta_bar):
            raise ValueError(f"cov: has {len(cov)} steps but zeta_bar has {len(zeta_bar)}")
        dt = check_positive("dt", dt)
        if dzeta_bar is None:
            dzeta_bar = self.reference_derivative(zeta_bar, dt)
        else:
            dzeta_bar = as_float_array("dzeta_bar", dzeta_bar, shape=(len(zeta_bar), TANGENT_DIM))
        KP, KV, KF, S, d, u_ff, res = self._gains(cov, zeta_bar, dzeta_bar)
        return PoseMIPlan(KP, KV, KF, S, d, u_ff, zeta_bar, res, cov)

    def command(self, zeta, zeta_bar_t, cov_t, dzeta_bar_t=None) -> np.ndarray:
        """One online step of Eq. 7 for a reference recomputed at this step.

        Parameters
        ----------
        zeta : array_like, shape (19,)
            Measured [x, q, ẋ, ω, f, τ].
        zeta_bar_t : array_like, shape (19,)
            Reference at this step.
        cov_t : array_like, shape (18, 18)
            Its covariance in the tangent space at the reference.
        dzeta_bar_t : array_like, shape (18,), optional
            ζ̄̇ in the reference's chart; required when ``feedforward`` is on.

        Returns
        -------
        u : ndarray, shape (6,)
            [linear acceleration (3) m/s², angular acceleration (3) rad/s²].
        """
        zeta = _check_state("zeta", zeta, ndim=1)
        zeta_bar_t = _check_state("zeta_bar_t", zeta_bar_t, ndim=1)
        cov_t = as_float_array("cov_t", cov_t, shape=(TANGENT_DIM, TANGENT_DIM))
        cov_t = self._check_cov(cov_t[None], "cov_t")
        if self.feedforward:
            if dzeta_bar_t is None:
                raise ValueError(
                    "dzeta_bar_t: required when feedforward=True (the time derivative of the "
                    "reference at this step, in its chart)"
                )
            dz = as_float_array("dzeta_bar_t", dzeta_bar_t, shape=(TANGENT_DIM,))[None]
        else:
            dz = np.zeros((1, TANGENT_DIM))
        KP, KV, KF, _, _, u_ff, _ = self._gains(cov_t, zeta_bar_t[None], dz, single=True)
        K = np.concatenate([KP, KV, KF], axis=2)[0]
        return -(K @ pose_error(zeta, zeta_bar_t)) + u_ff[0]


def pose_input_weights(r: float, t, dx, omega, f, torque, window: float = 0.2):
    """Rᵘ and Rᵛ of the full pose priced by Bryson's rule (Bryson & Ho 1975, §5.2).

    Each input is weighed by the inverse square of its largest expected value, keeping the
    linear acceleration's weight at ``r``: with a, α, ḟ, τ̇ the largest hand acceleration
    [m/s²], angular acceleration [rad/s²], sensed-force rate [N/s] and torque rate [N·m/s] of
    the demonstrations,

        Rᵘ = [r, r, r, r (a/α)², …],   Rᵛ = [r (a/ḟ)², …, r (a/τ̇)², …].

    The translational pair is :func:`~compliant.gains.minimal_intervention.force_input_weight`'s
    (``r_v[:3]`` equals its result bit for bit).

    Parameters
    ----------
    r : float
        Rᵘ of the linear acceleration [1/(m/s²)²].
    t : sequence of ndarray, each (T_n,) [s]
    dx, omega, f, torque : sequence of ndarray, each (T_n, 3)
        Velocities [m/s], angular velocities [rad/s], forces [N] and torques [N·m] of each
        demonstration, in the base frame.
    window : float
        Moving average before differentiating [s] (see ``force_input_weight``).

    Returns
    -------
    r_u, r_v : ndarray, shape (6,)
        For ``PoseMinimalIntervention(r_u=..., r_v=...)``.
    info : dict
        The four peaks (``acceleration_max_mps2``, ``angular_acceleration_max_radps2``,
        ``force_rate_max_Nps``, ``torque_rate_max_Nmps``), ``r_u`` and ``r_v`` as lists.

    Raises
    ------
    ValueError
        Naming the series whose peak is zero (Bryson's rule has nothing to price it by:
        give ``r_u``/``r_v`` yourself), or shapes that do not match.
    """
    r = check_positive("r", r)
    window = check_positive("window", window)
    peaks = peak_rates(t, {"dx": dx, "omega": omega, "f": f, "torque": torque}, window)
    for name, what in (
        ("dx", "accelerate"),
        ("omega", "change their angular velocity"),
        ("f", "change their force"),
        ("torque", "change their torque"),
    ):
        if not peaks[name] > 0:
            raise ValueError(
                f"{name}: the demonstrations never {what} (peak rate {peaks[name]:g}); "
                "Bryson's rule cannot price that input, give r_u and r_v"
            )
    a = peaks["dx"]
    r_u = np.array([r] * 3 + [r * (a / peaks["omega"]) ** 2] * 3)
    r_v = np.array([r * (a / peaks["f"]) ** 2] * 3 + [r * (a / peaks["torque"]) ** 2] * 3)
    return (
        r_u,
        r_v,
        {
            "acceleration_max_mps2": a,
            "angular_acceleration_max_radps2": peaks["omega"],
            "force_rate_max_Nps": peaks["f"],
            "torque_rate_max_Nmps": peaks["torque"],
            "r_u": r_u.tolist(),
            "r_v": r_v.tolist(),
        },
    )


def _solve(mi: MinimalIntervention, cov, single: bool):
    """Q and S of :meth:`MinimalIntervention._solve` (its result, bit for bit, for a plan);
    ``single`` (one step, (1, n, n)) solves on the compiled single-equation path of
    :func:`~compliant.linalg.solve_care` instead (the same S to rounding; a command 2.6–2.9×
    faster, 1.3–2.1 ms against 3.4–6.1 ms at load 10 on the shared 2-core machine)."""
    if not single:
        return mi._solve(cov)
    cov = cov + np.diag(mi.reg)
    if not mi.couple_force:
        d = mi.dim
        cov = cov.copy()
        cov[:, : 2 * d, 2 * d :] = 0.0
        cov[:, 2 * d :, : 2 * d] = 0.0
    inv_chol = gaussian.inverse_cholesky(gaussian.cholesky(cov, "cov"))
    Q = gaussian.symmetrize(np.swapaxes(inv_chol, 1, 2) @ inv_chol)
    return Q, solve_care(mi.A, mi.B, Q[0], mi.R)[None]


def _check_state(name: str, zeta, ndim: int | None = None) -> np.ndarray:
    """``zeta`` (..., 19) as floats, its quaternion columns unit (refused naming the row) and
    normalised against rounding."""
    zeta = as_float_array(name, zeta, ndim=ndim)
    if zeta.ndim == 0 or zeta.shape[-1] != AMBIENT_DIM:
        raise ValueError(
            f"{name}: expected {AMBIENT_DIM} columns [x (3), q (4) w-first, ẋ (3), ω (3), "
            f"f (3), τ (3)], got shape {zeta.shape}"
        )
    # A single state is row 0 in the message.
    q = check_unit_quaternions(f"{name} (columns 3–6)", np.atleast_2d(zeta[..., QUAT]))
    q = q.reshape(zeta[..., QUAT].shape)
    zeta = zeta.copy()
    zeta[..., QUAT] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return zeta
