"""The external load on the NS box: the paper's Gaussian pulse and the other load cases.

The load is the force f = (f_x, f_y) at the box's centre C in the fixed frame (paper eq. (5)),
chosen by ``ns.load_kind``:

- ``pulse`` (default): f = (load_x, load_y) Gamma(t), Gamma(t) = exp(-1/2 ((t - pulse_center)
  / pulse_width)^2), paper eq. (5) (Gaussian shape assumed). Evaluated analytically, exactly as
  before load cases existed (bit-identical results).
- ``multisine``: Gamma(t) = r(t) (1/n) sum_i sin(2 pi f_i t + phi_i) over the n frequencies
  ``ns.load_frequencies`` with Schroeder's phases phi_i = -pi i (i - 1) / n (low crest factor;
  M. R. Schroeder, "Synthesis of low-peak-factor signals...", IEEE Trans. Inf. Theory 16, 1970),
  so |Gamma| <= 1.
- ``random``: Gamma(t) = r(t) g(t), g a band-limited Gaussian noise of unit RMS: white noise of
  the table's length, its spectrum cut to ``ns.load_band`` = [f_low, f_high] Hz (rfft, bins
  outside zeroed, irfft), seeded from ``ns.load_seed`` (-1: ``run.seed``). The draw covers the
  run's duration, so a longer run is a different record.
- ``pulse_train``: ``ns.load_count`` pulses like ``pulse``, centred at pulse_center + i
  ``ns.load_period``.
- ``file``: a user-supplied history ``ns.load_file``: a CSV (columns t [s], f_x [N], f_y [N],
  optional header line, ``#`` comments) or an npz (arrays ``t`` (T,) and ``force`` (T, 2));
  time strictly increasing, values finite; linearly interpolated, held constant outside its
  time range; load_x and load_y are not used. A relative path is relative to the working
  directory.

r(t) is a half-cosine fade-in over ``ns.load_ramp`` seconds (no step at t = 0).

Every kind but ``pulse`` is tabulated once per run at DT/2 (every time an integrator asks for:
RK2 uses t_k and t_k + DT, RK4 and the reference also t_k + DT/2, the twin t_k + DT/2) and
interpolated linearly (exact at the grid points). :func:`external_load` reads a parameter
vector ``lp`` either way, allocation-free, inside the compiled NS kernels:

- pulse: ``[PULSE, load_x, load_y, pulse_center, pulse_width]``;
- table: ``[TABLE, h, n, f_x[0..n-1], f_y[0..n-1]]`` with samples at t = j h.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bench import limits
from bench.config import DT, NSConfig, Scenario
from bench.load_files import read_history

#: Codes in lp[0].
PULSE = 0.0
TABLE = 1.0
#: Spacing of a load table, s: half a control period (RK midpoints fall on the grid).
TABLE_STEP = DT / 2
#: Offset of the first sample in a table vector.
TABLE_HEADER = 3
#: Samples beyond the run's last step, so that t = steps DT (and a little more) is inside.
TABLE_MARGIN = 4
#: First entry of the random load's seed-sequence spawn key (keeps its stream apart from the
#: sensors' and any other user of ``SeedSequence(seed)``; assumed).
SPAWN_TAG = 0x10AD
#: Relative tolerance within which t / h counts as a grid point.
GRID_TOLERANCE = 1e-9


@njit(cache=True, nogil=True)
def external_load(lp, t):
    """(f_x, f_y) in N at time t from a load vector ``lp`` (see the module docstring)."""
    if lp[0] == PULSE:
        s = (t - lp[3]) / lp[4]
        gamma = math.exp(-0.5 * s * s)
        return lp[1] * gamma, lp[2] * gamma
    h = lp[1]
    n = int(lp[2])
    s = t / h
    if s <= 0.0:
        return lp[TABLE_HEADER], lp[TABLE_HEADER + n]
    if s >= n - 1:
        return lp[TABLE_HEADER + n - 1], lp[TABLE_HEADER + 2 * n - 1]
    i = int(math.floor(s))
    frac = s - i
    if frac <= GRID_TOLERANCE * (1.0 + s):
        return lp[TABLE_HEADER + i], lp[TABLE_HEADER + n + i]
    if frac >= 1.0 - GRID_TOLERANCE * (1.0 + s):
        return lp[TABLE_HEADER + i + 1], lp[TABLE_HEADER + n + i + 1]
    a = TABLE_HEADER + i
    b = TABLE_HEADER + n + i
    return (lp[a] + frac * (lp[a + 1] - lp[a]), lp[b] + frac * (lp[b + 1] - lp[b]))


def pulse_vector(cfg: NSConfig) -> np.ndarray:
    """The load vector of the paper's pulse, eq. (5)."""
    return np.array([PULSE, cfg.load_x, cfg.load_y, cfg.pulse_center, cfg.pulse_width])


def table_times(steps: int) -> np.ndarray:
    """The grid of a load table covering ``steps`` control steps, s."""
    return np.arange(2 * steps + 1 + TABLE_MARGIN) * TABLE_STEP


def table_vector(force: np.ndarray) -> np.ndarray:
    """The load vector of a table ``force`` (n, 2) sampled at t = j TABLE_STEP."""
    force = np.asarray(force, dtype=float)
    n = len(force)
    return np.concatenate([[TABLE, TABLE_STEP, float(n)], force[:, 0], force[:, 1]])


def fade_in(t: np.ndarray, ramp: float) -> np.ndarray:
    """r(t): 0.5 (1 - cos(pi t / ramp)) for t < ramp, 1 after (all ones when ramp = 0)."""
    if ramp <= 0:
        return np.ones_like(t)
    return np.where(t < ramp, 0.5 * (1.0 - np.cos(np.pi * np.clip(t, 0.0, ramp) / ramp)), 1.0)


def multisine(t: np.ndarray, frequencies: tuple[float, ...]) -> np.ndarray:
    """(1/n) sum_i sin(2 pi f_i t + phi_i) with Schroeder's phases (module docstring)."""
    n = len(frequencies)
    out = np.zeros_like(t)
    for i, f in enumerate(frequencies, start=1):
        out += np.sin(2 * np.pi * f * t - np.pi * i * (i - 1) / n)
    return out / n


def band_limited_noise(n: int, h: float, band: tuple[float, float], seed: int) -> np.ndarray:
    """Gaussian noise (n,) of unit RMS sampled at spacing h, its spectrum inside ``band`` Hz."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed),
                                                                     spawn_key=(SPAWN_TAG,))))
    spectrum = np.fft.rfft(rng.standard_normal(n))
    freq = np.fft.rfftfreq(n, h)
    spectrum[(freq < band[0]) | (freq > band[1])] = 0.0
    g = np.fft.irfft(spectrum, n)
    rms = float(np.sqrt(np.mean(g * g)))
    return g / rms if rms > 0 else g


#: Pulse widths beyond which a pulse adds exactly nothing (bench/limits.py).
PULSE_REACH = limits.PULSE_REACH
#: Pulses of a train evaluated at once (bounds the (table, pulses) temporary).
PULSE_CHUNK = 64


def pulses_reaching(ns, t0: float, t1: float) -> tuple[int, int]:
    """The first and last index of the ``pulse_train`` pulses that reach [t0, t1] (s); an
    empty range (first > last) when none does. Never enumerates ``ns.load_count``."""
    reach = PULSE_REACH * ns.pulse_width
    first = max(0, math.ceil((t0 - reach - ns.pulse_center) / ns.load_period))
    last = min(ns.load_count - 1, math.floor((t1 + reach - ns.pulse_center) / ns.load_period))
    return first, last


def shape(scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """Gamma(t) (dimensionless) of every kind but ``file``, on the times t (a table grid)."""
    ns = scenario.ns
    kind = ns.load_kind
    if kind == "pulse":
        return np.exp(-0.5 * ((t - ns.pulse_center) / ns.pulse_width) ** 2)
    if kind == "pulse_train":
        first, last = pulses_reaching(ns, float(t[0]), float(t[-1]))
        out = np.zeros(len(t))
        for start in range(first, last + 1, PULSE_CHUNK):  # memory: PULSE_CHUNK columns at most
            centres = ns.pulse_center + ns.load_period * np.arange(start, min(start + PULSE_CHUNK,
                                                                              last + 1))
            out += np.exp(-0.5 * ((t[:, None] - centres[None, :]) / ns.pulse_width) ** 2).sum(axis=1)
        return out
    if kind == "multisine":
        return fade_in(t, ns.load_ramp) * multisine(t, ns.load_frequencies)
    if kind == "random":
        seed = scenario.run.seed if ns.load_seed < 0 else ns.load_seed
        band = (ns.load_band[0], ns.load_band[1])
        return fade_in(t, ns.load_ramp) * band_limited_noise(len(t), TABLE_STEP, band, seed)
    raise ValueError(f"no shape for load kind {kind!r}")


def load_table(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,), force (n, 2)) on the table grid of the run, N."""
    t = table_times(scenario.steps)
    ns = scenario.ns
    if ns.load_kind == "file":
        times, force = read_history(ns.load_file)
        return t, np.column_stack([np.interp(t, times, force[:, 0]),
                                   np.interp(t, times, force[:, 1])])
    gamma = shape(scenario, t)
    return t, np.column_stack([ns.load_x * gamma, ns.load_y * gamma])


def load_vector(scenario: Scenario) -> np.ndarray:
    """The load vector ``lp`` of a run for :func:`external_load`."""
    if scenario.ns.load_kind == "pulse":
        return pulse_vector(scenario.ns)
    return table_vector(load_table(scenario)[1])


def history(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """The load (len(times), 2), N, at ``times`` as the NS sees it (:func:`external_load`)."""
    lp = load_vector(scenario)
    out = np.empty((len(times), 2))
    for k, t in enumerate(np.asarray(times, dtype=float)):
        out[k] = external_load(lp, t)
    return out


def onset(scenario: Scenario) -> float:
    """When the load has acted, s: a run stopped before it has no meaningful percentage errors.

    The pulse's centre (pulse, pulse_train), the end of the fade-in (multisine, random), the
    first time the file's |f| reaches half its peak (file).
    """
    ns = scenario.ns
    if ns.load_kind in ("pulse", "pulse_train"):
        return ns.pulse_center
    if ns.load_kind in ("multisine", "random"):
        return ns.load_ramp
    t, force = load_table(scenario)
    magnitude = np.hypot(force[:, 0], force[:, 1])
    peak = magnitude.max()
    return float(t[np.argmax(magnitude >= 0.5 * peak)]) if peak > 0 else 0.0
