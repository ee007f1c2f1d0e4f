"""Predictive model of the physical substructure: massless linear-elastic cords with pretension.

Paper eqs (7)-(9) and (16): F^PS* = 0 and each cord pulls P_i towards O with the tension
k delta_i + f0, delta_i = |P_i O| - l0. What the coordinator needs at the measured table pose
q_ps is the gain G (4,6) of eq. (30), lam_{j+1} = lam_j - G (q_{j+1} - q_j).

Eq. (30) writes G = (J^T)^-T K^PS. Two facts fix what that must mean here:

- J^T is 6x4, so its "inverse" is a pseudo-inverse, and J J^T is *singular* at every pose:
  all four cords meet at O, their wrench is always a pure force through O, and J has rank 3
  (at q = 0 rows 1 + 3 = rows 2 + 4). (J J^T)^-1 J K never exists.
- Differentiating the equilibrium (16), J^T lam + (PS forces) = 0, consistently, the
  geometric-stiffness part of K^PS cancels against d(J^T) lam, and what remains is the
  material stiffness k J^T J. With it, (J^T)^+ k J^T J = k J for any rank of J, and that is
  exactly -d tension/dq of the linear-elastic cords (d delta_i/dq = -J_i).

So G = k J(q) = -d tension/dq, computed from the generated cord model; it is eq. (30) with
K^PS the material stiffness and (J^T)^+ the Moore-Penrose pseudo-inverse, and it is the
exact first-order tension increment of the predictive cords. With lam_ps the load-cell
tension (bench.plants.base), the minus sign of eq. (30) holds as printed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bench.config import Scenario
from bench.ns import generated as gen
from bench.ns.kane import CORD_PARAMETERS
from bench.ns.model import cord_parameters

#: Index of the cord stiffness k in the parameter vector of the generated cord code.
CORD_STIFFNESS = CORD_PARAMETERS.index("stiffness")


@njit(cache=True, nogil=True)
def equilibrium_gain(pc, q, J, tension, G):
    """G = -d tension/dq = k J (4,6) at pose q (eq. (30)); J and tension filled on the way."""
    gen.cord_state(pc, q, J, tension)
    k = pc[CORD_STIFFNESS]
    for r in range(4):
        for c in range(6):
            G[r, c] = k * J[r, c]


class PredictiveCords:
    """The linear-elastic cord model of the coordinator, k_model = scale * cords.stiffness."""

    def __init__(self, scenario: Scenario, stiffness_scale: float | None = None) -> None:
        scale = scenario.controller.stiffness_scale if stiffness_scale is None else stiffness_scale
        self.stiffness = scale * scenario.cords.stiffness
        self.pc = cord_parameters(scenario, self.stiffness)
        self.J = np.zeros((4, 6))
        self.tension = np.zeros(4)
        self.G = np.zeros((4, 6))

    def update(self, q: np.ndarray) -> np.ndarray:
        """Gain G (4,6) of eq. (30) at pose q (6,); returns the internal buffer."""
        equilibrium_gain(self.pc, q, self.J, self.tension, self.G)
        return self.G

    def tensions(self, q: np.ndarray) -> np.ndarray:
        """Cord tensions k delta + f0 (4,) at pose q; returns the internal buffer."""
        gen.cord_state(self.pc, q, self.J, self.tension)
        return self.tension
