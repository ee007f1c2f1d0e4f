"""Injected sensor faults: a wrapper on the measurement the coordinator (and the interlocks)
see, applied in the loop after ``plant.step`` so it works for every plant.

The plant's own arrays are never written: with a fault the loop reads copies held here.
One fault acts on one channel (``faults.channel``) during the control steps
[start_step, start_step + duration_steps):

- a load cell ``load_cell_<link>`` (a name of ``scenario.links.cell_names``; ``load_cell_1``
  .. ``load_cell_4`` for the paper's cords): the measured force of that cell (N);
- a DOF of the table pose (x .. yaw): the measured q_PS,i (m, rad) and, for the faults that
  replace the value (dropout, stuck, stale, delay_step), the measured velocity qd_PS,i with
  it (the pose sensor's velocity is derived from the same reading).

==========  ==========================================================================
kind        the channel reads
==========  ==========================================================================
dropout     0
stuck       the value it had at the onset
spike       the true reading + magnitude
stale       a sample refreshed only every ``magnitude`` control steps (held in between)
saturation  the true reading clipped to [-magnitude, magnitude]
delay_step  the reading of ``magnitude`` control steps earlier
==========  ==========================================================================

Faults are deterministic (no random draws): a run with a fault is as repeatable as without.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bench.config import DOF_NAMES, FaultsConfig
from bench.rig import N_DOF

#: Prefix of a load cell's channel name: ``load_cell_<link>``.
CELL_CHANNEL_PREFIX = "load_cell_"


class SensorFault:
    """One fault of ``cfg`` (kind other than "none") on a rig whose load cells are
    ``cell_names`` (``scenario.links.cell_names``, in the order of the force arrays);
    ``apply`` once per control step.

    ``samples`` counts the steps at which the fault altered the reading's source (the
    steps inside its window).
    """

    def __init__(self, cfg: FaultsConfig, cell_names: Sequence[str]) -> None:
        if cfg.kind == "none":
            raise ValueError("SensorFault needs a fault kind other than 'none'")
        self.cfg = cfg
        self.kind = cfg.kind
        self.cell_names = tuple(cell_names)
        cells = [CELL_CHANNEL_PREFIX + name for name in self.cell_names]
        self.on_load_cell = cfg.channel in cells
        if self.on_load_cell:
            self.index = cells.index(cfg.channel)
        elif cfg.channel in DOF_NAMES:
            self.index = DOF_NAMES.index(cfg.channel)
        else:
            raise ValueError(f"fault channel {cfg.channel!r} is neither a load cell of "
                             f"{', '.join(cells)} nor a DOF")
        self.k0 = cfg.start_step
        self.k1 = cfg.start_step + cfg.duration_steps
        self.magnitude = cfg.magnitude
        self.lag = int(cfg.magnitude) if cfg.kind == "delay_step" else 0
        self.every = int(cfg.magnitude) if cfg.kind == "stale" else 1
        # What the coordinator sees while the fault is active (copies of the plant's arrays).
        self.q = np.zeros(N_DOF)
        self.qd = np.zeros(N_DOF)
        self.lam = np.zeros(len(self.cell_names))
        # History of the channel (value, velocity) for delay_step: a ring of lag + 1 samples.
        self._ring = np.zeros((self.lag + 1, 2))
        self._held = np.zeros(2)
        self.samples = 0

    def reset(self) -> None:
        self._ring[:] = 0.0
        self._held[:] = 0.0
        self.samples = 0

    def apply(self, k: int, q: np.ndarray, qd: np.ndarray, lam: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The (q (N_DOF,), qd (N_DOF,), lam (n_cells,)) the coordinator sees at step k (the
        plant's own arrays outside the fault's window, this object's buffers inside it)."""
        i = self.index
        value = lam[i] if self.on_load_cell else q[i]
        rate = 0.0 if self.on_load_cell else qd[i]
        if self.lag:
            if k < self.k0 - self.lag or k >= self.k1:
                return q, qd, lam
            slot = k % (self.lag + 1)
            self._ring[slot, 0] = value
            self._ring[slot, 1] = rate
        if k < self.k0 or k >= self.k1:
            return q, qd, lam
        self.samples += 1
        kind = self.kind
        if kind == "dropout":
            value, rate = 0.0, 0.0
        elif kind == "stuck":
            if k == self.k0:
                self._held[0], self._held[1] = value, 0.0
            value, rate = self._held[0], self._held[1]
        elif kind == "stale":
            if (k - self.k0) % self.every == 0:
                self._held[0], self._held[1] = value, rate
            value, rate = self._held[0], self._held[1]
        elif kind == "spike":
            value = value + self.magnitude
        elif kind == "saturation":
            value = min(max(value, -self.magnitude), self.magnitude)
        else:  # delay_step: the sample of lag steps ago (before the run: the first sample)
            slot = max(k - self.lag, 0) % (self.lag + 1)
            value, rate = self._ring[slot, 0], self._ring[slot, 1]
        np.copyto(self.q, q)
        np.copyto(self.qd, qd)
        np.copyto(self.lam, lam)
        if self.on_load_cell:
            self.lam[i] = value
        else:
            self.q[i] = value
            if kind in ("dropout", "stuck", "stale", "delay_step"):
                self.qd[i] = rate
        return self.q, self.qd, self.lam

    def summary(self) -> dict:
        """For metrics.json."""
        cfg = self.cfg
        return {"kind": cfg.kind, "channel": cfg.channel, "start": cfg.start,
                "duration": cfg.duration, "magnitude": cfg.magnitude,
                "samples": self.samples}


def make_fault(cfg: FaultsConfig, cell_names: Sequence[str]) -> SensorFault | None:
    """The fault of ``cfg`` on the load cells ``cell_names`` (``scenario.links.cell_names``),
    or None for ``kind = "none"``."""
    return None if cfg.kind == "none" else SensorFault(cfg, cell_names)
