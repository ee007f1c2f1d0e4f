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

Safety (bench/loop/interlocks.py, bench/ps/faults.py): an injected sensor fault acts on the
measurement right after the plant is read, so the coordinator, the log (``q_ps``, ``qd_ps``,
``lam_ps``; ``*_true`` stay the truth) and the interlocks all see the faulty reading. After
step 3 every interlock and divergence check runs on the measurement, the NS state and the
new commands, before they are applied; a trip at step k ends the loop with
``completed_steps = k`` (rows 0..k-1 are whole steps; step k's commands were never applied),
then the safe stop ramps the table with the NS frozen and is logged apart (``LoopResult.stop``,
``stop_*`` series). An exception of the NS model or the controller (a singular or non-finite
matrix) is a divergence trip too.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bench import plants
from bench.config import DT, Scenario
from bench.coordinators import as_coordinator, make_coordinator, run_info
from bench.errors import BenchError
from bench.loop import kernels as loop_kernels
from bench.loop.energy import EnergyMonitor
from bench.loop.interlocks import Interlocks, SafeStop, StopLog, Trip, check_scenario
from bench.ns.model import NumericalSubstructure
from bench.plants.base import Plant
from bench.ps.faults import SensorFault, make_fault
from bench.ps.model import PredictiveCords
from bench.rig import N_DOF, PLANTS
from controllers.base import NSTerms

#: The control period in microseconds, the deadline of one controller evaluation.
PERIOD_US = DT * 1e6


def make_plant(scenario: Scenario) -> Plant:
    """The PS + TS stand-in named by ``run.plant`` (a hybrid kind of bench.rig.PLANTS)."""
    if not PLANTS[scenario.run.plant].hybrid:
        raise BenchError(f"run.plant {scenario.run.plant!r} is not a hybrid-test plant")
    return plants.make(scenario)




@dataclass
class RunLog:
    """Preallocated per-step records; arrays of length ``steps`` along axis 0 (SI units), one
    column per DOF (poses, velocities, table commands) or per link (forces, u_ns)."""

    steps: int
    n_links: int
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
        m = self.n_links
        for name, width in (("q_ns", N_DOF), ("qd_ns", N_DOF), ("lam_ns", m), ("q_ps", N_DOF),
                            ("qd_ps", N_DOF), ("lam_ps", m), ("q_ps_true", N_DOF),
                            ("lam_ps_true", m), ("u_ps", N_DOF), ("u_ns", m)):
            setattr(self, name, np.full((n, width), np.nan))
        self.controller_time_us = np.full(n, np.nan)

    def series(self, upto: int) -> dict[str, np.ndarray]:
        """The first ``upto`` rows of every record, as timeseries.npz keys."""
        return {f.name: getattr(self, f.name)[:upto] for f in dataclasses.fields(self)
                if f.name not in ("steps", "n_links")}


@dataclass
class LoopResult:
    """What a hybrid-test run produced."""

    log: RunLog
    completed_steps: int
    status: str
    wall_s: float
    solver_failures: int = 0
    #: Why the run was stopped (None if it completed), the safe stop that followed, the
    #: injected fault and the longest run of consecutive failed solves.
    trip: Trip | None = None
    stop: StopLog | None = None
    fault: SensorFault | None = None
    max_solver_failure_streak: int = 0
    #: What the coordinator recorded (controllers.base.CoordinatorBase.diagnostics).
    coordinator_series: dict = field(default_factory=dict)
    coordinator_summary: dict = field(default_factory=dict)
    #: The run was stopped by a signal (SIGINT, SIGTERM, SIGHUP: bench/app/signals.py).
    interrupted: bool = False
    #: The interface energy monitor (bench/loop/energy.py).
    energy: EnergyMonitor | None = None

    def series(self) -> dict[str, np.ndarray]:
        """Rows 0..completed_steps-1 of the log, plus the safe stop as ``stop_*``."""
        out = self.log.series(self.completed_steps)
        if self.stop is not None:
            out.update(self.stop.series())
        out.update({f"coordinator_{name}": v for name, v in self.coordinator_series.items()})
        if self.energy is not None:
            out.update(self.energy.series(self.completed_steps))
        return out


ProgressCallback = Callable[[int, int, float], None]
#: Called once per step after both substructures advanced: ``hook(k, plant, ns)``.
StepHook = Callable[[int, Plant, NumericalSubstructure], None]


def _warm_up_kernels(calls: loop_kernels.Calls, bufs, fused: bool, plant: Plant,
                     ns: NumericalSubstructure, guard: Interlocks, energy: EnergyMonitor) -> None:
    """Call every compiled step of the loop once at k = 0, then undo what they changed.

    The first call of a numba kernel loads (or compiles) it; done here, that cost never lands
    in the first step's controller time, the wall time or the real-time factor. Row 0 of the
    logs is rewritten by step 0; the NS state, the interlocks' memory and the energy monitor
    (which :func:`bench.loop.kernels.log_step` steps) are reset.
    """
    q, qd, lam = plant.q, plant.qd, plant.lam
    if fused:
        calls.models_closed_form(bufs, 0, q, qd, lam)
    else:
        calls.models(bufs, 0, q)
    energy_state = energy.state.copy()
    calls.log_step(bufs, 0, q, qd, lam, np.zeros(N_DOF), ns.lam.copy(), 0.0)
    energy.state[:] = energy_state
    for series in (energy.power_ns, energy.power_ps, energy.spurious):
        series[0] = np.nan
    calls.ns_step(bufs, 0, ns.lam.copy())
    ns.reset()
    guard.reset()


def run_hybrid(scenario: Scenario, progress: ProgressCallback | None = None,
               progress_every: int = 2048, plant: Plant | None = None,
               coordinator=None, on_step: StepHook | None = None) -> LoopResult:
    """Run the coupled NS + plant + coordinator for ``scenario.steps`` control steps.

    ``progress(k, steps, wall_s)`` is called every ``progress_every`` steps; ``on_step``
    (a video recorder, a real-time pacer) after every step, with k the step just completed,
    the steps of a safe stop included.
    """
    steps = scenario.steps
    check_scenario(scenario)
    plant = make_plant(scenario) if plant is None else plant
    coordinator = as_coordinator(make_coordinator(scenario) if coordinator is None
                                 else coordinator, scenario.controller.plugin_step_budget)
    ns = NumericalSubstructure(scenario)
    cords = PredictiveCords(scenario)
    terms = NSTerms(M=ns.M, f=ns.f, J=ns.J, K_ns=ns.K, C_ns=ns.C)
    log = RunLog(steps, scenario.links.n)
    guard = Interlocks(scenario, plant)
    fault = make_fault(scenario.faults, scenario.links.cell_names)
    limits = scenario.interlocks
    energy = EnergyMonitor(steps, limits.max_spurious_energy if limits.enabled else None)

    info = run_info(scenario)
    clock = info.clock
    clock.qdd_ns = ns.a
    plant.reset(scenario.run.seed)
    ns.reset()
    trip = None
    try:
        coordinator.bind(info)
        coordinator.reset()
        # Warm-up: one discarded controller evaluation, so that lazy initialisation (compiled
        # kernels, solver workspaces) does not land in the first step's timing.
        ns.linearize(0)
        coordinator.step(plant.q, plant.qd, plant.lam, ns.q, ns.qd, ns.lam, terms,
                         cords.update(plant.q))
        coordinator.reset()
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        trip = guard.controller_error(0, exc)  # the run ends before its first step
    guard.reset()
    if fault is not None:
        fault.reset()
    # One bundle of every per-step array; the closed form is fused into the compiled step.
    kernel_state = coordinator.kernel_state
    bufs = loop_kernels.make(log, plant, ns, cords, DT, guard, kernel_state, energy)
    fused = kernel_state is not None
    calls = loop_kernels.entry_points(
        bufs, ns.integrator == "rk4", fused,
        None if fault is not None else (plant.q, plant.qd, plant.lam),
        kernel_state[4:6] if fused else None)
    models, models_closed_form, log_step, ns_step = calls
    G = cords.G
    # a fused coordinator writes its commands into these buffers (its kernel state)
    fused_u_ps, fused_u_ns = (kernel_state[4], kernel_state[5]) if fused else (None, None)
    if trip is None:
        _warm_up_kernels(calls, bufs, fused, plant, ns, guard, energy)
        coordinator.reset()
    now_ns = time.perf_counter_ns
    plant_step, record = plant.step, coordinator.record if fused else None
    energy_exceeded, dt = loop_kernels.ENERGY_EXCEEDED, DT
    # the plant's measurement buffers (never reallocated, bench.plants.base)
    measured = plant.q, plant.qd, plant.lam
    start = time.perf_counter()
    status = "completed"
    interrupted = False
    k = 0
    try:
        for k in range(steps if trip is None else 0):
            # 1. evaluate plant (through the injected sensor fault, if any)
            q, qd, lam = measured if fault is None else fault.apply(k, *measured)
            # 2.-3. update the predictive models and optimize (timed: the controller's work)
            clock.k, clock.t = k, k * dt
            tick = now_ns()
            try:
                if fused:
                    record(models_closed_form(bufs, k, q, qd, lam))
                    u_ps, u_ns = fused_u_ps, fused_u_ns
                else:
                    models(bufs, k, q)
                    u_ps, u_ns = coordinator.step(q, qd, lam, ns.q, ns.qd, ns.lam, terms, G)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
                # Name a non-finite or out-of-range input if there is one, else the error.
                trip = (guard.check(k, q, qd, lam, ns.x, np.zeros(N_DOF), np.zeros_like(ns.lam))
                        or guard.controller_error(k, exc))
                break
            # Log rows (the inputs too), then interlocks and divergence, and the energy
            # monitor's step, before anything is applied.
            code = log_step(bufs, k, q, qd, lam, u_ps, u_ns, (now_ns() - tick) * 1e-3)
            energy.steps_done = k + 1
            trip = None if code <= 0 else guard.trip(code, k)
            if trip is None:
                trip = guard.solver_check(k, coordinator.solver_failures, coordinator.last_status)
            if code == energy_exceeded and trip is None:
                trip = Trip("interlock", "max_spurious_energy", "interface", k, energy.value,
                            energy.limit, "J")
            if trip is not None:
                break
            # 4. apply the first inputs
            plant_step(u_ps)
            try:
                ns_step(bufs, k, u_ns)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
                trip = guard.controller_error(k, exc)
                k += 1  # the plant did take step k
                break
            if on_step is not None:
                on_step(k, plant, ns)
            if progress is not None and (k + 1) % progress_every == 0:
                progress(k + 1, steps, time.perf_counter() - start)
        else:
            k = steps if trip is None else 0
    except KeyboardInterrupt:
        status = f"aborted: interrupted by the user at t = {k * DT:.3f} s"
        interrupted = True
    stop = None
    if trip is not None:
        status = trip.status
        # The last applied command passed every check (finite, inside the limits).
        u_last = log.u_ps[k - 1] if k > 0 else np.zeros(N_DOF)
        stop = SafeStop(scenario.interlocks).run(plant, ns, k, u_last, on_step=on_step)
    wall = time.perf_counter() - start
    diag_series, diag_summary = coordinator.diagnostics(k)
    return LoopResult(log=log, completed_steps=k, status=status, wall_s=wall,
                      coordinator_series=diag_series, coordinator_summary=diag_summary,
                      solver_failures=coordinator.solver_failures,
                      trip=trip, stop=stop, fault=fault,
                      max_solver_failure_streak=guard.max_failure_streak,
                      interrupted=interrupted, energy=energy)
