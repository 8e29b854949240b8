"""``compliant reproduce all`` runs its experiments at the same time: each result is the one
the experiment gives alone, and they are written in the experiments' order."""

from __future__ import annotations

import argparse
import threading
import time

from compliant.cli.reproduce import _run_all


def test_experiments_run_at_once_and_come_back_in_order():
    started, both = [], threading.Barrier(2, timeout=10)

    def experiment(name, delay):
        def run(quick, seed, map_fn, tank):
            started.append(name)
            both.wait()  # returns only if the other experiment runs at the same time
            time.sleep(delay)
            return {"name": name, "seed": seed, "quick": quick, "tank": tank}

        return run, None

    experiments = {"slow": experiment("slow", 0.3), "fast": experiment("fast", 0.0)}
    args = argparse.Namespace(quick=True, seed=3, tank="on", model="seds")
    out = list(_run_all(["slow", "fast"], experiments, args, map))
    assert [name for name, _, _ in out] == ["slow", "fast"]  # the order asked, not finishing
    assert sorted(started) == ["fast", "slow"]
    for name, result, seconds in out:
        assert result == {"name": name, "seed": 3, "quick": True, "tank": True}
        assert seconds >= 0.0


def test_a_failing_experiment_fails_the_run():
    def broken(quick, seed, map_fn, tank):
        raise RuntimeError("diverged")

    def fine(quick, seed, map_fn, tank):
        return "ok"

    args = argparse.Namespace(quick=True, seed=0, tank="off", model="seds")
    gen = _run_all(["fine", "broken"], {"fine": (fine, None), "broken": (broken, None)}, args, map)
    assert next(gen)[1] == "ok"
    try:
        next(gen)
    except RuntimeError as exc:
        assert "diverged" in str(exc)
    else:
        raise AssertionError("the failure was not raised")
