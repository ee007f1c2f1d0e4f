"""Tests of the soft real-time pacer: its schedule on a fake clock, and that pacing a run
changes no result (same seed, same numbers). No test asserts a wall time."""

from __future__ import annotations

import numpy as np
import pytest

from bench import scenarios
from bench.app import runner
from bench.app.cli import main
from bench.loop import realtime


class FakeClock:
    """A nanosecond clock that advances only when the pacer sleeps or reads it."""

    def __init__(self, tick_ns: int = 1_000) -> None:
        self.now = 0
        self.tick_ns = tick_ns
        self.sleeps: list[float] = []

    def __call__(self) -> int:
        self.now += self.tick_ns
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += round(seconds * 1e9)

    def work(self, ns: int) -> None:
        self.now += ns


def test_pacer_holds_each_step_to_its_absolute_deadline():
    clock = FakeClock()
    period = 488_281
    pacer = realtime.Pacer(5, period_ns=period, spin_ns=100_000, clock=clock, sleep=clock.sleep)
    releases = []
    for k in range(5):
        clock.work(50_000)                     # the step's own work
        pacer(k)
        releases.append(clock.now)
    epoch = pacer.epoch_ns
    for k in range(1, 5):                      # step k released at (just after) epoch + k DT
        assert 0 <= releases[k - 1] - (epoch + k * period) <= 2 * clock.tick_ns
    # slept up to the spin margin, then busy-waited: each sleep ends before the deadline
    assert all(s * 1e9 <= period - 100_000 for s in clock.sleeps)
    lateness = pacer.lateness_ns[1:]
    assert np.all((lateness >= 0) & (lateness <= 2 * clock.tick_ns))
    assert np.isnan(pacer.lateness_ns[0])
    summary = pacer.summary(np.array([10.0, 20.0, 600.0, 5.0, 1.0]))
    assert summary["late_starts"] == 0 and summary["overruns"] == 0
    assert summary["controller_deadline_misses"] == 1   # 600 us > 488.3 us
    assert summary["paced_steps"] == 4


def test_pacer_counts_overruns_and_late_starts_and_catches_up():
    clock = FakeClock()
    period = 488_281
    pacer = realtime.Pacer(8, period_ns=period, spin_ns=100_000, clock=clock, sleep=clock.sleep)
    work = [10_000, 10_000, 3 * period] + [10_000] * 5   # step 2 takes three periods
    for k, w in enumerate(work):
        clock.work(w)
        pacer(k)
    late = pacer.lateness_ns
    assert late[3] > 2 * period                 # step 3 starts about two periods late
    assert late[4] > 0.5 * period               # still behind: deadlines are absolute
    assert 0 < late[5] < pacer.tolerance_ns     # 30 us behind: an overrun, not a late start
    assert late[6] < 2 * clock.tick_ns          # caught up
    summary = pacer.summary()
    assert summary["overruns"] == 3 and summary["late_starts"] == 2
    # ns to us: a few ulps (the bare approx allowed 1e-6 relative, 1 ns here); measured: 0
    assert summary["lateness_us"]["max"] == pytest.approx(late[3] * 1e-3, rel=1e-15, abs=0)
    assert summary["controller_deadline_misses"] is None


def test_pacer_rejects_bad_arguments():
    with pytest.raises(ValueError, match="steps"):
        realtime.Pacer(0)
    with pytest.raises(ValueError, match="period_ns"):
        realtime.Pacer(10, period_ns=0)


def test_chain_calls_hooks_in_order_and_drops_none():
    calls = []
    first = lambda k, p, n: calls.append(("a", k))  # noqa: E731
    second = lambda k, p, n: calls.append(("b", k))  # noqa: E731
    assert realtime.chain(None, None) is None
    assert realtime.chain(None, first) is first
    realtime.chain(first, None, second)(3, None, None)
    assert calls == [("a", 3), ("b", 3)]


def test_paced_run_gives_the_same_numbers(tmp_path):
    """A 1-s ideal run paced to the wall clock (about 1 s) equals the unpaced run bit for bit."""
    scenario = scenarios.load("ideal", ["run.duration=1.0", "run.seed=3",
                                        "run.compare_reference=false"])
    free = runner.execute(scenario, tmp_path / "free", plots=False)
    pacer = realtime.Pacer(scenario.steps)
    paced = runner.execute(scenario, tmp_path / "paced", plots=False, pacer=pacer)
    assert "realtime" not in free
    section = paced["realtime"]
    assert section["paced_steps"] == scenario.steps - 1
    for key in ("median", "p99", "max"):
        assert section["lateness_us"][key] >= 0.0
    for key in ("late_starts", "overruns", "controller_deadline_misses"):
        assert section[key] >= 0
    for key in ("status", "J1", "J2", "J3", "J3_dynamic", "reference_error", "solver_failures"):
        assert paced[key] == free[key], key
    a = np.load(tmp_path / "free" / "timeseries.npz")
    b = np.load(tmp_path / "paced" / "timeseries.npz")
    assert set(a.files) == set(b.files)
    for key in a.files:
        if key != "controller_time_us":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_cli_realtime_refuses_a_monolithic_plant(tmp_path, capsys):
    assert main(["run", "twin", "--realtime", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "--realtime" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_limit_blas_threads_sets_every_loaded_openblas():
    done = realtime.limit_blas_threads(1)
    try:
        with open("/proc/self/maps") as maps:
            loaded = {line.split()[-1] for line in maps if "openblas" in line.lower()}
    except OSError:
        pytest.skip("no /proc/self/maps")
    assert done == len(loaded)
