"""Predictive model of the physical substructure: massless linear-elastic cords with pretension.

Paper eqs (7)-(9) and (16): F^PS* = 0 and each cord pulls P_i towards O with the tension
k delta_i + f0, delta_i = |P_i O| - l0. What the coordinator needs at the measured table pose
q_ps is the gain G (4,6) of eq. (30), lam_{j+1} = lam_j - G (q_{j+1} - q_j), from the
equilibrium relation (16): G = (J^T)^+ K_ps with K_ps = -d(J^T tension)/dq the (positive)
tangent stiffness of the cords and (J^T)^+ = (J J^T)^-1 J the pseudo-inverse of the 6x4 J^T.

With lam_ps the load-cell tension (bench.plants.base), the sign of eq. (30) holds as printed;
eq. (31) as printed carries the opposite sign on its K block, which absorbs the sign.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bench import ns_generated as gen
from bench.config import Scenario
from bench.ns import cord_parameters


@njit(cache=True, nogil=True)
def equilibrium_gain(pc, q, J, tension, D, K, G):
    """G = (J J^T)^-1 J K_ps (4,6) at pose q (eq. (30)); J, tension, D, K filled on the way."""
    gen.cord_terms(pc, q, J, tension, D, K)
    G[:, :] = np.linalg.solve(J @ J.T, J @ K)


class PredictiveCords:
    """The linear-elastic cord model of the coordinator, k_model = scale * cords.stiffness."""

    def __init__(self, scenario: Scenario, stiffness_scale: float | None = None) -> None:
        scale = scenario.controller.stiffness_scale if stiffness_scale is None else stiffness_scale
        self.stiffness = scale * scenario.cords.stiffness
        self.pc = cord_parameters(scenario, self.stiffness)
        self.J = np.zeros((4, 6))
        self.tension = np.zeros(4)
        self.D = np.zeros((4, 6))
        self.K = np.zeros((6, 6))
        self.G = np.zeros((4, 6))

    def update(self, q: np.ndarray) -> np.ndarray:
        """Gain G (4,6) of eq. (30) at pose q (6,); returns the internal buffer."""
        equilibrium_gain(self.pc, q, self.J, self.tension, self.D, self.K, self.G)
        return self.G

    def tensions(self, q: np.ndarray) -> np.ndarray:
        """Cord tensions k delta + f0 (4,) at pose q; returns the internal buffer."""
        gen.cord_terms(self.pc, q, self.J, self.tension, self.D, self.K)
        return self.tension
