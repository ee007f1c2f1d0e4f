"""Coordinators for RTHT: prediction models, condensing, QP backends, regulation MPC, closed form.

This package never imports the bench: a coordinator sees measurements and predictive-model
arrays only. The bench chooses and builds coordinators (``controller.kind``) in
:mod:`bench.coordinators`. Public entry points::

    from controllers import RegulationParams, make_regulation, NSTerms
    n_links = G.shape[0]                                   # G (n_links, 6): one row per link
    coord = make_regulation(RegulationParams(dt=2**-11, n_links=n_links))  # closed form, or QP
    terms = NSTerms(M, f, J, K_ns, C_ns)                   # the NS at its current state
    u_ps, u_ns = coord.step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, terms, G)  # (6,), (n,)

Modules: base (the Coordinator protocol, NSTerms, RunInfo), params (RegulationParams),
prediction (eqs (29)-(35)), condensing (eqs (39)-(45)), regulation (assembly of the QP of
eq. (27) in one compiled call), qp (OSQP / DAQP / quadprog backends), mpc (RegulationMPC),
closed_form (eq. (46)), regulation_adaptive (the multi-rate adaptive coordinator), linalg
(compiled factorizations).

numba's on-disk cache (``cache=True``) lives in a folder keyed by a hash of the sources of
every module that compiles kernels (controllers/numba_cache.py): numba itself invalidates a
kernel only when its own file changes, not when a kernel it inlines from another module does.
"""

from controllers.numba_cache import use_versioned_cache

use_versioned_cache()  # before any kernel below is defined

from controllers.base import Coordinator, CoordinatorBase, NSTerms, RunInfo, StepClock  # noqa: E402
from controllers.closed_form import ClosedFormCoordinator  # noqa: E402
from controllers.mpc import RegulationMPC, make_regulation  # noqa: E402
from controllers.params import RegulationParams  # noqa: E402

__all__ = ["ClosedFormCoordinator", "Coordinator", "CoordinatorBase", "NSTerms",
           "RegulationMPC", "RegulationParams", "RunInfo", "StepClock", "make_regulation"]
