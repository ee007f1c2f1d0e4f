"""The interface energy monitor (bench/loop/energy.py) against independent oracles:

- on the monolithic reference (linear cords), the work the cords do on the box is minus the
  change of the cords' potential energy sum(f0 delta + k delta^2 / 2) (physics formula), and
  with the same signals on both sides the spurious energy is exactly 0;
- a delayed table on a harmonic motion through a spring injects pi k X^2 sin(w tau) per cycle
  (closed form);
- the default runs stay far below a limit that trips unstable couplings (tests the
  interlock end to end on a short ideal run with a tiny limit).
"""

from __future__ import annotations

import math

import numpy as np

from bench import scenarios
from bench.analysis import results
from bench.app.runner import cord_elongations, execute
from bench.config import DT
from bench.loop import energy
from bench.ns import generated as ns_generated
from bench.ns import reference
from bench.ns.model import cord_parameters


def _jacobians(scenario, q: np.ndarray) -> np.ndarray:
    pc = cord_parameters(scenario, scenario.cords.stiffness)
    J = np.empty((len(q), 4, 6))
    tension = np.empty(4)
    for k, pose in enumerate(np.ascontiguousarray(q)):
        ns_generated.cord_state(pc, pose, J[k], tension)
    return J


def test_cord_work_on_the_reference_is_minus_the_change_of_cord_potential():
    scenario = scenarios.load("reference", ["run.duration=4"])
    motion = reference.simulate(scenario)
    q, qd, lam = motion["q"], motion["qd"], motion["lam"]
    J = _jacobians(scenario, q)
    power = np.array([-energy.interface_power(J[k], lam[k], qd[k]) for k in range(len(q))])
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * DT)])
    delta = cord_elongations(scenario, q)
    f0, k = scenario.pretension, scenario.cords.stiffness
    potential = (f0 * delta + 0.5 * k * delta ** 2).sum(axis=1)
    expected = -(potential - potential[0])
    scale = np.abs(np.diff(work)).sum()  # the gross work exchanged, 57 J here
    assert scale > 10.0
    # Trapezoid on 2048 Hz samples of a < 2.3 Hz motion: measured 1.3e-6 of the gross work.
    assert np.max(np.abs(work - expected)) < 1e-4 * scale
    # Both sides fed the same signals (a perfect coupling): no spurious energy at all.
    spur = energy.spurious_energy(J, lam, qd, J, -lam, qd)
    assert np.all(spur == 0.0)


def test_a_delayed_table_injects_pi_k_x2_sin_w_tau_per_cycle():
    k, X, freq, delay_steps = 1.0e4, 0.003, 2.0, 92  # tau = 45 ms, as the hexapod's lag
    w, tau = 2 * math.pi * freq, delay_steps * DT
    cycles = 4
    n = round(cycles / freq / DT)
    t = np.arange(n) * DT
    x_ns, v_ns = X * np.sin(w * t), X * w * np.cos(w * t)
    x_ps, v_ps = X * np.sin(w * (t - tau)), X * w * np.cos(w * (t - tau))  # the table lags
    J = np.zeros((n, 4, 6))
    J[:, 0, 0] = -1.0  # one cord along x: tension k x, force -k x on the body
    qd_ns = np.zeros((n, 6))
    qd_ns[:, 0] = v_ns
    qd_ps = np.zeros((n, 6))
    qd_ps[:, 0] = v_ps
    lam_ps = np.zeros((n, 4))
    lam_ps[:, 0] = k * x_ps          # the load cell reads the cord on the lagging table
    lam_ns = -lam_ps                 # and the NS is given that force (eq. (18))
    spur = energy.spurious_energy(J, lam_ns, qd_ns, J, lam_ps, qd_ps)
    expected = cycles * math.pi * k * X ** 2 * math.sin(w * tau)
    # Rectangle rule at 2048 Hz: measured relative error 2e-4.
    assert expected > 0 and abs(spur[-1] - expected) < 2e-3 * expected
    # No delay: nothing injected over whole cycles (only the rectangle rule's 4e-6 J).
    lam0 = np.zeros((n, 4))
    lam0[:, 0] = k * x_ns
    qd0 = np.zeros((n, 6))
    qd0[:, 0] = v_ns
    assert abs(energy.spurious_energy(J, -lam0, qd0, J, lam0, qd0)[-1]) < 1e-3 * expected


def test_the_monitor_is_logged_summarised_and_trips_as_an_interlock(tmp_path):
    scenario = scenarios.load("ideal", ["run.duration=3", "run.compare_reference=false"])
    metrics = execute(scenario, tmp_path / "a", plots=False)
    run = results.load(tmp_path / "a")
    summary = metrics["energy"]
    assert summary["limit_J"] is None and metrics["status"] == "completed"
    assert run["energy_spurious"].shape == run["t"].shape
    assert summary["spurious_J"] == run["energy_spurious"][-1]
    assert math.isclose(summary["work_ns_J"] - summary["work_ps_J"], summary["spurious_J"],
                        rel_tol=1e-9, abs_tol=1e-12)
    # The ideal plant follows closely: the spurious energy is a small share of the gross
    # exchange (measured 0.03 % over the default 10 s).
    gross = np.abs(run["energy_power_ns"]).sum() * DT
    assert np.max(np.abs(run["energy_spurious"])) < 0.01 * gross
    peak = summary["spurious_max_J"]
    limit = peak / 2
    tripped = execute(scenarios.replace(scenario, {"interlocks": {"max_spurious_energy": limit}}),
                      tmp_path / "b")
    assert tripped["status"].startswith("aborted: interlock max_spurious_energy on interface")
    assert tripped["trip"]["value"] > limit and tripped["trip"]["unit"] == "J"
    assert (tmp_path / "b" / "energy.png").is_file()
