"""Measurement chains of the physical substructure: load cells and the table pose sensor.

Each chain turns the plant's noise-free truth into what the coordinator sees, once per
control step k (time t = k DT, from the integer k):

- :class:`LoadCells` (one channel per load cell, the specimen's n links; newtons): white
  noise (``force_noise``), 50 Hz mains hum (``hum_amplitude`` sin(2 pi ``hum_frequency`` t +
  phi_i), phi_i drawn per cell from the seed), quantization to ``force_resolution``
  (mid-tread), then the Chebyshev II conditioning filter of paper Sec. 5.1 when ``filter`` is
  set.
- :class:`PoseSensor` (N_DOF channels, metres and radians): white noise (``pose_noise``), then
  the same filter. The velocity is the backward difference of the conditioned pose,
  (p[k] - p[k-1]) / DT, with no further filtering: the 20 Hz low-pass already bounds the
  bandwidth (with the defaults the difference's noise is about 3e-4 m/s rms; see
  tests/test_sensors.py), and a second filter would only add lag. It lags the true
  velocity by the filter's group delay plus half a step.

With ``enabled`` false there is no noise, hum or quantization (the filter still applies if
``filter`` is set); with both false a reading is the truth, bit for bit.

Noise is pregenerated in blocks of :data:`NOISE_BLOCK_STEPS` steps. Block b of a stream is
drawn from its own ``np.random.SeedSequence(seed, spawn_key=(SPAWN_TAG, stream, b))``, so
a sample is a pure function of (seed, stream, k): runs are bit-identical for a seed, the
load-cell and pose streams are independent, and reading steps out of order is allowed. A
block of n channels is n standard normals per step, drawn row by row, so the first n' < n
channels of a larger set are not those of a smaller one; the paper's four cells draw the
same numbers as before the channel count became a parameter.
``read`` returns buffers owned by the sensor (overwritten by the next call; copy to keep).

A plant that steps its chains from its own compiled kernel (bench/plants/mujoco_plant.py)
takes the chain's buffers from ``kernel_fields()`` into one numba structref (shared arrays,
not copies) and calls :func:`read_forces_into` / :func:`read_pose_into` on it, with the noise
row from ``noise_row(k)``; the result is the same, bit for bit, as ``read``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bench.config import CONTROL_RATE_HZ, DT, SensorsConfig
from bench.ps.filters import ChebyshevLowpass, sos_step
from bench.rig import MAX_LINKS, N_DOF

#: Steps of noise pregenerated at a time (2 s at 2048 Hz).
NOISE_BLOCK_STEPS = 4096
#: First entry of every spawn key of the sensors' seed sequences (keeps them apart from
#: other users of ``SeedSequence(seed)`` in the bench).
SPAWN_TAG = 0x5E4503
#: Stream ids within SPAWN_TAG.
STREAM_FORCE_NOISE = 1
STREAM_HUM_PHASE = 2
STREAM_POSE_NOISE = 3

#: Channels of the pose sensor: the table pose's DOFs.
N_POSE = N_DOF


def _generator(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(int(seed), spawn_key=(SPAWN_TAG, *key))))


class _NoiseBlocks:
    """Standard-normal samples (n_channels,) per step k as a pure function of (seed, k)."""

    def __init__(self, n_channels: int, stream: int) -> None:
        self.stream = stream
        self.block = np.zeros((NOISE_BLOCK_STEPS, n_channels))
        self._seed = 0
        self._index = -1

    def reset(self, seed: int) -> None:
        self._seed = int(seed)
        self._index = -1

    def row(self, k: int) -> int:
        """Make step k's samples available in ``self.block``; return their row."""
        index, row = divmod(k, NOISE_BLOCK_STEPS)
        if index != self._index:
            _generator(self._seed, self.stream, index).standard_normal(out=self.block)
            self._index = index
        return row


def _filter_arrays(cfg: SensorsConfig, n_channels: int) -> tuple[ChebyshevLowpass | None,
                                                                  np.ndarray, np.ndarray]:
    """The conditioning filter and its (sos, state); zero sections (identity) if off."""
    if cfg.filter:
        lowpass = ChebyshevLowpass(cfg, n_channels)
        return lowpass, lowpass.sos, lowpass.state
    return None, np.zeros((0, 6)), np.zeros((n_channels, 0, 2))


@numba.njit(cache=True, nogil=True)
def _read_forces(true_force, noise, row, enabled, noise_std, hum_amplitude, hum_cycles_per_step,
                 k, hum_phase, resolution, sos, zi, raw, out):
    """Load-cell chain for one step, in place; see LoadCells.read."""
    if enabled:
        cycles = k * hum_cycles_per_step
        angle = 2.0 * math.pi * (cycles - math.floor(cycles))
        for c in range(true_force.shape[0]):
            v = (true_force[c] + noise_std * noise[row, c]
                 + hum_amplitude * math.sin(angle + hum_phase[c]))
            if resolution > 0.0:
                v = resolution * math.floor(v / resolution + 0.5)
            raw[c] = v
    else:
        for c in range(true_force.shape[0]):
            raw[c] = true_force[c]
    sos_step(sos, zi, raw, out)


@numba.njit(cache=True, nogil=True)
def _read_pose(true_pose, noise, row, enabled, noise_std, rate, sos, zi, raw, previous,
               pose, velocity):
    """Pose chain for one step, in place; see PoseSensor.read."""
    for c in range(true_pose.shape[0]):
        raw[c] = true_pose[c] + noise_std * noise[row, c] if enabled else true_pose[c]
    sos_step(sos, zi, raw, pose)
    for c in range(true_pose.shape[0]):
        velocity[c] = (pose[c] - previous[c]) * rate
        previous[c] = pose[c]


@numba.njit(cache=True, nogil=True)
def read_forces_into(b, k, row):
    """The load-cell chain of step k on the fields ``force_*`` of the structref ``b`` (from
    :meth:`LoadCells.kernel_fields`), input ``b.lam_true`` (n,); the reading is in
    ``b.force_reading``."""
    _read_forces(b.lam_true, b.force_noise_block, row, b.force_enabled, b.force_noise_std,
                 b.force_hum_amplitude, b.force_hum_cycles_per_step, k, b.force_hum_phase,
                 b.force_resolution, b.force_filter_sos, b.force_filter_state, b.force_raw,
                 b.force_reading)


@numba.njit(cache=True, nogil=True)
def read_pose_into(b, row):
    """The pose chain of one step on the fields ``pose_*`` of the structref ``b`` (from
    :meth:`PoseSensor.kernel_fields`), input ``b.q_legs`` (N_POSE,); the reading is in
    ``b.pose_reading``, ``b.pose_velocity_reading`` (N_POSE,)."""
    _read_pose(b.q_legs, b.pose_noise_block, row, b.pose_enabled, b.pose_noise_std,
               b.pose_difference_rate, b.pose_filter_sos, b.pose_filter_state, b.pose_raw,
               b.pose_previous, b.pose_reading, b.pose_velocity_reading)


def _initial(initial: np.ndarray | None, n: int, what: str) -> np.ndarray:
    if initial is None:
        return np.zeros(n)
    value = np.asarray(initial, dtype=float)
    if value.shape != (n,):
        raise ValueError(f"{what} initial value must have shape ({n},), got {value.shape}")
    return value


def _as_input(value: np.ndarray, n: int, what: str) -> np.ndarray:
    """``value`` as a contiguous float64 (n,) array (the kernels' compiled signature)."""
    if not (isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (n,)
            and value.flags.c_contiguous):
        value = np.ascontiguousarray(value, dtype=np.float64)
        if value.shape != (n,):
            raise ValueError(f"{what} must have shape ({n},), got {value.shape}")
    return value


class _Chain:
    """What both measurement chains share: a config, a noise stream and an optional filter."""

    cfg: SensorsConfig
    _noise: _NoiseBlocks
    _filter: object | None

    def group_delay_steps(self, at_hz: float) -> float:
        """Group delay of the conditioning in control steps at ``at_hz`` (0 if unfiltered)."""
        return 0.0 if self._filter is None else self._filter.group_delay_steps(at_hz)

    def noise_row(self, k: int) -> int:
        """Make step k's noise available; its row in the noise block (0 when disabled)."""
        return self._noise.row(k) if self.cfg.enabled else 0


class LoadCells(_Chain):
    """The load cells of the specimen's ``n_cells`` links (``scenario.links.n``; the paper's
    four at P1..P4): axial link force in newtons, positive in tension.

    ``read(k, true_force)`` returns the conditioned reading (n_cells,) at step k; ``raw``
    holds the last reading before the filter (noise, hum and quantization included);
    ``hum_phase`` (n_cells,) rad the hum's phase per cell.
    """

    #: Names of :meth:`kernel_fields`, in order.
    KERNEL_FIELDS = ("force_noise_block", "force_enabled", "force_noise_std",
                     "force_hum_amplitude", "force_hum_cycles_per_step", "force_hum_phase",
                     "force_resolution", "force_filter_sos", "force_filter_state", "force_raw",
                     "force_reading")

    def __init__(self, cfg: SensorsConfig, seed: int = 0, *, n_cells: int) -> None:
        if isinstance(n_cells, bool) or not (isinstance(n_cells, (int, np.integer))
                                             and 1 <= n_cells <= MAX_LINKS):
            raise ValueError(f"n_cells must be a whole number in [1, {MAX_LINKS}], got "
                             f"{n_cells!r}")
        self.cfg = cfg
        self.n_cells = n_cells = int(n_cells)
        self._filter, self._sos, self._zi = _filter_arrays(cfg, n_cells)
        self._noise = _NoiseBlocks(n_cells, STREAM_FORCE_NOISE)
        self._hum_cycles_per_step = cfg.hum_frequency * DT
        self.hum_phase = np.zeros(n_cells)
        self.raw = np.zeros(n_cells)
        self._out = np.zeros(n_cells)
        self.read(0, self._out)  # load the compiled kernel now, not in the first step
        self.reset(seed)

    def reset(self, seed: int, initial: np.ndarray | None = None) -> None:
        """Reseed, draw the hum phases, and settle the filter at ``initial`` (n_cells,) N."""
        n = self.n_cells
        start = _initial(initial, n, "load-cell")
        self._noise.reset(seed)
        self.hum_phase[:] = _generator(seed, STREAM_HUM_PHASE).uniform(0.0, 2.0 * np.pi, n)
        if self._filter is not None:
            self._filter.reset(start)
        self.raw[:] = start
        self._out[:] = start

    def kernel_fields(self) -> dict[str, object]:
        """The chain's buffers and settings for :func:`read_forces_into`, by field name (the
        arrays themselves, updated in place by both paths)."""
        cfg = self.cfg
        return {"force_noise_block": self._noise.block, "force_enabled": bool(cfg.enabled),
                "force_noise_std": float(cfg.force_noise),
                "force_hum_amplitude": float(cfg.hum_amplitude),
                "force_hum_cycles_per_step": float(self._hum_cycles_per_step),
                "force_hum_phase": self.hum_phase,
                "force_resolution": float(cfg.force_resolution),
                "force_filter_sos": self._sos, "force_filter_state": self._zi,
                "force_raw": self.raw, "force_reading": self._out}

    def read(self, k: int, true_force: np.ndarray) -> np.ndarray:
        """Reading (n_cells,) N at step k >= 0 of the noise-free forces ``true_force``
        (n_cells,) N."""
        if k < 0:
            raise ValueError(f"step k must be >= 0, got {k}")
        cfg = self.cfg
        row = self.noise_row(k)
        _read_forces(_as_input(true_force, self.n_cells, "true_force"), self._noise.block, row,
                     cfg.enabled, cfg.force_noise, cfg.hum_amplitude, self._hum_cycles_per_step,
                     k, self.hum_phase, cfg.force_resolution, self._sos, self._zi, self.raw,
                     self._out)
        return self._out


class PoseSensor(_Chain):
    """The measured table pose [x, y, z, roll, pitch, yaw] (m, rad) and its velocity.

    ``read(k, true_pose)`` returns (pose (N_POSE,), velocity (N_POSE,)), buffers owned by the
    sensor;
    ``raw`` holds the last pose before the filter.
    """

    #: Names of :meth:`kernel_fields`, in order.
    KERNEL_FIELDS = ("pose_noise_block", "pose_enabled", "pose_noise_std",
                     "pose_difference_rate", "pose_filter_sos", "pose_filter_state", "pose_raw",
                     "pose_previous", "pose_reading", "pose_velocity_reading")

    def __init__(self, cfg: SensorsConfig, seed: int = 0) -> None:
        self.cfg = cfg
        self._filter, self._sos, self._zi = _filter_arrays(cfg, N_POSE)
        self._noise = _NoiseBlocks(N_POSE, STREAM_POSE_NOISE)
        self.raw = np.zeros(N_POSE)
        self._previous = np.zeros(N_POSE)
        self._pose = np.zeros(N_POSE)
        self._velocity = np.zeros(N_POSE)
        self._out = (self._pose, self._velocity)
        self.read(0, self._pose)  # load the compiled kernel now, not in the first step
        self.reset(seed)

    def reset(self, seed: int, initial: np.ndarray | None = None) -> None:
        """Reseed and settle the filter at ``initial`` (N_POSE,) at rest (velocity zero)."""
        start = _initial(initial, N_POSE, "pose")
        self._noise.reset(seed)
        if self._filter is not None:
            self._filter.reset(start)
        self.raw[:] = start
        self._previous[:] = start
        self._pose[:] = start
        self._velocity[:] = 0.0

    def kernel_fields(self) -> dict[str, object]:
        """The chain's buffers and settings for :func:`read_pose_into`, by field name (the
        arrays themselves, updated in place by both paths)."""
        cfg = self.cfg
        return {"pose_noise_block": self._noise.block, "pose_enabled": bool(cfg.enabled),
                "pose_noise_std": float(cfg.pose_noise),
                "pose_difference_rate": float(CONTROL_RATE_HZ),
                "pose_filter_sos": self._sos, "pose_filter_state": self._zi, "pose_raw": self.raw,
                "pose_previous": self._previous, "pose_reading": self._pose,
                "pose_velocity_reading": self._velocity}

    def read(self, k: int, true_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pose (N_POSE,) m/rad, velocity (N_POSE,) m/s, rad/s) at step k >= 0 of
        ``true_pose`` (N_POSE,)."""
        if k < 0:
            raise ValueError(f"step k must be >= 0, got {k}")
        cfg = self.cfg
        row = self.noise_row(k)
        _read_pose(_as_input(true_pose, N_POSE, "true_pose"), self._noise.block, row,
                   cfg.enabled, cfg.pose_noise, float(CONTROL_RATE_HZ), self._sos, self._zi,
                   self.raw, self._previous, self._pose, self._velocity)
        return self._out
