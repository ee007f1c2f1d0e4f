"""The monolithic (emulated) system: the NS box hanging from linear-elastic links.

The specimen is any layout of n links (``scenario.links``; the paper's four cords by default),
each linear-elastic with the stiffness, pretension and rest length of its link (the predictive
model of bench/ps/model.py with stiffness scale 1).
Nonlinear: M qdd + f(q, qd, F(t)) + J(q)^T lam = 0 with lam = -tension(q) (eqs (8), (14), (18)).
Linearized about q = 0, qd = 0: M0 qdd + C0 qd + K0 q + (f(0, 0, F(t)) + J0^T lam0) = 0 with
K0 = d f/dq (0) + K_ps(0) (K_ns at a = 0, lam = 0: the cords' geometric stiffness is in K_ps),
C0 = C_ns(0), lam0 = -f0. These are the curves the paper
compares against (Fig. 7) and the `reference` / `reference-linear` scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from bench.config import DT, Scenario
from bench.ns.model import (acceleration, cord_link_parameters, cord_parameters, cord_state,
                            cord_terms, external_load, layout_parameters, linear_terms,
                            load_parameters, ns_parameters, rk4_trial, rk4_update, terms)


@njit(cache=True, nogil=True)
def _monolithic_derivative(p, pl, pc, pcl, lp, x, t, M, f, J, Jc, T, lam, chol, out):
    """xdot (12,) of the monolithic system: the NS (eq. (14)) with lam = -tension(q) (n,) of the
    links; pl (m, 6) the NS's link table, pc (6,) and pcl (m, 9) the links' (m = 0: the paper's
    four cords); M, f, J (n,6), Jc (n,6), T (n,), lam (n,), chol scratch."""
    fx, fy = external_load(lp, t)
    cord_state(pc, pcl, x[:6], Jc, T)
    for i in range(T.shape[0]):
        lam[i] = -T[i]
    for i in range(6):
        out[i] = x[6 + i]
    acceleration(p, pl, x[:6], x[6:], lam, fx, fy, M, f, J, out[6:], chol)


@njit(cache=True, nogil=True)
def simulate_nonlinear(p, pl, pc, pcl, lp, steps, dt, q_out, qd_out, lam_out):
    """RK4 at dt; row k of the outputs q_out, qd_out (steps, 6) and lam_out (steps, n) is the
    state at t = k dt; lam_out = -tension (the link tables as for _monolithic_derivative)."""
    n = lam_out.shape[1]
    x = np.zeros(12)
    M = np.zeros((6, 6))
    f = np.zeros(6)
    J = np.zeros((n, 6))
    Jc = np.zeros((n, 6))
    T = np.zeros(n)
    lam = np.zeros(n)
    chol = np.zeros((6, 6))
    k1 = np.zeros(12)
    k2 = np.zeros(12)
    k3 = np.zeros(12)
    k4 = np.zeros(12)
    xt = np.zeros(12)
    half = 0.5 * dt
    for k in range(steps):
        t = k * dt
        q_out[k] = x[:6]
        qd_out[k] = x[6:]
        cord_state(pc, pcl, x[:6], Jc, T)
        lam_out[k] = -T
        _monolithic_derivative(p, pl, pc, pcl, lp, x, t, M, f, J, Jc, T, lam, chol, k1)
        rk4_trial(x, k1, half, xt)
        _monolithic_derivative(p, pl, pc, pcl, lp, xt, t + half, M, f, J, Jc, T, lam, chol, k2)
        rk4_trial(x, k2, half, xt)
        _monolithic_derivative(p, pl, pc, pcl, lp, xt, t + half, M, f, J, Jc, T, lam, chol, k3)
        rk4_trial(x, k3, dt, xt)
        _monolithic_derivative(p, pl, pc, pcl, lp, xt, t + dt, M, f, J, Jc, T, lam, chol, k4)
        rk4_update(x, dt, k1, k2, k3, k4)


@dataclass(frozen=True)
class LinearModel:
    """M0 qdd + C0 qd + K0 q + r0 + B_load [f_x, f_y] = 0 about q = 0 (shapes (6,6), (6,), (6,2))."""

    M0: np.ndarray
    C0: np.ndarray
    K0: np.ndarray
    r0: np.ndarray
    B_load: np.ndarray

    def modal_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies (Hz), ascending, of M0 qdd + K0 q = 0."""
        eig = np.linalg.eigvals(np.linalg.solve(self.M0, self.K0))
        return np.sort(np.sqrt(np.abs(eig.real))) / (2 * np.pi)

    def state_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First-order form xd = A x + B [f_x, f_y] + c (x = [q, qd])."""
        Minv = np.linalg.inv(self.M0)
        A = np.block([[np.zeros((6, 6)), np.eye(6)], [-Minv @ self.K0, -Minv @ self.C0]])
        B = np.vstack([np.zeros((6, 2)), -Minv @ self.B_load])
        c = np.concatenate([np.zeros(6), -Minv @ self.r0])
        return A, B, c


def monolithic_parameters(scenario: Scenario) -> tuple[np.ndarray, ...]:
    """(p, pl, pc, pcl) of the monolithic system: the NS's parameters and link table, and the
    links' as linear-elastic cords of the specimen's own stiffness (the plant's)."""
    stiffness = scenario.links.stiffness
    return (ns_parameters(scenario.ns), layout_parameters(scenario.links),
            cord_parameters(scenario, stiffness), cord_link_parameters(scenario, stiffness))


def _cord_terms_at_rest(scenario: Scenario, pc, pcl):
    n = scenario.links.n
    Jc, T, D, Kc = np.zeros((n, 6)), np.zeros(n), np.zeros((n, 6)), np.zeros((6, 6))
    cord_terms(pc, pcl, np.zeros(6), Jc, T, D, Kc)
    return Jc, T, D, Kc


def linearize(scenario: Scenario) -> LinearModel:
    """The monolithic system linearized about the rest pose q = 0 (predictive stiffness = plant)."""
    p, pl, pc, pcl = monolithic_parameters(scenario)
    n = scenario.links.n
    z6 = np.zeros(6)
    M, f, J = np.zeros((6, 6)), np.zeros(6), np.zeros((n, 6))
    K, C = np.zeros((6, 6)), np.zeros((6, 6))
    _, T, _, Kc = _cord_terms_at_rest(scenario, pc, pcl)
    lam0 = -T.copy()
    linear_terms(p, pl, z6, z6, 0.0, 0.0, z6, np.zeros(n), K, C)
    terms(p, pl, z6, z6, 0.0, 0.0, M, f, J)
    r0 = f + J.T @ lam0
    B_load = np.zeros((6, 2))
    f_unit = np.zeros(6)
    for column in range(2):  # f is affine in (f_x, f_y): one evaluation per load is exact
        loads = [0.0, 0.0]
        loads[column] = 1.0
        terms(p, pl, z6, z6, loads[0], loads[1], M, f_unit, J)
        B_load[:, column] = f_unit - f
    return LinearModel(M0=M.copy(), C0=C.copy(), K0=K + Kc, r0=r0, B_load=B_load)


def simulate_linear(scenario: Scenario, steps: int) -> dict[str, np.ndarray]:
    """RK4 of the linearized monolithic system; same outputs as :func:`simulate`."""
    model = linearize(scenario)
    A, B, c = model.state_matrices()
    lp = load_parameters(scenario)
    _, _, pc, pcl = monolithic_parameters(scenario)
    x = np.zeros(12)
    out_q = np.zeros((steps, 6))
    out_qd = np.zeros((steps, 6))

    def rhs(x, t):
        fx, fy = external_load(lp, t)
        return A @ x + B @ np.array([fx, fy]) + c

    xt = np.zeros(12)
    half = 0.5 * DT
    for k in range(steps):
        t = k * DT
        out_q[k] = x[:6]
        out_qd[k] = x[6:]
        k1 = rhs(x, t)
        rk4_trial(x, k1, half, xt)
        k2 = rhs(xt, t + half)
        rk4_trial(x, k2, half, xt)
        k3 = rhs(xt, t + half)
        rk4_trial(x, k3, DT, xt)
        k4 = rhs(xt, t + DT)
        rk4_update(x, DT, k1, k2, k3, k4)
    # Linearized interface force: lam = -(f0 - D0 q), D0 = d tension / dq at q = 0.
    _, T, D, _ = _cord_terms_at_rest(scenario, pc, pcl)
    lam = -(T[None, :] + out_q @ D.T)
    return {"t": np.arange(steps) * DT, "q": out_q, "qd": out_qd, "lam": lam}


def simulate(scenario: Scenario, steps: int | None = None, linear: bool = False) -> dict[str, np.ndarray]:
    """Monolithic reference motion: t (T,), q (T,6), qd (T,6), lam (T,n) = -tension (paper
    sign), n the specimen's links."""
    steps = scenario.steps if steps is None else steps
    if linear:
        return simulate_linear(scenario, steps)
    p, pl, pc, pcl = monolithic_parameters(scenario)
    lp = load_parameters(scenario)
    q = np.zeros((steps, 6))
    qd = np.zeros((steps, 6))
    lam = np.zeros((steps, scenario.links.n))
    simulate_nonlinear(p, pl, pc, pcl, lp, steps, DT, q, qd, lam)
    return {"t": np.arange(steps) * DT, "q": q, "qd": qd, "lam": lam}
