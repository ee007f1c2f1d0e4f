"""Behaviour of the vRTHT loop (paper Sec. 3.4) on the ideal and the mujoco plants."""

from __future__ import annotations

import numpy as np
import pytest

from bench import scenarios
from bench.analysis import metrics
from bench.loop.hybrid import run_hybrid


def _run(name: str, *overrides: str):
    scenario = scenarios.load(name, list(overrides))
    result = run_hybrid(scenario)
    series = result.series()
    scores = metrics.compute_metrics(series["t"], series["q_ns"], series["q_ps"],
                                     series["lam_ns"], series["lam_ps"])
    return result, series, scores


def test_loop_logs_the_contract_series_at_every_step():
    result, series, _ = _run("ideal", "run.duration=0.5")
    assert result.status == "completed" and result.completed_steps == 1024
    for key, width in (("q_ns", 6), ("q_ps", 6), ("u_ps", 6), ("qd_ns", 6), ("qd_ps", 6),
                       ("lam_ns", 4), ("lam_ps", 4), ("u_ns", 4)):
        assert series[key].shape == (1024, width) and np.all(np.isfinite(series[key]))
    # Eq. (32): the NS interface force at step k+1 is the u_NS chosen at step k.
    assert np.array_equal(series["lam_ns"][1:], series["u_ns"][:-1])
    # At rest the interface is in equilibrium: lam_ps + lam_ns = 0 (eq. (18)), f0 per cord.
    # measured: |lam_ps + lam_ns| = 0.0 N exactly at step 0 (both are the pretension f0).
    np.testing.assert_allclose(series["lam_ps"][0], -series["lam_ns"][0], rtol=1e-12, atol=0)


@pytest.mark.parametrize("override, j2_bound, j3_bound, tail_bound", [
    ("controller.stiffness_scale=0.5", 1.5e-4, 2e-3, 2.5e-6),  # measured 6.65e-5, 8.18e-4, 1.01e-6
    ("controller.stiffness_scale=2.0", 6e-4, 4e-3, 1e-5),  # measured 2.68e-4, 1.61e-3, 3.99e-6
    ("controller.tau_model=0.0225", 0.25, 4e-3, 3.5e-3),  # measured 0.123, 1.61e-3, 1.58e-3
    ("controller.tau_model=0.09", 0.13, 2e-3, 1.6e-3)])  # measured 0.0620, 9.34e-4, 7.97e-4
def test_mismatched_model_still_converges_on_the_ideal_plant(override, j2_bound, j3_bound,
                                                            tail_bound):
    """Paper Sec. 4.3 / Table 3: with k or tau off by a factor 2 the coupling stays stable.

    Bounds are about 2x what this seeded 6 s run gives (measured values beside each case):
    J2 in %, J3 in %, and the residual over the last second relative to the motion then
    (the coupling does not drift away as the response decays). The paper's Table 3 is the
    ceiling they stay under (J2 0.319 / 0.207 / 2.321 / 1.353 %, J3 0.020 / 0.006 / 0.018 /
    0.010 % in the same order); like the paper, a delay mismatch costs more J2 than a
    stiffness mismatch.
    """
    result, series, scores = _run("ideal", "run.duration=6", override)
    assert result.status == "completed"
    assert scores["J2"]["overall"] < j2_bound
    assert scores["J3"]["overall"] < j3_bound
    tail = slice(-2048, None)
    eps = np.linalg.norm(series["q_ps"][tail] - series["q_ns"][tail])
    assert eps < tail_bound * np.linalg.norm(series["q_ns"][tail])


def test_same_seed_gives_bit_identical_mujoco_runs():
    a = _run("mujoco", "run.duration=0.5", "run.seed=7")[1]
    b = _run("mujoco", "run.duration=0.5", "run.seed=7")[1]
    c = _run("mujoco", "run.duration=0.5", "run.seed=8")[1]
    for key in ("q_ns", "q_ps", "lam_ps", "u_ps", "u_ns"):
        assert np.array_equal(a[key], b[key])
    assert not np.array_equal(a["lam_ps"], c["lam_ps"])  # the noise does depend on the seed


def test_short_mujoco_run_is_stable_and_coupled():
    """The reduced controller of Sec. 5 on the MuJoCo plant through the load pulse (t = 2 s).

    Bounds are about 2x what this seeded 3.5 s run gives (the 10 s figures are in the
    README); the table's translation stays within the pulse response of the NS.
    """
    result, series, scores = _run("mujoco", "run.duration=3.5")
    assert result.status == "completed"
    # measured: 0.0595 m peak translation
    assert np.all(np.isfinite(series["q_ps"])) and np.abs(series["q_ps"][:, :3]).max() < 0.09
    assert scores["J2"]["overall"] < 1.7  # measured: 0.840 %
    assert scores["J3"]["overall"] < 0.2  # measured: 0.0970 %


class _Naive:
    """The README's coordinator of one's own: the NS pose as command, no delay compensation."""

    def __init__(self) -> None:
        self.u_ps, self.u_ns = np.zeros(6), np.zeros(4)

    def reset(self) -> None:
        self.u_ps[:] = 0.0
        self.u_ns[:] = 0.0

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        self.u_ps[:] = q_ns
        self.u_ns[:] = -lam_ps
        return self.u_ps, self.u_ns


def test_a_coordinator_of_ones_own_runs_and_the_mpc_beats_it():
    """Only reset() and step() are required; the 45 ms lag left uncompensated shows in J2."""
    scenario = scenarios.load("ideal", ["run.duration=4"])
    naive = run_hybrid(scenario, coordinator=_Naive())
    assert naive.status == "completed"
    series = naive.series()
    j2_naive = metrics.compute_metrics(series["t"], series["q_ns"], series["q_ps"],
                                       series["lam_ns"], series["lam_ps"])["J2"]["overall"]
    j2_mpc = _run("ideal", "run.duration=4")[2]["J2"]["overall"]
    assert j2_naive > 6.0  # measured: 12.4 %
    assert j2_mpc < 2.5e-4  # measured: 1.21e-4 %
    assert j2_naive > 3e4 * j2_mpc  # measured ratio: 1.03e5


def test_compiled_steps_are_called_before_the_timed_loop_and_change_no_result(monkeypatch):
    """The first call of a compiled kernel loads or compiles it: the loop makes that call
    before its timed steps (so no controller time, wall time or real-time factor includes
    it), and the warm-up leaves no trace in the results (same logs without it)."""
    from bench import scenarios
    from bench.loop import hybrid as loop_mod

    scenario = scenarios.load("ideal", ["run.duration=0.3", "ns.pulse_center=0.1",
                                        "ns.pulse_width=0.03"])
    events = []
    real = loop_mod._warm_up_kernels

    def spy(*args):
        events.append("warm-up")
        real(*args)

    def hook(k, plant, ns):
        if k == 0:
            events.append("step 0")

    monkeypatch.setattr(loop_mod, "_warm_up_kernels", spy)
    warm = loop_mod.run_hybrid(scenario, on_step=hook)
    assert events == ["warm-up", "step 0"]
    monkeypatch.setattr(loop_mod, "_warm_up_kernels", lambda *args: None)
    cold = loop_mod.run_hybrid(scenario)
    a, b = warm.series(), cold.series()
    for key in a:
        if key != "controller_time_us":
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
