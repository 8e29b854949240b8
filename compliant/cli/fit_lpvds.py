"""``compliant fit lpvds``: the LPV-DS of Figueroa & Billard 2018 fitted to a demonstration
file through :func:`compliant.skills.fit_lpvds` and saved (the other models:
:mod:`compliant.cli.fit`, :mod:`compliant.cli.fit_mixtures`)."""

from __future__ import annotations

import argparse

from compliant.cli.arguments import renamed, vector
from compliant.data import DemoSet

#: ``skills.fit_lpvds``'s argument names → the options the user typed.
_LPVDS_OPTIONS = {
    "n_components": "--components",
    "max_components": "--max-components",
    "target": "--target",
    "reg": "--reg",
    "dX": "DATA",
    "X": "DATA",
}


def fit_lpvds(args: argparse.Namespace, demos: DemoSet, components: int | str) -> int:
    """Fit, save to ``args.out`` and print the report; errors renamed to the options."""
    from compliant.skills import fit_lpvds as fit
    from compliant.skills import velocities_source

    target = vector("--target", args.target, demos.n_dims)
    try:
        report = fit(
            demos,
            n_components=components,
            target=target,
            reg=1e-6 if args.reg is None else args.reg,
            max_components=15 if args.max_components is None else args.max_components,
            random_state=args.seed,
            source=args.data,
            velocities=velocities_source(args.data),
        )
    except ValueError as exc:
        raise renamed(exc, _LPVDS_OPTIONS) from exc
    report.model.save(args.out, info=report.info)
    print("\n".join(report.lines))
    print(f"wrote {args.out}")
    return 0
