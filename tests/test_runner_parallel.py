"""The monolithic truth beside the loop (bench/app/runner.py TruthJob): the same run, bit for bit.

Oracle: the serial run (``parallel_truth=False``, the truth simulated after the loop in the
same process) of the same scenario; every series except the measured controller times and
every metric except the timings must be equal.
"""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from bench.analysis import results
from bench.app import runner, truth, workers
from bench.scenarios import load

#: Metrics that are measured times (or counted from them), not results.
TIMINGS = ("wall_s", "realtime_factor", "controller_time_us", "deadline_misses")


@pytest.mark.parametrize("plant", ["mujoco", "ideal"])
def test_parallel_truth_gives_the_serial_series_and_metrics(tmp_path, plant):
    sc = load(plant, ["run.duration=0.5"])
    runs = {}
    for parallel in (False, True):
        out = tmp_path / f"{plant}-{parallel}"
        metrics = runner.execute(sc, out, plots=False, parallel_truth=parallel)
        assert metrics["status"] == "completed" and metrics["stages"]["truth"] == "completed"
        runs[parallel] = (metrics, results.load(out))
    (m0, r0), (m1, r1) = runs[False], runs[True]
    assert sorted(r0.arrays) == sorted(r1.arrays) and "q_ref" in r1.arrays
    for key in r0.arrays:
        if key != "controller_time_us":
            assert np.array_equal(r0[key], r1[key]), key
    for key in set(m0) | set(m1):
        if key not in TIMINGS:
            assert m0.get(key) == m1.get(key), key


def test_a_failing_truth_in_the_child_is_recorded_like_a_serial_one(monkeypatch):
    def boom(scenario, steps=None):
        raise OverflowError("math range error")

    monkeypatch.setattr(truth, "truth_of", boom)  # the forked child inherits the patch
    sc = load("ideal", ["run.duration=0.1"])
    serial = runner.execute(sc, plots=False, parallel_truth=False)
    parallel = runner.execute(sc, plots=False, parallel_truth=True)
    assert parallel["status"] == serial["status"] == (
        "failed after the loop: truth simulation OverflowError: math range error")
    assert parallel["stages"] == serial["stages"]


def test_no_child_without_compare_reference(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a truth process was started")

    monkeypatch.setattr(runner.TruthJob, "start", refuse)
    sc = load("ideal", ["run.duration=0.1", "run.compare_reference=false"])
    metrics = runner.execute(sc, plots=False, parallel_truth=True)
    assert metrics["stages"]["truth"].startswith("not asked")


def test_the_default_stays_serial_in_pool_workers_and_paced_runs(monkeypatch):
    assert not workers.fork_helps(None, paced=True)
    monkeypatch.setattr(multiprocessing, "parent_process", lambda: object())
    assert not workers.fork_helps(None, paced=False)
    assert not workers.fork_helps(False, paced=False)
