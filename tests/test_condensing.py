"""Condensed prediction (eqs (39)-(41)); the structured dense QP vs the literal eqs (42)-(46)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.config import ControllerConfig
from bench.coordinators import regulation_params
from controllers.condensing import (condense, input_size, regulation_qp, regulation_qp_reference,
                                    time_major_to_paper)
from controllers.regulation import model_views, parameter_fields


@pytest.mark.parametrize("horizon", [1, 2, 7])
def test_condensed_prediction_equals_stepping_the_model(horizon):
    rng = np.random.default_rng(horizon)
    a = rng.normal(size=(16, 16)) * 0.3
    b = rng.normal(size=(16, 6))
    c = rng.normal(size=16)
    z0 = rng.normal(size=16)
    u = rng.normal(size=(horizon, 6))
    cal_a, cal_b, cal_c = condense(a, b, c, horizon)
    stacked = cal_a @ z0 + cal_b @ u.ravel() + cal_c
    z = z0
    for j in range(horizon):
        z = a @ z + b @ u[j] + c
        # rounding of up to 7 products of O(5)-norm matrices
        np.testing.assert_allclose(stacked[16 * j:16 * (j + 1)], z, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("horizon,model,w", [(1, "delay", 0.0), (3, "lag", 1.0), (6, "lag", 10.0)])
def test_structured_qp_equals_the_literal_eq42(horizon, model, w, assembled_qp):
    """O(N^2) block recursion == calB^T E^T Q E calB + Delta^T W Delta of eqs (42)-(45)."""
    cfg = regulation_params(ControllerConfig(horizon=horizon, prediction_steps=8 if model == "lag" else 92,
                           ts_model=model, weight_increment=w, weight_velocity=0.5,
                           weight_force=2.0))
    par, ws, h, g = assembled_qp(cfg, horizon)
    v = model_views(ws)
    fields = parameter_fields(cfg)
    q = np.diag(fields["state_weight"])
    h_ref, g_ref = regulation_qp_reference(v["a_ps"], v["b_ps"], v["c_ps"], v["z_ps"], v["a_ns"],
                                           v["b_ns"], v["c_ns"], v["z_ns"], q, w, horizon)
    # undo the scaling: H_u = sigma D^-1 H D^-1 in the paper's order
    h2, g2, sigma = regulation_qp(v["a_ps"], v["b_ps"], v["c_ps"], v["z_ps"], v["a_ns"], v["b_ns"],
                                  v["c_ns"], v["z_ns"], fields["state_weight"], np.full(input_size(cfg.n_links), w),
                                  fields["input_scale"], horizon)
    np.testing.assert_array_equal(h2, h)
    d = np.tile(fields["input_scale"], horizon)
    p = time_major_to_paper(horizon, cfg.n_links)
    h_u = (sigma * h / np.outer(d, d))[np.ix_(p, p)]
    g_u = (sigma * g / d)[p]
    # entries span ~1e6 .. 1e15; compare relative to the largest entry of each
    np.testing.assert_allclose(h_u, h_ref, rtol=0, atol=1e-10 * np.abs(h_ref).max())
    np.testing.assert_allclose(g_u, g_ref, rtol=0, atol=1e-10 * np.abs(g_ref).max())
    # and eq. (46): the closed form from both agrees
    u_ref = -np.linalg.solve(h_ref, g_ref)
    u_fast = (d * -np.linalg.solve(h, g))[p]
    np.testing.assert_allclose(u_fast, u_ref, rtol=1e-6, atol=1e-9 * np.abs(u_ref).max())


def test_increment_penalty_has_no_effect_for_one_step_horizon(assembled_qp):
    """Eq. (22) sums increments over j = 1..N-1 only: with N = 1, W does not enter."""
    h0 = assembled_qp(regulation_params(ControllerConfig(horizon=1, weight_increment=0.0)), 4)[2]
    h1 = assembled_qp(regulation_params(ControllerConfig(horizon=1, weight_increment=1e3)), 4)[2]
    np.testing.assert_array_equal(h0, h1)
    h2 = assembled_qp(regulation_params(ControllerConfig(horizon=2, weight_increment=0.0)), 4)[2]
    h3 = assembled_qp(regulation_params(ControllerConfig(horizon=2, weight_increment=1e12)), 4)[2]
    assert not np.allclose(h2, h3)
