"""The naive coordinator: no delay compensation, the lower bound of every other method.

At every control step the table is commanded at the current NS pose and the NS receives the
measured interface force (eq. (18), lam_PS + lam_NS = 0):

    u_PS(t_k) = q_NS(t_k),        u_NS(t_k) = -lam_PS(t_k).

With a transfer system that lags its command by d control steps the table then reaches the
NS pose d steps late; the NS feels the force of a table that is behind it, which acts like
negative damping (the instability that delay compensation exists to prevent, paper Sec. 1).
"""

from __future__ import annotations

import numpy as np

from controllers.base import CoordinatorBase
from controllers.params import link_count
from controllers.prediction import NQ

__all__ = ["NaiveCoordinator"]


class NaiveCoordinator(CoordinatorBase):
    """u_PS = q_NS (6,), u_NS = -lam_PS (n_links,); ``step`` returns internal buffers (m / rad,
    N)."""

    def __init__(self, n_links: int) -> None:
        self.u_ps = np.zeros(NQ)
        self.u_ns = np.zeros(link_count(n_links))

    def reset(self) -> None:
        self.reset_outputs()

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        self.u_ps[:] = q_ns
        np.negative(lam_ps, out=self.u_ns)
        return self.u_ps, self.u_ns
