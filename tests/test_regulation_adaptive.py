"""The adaptive regulation coordinator (controllers/regulation_adaptive.py) and the TS model fit
(bench/ps/ts_model.py): each equation against an independent oracle, and the estimators on
synthetic plants whose delay and stiffness are known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import linalg, signal

from bench import coordinators, scenarios
from bench.config import DT, ControllerConfig
from bench.errors import ConfigError
from bench.ps.ts_model import TSModel, fit_dof, load_ts_model, save_ts_model
from controllers.base import NSTerms, RunInfo
from controllers.prediction import ns_continuous_model
from controllers.regulation_adaptive import AdaptiveParams, RegulationAdaptive

DELAYS = (103.0, 97.0, 92.0, 84.0, 89.0, 90.0)


def _coupled_expm_prediction(m, f, j, k, c, q, qd, lam_ns, g_ps, h):
    """x(h) of xdot = At x + Bt lam(t) + ct with lam = lam_ns + G (q(t) - q), by expm."""
    at, bt, ct = ns_continuous_model(m, f, j, k, c, q, qd)
    ac = at.copy()
    ac[:, :6] += bt @ g_ps
    cc = ct + bt @ (lam_ns - g_ps @ q)
    aug = np.zeros((13, 13))
    aug[:12, :12] = ac
    aug[:12, 12] = cc
    return (linalg.expm(aug * h) @ np.concatenate([q, qd, [1.0]]))[:12]


@pytest.mark.parametrize("seed", [0, 1])
def test_command_is_the_coupled_ns_prediction_over_each_delay(seed, ns_sample):
    """(A3) with the NS coupled to its cords: the series solution equals expm per DOF."""
    m, f, j, k, c, q, qd = ns_sample(seed)
    rng = np.random.default_rng(seed)
    g_ps = rng.normal(size=(4, 6)) * 2e3
    lam_ns = -1742.0 + rng.normal(size=4) * 20
    lag = (0.0, 0.004, 0.0, 0.01, 0.0, 0.002)
    coord = RegulationAdaptive(AdaptiveParams(dt=DT, n_links=4, delay_steps=DELAYS, lag=lag, adapt=False,
                                              bound_displacement=10.0, bound_rotation=10.0))
    u_ps, _ = coord.step(q, qd, -lam_ns, q, qd, lam_ns, NSTerms(m, f, j, k, c), g_ps)
    for i in range(6):
        x = _coupled_expm_prediction(m, f, j, k, c, q, qd, lam_ns, g_ps, DELAYS[i] * DT)
        want = x[i] + lag[i] * x[6 + i]
        # order-6 series against expm: omega h <= ~1 here, measured error < 1e-7 of the motion
        assert abs(u_ps[i] - want) <= 1e-6 * (abs(want - q[i]) + 1e-6), i


def _free_terms():
    """NS terms of a free box (M = 550 I, no forces, no stiffness): q(h) = q + h qd."""
    m = np.diag([550.0] * 3 + [60.0] * 3)
    z6 = np.zeros((6, 6))
    return NSTerms(m, np.zeros(6), np.zeros((4, 6)), z6, z6)


def test_force_is_predicted_one_control_step_ahead():
    """(A1) with a pure-delay model: u_NS = -(lam_PS - G (u(k+1-D) - u(k-D)))."""
    d = (5.0, 6.0, 7.0, 8.0, 9.0, 10.0)
    coord = RegulationAdaptive(AdaptiveParams(dt=DT, n_links=4, delay_steps=d, adapt=False,
                                              delay_range=1))
    terms = _free_terms()
    rng = np.random.default_rng(3)
    g_ps = rng.normal(size=(4, 6)) * 3e3
    commands = []
    for step in range(30):
        q_ns = rng.normal(size=6) * 1e-3
        qd_ns = rng.normal(size=6) * 1e-2
        lam_ps = 1742.0 + rng.normal(size=4)
        u_ps, u_ns = coord.step(q_ns, qd_ns, lam_ps, q_ns, qd_ns, -lam_ps, terms, g_ps)
        commands.append(u_ps.copy())
        np.testing.assert_allclose(u_ps, q_ns + np.array(d) * DT * qd_ns, rtol=1e-12,
                                   atol=1e-15)
        u = np.array(commands)
        inc = np.array([(u[step + 1 - int(di), i] if step + 1 - int(di) >= 0 else 0.0)
                        - (u[step - int(di), i] if step - int(di) >= 0 else 0.0)
                        for i, di in enumerate(d)])
        np.testing.assert_allclose(u_ns, -(lam_ps - g_ps @ inc), rtol=1e-12)


def _closed_loop(coord, true_delay, true_scale, steps, g_ps, seed=0):
    """Drive ``coord`` with a multi-sine NS (faded in from rest) and a pure-delay plant
    y(k) = u(k - D_true),
    lam_PS = 1742 - true_scale G y (+ noise): the estimates' synthetic test bed."""
    terms = _free_terms()
    rng = np.random.default_rng(seed)
    freqs = np.array([0.44, 0.87, 1.1, 2.2])
    phases = rng.uniform(0, 2 * np.pi, (6, 4))
    hist = np.zeros((steps + 1, 6))
    for k in range(steps):
        t = k * DT
        arg = 2 * np.pi * freqs[None, :] * t + phases
        fade = 0.5 - 0.5 * math.cos(math.pi * min(1.0, t / 0.25))   # start at rest
        q_ns = fade * 2e-3 * (np.sin(arg) - np.sin(phases)).sum(axis=1)
        qd_ns = fade * 2e-3 * (2 * np.pi * freqs[None, :] * np.cos(arg)).sum(axis=1)
        y = np.array([hist[k - int(d), i] if k >= d else 0.0 for i, d in enumerate(true_delay)])
        y += rng.normal(size=6) * 1e-6
        lam = 1742.0 - true_scale * g_ps @ y + rng.normal(size=4) * 0.1
        u_ps, _ = coord.step(y, np.zeros(6), lam, q_ns, qd_ns, -lam, terms, g_ps)
        hist[k] = u_ps
    return coord


def test_delay_and_stiffness_estimates_converge_and_can_be_frozen():
    true_delay = tuple(d + s for d, s in zip(DELAYS, (15, -15, 10, -10, 5, 0)))
    g_ps = np.abs(np.random.default_rng(1).normal(size=(4, 6))) * 2e3
    params = AdaptiveParams(dt=DT, n_links=4, delay_steps=DELAYS, adapt_start=0.2, memory=1.0,
                            delay_rate=20.0, stiffness_rate=0.5)
    coord = RegulationAdaptive(params)
    coord.bind(RunInfo(dt=DT, steps=8192, delay_steps=tuple(map(int, DELAYS)),
                       load=np.zeros((8193, 3)), mass=550.0, link_names=("1", "2", "3", "4"),
                       pretension=np.full(4, 1742.0), link_stiffness=np.full(4, 1e4)))
    coord.reset()
    _closed_loop(coord, true_delay, 1.3, 8192, g_ps)
    # measured: delays within 0.02 steps, stiffness factor within 4e-4 after 4 s
    np.testing.assert_allclose(coord.delay, true_delay, atol=0.2)
    assert abs(coord.stiffness - 1.3) < 0.01
    series, summary = coord.diagnostics(8192)
    assert series["delay_steps"].shape == (8192, 6)
    assert np.all(np.abs(np.diff(series["delay_steps"], axis=0)) <= 20.0 * DT + 1e-12)
    assert np.all(np.abs(np.diff(series["stiffness_factor"])) <= 0.5 * DT + 1e-12)
    # the summary's final x delay, within 0.01 step of the true one (measured: 0.0049)
    assert summary["delay_final_steps"]["x"] == pytest.approx(true_delay[0], rel=0, abs=0.01)
    frozen = _closed_loop(RegulationAdaptive(AdaptiveParams(dt=DT, n_links=4, delay_steps=DELAYS,
                                                            adapt=False)),
                          true_delay, 1.3, 2048, g_ps)
    np.testing.assert_array_equal(frozen.delay, DELAYS)
    assert frozen.stiffness == 1.0


@pytest.mark.parametrize("delay,tau", [(80, 0.0), (70, 0.006), (40, 0.02)])
def test_ts_model_fit_recovers_delay_and_lag(delay, tau):
    """Records generated by scipy.signal.lfilter (the lag) and a shift (the delay)."""
    rng = np.random.default_rng(delay)
    u = signal.lfilter(*signal.butter(2, 8.0, fs=1 / DT), rng.normal(size=8192)) * 1e-2
    if tau > 0:
        e = math.exp(-DT / tau)
        w = signal.lfilter([1 - e], [1, -e], u)
    else:
        w = u
    y = np.concatenate([np.zeros(delay), w[:-delay]]) + rng.normal(size=8192) * 1e-7
    d, tau_fit, _ = fit_dof(u, y)
    assert d == delay
    # the fit picks from the 0.25 ms grid FIT_LAGS, on which each tau lies: measured |error|
    # 0 s; 1e-4 s (under half a grid step) holds it to that grid point
    assert tau_fit == pytest.approx(tau, rel=0, abs=1e-4)


def test_ts_model_file_round_trip_and_errors(tmp_path):
    model = TSModel(delay_steps=(80.0, 81.0, 78.0, 70.0, 75.0, 76.0),
                    lag=(0.01, 0.01, 0.008, 0.006, 0.006, 0.006))
    path = tmp_path / "ts_model.json"
    save_ts_model(model, path)
    back = load_ts_model(path)
    assert back.delay_steps == model.delay_steps and back.lag == model.lag
    scenario = scenarios.load("mujoco-adaptive", [f"controller.ts_model_file={path}"])
    params = coordinators.adaptive_params(scenario.controller)
    assert params.delay_steps == model.delay_steps and params.lag == model.lag
    with pytest.raises(ConfigError, match="controller.ts_model_file"):
        coordinators.adaptive_params(ControllerConfig(ts_model_file=str(tmp_path / "none")))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"dofs": {"x": {}}}))
    with pytest.raises(ConfigError, match="not a ts_model.json"):
        load_ts_model(bad)


def test_the_builtin_scenario_builds_the_adaptive_coordinator():
    scenario = scenarios.load("mujoco-adaptive")
    coord = coordinators.make_coordinator(scenario)
    assert isinstance(coord, RegulationAdaptive)
    assert coord.params.delay_steps == DELAYS and coord.params.adapt
    assert scenarios.load("mujoco").controller.kind == "regulation"


def test_run_directory_plot_of_the_estimates(tmp_path):
    from bench.app import plots

    n = 500
    series = {"t": np.arange(n) * DT,
              "coordinator_delay_steps": np.tile(np.array(DELAYS), (n, 1)),
              "coordinator_ts_gain": np.ones((n, 6)),
              "coordinator_stiffness_factor": np.linspace(1.0, 0.9, n)}
    path = plots.plot_adaptation(tmp_path, series)
    assert path is not None and path.stat().st_size > 10_000
    assert plots.plot_adaptation(tmp_path, {"t": series["t"]}) is None
    assert path in plots.plot_run(tmp_path, series)


def test_identify_writes_a_loadable_ts_model(tmp_path):
    """rtht identify's ts_model.json: its delay + lag (in steps) is the cross-correlation lag
    of delay.json to within a few steps (measured: 0.5, 0.5, 0.8, 0.5, 0.5, 0.8)."""
    from bench.analysis.identify import run_identification

    summary = run_identification(scenarios.load("mujoco"), tmp_path)
    model = load_ts_model(tmp_path / "ts_model.json")
    for i, name in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        lumped = model.delay_steps[i] + model.lag[i] / DT
        assert abs(lumped - summary["lag_steps"][name]) < 3.0, name


def test_a_delay_below_two_steps_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match="controller.delay_steps"):
        coordinators.adaptive_params(ControllerConfig(delay_steps=(1, 97, 92, 84, 89, 90)))


# -- general horizon N > 1, (A4)-(A6) ----------------------------------------------------------

def _horizon_run(params, steps=40, seed=5):
    """Drive a coordinator with random NS states on a free box; returns the (u_ps, u_ns)."""
    from controllers.regulation_adaptive import RegulationAdaptive as Coord

    coord = Coord(params)
    terms = _free_terms()
    rng = np.random.default_rng(seed)
    g_ps = rng.normal(size=(4, 6)) * 3e3
    out = []
    for _ in range(steps):
        q_ns = rng.normal(size=6) * 1e-3
        qd_ns = rng.normal(size=6) * 1e-2
        lam_ps = 1742.0 + rng.normal(size=4)
        u_ps, u_ns = coord.step(q_ns, qd_ns, lam_ps, q_ns, qd_ns, -lam_ps, terms, g_ps)
        out.append(np.concatenate([u_ps, u_ns]))
    return coord, np.array(out)


SHORT = (5.0, 6.0, 7.0, 8.0, 9.0, 10.0)


def test_default_horizon_is_one_and_the_n1_path_is_the_kernel():
    """adaptive_horizon defaults to 1, and N = 1 builds no QP backend (the clipped closed form
    of the kernel is the whole step, so the default and mujoco-adaptive are unchanged)."""
    params = coordinators.adaptive_params(scenarios.load("mujoco-adaptive").controller)
    assert params.horizon == 1
    assert RegulationAdaptive(params)._qp is None


@pytest.mark.parametrize("backend", ["closed_form", "daqp", "osqp"])
def test_horizon_with_zero_increment_weight_reproduces_n1(backend):
    """W = 0: (A6) is separable, so its first input is the N = 1 step's, every step
    (the table's later targets (A4) and the held forces (A5) change nothing)."""
    base = dict(dt=DT, n_links=4, delay_steps=SHORT, lag=(0.0, 0.004, 0.0, 0.01, 0.0, 0.002),
                adapt=False, delay_range=1)
    _, one = _horizon_run(AdaptiveParams(**base))
    coord, three = _horizon_run(AdaptiveParams(**base, horizon=3, backend=backend))
    assert coord.solver_failures == 0
    # measured: max relative difference 4.3e-16 (every backend: the bounds are inactive)
    np.testing.assert_allclose(three, one, rtol=1e-12, atol=1e-15)


def _stacked_case(seed, n_h=4):
    from controllers.regulation_adaptive import stacked_problem

    rng = np.random.default_rng(seed)
    target_ps = rng.normal(size=(n_h, 6)) * 1e-3
    target_ns = 1742.0 + rng.normal(size=(n_h, 4)) * 30
    gain = 1.0 + 0.1 * rng.normal(size=6)
    u_prev = np.concatenate([rng.normal(size=6) * 1e-3, -1742.0 + rng.normal(size=4) * 30])
    return stacked_problem, target_ps, target_ns, gain, u_prev


def _solved_horizon(params, target_ps, target_ns, gain, u_prev):
    """A coordinator whose horizon QP (A6) has been solved once for the given targets (A4),
    (A5), TS gains and previous input."""
    coord = RegulationAdaptive(params)
    coord._target_ps[:] = target_ps
    coord._target_ns[:] = target_ns
    coord.gain[:] = gain
    coord._u_prev[:] = u_prev
    coord._has_prev = True
    coord._solve_horizon()
    return coord


@pytest.mark.parametrize("backend", ["closed_form", "daqp", "osqp"])
def test_horizon_qp_matches_the_least_squares_oracle(backend):
    """W > 0, inactive bounds: the first input of the backend's QP equals numpy.linalg.lstsq
    of the stacked residuals (A6), and the later inputs really differ from N = 1."""
    stacked_problem, target_ps, target_ns, gain, u_prev = _stacked_case(0)
    params = AdaptiveParams(dt=DT, n_links=4, delay_steps=SHORT, horizon=4, backend=backend,
                            weight_increment=1e5)
    coord = _solved_horizon(params, target_ps, target_ns, gain, u_prev)
    r, b = stacked_problem(target_ps, target_ns, gain, u_prev, params)
    z = np.linalg.lstsq(r, b, rcond=None)[0]
    assert coord.solver_failures == 0
    # measured: |error| 2.5e-13 m (table), 2.0e-12 N (force), every backend
    np.testing.assert_allclose(coord.u_ps, z[:6], rtol=0, atol=1e-10)
    np.testing.assert_allclose(coord.u_ns, z[6:10], rtol=0, atol=1e-8)
    # coupling: not the separable answer (measured: 2.3e-4 m away from it)
    assert np.max(np.abs(coord.u_ps - target_ps[0] / gain)) > 1e-5


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_horizon_qp_respects_an_active_bound(backend):
    """A table target beyond bound_displacement: the QP keeps |u| <= bound, and its first
    input is quadprog's (a second solver) on the same scaled QP."""
    from controllers.qp import make_backend

    stacked_problem, target_ps, target_ns, gain, u_prev = _stacked_case(1, n_h=3)
    target_ps[:, 0] = 0.3                       # beyond bound_displacement = 0.2 m
    target_ps[:, 4] = -0.5                      # beyond bound_rotation = 0.35 rad
    params = AdaptiveParams(dt=DT, n_links=4, delay_steps=SHORT, horizon=3, backend=backend,
                            weight_increment=1e5)
    coord = _solved_horizon(params, target_ps, target_ns, gain, u_prev)
    assert coord.solver_failures == 0
    assert abs(coord.u_ps[0]) <= 0.2 * (1 + 1e-9) and abs(coord.u_ps[4]) <= 0.35 * (1 + 1e-9)
    assert abs(coord.u_ps[0]) > 0.19            # the bound is active, not a wide miss
    r, b = stacked_problem(target_ps, target_ns, gain, u_prev, params)
    rs = r * coord._scale_h
    h = rs.T @ rs
    g = -(rs.T @ b)
    norm = np.max(np.diag(h))
    n = h.shape[0]
    v, status = make_backend("quadprog").solve(h / norm, g / norm, -np.ones(n), np.ones(n))
    assert status == 0
    z = v * coord._scale_h
    # measured: |difference| 0 (daqp, osqp: the bound rows are exact, the rest unconstrained)
    np.testing.assert_allclose(coord.u_ps, z[:6], atol=1e-6 * 0.2)
    np.testing.assert_allclose(coord.u_ns, z[6:10], atol=1e-6 * 2e4)


def test_a_failed_horizon_solve_keeps_the_clipped_n1_inputs():
    class Failing:
        name = "failing"

        def solve(self, h, g, lb, ub):
            return np.zeros(g.shape[0]), 5

    base = dict(dt=DT, n_links=4, delay_steps=SHORT, adapt=False, delay_range=1)
    _, one = _horizon_run(AdaptiveParams(**base), steps=5)
    coord = RegulationAdaptive(AdaptiveParams(**base, horizon=3, backend="daqp"))
    coord._qp = Failing()
    terms = _free_terms()
    rng = np.random.default_rng(5)
    g_ps = rng.normal(size=(4, 6)) * 3e3
    for step in range(5):
        q_ns = rng.normal(size=6) * 1e-3
        qd_ns = rng.normal(size=6) * 1e-2
        lam_ps = 1742.0 + rng.normal(size=4)
        u_ps, u_ns = coord.step(q_ns, qd_ns, lam_ps, q_ns, qd_ns, -lam_ps, terms, g_ps)
        np.testing.assert_allclose(np.concatenate([u_ps, u_ns]), one[step], rtol=1e-12)
    assert coord.solver_failures == 5


def test_horizon_config_errors():
    with pytest.raises(ConfigError, match="controller.adaptive_horizon"):
        scenarios.load("mujoco-adaptive", ["controller.adaptive_horizon=0"])


def test_mujoco_run_with_a_horizon_of_three(tmp_path):
    """End to end: 3 s of mujoco-adaptive with N = 3 solved by DAQP completes."""
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "mujoco-adaptive",
                           "--set", "run.duration=3", "--set", "controller.adaptive_horizon=3",
                           "--set", "controller.backend=daqp", "--out", str(out), "--quiet",
                           "--force"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["solver_failures"] == 0
    assert metrics["J2"]["overall"] < 1.0          # %, a coupled run (measured: see README)
