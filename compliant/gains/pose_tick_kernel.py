"""One call per full-pose tick (issue 22, §6): the arrays of
:class:`~compliant.gains.pose_online.PoseOnlineReference` in two buffers, and the compiled tick
that finds them there.

Numba's dispatcher checks and unboxes every array argument of a call (~0.15 µs apiece); the
tick's ~70 arrays (model, products, GMR buffers, the Riccati state of two blocks) cost ~10 µs a
call that way. Here they live in one float64 and one int64 buffer, laid out as :data:`ARENA`
says, and :func:`packed_tick` makes the views (a few ns each) and runs
:func:`compliant.gains.pose_online_kernel.tick`.
"""

from __future__ import annotations

from numba import float64, int64, njit

from compliant import kernel_cache  # noqa: F401  (stale caches: see its docstring)
from compliant.gains.pose_online_kernel import tick

#: The arrays of a :class:`~compliant.gains.pose_online.PoseOnlineReference`, in the order in
#: which :func:`packed_tick` finds them in its two buffers: (name, "f" for float64 or "i" for
#: int64, ndim); the tuples :func:`~compliant.gains.pose_online_kernel.tick` takes, flattened.
ARENA = (
    ("means", "f", 3),
    ("lam", "f", 4),
    ("traces", "f", 2),
    ("log_prior", "f", 1),
    ("fmeans", "f", 3),
    ("fprec", "f", 4),
    ("mu", "f", 2),
    ("Ls", "f", 3),
    ("ws", "f", 2),
    ("need", "i", 1),
    ("cand", "i", 1),
    ("warm", "i", 1),
    ("rel_full", "f", 2),
    ("product_counts", "i", 1),
    ("work_lam", "f", 2),
    ("work_pt", "f", 2),
    ("work_eta", "f", 1),
    ("work_e", "f", 1),
    ("work_delta", "f", 1),
    ("work_T", "f", 2),
    ("work_r", "f", 1),
    ("work_col", "f", 1),
    ("work_q", "f", 1),
    ("work_ex", "f", 1),
    ("newton_G", "f", 3),
    ("newton_ok", "i", 1),
    ("lams", "f", 3),
    ("centre", "f", 1),
    ("L2", "f", 2),
    ("l_off", "f", 1),
    ("log_w0", "f", 1),
    ("W2", "f", 2),
    ("b2", "f", 1),
    ("mu_out", "f", 2),
    ("C", "f", 3),
    ("g_mean", "f", 2),
    ("g_cov", "f", 3),
    ("rel", "f", 2),
    ("e_amb", "i", 1),
    ("e_tan", "i", 1),
    ("q_amb", "i", 1),
    ("q_tan", "i", 1),
    ("quats", "f", 2),
    ("zeta_bar", "f", 1),
    ("cov", "f", 2),
    ("dzeta", "f", 1),
    ("z", "f", 1),
    ("zb", "f", 1),
    ("idx", "i", 2),
    ("part", "i", 2),
    ("Amat", "f", 2),
    ("g", "f", 2),
    ("reg", "f", 3),
    ("masks", "f", 3),
    ("r_u", "f", 2),
    ("Q", "f", 3),
    ("S", "f", 3),
    ("hist", "f", 3),
    ("score", "f", 2),
    ("preds", "f", 3),
    ("lu", "f", 3),
    ("piv", "i", 2),
    ("riccati_state", "i", 2),
    ("riccati_counts", "i", 2),
    ("perm", "i", 1),
    ("sym_flat", "i", 1),
    ("iu_flat", "i", 1),
    ("extrapolate", "f", 3),
    ("cold", "i", 1),
)


@njit(cache=True)
def _v1(buf, meta, i):
    o = meta[i, 0]
    return buf[o : o + meta[i, 1]]


@njit(cache=True)
def _v2(buf, meta, i):
    o, a, b = meta[i, 0], meta[i, 1], meta[i, 2]
    return buf[o : o + a * b].reshape((a, b))


@njit(cache=True)
def _v3(buf, meta, i):
    o, a, b, c = meta[i, 0], meta[i, 1], meta[i, 2], meta[i, 3]
    return buf[o : o + a * b * c].reshape((a, b, c))


@njit(cache=True)
def _v4(buf, meta, i):
    o, a, b, c, d = meta[i, 0], meta[i, 1], meta[i, 2], meta[i, 3], meta[i, 4]
    return buf[o : o + a * b * c * d].reshape((a, b, c, d))


@njit(cache=True)
def packed_tick(zeta, positions, quats_in, phase, rate, f, n, meta, settings, out) -> int:
    """:func:`tick` on the arrays of :data:`ARENA`, views of the float64 buffer ``f`` and the
    int64 buffer ``n`` (row i of ``meta``: offset, shape): out (25,) ← [u, ζ̄]. ``settings``
    = (unit_tol, h, product tol, product limit, moment iterations, moment tol, rtol,
    max_iter, refresh2, decay, feedforward)."""
    model = (_v3(f, meta, 0), _v4(f, meta, 1), _v2(f, meta, 2), _v1(f, meta, 3))
    work = (
        _v2(f, meta, 14),
        _v2(f, meta, 15),
        _v1(f, meta, 16),
        _v1(f, meta, 17),
        _v1(f, meta, 18),
        _v2(f, meta, 19),
        _v1(f, meta, 20),
        _v1(f, meta, 21),
        _v1(f, meta, 22),
        _v1(f, meta, 23),
    )
    product_state = (
        _v3(f, meta, 4),
        _v4(f, meta, 5),
        _v2(f, meta, 6),
        _v3(f, meta, 7),
        _v2(f, meta, 8),
        _v1(n, meta, 9),
        _v1(n, meta, 10),
        _v1(n, meta, 11),
        _v2(f, meta, 12),
        _v1(n, meta, 13),
        work,
        _v3(f, meta, 24),
        _v1(n, meta, 25),
        _v3(f, meta, 26),
    )
    gmr_args = (
        _v1(f, meta, 27),
        _v2(f, meta, 28),
        _v1(f, meta, 29),
        _v1(f, meta, 30),
        _v2(f, meta, 31),
        _v1(f, meta, 32),
        _v2(f, meta, 33),
        _v3(f, meta, 34),
        _v2(f, meta, 35),
        _v3(f, meta, 36),
        _v2(f, meta, 37),
    )
    layout = (_v1(n, meta, 38), _v1(n, meta, 39), _v1(n, meta, 40), _v1(n, meta, 41))
    buffers = (
        _v2(f, meta, 42),
        _v1(f, meta, 43),
        _v2(f, meta, 44),
        _v1(f, meta, 45),
        _v1(f, meta, 46),
        _v1(f, meta, 47),
    )
    blocks = (
        _v2(n, meta, 48),
        _v2(n, meta, 49),
        _v2(f, meta, 50),
        _v2(f, meta, 51),
        _v3(f, meta, 52),
        _v3(f, meta, 53),
        _v2(f, meta, 54),
    )
    riccati = (
        _v3(f, meta, 55),
        _v3(f, meta, 56),
        _v3(f, meta, 57),
        _v2(f, meta, 58),
        _v3(f, meta, 59),
        _v3(f, meta, 60),
        _v2(n, meta, 61),
        _v2(n, meta, 62),
        _v2(n, meta, 63),
    )
    index = (_v1(n, meta, 64), _v1(n, meta, 65), _v1(n, meta, 66), _v3(f, meta, 67))
    ref_settings = (settings[1], settings[2], settings[3], settings[4], settings[5])
    law_settings = (settings[6], settings[7], settings[8], settings[9], settings[10])
    return tick(
        zeta,
        positions,
        quats_in,
        phase,
        rate,
        settings[0],
        model,
        product_state,
        gmr_args,
        layout,
        ref_settings,
        buffers,
        blocks,
        riccati,
        index,
        law_settings,
        _v1(n, meta, 68),
        out,
    )


#: The one signature :func:`closed_tick` admits: C-contiguous, writeable float64 arrays (int64
#: for ``n`` and ``meta``) and float phase and rate.
SIGNATURE = (
    float64[::1],
    float64[:, ::1],
    float64[:, ::1],
    float64,
    float64,
    float64[::1],
    int64[::1],
    int64[:, ::1],
    float64[::1],
    float64[::1],
)


def closed_tick():
    """:func:`packed_tick` compiled for :data:`SIGNATURE` and closed to any other: a call with
    arrays of another dtype, layout or number of dimensions, or with arguments that are not
    arrays or numbers, raises TypeError instead of compiling a specialisation (seconds, and
    silently computing on what the caller's checks would have converted or refused), so that
    the caller can leave those checks to the dispatcher, which makes them anyway, and run them
    itself only when a call fails (:meth:`PoseOnlineReference.command
    <compliant.gains.pose_online.PoseOnlineReference.command>`: ~3 µs a tick)."""
    if SIGNATURE not in packed_tick.signatures:  # (compile refuses once disabled)
        packed_tick.compile(SIGNATURE)
    packed_tick.disable_compile()
    return packed_tick
