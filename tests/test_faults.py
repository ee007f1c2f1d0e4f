"""Injected sensor faults (bench/ps/faults.py): what each fault does to a reading, and whether
the hybrid test rides it through or trips an interlock.

Every run here is the default mujoco scenario (closed form, N = 1, n = 92) shortened to
1.6 s with the load pulse of eq. (5) moved to 0.8 s, and the fault starting at 0.7 s, as the
box starts to swing. Without a fault the largest true residual max_t |q_PS,true - q_NS| is
1.94 mm (x), 3.06 mrad (pitch). "Ridden through" means: the run completes and that residual
stays within a stated factor of the fault-free run (and far below the residual limit,
0.25 x 0.15 m = 37.5 mm / 0.075 rad). The numbers in the docstrings were measured with the
defaults of this commit; the assertions leave a margin around them.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import scenarios
from bench.config import CELL_NAMES, DT, FaultsConfig
from bench.loop.hybrid import make_plant, run_hybrid
from bench.ps.faults import SensorFault

BASE = ["run.duration=1.6", "ns.pulse_center=0.8", "faults.start=0.7"]
ONSET = round(0.7 / DT)


@pytest.fixture(scope="module")
def plant():
    """One mujoco rig for every run (run_hybrid resets it; faults never touch it)."""
    return make_plant(scenarios.load("mujoco", BASE))


def _run(plant, *overrides: str):
    result = run_hybrid(scenarios.load("mujoco", BASE + list(overrides)), plant=plant)
    n = result.completed_steps
    residual = np.abs(result.log.q_ps_true[:n] - result.log.q_ns[:n]).max(axis=0)
    return result, residual


@pytest.fixture(scope="module")
def fault_free(plant):
    result, residual = _run(plant)
    assert result.status == "completed"
    return residual


def _ridden_through(plant, fault_free, factor: float, *overrides: str):
    result, residual = _run(plant, *overrides)
    assert result.status == "completed", result.status
    assert result.fault is not None and result.fault.samples > 0
    ratio = float(np.max(residual / fault_free))
    assert ratio <= factor, f"residual grew x{ratio:.2f} over the fault-free run"
    assert residual[:3].max() < 0.01 and residual[3:].max() < 0.02  # m, rad
    return result


def _tripped(plant, limit: str, channel: str, *overrides: str):
    result, _ = _run(plant, *overrides)
    assert result.trip is not None, result.status
    assert (result.trip.limit, result.trip.channel) == (limit, channel), result.status
    assert result.trip.step == ONSET and result.completed_steps == ONSET
    assert result.status.startswith(f"aborted: interlock {limit} on {channel} at t = 0.700 s")
    return result


# -- the wrapper itself ---------------------------------------------------------------------

def _fault(kind: str, channel: str = "load_cell_2", magnitude: float = 0.0, start: float = 10 * DT,
           duration: float = 5 * DT) -> SensorFault:
    return SensorFault(FaultsConfig(kind=kind, channel=channel, start=start, duration=duration,
                                    magnitude=magnitude), CELL_NAMES)


def _drive(fault: SensorFault, steps: int = 20):
    """Feed a ramp (lam_2 = 1000 + k N, q_y = k mm, qd_y = 1 + k) and collect the readings."""
    lam_seen, q_seen, qd_seen = [], [], []
    for k in range(steps):
        lam = np.full(4, 1000.0) + np.array([0.0, k, 0.0, 0.0])
        q = np.zeros(6)
        q[1] = 1e-3 * k
        qd = np.zeros(6)
        qd[1] = 1.0 + k
        q_out, qd_out, lam_out = fault.apply(k, q, qd, lam)
        lam_seen.append(lam_out.copy())
        q_seen.append(q_out.copy())
        qd_seen.append(qd_out.copy())
    return np.array(lam_seen), np.array(q_seen), np.array(qd_seen)


def test_every_fault_acts_on_its_channel_in_its_window_only():
    window = slice(10, 15)
    expected = {
        "dropout": np.zeros(5),
        "stuck": np.full(5, 1010.0),
        "spike": 1000.0 + np.arange(10, 15) + 250.0,
        "stale": np.array([1010.0, 1010.0, 1010.0, 1013.0, 1013.0]),  # refreshed every 3 steps
        "saturation": np.full(5, 1005.0),
        "delay_step": 1000.0 + np.arange(10, 15) - 4.0,
    }
    magnitude = {"spike": 250.0, "stale": 3.0, "saturation": 1005.0, "delay_step": 4.0}
    for kind, want in expected.items():
        fault = _fault(kind, magnitude=magnitude.get(kind, 0.0))
        lam, q, _ = _drive(fault)
        assert np.array_equal(lam[window, 1], want), kind
        clean = np.ones(20, bool)
        clean[window] = False
        assert np.array_equal(lam[clean, 1], 1000.0 + np.arange(20)[clean]), kind
        assert np.all(lam[:, [0, 2, 3]] == 1000.0) and np.all(q[:, 1] == 1e-3 * np.arange(20))
        assert fault.samples == 5


def test_pose_faults_carry_the_velocity_with_the_value():
    """A held or delayed pose reading comes with the velocity of the same sample; a dropout
    reads 0 for both; a spike or a saturation leaves the velocity alone."""
    _, q, qd = _drive(_fault("stuck", channel="y"))
    assert np.all(q[10:15, 1] == 0.010) and np.all(qd[10:15, 1] == 0.0)
    _, q, qd = _drive(_fault("delay_step", channel="y", magnitude=3.0))
    assert np.allclose(q[10:15, 1], 1e-3 * np.arange(7, 12))
    assert np.all(qd[10:15, 1] == np.arange(8, 13))
    _, q, qd = _drive(_fault("dropout", channel="y"))
    assert np.all(q[10:15, 1] == 0.0) and np.all(qd[10:15, 1] == 0.0)
    _, q, qd = _drive(_fault("spike", channel="y", magnitude=0.5))
    assert np.allclose(q[10:15, 1], 1e-3 * np.arange(10, 15) + 0.5)
    assert np.all(qd[:, 1] == 1 + np.arange(20))


def test_faults_never_write_the_plants_arrays():
    fault = _fault("dropout", start=0.0)
    q, qd, lam = np.ones(6), np.ones(6), np.ones(4)
    q_out, qd_out, lam_out = fault.apply(0, q, qd, lam)
    assert lam_out[1] == 0.0 and lam[1] == 1.0 and lam_out is not lam


# -- faults on the mujoco plant: tripped or ridden through --------------------------------

def test_load_cell_dropout_trips_the_slack_interlock(plant):
    """Tripped: load cell 1 reads 0 N for 50 ms from 0.7 s; the slack interlock (min_tension
    200 N) trips on the first faulty sample: "interlock min_tension on load_cell_1 at
    t = 0.700 s (0 N < 200 N)"."""
    result = _tripped(plant, "min_tension", "load_cell_1", "faults.kind=dropout",
                      "faults.duration=0.05")
    assert result.trip.value == 0.0 and "(0 N < 200 N)" in result.status


#: Faults the hybrid test rides through: (id, channel, kind, duration s, magnitude, allowed
#: growth of the largest true residual over the fault-free run). The measured growth with the
#: defaults of this commit is in each comment; the allowance leaves a margin of about 10-30 %.
RIDDEN_THROUGH = [
    # load cell 1 stuck at its 0.7 s value (about 1742 N) over the whole pulse: x1.02
    ("load_cell_stuck", "load_cell_1", "stuck", 0.5, 0.0, 1.3),
    # a one-sample spike of +500 N: x1.00
    ("load_cell_small_spike", "load_cell_1", "spike", 0.0005, 500.0, 1.1),
    # refreshed only every 8 control steps (256 Hz): x1.00
    ("load_cell_stale", "load_cell_1", "stale", 0.5, 8.0, 1.1),
    # saturating at 1745 N (the pulse drives it to 1763 N): x1.00
    ("load_cell_saturation", "load_cell_1", "saturation", 0.5, 1745.0, 1.1),
    # delayed by 20 more control steps (9.8 ms): x1.00
    ("load_cell_delay_step", "load_cell_1", "delay_step", 0.5, 20.0, 1.1),
    # the measured x (and its velocity) read 0 for 50 ms: x1.41 (pitch)
    ("pose_dropout", "x", "dropout", 0.05, 0.0, 1.8),
    # the measured x stuck for 0.5 s: x2.16 (pitch 6.0 mrad)
    ("pose_stuck", "x", "stuck", 0.5, 0.0, 2.7),
    # a one-sample spike of +5 mm on x: x1.00
    ("pose_small_spike", "x", "spike", 0.0005, 0.005, 1.1),
    # x refreshed every 8 control steps: x1.01
    ("pose_stale", "x", "stale", 0.5, 8.0, 1.1),
    # x saturating at +-5 mm (the table reaches about 2 cm): x2.4 (pitch 6.0 mrad)
    ("pose_saturation", "x", "saturation", 0.5, 0.005, 3.0),
    # x delayed by 20 more control steps: x1.04
    ("pose_delay_step", "x", "delay_step", 0.5, 20.0, 1.2),
]


@pytest.mark.parametrize("channel, kind, duration, magnitude, factor",
                         [case[1:] for case in RIDDEN_THROUGH],
                         ids=[case[0] for case in RIDDEN_THROUGH])
def test_fault_is_ridden_through(plant, fault_free, channel, kind, duration, magnitude, factor):
    """Ridden through: the run completes and the largest true residual stays within
    ``factor`` of the fault-free run (and within 10 mm / 20 mrad)."""
    _ridden_through(plant, fault_free, factor, f"faults.kind={kind}", f"faults.channel={channel}",
                    f"faults.duration={duration}", f"faults.magnitude={magnitude}")


def test_load_cell_large_spike_trips_the_overload_interlock(plant):
    """Tripped: a one-sample spike of +4000 N reads 5740 N > max_tension 5000 N."""
    result = _tripped(plant, "max_tension", "load_cell_1", "faults.kind=spike",
                      "faults.duration=0.0005", "faults.magnitude=4000")
    assert 5700 < result.trip.value < 5800


def test_pose_large_spike_trips_the_displacement_interlock(plant):
    """Tripped: a one-sample spike of +0.2 m on x reads 0.2121 m > max_displacement 0.15 m;
    the table's true x stays below 0.02 m through the safe stop."""
    result = _tripped(plant, "max_displacement", "x", "faults.kind=spike", "faults.channel=x",
                      "faults.duration=0.0005", "faults.magnitude=0.2")
    assert 0.21 < result.trip.value < 0.215
    assert np.abs(result.stop.q_ps_true[:, 0]).max() < 0.02


# -- every plant, determinism ---------------------------------------------------------------

def test_faults_work_on_the_ideal_plant_too():
    """Tripped: the same load-cell dropout on the ideal plant (0.3 s run, fault at 0.1 s)."""
    scenario = scenarios.load("ideal", ["run.duration=0.3", "faults.kind=dropout",
                                        "faults.start=0.1", "faults.duration=0.01",
                                        "faults.channel=load_cell_3"])
    result = run_hybrid(scenario)
    assert result.trip is not None and (result.trip.limit, result.trip.channel) == (
        "min_tension", "load_cell_3")
    assert result.completed_steps == round(0.1 / DT)


def test_same_seed_same_result_bit_for_bit_with_a_fault(plant):
    """Two runs with the same seed and a stale pose fault plus sensor noise are identical in
    every logged array; another seed differs."""
    overrides = ("faults.kind=stale", "faults.channel=pitch", "faults.duration=0.3",
                 "faults.magnitude=5", "run.seed=11")
    a, _ = _run(plant, *overrides)
    b, _ = _run(plant, *overrides)
    c, _ = _run(plant, *overrides[:-1], "run.seed=12")
    sa, sb = a.series(), b.series()
    assert sa.keys() == sb.keys()
    for key in sa:
        if key != "controller_time_us":
            assert np.array_equal(sa[key], sb[key], equal_nan=True), key
    assert a.fault.samples == b.fault.samples == round(0.3 / DT)
    assert not np.array_equal(sa["q_ps"], c.series()["q_ps"])
