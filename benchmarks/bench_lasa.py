"""SEDS fit time per LASA shape (the published protocol's training set: demonstrations 1–4,
every 2nd sample, ≈ 2000 samples in 2-D), with K read off the BIC curve (K ≤ 15) as in the
benchmark: at its elbow (the published evaluation's rule, SEDS's default) or at its minimum.

Prints, per shape, K, the time of the BIC selection and of the fit, and the median over shapes
next to the goal of 2 s; the reference measured in the same run is one evaluation of the SEDS
objective and its gradient (the unit of work of the optimiser).

With ``--lpvds`` it also times the LPV-DS fit (:class:`compliant.models.LPVDS` with the
benchmark's settings, K at the BIC minimum of its position GMM unless ``--k-rule`` says:
selection, the convex program for P and the three SDPs included) on the same shapes, its
median next to its goal of 5 s and as a ratio to SEDS's median in the same run (the machine's
load moves both).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_lasa.py [--k-rule RULE] [--lpvds] [SHAPE ...]

(``compliant bench lasa`` runs its workers with one BLAS thread each; small products are
slower with more.)
"""

from __future__ import annotations

import argparse
import time
import timeit
import warnings

import numpy as np

from compliant.data.lasa import SINGLE_PATTERN_SHAPES
from compliant.experiments.lasa import (
    DEFAULT_K_RULES,
    LPVDS_SETTINGS,
    MAX_COMPONENTS,
    SEDS_SETTINGS,
    shape_split,
)
from compliant.models import LPVDS
from compliant.models.seds import SEDS, SEDSConvergenceWarning, _Problem, select_components


def main(shapes, k_rule: str | None = None, lpvds: bool = False) -> None:
    rules = {m: k_rule or DEFAULT_K_RULES[m] for m in DEFAULT_K_RULES}
    rows, lpv_times = [], []
    for shape in shapes:
        train, _ = shape_split(shape)
        X = np.vstack([x for x, _ in train])
        V = np.vstack([v for _, v in train])
        lengths = [len(x) for x, _ in train]
        t0 = time.perf_counter()
        k = select_components(X, V, lengths, max_components=MAX_COMPONENTS, rule=rules["seds"])[0]
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SEDSConvergenceWarning)
            ds = SEDS(n_components=k, **SEDS_SETTINGS).fit(X, V, lengths)
        t2 = time.perf_counter()
        problem = _Problem(X / X.std(), V / V.std(), k, 0.01, 1e-6, 1e-6, "mse")
        theta = np.random.default_rng(0).normal(size=problem.size) * 0.3
        unit = (
            min(timeit.repeat(lambda p=problem, t=theta: p.value_and_grad(t), number=20, repeat=3))
            / 20
        )
        rows.append((shape, k, t1 - t0, t2 - t1, ds.n_iter_, unit))
        print(
            f"{shape:18s} K={k:2d} select {t1 - t0:5.2f} s  fit {t2 - t1:5.2f} s "
            f"({ds.n_iter_} it, {(t2 - t1) / max(ds.n_iter_, 1) / unit:4.1f} units/it, unit "
            f"at {unit * 1e3:.2f} ms)",
            flush=True,
        )
        if lpvds:
            t0 = time.perf_counter()
            lpv = LPVDS(max_components=MAX_COMPONENTS, k_rule=rules["lpvds"], **LPVDS_SETTINGS).fit(
                X, V, lengths
            )
            lpv_times.append(time.perf_counter() - t0)
            print(
                f"{'':18s} LPV-DS K={len(lpv.priors_):2d} fit {lpv_times[-1]:5.2f} s "
                f"(selection included; P blend α = {lpv.p_blend_:g})",
                flush=True,
            )
    total = np.array([r[2] + r[3] for r in rows])
    print(
        f"SEDS: K by the {rules['seds']} rule: mean {np.mean([r[1] for r in rows]):.2f}; "
        f"median fit time (selection + fit) {np.median(total):.2f} s per shape; goal ≤ 2 s "
        f"(ratio {np.median(total) / 2.0:.2f})"
    )
    if lpvds:
        med = float(np.median(lpv_times))
        print(
            f"LPV-DS (K by the {rules['lpvds']} rule): median fit time {med:.2f} s per shape; "
            f"goal ≤ 5 s (ratio {med / 5.0:.2f}); "
            f"{med / np.median(total):.2f}× SEDS's median (selection + fit) in this run"
        )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("shapes", nargs="*", help="LASA shapes (default: the 26 single ones)")
    parser.add_argument(
        "--k-rule",
        choices=["elbow", "minimum"],
        default=None,
        help="for both models (default: SEDS at the elbow, LPV-DS at the minimum)",
    )
    parser.add_argument("--lpvds", action="store_true", help="time the LPV-DS fit too")
    args = parser.parse_args()
    main(args.shapes or list(SINGLE_PATTERN_SHAPES), args.k_rule, args.lpvds)
