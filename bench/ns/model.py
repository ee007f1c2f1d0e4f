"""The numerical substructure: the generated Kane model, its loads and its fixed-step integrator.

State x = [q (6), qd (6)]. The NS is driven by its interface force lam_ns (4,) with the
paper's sign (eq. (14)): ``M qdd + f + J^T lam_ns = 0``. Over one control step the interface
force moves linearly from lam_ns(t_i) to u_ns (eq. (32): lam_{i+1} = u_i), which is what the
RK2 prediction of eqs (33)-(34) assumes; RK4 is available for reference runs.

The kernels allocate nothing: the mass matrix is factorized in place (Cholesky, M is
symmetric positive definite) into a (6, 6) scratch ``chol`` the caller passes (optional: one
is allocated per call when it is omitted, for tests and one-off calls).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bench.config import DT, NSConfig, Scenario
from bench.ns import generated as gen
from bench.ns import loads
from bench.ns.kane import CORD_PARAMETERS, NS_PARAMETERS
from bench.ns.loads import external_load
from controllers.linalg import cholesky_inplace, cholesky_solve_vec


def ns_parameters(cfg: NSConfig) -> np.ndarray:
    """Parameter vector ``p`` of the generated NS code, in the order of NS_PARAMETERS."""
    names = {"mass": cfg.mass, "gravity": cfg.gravity,
             "damping_translational": cfg.damping_translational,
             "damping_rotational": cfg.damping_rotational, "yaw_stiffness": cfg.yaw_stiffness,
             "width": cfg.width, "depth": cfg.depth, "height": cfg.height,
             "support_height": cfg.support_height}
    return np.array([names[n] for n in NS_PARAMETERS], dtype=float)


def cord_parameters(scenario: Scenario, stiffness: float) -> np.ndarray:
    """Parameter vector ``pc`` of the generated cord code for cords of ``stiffness`` (N/m)."""
    ns = scenario.ns
    names = {"width": ns.width, "depth": ns.depth, "support_height": ns.support_height,
             "stiffness": stiffness, "pretension": scenario.pretension,
             "rest_length": scenario.cord_rest_length}
    return np.array([names[n] for n in CORD_PARAMETERS], dtype=float)


def load_parameters(source: Scenario | NSConfig) -> np.ndarray:
    """The load vector ``lp`` of :func:`bench.ns.loads.external_load`: of a whole scenario (every
    ``ns.load_kind``), or of an NSConfig alone (the paper's pulse, eq. (5))."""
    if isinstance(source, Scenario):
        return loads.load_vector(source)
    if source.load_kind != "pulse":
        raise ValueError("a load other than the pulse needs the whole scenario (its duration "
                         "and seed): pass the Scenario")
    return loads.pulse_vector(source)


@njit(cache=True, nogil=True)
def acceleration(p, q, u, lam, fx, fy, M, f, J, out, chol=None):
    """qdd (6,) from eq. (14): M qdd = -(f + J^T lam), solved numerically (Cholesky of M in
    the scratch ``chol`` (6, 6); raises ArithmeticError if M is not positive definite)."""
    if chol is None:
        chol = np.empty((6, 6))
    gen.ns_terms(p, q, u, fx, fy, M, f, J)
    n = out.shape[0]
    for i in range(n):
        v = f[i]
        for c in range(lam.shape[0]):
            v += J[c, i] * lam[c]
        out[i] = -v
        for j in range(i + 1):
            chol[i, j] = M[i, j]
    if not cholesky_inplace(chol):
        raise ArithmeticError("NS mass matrix is not positive definite")
    cholesky_solve_vec(chol, out)


@njit(cache=True, nogil=True)
def _derivative(p, x, lam, fx, fy, M, f, J, out, chol):
    for i in range(6):
        out[i] = x[6 + i]
    acceleration(p, x[:6], x[6:], lam, fx, fy, M, f, J, out[6:], chol)


@njit(cache=True, nogil=True)
def step_rk2(p, lp, x, lam0, lam1, t0, dt, M, f, J, k1, k2, xt, chol=None):
    """Heun's RK2 over [t0, t0 + dt], lam from lam0 to lam1; x updated in place (eqs (33)-(34))."""
    if chol is None:
        chol = np.empty((6, 6))
    fx, fy = external_load(lp, t0)
    _derivative(p, x, lam0, fx, fy, M, f, J, k1, chol)
    for i in range(12):
        xt[i] = x[i] + dt * k1[i]
    fx, fy = external_load(lp, t0 + dt)
    _derivative(p, xt, lam1, fx, fy, M, f, J, k2, chol)
    for i in range(12):
        x[i] += 0.5 * dt * (k1[i] + k2[i])


@njit(cache=True, nogil=True)
def rk4_trial(x, k, h, out):
    """out = x + h k: the state at which classical RK4 evaluates its next stage."""
    for i in range(x.shape[0]):
        out[i] = x[i] + h * k[i]


@njit(cache=True, nogil=True)
def rk4_update(x, dt, k1, k2, k3, k4):
    """x += dt/6 (k1 + 2 k2 + 2 k3 + k4), in place: the weights of classical RK4, the one
    combination of the NS's RK4 and both reference systems (bench/ns/reference.py)."""
    sixth = dt / 6.0
    for i in range(x.shape[0]):
        x[i] += sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, nogil=True)
def step_rk4(p, lp, x, lam0, lam1, t0, dt, M, f, J, k1, k2, k3, k4, xt, chol, lam_mid):
    """Classical RK4 over [t0, t0 + dt], lam linear from lam0 to lam1; x updated in place.

    ``k1`` .. ``k4`` (12,) hold the stages, ``xt`` (12,) the trial state; ``chol`` (6, 6) and
    ``lam_mid`` (4,) are scratch.
    """
    for i in range(lam0.shape[0]):
        lam_mid[i] = 0.5 * (lam0[i] + lam1[i])
    half = 0.5 * dt
    fx, fy = external_load(lp, t0)
    _derivative(p, x, lam0, fx, fy, M, f, J, k1, chol)
    rk4_trial(x, k1, half, xt)
    fx, fy = external_load(lp, t0 + half)
    _derivative(p, xt, lam_mid, fx, fy, M, f, J, k2, chol)
    rk4_trial(x, k2, half, xt)
    _derivative(p, xt, lam_mid, fx, fy, M, f, J, k3, chol)
    rk4_trial(x, k3, dt, xt)
    fx, fy = external_load(lp, t0 + dt)
    _derivative(p, xt, lam1, fx, fy, M, f, J, k4, chol)
    rk4_update(x, dt, k1, k2, k3, k4)


@njit(cache=True, nogil=True)
def prediction_terms(p, lp, q, u, lam, t, M, f, J, K, C, a, chol=None):
    """Everything the NS prediction model (eqs (33)-(35)) needs at the current state.

    Fills M (6,6), f (6,), J (4,6), the current acceleration a (6,), K (6,6) and C (6,6);
    ``chol`` (6, 6) is scratch.
    """
    if chol is None:
        chol = np.empty((6, 6))
    fx, fy = external_load(lp, t)
    acceleration(p, q, u, lam, fx, fy, M, f, J, a, chol)
    gen.ns_linear(p, q, u, fx, fy, a, lam, K, C)


class NumericalSubstructure:
    """The 6-DOF NS box in its own fixed-step integrator at the control period DT.

    Attributes updated in place: ``x`` (12,) = [q, qd], views ``q`` and ``qd``, ``lam`` (4,)
    the current interface force (paper sign), and the prediction terms ``M``, ``f``, ``J``,
    ``K``, ``C``, ``a`` after :meth:`linearize`. Scratch of the integrators, public because
    the loop's compiled step works on the same arrays (bench/loop/kernels.py): ``k1`` ..
    ``k4``, ``xt`` (12,), ``lam_mid`` (4,), ``chol`` (6, 6).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.p = ns_parameters(scenario.ns)
        self.lp = load_parameters(scenario)
        self.integrator = scenario.ns.integrator
        self.x = np.zeros(12)
        self.q = self.x[:6]
        self.qd = self.x[6:]
        self.lam = np.zeros(4)
        self.M = np.zeros((6, 6))
        self.f = np.zeros(6)
        self.J = np.zeros((4, 6))
        self.K = np.zeros((6, 6))
        self.C = np.zeros((6, 6))
        self.a = np.zeros(6)
        self.k1 = np.zeros(12)
        self.k2 = np.zeros(12)
        self.k3 = np.zeros(12)
        self.k4 = np.zeros(12)
        self.xt = np.zeros(12)
        self.lam_mid = np.zeros(4)
        self.chol = np.zeros((6, 6))
        self._initial_lam = -np.full(4, scenario.pretension)

    def reset(self) -> None:
        """At rest at q = 0 with the interface force that balances gravity (-f0 per cord)."""
        self.x[:] = 0.0
        self.lam[:] = self._initial_lam

    def step(self, k: int, u_ns: np.ndarray) -> None:
        """Advance from t_k to t_{k+1}, interface force from ``lam`` to ``u_ns`` (4,)."""
        if self.integrator == "rk4":
            step_rk4(self.p, self.lp, self.x, self.lam, u_ns, k * DT, DT, self.M, self.f,
                     self.J, self.k1, self.k2, self.k3, self.k4, self.xt, self.chol, self.lam_mid)
        else:
            step_rk2(self.p, self.lp, self.x, self.lam, u_ns, k * DT, DT, self.M, self.f,
                     self.J, self.k1, self.k2, self.xt, self.chol)
        self.lam[:] = u_ns

    def linearize(self, k: int) -> None:
        """Fill M, f, J, a, K, C at the current state and time t_k (eqs (33)-(35))."""
        prediction_terms(self.p, self.lp, self.q, self.qd, self.lam, k * DT,
                         self.M, self.f, self.J, self.K, self.C, self.a, self.chol)
