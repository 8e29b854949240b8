"""``compliant reproduce``: the report's experiments run on the simulator into one output
folder, with their figures, a summary of every claim and check, and optional videos."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from compliant.cli.arguments import check_seed, command_record, map_function
from compliant.progress import progress_lines
from compliant.report import (
    SUMMARY_FILES,
    result_lines,
    staged_output,
    tally,
    write_result,
    write_summary,
)

EXPERIMENTS = ("transport", "stiffness", "nullspace", "tray")


def add_parser(sub) -> None:
    rep = sub.add_parser("reproduce", help="run the report's experiments on the simulator")
    rep.add_argument(
        "experiment",
        nargs="?",
        default="all",
        choices=[*EXPERIMENTS, "all"],
        help="which experiment (default: all)",
    )
    rep.add_argument("--out", default="out", help="output folder (default: out)")
    rep.add_argument("--quick", action="store_true", help="smaller run (about a minute)")
    rep.add_argument(
        "--force",
        action="store_true",
        help="replace the folders of the experiments this run does not run as well (removed); "
        "without it they are kept and the summary covers them, each under its own run",
    )
    rep.add_argument("--seed", type=int, default=0, help="random seed")
    _add_execution_options(rep)
    rep.add_argument(
        "--tank",
        choices=("on", "off"),
        default="off",
        help="on: every variable impedance on the arm pays its stiffness changes from an "
        "energy tank (Ferraguti et al. 2013) and the claims are judged on those runs; default "
        "off, the report's laws as printed. Either way each arm experiment also runs the other "
        "setting and reports passivity and the tank's cost",
    )
    rep.add_argument(
        "--model",
        choices=("seds", "lpvds"),
        default="seds",
        help="stiffness: the stable dynamical system learned, SEDS (default, the report's) or "
        "the LPV-DS of Figueroa & Billard 2018",
    )
    rep.add_argument(
        "--video",
        action="store_true",
        help="GIFs of the arm rendered offscreen (needs EGL or OSMesa)",
    )
    rep.set_defaults(func=run)


def _add_execution_options(rep: argparse.ArgumentParser) -> None:
    """Where the experiments' independent jobs run."""
    rep.add_argument(
        "--backend",
        choices=["local", "ray"],
        default="local",
        help="where independent jobs (rollouts) run: local processes or Ray",
    )
    rep.add_argument("--jobs", type=int, default=None, help="local worker processes")
    rep.add_argument(
        "--address", default=None, help="Ray cluster address (default: start a local Ray instance)"
    )


def _experiments() -> dict:
    """Experiment name → (run(quick, seed, map_fn, tank) → ExperimentResult, figures function)."""
    from compliant.experiments.nullspace import run_nullspace
    from compliant.experiments.stiffness import run_stiffness
    from compliant.experiments.transport import run_transport
    from compliant.experiments.tray import run_tray
    from compliant.plots import nullspace as nullspace_plots
    from compliant.plots import stiffness as stiffness_plots
    from compliant.plots import transport as transport_plots
    from compliant.plots import tray as tray_plots

    return {
        "transport": (
            lambda quick, seed, map_fn, tank: run_transport(
                quick=quick, random_state=seed, map_fn=map_fn, tank=tank
            ),
            transport_plots.figures,
        ),
        "stiffness": (
            lambda quick, seed, map_fn, tank, model="seds": run_stiffness(
                quick=quick, random_state=seed, tank=tank, model=model
            ),
            stiffness_plots.figures,
        ),
        "nullspace": (
            lambda quick, seed, map_fn, tank: run_nullspace(
                quick=quick, random_state=seed, map_fn=map_fn, tank=tank
            ),
            nullspace_plots.figures,
        ),
        # Task space only: no arm, so no tank to switch (the option does not reach it).
        "tray": (
            lambda quick, seed, map_fn, tank: run_tray(
                quick=quick, random_state=seed, map_fn=map_fn
            ),
            tray_plots.figures,
        ),
    }


def run(args: argparse.Namespace) -> int:
    """Run the experiments into ``--out`` as one run (``compliant.report.staged_output``): the
    folders of the experiments it runs and the summary are replaced once it is complete; the
    other experiments' folders an earlier run left are kept and summarised beside this run's,
    each section naming its run (``compliant.report.earlier_results``), or with ``--force``
    replaced too (removed)."""
    from compliant.report import earlier_results

    # Every argument is checked before the first experiment starts.
    check_seed(args.seed)
    if args.model != "seds" and args.experiment in ("transport", "nullspace", "tray"):
        raise ValueError(
            f"--model: only the stiffness experiment learns a stable dynamical system; "
            f"{args.experiment} has none to choose"
        )
    map_fn = map_function(args)
    experiments = _experiments()
    names = list(experiments) if args.experiment == "all" else [args.experiment]
    others = [n for n in EXPERIMENTS if n not in names]
    kept = [] if args.force else earlier_results(args.out, others, option="--out")
    owned = EXPERIMENTS if args.force else names
    record = command_record(args, args.seed)
    results, durations = [], {}
    with staged_output(args.out, (*owned, *SUMMARY_FILES)) as stage:
        for name, result, seconds in _run_all(names, experiments, args, map_fn):
            figures = experiments[name][1]
            start = time.perf_counter()
            folder = write_result(result, stage, figures(result), run=record)
            if args.video:
                _videos(result, folder, Path(args.out) / name)
            durations[name] = seconds + time.perf_counter() - start
            results.append(result)
            print(f"{name}: {durations[name]:.1f} s")
            print("\n".join(result_lines(result)))
        write_summary(results, stage, durations, record, kept=kept, order=EXPERIMENTS)
    return _report(args.out, names, kept, results)


def _run_all(names: list[str], experiments: dict, args, map_fn):
    """Yield ``(name, result, seconds)`` for each experiment of ``names``, in that order.

    The experiments are independent (each its own seeds, models and simulations), so they run
    at the same time, each in a thread of this process that hands its rollouts to the same
    ``map_fn`` (:func:`compliant.parallel.parallel_map` shares a pool's workers between maps
    item by item): one experiment's serial work — fits, plans, a PoWER update — runs while
    the others' rollouts keep the workers busy. Their results are the same as one after the
    other. Figures and files are made here, in the caller's thread, one experiment at a time
    (Matplotlib is not thread-safe); ``seconds`` is the experiment's own wall-clock time,
    which overlaps the others'.
    """

    def one(name):
        run_experiment = experiments[name][0]
        start = time.perf_counter()
        # Only a non-default model is passed: the experiments' interface stays
        # (quick, seed, map_fn, tank) for the others.
        extra = {"model": args.model} if name == "stiffness" and args.model != "seds" else {}
        result = run_experiment(args.quick, args.seed, map_fn, args.tank == "on", **extra)
        return result, time.perf_counter() - start

    if len(names) == 1:
        yield names[0], *one(names[0])
        return
    with progress_lines():  # bars redrawn in place would overwrite each other
        threads = [_Thread(one, name) for name in names]
        for thread in threads:
            thread.start()
        for name, thread in zip(names, threads, strict=True):
            yield name, *thread.outcome()


class _Thread(threading.Thread):
    """An experiment's thread. A daemon: an interrupt or an error in the caller ends the
    command without waiting for the other experiments to finish."""

    def __init__(self, fn, *args):
        super().__init__(daemon=True, name=f"experiment {args[0]}")
        self.fn, self.args, self.result, self.error = fn, args, None, None

    def run(self) -> None:
        try:
            self.result = self.fn(*self.args)
        except BaseException as exc:  # handed to the caller, which raises it
            self.error = exc

    def outcome(self):
        """The function's result once it has returned; its exception raised if it raised."""
        self.join()
        if self.error is not None:
            raise self.error
        return self.result


def _report(out: str, names: list[str], kept: list, results: list) -> int:
    """What was written and kept, the tally; status 1 unless every claim and check holds."""
    out = Path(out)
    print(
        f"wrote {', '.join(str(out / n) for n in names)}, {out / 'report.md'} and "
        f"{out / 'report.html'}"
    )
    if kept:
        print(
            "kept from earlier runs and summarised beside this one, each under its own run: "
            + ", ".join(f"{k.result.name} (run {k.run.get('id')})" for k in kept)
            + " (--force replaces them)"
        )
    count = tally(results)
    print(f"{count}.")
    if not count.ok:
        print(f"not every claim holds or check passes ({count})", file=sys.stderr)
        return 1
    return 0


def _videos(result, folder, final) -> None:
    """GIFs of ``result`` into the staged ``folder``, named as they will be in ``final``."""
    from compliant.video import experiment_videos

    try:
        written = experiment_videos(result, folder)
    except RuntimeError as exc:  # no EGL/OSMesa: say so in one line and go on
        print(f"  video skipped: {exc}")
        return
    for path in written:
        print(f"  video {Path(final) / Path(path).name}")
