"""Minimal-intervention controller: infinite-horizon LQR whose cost follows the variability
of the demonstrations (report §1.2, Eq. 2–9).

References: Calinon, Bruno & Caldwell (2014), "A task-parameterized probabilistic model with
minimal intervention control", ICRA; Medina, Lee, Kulić & Hirche (2012), risk-sensitive optimal
feedback control for haptic assistance, ICRA; Todorov & Jordan (2002), optimal feedback control
as a theory of motor coordination (the minimal intervention principle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from compliant import gaussian
from compliant.checks import as_float_array, check_int, check_positive
from compliant.linalg import care_residual, solve_care

#: The report's control weight, R_t = r I with r = 0.01 (§1.3, Fig. 2).
REPORT_R = 0.01


@dataclass
class MIPlan:
    """Gains and feed-forward of a whole time-driven reproduction (T steps, dimension d).

    Attributes
    ----------
    KP, KV, KF : ndarray, shape (T, d, d)
        Full stiffness [1/s²], damping [1/s] and force gain [1/kg] matrices of Eq. 2 and 7
        (Eq. 3 is written for a unit apparent mass, so K^P in 1/s² equals N/m per kg).
    S : ndarray, shape (T, 3d, 3d)
        Riccati solutions of Eq. 8.
    d : ndarray, shape (T, 3d)
        Feed-forward terms of Eq. 9 (zero when disabled).
    u_ff : ndarray, shape (T, d)
        ``(Rᵘ)⁻¹ B₁ᵀ d_t``, the feed-forward part of u [m/s²].
    zeta_bar : ndarray, shape (T, 3d)
        The reference ζ̄_t = [x̄, x̄̇, f̄].
    residual : ndarray, shape (T,)
        Relative residual of Eq. 8 at each step.
    covariance : ndarray, shape (T, 3d, 3d), optional
        The reference's covariance Σ̂_t the plan was solved for (as given, before the floors);
        the skill that follows its partner reads its force block
        (:class:`~compliant.policies.transport.PartnerPhase`).
    """

    KP: np.ndarray
    KV: np.ndarray
    KF: np.ndarray
    S: np.ndarray
    d: np.ndarray
    u_ff: np.ndarray
    zeta_bar: np.ndarray
    residual: np.ndarray
    covariance: np.ndarray | None = None

    @property
    def K(self) -> np.ndarray:
        """[K^P K^V K^F] side by side, (T, d, 3d)."""
        return np.concatenate([self.KP, self.KV, self.KF], axis=2)

    def command(self, step: int, zeta: np.ndarray) -> np.ndarray:
        """Eq. 7 at ``step``: ``u = −[K^P K^V K^F](ζ − ζ̄_t) + (Rᵘ)⁻¹B₁ᵀ d_t``, (d,) [m/s²]."""
        e = zeta - self.zeta_bar[step]
        return -(self.K[step] @ e) + self.u_ff[step]


class MinimalIntervention:
    """LQR gains from the GMR covariance of a reference state ζ = [x, ẋ, f].

    The system is Eq. 3: ẋ = ẋ, ẍ = u + f, ḟ = v, with input ν = [u, v] where u is the
    robot's command and v the partner's (unknown, modelled) action on the sensed force. The
    cost of Eq. 4 uses Q_t = Σ̂_t⁻¹ (Eq. 5): the robot corrects deviations strongly where the
    demonstrations agreed and little where they varied.

    Parameters
    ----------
    dim : int
        Dimension d of x (3 for a Cartesian position).
    r : float
        Control weight: Rᵘ = Rᵛ = r·I unless given (the report uses r = 0.01).
    r_u, r_v : float or array_like of shape (d,), optional
        Diagonals of Rᵘ and Rᵛ.
    reg : float or array_like of shape (3d,)
        Added to Σ̂_t before inversion: ``reg * I`` for a scalar, ``diag(reg)`` for a vector, in
        the variance units of each state (m², m²/s², N²). A vector states the resolution of
        each measurement (e.g. the force sensor's), below which a demonstrated variability is
        not believed; it bounds Q_t and therefore the gains.
    feedforward : bool
        Include d_t of Eq. 9 (on by default; it lets the robot hold the expected load and
        anticipate the reference's motion).
    couple_force : bool
        True (default) uses Q_t = Σ̂_t⁻¹ exactly as Eq. 5. False inverts the kinematic block
        [x, ẋ] and the force block f of Σ̂_t separately, ignoring their cross-covariance. Where
        velocity and force co-vary in the demonstrations (grasping, placing), Eq. 5 gives force
        gains K^F with eigenvalues well above 1; a robot with K^F > 1 + m_robot/m_object
        pushes back harder than it is pushed, acts as a negative apparent mass and makes a
        rigid grasp of that object diverge. With the blocks decoupled K^F stays within [0, 1].

    Notes
    -----
    The Riccati equation is solved with the full B = [B₁ B₂]. With B₁ alone the force states
    have no input and Eq. 8 has no stabilizing solution. Eq. 9 is solved as
    ``d_t = (S_t B R⁻¹ Bᵀ − Aᵀ)⁻¹ S_t (ζ̄̇_t − A ζ̄_t)``, a non-singular system because
    ``A − B R⁻¹ Bᵀ S_t`` is Hurwitz.
    """

    def __init__(
        self,
        dim: int = 3,
        r: float = 0.01,
        r_u=None,
        r_v=None,
        reg: float = 1e-8,
        feedforward: bool = True,
        couple_force: bool = True,
    ):
        self.dim = check_int("dim", dim)
        self.r = check_positive("r", r)
        self.r_u = self._weights("r_u", r_u)
        self.r_v = self._weights("r_v", r_v)
        self.reg = self._regularisation(reg)
        self.feedforward = bool(feedforward)
        self.couple_force = bool(couple_force)
        d = self.dim
        eye, zero = np.eye(d), np.zeros((d, d))
        self.A = np.block([[zero, eye, zero], [zero, zero, eye], [zero, zero, zero]])
        self.B = np.block([[zero, zero], [eye, zero], [zero, eye]])
        self.R = np.diag(np.concatenate([self.r_u, self.r_v]))

    def _weights(self, name, value):
        if value is None:
            return np.full(self.dim, self.r)
        w = as_float_array(
            name,
            np.broadcast_to(value, (self.dim,)) if np.ndim(value) == 0 else value,
            shape=(self.dim,),
        )
        if np.any(w <= 0):
            raise ValueError(f"{name}: control weights must be positive, got {w.tolist()}")
        return w

    def _regularisation(self, reg):
        n = 3 * self.dim
        if np.ndim(reg) == 0:
            return np.full(n, check_positive("reg", reg, allow_zero=True))
        vec = as_float_array("reg", reg, shape=(n,))
        if np.any(vec < 0):
            raise ValueError(f"reg: variances must be non-negative, got {vec.tolist()}")
        return vec

    @property
    def n_states(self) -> int:
        return 3 * self.dim

    # ------------------------------------------------------------------------- core
    def _check_cov(self, cov, name="cov"):
        n = self.n_states
        cov = as_float_array(name, cov, ndim=3, shape=(None, n, n))
        asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2))
        scale = np.abs(cov).max(axis=(1, 2))
        bad = asym > 1e-8 * np.maximum(scale, 1e-300)
        if np.any(bad):
            raise ValueError(
                f"{name}: covariance at step {int(np.argmax(bad))} is not symmetric "
                f"(asymmetry {asym[np.argmax(bad)]:.3g})"
            )
        gaussian.cholesky(gaussian.symmetrize(cov), name)  # raises naming the step if not SPD
        return gaussian.symmetrize(cov)

    def _solve(self, cov):
        """Q = (Σ̂ + reg I)⁻¹, S of Eq. 8, closed-loop pieces; batched over T."""
        cov = cov + np.diag(self.reg)
        if not self.couple_force:
            d = self.dim
            cov = cov.copy()
            cov[:, : 2 * d, 2 * d :] = 0.0
            cov[:, 2 * d :, : 2 * d] = 0.0
        inv_chol = gaussian.inverse_cholesky(gaussian.cholesky(cov, "cov"))
        Q = gaussian.symmetrize(np.swapaxes(inv_chol, 1, 2) @ inv_chol)
        S = solve_care(self.A, self.B, Q, self.R)
        return Q, S

    def _feedforward(self, S, zeta_bar, dzeta_bar):
        if not self.feedforward:
            return np.zeros_like(zeta_bar)
        BRB = self.B @ np.linalg.solve(self.R, self.B.T)
        lhs = S @ BRB - self.A.T
        rhs = np.einsum("tij,tj->ti", S, dzeta_bar - zeta_bar @ self.A.T)
        return np.linalg.solve(lhs, rhs[..., None])[..., 0]

    def _split(self, S, dvec):
        d = self.dim
        B1 = self.B[:, :d]
        K = (B1.T / self.r_u[:, None]) @ S  # (T, d, 3d) = (Rᵘ)⁻¹ B₁ᵀ S
        u_ff = dvec @ (B1 / self.r_u[None, :])  # (T, d)
        return K[:, :, :d], K[:, :, d : 2 * d], K[:, :, 2 * d :], u_ff

    # --------------------------------------------------------------------- public
    def reference_derivative(self, zeta_bar, dt: float) -> np.ndarray:
        """ζ̄̇ for Eq. 9 from a sampled reference, (T, 3d).

        The position part is the reference velocity x̄̇ itself; the velocity and force parts
        are second-order finite differences of x̄̇ and f̄. GMR regresses x̄ and x̄̇
        independently, so d x̄/dt and x̄̇ differ slightly; differentiating x̄ would turn that
        disagreement, multiplied by the large velocity gains, into a spurious feed-forward.
        """
        d = self.dim
        zeta_bar = as_float_array("zeta_bar", zeta_bar, ndim=2, shape=(None, 3 * d))
        if len(zeta_bar) < 3:
            raise ValueError("zeta_bar: needs at least 3 steps to differentiate; pass dzeta_bar")
        rates = np.gradient(zeta_bar[:, d:], check_positive("dt", dt), axis=0, edge_order=2)
        return np.concatenate([zeta_bar[:, d : 2 * d], rates], axis=1)

    def plan(self, zeta_bar, cov, dt: float, dzeta_bar=None) -> MIPlan:
        """Gains for a whole time-driven reproduction, solved for all T steps in one batch.

        Parameters
        ----------
        zeta_bar : array_like, shape (T, 3d)
            Reference [x̄, x̄̇, f̄] from GMR.
        cov : array_like, shape (T, 3d, 3d)
            Its covariance Σ̂_t (SPD).
        dt : float
            Time step [s], used for ζ̄̇ (see :meth:`reference_derivative`) when ``dzeta_bar``
            is not given.
        dzeta_bar : array_like, shape (T, 3d), optional
            Time derivative of the reference.

        Returns
        -------
        MIPlan
        """
        n = self.n_states
        zeta_bar = as_float_array("zeta_bar", zeta_bar, ndim=2, shape=(None, n))
        cov = self._check_cov(cov)
        if len(cov) != len(zeta_bar):
            raise ValueError(f"cov: has {len(cov)} steps but zeta_bar has {len(zeta_bar)}")
        dt = check_positive("dt", dt)
        if dzeta_bar is None:
            if len(zeta_bar) < 3:
                raise ValueError(
                    "zeta_bar: needs at least 3 steps to differentiate; pass dzeta_bar"
                )
            dzeta_bar = self.reference_derivative(zeta_bar, dt)
        else:
            dzeta_bar = as_float_array("dzeta_bar", dzeta_bar, shape=zeta_bar.shape)
        Q, S = self._solve(cov)
        dvec = self._feedforward(S, zeta_bar, dzeta_bar)
        KP, KV, KF, u_ff = self._split(S, dvec)
        res = care_residual(self.A, self.B, Q, self.R, S)
        return MIPlan(KP, KV, KF, S, dvec, u_ff, zeta_bar, np.atleast_1d(res), cov)

    def command(self, zeta, zeta_bar_t, cov_t, dzeta_bar_t=None) -> np.ndarray:
        """One online step of Eq. 7, for a reference recomputed at this step.

        Parameters
        ----------
        zeta : array_like, shape (3d,)
            Measured state [x, ẋ, f].
        zeta_bar_t : array_like, shape (3d,)
            Reference at this step (e.g. GMR of the TP-GMM product for the frames of now).
        cov_t : array_like, shape (3d, 3d)
            Its covariance.
        dzeta_bar_t : array_like, shape (3d,), optional
            Time derivative of the reference; required when ``feedforward`` is on.

        Returns
        -------
        u : ndarray, shape (d,) [m/s²]
        """
        n = self.n_states
        zeta = as_float_array("zeta", zeta, shape=(n,))
        zeta_bar_t = as_float_array("zeta_bar_t", zeta_bar_t, shape=(n,))
        cov_t = self._check_cov(as_float_array("cov_t", cov_t, shape=(n, n))[None], "cov_t")
        if self.feedforward:
            if dzeta_bar_t is None:
                raise ValueError(
                    "dzeta_bar_t: required when feedforward=True (the time "
                    "derivative of the reference at this step)"
                )
            dz = as_float_array("dzeta_bar_t", dzeta_bar_t, shape=(n,))[None]
        else:
            dz = np.zeros((1, n))
        _, S = self._solve(cov_t)
        dvec = self._feedforward(S, zeta_bar_t[None], dz)
        KP, KV, KF, u_ff = self._split(S, dvec)
        K = np.concatenate([KP, KV, KF], axis=2)[0]
        return -(K @ (zeta - zeta_bar_t)) + u_ff[0]


def frame_reference(model, A, b, t: float, h: float = 1e-3, n_dims: int = 3):
    """Reference of one online step for the frames of *now* (Eq. 1, then GMR on time).

    For a TP-GMM over [t, x, ẋ, f], recomputes the product of the linearly transformed
    Gaussians for the frames ``A`` (P, D, D), ``b`` (P, D) and regresses the state on ``t``:
    what :meth:`MinimalIntervention.command` needs when the frames move during the task.

    Parameters
    ----------
    model : TPGMM
        Fitted on the layout [t, x (d), ẋ (d), f (d)], D = 1 + 3d.
    A, b : array_like
        The frames at this instant.
    t : float
        Time of the step [s].
    h : float
        Half-width of the central difference for ζ̄̇ [s].
    n_dims : int
        d.

    Returns
    -------
    zeta_bar : ndarray, shape (3d,)
    cov : ndarray, shape (3d, 3d)
    dzeta_bar : ndarray, shape (3d,)
        Position part x̄̇, the rest by a central difference in time with the frames held
        (the frames' own motion is not differentiated), as in
        :meth:`MinimalIntervention.reference_derivative`.
    """
    gmr = model.product(A, b).regress([0], list(range(1, 1 + 3 * n_dims)))
    h = check_positive("h", h)
    mean, cov = gmr.predict(np.array([[t], [t - h], [t + h]]))
    rates = (mean[2, n_dims:] - mean[1, n_dims:]) / (2 * h)
    return mean[0], cov[0], np.concatenate([mean[0, n_dims : 2 * n_dims], rates])


def force_input_weight(r: float, t, dx, f, window: float = 0.2) -> tuple[float, dict]:
    """Rᵛ that prices the partner's force rate v like the robot's acceleration u (Eq. 5).

    Rᵘ weighs an acceleration [(m/s²)²] and Rᵛ a force rate [(N/s)²]: one number for both
    (the report's R = r I) means something different in every unit system. Bryson's rule
    (Bryson & Ho 1975, *Applied Optimal Control*, §5.2) weighs each input by the inverse
    square of its largest expected value; keeping Rᵘ = r, it gives
    ``Rᵛ = r (a_max / ḟ_max)²`` with a_max the largest hand acceleration and ḟ_max the largest
    sensed-force rate of the demonstrations.

    K^F grows with the force variance of the demonstrations for any Rᵛ (the optimiser lets
    the cheap input v absorb a force deviation it is sure of, and cancels one it is not).
    With Rᵛ = Rᵘ in SI units it is ≥ 0.87 for every force spread from 0.2 to 50 N: the robot
    cancels 87–100 % of any unexpected force, so the partner meets an apparent stiffness
    K^P / (1 − K^F), several times K^P. Priced by Bryson's rule on the transport
    demonstrations, K^F spans about 0.1 (force agreed) to 0.8 (force varied by 10 N).

    Parameters
    ----------
    r : float
        Rᵘ = r I [1/(m/s²)²].
    t : sequence of ndarray, each (T_n,) [s]
        Sample times of each demonstration.
    dx, f : sequence of ndarray, each (T_n, d)
        Velocities [m/s] and sensed forces [N] of each demonstration.
    window : float
        Length of the moving average applied before differentiating [s], so that sensor
        noise (differentiated, it grows as 1/dt) does not set the peaks.

    Returns
    -------
    r_v : float
        Rᵛ [1/(N/s)²], for ``MinimalIntervention(r_v=...)``.
    info : dict
        ``acceleration_max_mps2``, ``force_rate_max_Nps``, ``r_u``, ``r_v``.
    """
    r = check_positive("r", r)
    window = check_positive("window", window)
    peaks = peak_rates(t, {"dx": dx, "f": f}, window)
    a_max, fdot_max = peaks["dx"], peaks["f"]
    if not (a_max > 0 and fdot_max > 0):
        raise ValueError(
            "dx, f: the demonstrations neither accelerate nor change their force "
            f"(peak acceleration {a_max:g} m/s², force rate {fdot_max:g} N/s)"
        )
    r_v = r * (a_max / fdot_max) ** 2
    return r_v, {
        "acceleration_max_mps2": a_max,
        "force_rate_max_Nps": fdot_max,
        "r_u": r,
        "r_v": r_v,
    }


def peak_rates(t, series: dict, window: float) -> dict:
    """The largest rate of change of each named series over all demonstrations.

    Each series of each demonstration is smoothed by a moving average of ``window`` seconds
    (so that sensor noise, differentiated, does not set the peak), differentiated in time
    (second order) and the largest Euclidean norm of its rate taken.

    Parameters
    ----------
    t : sequence of ndarray, each (T_n,) [s]
    series : dict of str to sequence of ndarray, each (T_n, d)
        Named series, one array per demonstration; all of one demonstration have the first
        one's columns. The names name the arguments in errors (``"dx[2]"``).
    window : float
        [s], positive.

    Returns
    -------
    dict of str to float
        The peak rate of each series [its unit per second]; 0 for a series that never changes.
    """
    names = list(series)
    peaks = dict.fromkeys(names, 0.0)
    for n, (tn, *values) in enumerate(zip(t, *series.values(), strict=True)):
        tn = as_float_array(f"t[{n}]", tn, ndim=1)
        checked, cols = [], None
        for name, v in zip(names, values, strict=True):
            checked.append(as_float_array(f"{name}[{n}]", v, ndim=2, shape=(len(tn), cols)))
            cols = checked[0].shape[1]
        width = max(1, round(window / float(np.median(np.diff(tn)))))
        kernel = np.ones(width) / width
        ts = np.convolve(tn, kernel, mode="valid")
        for name, v in zip(names, checked, strict=True):
            smooth = np.stack([np.convolve(c, kernel, mode="valid") for c in v.T], 1)
            rate = float(np.linalg.norm(np.gradient(smooth, ts, axis=0), axis=1).max())
            peaks[name] = max(peaks[name], rate)
    return peaks
