"""``compliant bench``: the field's benchmarks (the LASA handwriting set, with SEDS, LPV-DS or
both) run into one output folder."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from compliant.cli.arguments import check_seed, command_record, map_function
from compliant.report import result_lines, staged_output, tally, write_result


def add_parser(sub) -> None:
    bench = sub.add_parser("bench", help="benchmarks of the field")
    bench.add_argument("benchmark", choices=["lasa"], help="the LASA handwriting benchmark")
    bench.add_argument("--out", default="out", help="output folder (default: out)")
    bench.add_argument("--shapes", nargs="+", help="shape names (default: the 26 single ones)")
    bench.add_argument("--repetitions", type=int, default=10, help="seeds per shape")
    bench.add_argument(
        "--components",
        "-k",
        type=int,
        default=None,
        help="K per shape (default: chosen from the BIC curve up to 15, see --k-rule)",
    )
    bench.add_argument(
        "--k-rule",
        choices=["elbow", "minimum"],
        default=None,
        help="how K is read off the BIC curve: its elbow, as the published SEDS evaluation "
        "does, or its minimum (default: SEDS at the elbow, LPV-DS at the minimum)",
    )
    bench.add_argument(
        "--model",
        choices=["seds", "lpvds", "both"],
        default="seds",
        help="seds (default), lpvds (the LPV-DS of Figueroa & Billard 2018) or both, compared "
        "shape by shape on the same demonstrations and seeds",
    )
    bench.add_argument(
        "--backend", choices=["local"], default="local", help="where shapes run: local processes"
    )
    bench.add_argument("--jobs", type=int, default=None, help="worker processes")
    bench.add_argument("--seed", type=int, default=0, help="random seed")
    bench.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the LASA benchmark into ``--out``/lasa as one run (``staged_output``)."""
    from compliant.experiments.lasa import run_lasa
    from compliant.plots import lasa as lasa_plots

    map_fn = _check_bench(args)  # every argument checked before the first fit
    start = time.perf_counter()
    with staged_output(args.out, ("lasa",)) as stage:
        result = run_lasa(
            shapes=args.shapes or None,
            repetitions=args.repetitions,
            n_components=args.components,
            random_state=args.seed,
            map_fn=map_fn,
            k_rule=args.k_rule,
            model=args.model,
        )
        write_result(result, stage, lasa_plots.figures(result), run=command_record(args, args.seed))
    print(f"lasa: {time.perf_counter() - start:.1f} s, wrote {Path(args.out) / result.name}")
    print("\n".join(result_lines(result)))
    print(f"{tally([result])}.")
    return 0 if result.all_claims_hold else 1


def _check_bench(args: argparse.Namespace):
    """Check ``bench lasa``'s arguments and that the data set is installed; return its
    ``map_fn``."""
    from compliant.data.lasa import SHAPES, data_folder

    check_seed(args.seed)
    if args.repetitions < 1:
        raise ValueError(f"--repetitions: expected an integer ≥ 1, got {args.repetitions}")
    if args.components is not None and args.components < 1:
        raise ValueError(f"--components: expected an integer ≥ 1, got {args.components}")
    unknown = [s for s in args.shapes or () if s not in SHAPES]
    if unknown:
        raise ValueError(f"--shapes: unknown LASA shapes {unknown}; expected names from {SHAPES}")
    try:
        data_folder()
    except ImportError as exc:
        raise ValueError(f"bench lasa: {exc}") from exc
    return map_function(args)
