"""The streaming conditioning filter against its scipy design (paper Sec. 5.1)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from bench.config import CONTROL_RATE_HZ, SensorsConfig
from bench.ps.filters import ChebyshevLowpass, design_order, design_sos

FS = CONTROL_RATE_HZ
#: Streaming and offline filtering run the same recursion in the same order; only the
#: compiler's floating-point contraction could differ, far below this (brief: 1e-12).
TOL_STREAM = 1e-12


@pytest.fixture(scope="module")
def cfg() -> SensorsConfig:
    return SensorsConfig()


def _stream(lowpass: ChebyshevLowpass, x: np.ndarray) -> np.ndarray:
    return np.array([lowpass.step(np.ascontiguousarray(row)).copy() for row in x])


def test_design_meets_the_specification(cfg):
    order, _ = design_order(cfg)
    assert order == 7  # scipy.signal.cheb2ord for 20/30 Hz, 1/40 dB at 2048 Hz
    sos = design_sos(cfg)
    freqs = np.linspace(0.01, FS / 2, 20000)
    _, h = signal.sosfreqz(sos, worN=freqs, fs=FS)
    gain_db = 20 * np.log10(np.abs(h))
    assert gain_db[freqs <= cfg.filter_pass].min() >= -cfg.filter_ripple - 1e-9
    assert gain_db[freqs >= cfg.filter_stop].max() <= -cfg.filter_attenuation + 1e-9


def test_streaming_frequency_response_equals_the_design(cfg):
    lowpass = ChebyshevLowpass(cfg, 1)
    lowpass.reset(0.0)
    n = 1 << 15  # the impulse response has decayed below 1e-15 long before 16 s
    impulse = np.zeros((n, 1))
    impulse[0] = 1.0
    h_stream = np.fft.rfft(_stream(lowpass, impulse)[:, 0])
    freqs = np.fft.rfftfreq(n, 1.0 / FS)
    _, h_design = signal.sosfreqz(lowpass.sos, worN=freqs, fs=FS)
    np.testing.assert_allclose(h_stream, h_design, rtol=0, atol=1e-10)
    np.testing.assert_allclose(lowpass.response(freqs), h_design, rtol=0, atol=0)


def test_mains_hum_attenuated_by_at_least_40_db(cfg):
    lowpass = ChebyshevLowpass(cfg, 1)
    assert lowpass.attenuation_db(50.0) >= 40.0
    # and measured on the stream: a 50 Hz sine after the transient (1 s = 50 periods)
    t = np.arange(3 * FS) / FS
    y = _stream(lowpass, np.sin(2 * np.pi * 50.0 * t)[:, None])[FS:, 0]
    assert 20 * np.log10(np.abs(y).max()) <= -40.0


def test_streaming_equals_sosfilt_offline(cfg):
    rng = np.random.default_rng(7)
    x = 1742.0 + 30.0 * rng.standard_normal((4000, 4))
    lowpass = ChebyshevLowpass(cfg, 4)
    lowpass.reset(x[0])
    streamed = _stream(lowpass, x)
    zi = signal.sosfilt_zi(lowpass.sos)[:, :, None] * x[0][None, None, :]
    offline, _ = signal.sosfilt(lowpass.sos, x, axis=0, zi=zi)
    np.testing.assert_allclose(streamed, offline, rtol=0, atol=TOL_STREAM * 1742)
    np.testing.assert_allclose(lowpass.apply(x), offline, rtol=0, atol=TOL_STREAM * 1742)
    np.testing.assert_allclose(lowpass.apply(x[:, 2]), offline[:, 2], rtol=0,
                               atol=TOL_STREAM * 1742)


def test_steady_state_reset_gives_no_transient(cfg):
    initial = np.array([1742.0, -3.0, 0.0, 1e-3, 0.2, -0.05])
    lowpass = ChebyshevLowpass(cfg, 6)
    lowpass.reset(initial)
    out = _stream(lowpass, np.tile(initial, (2000, 1)))
    np.testing.assert_allclose(out, np.tile(initial, (2000, 1)), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(lowpass.output, out[-1])


def test_step_returns_its_own_buffer(cfg):
    lowpass = ChebyshevLowpass(cfg, 2)
    first = lowpass.step(np.ones(2))
    assert lowpass.step(np.ones(2)) is first


def test_group_delay_is_minus_the_phase_slope(cfg):
    # (sos2tf of an order-7 filter at 20/2048 is too ill-conditioned to serve as the oracle;
    # differentiate the phase of the SOS response instead.)
    lowpass = ChebyshevLowpass(cfg, 1)
    freqs = np.array([0.5, 1.0, 2.0, 5.0, 10.0])
    delta = 1e-3  # Hz; central difference, truncation error ~ delta^2
    phase_up = np.unwrap(np.angle(lowpass.response(freqs + delta)))
    phase_down = np.unwrap(np.angle(lowpass.response(freqs - delta)))
    expected = -(phase_up - phase_down) / (2 * np.pi * 2 * delta / FS)
    np.testing.assert_allclose(lowpass.group_delay_steps(freqs), expected, rtol=1e-5)
    assert isinstance(lowpass.group_delay_steps(1.0), float)
    # A slow sine comes out delayed by about the group delay (the phase delay at 1 Hz is
    # within 0.1 step of it, the group delay being flat below a few hertz).
    f = 1.0
    t = np.arange(6 * FS) / FS
    y = lowpass.apply(np.sin(2 * np.pi * f * t))[2 * FS:]
    # sum of sin(w t - phi) e^{-i w t} over whole periods is (N / 2) e^{-i (phi + pi / 2)}
    phi = -np.angle(np.sum(y * np.exp(-2j * np.pi * f * t[2 * FS:]))) - np.pi / 2
    measured_steps = phi / (2 * np.pi * f) * FS
    # measured: 0.048 step
    assert measured_steps == pytest.approx(lowpass.group_delay_steps(f), rel=0, abs=0.1)
