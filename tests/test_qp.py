"""QP backends: unconstrained agreement, bound respect, KKT conditions, failure status.

Tolerances (scaled problems: |u| <= 1 at the bounds, max diag H = 1):
- DAQP and quadprog are direct active-set methods: their error is rounding amplified by
  cond(H) (<= 1e8 here), so 1e-6 in u.
- OSQP's iterate is refined on its active set by a direct solve (qp.refine_active_set), so
  the same 1e-6 holds; the raw ADMM iterate would not meet it on the MPC Hessians.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.config import ControllerConfig
from bench.coordinators import regulation_params
from controllers.qp import QPStatus, make_backend

BACKENDS = ["daqp", "osqp", "quadprog"]
TOL_U = 1e-6


def random_qp(n: int, seed: int, cond: float = 1e3):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    h = q @ np.diag(np.logspace(0, -np.log10(cond), n)) @ q.T
    h = 0.5 * (h + h.T)
    g = rng.normal(size=n) * 0.1
    return h, g


def kkt_violation(h, g, lb, ub, u) -> float:
    """Largest violation of the box-QP KKT conditions (primal feasibility, stationarity sign)."""
    grad = h @ u + g
    at_lo = np.isclose(u, lb, atol=1e-7)
    at_up = np.isclose(u, ub, atol=1e-7)
    free = ~(at_lo | at_up)
    return max(np.max(np.maximum(lb - u, 0)), np.max(np.maximum(u - ub, 0)),
               np.max(np.abs(grad[free]), initial=0.0),
               np.max(np.maximum(-grad[at_lo], 0), initial=0.0),
               np.max(np.maximum(grad[at_up], 0), initial=0.0))


@pytest.fixture
def mpc_qp(assembled_qp):
    """(H, g) of a regulation QP: horizon N, lag model, n = 8, W = I, inputs of ``seed``."""
    def make(horizon: int, seed: int):
        cfg = regulation_params(ControllerConfig(horizon=horizon, prediction_steps=8,
                                                 ts_model="lag", weight_increment=1.0))
        _, _, h, g = assembled_qp(cfg, seed)
        return h, g
    return make


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("problem", ["random", "mpc1", "mpc5"])
def test_inactive_bounds_give_the_unconstrained_solution(name, problem, mpc_qp):
    h, g = random_qp(12, 0) if problem == "random" else mpc_qp(int(problem[3:]), 1)
    u_star = -np.linalg.solve(h, g)
    bound = 10.0 * max(1.0, np.abs(u_star).max())
    lb, ub = np.full(g.size, -bound), np.full(g.size, bound)
    backend = make_backend(name)
    backend.setup(h, g, lb, ub)
    for _ in range(2):       # the second solve exercises the update path
        u, status = backend.solve(h, g, lb, ub)
        assert status == QPStatus.SOLVED
        np.testing.assert_allclose(u, u_star, rtol=0, atol=TOL_U * max(1.0, np.abs(u_star).max()))


@pytest.mark.parametrize("problem", ["random", "mpc3"])
def test_active_bounds_are_respected_and_backends_agree(problem, mpc_qp):
    h, g = random_qp(20, 2) if problem == "random" else mpc_qp(3, 2)
    u_star = -np.linalg.solve(h, g)
    bound = 0.5 * np.abs(u_star).max()        # some bounds certainly active
    lb, ub = np.full(g.size, -bound), np.full(g.size, bound)
    sols = {}
    for name in BACKENDS:
        backend = make_backend(name)
        backend.setup(h, g, lb, ub)
        u, status = backend.solve(h, g, lb, ub)
        assert status == QPStatus.SOLVED, name
        assert np.all(u >= lb - 1e-9) and np.all(u <= ub + 1e-9), name
        # stationarity residual relative to |g|: rounding times cond(H)
        assert kkt_violation(h, g, lb, ub, u) < 1e-7 * max(1.0, np.abs(g).max()), name
        sols[name] = u
    assert np.any(np.isclose(np.abs(sols["daqp"]), bound, atol=1e-9))
    for name in ("osqp", "quadprog"):
        np.testing.assert_allclose(sols[name], sols["daqp"], rtol=0, atol=TOL_U * bound)


def test_changing_data_between_solves(mpc_qp):
    """H changes every step: each solve must use the new H, g and bounds."""
    backends = {name: make_backend(name) for name in BACKENDS}
    h0, g0 = mpc_qp(2, 3)
    for b in backends.values():
        b.setup(h0, g0, -np.ones(20), np.ones(20))
    for seed in range(3):
        h, g = mpc_qp(2, 10 + seed)
        bound = 0.7 * np.abs(np.linalg.solve(h, g)).max()
        lb, ub = np.full(20, -bound), np.full(20, bound)
        ref = None
        for name, b in backends.items():
            u, status = b.solve(h, g, lb, ub)
            assert status == QPStatus.SOLVED
            assert kkt_violation(h, g, lb, ub, u) < 1e-7 * max(1.0, np.abs(g).max())
            ref = u if ref is None else ref
            np.testing.assert_allclose(u, ref, atol=TOL_U * bound)


@pytest.mark.parametrize("name", BACKENDS)
def test_indefinite_hessian_is_reported_as_a_failure(name):
    h, g = random_qp(8, 4)
    h[0, 0] = -1.0
    lb, ub = -np.ones(8), np.ones(8)
    backend = make_backend(name)
    backend.setup(np.eye(8), g, lb, ub)
    _, status = backend.solve(h, g, lb, ub)
    assert status != QPStatus.SOLVED


def test_unknown_backend_name():
    with pytest.raises(ValueError, match="unknown QP backend"):
        make_backend("gurobi")


def test_osqp_px_follows_the_csc_order_of_the_upper_triangle():
    """update(Px=...) must list the upper triangle column by column, as scipy's CSC does."""
    import scipy.sparse as sp

    from controllers.qp import OsqpBackend

    h, _ = random_qp(7, 5)
    rows, indptr, flat = OsqpBackend.triu_csc_pattern(7)
    ref = sp.triu(sp.csc_matrix(h), format="csc")
    ref.sort_indices()
    np.testing.assert_array_equal(indptr, ref.indptr)
    np.testing.assert_array_equal(rows, ref.indices)
    np.testing.assert_array_equal(h.ravel()[flat], ref.data)
