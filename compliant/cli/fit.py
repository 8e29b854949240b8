"""``compliant fit``: a model fitted to a demonstration file and saved (the mixtures in
:mod:`compliant.cli.fit_mixtures`, LPV-DS in :mod:`compliant.cli.fit_lpvds`, SEDS and the DMP
through :mod:`compliant.skills`)."""

from __future__ import annotations

import argparse

import numpy as np

from compliant.cli.arguments import (
    add_output_file,
    check_output_file,
    check_seed,
    loaded,
    renamed,
    vector,
)
from compliant.cli.fit_lpvds import fit_lpvds
from compliant.cli.fit_mixtures import fit_mixture, fit_tphsmm
from compliant.data import FIELD_NAMES, DemoSet

#: ``fit --init`` and ``fit seds --objective``: ``compliant.models.initialization.INITS`` and
#: ``compliant.models.seds.OBJECTIVES``, restated so that the parser needs no model module
#: (tests/test_cli.py checks that they are the same).
INITS = ("kmeans", "kbins", "random")
OBJECTIVES = ("likelihood", "mse")

#: Options of ``fit`` that only some models take, and which.
_FIT_OPTIONS = {
    "fields": ("--fields", ("gmm", "tpgmm", "tphsmm", "dmp")),
    "objective": ("--objective", ("seds",)),
    "target": ("--target", ("seds", "lpvds")),
    "max_components": ("--max-components", ("seds", "lpvds")),
    "basis": ("--basis", ("dmp",)),
    "demo": ("--demo", ("dmp",)),
    "reg": ("--reg", ("gmm", "tpgmm", "tphsmm", "seds", "lpvds")),
    "init": ("--init", ("gmm", "tpgmm", "seds")),
    "max_iter": ("--max-iter", ("gmm", "tpgmm", "tphsmm", "seds")),
    "dt": ("--dt", ("tphsmm",)),
}

#: ``fit seds``: ``skills.fit_seds``'s argument names → the options the user typed.
_SEDS_OPTIONS = {
    "n_components": "--components",
    "max_components": "--max-components",
    "objective": "--objective",
    "target": "--target",
    "reg": "--reg",
    "max_iter": "--max-iter",
    "dX": "DATA",
    "X": "DATA",
}


def add_parser(sub) -> None:
    fit = sub.add_parser("fit", help="fit a model to a demonstration file")
    fit.add_argument(
        "model",
        choices=["gmm", "tpgmm", "tphsmm", "seds", "lpvds", "dmp"],
        help="model to fit (lpvds: the LPV-DS of Figueroa & Billard 2018)",
    )
    fit.add_argument(
        "data", metavar="DATA", help="demonstrations: .csv (see README) or .npz (DemoSet.save)"
    )
    fit.add_argument(
        "--components",
        "-k",
        help="number K or 'auto' (gmm, tpgmm: required, 'auto' = the BIC minimum over "
        "K = 1..15; tphsmm: required, 'auto' = the TP-GMM's BIC minimum over K = 2..15; seds: "
        "'auto' = by BIC, the default; lpvds: 'auto' = the BIC minimum of a GMM on x over "
        "K = 1..--max-components, the default)",
    )
    add_output_file(fit, "model file to write (.npz)", never="an input")
    _add_model_options(fit)
    fit.add_argument("--seed", type=int, default=0, help="random seed")
    fit.set_defaults(func=run)


def _add_model_options(fit: argparse.ArgumentParser) -> None:
    """The options that only some models take (:data:`_FIT_OPTIONS`)."""
    fit.add_argument(
        "--fields",
        help=f"gmm, tpgmm: comma-separated layout, subset of {','.join(FIELD_NAMES)} "
        "(default: t,x,dx and f when the data has force; torque, quat and omega only when "
        "named; with quat the fit is on R^d × S³); tphsmm: subset of x,dx,f,torque,quat,omega "
        "(default x,dx,f, no t); dmp: x (positions, the default) or quat (a QuaternionDMP)",
    )
    fit.add_argument(
        "--reg",
        type=float,
        help="covariance regularisation in variance units (default 1e-6; tphsmm 1e-5)",
    )
    fit.add_argument("--init", choices=INITS, help="initialisation (default kbins)")
    fit.add_argument(
        "--max-iter", type=int, help="EM (default 100) or L-BFGS-B (seds, 500) iterations at most"
    )
    fit.add_argument("--objective", choices=OBJECTIVES, help="seds: objective (default likelihood)")
    fit.add_argument(
        "--target",
        help="seds, lpvds: attractor x,y,z [m] (default: mean end of the demonstrations)",
    )
    fit.add_argument(
        "--max-components",
        type=int,
        help="seds, lpvds: largest K tried by --components auto (15)",
    )
    fit.add_argument(
        "--dt",
        type=float,
        help="tphsmm: the filter's sample period [s] (default: the demonstrations' median)",
    )
    fit.add_argument(
        "--basis",
        type=int,
        help="dmp: basis functions per dimension, or per axis of an orientation (20)",
    )
    fit.add_argument(
        "--demo", type=int, help="dmp: index of the demonstration to imitate (default 0)"
    )


def run(args: argparse.Namespace) -> int:
    from compliant.skills import load_demos

    check_seed(args.seed)
    check_output_file(args.out, {"DATA": args.data}, args.force)
    _check_fit_options(args)
    components = _components(args.components, args.model) if args.model != "dmp" else None
    demos = loaded("DATA", load_demos, args.data)
    _check_data_scale(demos)
    if args.model == "seds":
        return _fit_seds(args, demos, components)
    if args.model == "lpvds":
        return fit_lpvds(args, demos, components)
    if args.model == "dmp":
        return _fit_dmp(args, demos)
    if args.model == "tphsmm":
        return fit_tphsmm(args, demos, components)
    return fit_mixture(args, demos, components)


def _check_fit_options(args: argparse.Namespace) -> None:
    for attr, (option, models) in _FIT_OPTIONS.items():
        if getattr(args, attr) is not None and args.model not in models:
            raise ValueError(
                f"{option}: not an option of fit {args.model} (only of fit {' / '.join(models)})"
            )
    if args.model == "dmp" and args.components is not None:
        raise ValueError("--components: not an option of fit dmp (a DMP has --basis functions)")


def _components(text: str | None, model: str) -> int | str:
    if text is None:
        if model in ("seds", "lpvds"):
            return "auto"
        raise ValueError(f"--components: required for fit {model} (the number K or 'auto')")
    if text == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"--components: expected an integer or 'auto', got {text!r}") from None


#: What a column's values are measured in, for the error on values too large to fit.
_UNITS_HINT = {
    "x": "positions in m, velocities in m/s, forces in N",
    "torque": "torques in N m",
    "omega": "angular velocities in rad/s",
}


def _check_data_scale(demos: DemoSet) -> None:
    """Refuse, naming the column, values whose squares overflow every fit (the models check
    it too, in their own argument names)."""
    from compliant.models.guards import MAX_MAGNITUDE

    # Every field but the quaternions (unit, checked on reading).
    optional = [f for f in demos.optional_fields if f != "quat"]
    for field in ("t", "x", "dx", *optional):
        values = np.abs(demos.stack((field,))[0])
        if values.size and values.max() > MAX_MAGNITUDE:
            i = int(np.argmax(values.max(axis=0)))
            column = "t" if field == "t" else f"{field}_{i}"
            raise ValueError(
                f"DATA: column {column} holds values up to {values.max():.3g}; beyond "
                f"{MAX_MAGNITUDE:.0e} the squares a fit sums overflow float64 (are the units "
                f"right? {_UNITS_HINT.get(field, _UNITS_HINT['x'])})"
            )
    if demos.has_frames:  # frame origins are positions too (frame{j}_p_{i})
        _, b = demos.stack_frames(("x",))
        if np.abs(b).max() > MAX_MAGNITUDE:
            _, j, i = np.unravel_index(int(np.argmax(np.abs(b))), b.shape)
            raise ValueError(
                f"DATA: column frame{j}_p_{i} holds values up to {np.abs(b).max():.3g}; beyond "
                f"{MAX_MAGNITUDE:.0e} the squares a fit sums overflow float64 (positions in m?)"
            )


def _fit_seds(args: argparse.Namespace, demos: DemoSet, components: int | str) -> int:
    from compliant.skills import fit_seds, velocities_source

    target = vector("--target", args.target, demos.n_dims)
    try:
        report = fit_seds(
            demos,
            n_components=components,
            objective=args.objective or "likelihood",
            target=target,
            reg=1e-6 if args.reg is None else args.reg,
            init=args.init or "kbins",
            max_iter=500 if args.max_iter is None else args.max_iter,
            max_components=15 if args.max_components is None else args.max_components,
            random_state=args.seed,
            source=args.data,
            velocities=velocities_source(args.data),
        )
    except ValueError as exc:
        raise renamed(exc, _SEDS_OPTIONS) from exc
    return _saved(report, args.out)


def _fit_dmp(args: argparse.Namespace, demos: DemoSet) -> int:
    """``fit dmp``: a position DMP on x, or with ``--fields quat`` a QuaternionDMP on the
    orientations (one field per file: a DMP file holds one of them)."""
    from compliant.skills import fit_dmp, fit_quaternion_dmp

    fit = fit_quaternion_dmp if _dmp_field(args.fields, demos) == "quat" else fit_dmp
    try:
        report = fit(
            demos,
            n_basis=20 if args.basis is None else args.basis,
            demo=0 if args.demo is None else args.demo,
            source=args.data,
        )
    except ValueError as exc:
        raise renamed(exc, {"n_basis": "--basis", "demo": "--demo", "demos": "DATA"}) from exc
    return _saved(report, args.out)


def _dmp_field(spec: str | None, demos: DemoSet) -> str:
    """``fit dmp --fields``: ``x`` (the default) or ``quat`` (which the data must have)."""
    if spec is None:
        return "x"
    fields = [s.strip() for s in spec.split(",") if s.strip()]
    field = fields[0] if len(fields) == 1 else None
    if field not in ("x", "quat"):
        raise ValueError(
            f"--fields: fit dmp imitates one field, x (positions: a DMP) or quat (orientations: "
            f"a QuaternionDMP), got {spec!r}; fit x and quat into two files"
        )
    if field == "quat" and not demos.has_quat:
        raise ValueError(
            f"--fields: names 'quat', but DATA has no orientation (its fields: "
            f"{','.join(('t', 'x', 'dx', *demos.optional_fields))})"
        )
    return field


def _saved(report, out: str) -> int:
    """A skills fit report's model saved to ``out`` with its info, and its lines printed."""
    report.model.save(out, info=report.info)
    print("\n".join(report.lines))
    print(f"wrote {out}")
    return 0
