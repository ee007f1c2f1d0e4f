"""Delay identification (bench/identify.py, paper Sec. 5.1) on the mujoco plant."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.config import DOF_NAMES
from bench.identify import command_signal, estimate_lag, identify, run_identification
from bench.scenarios import load

# Source: paper Table 4, identified lags (control steps), commanded -> filtered.
TABLE_4 = {"x": 103, "y": 97, "z": 92, "roll": 84, "pitch": 89, "yaw": 90}
TOLERANCE = 3


def test_estimate_lag_of_a_shifted_signal():
    u = command_signal(0, 0, 8192)
    for lag in (0, 1, 37, 150):
        y = np.r_[np.zeros(lag), u[:len(u) - lag]]
        assert estimate_lag(u, y) == lag


def test_command_signal_is_seeded_and_small():
    a, b, c = command_signal(3, 1, 4096), command_signal(3, 1, 4096), command_signal(4, 1, 4096)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.max(np.abs(a)) < 0.01
    assert np.max(np.abs(command_signal(3, 4, 4096))) < np.radians(1.0)


def test_default_plant_gives_table_4(tmp_path):
    summary = run_identification(load("mujoco"), tmp_path)
    lags = summary["lag_steps"]
    print("identified lags:", lags)
    for name in DOF_NAMES:
        assert abs(lags[name] - TABLE_4[name]) <= TOLERANCE, name
    written = json.loads((tmp_path / "delay.json").read_text())
    assert set(written) == {"lag_steps", "tau_ms"}
    assert set(written["lag_steps"]) == set(DOF_NAMES) | {"average"}
    assert written["tau_ms"]["x"] == pytest.approx(lags["x"] * 1000 / 2048)
    assert (tmp_path / "identification.png").stat().st_size > 10_000


def test_another_delay_is_found_not_table_4():
    base = load("mujoco")
    shifted = tuple(d + 20 for d in base.transfer.delay_steps)
    sc = load("mujoco", [f"transfer.delay_steps={list(shifted)}", "run.seed=5"])
    lags = identify(sc, seed=5)["lag_steps"]
    print("identified lags with +20 steps:", lags)
    for name in DOF_NAMES:
        assert abs(lags[name] - (TABLE_4[name] + 20)) <= TOLERANCE, name
