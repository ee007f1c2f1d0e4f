"""Load cells and pose sensor: reproducible noise, hum, quantization, pass-through."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.config import CONTROL_RATE_HZ, DT, SensorsConfig
from bench.ps.filters import ChebyshevLowpass
from bench.ps.sensors import NOISE_BLOCK_STEPS, LoadCells, PoseSensor

#: The paper's four load cells (the default specimen).
CELLS = 4
F0 = np.full(CELLS, 1742.0)  # about the pretension of paper eq. (8), N
#: Steps read in the statistical tests: 5 s, crossing two noise blocks.
STEPS = 5 * CONTROL_RATE_HZ


def _cfg(**changes) -> SensorsConfig:
    return dataclasses.replace(SensorsConfig(), **changes)


def _forces(cells: LoadCells, steps: int, truth=F0, raw: bool = False) -> np.ndarray:
    out = np.empty((steps, 4))
    for k in range(steps):
        y = cells.read(k, truth)
        out[k] = cells.raw if raw else y
    return out


def _poses(sensor: PoseSensor, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pose = np.empty_like(truth)
    velocity = np.empty_like(truth)
    for k, q in enumerate(truth):
        pose[k], velocity[k] = sensor.read(k, q)
    return pose, velocity


def _moving_pose(steps: int) -> np.ndarray:
    t = np.arange(steps) * DT
    return np.stack([0.01 * np.sin(2 * np.pi * (0.4 + 0.2 * c) * t) for c in range(6)], axis=1)


def test_same_seed_is_bit_identical_and_another_seed_differs():
    cfg = SensorsConfig()
    steps = NOISE_BLOCK_STEPS + 100
    a, b, c = (LoadCells(cfg, seed, n_cells=CELLS) for seed in (3, 3, 4))
    a.reset(3, F0)
    b.reset(3, F0)
    c.reset(4, F0)
    fa, fb, fc = _forces(a, steps), _forces(b, steps), _forces(c, steps)
    np.testing.assert_array_equal(fa, fb)
    assert not np.array_equal(fa, fc)
    # a reset replays the stream
    a.reset(3, F0)
    np.testing.assert_array_equal(_forces(a, steps), fa)

    truth = _moving_pose(steps)
    p, q, r = PoseSensor(cfg, 3), PoseSensor(cfg, 3), PoseSensor(cfg, 4)
    (pa, va), (pb, vb), (pc, _) = _poses(p, truth), _poses(q, truth), _poses(r, truth)
    np.testing.assert_array_equal(pa, pb)
    np.testing.assert_array_equal(va, vb)
    assert not np.array_equal(pa, pc)


def test_noise_is_a_function_of_the_step_and_the_streams_are_independent():
    cfg = _cfg(filter=False, hum_amplitude=0.0, force_resolution=0.0)
    sequential = LoadCells(cfg, 5, n_cells=CELLS)
    noise = _forces(sequential, NOISE_BLOCK_STEPS + 10) - F0
    direct = LoadCells(cfg, 5, n_cells=CELLS)
    k = NOISE_BLOCK_STEPS + 7
    np.testing.assert_array_equal(direct.read(k, F0) - F0, noise[k])
    np.testing.assert_array_equal(direct.read(3, F0) - F0, noise[3])
    # load-cell and pose noise of the same seed are different streams
    pose = PoseSensor(_cfg(filter=False, pose_noise=cfg.force_noise), 5)
    pose_noise = np.array([pose.read(k, np.zeros(6))[0][:4].copy() for k in range(2000)])
    corr = np.corrcoef(pose_noise.ravel(), noise[:2000].ravel())[0, 1]
    assert abs(corr) < 0.05  # 8000 pairs: the std of corr is about 0.011


def test_force_noise_std_is_right():
    cfg = _cfg(filter=False, hum_amplitude=0.0, force_resolution=0.0, force_noise=2.5)
    noise = _forces(LoadCells(cfg, 11, n_cells=CELLS), STEPS) - F0
    # 40960 samples: the relative std error of the std estimate is 1/sqrt(2 n) = 0.35 %, so
    # 1.5 % is 4.3 of those (a seeded draw: bounds of a few sampling errors, not of the draw)
    assert noise.std() == pytest.approx(2.5, rel=0.015, abs=0)  # measured: 0.13 %
    assert abs(noise.mean()) < 5 * 2.5 / np.sqrt(noise.size)
    for c in range(4):
        # 10240 samples a cell: std error 0.70 %, 3 % is 4.3 of them
        assert noise[:, c].std() == pytest.approx(2.5, rel=0.03, abs=0)  # measured: <= 1.27 %


def test_pose_noise_std_is_right():
    cfg = _cfg(filter=False, pose_noise=3e-5)
    sensor = PoseSensor(cfg, 2)
    pose, _ = _poses(sensor, np.zeros((STEPS, 6)))
    # 61440 samples: std error 1/sqrt(2 n) = 0.29 %, 1.5 % is 5.3 of them; abs=0, as the
    # default absolute 1e-12 m would be 3e-8 relative here
    assert pose.std() == pytest.approx(3e-5, rel=0.015, abs=0)  # measured: 0.23 %


def test_hum_amplitude_and_frequency_before_filtering():
    cfg = _cfg(filter=False, force_noise=0.0, force_resolution=0.0, hum_amplitude=5.0)
    cells = LoadCells(cfg, 1, n_cells=CELLS)
    hum = _forces(cells, CONTROL_RATE_HZ) - F0  # 1 s = exactly 50 periods
    t = np.arange(CONTROL_RATE_HZ) * DT
    for c in range(4):
        # projection on e^{-i w t} over whole periods: |sum| = N A / 2
        amplitude = 2 * np.abs(np.sum(hum[:, c] * np.exp(-2j * np.pi * 50.0 * t))) / len(t)
        # rounding of a 2048-term sum, a few ulps of 5 N
        assert amplitude == pytest.approx(5.0, rel=4e-15, abs=0)  # measured: 7.1e-16 relative
        expected = 5.0 * np.sin(2 * np.pi * 50.0 * t + cells.hum_phase[c])
        np.testing.assert_allclose(hum[:, c], expected, rtol=0, atol=1e-9)
    assert len(np.unique(np.round(cells.hum_phase, 6))) == 4  # a phase per cell


def test_filter_removes_the_hum():
    cfg = _cfg(force_noise=0.0, force_resolution=0.0, hum_amplitude=5.0)
    cells = LoadCells(cfg, 1, n_cells=CELLS)
    cells.reset(1, F0)
    out = _forces(cells, 3 * CONTROL_RATE_HZ)[CONTROL_RATE_HZ:] - F0
    assert np.abs(out).max() < 5.0 * 10 ** (-40 / 20)


def test_quantization_step():
    cfg = _cfg(filter=False, force_noise=0.0, hum_amplitude=0.0, force_resolution=0.1)
    cells = LoadCells(cfg, 0, n_cells=CELLS)
    truth = np.array([1742.04, 1742.06, -3.149, 0.0])
    reading = cells.read(0, truth)
    np.testing.assert_allclose(reading, [1742.0, 1742.1, -3.1, 0.0], rtol=0, atol=1e-9)
    # with noise, every reading is a multiple of the resolution, within half a step of truth
    cfg = _cfg(filter=False, hum_amplitude=0.0, force_resolution=0.1, force_noise=2.0)
    raw = _forces(LoadCells(cfg, 9, n_cells=CELLS), 2000)
    steps = raw / 0.1
    np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-6)


def test_disabled_sensors_pass_the_truth_exactly():
    cfg = _cfg(enabled=False, filter=False)
    cells = LoadCells(cfg, 0, n_cells=CELLS)
    rng = np.random.default_rng(0)
    for k in range(50):
        truth = F0 + rng.standard_normal(4)
        np.testing.assert_array_equal(cells.read(k, truth), truth)
    sensor = PoseSensor(cfg, 0)
    truth = _moving_pose(50)
    pose, velocity = _poses(sensor, truth)
    np.testing.assert_array_equal(pose, truth)
    np.testing.assert_array_equal(velocity[1:], (truth[1:] - truth[:-1]) * CONTROL_RATE_HZ)


def test_enabled_off_filter_on_is_the_filtered_truth():
    cfg = _cfg(enabled=False)
    truth = F0 + 50.0 * np.sin(2 * np.pi * 2.0 * np.arange(3000) * DT)[:, None]
    cells = LoadCells(cfg, 0, n_cells=CELLS)
    cells.reset(0, truth[0])
    out = np.array([cells.read(k, row).copy() for k, row in enumerate(truth)])
    expected = ChebyshevLowpass(cfg, 4).apply(truth)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9)


def test_velocity_of_a_ramp_after_the_filter_settles():
    cfg = _cfg(enabled=False)
    slope = np.array([0.01, -0.02, 0.005, 0.1, -0.05, 0.02])  # m/s, rad/s
    truth = np.arange(2 * CONTROL_RATE_HZ)[:, None] * DT * slope
    sensor = PoseSensor(cfg, 0)
    pose, velocity = _poses(sensor, truth)
    np.testing.assert_allclose(velocity[-1], slope, rtol=1e-6)
    # the conditioned ramp lags by the filter's low-frequency group delay
    lag = sensor.group_delay_steps(1e-3) * DT
    np.testing.assert_allclose(pose[-1], truth[-1] - slope * lag, rtol=0, atol=1e-8)


def test_velocity_noise_with_the_default_filter():
    sensor = PoseSensor(SensorsConfig(), 4)
    _, velocity = _poses(sensor, np.zeros((STEPS, 6)))
    # documented in bench/ps/sensors.py: about 3e-4 m/s rms for 2e-5 m pose noise
    assert 1e-4 < velocity[CONTROL_RATE_HZ:].std() < 5e-4


def test_reads_reuse_their_buffers_and_check_shapes():
    cells = LoadCells(SensorsConfig(), 0, n_cells=CELLS)
    assert cells.read(0, F0) is cells.read(1, F0)
    sensor = PoseSensor(SensorsConfig(), 0)
    first = sensor.read(0, np.zeros(6))
    assert sensor.read(1, np.zeros(6)) is first
    with pytest.raises(ValueError, match="shape"):
        cells.read(2, np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        sensor.reset(0, np.zeros(4))
    with pytest.raises(ValueError, match="k"):
        cells.read(-1, F0)
