"""The compiled (Numba) step of :class:`~compliant.models.dmp.QuaternionDMPRunner`, both
formulations, one call per control tick (the formulas are those of
:mod:`compliant.models.dmp.quaternion`; this module only evaluates them in scalar code).

Imported only when a runner is made (Numba is not loaded by ``import compliant.models``);
compiled once per installation and cached on disk (``cache=True``). Every array is float64.

Layouts
-------
``con`` : ``[αβ, α, τ, A00, A01, B0, A10, A11, B1, ρ, dt]`` — the exact zero-order hold
    ``[e, v]_{k+1} = A [e, v]_k + B u_k`` of Eq. 26 (Koutras–Doulgeri; unused by Ude's) and the
    phase factor ``ρ = exp(−γ dt/τ)``.
``st`` (Koutras–Doulgeri) : ``[e (3), ė (3), s, t, u (3)]`` — the error e = log(g ⊗ q*) [rad],
    its rate [rad/s], phase, time [s] and the held input u = a ⊙ f(s) [rad].
``st`` (Ude) : ``[q (4), ω (3), s, t, ω̇ (3), u (3)]``.
``out`` : ``[q (4), ω (3), ω̇ (3)]`` — the orientation (w first), angular velocity [rad/s] and
    acceleration [rad/s²] in the base frame at ``t``.
``P`` (3, N) : ``[−h; 2hc; −hc²]``, so that the basis exponent is ``[s², s, 1] @ P``.
``W`` (3, N) : the weights times the amplitude scale, ``a ⊙ θ`` [rad].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)

#: Below this half angle [rad] sin(x)/x is its series (as compliant.manifolds.quat_exp).
_SMALL = 1e-8
#: Below this angle [rad] the right Jacobian's coefficients are series (as manifolds).
_SERIES = 0.05


@njit(cache=True)
def _forcing(s, P, W, f):
    """f = s Σ_i W_i ψ_i(s) / Σ_i ψ_i(s) into f (3,), the exponent shifted by its maximum so a
    phase far past the last centre never gives 0/0."""
    n = P.shape[1]
    ss = s * s
    top = -1e308
    for i in range(n):
        x = ss * P[0, i] + s * P[1, i] + P[2, i]
        if x > top:
            top = x
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    den = 0.0
    for i in range(n):
        p = math.exp(ss * P[0, i] + s * P[1, i] + P[2, i] - top)
        f0 += W[0, i] * p
        f1 += W[1, i] * p
        f2 += W[2, i] * p
        den += p
    k = s / den
    f[0] = f0 * k
    f[1] = f1 * k
    f[2] = f2 * k


@njit(cache=True)
def _coefficients(th2):
    """a = (1 − cos θ)/θ², b = (θ − sin θ)/θ³, a'/θ, b'/θ of the right Jacobian."""
    if math.sqrt(th2) < _SERIES:
        q2 = th2 * th2
        return (
            0.5 - th2 / 24.0 + q2 / 720.0,
            1 / 6 - th2 / 120.0 + q2 / 5040.0,
            -1 / 12 + th2 / 180.0 - q2 / 6720.0,
            -1 / 60 + th2 / 1260.0 - q2 / 60480.0,
        )
    t = math.sqrt(th2)
    sn = math.sin(t)
    cs = math.cos(t)
    half = math.sin(0.5 * t) / t
    t2 = t * t
    return (
        2.0 * half * half,
        (t - sn) / (t2 * t),
        (t * sn - 2.0 * (1.0 - cs)) / (t2 * t2),
        (t * (1.0 - cs) - 3.0 * (t - sn)) / (t2 * t2 * t),
    )


@njit(cache=True)
def kd_outputs(st, g, con, P, W, out):
    """u = a ⊙ f(s) into st, then q = Exp(−e) ⊗ g, ω = −J_r(e) ė and
    ω̇ = −J_r(e) ë − (d/dt J_r) ė with ë = (u − αβ e − ατ ė)/τ² into out."""
    f = st[8:11]
    _forcing(st[6], P, W, f)
    ab, alpha, tau = con[0], con[1], con[2]
    e0, e1, e2 = st[0], st[1], st[2]
    v0, v1, v2 = st[3], st[4], st[5]
    tau2 = tau * tau
    d0 = (f[0] - ab * e0 - alpha * tau * v0) / tau2
    d1 = (f[1] - ab * e1 - alpha * tau * v1) / tau2
    d2 = (f[2] - ab * e2 - alpha * tau * v2) / tau2
    th2 = e0 * e0 + e1 * e1 + e2 * e2
    # Exp(−e) as compliant.manifolds.quat_exp evaluates it
    half = 0.5 * math.sqrt(th2)
    sc = 1.0 - half * half / 6.0 if half < _SMALL else math.sin(half) / half
    cw = math.cos(half)
    x0, x1, x2 = -0.5 * sc * e0, -0.5 * sc * e1, -0.5 * sc * e2
    gw, gx, gy, gz = g[0], g[1], g[2], g[3]
    out[0] = cw * gw - x0 * gx - x1 * gy - x2 * gz
    out[1] = cw * gx + x0 * gw + x1 * gz - x2 * gy
    out[2] = cw * gy - x0 * gz + x1 * gw + x2 * gx
    out[3] = cw * gz + x0 * gy - x1 * gx + x2 * gw
    a, b, da, db = _coefficients(th2)
    c0, c1, c2 = e1 * v2 - e2 * v1, e2 * v0 - e0 * v2, e0 * v1 - e1 * v0  # e × ė
    k0, k1, k2 = e1 * c2 - e2 * c1, e2 * c0 - e0 * c2, e0 * c1 - e1 * c0  # e × (e × ė)
    out[4] = -(v0 - a * c0 + b * k0)
    out[5] = -(v1 - a * c1 + b * k1)
    out[6] = -(v2 - a * c2 + b * k2)
    m0, m1, m2 = e1 * d2 - e2 * d1, e2 * d0 - e0 * d2, e0 * d1 - e1 * d0  # e × ë
    n0, n1, n2 = e1 * m2 - e2 * m1, e2 * m0 - e0 * m2, e0 * m1 - e1 * m0
    ev = e0 * v0 + e1 * v1 + e2 * v2
    r0 = -da * ev * c0 + db * ev * k0 + b * (v1 * c2 - v2 * c1)
    r1 = -da * ev * c1 + db * ev * k1 + b * (v2 * c0 - v0 * c2)
    r2 = -da * ev * c2 + db * ev * k2 + b * (v0 * c1 - v1 * c0)
    out[7] = -(d0 - a * m0 + b * n0 + r0)
    out[8] = -(d1 - a * m1 + b * n1 + r1)
    out[9] = -(d2 - a * m2 + b * n2 + r2)


@njit(cache=True)
def kd_step(st, g, con, P, W, out):
    """One tick of dt = con[10]: the exact hold on (e, ė) with the held u, the phase, then
    the outputs at the new time."""
    a00, a01, b0, a10, a11, b1 = con[3], con[4], con[5], con[6], con[7], con[8]
    for d in range(3):
        e, v, u = st[d], st[3 + d], st[8 + d]
        st[d] = a00 * e + a01 * v + b0 * u
        st[3 + d] = a10 * e + a11 * v + b1 * u
    st[6] *= con[9]
    st[7] += con[10]
    kd_outputs(st, g, con, P, W, out)


@njit(cache=True)
def ude_outputs(st, g, con, P, W, out):
    """ω̇ = (αβ log(g ⊗ q*) − ατ ω + a ⊙ f(s))/τ² (Ude et al. 2014, Eq. 16–17, in ω = η/τ)
    into st and out, with q and ω."""
    f = st[12:15]
    _forcing(st[7], P, W, f)
    qw, qx, qy, qz = st[0], st[1], st[2], st[3]
    gw, gx, gy, gz = g[0], g[1], g[2], g[3]
    # g ⊗ q*, the shorter way (w ≥ 0), as compliant.manifolds.quat_log
    ew = gw * qw + gx * qx + gy * qy + gz * qz
    ex = -gw * qx + gx * qw - gy * qz + gz * qy
    ey = -gw * qy + gx * qz + gy * qw - gz * qx
    ez = -gw * qz - gx * qy + gy * qx + gz * qw
    if ew < 0.0:
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    s = math.sqrt(ex * ex + ey * ey + ez * ez)
    k = 2.0 / ew * (1.0 + s * s / (3.0 * ew * ew)) if s < _SMALL else 2.0 * math.atan2(s, ew) / s
    ab, alpha, tau = con[0], con[1], con[2]
    tau2 = tau * tau
    out[0], out[1], out[2], out[3] = qw, qx, qy, qz
    for d, err in ((0, k * ex), (1, k * ey), (2, k * ez)):
        w = st[4 + d]
        acc = (ab * err - alpha * tau * w + f[d]) / tau2
        st[9 + d] = acc
        out[4 + d] = w
        out[7 + d] = acc


@njit(cache=True)
def ude_step(st, g, con, P, W, out):
    """One semi-implicit Euler tick on S³ (Ude et al. 2014, Eq. 18): ω ← ω + dt ω̇,
    q ← Exp(dt ω) ⊗ q (renormalised against rounding), the phase, then the outputs."""
    dt = con[10]
    x0 = st[4] + dt * st[9]
    x1 = st[5] + dt * st[10]
    x2 = st[6] + dt * st[11]
    st[4], st[5], st[6] = x0, x1, x2
    r0, r1, r2 = dt * x0, dt * x1, dt * x2
    half = 0.5 * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    sc = 1.0 - half * half / 6.0 if half < _SMALL else math.sin(half) / half
    pw = math.cos(half)
    px, py, pz = 0.5 * sc * r0, 0.5 * sc * r1, 0.5 * sc * r2
    qw, qx, qy, qz = st[0], st[1], st[2], st[3]
    nw = pw * qw - px * qx - py * qy - pz * qz
    nx = pw * qx + px * qw + py * qz - pz * qy
    ny = pw * qy - px * qz + py * qw + pz * qx
    nz = pw * qz + px * qy - py * qx + pz * qw
    norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    st[0], st[1], st[2], st[3] = nw / norm, nx / norm, ny / norm, nz / norm
    st[7] *= con[9]
    st[8] += dt
    ude_outputs(st, g, con, P, W, out)


def warm_up() -> None:
    """Compile (or load from the cache) every kernel once, on tiny inputs."""
    P = np.zeros((3, 2))
    W = np.zeros((3, 2))
    con = np.zeros(11)
    con[2] = 1.0
    g = np.array([1.0, 0.0, 0.0, 0.0])
    out = np.zeros(10)
    kd = np.zeros(11)
    kd[6] = 1.0
    kd_step(kd, g, con, P, W, out)
    ude = np.zeros(15)
    ude[0] = ude[7] = 1.0
    ude_step(ude, g, con, P, W, out)
