"""Linear parameter-varying dynamical system (LPV-DS) with a parametrised quadratic Lyapunov
function (Figueroa & Billard, "A physically-consistent Bayesian non-parametric mixture model
for dynamical system learning", CoRL 2018).

``ẋ = f(x) = Σ_k γ_k(x) (A_k x + b_k)`` with ``γ_k`` the responsibilities of a GMM over the
positions, ``b_k = −A_k x*``, and every ``A_k`` stable with respect to the same
``V(x) = (x − x*)ᵀ P (x − x*)``:

    ``A_kᵀ P + P A_k ≼ −2ε P``  for every k,

so that ``dV/dt = (x − x*)ᵀ Σ_k γ_k (A_kᵀP + P A_k)(x − x*) ≤ −2ε V``: the target is globally
exponentially stable and ``√V`` (the distance to the target in P's metric) decays at least as
``exp(−ε t)``. SEDS (:mod:`compliant.models.seds`) is the case ``P = I``, whose trajectories
can never move away from the target in Euclidean distance; a P fitted to the demonstrations
lets the system follow demonstrations that retreat on the way.

The fit has the three steps of the paper:

1. **GMM over the positions** (:class:`~compliant.models.GMM`, ``init="kbins"``), K at the
   minimum of the BIC curve K = 1 … ``max_components`` unless given (``k_rule="elbow"`` takes
   its elbow, :func:`~compliant.models.seds.bic_elbow`, the rule of the authors' EM option).
   The physically-consistent Bayesian non-parametric prior of the paper (PC-GMM) is not
   implemented: this is its EM/BIC alternative. Then the authors' covariance dilation (their
   LPV-DS demo's recommended step "dilate the covariance matrices that are too thin", for
   smoother streamlines; ratio 0.25 there for 2-D data): every eigenvalue of each position
   covariance is raised to at least ``min_variance_ratio`` times its largest
   (:func:`dilate_covariances`), so that no Gaussian of the gate is a thin sliver across which
   the schedule switches abruptly. The dilation shapes the gate only: the stiffness map's
   Σ_x^k (report Eq. 16, ``position_covariances_``) stay EM's, the demonstrations' spread.
2. **P from the demonstrations** (the paper's first step, after Khansari-Zadeh & Billard's
   control-Lyapunov estimation): P should make ``V`` decrease along every demonstrated sample,
   i.e. ``ψ_i = (x_i − x*)ᵀ P ẋ_i < 0``. The published objective ``Σ ψ₊² − w ψ₋²`` (``w`` small)
   is **not convex** (the reward ``−w ψ₋²`` is concave in P) and is solved there by a local
   non-linear solver. Here the concave reward is dropped, which leaves a **convex** problem
   with a global optimum found by an interior-point solver (module function :func:`estimate_P`):
   minimise the mean squared positive part of the normalised ``ψ_i / (|x_i − x*| |ẋ_i|)``
   (divided by the Euclidean norms, so that every sample weighs the same whatever its distance
   and speed) plus ``μ |P − I|²_F / d`` (μ = 1e-3, strictly convex: the optimum is unique and
   leans to the isotropic P, SEDS's V, among equally good ones), subject to ``trace P = d``
   (V's scale is arbitrary) and ``P ≽ p_min I`` (a bounded condition number).
3. **A_k by a semidefinite program** (:func:`estimate_A`): minimise the mean squared velocity
   error on the demonstrations subject to the K LMIs above (``cvxpy`` with the open
   interior-point solver Clarabel), ``b_k = −A_k x*`` — for P̂ and two blends of it with I,
   keeping the best fit (:class:`LPVDS`, Notes).

Stability is **checked** after the solve — the eigenvalues of ``A_kᵀP + P A_k`` for every k
(:func:`lyapunov_eigenvalues`) must be negative, and the achieved rate is reported — never
assumed from the solver's status; a failed solve or check raises :class:`LPVDSStabilityError`.
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np

from compliant import gaussian
from compliant.checks import (
    as_float_array,
    as_generator,
    check_choice,
    check_int,
    check_lengths,
    check_positive,
)
from compliant.data.io import load_npz, require, save_npz, saved_info
from compliant.models.gmm import GMM
from compliant.models.guards import (
    check_finite_parameters,
    check_scale,
    check_velocity_directions,
)
from compliant.models.seds import K_RULES, SEDS, _check_target, bic_elbow

_VERSION = 1
#: The solver of both convex programs (open source, interior point, handles the PSD cone).
SOLVER = "CLARABEL"


class LPVDSStabilityError(ValueError):
    """A semidefinite program failed, or its solution is not stable with respect to P."""


# ------------------------------------------------------------------ stability check
def lyapunov_eigenvalues(A, P) -> np.ndarray:
    """Eigenvalues of ``A_kᵀ P + P A_k`` for every k, (K, d), ascending [1/s · P's units].

    All negative ⇔ ``V = (x − x*)ᵀ P (x − x*)`` decreases along ``ẋ = Σ γ_k A_k (x − x*)``
    for any responsibilities γ (P symmetric positive definite)."""
    A = np.asarray(A, dtype=float)
    P = np.asarray(P, dtype=float)
    M = np.swapaxes(A, 1, 2) @ P + P @ A
    return np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2)))


def lyapunov_rate(A, P) -> float:
    """Largest ε [1/s] with ``A_kᵀP + P A_k ≼ −2ε P`` for every k: √V decays at least as
    ``exp(−ε t)``. Negative when some ``A_k`` is not stable with respect to P."""
    A = np.asarray(A, dtype=float)
    L = gaussian.cholesky(gaussian.symmetrize(np.asarray(P, dtype=float)), "P")
    Linv = np.linalg.inv(L)
    # P^{-1/2}-like congruence with L⁻¹: L⁻¹ (AᵀP + PA) L⁻ᵀ has the generalised eigenvalues.
    M = Linv @ (np.swapaxes(A, 1, 2) @ P + P @ A) @ Linv.T
    top = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2))).max()
    return float(-0.5 * top)


def check_stability(A, P, what: str = "LPV-DS") -> np.ndarray:
    """Raise :class:`LPVDSStabilityError` unless every eigenvalue of ``A_kᵀP + P A_k`` is
    negative and P is symmetric positive definite; return the eigenvalues (K, d)."""
    P = np.asarray(P, dtype=float)
    if not np.allclose(P, P.T, rtol=0, atol=1e-12 * max(np.abs(P).max(), 1e-300)):
        raise LPVDSStabilityError(f"{what}: P is not symmetric")
    p_eig = np.linalg.eigvalsh(gaussian.symmetrize(P))
    if not p_eig.min() > 0:
        raise LPVDSStabilityError(
            f"{what}: P is not positive definite (smallest eigenvalue {p_eig.min():.3g})"
        )
    eig = lyapunov_eigenvalues(A, P)
    top = eig.max(axis=1)
    bad = np.flatnonzero(~(top < 0))
    if bad.size:
        raise LPVDSStabilityError(
            f"{what}: A_kᵀP + P A_k is not negative definite for component(s) "
            f"{bad.tolist()[:8]} (largest eigenvalue {top[bad].max():.3g}); the system is not "
            "stable with respect to V = (x − x*)ᵀP(x − x*)"
        )
    return eig


# ------------------------------------------------------------------ convex programs
def estimate_P(U, V, p_min: float = 0.05, mu: float = 1e-3) -> np.ndarray:
    """The Lyapunov matrix P of step 2 (module notes), a convex program.

    Parameters
    ----------
    U : ndarray, shape (N, d)
        Positions relative to the target, ``x − x*`` (any scalar unit: P is scale-free).
    V : ndarray, shape (N, d)
        Velocities at the same samples.
    p_min : float
        Lower bound on P's eigenvalues (trace P = d, so the condition number is at most
        ``(d − (d − 1) p_min) / p_min``); dimensionless.
    mu : float
        Weight of ``|P − I|²_F / d`` (dimensionless, like the mean squared cosine it is
        added to).

    Returns
    -------
    P : ndarray, shape (d, d)
        Symmetric, ``trace P = d``, eigenvalues ≥ ``p_min`` (up to the solver's tolerance).

    Raises
    ------
    LPVDSStabilityError
        When the solver fails.
    """
    import cvxpy as cp

    d = U.shape[1]
    norms = np.linalg.norm(U, axis=1) * np.linalg.norm(V, axis=1)
    ok = norms > 0
    # ψ_i / norm_i = Σ_ab P_ab U_ia V_ib / norm_i: linear in vec(P).
    M = (U[ok, :, None] * V[ok, None, :]).reshape(-1, d * d) / norms[ok, None]
    P = cp.Variable((d, d), symmetric=True)
    psi = M @ cp.vec(P, order="C")
    cost = cp.sum_squares(cp.pos(psi)) / max(len(M), 1) + mu * cp.sum_squares(P - np.eye(d)) / d
    constraints = [cp.trace(P) == d, P >> p_min * np.eye(d)]
    problem = cp.Problem(cp.Minimize(cost), constraints)
    _solve(problem, "the estimation of P")
    value = gaussian.symmetrize(np.asarray(P.value, dtype=float))
    # The solver meets the bound to its tolerance; the bound itself is what V needs.
    w, Q = np.linalg.eigh(value)
    return gaussian.symmetrize((Q * np.maximum(w, 0.5 * p_min)) @ Q.T)


def dilate_covariances(covariances, ratio: float) -> np.ndarray:
    """Raise every eigenvalue of each covariance to at least ``ratio`` times its largest.

    The covariance dilation of Figueroa & Billard's LPV-DS (module notes, step 1): the
    eigenvectors and the largest eigenvalue are kept, so a Gaussian keeps its orientation and
    length and only a thin one is widened.

    Parameters
    ----------
    covariances : ndarray, shape (K, d, d)
        Symmetric positive definite [units²].
    ratio : float
        In [0, 1] (dimensionless); 0 returns the covariances unchanged.

    Returns
    -------
    ndarray, shape (K, d, d)
    """
    w, Q = np.linalg.eigh(gaussian.symmetrize(np.asarray(covariances, dtype=float)))
    w = np.maximum(w, ratio * w[:, -1:])
    return gaussian.symmetrize((Q * w[:, None, :]) @ np.swapaxes(Q, 1, 2))


def estimate_A(G, V, P, eps: float, ridge: float = 1e-6) -> np.ndarray:
    """The A_k of step 3 (module notes): a semidefinite program.

    Parameters
    ----------
    G : ndarray, shape (N, K·d)
        ``G[i, k·d + j] = γ_k(x_i) (x_i − x*)_j``, so that ``f(x_i) = G[i] @ W`` with
        ``W[k·d + j, :] = A_k[:, j]``.
    V : ndarray, shape (N, d)
        Demonstrated velocities.
    P : ndarray, shape (d, d)
        The Lyapunov matrix.
    eps : float
        Stability margin ε [1/s in the units of G and V]: ``A_kᵀP + P A_k ≼ −2ε P``.
    ridge : float
        ``ridge · |W|²_F`` is added to the mean squared error (velocity units²/position
        units², relative to the data's scale): keeps a component that gates few samples
        determined.

    Returns
    -------
    A : ndarray, shape (K, d, d)

    Raises
    ------
    LPVDSStabilityError
        When the solver fails.
    """
    return _estimate_A_reduced(*_reduce(G, V), len(G), P, eps, ridge)


def _reduce(G, V):
    """``R, QᵀV`` of ``G = QR``: ``|G W − V|² = |R W − QᵀV|² + const``, so the program sees K·d
    rows, not N (computed once for every P tried)."""
    Q, R = np.linalg.qr(G)
    return R, Q.T @ V


def _estimate_A_reduced(R, C, n, P, eps, ridge=1e-6):
    import cvxpy as cp

    kd, d = C.shape
    k = kd // d
    W = cp.Variable((kd, d))
    cost = cp.sum_squares(R @ W - C) / n + ridge * cp.sum_squares(W)
    constraints = []
    for j in range(k):
        A = W[j * d : (j + 1) * d, :].T
        S = A.T @ P + P @ A
        constraints.append(0.5 * (S + S.T) << -2.0 * eps * P)
    problem = cp.Problem(cp.Minimize(cost), constraints)
    _solve(problem, "the semidefinite program for the A_k")
    Wv = np.asarray(W.value, dtype=float)
    return np.swapaxes(Wv.reshape(k, d, d), 1, 2)


#: The Lyapunov matrices tried, ``(1 − α) I + α P̂`` for these α (see :class:`LPVDS`, Notes).
P_BLENDS = (1.0, 0.5, 0.0)


def _best_lyapunov(G, V, P_hat, eps):
    """The ``(α, P, A)`` of :data:`P_BLENDS` whose A_k (:func:`estimate_A`) fit the velocities
    best (mean squared error); the first (α = 1, the estimated P) wins ties."""
    d = P_hat.shape[0]
    R, C = _reduce(G, V)
    best = None
    for alpha in P_BLENDS:
        P = (1.0 - alpha) * np.eye(d) + alpha * P_hat
        A = _estimate_A_reduced(R, C, len(G), P, eps)
        W = np.swapaxes(A, 1, 2).reshape(-1, d)
        err = float(np.mean((G @ W - V) ** 2))
        if best is None or err < best[0]:
            best = (err, alpha, P, A)
    return best[1], best[2], best[3]


def _solve(problem, what: str) -> None:
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "inaccurate" is judged below
            problem.solve(solver=SOLVER)
    except cp.error.SolverError as exc:
        raise LPVDSStabilityError(f"LPV-DS fit failed: {what}: the solver failed ({exc})") from exc
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise LPVDSStabilityError(
            f"LPV-DS fit failed: {what} ended {problem.status!r}; check the demonstrations "
            "(positions, velocities and target)"
        )
    for v in problem.variables():
        if v.value is None or not np.all(np.isfinite(v.value)):
            raise LPVDSStabilityError(f"LPV-DS fit failed: {what} gave no finite solution")


# ------------------------------------------------------------------------ the model
class LPVDS:
    """LPV-DS: a GMM-scheduled linear DS, globally stable with respect to a learned quadratic
    Lyapunov function (module notes; Figueroa & Billard 2018).

    Parameters
    ----------
    n_components : int or "auto"
        Number of Gaussians K; ``"auto"`` (default): read off the BIC curve of the position
        GMM over K = 1 … ``max_components`` by ``k_rule``.
    target : array_like, shape (d,), optional
        The attractor x* [position units]. ``None``: the mean of the demonstrations' ends
        (each must end near it).
    eps : float
        Stability margin ε [1/s]: ``A_kᵀP + P A_k ≼ −2ε P``.
    reg : float
        Added as ``reg · I`` to every position covariance [position units²].
    p_min : float
        Smallest eigenvalue of P, whose trace is d (dimensionless; see :func:`estimate_P`).
    min_variance_ratio : float
        Each position covariance's eigenvalues are raised to at least this fraction of its
        largest after EM (:func:`dilate_covariances`; dimensionless, in [0, 1], 0 = none; the
        authors' 2-D value 0.25 by default).
    max_components : int
        Largest K of the BIC curve for ``n_components="auto"``.
    k_rule : {"minimum", "elbow"}
        How ``"auto"`` reads K off the BIC curve: at its minimum (default, Notes) or at its
        elbow (:func:`~compliant.models.seds.bic_elbow`, the rule of the published SEDS
        evaluation and of the authors' EM option).
    random_state : None, int or numpy.random.Generator
        Seed of the GMM's EM (its ``kbins`` initialisation is deterministic).

    Attributes
    ----------
    priors_ : ndarray, shape (K,)
    means_ : ndarray, shape (K, d)
        Position means of the GMM [position units].
    covariances_ : ndarray, shape (K, d, d)
        Position covariances of the gate of f [position units²], dilated
        (``min_variance_ratio``).
    position_covariances_ : ndarray, shape (K, d, d)
        The Σ_x^k of Eq. 16 (:meth:`position_covariance`, the stiffness map's input), as SEDS
        names them: EM's covariances before the dilation [position units²].
    A_ : ndarray, shape (K, d, d)
        [1/s].
    b_ : ndarray, shape (K, d)
        ``−A_k x*`` [velocity units].
    P_ : ndarray, shape (d, d)
        Symmetric positive definite, trace d (dimensionless: V = (x − x*)ᵀP(x − x*)
        [position units²]).
    P_estimated_ : ndarray, shape (d, d)
        P̂ of step 2 (:func:`estimate_P`).
    p_blend_ : float
        The α of ``P_ = (1 − α) I + α P̂`` (Notes).
    target_ : ndarray, shape (d,)
    lyapunov_eigenvalues_ : ndarray, shape (K, d)
        Eigenvalues of ``A_kᵀP + P A_k`` [1/s], all negative (checked).
    stability_rate_ : float
        Achieved ε [1/s] (:func:`lyapunov_rate`), ≥ ``eps`` up to the solver's tolerance.
    speed_scale_ : float
        RMS demonstrated speed [velocity units] (the default stopping speed of
        :meth:`simulate`).
    bic_ : ndarray or None
        The BIC curve K = 1, 2, … when K was chosen by it.
    fit_time_ : float
        Wall-clock time of :meth:`fit`, K selection included [s].

    Notes
    -----
    *K.* The BIC minimum is the criterion itself; its elbow (the published SEDS protocol) is a
    heuristic for fewer components, which SEDS needs because its non-convex fit grows harder
    with K. Here the gate is fixed before two convex programs, so more components cost only a
    larger SDP, and BIC's penalty is what guards against over-fitting. On LASA (26 shapes,
    4 training demonstrations of 500 samples) the BIC still falls at K = 15 on most shapes,
    so the minimum is mostly the cap ``max_components`` — the authors' ``maxK = 15``. There
    (``bench lasa --model both``, 1 repetition, seed 0) the minimum with the dilation is below
    the SEDS of the published protocol on all five means (velocity RMSE train / test 3.26 /
    4.86 against 3.83 / 7.21 mm/s, ė test 0.068 against 0.099, DTWD train / test 1461 / 2035
    against 2798 / 3560 mm); the elbow (RMSE train 4.98 mm/s) or no dilation (DTWD train
    2843 mm) misses one.

    *The Lyapunov matrix used.* Step 2's P̂ is convex to find but blind to what the A_k can
    then fit; the A-step is therefore solved for ``P = (1 − α) I + α P̂`` with α in
    :data:`P_BLENDS` (P̂ itself, the midpoint, and SEDS's isotropic V) and the P whose A_k fit
    the demonstrated velocities best is kept (``p_blend_`` records α). Every candidate is
    symmetric positive definite with trace d, so the guarantee and the check are the same
    for all three; this selection is ours, not the paper's (which uses P̂).

    *Units.* The programs run on ``u = (x − x*)/s_x`` and ``v = ẋ/s_v`` with the scalars
    ``s_x = RMS|x − x*|/√d`` and ``s_v = RMS|ẋ|/√d``: a scalar scaling maps A to
    ``A s_x / s_v``, keeps P and the LMIs, and ε is converted accordingly.
    """

    def __init__(
        self,
        n_components="auto",
        target=None,
        eps: float = 1e-2,
        reg: float = 1e-6,
        p_min: float = 0.05,
        min_variance_ratio: float = 0.25,
        max_components: int = 15,
        k_rule: str = "minimum",
        random_state=0,
    ):
        self.n_components = n_components
        self.target = target
        self.eps = eps
        self.reg = reg
        self.p_min = p_min
        self.min_variance_ratio = min_variance_ratio
        self.max_components = max_components
        self.k_rule = k_rule
        self.random_state = random_state

    # ---------------------------------------------------------------------- fitting
    def fit(self, X, dX, lengths=None) -> LPVDS:
        """Fit to demonstrated positions and velocities.

        Parameters
        ----------
        X : array_like, shape (N, d)
            Positions of all demonstrations, stacked in time order [position units].
        dX : array_like, shape (N, d)
            Velocities at the same samples [position units / s].
        lengths : array_like of int, optional
            Samples per demonstration (sums to N); ``None`` is one demonstration.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            For mismatched shapes, values beyond 1e150, no motion, velocities that point
            against the motion of their positions, a target the demonstrations do not end at,
            more components than the data support, or bad hyper-parameters (naming them).
        LPVDSStabilityError
            (a ValueError) when a convex program fails or its solution fails the stability
            check.
        """
        start = time.perf_counter()
        X = as_float_array("X", X, ndim=2)
        n, d = X.shape
        dX = as_float_array("dX", dX, ndim=2)
        if dX.shape != X.shape:
            raise ValueError(f"dX: expected shape {X.shape} like X, got {dX.shape}")
        lengths = check_lengths(lengths, n)
        eps = check_positive("eps", self.eps)
        reg = check_positive("reg", self.reg, allow_zero=True)
        p_min = check_positive("p_min", self.p_min)
        if not p_min < 1:
            raise ValueError(f"p_min: expected a value in (0, 1) (trace P = d), got {p_min!r}")
        ratio = check_positive("min_variance_ratio", self.min_variance_ratio, allow_zero=True)
        if not ratio <= 1:
            raise ValueError(f"min_variance_ratio: expected a value in [0, 1], got {ratio!r}")
        top = check_int("max_components", self.max_components)
        check_choice("k_rule", self.k_rule, K_RULES)
        k = self._requested_components()
        rng = as_generator(self.random_state)
        check_scale("X", X)
        check_scale("dX", dX)
        limit = _max_components(d, lengths)
        if limit == 0:
            raise ValueError(
                f"X: {n} samples are too few for LPV-DS in {d}-D: one component has "
                f"{_n_free_per_component(d)} parameters; expected longer demonstrations"
            )
        if k != "auto" and k > limit:
            raise ValueError(
                f"n_components: {k} components need more data than the {n} samples "
                f"(lengths {lengths.tolist()[:8]}) give; at most {limit}"
            )
        speed = np.linalg.norm(dX, axis=1)
        if not np.any(speed > 0):
            raise ValueError("dX: all velocities are zero; LPV-DS needs demonstrated motion")
        target = _check_target(self.target, X, lengths)
        # Its errors (velocities against the motion) hold for any DS; its warning (moving
        # away from the target) is what LPV-DS is for, so it is not repeated here.
        check_velocity_directions(X, dX, lengths, target)
        U = X - target
        s_x = float(np.sqrt(np.mean(np.sum(U**2, axis=1)) / d))
        if s_x == 0.0:
            raise ValueError("X: every sample lies on the target; LPV-DS needs demonstrated motion")
        s_v = float(np.sqrt(np.mean(speed**2) / d))
        U, Vn = U / s_x, dX / s_v

        gmm, self.bic_ = self._fit_gate(
            U, lengths, k, min(top, limit), reg / s_x**2, rng, self.k_rule
        )
        spread = gmm.covariances_ * s_x**2
        gmm = GMM.from_params(gmm.priors_, gmm.means_, dilate_covariances(gmm.covariances_, ratio))
        self.P_estimated_ = estimate_P(U, Vn, p_min=p_min)
        check_stability(np.zeros((0, d, d)), self.P_estimated_, "LPV-DS fit")  # P itself
        h = gaussian.Gate(gmm.priors_, gmm.means_, gmm.covariances_).responsibilities(U)
        G = (h[:, :, None] * U[:, None, :]).reshape(n, -1)
        self.p_blend_, P, A = _best_lyapunov(G, Vn, self.P_estimated_, eps * s_x / s_v)
        A = A * (s_v / s_x)
        check_finite_parameters("LPV-DS fit", A=A, P=P, covariances=gmm.covariances_)
        self._set_params(
            gmm.priors_, target + s_x * gmm.means_, gmm.covariances_ * s_x**2, A, P, target, spread
        )
        self.speed_scale_ = float(np.sqrt(np.mean(speed**2)))
        self.lengths_ = lengths
        self.fit_time_ = time.perf_counter() - start
        return self

    def _requested_components(self):
        if isinstance(self.n_components, str):
            if self.n_components != "auto":
                raise ValueError(
                    f"n_components: expected an integer ≥ 1 or 'auto', got {self.n_components!r}"
                )
            return "auto"
        return check_int("n_components", self.n_components)

    @staticmethod
    def _fit_gate(U, lengths, k, top, reg, rng, rule):
        """The position GMM of step 1 and, for K = "auto", its BIC curve."""
        if k != "auto":
            return GMM(n_components=k, reg=reg, init="kbins", random_state=rng).fit(
                U, lengths
            ), None
        fits, bic = [], np.empty(top)
        for j in range(1, top + 1):
            g = GMM(n_components=j, reg=reg, init="kbins", random_state=rng).fit(U, lengths)
            fits.append(g)
            bic[j - 1] = g.bic(U)
        best = bic_elbow(bic)[0] if rule == "elbow" else int(np.argmin(bic)) + 1
        return fits[best - 1], bic

    def _set_params(self, priors, means, covariances, A, P, target, position_covariances=None):
        k, d = means.shape
        self.priors_ = np.asarray(priors, dtype=float)
        self.means_ = np.asarray(means, dtype=float)
        self.covariances_ = gaussian.symmetrize(np.asarray(covariances, dtype=float))
        spread = covariances if position_covariances is None else position_covariances
        self.position_covariances_ = gaussian.symmetrize(np.asarray(spread, dtype=float))
        self.A_ = np.asarray(A, dtype=float)
        self.P_ = gaussian.symmetrize(np.asarray(P, dtype=float))
        self.target_ = np.asarray(target, dtype=float)
        self.b_ = -np.einsum("kij,j->ki", self.A_, self.target_)
        self.lyapunov_eigenvalues_ = check_stability(self.A_, self.P_, "LPV-DS fit")
        self.stability_rate_ = lyapunov_rate(self.A_, self.P_)
        self.n_features_in_ = d
        self._gate = gaussian.Gate(self.priors_, self.means_, self.covariances_, "covariances")
        self._A2 = np.swapaxes(self.A_, 1, 2).reshape(k * d, d)

    # ---------------------------------------------------------------------- queries
    def _check_fitted(self):
        if not hasattr(self, "A_"):
            raise ValueError("this LPVDS is not fitted; call fit() first")

    def _check_X(self, X, name="X"):
        self._check_fitted()
        return as_float_array(name, X, ndim=2, shape=(None, self.n_features_in_))

    def _velocity(self, X):
        h = self._gate.responsibilities(X)
        U = X - self.target_
        return (h[:, :, None] * U[:, None, :]).reshape(len(U), -1) @ self._A2

    def predict(self, X) -> np.ndarray:
        """Velocity ``f(x)`` (N, d) [velocity units] at positions X (N, d)."""
        return self._velocity(self._check_X(X))

    def responsibilities(self, X) -> np.ndarray:
        """``γ_k(x)``, (N, K); rows sum to one, finite far from every component."""
        return self._gate.responsibilities(self._check_X(X))

    def lyapunov(self, X) -> np.ndarray:
        """``V(x) = (x − x*)ᵀ P (x − x*)``, (N,) [position units²]."""
        U = self._check_X(X) - self.target_
        return np.einsum("ni,ij,nj->n", U, self.P_, U)

    def lyapunov_derivative(self, X) -> np.ndarray:
        """``dV/dt = 2 (x − x*)ᵀ P f(x)``, (N,) [position units²/s]; negative off the target."""
        X = self._check_X(X)
        U = X - self.target_
        return 2.0 * np.einsum("ni,ij,nj->n", U, self.P_, self._velocity(X))

    def position_covariance(self, X) -> np.ndarray:
        """``Σ̂_x = Σ_k γ_k(x)² Σ_x^k`` (report Eq. 16), (N, d, d) [position units²]: the
        input of the stiffness map (Eq. 17–20), as for SEDS."""
        h = self._gate.responsibilities(self._check_X(X))
        k, d = self.A_.shape[:2]
        return ((h * h) @ self.position_covariances_.reshape(k, -1)).reshape(-1, d, d)

    #: Explicit Euler from M starts, exactly :meth:`SEDS.simulate` on this model's f.
    simulate = SEDS.simulate

    def n_parameters(self) -> int:
        """Free parameters: (K−1) priors, K·d means, K·d(d+1)/2 covariances, K·d² for A,
        d(d+1)/2 − 1 for P (trace fixed)."""
        self._check_fitted()
        k, d = self.A_.shape[:2]
        return (k - 1) + k * _n_free_per_component(d) + d * (d + 1) // 2 - 1

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike, info: dict | None = None):
        """Write the model to ``path`` (.npz, atomic, no pickle); ``info`` is kept as JSON.

        A model with non-finite parameters is refused (``ValueError``), nothing written."""
        self._check_fitted()
        check_finite_parameters(
            "path", priors=self.priors_, A=self.A_, P=self.P_, covariances=self.covariances_
        )
        save_npz(
            path,
            "LPVDS",
            _VERSION,
            {
                "priors": self.priors_,
                "means": self.means_,
                "covariances": self.covariances_,
                "position_covariances": self.position_covariances_,
                "A": self.A_,
                "P": self.P_,
                "target": self.target_,
                "speed_scale": np.array(self.speed_scale_),
            },
            {
                "eps": float(self.eps),
                "reg": float(self.reg),
                "p_min": float(self.p_min),
                "min_variance_ratio": float(self.min_variance_ratio),
                "info": dict(info or {}),
            },
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> LPVDS:
        """Read a model written by :meth:`save`; a damaged or unstable one raises ValueError."""
        arrays, meta = load_npz(path, kind="LPVDS", max_version=_VERSION)
        names = ("priors", "means", "covariances", "A", "P", "target", "speed_scale")
        ranks = (1, 2, 3, 3, 2, 1, 0)
        pri, mu, cov, A, P, target, speed = (
            require(arrays, n, path, ndim=r) for n, r in zip(names, ranks, strict=True)
        )
        try:
            k, d = pri.shape[0], target.shape[0]
            for name, arr, shape in [
                ("priors", pri, (k,)),
                ("means", mu, (k, d)),
                ("covariances", cov, (k, d, d)),
                ("A", A, (k, d, d)),
                ("P", P, (d, d)),
            ]:
                if arr.shape != shape:
                    raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
            if np.any(pri < 0) or abs(pri.sum() - 1.0) > 1e-8:
                raise ValueError("priors are not on the simplex")
            if not float(speed) > 0:
                raise ValueError(f"speed_scale is {float(speed)!r}, expected > 0")
            gaussian.cholesky(gaussian.symmetrize(cov), "covariances")
            # Files written before the dilation have one set: the gate's is Eq. 16's.
            spread = arrays.get("position_covariances", cov)
            if np.shape(spread) != (k, d, d):
                raise ValueError(
                    f"position_covariances has shape {np.shape(spread)}, expected {(k, d, d)}"
                )
            gaussian.cholesky(gaussian.symmetrize(spread), "position_covariances")
            ds = cls(
                n_components=k,
                eps=float(meta.get("eps", 1e-2)),
                reg=float(meta.get("reg", 1e-6)),
                p_min=float(meta.get("p_min", 0.05)),
                min_variance_ratio=float(meta.get("min_variance_ratio", 0.0)),
            )
            ds._set_params(pri, mu, cov, A, P, target, spread)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"path: {str(path)!r} holds invalid LPV-DS parameters ({exc})"
            ) from exc
        ds.speed_scale_ = float(speed)
        ds.info = saved_info(meta, path)
        return ds

    def __repr__(self) -> str:
        fitted = f", K={len(self.priors_)}, d={self.n_features_in_}" if hasattr(self, "A_") else ""
        return f"LPVDS(n_components={self.n_components!r}{fitted})"


def _n_free_per_component(d: int) -> int:
    """μ (d), Σ (d(d+1)/2), A (d²)."""
    return d + d * (d + 1) // 2 + d * d


def _max_components(d: int, lengths: np.ndarray) -> int:
    """The most components the data support: the parameters at most the samples, and K at most
    the shortest demonstration (``kbins`` cuts every demonstration into K pieces)."""
    return min(int(lengths.sum()) // _n_free_per_component(d), int(lengths.min()))
