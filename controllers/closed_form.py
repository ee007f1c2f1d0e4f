"""The reduced closed-form coordinator, eq. (46): the unconstrained regulation MPC.

Without input bounds the QP of eq. (42) has the analytic minimiser of eq. (46),
``U* = -H^-1 g``, which the paper runs on a Speedgoat with N = 1, n = 92, W = 0 (Sec. 5.2).
Here any N, n and W are allowed; the models, the condensed QP and the Cholesky solve are
one compiled call on preallocated arrays (regulation.py, condensing.py, linalg.py).

Nonsingularity (the paper only notes that the inverse must exist): H = calB^T E^T Q E calB
+ Delta^T W Delta with calB block lower-triangular whose diagonal blocks are
[B_PS, S B_NS] (16, 10). With the delay model this block is
[[I, 0], [I/dtp, (dtp/2) M^-1 J^T], [-G, I]] (rows q, qdot, lam), with the lag model the
same with (1 - e) I and e/tau I: its q rows determine u_PS and, given u_PS, its lam rows
determine u_NS, so it has full column rank whenever the q and lam weights of Q are
positive, for any M, G, N and W >= 0. With ``weight_force = 0`` the NS inputs are seen only
through the velocity rows, (dtp/2) M^-1 J^T, which needs J of full row rank 4; with
``weight_force = weight_velocity = 0`` H is singular (the NS inputs do not enter the cost)
and the step reports HESSIAN_NOT_PD. The bounds of ControllerConfig are not applied: the
closed form is the paper's unconstrained law; safety limits belong to the interlocks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.base import CoordinatorBase
from controllers.condensing import NU, NU_PS
from controllers.linalg import cholesky_inplace, cholesky_solve_vec
from controllers.params import RegulationParams
from controllers.regulation import (HESSIAN_NOT_PD, OK, RegulationParameters, RegulationWorkspace,
                                    assemble, parameters, workspace)


@njit(cache=True)
def closed_form_step(q_ps: np.ndarray, qd_ps: np.ndarray, lam_ps: np.ndarray, q_ns: np.ndarray,
                     qd_ns: np.ndarray, lam_ns: np.ndarray, m: np.ndarray, f: np.ndarray,
                     j: np.ndarray, k_ns: np.ndarray, c_ns: np.ndarray, g_ps: np.ndarray,
                     par: RegulationParameters, ws: RegulationWorkspace, h: np.ndarray,
                     v: np.ndarray,
                     u_ps: np.ndarray, u_ns: np.ndarray) -> int:
    """One closed-form step: assemble, then v = -H^-1 g (scaled, time-major, (10N,)).

    Writes the first input to ``u_ps`` (6,) (m, rad) and ``u_ns`` (4,) (N); ``h`` is
    overwritten by its Cholesky factor. Returns OK, MASS_NOT_PD or HESSIAN_NOT_PD; on failure
    ``u_ps`` and ``u_ns`` are left untouched.
    """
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
    for i in range(NU - NU_PS):
        u_ns[i] = v[NU_PS + i] * scale[NU_PS + i]
    return OK


def _ns_arrays(ns_terms) -> tuple[np.ndarray, ...]:
    """(M, f, J, K_ns, C_ns) from an NSTerms, any object with those attributes, or a tuple."""
    if hasattr(ns_terms, "K_ns"):
        return ns_terms.M, ns_terms.f, ns_terms.J, ns_terms.K_ns, ns_terms.C_ns
    return tuple(ns_terms)


class ClosedFormCoordinator(CoordinatorBase):
    """Unconstrained regulation MPC, eq. (46), for any horizon (paper: N = 1, n = 92, W = 0).

    ``step`` returns internal buffers (u_ps (6,) in m / rad, u_ns (4,) in N). If the NS mass
    matrix or the Hessian is not positive definite the last good input is held and
    ``solver_failures`` counts it; ``last_status`` is "solved" or the reason.
    """

    def __init__(self, cfg: RegulationParams) -> None:
        self.cfg = cfg
        self.horizon = cfg.horizon
        self._par = parameters(cfg)
        self._ws = workspace(cfg.horizon)
        self._h = np.zeros((NU * cfg.horizon, NU * cfg.horizon))
        self._v = np.zeros(NU * cfg.horizon)
        self.u_ps = np.zeros(NU_PS)
        self.u_ns = np.zeros(NU - NU_PS)
        self.solver_failures = 0
        self.last_status = "solved"

    def reset(self) -> None:
        self.u_ps[:] = 0.0
        self.u_ns[:] = 0.0
        self.solver_failures = 0
        self.last_status = "solved"

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G) -> tuple[np.ndarray, np.ndarray]:  # noqa: E501
        """returns (u_ps (6,), u_ns (4,)) — internal buffers"""
        m, f, j, k_ns, c_ns = _ns_arrays(ns_terms)
        status = closed_form_step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, m, f, j, k_ns, c_ns,
                                  G, self._par, self._ws, self._h, self._v, self.u_ps, self.u_ns)
        self.record(status)
        return self.u_ps, self.u_ns

    def record(self, status: int) -> None:
        """Account for the status of one :func:`closed_form_step` call."""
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
        """The last scaled, time-major input sequence v (10N,) (u = scale * v)."""
        return self._v


_STATUS_TEXT = {1: "NS mass matrix not positive definite", 2: "Hessian not positive definite"}
