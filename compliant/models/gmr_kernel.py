"""GMR on R^d × S³ for Euclidean inputs, compiled (issue 22, §6: ≤ 30 µs for one query).

The arithmetic of :class:`~compliant.models.gmr_manifold.TangentGMR` (its module docstring
has the equations) in loops compiled by Numba: in NumPy one query costs ~150 small array
operations on (K, 4) quaternions, each a microsecond of call overhead, which put a query at
~2 ms. Here a query is a few thousand flops. Each quaternion block of the output has its own
Gauss–Newton iteration for the weighted Fréchet mean (the blocks' means are independent),
from the chordal mean, until the step is below the tolerance [rad].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.models import riemannian

_SMALL = 1e-8  # as compliant.manifolds._SMALL: below it, series for sin(x)/x


@njit(cache=True)
def _qmul(p, q, out):
    """out = p ⊗ q (w first); out may not alias p or q."""
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]


@njit(cache=True)
def _qexp(v, out):
    """out = Exp(v): the unit quaternion of the rotation vector v [rad]."""
    half = 0.5 * np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    scale = 1.0 - half * half / 6.0 if half < _SMALL else np.sin(half) / half
    out[0] = np.cos(half)
    for i in range(3):
        out[i + 1] = 0.5 * scale * v[i]


@njit(cache=True)
def _qlog_rel(q, g, out):
    """out = rotvec(q ⊗ g*), the shorter way (UnitQuaternion.log(g, q))."""
    r0 = q[0] * g[0] + q[1] * g[1] + q[2] * g[2] + q[3] * g[3]
    r1 = -q[0] * g[1] + q[1] * g[0] - q[2] * g[3] + q[3] * g[2]
    r2 = -q[0] * g[2] + q[1] * g[3] + q[2] * g[0] - q[3] * g[1]
    r3 = -q[0] * g[3] - q[1] * g[2] + q[2] * g[1] + q[3] * g[0]
    if r0 < 0.0:
        r0, r1, r2, r3 = -r0, -r1, -r2, -r3
    s = np.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
    if s < _SMALL:
        factor = 2.0 / r0 * (1.0 + s * s / (3.0 * r0 * r0))
    else:
        factor = 2.0 * np.arctan2(s, r0) / s
    out[0] = factor * r1
    out[1] = factor * r2
    out[2] = factor * r3


@njit(cache=True)
def _transport(g, h, T):
    """T (3, 3): parallel transport from T_g to T_h in rotation-vector coordinates, the
    rotation by half of h ⊗ g* (UnitQuaternion.transport_matrix)."""
    w = h[0] * g[0] + h[1] * g[1] + h[2] * g[2] + h[3] * g[3]
    x = -h[0] * g[1] + h[1] * g[0] - h[2] * g[3] + h[3] * g[2]
    y = -h[0] * g[2] + h[1] * g[3] + h[2] * g[0] - h[3] * g[1]
    z = -h[0] * g[3] - h[1] * g[2] + h[2] * g[1] + h[3] * g[0]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    c = 1.0 / (1.0 + w)
    T[0, 0] = w + c * x * x
    T[0, 1] = c * x * y - z
    T[0, 2] = c * x * z + y
    T[1, 0] = c * x * y + z
    T[1, 1] = w + c * y * y
    T[1, 2] = c * y * z - x
    T[2, 0] = c * x * z - y
    T[2, 1] = c * y * z + x
    T[2, 2] = w + c * z * z


@njit(cache=True)
def predict(
    X,
    centre,
    L2,
    l_off,
    log_w0,
    W2,
    b2,
    mu_out,
    C,
    e_amb,
    e_tan,
    q_amb,
    q_tan,
    weighted,
    max_iter,
    tol,
    mean_out,
    cov_out,
):
    """GMR for N queries X (N, n_in) into mean_out (N, d_out), cov_out (N, t_out, t_out).

    ``centre, L2, l_off, log_w0``: the input gate (``gaussian.Gate``'s arrays, with
    ``log_w0`` its ``log π + log_norm``); ``W2, b2``: every component's tangent conditional
    mean side by side, ``v = x W2 + b2``; ``mu_out`` (K, d_out), ``C`` (K, t_out, t_out); the
    output layout: Euclidean ambient/tangent columns ``e_amb, e_tan`` and the first ambient
    and tangent column of each quaternion block ``q_amb, q_tan``.
    """
    n, n_in = X.shape
    k = mu_out.shape[0]
    t_out = C.shape[1]
    z = np.empty(L2.shape[1])
    h = np.empty(k)
    v = np.empty(k * t_out)
    m = np.empty((k, mu_out.shape[1]))
    d = np.empty((k, t_out))
    Tq = np.empty((max(q_amb.size, 1), 3, 3))
    col = np.empty(3)
    T1 = np.empty((3, 3))
    T2 = np.empty((3, 3))
    e = np.empty(4)
    tmp = np.empty(4)
    mu = np.empty(4)
    step = np.empty(3)
    r = np.empty(3)
    TC = np.empty((t_out, t_out))
    for row in range(n):
        x = X[row]
        # ---- gate: h_k ∝ π_k N(x | μ_k,in, Σ_k,ii), log domain
        for j in range(z.size):
            s = -l_off[j]
            for i in range(n_in):
                s += (x[i] - centre[i]) * L2[i, j]
            z[j] = s
        top = -np.inf
        for c in range(k):
            s = 0.0
            for i in range(n_in):
                s += z[c * n_in + i] * z[c * n_in + i]
            h[c] = log_w0[c] - s
            if h[c] > top:
                top = h[c]
        total = 0.0
        for c in range(k):
            h[c] = np.exp(max(h[c] - top, -700.0))
            total += h[c]
        for c in range(k):
            h[c] /= total
        # ---- tangent conditional means v_k and their points m_k on the manifold
        for j in range(v.size):
            s = b2[j]
            for i in range(n_in):
                s += x[i] * W2[i, j]
            v[j] = s
        for c in range(k):
            for a in range(e_amb.size):
                m[c, e_amb[a]] = mu_out[c, e_amb[a]] + v[c * t_out + e_tan[a]]
            for b in range(q_amb.size):
                _qexp(v[c * t_out + q_tan[b] : c * t_out + q_tan[b] + 3], e)
                _qmul(e, mu_out[c, q_amb[b] : q_amb[b] + 4], tmp)
                norm = np.sqrt(tmp[0] ** 2 + tmp[1] ** 2 + tmp[2] ** 2 + tmp[3] ** 2)
                for i in range(4):
                    m[c, q_amb[b] + i] = tmp[i] / norm
        # ---- the weighted (Fréchet) mean
        out = mean_out[row]
        for a in range(e_amb.size):
            s = 0.0
            for c in range(k):
                s += h[c] * m[c, e_amb[a]]
            out[e_amb[a]] = s
            for c in range(k):
                d[c, e_tan[a]] = m[c, e_amb[a]] - s
        for b in range(q_amb.size):
            qa, qt = q_amb[b], q_tan[b]
            best = 0
            for c in range(k):
                if h[c] > h[best]:
                    best = c
            for i in range(4):
                mu[i] = 0.0
            for c in range(k):
                dot = 0.0
                for i in range(4):
                    dot += m[c, qa + i] * m[best, qa + i]
                sign = -1.0 if dot < 0.0 else 1.0
                for i in range(4):
                    mu[i] += h[c] * sign * m[c, qa + i]
            norm = np.sqrt(mu[0] ** 2 + mu[1] ** 2 + mu[2] ** 2 + mu[3] ** 2)
            for i in range(4):
                mu[i] /= norm
            for _ in range(max_iter):
                step[:] = 0.0
                for c in range(k):
                    _qlog_rel(m[c, qa : qa + 4], mu, r)
                    for i in range(3):
                        step[i] += h[c] * r[i]
                _qexp(step, e)
                _qmul(e, mu, tmp)
                norm = np.sqrt(tmp[0] ** 2 + tmp[1] ** 2 + tmp[2] ** 2 + tmp[3] ** 2)
                for i in range(4):
                    mu[i] = tmp[i] / norm
                if np.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2) <= tol:
                    break
            sign = -1.0 if mu[0] < 0.0 else 1.0
            for i in range(4):
                out[qa + i] = sign * mu[i]
            for c in range(k):
                _qlog_rel(m[c, qa : qa + 4], mu, r)
                for i in range(3):
                    d[c, qt + i] = r[i]
        # ---- Σ_k w_k T_k C_k T_kᵀ (+ h_k d_k d_kᵀ): T_k is the identity on Euclidean
        # coordinates and, on each quaternion block, the transport μ_k,out → m_k → μ
        cov = cov_out[row]
        cov[:, :] = 0.0
        for c in range(k):
            for i in range(t_out):
                for j in range(t_out):
                    TC[i, j] = C[c, i, j]
            for b in range(q_amb.size):
                qa, qt = q_amb[b], q_tan[b]
                _transport(mu_out[c, qa : qa + 4], m[c, qa : qa + 4], T1)
                _transport(m[c, qa : qa + 4], out[qa : qa + 4], T2)
                for i in range(3):
                    for j in range(3):
                        s = 0.0
                        for a2 in range(3):
                            s += T2[i, a2] * T1[a2, j]
                        Tq[b, i, j] = s
                for j in range(t_out):  # rows of the block: T C
                    for i in range(3):
                        s = 0.0
                        for a2 in range(3):
                            s += Tq[b, i, a2] * C[c, qt + a2, j]
                        col[i] = s
                    for i in range(3):
                        TC[qt + i, j] = col[i]
            for b in range(q_amb.size):
                qt = q_tan[b]
                for i in range(t_out):  # columns of the block: (T C) Tᵀ
                    for j in range(3):
                        s = 0.0
                        for a2 in range(3):
                            s += TC[i, qt + a2] * Tq[b, j, a2]
                        col[j] = s
                    for j in range(3):
                        TC[i, qt + j] = col[j]
            wc = h[c] * h[c] if weighted else h[c]
            for i in range(t_out):
                for j in range(i + 1):
                    s = TC[i, j]
                    if not weighted:
                        s += d[c, i] * d[c, j]
                    cov[i, j] += wc * s
        for i in range(t_out):
            for j in range(i):
                cov[j, i] = cov[i, j]


class KernelGMR:
    """The compiled path of a :class:`~compliant.models.gmr_manifold.TangentGMR` (Euclidean
    inputs): its arrays laid out once, one call per batch."""

    def __init__(self, gmr):
        gate = gmr._gate
        self.args = (
            np.ascontiguousarray(gate.centre),
            np.ascontiguousarray(gate.L2),
            np.ascontiguousarray(gate.l),
            np.ascontiguousarray(gate.log_w0),
            np.ascontiguousarray(gmr._W2),
            np.ascontiguousarray(gmr._b2),
            np.ascontiguousarray(gmr.mu_out),
            np.ascontiguousarray(gmr.C),
        )
        e_amb, e_tan, q_amb, q_tan = [], [], [], []
        for m, a, t in zip(
            gmr.M_out.manifolds,
            gmr.M_out.ambient_slices,
            gmr.M_out.tangent_slices,
            strict=True,
        ):
            if m.dim == m.tangent_dim:
                e_amb.extend(range(a.start, a.stop))
                e_tan.extend(range(t.start, t.stop))
            else:
                q_amb.append(a.start)
                q_tan.append(t.start)
        self.layout = tuple(np.array(v, dtype=np.int64) for v in (e_amb, e_tan, q_amb, q_tan))
        self.weighted = gmr.covariance == "weighted"
        self.d_out, self.t_out = gmr.mu_out.shape[1], gmr.t_out

    def predict(self, X: np.ndarray):
        n = X.shape[0]
        mean = np.empty((n, self.d_out))
        cov = np.empty((n, self.t_out, self.t_out))
        predict(
            np.ascontiguousarray(X),
            *self.args,
            *self.layout,
            self.weighted,
            riemannian.MOMENT_ITER,
            riemannian.MOMENT_TOL,
            mean,
            cov,
        )
        return mean, cov
