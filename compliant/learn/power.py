"""Policy learning by Weighting Exploration with the Returns (PoWER; report §3.2).

Kober & Peters, "Policy search for motor primitives in robotics", NIPS 2008 and Machine
Learning 84 (2011) 171–203. The policy parameters ``θ`` (e.g. the DMP weights of Eq. 27–28)
are explored with Gaussian noise ``ε ~ N(0, Σ)``; after each rollout the update is an
EM-like, reward-weighted average of the exploration, over the ``n_best`` best rollouts so far
(importance sampling)::

    θ' = θ + (Σ_j Σ_t W_t^j Q_t^j)⁻¹ (Σ_j Σ_t W_t^j Q_t^j ε_t^j),
    W_t = φ_t φ_tᵀ / (φ_tᵀ Σ φ_t),

with ``Q_t = Σ_{τ≥t} r_τ`` the return-to-go, ``φ_t`` the basis activations of step t and
``ε_t^j = θ_t^j − θ`` measured from the *current* mean (so old rollouts stay usable). When the
exploration is constant over a rollout and no ``φ_t`` are given, ``W_t`` is dropped and the
update simplifies to::

    θ' = θ + Σ_j q_j ε_j / Σ_j q_j,         q_j = (1/T) Σ_t Q_t^j,

the mean return-to-go of rollout j (the return itself for a scalar reward).

**Non-negative returns.** PoWER treats the returns as improper probabilities: they must be
non-negative. The unsafe branch of Eq. 29 is always negative, so the returns are transformed
before they weight anything (``return_transform``; :func:`transform_returns`). Nothing is
clamped: a negative value with ``return_transform="none"`` raises ``ValueError``. The default
``"exp"`` transform is continuous in the returns: two rollouts whose returns differ by rounding
get (almost) the same weight, as two that tie do.
"""

from __future__ import annotations

import numpy as np

from compliant.checks import as_float_array, as_generator, check_choice, check_int, check_positive
from compliant.learn.rewards import return_to_go

TRANSFORMS = ("exp", "shift", "none")


def transform_returns(
    Q, method: str = "exp", beta: float = 10.0, min_spread: float = 1e-3
) -> np.ndarray:
    """Turn returns into the non-negative weights PoWER needs, preserving their order.

    Applied across rollouts (axis 0), separately for every column (time step) of a
    (n_rollouts, T) array of returns-to-go.

    * ``"exp"``: the normalised exponentiation of PI² (Theodorou, Buchli & Schaal, "A
      generalized path integral control approach to reinforcement learning", JMLR 11 (2010)
      3137–3181) with a floor on the normalising spread::

          Q'_i = exp(β (Q_i − max Q) / (max Q − min Q + s₀)),   s₀ = ``min_spread``,

      max and min over the rollouts. Every weight lies in ``(e^−β, 1]``, the best rollout's is
      1, and ``β`` sets the greediness: the best rollout weighs up to ``e^β`` times the worst,
      the full ratio when the spread is large against ``s₀``. Strictly increasing in ``Q_i``,
      so the order is kept; unchanged by adding a constant to the rewards, and by scaling the
      rewards together with ``s₀``.

      Why the floor: without it (PI²'s plain min–max normalisation) the weights jump at ties —
      returns [0, 0] give [1, 1], returns [0, 1e-12] give [e^−β, 1] — so rounding noise, or the
      late columns of a per-step transform where the rollouts' returns-to-go nearly agree, get
      the full greediness. No transform can be both continuous and invariant to scaling the
      rewards (invariance makes the weights of [0, ε] those of [0, 1] for every ε > 0, and
      continuity those of [0, 0]), so continuity needs a scale in return units: ``s₀``,
      differences well below which count as a tie. ``|ΔQ'| ≤ 4β ‖ΔQ‖_∞ / s₀``. A fixed
      temperature (``exp(Q/τ)``) would be continuous too, but its best-to-worst ratio
      ``e^{spread/τ}`` is unbounded: with returns spread far beyond τ, all the weight goes to
      one rollout.
    * ``"shift"``: ``Q' = Q − min Q``. Keeps the order and the differences; the worst rollout
      gets weight 0. Continuous.
    * ``"none"``: the returns as they are; a negative one raises ``ValueError``.

    Parameters
    ----------
    Q : array_like, shape (n_rollouts,) or (n_rollouts, T)
        Returns (any real values for ``"exp"`` and ``"shift"``).
    method : {"exp", "shift", "none"}
    beta : float
        Positive greediness of ``"exp"`` [dimensionless].
    min_spread : float
        ``s₀`` of ``"exp"``, positive [return units]: the spread of the returns below which
        the weights approach equality. The default suits rewards of order 1 (Eq. 29 with
        ``w1 = 1``); scale it with the rewards.

    Returns
    -------
    ndarray, same shape as Q
        Non-negative weights.

    Examples
    --------
    >>> transform_returns([0.0, 0.0]), transform_returns([0.0, 1e-12])
    (array([1., 1.]), array([0.99999999, 1.        ]))
    >>> np.round(transform_returns([0.0, 0.5, 1.0], beta=2.0), 4)
    array([0.1356, 0.3682, 1.    ])
    """
    Q = as_float_array("Q", Q, ndim=(1, 2))
    check_choice("method", method, TRANSFORMS)
    beta = check_positive("beta", beta)
    min_spread = check_positive("min_spread", min_spread)
    if Q.shape[0] == 0:
        raise ValueError("Q: expected at least one rollout, got an empty array")
    if method == "none":
        if np.any(Q < 0):
            where = np.unravel_index(np.argmin(Q), Q.shape)
            raise ValueError(
                f"returns: PoWER needs non-negative returns, got {Q.min():.6g} (rollout "
                f"{where[0]}{', step ' + str(where[1]) if Q.ndim == 2 else ''}); use "
                f"return_transform='exp' or 'shift' for rewards that can be negative "
                f"(e.g. the unsafe branch of Eq. 29)"
            )
        return Q.copy()
    lo = Q.min(axis=0)
    if method == "shift":
        return Q - lo
    hi = Q.max(axis=0)
    return np.exp(beta * (Q - hi) / (hi - lo + min_spread))


class PoWER:
    """PoWER with an ask/tell interface.

    Parameters
    ----------
    theta0 : array_like, shape (n,) or any shape
        Initial policy parameters (e.g. ``dmp.weights_``, (n_dims, n_basis)); :meth:`ask` and
        ``mean_`` keep this shape, the algebra uses ``theta.ravel()`` (row-major).
    sigma : float, array_like (n,) or (n, n)
        Exploration: a standard deviation for every parameter (float or (n,), in the units of
        ``θ``), or a covariance matrix (n, n) (symmetric positive semi-definite).
    n_best : int
        Size of the importance-sampling set: the updates use the ``n_best`` rollouts with the
        highest return seen so far.
    return_transform : {"exp", "shift", "none"}
        How returns become non-negative weights; see :func:`transform_returns`. ``"exp"``
        (default) handles any sign and scale of reward; ``"none"`` is the original PoWER and
        raises ``ValueError`` on a negative return-to-go.
    beta : float
        Greediness of the ``"exp"`` transform.
    min_spread : float
        Floor ``s₀`` of the ``"exp"`` transform's normalising spread [return units]; see
        :func:`transform_returns`.
    adapt_sigma : bool
        After each update, set the exploration to the return-weighted covariance of the
        importance set around the new mean (Kober & Peters 2011), plus ``reg``:
        diagonal when ``sigma`` was given as standard deviations, full otherwise. It shrinks as
        the set converges; ``reg`` keeps a floor.
    reg : float
        Added to the adapted covariance as ``reg · I``, in **variance** units of ``θ``.
    random_state : None, int or numpy.random.Generator
        Seed of the exploration noise; the same seed gives the same run.

    Attributes
    ----------
    mean_ : ndarray, shape of theta0
        Current policy parameters ``θ``.
    covariance_ : ndarray, shape (n, n)
        Current exploration covariance ``Σ``.
    n_rollouts_ : int
        Rollouts told so far.
    returns_ : ndarray, shape (n_rollouts_,)
        Return ``Q_0`` of every rollout told, in order.
    best_return_ : float
        Highest return so far; ``best_theta_`` (shape of theta0) is its parameters.

    Notes
    -----
    :meth:`tell` updates the mean after every rollout, as PoWER does; several :meth:`ask` calls
    before the corresponding :meth:`tell` calls are fine (``ε`` is measured from the mean at
    update time).
    """

    def __init__(
        self,
        theta0,
        sigma,
        n_best: int = 10,
        return_transform: str = "exp",
        beta: float = 10.0,
        adapt_sigma: bool = False,
        reg: float = 0.0,
        random_state=None,
        min_spread: float = 1e-3,
    ):
        theta0 = as_float_array("theta0", theta0)
        if theta0.size == 0:
            raise ValueError("theta0: expected at least one parameter, got an empty array")
        self._shape = theta0.shape
        n = theta0.size
        self.n_params_ = n
        self.n_best = check_int("n_best", n_best)
        self.return_transform = check_choice("return_transform", return_transform, TRANSFORMS)
        self.beta = check_positive("beta", beta)
        self.min_spread = check_positive("min_spread", min_spread)
        self.adapt_sigma = bool(adapt_sigma)
        self.reg = check_positive("reg", reg, allow_zero=True)
        self.random_state = random_state
        self._rng = as_generator(random_state)
        self._mean = theta0.ravel().copy()
        self.covariance_, self._diagonal = _exploration_covariance(sigma, n)
        self._factor = _psd_factor(self.covariance_)
        self._set: list[_Rollout] = []
        self._returns: list[float] = []
        self._uses_features: bool | None = None
        self.best_return_ = -np.inf
        self.best_theta_ = self.mean_

    # ------------------------------------------------------------------ state
    @property
    def mean_(self) -> np.ndarray:
        """Current policy parameters, shape of ``theta0`` (a copy)."""
        return self._mean.reshape(self._shape).copy()

    @property
    def n_rollouts_(self) -> int:
        return len(self._returns)

    @property
    def returns_(self) -> np.ndarray:
        return np.array(self._returns)

    # ------------------------------------------------------------------ ask / tell
    def ask(self) -> np.ndarray:
        """Parameters ``θ + ε``, ``ε ~ N(0, Σ)``, for the next rollout (shape of theta0)."""
        eps = self._factor @ self._rng.standard_normal(self.n_params_)
        return (self._mean + eps).reshape(self._shape)

    def tell(self, theta, rewards, features=None) -> PoWER:
        """Report one rollout and update the policy.

        Parameters
        ----------
        theta : array_like, shape of theta0, or (T, *theta0.shape)
            Parameters the rollout ran with (usually from :meth:`ask`); one set per step
            (per-step exploration ``ε_t``) needs ``features``.
        rewards : float or array_like, shape (T,)
            Per-step rewards ``r_t`` or the rollout's return. ``Q_t = Σ_{τ≥t} r_τ``; a scalar
            return counts as a reward at the last step, so ``Q_t = R`` for every t.
        features : array_like, shape (T, n) or (T, B), optional
            Basis activations ``φ_t`` (e.g. ``dmp.features(t)``) for the weighting
            ``W_t = φ_t φ_tᵀ/(φ_tᵀ Σ φ_t)``. With B columns and ``n = m·B`` parameters the
            same features serve m blocks (one per DMP dimension; ``θ`` row-major
            (m, B)): ``W_t`` is block-diagonal, each block with its own part of ``Σ``. Without
            features the simplified update is used. All rollouts of one optimiser must either
            give features (and the same T) or not.

        Returns
        -------
        self
        """
        entry = self._check_rollout(theta, rewards, features)
        candidate = sorted([*self._set, entry], key=lambda e: -e.ret)[: self.n_best]
        # Compute everything before changing any state, so a refused return leaves it intact.
        mean, cov = self._update(candidate)
        self._set = candidate
        self._uses_features = entry.features is not None
        self._returns.append(entry.ret)
        if entry.ret > self.best_return_:
            self.best_return_ = entry.ret
            theta_mean = entry.theta if entry.theta.ndim == 1 else entry.theta.mean(axis=0)
            self.best_theta_ = theta_mean.reshape(self._shape).copy()
        self._mean = mean
        if cov is not None:
            self.covariance_ = cov
            self._factor = _psd_factor(cov)
        return self

    def _check_rollout(self, theta, rewards, features) -> _Rollout:
        n = self.n_params_
        theta = as_float_array("theta", theta)
        if theta.shape == self._shape:
            theta = theta.ravel().copy()
        elif theta.shape[1:] == self._shape and theta.ndim == len(self._shape) + 1:
            if features is None:
                raise ValueError(
                    f"theta: per-step parameters {theta.shape} need features (T, ...) too"
                )
            theta = theta.reshape(theta.shape[0], n).copy()
        else:
            raise ValueError(
                f"theta: expected shape {self._shape} or (T, *{self._shape}), got {theta.shape}"
            )
        Q = return_to_go(rewards)
        scalar = np.ndim(rewards) == 0
        if features is None:
            if self._uses_features:
                raise ValueError("features: earlier rollouts gave features; give them here too")
            return _Rollout(theta, Q, None, float(Q[0]))
        if self._uses_features is False:
            raise ValueError("features: earlier rollouts gave none; give none here either")
        phi = as_float_array("features", features, ndim=2)
        T, B = phi.shape
        if B == 0 or n % B != 0:
            raise ValueError(
                f"features: expected (T, {n}) or (T, B) with B dividing {n}, got {phi.shape}"
            )
        if scalar:
            Q = np.full(T, Q[0])
        if Q.shape[0] != T:
            raise ValueError(f"rewards: {Q.shape[0]} steps but features have T = {T} rows")
        if theta.ndim == 2 and theta.shape[0] != T:
            raise ValueError(f"theta: {theta.shape[0]} steps but features have T = {T} rows")
        if (
            self._set
            and self._set[0].features is not None
            and self._set[0].features.shape
            != (
                T,
                B,
            )
        ):
            raise ValueError(
                f"features: expected shape {self._set[0].features.shape} like the earlier "
                f"rollouts, got {phi.shape}"
            )
        if np.any(np.einsum("tb,tb->t", phi, phi) == 0):
            raise ValueError("features: a row is all zeros, so W_t = φφᵀ/(φᵀΣφ) is undefined")
        return _Rollout(theta, Q, phi.copy(), float(Q[0]))

    # ------------------------------------------------------------------ the update
    def _update(self, rollouts: list[_Rollout]):
        mean = self._mean
        if rollouts[0].features is None:
            q = np.array([e.Q.mean() for e in rollouts])
            w = self._weights(q)
            eps = np.stack([e.theta for e in rollouts]) - mean
            total = w.sum()
            new_mean = mean + (w @ eps) / total if total > 0 else mean.copy()
        else:
            Qw = self._weights(np.stack([e.Q for e in rollouts]))
            new_mean = mean + self._weighted_step(rollouts, Qw)
            w = Qw.mean(axis=1)
        cov = self._adapted_covariance(rollouts, w, new_mean) if self.adapt_sigma else None
        return new_mean, cov

    def _weights(self, Q: np.ndarray) -> np.ndarray:
        return transform_returns(Q, self.return_transform, self.beta, self.min_spread)

    def _weighted_step(self, rollouts, Qw) -> np.ndarray:
        """``(Σ W Q)⁻¹ Σ W Q ε`` with ``W_t = φφᵀ/(φᵀΣφ)``, block by block."""
        n = self.n_params_
        phi = np.stack([e.features for e in rollouts])  # (k, T, B)
        k, T, B = phi.shape
        flat = phi.reshape(k * T, B)
        step = np.zeros(n)
        for b in range(n // B):
            sl = slice(b * B, (b + 1) * B)
            eps = [e.theta[..., sl] - self._mean[sl] for e in rollouts]
            # φ_tᵀ ε_t for constant (B,) or per-step (T, B) exploration.
            proj = np.stack(
                [
                    p @ e if e.ndim == 1 else np.einsum("tb,tb->t", p, e)
                    for p, e in zip(phi, eps, strict=True)
                ]
            ).ravel()
            # c_t = Q_t / (φ_tᵀ Σ φ_t); A = Σ c_t φ_t φ_tᵀ, rhs = Σ c_t φ_t (φ_tᵀ ε_t).
            c = Qw.ravel() / np.einsum("ib,bc,ic->i", flat, self.covariance_[sl, sl], flat)
            A = flat.T @ (c[:, None] * flat)
            step[sl] = _psd_solve(A, flat.T @ (c * proj))
        return step

    def _adapted_covariance(self, rollouts, w, new_mean):
        total = w.sum()
        if not total > 0:
            return None
        thetas = np.stack([e.theta if e.theta.ndim == 1 else e.theta.mean(0) for e in rollouts])
        dev = thetas - new_mean
        # Diagonal exploration stays diagonal; a full one adapts in full.
        cov = np.diag(w @ dev**2 / total) if self._diagonal else (dev.T * w) @ dev / total
        cov[np.diag_indices_from(cov)] += self.reg
        return cov

    def __repr__(self) -> str:
        return (
            f"PoWER(n_params={self.n_params_}, n_best={self.n_best}, "
            f"return_transform={self.return_transform!r}, n_rollouts={self.n_rollouts_})"
        )


class _Rollout:
    """One told rollout: parameters (n,) or (T, n), returns-to-go (T,), features, return."""

    __slots__ = ("Q", "features", "ret", "theta")

    def __init__(self, theta, Q, features, ret):
        self.theta = theta
        self.Q = Q
        self.features = features
        self.ret = ret


def _exploration_covariance(sigma, n: int) -> tuple[np.ndarray, bool]:
    """``Σ`` (n, n) from a std (scalar or (n,)) or a covariance (n, n); and whether diagonal."""
    sig = as_float_array("sigma", sigma, ndim=(0, 1, 2))
    if sig.ndim < 2:
        std = np.broadcast_to(sig, (n,)) if sig.ndim == 0 else sig
        if std.shape != (n,):
            raise ValueError(
                f"sigma: expected a std (scalar or ({n},)) or a covariance ({n}, {n}), got "
                f"shape {sig.shape}"
            )
        if np.any(std < 0):
            raise ValueError(f"sigma: expected non-negative standard deviations, got {std}")
        return np.diag(std**2), True
    if sig.shape != (n, n):
        raise ValueError(f"sigma: expected a covariance ({n}, {n}), got shape {sig.shape}")
    if np.max(np.abs(sig - sig.T)) > 1e-10 * max(1.0, np.abs(sig).max()):
        raise ValueError("sigma: the covariance is not symmetric")
    if np.linalg.eigvalsh(sig).min() < -1e-10 * max(1.0, np.abs(sig).max()):
        raise ValueError("sigma: the covariance is not positive semi-definite")
    return (sig + sig.T) / 2.0, False


def _psd_factor(cov: np.ndarray) -> np.ndarray:
    """A matrix L with ``L Lᵀ = cov`` for a PSD ``cov`` (Cholesky, else a symmetric root)."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        vals, vecs = np.linalg.eigh(cov)
        return vecs * np.sqrt(np.clip(vals, 0.0, None))


def _psd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least-norm solution of ``A x = b`` for symmetric PSD ``A``.

    Directions no rollout excited (eigenvalues below 1e-12 of the largest) get no update, rather
    than an arbitrary one.
    """
    vals, vecs = np.linalg.eigh((A + A.T) / 2.0)
    top = vals.max(initial=0.0)
    if not top > 0:
        return np.zeros_like(b)
    keep = vals > 1e-12 * top
    coef = (vecs[:, keep].T @ b) / vals[keep]
    return vecs[:, keep] @ coef
