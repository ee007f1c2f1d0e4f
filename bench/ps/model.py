"""Predictive model of the physical substructure: massless linear-elastic links with pretension.

Paper eqs (7)-(9) and (16): F^PS* = 0 and each cord pulls P_i towards O with the tension
k delta_i + f0, delta_i = |P_i O| - l0. For a specimen of any n links the same holds link by
link: link i pulls its bench anchor P_i towards its fixed anchor Q_i with k_i delta_i + f0_i,
delta_i = |P_i Q_i| - l0_i (bench/rig.py). What the coordinator needs at the measured table
pose q_ps is the gain G (n,6) of eq. (30), lam_{j+1} = lam_j - G (q_{j+1} - q_j).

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

For any other layout the same argument gives G = diag(k_i) J (row i: k_i J_i); J need not be
rank-deficient there (links to distinct fixed anchors restrain rotations too), and nothing
here inverts it. The paper's layout is evaluated by its generated four-cord code, any other
by the generic per-link code (bench/ns/model.py, "The layout").
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bench.config import Scenario
from bench.ns.model import (CORD_PRETENSION, CORD_STIFFNESS, LINK_PRETENSION, LINK_STIFFNESS,
                            cord_link_parameters, cord_parameters, cord_state)


@njit(cache=True, nogil=True)
def equilibrium_gain(pc, pcl, q, J, tension, G):
    """G = -d tension/dq = k J (n,6) at pose q (6,) (eq. (30)); J (n,6) and tension (n,) filled
    on the way. pc (6,) and pcl (m, 9) as for :func:`bench.ns.model.cord_state` (m = 0: the
    paper's four cords, one stiffness pc[CORD_STIFFNESS]; else k_i = pcl[i, LINK_STIFFNESS])."""
    cord_state(pc, pcl, q, J, tension)
    if pcl.shape[0] == 0:
        k = pc[CORD_STIFFNESS]
        for r in range(J.shape[0]):
            for c in range(6):
                G[r, c] = k * J[r, c]
    else:
        for r in range(J.shape[0]):
            k = pcl[r, LINK_STIFFNESS]
            for c in range(6):
                G[r, c] = k * J[r, c]


@njit(cache=True, nogil=True)
def _elongations(pc, pcl, q, J, out):
    tension = np.empty(out.shape[1])
    for k in range(q.shape[0]):
        cord_state(pc, pcl, q[k], J, tension)
        for i in range(out.shape[1]):
            out[k, i] = tension[i]


def link_elongations(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Elongations delta_i = |P_i Q_i| - l0_i (T, n), m, of the specimen's links at table poses
    q (T, 6) (eq. (9)): the tension of the predictive model with unit stiffness and no
    pretension."""
    links = scenario.links
    pc = cord_parameters(scenario, 1.0)
    pcl = cord_link_parameters(scenario, 1.0)
    if links.paper_layout:
        pc[CORD_PRETENSION] = 0.0
    else:
        pcl[:, LINK_PRETENSION] = 0.0
    out = np.empty((len(q), links.n))
    _elongations(pc, pcl, np.ascontiguousarray(q, dtype=float), np.empty((links.n, 6)), out)
    return out


class PredictiveCords:
    """The linear-elastic link model of the coordinator: k_model = scale * links.stiffness.

    ``stiffness`` (n,) N/m; ``pc`` (6,) and ``pcl`` (m, 9) the parameters of the compiled
    functions (bench.ns.model.cord_parameters, cord_link_parameters: m = 0 for the paper's
    layout); ``J`` (n,6), ``tension`` (n,) and ``G`` (n,6) the buffers :meth:`update` fills.
    """

    def __init__(self, scenario: Scenario, stiffness_scale: float | None = None) -> None:
        scale = scenario.controller.stiffness_scale if stiffness_scale is None else stiffness_scale
        links = scenario.links
        self.stiffness = scale * links.stiffness
        self.pc = cord_parameters(scenario, self.stiffness)
        self.pcl = cord_link_parameters(scenario, self.stiffness)
        self.J = np.zeros((links.n, 6))
        self.tension = np.zeros(links.n)
        self.G = np.zeros((links.n, 6))

    def update(self, q: np.ndarray) -> np.ndarray:
        """Gain G (n,6) of eq. (30) at pose q (6,); returns the internal buffer."""
        equilibrium_gain(self.pc, self.pcl, q, self.J, self.tension, self.G)
        return self.G

    def tensions(self, q: np.ndarray) -> np.ndarray:
        """Link tensions k delta + f0 (n,) N at pose q (6,); returns the internal buffer."""
        cord_state(self.pc, self.pcl, q, self.J, self.tension)
        return self.tension
