"""Rewards of report §3.2 (Eq. 29) and the return bookkeeping PoWER needs.

Eq. 29 rewards a null-space motion that keeps the body point ``p`` (the elbow) near its desired
position while it is farther than ``d_s`` from the obstacle, and punishes closeness and a stiff
body inside ``d_s``::

    r = w1 exp(−‖p − p_d‖)                       if d ≥ d_s,
    r = −w1 exp(−d) − w2 (k_x + k_y + k_z)       if d < d_s.

The unsafe branch is always negative (both terms are), so these rewards cannot be fed to PoWER
as they are: :func:`compliant.learn.transform_returns` turns returns-to-go into non-negative
weights (see :class:`compliant.learn.PoWER`, ``return_transform``).
"""

from __future__ import annotations

import numpy as np

from compliant.checks import as_float_array, check_positive


def nullspace_reward(distance, p, p_d, k, d_s: float, w1: float = 1.0, w2: float = 1e-3):
    """Per-step reward of Eq. 29.

    Parameters
    ----------
    distance : float or array_like, shape (T,)
        Robot–obstacle distance ``d`` [m].
    p, p_d : array_like, shape (3,) or (T, 3)
        Position of the robot point closest to the obstacle and its desired position [m].
        The report puts the distances straight into ``exp``: its implicit length scale is
        1 m.
    k : array_like, shape (3,) or (T, 3)
        Diagonal null-space stiffness ``(k_x, k_y, k_z)`` [N/m].
    d_s : float
        Safety distance [m].
    w1 : float
        Weight of the position / proximity terms [reward units].
    w2 : float
        Weight of the stiffness penalty [reward units per N/m].

    Returns
    -------
    float or ndarray, shape (T,)
        A float for a scalar ``distance``, otherwise one reward per step. Positive (at most
        ``w1``) where ``d ≥ d_s``, negative where ``d < d_s``.
    """
    d = as_float_array("distance", distance, ndim=(0, 1))
    scalar = d.ndim == 0
    d = np.atleast_1d(d)
    n = d.shape[0]
    if np.any(d < 0):
        raise ValueError(f"distance: expected non-negative distances, got minimum {d.min():.3g}")
    p = _points("p", p, n)
    p_d = _points("p_d", p_d, n)
    k = _points("k", k, n)
    d_s = check_positive("d_s", d_s, allow_zero=True)
    w1 = check_positive("w1", w1, allow_zero=True)
    w2 = check_positive("w2", w2, allow_zero=True)
    safe = w1 * np.exp(-np.linalg.norm(p - p_d, axis=1))
    unsafe = -w1 * np.exp(-d) - w2 * k.sum(axis=1)
    r = np.where(d >= d_s, safe, unsafe)
    return float(r[0]) if scalar else r


def nullspace_reward_floor(k_max: float, w1: float = 1.0, w2: float = 1e-3, n_dims: int = 3):
    """The lowest reward Eq. 29 can give: touching the obstacle with every stiffness at ``k_max``.

    ``−w1 exp(−0) − w2 · n_dims · k_max``: the unsafe branch at ``d = 0``. A sample of a run
    scored at this value is no better than any sample the reward could give a run that went
    on.

    Parameters
    ----------
    k_max : float
        Largest stiffness the policy can command [N/m].
    w1, w2 : float
        Weights of Eq. 29, as in :func:`nullspace_reward`.
    n_dims : int
        Number of stiffness axes summed in Eq. 29.

    Returns
    -------
    float
        The floor [reward units], ≤ 0.
    """
    k_max = check_positive("k_max", k_max, allow_zero=True)
    w1 = check_positive("w1", w1, allow_zero=True)
    w2 = check_positive("w2", w2, allow_zero=True)
    return float(-w1 - w2 * n_dims * k_max)


def _points(name: str, value, n: int) -> np.ndarray:
    arr = as_float_array(name, value, ndim=(1, 2))
    if arr.ndim == 1:
        if arr.shape != (3,):
            raise ValueError(f"{name}: expected shape (3,) or ({n}, 3), got {arr.shape}")
        return np.broadcast_to(arr, (n, 3))
    if arr.shape != (n, 3):
        raise ValueError(f"{name}: expected shape (3,) or ({n}, 3), got {arr.shape}")
    return arr


def return_to_go(rewards) -> np.ndarray:
    """``Q_t = Σ_{τ ≥ t} r_τ`` for per-step rewards (T,) (undiscounted), shape (T,).

    ``Q_0`` is the return of the whole rollout. A scalar return ``R`` gives ``[R]``.
    """
    r = np.atleast_1d(as_float_array("rewards", rewards, ndim=(0, 1)))
    if r.size == 0:
        raise ValueError("rewards: expected at least one reward, got an empty array")
    return np.cumsum(r[::-1])[::-1].copy()
