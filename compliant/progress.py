"""Progress of long loops: a bar on a terminal, one line per finished item in a log.

A utility beside the numerics layer (any layer may import it): it only writes to standard
error. On a terminal it redraws one line (``desc ███···· i/n elapsed``); anywhere else (a log
file, a pipe, CI) it writes one line per finished item, ``desc: i/n (elapsed s)``, at most one
a second (and always the last), so that a log shows how far a run got and how long each stage
took.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TypeVar

T = TypeVar("T")


#: Off a terminal, items finished sooner than this after the last line written [s] share the
#: next line (a loop that only hands out tasks would otherwise write one line per task).
LOG_INTERVAL_S = 1.0


def progress(
    items: Iterable[T],
    desc: str,
    total: int | None = None,
    stream=None,
    interval: float = LOG_INTERVAL_S,
) -> Iterator[T]:
    """Yield ``items`` while reporting how many are done.

    An item counts as finished when the loop asks for the next one (or ends): where the
    loop only hands items out (``map_fn(f, progress(tasks, ...))`` with a parallel
    ``map_fn``), the count is that of the items handed out.

    Parameters
    ----------
    items : iterable
    desc : str
        What is being counted (``"transport reproductions"``).
    total : int, optional
        Number of items; ``len(items)`` when it has one.
    stream : file, optional
        Where to write; standard error by default. A terminal (``stream.isatty()``) gets a
        bar redrawn in place; anything else one line per finished item.
    interval : float
        Off a terminal, the shortest time between two lines [s]: an item finished sooner
        is counted in the next line; the last item always gets its line.
    """
    stream = sys.stderr if stream is None else stream
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    live = hasattr(stream, "isatty") and stream.isatty() and not _LINES_ONLY[0]
    start = last = time.perf_counter()
    count = logged = 0
    for item in items:
        if live:
            _draw(stream, desc, count, total, time.perf_counter() - start)
        yield item
        count += 1
        now = time.perf_counter()
        if not live and (count == total or now - last >= interval):
            _log_line(stream, desc, count, total, now - start)
            last, logged = now, count
    if live:
        _draw(stream, desc, count, total, time.perf_counter() - start)
        stream.write("\n")
        stream.flush()
    elif logged != count:
        _log_line(stream, desc, count, total, time.perf_counter() - start)


#: Set while several loops report at once (:func:`progress_lines`).
_LINES_ONLY = [False]


@contextmanager
def progress_lines():
    """Inside the block every progress reports as it does in a log, one line per finished
    stage, also on a terminal: loops that report at the same time (experiments run in
    threads) would otherwise redraw their bars over each other."""
    before = _LINES_ONLY[0]
    _LINES_ONLY[0] = True
    try:
        yield
    finally:
        _LINES_ONLY[0] = before


def _log_line(stream, desc: str, count: int, total: int | None, elapsed: float) -> None:
    done = f"{count}/{total}" if total else f"{count}"
    stream.write(f"{desc}: {done} ({elapsed:.1f} s)\n")
    stream.flush()


def _draw(stream, desc: str, count: int, total: int | None, elapsed: float) -> None:
    if total:
        width = 24
        filled = int(width * count / total)
        bar = "█" * filled + "·" * (width - filled)
        text = f"\r{desc} {bar} {count}/{total} {elapsed:5.1f} s"
    else:
        text = f"\r{desc} {count} {elapsed:5.1f} s"
    stream.write(text)
    stream.flush()
