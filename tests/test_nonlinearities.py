"""Command-path nonlinearities (bench/plants/nonlinearities.py) and their use by the mujoco
plant with either leg actuator."""

from __future__ import annotations

import numpy as np
import pytest

from bench.config import DT
from bench.plants import nonlinearities as nl
from bench.plants.mujoco_plant import MujocoPlant
from bench.scenarios import load

OFF = dict(rate_step=np.inf, dead_band=0.0, backlash=0.0)


def shape(signal: np.ndarray, **knobs) -> np.ndarray:
    """The leg-setpoint knobs applied to ``signal`` (T,) on leg 0 (the other legs zero)."""
    settings = {**OFF, **knobs}
    rate, play, ext = np.zeros(6), np.zeros(6), np.zeros(6)
    out = np.empty_like(signal)
    for k, s in enumerate(signal):
        ext[:] = 0.0
        ext[0] = s
        nl.leg_setpoints(ext, rate, play, settings["rate_step"], settings["dead_band"],
                         settings["backlash"])
        out[k] = ext[0]
    return out


def test_knobs_off_pass_the_setpoint_unchanged():
    s = np.random.default_rng(0).normal(0, 0.01, 500)
    assert np.array_equal(shape(s), s)


def test_dead_band():
    s = np.linspace(-3e-3, 3e-3, 61)
    out = shape(s, dead_band=1e-3)
    expected = np.where(np.abs(s) <= 1e-3, 0.0, s - 1e-3 * np.sign(s))
    np.testing.assert_allclose(out, expected, atol=1e-15)


def test_backlash_loop():
    """A triangle of +-5 mm through play of half-width 1 mm: the output follows s - 1 mm
    rising and s + 1 mm falling, holds for 2 mm of input after each reversal, and peaks at
    4 mm (the loop is 2 mm wide)."""
    up = np.linspace(0.0, 5e-3, 501)
    s = np.r_[up, up[::-1][1:], -up[1:], -up[::-1][1:]]
    out = shape(s, backlash=1e-3)
    rising = (np.gradient(s) > 0) & (s > -3e-3 + 1e-9)
    falling = (np.gradient(s) < 0) & (s < 3e-3 - 1e-9)
    # s -+ 1 mm at |s| = 5 mm: a few ulps (abs=0: the default 1e-12 would be 2.5e-10 relative)
    assert out.max() == pytest.approx(4e-3, rel=1e-15, abs=0)   # measured: 0
    assert out.min() == pytest.approx(-4e-3, rel=1e-15, abs=0)  # measured: 0
    np.testing.assert_allclose(out[500:900][s[500:900] > 3e-3], 4e-3)     # held after the top
    np.testing.assert_allclose(out[rising & (np.arange(len(s)) > 1200)],
                               s[rising & (np.arange(len(s)) > 1200)] - 1e-3, atol=1e-15)
    np.testing.assert_allclose(out[falling & (np.arange(len(s)) > 600) & (np.arange(len(s)) < 1400)],
                               s[falling & (np.arange(len(s)) > 600) & (np.arange(len(s)) < 1400)]
                               + 1e-3, atol=1e-15)


def test_rate_limit():
    step = np.r_[np.zeros(10), np.full(200, 0.01)]
    limit = 0.1                                                # m/s
    out = shape(step, rate_step=limit * DT)
    assert np.max(np.abs(np.diff(out))) <= limit * DT * (1 + 1e-12)
    # 10 mm at 0.1 m/s takes 0.1 s = 204.8 steps: the setpoint is reached at step 10 + 205.
    # 200 rate steps summed: a few ulps of the 10 mm setpoint
    assert out[-1] < 0.01
    assert out[-1] == pytest.approx(200 * limit * DT, rel=4e-15, abs=0)  # measured: 7.1e-16
    slow = 0.005 * np.sin(2 * np.pi * 1.0 * np.arange(2048) * DT)   # 0.031 m/s peak < limit
    assert np.array_equal(shape(slow, rate_step=limit * DT), slow)


def test_delay_drift_and_jitter():
    delays = np.array([10, 20, 30, 40, 50, 60], dtype=np.int64)
    out = np.empty(6, dtype=np.int64)
    period = 2048.0
    state = nl.seed_state(0)
    drift = []
    for k in range(4096):
        nl.current_delays(k, delays, out, 0, 3.0, period, state, 100)
        drift.append(out - delays)
    drift = np.array(drift)
    expected = np.round(3.0 * np.sin(2 * np.pi * np.arange(4096) / period))
    assert np.array_equal(drift, np.repeat(expected[:, None], 6, axis=1))
    draws = {}
    for seed in (1, 1, 2):
        state = nl.seed_state(seed)
        seq = []
        for k in range(20000):
            nl.current_delays(k, delays, out, 4, 0.0, period, state, 100)
            seq.append(out[0] - delays[0])
        draws.setdefault(seed, []).append(np.array(seq))
    a, b = draws[1]
    assert np.array_equal(a, b) and not np.array_equal(a, draws[2][0])
    counts = np.bincount(a + 4, minlength=9)
    # Uniform on the 9 values -4..4: each 1/9 of 20000 (2222), binomial sd 44: within 5 sd.
    assert counts.size == 9 and np.all(np.abs(counts - 20000 / 9) < 5 * 44)
    # Clipped at 0 and at the ring's longest delay.
    nl.current_delays(0, np.array([1, 99, 0, 0, 0, 0]), out, 0, 5.0, 4.0, state, 100)
    nl.current_delays(1, np.array([1, 99, 0, 0, 0, 0]), out, 0, 5.0, 4.0, state, 100)
    assert out[0] == 6 and out[1] == 100
    nl.current_delays(3, np.array([1, 99, 0, 0, 0, 0]), out, 0, 5.0, 4.0, state, 100)
    assert out[0] == 0 and out[1] == 94


QUIET = ["sensors.enabled=false", "sensors.filter=false"]


def test_default_servo_plant_keeps_its_original_step():
    assert not MujocoPlant(load("mujoco")).general_step


@pytest.mark.parametrize("name", ["mujoco", "mujoco-hydraulic"])
def test_knobs_on_the_plant(name):
    """Backlash and a rate limit on the legs, a drifting delay: the leg setpoints are the
    inverse kinematics of the delayed command through the knobs, with either actuator."""
    scenario = load(name, QUIET + ["transfer.backlash=0.0005", "transfer.rate_limit=0.05",
                                   "transfer.delay_drift=2.0", "transfer.delay_drift_period=0.25"])
    plant = MujocoPlant(scenario)
    assert plant.general_step
    steps = 1024
    t = np.arange(steps) * DT
    u = np.zeros((steps, 6))
    u[:, 2] = 0.01 * np.sin(2 * np.pi * 2.0 * t)           # 0.126 m/s peak: rate limited
    rate, play = np.zeros(6), np.zeros(6)
    setpoints = np.empty((steps, 6))
    expected = np.empty((steps, 6))
    ring = np.zeros((steps, 6))
    for k in range(steps):
        plant.step(u[k])
        ring[k] = u[k]
        delays = plant.delays_now
        pose = np.array([ring[k - d, i] if k >= d else 0.0 for i, d in enumerate(delays)])
        ext = plant.kinematics.extension(pose)
        nl.leg_setpoints(ext, rate, play, 0.05 * DT, 0.0, 0.0005)
        expected[k] = ext
        setpoints[k] = plant.leg_setpoint
    np.testing.assert_allclose(setpoints, expected, atol=1e-12)
    assert np.max(np.abs(np.diff(setpoints, axis=0))) <= 0.05 * DT * (1 + 1e-9)
    assert plant.warnings() == {}
