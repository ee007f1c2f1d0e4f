"""The loop's and the mujoco plant's fast calls against their plain forms, bit for bit.

The oracle of each test is the same computation through numba's dispatchers (which type every
argument at every call) or through the sensor chains' own ``noise_row``: the compiled entry
points, the fused input logging and the plant's noise-row shortcut must not change a bit.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bench import scenarios
from bench.config import DT
from bench.loop import kernels as loop_kernels
from bench.loop.hybrid import run_hybrid
from bench.plants.mujoco_plant import MujocoPlant, _post, _pre
from bench.ps.sensors import NOISE_BLOCK_STEPS


def test_entry_points_give_the_dispatchers_results(monkeypatch):
    scenario = scenarios.load("mujoco", ["run.duration=0.1"])
    fast = run_hybrid(scenario).series()
    # every array "unknown": every kernel is returned as its dispatcher
    monkeypatch.setattr(loop_kernels, "_exact", lambda arrays: False)
    plain = run_hybrid(scenario).series()
    assert fast.keys() == plain.keys()
    for name in fast:
        if name != "controller_time_us":
            assert np.array_equal(fast[name], plain[name], equal_nan=True), name


def test_entry_points_are_dispatchers_when_the_arrays_are_unknown():
    scenario = scenarios.load("mujoco", ["run.duration=0.1"])
    from bench.coordinators import make_coordinator
    from bench.loop.hybrid import RunLog, make_plant
    from bench.loop.interlocks import Interlocks
    from bench.ns.model import NumericalSubstructure
    from bench.ps.model import PredictiveCords

    plant = make_plant(scenario)
    coordinator = make_coordinator(scenario)
    bufs = loop_kernels.make(RunLog(scenario.steps, scenario.links.n), plant, NumericalSubstructure(scenario),
                             PredictiveCords(scenario), DT, Interlocks(scenario, plant),
                             coordinator.kernel_state)
    known = loop_kernels.entry_points(bufs, False, True, (plant.q, plant.qd, plant.lam),
                                      coordinator.kernel_state[4:6])
    unknown = loop_kernels.entry_points(bufs, False, True, None, None)
    assert known.log_step is not loop_kernels.log_step
    assert known.models_closed_form is not loop_kernels.models_closed_form
    assert unknown.log_step is loop_kernels.log_step
    assert unknown.models_closed_form is loop_kernels.models_closed_form
    assert unknown.ns_step is loop_kernels.ns_step_rk2
    # a strided array is not of the compiled type: its kernels stay dispatchers
    strided = np.zeros(12)[::2]
    assert loop_kernels.entry_points(bufs, False, True, (strided, plant.qd, plant.lam),
                                     None).log_step is loop_kernels.log_step


@pytest.fixture(scope="module")
def plants():
    scenario = scenarios.load("mujoco", ["run.duration=3"])
    return MujocoPlant(scenario), MujocoPlant(scenario)


def _plain_step(plant: MujocoPlant, u: np.ndarray) -> None:
    """The servo plant's step through the dispatchers, the noise rows from the chains."""
    b = plant._bufs
    plant.stroke_clamped += _pre(b, plant.k, u)
    mujoco.mj_step(plant.model, plant.data, plant.substeps)
    k = plant.k = plant.k + 1
    _post(b, k, plant.pose_sensor.noise_row(k), plant.load_cells.noise_row(k))


def _assert_same(fast: MujocoPlant, plain: MujocoPlant) -> None:
    for name in ("q", "qd", "lam", "q_true", "lam_true"):
        assert np.array_equal(getattr(fast, name), getattr(plain, name)), name
    assert fast.stroke_clamped == plain.stroke_clamped


def test_a_command_of_any_layout_gives_the_plain_step(plants):
    fast, plain = plants
    fast.reset(0)
    plain.reset(0)
    rng = np.random.default_rng(1)
    buffer = np.zeros(12)
    for i, u in enumerate(1e-3 * rng.standard_normal((40, 6))):
        buffer[::2] = u
        # the same array, a new array each step, a strided view (through the dispatcher)
        fast.step(buffer[::2] if i % 3 == 2 else (u if i % 3 else u.copy()))
        _plain_step(plain, u.copy())
        _assert_same(fast, plain)


def test_noise_rows_across_a_block_boundary(plants):
    fast, plain = plants
    fast.reset(0)
    plain.reset(0)
    u = np.full(6, 1e-4)
    for _ in range(NOISE_BLOCK_STEPS + 8):
        fast.step(u)
        _plain_step(plain, u)
    assert fast.k > NOISE_BLOCK_STEPS
    _assert_same(fast, plain)
