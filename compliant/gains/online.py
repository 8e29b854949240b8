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
formed once, side by side for all K, so that [Λ_k | η_k] for frames that move (or turn) is two
matrix products, A_j⁻ᵀ[Λ^(j) | η^(j)] and then [·][[A_j⁻¹, A_j⁻¹b_j], [0, 1]]. A frame matrix
that is orthogonal (the transport's blkdiag(1, R, R, R)) is inverted by its transpose, any
other by LU. With the rows ordered [o, t], one batched Cholesky factorisation of Λ_k, bordered
so that it also performs the triangular solves, gives what GMR on t needs — the conditional
Σ_k^{o|t} = Λ_oo⁻¹ = L_oo⁻ᵀL_oo⁻¹, its mean base_k + W_k t and the gate's Σ_k^{tt}, μ_k^t —
without an inverse or a subtraction (:meth:`OnlineReference._product`). What depends on the
frame matrices A alone is kept until A changes; the means are affine in the origins b, so while
only b moves (frames that translate) a tick costs one (K(1 + 2·3d) × P·D) product.

*GMR on one scalar t* (Ghahramani & Jordan 1994; Calinon 2016, Eq. 10–12): the gate is K
univariate Gaussians and the conditionals are rank-one updates, evaluated at t and t ± h for
the central difference of ``frame_reference``.

*Eq. 8.* The Riccati solution is a smooth function of Q. Between ticks the frames and the
phase move little, so S extrapolated from the last four ticks (a cubic) is an excellent start
for Newton's method on the Riccati map (Kleinman 1968): the correction Δ solves the Lyapunov
equation (A − GS)ᵀΔ + Δ(A − GS) = −Res(S), G = BR⁻¹Bᵀ. On the 45 unknowns of a symmetric
9×9 matrix that equation is a 45×45 linear system; its inverse, expanded to read Res and write
Δ as flattened 9×9 matrices, is kept and reused by later ticks (the chord, or simplified
Newton, iteration: it converges linearly, at the rate θ = |Δ_j| / |Δ_{j−1}|, which is the
relative change of the closed loop since the inverse was formed), and formed again at the
current S whenever θ exceeds ``refresh_rate`` (that step is a true Newton step). The
iteration stops when |Δ_j| ≤ rtol‖S‖ or when the error it leaves, about θ|Δ_j| / (1 − θ),
is; with the default 1e-11 that is far below the 1e-8 the law is checked to, so the answer is
the Riccati solution to rounding, not an approximation of it (``tests/test_online_step.py``
checks S against SciPy's ``solve_continuous_are`` and u against the reference path). The
answer is certified stabilizing by Lyapunov's theorem: S ≻ 0 (one
Cholesky factorisation) and (A − GS)ᵀS + S(A − GS) = Res − Q − SGS ≺ 0, which holds when
‖Res‖_F < 1/trace(Σ̂ + reg) ≤ λ_min(Q). If the iteration does not converge in ``max_iter``
steps or the certificate fails, the tick is solved by :func:`compliant.linalg.solve_care`;
so is the first tick (no previous S).

This is a Riccati solve at every tick, warm-started — not a gain computed ahead. Gains can be
computed ahead exactly only where Q does not change (static frames: the plan of
:meth:`MinimalIntervention.plan`) or changes by a congruence the system commutes with: A, B and
R are invariant under T = blockdiag(R₃, R₃, R₃) for a rotation R₃, so when both frames move by
one rigid motion Q' = T Q Tᵀ and S' = T S Tᵀ exactly; frames that move relative to each other
change Σ̂ in no such way, and need a solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from compliant import gaussian
from compliant.checks import as_float_array, check_int, check_positive
from compliant.gains.minimal_intervention import MinimalIntervention
from compliant.linalg import solve_care
from compliant.models.tpgmm import TPGMM

_LOG_2PI = float(np.log(2.0 * np.pi))
#: Frame matrices whose Gram matrices AᵀA are the identity to this (Frobenius norm, all P
#: together) are inverted by their transposes; rotations built from cos/sin are orthogonal to
#: ~1e-16.
_ORTHO_TOL = 1e-12


@dataclass
class _Frames:
    """What one set of frame matrices A gives (see :meth:`OnlineReference._product`)."""

    key: bytes
    rows: np.ndarray  # P A_j⁻ᵀ (rows in [o, t] order), (P, D, D)
    J: np.ndarray  # P A_j⁻ᵀ[Λ_k^(j) | η_k^(j)][[A_j⁻¹Pᵀ, A_j⁻¹b_j], [0, 1]], (P, D, K, D + 1)
    W: np.ndarray  # Σ_k^{ot} / Σ_k^{tt}, (K, D − 1)
    cond: np.ndarray  # Σ_k^{o|t} flattened, (K, (D − 1)²)
    gate: np.ndarray  # log π_k − log(2π Σ_k^{tt}) / 2, (K,)
    neg_half_prec: np.ndarray  # −1 / (2 Σ_k^{tt}), (K,)
    lin: np.ndarray | None = None
    off: np.ndarray | None = None


class OnlineReference:
    """The online tick of :func:`frame_reference` + :meth:`MinimalIntervention.command`,
    precomputed (see the module docstring for the algorithm and why it is exact).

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
        The Riccati iteration stops when the correction, or the error it leaves, is below
        rtol ‖S‖_F.
    max_iter : int
        Largest number of warm iterations per tick before falling back to ``solve_care``.
    refresh_rate : float
        Factorise the Lyapunov operator again at the current S when an iteration shrinks the
        correction by less than this factor (0 < refresh_rate < 1).

    Attributes
    ----------
    S : ndarray, shape (3d, 3d) or None
        Riccati solution of the last tick (the warm start of the next).
    stats : dict
        Counts of ``ticks``, warm ``iterations``, Lyapunov ``refreshes`` and cold ``solves``.

    Notes
    -----
    The object carries state from tick to tick: the last Riccati solutions (the warm start)
    and what the last frame matrices gave. Call :meth:`reset` (or make a new one) when a new
    reproduction starts, and :meth:`seed` with a known S (the plan's at this phase) to make
    even the first moved tick warm. On this project's 2-core machine a tick costs about
    65–100 µs while only the frame origins move and 120–220 µs when the frame matrices change
    too (wall times that vary ~2× with the machine's state; ≈ 1.25× faster than this class's
    first version measured interleaved in one run), against 1.1–1.9 ms for
    ``frame_reference`` + ``command`` (``benchmarks/bench_online_transport.py``). When A
    changes, the batched Cholesky factorisation of the K bordered products is the largest
    single cost (~17–34 µs).
    """

    def __init__(
        self,
        model: TPGMM,
        mi: MinimalIntervention,
        h: float = 1e-3,
        rtol: float = 1e-11,
        max_iter: int = 8,
        refresh_rate: float = 0.01,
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
        self.model, self.mi, self.d = model, mi, d
        self.h = check_positive("h", h)
        self._offsets = np.array([[0.0], [-self.h], [self.h]])
        self._inv_2h = 1.0 / (2.0 * self.h)
        self.rtol = check_positive("rtol", rtol)
        self.max_iter = check_int("max_iter", max_iter)
        if not 0.0 < refresh_rate < 1.0:
            raise ValueError(f"refresh_rate: expected a number in (0, 1), got {refresh_rate!r}")
        self.refresh_rate = float(refresh_rate)
        self._refresh2 = self.refresh_rate**2
        self._precompute_model()
        self._precompute_gains()
        self.S = None
        # The last Riccati solutions, flattened, in a ring of _ORDER + 1 (newest at _head).
        n = 3 * self.d
        self._hist = np.zeros((_ORDER + 1, n * n))
        self._count, self._head = 0, 0
        self._lyap_inv = None
        self._frames = None
        self.stats = {"ticks": 0, "iterations": 0, "refreshes": 0, "solves": 0}

    # ------------------------------------------------------------------------ set up
    def _precompute_model(self) -> None:
        m = self.model
        p, k, D = m.means_.shape
        # Local precisions by Cholesky, as gaussian.product forms them.
        inv_chol = gaussian.inverse_cholesky(gaussian.cholesky(m.covariances_, "covariances"))
        lam = gaussian.symmetrize(np.swapaxes(inv_chol, -1, -2) @ inv_chol)  # (P, K, D, D)
        self._lam = lam
        self._eta = lam @ m.means_[..., None]  # (P, K, D, 1)
        # Frame-free halves of Eq. 1 side by side, [Λ_k^(j) | η_k^(j)] for k = 1..K: (P, D, K(D+1)),
        # so that A_j⁻ᵀ[·] and then [·][[A_j⁻¹, A_j⁻¹b_j], [0, 1]] are one product each for all K
        # (see _product).
        info = np.concatenate([lam, self._eta], axis=-1)  # (P, K, D, D + 1)
        self._info = np.ascontiguousarray(info.transpose(0, 2, 1, 3)).reshape(p, D, k * (D + 1))
        self._frame_aug = np.zeros((p, D + 1, D + 1))
        self._frame_aug[:, D, D] = 1.0
        with np.errstate(divide="ignore"):
            self._log_prior = np.log(m.priors_)
        self._p, self._k, self._D = p, k, D
        # The product is formed with t last, [o, t] (o = [x, ẋ, f]): its Cholesky factor then
        # holds the conditional of o given t (see _product).
        self._perm = np.r_[1:D, 0]
        self._unperm = np.argsort(self._perm)
        # [[Λ_k, ·], [X, cI]] with X = [η_kᵀ; I_{D−1} 0]: its Cholesky factor's lower-left block
        # is X L_k⁻ᵀ (see _product); c = 1e100 keeps the lower-right block positive.
        self._aug = np.zeros((k, 2 * D, 2 * D))
        self._aug[:, D + 1 :, : D - 1] = np.eye(D - 1)
        self._aug[:, D:, D:] = 1e100 * np.eye(D)
        self._eye_D = np.eye(D)

    def _precompute_gains(self) -> None:
        mi, d = self.mi, self.d
        n = 3 * d
        self._A, self._B, self._R = mi.A, mi.B, mi.R
        r_inv = 1.0 / np.diag(mi.R)
        G = mi.B @ (r_inv[:, None] * mi.B.T)
        if np.count_nonzero(G - np.diag(np.diag(G))):
            raise ValueError("mi: expected B R⁻¹ Bᵀ diagonal (Eq. 3 with a diagonal R)")
        self._g = np.diag(G).copy()  # G = B R⁻¹ Bᵀ is diagonal for Eq. 3
        self._half_g = 0.5 * self._g[:, None]
        self._reg = np.diag(mi.reg)
        self._block = np.ones((n, n))
        if not mi.couple_force:
            self._block[: 2 * d, 2 * d :] = 0.0
            self._block[2 * d :, : 2 * d] = 0.0
        self._r_u = mi.r_u
        self._eye = np.eye(n)
        # Symmetric vectorisation: x = the upper triangle of X (row-major). The Lyapunov
        # operator L(X) = AcᵀX + XAc on it is an (n(n+1)/2)² matrix whose entries are entries
        # of Ac: for X = E_kl + E_lk (E_kk if k = l), (AcᵀX + XAc)_ij = Ac_ki δ_lj + Ac_li δ_kj
        # + δ_ik Ac_lj + δ_il Ac_kj (the second and fourth terms only for k < l).
        iu = np.triu_indices(n)
        self._iu = iu
        pos = np.empty((n, n), dtype=int)
        pos[iu] = np.arange(len(iu[0]))
        pos[iu[1], iu[0]] = np.arange(len(iu[0]))
        self._sym = pos  # X = x[pos]
        self._sym_flat = pos.ravel()
        self._iu_flat = iu[0] * n + iu[1]
        i, j = iu[0][:, None], iu[1][:, None]
        k, m = iu[0][None, :], iu[1][None, :]
        off = k < m
        pad = n * n  # index of a zero appended to Ac's entries
        self._lyap_index = np.stack(
            [
                np.where(m == j, k * n + i, pad),
                np.where(off & (k == j), m * n + i, pad),
                np.where(i == k, m * n + j, pad),
                np.where(off & (i == m), k * n + j, pad),
            ]
        )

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
        zeta_bar, cov, dzeta_bar = self._reference(A, b, _check_phase(phase))
        return zeta_bar, 0.5 * (cov + cov.T), dzeta_bar

    def _inverse(self, A) -> np.ndarray:
        """A_j⁻¹ (P, D, D): A_jᵀ when every A_j is orthogonal to ``_ORTHO_TOL`` (the transport's
        blkdiag(1, R, R, R) from :meth:`~compliant.data.frame.Frame.expand`; A_jᵀ then differs
        from A_j⁻¹ by less than that, relative), else by LU."""
        At = np.swapaxes(A, 1, 2)
        gram = At @ A
        gram -= self._eye_D
        flat = gram.ravel()
        if flat @ flat <= _ORTHO_TOL**2:
            return At
        Ainv = np.empty_like(A)
        for j in range(self._p):
            _, _, Ainv[j], info = lapack.dgesv(A[j], self._eye_D)
            if info:
                raise ValueError(f"A: frame matrix {j} is singular")
        return Ainv

    def _product(self, A, b):
        """Eq. 1 and what GMR on t needs of it for the frames ``A``, ``b``: the frames' record
        (formed again only when A changes), μ_k^t (K,) and [μ_k^{o|t=0}, W_k] (K, 2·3d).

        In information form, with J_k^(j) = A_j⁻ᵀ[Λ_k^(j) | η_k^(j)][[A_j⁻¹, A_j⁻¹b_j], [0, 1]]
        = [Y_k^(j) | A_j⁻ᵀη_k^(j) + Y_k^(j) b_j], Y_k^(j) = A_j⁻ᵀΛ_k^(j)A_j⁻¹, the sum over j
        is [Λ_k | η_k] of Eq. 1 (Calinon 2016, Eq. 5): two matrix products for all K at once,
        the rows and columns ordered [o, t]. One batched Cholesky factorisation of
        [[Λ_k, ·], [X, cI]], X = [η_kᵀ; I 0], gives in its lower-left block X L_k⁻ᵀ (the
        triangular solve of the factorisation, computed before and independently of the
        lower-right block, which c = 1e100 keeps positive). With t last, L_k = [[L_oo, 0],
        [l_to, l_tt]] and L_oo L_ooᵀ = Λ_oo, the precision of o given t, so (Bishop 2006,
        Eq. 2.73–2.75; Calinon 2016, Eq. 10–12):

            Σ_k^{o|t} = L_oo⁻ᵀL_oo⁻¹,  μ_k^{o|t} = Λ_oo⁻¹(η_o − Λ_ot t) = base_k + W_k t,
            Σ_k^{tt} = 1 / l_tt²,      μ_k^t = w_t / l_tt  (w = L_k⁻¹η_k),

        base_k = L_oo⁻ᵀ w_o and W_k = −Λ_oo⁻¹Λ_ot = l_tt (L_k⁻ᵀ)_{o,t}: all read off X L_k⁻ᵀ
        and one batched product of it with itself, no inverse and no subtraction."""
        key = A.tobytes()
        fr = self._frames
        if fr is not None and key == fr.key:
            return (fr, *self._means(fr, b))
        p, k, D = self._p, self._k, self._D
        Ainv = self._inverse(A)
        rows = np.swapaxes(Ainv, 1, 2)[:, self._perm]  # P A_j⁻ᵀ: rows in [o, t] order
        right = self._frame_aug
        right[:, :D, :D] = np.swapaxes(rows, 1, 2)  # A_j⁻¹Pᵀ
        np.matmul(Ainv, b[:, :, None], out=right[:, :D, D:])
        left = np.matmul(rows, self._info).reshape(p, D * k, D + 1)
        J = np.matmul(left, right).reshape(p, D, k, D + 1)
        total = J[0]
        for j in range(1, p):
            total = total + J[j]
        aug = self._aug
        aug[:, : D + 1, :D] = total.transpose(1, 2, 0)  # [Λ_k; η_kᵀ]
        try:
            chol = np.linalg.cholesky(aug)
        except np.linalg.LinAlgError:
            raise ValueError("A: the product of Eq. 1 is singular for these frames") from None
        lower = chol[:, D:, :D]  # X L_k⁻ᵀ: [wᵀ; (L_k⁻ᵀ)_{o,·}]
        lo = lower[:, :, : D - 1]
        G = lo @ np.swapaxes(lo, 1, 2)  # [[·, baseᵀ], [base, Σ^{o|t}]]
        l_tt = chol[:, D - 1, D - 1]
        W = lower[:, 1:, D - 1] * l_tt[:, None]
        self._frames = _Frames(
            key=key,
            rows=rows,
            J=J,
            W=W,
            cond=G[:, 1:, 1:].reshape(k, -1),
            gate=self._log_prior + np.log(l_tt) - 0.5 * _LOG_2PI,
            neg_half_prec=-0.5 * l_tt * l_tt,
        )
        mu_t = lower[:, 0, D - 1] / l_tt
        return self._frames, mu_t, np.concatenate([G[:, 1:, 0], W], axis=1)

    def _means(self, fr: _Frames, b):
        """μ_k^t (K,) and [base_k, W_k] (K, 2·3d) for the frame origins b while A stays: with
        η_k = Σ_j (A_j⁻ᵀη_k^(j) + Y_k^(j) b_j) affine in b, so are μ_k^t = Σ^{tt}(η_t + W_kᵀη_o)
        and base_k = Σ^{o|t}η_o; the second tick with the same A forms that map and every
        later one applies it."""
        k, D = self._k, self._D
        if fr.lin is None:
            p, W = self._p, fr.W
            s_tt = -0.5 / fr.neg_half_prec
            # η_k ↦ [μ_k^t, base_k], η in [o, t] order: (K, D, D).
            M = np.zeros((k, D, D))
            M[:, 0, : D - 1] = s_tt[:, None] * W
            M[:, 0, D - 1] = s_tt
            M[:, 1:, : D - 1] = fr.cond.reshape(k, D - 1, D - 1)
            eta0 = (fr.rows[:, None] @ self._eta).sum(axis=0)[:, :, 0]  # (K, D)
            Y = fr.J[..., :D][..., self._unperm].transpose(0, 2, 1, 3)  # (P, K, D, D)
            Z = (M @ Y).transpose(1, 2, 0, 3).reshape(k, D, p * D)
            lin = np.concatenate([Z, np.zeros((k, D - 1, p * D))], axis=1)  # W: no b
            off = np.concatenate([(M @ eta0[:, :, None])[:, :, 0], W], axis=1)
            fr.lin = np.concatenate([lin[:, 0], lin[:, 1:].reshape(-1, p * D)])
            fr.off = np.concatenate([off[:, 0], off[:, 1:].reshape(-1)])
        out = fr.lin @ b.reshape(-1) + fr.off
        return out[:k], out[k:].reshape(k, 2 * D - 2)

    def _reference(self, A, b, phase):
        d, n = self.d, 3 * self.d
        fr, mu_t, bw = self._product(A, b)
        # GMR on t (dimension 0): a scalar gate per component, rank-one conditionals
        # μ_k^{o|t} = base_k + W_k t with bw = [base, W].
        times = phase + self._offsets  # [φ, φ − h, φ + h], (3, 1)
        z = times - mu_t  # (3, K)
        log_w = z * z
        log_w *= fr.neg_half_prec
        log_w += fr.gate
        log_w -= np.maximum.reduce(log_w, axis=1, keepdims=True)
        hw = np.exp(log_w)
        hw /= np.add.reduce(hw, axis=1, keepdims=True)
        r = hw @ bw  # (3, 2·3d): Σ h base, Σ h W
        mean = r[:, n:] * times
        mean += r[:, :n]  # (3, 3d)
        h0 = hw[0]
        dev = bw[:, n:] * phase
        dev += bw[:, :n]
        dev -= mean[0]
        dev *= np.sqrt(h0)[:, None]
        sigma = dev.T @ dev
        sigma += (h0 @ fr.cond).reshape(n, n)
        rates = (mean[2, d:] - mean[1, d:]) * self._inv_2h
        return mean[0], sigma, np.concatenate([mean[0, d : 2 * d], rates])

    # ---------------------------------------------------------------------- gains
    def _residual(self, S, Q):
        # AᵀS + SA − SGS + Q = SN + (SN)ᵀ + Q with N = A − GS/2 (G and S symmetric).
        SN = S @ (self._A - self._half_g * S)
        return SN + SN.T + Q

    def _refresh(self, S) -> None:
        """Inverse of the symmetric Lyapunov operator at the closed loop A − GS (LU, then the
        inverse from its factors: a 45×45 product per iteration is cheaper than two
        triangular solves in separate calls)."""
        Ac = np.append((self._A - self._g[:, None] * S).ravel(), 0.0)
        L = Ac[self._lyap_index].sum(axis=0)
        lu, piv, info = lapack.dgetrf(L)
        if not info:
            inv, info = lapack.dgetri(lu, piv)
        if info:
            self._lyap_inv = None
        else:
            # Read the upper triangle of Res.ravel() and write Δ.ravel() (symmetric) in one
            # (n², n²) product: no gather or scatter per iteration.
            full = np.zeros((len(self._sym_flat), len(self._sym_flat)))
            full[:, self._iu_flat] = inv[self._sym_flat]
            self._lyap_inv = full
        self.stats["refreshes"] += 1

    def riccati(self, Q) -> np.ndarray:
        """Stabilizing solution S of Eq. 8 for the state cost ``Q`` (3d, 3d), warm-started from
        the previous call (module docstring); the first call solves it cold."""
        n = 3 * self.d
        Q = as_float_array("Q", Q, shape=(n, n))
        return self._riccati(Q, 1.0 / max(np.trace(np.linalg.inv(Q)), 1e-300))

    def _riccati(self, Q, q_min):
        """S for Q, of which ``q_min`` ≤ λ_min(Q) is a lower bound."""
        S = self._warm(Q, q_min) if self._count else None
        if S is None:
            S = solve_care(self._A, self._B, Q, self._R)
            self.stats["solves"] += 1
            self._lyap_inv = None
            self._count = 0
        self._remember(S)
        self.S = S
        return S

    def _remember(self, S) -> None:
        self._head = (self._head + 1) % (_ORDER + 1)
        self._hist[self._head] = S.ravel()
        self._count = min(self._count + 1, _ORDER + 1)

    def _predict(self):
        """S extrapolated from the last ticks: the polynomial of degree ≤ ``_ORDER`` in the
        tick through the last ``_ORDER + 1`` (cubic: 4S₀ − 6S₋₁ + 4S₋₂ − S₋₃), one product
        with the ring of past solutions."""
        n = 3 * self.d
        return (_EXTRAPOLATE[self._count, self._head] @ self._hist).reshape(n, n)

    def _warm(self, Q, q_min):
        S = self._predict()
        if self._lyap_inv is None:
            self._refresh(S)
            if self._lyap_inv is None:
                return None
        flat = S.ravel()
        tol2 = self.rtol**2 * (flat @ flat)
        last = np.inf
        res = self._residual(S, Q)
        for _ in range(self.max_iter):
            x = self._lyap_inv @ res.ravel()  # −Δ, flattened
            step2 = x @ x  # ‖Δ‖_F²
            if not math.isfinite(step2):
                return None
            if step2 > self._refresh2 * last:
                # Contracting too slowly: take a true Newton step from here instead.
                self._refresh(S)
                if self._lyap_inv is None:
                    return None
                x = self._lyap_inv @ res.ravel()
                step2 = x @ x
            S = S - x.reshape(S.shape)
            self.stats["iterations"] += 1
            res = self._residual(S, Q)
            # The chord iteration contracts by θ = |Δ_j| / |Δ_{j−1}| per step, so the error
            # left after Δ_j is about θ|Δ_j| / (1 − θ): stop when |Δ_j| or that is below tol.
            if step2 <= tol2 or (
                last < np.inf and step2 * step2 <= tol2 * last * (1.0 - self.refresh_rate) ** 2
            ):
                return S if self._certified(S, res, q_min) else None
            last = step2
        return None

    def _certified(self, S, res, q_min) -> bool:
        # Lyapunov: S ≻ 0 and AcᵀS + SAc = Res − Q − SGS ≺ 0 ⇒ A − GS is Hurwitz; the
        # second holds when ‖Res‖₂ ≤ ‖Res‖_F < q_min ≤ λ_min(Q) ≤ λ_min(Q + SGS).
        flat = res.ravel()
        if not math.sqrt(flat @ flat) < q_min:
            return False
        return lapack.dpotrf(S)[1] == 0

    def gains(self, cov):
        """Q = (Σ̂ + reg)⁻¹ (the force block decoupled unless ``mi.couple_force``) and its
        Riccati solution S, for a reference covariance ``cov`` (3d, 3d)."""
        n = 3 * self.d
        return self._gains(as_float_array("cov", cov, shape=(n, n)))

    def _gains(self, cov):
        c = (cov + self._reg) * self._block
        _, Q, info = lapack.dposv(c, self._eye)
        if info:
            raise ValueError("cov: Σ̂ + reg is not positive definite")
        Q = 0.5 * (Q + Q.T)
        # λ_max(c) ≤ trace(c), so 1 / trace(c) ≤ λ_min(Q): the certificate's bound.
        return Q, self._riccati(Q, 1.0 / np.add.reduce(c.ravel()[:: len(c) + 1]))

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
        d = self.d
        zeta = _checked("zeta", zeta, (3 * d,))
        A, b = self._check_frames(A, b)
        zeta_bar, cov, dzeta_bar = self._reference(A, b, _check_phase(phase))
        self.last_reference = zeta_bar
        if rate != 1.0:
            zeta_bar = zeta_bar.copy()
            zeta_bar[d : 2 * d] *= rate
            dzeta_bar = dzeta_bar * np.repeat([rate, rate * rate, rate], d)
        _, S = self._gains(cov)
        self.stats["ticks"] += 1
        # Eq. 7 and 9: u = (Rᵘ)⁻¹B₁ᵀ(S(ζ̄ − ζ) + d) with (SG − Aᵀ) d = S(ζ̄̇ − Aζ̄).
        v = S @ (zeta_bar - zeta)
        if self.mi.feedforward:
            rhs = S @ (dzeta_bar - self._A @ zeta_bar)
            _, _, dvec, info = lapack.dgesv(S * self._g - self._A.T, rhs)
            if info:
                raise ValueError("the feed-forward system of Eq. 9 is singular")
            v += dvec
        return v[d : 2 * d] / self._r_u

    def seed(self, S) -> None:
        """Warm-start the next tick from a known Riccati solution ``S`` (3d, 3d), e.g. the
        plan's S at this phase for the frames before they moved; the next tick's answer is
        still the Riccati solution for its own Q (or, failing that, a cold solve)."""
        n = 3 * self.d
        S = as_float_array("S", S, shape=(n, n))
        self.S, self._count, self._lyap_inv = S.copy(), 0, None
        self._remember(S)

    def reset(self) -> None:
        """Forget the warm start (the next tick solves Eq. 8 cold)."""
        self.S = None
        self._count = 0
        self._lyap_inv = None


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


def _check_phase(phase) -> float:
    try:
        value = float(phase)
    except (TypeError, ValueError):
        raise TypeError(f"phase: expected a time in seconds, got {type(phase).__name__}") from None
    if not np.isfinite(value):
        raise ValueError(f"phase: expected a finite time [s], got {phase!r}")
    return value


def _checked(name: str, value, shape: tuple) -> np.ndarray:
    """:func:`~compliant.checks.as_float_array` (``name``, ``value``, ``shape``) with its
    common case on the hot path (a finite float64 array of exactly that shape) in one test."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == shape
        and np.isfinite(value).all()
    ):
        return value
    return as_float_array(name, value, shape=shape)
