"""``fit gmm``, ``fit tpgmm`` and ``fit tphsmm``: the mixtures fitted by EM on a data layout,
K given or the BIC minimum, and what their model files record."""

from __future__ import annotations

import argparse
import time

import numpy as np

from compliant.cli.arguments import renamed
from compliant.data import FIELD_NAMES, FIELDS, OPTIONAL_FIELDS, DemoSet, field_columns

#: The candidates of ``fit gmm|tpgmm --components auto``: K = 1 … this (fewer for few data).
MIXTURE_MAX_COMPONENTS = 15
#: The candidates of ``fit tphsmm --components auto``: K = 2 … this (fewer for short demos).
TPHSMM_MAX_COMPONENTS = 15
#: Sample periods spread (largest − least) over more than this fraction of their median: the
#: demonstrations are not on one grid, and durations counted in samples of dt are off.
SAMPLE_PERIOD_SPREAD = 0.01
#: The estimators' argument names → the options the user typed.
_MIXTURE_OPTIONS = {"n_components": "--components", "reg": "--reg", "max_iter": "--max-iter"}


def fit_mixture(args: argparse.Namespace, demos: DemoSet, components: int | str) -> int:
    """``fit gmm|tpgmm``: fit, save with its layout and provenance, print what was fitted.
    A layout with ``quat`` is fitted on its manifold (:func:`layout_manifold`)."""
    fields = _fields(args.fields, demos)
    X, lengths = demos.stack(fields)
    kwargs = dict(
        n_components=components,
        reg=1e-6 if args.reg is None else args.reg,
        init=args.init or "kbins",
        max_iter=100 if args.max_iter is None else args.max_iter,
        random_state=args.seed,
        manifold=layout_manifold(fields, demos),
    )
    start = time.perf_counter()
    try:
        model, bic, selection = _fit_mixture(args, demos, fields, X, lengths, kwargs)
    except ValueError as exc:
        raise renamed(exc, _MIXTURE_OPTIONS) from exc
    elapsed = time.perf_counter() - start
    info = _fit_info(args.data, fields, demos, len(X))
    if args.model == "tpgmm":
        info.update(_transport_info(fields, demos))
    if selection is not None:
        info["components_selection"] = selection
    model.save(args.out, info=info)
    what = "GMM" if args.model == "gmm" else "TP-GMM"
    print("\n".join(_mixture_lines(model, what, demos, fields, X, bic, selection, elapsed)))
    print(f"wrote {args.out}")
    return 0


def _mixture_lines(model, what: str, demos, fields, X, bic, selection, elapsed: float) -> list:
    lines = [
        f"fitted {type(model).__name__} with K={len(model.priors_)} on {len(demos)} "
        f"demonstrations, {len(X)} samples, layout {'+'.join(fields)} (D={X.shape[1]}"
        f"{_on_manifold(model.manifold)})"
    ]
    took = f"in {elapsed:.2f} s"
    if selection is not None:
        lines.append(_selection_line(selection, what))
        took = f"(all {len(selection['K'])} fits in {elapsed:.2f} s)"
    lines.append(
        f"EM: {model.n_iter_} iterations {took}, converged={model.converged_}, "
        f"mean log-likelihood {model.log_likelihood_history_[-1]:.4f} nats/sample, "
        f"BIC {bic:.1f}"
    )
    return lines


def _fit_mixture(args, demos: DemoSet, fields, X, lengths, kwargs: dict):
    """The model, its BIC and, for ``--components auto``, the selection record (the BIC
    minimum over K = 1 … :data:`MIXTURE_MAX_COMPONENTS`, K at most the shortest
    demonstration's length for ``kbins`` and at most the samples over a component's free
    parameters); None for a given K."""
    fit = _mixture_fitter(args, demos, fields, X, lengths, kwargs)
    if kwargs["n_components"] != "auto":
        k = kwargs["n_components"]
        if kwargs["init"] == "kbins" and k > lengths.min():
            raise ValueError(
                f"--components: K = {k} is more than the shortest demonstration's "
                f"{lengths.min()} samples (--init kbins cuts every demonstration into K pieces)"
            )
        return (*fit(k), None)
    # A component's free parameters count the tangent dimension (a quaternion mean has 3).
    d = X.shape[1] if kwargs["manifold"] is None else kwargs["manifold"].tangent_dim
    top = min(MIXTURE_MAX_COMPONENTS, len(X) // (1 + d + d * (d + 1) // 2))
    if kwargs["init"] == "kbins":
        top = min(top, int(lengths.min()))
    if top < 1:
        raise ValueError(f"DATA: {len(X)} samples are too few for one {d}-D component")
    ks = list(range(1, top + 1))
    fits = [fit(k) for k in ks]
    what = "GMM" if args.model == "gmm" else "TP-GMM"
    k, selection = _bic_minimum(ks, [bic for _, bic in fits], what)
    return (*fits[ks.index(k)], selection)


def _mixture_fitter(args, demos: DemoSet, fields, X, lengths, kwargs: dict):
    """K → (the GMM or TP-GMM fitted with K components, its BIC)."""
    from compliant.models import GMM, TPGMM

    if args.model == "gmm":

        def fit(k):
            model = GMM(**{**kwargs, "n_components": k}).fit(X, lengths)
            return model, model.bic(X)

        return fit
    _require_frames(args.data, demos, "a TP-GMM")
    A, b = stacked_frames(demos, fields)

    def fit(k):
        model = TPGMM(**{**kwargs, "n_components": k}).fit(X, A, b, lengths)
        return model, model.bic(X, A, b)

    return fit


def _bic_minimum(ks: list[int], bic: list[float], model: str) -> tuple[int, dict]:
    """The K of least BIC and the selection record kept in the model file's info."""
    k = ks[int(np.argmin(bic))]
    return k, {"rule": f"BIC minimum of the {model}", "K": ks, "bic": [float(v) for v in bic]}


def _selection_line(selection: dict, model: str) -> str:
    ks, bic = selection["K"], selection["bic"]
    k = ks[int(np.argmin(bic))]
    edge = "; the minimum is at the largest K tried" if k == ks[-1] and len(ks) > 1 else ""
    return (
        f"K={k}: BIC minimum over K = {ks[0]}..{ks[-1]} of the {model} (BIC {min(bic):.1f}){edge}"
    )


def stacked_frames(demos: DemoSet, fields) -> tuple[np.ndarray, np.ndarray]:
    """``demos.stack_frames(fields)`` with an error naming ``DATA`` and the demonstration whose
    frames do not fit the layout (a frame that is no rotation cannot turn a ``quat`` block:
    q ↦ q_R ⊗ q needs a rotation q_R)."""
    try:
        return demos.stack_frames(fields)
    except ValueError as exc:
        bad = next((i for i, d in enumerate(demos) if not _frames_fit(d, fields)), None)
        where = "" if bad is None else f"demonstration {bad}: "
        raise ValueError(f"DATA: {where}{exc} (--fields {','.join(fields)})") from exc


def _frames_fit(demo, fields) -> bool:
    try:
        demo.frame_arrays(fields)
    except ValueError:
        return False
    return True


def _require_frames(data: str, demos: DemoSet, model: str) -> None:
    if not demos.has_frames:
        raise ValueError(
            f"DATA: {data!r} has no frames; {model} needs them "
            "(CSV columns frame{j}_p_{i} and frame{j}_R_{r}{c})"
        )


def _fields(spec: str | None, demos: DemoSet) -> tuple[str, ...]:
    if spec is None:
        return tuple(f for f in FIELDS if f != "f" or demos.has_force)
    fields = tuple(s.strip() for s in spec.split(",") if s.strip())
    unknown = [f for f in fields if f not in FIELD_NAMES]
    if unknown or not fields:
        raise ValueError(
            f"--fields: expected a comma-separated subset of {list(FIELD_NAMES)}, got {spec!r}"
        )
    repeated = sorted({f for f in fields if fields.count(f) > 1})
    if repeated:
        raise ValueError(f"--fields: names {', '.join(repeated)} more than once in {spec!r}")
    absent = [f for f in fields if f in OPTIONAL_FIELDS and f not in demos.optional_fields]
    if absent:
        what = {"f": "force", "quat": "orientation", "omega": "orientation"}.get(absent[0])
        raise ValueError(
            f"--fields: names {absent[0]!r}, but DATA has no {what or absent[0]} (its fields: "
            f"{','.join(('t', 'x', 'dx', *demos.optional_fields))})"
        )
    return fields


def layout_manifold(fields, demos: DemoSet):
    """The manifold of a layout's columns: ``None`` (R^D, the Euclidean fit) without ``quat``;
    with it a :class:`~compliant.manifolds.Product` of one factor per field in column order,
    ``Euclidean(width)`` for every field but ``quat``, ``UnitQuaternion()`` for it (``t,x,quat``:
    R¹ × R³ × S³, D = 8 columns, 7 tangent coordinates)."""
    if "quat" not in fields:
        return None
    from compliant.manifolds import Euclidean, Product, UnitQuaternion

    first = demos[0]
    return Product(
        *(
            UnitQuaternion() if f == "quat" else Euclidean(first.fields((f,)).shape[1])
            for f in fields
        )
    )


def _on_manifold(manifold) -> str:
    """``"; on R1 × R3 × S3, 7 tangent coordinates"`` for a model on a manifold, else ``""``."""
    if manifold is None:
        return ""
    from compliant.manifolds import manifold_spec

    return (
        f"; on {' × '.join(manifold_spec(manifold))}, {manifold.tangent_dim} tangent "
        "coordinates: orientations as base-frame rotation vectors"
    )


def _dim_names(fields, demos: DemoSet) -> list[str]:
    """The stacked columns' names, as in CSV (``t``, ``x_0``, …, ``quat_w`` … ``quat_z``)."""
    first = demos[0]
    return [name for f in fields for name in field_columns(f, first.fields((f,)).shape[1])]


def _fit_info(source, fields, demos: DemoSet, n_samples: int) -> dict:
    """What every mixture fit records in its model file's info."""
    return {
        "fields": list(fields),
        "dims": _dim_names(fields, demos),
        "source": source,
        "n_demos": len(demos),
        "n_samples": n_samples,
    }


def _transport_info(fields, demos: DemoSet) -> dict:
    """What a transport skill's file records beyond its layout: the first demonstration's
    frames (the default poses of ``simulate``) and, with ``dx`` and ``f`` in the layout, the
    Rᵛ of the minimal-intervention controller built for it."""
    from compliant.gains.minimal_intervention import REPORT_R, force_input_weight
    from compliant.skills import frames_info

    info = {"first_demo_frames": frames_info(demos)}
    if {"dx", "f"} <= set(fields):
        info["force_input_weight"] = force_input_weight(
            REPORT_R, [d.t for d in demos], [d.dx for d in demos], [d.f for d in demos]
        )[1]
    return info


# ---------------------------------------------------------------------------------- TP-HSMM
def fit_tphsmm(args: argparse.Namespace, demos: DemoSet, components: int | str) -> int:
    """``fit tphsmm``: the states' TP-GMM, their durations at the sample period ``--dt``."""
    from compliant.models import TPHSMM

    _require_frames(args.data, demos, "a TP-HSMM")
    fields = _time_free_fields(args.fields, demos)
    manifold = layout_manifold(fields, demos)
    X, lengths = demos.stack(fields)
    A, b = stacked_frames(demos, fields)
    periods = _sample_periods(demos)
    dt = periods[0] if args.dt is None else args.dt
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"--dt: expected a positive sample period [s], got {args.dt!r}")
    reg = 1e-5 if args.reg is None else args.reg
    max_iter = 100 if args.max_iter is None else args.max_iter
    start = time.perf_counter()
    try:
        k, selection = _tphsmm_components(
            components, args.seed, X, A, b, lengths, reg, max_iter, manifold
        )
        model = TPHSMM(
            k, dt=dt, reg=reg, max_iter=max_iter, random_state=args.seed, manifold=manifold
        )
        model.fit(X, A, b, lengths)
    except ValueError as exc:
        raise renamed(exc, {**_MIXTURE_OPTIONS, "lengths": "--components"}) from exc
    elapsed = time.perf_counter() - start
    model.save(args.out, info=_tphsmm_info(args, demos, fields, len(X), periods, selection))
    print("\n".join(_tphsmm_lines(model, demos, fields, X, selection, periods, args.dt)))
    print(
        f"EM of the states' TP-GMM: {model.n_iter_} iterations, converged={model.converged_}; "
        f"{elapsed:.2f} s in all"
    )
    print(f"wrote {args.out}")
    return 0


def _time_free_fields(spec: str | None, demos: DemoSet) -> tuple[str, ...]:
    """``fit tphsmm``'s layout: default ``x,dx,f`` (``x,dx`` without force); never ``t``."""
    if spec is None:
        return ("x", "dx", "f") if demos.has_force else ("x", "dx")
    fields = _fields(spec, demos)
    if "t" in fields:
        raise ValueError(
            f"--fields: got {spec!r}; a TP-HSMM is time-free — a time column would make its "
            "phase a clock. Expected a subset of x,dx,f,torque,quat,omega"
        )
    return fields


def _sample_periods(demos: DemoSet) -> np.ndarray:
    """The demonstrations' sample periods [s]: their median, least and largest."""
    steps = np.concatenate([np.diff(d.t) for d in demos])
    if steps.size == 0 or not np.median(steps) > 0:
        raise ValueError("DATA: cannot take a sample period from the demonstrations' times")
    return np.array([np.median(steps), steps.min(), steps.max()])


def _tphsmm_components(
    components, seed, X, A, b, lengths, reg: float, max_iter: int, manifold=None
):
    """K of ``fit tphsmm``: the given number, or the BIC minimum over K = 2 … 15 of the
    TP-GMM the states come from (at most the shortest demonstration's length). Returns K and
    the selection record for the file's info (None for a given K)."""
    from compliant.models import TPGMM

    if components != "auto":
        return components, None
    top = min(TPHSMM_MAX_COMPONENTS, int(lengths.min()))
    if top < 2:
        raise ValueError("DATA: a demonstration has fewer than 2 samples; no states to split")
    ks = list(range(2, top + 1))
    bic = [
        TPGMM(k, reg, "kbins", max_iter, random_state=seed, manifold=manifold)
        .fit(X, A, b, lengths)
        .bic(X, A, b)
        for k in ks
    ]
    return _bic_minimum(ks, bic, "TP-GMM")


def _tphsmm_info(args, demos: DemoSet, fields, n_samples: int, periods, selection) -> dict:
    """What a TP-HSMM's file records: the layout, the transport's frames, where dt is from."""
    info = {
        **_fit_info(args.data, fields, demos, n_samples),
        **_transport_info(fields, demos),
        "dt_source": "the demonstrations' median sample period" if args.dt is None else "--dt",
        "sample_period_s": dict(zip(("median", "min", "max"), periods.tolist(), strict=True)),
    }
    if selection is not None:
        info["components_selection"] = selection
    return info


def _tphsmm_lines(model, demos, fields, X, selection, periods, given_dt) -> list[str]:
    k = len(model.priors_)
    lines = [
        f"fitted TPHSMM with K={k} states on {len(demos)} demonstrations, {len(X)} samples, "
        f"layout {'+'.join(fields)} (D={X.shape[1]}{_on_manifold(model.manifold)}), "
        f"P={model.n_frames_} frames"
    ]
    if selection is not None:
        lines.append(_selection_line(selection, "TP-GMM"))
    if given_dt is None:
        lines.append(f"dt = {model.dt:.6g} s: the demonstrations' median sample period")
    else:
        lines.append(
            f"dt = {model.dt:.6g} s (--dt; the demonstrations' median sample period is "
            f"{periods[0]:.6g} s, and durations are counted in samples of dt)"
        )
    median, lo, hi = periods
    if hi - lo > SAMPLE_PERIOD_SPREAD * median:
        lines.append(
            f"warning: the sample periods range over {lo:.4g}–{hi:.4g} s; the durations count "
            "samples as if each lasted dt, so they are off where the sampling differs "
            "(resample the demonstrations onto one grid)"
        )
    mean = model.duration_means_
    lines.append(
        f"state durations: means {mean.min():.3g}–{mean.max():.3g} s; D_max = "
        f"{model.max_duration_} samples ({model.max_duration_ * model.dt:.3g} s)"
    )
    return lines
