"""TP-HSMM online filter speed: one ``OnlineFilter.step`` for K = 12 states, D = 9, D_max ≈ 400.

Goal: ≤ 50 µs per step on the 2-core machine. Printed next to two references measured in the
same run: the same residual-duration recursion written the direct way (``np.roll`` of α and
separate emission densities from ``scipy.stats``), and the segment form of the forward variable
(as written in Tanwani & Calinon 2016), O(K²·D_max) per step, which needs the last D_max
emissions.

    python benchmarks/bench_tphsmm.py
"""

from __future__ import annotations

import time

import numpy as np
from scipy.stats import multivariate_normal

from compliant import TPHSMM, gaussian
from compliant.data import two_frame_transport

K = 12
D_MAX = 400


def best_per_call(fn, n_calls: int, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(n_calls):
            fn()
        best = min(best, (time.perf_counter() - start) / n_calls)
    return best


class DirectFilter:
    """The residual-duration recursion written the direct way (the first reference)."""

    def __init__(self, model, gmm):
        self.m = model
        self.pmf = model.duration_pmf_
        pairs = zip(gmm.means_, gmm.covariances_, strict=True)
        self.dens = [multivariate_normal(mu, c) for mu, c in pairs]
        self.alpha = None

    def step(self, x):
        pmf = self.pmf
        b = np.array([d.pdf(x) for d in self.dens]) + 1e-300
        if self.alpha is None:
            pred = self.m.priors_[:, None] * pmf
        else:
            exits = self.alpha[:, 0].copy()
            pred = np.roll(self.alpha, -1, axis=1)
            pred[:, -1] = 0
            pred[:, 0] += exits * self.m.end_
            pred += ((exits * (1 - self.m.end_)) @ self.m.transition_)[:, None] * pmf
        self.alpha = pred * b[:, None]
        self.alpha /= self.alpha.sum()
        return self.alpha.sum(axis=1)


class SegmentFilter:
    """Forward variable 'state k ends at t' (the segment form), O(K²·D_max) per step.

    A cost reference: it does the operations of the segment form (a sum over every duration of
    every predecessor and the product of the last d emissions) but does not track the scale
    factors between steps that a correct normalised version needs.
    """

    def __init__(self, model, gmm):
        self.m = model
        self.factors = (gmm.means_, *gaussian.precompute(gmm.means_, gmm.covariances_))
        self.pmf = model.duration_pmf_
        self.log_b = np.zeros((D_MAX, K))  # last D_MAX log-emissions, newest last
        self.alpha = np.zeros((D_MAX, K))  # last D_MAX forward values, newest last
        self.t = 0

    def step(self, x):
        lb = gaussian.log_density(x[None], *self.factors)[0]
        self.log_b = np.roll(self.log_b, -1, axis=0)
        self.log_b[-1] = lb
        cum = np.cumsum(self.log_b[::-1], axis=0)  # Σ over the last d emissions, d = 1..D_MAX
        emit = np.exp(cum - cum.max(axis=1, keepdims=True))
        inflow = self.alpha[::-1] @ self.m.transition_  # from states ending d steps ago
        start = np.zeros((D_MAX, K))
        if self.t < D_MAX:
            start[self.t] = self.m.priors_
        new = np.sum((inflow + start) * self.pmf.T * emit, axis=0)
        self.alpha = np.roll(self.alpha, -1, axis=0)
        self.alpha[-1] = new / new.sum()
        self.t += 1
        return self.alpha[-1]


def main() -> None:
    demos = two_frame_transport(n_demos=6, n_steps=400, random_state=0)
    fields = ("x", "dx", "f")
    X, lengths = demos.stack(fields)
    A, b = demos.stack_frames(fields)
    dt = float(demos[0].t[1] - demos[0].t[0])
    model = TPHSMM(n_components=K, dt=dt, max_duration=D_MAX, random_state=0)
    model.fit(X, A, b, lengths)
    print(f"data: X {X.shape}, P = {A.shape[1]}, K = {K}, D_max = {model.max_duration_}")

    obs = X[: lengths[0]]
    f = model.online(A[0], b[0])
    it = iter(np.tile(obs, (200, 1)))
    ours = best_per_call(lambda: f.step(next(it)), n_calls=4 * len(obs))
    print(f"compliant OnlineFilter.step : {ours * 1e6:7.1f} µs (goal ≤ 50 µs)")
    f_x = model.online(A[0], b[0], dims=[0, 1, 2])
    it = iter(np.tile(obs, (200, 1)))
    ours_x = best_per_call(lambda: f_x.step(next(it)), n_calls=4 * len(obs))
    print(f"  with dims=[0, 1, 2]       : {ours_x * 1e6:7.1f} µs (emission over positions)")

    gmm = model.product(A[0], b[0])
    direct = DirectFilter(model, gmm)
    it = iter(np.tile(obs, (20, 1)))
    ref = best_per_call(lambda: direct.step(next(it)), n_calls=len(obs), repeat=3)
    print(f"direct residual recursion   : {ref * 1e6:7.1f} µs (np.roll, scipy.stats densities)")
    seg = SegmentFilter(model, gmm)
    it = iter(np.tile(obs, (20, 1)))
    ref_seg = best_per_call(lambda: seg.step(next(it)), n_calls=len(obs), repeat=3)
    print(f"segment forward, O(K²·D_max): {ref_seg * 1e6:7.1f} µs")
    print(f"ratio direct / compliant : {ref / ours:5.1f}x")
    print(f"ratio segment / compliant: {ref_seg / ours:5.1f}x")


if __name__ == "__main__":
    main()
