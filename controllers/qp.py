"""QP backends for the box-constrained dense QP of the regulation MPC.

    minimize 1/2 u^T H u + g^T u   subject to   lb <= u <= ub,

H (n, n) symmetric positive definite and changing at every control step. Every backend
speaks the same two calls: ``setup(H, g, lb, ub)`` once for a problem size, then
``solve(H, g, lb, ub) -> (u, status)`` at every step with new data of the same shape.
The status is checked on every solve; anything other than ``QPStatus.SOLVED`` means the
returned ``u`` must not be applied (the caller falls back and counts the failure).

- :class:`DaqpBackend`: DAQP's dual active-set method through its persistent
  ``daqp.Model`` (setup once, ``update`` + ``solve``; simple bounds need no constraint
  matrix). The fast one for these small dense problems.
- :class:`OsqpBackend`: OSQP 1.x (ADMM). P is the upper triangle of H in scipy CSC form
  with a dense pattern fixed at setup; ``update(Px=...)`` takes the values in that CSC
  order (column by column, rows 0..j of column j); warm starting is on. The ADMM iterate
  is then refined on the active set it identifies (:func:`refine_active_set`), because
  these Hessians are ill-conditioned (cond ~ 1e7 after scaling: moving the table and the
  NS force together along G costs only the small kinematic weights) and an iterate that
  meets OSQP's residual tolerances can still be off by the size of the solution along the
  flattest direction. OSQP's own polishing would do the same but skips the empty active
  set, and then prints to stdout regardless of ``verbose``; it is off.
- :class:`QuadprogBackend`: Goldfarb-Idnani (quadprog), an independent oracle for tests.

Solver tolerances are gathered in :data:`TOLERANCES`. They are meant for problems scaled
as condensing.py scales them (|u| <= 1 at the bounds, max diag H = 1).
"""

from __future__ import annotations

import enum
from typing import Protocol

import numpy as np
import scipy.sparse as sp
from numba import njit

from controllers.linalg import FAST, cholesky_inplace, cholesky_solve_vec, lower_inverse

#: Solver settings, in one place. OSQP: eps_abs/eps_rel on the scaled problem; polishing
#: refines to the exact KKT point of the detected active set. DAQP: primal_tol on bound
#: violation of the scaled variables (|u| <= 1), the library default.
TOLERANCES = {
    "osqp": dict(eps_abs=1e-6, eps_rel=1e-6, max_iter=500, polishing=False,
                 warm_starting=True, verbose=False),
    # active-set refinement of the OSQP iterate (see OsqpBackend): bound activity and
    # primal feasibility in scaled units (|u| <= 1), dual sign relative to max |g|, 1.
    "refine": dict(active_tol=1e-5, primal_tol=1e-9, dual_tol=1e-9, max_iter=30),
    "daqp": dict(primal_tol=1e-8, iter_limit=1000),
}


class QPStatus(enum.IntEnum):
    """Outcome of one QP solve; only SOLVED may be applied."""

    SOLVED = 0
    INACCURATE = 1
    MAX_ITER = 2
    INFEASIBLE = 3
    NONCONVEX = 4
    NUMERICAL_ERROR = 5
    NOT_SET_UP = 6


class QPBackend(Protocol):
    """A box-constrained dense QP solver, set up once per problem size."""

    name: str

    def setup(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        """Allocate for the shape of H (n, n), g, lb, ub (n,)."""
        ...

    def solve(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray
              ) -> tuple[np.ndarray, QPStatus]:
        """Solve with new data of the set-up shape; returns (u (n,), status)."""
        ...


_DAQP_STATUS = {1: QPStatus.SOLVED, 2: QPStatus.SOLVED, -1: QPStatus.INFEASIBLE,
                -2: QPStatus.NUMERICAL_ERROR, -3: QPStatus.NONCONVEX, -4: QPStatus.MAX_ITER,
                -5: QPStatus.NONCONVEX, -6: QPStatus.NUMERICAL_ERROR, -7: QPStatus.MAX_ITER}


#: Outcomes of :func:`factor_and_minimise`.
NOT_PD, INSIDE, OUTSIDE = 0, 1, 2


@njit(cache=True, fastmath=FAST)
def factor_and_minimise(h: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                        l: np.ndarray, v_unc: np.ndarray, u: np.ndarray) -> int:
    """Cholesky H = L L^T into ``l`` (n, n) and the unconstrained minimiser ``v_unc = -H^-1 g``
    (eq. (46)). Returns NOT_PD if H is not positive definite; INSIDE if lb <= v_unc <= ub,
    then ``u`` = v_unc is the exact solution of the (strictly convex) box QP; else OUTSIDE.
    """
    n = g.shape[0]
    for i in range(n):
        for k in range(i + 1):
            l[i, k] = h[i, k]
    if not cholesky_inplace(l):
        return NOT_PD
    for i in range(n):
        v_unc[i] = -g[i]
    cholesky_solve_vec(l, v_unc)
    for i in range(n):
        if not (lb[i] <= v_unc[i] <= ub[i]):
            return OUTSIDE
    for i in range(n):
        u[i] = v_unc[i]
    return INSIDE


@njit(cache=True, fastmath=FAST)
def ldp_from_factor(l: np.ndarray, lb: np.ndarray, ub: np.ndarray, v_unc: np.ndarray,
                    a: np.ndarray, bl: np.ndarray, bu: np.ndarray) -> None:
    """Least-distance form of the box QP from the factor of :func:`factor_and_minimise`:
    u = v_unc + a w, minimize 1/2 |w|^2, bl <= a w <= bu.

    With H = R^T R (R = L^T), ``a = R^-1`` (n, n, upper triangular); ``bl = lb - v_unc``,
    ``bu = ub - v_unc``.
    """
    n = v_unc.shape[0]
    lower_inverse(l, a)          # a = L^-1 (lower) ...
    for i in range(n):           # ... transposed in place: R^-1 = L^-T (upper)
        for k in range(i):
            a[k, i] = a[i, k]
            a[i, k] = 0.0
    for i in range(n):
        bl[i] = lb[i] - v_unc[i]
        bu[i] = ub[i] - v_unc[i]


class DaqpBackend:
    """DAQP (dual active set) through a persistent ``daqp.Model``, fed the least-distance form.

    DAQP turns a QP into a least-distance problem (LDP) by factorizing H; at every update of
    H it recomputes that factor and its inverse with plain C loops (about 250 us for
    n = 100 here). We do the same transformation in compiled code (:func:`ldp_from_factor`) and
    hand DAQP the LDP directly: H = I (DAQP detects a diagonal H and skips its
    factorization), f = 0 and the bounds as general constraints ``bl <= R^-1 w <= bu``.
    The dual active-set iterations are DAQP's; the solution is u = v_unc + R^-1 w. The
    model keeps pointers to our preallocated arrays.

    H is factorized once per solve (:func:`factor_and_minimise`); when the unconstrained
    minimiser v_unc lies inside the box it is the solution (w = 0, what DAQP would return)
    and DAQP is not called; otherwise the factor is reused for the LDP.
    """

    name = "daqp"

    def __init__(self) -> None:
        import daqp

        self._daqp = daqp
        self._model = None
        self._n = -1

    def setup(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        n = g.shape[0]
        self._eye = np.eye(n)
        self._zero = np.zeros(n)
        self._l = np.zeros((n, n))
        self._a = np.eye(n)
        self._v_unc = np.zeros(n)
        self._bl = -np.ones(n)
        self._bu = np.ones(n)
        self._u = np.zeros(n)
        self._sense = np.zeros(n, dtype=np.intc)
        self._model = self._daqp.Model()
        self._model.settings = TOLERANCES["daqp"]
        flag, _ = self._model.setup(self._eye, self._zero, self._a, self._bu, self._bl, self._sense)
        self._model.settings = TOLERANCES["daqp"]
        self._n = n if flag >= 0 else -1

    def solve(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray
              ) -> tuple[np.ndarray, QPStatus]:
        if self._model is None or self._n != g.shape[0]:
            self.setup(H, g, lb, ub)
            if self._n < 0:
                return np.zeros(g.shape[0]), QPStatus.NUMERICAL_ERROR
        where = factor_and_minimise(H, g, lb, ub, self._l, self._v_unc, self._u)
        if where == INSIDE:
            return self._u, QPStatus.SOLVED
        if where == NOT_PD:
            return self._v_unc, QPStatus.NONCONVEX
        ldp_from_factor(self._l, lb, ub, self._v_unc, self._a, self._bl, self._bu)
        flag = self._model.update(A=self._a, bupper=self._bu, blower=self._bl)
        if flag < 0:
            return self._v_unc, _DAQP_STATUS.get(flag, QPStatus.NUMERICAL_ERROR)
        w, _, exitflag, _ = self._model.solve()
        np.dot(self._a, w, out=self._u)
        self._u += self._v_unc
        return self._u, _DAQP_STATUS.get(exitflag, QPStatus.NUMERICAL_ERROR)


def refine_active_set(H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                      x0: np.ndarray) -> tuple[np.ndarray, bool]:
    """Primal-dual active-set iterations from the guess ``x0``; (x, KKT satisfied).

    The bounds on which ``x0`` lies (within ``active_tol``) are fixed, the rest solved
    exactly from H_FF x_F = -(g_F + H_FA x_A); then bounds violated by x_F are added and
    fixed bounds whose multiplier has the wrong sign are released, until the KKT
    conditions hold to the tolerances of TOLERANCES["refine"].
    """
    tol = TOLERANCES["refine"]
    lower = x0 <= lb + tol["active_tol"]
    upper = x0 >= ub - tol["active_tol"]
    dual_tol = tol["dual_tol"] * max(1.0, float(np.max(np.abs(g))))
    x = np.array(x0, dtype=float)
    for _ in range(tol["max_iter"]):
        fixed = lower | upper
        free = ~fixed
        x[lower] = lb[lower]
        x[upper] = ub[upper]
        if free.any():
            rhs = -(g[free] + H[np.ix_(free, fixed)] @ x[fixed])
            try:
                chol = np.linalg.cholesky(H[np.ix_(free, free)])
            except np.linalg.LinAlgError:
                return x, False
            x[free] = np.linalg.solve(chol.T, np.linalg.solve(chol, rhs))
        grad = H @ x + g          # = -(multiplier of the lower) = +(multiplier of the upper)
        add_lo = free & (x < lb - tol["primal_tol"])
        add_up = free & (x > ub + tol["primal_tol"])
        drop_lo = lower & (grad < -dual_tol)
        drop_up = upper & (grad > dual_tol)
        if not (add_lo.any() or add_up.any() or drop_lo.any() or drop_up.any()):
            return x, True
        lower = (lower & ~drop_lo) | add_lo
        upper = (upper & ~drop_up) | add_up
    return x, False


class OsqpBackend:
    """OSQP 1.x, dense upper-triangular P (CSC) updated in place, plus active-set refinement."""

    name = "osqp"

    def __init__(self) -> None:
        import osqp

        self._osqp = osqp
        self._solver = None

    @staticmethod
    def triu_csc_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row indices, column pointers, flat C-order indices into H) of a dense upper triangle."""
        rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
        indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        return rows, indptr, rows * n + cols

    def setup(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        n = g.shape[0]
        rows, indptr, self._flat = self.triu_csc_pattern(n)
        self._px = np.ascontiguousarray(H, dtype=float).ravel()[self._flat]
        p = sp.csc_matrix((self._px.copy(), rows, indptr), shape=(n, n))
        a = sp.identity(n, format="csc")
        self._solver = self._osqp.OSQP()
        self._solver.setup(P=p, q=np.asarray(g, dtype=float), A=a, l=np.asarray(lb, dtype=float),
                           u=np.asarray(ub, dtype=float), **TOLERANCES["osqp"])
        self._n = n
        self.last_iterations = 0

    def solve(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray
              ) -> tuple[np.ndarray, QPStatus]:
        if self._solver is None or self._n != g.shape[0]:
            self.setup(H, g, lb, ub)
        np.take(np.ascontiguousarray(H).ravel(), self._flat, out=self._px)
        self._solver.update(Px=self._px, q=g, l=lb, u=ub)
        res = self._solver.solve(raise_error=False)
        status = res.info.status_val
        self.last_iterations = res.info.iter
        st = self._osqp.SolverStatus
        if status in (st.OSQP_SOLVED, st.OSQP_SOLVED_INACCURATE, st.OSQP_MAX_ITER_REACHED):
            x, kkt = refine_active_set(H, g, lb, ub, np.clip(res.x, lb, ub))
            if kkt:
                return x, QPStatus.SOLVED
            # the refinement failed to certify a KKT point: never apply the raw iterate
            failed = (QPStatus.MAX_ITER if status == st.OSQP_MAX_ITER_REACHED
                      else QPStatus.INACCURATE)
            return res.x, failed
        if status in (st.OSQP_PRIMAL_INFEASIBLE, st.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            return res.x, QPStatus.INFEASIBLE
        if status in (st.OSQP_DUAL_INFEASIBLE, st.OSQP_DUAL_INFEASIBLE_INACCURATE, st.OSQP_NON_CVX):
            return res.x, QPStatus.NONCONVEX
        return res.x, QPStatus.NUMERICAL_ERROR


class QuadprogBackend:
    """quadprog (Goldfarb-Idnani) with C = [I, -I]; an oracle, allocates on every call."""

    name = "quadprog"

    def setup(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
        n = g.shape[0]
        self._c = np.hstack([np.eye(n), -np.eye(n)])

    def solve(self, H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray
              ) -> tuple[np.ndarray, QPStatus]:
        import quadprog

        if not hasattr(self, "_c") or self._c.shape[0] != g.shape[0]:
            self.setup(H, g, lb, ub)
        b = np.concatenate([lb, -np.asarray(ub)])
        try:
            x = quadprog.solve_qp(np.asarray(H, dtype=float), -np.asarray(g, dtype=float),
                                  self._c, b)[0]
        except ValueError as exc:
            text = str(exc)
            status = QPStatus.INFEASIBLE if "inconsistent" in text else QPStatus.NONCONVEX
            return np.zeros(g.shape[0]), status
        return x, QPStatus.SOLVED


BACKENDS = {"osqp": OsqpBackend, "daqp": DaqpBackend, "quadprog": QuadprogBackend}


def make_backend(name: str) -> QPBackend:
    """A fresh backend by name: "osqp", "daqp" or "quadprog"."""
    try:
        return BACKENDS[name]()
    except KeyError:
        raise ValueError(f"unknown QP backend {name!r}; known: {', '.join(BACKENDS)}") from None
