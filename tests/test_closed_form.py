"""The reduced closed form, eq. (46): the literal formula, nonsingularity, failures."""

from __future__ import annotations

import numpy as np
import pytest

from bench.config import ControllerConfig
from bench.coordinators import regulation_params
from controllers.closed_form import ClosedFormCoordinator
from controllers.condensing import regulation_qp_reference
from controllers.mpc import RegulationMPC
from controllers.mpc import make_regulation as make_coordinator
from controllers.regulation import model_views, parameter_fields

PAPER = regulation_params(ControllerConfig())       # N = 1, n = 92, delay model, W = 0 (paper Sec. 5.2)


IDEAL_LIKE = regulation_params(ControllerConfig(horizon=4, prediction_steps=8, ts_model="lag", weight_increment=1.0))


@pytest.mark.parametrize("cfg", [PAPER, IDEAL_LIKE])
def test_closed_form_equals_eq46(cfg, coordinator_inputs):
    states, ns, g_ps = coordinator_inputs(0)
    coord = ClosedFormCoordinator(cfg)
    u_ps, u_ns = coord.step(*states, ns, g_ps)
    assert coord.last_status == "solved"
    v = model_views(coord._ws)
    h, g = regulation_qp_reference(v["a_ps"], v["b_ps"], v["c_ps"], v["z_ps"], v["a_ns"], v["b_ns"],
                                   v["c_ns"], v["z_ns"], np.diag(parameter_fields(cfg)["state_weight"]),
                                   cfg.weight_increment, cfg.horizon)
    u = -np.linalg.solve(h, g)                     # eq. (46) literally, paper order
    n = cfg.horizon
    # the literal H has condition ~1e13 (unscaled units): agreement to ~1e-7 relative
    np.testing.assert_allclose(u_ps, u[:6], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(u_ns, u[6 * n:6 * n + cfg.n_links], rtol=1e-6, atol=1e-6)


def test_step_returns_internal_buffers_and_matches_the_mpc_closed_form(coordinator_inputs):
    states, ns, g_ps = coordinator_inputs(1)
    coord = make_coordinator(PAPER)
    u1 = coord.step(*states, ns, g_ps)
    u2 = coord.step(*states, ns, g_ps)
    assert u1[0] is u2[0] and u1[1] is u2[1]
    mpc = RegulationMPC(PAPER)                     # backend closed_form through the MPC path
    w = mpc.step(*states, tuple(ns), g_ps)          # a plain tuple is accepted too
    np.testing.assert_allclose(w[0], u1[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w[1], u1[1], rtol=1e-9)


def test_one_step_delay_form_zeroes_position_and_force_residuals(coordinator_inputs):
    """N = 1, delay model, W = 0: 10 inputs against 16 residuals; the q and lam rows can be
    met exactly, the qdot rows take the rest. With weight_velocity = 0 the predicted
    position and force residuals vanish: u_PS = predicted q_NS, u_NS = -predicted lam_PS."""
    cfg = regulation_params(ControllerConfig(weight_velocity=0.0))
    states, ns, g_ps = coordinator_inputs(2)
    coord = ClosedFormCoordinator(cfg)
    u_ps, u_ns = coord.step(*states, ns, g_ps)
    v = model_views(coord._ws)
    z_ns1 = v["a_ns"] @ v["z_ns"] + v["b_ns"] @ u_ns + v["c_ns"]
    z_ps1 = v["a_ps"] @ v["z_ps"] + v["b_ps"] @ u_ps + v["c_ps"]
    # exact up to rounding amplified by cond(H) ~ 1e8 of the scaled problem: 1e-7 of the
    # input scaling (bound_displacement 0.2 m, bound_force 2e4 N)
    np.testing.assert_allclose(z_ps1[:6], z_ns1[:6], rtol=0, atol=1e-7 * cfg.bound_displacement)
    np.testing.assert_allclose(z_ps1[12:] + z_ns1[12:], 0.0, rtol=0, atol=1e-7 * cfg.bound_force)
    assert np.abs(z_ps1[6:12] - z_ns1[6:12]).max() > 1e-6     # the velocity rows are not met


def test_hessian_stays_nonsingular_without_force_weight(coordinator_inputs):
    """weight_force = 0: the NS inputs are seen through (dtp/2) M^-1 J^T only; still PD."""
    states, ns, g_ps = coordinator_inputs(3)
    coord = ClosedFormCoordinator(regulation_params(ControllerConfig(weight_force=0.0)))
    coord.step(*states, ns, g_ps)
    assert coord.last_status == "solved" and coord.solver_failures == 0


def test_singular_hessian_holds_the_last_input_and_counts_a_failure(coordinator_inputs):
    """weight_force = weight_velocity = 0: u_NS does not enter the cost, H is singular."""
    states, ns, g_ps = coordinator_inputs(4)
    good = ClosedFormCoordinator(PAPER)
    u_good = [x.copy() for x in good.step(*states, ns, g_ps)]
    coord = ClosedFormCoordinator(regulation_params(ControllerConfig(weight_force=0.0, weight_velocity=0.0)))
    coord.u_ps[:] = u_good[0]
    coord.u_ns[:] = u_good[1]
    u_ps, u_ns = coord.step(*states, ns, g_ps)
    assert coord.solver_failures == 1
    assert "not positive definite" in coord.last_status
    np.testing.assert_array_equal(u_ps, u_good[0])
    np.testing.assert_array_equal(u_ns, u_good[1])
    coord.reset()
    assert coord.solver_failures == 0


def test_non_spd_mass_matrix_is_a_counted_failure(coordinator_inputs):
    states, ns, g_ps = coordinator_inputs(5)
    coord = ClosedFormCoordinator(PAPER)
    coord.step(*states, ns._replace(M=-ns.M), g_ps)
    assert coord.solver_failures == 1 and "mass matrix" in coord.last_status
