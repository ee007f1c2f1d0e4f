"""The numerical substructure: generated code vs the symbolic Kane model, the rotation matrix
(A.1) vs scipy, linearizations vs finite differences, MuJoCo's rigid body as an independent
oracle, the NS integrator and the predictive cords (paper Sec. 2.3, App. A).

The symbolic derivation (:func:`bench.ns.kane.derive`) runs once per module (fixture ``symbolic``).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import sympy as sm
from scipy.spatial.transform import Rotation

from bench import scenarios
from bench.config import DT, Scenario
from bench.ns import generated as gen
from bench.ns import kane, reference
from bench.ns.model import (NumericalSubstructure, acceleration, cord_parameters, external_load,
                            load_parameters, ns_parameters, prediction_terms, step_rk2)

#: The paper's layout: empty link tables select its generated four-cord code.
PAPER = np.zeros((0, len(kane.LINK_PARAMETERS)))
PAPER_CORDS = np.zeros((0, len(kane.CORD_LINK_PARAMETERS)))
from bench.ps.model import PredictiveCords

#: Random states of the comparisons (brief: >= 20, positions +-0.1 m, angles +-0.3 rad,
#: speeds +-0.5 m/s or rad/s).
N_STATES = 20
SEED = 20260
#: Generated vs symbolic: the same expressions evaluated by two routes (cse'd straight-line
#: code vs lambdify) differ by rounding only, ~1e-15 of the matrix scale (measured: 1.6e-15
#: for the cord terms, 3e-16 for the others); 1e-13 relative.
TOL_GENERATED = 1e-13
#: Central-difference step: truncation h^2/6 |r'''| ~ 2e-13 |r'''| is negligible; the rounding
#: error eps |r| / h (|r| the size of the terms differenced) dominates.
H_FD = 1e-6
#: Factor on that rounding bound (eps |r| / h) allowed in the FD comparisons: the differenced
#: quantities are sums of a few dozen rounded terms (measured: at most 1.2x the estimate).
FD_ROUNDING_FACTOR = 3.0
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def symbolic() -> kane.NSSymbolic:
    return kane.derive()


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture(scope="module")
def p(scenario) -> np.ndarray:
    return ns_parameters(scenario.ns)


@pytest.fixture(scope="module")
def pc(scenario) -> np.ndarray:
    return cord_parameters(scenario, scenario.cords.stiffness)


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.3, 0.3, 3)])


def _states(n: int = N_STATES, seed: int = SEED):
    """(q, u, a, lam, loads) at n random states, fixed seed."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (_random_pose(rng), rng.uniform(-0.5, 0.5, 6), rng.uniform(-0.5, 0.5, 6),
               rng.uniform(-2000.0, -1000.0, 4), rng.uniform(-300.0, 300.0, 2))


def _ns_terms(p, q, u, loads=(0.0, 0.0)):
    M, f, J = np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6))
    gen.ns_terms(p, q, u, loads[0], loads[1], M, f, J)
    return M, f, J


def _ns_linear(p, q, u, a, lam, loads=(0.0, 0.0)):
    K, C = np.zeros((6, 6)), np.zeros((6, 6))
    gen.ns_linear(p, q, u, loads[0], loads[1], a, lam, K, C)
    return K, C


def _cord_terms(pc, q):
    J, T, D, K = np.zeros((4, 6)), np.zeros(4), np.zeros((4, 6)), np.zeros((6, 6))
    gen.cord_terms(pc, q, J, T, D, K)
    return J, T, D, K


def _central_jacobian(func, x, h=H_FD):
    """Central differences of func (-> (n,) or (r, c)) w.r.t. x (6,); columns = d/dx_j."""
    cols = [(func(x + h * e) - func(x - h * e)) / (2 * h) for e in np.eye(len(x))]
    return np.stack(cols, axis=-1)


def _assert_close_scaled(actual, desired, tol, what):
    """max |actual - desired| <= tol * max |desired| (entries that vanish make an element-wise
    relative error meaningless, so the error is relative to the matrix's scale)."""
    scale = max(np.abs(desired).max(), 1e-300)
    err = np.abs(np.asarray(actual) - np.asarray(desired)).max()
    assert err <= tol * scale, f"{what}: max error {err:.3g} > {tol:g} x scale {scale:.3g}"


# ------------------------------------------------------------------ generated == symbolic


def test_generated_code_agrees_with_the_symbolic_model(symbolic):
    s = symbolic
    fx, fy = s.loads
    ns_fn = sm.lambdify([s.params, s.q, s.u, s.a, s.lam, (fx, fy)],
                        [s.M, s.f, s.J, s.K, s.C], modules="numpy", cse=True)
    cord_fn = sm.lambdify([s.cord_params, s.q], [s.J, s.tension, s.d_tension, s.K_ps],
                          modules="numpy", cse=True)
    geo_fn = sm.lambdify([s.params, s.q], [s.dcm, s.corners], modules="numpy", cse=True)
    energy_fn = sm.lambdify([s.params, s.q, s.u], [s.energy_kinetic, s.energy_gravity],
                            modules="numpy", cse=True)
    base = Scenario()
    p0 = ns_parameters(base.ns)
    pc0 = cord_parameters(base, base.cords.stiffness)
    rng = np.random.default_rng(SEED + 1)
    for q, u, a, lam, loads in _states():
        # Parameters perturbed by up to +-30 % so that a swapped parameter index cannot hide
        # behind equal defaults (e.g. width and depth).
        p = p0 * rng.uniform(0.7, 1.3, p0.size)
        pc = pc0 * rng.uniform(0.7, 1.3, pc0.size)
        M, f, J = _ns_terms(p, q, u, loads)
        K, C = _ns_linear(p, q, u, a, lam, loads)
        want = [np.asarray(x, dtype=float) for x in ns_fn(p, q, u, a, lam, loads)]
        for name, got, ref in zip("MfJKC", (M, f, J, K, C), want):
            _assert_close_scaled(got, ref.reshape(got.shape), TOL_GENERATED, name)

        Jc, T, D, Kps = _cord_terms(pc, q)
        want = [np.asarray(x, dtype=float) for x in cord_fn(pc, q)]
        for name, got, ref in zip(("J", "tension", "d_tension", "K_ps"), (Jc, T, D, Kps), want):
            _assert_close_scaled(got, ref.reshape(got.shape), TOL_GENERATED, f"cords {name}")

        R, P = np.zeros((3, 3)), np.zeros((4, 3))
        gen.geometry(p, q, R, P)
        dcm, corners = (np.asarray(x, dtype=float) for x in geo_fn(p, q))
        _assert_close_scaled(R, dcm, TOL_GENERATED, "dcm")
        _assert_close_scaled(P, corners, TOL_GENERATED, "corners")

        out = np.zeros(2)
        gen.energy(p, q, u, out)
        _assert_close_scaled(out, np.array(energy_fn(p, q, u), dtype=float), TOL_GENERATED,
                             "energy")


#: Links of the generic-code check: random bench anchors on and around the top face, fixed
#: anchors above and below it (N frame), stiffness, pretension and rest length.
N_RANDOM_LINKS = 5


def test_generic_link_code_agrees_with_the_symbolic_model(symbolic):
    """The generic functions (rigid body + a loop over a link table) against the symbolic
    model: K = K_rigid + sum_i K_link(r_i, o_i, lam_i), the cords' K_ps = sum_i K_ps_link."""
    s = symbolic
    fx, fy = s.loads
    rigid_fn = sm.lambdify([s.params, s.q, s.u, s.a, (fx, fy)], [s.M, s.f, s.K_rigid, s.C],
                           modules="numpy", cse=True)
    link_fn = sm.lambdify([s.params, s.link_params, s.q, s.lam_link], [s.J_link, s.K_link],
                          modules="numpy", cse=True)
    cord_fn = sm.lambdify([s.cord_params, s.cord_link_params, s.q],
                          [s.J_link, s.tension_link, s.d_tension_link, s.K_ps_link],
                          modules="numpy", cse=True)
    base = Scenario()
    p0 = ns_parameters(base.ns)
    pc0 = cord_parameters(base, base.cords.stiffness)
    rng = np.random.default_rng(SEED + 4)
    n = N_RANDOM_LINKS
    for q, u, a, _, loads in _states(n=10):
        p = p0 * rng.uniform(0.7, 1.3, p0.size)
        pc = pc0 * rng.uniform(0.7, 1.3, pc0.size)
        pl = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-0.1, 0.1, n),
                              rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-1.5, 0.5, n)])
        pcl = np.column_stack([pl, rng.uniform(1e3, 2e4, n), rng.uniform(500.0, 3000.0, n),
                               rng.uniform(0.5, 1.5, n)])
        lam = rng.uniform(-2000.0, -1000.0, n)
        M, f = np.zeros((6, 6)), np.zeros(6)
        gen.ns_rigid(p, q, u, loads[0], loads[1], M, f)
        K, C = np.zeros((6, 6)), np.zeros((6, 6))
        gen.ns_rigid_linear(p, q, u, loads[0], loads[1], a, K, C)
        K_rigid = K.copy()
        J = np.zeros((n, 6))
        gen.links_jacobian(p, pl, q, J)
        gen.links_linear(p, pl, q, lam, K)
        want_M, want_f, want_K, want_C = (np.asarray(x, dtype=float)
                                          for x in rigid_fn(p, q, u, a, loads))
        _assert_close_scaled(M, want_M, TOL_GENERATED, "rigid M")
        _assert_close_scaled(f, want_f.reshape(6), TOL_GENERATED, "rigid f")
        _assert_close_scaled(K_rigid, want_K, TOL_GENERATED, "K_rigid")
        _assert_close_scaled(C, want_C, TOL_GENERATED, "C")
        rows = [link_fn(p, pl[i], q, lam[i]) for i in range(n)]
        want_J = np.vstack([np.asarray(r[0], dtype=float).reshape(1, 6) for r in rows])
        want_K = want_K + sum(np.asarray(r[1], dtype=float) for r in rows)
        _assert_close_scaled(J, want_J, TOL_GENERATED, "links J")
        _assert_close_scaled(K, want_K, TOL_GENERATED, "links K")

        Jc, T, D, Kps = np.zeros((n, 6)), np.zeros(n), np.zeros((n, 6)), np.zeros((6, 6))
        gen.cord_links_terms(pc, pcl, q, Jc, T, D, Kps)
        Js, Ts = np.zeros((n, 6)), np.zeros(n)
        gen.cord_links_state(pc, pcl, q, Js, Ts)
        rows = [[np.asarray(x, dtype=float) for x in cord_fn(pc, pcl[i], q)] for i in range(n)]
        for name, got, want in (
                ("J", Jc, np.vstack([r[0].reshape(1, 6) for r in rows])),
                ("state J", Js, np.vstack([r[0].reshape(1, 6) for r in rows])),
                ("tension", T, np.array([r[1].item() for r in rows])),
                ("state tension", Ts, np.array([r[1].item() for r in rows])),
                ("d_tension", D, np.vstack([r[2].reshape(1, 6) for r in rows])),
                ("K_ps", Kps, sum(r[3] for r in rows))):
            _assert_close_scaled(got, want, TOL_GENERATED, f"cord links {name}")


@pytest.mark.slow
def test_generated_module_is_what_the_generator_writes(symbolic):
    """bench/ns/generated.py is byte for byte the output of bench.ns.codegen on the symbolic
    model (the file was regenerated, not edited; its paper functions are those committed
    before the generic ones were added). Slow: the code generation's cse takes about a minute."""
    from pathlib import Path

    from bench.ns import codegen

    assert codegen.generate(symbolic) == Path(gen.__file__).read_text()


# ------------------------------------------------------------------ rotation matrix (A.1)


def _paper_a1(phi: float, theta: float, psi: float) -> np.ndarray:
    """Paper eq. (A.1), typed in as printed: rows a_x, a_y, a_z in N components."""
    c, s = math.cos, math.sin
    return np.array([
        [c(theta) * c(psi), c(theta) * s(psi), -s(theta)],
        [-c(phi) * s(psi) + s(phi) * s(theta) * c(psi),
         c(phi) * c(psi) + s(phi) * s(theta) * s(psi), s(phi) * c(theta)],
        [s(phi) * s(psi) + c(phi) * s(theta) * c(psi),
         -s(phi) * c(psi) + c(phi) * s(theta) * s(psi), c(phi) * c(theta)],
    ])


#: The generated R, scipy and (A.1) evaluate the same trigonometric products; they differ by
#: a few ulp (measured: 4.4e-16, 2 ulp of 1).
TOL_ROTATION = 2e-15


def test_rotation_matrix_is_the_space_fixed_xyz_sequence(p):
    """(A.1) is the transpose of scipy's extrinsic (space-fixed) X-Y-Z rotation:

    ``from_euler('xyz', [phi, theta, psi])`` = Rz(psi) Ry(theta) Rx(phi) has the body axes
    a_x, a_y, a_z as columns; (A.1) has them as rows (N components), so
    ^N C^A = from_euler('xyz', ...).as_matrix().T. It is *not* the intrinsic 'XYZ' sequence.
    """
    rng = np.random.default_rng(SEED + 2)
    R, P = np.zeros((3, 3)), np.zeros((4, 3))
    w, b, l = p[kane.NS_PARAMETERS.index("width")], p[kane.NS_PARAMETERS.index("depth")], \
        p[kane.NS_PARAMETERS.index("support_height")]
    for _ in range(N_STATES):
        q = _random_pose(rng)
        gen.geometry(p, q, R, P)
        scipy_rot = Rotation.from_euler("xyz", q[3:]).as_matrix()
        np.testing.assert_allclose(R, scipy_rot.T, rtol=0, atol=TOL_ROTATION)
        np.testing.assert_allclose(R, _paper_a1(*q[3:]), rtol=0, atol=TOL_ROTATION)
        # scipy's inverse recovers the coordinates (|angles| < pi/2: no gimbal ambiguity)
        np.testing.assert_allclose(Rotation.from_matrix(R.T).as_euler("xyz"), q[3:], rtol=0,
                                   atol=3e-15)  # measured: 2.8e-16 rad
        # corners P_i = T + (+-w/2) a_x + (+-b/2) a_y, eqs (A.2)-(A.4) (p^OC + p^CP_i)
        top = np.array([q[0], q[1], q[2] - l])
        for i, (sx, sy) in enumerate(((-1, 1), (1, 1), (1, -1), (-1, -1))):
            np.testing.assert_allclose(P[i], top + sx * w / 2 * R[0] + sy * b / 2 * R[1],
                                       rtol=0, atol=2e-15)  # measured: 2.2e-16 m
    # the convention is pinned: intrinsic 'XYZ' (body-fixed) differs at second order in the
    # angles, by 0.07 here
    q = np.array([0.0, 0.0, 0.0, 0.3, -0.25, 0.2])
    gen.geometry(p, q, R, P)
    assert np.abs(R - Rotation.from_euler("XYZ", q[3:]).as_matrix().T).max() > 0.05


# ------------------------------------------------------------------ linearizations vs FD


def test_K_and_C_match_central_differences(p):
    for q, u, a, lam, loads in _states():
        K, C = _ns_linear(p, q, u, a, lam, loads)

        def residual(qq):
            M, f, J = _ns_terms(p, qq, u, loads)
            return M @ a + f + J.T @ lam

        def force(uu):
            return _ns_terms(p, q, uu, loads)[1]

        M, f, J = _ns_terms(p, q, u, loads)
        # size of the terms that are differenced: sets the rounding error eps |r| / h
        size = (np.abs(M).max() * np.abs(a).max() + np.abs(f).max()
                + 4 * np.abs(J).max() * np.abs(lam).max())
        tol = FD_ROUNDING_FACTOR * EPS * size / H_FD
        np.testing.assert_allclose(K, _central_jacobian(residual, q), rtol=0, atol=tol)
        np.testing.assert_allclose(C, _central_jacobian(force, u), rtol=0, atol=tol)


def test_cord_stiffness_and_tension_derivative_match_central_differences(pc):
    for q, *_ in _states():
        J, T, D, K_ps = _cord_terms(pc, q)
        size = 4 * np.abs(J).max() * np.abs(T).max() + np.abs(T).max()
        tol = FD_ROUNDING_FACTOR * EPS * size / H_FD
        D_fd = _central_jacobian(lambda qq: _cord_terms(pc, qq)[1], q)
        np.testing.assert_allclose(D, D_fd, rtol=0, atol=tol)

        def generalized_cord_force(qq):
            Jq, Tq, _, _ = _cord_terms(pc, qq)
            return Jq.T @ Tq

        np.testing.assert_allclose(K_ps, -_central_jacobian(generalized_cord_force, q),
                                   rtol=0, atol=tol)


def test_prediction_terms_are_consistent_with_the_acceleration(p, scenario):
    """The NS prediction (eqs (33)-(35)) linearizes qdd = -M^-1 (f + J^T lam): with K evaluated
    at the current acceleration a, d qdd/dq = -M^-1 K and d qdd/du = -M^-1 C (the M a term of K
    carries dM/dq). Checked against central differences of bench.ns.model.acceleration."""
    lp = load_parameters(scenario.ns)
    M, f, J, K, C, a = (np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6)), np.zeros((6, 6)),
                        np.zeros((6, 6)), np.zeros(6))
    for q, u, _, lam, _ in _states(n=8):
        t = 2.0  # pulse peak: load terms non-zero
        prediction_terms(p, PAPER, lp, q, u, lam, t, M, f, J, K, C, a)
        fx, fy = external_load(lp, t)
        Mw, fw, Jw, out = np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6)), np.zeros(6)

        def acc(qq, uu):
            acceleration(p, PAPER, qq, uu, lam, fx, fy, Mw, fw, Jw, out)
            return out.copy()

        np.testing.assert_allclose(a, acc(q, u), rtol=0, atol=1e-13)  # measured: 0.0
        Minv = np.linalg.inv(M)
        # rounding: eps |M^-1| |r| / h, |r| the size of the force terms f and J^T lam
        size = np.abs(f).max() + 4 * np.abs(J).max() * np.abs(lam).max()
        tol = FD_ROUNDING_FACTOR * EPS * np.abs(Minv).max() * size / H_FD
        np.testing.assert_allclose(-Minv @ K, _central_jacobian(lambda qq: acc(qq, u), q),
                                   rtol=0, atol=tol)
        np.testing.assert_allclose(-Minv @ C, _central_jacobian(lambda uu: acc(q, uu), u),
                                   rtol=0, atol=tol)


# ------------------------------------------------------------------ yaw spring, statics


def test_yaw_spring_generalized_forces(p):
    """-k_psi q_psi a_z (eq. (5)) enters through d omega/d u_j . a_z: F_psi = -k_psi q_psi c_phi
    c_theta, F_theta = k_psi q_psi s_phi, F_phi = 0 (n_z . a_z, (R_z n_y) . a_z, (R_z R_y n_x) .
    a_z from (A.1)); f = -F, so f(k_psi) - f(0) = -F exactly. Its curl is non-zero
    (d F_psi/d theta != d F_theta/d psi), so the yaw spring has no potential."""
    k_psi_index = kane.NS_PARAMETERS.index("yaw_stiffness")
    p_off = p.copy()
    p_off[k_psi_index] = 0.0
    k_psi = p[k_psi_index]
    for q, u, *_ in _states():
        df = _ns_terms(p, q, u)[1] - _ns_terms(p_off, q, u)[1]
        phi, theta, psi = q[3:]
        expected = np.zeros(6)
        expected[5] = k_psi * psi * math.cos(phi) * math.cos(theta)
        expected[4] = -k_psi * psi * math.sin(phi)
        # f is O(m g) ~ 5e3 N: differencing two evaluations leaves ~1e-12 N of rounding, a few
        # ulps of |f| <= 5.5e3 N (measured: 5.7e-14 N)
        np.testing.assert_allclose(df, expected, rtol=0, atol=5e-12)
    # non-conservative: the work around a small closed square in (theta, psi) at phi = 0.2 rad
    # (Green's theorem) is the curl times the area, not zero
    phi, side = 0.2, 0.01
    q0 = np.array([0.0, 0.0, 0.0, phi, 0.1, 0.1])
    corners = [q0, q0 + [0, 0, 0, 0, side, 0], q0 + [0, 0, 0, 0, side, side],
               q0 + [0, 0, 0, 0, 0, side], q0]
    work = 0.0
    z6 = np.zeros(6)
    nodes, weights = np.polynomial.legendre.leggauss(4)
    for start, end in zip(corners[:-1], corners[1:]):
        for x, wgt in zip(nodes, weights):
            point = start + (x + 1) / 2 * (end - start)
            force = -(_ns_terms(p, point, z6)[1] - _ns_terms(p_off, point, z6)[1])
            work += wgt / 2 * force @ (end - start)
    # curl dF_psi/dtheta - dF_theta/dpsi = k_psi q_psi c_phi s_theta - k_psi s_phi at the centre
    th, ps = 0.1 + side / 2, 0.1 + side / 2
    curl = k_psi * ps * math.cos(phi) * math.sin(th) - k_psi * math.sin(phi)
    # the square's mean curl equals its centre value to O(side^2) = 1e-4 relative (the
    # O(side^2) term has a small coefficient here)
    assert work == pytest.approx(curl * side**2, rel=4e-7, abs=0)  # measured: 2.39e-7
    assert abs(work) > 7e-3  # -0.015 J: a potential would give 0 to rounding (~1e-13 J)


def test_pretension_balances_gravity_at_rest(p, pc, scenario):
    """At q = 0, qd = 0, no load, lam = -f0 with f0 = m g l0 / (4 l) (eq. (8)): qdd = 0."""
    ns = scenario.ns
    assert scenario.pretension == pytest.approx(
        ns.mass * ns.gravity * scenario.cord_rest_length / (4 * ns.support_height),
        rel=1e-15, abs=0)  # measured: 0
    z6 = np.zeros(6)
    _, T, _, _ = _cord_terms(pc, z6)
    np.testing.assert_allclose(T, scenario.pretension, rtol=1e-15)  # delta = 0 at q = 0
    M, f, J, out = np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6)), np.zeros(6)
    acceleration(p, PAPER, z6, z6, np.full(4, -scenario.pretension), 0.0, 0.0, M, f, J, out)
    assert np.abs(out).max() < 1e-14  # rounding of m g ~ 5e3 N over m: ~1e-15 m/s^2; measured 0.0


# ------------------------------------------------------------------ MuJoCo oracle

#: MuJoCo time step (brief: 1/8192 s, RK4): 4 steps per control period.
MJ_SUBSTEPS = 4
#: Kane reference (RK4 at 1/2048 s) vs MuJoCo (RK4 at 1/8192 s, every load evaluated at each
#: RK4 stage): both integrate the same ODE; RK4's global phase error t w (w dt)^4 / 120 with
#: w = 2 pi 2.2 Hz (highest mode), dt = 1/2048 s, t = 10 s is 2.4e-9 rad, times a modal
#: amplitude <= 0.07 gives <= 2e-10 m or rad, a ceiling: the 2.2 Hz modes are hardly excited by
#: the slow pulse; the 0.44 Hz swing modes (amplitude 0.07) give 7.9e-13 rad x 0.07 = 5.5e-14.
#: Measured: 2.5e-14 over 3 s, 3.1e-14 over 10 s (MuJoCo's own error at DT/4 is 256x smaller).
#: Any model difference (e.g. the inertia of eq. (4) as printed, w and b swapped) shows at the
#: 1e-3 level.
TOL_MUJOCO = 1e-13


def _box_mjcf(scenario: Scenario, timestep: float) -> str:
    """The NS box as a free body hanging from four linear spatial-tendon springs.

    Body frame at the centre of mass C; sites p_1..p_4 at the top-face corners (eqs (A.3)-(A.4));
    each cord a tendon from p_i to the support site o with stiffness k and spring length
    l0 - f0/k, i.e. tension k (L - l0) + f0 (eqs (8)-(9)), computed by MuJoCo from its own
    kinematics. Inertia about C: m/12 diag(b^2+h^2, w^2+h^2, w^2+b^2) (docs/design.md §4).
    """
    ns = scenario.ns
    m, w, b, h, l = ns.mass, ns.width, ns.depth, ns.height, ns.support_height
    k, f0, l0 = scenario.cords.stiffness, scenario.pretension, scenario.cord_rest_length
    inertia = m / 12 * np.array([b * b + h * h, w * w + h * h, w * w + b * b])
    signs = ((-1, 1), (1, 1), (1, -1), (-1, -1))
    sites = "\n".join(f'      <site name="p_{i + 1}" pos="{sx * w / 2:.17g} {sy * b / 2:.17g} '
                      f'{h / 2:.17g}"/>' for i, (sx, sy) in enumerate(signs))
    spring_length = l0 - f0 / k
    tendons = "\n".join(
        f'    <spatial name="cord_{i + 1}" stiffness="{k:.17g}" '
        f'springlength="{spring_length:.17g}">\n'
        f'      <site site="p_{i + 1}"/>\n      <site site="o"/>\n    </spatial>' for i in range(4))
    diag = " ".join(f"{value:.17g}" for value in inertia)
    return f"""<mujoco model="ns_box">
  <option timestep="{timestep:.17g}" integrator="RK4" gravity="0 0 {-ns.gravity:.17g}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <site name="o" pos="0 0 0"/>
    <body name="box" pos="0 0 {-l - h / 2:.17g}">
      <freejoint name="box_free"/>
      <inertial pos="0 0 0" mass="{m:.17g}" diaginertia="{diag}"/>
{sites}
    </body>
  </worldbody>
  <tendon>
{tendons}
  </tendon>
</mujoco>
"""


def _top_face_pose(qpos: np.ndarray, scenario: Scenario) -> np.ndarray:
    """q (T, 6) from MuJoCo free-joint qpos (T, 7): top-face centre T = C + h/2 a_z relative
    to (0, 0, -l), and the space-fixed X-Y-Z Euler angles of the body (scipy 'xyz')."""
    ns = scenario.ns
    rot = Rotation.from_quat(qpos[:, 3:7], scalar_first=True)
    a_z = rot.as_matrix()[:, :, 2]
    top = qpos[:, :3] + ns.height / 2 * a_z - np.array([0.0, 0.0, -ns.support_height])
    return np.hstack([top, rot.as_euler("xyz")])


def _simulate_mujoco(scenario: Scenario, steps: int) -> np.ndarray:
    """Top-face pose q (steps, 6) at t = k DT of the box in MuJoCo.

    Gravity, the cords (tendon springs) and the damping (free-joint dof damping: -c_t v_C on
    the translational dofs, -c_r omega on the rotational ones, isotropic so the frame does not
    matter) are MuJoCo's own. The pulse f_x, f_y at C and the yaw spring -k_psi q_psi a_z are
    added in the passive-force callback, which MuJoCo calls at every RK4 stage with the stage's
    time and state; ``xfrc_applied`` would be held constant over the four stages, making those
    loads first-order in time (measured: 2e-5 m off the Kane model over 5 s with every load in
    xfrc_applied, against 3e-14 m here). On the rotational dofs of a free joint the generalized
    force is the torque in body axes, so -k_psi q_psi a_z is [0, 0, -k_psi q_psi] there.
    """
    ns = scenario.ns
    model = mujoco.MjModel.from_xml_string(_box_mjcf(scenario, DT / MJ_SUBSTEPS))
    data = mujoco.MjData(model)
    dof = model.jnt_dofadr[model.joint("box_free").id]
    qadr = model.jnt_qposadr[model.joint("box_free").id]
    model.dof_damping[dof:dof + 3] = ns.damping_translational
    model.dof_damping[dof + 3:dof + 6] = ns.damping_rotational
    lp = load_parameters(ns)
    k_psi = ns.yaw_stiffness

    def passive(_model, d):
        fx, fy = external_load(lp, d.time)
        w_, x_, y_, z_ = d.qpos[qadr + 3:qadr + 7]
        # yaw of the space-fixed X-Y-Z angles, atan2(R[1,0], R[0,0]) of R = Rz Ry Rx; equal to
        # scipy's as_euler('xyz')[2] (checked on every sample below)
        yaw = math.atan2(2 * (w_ * z_ + x_ * y_), 1 - 2 * (y_ * y_ + z_ * z_))
        d.qfrc_passive[dof] += fx
        d.qfrc_passive[dof + 1] += fy
        d.qfrc_passive[dof + 5] -= k_psi * yaw

    qpos = np.zeros((steps, 7))
    previous = mujoco.get_mjcb_passive()
    mujoco.set_mjcb_passive(passive)
    try:
        for k in range(steps):
            qpos[k] = data.qpos[qadr:qadr + 7]
            mujoco.mj_step(model, data, nstep=MJ_SUBSTEPS)
    finally:
        mujoco.set_mjcb_passive(previous)
    assert all(w.number == 0 for w in data.warning), "MuJoCo raised a warning"
    rot = Rotation.from_quat(qpos[:, 3:7], scalar_first=True)
    matrices = rot.as_matrix()
    np.testing.assert_allclose(np.arctan2(matrices[:, 1, 0], matrices[:, 0, 0]),
                               rot.as_euler("xyz")[:, 2], rtol=0, atol=1e-16)  # measured 7.6e-18
    return _top_face_pose(qpos, scenario)


def _mujoco_vs_kane(duration: float) -> tuple[np.ndarray, np.ndarray]:
    scenario = scenarios.replace(Scenario(), {"run": {"duration": duration}})
    steps = scenario.steps
    kane_q = reference.simulate(scenario)["q"]
    mujoco_q = _simulate_mujoco(scenario, steps)
    return kane_q, mujoco_q


def _assert_mujoco_agrees(kane_q, mujoco_q):
    err = np.abs(mujoco_q - kane_q).max(axis=0)
    assert err.max() < TOL_MUJOCO, f"max |dq| per coordinate {err}"
    # the comparison is not vacuous: every coordinate moves
    assert np.all(np.abs(kane_q).max(axis=0) > 1e-3)


def test_kane_model_follows_mujoco_free_body_over_3_s():
    """Up to and through the pulse's rise (centre 2 s, sigma 0.25 s)."""
    _assert_mujoco_agrees(*_mujoco_vs_kane(3.0))


def test_kane_model_follows_mujoco_free_body_over_10_s():
    """The whole default run (pulse at 2 s and the free decay after it); ~8 s of MuJoCo."""
    _assert_mujoco_agrees(*_mujoco_vs_kane(10.0))


# ------------------------------------------------------------------ NS integrator

#: Heun's RK2 at DT driven by the reference's interface force: global error O(DT^2), measured
#: 1.3e-7 m / rad over 10 s (amplitudes up to 0.07); the order check (error ratio ~4 at DT/2)
#: shows that this is truncation, not a model difference. 3e-7 leaves a margin of ~2.3.
TOL_RK2 = 3e-7


def _driven_ns_error(scenario: Scenario) -> np.ndarray:
    """Max |q_ns - q_ref| per coordinate of NumericalSubstructure driven by lam_ref."""
    ref = reference.simulate(scenario)
    ns = NumericalSubstructure(scenario)
    ns.reset()
    np.testing.assert_allclose(ns.lam, ref["lam"][0], rtol=1e-14)  # -f0 at rest; measured: 0.0
    err = np.zeros(6)
    for k in range(scenario.steps - 1):
        ns.step(k, ref["lam"][k + 1])
        err = np.maximum(err, np.abs(ns.q - ref["q"][k + 1]))
    assert np.abs(ref["q"]).max() > 0.05  # a real motion was compared
    return err


def _rk2_error_at(scenario: Scenario, dt: float) -> float:
    """Max |q| error of step_rk2 at dt driven by the reference's own lam at dt (RK4 at dt)."""
    steps = round(scenario.run.duration / dt)
    p, lp = ns_parameters(scenario.ns), load_parameters(scenario.ns)
    pc = cord_parameters(scenario, scenario.cords.stiffness)
    q, qd, lam = np.zeros((steps, 6)), np.zeros((steps, 6)), np.zeros((steps, 4))
    reference.simulate_nonlinear(p, PAPER, pc, PAPER_CORDS, lp, steps, dt, q, qd, lam)
    x = np.zeros(12)
    buffers = (np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6)), np.zeros(12), np.zeros(12),
               np.zeros(12))
    err = 0.0
    for k in range(steps - 1):
        step_rk2(p, PAPER, lp, x, lam[k], lam[k + 1], k * dt, dt, *buffers)
        err = max(err, np.abs(x[:6] - q[k + 1]).max())
    return err


def test_ns_rk2_driven_by_the_reference_force_reproduces_the_reference():
    scenario = scenarios.replace(Scenario(), {"ns": {"integrator": "rk2"}})
    err = _driven_ns_error(scenario)
    assert err.max() < TOL_RK2, err
    # second order: halving dt divides the error by 2^2 = 4 (measured: 3.99995)
    coarse = _rk2_error_at(scenario, DT)
    fine = _rk2_error_at(scenario, DT / 2)
    # the same integration, by hand; abs=0: the default 1e-12 was 7.6e-6 of this 1.3e-7 m
    assert coarse == pytest.approx(err.max(), rel=1e-15, abs=0)  # measured: 0 (the last bit)
    assert 3.9 < coarse / fine < 4.1, (coarse, fine)


def test_ns_rk4_option_is_more_accurate_than_rk2():
    """RK4 with the interface force linear over the step (its midpoint value is interpolated,
    which keeps the scheme O(DT^2) in lam but with a much smaller constant): measured 1.5e-8,
    8.5x below RK2."""
    rk2 = _driven_ns_error(scenarios.replace(Scenario(), {"ns": {"integrator": "rk2"}}))
    rk4 = _driven_ns_error(scenarios.replace(Scenario(), {"ns": {"integrator": "rk4"}}))
    assert rk4.max() < TOL_RK2 / 10  # measured: 1.54e-8
    assert rk4.max() < rk2.max() / 4  # measured: 8.5x


# ------------------------------------------------------------------ predictive cords


def test_cord_jacobian_has_rank_3_everywhere(pc):
    """All four cords end at O, so their wrench is a force through O: J (4,6) has rank 3 at
    every pose and J J^T is singular -- the (J J^T)^-1 J K_ps form of eq. (30) does not exist."""
    for q, *_ in _states():
        J = _cord_terms(pc, q)[0]
        sv = np.linalg.svd(J, compute_uv=False)
        # rank 3 to rounding (measured sv[3] / sv[0] <= 1.7e-16, sv[2] / sv[0] >= 0.696)
        assert sv[3] < 1e-14 * sv[0] and sv[2] > 0.6 * sv[0], sv


def test_predictive_gain_is_the_exact_tension_derivative(scenario):
    """bench.ps.model: G = -d tension/dq = k J, so T(q + dq) - T(q) = -G dq + O(|dq|^2)."""
    cords = PredictiveCords(scenario, stiffness_scale=1.0)
    np.testing.assert_array_equal(cords.stiffness, np.full(4, scenario.cords.stiffness))
    k = cords.stiffness[0]
    states = [np.zeros(6)] + [q for q, *_ in _states()]
    for q in states:
        G = cords.update(q).copy()
        J = cords.J.copy()
        np.testing.assert_allclose(G, k * J, rtol=0, atol=1e-14 * k)  # measured: 0.0
        T = cords.tensions(q).copy()
        D_fd = _central_jacobian(lambda qq: cords.tensions(qq).copy(), q)
        # the differenced terms are k |P O| ~ k l0 and f0 (measured: 0.8x this estimate)
        size = np.abs(T).max() + k * scenario.cord_rest_length
        tol = FD_ROUNDING_FACTOR * EPS * size / H_FD
        np.testing.assert_allclose(-G, D_fd, rtol=0, atol=tol)
        # first order: the remainder of the prediction shrinks with |dq|^2
        rng = np.random.default_rng(SEED + 3)
        direction = rng.standard_normal(6)
        rem = []
        for size in (1e-3, 5e-4):
            dq = size * direction
            rem.append(np.abs(cords.tensions(q + dq) - T + G @ dq).max())
        assert 3.9 < rem[0] / rem[1] < 4.1, rem  # 2^2 = 4; measured: 3.997 ... 4.0005


def test_cord_stiffness_splits_into_material_and_geometric_parts(pc, scenario):
    """K_ps = k J^T J + K_geo with K_geo = -sum_i T_i d(J_i^T)/dq (tension held), so J^T G =
    k J^T J is the material part only. The paper's eq. (30) read with the Moore-Penrose
    pseudo-inverse, (J^T)^+ K_ps, therefore is not -d tension/dq: at q = 0 its relative
    difference from D = d tension/dq (Frobenius norm) is 0.1737 with the default scenario."""
    k = scenario.cords.stiffness
    cords = PredictiveCords(scenario, stiffness_scale=1.0)
    for q in [np.zeros(6)] + [q for q, *_ in _states(n=5)]:
        J, T, D, K_ps = _cord_terms(pc, q)
        K_geo = -_central_jacobian(lambda qq: _cord_terms(pc, qq)[0].T @ T, q)
        tol = FD_ROUNDING_FACTOR * EPS * 4 * np.abs(J).max() * np.abs(T).max() / H_FD
        np.testing.assert_allclose(K_ps, k * J.T @ J + K_geo, rtol=0, atol=tol)
        G = cords.update(q)
        np.testing.assert_allclose(J.T @ G, k * J.T @ J, rtol=0, atol=1e-12 * k)  # measured 3.6e-12
    J, T, D, K_ps = _cord_terms(pc, np.zeros(6))
    pinv_gain = np.linalg.pinv(J.T) @ K_ps
    relative = np.linalg.norm(pinv_gain + D) / np.linalg.norm(D)
    # Source: this computation with the defaults (w 1.0, b 1.1, l 0.91 m, k 1e4 N/m, f0 eq. (8));
    # measured: 0.173715938602409 (an SVD, so 1e-9 relative across LAPACK builds)
    assert relative == pytest.approx(0.1737159386, rel=1e-9, abs=0)  # measured: 1.4e-11


def test_cord_state_is_the_cheap_part_of_cord_terms():
    """The loop's cord_state gives the same J and tensions as cord_terms (to rounding: each
    function has its own cse), and d tension/dq = -k J, the gain G of bench.ps.model."""
    scenario = Scenario()
    pc = cord_parameters(scenario, scenario.cords.stiffness)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.3, 0.3, 3)])
        J, T, D, _ = _cord_terms(pc, q)
        Js, Ts = np.zeros((4, 6)), np.zeros(4)
        gen.cord_state(pc, q, Js, Ts)
        # tensions k (|P O| - l0) + f0: rounding of a 1 m length times k = 1e4 N/m, ~1e-12 N
        # (measured: J 2.2e-16, T 2.7e-12 N)
        assert np.allclose(Js, J, rtol=0, atol=2e-15) and np.allclose(Ts, T, rtol=0, atol=1e-11)
        # rounding of the two expressions only, on entries of 1e4 N/m (measured: 2.7e-12 N/m)
        assert np.allclose(D, -scenario.cords.stiffness * Js, rtol=0, atol=1e-11)
