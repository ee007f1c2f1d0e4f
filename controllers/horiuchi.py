"""Polynomial extrapolation of the NS pose over the delay (Horiuchi et al., paper ref. [19]).

Horiuchi, Inoue, Konno and Namita (1999), "Real-time hybrid experimental system with
actuator delay compensation and its application to a piping system with energy absorber",
compensate a known actuator delay by commanding the actuator with the displacement the
numerical model will have one delay later, extrapolated by a polynomial through its last
computed displacements. The default order is 3 (the cubic through the last four samples,
the form usually cited for the method); the sample spacing is assumed (bench/config.py).

Here, per DOF i with delay d_i control steps (RunInfo.delay_steps, ``controller.delay_steps``,
default paper Table 4), the polynomial P of order p through the p + 1 NS poses

    q_NS(t_k - m s dt),   m = 0 .. p   (s = ``controller.horiuchi_sample_spacing``),

is evaluated d_i steps ahead. In the sample coordinate tau (control steps, tau_m = -m s) its
value at tau = d_i is the Lagrange form

    u_PS,i(t_k) = sum_m w_im q_NS,i(t_k - m s dt),
    w_im = prod_{l != m} (d_i - tau_l) / (tau_m - tau_l),

with the weights w (6, p + 1) precomputed once per run (they depend only on p, s and d_i).
The NS receives the measured force, u_NS = -lam_PS (eq. (18)). Until p s steps of history
exist the missing samples are the first pose seen (the NS starts at rest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.base import CoordinatorBase, RunInfo
from controllers.params import link_count
from controllers.prediction import NQ

__all__ = ["HoriuchiCoordinator", "HoriuchiParams", "lagrange_weights"]


@dataclass(frozen=True)
class HoriuchiParams:
    """``n_links`` the specimen's links (lam and u_NS (n_links,)); ``order`` p of the
    polynomial; ``sample_spacing`` s between its samples (control steps)."""

    n_links: int
    order: int = 3
    sample_spacing: int = 31

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_links", link_count(self.n_links))


def lagrange_weights(order: int, spacing: int, ahead: np.ndarray) -> np.ndarray:
    """Weights (len(ahead), order + 1): the value ``ahead`` steps past the newest sample.

    Row i applied to the samples [y(0), y(-s), ..., y(-p s)] gives P(ahead[i]) of the
    polynomial of order p through them.
    """
    nodes = -spacing * np.arange(order + 1, dtype=float)
    ahead = np.asarray(ahead, dtype=float)
    w = np.ones((ahead.size, order + 1))
    for m in range(order + 1):
        for l in range(order + 1):
            if l != m:
                w[:, m] *= (ahead - nodes[l]) / (nodes[m] - nodes[l])
    return w


@njit(cache=True)
def extrapolate_into(history: np.ndarray, head: int, spacing: int, weights: np.ndarray,
                     out: np.ndarray) -> None:
    """out[i] = sum_m weights[i, m] history[head - m spacing, i] (ring buffer, rows mod len)."""
    n_rows = history.shape[0]
    for i in range(out.shape[0]):
        v = 0.0
        for m in range(weights.shape[1]):
            r = (head - m * spacing) % n_rows
            v += weights[i, m] * history[r, i]
        out[i] = v


class HoriuchiCoordinator(CoordinatorBase):
    """Lagrange extrapolation of q_NS by delay_steps[i] per DOF; u_NS = -lam_PS (n_links,).

    ``weights`` (6, p + 1) after :meth:`bind`; ``step`` returns internal buffers.
    """

    def __init__(self, params: HoriuchiParams, delay_steps=(0, 0, 0, 0, 0, 0)) -> None:
        self.params = params
        p, s = params.order, params.sample_spacing
        self.history = np.zeros((p * s + 1, NQ))
        self.u_ps = np.zeros(NQ)
        self.u_ns = np.zeros(params.n_links)
        self._set_delays(delay_steps)
        self.reset()

    def _set_delays(self, delay_steps) -> None:
        self.delay_steps = np.asarray(delay_steps, dtype=float)
        self.weights = lagrange_weights(self.params.order, self.params.sample_spacing,
                                        self.delay_steps)

    def bind(self, info: RunInfo) -> None:
        self.info = info
        self._set_delays(info.delay_steps)

    def reset(self) -> None:
        self.history[:] = 0.0
        self._head = -1
        self.reset_outputs()

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        if self._head < 0:
            self.history[:] = q_ns
            self._head = 0
        else:
            self._head = (self._head + 1) % self.history.shape[0]
            self.history[self._head] = q_ns
        extrapolate_into(self.history, self._head, self.params.sample_spacing, self.weights,
                         self.u_ps)
        np.negative(lam_ps, out=self.u_ns)
        return self.u_ps, self.u_ns
