"""The reduced closed-form coordinator, eq. (46): the unconstrained regulation MPC.

Without input bounds the QP of eq. (42) has the analytic minimiser of eq. (46),
``U* = -H^-1 g``, which the paper runs on a Speedgoat with N = 1, n = 92, W = 0 (Sec. 5.2).
Here any N, n and W are allowed; the models, the condensed QP and the Cholesky solve are
one compiled call on preallocated arrays (regulation.py, condensing.py, linalg.py).

Nonsingularity (the paper only notes that the inverse must exist): H = calB^T E^T Q E calB
+ Delta^T W Delta with calB block lower-triangular whose diagonal blocks are
[B_PS, S B_NS] (12 + n_l, 6 + n_l) for n_l links. With the delay model this block is
[[I, 0], [I/dtp, (dtp/2) M^-1 J^T], [-G, I]] (rows q, qdot, lam), with the lag model the
same with (1 - e) I and e/tau I: its q rows determine u_PS and, given u_PS, its lam rows
determine u_NS, so it has full column rank whenever the q and lam weights of Q are
positive, for any M, G, N and W >= 0. With ``weight_force = 0`` the NS inputs are seen only
through the velocity rows, (dtp/2) M^-1 J^T, which needs J of full row rank n_l; with
``weight_force = weight_velocity = 0`` H is singular (the NS inputs do not enter the cost)
and the step reports HESSIAN_NOT_PD. The bounds of ControllerConfig are not applied: the
closed form is the paper's unconstrained law; safety limits belong to the interlocks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.base import CoordinatorBase
from controllers.condensing import NU_PS, input_size
from controllers.linalg import cholesky_inplace, cholesky_solve_vec
from controllers.params import RegulationParams
from controllers.regulation import (HESSIAN_NOT_PD, OK, SIZE_MISMATCH, RegulationParameters,
                                    RegulationWorkspace, assemble, parameters, workspace)


@njit(cache=True)
def closed_form_step(q_ps: np.ndarray, qd_ps: np.ndarray, lam_ps: np.ndarray, q_ns: np.ndarray,
                     qd_ns: np.ndarray, lam_ns: np.ndarray, m: np.ndarray, f: np.ndarray,
                     j: np.ndarray, k_ns: np.ndarray, c_ns: np.ndarray, g_ps: np.ndarray,
                     par: RegulationParameters, ws: RegulationWorkspace, h: np.ndarray,
                     v: np.ndarray,
                     u_ps: np.ndarray, u_ns: np.ndarray) -> int:
    """One closed-form step: assemble, then v = -H^-1 g (scaled, time-major, (nu N,),
    nu = 6 + n_l for G ``g_ps`` (n_l, 6)).

    Writes the first input to ``u_ps`` (6,) (m, rad) and ``u_ns`` (n_l,) (N); ``h`` is
    overwritten by its Cholesky factor. Returns OK, MASS_NOT_PD, HESSIAN_NOT_PD or
    SIZE_MISMATCH (an input not of the workspace's n_l); on failure ``u_ps`` and ``u_ns`` are
    left untouched.
    """
    if u_ns.shape[0] != g_ps.shape[0]:
        return SIZE_MISMATCH
    status = assemble(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, m, f, j, k_ns, c_ns, g_ps,
                      par, ws, h, v)
    if status != OK:
        return status
    if not cholesky_inplace(h):
        return HESSIAN_NOT_PD
    for i in range(v.shape[0]):
        v[i] = -v[i]
    cholesky_solve_vec(h, v)
    scale = par.input_scale
    for i in range(NU_PS):
        u_ps[i] = v[i] * scale[i]
    for i in range(u_ns.shape[0]):
        u_ns[i] = v[NU_PS + i] * scale[NU_PS + i]
    return OK


def _ns_arrays(ns_terms) -> tuple[np.ndarray, ...]:
    """(M, f, J, K_ns, C_ns) from an NSTerms, any object with those attributes, or a tuple."""
    if hasattr(ns_terms, "K_ns"):
        return ns_terms.M, ns_terms.f, ns_terms.J, ns_terms.K_ns, ns_terms.C_ns
    return tuple(ns_terms)


class ClosedFormCoordinator(CoordinatorBase):
    """Unconstrained regulation MPC, eq. (46), for any horizon (paper: N = 1, n = 92, W = 0)
    and ``cfg.n_links`` links.

    ``step`` returns internal buffers (u_ps (6,) in m / rad, u_ns (n_links,) in N). If the NS
    mass matrix or the Hessian is not positive definite the last good input is held and
    ``solver_failures`` counts it; ``last_status`` is "solved" or the reason.
    """

    def __init__(self, cfg: RegulationParams) -> None:
        self.cfg = cfg
        self.horizon = cfg.horizon
        self.n_links = cfg.n_links
        nv = input_size(cfg.n_links) * cfg.horizon
        self._par = parameters(cfg)
        self._ws = workspace(cfg.horizon, cfg.n_links)
        self._h = np.zeros((nv, nv))
        self._v = np.zeros(nv)
        self.u_ps = np.zeros(NU_PS)
        self.u_ns = np.zeros(cfg.n_links)
        self.solver_failures = 0
        self.last_status = "solved"

    def reset(self) -> None:
        self.u_ps[:] = 0.0
        self.u_ns[:] = 0.0
        self.solver_failures = 0
        self.last_status = "solved"

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G) -> tuple[np.ndarray, np.ndarray]:  # noqa: E501
        """returns (u_ps (6,), u_ns (n_links,)) — internal buffers"""
        m, f, j, k_ns, c_ns = _ns_arrays(ns_terms)
        status = closed_form_step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, m, f, j, k_ns, c_ns,
                                  G, self._par, self._ws, self._h, self._v, self.u_ps, self.u_ns)
        self.record(status)
        return self.u_ps, self.u_ns

    def record(self, status: int) -> None:
        """Account for the status of one :func:`closed_form_step` call; ValueError if its
        inputs were not of this coordinator's link count (SIZE_MISMATCH: a wiring error, not a
        solver failure)."""
        if status == SIZE_MISMATCH:
            raise ValueError(f"{type(self).__name__} is built for {self.n_links} links: G must "
                             f"be ({self.n_links}, 6) and lam_ps, lam_ns ({self.n_links},)")
        if status == OK:
            self.last_status = "solved"
        else:
            self.solver_failures += 1
            self.last_status = _STATUS_TEXT[status]

    @property
    def kernel_state(self) -> tuple:
        """(par, ws, h, v, u_ps, u_ns): what :func:`closed_form_step` works on (the
        parameters and workspace structrefs of regulation.py, then arrays), for a caller that
        fuses the step into its own compiled code (the loop does); call :meth:`record` with
        the returned status."""
        return self._par, self._ws, self._h, self._v, self.u_ps, self.u_ns

    @property
    def solution(self) -> np.ndarray:
        """The last scaled, time-major input sequence v ((6 + n_links) N,) (u = scale * v)."""
        return self._v


_STATUS_TEXT = {1: "NS mass matrix not positive definite", 2: "Hessian not positive definite",
                SIZE_MISMATCH: "inputs not of the coordinator's link count"}
