"""Run independent work items in parallel (front layer).

``parallel_map(fn, items)`` has the meaning of ``list(map(fn, items))``: results come back in
input order and, for deterministic ``fn`` (seeds passed in the items), are identical to a
sequential run. Experiments take such a callable as their ``map_fn`` argument.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import re
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from functools import partial
from typing import Any

from compliant.checks import check_choice, check_int

BACKENDS = ("local", "ray")

#: Environment variables that cap the threads of the BLAS/OpenMP libraries in worker processes.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _thread_limit(n_threads: int):
    """Set the BLAS thread caps for processes started inside the block, then restore them."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    try:
        for name in THREAD_VARIABLES:
            os.environ[name] = str(n_threads)
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def parallel_map(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    backend: str = "local",
    n_jobs: int | None = None,
    address: str | None = None,
) -> list[Any]:
    """``[fn(item) for item in items]``, computed in parallel.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function of one argument.
    items : iterable
        Picklable work items.
    backend : {"local", "ray"}
        ``"local"``: a :class:`concurrent.futures.ProcessPoolExecutor` on this machine.
        ``"ray"``: Ray tasks (the optional extra ``compliant[ray]``), on the cluster at
        ``address`` or, without one, on a local Ray instance started on first use.
    n_jobs : int, optional
        Number of worker processes; ``None`` uses every CPU. ``1`` runs in this process,
        without a pool. With Ray, the CPUs of a local instance (ignored on a cluster).
    address : str, optional
        Ray only: the address of an existing cluster (``"auto"``, ``"ray://host:10001"``).

    Returns
    -------
    list
        One result per item, in input order.

    Notes
    -----
    Workers are started with the ``spawn`` method and with the BLAS thread count capped at
    ``max(1, cpu_count // n_jobs)``: small matrix products run much faster single-threaded,
    and several processes each spawning one BLAS thread per core oversubscribe the machine.
    The pool of a given size is kept for the next call (a worker's start costs about 2 s of
    CPU); a worker keeps what ``fn``'s module caches between items, so ``fn`` must be a pure
    function of its item, as the results' identity with a sequential run asks anyway.
    """
    check_execution(backend, n_jobs, address)
    items = list(items)
    n_cpu = os.cpu_count() or 1
    n_jobs = n_cpu if n_jobs is None else int(n_jobs)
    if backend == "ray":
        return _ray_map(fn, items, n_jobs, address)
    n_jobs = min(n_jobs, max(len(items), 1))
    if n_jobs == 1 or len(items) <= 1:
        return [fn(item) for item in items]
    threads = max(1, n_cpu // n_jobs)
    key = (n_jobs, threads)
    try:
        return _windowed_map(fn, items, key, WINDOW_PER_WORKER * n_jobs)
    except BrokenProcessPool:  # a worker died: the next call starts a new pool
        _POOLS.pop(key, None)
        raise


#: Items a map keeps in a pool's queue per worker. A map hands its items out as earlier ones
#: finish, not all at once: maps running at the same time (``compliant reproduce all`` runs
#: its experiments concurrently) then share the workers item by item, where a map that
#: queued all its items would hold them until its last item started.
WINDOW_PER_WORKER = 2


def _windowed_map(fn, items: list, key: tuple[int, int], window: int) -> list:
    """``[fn(item) for item in items]`` on the pool of ``key`` (workers, BLAS threads), at
    most ``window`` items queued or running at a time."""
    results: list[Any] = [None] * len(items)
    todo = iter(enumerate(items))
    index: dict[Future, int] = {}

    def submit(pool) -> None:
        for i, item in todo:
            index[pool.submit(fn, item)] = i
            return

    # The first window starts the workers (on demand, as items are submitted): under the
    # BLAS thread caps, and one map at a time, since the caps are environment variables.
    with _POOL_LOCK, _thread_limit(key[1]):
        pool = _pool(*key)
        for _ in range(window):
            submit(pool)
    while index:
        done, _ = wait(index, return_when=FIRST_COMPLETED)
        for future in done:
            results[index.pop(future)] = future.result()
            submit(pool)
    return results


#: The local pools, kept from call to call: an experiment maps one batch of rollouts after
#: another, and a spawned worker's start (the package's and the compiled kernels' import, the
#: MuJoCo models its functions cache) costs about 2 s of CPU, as much as several rollouts.
#: Keyed by (workers, BLAS threads); shut down at exit (concurrent.futures joins them).
_POOLS: dict[tuple[int, int], ProcessPoolExecutor] = {}
_POOL_LOCK = threading.Lock()


def _pool(n_jobs: int, threads: int) -> ProcessPoolExecutor:
    pool = _POOLS.get((n_jobs, threads))
    if pool is None:
        context = multiprocessing.get_context("spawn")
        pool = _POOLS[(n_jobs, threads)] = ProcessPoolExecutor(n_jobs, mp_context=context)
    return pool


#: A Ray cluster address: "auto", "local", "ray://HOST[:PORT]" (Ray Client) or "HOST:PORT".
_ADDRESS = re.compile(r"auto|local|(ray://)?(?P<host>[^\s:/]+)(:(?P<port>\d{1,5}))?")


def check_execution(backend: str, n_jobs: int | None, address: str | None) -> None:
    """Check :func:`parallel_map`'s execution arguments without starting anything.

    Raises
    ------
    ValueError
        Naming ``backend`` (unknown, or ``"ray"`` without Ray installed), ``n_jobs`` (not an
        integer ≥ 1) or ``address`` (given without Ray, or not of a form Ray accepts).
    """
    check_choice("backend", backend, BACKENDS)
    if n_jobs is not None:
        check_int("n_jobs", n_jobs)
    if address is not None:
        if backend != "ray":
            raise ValueError(
                f"address: a Ray cluster address, only with backend 'ray', got {address!r}"
            )
        match = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
        # A port is optional with ray:// (Ray Client's default 10001), required otherwise.
        needs_port = match is not None and address not in ("auto", "local")
        needs_port = needs_port and not address.startswith("ray://")
        port = match and match.group("port")
        if match is None or (needs_port and port is None) or not 0 < int(port or 1) < 65536:
            raise ValueError(
                "address: expected 'auto', 'local', 'ray://HOST[:PORT]' or 'HOST:PORT', "
                f"got {address!r}"
            )
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ValueError("backend: 'ray' needs the optional extra: pip install 'compliant[ray]'")


def _ray_map(fn, items, n_jobs: int, address: str | None) -> list[Any]:
    try:
        import ray
    except ImportError as exc:
        raise ValueError(
            "backend: 'ray' needs the optional extra: pip install 'compliant[ray]'"
        ) from exc
    if not items:
        return []
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=n_jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    # One CPU per task, like one process per item locally; BLAS single-threaded in the tasks.
    task = ray.remote(num_cpus=1, runtime_env={"env_vars": dict.fromkeys(THREAD_VARIABLES, "1")})
    return ray.get([task(fn).remote(item) for item in items])


def map_function(
    backend: str = "local", n_jobs: int | None = None, address: str | None = None
) -> Callable:
    """A callable with the signature of the builtin ``map`` (``map_fn(fn, items)``) that runs
    :func:`parallel_map`; what the experiments take as ``map_fn``.

    The arguments are checked here (:func:`check_execution`), before any work is given to it.
    """
    check_execution(backend, n_jobs, address)
    return partial(_map_with, backend=backend, n_jobs=n_jobs, address=address)


def _map_with(fn, items, backend, n_jobs, address):
    return parallel_map(fn, items, backend=backend, n_jobs=n_jobs, address=address)
