"""The LASA handwriting benchmark of SEDS (report §2.1; Khansari-Zadeh & Billard 2011).

Protocol of the published SEDS evaluation on the 26 single-pattern shapes (no
``Multi_Models``), followed exactly:

1. Every 2nd sample of each of the 7 demonstrations (1000 → 500 samples, positions in mm,
   velocities in mm/s as stored in the data set); demonstrations 1–4 train, 5–7 test.
2. K from the BIC curve of an EM-fitted GMM on [x, ẋ] for K = 1 … 15, at its elbow by the
   rule of the published model selection (Figueroa & Billard 2018, phys-gmm:
   :func:`~compliant.models.seds.bic_elbow`), unless ``k_rule="minimum"`` takes the BIC
   minimum or ``n_components`` fixes K; SEDS fitted on the training samples.
3. Velocity RMSE: per point ``√(mean over dimensions of (ẋ̂ − ẋ)²)``, averaged over the
   points of the set [mm/s].
4. ``ė``: mean over points of ``|1 − cos∠(ẋ̂, ẋ)|`` (points where either velocity is exactly
   zero, where the angle is undefined, are left out).
5. DTWD: the trajectory simulated from each demonstration's 20th (subsampled) point by explicit
   Euler, dt = 0.01 s, at most 3000 steps, stopping once ``|ẋ| < 0.1 mm/s`` for 4 steps, is
   compared with that whole (subsampled) demonstration by dynamic time warping: the sum of
   Euclidean distances along the optimal alignment, no window [mm]; averaged over the
   demonstrations of the set.
6. 10 repetitions with different seeds; per-shape values are the means over repetitions and
   the summary values the means over shapes.

The same protocol runs the LPV-DS of Figueroa & Billard 2018 (:class:`~compliant.models.LPVDS`,
``model="lpvds"``: K at the minimum of the BIC curve of its GMM over the positions, K = 1 … 15,
unless ``k_rule="elbow"``; the reason is in :class:`~compliant.models.LPVDS`, Notes) or both
(``model="both"``), which compares the two shape by shape: :func:`comparison_claims`.

The published SEDS means over the 26 shapes are in :data:`PUBLISHED_SEDS`; their mean K is
:data:`PUBLISHED_MEAN_K`. :func:`published_claims` compares a run's means with them (the
findings) and :func:`stability_checks` states what holds by construction (the checks). Four
shapes (BendedLine, Leaf_1, DoubleBendedLine, Snake) first move away from the target, which no
SEDS can follow (its Lyapunov function is |x − x*|²), and they carry much of the training DTWD.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist
from scipy.stats import spearmanr

from compliant.checks import check_choice, check_int
from compliant.data.lasa import SINGLE_PATTERN_SHAPES, load_lasa
from compliant.models.lpvds import LPVDS
from compliant.models.seds import (
    K_RULES,
    SEDS,
    SEDSConvergenceWarning,
    bic_elbow,
    select_components,
)
from compliant.progress import progress
from compliant.results import Claim, ExperimentResult

#: Means over the 26 shapes of the published SEDS results with this protocol.
PUBLISHED_SEDS = {
    "rmse_train": 3.58,
    "rmse_test": 6.34,
    "edot_test": 0.099,
    "dtwd_train": 2782.0,
    "dtwd_test": 3954.0,
}
#: Mean K over the 26 shapes in the published evaluation (K at the BIC curve's elbow).
PUBLISHED_MEAN_K = 5.67
#: Units of the metrics, for the claims' text.
UNITS = {"rmse": "mm/s", "edot": "", "dtwd": "mm"}
METRICS = ("rmse_train", "rmse_test", "edot_train", "edot_test", "dtwd_train", "dtwd_test")

SUBSAMPLE = 2
N_TRAIN = 4
START_INDEX = 19  # the 20th point
DT = 0.01  # s
MAX_STEPS = 3000
STOP_SPEED = 0.1  # mm/s
STOP_STEPS = 4
MAX_COMPONENTS = 15

#: SEDS settings of the benchmark (the published evaluation used the MSE objective).
SEDS_SETTINGS = {"objective": "mse", "eps": 1e-2, "reg": 1e-6, "init": "kbins", "max_iter": 500}
#: LPV-DS settings of the benchmark: the same margin ε [1/s] and regularisation [mm²] as SEDS.
LPVDS_SETTINGS = {"eps": 1e-2, "reg": 1e-6, "p_min": 0.05, "min_variance_ratio": 0.25}
#: How each model reads K off its BIC curve unless ``k_rule`` says: SEDS at the elbow (the
#: published SEDS protocol), LPV-DS at the minimum (:class:`~compliant.models.LPVDS`, Notes).
DEFAULT_K_RULES = {"seds": "elbow", "lpvds": "minimum"}
#: What ``model=`` runs.
MODELS = ("seds", "lpvds", "both")
#: Each model's stability figure: the largest eigenvalue of A_k + A_kᵀ (SEDS, V = |x − x*|²)
#: or of A_kᵀP + P A_k (LPV-DS, V = (x − x*)ᵀP(x − x*)) over the fits [1/s].
STABILITY_KEYS = {"seds": "max_eig_sym_A", "lpvds": "max_eig_lyapunov"}
_NAMES = {"seds": "SEDS", "lpvds": "LPV-DS"}
#: ``model="both"``: LPV-DS's mean training DTWD must be at least this fraction below SEDS's.
DTWD_TRAIN_GAIN = 0.2


# ------------------------------------------------------------------------ metrics
def dtw_distance(a, b) -> float:
    """Dynamic-time-warping distance between two sequences, no window.

    The sum of Euclidean distances between aligned samples along the alignment that
    minimises it (steps (1, 0), (0, 1), (1, 1); both ends aligned).

    Parameters
    ----------
    a : array_like, shape (n, d)
    b : array_like, shape (m, d)

    Notes
    -----
    Row by row over the shorter sequence, each row in O(m) numpy work: with
    ``m_j = min(D[i−1, j], D[i−1, j−1])`` the recursion ``D[i, j] = c[i, j] + min(m_j,
    D[i, j−1])`` is ``D[i, j] = S_j + min_{k ≤ j}(m_k − S_{k−1})`` with ``S`` the running sum
    of row i's costs, a cumulative minimum.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or not len(a) or not len(b):
        raise ValueError(f"a, b: expected (n, d) and (m, d) arrays, got {a.shape} and {b.shape}")
    cost = cdist(a, b) if len(a) <= len(b) else cdist(b, a)
    row = np.cumsum(cost[0])
    shifted = np.empty_like(row)
    best = np.empty_like(row)
    for c in cost[1:]:
        best[0] = row[0]
        np.minimum(row[1:], row[:-1], out=best[1:])
        s = np.cumsum(c)
        shifted[0] = 0.0
        shifted[1:] = s[:-1]
        row = s + np.minimum.accumulate(best - shifted)
    return float(row[-1])


def velocity_rmse(pred, true) -> float:
    """Mean over points of ``√(mean over dimensions of (pred − true)²)``."""
    pred, true = np.asarray(pred, float), np.asarray(true, float)
    return float(np.mean(np.sqrt(np.mean((pred - true) ** 2, axis=1))))


def edot_error(pred, true) -> float:
    """Mean over points of ``|1 − cos∠(pred, true)|``; zero vectors are left out."""
    pred, true = np.asarray(pred, float), np.asarray(true, float)
    norms = np.linalg.norm(pred, axis=1) * np.linalg.norm(true, axis=1)
    ok = norms > 0
    if not ok.any():
        return float("nan")
    cos = np.sum(pred[ok] * true[ok], axis=1) / norms[ok]
    return float(np.mean(np.abs(1.0 - cos)))


def regression_from_target(x, target) -> float:
    """How far a trajectory moves away from ``target`` [its units]: ``max_t max_{s ≥ t}
    (|x_s − x*| − |x_t − x*|)``.

    Zero for a trajectory whose distance to the target never grows. Any SEDS has the Lyapunov
    function ``|x − x*|²`` (``A_k + A_kᵀ ≺ 0``), so its trajectories cannot follow such a
    retreat: this is the part of a demonstration that SEDS cannot reproduce.

    Parameters
    ----------
    x : array_like, shape (T, d)
    target : array_like, shape (d,)
    """
    x = np.asarray(x, dtype=float)
    r = np.linalg.norm(x - np.asarray(target, dtype=float), axis=1)
    farthest_ahead = np.maximum.accumulate(r[::-1])[::-1]
    return float(np.max(farthest_ahead - r))


# ------------------------------------------------------------------------ protocol
def shape_split(shape: str):
    """Subsampled training and test demonstrations: two lists of (x (T, 2), dx (T, 2))."""
    demos = load_lasa(shape)
    pairs = [(d.x[::SUBSAMPLE], d.dx[::SUBSAMPLE]) for d in demos]
    return pairs[:N_TRAIN], pairs[N_TRAIN:]


def score_set(model, pairs) -> dict[str, Any]:
    """The protocol's scores of a model on a set of demonstrations (module docstring, 3–5).

    Parameters
    ----------
    model : SEDS or any object with SEDS's ``predict`` and ``simulate``
        ``predict(X (N, 2)) → ẋ̂ (N, 2)`` [mm/s] and ``simulate(starts, dt=, n_steps=, tol=,
        patience=, return_lengths=True) → (trajectories (n, T, 2), lengths (n,))`` [mm].
    pairs : list of (x (T, 2), dx (T, 2))
        The demonstrations, positions [mm] and velocities [mm/s].

    Returns
    -------
    dict
        ``rmse`` [mm/s], ``edot`` (dimensionless), ``dtwd`` [mm] (mean over the
        demonstrations) and ``repro``, the reproductions (list of (T_i, 2)).
    """
    X = np.vstack([x for x, _ in pairs])
    V = np.vstack([v for _, v in pairs])
    pred = model.predict(X)
    starts = np.array([x[START_INDEX] for x, _ in pairs])
    traj, lengths = model.simulate(
        starts, dt=DT, n_steps=MAX_STEPS, tol=STOP_SPEED, patience=STOP_STEPS, return_lengths=True
    )
    repro = [traj[i, : lengths[i]] for i in range(len(pairs))]
    dtwd = [dtw_distance(r, x) for r, (x, _) in zip(repro, pairs, strict=True)]
    return {
        "rmse": velocity_rmse(pred, V),
        "edot": edot_error(pred, V),
        "dtwd": float(np.mean(dtwd)),
        "repro": repro,
    }


def _choose_k(X, V, lengths, task, params) -> tuple[int, dict[str, Any]]:
    """K of one repetition and, when chosen from the BIC curve, that curve and its candidates."""
    if task["n_components"] is not None:
        return task["n_components"], {}
    k_min, bic = select_components(
        X, V, lengths, max_components=MAX_COMPONENTS, rule="minimum", **params
    )
    k_elbow, k_line, k_peak = bic_elbow(bic)
    info = {
        "bic": bic.tolist(),
        "k_minimum": k_min,
        "k_elbow": k_elbow,
        "k_elbow_line": k_line,
        "k_elbow_second_difference": k_peak,
    }
    return (k_elbow if task["k_rule"] == "elbow" else k_min), info


def _fit_seds(X, V, lengths, task, seed):
    """SEDS of one repetition, its K selection, and the largest eigenvalue of A_k + A_kᵀ."""
    params = {**task["seds"], "random_state": seed}
    k, selection = _choose_k(X, V, lengths, task, params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SEDSConvergenceWarning)
        ds = SEDS(n_components=k, **params).fit(X, V, lengths)
    sym = ds.A_ + np.swapaxes(ds.A_, 1, 2)
    return ds, selection, float(np.linalg.eigvalsh(sym).max())


def _fit_lpvds(X, V, lengths, task, seed):
    """LPV-DS of one repetition (K from its position GMM's BIC curve unless fixed), its
    selection, and the largest eigenvalue of A_kᵀP + P A_k (checked negative by the fit)."""
    fixed = task["n_components"]
    ds = LPVDS(
        n_components="auto" if fixed is None else fixed,
        k_rule=task["k_rule"],
        max_components=MAX_COMPONENTS,
        random_state=seed,
        **task["lpvds"],
    ).fit(X, V, lengths)
    selection = {}
    if ds.bic_ is not None:
        k_elbow, k_line, k_peak = bic_elbow(ds.bic_)
        selection = {
            "bic": ds.bic_.tolist(),
            "k_minimum": int(np.argmin(ds.bic_)) + 1,
            "k_elbow": k_elbow,
            "k_elbow_line": k_line,
            "k_elbow_second_difference": k_peak,
        }
    return ds, selection, float(ds.lyapunov_eigenvalues_.max())


_FITS = {"seds": _fit_seds, "lpvds": _fit_lpvds}


def evaluate_shape(task: dict[str, Any]) -> dict[str, Any]:
    """Run every repetition of one shape (the work item that ``map_fn`` distributes).

    Parameters
    ----------
    task : dict
        ``shape`` (str), ``repetitions`` (int), ``n_components`` (int or None), ``k_rule``
        (``"elbow"`` or ``"minimum"``, used when ``n_components`` is None), ``seeds`` (list of
        int, one per repetition), ``model`` (``"seds"``, the default, or ``"lpvds"``) and
        ``seds`` / ``lpvds`` (the model's keyword arguments).

    Returns
    -------
    dict
        ``shape``, ``model_name``, per-repetition lists of the metrics, ``fit_time_s``, ``k``,
        the stability figure (:data:`STABILITY_KEYS`), ``converged``; ``selection`` (the
        first repetition's BIC curve and the K of each rule, empty for a fixed K); for the
        first repetition the fitted ``model`` and the training/test positions and
        reproductions for the figures.
    """
    shape = task["shape"]
    train, test = shape_split(shape)
    X = np.vstack([x for x, _ in train])
    V = np.vstack([v for _, v in train])
    lengths = [len(x) for x, _ in train]
    out: dict[str, Any] = {m: [] for m in METRICS}
    out.update(shape=shape, model_name=task.get("model", "seds"), fit_time_s=[], k=[], converged=[])
    ends = np.array([x[-1] for x, _ in train]).mean(axis=0)
    out["regression_mm"] = float(np.mean([regression_from_target(x, ends) for x, _ in train]))
    model = task.get("model", "seds")
    key = STABILITY_KEYS[model]
    out[key] = []
    for j, seed in enumerate(task["seeds"]):
        start = time.perf_counter()
        ds, selection, stability = _FITS[model](X, V, lengths, task, int(seed))
        out["fit_time_s"].append(time.perf_counter() - start)
        out["k"].append(int(ds.A_.shape[0]))
        out["converged"].append(bool(getattr(ds, "converged_", True)))
        out[key].append(stability)
        scores = {"train": score_set(ds, train), "test": score_set(ds, test)}
        for part in ("train", "test"):
            for name in ("rmse", "edot", "dtwd"):
                out[f"{name}_{part}"].append(scores[part][name])
        if j == 0:
            out["selection"] = selection
            out["model"] = ds
            out["train"] = [x for x, _ in train]
            out["test"] = [x for x, _ in test]
            out["repro_train"] = scores["train"]["repro"]
            out["repro_test"] = scores["test"]["repro"]
    return out


def published_claims(metrics: dict[str, Any]) -> list[Claim]:
    """The findings of the benchmark: each mean metric below the published SEDS mean.

    The published numbers of :data:`PUBLISHED_SEDS` are means over the 26 single-pattern
    shapes, and no per-shape values are kept here to compare a subset with: like is compared
    with like, so a run on fewer shapes makes no claim (its summary says so).

    Parameters
    ----------
    metrics : dict
        ``mean`` (metric name → mean over shapes, the keys of :data:`PUBLISHED_SEDS`) and
        optionally ``n_shapes`` (default 26); the metrics of :func:`run_lasa` or of any model
        scored with :func:`score_set`.

    Returns
    -------
    list of Claim
        One per metric of :data:`PUBLISHED_SEDS` for a run on the 26 shapes (a non-finite
        mean does not hold), none for a subset.
    """
    mean = metrics["mean"]
    if metrics.get("n_shapes", len(SINGLE_PATTERN_SHAPES)) != len(SINGLE_PATTERN_SHAPES):
        return []
    claims = []
    for m, ref in PUBLISHED_SEDS.items():
        value = float(mean[m])
        unit = f" {UNITS[m.split('_')[0]]}".rstrip()
        claims.append(
            Claim(
                f"mean {_LABELS[m]} below the published SEDS {ref:g}{unit}",
                f"{value:.4g}{unit}",
                bool(np.isfinite(value) and value < ref),
            )
        )
    return claims


_LABELS = {
    "rmse_train": "velocity RMSE on the training demonstrations",
    "rmse_test": "velocity RMSE on the test demonstrations",
    "edot_test": "ė = |1 − cos∠(ẋ̂, ẋ)| on the test demonstrations",
    "dtwd_train": "DTW distance of the reproductions of the training demonstrations",
    "dtwd_test": "DTW distance of the reproductions of the test demonstrations",
}


def stability_checks(metrics: dict[str, Any], model: str = "seds") -> list[Claim]:
    """What holds by construction of SEDS (or by LPV-DS's check after its solve) and of the
    scores (checks, not findings).

    Parameters
    ----------
    metrics : dict
        The stability figure of :data:`STABILITY_KEYS` [1/s] and ``per_shape`` (shape →
        metric name → value).
    model : {"seds", "lpvds"}

    Returns
    -------
    list of Claim
        Every fit stable: ``A_k + A_kᵀ`` negative definite (SEDS's parametrisation guarantees
        it) or ``A_kᵀP + P A_k`` negative definite (LPV-DS checks it after every solve and
        raises otherwise); every score finite (a NaN or an infinite score would mean a failed
        fit or reproduction).
    """
    key = STABILITY_KEYS[model]
    max_eig = float(metrics[key])
    bad = sorted(
        s for s, e in metrics["per_shape"].items() if not all(np.isfinite(e[m]) for m in METRICS)
    )
    matrix = "A_k + A_kᵀ" if model == "seds" else "A_kᵀP + P A_k"
    return [
        Claim(
            f"every fit stable: largest eigenvalue of {matrix} < 0",
            f"{max_eig:.3g} 1/s",
            bool(np.isfinite(max_eig) and max_eig < 0),
        ),
        Claim(
            "every score finite (velocity RMSE, ė, DTWD on training and test demonstrations)",
            "non-finite on " + ", ".join(bad) if bad else "all finite",
            not bad,
        ),
    ]


def comparison_claims(seds: dict[str, Any], lpvds: dict[str, Any]) -> list[Claim]:
    """The findings of ``model="both"``: LPV-DS below this SEDS on the five means of
    :data:`PUBLISHED_SEDS`, and its training DTWD at least :data:`DTWD_TRAIN_GAIN` below.

    Both models run on the same shapes, demonstrations and seeds, so the comparison is like
    for like on any set of shapes (unlike :func:`published_claims`).

    Parameters
    ----------
    seds, lpvds : dict
        Each model's metrics (``mean``: metric name → mean over shapes).

    Returns
    -------
    list of Claim
        Six claims; a non-finite mean holds none.
    """
    claims = []
    for m in PUBLISHED_SEDS:
        ref, value = float(seds["mean"][m]), float(lpvds["mean"][m])
        unit = f" {UNITS[m.split('_')[0]]}".rstrip()
        claims.append(
            Claim(
                f"LPV-DS mean {_LABELS[m]} below this SEDS's {ref:.4g}{unit}",
                f"{value:.4g}{unit}",
                bool(np.isfinite(value) and np.isfinite(ref) and value < ref),
            )
        )
    ref, value = float(seds["mean"]["dtwd_train"]), float(lpvds["mean"]["dtwd_train"])
    gain = 1.0 - value / ref if ref > 0 else float("nan")
    claims.append(
        Claim(
            f"LPV-DS mean training DTWD at least {DTWD_TRAIN_GAIN:.0%} below this SEDS's "
            f"({ref:.4g} mm)",
            f"{value:.4g} mm, {gain:.1%} below",
            bool(np.isfinite(gain) and gain >= DTWD_TRAIN_GAIN),
        )
    )
    return claims


def run_lasa(
    shapes=None,
    repetitions: int = 10,
    n_components: int | None = None,
    random_state: int = 0,
    map_fn=map,
    k_rule: str | None = None,
    model: str = "seds",
) -> ExperimentResult:
    """SEDS, LPV-DS or both on the LASA handwriting shapes with the published protocol
    (module docstring).

    Parameters
    ----------
    shapes : sequence of str, optional
        Shapes to run; default the 26 single-pattern shapes (:data:`SINGLE_PATTERN_SHAPES`).
    repetitions : int
        Repetitions per shape, each with its own seed.
    n_components : int, optional
        Fixed K; ``None`` selects K from the BIC curve up to 15 in every repetition.
    random_state : int
        Seed from which the repetitions' seeds derive (both models get the same seeds).
    map_fn : callable
        ``map``-like; ``compliant.parallel.map_function()`` runs the shapes in processes.
    k_rule : {"elbow", "minimum"}, optional
        How K is read off the BIC curve when ``n_components`` is None, for every model run: at
        its elbow, as the published SEDS evaluation does
        (:func:`~compliant.models.seds.bic_elbow`), or at its minimum. ``None``: each model's
        own rule (:data:`DEFAULT_K_RULES`).
    model : {"seds", "lpvds", "both"}
        The model(s) fitted (:data:`MODELS`).

    Returns
    -------
    ExperimentResult
        ``name="lasa"``. One model: metrics ``mean.<metric>``, ``per_shape.<shape>.<metric>``,
        ``per_shape.<shape>.n_components``, ``mean_n_components``, ``fit_time_s_median``,
        the stability figure (:data:`STABILITY_KEYS`), ``published_seds``, ``protocol``,
        ``checks``; claims :func:`published_claims`; checks :func:`stability_checks`.
        ``"both"``: ``models.<model>.`` each of those, ``comparison`` (per shape and mean
        differences SEDS − LPV-DS, retreat); claims :func:`comparison_claims`; checks both
        models' stability checks.
    """
    shapes = _check_shapes(shapes)
    repetitions = check_int("repetitions", repetitions)
    if n_components is not None:
        n_components = check_int("n_components", n_components)
    if k_rule is not None:
        k_rule = check_choice("k_rule", k_rule, K_RULES)
    model = check_choice("model", model, MODELS)
    names = ["seds", "lpvds"] if model == "both" else [model]
    rules = {name: k_rule or DEFAULT_K_RULES[name] for name in names}
    seeds = np.random.SeedSequence(random_state).generate_state(len(shapes) * repetitions)
    seeds = seeds.reshape(len(shapes), repetitions)
    tasks = [
        {
            "shape": s,
            "repetitions": repetitions,
            "n_components": n_components,
            "k_rule": rules[name],
            "seeds": [int(x) for x in seeds[i]],
            "model": name,
            "seds": dict(SEDS_SETTINGS),
            "lpvds": dict(LPVDS_SETTINGS),
        }
        for name in names
        for i, s in enumerate(shapes)
    ]
    results = list(progress(map_fn(evaluate_shape, tasks), "LASA fits", total=len(tasks)))
    runs = {}
    for name in names:
        mine = [r for r in results if r["model_name"] == name]
        metrics = _metrics(mine, shapes, repetitions, n_components, rules[name], name)
        checks = stability_checks(metrics, name)
        metrics["checks"] = [_claim_record(c) for c in checks]
        runs[name] = (metrics, checks, _figure_data(mine))
    if model != "both":
        metrics, checks, data = runs[model]
        summary = _summary(shapes, repetitions, n_components, rules[model], metrics, model)
        return ExperimentResult("lasa", metrics, published_claims(metrics), checks, data, summary)
    (seds, seds_checks, seds_data), (lpv, lpv_checks, lpv_data) = runs["seds"], runs["lpvds"]
    claims = comparison_claims(seds, lpv)
    checks = [
        Claim(f"{_NAMES[n]}: {c.text}", c.measured, c.holds)
        for n, cs in (("seds", seds_checks), ("lpvds", lpv_checks))
        for c in cs
    ]
    metrics = {
        "models": {"seds": seds, "lpvds": lpv},
        "comparison": _comparison(seds, lpv, shapes),
        "n_shapes": len(shapes),
        "repetitions": repetitions,
        "checks": [_claim_record(c) for c in checks],
    }
    summary = _both_summary(shapes, repetitions, n_components, rules, metrics)
    data = {"models": {"seds": seds_data, "lpvds": lpv_data}}
    return ExperimentResult("lasa", metrics, claims, checks, data, summary)


def _claim_record(c: Claim) -> dict[str, Any]:
    return {"text": c.text, "measured": c.measured, "holds": c.holds}


def _figure_data(results) -> dict[str, Any]:
    """The first repetition's model, demonstrations and reproductions of every shape."""
    keys = ("model", "train", "test", "repro_train", "repro_test")
    return {"shapes": {r["shape"]: {k: r[k] for k in keys if k in r} for r in results}}


def _comparison(seds, lpv, shapes) -> dict[str, Any]:
    """Per shape: SEDS − LPV-DS of every metric (positive: LPV-DS lower) and the retreat."""
    per_shape = {
        s: {
            **{m: seds["per_shape"][s][m] - lpv["per_shape"][s][m] for m in METRICS},
            "regression_mm": seds["per_shape"][s]["regression_mm"],
        }
        for s in shapes
    }
    gain = [per_shape[s]["dtwd_train"] for s in shapes]
    retreat = [per_shape[s]["regression_mm"] for s in shapes]
    return {
        "mean_seds_minus_lpvds": {m: seds["mean"][m] - lpv["mean"][m] for m in METRICS},
        "per_shape_seds_minus_lpvds": per_shape,
        # Where the gain comes from: rank correlation over shapes of the training-DTWD gain
        # with the retreat SEDS cannot follow.
        "dtwd_train_gain_vs_regression_spearman": (
            float(spearmanr(gain, retreat).statistic) if len(shapes) > 2 else float("nan")
        ),
        "dtwd_train_relative_gain": (
            1.0 - lpv["mean"]["dtwd_train"] / seds["mean"]["dtwd_train"]
            if seds["mean"]["dtwd_train"] > 0
            else float("nan")
        ),
    }


def _check_shapes(shapes) -> list[str]:
    if shapes is None:
        shapes = list(SINGLE_PATTERN_SHAPES)
    elif isinstance(shapes, str):
        shapes = [shapes]
    shapes = list(shapes)
    if not shapes:
        raise ValueError("shapes: expected at least one LASA shape, got none")
    from compliant.data.lasa import SHAPES

    unknown = [s for s in shapes if s not in SHAPES]
    if unknown:
        raise ValueError(f"shapes: unknown LASA shapes {unknown}; expected names from {SHAPES}")
    return shapes


def _per_shape(r: dict[str, Any], key: str) -> dict[str, Any]:
    entry: dict[str, Any] = {m: float(np.mean(r[m])) for m in METRICS}
    # Mean over the repetitions (they agree: the kbins initialisation is deterministic).
    entry["n_components"] = float(np.mean(r["k"]))
    entry["fit_time_s"] = float(np.median(r["fit_time_s"]))
    entry[key] = float(np.max(r[key]))
    entry["regression_mm"] = r["regression_mm"]
    entry.update(r.get("selection", {}))
    return entry


def _metrics(results, shapes, repetitions, n_components, k_rule, model) -> dict[str, Any]:
    key = STABILITY_KEYS[model]
    per_shape = {r["shape"]: _per_shape(r, key) for r in results}
    mean = {m: float(np.mean([per_shape[s][m] for s in shapes])) for m in METRICS}
    fit_times = np.concatenate([r["fit_time_s"] for r in results])
    # Where SEDS fails: rank correlation over shapes of the training DTWD with how far the
    # demonstrations retreat from the target (see regression_from_target).
    dtwd_vs_regression = (
        float(
            spearmanr(
                [per_shape[s]["dtwd_train"] for s in shapes],
                [per_shape[s]["regression_mm"] for s in shapes],
            ).statistic
        )
        if len(shapes) > 2
        else float("nan")
    )
    metrics = {
        "mean": mean,
        "mean_n_components": float(np.mean([per_shape[s]["n_components"] for s in shapes])),
        "published_mean_n_components": PUBLISHED_MEAN_K,
        "per_shape": per_shape,
        "dtwd_train_vs_regression_spearman": dtwd_vs_regression,
        "fit_time_s_median": float(np.median(fit_times)),
        "fit_time_s_max": float(np.max(fit_times)),
        key: float(np.max([r[key] for r in results])),
        "published_seds": dict(PUBLISHED_SEDS),
        "n_shapes": len(shapes),
        "repetitions": repetitions,
        "converged_fraction": float(np.mean(np.concatenate([r["converged"] for r in results]))),
        "protocol": {
            "subsample": SUBSAMPLE,
            "train_demos": [1, 2, 3, 4],
            "test_demos": [5, 6, 7],
            "model": model,
            "k": _k_protocol(n_components, k_rule, model),
            "start_point": START_INDEX + 1,
            "dt_s": DT,
            "max_steps": MAX_STEPS,
            "stop_speed_mm_s": STOP_SPEED,
            "stop_steps": STOP_STEPS,
            model: dict(SEDS_SETTINGS if model == "seds" else LPVDS_SETTINGS),
        },
    }
    if n_components is None:
        # Both rules read off the same BIC curves: what the other rule would have chosen.
        metrics["mean_n_components_by_rule"] = {
            rule: float(np.mean([per_shape[s][f"k_{rule}"] for s in shapes]))
            for rule in ("elbow", "minimum")
        }
    return metrics


def _k_protocol(n_components, k_rule, model="seds") -> str | int:
    if n_components is not None:
        return int(n_components)
    on = " of a GMM on x" if model == "lpvds" else ""
    if k_rule == "elbow":
        return f"elbow of the BIC curve{on}, K = 1 … {MAX_COMPONENTS} (Figueroa & Billard 2018)"
    return f"BIC minimum{on}, K = 1 … {MAX_COMPONENTS}"


def _k_text(n_components, k_rule, model) -> str:
    if n_components is not None:
        return f"K = {n_components}"
    on = "x" if model == "lpvds" else "[x, ẋ]"
    return f"K from the BIC of a GMM on {on}, K = 1 … {MAX_COMPONENTS}, " + (
        "at the curve's elbow as in the published SEDS evaluation"
        if k_rule == "elbow"
        else "at its minimum"
    )


def _model_text(model, k) -> str:
    if model == "seds":
        return (
            f"SEDS (objective {SEDS_SETTINGS['objective']}, ε = {SEDS_SETTINGS['eps']:g} 1/s, {k})"
        )
    return (
        f"LPV-DS (Figueroa & Billard 2018: the position covariances dilated to an eigenvalue "
        f"ratio ≥ {LPVDS_SETTINGS['min_variance_ratio']:g}, P by a convex program, the A_k by "
        f"an SDP with A_kᵀP + P A_k ≼ −2εP, ε = {LPVDS_SETTINGS['eps']:g} 1/s, {k})"
    )


def _protocol_text(shapes, repetitions) -> str:
    return (
        f"on {len(shapes)} LASA shape(s), {repetitions} repetition(s), with the published "
        "SEDS protocol: every 2nd sample; demonstrations 1–4 train, 5–7 test; velocity RMSE "
        "[mm/s] and ė on the samples; DTWD [mm] between the demonstration and the Euler "
        "simulation (dt 0.01 s, ≤ 3000 steps, stop once |ẋ| < 0.1 mm/s for 4 steps) from its "
        "20th point. The initialisation (kbins) is deterministic, so repetitions with "
        "different seeds reproduce the same fit."
    )


def _summary(shapes, repetitions, n_components, k_rule, metrics, model="seds") -> str:
    k = _k_text(n_components, k_rule, model)
    mean = metrics["mean"]
    name = "SEDS" if model == "seds" else _NAMES[model]
    checked = (
        "Stability and finite scores hold by construction: they are checks, listed apart."
        if model == "seds"
        else "Stability (A_kᵀP + P A_k negative definite, checked after every solve: a fit "
        "that fails it raises) and finite scores are checks, listed apart."
    )
    lines = [
        f"{_model_text(model, k)} {_protocol_text(shapes, repetitions)}",
        "",
        f"Mean K {metrics['mean_n_components']:.2f} (published SEDS: {PUBLISHED_MEAN_K:g}).",
        "",
        "| | RMSE train | RMSE test | ė train | ė test | DTWD train | DTWD test |",
        "|---|---|---|---|---|---|---|",
        f"| this {name} | " + " | ".join(f"{mean[m]:.4g}" for m in METRICS) + " |",
        "| published SEDS (26 shapes) | {rmse_train:g} | {rmse_test:g} | – | {edot_test:g} | "
        "{dtwd_train:g} | {dtwd_test:g} |".format(**PUBLISHED_SEDS),
        "",
        *(
            []
            if len(shapes) == len(SINGLE_PATTERN_SHAPES)
            else [
                f"The published SEDS numbers compared here are means over the 26 shapes: this "
                f"run on {len(shapes)} of them is not compared with them (no claims). Run all "
                "26 to compare.",
                "",
            ]
        ),
        f"Median fit time {metrics['fit_time_s_median']:.2f} s per shape (K selection "
        "included; a speed goal, measured in benchmarks/bench_lasa.py, not a finding). "
        f"{checked}",
        "",
        "Retreat [mm]: how far the training demonstrations move away from the target "
        "(mean over them), which no SEDS can follow; Spearman ρ(DTWD train, retreat) over the "
        f"shapes = {metrics['dtwd_train_vs_regression_spearman']:.2f}.",
        "",
        *_shape_table(shapes, metrics),
    ]
    return "\n".join(lines)


def _shape_table(shapes, metrics) -> list[str]:
    lines = [
        "| shape | K | RMSE train | RMSE test | ė test | DTWD train | DTWD test | retreat "
        "[mm] | fit [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in shapes:
        e = metrics["per_shape"][s]
        lines.append(
            f"| {s} | {e['n_components']:.3g} | {e['rmse_train']:.3g} | {e['rmse_test']:.3g} | "
            f"{e['edot_test']:.3f} | {e['dtwd_train']:.0f} | {e['dtwd_test']:.0f} | "
            f"{e['regression_mm']:.1f} | {e['fit_time_s']:.2f} |"
        )
    return lines


def _both_summary(shapes, repetitions, n_components, rules, metrics) -> str:
    seds, lpv = metrics["models"]["seds"], metrics["models"]["lpvds"]
    comp = metrics["comparison"]
    lines = [
        f"{_model_text('seds', _k_text(n_components, rules['seds'], 'seds'))} and "
        f"{_model_text('lpvds', _k_text(n_components, rules['lpvds'], 'lpvds'))}, both "
        f"{_protocol_text(shapes, repetitions)} Both models see the same shapes, "
        "demonstrations and seeds: the comparison is like for like on any set of shapes.",
        "",
        "| | K | RMSE train | RMSE test | ė train | ė test | DTWD train | DTWD test | "
        "median fit [s] |",
        "|---|---|---|---|---|---|---|---|---|",
        *(
            f"| {label} | {m['mean_n_components']:.2f} | "
            + " | ".join(f"{m['mean'][k]:.4g}" for k in METRICS)
            + f" | {m['fit_time_s_median']:.2f} |"
            for label, m in (("this SEDS", seds), ("LPV-DS", lpv))
        ),
        "| published SEDS (26 shapes) | 5.67 | {rmse_train:g} | {rmse_test:g} | – | "
        "{edot_test:g} | {dtwd_train:g} | {dtwd_test:g} | – |".format(**PUBLISHED_SEDS),
        "",
        f"LPV-DS's mean training DTWD is {comp['dtwd_train_relative_gain']:.1%} below SEDS's "
        f"(the goal: at least {DTWD_TRAIN_GAIN:.0%}). Where the gain comes from: Spearman "
        "ρ(training-DTWD gain SEDS − LPV-DS, retreat from the target) over the shapes = "
        f"{comp['dtwd_train_gain_vs_regression_spearman']:.2f} (figure retreat_gain.png).",
        "",
        "| shape | retreat [mm] | K SEDS / LPV-DS | DTWD train SEDS / LPV-DS | DTWD test "
        "SEDS / LPV-DS | RMSE test SEDS / LPV-DS | fit [s] SEDS / LPV-DS |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in shapes:
        a, b = seds["per_shape"][s], lpv["per_shape"][s]
        lines.append(
            f"| {s} | {a['regression_mm']:.1f} | {a['n_components']:.3g} / "
            f"{b['n_components']:.3g} | {a['dtwd_train']:.0f} / {b['dtwd_train']:.0f} | "
            f"{a['dtwd_test']:.0f} / {b['dtwd_test']:.0f} | {a['rmse_test']:.3g} / "
            f"{b['rmse_test']:.3g} | {a['fit_time_s']:.2f} / {b['fit_time_s']:.2f} |"
        )
    return "\n".join(lines)
