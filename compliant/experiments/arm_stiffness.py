"""State-dependent stiffness on the simulated KUKA LWR4+ (report §2.4, Fig. 6–7): the arm half.

The SEDS model (K = 2) and the stiffness map of the point-to-point demonstrations (Fig. 5)
drive the flange of :meth:`compliant.sim.MujocoArm.lwr4` from the report's x(0) =
[−0.56, −0.42, 0.22] m to g = [−0.6, 0.18, 0.25] m at constant orientation (tool down), at
1 kHz. The arm's base frame is the report's: the home keyframe puts the flange at x(0)
(to < 1 µm), so no transform is applied.

One control step at t_i = i δt, δt = 1 ms:

1. the reference: ``ẋ_d = f(x_d)`` (SEDS, Eq. 13) and ``x_d ← x_d + δt ẋ_d`` (explicit Euler
   from x(0), the same integration as :meth:`SEDS.simulate` with ``dt = 1e-3``); x_d does not
   depend on the arm, so the variable and the constant arm follow the same reference;
2. the stiffness at the **measured** flange position x (state-dependent, "given the current
   robot position x", §2.2): Σ̂_x(x) (Eq. 16), its standard deviations σ rescaled into
   [σ_min, σ_max] = [1, 4] by the affine map that sends the smallest and the largest σ along
   the reference to 1 and 4 (the Fig. 5d procedure, frozen once so that K is a function of
   the position alone), Eq. 19–20 with s ∈ [50, 300] N/m, ``K = E S Eᵀ`` (Eq. 18);
3. the damping with K's eigenvectors and eigenvalues ``d = 2√s`` (§2.3,
   :meth:`StiffnessMap.damping`), the report's rule as printed: numerically the critical
   damping of a **1 kg** mass, in N s/m for s in N/m. It is not normalised by the arm's
   Cartesian inertia (about 2 kg along x and y at x(0), 4.4 kg along z), so the flange is
   under-damped (damping ratio ≈ 1/√m ≈ 0.5–0.7); both arms use the same rule;
4. the law ``τ = Jᵀ F + n(q, q̇)`` (Eq. 21–22) with ``F = K (x_d − x) + D (ẋ_d − ẋ)`` by
   :class:`compliant.control.CartesianImpedance` (constant orientation R_d = TOOL_DOWN held by
   its rotational impedance, dynamically consistent null-space posture towards home);
5. one 1 ms physics step of the arm.

The constant arm uses ``K = diag(300, 300, 300)`` N/m and ``D = 2√300 I`` N s/m (same rule).

Metrics (``metrics.json`` of the ``stiffness`` experiment):

* ``variable.final_error_m``, ``constant.final_error_m``: ``|x(T) − g|`` at the end of the
  run (T = 10 s, 8 s with ``quick``);
* ``*.tracking_error_rms_m``: RMS over the run of ``|x(t) − x_d(t)|``;
* ``collision.*``: runs with ``f = [20, 0, 0]`` N at the flange for 5 ms from t = 0.5 s.
  ``peak_deviation_m`` is the largest ``|x_imp(t) − x_free(t)|`` from the start of the impulse
  on, measured against the same arm's **run without impulse** (so the tracking error the
  two arms have anyway is not counted); ``peak_acceleration_mps2`` is the largest
  ``|a_imp(t) − a_free(t)|`` of the flange's linear acceleration **after the impulse has
  ended** (t ≥ 0.505 s): the arm's reaction. During the push itself the acceleration is
  ≈ f / (Cartesian mass) for any stiffness; it is reported as
  ``peak_acceleration_during_impulse_mps2``. Accelerations are second differences of the
  flange positions logged every step (exact for the joints under MuJoCo's semi-implicit
  Euler integrator). The deviation from the reference is ``peak_deviation_from_reference_m``.
* ``control_us_per_step``: wall-clock time of one whole loop step (reference query, Σ̂_x,
  stiffness and damping, control law, physics) of the variable-stiffness runs, the fastest
  of 250-step windows (the least disturbed, as in ``benchmarks/bench_arm_loop.py``);
  ``arm.control_us_per_step_mean`` is the plain average. ``realtime_factor = 1 ms /
  control_us_per_step``.

The per-step queries of SEDS and the stiffness map go through :class:`StiffnessPolicy`, a
single-point evaluation of Eq. 13–14, 16 and 17–20 from the fitted model's and the map's
public parameters; it agrees with :meth:`SEDS.predict`, :meth:`SEDS.position_covariance`,
:meth:`StiffnessMap.eigenvalues` and :meth:`StiffnessMap.damping` to rounding (tested), at
a fraction of their per-call cost (their argument checking dominates for one point).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
from scipy.linalg import lapack

from compliant.checks import check_positive
from compliant.control import CartesianImpedance
from compliant.data.synthetic import POINT_TO_POINT_GOAL, POINT_TO_POINT_START, point_to_point_3d
from compliant.experiments import Claim
from compliant.gains.stiffness import StiffnessMap
from compliant.models.seds import SEDS, SEDSConvergenceWarning
from compliant.sim.failure import DEFAULT_LIMITS, FailureLimits, failure_reasons

#: Settings of the Fig. 5 fit, the same as ``compliant.experiments.stiffness`` (K = 2,
#: likelihood objective, reg = 1e-6 m², 200 iterations with ``quick``, else 500).
N_COMPONENTS = 2
REG = 1e-6  # m²
MAX_ITER, MAX_ITER_QUICK = 500, 200

S_MIN, S_MAX = 50.0, 300.0  # N/m, report §2.4
SIGMA_MIN, SIGMA_MAX = 1.0, 4.0  # rescaled standard deviations, report §2.4 (Fig. 5d)
K_CONSTANT = 300.0  # N/m, the comparison K = diag(300, 300, 300)

FRAME = "flange"
IMPULSE_FORCE = np.array([20.0, 0.0, 0.0])  # N, base frame
IMPULSE_START = 0.5  # s
IMPULSE_DURATION = 0.005  # s
DURATION, DURATION_QUICK = 10.0, 8.0  # s of simulated time per run
TIMING_WINDOW = 250  # steps
GOAL_TOLERANCE = 0.005  # m, the expected outcome "within 5 mm"


# ---------------------------------------------------------------------------- the model
def point_to_point_model(quick: bool = False, random_state: int = 0) -> SEDS:
    """The Fig. 5 SEDS model: K = 2 on :func:`~compliant.data.synthetic.point_to_point_3d`.

    The same data and settings as ``compliant.experiments.stiffness`` (whose result holds
    this model as ``result.data["fig5"]["model"]``).

    Parameters
    ----------
    quick : bool
        200 optimiser iterations instead of 500.
    random_state : int
        Seed of the demonstrations and of the fit.
    """
    demos = point_to_point_3d(random_state=random_state)
    max_iter = MAX_ITER_QUICK if quick else MAX_ITER
    return fit_seds(demos, N_COMPONENTS, max_iter, random_state, REG)


def fit_seds(demos, n_components: int, max_iter: int, random_state, reg: float) -> SEDS:
    """SEDS with the likelihood objective on a DemoSet's x and ẋ (the stiffness experiment's
    fits). Stopping at ``max_iter`` is the experiment's setting, not a failure, so the
    convergence warning is silenced."""
    X, lengths = demos.stack(["x"])
    dX, _ = demos.stack(["dx"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SEDSConvergenceWarning)
        return SEDS(
            n_components=n_components,
            objective="likelihood",
            reg=reg,
            max_iter=max_iter,
            random_state=random_state,
        ).fit(X, dX, lengths)


def arm_stiffness_map() -> StiffnessMap:
    """Eq. 19–20 with the report's arm settings: s ∈ [50, 300] N/m, σ ∈ [1, 4] (rescaled).

    Default ``k0`` and the report's tanh centre (σ_max − σ_min)/2, as for Fig. 4.
    """
    return StiffnessMap(S_MIN, S_MAX, SIGMA_MIN, SIGMA_MAX)


def reference_trajectory(seds: SEDS, x0, dt: float, n_steps: int) -> np.ndarray:
    """The DS reference x_d, (n_steps + 1, d) [m]: explicit Euler of Eq. 13 from ``x0``.

    Unlike :meth:`SEDS.simulate` it never stops early: the arm needs a reference every step.
    """
    x = np.array(x0, dtype=float)
    out = np.empty((n_steps + 1, x.size))
    out[0] = x
    for i in range(n_steps):
        x = x + dt * seds.predict(x[None])[0]
        out[i + 1] = x
    return out


# ---------------------------------------------------------------------- per-step policy
class StiffnessPolicy:
    """One control step's model queries: ẋ_d = f(x_d) and K(x), D(x) at the measured x.

    Parameters
    ----------
    seds : SEDS
        Fitted, d = 3 [m, m/s].
    smap : StiffnessMap
        Eq. 19–20; its ``sigma_min``, ``sigma_max`` are in rescaled units if
        ``sigma_range`` is given, else in m.
    sigma_range : (float, float), optional
        ``(lo, hi)`` [m]: standard deviations mapped affinely so that ``lo → sigma_min`` and
        ``hi → sigma_max`` (values outside saturate through Eq. 19). Use
        :meth:`calibrate` to take them from a reference trajectory. ``None``: no rescaling.

    Notes
    -----
    Equivalent, to rounding, to ``seds.predict``, ``seds.position_covariance`` and
    ``E diag(smap.eigenvalues(σ')) Eᵀ``, ``smap.damping(K)`` (see :meth:`batch`), but
    evaluated for one point on plain Python floats with one LAPACK call (``dsyev``): about
    10 µs per step against about 75 µs through the public methods, whose argument checks and
    per-call numpy overhead dominate at this size. The 1 kHz loop has 50 µs per step in all.
    The model's and the map's parameters are read once, here: refit or change them, then
    build a new policy.
    """

    def __init__(self, seds: SEDS, smap: StiffnessMap, sigma_range=None):
        if not isinstance(seds, SEDS) or not hasattr(seds, "A_"):
            raise ValueError(f"seds: expected a fitted SEDS, got {seds!r}")
        if not isinstance(smap, StiffnessMap):
            raise TypeError(f"smap: expected a StiffnessMap, got {type(smap).__name__}")
        d = seds.n_features_in_
        if d != 3:
            raise ValueError(f"seds: expected a 3-D (Cartesian) model, got d = {d}")
        self.seds, self.smap = seds, smap
        if sigma_range is None:
            self.sigma_range = None
            self._a, self._b = 0.0, 1.0
        else:
            lo, hi = (float(v) for v in sigma_range)
            if not (0.0 <= lo < hi and math.isfinite(hi)):
                raise ValueError(f"sigma_range: expected 0 ≤ lo < hi, got {sigma_range}")
            self.sigma_range = (lo, hi)
            self._b = (smap.sigma_max - smap.sigma_min) / (hi - lo)
            self._a = smap.sigma_min - lo * self._b

        # Gate of Eq. 14 from the joint GMM's position marginals: with z_k = L_k⁻¹(x − μ_k)
        # (Σ_x^k = L_k L_kᵀ, L_k⁻¹ lower triangular), log h_k = c_k − ½|z_k|² + const,
        # c_k = log π_k − log|L_k|. Stored per component as plain floats (see __call__).
        mu = seds.means_[:, :d]
        L = np.linalg.cholesky(seds.covariances_[:, :d, :d])
        Linv = math.sqrt(0.5) * np.linalg.inv(L)  # folds the ½ into z
        with np.errstate(divide="ignore"):  # a zero prior gives c_k = −inf, h_k = 0
            c = np.log(seds.priors_) - np.log(np.diagonal(L, axis1=1, axis2=2)).sum(1)
        tril = np.tril_indices(d)
        self._gate_params = [
            (float(c[k]), *mu[k].tolist(), *Linv[k][tril].tolist()) for k in range(len(c))
        ]
        self._A = [tuple(A.ravel().tolist()) for A in seds.A_]  # row-major A_k
        upper = np.triu_indices(d)
        self._C = [tuple(C[upper].tolist()) for C in seds.position_covariances_]
        self._target = tuple(seds.target_.tolist())
        # Eq. 19–20 constants, unpacked at once in the loop: σ' = a + b σ, then
        # s = p1 (1 − tanh(g (σ' − c))) + s_min between the saturations.
        self._eq19 = (
            self._a,
            self._b,
            smap.sigma_min,
            smap.sigma_max,
            smap.s_min,
            smap.s_max,
            0.5 * (smap.s_max - smap.s_min),
            2.0 * smap.k0 / smap.s_max,
            smap.sigma_centre,
        )

    @classmethod
    def calibrate(cls, seds: SEDS, smap: StiffnessMap, reference) -> StiffnessPolicy:
        """A policy whose σ rescaling is that of ``smap.rescale`` along ``reference``.

        Parameters
        ----------
        reference : array_like, shape (T, 3)
            Positions [m]; the smallest and largest σ of Σ̂_x over all of them and all
            directions become ``sigma_min`` and ``sigma_max``.
        """
        cov = seds.position_covariance(np.asarray(reference, dtype=float))
        sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(cov), 0.0))
        return cls(seds, smap, (float(sigma.min()), float(sigma.max())))

    # -- fast single-point path (the loop)
    def __call__(self, x_d: np.ndarray, x: np.ndarray):
        """ẋ_d (3,) [m/s] at the reference x_d; K (3, 3) [N/m] and D (3, 3) [N s/m] at x.

        Parameters
        ----------
        x_d, x : ndarray, shape (3,)
            Reference and measured position [m] (finite; not checked, see the class notes).
        """
        xd = x_d.tolist()
        return self._velocity(xd, self._responsibilities(xd)), *self._gains(x.tolist())

    def velocity(self, x_d: np.ndarray) -> np.ndarray:
        """ẋ_d = f(x_d) (3,) [m/s] alone (the constant-stiffness arm's query)."""
        xd = x_d.tolist()
        return self._velocity(xd, self._responsibilities(xd))

    def covariance(self, x: np.ndarray) -> np.ndarray:
        """Σ̂_x(x) of Eq. 16, (3, 3) [m²]."""
        return self._covariance(self._responsibilities(x.tolist()))

    # Plain Python floats throughout: for 3-vectors and a few components each numpy call
    # costs about 1 µs of overhead, more than its arithmetic.
    def _responsibilities(self, x: list) -> list:
        x0, x1, x2 = x
        lw = []
        for c, m0, m1, m2, a00, a10, a11, a20, a21, a22 in self._gate_params:
            u0, u1, u2 = x0 - m0, x1 - m1, x2 - m2
            z0 = a00 * u0
            z1 = a10 * u0 + a11 * u1
            z2 = a20 * u0 + a21 * u1 + a22 * u2
            lw.append(c - (z0 * z0 + z1 * z1 + z2 * z2))
        top = max(lw)  # log-sum-exp shift: finite far from every component
        w = [math.exp(v - top) for v in lw]
        total = sum(w)
        return [v / total for v in w]

    def _velocity(self, x: list, h: list) -> np.ndarray:
        """Eq. 13 with b_k = −A_k x*: Σ_k h_k A_k (x − x*)."""
        t0, t1, t2 = self._target
        u0, u1, u2 = x[0] - t0, x[1] - t1, x[2] - t2
        v0 = v1 = v2 = 0.0
        for hk, (a00, a01, a02, a10, a11, a12, a20, a21, a22) in zip(h, self._A, strict=True):
            v0 += hk * (a00 * u0 + a01 * u1 + a02 * u2)
            v1 += hk * (a10 * u0 + a11 * u1 + a12 * u2)
            v2 += hk * (a20 * u0 + a21 * u1 + a22 * u2)
        return np.array([v0, v1, v2])

    def _covariance(self, h: list) -> np.ndarray:
        """Eq. 16: Σ_k h_k² Σ_x^k."""
        c00 = c01 = c02 = c11 = c12 = c22 = 0.0
        for hk, (s00, s01, s02, s11, s12, s22) in zip(h, self._C, strict=True):
            w = hk * hk
            c00 += w * s00
            c01 += w * s01
            c02 += w * s02
            c11 += w * s11
            c12 += w * s12
            c22 += w * s22
        # A flat list is converted twice as fast as a nested one.
        return np.array([c00, c01, c02, c01, c11, c12, c02, c12, c22]).reshape(3, 3)

    def _gains(self, x: list):
        """K (Eq. 17–20) and D (§2.3) at the position x."""
        w, E, _ = lapack.dsyev(self._covariance(self._responsibilities(x)))  # Eq. 17
        a, b, lo, hi, s_min, s_max, p1, g, c = self._eq19
        s = []
        for lam in w.tolist():
            sigma = a + b * math.sqrt(lam if lam > 0.0 else 0.0)
            if sigma > hi:
                s.append(s_min)
            elif sigma < lo:
                s.append(s_max)
            else:
                s.append(p1 * (1.0 - math.tanh(g * (sigma - c))) + s_min)  # Eq. 19–20
        # K = E S Eᵀ (Eq. 18) and D = E 2√S Eᵀ, entry by entry (both symmetric).
        s0, s1, s2 = s
        d0, d1, d2 = 2.0 * math.sqrt(s0), 2.0 * math.sqrt(s1), 2.0 * math.sqrt(s2)
        (e00, e01, e02), (e10, e11, e12), (e20, e21, e22) = E.tolist()
        k00 = s0 * e00 * e00 + s1 * e01 * e01 + s2 * e02 * e02
        k01 = s0 * e00 * e10 + s1 * e01 * e11 + s2 * e02 * e12
        k02 = s0 * e00 * e20 + s1 * e01 * e21 + s2 * e02 * e22
        k11 = s0 * e10 * e10 + s1 * e11 * e11 + s2 * e12 * e12
        k12 = s0 * e10 * e20 + s1 * e11 * e21 + s2 * e12 * e22
        k22 = s0 * e20 * e20 + s1 * e21 * e21 + s2 * e22 * e22
        q00 = d0 * e00 * e00 + d1 * e01 * e01 + d2 * e02 * e02
        q01 = d0 * e00 * e10 + d1 * e01 * e11 + d2 * e02 * e12
        q02 = d0 * e00 * e20 + d1 * e01 * e21 + d2 * e02 * e22
        q11 = d0 * e10 * e10 + d1 * e11 * e11 + d2 * e12 * e12
        q12 = d0 * e10 * e20 + d1 * e11 * e21 + d2 * e12 * e22
        q22 = d0 * e20 * e20 + d1 * e21 * e21 + d2 * e22 * e22
        KD = np.array(
            [k00, k01, k02, k01, k11, k12, k02, k12, k22]
            + [q00, q01, q02, q01, q11, q12, q02, q12, q22]
        ).reshape(2, 3, 3)
        return KD[0], KD[1]

    # -- batched reference path (public methods; figures and tests)
    def rescale(self, sigma) -> np.ndarray:
        """The frozen affine map of σ [m] onto the map's σ units (clipped at 0)."""
        return np.maximum(self._a + self._b * np.asarray(sigma, dtype=float), 0.0)

    def batch(self, X_d, X):
        """ẋ_d (N, 3), K (N, 3, 3), D (N, 3, 3) through the models' public methods.

        Parameters
        ----------
        X_d, X : array_like, shape (N, 3)
            Reference and measured positions [m].
        """
        v = self.seds.predict(X_d)
        cov = self.seds.position_covariance(X)
        E, sigma, _ = self.smap.decompose(cov)
        s = self.smap.eigenvalues(self.rescale(sigma))
        K = (E * s[:, None, :]) @ np.swapaxes(E, 1, 2)
        K = 0.5 * (K + np.swapaxes(K, 1, 2))
        return v, K, self.smap.damping(K)


# -------------------------------------------------------------------------- the runs
def _controller(arm) -> CartesianImpedance:
    """Eq. 21–22 at the flange, orientation held at TOOL_DOWN, posture at home."""
    from compliant.sim.arm import TOOL_DOWN

    return CartesianImpedance(arm, frame=FRAME, orientation=TOOL_DOWN, posture=arm.home)


def _run(
    arm,
    policy: StiffnessPolicy,
    n_steps: int,
    constant=None,
    impulse: bool = False,
    limits: FailureLimits = DEFAULT_LIMITS,
):
    """One run from home at rest; flange positions, the reference, timing windows, and why
    the run failed (``failure``: the arm's :meth:`~compliant.sim.MujocoArm.failure_reasons`
    plus the flange's largest distance from the reference, by ``limits``).

    Parameters
    ----------
    constant : (K, D), optional
        Gains [N/m, N s/m] used instead of the policy's stiffness (the reference still comes
        from the policy).
    impulse : bool
        Push the flange with IMPULSE_FORCE for IMPULSE_DURATION from IMPULSE_START.
    """
    arm.reset()
    ctrl = _controller(arm)
    dt = arm.dt
    i_imp = round(IMPULSE_START / dt) if impulse else -1
    X = np.empty((n_steps + 1, 3))
    Xd = np.empty((n_steps + 1, 3))
    Q = np.empty((n_steps + 1, arm.n_joints))  # for the optional video
    windows = []
    fk, torque, step, velocity = arm.forward_kinematics, ctrl.torque, arm.step, policy.velocity
    x_d = np.array(POINT_TO_POINT_START, dtype=float)
    tic = time.perf_counter()
    for i in range(n_steps):
        if i == i_imp:
            arm.apply_wrench(FRAME, IMPULSE_FORCE, IMPULSE_DURATION)
        q, qd = arm.q, arm.qd
        x = fk(q, FRAME)[0]
        if constant is None:
            v_d, K, D = policy(x_d, x)
        else:
            v_d, (K, D) = velocity(x_d), constant
        step(torque(q, qd, x_d, v_d, K, D))
        X[i] = x
        Xd[i] = x_d
        Q[i] = q
        x_d = x_d + dt * v_d
        if (i + 1) % TIMING_WINDOW == 0:
            toc = time.perf_counter()
            windows.append((toc - tic) / TIMING_WINDOW)
            tic = toc
    X[n_steps] = fk(arm.q, FRAME)[0]
    Xd[n_steps] = x_d
    Q[n_steps] = arm.q
    report = arm.report()
    failure = arm.failure_reasons(limits)
    deviation = float(np.linalg.norm(X - Xd, axis=1).max())
    failure += ["the flange " + r for r in failure_reasons(limits, deviation_m=deviation)]
    if ctrl.n_refused:
        failure.append(f"the controller refused {ctrl.n_refused} non-finite commands")
    return {
        "x": X,
        "x_d": Xd,
        "q": Q,
        "windows": np.array(windows),
        "saturated_steps": int(report["saturated_steps"]),
        "refused_commands": int(report["refused_commands"] + ctrl.n_refused),
        "failure": failure,
    }


def acceleration(X: np.ndarray, dt: float) -> np.ndarray:
    """Second differences of positions sampled every ``dt``, (T, 3) [m/s²].

    Row i is ``(x_{i+1} − 2 x_i + x_{i−1}) / dt²``, the acceleration of step i (for the joints
    of MuJoCo's semi-implicit Euler exactly ``q̈_i``); the end rows repeat their neighbours.
    """
    a = np.empty_like(X)
    a[1:-1] = (X[2:] - 2.0 * X[1:-1] + X[:-2]) / (dt * dt)
    a[0], a[-1] = a[1], a[-2]
    return a


def run_stiffness_on_arm(
    seds: SEDS,
    smap: StiffnessMap,
    quick: bool = False,
    constant_stiffness: float = K_CONSTANT,
    limits: FailureLimits = DEFAULT_LIMITS,
):
    """Report §2.4 on the LWR4+: variable vs constant stiffness, free and with a collision.

    Parameters
    ----------
    seds : SEDS
        The fitted Fig. 5 model (3-D, metres), e.g. :func:`point_to_point_model` or
        ``run_stiffness(...).data["fig5"]["model"]``.
    smap : StiffnessMap
        Eq. 19–20 with σ in rescaled units (module docstring), e.g.
        :func:`arm_stiffness_map`.
    quick : bool
        Runs of 8 s instead of 10 s of simulated time.
    constant_stiffness : float
        Stiffness of the constant arm [N/m] (the report's 300; the tests give it others to
        show the claims failing).
    limits : FailureLimits
        When a run counts as failed (:mod:`compliant.sim.failure`).

    Returns
    -------
    metrics : dict
        JSON-serialisable: ``variable`` and ``constant`` (``final_error_m``,
        ``tracking_error_rms_m``, ..., ``diverged`` and ``failure``: why that arm's free or
        pushed run failed), ``collision.variable`` and ``collision.constant``
        (``peak_deviation_m``, ``peak_acceleration_mps2``, ...), ``diverged`` (any run
        failed), ``control_us_per_step``, ``realtime_factor`` and ``arm`` (settings and
        timing details). Definitions in the module docstring.
    data : dict
        For :func:`compliant.plots.arm_stiffness.figures`: ``t`` (T,) [s]; ``x_d`` (T, 3) [m];
        ``goal`` (3,) [m]; ``impulse`` (start, end) [s]; ``impulse_force`` (3,) [N];
        ``stiffness_eigenvalues`` (T, 3) [N/m] of the variable arm's K along its free run;
        and per arm, ``"variable"`` and ``"constant"``: ``x``, ``x_impulse`` (T, 3) [m] of the
        free and the impulse run, ``a``, ``a_impulse`` (T, 3) [m/s²], ``tracking_error`` (T,)
        [m].
    """
    from compliant.sim import MujocoArm  # the simulator is loaded only when the arm runs

    arm = MujocoArm.lwr4()
    dt = arm.dt
    n_steps = round((DURATION_QUICK if quick else DURATION) / dt)
    reference = reference_trajectory(seds, POINT_TO_POINT_START, dt, n_steps)
    policy = StiffnessPolicy.calibrate(seds, smap, reference)
    K_c = check_positive("constant_stiffness", constant_stiffness) * np.eye(3)
    constant = (K_c, smap.damping(K_c))
    goal = np.asarray(POINT_TO_POINT_GOAL, dtype=float)

    runs = {}
    for name, gains in (("variable", None), ("constant", constant)):
        runs[name] = {
            "free": _run(arm, policy, n_steps, gains, limits=limits),
            "impulse": _run(arm, policy, n_steps, gains, impulse=True, limits=limits),
        }

    t = dt * np.arange(n_steps + 1)
    i0 = round(IMPULSE_START / dt)
    i1 = i0 + round(IMPULSE_DURATION / dt)  # first step without the push
    x_d = runs["variable"]["free"]["x_d"]  # the loop's own reference, the same in every run
    metrics: dict = {"collision": {}}
    data: dict = {
        "t": t,
        "x_d": x_d,
        "goal": goal,
        "impulse": (IMPULSE_START, IMPULSE_START + IMPULSE_DURATION),
        "impulse_force": IMPULSE_FORCE.copy(),
    }
    for name, r in runs.items():
        free, imp = r["free"], r["impulse"]
        err = np.linalg.norm(free["x"] - x_d, axis=1)
        a_free, a_imp = acceleration(free["x"], dt), acceleration(imp["x"], dt)
        dev = np.linalg.norm(imp["x"] - free["x"], axis=1)
        da = np.linalg.norm(a_imp - a_free, axis=1)
        metrics[name] = {
            "final_error_m": float(np.linalg.norm(free["x"][-1] - goal)),
            "final_tracking_error_m": float(err[-1]),
            "tracking_error_rms_m": float(np.sqrt(np.mean(err**2))),
            "tracking_error_max_m": float(err.max()),
            "saturated_steps": free["saturated_steps"] + imp["saturated_steps"],
            "refused_commands": free["refused_commands"] + imp["refused_commands"],
            "failure": [f"free run: {r}" for r in free["failure"]]
            + [f"pushed run: {r}" for r in imp["failure"]],
        }
        metrics[name]["diverged"] = bool(metrics[name]["failure"])
        metrics["collision"][name] = {
            "peak_deviation_m": float(dev[i0:].max()),
            "peak_deviation_time_s": float(t[i0 + int(np.argmax(dev[i0:]))]),
            "peak_deviation_from_reference_m": float(
                np.linalg.norm(imp["x"][i0:] - x_d[i0:], axis=1).max()
            ),
            "peak_acceleration_mps2": float(da[i1:].max()),
            "peak_acceleration_during_impulse_mps2": float(da[i0:i1].max()),
            "final_error_m": float(np.linalg.norm(imp["x"][-1] - goal)),
        }
        data[name] = {
            "x": free["x"],
            "q_impulse": imp["q"],
            "x_impulse": imp["x"],
            "a": a_free,
            "a_impulse": a_imp,
            "tracking_error": err,
        }
    # K along the variable arm's free run, recomputed through the public methods.
    _, K_var, _ = policy.batch(x_d, runs["variable"]["free"]["x"])
    s = np.linalg.eigvalsh(K_var)
    data["stiffness_eigenvalues"] = s
    metrics["variable"]["stiffness_eigenvalue_range_N_per_m"] = [float(s.min()), float(s.max())]

    windows = np.concatenate([runs["variable"][k]["windows"] for k in ("free", "impulse")])
    per_step = float(windows.min())
    metrics["diverged"] = metrics["variable"]["diverged"] or metrics["constant"]["diverged"]
    metrics["control_us_per_step"] = per_step * 1e6
    metrics["realtime_factor"] = dt / per_step
    metrics["arm"] = {
        "control_us_per_step_mean": float(windows.mean()) * 1e6,
        "duration_s": float(t[-1]),
        "dt_s": dt,
        "sigma_range_m": list(policy.sigma_range),
        "stiffness_map": repr(smap),
        "constant_stiffness_N_per_m": float(constant_stiffness),
        "reference_vs_seds_predict_max_m": float(np.abs(x_d - reference).max()),
    }
    return metrics, data


def void_claims(claims: list[Claim], reasons: list[str], what: str = "the run") -> list[Claim]:
    """The claims of a failed run: none holds, and each says why (``reasons``, from
    :mod:`compliant.sim.failure`). Unchanged when ``reasons`` is empty.

    A run that blew up, hit its joint limits or saturated its motors measured nothing the
    report claims, whatever its final numbers say (MuJoCo resets an unstable state silently,
    so such a run can end near its goal).
    """
    if not reasons:
        return list(claims)
    why = f" — {what} failed: " + "; ".join(reasons)
    return [Claim(c.text, c.measured + why, False) for c in claims]


def arm_claims(metrics: dict) -> list[Claim]:
    """The Fig. 6–7 claims of report §2.4 checked on ``metrics`` of :func:`run_stiffness_on_arm`.

    Each is a finding that a wrong controller fails (tested): a model with a wrong target
    fails "both reach the goal", a constant arm softer than the variable one fails "the
    constant arm tracks more closely", and a variable stiffness that is not more compliant
    than the constant one fails both Fig. 7 claims. If any of the four runs failed
    (``diverged``), none of the claims holds.

    The loop's speed is a goal of ours, not a claim of the report: it is measured in
    ``benchmarks/bench_arm_loop.py`` (and reported here as ``realtime_factor``), never asserted
    by a run whose machine may be busy.
    """
    claims = [
        reach_claim(metrics),
        tracking_claim(metrics),
        deviation_claim(metrics),
        acceleration_claim(metrics),
    ]
    reasons = [
        f"{name} arm, {r}" for name in ("variable", "constant") for r in metrics[name]["failure"]
    ]
    return void_claims(claims, reasons, "a run")


def reach_claim(metrics: dict) -> Claim:
    """Fig. 6: both arms end within :data:`GOAL_TOLERANCE` of the goal (free runs)."""
    v, c = metrics["variable"], metrics["constant"]
    return Claim(
        f"Fig. 6: both arms reach the goal (final error ≤ {GOAL_TOLERANCE * 1e3:g} mm)",
        f"variable {v['final_error_m'] * 1e3:.3f} mm, constant {c['final_error_m'] * 1e3:.3f} mm",
        bool(max(v["final_error_m"], c["final_error_m"]) <= GOAL_TOLERANCE),
    )


def tracking_claim(metrics: dict) -> Claim:
    """Fig. 6: the constant stiff arm's RMS |x − x_d| is the smaller one."""
    v, c = metrics["variable"], metrics["constant"]
    return Claim(
        "Fig. 6: the constant stiff arm tracks the DS reference more closely (RMS |x − x_d|)",
        f"constant {c['tracking_error_rms_m'] * 1e3:.2f} mm, variable "
        f"{v['tracking_error_rms_m'] * 1e3:.2f} mm",
        bool(c["tracking_error_rms_m"] < v["tracking_error_rms_m"]),
    )


def deviation_claim(metrics: dict) -> Claim:
    """Fig. 7: the push moves the variable arm farther from its own free run."""
    cv, cc = metrics["collision"]["variable"], metrics["collision"]["constant"]
    return Claim(
        "Fig. 7: after the impulse the variable-stiffness arm deviates more (peak |x − x_free|)",
        f"variable {cv['peak_deviation_m'] * 1e3:.2f} mm, constant "
        f"{cc['peak_deviation_m'] * 1e3:.2f} mm",
        bool(cv["peak_deviation_m"] > cc["peak_deviation_m"]),
    )


def acceleration_claim(metrics: dict) -> Claim:
    """Fig. 7: once the push has ended the variable arm's reaction accelerates it less."""
    cv, cc = metrics["collision"]["variable"], metrics["collision"]["constant"]
    return Claim(
        "Fig. 7: after the impulse the variable-stiffness arm accelerates less (peak "
        "|a − a_free| once the push has ended)",
        f"variable {cv['peak_acceleration_mps2']:.2f} m/s², constant "
        f"{cc['peak_acceleration_mps2']:.2f} m/s²",
        bool(cv["peak_acceleration_mps2"] < cc["peak_acceleration_mps2"]),
    )


def arm_summary(metrics: dict) -> str:
    """A few sentences for ``report.md`` on the arm half."""
    return (
        "On the simulated LWR4+ the Fig. 5 SEDS drives the flange from x(0) to g at 1 kHz "
        "(reference integrated from x(0) at δt = 1 ms; orientation held constant); K(x) from "
        "Σ̂_x at the measured position (σ rescaled into [1, 4] along the reference, s ∈ "
        "[50, 300] N/m), D with eigenvalues 2√s (the report's unit-mass rule), compared "
        "with K = diag(300, 300, 300) N/m. A 20 N push along x₁ for 5 ms at t = 0.5 s "
        "tests the collision; deviation and acceleration are measured against the same "
        f"arm's run without the push. Loop: {metrics['control_us_per_step']:.1f} µs per step, "
        f"{metrics['realtime_factor']:.1f}× real time." + _failure_sentence(metrics)
    )


def _failure_sentence(metrics: dict) -> str:
    reasons = [
        f"{name} arm, {r}" for name in ("variable", "constant") for r in metrics[name]["failure"]
    ]
    if not reasons:
        return " No run failed (no MuJoCo warning, joint limit, saturation or divergence)."
    return " A RUN FAILED (diverged), so the arm's claims do not hold: " + "; ".join(reasons) + "."
