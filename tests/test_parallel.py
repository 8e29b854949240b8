import os

import numpy as np
import pytest

from compliant.parallel import map_function, parallel_map


def seeded_draw(seed: int) -> list[float]:
    return np.random.default_rng(seed).normal(size=3).tolist()


def blas_threads(_: int) -> str | None:
    return os.environ.get("OPENBLAS_NUM_THREADS")


def test_local_backend_keeps_input_order_and_matches_sequential():
    items = list(range(7))
    sequential = [seeded_draw(i) for i in items]
    assert parallel_map(seeded_draw, items, n_jobs=2) == sequential
    assert parallel_map(seeded_draw, items, n_jobs=1) == sequential
    assert list(map_function(n_jobs=2)(seeded_draw, items)) == sequential


def test_workers_run_single_threaded_blas_and_the_parent_is_untouched():
    before = os.environ.get("OPENBLAS_NUM_THREADS")
    n_cpu = os.cpu_count() or 1
    if n_cpu < 2:
        pytest.skip("needs two CPUs")
    assert parallel_map(blas_threads, [0, 1], n_jobs=n_cpu) == ["1", "1"]
    assert os.environ.get("OPENBLAS_NUM_THREADS") == before


def test_empty_and_bad_arguments():
    assert parallel_map(seeded_draw, []) == []
    with pytest.raises(ValueError, match="backend"):
        parallel_map(seeded_draw, [1], backend="dask")
    with pytest.raises(ValueError, match="n_jobs"):
        parallel_map(seeded_draw, [1], n_jobs=0)


def test_ray_backend_matches_sequential_results():
    ray = pytest.importorskip("ray")
    import sys

    # Ray's workers cannot import this test module: send its functions by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    items = list(range(5))
    try:
        got = parallel_map(seeded_draw, items, backend="ray", n_jobs=2)
    finally:
        ray.shutdown()
    assert got == [seeded_draw(i) for i in items]


class _CountingPool:
    """A stand-in for the process pool that runs items in threads and records how many were
    queued or running at once."""

    def __init__(self):
        from concurrent.futures import ThreadPoolExecutor

        self.threads = ThreadPoolExecutor(2)
        self.outstanding = self.most = 0

    def submit(self, fn, item):
        self.outstanding += 1
        self.most = max(self.most, self.outstanding)
        future = self.threads.submit(fn, item)
        future.add_done_callback(lambda _: self._done())
        return future

    def _done(self):
        self.outstanding -= 1


def test_a_map_queues_at_most_its_window_and_keeps_input_order(monkeypatch):
    import compliant.parallel as parallel

    pool = _CountingPool()
    monkeypatch.setattr(parallel, "_pool", lambda n_jobs, threads: pool)
    items = list(range(30))
    assert parallel.parallel_map(seeded_draw, items, n_jobs=2) == [seeded_draw(i) for i in items]
    # The whole list at once would have queued 30: a concurrent map's items would wait
    # behind all of them.
    assert 2 <= pool.most <= parallel.WINDOW_PER_WORKER * 2


def test_maps_from_two_threads_at_once_give_the_sequential_results():
    from concurrent.futures import ThreadPoolExecutor

    a, b = list(range(9)), list(range(100, 106))
    with ThreadPoolExecutor(2) as threads:
        fa = threads.submit(parallel_map, seeded_draw, a, n_jobs=2)
        fb = threads.submit(parallel_map, seeded_draw, b, n_jobs=2)
        assert fa.result() == [seeded_draw(i) for i in a]
        assert fb.result() == [seeded_draw(i) for i in b]
