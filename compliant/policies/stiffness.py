"""The SEDS state-dependent stiffness skill of report §2 as a per-tick policy.

One control tick of the §2.4 arm (and of ``compliant simulate`` with a SEDS model) asks the
learnt dynamical system for the reference velocity ẋ_d = f(x_d) (Eq. 13–14) and the stiffness
map for K(x) and D(x) at the measured position (Eq. 16–20, §2.3): :class:`StiffnessPolicy`
answers both for one point, from the fitted model's and the map's public parameters; it agrees
with :meth:`SEDS.predict`, :meth:`SEDS.position_covariance`, :meth:`StiffnessMap.eigenvalues`
and :meth:`StiffnessMap.damping` to rounding (tested), at a fraction of their per-call cost
(their argument checking dominates for one point).

:class:`StiffnessImpedance` runs a whole tick of the skill on a Cartesian impedance law: the
policy, the law (:class:`~compliant.control.CartesianImpedance`, Eq. 21–22) and the reference's
Euler step in one compiled call, with a record row for the loop to keep.

Beside them: the report's §2.4 model and map (:func:`point_to_point_model`,
:func:`arm_stiffness_map`), the reference the loop follows (:func:`reference_trajectory`) and
the finite-difference acceleration its runs are scored with (:func:`acceleration`). Used alike
by :mod:`compliant.experiments.arm_stiffness`, :mod:`compliant.skills` and
``benchmarks/bench_arm_loop.py``; no simulator is imported here.

References: S. M. Khansari-Zadeh and A. Billard, "Learning stable nonlinear dynamical systems
with Gaussian mixture models", IEEE T-RO 27(5), 2011 (Eq. 13–15); the report's §2.2–2.3 for
Eq. 16–20.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from compliant.checks import check_positive
from compliant.data.synthetic import point_to_point_3d
from compliant.gains.stiffness import StiffnessMap
from compliant.models import STABLE_DS
from compliant.models.seds import SEDS, SEDSConvergenceWarning

#: Settings of the Fig. 5 fit, the same as ``compliant.experiments.stiffness`` (K = 2,
#: likelihood objective, reg = 1e-6 m², 200 iterations with ``quick``, else 500).
N_COMPONENTS = 2
REG = 1e-6  # m²
MAX_ITER, MAX_ITER_QUICK = 500, 200

S_MIN, S_MAX = 50.0, 300.0  # N/m, report §2.4
SIGMA_MIN, SIGMA_MAX = 1.0, 4.0  # rescaled standard deviations, report §2.4 (Fig. 5d)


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

    Default ``k0``, the report's tanh centre (σ_max − σ_min)/2, as for Fig. 4, and the
    continuous form of the map (:class:`~compliant.gains.stiffness.StiffnessMap`).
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
    seds : SEDS or LPVDS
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
    evaluated for one point in one Numba-compiled call
    (:mod:`compliant.policies.stiffness_kernel`; the velocity and Σ̂_x in the same order of
    operations as the Python floats before it, the eigen-decomposition by Jacobi rotations):
    about 2–4 µs per call against about 300 µs through the public methods, whose argument
    checks and per-call numpy overhead dominate at this size (``benchmarks/bench_arm_loop.py``).
    The model's and the map's parameters are read once, here, into one flat array: refit or
    change them, then build a new policy.
    """

    def __init__(self, seds: SEDS, smap: StiffnessMap, sigma_range=None):
        if not isinstance(seds, STABLE_DS) or not hasattr(seds, "A_"):
            raise ValueError(f"seds: expected a fitted SEDS or LPVDS, got {seds!r}")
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
        # c_k = log π_k − log|L_k|.
        mu = seds.means_[:, :d]
        L = np.linalg.cholesky(seds.covariances_[:, :d, :d])
        Linv = math.sqrt(0.5) * np.linalg.inv(L)  # folds the ½ into z
        with np.errstate(divide="ignore"):  # a zero prior gives c_k = −inf, h_k = 0
            c = np.log(seds.priors_) - np.log(np.diagonal(L, axis1=1, axis2=2)).sum(1)
        tril = np.tril_indices(d)
        gate = np.column_stack([c, mu, Linv[:, tril[0], tril[1]]])
        upper = np.triu_indices(d)
        C = seds.position_covariances_[:, upper[0], upper[1]]
        # Eq. 19–20 constants: σ' = a + b σ, then between the saturations
        # s = p1 (1 − tanh(g (σ' − c))) + s_min as printed, or the continuous
        # s = (1 − w) s_max + w s_min with log w = log sinh(g (σ' − σ_min)) − log cosh(g (σ' − c))
        # + log_weight_offset (StiffnessMap.weight).
        eq19 = (
            self._a,
            self._b,
            smap.sigma_min,
            smap.sigma_max,
            smap.s_min,
            smap.s_max,
            0.5 * (smap.s_max - smap.s_min),
            smap.gain,
            smap.sigma_centre,
            smap.log_weight_offset,
        )
        # The compiled tick (Numba, imported here: only a process that runs a policy pays).
        from compliant.policies import stiffness_kernel

        self._kernel = stiffness_kernel
        self._params = stiffness_kernel.pack(
            len(c), smap.form == "report", eq19, seds.target_, gate, seds.A_.reshape(-1, 9), C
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

        Returns
        -------
        v_d, K, D : ndarray
            New arrays every call (views of one (7, 3) block).
        """
        out = np.empty((7, 3))
        kern = self._kernel
        try:
            done = kern.tick(x_d, x, self._params, out)
        except TypeError:  # not float64 (3,) arrays in memory order: checked and converted
            done = False
        if not done:
            kern.tick(_point("x_d", x_d), _point("x", x), self._params, out)
        return out[0], out[1:4], out[4:7]

    def velocity(self, x_d: np.ndarray) -> np.ndarray:
        """ẋ_d = f(x_d) (3,) [m/s] alone (the constant-stiffness arm's query)."""
        out = np.empty(3)
        try:
            done = self._kernel.velocity(x_d, self._params, out)
        except TypeError:
            done = False
        if not done:
            self._kernel.velocity(_point("x_d", x_d), self._params, out)
        return out

    def covariance(self, x: np.ndarray) -> np.ndarray:
        """Σ̂_x(x) of Eq. 16, (3, 3) [m²]."""
        out = np.empty((3, 3))
        self._kernel.covariance(_point("x", x), self._params, out)
        return out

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


class StiffnessImpedance:
    """The §2.4 skill's whole control tick: the DS reference, K(x), D(x) and Eq. 21–22.

    At each :meth:`torque` call: ẋ_d = f(x_d) at this tick's reference, K and D at the
    measured flange position x (or the given constant gains), the torque of ``controller``
    with them, and the reference advanced by explicit Euler, ``x_d ← x_d + δt ẋ_d`` — what
    ``policy(x_d, x)``, ``controller.torque(q, q̇, x_d, ẋ_d, K, D)`` and the Euler step do
    one after the other, with the same numbers. With a
    :class:`~compliant.control.CartesianImpedance` it is one compiled call on the robot's
    M, J and bias (:func:`compliant.policies.stiffness_kernel.impedance_tick`); with any other
    controller of that signature (an energy tank in front of it,
    :class:`~compliant.control.energy_tank.TankedImpedance`) the three calls in turn.

    Parameters
    ----------
    policy : StiffnessPolicy
    controller : CartesianImpedance or TankedImpedance
    x0 : array_like, shape (3,)
        The reference's start [m].
    gains : (K, D), optional
        Constant gains [N/m, N s/m] instead of the map's (the reference still comes from the
        policy).
    dt : float, optional
        The Euler step [s]; default the controller's robot's ``dt``.

    Attributes
    ----------
    row : ndarray, shape (33 + n,)
        The last tick's record: x [m] (3), x_d [m] (3), ẋ_d [m/s] (3), the K and D the law
        applied (row-major, 9 each: a tank's, behind one), the law's wrench F (6, the last
        accepted one after a refused command), q [rad] (n); :meth:`fields` splits a stack of
        rows. Overwritten at every tick: copy it (``rows[i] = tick.row``).
    x_d : ndarray, shape (3,)
        The reference of the next tick [m].
    """

    def __init__(self, policy: StiffnessPolicy, controller, x0, gains=None, dt=None):
        if not isinstance(policy, StiffnessPolicy):
            raise TypeError(f"policy: expected a StiffnessPolicy, got {type(policy).__name__}")
        if not callable(getattr(controller, "torque", None)):
            raise TypeError(
                f"controller: expected a CartesianImpedance, got {type(controller).__name__}"
            )
        from compliant.control import CartesianImpedance

        self.policy, self.controller = policy, controller
        self._fused = type(controller) is CartesianImpedance
        robot = controller.robot
        dt = getattr(robot, "dt", None) if dt is None else dt
        if dt is None:
            raise ValueError("dt: expected the control period [s] (the robot has no dt)")
        self.dt = check_positive("dt", dt)
        self.n = int(robot.n_joints)
        k = policy._kernel
        self.row = np.zeros(k.R_Q + self.n)
        self._variable = gains is None
        self._K = self.row[k.R_K : k.R_K + 9].reshape(3, 3)  # views: the gains of the tick
        self._D = self.row[k.R_D : k.R_D + 9].reshape(3, 3)
        if gains is not None:
            K, D = (np.asarray(a, dtype=float) for a in gains)
            if K.shape != (3, 3) or D.shape != (3, 3):
                raise ValueError(f"gains: expected two (3, 3) matrices, got {K.shape}, {D.shape}")
            self._K[:], self._D[:] = K, D
            self._gains = (K.copy(), D.copy())
        self.x_d = _point("x0", x0).copy()
        self._given = np.zeros(3)  # a reference given to torque()
        # What the compiled tick reads, looked up once: the law's parameters, its guard and
        # the robot's dynamics (the objects live as long as the controller and the policy).
        self._impedance_tick, self._params = k.impedance_tick, policy._params
        self._row_F = self.row[k.R_F : k.R_F + 6]
        if self._fused:
            self._const, self._guard = controller._const, controller._guard
            self._dynamics = controller._dynamics

    @staticmethod
    def fields(rows: np.ndarray) -> dict:
        """The columns of a stack of rows (T, 33 + n) by name: ``x``, ``x_d``, ``v_d`` (T, 3),
        ``K``, ``D`` (T, 3, 3), ``F`` (T, 6), ``q`` (T, n); views, not copies."""
        from compliant.policies import stiffness_kernel as k

        T = rows.shape[0]
        return {
            "x": rows[:, k.R_X : k.R_X + 3],
            "x_d": rows[:, k.R_XD : k.R_XD + 3],
            "v_d": rows[:, k.R_VD : k.R_VD + 3],
            "K": rows[:, k.R_K : k.R_K + 9].reshape(T, 3, 3),
            "D": rows[:, k.R_D : k.R_D + 9].reshape(T, 3, 3),
            "F": rows[:, k.R_F : k.R_F + 6],
            "q": rows[:, k.R_Q :],
        }

    def torque(self, q: np.ndarray, qd: np.ndarray, x_d=None) -> np.ndarray:
        """The command (n,) [N m] of this tick at the measured q (n,) [rad], q̇ (n,) [rad/s].

        Parameters
        ----------
        x_d : array_like, shape (3,), optional
            This tick's reference [m] (then :attr:`x_d` is not advanced); default the one
            the skill integrates.
        """
        ctrl = self.controller
        # Types and shapes are the compiled call's to check (a TypeError or a status): the
        # arm's own q and q̇ cost no test here.
        if self._fused and ctrl._posture_set and ctrl._orientation is not None:
            advance = x_d is None
            if advance:
                ref = self.x_d
            else:
                ref = self._given
                ref[:] = _point("x_d", x_d)
            x, R, J, M, bias = self._dynamics(q, qd, ctrl.frame)
            tau = np.empty(self.n)
            row = self.row
            try:
                status = self._impedance_tick(
                    ref, advance, self.dt, self._variable, self._params, q, qd,
                    x, R, J, M, bias, self._const, tau, row,
                )  # fmt: skip
            except TypeError:  # not float64 arrays: checked and converted below
                status = -1
            if status == 0:
                self._guard._hold_q = None  # CommandGuard.accept, inlined
                ctrl._wrench_src = self._row_F  # last_wrench, copied when read
                return tau
            if status > 0:
                k = self.policy._kernel
                row[k.R_F : k.R_F + 6] = ctrl.last_wrench  # until a command is accepted
                xd_d = row[k.R_VD : k.R_VD + 3]
                x_ref = row[k.R_XD : k.R_XD + 3]
                args = (q, qd, x_ref, xd_d, self._K, self._D, x, R, J, M, bias, self._const)
                tau = ctrl.settle(status, args, tau, np.empty(6), checked=False)
                if tau is not None:
                    row[k.R_F : k.R_F + 6] = ctrl.last_wrench
                    return tau
        # Not the loop's arrays (or of the wrong shape): the split path checks the arguments
        # and names the one at fault.
        return self._split_tick(q, qd, x_d)

    def _split_tick(self, q, qd, x_d) -> np.ndarray:
        """The tick as three calls: the policy, the controller, the Euler step (any
        controller; arguments checked by them)."""
        k = self.policy._kernel
        ctrl, row = self.controller, self.row
        advance = x_d is None
        ref = self.x_d.copy() if advance else _point("x_d", x_d)
        x = ctrl.robot.forward_kinematics(q, ctrl.frame)[0]
        if self._variable:
            v_d, K, D = self.policy(ref, x)
        else:
            v_d, (K, D) = self.policy.velocity(ref), self._gains
        tau = ctrl.torque(q, qd, ref, v_d, K, D)
        K = getattr(ctrl, "last_stiffness", K)  # what a tank applied
        D = getattr(ctrl, "last_damping", D)
        row[k.R_X : k.R_X + 3] = x
        row[k.R_XD : k.R_XD + 3] = ref
        row[k.R_VD : k.R_VD + 3] = v_d
        row[k.R_K : k.R_K + 9] = np.ravel(K)
        row[k.R_D : k.R_D + 9] = np.ravel(D)
        row[k.R_F : k.R_F + 6] = ctrl.last_wrench
        row[k.R_Q :] = q
        if advance:
            self.x_d[:] = ref + self.dt * v_d
        return tau


def _point(name: str, x) -> np.ndarray:
    """``x`` as a C-contiguous float64 array (3,), for the compiled queries (finiteness is not
    checked: NaN in, NaN out)."""
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape != (3,):
        raise ValueError(f"{name}: expected shape (3,), got {x.shape}")
    return x


# ------------------------------------------------------------------- scoring helper
def acceleration(X: np.ndarray, dt: float) -> np.ndarray:
    """Second differences of positions sampled every ``dt``, (T, 3) [m/s²].

    Row i is ``(x_{i+1} − 2 x_i + x_{i−1}) / dt²``, the acceleration of step i (for the joints
    of MuJoCo's semi-implicit Euler exactly ``q̈_i``); the end rows repeat their neighbours.
    """
    a = np.empty_like(X)
    a[1:-1] = (X[2:] - 2.0 * X[1:-1] + X[:-2]) / (dt * dt)
    a[0], a[-1] = a[1], a[-2]
    return a
