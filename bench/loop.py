"""The vRTHT time-stepping loop of paper Sec. 3.4 at the control rate (2048 Hz).

At each step k (t_k = k DT):
1. evaluate the plant: the PS measurement (q, qd, lam) at t_k; the NS state at t_k, whose
   interface force lam_ns(t_k) is the u_ns applied at step k-1 (eq. (32));
2. update the predictive models: NS linearization at its state (eqs (33)-(35)), PS gain at
   the measured pose (eq. (30));
3. optimize (closed form eq. (46) or the QP of eq. (27));
4. apply the first inputs: the plant advances one period holding u_ps, the NS integrates
   with its interface force moving from lam_ns(t_k) to u_ns.

Every array is preallocated; the log rows are written in place.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bench.config import DT, Scenario
from bench.errors import BenchError
from bench.ns import NumericalSubstructure
from bench.plants.base import Plant
from bench.ps_model import PredictiveCords
from controllers.base import NSTerms

#: The control period in microseconds, the deadline of one controller evaluation.
PERIOD_US = DT * 1e6


def make_plant(scenario: Scenario) -> Plant:
    """The PS + TS stand-in named by ``run.plant`` (ideal or mujoco)."""
    if scenario.run.plant == "ideal":
        from bench.plants.ideal import IdealPlant

        return IdealPlant(scenario)
    if scenario.run.plant == "mujoco":
        from bench.plants.mujoco_plant import MujocoPlant

        return MujocoPlant(scenario)
    raise BenchError(f"run.plant {scenario.run.plant!r} is not a hybrid-test plant")


def make_coordinator(scenario: Scenario):
    """The coordinator named by ``controller.backend``."""
    from controllers.mpc import make_coordinator as factory

    return factory(scenario.controller)


@dataclass
class RunLog:
    """Preallocated per-step records; arrays of length ``steps`` along axis 0 (SI units)."""

    steps: int
    t: np.ndarray = field(init=False)
    q_ns: np.ndarray = field(init=False)
    qd_ns: np.ndarray = field(init=False)
    lam_ns: np.ndarray = field(init=False)
    q_ps: np.ndarray = field(init=False)
    qd_ps: np.ndarray = field(init=False)
    lam_ps: np.ndarray = field(init=False)
    q_ps_true: np.ndarray = field(init=False)
    lam_ps_true: np.ndarray = field(init=False)
    u_ps: np.ndarray = field(init=False)
    u_ns: np.ndarray = field(init=False)
    controller_time_us: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.steps
        self.t = np.arange(n) * DT
        for name, width in (("q_ns", 6), ("qd_ns", 6), ("lam_ns", 4), ("q_ps", 6), ("qd_ps", 6),
                            ("lam_ps", 4), ("q_ps_true", 6), ("lam_ps_true", 4), ("u_ps", 6),
                            ("u_ns", 4)):
            setattr(self, name, np.full((n, width), np.nan))
        self.controller_time_us = np.full(n, np.nan)

    def series(self, upto: int) -> dict[str, np.ndarray]:
        """The first ``upto`` rows of every record, as timeseries.npz keys."""
        return {f.name: getattr(self, f.name)[:upto] for f in dataclasses.fields(self)
                if f.name != "steps"}


@dataclass
class LoopResult:
    """What a hybrid-test run produced."""

    log: RunLog
    completed_steps: int
    status: str
    wall_s: float
    solver_failures: int = 0

    def series(self) -> dict[str, np.ndarray]:
        return self.log.series(self.completed_steps)


ProgressCallback = Callable[[int, int, float], None]
#: Called once per step after both substructures advanced: ``hook(k, plant, ns)``.
StepHook = Callable[[int, Plant, NumericalSubstructure], None]


def run_hybrid(scenario: Scenario, progress: ProgressCallback | None = None,
               progress_every: int = 2048, plant: Plant | None = None,
               coordinator=None, on_step: StepHook | None = None) -> LoopResult:
    """Run the coupled NS + plant + coordinator for ``scenario.steps`` control steps.

    ``progress(k, steps, wall_s)`` is called every ``progress_every`` steps; ``on_step``
    (a video recorder, a real-time pacer) after every step, with k the step just completed.
    """
    steps = scenario.steps
    plant = make_plant(scenario) if plant is None else plant
    coordinator = make_coordinator(scenario) if coordinator is None else coordinator
    ns = NumericalSubstructure(scenario)
    cords = PredictiveCords(scenario)
    terms = NSTerms(M=ns.M, f=ns.f, J=ns.J, K_ns=ns.K, C_ns=ns.C)
    log = RunLog(steps)

    plant.reset(scenario.run.seed)
    ns.reset()
    # Warm-up: one discarded controller evaluation, so that lazy initialisation (compiled
    # kernels, solver workspaces) does not land in the first step's timing.
    ns.linearize(0)
    coordinator.step(plant.q, plant.qd, plant.lam, ns.q, ns.qd, ns.lam, terms,
                     cords.update(plant.q))
    coordinator.reset()
    clock = time.perf_counter_ns
    start = time.perf_counter()
    status = "completed"
    k = 0
    try:
        for k in range(steps):
            # 1. evaluate plant
            log.q_ps[k] = plant.q
            log.qd_ps[k] = plant.qd
            log.lam_ps[k] = plant.lam
            log.q_ps_true[k] = plant.q_true
            log.lam_ps_true[k] = plant.lam_true
            log.q_ns[k] = ns.q
            log.qd_ns[k] = ns.qd
            log.lam_ns[k] = ns.lam
            # 2.-3. update the predictive models and optimize (timed: the controller's work)
            tick = clock()
            ns.linearize(k)
            G = cords.update(plant.q)
            u_ps, u_ns = coordinator.step(plant.q, plant.qd, plant.lam, ns.q, ns.qd, ns.lam,
                                          terms, G)
            log.controller_time_us[k] = (clock() - tick) * 1e-3
            log.u_ps[k] = u_ps
            log.u_ns[k] = u_ns
            # 4. apply the first inputs
            plant.step(u_ps)
            ns.step(k, u_ns)
            if on_step is not None:
                on_step(k, plant, ns)
            if progress is not None and (k + 1) % progress_every == 0:
                progress(k + 1, steps, time.perf_counter() - start)
        k = steps
    except KeyboardInterrupt:
        status = f"aborted: interrupted by the user at t = {k * DT:.3f} s"
    wall = time.perf_counter() - start
    return LoopResult(log=log, completed_steps=k, status=status, wall_s=wall,
                      solver_failures=getattr(coordinator, "solver_failures", 0))
