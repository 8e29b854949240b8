"""Compiled tick of :class:`~compliant.policies.stiffness.StiffnessPolicy` (issue 21, item 5).

One tick asks SEDS for ẋ_d = f(x_d) (Eq. 13–14) and the stiffness map for K(x), D(x)
(Eq. 16–20): a handful of components and 3-vectors, whose cost in Python floats and NumPy is
call overhead (17 µs a tick). Here the same arithmetic, in the same order, is compiled by
Numba: the gate, the velocity and Σ̂_x exactly as the Python floats did it, the eigenvectors
of Σ̂_x by Jacobi rotations (:func:`compliant.linalg_kernel.eigh_jacobi`; LAPACK's ``dsyev``
before, so K and D agree with the earlier policy to rounding, not bit for bit).

The model, the map and the σ rescaling are one flat array of parameters (:func:`pack`),
read once when the policy is made.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.control.law_kernel import cartesian_impedance as _cartesian_impedance
from compliant.linalg_kernel import eigh_jacobi as _eigh

_LOG2 = math.log(2.0)
#: Header of the packed parameters: number of components, whether Eq. 19 is the printed
#: form, the ten Eq. 19–20 constants (``StiffnessPolicy._eq19``), the target; then per
#: component the gate (10: c_k, μ_k, the lower triangle of √½ L_k⁻¹), A_k (9, row-major) and
#: the upper triangle of Σ_x^k (6).
P_K, P_PRINTED, P_EQ19, P_TARGET, P_HEADER = 0, 1, 2, 12, 15
GATE, AMAT, COV = 10, 9, 6

_IN1 = types.Array(types.float64, 1, "C", readonly=True)
_ANY1 = types.Array(types.float64, 1, "A", readonly=True)  # a point, in any memory layout
_OUT1 = types.Array(types.float64, 1, "C")
_OUT2 = types.Array(types.float64, 2, "C")


def pack(n_components: int, printed: bool, eq19, target, gate, A, C) -> np.ndarray:
    """The flat parameter array of the kernels (module docstring): ``eq19`` (10,), ``target``
    (3,), ``gate`` (k, 10), ``A`` (k, 9), ``C`` (k, 6)."""
    head = [float(n_components), 1.0 if printed else 0.0, *eq19, *target]
    parts = [np.asarray(head, dtype=float)] + [
        np.asarray(a, dtype=float).reshape(-1) for a in (gate, A, C)
    ]
    return np.ascontiguousarray(np.concatenate(parts))


@njit(cache=True)
def _responsibilities(x0, x1, x2, p, h) -> None:
    """h_k(x) of Eq. 14 into ``h`` (k,): the gate's log-weights, shifted by their maximum."""
    k = int(p[P_K])
    top = -np.inf
    for j in range(k):
        g = P_HEADER + GATE * j
        c, m0, m1, m2 = p[g], p[g + 1], p[g + 2], p[g + 3]
        a00, a10, a11, a20, a21, a22 = p[g + 4], p[g + 5], p[g + 6], p[g + 7], p[g + 8], p[g + 9]
        u0, u1, u2 = x0 - m0, x1 - m1, x2 - m2
        z0 = a00 * u0
        z1 = a10 * u0 + a11 * u1
        z2 = a20 * u0 + a21 * u1 + a22 * u2
        h[j] = c - (z0 * z0 + z1 * z1 + z2 * z2)
        if j == 0 or h[j] > top:
            top = h[j]
    total = 0.0
    for j in range(k):
        h[j] = math.exp(h[j] - top)
        total += h[j]
    for j in range(k):
        h[j] = h[j] / total


@njit(cache=True)
def _velocity(x, p, v) -> None:
    """Eq. 13 with b_k = −A_k x*: Σ_k h_k A_k (x − x*) into ``v`` (3,)."""
    k = int(p[P_K])
    h = np.empty(k)
    _responsibilities(x[0], x[1], x[2], p, h)
    u0 = x[0] - p[P_TARGET]
    u1 = x[1] - p[P_TARGET + 1]
    u2 = x[2] - p[P_TARGET + 2]
    v0 = v1 = v2 = 0.0
    base = P_HEADER + GATE * k
    for j in range(k):
        a = base + AMAT * j
        hk = h[j]
        v0 += hk * (p[a] * u0 + p[a + 1] * u1 + p[a + 2] * u2)
        v1 += hk * (p[a + 3] * u0 + p[a + 4] * u1 + p[a + 5] * u2)
        v2 += hk * (p[a + 6] * u0 + p[a + 7] * u1 + p[a + 8] * u2)
    v[0], v[1], v[2] = v0, v1, v2


@njit(cache=True)
def _covariance(x, p, S) -> None:
    """Eq. 16: Σ̂_x(x) = Σ_k h_k² Σ_x^k into ``S`` (3, 3)."""
    k = int(p[P_K])
    h = np.empty(k)
    _responsibilities(x[0], x[1], x[2], p, h)
    c00 = c01 = c02 = c11 = c12 = c22 = 0.0
    base = P_HEADER + (GATE + AMAT) * k
    for j in range(k):
        c = base + COV * j
        w = h[j] * h[j]
        c00 += w * p[c]
        c01 += w * p[c + 1]
        c02 += w * p[c + 2]
        c11 += w * p[c + 3]
        c12 += w * p[c + 4]
        c22 += w * p[c + 5]
    S[0, 0], S[0, 1], S[0, 2] = c00, c01, c02
    S[1, 0], S[1, 1], S[1, 2] = c01, c11, c12
    S[2, 0], S[2, 1], S[2, 2] = c02, c12, c22


@njit(cache=True)
def _eigenvalue(lam, p) -> float:
    """s of Eq. 19–20 for one eigenvalue λ of Σ̂_x [m²]: σ' = a + b √λ, then the printed or
    the continuous form (``StiffnessMap.weight``, in the log domain) between the saturations."""
    q = P_EQ19
    a, b, lo, hi, s_min, s_max = p[q], p[q + 1], p[q + 2], p[q + 3], p[q + 4], p[q + 5]
    p1, g, c, offset = p[q + 6], p[q + 7], p[q + 8], p[q + 9]
    sigma = a + b * math.sqrt(lam if lam > 0.0 else 0.0)
    if p[P_PRINTED] != 0.0:  # Eq. 19–20 as printed: steps at both saturations
        if sigma > hi:
            return s_min
        if sigma < lo:
            return s_max
        return p1 * (1.0 - math.tanh(g * (sigma - c))) + s_min
    if sigma >= hi:
        return s_min
    if sigma <= lo:
        return s_max
    u = g * (sigma - lo)
    pp = abs(g * (sigma - c))
    log_w = (u + math.log(-math.expm1(-2.0 * u)) - _LOG2) - (
        pp + math.log1p(math.exp(-2.0 * pp)) - _LOG2
    )
    wk = min(math.exp(log_w + offset), 1.0)
    return (1.0 - wk) * s_max + wk * s_min


@njit(cache=True)
def _gains(x, p, K, D) -> None:
    """K (Eq. 17–20) and D (§2.3, eigenvalues 2√s) at the position x into (3, 3) each."""
    S = np.empty((3, 3))
    _covariance(x, p, S)
    w = np.empty(3)
    E = np.empty((3, 3))
    _eigh(S, w, E)  # Eq. 17
    s0, s1, s2 = _eigenvalue(w[0], p), _eigenvalue(w[1], p), _eigenvalue(w[2], p)
    d0, d1, d2 = 2.0 * math.sqrt(s0), 2.0 * math.sqrt(s1), 2.0 * math.sqrt(s2)
    # K = E S Eᵀ (Eq. 18) and D = E 2√S Eᵀ, entry by entry (both symmetric).
    for r in range(3):
        for c in range(r, 3):
            k = s0 * E[r, 0] * E[c, 0] + s1 * E[r, 1] * E[c, 1] + s2 * E[r, 2] * E[c, 2]
            d = d0 * E[r, 0] * E[c, 0] + d1 * E[r, 1] * E[c, 1] + d2 * E[r, 2] * E[c, 2]
            K[r, c] = K[c, r] = k
            D[r, c] = D[c, r] = d


@njit(types.boolean(_ANY1, _ANY1, _IN1, _OUT2), cache=True)
def tick(x_d, x, p, out) -> bool:
    """One control tick: ẋ_d = f(x_d) into ``out[0]``, K(x) into ``out[1:4]`` and D(x) into
    ``out[4:7]`` (``out`` (7, 3)); False (nothing done) unless x_d and x are (3,). Inputs
    finite (not checked: NaN in, NaN out)."""
    if x_d.shape[0] != 3 or x.shape[0] != 3:
        return False
    _velocity(x_d, p, out[0])
    _gains(x, p, out[1:4], out[4:7])
    return True


@njit(types.boolean(_ANY1, _IN1, _OUT1), cache=True)
def velocity(x_d, p, out) -> bool:
    """ẋ_d = f(x_d) (3,) into ``out``; False unless x_d is (3,)."""
    if x_d.shape[0] != 3:
        return False
    _velocity(x_d, p, out)
    return True


@njit(types.boolean(_ANY1, _IN1, _OUT2), cache=True)
def covariance(x, p, out) -> bool:
    """Σ̂_x(x) of Eq. 16 (3, 3) into ``out``; False unless x is (3,)."""
    if x.shape[0] != 3:
        return False
    _covariance(x, p, out)
    return True


#: Layout of a tick's record (:func:`impedance_tick`, ``StiffnessImpedance.row``): the
#: measured position x, the reference x_d and its velocity ẋ_d, the applied K and D
#: (row-major), the law's wrench F (force, torque), then the joint positions q.
R_X, R_XD, R_VD, R_K, R_D, R_F, R_Q = 0, 3, 6, 9, 18, 27, 33
_IN2 = types.Array(types.float64, 2, "C", readonly=True)


@njit(
    types.int64(
        *(_OUT1, types.boolean, types.float64, types.boolean, _IN1),  # x_d, ..., the policy
        *(_IN1, _IN1, _IN1, _IN2, _IN2, _IN2, _IN1),  # q, qd, the robot's x, R, J, M, bias
        *(_OUT1, _OUT1, _OUT1),  # the law's parameters, tau, the record
    ),
    cache=True,
)
def impedance_tick(x_d, advance, dt, variable, p, q, qd, x, R, J, M, bias, const, tau, row) -> int:
    """One tick of the §2.4 skill: ẋ_d = f(x_d), K(x) and D(x) at the measured x (unless the
    gains are given), then :func:`compliant.control.law_kernel.cartesian_impedance`.

    Parameters
    ----------
    x_d : (3,)
        This tick's reference [m]; advanced in place when ``advance``: x_d + δt ẋ_d (explicit
        Euler, the loop's integration), after the law has used it.
    variable : bool
        K and D from the map at x; else the record's K and D are the gains (left there).
    p : the policy's parameters (:func:`pack`)
    q, qd, x, R, J, M, bias, const, tau
        As :func:`~compliant.control.law_kernel.cartesian_impedance`.
    row : (R_Q + n,)
        The tick's record (layout ``R_*``): x, x_d (before the step), ẋ_d, K, D, the law's
        wrench F (written on OK only: the record keeps the last accepted one), q.

    Returns
    -------
    int
        The law's status (:mod:`compliant.control.law_kernel`).
    """
    v = row[R_VD : R_VD + 3]
    K = row[R_K : R_K + 9].reshape(3, 3)
    D = row[R_D : R_D + 9].reshape(3, 3)
    _velocity(x_d, p, v)
    if variable:
        _gains(x, p, K, D)
    F = np.empty(6)
    status = _cartesian_impedance(q, qd, x_d, v, K, D, x, R, J, M, bias, const, False, tau, F)
    if status == 0:  # the record keeps the last accepted wrench
        for r in range(6):
            row[R_F + r] = F[r]
    for r in range(3):
        row[R_X + r] = x[r]
        row[R_XD + r] = x_d[r]
    for i in range(q.shape[0]):
        row[R_Q + i] = q[i]
    if advance:
        for r in range(3):
            x_d[r] = x_d[r] + dt * v[r]
    return status
