"""Compiled part of :meth:`compliant.sim.MujocoArm.step` (issue 21, item 5).

The command's check against the torque limits is the step's one per-tick loop over the
joints; in NumPy it costs four small array operations (about 1.5 µs, a sixth of MuJoCo's
whole physics step). Numba is imported with this module, which the arm imports when it is
made.
"""

from __future__ import annotations

from numba import njit, types

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)

_IN1 = types.Array(types.float64, 1, "C", readonly=True)
_OUT1 = types.Array(types.float64, 1, "C")


@njit(types.boolean(_IN1, _IN1, _OUT1), cache=True)
def command(tau, limits, ctrl) -> bool:
    """``ctrl ← tau`` and True when ``tau`` has the motors' shape and every
    ``|τ_i| ≤ limits_i`` (a NaN fails the test); False and ``ctrl`` untouched otherwise, for the
    caller to check, refuse or clip the command."""
    n = tau.shape[0]
    if n != ctrl.shape[0] or n != limits.shape[0]:
        return False
    for i in range(n):
        if not abs(tau[i]) <= limits[i]:
            return False
    for i in range(n):
        ctrl[i] = tau[i]
    return True
