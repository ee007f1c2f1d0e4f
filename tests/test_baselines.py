"""Built-in baseline coordinators (controllers/naive.py, horiuchi.py, model_based.py,
tracking_mpc.py), each against an independent oracle, and each end to end on the mujoco plant.

Oracles: numpy's polynomial fit for the Lagrange extrapolation weights; the generated NS
code (finite differences in the load) for the load map; scipy's matrix exponential and
solve_ivp for the model-based prediction; numpy's least squares and quadprog for the
tracking QP; the monolithic truth (the twin) and the uncompensated naive coupling for the
end-to-end runs.

Floating-point identities are bounded by a few ulps (EPS) of the sum of the magnitudes of
the terms that are added; results from another LAPACK or QP-solver code path by 1e-9 of
their size.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from numpy.polynomial import polynomial as npoly

from bench import coordinators, scenarios
from bench.app import runner
from bench.config import DT, NSConfig
from bench.ns import generated as gen
from bench.ns.model import ns_parameters
from controllers.base import NSTerms, RunInfo, StepClock
from controllers.horiuchi import HoriuchiCoordinator, HoriuchiParams, lagrange_weights
from controllers.model_based import ModelBasedCoordinator, ModelBasedParams, load_map
from controllers.naive import NaiveCoordinator
from controllers.qp import make_backend
from controllers.tracking_mpc import TrackingMPC, TrackingParams

KINDS = ("naive", "horiuchi", "model_based", "tracking_mpc")
DELAYS = (103, 97, 92, 84, 89, 90)
ZERO4 = np.zeros(4)
ZERO6 = np.zeros(6)
EPS = np.finfo(float).eps


def _info(delays=DELAYS, load=None, steps=4096) -> RunInfo:
    load = np.zeros((steps + 1, 3)) if load is None else load
    return RunInfo(dt=DT, steps=steps, delay_steps=tuple(delays), load=load, mass=550.0,
                   link_names=("1", "2", "3", "4"), pretension=np.full(4, 1742.0),
                   link_stiffness=np.full(4, 1e4))


# ---------------------------------------------------------------- naive


def test_naive_commands_the_ns_pose_and_the_measured_force():
    c = NaiveCoordinator(4)
    c.reset()
    q_ns, lam_ps = np.arange(6.0), np.array([1.0, 2.0, 3.0, 4.0])
    u_ps, u_ns = c.step(ZERO6, ZERO6, lam_ps, q_ns, ZERO6, ZERO4, None, None)
    np.testing.assert_array_equal(u_ps, q_ns)
    np.testing.assert_array_equal(u_ns, -lam_ps)


# ---------------------------------------------------------------- horiuchi


@pytest.mark.parametrize("order,spacing", [(1, 5), (2, 17), (3, 31), (4, 8)])
def test_lagrange_weights_match_numpy_polyfit(order, spacing):
    rng = np.random.default_rng(order)
    nodes = -spacing * np.arange(order + 1.0)
    ahead = np.array(DELAYS, dtype=float)
    w = lagrange_weights(order, spacing, ahead)
    for _ in range(5):
        y = rng.normal(size=order + 1)
        coef = npoly.polyfit(nodes, y, order)
        want = npoly.polyval(ahead, coef)
        # polyfit goes through LAPACK's least squares: 1e-9 of the size.
        # measured: max |diff| / max |want| 8.6e-15
        np.testing.assert_allclose(w @ y, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))
    # weights of a polynomial through its nodes sum to one (it reproduces constants), to the
    # rounding of the sum. measured: at most 0.20 EPS sum |w| (0 for order 1; 9.1e-13 for
    # order 4, whose weights reach 1.2e4)
    rounding = EPS * np.abs(w).sum(axis=1)
    excess = np.abs(w.sum(axis=1) - 1.0)
    assert np.all(excess <= rounding), excess / rounding


def _extrapolation_rounding(weights, sample, head: int, spacing: int) -> np.ndarray:
    """(6,) sum_m |w_im| |q_i(head - m s)|: the size of the terms the extrapolation adds."""
    h = np.array([sample(head - m * spacing) for m in range(weights.shape[1])])
    return EPS * (np.abs(weights) * np.abs(h.T)).sum(axis=1)


def test_horiuchi_is_exact_on_polynomials_up_to_its_order():
    p, s = 3, 31
    c = HoriuchiCoordinator(HoriuchiParams(n_links=4, order=p, sample_spacing=s))
    c.bind(_info())
    c.reset()
    rng = np.random.default_rng(3)
    coef = rng.normal(size=(p + 1, 6)) * np.array([1e-3, 1e-5, 1e-8, 1e-11]).reshape(-1, 1)
    d = np.array(DELAYS)
    u = None

    def cubic(k):
        return sum(coef[m] * float(k) ** m for m in range(p + 1))

    for k in range(p * s + 40):
        u, _ = c.step(ZERO6, ZERO6, ZERO4, cubic(k), ZERO6, ZERO4, None, None)
    k_last = p * s + 39
    want = sum(coef[m] * (k_last + d.astype(float)) ** m for m in range(p + 1))
    # exact to rounding: measured max |diff| 0.45 of EPS sum_m |w_m q_m| (3.3e-15 of |want|)
    rounding = _extrapolation_rounding(c.weights, cubic, k_last, s)
    assert np.all(np.abs(u - want) <= 2 * rounding), np.abs(u - want) / rounding
    # order p + 1: the error is the Lagrange remainder, c prod_m (d + m s) for c tau^(p+1)
    c.reset()
    scale = 1e-12

    def quartic(k):
        return np.full(6, scale * float(k - k_last) ** (p + 1))

    for k in range(p * s + 40):
        u, _ = c.step(ZERO6, ZERO6, ZERO4, quartic(k), ZERO6, ZERO4, None, None)
    true = scale * d.astype(float) ** (p + 1)
    remainder = scale * np.prod([d + m * s for m in range(p + 1)], axis=0).astype(float)
    # measured: max |diff| 0.70 of EPS sum_m |w_m q_m| (6.5e-16 of the remainder)
    rounding = _extrapolation_rounding(c.weights, quartic, k_last, s)
    excess = np.abs(true - u - remainder)
    assert np.all(excess <= 2 * rounding), excess / rounding


def test_horiuchi_starts_from_a_constant_history():
    c = HoriuchiCoordinator(HoriuchiParams(n_links=4, order=3, sample_spacing=31))
    c.bind(_info())
    c.reset()
    q0 = np.full(6, 0.01)
    u, _ = c.step(ZERO6, ZERO6, ZERO4, q0, ZERO6, ZERO4, None, None)
    # sum_m w_m q0 = q0 to rounding: measured 0.24 of EPS sum_m |w_m| q0 (7.5e-15 of q0)
    rounding = _extrapolation_rounding(c.weights, lambda k: q0, 0, 31)
    assert np.all(np.abs(u - q0) <= 2 * rounding), np.abs(u - q0) / rounding


# ---------------------------------------------------------------- model_based


def test_load_map_matches_the_generated_ns_code():
    """L^T F is the generalized force of F at C: the change of -f with (f_x, f_y)."""
    p = ns_parameters(NSConfig())
    rng = np.random.default_rng(1)
    m, f, j = np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6))
    for _ in range(5):
        q, qd = rng.normal(0, 0.3, 6), rng.normal(0, 0.2, 6)
        gen.ns_terms(p, q, qd, 0.0, 0.0, m, f, j)
        f0 = f.copy()
        cols, sizes = [], []
        for fx, fy in ((1.0, 0.0), (0.0, 1.0)):
            gen.ns_terms(p, q, qd, fx, fy, m, f, j)
            cols.append(f0 - f)            # linear in the load: exact differences
            sizes.append(np.maximum(np.abs(f0), np.abs(f)))
        lmap = load_map(q, NSConfig().height)[:, :2]
        # exact but for the rounding of the differenced terms (|f| up to 5.5e3 N) and of L:
        # measured: max |diff| 1.31 EPS (|f| + |L|) elementwise (6.6e-14 overall)
        rounding = EPS * (np.array(sizes).T + np.abs(lmap))
        assert np.all(np.abs(lmap - np.array(cols).T) <= 4 * rounding)


def _linear_ns(seed: int):
    """A linear NS: constant M (SPD), K, C, J; M qdd + K q + C qd + b + J^T lam = L F(t)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    m = a @ a.T + 6 * np.eye(6)
    b = rng.normal(size=(6, 6))
    k = b @ b.T * 20 + 50 * np.eye(6)
    c = 2.0 * np.eye(6)
    j = rng.normal(size=(4, 6))
    q0, qd0 = rng.normal(0, 0.01, 6), rng.normal(0, 0.01, 6)
    bias = rng.normal(size=6)
    lam = rng.normal(0, 10, 4)
    return m, k, c, j, q0, qd0, bias, lam


def test_model_based_matches_the_matrix_exponential_of_a_linear_ns():
    m, k, c, j, q0, qd0, bias, lam = _linear_ns(5)
    f = k @ q0 + c @ qd0 + bias
    terms = NSTerms(M=m, f=f, J=j, K_ns=k, C_ns=c)
    coord = ModelBasedCoordinator(ModelBasedParams(n_links=4, known_load=True), DT)
    coord.bind(_info())
    coord.reset()
    u_ps, _ = coord.step(ZERO6, ZERO6, -lam, q0, qd0, lam, terms, None)
    # exact: x' = A x + e with the force held at lam (lam_ns = -lam_ps = lam)
    minv = np.linalg.inv(m)
    a_c = np.block([[np.zeros((6, 6)), np.eye(6)], [-minv @ k, -minv @ c]])
    e = np.concatenate([np.zeros(6), -minv @ (bias + j.T @ lam)])
    aug = np.zeros((13, 13))
    aug[:12, :12], aug[:12, 12] = a_c, e
    want = np.empty(6)
    for i, d in enumerate(DELAYS):
        x = scipy.linalg.expm(aug * d * DT) @ np.concatenate([q0, qd0, [1.0]])
        want[i] = x[i]
    # Heun at DT against the exact flow over 41-50 ms: measured max |diff| 5.1e-9 on
    # max |want| 7.6e-3 (6.8e-7 of it), Heun's truncation error
    np.testing.assert_allclose(u_ps, want, rtol=0, atol=1.5e-6 * np.max(np.abs(want)))


def test_model_based_uses_the_known_future_load():
    m, k, c, j, q0, qd0, bias, lam = _linear_ns(6)
    steps = 400
    t = np.arange(steps + 1) * DT
    load = np.zeros((steps + 1, 3))
    load[:, 0] = 300.0 * np.exp(-0.5 * ((t - 0.06) / 0.02) ** 2)
    load[:, 1] = 150.0 * np.exp(-0.5 * ((t - 0.06) / 0.02) ** 2)
    k0 = 40
    height = 0.5
    lmap = load_map(q0, height)
    f = k @ q0 + c @ qd0 + bias - lmap @ load[k0]     # the current load is inside f
    terms = NSTerms(M=m, f=f, J=j, K_ns=k, C_ns=c)
    results = {}
    for known in (True, False):
        coord = ModelBasedCoordinator(ModelBasedParams(n_links=4, height=height, known_load=known),
                                      DT)
        clock = StepClock()
        info = _info(load=load, steps=steps)
        coord.bind(RunInfo(**{**info.__dict__, "clock": clock}))
        coord.reset()
        clock.k = k0
        results[known] = coord.step(ZERO6, ZERO6, -lam, q0, qd0, lam, terms, None)[0].copy()
    minv = np.linalg.inv(m)

    def rhs(tt, x):
        fl = np.array([np.interp(tt, t, load[:, col]) for col in range(3)])
        qdd = minv @ (-(k @ x[:6] + c @ x[6:] + bias + j.T @ lam) + lmap @ fl)
        return np.concatenate([x[6:], qdd])

    want = np.empty(6)
    for i, d in enumerate(DELAYS):
        sol = scipy.integrate.solve_ivp(rhs, (k0 * DT, (k0 + d) * DT), np.concatenate([q0, qd0]),
                                        rtol=1e-11, atol=1e-13, method="DOP853",
                                        max_step=DT)
        want[i] = sol.y[i, -1]
    scale = np.max(np.abs(want))
    # measured: max |diff| 5.2e-7 on max |want| 1.3e-2 (4e-5 of it), Heun's O(dt^2) error
    # (1.3e-7 at DT/2, 3.2e-8 at DT/4); holding the load instead is far worse
    np.testing.assert_allclose(results[True], want, rtol=0, atol=1e-4 * scale)
    # measured: holding the load at F(t_k) instead errs 1.63e4 times more
    err_held = np.max(np.abs(results[False] - want))
    assert err_held > 8000 * np.max(np.abs(results[True] - want))


# ---------------------------------------------------------------- tracking_mpc


def _tracking_oracle(params: TrackingParams, q_ps, ref, u_prev):
    """Least squares of the tracking cost, written out from the TS models' pose rows."""
    n_h, dtp = params.horizon, params.prediction_steps * params.dt
    if params.ts_model == "delay":
        a_q, b_q = 0.0, 1.0                      # q_{j+1} = u_j
    else:
        a_q = np.exp(-dtp / params.tau_model)    # q_{j+1} = e q_j + (1 - e) u_j
        b_q = 1.0 - a_q
    rows, rhs = [], []
    for j in range(n_h):                          # q_{j+1} - r_{j+1}
        row = np.zeros((6, 6 * n_h))
        for mm in range(j + 1):
            row[:, 6 * mm:6 * mm + 6] = a_q ** (j - mm) * b_q * np.eye(6)
        rows.append(row)
        rhs.append(ref[j] - a_q ** (j + 1) * q_ps)
    sr = np.sqrt(params.weight_increment)
    for j in range(n_h):                          # sqrt(R) (u_j - u_{j-1})
        row = np.zeros((6, 6 * n_h))
        row[:, 6 * j:6 * j + 6] = sr * np.eye(6)
        if j > 0:
            row[:, 6 * j - 6:6 * j] = -sr * np.eye(6)
        rows.append(row)
        rhs.append(sr * u_prev if j == 0 else np.zeros(6))
    return np.vstack(rows), np.concatenate(rhs)


@pytest.mark.parametrize("ts_model", ["delay", "lag"])
def test_tracking_qp_equals_least_squares_with_inactive_bounds(ts_model):
    params = TrackingParams(dt=DT, n_links=4, horizon=4, prediction_steps=40, ts_model=ts_model,
                            weight_increment=0.3)
    rng = np.random.default_rng(7)
    q_ps, u_prev = rng.normal(0, 0.01, 6), rng.normal(0, 0.01, 6)
    ref = rng.normal(0, 0.01, (4, 6))
    a, b = _tracking_oracle(params, q_ps, ref, u_prev)
    want = np.linalg.lstsq(a, b, rcond=None)[0].reshape(4, 6)
    for backend in ("closed_form", "daqp", "osqp"):
        coord = TrackingMPC(TrackingParams(**{**params.__dict__, "backend": backend}))
        u, ok = coord.plan(q_ps, ZERO6, np.full(4, 1742.0), ref, u_prev)
        assert ok
        # another solver's code path: 1e-9 of the size (max |want| 2.1e-2 / 2.4e-2 m).
        # measured: max |diff| 1.4e-17 .. 2.3e-17 m, every backend
        np.testing.assert_allclose(u, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_tracking_qp_respects_an_active_bound_like_quadprog():
    params = TrackingParams(dt=DT, n_links=4, horizon=3, prediction_steps=40, ts_model="lag",
                            weight_increment=0.05, bound_displacement=0.02,
                            bound_rotation=0.05)
    rng = np.random.default_rng(11)
    q_ps, u_prev = rng.normal(0, 0.005, 6), rng.normal(0, 0.005, 6)
    ref = rng.normal(0, 0.01, (3, 6))
    ref[:, 0] = 0.03                       # x must exceed its 0.02 m bound to track
    a, b = _tracking_oracle(params, q_ps, ref, u_prev)
    bound = np.tile([0.02] * 3 + [0.05] * 3, 3)
    qp = make_backend("quadprog")
    want, _ = qp.solve(a.T @ a, -a.T @ b, -bound, bound)
    unconstrained = np.linalg.lstsq(a, b, rcond=None)[0]
    assert np.max(np.abs(unconstrained) - bound) > 0.02   # the bound matters; measured 0.0376
    for backend in ("daqp", "osqp"):
        coord = TrackingMPC(TrackingParams(**{**params.__dict__, "backend": backend}))
        u, ok = coord.plan(q_ps, ZERO6, np.full(4, 1742.0), ref, u_prev)
        assert ok
        # measured: max |u| / bound - 1 = 2.2e-16 (daqp), 0 (osqp)
        assert np.all(np.abs(u.ravel()) <= bound * (1 + 1e-9))
        # it sits on the bound; measured max |u| - bound 3.5e-18 (daqp), 0 (osqp)
        assert np.max(np.abs(u.ravel()) - bound) > -1e-12
        # another solver's code path: 1e-9 of the size (max |want| 0.05).
        # measured: max |diff| 3.5e-18 (daqp), 6.9e-18 (osqp); 3 bounds active
        np.testing.assert_allclose(u.ravel(), want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


# ---------------------------------------------------------------- registry and end to end


def test_every_kind_is_registered_and_builds():
    for kind in KINDS:
        assert kind in coordinators.BUILDERS
        scenario = scenarios.load("mujoco", [f"controller.kind={kind}"])
        assert coordinators.make_coordinator(scenario) is not None


@pytest.fixture(scope="module")
def mujoco_runs():
    return {kind: runner.execute(scenarios.load("mujoco", ["run.duration=3",
                                                           f"controller.kind={kind}"]),
                                 plots=False)
            for kind in KINDS}


def test_every_kind_runs_on_the_mujoco_plant(mujoco_runs):
    regulation = set(runner.execute(scenarios.load("mujoco", ["run.duration=0.2"]),
                                    plots=False))
    for kind, metrics in mujoco_runs.items():
        assert set(metrics) == regulation, kind
        if kind != "naive":
            assert metrics["status"] == "completed", (kind, metrics["status"])
        else:
            assert metrics["status"] == "completed" or metrics["status"].startswith("aborted")


def test_compensation_beats_no_compensation(mujoco_runs):
    """Every delay-compensating kind couples the substructures better than naive does."""
    naive = mujoco_runs["naive"]["J2"]["overall"]
    for kind in ("horiuchi", "model_based", "tracking_mpc"):
        # measured on these 3 s runs: J2 naive 9.94 %, horiuchi 0.418 %, model_based 0.420 %,
        # tracking_mpc 0.463 % (21-24x below naive)
        assert mujoco_runs[kind]["J2"]["overall"] < naive / 10, kind
        # and the NS follows the monolithic truth: measured reference error 0.190 % (horiuchi),
        # 0.160 % (model_based), 0.152 % (tracking_mpc) against naive's 13.7 % (72-90x below)
        assert (mujoco_runs[kind]["reference_error"]["overall"]
                < mujoco_runs["naive"]["reference_error"]["overall"] / 30), kind
