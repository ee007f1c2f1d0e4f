"""Regulation MPC: closed form when no bound is active, bounds respected, fallback, and a
closed loop on a toy coupled linear plant with a mismatched predictive model."""

from __future__ import annotations

import numpy as np
import pytest

from bench.config import DT, ControllerConfig
from bench.coordinators import regulation_params
from controllers.base import NSTerms
from controllers.closed_form import ClosedFormCoordinator
from controllers.mpc import RegulationMPC
from controllers.mpc import make_regulation as make_coordinator
from controllers.qp import QPStatus

IDEAL = dict(horizon=4, prediction_steps=8, ts_model="lag", weight_increment=1.0)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
@pytest.mark.parametrize("horizon", [1, 5])
def test_inactive_bounds_reproduce_the_closed_form(backend, horizon, coordinator_inputs):
    cfg = regulation_params(ControllerConfig(**{**IDEAL, "horizon": horizon}, backend=backend))
    states, ns, g_ps = coordinator_inputs(0)
    mpc, cf = make_coordinator(cfg), ClosedFormCoordinator(cfg)
    assert isinstance(mpc, RegulationMPC)
    for _ in range(2):
        u = mpc.step(*states, ns, g_ps)
        w = cf.step(*states, ns, g_ps)
        assert mpc.last_status == "solved" and mpc.solver_failures == 0
        # backends' tolerance 1e-6 of the scaled variables (see test_qp.py)
        np.testing.assert_allclose(u[0], w[0], rtol=0, atol=1e-6 * cfg.bound_displacement)
        np.testing.assert_allclose(u[1], w[1], rtol=0, atol=1e-6 * cfg.bound_force)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_active_bounds_are_respected(backend, coordinator_inputs):
    cfg = regulation_params(ControllerConfig(**IDEAL, backend=backend, bound_force=1000.0, bound_displacement=0.002))
    states, ns, g_ps = coordinator_inputs(1)
    unconstrained = ClosedFormCoordinator(cfg).step(*states, ns, g_ps)
    assert np.abs(unconstrained[1]).max() > 1000.0          # the force bound must bind
    mpc = RegulationMPC(cfg)
    u_ps, u_ns = mpc.step(*states, ns, g_ps)
    assert mpc.last_status == "solved"
    assert np.all(np.abs(u_ns) <= 1000.0 * (1 + 1e-9))
    assert np.all(np.abs(u_ps[:3]) <= 0.002 * (1 + 1e-9))
    assert np.all(np.abs(mpc.solution) <= 1 + 1e-9)


def test_backends_agree_with_active_bounds(coordinator_inputs):
    cfg = dict(**IDEAL, bound_force=1000.0, bound_displacement=0.002)
    states, ns, g_ps = coordinator_inputs(2)
    out = {}
    for b in ("daqp", "osqp"):
        mpc = RegulationMPC(regulation_params(ControllerConfig(**cfg, backend=b)))
        out[b] = [x.copy() for x in mpc.step(*states, ns, g_ps)]
    np.testing.assert_allclose(out["osqp"][0], out["daqp"][0], atol=1e-6 * 0.002)
    np.testing.assert_allclose(out["osqp"][1], out["daqp"][1], atol=1e-6 * 1000.0)


class FailingBackend:
    name = "failing"

    def setup(self, H, g, lb, ub):
        pass

    def solve(self, H, g, lb, ub):
        return np.full(g.shape, np.nan), QPStatus.MAX_ITER


def test_a_failed_solve_falls_back_to_the_clipped_closed_form(coordinator_inputs):
    cfg = regulation_params(ControllerConfig(**IDEAL, backend="daqp", bound_force=1000.0))
    states, ns, g_ps = coordinator_inputs(3)
    mpc = RegulationMPC(cfg, backend=FailingBackend())
    u_ps, u_ns = mpc.step(*states, ns, g_ps)
    assert mpc.solver_failures == 1
    assert "max_iter" in mpc.last_status and "closed form" in mpc.last_status
    assert np.all(np.isfinite(u_ps)) and np.all(np.abs(u_ns) <= 1000.0 * (1 + 1e-12))
    mpc.reset()
    assert mpc.solver_failures == 0


# --- closed loop on a toy coupled linear plant -------------------------------------------

CORNERS = np.array([[0.5, 0.55, 0.0], [-0.5, 0.55, 0.0], [-0.5, -0.55, 0.0], [0.5, -0.55, 0.0]])
SUPPORT = np.array([0.0, 0.0, 0.91])         # O above the top face, docs/design.md §4
K_CORD, TAU_PLANT = 1.0e4, 0.045             # N/m per cord, s (docs/design.md §4, assumed)


def cord_jacobian() -> np.ndarray:
    """J = -dl/dq (4, 6) at q = 0 by central differences of the exact cord lengths."""
    def lengths(q):
        phi, th, psi = q[3:]
        rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
        ry = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
        rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
        p = q[:3] + CORNERS @ (rz @ ry @ rx).T
        return np.linalg.norm(SUPPORT - p, axis=1)
    e = 1e-6
    return -np.array([(lengths(e * d) - lengths(-e * d)) / (2 * e) for d in np.eye(6)]).T


def run_toy_loop(config, steps: int = 1600) -> dict[str, float]:
    """Lag TS (tau 45 ms) + linear cords as the PS; a linear 6-DOF NS; pulse loads of eq. (5).

    Returns J2 (%) on q and J3 (%) on the dynamic part of lam (eqs (37)-(38)).
    """
    j0 = cord_jacobian()
    f0 = 550 * 9.81 / 4 / (0.91 / np.linalg.norm(SUPPORT - CORNERS[0]))  # eq. (8): balances m g
    m = np.diag([550.0, 550.0, 550.0, 68.8, 57.3, 101.6])
    m[0, 4] = m[4, 0] = 550 * 0.25           # top-face coordinates couple x and pitch (h = 0.5 m)
    m[1, 3] = m[3, 1] = -550 * 0.25
    k0 = np.diag([3e3, 3e3, 0.0, 3e2, 3e2, 800.0])   # pendulum-like + k_psi (paper eq. (5))
    c0 = np.diag([300.0, 300.0, 300.0, 30.0, 30.0, 30.0])   # c_t, c_r (paper eq. (5))
    bias = j0.T @ np.full(4, f0)
    g_true = K_CORD * j0
    g_model = config.stiffness_scale * g_true

    def load(t):
        gamma = np.exp(-0.5 * ((t - 0.25) / 0.06) ** 2)
        return np.array([300.0, 150.0, 0, 0, 0, 0]) * gamma

    def acc(q, qd, lam, t):
        return -np.linalg.solve(m, k0 @ q + c0 @ qd + bias + j0.T @ lam - load(t))

    coord = make_coordinator(regulation_params(config))
    coord.reset()
    q_ps, qd_ps = np.zeros(6), np.zeros(6)
    q_ns, qd_ns, lam_ns = np.zeros(6), np.zeros(6), np.full(4, -f0)
    e1 = np.exp(-DT / TAU_PLANT)
    log = np.zeros((steps, 3, 6))
    for i in range(steps):
        t = i * DT
        lam_ps = f0 - g_true @ q_ps
        f = k0 @ q_ns + c0 @ qd_ns + bias - load(t)
        u_ps, u_ns = coord.step(q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns,
                                NSTerms(m, f, j0, k0, c0), g_model)
        log[i, 0], log[i, 1] = q_ns, q_ps
        log[i, 2, :4] = lam_ns + lam_ps
        log[i, 2, 4] = np.linalg.norm(lam_ns + f0)
        # PS: first-order lag, exact over DT with the command held
        q_ps = u_ps + (q_ps - u_ps) * e1
        qd_ps = (u_ps - q_ps) / TAU_PLANT
        # NS: Heun, lam linear from lam_ns to u_ns (eq. (32))
        k1q, k1v = qd_ns, acc(q_ns, qd_ns, lam_ns, t)
        k2q, k2v = qd_ns + DT * k1v, acc(q_ns + DT * k1q, qd_ns + DT * k1v, u_ns, t + DT)
        q_ns, qd_ns = q_ns + 0.5 * DT * (k1q + k2q), qd_ns + 0.5 * DT * (k1v + k2v)
        lam_ns = u_ns.copy()
    j2 = 100 * np.linalg.norm(log[:, 0] - log[:, 1]) / np.linalg.norm(log[:, 0])
    j3 = 100 * np.linalg.norm(log[:, 2, :4]) / np.linalg.norm(log[:, 2, 4])
    return {"J2": j2, "J3_dynamic": j3, "peak": float(np.abs(log[:, 0, :3]).max())}


CASES = {  # paper Table 3: baseline, k_model = k/2, 2k, tau_model = tau/2, 2 tau
    "baseline": dict(),
    "k_half": dict(stiffness_scale=0.5),
    "k_double": dict(stiffness_scale=2.0),
    "tau_half": dict(tau_model=0.5 * TAU_PLANT),
    "tau_double": dict(tau_model=2.0 * TAU_PLANT),
}
#: N = 4 at n = 1 (the exact-sampling regime of Sec. 4.1), W = I, Q = 1e6 on q and lam.
#: weight_velocity = 0: the velocity residual of a first-order lag is fixed by the same
#: input as its position, and weighting m/s like m makes the optimizer trade position for
#: velocity (J2 ~ 0.6 % at baseline, ~50 % with tau_model = tau/2 on this toy).
TOY = dict(horizon=4, prediction_steps=1, ts_model="lag", weight_increment=1.0,
           weight_velocity=0.0, tau_model=TAU_PLANT)


@pytest.mark.parametrize("case", list(CASES))
def test_mismatched_model_still_coordinates_the_toy_plant(case):
    """Paper Table 3 reports J2 <= 2.3 % and J3 <= 0.02 % for these mismatches on its plant.
    On this toy (measured: J2 0.16-0.24 %, J3_dynamic 0-0.5 %) we require J2 < 1 % and
    J3_dynamic < 2 %: a diverging or drifting coordinator exceeds both by orders of magnitude."""
    out = run_toy_loop(ControllerConfig(**{**TOY, **CASES[case]}))
    assert out["peak"] > 1e-2        # the pulse really moves the NS (~3 cm)
    assert out["J2"] < 1.0 and out["J3_dynamic"] < 2.0, out


def test_paper_weights_stay_bounded_under_tau_mismatch():
    """With Q = 1e6 I (velocity weighted too) the loop stays bounded and force-coordinated."""
    out = run_toy_loop(ControllerConfig(**{**TOY, "weight_velocity": 1.0, "tau_model": 0.5 * TAU_PLANT}),
                       steps=1200)
    assert out["peak"] < 0.1 and out["J3_dynamic"] < 2.0, out
