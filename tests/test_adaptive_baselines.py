"""The adaptive baselines ``ats`` (controllers/ats.py) and ``rls_fir`` (controllers/rls_fir.py).

Oracles: for ATS, a command that is a known linear filter of the measured response
(u = a0 x + a1 x' + a2 x'' with the compensator's own backward differences), so the
least-squares coefficients are a0..a2 in closed form, and scipy's ``cont2discrete`` for its
filter; for RLS-FIR, batch least squares (numpy.linalg.lstsq) on the same rows, with the
initial parameters as prior rows (exact) or without them (a bound derived from the
forgetting factor and the initial covariance), and scipy's ``sosfilt`` for its filter.
End to end: both kinds through the real CLI on the mujoco plant.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from bench import coordinators, scenarios
from bench.config import COORDINATOR_KINDS, DT
from bench.errors import ConfigError
from controllers.ats import ATSCoordinator, ATSParams, butterworth_zoh, normal_solve3
from controllers.rls_fir import (
    RLSFIRCoordinator,
    RLSFIRParams,
    butterworth_sos,
    calibrate,
    chirp,
    regressor,
    rls_update,
    sos_step,
)

ZERO6 = np.zeros(6)


def multisine(steps: int, amplitude: float = 0.004) -> np.ndarray:
    """(steps, 6) a sum of four sines (0.7, 1.9, 4.3, 8.1 Hz), each DOF its own phases."""
    t = np.arange(steps) * DT
    freqs = np.array([0.7, 1.9, 4.3, 8.1])
    x = np.empty((steps, 6))
    for i in range(6):
        phases = 0.3 * i + np.arange(4)
        x[:, i] = amplitude * np.sin(2 * np.pi * freqs * t[:, None] + phases).sum(axis=1)
    return x


def known_filter(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """u = a0 x + a1 Dx + a2 D^2 x, D the backward difference / DT from rest (as ATS's)."""
    v = np.diff(x, axis=0, prepend=0.0) / DT
    acc = np.diff(v, axis=0, prepend=0.0) / DT
    return a[0] * x + a[1] * v + a[2] * acc


# ---------------------------------------------------------------------------------- ATS


def test_ats_filter_is_the_zoh_butterworth():
    """The state-space filter has the transfer function of MATLAB's c2d(butter(6, 2 pi 20,
    's'), dt) (scipy's cont2discrete on the analog transfer function as the oracle)."""
    Ad, Bd, C = butterworth_zoh(6, 20.0, DT)
    b, a = signal.butter(6, 2 * np.pi * 20.0, analog=True)
    num, den, _ = signal.cont2discrete((b, a), DT, method="zoh")
    for f in (0.5, 5.0, 20.0, 100.0):
        z = np.exp(2j * np.pi * f * DT)
        mine = C @ np.linalg.solve(z * np.eye(6) - Ad, Bd)
        want = np.polyval(num[0], z) / np.polyval(den, z)
        # measured |diff| <= 9.2e-8 (the oracle's 6th-order polynomial coefficients are the
        # ill-conditioned side); the response itself is 0.707 at the cutoff
        assert abs(mine - want) < 1e-6, f
    # unit DC gain; measured |1 - gain| 3.3e-15
    assert abs(C @ np.linalg.solve(np.eye(6) - Ad, Bd) - 1.0) < 1e-12


def test_ats_recovers_the_coefficients_of_a_known_filter():
    """Command u = a0 x + a1 x' + a2 x'' of the measured x: the fit is a0..a2 exactly (the
    Butterworth filter and the differences are linear, from rest, so they commute)."""
    a_true = np.array([1.05, 0.045, 0.0011])           # inside the published ranges
    coord = ATSCoordinator(ATSParams())
    x = multisine(3 * 2048)
    u = known_filter(x, a_true)
    for k in range(len(x)):
        coef = coord.observe(x[k], u[k])
    assert coord.triggered.all()
    # measured: max relative error 2.3e-13 (rounding of the 3 x 3 normal equations)
    np.testing.assert_allclose(coef, np.tile(a_true, (6, 1)), rtol=1e-9, atol=0)


def test_ats_bounds_and_rate_limits_hold():
    """A filter outside P_range (a0 = 1.3, a1 = 80 ms): the coefficients stop at the range's
    edges, never leave it, and move by at most MRC per step."""
    params = ATSParams()
    lo = np.array([r[0] for r in params.a_range])
    hi = np.array([r[1] for r in params.a_range])
    mrc = np.array(params.rate_limit)
    a_true = np.array([1.3, 0.080, 0.0011])
    coord = ATSCoordinator(params)
    x = multisine(3 * 2048)
    u = known_filter(x, a_true)
    prev = coord.coef.copy()
    for k in range(len(x)):
        coef = coord.observe(x[k], u[k]).copy()
        assert np.all(coef >= lo) and np.all(coef <= hi), k
        # the rate limit: exact up to one rounding of the sum prev + MRC
        assert np.all(np.abs(coef - prev) <= mrc * (1 + 1e-12) + 1e-15), k
        prev = coef
    # the fit wanted more: a0 and a1 sit on their upper bounds
    np.testing.assert_array_equal(coef[:, 0], hi[0])
    np.testing.assert_array_equal(coef[:, 1], hi[1])


def test_ats_waits_for_the_threshold():
    """Below the threshold nothing adapts (the initial coefficients stay); above it starts."""
    params = ATSParams()
    coord = ATSCoordinator(params, delay_steps=(103, 97, 92, 84, 89, 90))
    x = multisine(2048, amplitude=1e-6)                # peak |x| 4e-6 < 3.49e-5 rad, 2.54e-4 m
    u = known_filter(x, np.array([1.05, 0.045, 0.0011]))
    for k in range(len(x)):
        coord.observe(x[k], u[k])
    assert not coord.triggered.any()
    a1 = np.array([103, 97, 92, 84, 89, 90]) * DT      # ATS_setup.m: a1 = the expected delay
    np.testing.assert_array_equal(coord.coef, np.column_stack([np.ones(6), a1, a1 ** 2 / 2]))
    big = multisine(512, amplitude=1e-3)               # peak 4e-3 above both thresholds
    for k in range(len(big)):
        coord.observe(big[k], big[k])
    assert coord.triggered.all()


def test_ats_singular_normal_equations_are_reported():
    out = np.zeros(3)
    assert not normal_solve3(np.ones((3, 3)), np.ones(3), out)       # rank 1
    assert not normal_solve3(np.zeros((3, 3)), np.ones(3), out)
    A = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    assert normal_solve3(A, np.array([1.0, 2.0, 3.0]), out)
    # measured |diff| 0 against numpy's LAPACK solve
    np.testing.assert_allclose(out, np.linalg.solve(A, [1.0, 2.0, 3.0]), rtol=1e-12)


# ------------------------------------------------------------------------------ RLS-FIR


def _rls(theta0, P0, rows, targets, lam):
    theta, P = theta0.copy(), P0.copy()
    n = theta.size
    g, Pphi = np.zeros(n), np.zeros(n)
    for phi, y in zip(rows, targets):
        rls_update(theta, P, np.ascontiguousarray(phi), float(y), lam, g, Pphi)
    return theta, P


@pytest.mark.parametrize("lam", [1.0, 0.995])
def test_rls_is_batch_least_squares(lam):
    """RLS from (theta0, P0) with forgetting lambda over N rows minimises
    sum_j lam^(N-1-j) e_j^2 + lam^N (theta - theta0)^T P0^-1 (theta - theta0): lstsq on the
    weighted rows and the prior rows agrees to rounding; plain weighted lstsq (no prior)
    within the bound |d| <= lam^N / delta |theta_w - theta0| / lambda_min(A_w + lam^N/delta I)
    of the prior's pull (P0 = delta I)."""
    rng = np.random.default_rng(7)
    N, n, delta = 400, 4, 1.0e3
    rows = rng.standard_normal((N, n))
    theta_true = np.array([2.0, -1.0, 0.5, 0.25])
    targets = rows @ theta_true + 0.01 * rng.standard_normal(N)
    theta0, P0 = np.array([1.0, 0.0, 0.0, 0.0]), delta * np.eye(n)
    theta, P = _rls(theta0, P0, rows, targets, lam)

    w = np.sqrt(lam ** (N - 1 - np.arange(N)))
    prior = math.sqrt(lam ** N / delta)
    A = np.vstack([rows * w[:, None], prior * np.eye(n)])
    b = np.concatenate([targets * w, prior * theta0])
    with_prior = np.linalg.lstsq(A, b, rcond=None)[0]
    # measured max |diff| 1.6e-15 (lam 1), 2.0e-14 (lam 0.995)
    np.testing.assert_allclose(theta, with_prior, rtol=0, atol=1e-12)
    # P is the inverse of the weighted information matrix; measured max |diff| / max |P|
    # 1.1e-11 (lam 1), 3.5e-11 (lam 0.995): the small entries carry the large ones' rounding
    P_want = np.linalg.inv(A.T @ A)
    np.testing.assert_allclose(P, P_want, rtol=0, atol=1e-9 * np.abs(P_want).max())

    plain = np.linalg.lstsq(rows * w[:, None], targets * w, rcond=None)[0]
    Aw = (rows * w[:, None]).T @ (rows * w[:, None])
    bound = (lam ** N / delta) * np.linalg.norm(plain - theta0) / np.linalg.eigvalsh(
        Aw + lam ** N / delta * np.eye(n))[0]
    # measured |d| / bound: 0.93 (lam 1), 0.83 (lam 0.995); bound 4.5e-6 resp. 1.4e-6
    assert np.linalg.norm(theta - plain) <= bound
    assert np.linalg.norm(theta - plain) > 0.1 * bound   # the prior does pull: not vacuous


def test_rls_filter_is_the_digital_butterworth():
    """sos_step over a random record equals scipy's sosfilt of butter(4, 20 / (fs / 2))."""
    sos = butterworth_sos(4, 20.0, DT)
    b, a = signal.butter(4, 20.0 / (0.5 / DT))
    x = np.random.default_rng(3).standard_normal(4000)
    z = np.zeros((sos.shape[0], 2))
    mine = np.array([sos_step(sos, z, v) for v in x])
    np.testing.assert_allclose(signal.sosfreqz(sos, [0.1, 0.3])[1],
                               signal.freqz(b, a, [0.1, 0.3])[1], rtol=1e-9)
    # measured max |diff| 0 (the same recursion, another implementation)
    np.testing.assert_allclose(mine, signal.sosfilt(sos, x), rtol=0, atol=1e-13)


def test_calibration_without_delay_is_the_identity():
    """Offline calibration on a plant without delay: the inverse model is u = x_m."""
    theta0, P0 = calibrate(RLSFIRParams(), 0)
    # measured max |theta0 - e1| 5.8e-15 (lstsq; cond(Gamma) about 1e5 at 2-step taps)
    np.testing.assert_allclose(theta0, [1.0, 0.0, 0.0, 0.0], rtol=0, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(P0) > 0)


@pytest.mark.parametrize("spacing, rtol", [(31, 1e-9), (2, 1e-4)])
def test_rls_fir_coordinator_is_batch_least_squares(spacing, rtol):
    """A run on a delay plant (gain 1.1, 20 steps, sensor noise): the compensator's final FIR
    equals lstsq on the calibration rows (its initial parameters, P0 = (G0^T G0)^-1, lambda 1)
    stacked on the rows it saw: the filtered measured regressor against the filtered command,
    both rebuilt here with scipy's sosfilt from the logged signals."""
    params = RLSFIRParams(tap_spacing=spacing)
    d, K = 20, 4096
    coord = RLSFIRCoordinator(params, (d,) * 6)
    t = np.arange(K) * DT
    target = (0.01 * np.sin(2 * np.pi * 1.3 * t[:, None] + np.arange(6))
              + 0.004 * np.sin(2 * np.pi * 3.7 * t[:, None]))
    rng = np.random.default_rng(0)
    U, Y = np.zeros((K, 6)), np.zeros((K, 6))
    for k in range(K):
        Y[k] = 1.1 * (U[k - d] if k >= d else 0.0) + 1e-5 * rng.standard_normal(6)
        U[k] = coord.step(Y[k], ZERO6, np.zeros(4), target[k], ZERO6, np.zeros(4), None,
                          None)[0]
    sos = butterworth_sos(params.filter_order, params.filter_cutoff, DT)
    n, s = params.taps, params.tap_spacing
    x_t = chirp(params.calibration_f0, params.calibration_f1, params.calibration_duration, DT,
                params.calibration_amplitude)
    G0 = regressor(np.concatenate([np.zeros(d), x_t[:-d]]), n, s)
    for i in (0, 3):
        xm = signal.sosfilt(sos, Y[:, i])
        uf = signal.sosfilt(sos, U[:, i])
        rows = regressor(np.concatenate([np.zeros((n - 1) * s), xm]), n, s)
        # updates at steps 1..K-1 use the pairs of steps 0..K-2
        A = np.vstack([G0, rows[:K - 1]])
        b = np.concatenate([x_t[(n - 1) * s:], uf[:K - 1]])
        want = np.linalg.lstsq(A, b, rcond=None)[0]
        # measured max |diff| / max |want|: 1.1e-14 (spacing 31, cond(A) 60); 8.8e-7
        # (spacing 2, cond(A) 2.6e5: the recursion's rounding grows with the conditioning)
        np.testing.assert_allclose(coord.theta[i], want, rtol=rtol,
                                   atol=rtol * np.abs(want).max())


# ------------------------------------------------------------------------- both kinds


def _coordinator(kind: str, extra=()):
    scenario = scenarios.load("mujoco", [f"controller.kind={kind}", *extra])
    return coordinators.make_coordinator(scenario)


@pytest.mark.parametrize("kind", ["ats", "rls_fir"])
def test_reset_restores_the_initial_state(kind):
    """A run, reset(), the same run again: bit-identical commands, initial estimates back."""
    coord = _coordinator(kind)
    x = multisine(3000, amplitude=2e-3)
    lam = np.full(6, 1742.0)                           # six links: u_ns follows lam_ps's shape
    first = []
    for k in range(len(x)):
        u_ps, u_ns = coord.step(x[k], ZERO6, lam, x[k], ZERO6, np.zeros(6), None, None)
        first.append(u_ps.copy())
        assert u_ns.shape == (6,) and np.array_equal(u_ns, -lam)
    state = coord.coef if kind == "ats" else coord.theta
    initial = coord.coef0 if kind == "ats" else coord.theta0
    assert not np.array_equal(state, initial)          # it did adapt
    coord.reset()
    np.testing.assert_array_equal(state, initial)
    again = [coord.step(x[k], ZERO6, lam, x[k], ZERO6, np.zeros(6), None, None)[0].copy()
             for k in range(len(x))]
    np.testing.assert_array_equal(np.array(again), np.array(first))


def test_registered_and_configured():
    for kind in ("ats", "rls_fir"):
        assert kind in COORDINATOR_KINDS and kind in coordinators.BUILDERS
    ats = _coordinator("ats", ["controller.ats_initial_a1=0.02"])
    np.testing.assert_array_equal(ats.coef0[:, 1], 0.02)
    np.testing.assert_array_equal(ats.coef0[:, 2], 0.0002)
    assert ats.params.window == 2048 and ats.params.skip == 16
    rls = _coordinator("rls_fir", ["controller.rls_taps=3", "controller.rls_initial=identity"])
    np.testing.assert_array_equal(rls.theta0, np.tile([1.0, 0.0, 0.0], (6, 1)))
    with pytest.raises(ConfigError, match="controller.ats_a1_range"):
        scenarios.load("mujoco", ["controller.ats_a1_range=[0.06, 0.0]"])
    with pytest.raises(ConfigError, match="controller.rls_forgetting"):
        scenarios.load("mujoco", ["controller.rls_forgetting=1.5"])


def test_both_kinds_are_in_the_league():
    from bench.app.sweeps.spec import coordinator_entries

    ids = {entry[0] for entry in coordinator_entries()}
    assert {"ats", "rls_fir"} <= ids


#: This checkout, first on the path of the CLI's process (whatever else is installed).
ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, cwd):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    return subprocess.run([sys.executable, "-m", "bench", *args], check=False, capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=900)


@pytest.mark.parametrize("kind", ["ats", "rls_fir"])
def test_end_to_end_through_the_cli(kind, tmp_path):
    """A 2 s run on the mujoco plant (the pulse moved to 1 s so that the reference error is
    defined) exits 0 with finite indices."""
    out = tmp_path / kind
    proc = _cli("run", "--set", f"controller.kind={kind}", "--set", "run.duration=2",
                "--set", "ns.pulse_center=1.0", "--quiet", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    for index in ("J2", "J3", "reference_error"):
        assert math.isfinite(metrics[index]["overall"]), index
    assert all(math.isfinite(metrics["J2"][d]) for d in ("x", "y", "z", "roll", "pitch", "yaw"))
    assert metrics["coordinator"]["final"]["x"]


def test_bad_value_exits_2_naming_the_key(tmp_path):
    proc = _cli("run", "--set", "controller.kind=ats", "--set", "controller.ats_skip=0",
                "--quiet", "--out", str(tmp_path / "x"), cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "controller.ats_skip" in lines[0]
