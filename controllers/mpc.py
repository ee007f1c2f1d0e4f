"""Regulation MPC coordinator, eq. (27), with box bounds on both inputs (Sec. 3.3).

At every control step (Sec. 3.4): the PS-TS and NS prediction models are built at the
current states (eqs (29)-(35)), the regulation cost of eq. (22) is condensed into the dense
QP of eq. (42) with Hessian (6 + n_l) N square for n_l links (condensing.py; 10N for the
paper's four cords), and the QP is solved under

    |u_PS,j| <= bound_displacement (x, y, z) / bound_rotation (angles),
    |u_NS,j| <= bound_force,                                  j = 0 .. N-1,

with the backend named by ``controller.backend``: "osqp" or "daqp" (constrained), or
"closed_form" (eq. (46), unconstrained). Only the first input is applied.

The cost is exactly eq. (22): W acts on the increments inside the horizon only (j >= 1),
so for N = 1 W has no effect and u_0 is not tied to the last applied input.

A failed solve (any status other than SOLVED) is counted in ``solver_failures``; the step
then applies the closed-form solution of the same QP clipped to the bounds, or, if that
too fails (non-positive-definite H), the last good input. ``last_status`` names the outcome.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Coordinator, CoordinatorBase
from controllers.closed_form import ClosedFormCoordinator, _ns_arrays
from controllers.condensing import NU_PS, input_size
from controllers.params import RegulationParams
from controllers.qp import QPBackend, QPStatus, make_backend
from controllers.regulation import (MASS_NOT_PD, SIZE_MISMATCH, assemble, input_scale, parameters,
                                    workspace)


class RegulationMPC(CoordinatorBase):
    """Box-constrained regulation MPC of eq. (27) over horizon N at prediction step n DT, for
    ``cfg.n_links`` links (nu = 6 + n_links inputs per step).

    ``step`` returns internal buffers (u_ps (6,) m / rad, u_ns (n_links,) N). Attributes:
    ``solver_failures`` (int), ``last_status`` (str), ``solution`` (the last scaled,
    time-major input sequence v (nu N,), u = scale * v), ``H``, ``g`` (the last QP, scaled).
    """

    def __init__(self, cfg: RegulationParams, backend: QPBackend | None = None) -> None:
        self.cfg = cfg
        self.horizon = n_h = cfg.horizon
        self.n_links = cfg.n_links
        self._nu = nu = input_size(cfg.n_links)
        self._par = parameters(cfg)
        self._scale = input_scale(cfg)
        self._ws = workspace(n_h, cfg.n_links)
        self.H = np.zeros((nu * n_h, nu * n_h))
        self.g = np.zeros(nu * n_h)
        self.solution = np.zeros(nu * n_h)
        self.lb = -np.ones(nu * n_h)      # bounds of the scaled variables: |u| <= bound
        self.ub = np.ones(nu * n_h)
        if backend is None and cfg.backend != "closed_form":
            backend = make_backend(cfg.backend)
        self.backend = backend
        self.u_ps = np.zeros(NU_PS)
        self.u_ns = np.zeros(cfg.n_links)
        self._last_good = np.zeros(nu)
        self.reset()

    def reset(self) -> None:
        self.u_ps[:] = 0.0
        self.u_ns[:] = 0.0
        self._last_good[:] = 0.0
        self.solver_failures = 0
        self.last_status = "solved"
        self._set_up = False

    def _closed_form(self) -> bool:
        """Unconstrained minimiser of the current QP into ``solution``; False if H is not PD."""
        try:
            chol = np.linalg.cholesky(self.H)
        except np.linalg.LinAlgError:
            return False
        y = np.linalg.solve(chol, -self.g)
        self.solution[:] = np.linalg.solve(chol.T, y)
        return bool(np.all(np.isfinite(self.solution)))

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G) -> tuple[np.ndarray, np.ndarray]:  # noqa: E501
        """returns (u_ps (6,), u_ns (n_links,)) — internal buffers"""
        m, f, j, k_ns, c_ns = _ns_arrays(ns_terms)
        status = assemble(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, m, f, j, k_ns, c_ns, G,
                          self._par, self._ws, self.H, self.g)
        if status == SIZE_MISMATCH:
            raise ValueError(f"RegulationMPC is built for {self.n_links} links: G must be "
                             f"({self.n_links}, 6) and lam_ps, lam_ns ({self.n_links},)")
        ok = False
        if status == MASS_NOT_PD:
            self.last_status = "NS mass matrix not positive definite"
        elif self.backend is None:
            ok = self._closed_form()
            self.last_status = "solved" if ok else "Hessian not positive definite"
        else:
            if not self._set_up:
                self.backend.setup(self.H, self.g, self.lb, self.ub)
                self._set_up = True
            x, qp_status = self.backend.solve(self.H, self.g, self.lb, self.ub)
            if qp_status == QPStatus.SOLVED:
                self.solution[:] = x
                ok = True
                self.last_status = "solved"
            else:
                self.last_status = f"{self.backend.name}: {qp_status.name.lower()}"
                if self._closed_form():
                    np.clip(self.solution, self.lb, self.ub, out=self.solution)
                    self._commit()
                    self.solver_failures += 1
                    self.last_status += "; fell back to the clipped closed form"
                    return self.u_ps, self.u_ns
        if ok:
            self._commit()
        else:
            self.solver_failures += 1
            self.u_ps[:] = self._last_good[:NU_PS]
            self.u_ns[:] = self._last_good[NU_PS:]
        return self.u_ps, self.u_ns

    def _commit(self) -> None:
        first = self.solution[:self._nu] * self._scale
        self._last_good[:] = first
        self.u_ps[:] = first[:NU_PS]
        self.u_ns[:] = first[NU_PS:]


def make_regulation(cfg: RegulationParams) -> Coordinator:
    """The coordinator named by ``cfg.backend``: the compiled closed form, or the QP MPC."""
    if cfg.backend == "closed_form":
        return ClosedFormCoordinator(cfg)
    return RegulationMPC(cfg)


__all__ = ["RegulationMPC", "make_regulation"]
