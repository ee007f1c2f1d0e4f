"""Interlocks, divergence detection, the safe stop and the solver-failure fallback
(bench/loop/interlocks.py and its use in bench/loop/hybrid.py).

Three tiers: every check of :class:`Interlocks` on hand-made measurements (a limit just
crossed trips and names itself, the channel, the time and the value); each limit end to end
on the mujoco plant with the limit lowered under what a normal run reaches (the run stops at
the first sample over it, the safe stop brings the table back); and a coordinator made
unstable on purpose, which must trip before any state gets near its limit.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from bench import scenarios
from bench.analysis import results
from bench.app import runner
from bench.app.cli import main
from bench.config import DT
from bench.coordinators import regulation_params
from bench.loop.hybrid import make_plant, run_hybrid
from bench.loop.interlocks import ACCEL_SPAN, Interlocks, SafeStop
from bench.plants.ideal import IdealPlant
from controllers.mpc import RegulationMPC
from controllers.qp import QPStatus

F0 = 1741.68  # N, the pretension of the defaults (paper eq. (8))


# -- every check on hand-made values ----------------------------------------------------------

@pytest.fixture()
def guard():
    scenario = scenarios.load("ideal", ["run.duration=1"])
    return Interlocks(scenario, IdealPlant(scenario))


def _nominal():
    """A measurement at rest: q, qd (6,), lam (4,), NS state (12,), u_ps (6,), u_ns (4,)."""
    return (np.zeros(6), np.zeros(6), np.full(4, F0), np.zeros(12), np.zeros(6),
            np.full(4, -F0))


CASES = [  # (array index in _nominal(), entry, value, kind, limit, channel)
    (0, 0, 0.1512, "interlock", "max_displacement", "x"),
    (0, 4, -0.31, "interlock", "max_displacement", "pitch"),
    (1, 1, 0.51, "interlock", "max_velocity", "y"),
    (1, 5, -1.01, "interlock", "max_velocity", "yaw"),
    (2, 2, 199.0, "interlock", "min_tension", "load_cell_3"),
    (2, 3, 5001.0, "interlock", "max_tension", "load_cell_4"),
    (4, 2, 0.151, "interlock", "command", "u_ps_z"),
    (3, 3, 1.01, "divergence", "NS state out of range", "q_roll"),
    (3, 7, -2.01, "divergence", "NS state out of range", "qd_y"),
    (5, 0, 1.0, "divergence", "NS cord force out of range", "cord_1"),    # a cord pushing
    (5, 1, -20001.0, "divergence", "NS cord force out of range", "cord_2"),
    (0, 0, np.nan, "divergence", "non-finite PS measurement", "q_x"),
    (1, 3, np.inf, "divergence", "non-finite PS measurement", "qd_roll"),
    (2, 1, np.nan, "divergence", "non-finite PS measurement", "load_cell_2"),
    (3, 8, -np.inf, "divergence", "non-finite NS state", "qd_z"),
    (4, 5, np.nan, "divergence", "non-finite command", "u_ps_yaw"),
    (5, 3, np.nan, "divergence", "non-finite command", "u_ns_4"),
]


@pytest.mark.parametrize("which, entry, value, kind, limit, channel", CASES)
def test_each_limit_trips_just_over_it_and_names_itself(guard, which, entry, value, kind, limit,
                                                        channel):
    arrays = _nominal()
    assert guard.check(99, *arrays) is None
    arrays[which][entry] = value
    trip = guard.check(100, *arrays)
    assert trip is not None and (trip.kind, trip.limit, trip.channel) == (kind, limit, channel)
    assert trip.step == 100 and trip.status.startswith(
        f"aborted: {kind} {limit} on {channel} at t = {100 * DT:.3f} s (")


def test_status_line_reads_limit_channel_time_and_value(guard):
    q, qd, lam, x, u_ps, u_ns = _nominal()
    q[0] = 0.1512
    trip = guard.check(6590, q, qd, lam, x, u_ps, u_ns)
    assert trip.status == ("aborted: interlock max_displacement on x at t = 3.218 s "
                           "(0.1512 m > 0.15 m)")
    q[0], lam[0] = 0.0, 150.0
    assert guard.check(1, q, qd, lam, x, u_ps, u_ns).status.endswith("(150 N < 200 N)")


def test_just_under_every_limit_nothing_trips(guard):
    q, qd, lam, x, u_ps, u_ns = _nominal()
    q[:] = [0.0375, -0.0375, 0.0375, 0.075, -0.075, 0.075]       # at the residual limit
    x[:6] = 0.0
    qd[:] = [0.4999, -0.4999, 0.4999, 0.9999, -0.9999, 0.9999]
    lam[:] = [200.0, 5000.0, 200.0, 5000.0]
    u_ps[:] = [0.15, -0.15, 0.15, 0.3, -0.3, 0.3]
    u_ns[:] = [0.0, -20000.0, 0.0, -5000.0]
    x[6:] = [2.0, -2.0, 2.0, 5.0, -5.0, 5.0]
    for k in range(3):
        assert guard.check(k, q, qd, lam, x, u_ps, u_ns) is None


def test_acceleration_is_the_velocity_difference_over_16_steps(guard):
    q, qd, lam, x, u_ps, u_ns = _nominal()
    for k in range(ACCEL_SPAN):
        assert guard.check(k, q, qd, lam, x, u_ps, u_ns) is None
    qd[0] = 9.9 * ACCEL_SPAN * DT                    # 9.9 m/s^2: under 10
    assert guard.check(ACCEL_SPAN, q, qd, lam, x, u_ps, u_ns) is None
    qd[0] = 10.1 * ACCEL_SPAN * DT * 2               # from 9.9 to 20.2 in 16 steps...
    for k in range(ACCEL_SPAN + 1, 2 * ACCEL_SPAN):  # ...the old samples are still 0
        trip = guard.check(k, q, qd, lam, x, u_ps, u_ns)
        assert trip is not None and trip.limit == "max_acceleration" and trip.channel == "x"
        # a velocity difference over 16 steps: a few ulps (measured: 0)
        assert trip.value == pytest.approx(20.2, rel=1e-15, abs=0) and trip.unit == "m/s^2"
        guard.reset()
        break


def _window_peaks(guard, peaks, dof=0):
    """Feed windows whose residual peaks (shares of the residual limit) are ``peaks``."""
    q, qd, lam, x, u_ps, u_ns = _nominal()
    limit = 0.25 * (0.15 if dof < 3 else 0.3)
    n = guard.growth_steps
    k = 0
    for peak in peaks:
        for j in range(n):
            q[dof] = peak * limit * (1.0 if j == n // 2 else 0.5)
            trip = guard.check(k, q, qd, lam, x, u_ps, u_ns)
            k += 1
            if trip is not None:
                return trip, k
    return None, k


def test_residual_growth_trips_before_the_residual_limit(guard):
    """Peaks 0.11, 0.18, 0.28, 0.45 of the limit (x1.6 per 0.125 s window, the first one up
    from nothing): the fourth growing window trips at 45 % of the residual limit (17 mm of
    37.5 mm), 0.5 s before the residual itself would reach it."""
    peaks = 0.11 * 1.6 ** np.arange(6)
    trip, k = _window_peaks(guard, peaks)
    assert trip is not None and trip.limit == "residual growing" and trip.channel == "x"
    assert k == 4 * 256
    assert trip.value == pytest.approx(peaks[3] * 0.0375, rel=1e-15, abs=0)  # measured: 0
    assert "x1.6 on the previous 0.125 s window" in trip.status


def test_reset_clears_the_growth_detector(guard):
    """Three growing windows, then the fourth fed after a reset: one growing window up from
    nothing, no trip; without the reset the same fourth window trips (the fourth in a row)."""
    peaks = 0.11 * 1.6 ** np.arange(4)
    assert _window_peaks(guard, peaks[:3])[0] is None
    guard.reset()
    assert _window_peaks(guard, peaks[3:])[0] is None
    scenario = scenarios.load("ideal", ["run.duration=1"])
    fresh = Interlocks(scenario, IdealPlant(scenario))
    assert _window_peaks(fresh, peaks[:3])[0] is None
    trip, _ = _window_peaks(fresh, peaks[3:])
    assert trip is not None and trip.limit == "residual growing"


@pytest.mark.parametrize("peaks", [
    np.full(12, 0.9),                         # large but steady
    0.11 * 1.6 ** np.arange(3),               # three growing windows only, then steady
    np.r_[0.01 * 2.0 ** np.arange(4), 0.08],  # fast growth, but under the floor (10 %)
    np.tile([0.2, 0.4], 6),                   # beating, not growing
])
def test_residual_that_does_not_keep_growing_does_not_trip(guard, peaks):
    if len(peaks) == 3:
        peaks = np.r_[peaks, np.full(6, peaks[-1])]
    assert _window_peaks(guard, peaks)[0] is None


def test_residual_over_its_limit_trips(guard):
    q, qd, lam, x, u_ps, u_ns = _nominal()
    x[4] = 0.05
    q[4] = 0.05 - 0.0751        # pitch residual 75.1 mrad > 0.25 x 0.3 rad
    trip = guard.check(0, q, qd, lam, x, u_ps, u_ns)
    assert (trip.limit, trip.channel) == ("residual", "pitch")
    # q - x = (0.05 - 0.0751) - 0.05: a few ulps of 0.05 m
    assert trip.value == pytest.approx(-0.0751, rel=1e-15, abs=0)  # measured: 0


def test_disabled_interlocks_still_catch_non_finite_values():
    scenario = scenarios.load("ideal", ["run.duration=1", "interlocks.enabled=false"])
    guard = Interlocks(scenario, IdealPlant(scenario))
    q, qd, lam, x, u_ps, u_ns = _nominal()
    q[0], lam[0], u_ns[0] = 10.0, 0.0, 100.0
    assert guard.check(0, q, qd, lam, x, u_ps, u_ns) is None
    x[2] = np.nan
    assert guard.check(1, q, qd, lam, x, u_ps, u_ns).limit == "non-finite NS state"


def test_solver_failure_streak(guard):
    failures = 0
    for k in range(19):
        failures += 1
        assert guard.solver_check(k, failures, "daqp: max_iter") is None
    assert guard.solver_check(19, failures, "solved") is None            # a success resets
    for k in range(20, 39):
        failures += 1
        assert guard.solver_check(k, failures, "x") is None
    trip = guard.solver_check(39, failures + 1,
                              "osqp: max_iter; fell back to the clipped closed form")
    assert trip is not None and trip.kind == "solver" and trip.limit == "max_solver_failures"
    assert "20 failed solves in a row; last: osqp: max_iter" in trip.status
    assert guard.max_failure_streak == 20


def test_safe_stop_profile_is_a_rate_limited_raised_cosine():
    scenario = scenarios.load("ideal", ["interlocks.stop_time=0.25"])
    stop = SafeStop(scenario.interlocks)
    u0 = np.array([0.1, -0.05, 0.0, 0.2, 0.0, -0.1])
    ramp = stop.profile(u0)
    assert ramp.shape == (512, 6) and np.allclose(ramp[-1], 0.0)
    step = np.abs(np.diff(np.vstack([u0, ramp]), axis=0)).max(axis=0)
    assert np.all(step <= np.pi / 2 * np.abs(u0) / 512 + 1e-15)          # pi/2 |u0| / T
    hold = SafeStop(scenarios.load("ideal", ["interlocks.stop_mode=hold"]).interlocks)
    assert np.all(hold.profile(u0) == u0)


# -- each limit end to end on the mujoco plant --------------------------------------------------

BASE = ["run.duration=1.6", "ns.pulse_center=0.8"]


@pytest.fixture(scope="module")
def plant():
    return make_plant(scenarios.load("mujoco", BASE))


def _run(plant, *overrides):
    return run_hybrid(scenarios.load("mujoco", BASE + list(overrides)), plant=plant)


@pytest.mark.parametrize("override, limit, channel, series", [
    # The command leads the measured pose by the transfer delay, so it is refused first.
    ("interlocks.max_displacement=0.01", "command", "u_ps_x", "u_ps"),
    ("interlocks.max_velocity=0.03", "max_velocity", "x", "qd_ps"),
    ("interlocks.max_acceleration=0.2", "max_acceleration", "x", None),
    ("interlocks.max_leg_stroke=0.004", "max_leg_stroke", None, None),
    ("interlocks.min_tension=1735", "min_tension", None, "lam_ps"),
    ("interlocks.max_tension=1750", "max_tension", None, "lam_ps"),
    ("interlocks.residual_fraction=0.002", "residual", None, None),
    ("interlocks.ns_max_rotation=0.01", "NS state out of range", None, None),
])
def test_each_interlock_stops_a_mujoco_run_at_its_first_violation(plant, override, limit,
                                                                  channel, series):
    """Normal runs reach 40 % of max_displacement, 29 % of max_velocity, 5 % of
    max_acceleration, 1718-1763 N on the cells and 1.5 % of the residual limit (10 s default
    run); lowered under that, each limit stops the run at its first violating sample."""
    result = _run(plant, override)
    trip = result.trip
    assert trip is not None and trip.limit == limit, result.status
    if channel is not None:
        assert trip.channel == channel
    k = result.completed_steps
    assert k == trip.step and 0 < k < round(1.6 / DT)
    if series is not None:       # the tripping sample is the first one over the limit
        name = f"load_cell_{'1234'.index(trip.channel[-1]) + 1}" if series == "lam_ps" else ""
        column = ("1234".index(trip.channel[-1]) if name else
                  ("x", "y", "z", "roll", "pitch", "yaw").index(trip.channel.removeprefix("u_ps_")))
        history = getattr(result.log, series)[:k, column]
        if limit == "min_tension":
            assert np.all(history >= trip.threshold) and trip.value < trip.threshold
        else:
            assert np.all(np.abs(history) <= trip.threshold) and abs(trip.value) > trip.threshold
    # Safe stop: NS frozen, table back at neutral within 1 mm / 1 mrad.
    stop = result.stop
    assert stop is not None and stop.completed and len(stop.t) == round(0.5 / DT)
    assert stop.t[0] == k * DT
    assert np.abs(stop.q_ps_true[-1]).max() < 1e-3
    assert np.all(stop.q_ns == result.log.q_ns[k])  # the NS pose of the trip, frozen
    assert np.all(np.isfinite(result.series()["u_ps"]))


def test_hold_mode_holds_the_last_command(plant):
    result = _run(plant, "interlocks.max_displacement=0.01", "interlocks.stop_mode=hold")
    k = result.completed_steps
    assert np.all(result.stop.u_ps == result.log.u_ps[k - 1])
    assert np.abs(result.stop.q_ps_true[-1] - result.log.u_ps[k - 1]).max() < 2e-3


def test_defaults_do_not_trip_on_the_default_scenario(plant):
    result = _run(plant)
    assert result.status == "completed" and result.trip is None and result.stop is None


# -- a coordinator made unstable on purpose ---------------------------------------------------

UNSTABLE = ["controller.stiffness_scale=5.5", "run.duration=1.5", "run.compare_reference=false"]


def test_unstable_coordinator_trips_before_any_state_nears_its_limit(tmp_path, capsys):
    """k_model = 5.5 k on the mujoco plant (stable up to about 5): the NS force loop
    oscillates and grows x1.3 per step. The run trips at t = 0.118 s on the NS cord force
    (a cord asked to push, -u_NS = -48 N), while the table's true pose, through the trip and
    the 0.5 s safe stop, reaches at most 17 % of its limits (roll 0.051 of 0.3 rad; assert
    < 25 %) and the NS state is within 1 % of its range. metrics.json and timeseries.npz hold
    the run up to the trip and the safe stop after it."""
    out = tmp_path / "unstable"
    code = main(["run", "mujoco", *sum((["--set", s] for s in UNSTABLE), []), "--out", str(out),
                 "--quiet"])
    assert code == 1
    run = results.load(out)
    status = run.metrics["status"]
    assert re.fullmatch(r"aborted: divergence NS cord force out of range on cord_\d at "
                        r"t = 0\.1\d\d s \(.*\)", status), status
    assert status in capsys.readouterr().out
    trip = run.metrics["trip"]
    k = trip["step"]
    assert run.arrays["t"].shape == (k,) and run.arrays["q_ps"].shape == (k, 6)
    assert run.arrays["stop_q_ps_true"].shape == (round(0.5 / DT), 6)
    limits = np.array([0.15] * 3 + [0.3] * 3)
    share = np.abs(np.vstack([run.arrays["q_ps_true"], run.arrays["stop_q_ps_true"]])) / limits
    assert share.max() < 0.25
    ns_range = np.array([0.5] * 3 + [1.0] * 3)
    assert (np.abs(run.arrays["q_ns"]) / ns_range).max() < 0.01
    assert run.metrics["safe_stop"]["mode"] == "neutral"
    json.loads((out / "metrics.json").read_text())      # strict JSON, whole


def test_the_unstable_setting_really_diverges_without_interlocks():
    """The same setting with the limits off: the commands leave the table's range at
    0.13 s, the true table z passes 0.15 m (the limit) at 0.19 s, and everything is NaN by
    0.45 s (then only the non-finite check stops it)."""
    scenario = scenarios.load("mujoco", UNSTABLE + ["interlocks.enabled=false"])
    result = run_hybrid(scenario)
    assert result.trip is not None and result.trip.limit.startswith("non-finite")
    assert 0.3 < result.trip.t < 0.6
    k = result.completed_steps
    limits = np.array([0.15] * 3 + [0.3] * 3)
    over = np.nonzero((np.abs(result.log.q_ps_true[:k]) > limits).any(axis=1))[0]
    assert len(over) and over[0] * DT < result.trip.t


# -- solver failures ----------------------------------------------------------------------------

class FailingBackend:
    """A QP backend stub that reports MAX_ITER on every ``period``-th solve (1: always)."""

    name = "stub"

    def __init__(self, period: int = 1) -> None:
        self.period = period
        self.calls = 0

    def setup(self, H, g, lb, ub) -> None:
        pass

    def solve(self, H, g, lb, ub):
        self.calls += 1
        if self.calls % self.period == 0:
            return np.full(len(g), np.nan), QPStatus.MAX_ITER
        # A stand-in for a solved QP: the clipped unconstrained minimiser.
        return np.clip(np.linalg.solve(H, -g), lb, ub), QPStatus.SOLVED


IDEAL_SHORT = ["run.duration=0.3", "ns.pulse_center=0.1", "ns.pulse_width=0.03"]


def test_a_failing_qp_always_leaves_a_clipped_command():
    """Every solve fails: every step still gets the clipped closed-form command (finite,
    inside the bounds), each one is counted, and the 20th in a row aborts."""
    scenario = scenarios.load("ideal", IDEAL_SHORT)
    coordinator = RegulationMPC(regulation_params(scenario.controller), backend=FailingBackend(1))
    result = run_hybrid(scenario, coordinator=coordinator)
    assert result.trip is not None and result.trip.limit == "max_solver_failures"
    assert result.completed_steps == 19 and result.solver_failures == 20
    assert "fell back to the clipped closed form" in result.status
    u = result.log.u_ps[:20]
    bounds = np.array([0.2] * 3 + [0.35] * 3)
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= bounds)
    assert np.all(np.isfinite(result.log.u_ns[:20]))


def test_intermittent_solver_failures_are_ridden_through_and_reported(monkeypatch, tmp_path):
    """Every 3rd solve fails: the run completes, 1/3 of the steps are counted in
    metrics.json, never more than one in a row."""
    import bench.loop.hybrid

    scenario = scenarios.load("ideal", IDEAL_SHORT + ["run.compare_reference=false"])
    monkeypatch.setattr(bench.loop.hybrid, "make_coordinator",
                        lambda s: RegulationMPC(regulation_params(s.controller), backend=FailingBackend(3)))
    metrics = runner.execute(scenario, tmp_path / "run", plots=False)
    assert metrics["status"] == "completed"
    failures = metrics["solver_failures"]
    assert abs(failures - scenario.steps / 3) <= 1 and metrics["solver_failures_max_in_row"] == 1
    assert results.load(tmp_path / "run").metrics["solver_failures"] == failures


def test_osqp_with_an_iteration_limit_of_one_falls_back(monkeypatch):
    """The real OSQP backend capped at 1 ADMM iteration (no refinement) fails every solve;
    the fallback keeps the ideal run going (limit raised) and tracking: J2-like residual
    bounded, commands finite."""
    from controllers import qp

    monkeypatch.setitem(qp.TOLERANCES["osqp"], "max_iter", 1)
    monkeypatch.setitem(qp.TOLERANCES["refine"], "max_iter", 0)
    scenario = scenarios.load("ideal", IDEAL_SHORT + ["controller.backend=osqp",
                                                      "interlocks.max_solver_failures=100000"])
    result = run_hybrid(scenario)
    assert result.status == "completed"
    assert result.solver_failures == scenario.steps == result.max_solver_failure_streak
    series = result.series()
    assert np.all(np.isfinite(series["u_ps"])) and np.all(np.isfinite(series["u_ns"]))
    assert np.abs(series["q_ps"] - series["q_ns"]).max() < 1e-3


# -- non-finite commands and controller errors never reach the plant -------------------------

class _Scripted:
    """A coordinator that returns rest commands, then at step ``at`` NaN or an exception."""

    def __init__(self, at: int, fail: str) -> None:
        self.at, self.fail = at, fail
        self.solver_failures, self.last_status = 0, "solved"
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def step(self, *args):
        self.k += 1
        u_ps, u_ns = np.zeros(6), np.full(4, -F0)
        if self.k > self.at:
            if self.fail == "raise":
                raise np.linalg.LinAlgError("Matrix is not positive definite")
            u_ps[1] = np.nan
        return u_ps, u_ns


@pytest.mark.parametrize("fail, limit", [("nan", "non-finite command"),
                                         ("raise", "controller error")])
def test_bad_commands_are_never_applied(fail, limit):
    scenario = scenarios.load("ideal", IDEAL_SHORT)
    plant = IdealPlant(scenario)
    result = run_hybrid(scenario, plant=plant, coordinator=_Scripted(50, fail))
    assert result.trip is not None and result.trip.limit == limit and result.trip.step == 50
    assert result.completed_steps == 50
    assert np.all(np.isfinite(plant.q)) and np.all(np.isfinite(result.stop.u_ps))
    if fail == "raise":
        assert "LinAlgError: Matrix is not positive definite" in result.status


def test_the_step_hook_follows_the_safe_stop():
    """A video of an aborted run shows the table ramping back (the hook runs through the stop)."""
    from bench import scenarios
    from bench.loop.hybrid import run_hybrid

    seen = []
    scenario = scenarios.load("ideal", ["run.duration=2", "interlocks.max_displacement=0.01"])
    result = run_hybrid(scenario, on_step=lambda k, plant, ns: seen.append(k))
    assert result.status.startswith("aborted: interlock")  # the command limit trips first
    stop_steps = round(scenario.interlocks.stop_time * 2048)
    assert seen == list(range(result.completed_steps + stop_steps))
