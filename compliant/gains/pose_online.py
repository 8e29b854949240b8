"""One online tick of minimal intervention on the full pose, with frames that move (issue 22, §6).

:class:`PoseOnlineReference` computes, from the measured poses of the P objects (positions and
unit quaternions) and the phase φ [s], what the uncompiled path computes —
:func:`pose_frame_reference` (the frames by ``Frame.expand``, TP-GMM's product of Eq. 1 on
R^16 × S³, GMR at φ) followed by :meth:`PoseMinimalIntervention.command` — in one compiled
call, with the Riccati solve(s) warm-started as :class:`~compliant.gains.online.OnlineReference`
does. Its model is a :class:`~compliant.models.TPGMM` on the layout :data:`POSE_FIELDS`,
[t, x, q, ẋ, ω, f, τ] (20 ambient columns, 19 tangent), fitted with frames from
``Frame.expand(POSE_FIELDS)``.

What is done, and why each shortcut is exact
--------------------------------------------
*Frames.* A pose (p, q) acts on a component as ``Frame.expand`` says: points by R p + t,
the quaternion by q ⊗ ·, velocities and wrenches by R, tangent covariances by
T = blkdiag(1, R × 6) (:func:`compliant.models.riemannian.tangent_frames`). Since the product of
Eq. 1 on the manifold and GMR on t are equivariant under one rigid motion of all frames
(rotating and shifting every factor rotates and shifts the product, its covariance by T; the log
map's base-frame rotation vectors rotate with it), everything up to the reference is computed in
frame 0's coordinates — frame 0 becomes the identity and only the other frames' local precisions
are turned, by their rotation relative to frame 0 — and the reference is turned back at the end
(ζ̄ by the pose, Σ̂ by T). q and −q give one R and, since the log map takes the shorter way, one
product: the measured quaternions' signs do not change u.

*Eq. 1 on the manifold* (Zeestraten et al. 2017, §IV-B; :func:`riemannian.product`): at the
estimate μ each factor's mean is log_μ(m_j) and its precision is transported from T_mj to T_μ
(a rotation of its three rotation rows and columns: the transport of a precision is that of the
covariance, the transport being orthogonal); the Euclidean product in information form gives the
step δ and μ ← exp_μ(δ), until ‖δ‖ < :data:`riemannian.PRODUCT_TOL` (1e-10 rad / data units).
The reference starts from the factors' chordal mean; a tick starts from the last tick's product
(the first tick from the chordal mean), so that it converges to the same fixed point in fewer
steps. That iteration contracts linearly, the more slowly the farther apart the factors'
orientations are (it leaves out how the transport and the log map change with μ): by ~1e-3 a
step for the benchmark's goal yaw inside the demonstrations (8e-3 → 6e-9 → 2e-13), by ~0.04 for
the yaw beyond them (2e-2 → 1e-5 → 4e-7 → 1e-8 → 4e-10 → 1e-11). A component that needs a third
step therefore takes Newton steps from then on: the derivative of η along the three rotation
coordinates that Λ leaves out, C (19 × 3), by forward differences of 1e-5 rad at the estimate,
and the step (Λ + C Eᵀ)⁻¹η by the Woodbury identity as Λ⁻¹η − G Eᵀ Λ⁻¹η with
G = Λ⁻¹C (I + EᵀΛ⁻¹C)⁻¹ kept from tick to tick (estimated again when a step shrinks by less than
1e-2, dropped when one does not halve: Newton's quadratic term is ~10 / rad this far from the
data, so that from 0.05 rad away the fixed-point iteration does better). Newton's iteration has
the same fixed point (η = 0) and the same stopping rule; on the benchmark's warm ticks it takes
3–4 steps where the fixed-point one took 6 (2e-2 → 7e-7 → 8e-10 → 1e-12 with a gain estimated
ticks before).
The answers of the two paths differ by what each tolerance leaves (both stop on a step below
1e-10, within ~1e-12 of the fixed point).

*Which components.* GMR at φ needs only the components whose gate weight at φ and φ ± h is not
negligible (relative weight above e^−37: a component left out has a share of the gate below
8.6e-17, under the unit roundoff 1.1e-16 of the normalised weights that the reference path
sums; :data:`compliant.gains.pose_online_kernel.NEGLIGIBLE_LOG_WEIGHT`); those step to
convergence, each to a tolerance scaled by its gate share: a component whose share is h at
φ or φ ± h, at a standardised distance z = (t − μ_t)/σ_t from its centre in t, moves GMR's
mean by about h ‖δμ‖ and its gate (hence the mean's rate and the covariance) by about
h |z| ‖δμ‖ when its product is δμ off, so it stops on a step below
tol / max((1 + |z|) h, 1e-4) — at most 10⁴ × tol (:data:`pose_online_kernel.SHARE_FLOOR`).
Its error then moves ζ̄, Σ̂ and ζ̄̇ by what a full-share component's last step below tol does:
on the noisy ticks of ``tests/test_pose_online.py`` (5 mm / 2°, the goal's yaw beyond the
demonstrations) the agreement with the reference path is 1.09e-11, as with every needed component
stopped below tol, and on the benchmark's ticks ζ̄ stays within 1.9e-14 (inside the
demonstrations, 1 mm / 0.5°) and 2.3e-12 (beyond them, 5 mm / 2°) of the reference path's, for
0.9–1.5 fewer product steps a tick with noisy poses than with the floor at 1e-2 (10.1–13.6
against 11.1–14.5; that floor saved 0.6–1.3 against every component stopped below tol).
A floor of 1e-6 or below saves another 0.1–0.5 steps but doubles that test's disagreement
(2.2e-11); stopping every component at 100 × tol instead leaves 1.4e-10 there.
A *full pass* (the first tick, after :meth:`PoseOnlineReference.reset`, or when a frame's pose
relative to frame 0 moved by more than 0.1 rad or 5 cm since the last full pass) takes one step for
every component first and judges the gate on it. A warm tick steps only the candidates: the
components whose gate weight by their last product is within 20 nats of that bound, and one more in
turn, so that no component's gate is more than K ticks old. This is a heuristic (the product's
t-marginal moves with the frames, slowly: a component would have to gain 20 nats of gate weight
between two of its evaluations, with frames that moved less than the jump bounds); the tests and the
benchmark compare the ticks' references against the full reference path.

*GMR on t* at φ is :func:`compliant.models.gmr_kernel.predict` (the weighted Fréchet mean of the
conditional means on S³, the conditional covariances transported to it) on the conditionals of
the products, formed from the Cholesky factor of each product's precision ordered [o, t]
(Σ^{o|t} = Λ_oo⁻¹, W = −Λ_oo⁻¹Λ_ot, Σ_tt = 1/l_tt²; as
:func:`compliant.gains.online_kernel.product_gmr`). ζ̄̇ = [x̄̇, ω̄, central difference of
[x̄̇, ω̄, f̄, τ̄] in φ with the frames held], as :meth:`PoseMinimalIntervention.reference_derivative`
reads it.

*The law.* In the chart at q̄ the state is ζ = [x, log(q̄, q), ẋ, ω, f, τ] and the reference
[x̄, 0, x̄̇, ω̄, f̄, τ̄] (:func:`~compliant.gains.pose_intervention.pose_error`). Each block of
:class:`PoseMinimalIntervention` — [x, ẋ, f] and [e_R, ω, τ] when ``couple_rotation=False``
(two 9-state equations), all 18 states otherwise — gets Q = (Σ̂ + reg)⁻¹ and the warm Riccati
solve of :func:`compliant.gains.online_kernel.warm_solve` (S predicted from its last solutions,
chord/Newton steps on the Lyapunov operator's LU factors, stopped at rtol ‖S‖_F, certified
stabilising; a cold ``solve_care`` when that fails and on the first tick), then Eq. 7 and 9 by
``online_kernel.law``. u = [linear acceleration (3) m/s², angular acceleration (3) rad/s²], what
:meth:`PoseMinimalIntervention.command` returns.

*Accuracy.* ζ̄, Σ̂ and ζ̄̇ equal the reference path's to the product's tolerance (above); u then
differs from it, to first order, by at most Σ_blocks s_S (rtol ‖S*‖_F + ‖δS‖_F) + s_ζ̄ ‖δζ̄‖ +
s_ζ̄̇ ‖δζ̄̇‖ with the sensitivities of :func:`~compliant.gains.online.law_sensitivity` of each
block — what ``tests/test_pose_online.py`` and ``benchmarks/bench_pose_online.py`` check.

References
----------
Zeestraten, M. J. A., Havoutis, I., Silvério, J., Calinon, S., & Caldwell, D. G. (2017). An
approach for imitation learning on Riemannian manifolds. IEEE RA-L 2(3), 1240–1247.
Kleinman, D. L. (1968). On an iterative technique for Riccati equation computations. IEEE
Transactions on Automatic Control 13(1), 114–115.
"""

from __future__ import annotations

import numpy as np

from compliant import gaussian
from compliant.checks import as_float_array, check_int, check_positive
from compliant.gains.online import (
    _EXTRAPOLATE,
    _ORDER,
    _SCORE_DECAY,
    _check_phase,
    _checked,
    law_sensitivity,
    lyapunov_tables,
)
from compliant.gains.pose_intervention import (
    AMBIENT_DIM,
    ROTATION,
    TANGENT_DIM,
    TRANSLATION,
    PoseMinimalIntervention,
    _check_state,
    pose_error,
    tangent_reference,
)
from compliant.linalg import solve_care
from compliant.manifolds import UNIT_TOL, check_unit_quaternions
from compliant.models import riemannian
from compliant.models.tpgmm import TPGMM

#: The data layout of the full-pose model: [t, x, q, ẋ, ω, f, τ] (``Frame.expand`` names).
POSE_FIELDS = ("t", "x", "quat", "dx", "omega", "f", "torque")
#: The messages of the kernels' status codes.
_ERRORS = {
    2: "positions, quaternions: the product of Eq. 1 is singular for these poses",
    3: "cov: Σ̂ + reg is not positive definite",
    4: "the feed-forward system of Eq. 9 is singular",
    7: "zeta: holds NaN or inf",
}
#: The model's tangent coordinates [t, x, e_R, ẋ, ω, f, τ] in the kernel's order [o, t],
#: o = [x, ẋ, ω, f, τ, e_R] (:mod:`compliant.gains.pose_online_kernel`).
_TANGENT_ORDER = np.r_[1:4, 7:19, 4:7, 0]


class PoseOnlineReference:
    """The online full-pose tick of :func:`pose_frame_reference` +
    :meth:`PoseMinimalIntervention.command` from measured poses, compiled (module docstring).

    Parameters
    ----------
    model : TPGMM
        Fitted with ``manifold=`` R¹ × R³ × S³ × R¹² on :data:`POSE_FIELDS` (D = 20), P frames
        from ``Frame.expand(POSE_FIELDS)`` of the objects' poses.
    mi : PoseMinimalIntervention
        The gain law (its weights, floors, ``feedforward``, ``couple_force`` and
        ``couple_rotation`` as they are when this object is made).
    h : float
        Half-width of the central difference for ζ̄̇ [s].
    rtol, max_iter, refresh_rate
        The warm Riccati iteration's, as for :class:`~compliant.gains.online.OnlineReference`.

    Attributes
    ----------
    last_reference : ndarray, shape (19,) or None
        ζ̄ of the last tick [x̄, q̄, x̄̇, ω̄, f̄, τ̄] (before a rate scales it).
    stats : dict
        ``ticks``; the product's ``product_iterations`` (over all components) and
        ``product_unconverged`` (ticks on which a needed component's product stopped at the
        iteration limit), ``full_passes`` (ticks that stepped every component),
        ``newton_estimates`` (estimates of a component's Newton gain, module notes); the
        Riccati's ``iterations``, ``refreshes`` and cold ``solves`` summed over the blocks.

    Notes
    -----
    The object carries state from tick to tick (the last products and Riccati solutions):
    :meth:`reset` when a new reproduction starts. The first object made in a process compiles
    the kernels (:mod:`compliant.gains.pose_online_kernel`; cached on disk after the first run).
    """

    def __init__(
        self,
        model: TPGMM,
        mi: PoseMinimalIntervention,
        h: float = 1e-3,
        rtol: float = 1e-11,
        max_iter: int = 10,
        refresh_rate: float = 0.03,
    ):
        _check_model(model)
        if not isinstance(mi, PoseMinimalIntervention):
            raise TypeError(f"mi: expected a PoseMinimalIntervention, got {type(mi).__name__}")
        from compliant.gains import online_kernel, pose_online_kernel, pose_tick_kernel

        self._kernel, self._rk, self._arena = pose_online_kernel, online_kernel, pose_tick_kernel
        self._tick = pose_tick_kernel.closed_tick()
        self.model, self.mi = model, mi
        self.h = check_positive("h", h)
        self.rtol = check_positive("rtol", rtol)
        self.max_iter = check_int("max_iter", max_iter)
        if not 0.0 < refresh_rate < 1.0:
            raise ValueError(f"refresh_rate: expected a number in (0, 1), got {refresh_rate!r}")
        self.refresh_rate = float(refresh_rate)
        self._precompute_model()
        self._precompute_blocks()
        self._pack()
        self.last_reference = None

    # ------------------------------------------------------------------------ set up
    def _precompute_model(self) -> None:
        m = self.model
        p, k, _ = m.means_.shape
        self._p, self._k = p, k
        cov = m.covariances_[:, :, _TANGENT_ORDER[:, None], _TANGENT_ORDER[None, :]]
        inv_chol = gaussian.inverse_cholesky(gaussian.cholesky(cov, "covariances"))
        lam = gaussian.symmetrize(np.swapaxes(inv_chol, -1, -2) @ inv_chol)
        with np.errstate(divide="ignore"):
            log_prior = np.log(m.priors_)
        traces = np.trace(cov, axis1=-2, axis2=-1)
        self._model_args = (np.ascontiguousarray(m.means_), np.ascontiguousarray(lam), traces)
        self._model_args += (log_prior,)
        n_tan, n_amb = self._kernel.N_TAN, self._kernel.N_AMB
        self._product_state = (
            np.zeros((p, k, n_amb)),
            np.zeros((p, k, n_tan, n_tan)),
            np.zeros((k, n_amb)),
            np.zeros((k, n_tan, n_tan)),
            np.zeros((k, n_tan)),
            np.zeros(k, dtype=np.int64),  # need
            np.zeros(k, dtype=np.int64),  # candidates
            np.zeros(2, dtype=np.int64),  # the products of a last tick are there; the cycle
            np.zeros((p, 7)),  # the frames' relative poses at the last full pass
            np.zeros(5, dtype=np.int64),  # product ticks, iterations, unconverged, full, Newton
            (
                np.zeros((n_tan, n_tan)),
                np.zeros((n_tan, n_tan)),
                *(np.zeros(n_tan) for _ in range(3)),
                np.zeros((3, 3)),
                np.zeros(3),
                np.zeros(3),
                np.zeros(4),
                np.zeros(4),
            ),
            np.zeros((k, n_tan, 3)),  # each component's Newton columns
            np.zeros(k, dtype=np.int64),  # … and whether they are known
            np.zeros((k, n_tan, n_tan)),  # each component's Λ of its last step
        )
        self._product_state[0][0] = self._model_args[0][0]  # frame 0's factors: its own
        self._product_state[1][0] = lam[0]
        t_out = TANGENT_DIM
        self._gmr_args = (
            np.zeros(1),
            np.zeros((1, k)),
            np.zeros(k),
            np.zeros(k),
            np.zeros((1, k * t_out)),
            np.zeros(k * t_out),
            np.zeros((k, AMBIENT_DIM)),
            np.zeros((k, t_out, t_out)),
            np.zeros((1, AMBIENT_DIM)),
            np.zeros((1, t_out, t_out)),
            np.zeros((p, 7)),
        )
        # The output [x, q, ẋ, ω, f, τ]: Euclidean ambient and tangent columns, the quaternion.
        e_amb = np.r_[0:3, 7:19].astype(np.int64)
        e_tan = np.r_[0:3, 6:18].astype(np.int64)
        self._layout = (e_amb, e_tan, np.array([3], np.int64), np.array([3], np.int64))
        self._ref_settings = (
            self.h,
            riemannian.PRODUCT_TOL,
            float(riemannian.PRODUCT_ITER),
            float(riemannian.MOMENT_ITER),
            riemannian.MOMENT_TOL,
        )
        self._quats = np.zeros((p, 4))
        self._zeta_bar = np.zeros(AMBIENT_DIM)
        self._cov = np.zeros((TANGENT_DIM, TANGENT_DIM))
        self._dzeta = np.zeros(TANGENT_DIM)

    def _precompute_blocks(self) -> None:
        mi = self.mi
        laws, idx, part = law_blocks(mi)
        self._laws = laws
        nb, n, d = len(laws), len(idx[0]), len(part[0])
        g, masks = np.zeros((nb, n)), np.ones((nb, n, n))
        for b, law in enumerate(laws):
            G = law.B @ (1.0 / np.diag(law.R)[:, None] * law.B.T)
            g[b] = np.diag(G)
            if not law.couple_force:
                masks[b, : 2 * d, 2 * d :] = masks[b, 2 * d :, : 2 * d] = 0.0
        self._blocks = (
            np.array(idx, dtype=np.int64),
            np.array(part, dtype=np.int64),
            laws[0].A,
            g,
            np.stack([np.diag(law.reg) for law in laws]),
            masks,
            np.stack([np.asarray(law.r_u, dtype=float) for law in laws]),
        )
        size = n * (n + 1) // 2
        self._riccati_state = (
            np.zeros((nb, n, n)),  # Q
            np.zeros((nb, n, n)),  # S
            np.zeros((nb, _ORDER + 1, n * n)),  # the last solutions
            np.full((nb, _ORDER + 1), np.inf),  # each extrapolation order's score
            np.zeros((nb, _ORDER + 1, n * n)),  # this tick's predictions
            np.zeros((nb, size, size)),  # the Lyapunov operator's LU factors
            np.zeros((nb, size), dtype=np.int64),
            np.zeros((nb, 3), dtype=np.int64),  # ring count, ring head, LU valid
            np.zeros((nb, 5), dtype=np.int64),  # ticks, iterations, refreshes, solves, …
        )
        sym_flat, iu_flat = lyapunov_tables(n)
        self._index = (
            np.zeros(1, dtype=np.int64),
            sym_flat,
            iu_flat,
            _EXTRAPOLATE,
        )
        self._law_settings = (
            self.rtol,
            float(self.max_iter),
            self.refresh_rate**2,
            _SCORE_DECAY,
            float(mi.feedforward),
        )
        self._cold = np.zeros(nb, dtype=np.int64)
        self._cold_status = self._rk.COLD
        self._z, self._zb = np.zeros(TANGENT_DIM), np.zeros(TANGENT_DIM)
        self._buffers = (self._quats, self._zeta_bar, self._cov, self._dzeta, self._z, self._zb)

    def _pack(self) -> None:
        """Every array of the kernels into two buffers (``pose_tick_kernel.ARENA``), and the
        attributes made views of them, so that a tick passes two buffers, not ~70 arrays
        (:mod:`compliant.gains.pose_tick_kernel`)."""
        ps = self._product_state
        flat = [
            *self._model_args,
            *ps[:10],
            *ps[10],
            *ps[11:],
            *self._gmr_args,
            *self._layout,
            *self._buffers,
            *self._blocks,
            *self._riccati_state,
            *self._index,
            self._cold,
        ]
        arena = self._arena.ARENA
        meta = np.zeros((len(arena), 5), dtype=np.int64)
        size = {"f": 0, "i": 0}
        for row, ((name, kind, ndim), a) in enumerate(zip(arena, flat, strict=True)):
            if a.ndim != ndim or a.dtype != (np.float64 if kind == "f" else np.int64):
                raise AssertionError(f"{name}: {a.dtype} {a.shape} does not fit ARENA")
            meta[row, 0] = size[kind]
            meta[row, 1 : 1 + ndim] = a.shape
            size[kind] += a.size
        self._f, self._n = np.zeros(size["f"]), np.zeros(size["i"], dtype=np.int64)
        views = []
        for row, ((_, kind, _), a) in enumerate(zip(arena, flat, strict=True)):
            buf = self._f if kind == "f" else self._n
            view = buf[meta[row, 0] : meta[row, 0] + a.size].reshape(a.shape)
            view[...] = a
            views.append(view)
        self._meta = meta
        it = iter(views)

        def take(n):
            return tuple(next(it) for _ in range(n))

        self._model_args = take(4)
        head, work, tail = take(10), take(10), take(3)
        self._product_state = (*head, work, *tail)
        self._gmr_args, self._layout = take(11), take(4)
        self._buffers, self._blocks = take(6), take(7)
        self._riccati_state, self._index = take(9), take(4)
        (self._cold,) = take(1)
        self._quats, self._zeta_bar, self._cov, self._dzeta, self._z, self._zb = self._buffers
        self._settings = np.array([UNIT_TOL, *self._ref_settings, *self._law_settings])
        self._packed = (self._f, self._n, self._meta, self._settings)  # what a tick passes

    # -------------------------------------------------------------------- queries
    @property
    def stats(self) -> dict:
        """Counts of the ticks, the product's iterations and the Riccati's (module notes)."""
        pc = self._product_state[9]
        rc = self._riccati_state[-1].sum(axis=0)
        rk = self._rk
        return {
            "ticks": int(pc[0]),
            "product_iterations": int(pc[1]),
            "product_unconverged": int(pc[2]),
            "full_passes": int(pc[3]),
            "newton_estimates": int(pc[4]),
            "iterations": int(rc[rk.ITERATIONS]),
            "refreshes": int(rc[rk.REFRESHES]),
            "solves": int(rc[rk.SOLVES]),
        }

    @property
    def S(self):
        """The last tick's Riccati solution(s), (n_blocks, n, n) (a copy): the two 9-state
        blocks [x, ẋ, f] and [e_R, ω, τ], or one of 18 states with ``couple_rotation``."""
        return self._riccati_state[1].copy()

    def reference(self, positions, quaternions, phase: float):
        """ζ̄ (19,), Σ̂ (18, 18) and ζ̄̇ (18,) at ``phase`` [s] for the objects' poses
        ``positions`` (P, 3) [m] and ``quaternions`` (P, 4) (unit, w first, any sign): what
        :func:`pose_frame_reference` gives for their frames, to the product's tolerance."""
        self._reference(*self._check_poses(positions, quaternions), _check_phase(phase))
        return self._zeta_bar.copy(), self._cov.copy(), self._dzeta.copy()

    def _check_poses(self, positions, quaternions):
        positions = _checked("positions", positions, (self._p, 3))
        quaternions = _checked("quaternions", quaternions, (self._p, 4))
        status = self._kernel.check_poses(positions, quaternions, UNIT_TOL, self._quats)
        if status:
            row = status // 16
            if status % 16 == self._kernel.NOT_UNIT_POSE:
                check_unit_quaternions("quaternions", quaternions)  # raises naming the row
            raise ValueError(f"positions, quaternions: pose {row} holds NaN or inf")
        return positions, self._quats

    def _reference(self, positions, quats, phase) -> None:
        status = self._kernel.reference(
            positions,
            quats,
            phase,
            self._model_args,
            self._product_state,
            self._gmr_args,
            self._layout,
            self._ref_settings,
            self._zeta_bar,
            self._cov,
            self._dzeta,
        )
        if status:
            raise ValueError(_ERRORS[status])

    # -------------------------------------------------------------------- command
    def command(self, zeta, positions, quaternions, phase: float, rate: float = 1.0):
        """One tick: u (6,) [m/s², rad/s²] of Eq. 7 for the measured state ``zeta`` (19,)
        [x, q, ẋ, ω, f, τ], the objects' poses ``positions`` (P, 3) [m] and ``quaternions``
        (P, 4) (unit, w first, any sign) read now, and the phase [s].

        Equal to ``mi.command(zeta, *pose_frame_reference(model, A, b, phase, h))`` for the
        frames ``Frame.from_pose(p, R(q)).expand(POSE_FIELDS)``, within the first-order
        tolerance of the module docstring. ``rate`` ρ scales the reference's velocities and
        rates as for :meth:`OnlineReference.command` (ω̄ like x̄̇).
        """
        out = np.empty(6 + AMBIENT_DIM)  # [u, ζ̄]
        # The dispatcher checks the arguments' types (closed_tick), the kernel their shapes and
        # the phase; only a tick that fails those runs the checks here (_finish).
        try:  # (the buffers passed one by one: unpacking self._packed costs ~0.6 µs here)
            status = self._tick(
                zeta,
                positions,
                quaternions,
                phase,
                rate,
                self._f,
                self._n,
                self._meta,
                self._settings,
                out,
            )
        except TypeError:
            status = self._kernel.BAD_ARGUMENTS
        if status:
            self._finish(status, zeta, positions, quaternions, phase, rate, out)
        self.last_reference = out[6:]
        return out[:6]

    def _finish(self, status, zeta, positions, quaternions, phase, rate, out) -> None:
        """A tick the kernel did not finish: with BAD_ARGUMENTS the arguments checked (converted
        to C-contiguous float64 copies, or refused naming the argument) and the tick run again
        on them; then the blocks left cold solved, or the error of the status raised."""
        if status == self._kernel.BAD_ARGUMENTS:
            zeta = np.array(_checked("zeta", zeta, (AMBIENT_DIM,)))
            positions = np.array(_checked("positions", positions, (self._p, 3)))
            quaternions = np.array(_checked("quaternions", quaternions, (self._p, 4)))
            phase, rate = _check_phase(phase), float(rate)
            status = self._tick(zeta, positions, quaternions, phase, rate, *self._packed, out)
        if status == self._cold_status:
            self._solve_cold(float(rate), out[:6])
        elif status:
            self._raise(status, zeta, positions, quaternions)

    def _raise(self, status, zeta, positions, quaternions):
        """The error a tick's status stands for, naming the argument."""
        kern = self._kernel
        if status % 16 in (kern.NONFINITE_POSE, kern.NOT_UNIT_POSE) and status >= 8:
            self._check_poses(positions, quaternions)  # raises naming the pose
        if status == kern.NOT_UNIT_ZETA:
            check_unit_quaternions("zeta (columns 3–6)", zeta[3:7][None])
        raise ValueError(_ERRORS[status])

    def _solve_cold(self, rate, u) -> None:
        """The blocks the warm solve could not answer: S by ``solve_care``, the ring restarted
        from it, the law."""
        rk = self._rk
        Q, S, hist, _, _, _, _, state, counts = self._riccati_state
        idx, part, Amat, g, _, _, r_u = self._blocks
        for b in np.flatnonzero(self._cold):
            law = self._laws[b]
            S[b] = solve_care(law.A, law.B, Q[b], law.R)
            counts[b, rk.SOLVES] += 1
            state[b, rk.LU_VALID] = state[b, rk.RING_COUNT] = 0
            rk.remember(S[b], hist[b], state[b])
            ub = np.empty(part.shape[1])
            i = idx[b]
            status = rk.law(
                S[b],
                self._z[i],
                self._zb[i],
                self._dzeta[i],
                rate,
                Amat,
                g[b],
                bool(self.mi.feedforward),
                r_u[b],
                ub,
            )
            if status:
                raise ValueError(_ERRORS[status])
            u[part[b]] = ub

    def reset(self) -> None:
        """Forget the warm starts (the next tick's products start from the chordal mean and its
        Riccati equations are solved cold)."""
        self._product_state[7][:] = 0
        state, score = self._riccati_state[7], self._riccati_state[3]
        state[:] = 0
        score[:] = np.inf


def law_blocks(mi: PoseMinimalIntervention):
    """The blocks of the full-pose law, each a :class:`MinimalIntervention` on its tangent
    coordinates: ([x, ẋ, f], [e_R, ω, τ]) and commands ([0:3], [3:6]) when
    ``couple_rotation=False``, else the one 18-state law.

    Returns
    -------
    laws : tuple of MinimalIntervention
    idx : list of ndarray
        Each block's indices among the 18 tangent coordinates [x, e_R, ẋ, ω, f, τ].
    part : list of ndarray
        Each block's indices among the 6 commands.
    """
    if mi.couple_rotation:
        return (mi.full,), [np.arange(18)], [np.arange(6)]
    return mi.blocks, [TRANSLATION, ROTATION], [np.arange(3), np.arange(3, 6)]


def pose_law_sensitivity(mi: PoseMinimalIntervention, zeta, zeta_bar, dzeta_bar, S) -> list:
    """:func:`~compliant.gains.online.law_sensitivity` of each block of the full-pose law, in
    the chart at the reference: the first-order error budget of a tick's u, block by block.

    Parameters
    ----------
    mi : PoseMinimalIntervention
    zeta, zeta_bar : array_like, shape (19,)
        The measured state and the reference [x, q, ẋ, ω, f, τ].
    dzeta_bar : array_like, shape (18,)
        ζ̄̇ in the reference's chart.
    S : array_like, shape (n_blocks, n, n)
        Each block's Riccati solution (:attr:`PoseOnlineReference.S`'s layout).

    Returns
    -------
    list of (s_S, s_ref, s_rate)
        Per block (:func:`law_blocks` order): |δu_b| ≤ s_S ‖δS_b‖_F + s_ref ‖δζ̄_b‖ +
        s_rate ‖δζ̄̇_b‖ to first order, ζ̄_b and ζ̄̇_b in the chart (for the rotation, δζ̄'s
        orientation part is log(q̄, q̄ + δ)).
    """
    if not isinstance(mi, PoseMinimalIntervention):
        raise TypeError(f"mi: expected a PoseMinimalIntervention, got {type(mi).__name__}")
    zeta = _check_state("zeta", zeta, ndim=1)
    zeta_bar = _check_state("zeta_bar", zeta_bar, ndim=1)
    dzeta_bar = as_float_array("dzeta_bar", dzeta_bar, shape=(TANGENT_DIM,))
    laws, idx, _ = law_blocks(mi)
    n = len(idx[0])
    S = as_float_array("S", S, shape=(len(laws), n, n))
    z = tangent_reference(zeta)
    z[3:6] = pose_error(zeta, zeta_bar)[3:6]
    zb = tangent_reference(zeta_bar)
    return [
        law_sensitivity(law, S[b], z[i], zb[i], dzeta_bar[i])
        for b, (law, i) in enumerate(zip(laws, idx, strict=True))
    ]


def pose_frame_reference(model: TPGMM, A, b, phase: float, h: float = 1e-3):
    """The uncompiled reference of one full-pose tick for the frames of now: TP-GMM's product
    of Eq. 1 on the manifold, GMR on t at ``phase`` [s], ζ̄̇ by a central difference.

    Parameters
    ----------
    model : TPGMM
        On :data:`POSE_FIELDS` with its manifold (as for :class:`PoseOnlineReference`).
    A, b : array_like, shape (P, 20, 20), (P, 20)
        The frames, e.g. ``Frame.from_pose(p, R).expand(POSE_FIELDS)``.
    phase, h : float
        The phase and the central difference's half-width [s].

    Returns
    -------
    zeta_bar : ndarray, shape (19,)
        [x̄, q̄, x̄̇, ω̄, f̄, τ̄] (q̄ with w ≥ 0).
    cov : ndarray, shape (18, 18)
        Σ̂ in the tangent space at ζ̄.
    dzeta_bar : ndarray, shape (18,)
        [x̄̇, ω̄, central difference of [x̄̇, ω̄, f̄, τ̄] in φ with the frames held], what
        :meth:`PoseMinimalIntervention.command` takes as ``dzeta_bar_t``.
    """
    _check_model(model)
    h = check_positive("h", h)
    phase = _check_phase(phase)
    gmr = model.product(A, b).regress([0], list(range(1, 20)))
    mean, cov = gmr.predict(np.array([[phase], [phase - h], [phase + h]]))
    rates = (mean[2, 7:] - mean[1, 7:]) / (2 * h)
    return mean[0], cov[0], np.concatenate([mean[0, 7:13], rates])


def _check_model(model) -> None:
    if not isinstance(model, TPGMM):
        raise TypeError(f"model: expected a fitted TPGMM, got {type(model).__name__}")
    model._check_fitted()
    M = model.manifold_
    blocks = M.quaternion_blocks
    if (
        model.n_features_in_ != 20
        or len(blocks) != 1
        or blocks[0][0] != slice(4, 8)
        or M.tangent_dim != 19
    ):
        raise ValueError(
            "model: expected a TPGMM on the full pose [t, x, q, ẋ, ω, f, τ] (20 columns, the "
            f"quaternion in columns 4–7; manifold=Product(Euclidean(4), UnitQuaternion(), "
            f"Euclidean(12))), got {model.n_features_in_} columns on {M!r}"
        )
