"""The monolithic reference (NS + linear-elastic cords, paper eqs (8), (14), (18)): rest at the
equilibrium, energy conservation of the nonlinear model, the linearized model about q = 0."""

from __future__ import annotations

import numpy as np
import pytest

from bench import scenarios
from bench.config import DT, Scenario
from bench.ns import generated as gen
from bench.ns import reference
from bench.ns.model import cord_parameters, load_parameters, ns_parameters

#: The paper's layout: empty link tables select its generated four-cord code.
PAPER, PAPER_CORDS = np.zeros((0, 6)), np.zeros((0, 9))

EPS = np.finfo(float).eps
#: Central-difference step of the linearization checks; truncation h^2/6 |r'''| is negligible,
#: the rounding error eps |r| / h dominates (|r| the size of the terms differenced).
H_FD = 1e-6
FD_ROUNDING_FACTOR = 2.0  # measured: the error is 0.64x the estimate


def _no_load(**ns) -> Scenario:
    return scenarios.replace(Scenario(), {"ns": {"load_x": 0.0, "load_y": 0.0, **ns}})


# ------------------------------------------------------------------ statics


def test_reference_without_load_stays_at_rest():
    """q = 0 with lam = -f0 (eq. (8)) is an equilibrium: over 2 s nothing moves. The only
    driver is the rounding of the force balance, ~eps m g = 1e-12 N, i.e. ~1e-15 m/s^2, which
    moves the box by at most a t^2 / 2 ~ 2e-15 m in 2 s (measured: q, qd and the tension
    error all exactly 0.0)."""
    scenario = scenarios.replace(_no_load(), {"run": {"duration": 2.0}})
    run = reference.simulate(scenario)
    assert run["q"].shape == (scenario.steps, 6)
    assert np.abs(run["q"]).max() < 1e-13
    assert np.abs(run["qd"]).max() < 1e-13
    np.testing.assert_allclose(run["lam"], -scenario.pretension, rtol=1e-14)


# ------------------------------------------------------------------ energy

#: Excitation of the energy test: a short strong pulse at t = 0.3 s (sigma 0.05 s) sets the
#: box swinging in all six coordinates (|q| up to 0.12 m, 0.14 rad); from t = 0.8 s on the pulse
#: is below exp(-50) = 2e-22 of its peak and the system is free.
ENERGY_LOAD = {"load_x": 2000.0, "load_y": -1500.0, "pulse_center": 0.3, "pulse_width": 0.05}
ENERGY_FROM = 0.8
ENERGY_DURATION = 5.0


def _energy_drift(dt: float, yaw_stiffness: float = 0.0) -> tuple[float, float]:
    """(max |E(t) - E(0.8 s)|, max kinetic energy) of the undamped, unloaded reference at dt.

    E = kinetic + gravity (bench.ns.generated.energy) + sum_i (f0 delta_i + k delta_i^2 / 2), the
    potential of the cord tension k delta + f0 (eqs (8)-(9)). The yaw spring k_psi is off: the
    moment -k_psi q_psi a_z with q_psi the Euler yaw has no potential (its generalized forces
    F_psi = -k_psi q_psi c_phi c_theta, F_theta = k_psi q_psi s_phi have a non-zero curl, see
    tests/test_ns_model.py), so with it E (then with k_psi q_psi^2 / 2 added) is not
    conserved whatever the integrator.
    """
    scenario = scenarios.replace(Scenario(), {"ns": {
        "damping_translational": 0.0, "damping_rotational": 0.0, "yaw_stiffness": yaw_stiffness,
        **ENERGY_LOAD}})
    p, lp = ns_parameters(scenario.ns), load_parameters(scenario.ns)
    k, f0 = scenario.cords.stiffness, scenario.pretension
    pc = cord_parameters(scenario, k)
    steps = round(ENERGY_DURATION / dt)
    q, qd, lam = np.zeros((steps, 6)), np.zeros((steps, 6)), np.zeros((steps, 4))
    reference.simulate_nonlinear(p, PAPER, pc, PAPER_CORDS, lp, steps, dt, q, qd, lam)
    start = round(ENERGY_FROM / dt)
    energy, kinetic = [], []
    out = np.zeros(2)
    for qk, uk, lk in zip(q[start:], qd[start:], lam[start:]):
        gen.energy(p, qk, uk, out)
        delta = (-lk - f0) / k
        kinetic.append(out[0])
        energy.append(out[0] + out[1] + np.sum(f0 * delta + 0.5 * k * delta * delta)
                      + 0.5 * yaw_stiffness * qk[5] ** 2)
    energy = np.array(energy)
    assert np.abs(q[start:]).max(axis=0).min() > 5e-3  # every coordinate swings
    return np.abs(energy - energy[0]).max(), max(kinetic)


def test_energy_is_conserved_to_the_order_of_rk4():
    """Measured drift over 4.2 s: 1.5e-9 J at 2 DT, 4.3e-11 J at DT (ratio 35; dt^4 predicts 16,
    the leading term happens to be smaller), against 84 J of kinetic energy. Bound at DT: RK4's
    relative error t w (w dt)^4 / 120 with w = 2 pi 2.2 Hz (highest mode), t = 4.2 s is 1e-9,
    a ceiling; the bound is 3x the measured 5.2e-13 of the kinetic energy. The floor is the
    rounding of E ~ 6e3 J, eps E ~ 1e-12 J, well below both. The ratio must exceed the
    2^4 = 16 of a fourth-order method (measured 34.5)."""
    drift_coarse, kinetic = _energy_drift(2 * DT)
    drift_fine, _ = _energy_drift(DT)
    assert kinetic > 40.0  # a real motion; measured: 84.3 J
    assert drift_fine < 1.5e-12 * kinetic  # measured: 4.37e-11 J = 5.2e-13 x 84.3 J
    assert drift_coarse / drift_fine > 16.0, (drift_coarse, drift_fine)  # measured: 34.5


def test_yaw_spring_of_eq_5_does_not_conserve_energy():
    """With k_psi = 800 N m/rad (eq. (5)) and k_psi q_psi^2 / 2 as its would-be potential, E
    varies by 0.019 J whatever dt (measured at 2 DT and DT, equal to 1.6e-7, and 4.4e8 times
    the drift without the spring): the exchange is physical (non-zero curl), not integration
    error, which is why the test above sets k_psi = 0."""
    yaw = Scenario().ns.yaw_stiffness
    drift_coarse, _ = _energy_drift(2 * DT, yaw)
    drift_fine, _ = _energy_drift(DT, yaw)
    assert drift_fine > 2e8 * _energy_drift(DT)[0]  # measured: 4.4e8
    assert drift_coarse == pytest.approx(drift_fine, rel=3e-7, abs=0)  # measured: 1.65e-7


# ------------------------------------------------------------------ linearized reference


def test_modal_frequencies_with_the_defaults():
    """Six modes in 0.43-2.25 Hz (issue 2: around 0.44-2.4 Hz; measured 0.4424 ... 2.2078 Hz).
    Oracle of the swing modes: the simple pendulum of length l + h / 2 = 1.16 m from the
    support to C, sqrt(g / 1.16 m) / 2 pi = 0.463 Hz; the box's rotation makes the compound
    pendulum a little slower (measured 0.442 Hz, -4.5 %)."""
    scenario = Scenario()
    freqs = reference.linearize(scenario).modal_frequencies()
    assert freqs.shape == (6,)
    assert np.all(np.diff(freqs) >= 0)
    assert freqs.min() > 0.43 and freqs.max() < 2.25, freqs
    ns = scenario.ns
    pendulum = np.sqrt(ns.gravity / (ns.support_height + ns.height / 2)) / (2 * np.pi)
    assert 0.9 * pendulum < freqs.min() < pendulum


def test_linear_model_matches_central_differences_of_the_nonlinear_reference():
    """A, B, c of the linearized model vs central differences of the monolithic derivative
    (bench.ns.reference._monolithic_derivative, the right-hand side the nonlinear run integrates)
    about x = 0, and r0 = 0 (q = 0 is an equilibrium)."""
    scenario = Scenario()
    model = reference.linearize(scenario)
    A, B, c = model.state_matrices()
    p, lp = ns_parameters(scenario.ns), load_parameters(scenario.ns)
    pc = cord_parameters(scenario, scenario.cords.stiffness)
    lp_off = lp.copy()
    lp_off[1:3] = 0.0  # [kind, load_x, load_y, centre, width] (bench/ns/loads.py)
    # scratch: M, f, J, cord J, tension, lam, Cholesky factor
    buffers = (np.zeros((6, 6)), np.zeros(6), np.zeros((4, 6)), np.zeros((4, 6)), np.zeros(4),
               np.zeros(4), np.zeros((6, 6)))

    def xdot(x, load=lp_off, t=0.0):
        out = np.zeros(12)
        reference._monolithic_derivative(p, PAPER, pc, PAPER_CORDS, load, x, t, *buffers, out)
        return out

    x0 = np.zeros(12)
    A_fd = np.column_stack([(xdot(x0 + H_FD * e) - xdot(x0 - H_FD * e)) / (2 * H_FD)
                            for e in np.eye(12)])
    # rounding: eps |M^-1| |r| / h with |r| the size of gravity and the cord forces, ~2 m g
    M0inv = np.linalg.inv(model.M0)
    size = 2 * scenario.ns.mass * scenario.ns.gravity
    tol = FD_ROUNDING_FACTOR * EPS * np.abs(M0inv).max() * size / H_FD
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=tol)  # measured: 2.7e-8, tol 8.4e-8
    # One rounding of the force balance (eps 2 m g) through M^-1: 4.2e-14 m/s^2.
    rounding = EPS * np.abs(M0inv).max() * size
    np.testing.assert_allclose(c, xdot(x0), rtol=0, atol=rounding)  # measured: 1.3e-15
    assert np.abs(model.r0).max() < EPS * size  # the balance, to rounding of m g; measured 6.3e-14 N
    # loads: xdot is affine in (f_x, f_y); a unit load at the pulse peak (Gamma = 1)
    for column in range(2):
        unit = lp.copy()
        unit[1:3] = 0.0
        unit[1 + column] = 1.0
        response = xdot(x0, unit, t=lp[3]) - xdot(x0)
        # measured: 8.8e-19 (the rest terms cancel exactly on this machine; the bound allows
        # them one rounding each, as for c)
        np.testing.assert_allclose(B[:, column], response, rtol=0, atol=rounding)


def test_linear_and_nonlinear_reference_agree_for_the_default_pulse():
    """The default pulse swings the box by |q| <= 0.07 m / rad; the geometric nonlinearity of
    the swing is of relative size (|q| / l)^2 ~ 0.6 % (measured 0.5-0.6 % in x, y, roll,
    pitch), so 1.2 %. Heave and yaw are second-order effects of the swing (z ~ x^2 / 2 l =
    1.5 mm; the load acts at C, on the yaw axis): the linear model leaves them at rest (to the
    rounding of the balance, c / w^2 < 1e-14 m), the nonlinear one not (measured 3.6 mm in z,
    1.4 mrad in yaw)."""
    scenario = Scenario()
    nonlinear = reference.simulate(scenario)["q"]
    linear = reference.simulate(scenario, linear=True)["q"]
    swing = [0, 1, 3, 4]  # x, y, roll, pitch
    amplitude = np.abs(nonlinear[:, swing]).max(axis=0)
    err = np.abs(linear[:, swing] - nonlinear[:, swing]).max(axis=0)
    assert np.all(err < 0.012 * amplitude), (err, amplitude)  # measured: 0.53-0.59 %
    assert err.min() > 1e-3 * amplitude.max()  # the two code paths differ; measured 2.3e-3
    second_order = [2, 5]  # z, yaw
    assert np.abs(linear[:, second_order]).max() < 1e-14  # measured: 1.8e-18
    second = np.abs(nonlinear[:, second_order]).max(axis=0)
    assert second[0] > 1.8e-3 and second[1] > 7e-4, second  # measured: 3.6e-3 m, 1.4e-3 rad
