"""One online tick of the minimal-intervention transport with frames that move (issue 12).

:class:`OnlineReference` computes, for the frames read at a tick and the phase φ [s], what
:func:`~compliant.gains.minimal_intervention.frame_reference` followed by
:meth:`~compliant.gains.minimal_intervention.MinimalIntervention.command` computes — the
product of Eq. 1 for the frames of now, GMR at t = φ, the Riccati solution of Eq. 8 with
Q = (Σ̂ + reg)⁻¹, the feed-forward of Eq. 9 and the law of Eq. 7 — with the same result to
rounding, in a fraction of the time.

What is precomputed, and why each shortcut is exact
---------------------------------------------------
*Eq. 1.* The product of the P frames' Gaussians N(A_j μ_k^(j) + b_j, A_j Σ_k^(j) A_jᵀ) has the
precision and information vector (Calinon 2016, Eq. 5)

    Λ_k = Σ_j A_j⁻ᵀ Λ_k^(j) A_j⁻¹,     η_k = Σ_j A_j⁻ᵀ (η_k^(j) + Λ_k^(j) A_j⁻¹ b_j),

with Λ_k^(j) = (Σ_k^(j))⁻¹ and η_k^(j) = Λ_k^(j) μ_k^(j) independent of the frames: they are
formed once. Each frame's half, Y_k^(j) = A_j⁻ᵀΛ_k^(j)A_j⁻¹ and A_j⁻ᵀη_k^(j), depends on its
matrix A_j alone and is kept until A_j changes (a frame that only translates, or the start
frame while the goal turns, costs nothing); η_k then adds Y_k^(j) b_j for the origins of now. A
frame matrix that is orthogonal (the transport's blkdiag(1, R, R, R)) is inverted by its
transpose, any other by LU. With the rows ordered [o, t], the Cholesky factor
L = [[L_oo, 0], [l_to, l_tt]] of Λ_k gives what GMR on t needs — the conditional
Σ_k^{o|t} = Λ_oo⁻¹ = L_oo⁻ᵀL_oo⁻¹, its mean base_k + W_k t and the gate's Σ_k^{tt} = 1/l_tt²,
μ_k^t (:func:`compliant.gains.online_kernel.product_gmr`).

*GMR on one scalar t* (Ghahramani & Jordan 1994; Calinon 2016, Eq. 10–12): the gate is K
univariate Gaussians and the conditionals are rank-one updates, evaluated at t and t ± h for
the central difference of ``frame_reference``.

*Eq. 8.* The Riccati solution is a smooth function of Q, so S predicted from the last ticks is
a good start for Newton's method on the Riccati map (Kleinman 1968): the correction Δ solves
the Lyapunov equation (A − GS)ᵀΔ + Δ(A − GS) = −Res(S), G = BR⁻¹Bᵀ, on the 45 unknowns of a
symmetric 9×9 matrix a 45×45 linear system. Its LU factors are kept and reused by later ticks
(the chord, or simplified Newton, iteration: it converges linearly, at a rate θ that is the
relative change of the closed loop since the factors were formed) and formed again at the
current S when a correction shrinks by less than ``refresh_rate`` (that step is a true Newton
step). A factorisation costs ~7 µs at n = 9, a chord step ~1.4 µs, so the default lets steps
contract as slowly as 0.03 (it was 0.01): measured on the benchmarks' 2000 ticks at
5 mm / 2° pose noise, paired in one process, the full-pose tick (two blocks) then takes 11.4
iterations and 0.37–0.62 factorisations a tick against 9.5–9.7 and 1.07–1.26, 4–6 µs less;
the position-only tick 2–3 µs less; without noise and at 1 mm / 0.5° the same time (0.05:
the same again, 0.1: slower). Steps that contract more slowly need more of them where the
prediction was poor: with at most 8 a tick, 6 of the full-pose benchmark's 2000 ticks beyond
the demonstrations at 5 mm / 2° fell back to the cold solve, with 10 (the default) none.

*The prediction* is the polynomial in the tick through the last o + 1 solutions (o = 0…3; the
cubic is 4S₀ − 6S₋₁ + 4S₋₂ − S₋₃) of the order o that has predicted best so far: all four are
formed at every tick and each keeps a running mean (over ~10 ticks) of its relative error.
Frames that move smoothly make the cubic best; frames read from noisy poses add white noise to
S (1 mm / 0.5° on both poses moves S by ~1.4 % a tick), which the cubic amplifies √69 ≈ 8.3
times, and the last solution is best. Measured on the benchmark's 2000 ticks (with
``refresh_rate`` 0.01): 4.56 iterations
and 0.32 LU factorisations a tick at 1 mm / 0.5° against 4.94 and 0.74 with the cubic alone; at
5 mm / 2° 4.83 and 0.75 against 5.57, 1.54 and 45 cold solves; without noise both 2.42 and 0.13.

*Stopping rule.* The iteration stops after a correction with ‖Δ_j‖_F ≤ rtol‖S‖_F that is a
Newton step or at most a quarter of the correction before it; the error it leaves is then about
θ‖Δ_j‖ / (1 − θ) ≤ ‖Δ_j‖ (the contraction monitor of simplified Newton methods, Deuflhard
2004). The rule before (issue 20) also stopped once θ_j‖Δ_j‖ / (1 − ``refresh_rate``) ≤
rtol‖S‖ with θ_j = ‖Δ_j‖/‖Δ_{j−1}‖; but that ratio is not the chord's rate after a Newton
step (it is the Newton step's quadratic convergence) nor while error components that contract
at different rates mix, and with noisy poses it stopped 10× short: S up to 1.1e-10 from the Riccati
solution and u 8.3e-9 from the reference path's (rtol 1e-11; 1 mm / 0.5°, 2000 ticks).

*Accuracy.* S is the Riccati solution for the tick's Q to rtol (1e-11 by default; measured ≤
2.6e-12 against the reference path's S refined by Newton steps, with and without pose noise; ≤
3.2e-13 with ``refresh_rate`` 0.01). u then differs from the reference path's by at most the
first-order budget of :func:`law_sensitivity`: s_S (rtol‖S‖_F + the reference solve's own error)
plus the differences of ζ̄ and ζ̄̇ times their sensitivities — what
``tests/test_online_step.py`` and the benchmark check. The solver's tolerance alone guarantees
|Δu| / |u| ≤ κ rtol with κ = s_S‖S‖_F / |u| (up to 3.9e4 along the benchmark's ticks: 3.9e-7);
measured 3.6e-10 (4.7e-11 with ``refresh_rate`` 0.01). The answer is certified stabilizing by
Lyapunov's theorem: S ≻ 0 (one Cholesky factorisation) and (A − GS)ᵀS + S(A − GS) = Res − Q −
SGS ≺ 0, which holds when ‖Res‖_F < 1/trace(Σ̂ + reg) ≤ λ_min(Q). If the iteration does not stop
in ``max_iter`` steps or the certificate fails, the tick is solved by
:func:`compliant.linalg.solve_care`; so is the first tick (no previous S).

*Compiled.* A tick is ~80 operations on 9×9 and 10×10 matrices; NumPy's call overhead, not
arithmetic, set its time (120–250 µs), and a chain of compiled calls still paid Python's
(~1 µs a call). The whole tick — the frames' halves, the product, GMR, Q, the prediction, the
warm solve and the law — is one Numba-compiled call (:func:`compliant.gains.online_kernel.tick`)
on buffers allocated once; only a cold solve returns to Python. The Python methods check the
arguments' types and shapes and name the argument the kernels' status codes point at.

This is a Riccati solve at every tick, warm-started — not a gain computed ahead. Gains can be
computed ahead exactly only where Q does not change (static frames: the plan of
:meth:`MinimalIntervention.plan`) or changes by a congruence the system commutes with: A, B and
R are invariant under T = blockdiag(R₃, R₃, R₃) for a rotation R₃, so when both frames move by
one rigid motion Q' = T Q Tᵀ and S' = T S Tᵀ exactly; frames that move relative to each other
change Σ̂ in no such way, and need a solve.

References
----------
Kleinman, D. L. (1968). On an iterative technique for Riccati equation computations. IEEE
Transactions on Automatic Control 13(1), 114–115.
Deuflhard, P. (2004). Newton Methods for Nonlinear Problems: Affine Invariance and Adaptive
Algorithms. Springer Series in Computational Mathematics 35.
"""

from __future__ import annotations

import math

import numpy as np

from compliant import gaussian
from compliant.checks import as_float_array, check_int, check_positive
from compliant.gains.minimal_intervention import MinimalIntervention
from compliant.linalg import solve_care
from compliant.models.tpgmm import TPGMM

# The messages of online_kernel's status codes (COV_NOT_PD stands for state_cost's −1).
_ERRORS = {
    2: "A: the product of Eq. 1 is singular for these frames",
    3: "cov: Σ̂ + reg is not positive definite",
    4: "the feed-forward system of Eq. 9 is singular",
    5: "A: holds NaN or inf",
    6: "b: holds NaN or inf",
    7: "zeta: holds NaN or inf",
}


class OnlineReference:
    """The online tick of :func:`frame_reference` + :meth:`MinimalIntervention.command`,
    precomputed and compiled (see the module docstring for the algorithm and why it is exact).

    Parameters
    ----------
    model : TPGMM
        Fitted on the layout [t, x (d), ẋ (d), f (d)], D = 1 + 3d, P frames.
    mi : MinimalIntervention
        The gain law (its R, reg, ``feedforward`` and ``couple_force`` as they are when this
        object is made).
    h : float
        Half-width of the central difference for ζ̄̇ [s], as in ``frame_reference``.
    rtol : float
        The Riccati iteration stops on a correction below rtol ‖S‖_F that contracted (module
        docstring): S is the Riccati solution to rtol.
    max_iter : int
        Largest number of warm iterations per tick before falling back to ``solve_care``.
    refresh_rate : float
        Factorise the Lyapunov operator again (LU, 45×45 for d = 3) at the current S when an
        iteration shrinks the correction by less than this factor (0 < refresh_rate < 1).

    Attributes
    ----------
    S : ndarray, shape (3d, 3d) or None
        Riccati solution of the last tick (the warm start of the next).
    last_reference : ndarray, shape (3d,)
        ζ̄ at the last tick's phase, before a rate scales it.
    stats : dict
        Counts of ``ticks``, warm ``iterations``, Lyapunov ``refreshes`` (LU factorisations),
        cold ``solves`` and ``frame_updates`` (frames whose matrix changed, so that their half
        of Eq. 1 was formed again).

    Notes
    -----
    The object carries state from tick to tick: the last Riccati solutions (the warm start)
    and what the last frame matrices gave. Call :meth:`reset` (or make a new one) when a new
    reproduction starts, and :meth:`seed` with a known S (the plan's at this phase) to make
    even the first moved tick warm. The first object made in a process compiles the kernels
    (:mod:`compliant.gains.online_kernel`, Numba; cached on disk after the first run). Timings
    on this project's 2-core machine are printed by ``benchmarks/bench_online_transport.py``.
    """

    def __init__(
        self,
        model: TPGMM,
        mi: MinimalIntervention,
        h: float = 1e-3,
        rtol: float = 1e-11,
        max_iter: int = 10,
        refresh_rate: float = 0.03,
    ):
        if not isinstance(model, TPGMM):
            raise TypeError(f"model: expected a fitted TPGMM, got {type(model).__name__}")
        model._check_fitted()
        if not isinstance(mi, MinimalIntervention):
            raise TypeError(f"mi: expected a MinimalIntervention, got {type(mi).__name__}")
        d = mi.dim
        if model.n_features_in_ != 1 + 3 * d:
            raise ValueError(
                f"model: expected {1 + 3 * d} features [t, x, ẋ, f] for mi.dim = {d}, got "
                f"{model.n_features_in_}"
            )
        # Numba is imported here, not with the package: only a process that runs online ticks
        # pays for it (~0.4 s) and for the compiled kernels' loading.
        from compliant.gains import online_kernel

        self._kernel = online_kernel
        self.model, self.mi, self.d = model, mi, d
        self.h = check_positive("h", h)
        self.rtol = check_positive("rtol", rtol)
        self.max_iter = check_int("max_iter", max_iter)
        if not 0.0 < refresh_rate < 1.0:
            raise ValueError(f"refresh_rate: expected a number in (0, 1), got {refresh_rate!r}")
        self.refresh_rate = float(refresh_rate)
        self._refresh2 = self.refresh_rate**2
        self._precompute_model()
        self._precompute_gains()
        kern = online_kernel
        n = 3 * self.d
        # The last Riccati solutions, flattened, in a ring of _ORDER + 1 (newest at its head).
        self._hist = np.zeros((_ORDER + 1, n * n))
        self._preds = np.zeros((_ORDER + 1, n * n))  # this tick's prediction by each order
        self._score = np.full(_ORDER + 1, np.inf)  # and how well each order predicted so far
        size = n * (n + 1) // 2
        self._lu = np.zeros((size, size))  # the Lyapunov operator's LU factors
        self._piv = np.zeros(size, dtype=np.int64)
        self._state = np.zeros(3, dtype=np.int64)  # ring count, ring head, LU valid
        self._counts = np.zeros(5, dtype=np.int64)  # ticks, iterations, refreshes, solves, …
        self._S = np.zeros((n, n))  # the last tick's S while the ring holds any
        self.last_reference = None
        # What the fused kernel (online_kernel.tick) reads, gathered once.
        self._model_args = (self._lam, self._eta, self._log_prior)
        self._gain_args = (self._A, self._g, self._reg, self._block, self._r_u)
        self._index_args = (
            self._perm,
            self._sym_flat,
            self._iu_flat,
            _EXTRAPOLATE,
        )
        self._settings = (
            self.h,
            self.rtol,
            float(self.max_iter),
            self._refresh2,
            _SCORE_DECAY,
            float(self._feedforward),
        )
        self._cold_status = kern.COLD

    @property
    def S(self):
        """Riccati solution of the last tick (3d, 3d), the warm start of the next; None before
        the first tick (a copy)."""
        return self._S.copy() if self._state[self._kernel.RING_COUNT] else None

    @property
    def stats(self) -> dict:
        """Counts of ``ticks``, warm ``iterations``, Lyapunov ``refreshes`` (LU factorisations),
        cold ``solves`` and ``frame_updates`` (frames whose matrix changed, so that their half
        of Eq. 1 was formed again)."""
        k, c = self._kernel, self._counts
        return {
            "ticks": int(c[k.TICKS]),
            "iterations": int(c[k.ITERATIONS]),
            "refreshes": int(c[k.REFRESHES]),
            "solves": int(c[k.SOLVES]),
            "frame_updates": int(c[k.FRAME_UPDATES]),
        }

    # ------------------------------------------------------------------------ set up
    def _precompute_model(self) -> None:
        m = self.model
        p, k, D = m.means_.shape
        # Local precisions by Cholesky, as gaussian.product forms them.
        inv_chol = gaussian.inverse_cholesky(gaussian.cholesky(m.covariances_, "covariances"))
        lam = gaussian.symmetrize(np.swapaxes(inv_chol, -1, -2) @ inv_chol)  # (P, K, D, D)
        self._lam = np.ascontiguousarray(lam)
        self._eta = np.ascontiguousarray((lam @ m.means_[..., None])[..., 0])  # (P, K, D)
        with np.errstate(divide="ignore"):
            self._log_prior = np.log(m.priors_)
        self._p, self._k, self._D = p, k, D
        # The product is formed with t last, [o, t] (o = [x, ẋ, f]): its Cholesky factor then
        # holds the conditional of o given t (see online_kernel.product_gmr).
        self._perm = np.r_[1:D, 0].astype(np.int64)
        self._known = np.zeros((p, D, D))
        self._stale = np.ones(p, dtype=np.bool_)
        self._rows = np.zeros((p, D, D))
        self._Y = np.zeros((p, k, D, D))
        self._c = np.zeros((p, k, D))
        n = D - 1
        self._cond = np.zeros((k, n, n))
        self._bw = np.zeros((k, 2 * n))
        self._zeta_bar, self._cov, self._dzeta = np.zeros(n), np.zeros((n, n)), np.zeros(n)

    def _precompute_gains(self) -> None:
        mi, d = self.mi, self.d
        n = 3 * d
        self._A, self._B, self._R = mi.A, mi.B, mi.R
        r_inv = 1.0 / np.diag(mi.R)
        G = mi.B @ (r_inv[:, None] * mi.B.T)
        if np.count_nonzero(G - np.diag(np.diag(G))):
            raise ValueError("mi: expected B R⁻¹ Bᵀ diagonal (Eq. 3 with a diagonal R)")
        self._g = np.diag(G).copy()  # G = B R⁻¹ Bᵀ is diagonal for Eq. 3
        self._half_g = 0.5 * self._g
        self._reg = np.diag(mi.reg)
        self._block = np.ones((n, n))
        if not mi.couple_force:
            self._block[: 2 * d, 2 * d :] = 0.0
            self._block[2 * d :, : 2 * d] = 0.0
        self._r_u = np.ascontiguousarray(mi.r_u, dtype=float)  # (d,)
        self._feedforward = bool(mi.feedforward)
        self._Q = np.zeros((n, n))
        self._sym_flat, self._iu_flat = lyapunov_tables(n)

    # ------------------------------------------------------------------- reference
    def _check_frames(self, A, b):
        p, D = self._p, self._D
        return _checked("A", A, (p, D, D)), _checked("b", b, (p, D))

    def reference(self, A, b, phase: float):
        """ζ̄, Σ̂ and ζ̄̇ at ``phase`` [s] for the frames ``A`` (P, D, D), ``b`` (P, D).

        Equal to :func:`~compliant.gains.minimal_intervention.frame_reference` (``model``,
        ``A``, ``b``, ``phase``, ``h``) to rounding.

        Returns
        -------
        zeta_bar : ndarray, shape (3d,)
        cov : ndarray, shape (3d, 3d)
        dzeta_bar : ndarray, shape (3d,)
            [x̄̇, central difference of [x̄̇, f̄] in φ with the frames held].
        """
        A, b = self._check_frames(A, b)
        self._reference(A, b, _check_phase(phase))
        return self._zeta_bar.copy(), self._cov.copy(), self._dzeta.copy()

    def _reference(self, A, b, phase) -> None:
        """ζ̄, Σ̂, ζ̄̇ into ``_zeta_bar``, ``_cov``, ``_dzeta``: each frame whose matrix changed
        gets its half of Eq. 1 formed again, then the product and GMR for all K."""
        kern = self._kernel
        stale = self._stale
        _raise(kern.frame_rows(A, self._perm, self._known, self._rows, stale))
        if stale.any():
            kern.frame_information(self._rows, self._lam, self._eta, stale, self._Y, self._c)
            self._counts[kern.FRAME_UPDATES] += int(np.count_nonzero(stale))
            stale[:] = False
        _raise(
            kern.product_gmr(
                self._Y,
                self._c,
                b,
                self._perm,
                self._log_prior,
                phase,
                self.h,
                self._zeta_bar,
                self._cov,
                self._dzeta,
                self._cond,
                self._bw,
            )
        )

    # ---------------------------------------------------------------------- gains
    def _residual(self, S, Q):
        """AᵀS + SA − SGS + Q, the Riccati map of Eq. 8 at ``S``."""
        out = np.empty_like(S)
        self._kernel.residual(S, self._A, self._half_g, Q, out)
        return out

    def _certified(self, S, res, q_min) -> bool:
        """Whether ``S`` with Riccati residual ``res`` is certified stabilizing (Lyapunov; see
        :func:`compliant.gains.online_kernel.certified`)."""
        return bool(self._kernel.certified(S, res, q_min))

    def riccati(self, Q) -> np.ndarray:
        """Stabilizing solution S of Eq. 8 for the state cost ``Q`` (3d, 3d), warm-started from
        the previous call (module docstring); the first call solves it cold."""
        n = 3 * self.d
        Q = np.ascontiguousarray(as_float_array("Q", Q, shape=(n, n)))
        return self._riccati(Q, 1.0 / max(np.trace(np.linalg.inv(Q)), 1e-300)).copy()

    def _riccati(self, Q, q_min):
        """S for Q, of which ``q_min`` ≤ λ_min(Q) is a lower bound: what the fused kernel's
        tick does after Q, step by step."""
        kern, state, S = self._kernel, self._state, self._S
        count = int(state[kern.RING_COUNT])
        ok = False
        if count:
            kern.predict(
                self._hist, _EXTRAPOLATE, count, state[kern.RING_HEAD], self._score, self._preds, S
            )
            if not state[kern.LU_VALID]:
                self._counts[kern.REFRESHES] += 1
                state[kern.LU_VALID] = kern.refresh(
                    S, self._A, self._g, self._sym_flat, self._lu, self._piv
                )
            ok = bool(state[kern.LU_VALID]) and kern.warm_riccati(
                S,
                Q,
                q_min,
                self._A,
                self._g,
                self._lu,
                self._piv,
                self._sym_flat,
                self._iu_flat,
                self.rtol,
                self.max_iter,
                self._refresh2,
                self._counts[kern.ITERATIONS : kern.REFRESHES + 1],
            )
        if ok:
            kern.score_predictions(self._preds, count, S, self._score, _SCORE_DECAY)
            kern.remember(S, self._hist, state)
        else:
            self._cold(Q)
        return S

    def _cold(self, Q) -> None:
        """S ← ``solve_care`` for Q, the ring restarted from it (the next tick is warm)."""
        kern, state = self._kernel, self._state
        self._S[:] = solve_care(self._A, self._B, Q, self._R)
        self._counts[kern.SOLVES] += 1
        state[kern.LU_VALID] = 0
        state[kern.RING_COUNT] = 0
        kern.remember(self._S, self._hist, state)

    def gains(self, cov):
        """Q = (Σ̂ + reg)⁻¹ (the force block decoupled unless ``mi.couple_force``) and its
        Riccati solution S, for a reference covariance ``cov`` (3d, 3d)."""
        n = 3 * self.d
        Q, S = self._gains(np.ascontiguousarray(as_float_array("cov", cov, shape=(n, n))))
        return Q.copy(), S.copy()

    def _gains(self, cov):
        q_min = self._kernel.state_cost(cov, self._reg, self._block, self._Q)
        if q_min < 0.0:
            raise ValueError(_ERRORS[3])
        return self._Q, self._riccati(self._Q, q_min)

    # -------------------------------------------------------------------- command
    def command(self, zeta, A, b, phase: float, rate: float = 1.0) -> np.ndarray:
        """One tick: u of Eq. 7 [m/s²], (d,), for the measured ζ = [x, ẋ, f] (3d,), the frames
        ``A`` (P, D, D), ``b`` (P, D) read now and the phase [s].

        Equal to ``mi.command(zeta, *frame_reference(model, A, b, phase, h))`` to rounding.
        ``rate`` ρ is how fast the phase moves (1: with the clock): the reference velocity
        becomes ρ x̄̇ and ζ̄̇ = [ρ x̄̇, ρ² x̄̈, ρ f̄̇] (a phase that a partner slows or stops,
        :class:`~compliant.policies.transport.PartnerPhase`). The reference at the phase, before
        that scaling, is kept in ``last_reference`` (3d,).
        """
        d, kern = self.d, self._kernel
        zeta = _checked("zeta", zeta, (3 * d,))
        A, b = self._check_frames(A, b)
        phase = _check_phase(phase)
        rate = float(rate)
        out = np.empty(4 * d)  # [u, ζ̄]
        u = out[:d]
        status = kern.tick(
            A,
            b,
            zeta,
            phase,
            rate,
            self._model_args,
            self._gain_args,
            self._index_args,
            self._known,
            self._stale,
            self._rows,
            self._Y,
            self._c,
            self._zeta_bar,
            self._cov,
            self._dzeta,
            self._cond,
            self._bw,
            self._Q,
            self._S,
            self._hist,
            self._score,
            self._preds,
            self._lu,
            self._piv,
            self._state,
            self._counts,
            self._settings,
            out,
        )
        if status == self._cold_status:
            self._cold(self._Q)
            out[d:] = self._zeta_bar
            status = self._law(zeta, rate, u)
        _raise(status)
        self.last_reference = out[d:]
        return u

    def _law(self, zeta, rate, u) -> int:
        return self._kernel.law(
            self._S,
            zeta,
            self._zeta_bar,
            self._dzeta,
            rate,
            self._A,
            self._g,
            self._feedforward,
            self._r_u,
            u,
        )

    def seed(self, S) -> None:
        """Warm-start the next tick from a known Riccati solution ``S`` (3d, 3d), e.g. the
        plan's S at this phase for the frames before they moved; the next tick's answer is
        still the Riccati solution for its own Q (or, failing that, a cold solve)."""
        n = 3 * self.d
        S = as_float_array("S", S, shape=(n, n))
        self.reset()
        self._S[:] = S
        self._kernel.remember(self._S, self._hist, self._state)

    def reset(self) -> None:
        """Forget the warm start (the next tick solves Eq. 8 cold)."""
        self._state[:] = 0
        self._score[:] = np.inf


def lyapunov_tables(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index tables of the symmetric Lyapunov operator on n states, for the kernels'
    :func:`~compliant.gains.online_kernel.refresh` and ``lyapunov_step``.

    Symmetric vectorisation: x = the upper triangle of X (row-major). The operator
    L(X) = AcᵀX + XAc on it is an (n(n+1)/2)² matrix whose entries are entries of Ac: for
    X = E_kl + E_lk (E_kk if k = l), (AcᵀX + XAc)_ij = Ac_ki δ_lj + Ac_li δ_kj + δ_ik Ac_lj
    + δ_il Ac_kj (the second and fourth terms only for k < l).

    Returns
    -------
    sym_flat : ndarray, shape (n²,)
        X.ravel() = x[sym_flat]: where each entry of X (and of its transpose) sits in x.
    iu_flat : ndarray, shape (n(n+1)/2,)
        x = X.ravel()[iu_flat].
    """
    iu = np.triu_indices(n)
    pos = np.empty((n, n), dtype=np.int64)
    pos[iu] = np.arange(len(iu[0]))
    pos[iu[1], iu[0]] = np.arange(len(iu[0]))
    return pos.ravel(), (iu[0] * n + iu[1]).astype(np.int64)


def law_sensitivity(mi: MinimalIntervention, S, zeta, zeta_bar, dzeta_bar) -> tuple:
    """How far Eq. 7's u can move, to first order, per unit change of S, ζ̄ and ζ̄̇.

    u = P(S(ζ̄ − ζ) + d) with P = (Rᵘ)⁻¹B₁ᵀ and (SG − Aᵀ)d = S(ζ̄̇ − Aζ̄) (Eq. 7, 9; d = 0
    without ``mi.feedforward``). With e = ζ̄ − ζ, M = SG − Aᵀ and w = ζ̄̇ − Aζ̄ the derivatives
    are ∂u[δS] = P(δS e + M⁻¹δS(w − Gd)), ∂u/∂ζ̄ = P(S − M⁻¹SA) and ∂u/∂ζ̄̇ = PM⁻¹S, so
    that ‖δu‖ ≤ s_S‖δS‖_F + s_ζ̄‖δζ̄‖ + s_ζ̄̇‖δζ̄̇‖ to first order: the error budget of an
    online tick whose Riccati solution is known to ‖δS‖_F ≤ rtol‖S‖_F
    (``benchmarks/bench_online_transport.py``, ``tests/test_online_step.py``).

    Parameters
    ----------
    mi : MinimalIntervention
    S : array_like, shape (3d, 3d)
        The Riccati solution of Eq. 8.
    zeta, zeta_bar, dzeta_bar : array_like, shape (3d,)
        The measured state, the reference and its rate (the phase at the clock's pace).

    Returns
    -------
    s_S, s_ref, s_rate : float
        Operator norms of the three derivatives: s_S from the Frobenius norm of a symmetric
        δS to the 2-norm of δu [(m/s²) per unit of S], s_ref and s_rate 2-norms.
    """
    if not isinstance(mi, MinimalIntervention):
        raise TypeError(f"mi: expected a MinimalIntervention, got {type(mi).__name__}")
    n = mi.n_states
    S = as_float_array("S", S, shape=(n, n))
    zeta = as_float_array("zeta", zeta, shape=(n,))
    zeta_bar = as_float_array("zeta_bar", zeta_bar, shape=(n,))
    dzeta_bar = as_float_array("dzeta_bar", dzeta_bar, shape=(n,))
    d = mi.dim
    P = mi.B[:, :d].T / mi.r_u[:, None]  # (d, 3d)
    G = mi.B @ np.linalg.solve(mi.R, mi.B.T)
    e = zeta_bar - zeta
    # An orthonormal basis of the symmetric matrices: E_ii and (E_ij + E_ji)/√2.
    i, j = np.triu_indices(n)
    basis = np.zeros((len(i), n, n))
    scale = np.where(i == j, 1.0, np.sqrt(0.5))
    basis[np.arange(len(i)), i, j] = scale
    basis[np.arange(len(i)), j, i] = scale
    du = basis @ e  # (m, 3d): δS e for each basis matrix
    if mi.feedforward:
        M = S @ G - mi.A.T
        w = dzeta_bar - mi.A @ zeta_bar
        dvec = np.linalg.solve(M, S @ w)
        du += np.linalg.solve(M, (basis @ (w - G @ dvec)).T).T
        J_ref = P @ (S - np.linalg.solve(M, S @ mi.A))
        J_rate = P @ np.linalg.solve(M, S)
    else:
        J_ref, J_rate = P @ S, np.zeros((d, n))
    J_S = P @ du.T  # (d, m)
    return tuple(float(np.linalg.norm(J, 2)) for J in (J_S, J_ref, J_rate))


def _raise(status: int) -> None:
    """The error a kernel's status code stands for (0: none)."""
    if status >= 100:
        raise ValueError(f"A: frame matrix {status - 100} is singular")
    if status:
        raise ValueError(_ERRORS[status])


def _extrapolation_weights(order: int) -> np.ndarray:
    """w[count, head] (ring slots) such that w @ ring is the polynomial of degree count − 1 in
    the tick through the last ``count`` solutions, evaluated one tick ahead (Newton's forward
    differences: (−1)^(a+1) C(count, a + 1) for the solution a ticks old)."""
    size = order + 1
    w = np.zeros((size + 1, size, size))
    for count in range(1, size + 1):
        for head in range(size):
            for age in range(count):
                w[count, head, (head - age) % size] = (-1) ** age * math.comb(count, age + 1)
    return w


#: Degree of the extrapolation of S from past ticks (cubic: the prediction's error, the first
#: Newton correction, is ~30× smaller than a quadratic's along the benchmark's ticks, and a tick
#: needs ~2.0 instead of ~2.3 iterations).
_ORDER = 3
_EXTRAPOLATE = _extrapolation_weights(_ORDER)
#: Weight of the past in each order's running score of its prediction error (~10 ticks).
_SCORE_DECAY = 0.9


def _check_phase(phase) -> float:
    try:
        value = float(phase)
    except (TypeError, ValueError):
        raise TypeError(f"phase: expected a time in seconds, got {type(phase).__name__}") from None
    if not math.isfinite(value):
        raise ValueError(f"phase: expected a finite time [s], got {phase!r}")
    return value


def _checked(name: str, value, shape: tuple) -> np.ndarray:
    """:func:`~compliant.checks.as_float_array` (``name``, ``value``, ``shape``) with its
    common case on the hot path (a C-contiguous float64 array of exactly that shape) in one
    test; the kernels that read it refuse NaN and inf (NONFINITE_A, _B, _ZETA)."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == shape
        and value.flags.c_contiguous
    ):
        return value
    return np.ascontiguousarray(as_float_array(name, value, shape=shape))
