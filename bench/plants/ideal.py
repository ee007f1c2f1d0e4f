"""The ideal plant of the paper's vRTHT (Sec. 4.1): a first-order-lag transfer system,
eq. (28), sampled exactly at the control period, carrying linear-elastic cords equal to the
predictive model, eqs (8)-(9): one per link of the specimen (``scenario.links``), each of its
link's stiffness, pretension and rest length. No noise, no filter: the idealized baseline of
Tables 1-3.
"""

from __future__ import annotations

import math

import numpy as np

from bench.config import DT, Scenario
from bench.ns.model import cord_link_parameters, cord_parameters, cord_state


class IdealPlant:
    """First-order lag per DOF with time constant ``transfer.tau``; linear-elastic links of
    ``links.stiffness``.

    Implements :class:`bench.plants.base.Plant`; the measurement equals the truth: ``q``,
    ``qd`` (6,) and ``lam`` (n,) the links' tensions, N.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.tau = scenario.transfer.tau
        self.decay = math.exp(-DT / self.tau)  # exact sampling of eq. (28), cf. eq. (29)
        links = scenario.links
        self.pc = cord_parameters(scenario, links.stiffness)
        self.pcl = cord_link_parameters(scenario, links.stiffness)
        self.q_true = np.zeros(6)
        self.lam_true = np.zeros(links.n)
        self.q = self.q_true
        self.qd = np.zeros(6)
        self.lam = self.lam_true
        self._J = np.zeros((links.n, 6))

    def reset(self, seed: int = 0) -> None:
        self.q_true[:] = 0.0
        self.qd[:] = 0.0
        self._measure()

    def _measure(self) -> None:
        cord_state(self.pc, self.pcl, self.q_true, self._J, self.lam_true)

    def step(self, u_ps: np.ndarray) -> None:
        # q(t + dt) = u + e^{-dt/tau} (q(t) - u); qd = (u - q) / tau at the end of the step.
        self.q_true -= u_ps
        self.q_true *= self.decay
        self.q_true += u_ps
        np.subtract(u_ps, self.q_true, out=self.qd)
        self.qd /= self.tau
        self._measure()
