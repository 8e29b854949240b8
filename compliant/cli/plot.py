"""``compliant plot``: a saved model or demonstration file drawn into a figure file."""

from __future__ import annotations

import argparse

from compliant.cli.arguments import (
    add_model_argument,
    add_output_file,
    check_output_file,
    check_suffix,
    loaded,
    vector,
)

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def add_parser(sub) -> None:
    plot = sub.add_parser("plot", help="draw a saved model or demonstration file")
    add_model_argument(
        plot,
        "a .npz written by compliant (GMM, TPGMM, TPHSMM, SEDS, LPVDS, DMP, QuaternionDMP, "
        "DemoSet) or a demonstration .csv",
    )
    add_output_file(plot, "figure to write (.png, .pdf, .svg)")
    plot.add_argument(
        "--stiffness",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="seds, lpvds: stiffness eigenvalues along the motion (default on)",
    )
    plot.add_argument(
        "--start",
        help="seds, lpvds: start of the drawn motion (default: first demonstration's start)",
    )
    plot.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from compliant.skills import load_demos, load_model

    suffix = check_suffix(args.out, FIGURE_SUFFIXES, f"a {', '.join(FIGURE_SUFFIXES)} file")
    check_output_file(args.out, {"MODEL": args.path}, args.force)
    csv = args.path.lower().endswith(".csv")  # demonstrations; a .npz says its kind
    model = loaded("MODEL", load_demos if csv else load_model, args.path)
    # Imported here: matplotlib is only needed by the commands that draw.
    import matplotlib.pyplot as plt

    from compliant.data.io import atomic_open
    from compliant.plots.models import model_figure

    start = _start(args, model)
    fig = model_figure(model, start=start, stiffness=args.stiffness)
    with atomic_open(args.out, "wb") as fh:
        fig.savefig(fh, format=suffix[1:], dpi=110, bbox_inches="tight")
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


def _start(args: argparse.Namespace, model):
    """``--start`` of a SEDS motion (None without it), after checking that ``--start`` and
    ``--no-stiffness`` are options of the model's figure."""
    from compliant.models import STABLE_DS

    start = None
    if args.start is not None:
        if not isinstance(model, STABLE_DS):
            raise ValueError(
                f"--start: only a SEDS or LPVDS model has a motion to start, got a "
                f"{type(model).__name__}"
            )
        start = vector("--start", args.start, model.n_features_in_)
    if not args.stiffness and not isinstance(model, STABLE_DS):
        raise ValueError(
            f"--no-stiffness: only a SEDS or LPVDS figure has a stiffness panel, got a "
            f"{type(model).__name__}"
        )
    return start
