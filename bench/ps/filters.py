"""The causal, streaming Chebyshev type II low-pass that conditions the measurements.

Paper Sec. 5.1: the load-cell and displacement signals are conditioned by a digital
Chebyshev type II low-pass designed at 2048 Hz with pass- and stopband edges of 20 Hz and
30 Hz, to attenuate the 50 Hz mains hum. The passband loss and stopband attenuation are not
given in the paper; :class:`bench.config.SensorsConfig` holds the assumed values (1 dB,
40 dB). The order comes from :func:`scipy.signal.cheb2ord` (7 for the defaults).

The filter is realised as second-order sections in transposed direct form II, exactly the
recursion of :func:`scipy.signal.sosfilt`, so the streaming and offline outputs agree to
rounding. The per-sample recursion runs in a numba kernel on preallocated arrays.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import signal

from bench.config import CONTROL_RATE_HZ, SensorsConfig


def design_order(cfg: SensorsConfig, fs: float = CONTROL_RATE_HZ) -> tuple[int, float]:
    """Minimum order and stopband frequency (Hz) meeting the specification of ``cfg``.

    At most ``filter_ripple`` dB loss up to ``filter_pass`` Hz and at least
    ``filter_attenuation`` dB from ``filter_stop`` Hz on, sampled at ``fs`` Hz.
    """
    order, wn = signal.cheb2ord(cfg.filter_pass, cfg.filter_stop, cfg.filter_ripple,
                                cfg.filter_attenuation, fs=fs)
    return int(order), float(wn)


def design_sos(cfg: SensorsConfig, fs: float = CONTROL_RATE_HZ) -> np.ndarray:
    """Second-order sections (n_sections, 6) of the conditioning low-pass (see design_order)."""
    order, wn = design_order(cfg, fs)
    return signal.cheby2(order, cfg.filter_attenuation, wn, btype="low", output="sos", fs=fs)


@numba.njit(cache=True, nogil=True)
def sos_step(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """One sample of a cascade of second-order sections on every channel, in place.

    sos: (n_sections, 6) [b0, b1, b2, 1, a1, a2]; zi: (n_channels, n_sections, 2) state,
    updated; x: (n_channels,) input sample; y: (n_channels,) output sample, written.
    Transposed direct form II, the recursion of scipy.signal.sosfilt.
    """
    n_sections = sos.shape[0]
    for c in range(x.shape[0]):
        v = x[c]
        for s in range(n_sections):
            z0 = zi[c, s, 0]
            z1 = zi[c, s, 1]
            out = sos[s, 0] * v + z0
            zi[c, s, 0] = sos[s, 1] * v - sos[s, 4] * out + z1
            zi[c, s, 1] = sos[s, 2] * v - sos[s, 5] * out
            v = out
        y[c] = v


class ChebyshevLowpass:
    """Streaming multichannel Chebyshev II low-pass (paper Sec. 5.1).

    ``reset(initial)`` puts every channel at the steady state of a constant input equal to
    ``initial``, so a constant signal passes without a transient; ``step(x)`` filters one
    sample of every channel and returns the output buffer (n_channels,), which is reused
    (overwritten) by the next call. ``apply`` filters a whole record offline.
    """

    def __init__(self, cfg: SensorsConfig, n_channels: int, fs: float = CONTROL_RATE_HZ) -> None:
        if n_channels < 1:
            raise ValueError(f"n_channels must be >= 1, got {n_channels}")
        self.fs = float(fs)
        self.n_channels = int(n_channels)
        self.sos = np.ascontiguousarray(design_sos(cfg, fs))
        #: Filter order from scipy.signal.cheb2ord (7 for the defaults).
        self.order = design_order(cfg, fs)[0]
        #: Steady state of every section for a unit constant input, (n_sections, 2).
        self._zi_unit = signal.sosfilt_zi(self.sos)
        self._zi = np.zeros((self.n_channels, len(self.sos), 2))
        self._x = np.zeros(self.n_channels)
        self._y = np.zeros(self.n_channels)
        self.reset(0.0)

    def reset(self, initial: np.ndarray | float = 0.0) -> None:
        """Set every channel to steady state at ``initial`` (scalar or (n_channels,))."""
        initial = np.broadcast_to(np.asarray(initial, dtype=float), (self.n_channels,))
        self._zi[...] = initial[:, None, None] * self._zi_unit[None, :, :]
        self._y[:] = initial

    @property
    def state(self) -> np.ndarray:
        """Section states (n_channels, n_sections, 2), for kernels that fuse ``sos_step``."""
        return self._zi

    @property
    def output(self) -> np.ndarray:
        """The last output (n_channels,) (the initial value right after ``reset``)."""
        return self._y

    def step(self, x: np.ndarray) -> np.ndarray:
        """Filter one sample ``x`` (n_channels,); return the output buffer (n_channels,).

        ``x`` must be a float64 array; the returned array is owned by the filter.
        """
        sos_step(self.sos, self._zi, x, self._y)
        return self._y

    def apply(self, signal_in: np.ndarray, initial: np.ndarray | float | None = None) -> np.ndarray:
        """Filter a record offline, causally, from steady state; the stream is untouched.

        signal_in: (T,) or (T, n_channels) along time axis 0; initial: value the filter
        starts in steady state at (default: the first sample). Returns the same shape.
        """
        x = np.asarray(signal_in, dtype=float)
        if x.shape[0] == 0:
            return x.copy()
        if initial is None:
            start = x[0]
        else:
            start = np.broadcast_to(np.asarray(initial, dtype=float), x.shape[1:])
        # scipy's zi for axis 0: (n_sections, 2, *x.shape[1:]).
        zi = self._zi_unit.reshape(self._zi_unit.shape + (1,) * (x.ndim - 1))
        zi = zi * np.asarray(start)[None, None, ...]
        y, _ = signal.sosfilt(self.sos, x, axis=0, zi=zi)
        return y

    def response(self, freqs_hz: np.ndarray | float) -> np.ndarray:
        """Complex frequency response of the design at ``freqs_hz`` (Hz)."""
        freqs = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        _, h = signal.sosfreqz(self.sos, worN=freqs, fs=self.fs)
        return h if np.ndim(freqs_hz) else h[0]

    def attenuation_db(self, freqs_hz: np.ndarray | float) -> np.ndarray | float:
        """Attenuation −20 log10 |H| in dB at ``freqs_hz`` (positive = attenuated)."""
        return -20.0 * np.log10(np.abs(self.response(freqs_hz)))

    def group_delay_steps(self, at_hz: np.ndarray | float) -> np.ndarray | float:
        """Group delay in samples (control steps) at ``at_hz`` (Hz), the sum over sections."""
        freqs = np.atleast_1d(np.asarray(at_hz, dtype=float))
        total = np.zeros_like(freqs)
        for section in self.sos:
            _, gd = signal.group_delay((section[:3], section[3:]), w=freqs, fs=self.fs)
            total += gd
        return total if np.ndim(at_hz) else float(total[0])
