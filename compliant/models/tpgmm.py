"""Task-parameterized Gaussian mixture model (report §1.1, Eq. 1).

Calinon, S. (2016). A tutorial on task-parameterized movement learning and retrieval.
Intelligent Service Robotics 9(1), 1–29. Equations 2–5 there are the EM and the product used here.
"""

from __future__ import annotations

import os

import numpy as np

from compliant import gaussian
from compliant.checks import (
    as_float_array,
    as_generator,
    check_lengths,
)
from compliant.data.io import load_npz, require, saved_info, saved_reg
from compliant.manifolds import Product, as_product
from compliant.models import riemannian
from compliant.models.em import (
    MANIFOLD_VERSION,
    check_hyper_parameters,
    check_manifold,
    loaded_manifold,
    run_em,
    save_mixture,
)
from compliant.models.gmm import GMM
from compliant.models.guards import check_finite_parameters, check_scale
from compliant.models.initialization import initial_labels

_VERSION = 1
"""Euclidean models; manifold models are written as version 2 (``MANIFOLD_VERSION``)."""
MAX_CONDITION = 1e12
"""Frame matrices A with a 1-norm condition number above this are refused as singular."""


class TPGMM:
    """Gaussian mixture whose components are observed from P reference frames at once.

    Each component k has a prior π_k, shared by all frames, and in every frame j a mean μ_k^(j)
    and covariance Σ_k^(j) of the data expressed in that frame, X^(j) = A_j⁻¹(x − b_j).

    Parameters
    ----------
    n_components : int
        Number of components K.
    reg : float
        ``reg * I`` added to every local covariance, in the data's **variance** units.
    init : {"kbins", "kmeans", "random"}
        Initial assignment computed once on the local data of all frames stacked side by side,
        (N, P·D), so that component k starts as the same samples in every frame.
    max_iter : int
    tol : float
        EM stops when the mean log-likelihood per sample changes by less than this [nats]
        between iterations (1e-4 as in Calinon's PbDlib; scikit-learn uses 1e-3).
    random_state : None, int or numpy.random.Generator
    manifold : Euclidean, UnitQuaternion, Product or None
        What the D columns are (as for :class:`~compliant.models.gmm.GMM`); None or an
        all-Euclidean one fits exactly as without it.

    Attributes
    ----------
    priors_ : ndarray, shape (K,)
    means_ : ndarray, shape (P, K, D)
        On the manifold (unit quaternion blocks, w ≥ 0).
    covariances_ : ndarray, shape (P, K, D, D), or (P, K, t, t) on a manifold
        In the tangent space at each local mean.
    manifold_ : Product
    log_likelihood_history_ : ndarray, shape (n_iter_,)
    converged_ : bool
    n_iter_ : int

    Notes
    -----
    The E-step weighs sample n for component k by ``π_k Π_j N(X_n^(j) | μ_k^(j), Σ_k^(j))``: the
    prior enters **once per sample**, not once per frame (Calinon 2016, Eq. 2). Multiplying it in
    every frame, as some implementations do, raises the priors to the P-th power.

    On a manifold the frames act on each block as ``Frame.expand`` builds them: positions,
    velocities and forces by A and b, a quaternion block by L(q_R) (q ↦ q_R ⊗ q, b = 0 there;
    anything else is refused). The local data are ``A⁻¹(x − b)`` (the quaternion block
    L(q_R)ᵀ q = q_R* ⊗ q), each frame's Gaussians are fitted in the tangent spaces at their
    means with the shared responsibilities (as :class:`~compliant.models.gmm.GMM` on a
    manifold; kmeans runs on every frame's tangent coordinates at its Fréchet mean, side by
    side), and :meth:`product` solves Eq. 1 on the manifold (:func:`riemannian.product`:
    iterated in the tangent space at the estimate until the step is below 1e-10 rad / data
    units). A frame's tangent action on a quaternion block is the rotation R of q_R: the
    log map of base-frame rotation vectors rotates by R.
    """

    def __init__(
        self,
        n_components: int = 6,
        reg: float = 1e-6,
        init: str = "kbins",
        max_iter: int = 100,
        tol: float = 1e-4,
        random_state=None,
        manifold=None,
    ):
        self.n_components = n_components
        self.reg = reg
        self.init = init
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state
        self.manifold = manifold

    # ---------------------------------------------------------------------- fitting
    def fit(self, X, A, b, lengths=None) -> TPGMM:
        """Fit by EM on the data seen from every frame.

        Parameters
        ----------
        X : array_like, shape (N, D)
            Samples in the global frame.
        A : array_like, shape (N, P, D, D) or (P, D, D)
            Frame matrices per sample, or constant over all samples.
        b : array_like, shape (N, P, D) or (P, D)
            Frame origins per sample, or constant.
        lengths : array_like of int, optional
            Samples per demonstration (for ``init="kbins"``); must sum to N.

        Returns
        -------
        self
        """
        X = as_float_array("X", X, ndim=2)
        check_scale("X", X)
        n, d = X.shape
        k, reg, max_iter, tol = check_hyper_parameters(self, n)
        lengths = check_lengths(lengths, n)
        M = check_manifold(self.manifold, d)
        if M is not None:
            X = M.check_points("X", X)
        A, b = _check_frames(A, b, d, n)
        check_scale("b", b)
        if M is not None:
            riemannian.check_frames(M, A, b)
        local = self._local(X, A, b, M)  # (P, N, D)
        p = local.shape[0]
        rng = as_generator(self.random_state)

        if M is None:
            stacked = np.concatenate(list(local), axis=1)
            resp = np.eye(k)[initial_labels(self.init, stacked, lengths, k, rng)]
            bases = [gaussian.scatter_basis(x) for x in local]
            m_step = lambda r: self._m_step(bases, r, reg)  # noqa: E731
        else:
            charts = local
            if self.init == "kmeans":
                charts = [riemannian.tangent_coordinates(M, x) for x in local]
            stacked = np.concatenate(list(charts), axis=1)
            resp = np.eye(k)[initial_labels(self.init, stacked, lengths, k, rng)]
            m_step = lambda r: self._tangent_m_step(M, local, r, reg)  # noqa: E731
        history, self.converged_ = run_em(
            m_step,
            lambda: self._log_weights(local),
            resp,
            max_iter,
            tol,
        )
        self.n_iter_ = len(history)
        self.log_likelihood_history_ = history
        self.n_frames_ = p
        check_finite_parameters(
            "TPGMM fit",
            priors=self.priors_,
            means=self.means_,
            covariances=self.covariances_,
            log_likelihood=history,
        )
        return self

    def _m_step(self, bases, resp, reg):
        moments = [gaussian.weighted_moments(basis, resp, reg) for basis in bases]
        nk = moments[0][0]
        self._set_params(
            nk / nk.sum(), np.stack([m[1] for m in moments]), np.stack([m[2] for m in moments])
        )

    def _tangent_m_step(self, M, local, resp, reg):
        start = self.means_ if hasattr(self, "means_") and self._riemannian else None
        moments = [
            riemannian.tangent_moments(M, x, resp, None if start is None else start[j], reg)
            for j, x in enumerate(local)
        ]
        nk = moments[0][0]
        self._set_params(
            nk / nk.sum(),
            np.stack([m[1] for m in moments]),
            np.stack([m[2] for m in moments]),
            M,
        )

    def _set_params(self, priors, means, covariances, manifold: Product | None = None):
        self.priors_ = priors
        self.means_ = means
        self.covariances_ = gaussian.symmetrize(covariances)
        self._riemannian = manifold is not None and not manifold.is_euclidean
        if self._riemannian:
            factors = [riemannian.covariance_factors(c) for c in self.covariances_]
            self.manifold_ = manifold
        else:
            factors = [
                gaussian.precompute(m, c)
                for m, c in zip(self.means_, self.covariances_, strict=True)
            ]
            self.manifold_ = as_product(None, means.shape[-1])
        self._inv_chol = np.stack([f[0] for f in factors])
        self._log_norm = np.stack([f[1] for f in factors])
        with np.errstate(divide="ignore"):
            self._log_priors = np.log(priors)
        self.n_frames_, _, self.n_features_in_ = means.shape

    @staticmethod
    def _local(X, A, b, M: Product | None) -> np.ndarray:
        """The data seen from every frame (P, N, D); quaternion blocks renormalised."""
        local = to_local(X, A, b)
        return local if M is None else M.project(local)

    def local_data(self, X, A, b) -> np.ndarray:
        """``A_j⁻¹(x − b_j)`` for checked frames A (N, P, D, D), b (N, P, D): (P, N, D) (the
        quaternion blocks q_R* ⊗ q)."""
        return self._local(X, A, b, self.manifold_ if self._riemannian else None)

    def frame_log_densities(self, local) -> np.ndarray:
        """``Σ_j log N(X^(j) | μ_k^(j), Σ_k^(j))`` (N, K): the frames' product, no prior."""
        total = 0
        for j, x in enumerate(local):
            if self._riemannian:
                total = total + riemannian.log_density(
                    self.manifold_, x, self.means_[j], self._inv_chol[j], self._log_norm[j]
                )
            else:
                total = total + gaussian.log_density(
                    x, self.means_[j], self._inv_chol[j], self._log_norm[j]
                )
        return total

    def _log_weights(self, local):
        # Component-major memory (see gaussian.log_density), seen as (N, K).
        log_w = np.repeat(self._log_priors[:, None], local.shape[1], axis=1).T
        for j, x in enumerate(local):
            if self._riemannian:
                log_w += riemannian.log_density(
                    self.manifold_, x, self.means_[j], self._inv_chol[j], self._log_norm[j]
                )
                continue
            log_w += gaussian.log_density(x, self.means_[j], self._inv_chol[j], self._log_norm[j])
        return log_w

    # ---------------------------------------------------------------------- queries
    def _check_fitted(self):
        if not hasattr(self, "means_"):
            raise ValueError("this TPGMM is not fitted; call fit() first")

    def score_samples(self, X, A, b) -> np.ndarray:
        """``log Σ_k π_k Π_j N(X^(j) | μ_k^(j), Σ_k^(j))`` per sample, (N,) — the EM objective."""
        self._check_fitted()
        X = as_float_array("X", X, ndim=2, shape=(None, self.n_features_in_))
        A, b = _check_frames(A, b, self.n_features_in_, len(X), self.n_frames_)
        if self._riemannian:
            X = self.manifold_.check_points("X", X)
            riemannian.check_frames(self.manifold_, A, b)
        return gaussian.logsumexp(self._log_weights(self.local_data(X, A, b)))

    def score(self, X, A, b) -> float:
        """Mean of :meth:`score_samples` [nats]."""
        return float(np.mean(self.score_samples(X, A, b)))

    def n_parameters(self) -> int:
        """Free parameters: (K − 1) + P·K·(t + t(t+1)/2) (t = D in R^D)."""
        self._check_fitted()
        p, k = self.means_.shape[:2]
        d = self.covariances_.shape[-1]
        return (k - 1) + p * k * (d + d * (d + 1) // 2)

    def bic(self, X, A, b) -> float:
        """Bayesian information criterion of the EM objective (lower is better)."""
        ll = np.sum(self.score_samples(X, A, b))
        return float(-2.0 * ll + self.n_parameters() * np.log(len(X)))

    def product_params(self, A, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eq. 1 for a batch of frame sets.

        Parameters
        ----------
        A : array_like, shape (T, P, D, D) or (P, D, D)
        b : array_like, shape (T, P, D) or (P, D)

        Returns
        -------
        priors : ndarray, shape (K,)
        means : ndarray, shape (T, K, D) or (K, D)
        covariances : ndarray, shape (T, K, D, D) or (K, D, D); (…, t, t) on a manifold
            On a manifold: in the tangent space at each mean, the product solved there
            (class notes).
        """
        self._check_fitted()
        A_arr = as_float_array("A", A, ndim=(3, 4))
        single = A_arr.ndim == 3
        n = 1 if single else A_arr.shape[0]
        A_arr, b_arr = _check_frames(
            A_arr, b, self.n_features_in_, n, self.n_frames_, check_condition=False
        )
        if self._riemannian:
            M = self.manifold_
            riemannian.check_frames(M, A_arr, b_arr)
            At = riemannian.tangent_frames(M, A_arr)
            mu, cov = riemannian.transform(
                M,
                self.means_[None],
                self.covariances_[None],
                A_arr[:, :, None],
                b_arr[:, :, None],
                At[:, :, None],
            )
            mean, sigma, _ = riemannian.product(M, np.moveaxis(mu, 1, 0), np.moveaxis(cov, 1, 0))
        else:
            # (T, P, K, D) and (T, P, K, D, D): every local component seen in the global frame.
            mu, cov = gaussian.transform(
                self.means_[None], self.covariances_[None], A_arr[:, :, None], b_arr[:, :, None]
            )
            mean, sigma = gaussian.product(mu, cov, axis=1)
        if single:
            return self.priors_.copy(), mean[0], sigma[0]
        return self.priors_.copy(), mean, sigma

    def product(self, A, b) -> GMM:
        """The mixture in the global frame for frames ``A`` (P, D, D), ``b`` (P, D) — Eq. 1.

        ``N(μ_k, Σ_k) ∝ Π_j N(A_j μ_k^(j) + b_j, A_j Σ_k^(j) A_jᵀ)``, priors unchanged.
        """
        A = as_float_array("A", A, ndim=3)
        priors, means, covs = self.product_params(A, b)
        M = self.manifold_ if self._riemannian else None
        gmm = GMM(n_components=len(priors), reg=self.reg, manifold=M)
        gmm._set_params(priors, means, covs, M)
        return gmm

    def regress_in_frames(
        self, A, b, in_dims, out_dims, X, independent=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """GMR in each frame, then the product of the frames' predictions (time-based TP-GMR).

        For each frame j the local mixture {π_k, μ_k^(j), Σ_k^(j)} is regressed on the inputs,
        N(ξ̂^(j)(x), Σ̂^(j)(x)); it is seen through the frame's output block and the P
        Gaussians are multiplied at each query (Calinon 2016, §3: the retrieval by GMR in
        each frame followed by the product, as PbDlib's time-driven TP-GMR does; on a manifold
        the product of :func:`riemannian.product`). :meth:`product` then GMR multiplies the
        joint components instead, the inputs included: where the frames disagree (a frame
        rotated beyond the demonstrations) that product moves and narrows the components'
        input marginals, and their GMR hands over from one component to the next within
        tens of ms. Here each frame keeps the input partition it learned, so the prediction is
        as smooth in the input as each frame's.

        ``independent`` groups the outputs' tangent coordinates and drops each frame's
        predicted cross-covariances between groups before the product. Why: where the frames
        disagree by several standard deviations (a pose beyond the demonstrations) the product
        resolves the disagreement through every cross-covariance, so a coupling between two
        groups moves one group's mean in proportion to the other's disagreement. Estimated
        from N demonstrations, such a coupling is of order 1/√N even when the task has none
        (e.g. the position–orientation cross-gains of
        :class:`~compliant.gains.PoseMinimalIntervention`, which drops them by default for
        that reason); a retrieval that keeps what the gains drop gives them a reference moved
        by it. Within a group every coupling is kept.

        Parameters
        ----------
        A, b : array_like, shape (P, D, D), (P, D)
            One frame set (e.g. ``Frame.expand``); on the inputs each must be the identity
            with a zero offset (the inputs, e.g. time, are the same in every frame).
        in_dims, out_dims : sequence of int
            Ambient columns; together every column once (a quaternion block whole).
        X : array_like, shape (N, len(in_dims))
        independent : sequence of sequence of int, optional
            A partition of the outputs' tangent coordinates (0 … t_out − 1, in the order of
            ``out_dims``) into groups independent in the product; a quaternion's three
            tangent coordinates in one group (the product's transports mix them). None (the
            default) keeps every cross-covariance.

        Returns
        -------
        mean : ndarray, shape (N, len(out_dims))
            On the output manifold (quaternions with w ≥ 0).
        cov : ndarray, shape (N, t_out, t_out)
            In the tangent space at ``mean`` (block-diagonal over ``independent``'s groups).

        Raises
        ------
        ValueError
            Naming the argument: frames of the wrong shape or acting on the inputs, dims that
            do not split the columns, groups that do not partition the tangent coordinates or
            split a quaternion's.
        """
        self._check_fitted()
        D = self.n_features_in_
        A_arr = as_float_array("A", A, ndim=3)
        A_arr, b_arr = _check_frames(A_arr, b, D, 1, self.n_frames_, check_condition=False)
        in_dims = np.asarray(in_dims, dtype=int).ravel()
        out_dims = np.asarray(out_dims, dtype=int).ravel()
        if sorted(np.concatenate([in_dims, out_dims]).tolist()) != list(range(D)):
            raise ValueError(
                f"in_dims, out_dims: expected every one of the {D} columns once between them, "
                f"got {in_dims.tolist()} and {out_dims.tolist()}"
            )
        A_arr, b_arr = A_arr[0], b_arr[0]
        io = A_arr[:, in_dims[:, None], in_dims[None, :]]
        cross = np.abs(A_arr[:, in_dims[:, None], out_dims[None, :]]).max(initial=0.0) + np.abs(
            A_arr[:, out_dims[:, None], in_dims[None, :]]
        ).max(initial=0.0)
        if not np.allclose(io, np.eye(len(in_dims))) or cross > 0 or np.any(b_arr[:, in_dims]):
            raise ValueError(
                "A, b: each frame must leave the inputs unchanged (identity on in_dims, no "
                "coupling to the outputs, zero offset) for GMR in each frame"
            )
        M = self.manifold_
        if self._riemannian:
            riemannian.check_frames(M, A_arr[None], b_arr[None])
        M_out, _ = M.select(out_dims, "out_dims")
        keep = None if independent is None else _group_mask(M_out, independent)
        A_out = A_arr[:, out_dims[:, None], out_dims[None, :]]
        b_out = b_arr[:, out_dims]
        mus, covs = [], []
        for j in range(self.n_frames_):
            local = GMM(n_components=len(self.priors_), reg=self.reg, manifold=M)
            local._set_params(self.priors_, self.means_[j], self.covariances_[j], M)
            mu, cov = local.regress(in_dims, out_dims).predict(X)
            if self._riemannian:
                At = riemannian.tangent_frames(M_out, A_out[j])
                mu, cov = riemannian.transform(M_out, mu, cov, A_out[j], b_out[j], At)
            else:
                mu, cov = gaussian.transform(mu, cov, A_out[j], b_out[j])
            if keep is not None:
                cov = np.where(keep, cov, 0.0)
            mus.append(mu)
            covs.append(cov)
        if self._riemannian:
            mean, cov, _ = riemannian.product(M_out, np.stack(mus), np.stack(covs))
            return mean, cov
        return gaussian.product(np.stack(mus), np.stack(covs), axis=0)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike, info: dict | None = None):
        """Write the parameters to ``path`` (.npz, atomic, no pickle).

        ``info`` is any JSON-serialisable dict kept beside the parameters (e.g. the data
        layout ``{"fields": ["t", "x", "dx", "f"]}``); :meth:`load` returns it as ``info``.
        """
        save_mixture(self, path, "TPGMM", _VERSION, info)

    @classmethod
    def load(cls, path: str | os.PathLike) -> TPGMM:
        """Read a model written by :meth:`save`; a damaged file raises ``ValueError``."""
        arrays, meta = load_npz(path, kind="TPGMM", max_version=MANIFOLD_VERSION)
        M = loaded_manifold(meta, path, _VERSION)
        priors = require(arrays, "priors", path, ndim=1)
        means = require(arrays, "means", path, ndim=3)
        covs = require(arrays, "covariances", path, ndim=4)
        p, k, d = means.shape
        t = d if M is None else M.tangent_dim
        if priors.shape != (k,) or covs.shape != (p, k, t, t) or (M is not None and M.dim != d):
            raise ValueError(
                f"path: {str(path)!r} has inconsistent shapes: priors "
                f"{priors.shape}, means {means.shape}, covariances {covs.shape}"
            )
        for j in range(p):  # the same checks as a mixture given by its parameters
            try:
                means[j] = GMM.from_params(priors, means[j], covs[j], M).means_
            except ValueError as exc:
                raise ValueError(f"path: {str(path)!r} frame {j} is invalid ({exc})") from exc
        model = cls(n_components=k, reg=saved_reg(meta, path), manifold=M)
        model.info = saved_info(meta, path)
        model._set_params(priors, means, covs, M)
        return model

    def __repr__(self) -> str:
        fitted = f", P={self.n_frames_}, D={self.n_features_in_}" if hasattr(self, "means_") else ""
        on = f", manifold={self.manifold!r}" if self.manifold is not None else ""
        return f"TPGMM(n_components={self.n_components}, reg={self.reg}{on}{fitted})"


def to_local(X: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Data seen from each frame, ``A_j⁻¹(x − b_j)``: (P, N, D) for A (N, P, D, D), b (N, P, D)."""
    diff = X[:, None, :] - b  # (N, P, D)
    local = np.linalg.solve(A, diff[..., None])[..., 0]
    return np.swapaxes(local, 0, 1)


def _group_mask(M_out: Product, independent) -> np.ndarray:
    """(t, t) bool: True within each group of ``independent`` (a partition of the tangent
    coordinates of ``M_out`` keeping each quaternion's whole)."""
    t = M_out.tangent_dim
    try:
        groups = [np.asarray(g, dtype=int).ravel() for g in independent]
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"independent: expected a sequence of sequences of int, got {independent!r}"
        ) from exc
    flat = np.concatenate(groups) if groups else np.zeros(0, int)
    if sorted(flat.tolist()) != list(range(t)):
        raise ValueError(
            f"independent: expected a partition of the outputs' {t} tangent coordinates "
            f"(each of 0 … {t - 1} once), got {[g.tolist() for g in groups]}"
        )
    label = np.empty(t, dtype=int)
    for i, g in enumerate(groups):
        label[g] = i
    for _, tq in M_out.quaternion_blocks:
        if len(set(label[tq].tolist())) > 1:
            raise ValueError(
                f"independent: a quaternion's tangent coordinates {list(range(t)[tq])} must "
                "be in one group (the product's transports mix them)"
            )
    return label[:, None] == label[None, :]


def _check_frames(A, b, d: int, n: int, p: int | None = None, check_condition: bool = True):
    """Validate frames and broadcast constant ones to (n, P, D, D) and (n, P, D)."""
    A = as_float_array("A", A, ndim=(3, 4))
    b = as_float_array("b", b, ndim=(2, 3))
    if A.ndim == 3:
        A = A[None]
    if b.ndim == 2:
        b = b[None]
    if A.shape[-2:] != (d, d):
        raise ValueError(
            f"A: expected frame matrices of shape ({d}, {d}) to match X's {d} "
            f"dimensions, got A of shape {A.shape}"
        )
    if b.shape[-1] != d:
        raise ValueError(f"b: expected frame origins of length {d}, got b of shape {b.shape}")
    if A.shape[0] not in (1, n) or b.shape[0] not in (1, n):
        raise ValueError(
            f"A, b: expected one frame set per sample ({n}) or a constant one, got "
            f"A {A.shape} and b {b.shape}"
        )
    if A.shape[1] != b.shape[1]:
        raise ValueError(f"b: {b.shape[1]} frames but A has {A.shape[1]}")
    if p is not None and A.shape[1] != p:
        raise ValueError(f"A: the model has {p} frames, got {A.shape[1]}")
    if check_condition:
        _check_invertible(A)
    return np.broadcast_to(A, (n, *A.shape[1:])), np.broadcast_to(b, (n, *b.shape[1:]))


def _check_invertible(A: np.ndarray):
    # Frames are usually constant over long stretches: check only where a matrix changes.
    n = A.shape[0]
    changed = np.ones((n, A.shape[1]), dtype=bool)
    changed[1:] = np.any(A[1:] != A[:-1], axis=(-2, -1))
    where = np.argwhere(changed)
    distinct = A[changed]
    with np.errstate(all="ignore"):
        try:
            inv = np.linalg.inv(distinct)
            cond = np.linalg.norm(distinct, 1, axis=(1, 2)) * np.linalg.norm(inv, 1, axis=(1, 2))
        except np.linalg.LinAlgError:
            cond = np.array([np.linalg.cond(a, 1) for a in distinct])
    bad = ~np.isfinite(cond) | (cond > MAX_CONDITION)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(
            f"A: frame matrix at (sample, frame) {tuple(int(v) for v in where[i])} "
            f"is singular (1-norm condition number {cond[i]:.3g} > "
            f"{MAX_CONDITION:.0e})"
        )
