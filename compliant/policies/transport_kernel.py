"""The compiled tick of the minimal-intervention transport controllers (issue 21, item 5).

Eq. 7 along a plan, ``u = −K_j (ζ − ζ̄_j) + u_ff,j`` with ζ = [x, ẋ, f], is a (3, 9) gain on
a 9-vector: in NumPy the concatenation, the difference, the product and the sum cost about
a microsecond each, more than the arithmetic. Here it is one call compiled by Numba, the same
formula with the reference at a phase rate ρ (:func:`~compliant.policies.transport.at_rate`:
velocity ρ x̄̇, feed-forward ρ² (u_ff + f̄) − f̄). Numba is imported with this module, and this
module only where a controller is made.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.checks import as_float_array


@njit(cache=True)
def mi_command(K, zeta_bar, u_ff, j, rate, x, dx, f):
    """Eq. 7 at plan step ``j`` with the reference at rate ``rate``: u (3,) [m/s²].

    Parameters
    ----------
    K : ndarray, shape (T, 3, 9)
        [K^P K^V K^F] of the plan.
    zeta_bar : ndarray, shape (T, 9)
    u_ff : ndarray, shape (T, 3)
    j : int
    rate : float
        ρ; at 1 the plan's row as it is.
    x, dx, f : ndarray, shape (3,)
        The measured hand position [m], velocity [m/s] and force [N].
    """
    e = np.empty(9)
    for r in range(3):
        v = zeta_bar[j, 3 + r]
        if rate != 1.0:
            v *= rate
        e[r] = x[r] - zeta_bar[j, r]
        e[3 + r] = dx[r] - v
        e[6 + r] = f[r] - zeta_bar[j, 6 + r]
    u = np.empty(3)
    for r in range(3):
        s = 0.0
        for c in range(9):
            s += K[j, r, c] * e[c]
        ff = u_ff[j, r]
        if rate != 1.0:
            fb = zeta_bar[j, 6 + r]
            ff = rate * rate * (ff + fb) - fb
        u[r] = -s + ff
    return u


def plan_arrays(plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (T, 3, 9), ζ̄ (T, 9) and u_ff (T, 3) of ``plan`` as C-contiguous float64 arrays: the
    first arguments of the compiled tick
    (:func:`~compliant.policies.transport_kernel.mi_command`)."""
    return tuple(np.ascontiguousarray(a, dtype=float) for a in (plan.K, plan.zeta_bar, plan.u_ff))


def measured(x, dx, f) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, ẋ, f as float64 arrays (3,): the loop's own pass as they are."""
    out = []
    for name, v in (("x", x), ("dx", dx), ("f", f)):
        if not (v.__class__ is np.ndarray and v.dtype == np.float64 and v.shape == (3,)):
            v = as_float_array(name, v, shape=(3,), finite=False)
        out.append(v)
    return tuple(out)
