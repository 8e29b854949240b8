"""Compiled parts of :class:`compliant.sim.MujocoArm`'s loop (issue 21, item 5).

Three per-tick jobs of the arm cost more in Python call overhead than in arithmetic:

- the command's check against the torque limits, the step's one loop over the joints (four
  small NumPy operations, about 1.5 µs, a sixth of MuJoCo's whole physics step);
- a compiled law's reads of the Jacobian and the mass matrix at the simulation's state:
  ``mujoco.mj_jacSite`` and ``mujoco.mj_fullM`` through the Python bindings cost about 1.5 µs
  for a few hundred floating-point operations and copies;
- the step's own calls of ``mujoco.mj_step2`` and ``mujoco.mj_step1``.

:func:`command` does the first. :func:`jacobian_and_mass` calls MuJoCo's own ``mj_jacSite``
and ``mj_fullM``, and :func:`advance` the whole step while nothing touches the arm (the
command's check, ``mj_step2``, ``mj_step1`` and the next tick's J and M): the C functions of
the ``libmujoco`` the bindings loaded, with the same arguments, so the same numbers bit for
bit (tested against the bindings). The functions' addresses and those of the ``mjModel``, the
``mjData`` and the output arrays are a small integer array made once per arm and site
(:func:`dynamics_pointers`). Where that library cannot be found (a platform whose build of
``mujoco`` names it otherwise, a binding without ``_address``), :func:`mujoco_functions`
returns None and the arm calls the bindings as before.

One difference remains: a MuJoCo fatal error (``mju_error``: the ``mjData`` arena exhausted,
for instance) inside these calls ends the process with MuJoCo's message, where the bindings
raise ``mujoco.FatalError``. The step takes this path only from a state without contacts
(the arena then holds at most the first touch's contacts, found in that step's ``mj_step1``);
from one with contacts, it calls the bindings.

Numba is imported with this module, which the arm imports when it is made.
"""

from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)

_IN1 = types.Array(types.float64, 1, "C", readonly=True)
_OUT1 = types.Array(types.float64, 1, "C")
_PTRS = types.Array(types.int64, 1, "C", readonly=True)

#: Layout of :func:`dynamics_pointers`' array: the addresses of ``mj_jacSite``,
#: ``mj_fullM``, ``mj_step1`` and ``mj_step2``, of the ``mjModel`` and the ``mjData``, of the
#: Jacobian's linear and angular rows (3, n) each, of the mass matrix (n, n), and the site's id.
P_JAC, P_FULLM, P_STEP1, P_STEP2, P_MODEL, P_DATA, P_JACP, P_JACR, P_M, P_SITE = range(10)
_FUNCTIONS = ("mj_jacSite", "mj_fullM", "mj_step1", "mj_step2")

#: :func:`advance`'s answers: the command not taken (nothing done); taken and ``mj_step2`` run,
#: ``mj_step1`` left to the caller (``ctrl`` is all zero after it: possibly MuJoCo's reset after
#: a bad acceleration, whose new contacts the caller reads first); the whole step.
NOT_TAKEN, STEP1_LEFT, STEPPED = 0, 1, 2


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


# ----------------------------------------------------------- MuJoCo's C functions by address
_PTR = ir.IntType(8).as_pointer()


@intrinsic
def _call_jac_site(typingctx, fn, m, d, jacp, jacr, site):
    """``mj_jacSite(m, d, jacp, jacr, site)`` through its address ``fn`` (all int64)."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [_PTR, _PTR, _PTR, _PTR, ir.IntType(32)])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        ptrs = [builder.inttoptr(a, _PTR) for a in args[1:5]]
        builder.call(f, [*ptrs, builder.trunc(args[5], ir.IntType(32))])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call_full_m(typingctx, fn, m, d, dst):
    """``mj_fullM(m, d, dst)`` through its address ``fn`` (all int64)."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [_PTR, _PTR, _PTR])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(a, _PTR) for a in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call_md(typingctx, fn, m, d):
    """``fn(m, d)`` (``mj_step1``, ``mj_step2``) through its address (all int64)."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.VoidType(), [_PTR, _PTR])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(a, _PTR) for a in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


@njit(types.void(_PTRS, types.boolean, types.boolean), cache=True)
def jacobian_and_mass(p, jac, mass) -> None:
    """MuJoCo's ``mj_jacSite`` (when ``jac``) and ``mj_fullM`` (when ``mass``) on the arrays
    whose addresses ``p`` holds (:func:`dynamics_pointers`), in that order."""
    if jac:
        _call_jac_site(p[P_JAC], p[P_MODEL], p[P_DATA], p[P_JACP], p[P_JACR], p[P_SITE])
    if mass:
        _call_full_m(p[P_FULLM], p[P_MODEL], p[P_DATA], p[P_M])


@njit(types.int64(_IN1, _IN1, _OUT1, _PTRS, types.boolean), cache=True)
def advance(tau, limits, ctrl, p, dynamics) -> int:
    """One step of the arm with nothing in contact: :func:`command`, then MuJoCo's
    ``mj_step2`` and ``mj_step1`` and, when ``dynamics``, ``mj_jacSite`` and ``mj_fullM`` at the
    new state (:func:`jacobian_and_mass`), by the addresses in ``p``.

    ``mj_step2`` leaves the contacts of the state it started from (read by the caller before
    the call: none), unless it reset the simulation after a bad acceleration (MuJoCo's
    ``mj_checkAcc``, whose ``mj_resetData`` zeroes the motors' ``ctrl``); with ``ctrl`` all zero
    after it (a reset, or a zero command) ``mj_step1`` is left to the caller, to read the
    contacts first.

    Returns
    -------
    int
        ``NOT_TAKEN``, ``STEP1_LEFT`` or ``STEPPED``.
    """
    if not command(tau, limits, ctrl):
        return NOT_TAKEN
    _call_md(p[P_STEP2], p[P_MODEL], p[P_DATA])
    zero = True
    for i in range(ctrl.shape[0]):
        if ctrl[i] != 0.0:
            zero = False
            break
    if zero:
        return STEP1_LEFT
    _call_md(p[P_STEP1], p[P_MODEL], p[P_DATA])
    if dynamics:
        jacobian_and_mass(p, True, True)
    return STEPPED


@functools.cache
def mujoco_functions() -> tuple[int, ...] | None:
    """The addresses of ``mj_jacSite``, ``mj_fullM``, ``mj_step1`` and ``mj_step2`` in the
    ``libmujoco`` the bindings loaded, or None where it is not found (then the arm calls the
    bindings)."""
    folder = Path(mujoco.__file__).resolve().parent
    names = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    if not names or not hasattr(mujoco.MjData, "_address"):
        return None
    # RTLD_NOLOAD: only the library already in the process (the one the bindings use).
    mode = getattr(os, "RTLD_NOLOAD", 0) | getattr(os, "RTLD_LOCAL", 0)
    for name in names:
        try:
            lib = ctypes.CDLL(str(name), mode=mode)
        except OSError:
            continue
        return tuple(ctypes.cast(getattr(lib, f), ctypes.c_void_p).value for f in _FUNCTIONS)
    return None


def dynamics_pointers(model, data, site: int, J: np.ndarray, M: np.ndarray) -> np.ndarray | None:
    """The read-only int64 array :func:`jacobian_and_mass` takes (layout ``P_*``) for ``site``
    of ``model``, ``data`` into ``J`` (6, n) and ``M`` (n, n), both C-contiguous float64; None
    without :func:`mujoco_functions`. The caller keeps the five objects alive (the array holds
    their addresses, not references)."""
    functions = mujoco_functions()
    if functions is None:
        return None
    for name, a, shape in (("J", J, (6, model.nv)), ("M", M, (model.nv, model.nv))):
        if a.dtype != np.float64 or a.shape != shape or not a.flags.c_contiguous:
            raise ValueError(f"{name}: expected a C-contiguous float64 array {shape}")
    p = np.empty(10, dtype=np.int64)
    p[P_JAC], p[P_FULLM], p[P_STEP1], p[P_STEP2] = functions
    p[P_MODEL], p[P_DATA] = model._address, data._address
    p[P_JACP], p[P_JACR] = J.ctypes.data, J[3:].ctypes.data
    p[P_M], p[P_SITE] = M.ctypes.data, site
    p.flags.writeable = False
    return p
