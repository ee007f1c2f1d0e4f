"""The protocol every coordinator speaks, and what it is given at each control step.

Coordinators see measurements and predictive-model arrays only; they never import the
plant or MuJoCo. Sign conventions are those of :mod:`bench.plants.base`: ``lam_ps`` is the
load-cell tension (> 0), ``lam_ns`` has the paper's sign (``M qdd + f + J^T lam_ns = 0``),
and the coupled system has ``lam_ps + lam_ns = 0``, eq. (18).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from controllers.regulation import NSTerms

__all__ = ["Coordinator", "NSTerms"]


class Coordinator(Protocol):
    """A coordinator of the RTHT loop, stepped once per control period (Sec. 3.4)."""

    def reset(self) -> None:
        """Forget every internal state (warm starts, last inputs, failure counts)."""
        ...

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G) -> tuple[np.ndarray, np.ndarray]:  # noqa: E501
        """returns (u_ps (6,), u_ns (4,)) — internal buffers"""
        ...
