"""Stiffness from the variability of the demonstrations (report §2.2–2.3, Eq. 17–20, 22).

The robot is stiff where the demonstrations agree and compliant where they vary: the
position covariance Σ̂_x (Eq. 16) is eigen-decomposed, each standard deviation σ_i = √λ_i is
mapped through a decreasing, saturated tanh (Eq. 19–20) to a stiffness eigenvalue s_i, and
``K = E S Eᵀ`` keeps Σ̂_x's principal directions (Eq. 18). The damping shares the eigenvectors
with eigenvalues ``2√s_i`` (§2.3).

**Departure from the report (default).** Eq. 19–20 as printed step at both saturations: the
tanh has not reached ±1 at σ_min and σ_max, so s jumps there (with the report's s ∈ [50, 300]
N/m, σ ∈ [1, 4] and its centre, by 52.1 N/m at σ_min — 247.9 → 300 — and 0.32 N/m at
σ_max), and a stiffness that jumps is a force that jumps. By default the tanh segment is
rescaled so that it meets both saturations, ``form="continuous"``; ``form="report"`` keeps
Eq. 19 as printed. See :class:`StiffnessMap`.

**Rotations** (issue 22). The same map turns an orientation covariance — of the rotation vector
in the tangent space at the mean orientation, rad² — into a rotational stiffness in N·m/rad,
with its own range (:class:`RotationalStiffnessMap`); :func:`pose_stiffness` maps a GMR output
covariance on R³ × S³ into translational and rotational stiffness and damping.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from compliant.checks import as_float_array, check_choice, check_positive

CENTRES = ("report", "midpoint")
FORMS = ("continuous", "report")
#: A covariance may differ from its transpose by this much, relative to its largest entry.
SYMMETRY_TOL = 1e-8
#: A covariance's eigenvalues may be this far below zero, relative to its largest (round-off).
PSD_TOL = 1e-8
_LOG2 = math.log(2.0)


class StiffnessMap:
    """Map position covariances to stiffness (Eq. 17–20) and damping matrices.

    Parameters
    ----------
    s_min, s_max : float
        Bounds of the stiffness eigenvalues [N/m, or whatever unit K should have];
        ``0 ≤ s_min < s_max``.
    sigma_min, sigma_max : float
        Standard deviations below which the stiffness saturates at ``s_max`` and above which
        it saturates at ``s_min`` [√ of the covariance's unit, e.g. m]; ``sigma_min <
        sigma_max``.
    k0 : float, optional
        Slope parameter of Eq. 20 [stiffness unit per σ unit]: the tanh argument is
        ``p₂ = (2 k0 / s_max)(σ − c)``. ``None`` gives ``2 s_max / (sigma_max − sigma_min)``,
        for which ``|p₂| = 2`` (tanh ≈ 0.96) at the two bounds when the tanh is centred on
        the midpoint.
    centre : {"report", "midpoint"}
        Centre c of the tanh. ``"report"`` (default) is Eq. 20 as printed,
        ``c = (σ_max − σ_min)/2``; ``"midpoint"`` is ``(σ_max + σ_min)/2``, probably what was
        meant (with the report's ``σ_min = 1, σ_max = 4`` the printed centre is 1.5, not 2.5).
    form : {"continuous", "report"}
        ``"continuous"`` (default, a departure from the report): the tanh segment rescaled
        to meet both saturations, so s(σ) is continuous. ``"report"``: Eq. 19 as printed,
        which steps at both saturations (see Notes).

    Notes
    -----
    With ``T(σ) = tanh p₂(σ)``, Eq. 19 as printed (``form="report"``) is ``s = s_max`` for
    ``σ < σ_min``, ``s_min`` for ``σ > σ_max`` and, in between,

        s(σ) = p₁ (1 − T(σ)) + s_min,     p₁ = (s_max − s_min)/2.

    It would be continuous only if T(σ_min) = −1 and T(σ_max) = 1; a tanh never reaches ±1,
    so s steps at both bounds, by ``p₁ (1 + T(σ_min))`` at σ_min and ``p₁ (1 − T(σ_max))`` at
    σ_max: 52.1 and 0.32 N/m with the report's numbers (s ∈ [50, 300] N/m, σ ∈ [1, 4],
    default k0 = 200, printed centre 1.5; 247.9 N/m just above σ_min, 300 just below).

    ``form="continuous"`` (default) replaces the printed normalisation of the tanh (−1 and 1)
    by its values at the two bounds:

        w(σ) = (T(σ) − T(σ_min)) / (T(σ_max) − T(σ_min))   clipped to [0, 1],
        s(σ) = (1 − w) s_max + w s_min,

    so s(σ_min) = s_max and s(σ_max) = s_min exactly and s is continuous everywhere. Why this
    form: on [σ_min, σ_max] it is an affine stretch of the printed curve
    (``s − s_min = (2/(T(σ_max) − T(σ_min))) (s_printed − s_min) − const``), so it keeps the
    report's shape — same tanh, centre and k0, strictly decreasing — and its saturation
    levels; it tends to the printed form as the tanh saturates at both bounds (large k0,
    centre inside the range), differing from it by at most the printed steps. Its slope is
    bounded (by ``(s_max − s_min) g/(T(σ_max) − T(σ_min))``, g = 2 k0/s_max), so K(x) is
    Lipschitz where Σ̂_x(x) is; it is not differentiable at the bounds (the slope jumps from
    0 to that of the tanh), which makes the force continuous, not smooth. Shifting or clipping
    the printed curve cannot meet both bounds; a new curve would not be the report's.

    It is evaluated without cancellation as
    ``w = sinh(g (σ − σ_min)) cosh p₂(σ_max) / (sinh(g (σ_max − σ_min)) cosh p₂(σ))``
    (``tanh a − tanh b = sinh(a − b)/(cosh a cosh b)``), in the log domain, so that any k0
    works — also one for which the tanh is flat to double precision over the whole range.
    Both forms are non-increasing in σ and bounded by ``[s_min, s_max]``.
    """

    def __init__(
        self,
        s_min: float = 50.0,
        s_max: float = 300.0,
        sigma_min: float = 1.0,
        sigma_max: float = 4.0,
        k0: float | None = None,
        centre: str = "report",
        form: str = "continuous",
    ):
        self.s_min = check_positive("s_min", s_min, allow_zero=True)
        self.s_max = check_positive("s_max", s_max)
        if not self.s_min < self.s_max:
            raise ValueError(f"s_min: expected s_min < s_max, got {s_min} and {s_max}")
        self.sigma_min = check_positive("sigma_min", sigma_min, allow_zero=True)
        self.sigma_max = check_positive("sigma_max", sigma_max)
        if not self.sigma_min < self.sigma_max:
            raise ValueError(
                f"sigma_min: expected sigma_min < sigma_max, got {sigma_min} and {sigma_max}"
            )
        default_k0 = 2.0 * self.s_max / (self.sigma_max - self.sigma_min)
        self.k0 = default_k0 if k0 is None else check_positive("k0", k0)
        self.centre = check_choice("centre", centre, CENTRES)
        self.form = check_choice("form", form, FORMS)

    @property
    def sigma_centre(self) -> float:
        """Centre c of the tanh of Eq. 20 [σ units]."""
        if self.centre == "report":
            return 0.5 * (self.sigma_max - self.sigma_min)
        return 0.5 * (self.sigma_max + self.sigma_min)

    # ------------------------------------------------------------------ eigenvalues
    def rescale(self, sigma) -> np.ndarray:
        """Map σ linearly onto ``[sigma_min, sigma_max]`` over the whole array.

        The procedure behind the report's Fig. 5d: the smallest σ of the array (e.g. every
        direction along a trajectory) becomes ``sigma_min``, the largest ``sigma_max``. An
        array with a single value maps to ``sigma_min``.
        """
        sigma = as_float_array("sigma", sigma)
        if sigma.size == 0:
            return sigma.copy()
        lo, hi = float(sigma.min()), float(sigma.max())
        if hi <= lo:
            return np.full_like(sigma, self.sigma_min)
        return self.sigma_min + (sigma - lo) * ((self.sigma_max - self.sigma_min) / (hi - lo))

    def eigenvalues(self, sigma, rescale: bool = False) -> np.ndarray:
        """Stiffness eigenvalues ``s(σ)`` of Eq. 19–20, same shape as ``sigma``.

        Parameters
        ----------
        sigma : array_like
            Standard deviations (≥ 0) [σ units].
        rescale : bool
            First map ``sigma`` onto ``[sigma_min, sigma_max]`` (see :meth:`rescale`).
        """
        sigma = as_float_array("sigma", sigma)
        if np.any(sigma < 0):
            raise ValueError(f"sigma: expected non-negative values, got minimum {sigma.min()}")
        if rescale:
            sigma = self.rescale(sigma)
        if self.form == "report":
            return self._printed(sigma)
        w = self.weight(sigma)
        return (1.0 - w) * self.s_max + w * self.s_min

    @property
    def gain(self) -> float:
        """g = 2 k0 / s_max of Eq. 20 [1/σ unit]: ``p₂ = g (σ − c)``."""
        return 2.0 * self.k0 / self.s_max

    def _printed(self, sigma: np.ndarray) -> np.ndarray:
        """Eq. 19–20 as printed (``form="report"``)."""
        p1 = 0.5 * (self.s_max - self.s_min)
        p2 = (2.0 * self.k0 / self.s_max) * (sigma - self.sigma_centre)
        s = p1 * (1.0 - np.tanh(p2)) + self.s_min
        s = np.where(sigma > self.sigma_max, self.s_min, s)
        s = np.where(sigma < self.sigma_min, self.s_max, s)
        return s

    @property
    def log_weight_offset(self) -> float:
        """``log cosh p₂(σ_max) − log sinh(g (σ_max − σ_min))``, the constant of
        :meth:`weight`'s log-domain form (what the per-tick policy and the exported skill
        read)."""
        g = self.gain
        p_hi = g * (self.sigma_max - self.sigma_centre)
        return float(_log_cosh(np.float64(p_hi)) - _log_sinh(np.float64(g * self._span)))

    @property
    def _span(self) -> float:
        return self.sigma_max - self.sigma_min

    def weight(self, sigma) -> np.ndarray:
        """w(σ) ∈ [0, 1] of the continuous form, same shape as ``sigma`` (class notes).

        0 at and below ``sigma_min``, 1 at and above ``sigma_max``, exactly;
        ``log w = log sinh(g (σ − σ_min)) − log cosh(g (σ − c)) + log_weight_offset``.
        """
        sigma = np.asarray(sigma, dtype=float)
        inside = np.clip(sigma, self.sigma_min, self.sigma_max)
        g = self.gain
        log_w = (
            _log_sinh(g * (inside - self.sigma_min))
            - _log_cosh(g * (inside - self.sigma_centre))
            + self.log_weight_offset
        )
        w = np.minimum(np.exp(log_w), 1.0)  # ≤ 1 up to rounding
        # The saturations are exact whatever the rounding of the logarithms.
        return np.where(sigma >= self.sigma_max, 1.0, np.where(sigma <= self.sigma_min, 0.0, w))

    # ------------------------------------------------------------------ matrices
    def decompose(self, cov, rescale: bool = False):
        """Eq. 17 and 19: principal directions, standard deviations and stiffness eigenvalues.

        Parameters
        ----------
        cov : array_like, shape (N, d, d) or (d, d)
            Symmetric positive semi-definite position covariances Σ̂_x [σ units²].
        rescale : bool
            Rescale all N·d standard deviations together (see :meth:`rescale`).

        Raises
        ------
        ValueError
            Naming ``cov``, for a matrix that is not symmetric (beyond
            :data:`SYMMETRY_TOL` relative) or has a negative eigenvalue (beyond
            :data:`PSD_TOL` relative to its largest): a variance is never negative, and
            clipping it to σ = 0 would silently give the stiffest ``s_max``.

        Returns
        -------
        E : ndarray, shape (N, d, d)
            Orthonormal eigenvectors (columns), sorted by increasing σ.
        sigma : ndarray, shape (N, d)
        s : ndarray, shape (N, d)
        """
        cov = _check_cov(cov)
        lam, E = np.linalg.eigh(_symmetric(cov))
        _check_psd(lam)
        # Round-off leaves eigenvalues of a singular covariance slightly negative: σ = 0.
        sigma = np.sqrt(np.maximum(lam, 0.0))
        return E, sigma, self.eigenvalues(sigma, rescale=rescale)

    def __call__(self, cov, rescale: bool = False) -> np.ndarray:
        """Stiffness ``K = E S Eᵀ`` (Eq. 18), (N, d, d), for covariances (N, d, d).

        A single (d, d) covariance gives a single (d, d) stiffness. Covariances that are not
        symmetric positive semi-definite are refused, as in :meth:`decompose`.
        """
        single = np.ndim(cov) == 2
        E, _, s = self.decompose(cov, rescale=rescale)
        K = (E * s[:, None, :]) @ np.swapaxes(E, 1, 2)
        K = 0.5 * (K + np.swapaxes(K, 1, 2))
        return K[0] if single else K

    def damping(self, K) -> np.ndarray:
        """Damping with K's eigenvectors and eigenvalues ``2√s_i`` (§2.3), same shape as K.

        ``2√s`` is the critical damping of a unit mass (units: √(stiffness unit · kg)).
        """
        single = np.ndim(K) == 2
        K = _check_cov(K, "K")
        s, E = np.linalg.eigh(0.5 * (K + np.swapaxes(K, -1, -2)))
        if np.any(s < -1e-9 * max(1.0, float(np.abs(s).max()))):
            raise ValueError(
                f"K: expected positive semi-definite matrices, got eigenvalue {s.min():.3g}"
            )
        D = (E * (2.0 * np.sqrt(np.maximum(s, 0.0)))[:, None, :]) @ np.swapaxes(E, 1, 2)
        D = 0.5 * (D + np.swapaxes(D, 1, 2))
        return D[0] if single else D

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(s_min={self.s_min:g}, s_max={self.s_max:g}, "
            f"sigma_min={self.sigma_min:g}, sigma_max={self.sigma_max:g}, k0={self.k0:g}, "
            f"centre={self.centre!r}, form={self.form!r})"
        )


def _log_sinh(a):
    """log sinh a for a ≥ 0 (−inf at 0), without overflow: a + log(1 − e^{−2a}) − log 2."""
    with np.errstate(divide="ignore"):
        return a + np.log(-np.expm1(-2.0 * a)) - _LOG2


def _log_cosh(p):
    """log cosh p without overflow: |p| + log(1 + e^{−2|p|}) − log 2."""
    q = np.abs(p)
    return q + np.log1p(np.exp(-2.0 * q)) - _LOG2


def _symmetric(cov: np.ndarray) -> np.ndarray:
    """The symmetric part of covariances (N, d, d) that are symmetric up to round-off; a
    ``ValueError`` naming ``cov`` and the first matrix that is not."""
    scale = np.abs(cov).max(axis=(1, 2))
    asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2))
    bad = np.flatnonzero(asym > SYMMETRY_TOL * scale)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"cov: expected symmetric covariances; matrix {i} differs from its transpose by "
            f"{asym[i]:.3g} (largest entry {scale[i]:.3g})"
        )
    return 0.5 * (cov + np.swapaxes(cov, 1, 2))


def _check_psd(lam: np.ndarray) -> None:
    """Refuse eigenvalues (N, d), sorted ascending, with a negative one beyond round-off."""
    bad = np.flatnonzero(lam[:, 0] < -PSD_TOL * np.abs(lam).max(axis=1))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"cov: expected positive semi-definite covariances (variances ≥ 0); matrix {i} has "
            f"eigenvalue {lam[i, 0]:.3g}"
        )


def _check_cov(cov, name: str = "cov") -> np.ndarray:
    cov = as_float_array(name, cov, ndim=(2, 3))
    if cov.ndim == 2:
        cov = cov[None]
    if cov.shape[1] != cov.shape[2] or cov.shape[1] == 0:
        raise ValueError(f"{name}: expected square matrices (N, d, d), got shape {cov.shape}")
    return cov


# ------------------------------------------------------------------------------ rotations
#: The rotational map's defaults: s ∈ [3, 20] N·m/rad, σ ∈ [1°, 10°] in rad (see
#: :class:`RotationalStiffnessMap`).
ROTATIONAL_STIFFNESS = (3.0, 20.0, math.radians(1.0), math.radians(10.0))


class RotationalStiffnessMap(StiffnessMap):
    """Eq. 16–20 for orientations: an orientation covariance [rad²] → a rotational stiffness
    [N·m/rad] and damping [N·m·s/rad].

    The map is :class:`StiffnessMap`'s, unchanged — the same eigen-decomposition (Eq. 17–18),
    the same tanh of Eq. 19–20 and, by default, the same continuous form (``form="continuous"``)
    — on the covariance of the rotation vector in the tangent space at the mean orientation:
    the orientation block of a GMR on R³ × S³ (``cov[:, 3:6, 3:6]`` of
    ``gmm.regress([0], ...).predict(t)`` for outputs [x, q, …], :mod:`compliant.manifolds`),
    whose σ are angles in rad about base-frame axes. K_rot = E S Eᵀ keeps that covariance's
    principal axes: stiff about the axes the demonstrations agreed on, compliant about the ones
    they varied on. What makes it rotational is its units, its ranges and its checks.

    Parameters
    ----------
    s_min, s_max : float
        Rotational stiffness bounds [N·m/rad], ``0 ≤ s_min < s_max``.
    sigma_min, sigma_max : float
        Angular standard deviations [rad] at which the stiffness saturates at ``s_max`` and
        ``s_min``; ``sigma_min < sigma_max < π`` (the log map's range: a larger σ of the
        rotation vector means nothing).
    k0, centre, form
        As in :class:`StiffnessMap` (k0 in N·m/rad per rad; its default,
        2 s_max / (σ_max − σ_min), is 255 N·m/rad² with the defaults below).

    Notes
    -----
    Defaults, and why:

    * ``sigma_min`` = 1°: the orientation floor of the full-pose minimal intervention
      (:data:`compliant.gains.pose_intervention.ROTATIONAL_FLOORS`): below it an agreement of
      the demonstrations is not believed, so the stiffness saturates at ``s_max``.
    * ``sigma_max`` = 10°: orientations that varied this much are not held (a tray's yaw
      varies by tens of degrees between goals; its tilt by a few).
    * ``s_min, s_max`` = 3, 20 N·m/rad: the translational range of the report's arm (50–300
      N/m) at a 25 cm lever (× 0.0625 m²/rad: 3.1–18.8), within what a torque-controlled arm
      renders (the LWR4+'s Cartesian impedance accepts up to 300 N·m/rad; libfranka's
      Cartesian impedance example holds a Panda at 10 N·m/rad beside 150 N/m).

    :meth:`damping` is the unit-inertia critical damping 2√s [N·m·s/rad per √(kg·m²)];
    :func:`pose_stiffness` scales it by an apparent inertia.
    """

    def __init__(
        self,
        s_min: float = ROTATIONAL_STIFFNESS[0],
        s_max: float = ROTATIONAL_STIFFNESS[1],
        sigma_min: float = ROTATIONAL_STIFFNESS[2],
        sigma_max: float = ROTATIONAL_STIFFNESS[3],
        k0: float | None = None,
        centre: str = "report",
        form: str = "continuous",
    ):
        super().__init__(s_min, s_max, sigma_min, sigma_max, k0=k0, centre=centre, form=form)
        if not self.sigma_max < math.pi:
            raise ValueError(
                f"sigma_max: expected an angle below π rad (the rotation vector's range), "
                f"got {sigma_max}"
            )

    def decompose(self, cov, rescale: bool = False):
        """As :meth:`StiffnessMap.decompose`, for orientation covariances (N, 3, 3) [rad²]."""
        cov = _check_cov(cov)
        if cov.shape[1:] != (3, 3):
            raise ValueError(
                "cov: expected covariances of the rotation vector [rad²], shape (N, 3, 3) or "
                f"(3, 3), got {cov.shape} (the orientation block of the GMR's covariance)"
            )
        return super().decompose(cov, rescale=rescale)


class PoseStiffness(NamedTuple):
    """Translational and rotational stiffness and damping along a reproduction.

    Attributes
    ----------
    K_trans : ndarray, shape (N, 3, 3) [N/m]
    K_rot : ndarray, shape (N, 3, 3) [N·m/rad]
    D_trans : ndarray, shape (N, 3, 3) [N·s/m]
    D_rot : ndarray, shape (N, 3, 3) [N·m·s/rad]
    """

    K_trans: np.ndarray
    K_rot: np.ndarray
    D_trans: np.ndarray
    D_rot: np.ndarray


def pose_stiffness(
    cov,
    translational: StiffnessMap,
    rotational: RotationalStiffnessMap | None = None,
    *,
    rescale_translation: bool = False,
    rescale_rotation: bool = False,
    mass: float = 1.0,
    inertia: float = 1.0,
) -> PoseStiffness:
    """Eq. 16–20 on R³ × S³: stiffness and damping from a GMR output covariance of [x, q].

    The covariance is in the tangent space at the mean pose, [x (3) m, θ (3) rad] with θ the
    base-frame rotation vector (what :class:`~compliant.models.GMR` on R³ × S³ returns). Its
    position block gives K_trans through ``translational`` and its orientation block K_rot
    through ``rotational``, each as Eq. 17–18 (K = E S Eᵀ with Σ̂'s principal directions):
    stiff where the demonstrations agreed, compliant where they varied. The cross-covariance
    between position and orientation is not used: an eigen-direction that mixes metres and
    radians has no standard deviation in one unit, so Eq. 19 has nothing to map it by.

    The damping shares each stiffness's eigenvectors with eigenvalues ``2√(m s_i)``, the
    critical damping of the apparent ``mass`` [kg] (translation) and ``inertia`` [kg·m²]
    (rotation); with the defaults (1 kg, 1 kg·m²) ``D_trans`` is
    ``translational.damping(K_trans)`` exactly (§2.3).

    Parameters
    ----------
    cov : array_like, shape (N, 6, 6) or (6, 6)
        Symmetric positive semi-definite covariances of [x, θ] [m², m·rad, rad²].
    translational : StiffnessMap
        σ in m (or rescaled units with ``rescale_translation``) → N/m.
    rotational : RotationalStiffnessMap, optional
        σ in rad (or rescaled) → N·m/rad; ``RotationalStiffnessMap()`` by default.
    rescale_translation, rescale_rotation : bool
        Rescale each block's σ over the whole array onto its map's ``[sigma_min, sigma_max]``
        (:meth:`StiffnessMap.rescale`, the report's Fig. 5d procedure).
    mass, inertia : float
        Positive apparent mass [kg] and rotational inertia [kg·m²] of the damping.

    Returns
    -------
    PoseStiffness
        (N, 3, 3) arrays, or (3, 3) for a single (6, 6) covariance.

    Raises
    ------
    ValueError
        Naming ``cov`` (shape, not symmetric, a negative variance), ``mass`` or ``inertia``;
        ``TypeError`` naming a map of the wrong kind (``translational`` must be a
        :class:`StiffnessMap` that is not rotational, ``rotational`` a
        :class:`RotationalStiffnessMap`).
    """
    single = np.ndim(cov) == 2
    cov = _check_cov(cov)
    if cov.shape[1:] != (6, 6):
        raise ValueError(
            f"cov: expected covariances of [x (3) m, θ (3) rad], shape (N, 6, 6), got {cov.shape}"
        )
    rotational = RotationalStiffnessMap() if rotational is None else rotational
    # The two maps read σ in different units; swapping them is a silent factor of the lever.
    if not isinstance(translational, StiffnessMap) or isinstance(
        translational, RotationalStiffnessMap
    ):
        raise TypeError(
            f"translational: expected a StiffnessMap (σ in m), got {type(translational).__name__}"
        )
    if not isinstance(rotational, RotationalStiffnessMap):
        raise TypeError(
            f"rotational: expected a RotationalStiffnessMap (σ in rad), got "
            f"{type(rotational).__name__}"
        )
    mass = check_positive("mass", mass)
    inertia = check_positive("inertia", inertia)
    cov = _symmetric(cov)
    K_trans = translational(cov[:, :3, :3], rescale=rescale_translation)
    K_rot = rotational(cov[:, 3:, 3:], rescale=rescale_rotation)
    # E 2√(m s) Eᵀ is the unit-mass damping of m K (same eigenvectors, eigenvalues m s).
    D_trans = translational.damping(K_trans if mass == 1.0 else mass * K_trans)
    D_rot = rotational.damping(K_rot if inertia == 1.0 else inertia * K_rot)
    out = PoseStiffness(K_trans, K_rot, D_trans, D_rot)
    return PoseStiffness(*(a[0] for a in out)) if single else out
