"""Coordinators for RTHT: prediction models, condensing, QP backends, regulation MPC, closed form.

Public entry points::

    from controllers import make_coordinator, NSTerms
    coord = make_coordinator(scenario.controller)      # closed form, or the QP MPC
    terms = NSTerms(M, f, J, K_ns, C_ns)                 # the NS at its current state
    u_ps, u_ns = coord.step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, terms, G)

Modules: prediction (eqs (29)-(35)), condensing (eqs (39)-(45)), regulation (assembly of
the QP of eq. (27) in one compiled call), qp (OSQP / DAQP / quadprog backends), mpc
(RegulationMPC), closed_form (eq. (46)), linalg (compiled factorizations), base (the
Coordinator protocol).

Note on numba's on-disk cache (``cache=True``): a cached kernel is invalidated only when its
own source file changes, not when a kernel it calls (in another module) changes. After
editing linalg.py, prediction.py or condensing.py, delete ``controllers/__pycache__/*.nbi``
and ``*.nbc`` (or touch the calling modules) before timing or testing.
"""

from controllers.base import Coordinator
from controllers.closed_form import ClosedFormCoordinator
from controllers.mpc import RegulationMPC, make_coordinator
from controllers.regulation import NSTerms

__all__ = ["ClosedFormCoordinator", "Coordinator", "NSTerms", "RegulationMPC", "make_coordinator"]
