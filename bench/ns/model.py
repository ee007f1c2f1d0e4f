"""The numerical substructure: the generated Kane model, its loads and its fixed-step integrator.

State x = [q (6), qd (6)]. The NS is driven by its interface force lam_ns (n,), one entry per
link of the specimen, with the paper's sign (eq. (14)): ``M qdd + f + J^T lam_ns = 0``, J
(n, 6). Over one control step the interface force moves linearly from lam_ns(t_i) to u_ns
(eq. (32): lam_{i+1} = u_i), which is what the RK2 prediction of eqs (33)-(34) assumes; RK4 is
available for reference runs.

The layout. Every kernel takes the link table ``pl`` of :func:`layout_parameters` (rows
[anchor, fixed_ns], :data:`bench.ns.kane.LINK_PARAMETERS`; m rows below). An empty table (m = 0)
selects the generated code of the paper's four cords (``ns_terms``, ``ns_linear``); a table
of n >= 1 rows the rigid body (``ns_rigid``, ``ns_rigid_linear``) plus a loop over the links
(``links_jacobian``, ``links_linear``). Both are the same derivation (bench/ns/kane.py); the
paper's path keeps its results to the last bit. The predictive cords follow the same rule with
their table ``pcl`` (m, 9) of :func:`cord_link_parameters` (:func:`cord_state`,
:func:`cord_terms`).

The kernels allocate nothing: the mass matrix is factorized in place (Cholesky, M is
symmetric positive definite) into a (6, 6) scratch ``chol`` the caller passes (optional: one
is allocated per call when it is omitted, for tests and one-off calls).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bench.config import DT, NSConfig, Scenario
from bench.ns import generated as gen
from bench.ns import loads
from bench.ns.kane import CORD_LINK_PARAMETERS, CORD_PARAMETERS, LINK_PARAMETERS, NS_PARAMETERS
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


def layout_parameters(links) -> np.ndarray:
    """The link table ``pl`` (n, 6) of the NS kernels of a resolved specimen
    (:class:`bench.rig.Specimen`, ``Scenario.links``): row i = [anchor (3), fixed_ns (3)] of link
    i in metres (LINK_PARAMETERS); no rows, (0, 6), for the paper's layout (its generated
    code)."""
    if links.paper_layout:
        return np.zeros((0, len(LINK_PARAMETERS)))
    return np.ascontiguousarray(np.hstack([links.anchors, links.fixed_ns]), dtype=float)


def _link_stiffness(scenario: Scenario, stiffness) -> np.ndarray:
    """Per-link stiffness (n,) N/m of a float (every link) or an (n,) array."""
    n = scenario.links.n
    values = np.asarray(stiffness, dtype=float)
    if values.ndim == 0:
        return np.full(n, float(values))
    if values.shape != (n,):
        raise ValueError(f"stiffness: one value or one per link ({n}), got shape {values.shape}")
    return values


def cord_parameters(scenario: Scenario, stiffness) -> np.ndarray:
    """Parameter vector ``pc`` (6,) of the paper's generated cord code (CORD_PARAMETERS), for
    cords of ``stiffness`` N/m (a float, or (n,) per link, then all equal for the paper's
    layout). For any other layout only its geometry (width, depth, support_height) is kept and
    the per-link entries are NaN: :func:`cord_link_parameters` holds them."""
    ns = scenario.ns
    links = scenario.links
    if links.paper_layout:
        k = _link_stiffness(scenario, stiffness)
        if np.any(k != k[0]):
            raise ValueError("the paper's layout has one cord stiffness; got several")
        values = {"stiffness": float(k[0]), "pretension": scenario.pretension,
                  "rest_length": scenario.cord_rest_length}
    else:
        values = {"stiffness": math.nan, "pretension": math.nan, "rest_length": math.nan}
    names = {"width": ns.width, "depth": ns.depth, "support_height": ns.support_height,
             **values}
    return np.array([names[n] for n in CORD_PARAMETERS], dtype=float)


def cord_link_parameters(scenario: Scenario, stiffness) -> np.ndarray:
    """The link table ``pcl`` (n, 9) of the predictive linear links (CORD_LINK_PARAMETERS):
    row i = [anchor (3), fixed_ns (3), k_i, f0_i, l0_i] (m, N/m, N, m) with k_i of
    ``stiffness`` (a float or (n,) N/m), f0_i = links.pretension and l0_i = links.rest_length;
    no rows, (0, 9), for the paper's layout (its generated code and :func:`cord_parameters`)."""
    links = scenario.links
    if links.paper_layout:
        return np.zeros((0, len(CORD_LINK_PARAMETERS)))
    k = _link_stiffness(scenario, stiffness)
    return np.ascontiguousarray(np.column_stack(
        [links.anchors, links.fixed_ns, k, links.pretension, links.rest_length]), dtype=float)


#: Columns of the link stiffness k and pretension f0 in a row of the cord link table ``pcl``.
LINK_STIFFNESS = CORD_LINK_PARAMETERS.index("stiffness")
LINK_PRETENSION = CORD_LINK_PARAMETERS.index("pretension")
#: Indices of the cord stiffness k and pretension f0 in the paper's cord parameter vector ``pc``.
CORD_STIFFNESS = CORD_PARAMETERS.index("stiffness")
CORD_PRETENSION = CORD_PARAMETERS.index("pretension")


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
def terms(p, pl, q, u, fx, fy, M, f, J):
    """M (6,6), f (6,) and J (n,6) of eq. (14) at (q, u) under loads fx, fy (N), for the link
    table pl (m, 6) (m = 0: the paper's four cords)."""
    if pl.shape[0] == 0:
        gen.ns_terms(p, q, u, fx, fy, M, f, J)
    else:
        gen.ns_rigid(p, q, u, fx, fy, M, f)
        gen.links_jacobian(p, pl, q, J)


@njit(cache=True, nogil=True)
def linear_terms(p, pl, q, u, fx, fy, a, lam, K, C):
    """K = d(M a + f + J^T lam)/dq (6,6) and C = df/du (6,6) (eqs (33)-(35)) for the link
    table pl (m, 6) and the interface forces lam (n,) (m = 0: the paper's four cords)."""
    if pl.shape[0] == 0:
        gen.ns_linear(p, q, u, fx, fy, a, lam, K, C)
    else:
        gen.ns_rigid_linear(p, q, u, fx, fy, a, K, C)
        gen.links_linear(p, pl, q, lam, K)


@njit(cache=True, nogil=True)
def cord_state(pc, pcl, q, J, tension):
    """Predictive linear cords at pose q (6,): J (n,6) and tensions k delta + f0 (n,) N, of the
    paper's vector pc (6,) when the link table pcl (m, 9) is empty, else of pcl's links."""
    if pcl.shape[0] == 0:
        gen.cord_state(pc, q, J, tension)
    else:
        gen.cord_links_state(pc, pcl, q, J, tension)


@njit(cache=True, nogil=True)
def cord_terms(pc, pcl, q, J, tension, D, K):
    """Predictive linear cords at q: J (n,6), tension (n,) N, D = d tension/dq (n,6) and
    K_ps = -d(J^T tension)/dq (6,6) N/m; the paper's pc (6,) when pcl (m, 9) is empty."""
    if pcl.shape[0] == 0:
        gen.cord_terms(pc, q, J, tension, D, K)
    else:
        K[:, :] = 0.0
        gen.cord_links_terms(pc, pcl, q, J, tension, D, K)


@njit(cache=True, nogil=True)
def acceleration(p, pl, q, u, lam, fx, fy, M, f, J, out, chol=None):
    """qdd (6,) from eq. (14): M qdd = -(f + J^T lam), solved numerically (Cholesky of M in
    the scratch ``chol`` (6, 6); raises ArithmeticError if M is not positive definite).
    ``pl`` (m, 6) is the link table (:func:`layout_parameters`), lam (n,) the interface force,
    J (n, 6) filled on the way."""
    if chol is None:
        chol = np.empty((6, 6))
    terms(p, pl, q, u, fx, fy, M, f, J)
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
def _derivative(p, pl, x, lam, fx, fy, M, f, J, out, chol):
    for i in range(6):
        out[i] = x[6 + i]
    acceleration(p, pl, x[:6], x[6:], lam, fx, fy, M, f, J, out[6:], chol)


@njit(cache=True, nogil=True)
def step_rk2(p, pl, lp, x, lam0, lam1, t0, dt, M, f, J, k1, k2, xt, chol=None):
    """Heun's RK2 over [t0, t0 + dt], lam from lam0 to lam1 (n,); x updated in place (eqs
    (33)-(34)); pl (m, 6) the link table."""
    if chol is None:
        chol = np.empty((6, 6))
    fx, fy = external_load(lp, t0)
    _derivative(p, pl, x, lam0, fx, fy, M, f, J, k1, chol)
    for i in range(12):
        xt[i] = x[i] + dt * k1[i]
    fx, fy = external_load(lp, t0 + dt)
    _derivative(p, pl, xt, lam1, fx, fy, M, f, J, k2, chol)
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
def step_rk4(p, pl, lp, x, lam0, lam1, t0, dt, M, f, J, k1, k2, k3, k4, xt, chol, lam_mid):
    """Classical RK4 over [t0, t0 + dt], lam linear from lam0 to lam1 (n,); x updated in place.

    ``pl`` (m, 6) is the link table; ``k1`` .. ``k4`` (12,) hold the stages, ``xt`` (12,) the
    trial state; ``chol`` (6, 6) and ``lam_mid`` (n,) are scratch.
    """
    for i in range(lam0.shape[0]):
        lam_mid[i] = 0.5 * (lam0[i] + lam1[i])
    half = 0.5 * dt
    fx, fy = external_load(lp, t0)
    _derivative(p, pl, x, lam0, fx, fy, M, f, J, k1, chol)
    rk4_trial(x, k1, half, xt)
    fx, fy = external_load(lp, t0 + half)
    _derivative(p, pl, xt, lam_mid, fx, fy, M, f, J, k2, chol)
    rk4_trial(x, k2, half, xt)
    _derivative(p, pl, xt, lam_mid, fx, fy, M, f, J, k3, chol)
    rk4_trial(x, k3, dt, xt)
    fx, fy = external_load(lp, t0 + dt)
    _derivative(p, pl, xt, lam1, fx, fy, M, f, J, k4, chol)
    rk4_update(x, dt, k1, k2, k3, k4)


@njit(cache=True, nogil=True)
def prediction_terms(p, pl, lp, q, u, lam, t, M, f, J, K, C, a, chol=None):
    """Everything the NS prediction model (eqs (33)-(35)) needs at the current state.

    Fills M (6,6), f (6,), J (n,6), the current acceleration a (6,), K (6,6) and C (6,6) for
    the link table pl (m, 6) and the interface force lam (n,); ``chol`` (6, 6) is scratch.
    """
    if chol is None:
        chol = np.empty((6, 6))
    fx, fy = external_load(lp, t)
    acceleration(p, pl, q, u, lam, fx, fy, M, f, J, a, chol)
    linear_terms(p, pl, q, u, fx, fy, a, lam, K, C)


class NumericalSubstructure:
    """The 6-DOF NS box in its own fixed-step integrator at the control period DT.

    Sized from the specimen's n links (``scenario.links``). Attributes updated in place: ``x``
    (12,) = [q, qd], views ``q`` and ``qd``, ``lam`` (n,) the current interface force (paper
    sign), and the prediction terms ``M``, ``f``, ``J`` (n, 6), ``K``, ``C``, ``a`` after
    :meth:`linearize`. ``p`` (9,) and ``pl`` (m, 6) are the parameters and the link table of
    the kernels (m = 0 for the paper's layout), ``lp`` the load vector. Scratch of the
    integrators, public because the loop's compiled step works on the same arrays
    (bench/loop/kernels.py): ``k1`` .. ``k4``, ``xt`` (12,), ``lam_mid`` (n,), ``chol`` (6, 6).
    """

    def __init__(self, scenario: Scenario) -> None:
        links = scenario.links
        n = links.n
        self.p = ns_parameters(scenario.ns)
        self.pl = layout_parameters(links)
        self.lp = load_parameters(scenario)
        self.integrator = scenario.ns.integrator
        self.x = np.zeros(12)
        self.q = self.x[:6]
        self.qd = self.x[6:]
        self.lam = np.zeros(n)
        self.M = np.zeros((6, 6))
        self.f = np.zeros(6)
        self.J = np.zeros((n, 6))
        self.K = np.zeros((6, 6))
        self.C = np.zeros((6, 6))
        self.a = np.zeros(6)
        self.k1 = np.zeros(12)
        self.k2 = np.zeros(12)
        self.k3 = np.zeros(12)
        self.k4 = np.zeros(12)
        self.xt = np.zeros(12)
        self.lam_mid = np.zeros(n)
        self.chol = np.zeros((6, 6))
        self._initial_lam = -np.array(links.pretension, dtype=float)

    def reset(self) -> None:
        """At rest at q = 0 with the interface force that balances gravity (-f0 per link)."""
        self.x[:] = 0.0
        self.lam[:] = self._initial_lam

    def step(self, k: int, u_ns: np.ndarray) -> None:
        """Advance from t_k to t_{k+1}, interface force from ``lam`` to ``u_ns`` (n,)."""
        if self.integrator == "rk4":
            step_rk4(self.p, self.pl, self.lp, self.x, self.lam, u_ns, k * DT, DT, self.M, self.f,
                     self.J, self.k1, self.k2, self.k3, self.k4, self.xt, self.chol, self.lam_mid)
        else:
            step_rk2(self.p, self.pl, self.lp, self.x, self.lam, u_ns, k * DT, DT, self.M, self.f,
                     self.J, self.k1, self.k2, self.xt, self.chol)
        self.lam[:] = u_ns

    def linearize(self, k: int) -> None:
        """Fill M, f, J, a, K, C at the current state and time t_k (eqs (33)-(35))."""
        prediction_terms(self.p, self.pl, self.lp, self.q, self.qd, self.lam, k * DT,
                         self.M, self.f, self.J, self.K, self.C, self.a, self.chol)
