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
    assert np.allclose(series["lam_ps"][0], -series["lam_ns"][0])


@pytest.mark.parametrize("override", [
    "controller.stiffness_scale=0.5", "controller.stiffness_scale=2.0",
    "controller.tau_model=0.0225", "controller.tau_model=0.09"])
def test_mismatched_model_still_converges_on_the_ideal_plant(override):
    """Paper Sec. 4.3 / Table 3: with k or tau off by a factor 2 the coupling stays stable.

    Bounds: the paper's worst case is J2 = 2.3 % (tau_model = tau/2); we allow 5 % for J2 and
    1 % for J3, and require that the residual over the last second stays below 5 % of the
    motion then (the coupling does not drift away as the response decays).
    """
    result, series, scores = _run("ideal", "run.duration=6", override)
    assert result.status == "completed"
    assert scores["J2"]["overall"] < 5.0
    assert scores["J3"]["overall"] < 1.0
    tail = slice(-2048, None)
    eps = np.linalg.norm(series["q_ps"][tail] - series["q_ns"][tail])
    assert eps < 0.05 * np.linalg.norm(series["q_ns"][tail])


def test_same_seed_gives_bit_identical_mujoco_runs():
    a = _run("mujoco", "run.duration=0.5", "run.seed=7")[1]
    b = _run("mujoco", "run.duration=0.5", "run.seed=7")[1]
    c = _run("mujoco", "run.duration=0.5", "run.seed=8")[1]
    for key in ("q_ns", "q_ps", "lam_ps", "u_ps", "u_ns"):
        assert np.array_equal(a[key], b[key])
    assert not np.array_equal(a["lam_ps"], c["lam_ps"])  # the noise does depend on the seed


def test_short_mujoco_run_is_stable_and_coupled():
    """The reduced controller of Sec. 5 on the MuJoCo plant through the load pulse (t = 2 s).

    Bounds are loose on purpose (a 3.5 s run): stable, residual force within 5 % of the
    pretension, kinematic compatibility within 10 % (the 10 s figures are in the README).
    """
    result, series, scores = _run("mujoco", "run.duration=3.5")
    assert result.status == "completed"
    assert np.all(np.isfinite(series["q_ps"])) and np.abs(series["q_ps"][:, :3]).max() < 0.1
    assert scores["J2"]["overall"] < 10.0
    assert scores["J3"]["overall"] < 5.0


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
    assert j2_naive > 100 * j2_mpc


def test_compiled_steps_are_called_before_the_timed_loop_and_change_no_result(monkeypatch):
    """The first call of a compiled kernel loads or compiles it: the loop makes that call
    before its timed steps (so no controller time, wall time or real-time factor includes
    it), and the warm-up leaves no trace in the results (same logs without it)."""
    from bench.loop import hybrid as loop_mod
    from bench import scenarios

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
