"""Prediction models, eqs (29)-(35): exact sampling of the lag, one Heun step of the NS, signs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from bench.config import DT
from controllers.prediction import NX, ns_continuous_model, ns_model, ps_delay_model, ps_lag_model

DTP = 92 * DT      # paper Sec. 5.1: n = 92


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_continuous_model_reproduces_the_equation_of_motion(seed, ns_sample):
    """At the linearization point, At x + Bt lam + ct = [qd; -M^-1 (f + J^T lam)], eq. (14)."""
    m, f, j, k, c, q, qd = ns_sample(seed)
    lam = np.random.default_rng(seed + 10).normal(size=4) * 1e3
    at, bt, ct = ns_continuous_model(m, f, j, k, c, q, qd)
    xdot = at @ np.concatenate([q, qd]) + bt @ lam + ct
    qdd = -np.linalg.solve(m, f + j.T @ lam)
    # rounding only: entries ~1e3 combined with a mass matrix of condition ~10
    np.testing.assert_allclose(xdot[:6], qd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xdot[6:], qdd, rtol=1e-10, atol=1e-10)
    # and its slope in q is -M^-1 K (eq. (35))
    np.testing.assert_allclose(at[6:, :6], -np.linalg.solve(m, k), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 3])
def test_rk2_model_is_one_heun_step_with_linear_lambda(seed, ns_sample):
    """Eqs (33)-(34) = Heun on xdot = At x + Bt lam(t) + ct, lam linear from lam_j to u_j."""
    m, f, j, k, c, q, qd = ns_sample(seed)
    rng = np.random.default_rng(seed + 20)
    at, bt, ct = ns_continuous_model(m, f, j, k, c, q, qd)
    a, b, cc = ns_model(m, f, j, k, c, q, qd, DTP)
    x = rng.normal(size=NX) * 0.01
    lam0, u = rng.normal(size=4) * 1e3, rng.normal(size=4) * 1e3
    k1 = at @ x + bt @ lam0 + ct
    k2 = at @ (x + DTP * k1) + bt @ u + ct
    x1 = x + 0.5 * DTP * (k1 + k2)
    z1 = a @ np.concatenate([x, lam0]) + b @ u + cc
    np.testing.assert_allclose(z1[:NX], x1, rtol=1e-11, atol=1e-12)
    np.testing.assert_array_equal(z1[NX:], u)          # eq. (32): lam_{j+1} = u_j exactly


@pytest.mark.parametrize("tau", [0.0225, 0.045, 0.09])
def test_lag_model_is_the_exact_solution_of_eq28(tau):
    """Eq. (29) against a tight numerical solution of qdot = (u - q)/tau; eq. (30) for lam."""
    rng = np.random.default_rng(5)
    g_ps = rng.normal(size=(4, 6)) * 1e4
    a, b, c = ps_lag_model(g_ps, DTP, tau)
    q0, u, lam0 = rng.normal(size=6) * 0.01, rng.normal(size=6) * 0.01, 1742 + rng.normal(size=4)
    sol = solve_ivp(lambda t, q: (u - q) / tau, (0.0, DTP), q0, rtol=1e-12, atol=1e-15)
    q1 = sol.y[:, -1]
    # qdot_j does not enter the lag's update: any value will do
    z1 = a @ np.concatenate([q0, rng.normal(size=6), lam0]) + b @ u + c
    np.testing.assert_allclose(z1[:6], q1, rtol=0, atol=1e-12)             # integrator tolerance
    np.testing.assert_allclose(z1[6:12], (u - q1) / tau, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(z1[12:], lam0 - g_ps @ (q1 - q0), rtol=1e-12, atol=1e-8)


def test_lag_model_is_eq31_with_k_replaced_by_minus_g():
    """Eq. (31) as printed carries +(e - 1) K, +(1 - e) K: the paper's K is -G here."""
    rng = np.random.default_rng(6)
    g_ps = rng.normal(size=(4, 6)) * 1e4
    tau = 0.045
    a, b, _ = ps_lag_model(g_ps, DTP, tau)
    e = np.exp(-DTP / tau)
    k31 = -g_ps
    np.testing.assert_allclose(a[12:, :6], (e - 1.0) * k31, rtol=1e-14)
    np.testing.assert_allclose(b[12:, :], (1.0 - e) * k31, rtol=1e-14)
    np.testing.assert_allclose(a[6:12, :6], -e / tau * np.eye(6), rtol=1e-14)


def test_delay_model_realises_the_command_one_prediction_step_later():
    rng = np.random.default_rng(7)
    g_ps = rng.normal(size=(4, 6)) * 1e4
    a, b, c = ps_delay_model(g_ps, DTP)
    q0, qd0, lam0, u = (rng.normal(size=6), rng.normal(size=6), rng.normal(size=4),
                        rng.normal(size=6))
    z1 = a @ np.concatenate([q0, qd0, lam0]) + b @ u + c
    np.testing.assert_allclose(z1[:6], u, rtol=1e-15)
    np.testing.assert_allclose(z1[6:12], (u - q0) / DTP, rtol=1e-12)
    np.testing.assert_allclose(z1[12:], lam0 - g_ps @ (u - q0), rtol=1e-12, atol=1e-9)


def test_tension_falls_when_the_table_rises_toward_the_support():
    """Sign convention: with G = k J (J = -dl/dq), raising the table shortens the cords."""
    dl_dq = np.tile([0.0, 0.0, -0.78, 0.0, 0.0, 0.0], (4, 1))   # cords shorten as z rises
    j = -dl_dq                   # J = -dl/dq (J^T lam pulls toward O)
    g_ps = 1e4 * j
    a, b, c = ps_delay_model(g_ps, DTP)
    u = np.array([0, 0, 0.01, 0, 0, 0.0])
    z1 = a @ np.concatenate([np.zeros(12), np.full(4, 1742.0)]) + b @ u + c
    assert np.all(z1[12:] < 1742.0)


def test_non_spd_mass_matrix_is_reported(ns_sample):
    m, f, j, k, c, q, qd = ns_sample(0)
    with pytest.raises(ValueError, match="positive definite"):
        ns_continuous_model(-m, f, j, k, c, q, qd)
