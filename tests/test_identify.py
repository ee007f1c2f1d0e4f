"""Delay identification (bench/analysis/identify.py, paper Sec. 5.1) on the mujoco plant."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.analysis.identify import (amplitude_lag, command_signal, estimate_lag, frf_lines,
                                     identify, run_identification)
from bench.config import DOF_NAMES
from bench.scenarios import load

# Source: paper Table 4, identified lags (control steps), commanded -> filtered.
TABLE_4 = {"x": 103, "y": 97, "z": 92, "roll": 84, "pitch": 89, "yaw": 90}
#: Lags are whole control steps; measured: every DOF exactly on its value (0 steps off), on
#: the servo and the hydraulic plants and with the delays shifted by 20 steps. One step
#: allows a near-tie of the correlation peak to fall the other way on another build.
TOLERANCE = 1


def test_estimate_lag_of_a_shifted_signal():
    u = command_signal(0, 0, 8192)
    for lag in (0, 1, 37, 150):
        y = np.r_[np.zeros(lag), u[:len(u) - lag]]
        assert estimate_lag(u, y) == lag


def test_command_signal_is_seeded_and_small():
    a, b, c = command_signal(3, 1, 4096), command_signal(3, 1, 4096), command_signal(4, 1, 4096)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.max(np.abs(a)) < 0.01  # measured: 5.1e-3 m
    assert np.max(np.abs(command_signal(3, 4, 4096))) < np.radians(1.0)  # measured: 0.56 deg


def test_default_plant_gives_table_4(tmp_path):
    summary = run_identification(load("mujoco"), tmp_path, frequency=False)
    lags = summary["lag_steps"]
    print("identified lags:", lags)
    for name in DOF_NAMES:
        assert abs(lags[name] - TABLE_4[name]) <= TOLERANCE, name
    written = json.loads((tmp_path / "delay.json").read_text())
    assert set(written) == {"lag_steps", "tau_ms"}
    assert set(written["lag_steps"]) == set(DOF_NAMES) | {"average"}
    # the same arithmetic through JSON: a few ulps (measured: 0)
    assert written["tau_ms"]["x"] == pytest.approx(lags["x"] * 1000 / 2048, rel=1e-15, abs=0)
    assert (tmp_path / "identification.png").stat().st_size > 10_000


def test_another_delay_is_found_not_table_4():
    base = load("mujoco")
    shifted = tuple(d + 20 for d in base.transfer.delay_steps)
    sc = load("mujoco", [f"transfer.delay_steps={list(shifted)}", "run.seed=5"])
    lags = identify(sc, seed=5)["lag_steps"]
    print("identified lags with +20 steps:", lags)
    for name in DOF_NAMES:
        assert abs(lags[name] - (TABLE_4[name] + 20)) <= TOLERANCE, name


def _csv(path):
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    return [dict(zip(head, line.split(","))) for line in lines[1:]]


def test_hydraulic_plant_gives_table_4_and_its_frequency_response(tmp_path):
    scenario = load("mujoco-hydraulic")
    lags = run_identification(scenario, tmp_path)["lag_steps"]
    print("identified lags, mujoco-hydraulic:", lags)
    for name in DOF_NAMES:
        assert abs(lags[name] - TABLE_4[name]) <= TOLERANCE, name
    assert (tmp_path / "bode.png").stat().st_size > 10_000
    rows = _csv(tmp_path / "frequency_response.csv")
    assert len(rows) == 6 * len(frf_lines())
    by = {(r["dof"], round(float(r["frequency_hz"]), 3)): r for r in rows}
    hx = scenario.hydraulic
    # Below 1 Hz the table follows its command (gain 1 within 1 %) with the lag of the
    # transport delay plus that of the position loop, 1 / K, K = K_d v_0 (v_0 the no-load
    # velocity at full opening, the loop's flow gain): a first-order loop well below K / 2 pi.
    v0 = (hx.valve_rated_flow / np.sqrt(hx.valve_rated_drop / 2)
          * np.sqrt((hx.supply_pressure - hx.return_pressure) / 2) / hx.area)
    loop = hx.gain_displacement * v0
    for i, name in enumerate(DOF_NAMES):
        low = [by[(name, round(f, 3))] for f in frf_lines() if f <= 1.0]
        assert all(abs(float(r["gain"]) - 1) < 0.01 for r in low), name  # measured: <= 0.0058
        expected = 1e3 * (scenario.transfer.delay_steps[i] / 2048 + 1 / loop)
        lag_1hz = float(by[(name, 1.0)]["lag_ms"])
        print(f"{name}: lag at 1 Hz {lag_1hz:.2f} ms, delay + 1/K = {expected:.2f} ms")
        assert abs(lag_1hz - expected) < 1.0, name  # measured: <= 0.52 ms (y)
    # The oil column: the horizontal modes of the table on the legs' oil columns peak
    # (+6 dB at 12.9 Hz in x); nothing above 1 dB in z, whose oil-column mode is far higher.
    peak_x = max(float(r["gain_db"]) for r in rows if r["dof"] == "x")
    peak_z = max(float(r["gain_db"]) for r in rows if r["dof"] == "z")
    print(f"largest gain: x {peak_x:.2f} dB, z {peak_z:.2f} dB")
    assert peak_x > 3.0 and peak_z < 1.0  # measured: 6.39 dB, 0.46 dB
    # The lag grows with amplitude once the valves saturate.
    lag = _csv(tmp_path / "amplitude_lag.csv")
    print("lag by amplitude:", [(r["amplitude"], r["lag_ms"]) for r in lag])
    small, large = float(lag[0]["lag_ms"]), float(lag[-1]["lag_ms"])
    # measured: 24.2 -> 35.3 ms, gain 0.79 at the largest amplitude
    assert large > small + 5.0 and float(lag[-1]["gain"]) < 0.9


def test_servo_lag_does_not_depend_on_amplitude():
    """The linear servo plant (PID servos, no saturation) has the same lag at every amplitude:
    the contrast to the hydraulic legs."""
    result = amplitude_lag(load("mujoco"))
    print("servo plant, lag by amplitude (ms):", result["lag_ms"])
    # measured: 0.013 ms and 8.5e-4 across the amplitudes
    assert np.ptp(result["lag_ms"]) < 0.03 and np.ptp(result["gain"]) < 0.002
