"""Timing benchmarks of the bench's hot paths (``rtht bench``, docs/design.md §5).

Every figure is the wall time of single calls, in microseconds, measured after a warm-up
(compiled kernels loaded, caches warm) with the garbage collector off and the process pinned
to one core where the OS allows it; a row reports the median, the 99th percentile and the
maximum over many calls (the timer's own cost, ~0.1 us, is included). Rows:

- ``ns.eval``: the generated NS model ``ns_generated.ns_terms`` (M, f, J), called from Python;
- ``ns.linearize``: :meth:`NumericalSubstructure.linearize` (``prediction_terms``);
- ``ns.step``: one RK2 step of the NS integrator;
- ``plant.ideal.step``, ``plant.mujoco.step``: one control step of each plant;
- ``plant.mujoco.mj_step_bare``: one bare ``mujoco.mj_step`` on the plant's own model and
  data, no Python work around it;
- ``plant.mujoco_hydraulic.step``: one control step of the mujoco-hydraulic scenario's plant
  (servo-hydraulic legs, bench/plants/hydraulics.py: the legs' kernel and ``mj_step`` per
  physics step);
- ``controller.closed_form``: ns.linearize + the predictive-cord gain + the coordinator step
  of the mujoco scenario's controller (N = 1, n = 92, delay model): "linearization included",
  the three fused into one compiled call as the loop makes it;
- ``controller.regulation_adaptive``: the same with the mujoco-adaptive scenario's
  coordinator (controllers/regulation_adaptive.py, online estimates running);
- ``controller.mpc.N<N>.<backend>``: the same with the box-constrained MPC of the ideal
  scenario (lag model, n = 1) at horizon N, for each QP backend;
- ``controller.mpc.N10.<backend>.bounds_active``: N = 10 with box bounds (ACTIVE_BOUNDS)
  that the pulse response hits, so that the active-set work is timed too; ``active_share``
  is the fraction of calls that ended with a bound active;
- ``controller.<kind>``: ns.linearize + cords.update + the step of each built-in baseline
  coordinator (naive, horiuchi, model_based, tracking_mpc) with the mujoco scenario's settings;
- ``loop.<scenario>.<controller>``: the whole loop (:func:`bench.loop.hybrid.run_hybrid`) per step,
  timed by a step hook, with ``realtime_factor`` = simulated time / wall time of the run;
  the mujoco loop also carries ``ratio_to_mj_step_bare`` = its median step over
  (physics substeps x the median bare ``mj_step``), both measured in the same invocation,
  and a breakdown of its step into ``.plant_step``, ``.controller`` and ``.other``;
- ``run.end_to_end``: a whole warm ``rtht run`` of the default scenario as a subprocess, with
  its loop's wall time beside it (``ratio_to_loop``); ``startup.cold``: a first run in an
  empty numba cache (``wall_s``), see :func:`command_rows`. These two run on every allowed
  core, as a user's command does; every other row is pinned to one core.

BLAS is limited to one thread (:func:`bench.loop.realtime.limit_blas_threads`): its worker pool
only adds wake-up latency at these sizes. The controllers are timed on realistic inputs:
the measured and NS states of a recorded ideal-plant run through the pulse load (its pulse
moved to 0.5 s so that the run is short), replayed in order so that warm starts see
consecutive steps. No test asserts a time.

:func:`scaling_rows` measures how the controller's cost grows with the horizon N and, with
the generic condensing of :mod:`controllers.condensing`, with the number of cords n_c.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bench.config import DT, Scenario
from bench.loop import realtime

#: The control period, microseconds (2048 Hz, paper Sec. 5.2: 488.3 us).
PERIOD_US = DT * 1e6
#: Horizons of the MPC rows and their QP backends (issue 5).
MPC_HORIZONS = (1, 5, 10, 20)
MPC_BACKENDS = ("daqp", "osqp")
#: Box bounds that the recorded run's pulse response hits (|u_x| peaks at 6 cm, |pitch| at
#: 0.07 rad), for the rows with active constraints (assumed: half the peaks).
ACTIVE_BOUNDS = {"bound_displacement": 0.03, "bound_rotation": 0.035}
ACTIVE_HORIZON = 10
#: Built-in baseline coordinators timed on the mujoco scenario's settings (``controller.<kind>``).
BASELINE_KINDS = ("naive", "horiuchi", "model_based", "tracking_mpc")
#: Loops timed: (scenario, controller backend, specimen variant); a variant other than ""
#: names an entry of :data:`SPECIMENS` and the row ``loop.<scenario>.<variant>.<backend>``.
LOOPS = (("mujoco", "closed_form", ""), ("mujoco", "closed_form", "eight_links"),
         ("ideal", "closed_form", ""), ("ideal", "daqp", ""))
#: Specimen variants of the loop rows: ``specimen.links`` of eight cords on a ring of the
#: paper's cord length and slope (bench.scenarios.ring_of_links).
SPECIMENS = {"eight_links": 8}
#: Horizons and cord counts of the scaling study.
SCALING_HORIZONS = (1, 2, 5, 10, 20, 40)
SCALING_BACKENDS = ("closed_form", "daqp")
SCALING_CORDS = (2, 3, 4, 6, 8, 12)
SCALING_CORD_HORIZONS = (1, 10)
#: Where the recorded ideal run puts the pulse of eq. (5) and how long it runs, s (assumed:
#: the response to the pulse, 2 widths either side, in a short run).
STATE_PULSE_CENTER = 0.5
STATE_DURATION = 1.5


@dataclass(frozen=True)
class Settings:
    """Repetitions of one ``rtht bench`` invocation."""

    calls: int          #: timed calls per row
    warmup: int         #: untimed calls before them
    loop_duration: float  #: simulated seconds of each timed loop run, s
    repeat: int = 1     #: repetitions of the whole set; a row keeps the run with the lowest median
    #: The whole-command rows: the scenario and ``--set`` overrides of ``run.end_to_end`` (a
    #: warm ``rtht run``) and of ``startup.cold`` (a first run in an empty numba cache).
    end_to_end: tuple[str, ...] = ("mujoco",)
    cold_start: tuple[str, ...] = ("mujoco",)
    commands: int = 3   #: warm whole-command runs of ``run.end_to_end``
    #: ``rtht bench --sweep``: simulated seconds of each case of the timed sweep, s.
    sweep_duration: float = 2.0

    def __post_init__(self) -> None:
        for name in ("calls", "warmup", "repeat"):
            if getattr(self, name) < (1 if name != "warmup" else 0):
                raise ValueError(f"Settings.{name} must be positive, got {getattr(self, name)}")
        if not self.loop_duration > 0:
            raise ValueError(f"Settings.loop_duration must be positive, got {self.loop_duration}")


FULL = Settings(calls=3000, warmup=300, loop_duration=3.0)
SMOKE = Settings(calls=40, warmup=5, loop_duration=0.1,
                 end_to_end=("ideal", "run.duration=0.2"),
                 cold_start=("reference", "run.duration=0.1"), commands=1, sweep_duration=0.2)


# -- timing primitives ---------------------------------------------------------------------
@contextlib.contextmanager
def one_core() -> Iterator[int | None]:
    """Pin this process to one core (the last allowed one) for the block; yields it or None."""
    if not hasattr(os, "sched_setaffinity"):
        yield None
        return
    allowed = os.sched_getaffinity(0)
    core = max(allowed)
    try:
        os.sched_setaffinity(0, {core})
    except OSError:
        yield None
        return
    try:
        yield core
    finally:
        os.sched_setaffinity(0, allowed)


@contextlib.contextmanager
def gc_off() -> Iterator[None]:
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def time_calls(fn: Callable[[int], Any], calls: int, warmup: int,
               prepare: Callable[[int], Any] | None = None) -> np.ndarray:
    """Wall time (calls,) in microseconds of ``fn(i)``, i = 0 .. calls - 1, after ``warmup``
    untimed calls; ``prepare(i)`` runs untimed before each call (e.g. loads a state)."""
    clock = time.perf_counter_ns
    times = np.empty(calls)
    with gc_off():
        for i in range(warmup):
            if prepare is not None:
                prepare(i)
            fn(i)
        for i in range(calls):
            if prepare is not None:
                prepare(warmup + i)
            start = clock()
            fn(warmup + i)
            times[i] = clock() - start
    return times * 1e-3


def row(name: str, times_us: np.ndarray, **extra: Any) -> dict[str, Any]:
    """A result row: median, p99 and max of ``times_us`` (microseconds), plus ``extra``."""
    t = np.asarray(times_us, dtype=float)
    return {"name": name, "median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
            "max_us": float(t.max()), "calls": int(t.size), **extra}


# -- inputs ----------------------------------------------------------------------------------
def _scenario(name: str, **tables: dict[str, Any]) -> Scenario:
    from bench import scenarios

    return scenarios.load(name, extra=tables or None)


@dataclass
class Recording:
    """The controller inputs of every step of a recorded run, arrays (T, width), SI units."""

    q_ps: np.ndarray
    qd_ps: np.ndarray
    lam_ps: np.ndarray
    q_ns: np.ndarray
    qd_ns: np.ndarray
    lam_ns: np.ndarray
    u_ps: np.ndarray

    def __len__(self) -> int:
        return self.q_ps.shape[0]


def record_states(duration: float = STATE_DURATION) -> Recording:
    """States of the ideal scenario's closed loop through the pulse load (moved to 0.5 s)."""
    from bench.loop.hybrid import run_hybrid

    scenario = _scenario("ideal", ns={"pulse_center": STATE_PULSE_CENTER},
                         run={"duration": duration})
    log = run_hybrid(scenario).log
    return Recording(*(np.ascontiguousarray(getattr(log, name)) for name in
                       ("q_ps", "qd_ps", "lam_ps", "q_ns", "qd_ns", "lam_ns", "u_ps")))


# -- rows --------------------------------------------------------------------------------------
def ns_rows(settings: Settings, rec: Recording) -> list[dict[str, Any]]:
    from bench.ns import generated as gen
    from bench.ns.model import NumericalSubstructure, external_load

    ns = NumericalSubstructure(_scenario("ideal"))
    n = len(rec)

    def load(i: int) -> None:
        j = i % n
        ns.q[:] = rec.q_ns[j]
        ns.qd[:] = rec.qd_ns[j]
        ns.lam[:] = rec.lam_ns[j]

    fx, fy = external_load(ns.lp, 0.0)
    p, q, qd, M, f, J = ns.p, ns.q, ns.qd, ns.M, ns.f, ns.J
    u_next = rec.lam_ns

    def step(i: int) -> None:
        ns.step(i % n, u_next[(i + 1) % n])

    c, w = settings.calls, settings.warmup
    return [row("ns.eval", time_calls(lambda i: gen.ns_terms(p, q, qd, fx, fy, M, f, J), c, w,
                                      load)),
            row("ns.linearize", time_calls(lambda i: ns.linearize(i % n), c, w, load)),
            row("ns.step", time_calls(step, c, w, load))]


def plant_rows(settings: Settings, rec: Recording) -> list[dict[str, Any]]:
    import mujoco

    from bench.plants.ideal import IdealPlant
    from bench.plants.mujoco_plant import MujocoPlant

    n = len(rec)
    commands = rec.u_ps
    c, w = settings.calls, settings.warmup
    ideal = IdealPlant(_scenario("ideal"))
    ideal.reset(0)
    rows = [row("plant.ideal.step", time_calls(lambda i: ideal.step(commands[i % n]), c, w))]
    plant = MujocoPlant(_scenario("mujoco"))
    plant.reset(0)
    rows.append(row("plant.mujoco.step", time_calls(lambda i: plant.step(commands[i % n]), c, w),
                    substeps=plant.substeps))
    rows.append(mj_step_row(plant, mujoco, settings))
    hydraulic = MujocoPlant(_scenario("mujoco-hydraulic"))
    hydraulic.reset(0)
    rows.append(row("plant.mujoco_hydraulic.step",
                    time_calls(lambda i: hydraulic.step(commands[i % n]), c, w),
                    substeps=hydraulic.substeps,
                    hydraulic_substeps=hydraulic.scenario.hydraulic.substeps))
    return rows


def mj_step_row(plant, mujoco, settings: Settings) -> dict[str, Any]:
    """``plant.mujoco.mj_step_bare``: one ``mj_step`` on the plant's model/data from its state."""
    m, d = plant.model, plant.data
    step = mujoco.mj_step
    return row("plant.mujoco.mj_step_bare",
               time_calls(lambda i: step(m, d), settings.calls, settings.warmup),
               nv=int(m.nv), nefc=int(d.nefc))


def _controller_timer(scenario: Scenario, rec: Recording, start: int = 0):
    """(fn, prepare, coordinator, active count) timing ns.linearize + cords.update +
    coordinator.step on the recorded inputs, replayed in order from step ``start``.

    A coordinator with a compiled step (``kernel_state``, the closed form) is timed as the
    loop runs it: the three fused into one compiled call
    (:func:`bench.loop.kernels.models_closed_form`, called as an entry point), then
    ``record`` of its status."""
    from bench.coordinators import make_coordinator, run_info
    from bench.loop import kernels as loop_kernels
    from bench.ns.model import NumericalSubstructure
    from bench.ps.model import PredictiveCords
    from controllers.base import NSTerms

    ns = NumericalSubstructure(scenario)
    cords = PredictiveCords(scenario)
    coordinator = make_coordinator(scenario)
    coordinator.bind(run_info(scenario))
    coordinator.reset()
    terms = NSTerms(M=ns.M, f=ns.f, J=ns.J, K_ns=ns.K, C_ns=ns.C)
    n = len(rec)
    q_ps, qd_ps, lam_ps = rec.q_ps, rec.qd_ps, rec.lam_ps

    active = [0]

    def prepare(i: int) -> None:
        solution = getattr(coordinator, "solution", None)
        if i and solution is not None and np.any(np.abs(solution) >= 1.0 - 1e-9):
            active[0] += 1           # the previous call ended with a bound active
        j = (start + i) % n
        ns.q[:] = rec.q_ns[j]
        ns.qd[:] = rec.qd_ns[j]
        ns.lam[:] = rec.lam_ns[j]

    kernel_state = coordinator.kernel_state
    if kernel_state is None:
        def fn(i: int) -> None:
            j = (start + i) % n
            ns.linearize(j)
            G = cords.update(q_ps[j])
            coordinator.step(q_ps[j], qd_ps[j], lam_ps[j], ns.q, ns.qd, ns.lam, terms, G)
    else:
        bufs = loop_kernels.make_models(ns, cords, DT, kernel_state)
        fused = loop_kernels.entry_points(bufs, False, True,
                                          (q_ps[0], qd_ps[0], lam_ps[0])).models_closed_form
        record = coordinator.record

        def fn(i: int) -> None:
            j = (start + i) % n
            record(fused(bufs, j, q_ps[j], qd_ps[j], lam_ps[j]))

    return fn, prepare, coordinator, active


def controller_row(name: str, scenario: Scenario, rec: Recording, settings: Settings,
                   **extra: Any) -> dict[str, Any]:
    """Timing of one controller step; ``active_share`` = fraction of the calls (warm-up
    included) that ended with at least one bound active, ``over_period`` = timed calls longer
    than the control period."""
    total = settings.calls + settings.warmup
    # a replay shorter than the recording is centred on the pulse response's peak
    peak = int(np.argmax(np.abs(rec.u_ps[:, 0])))
    start = max(0, min(peak - total // 2, len(rec) - total))
    fn, prepare, coordinator, active = _controller_timer(scenario, rec, start)
    times = time_calls(fn, settings.calls, settings.warmup, prepare)
    prepare(total)
    misses = int(np.count_nonzero(times > PERIOD_US))
    return row(name, times, over_period=misses, active_share=active[0] / total,
               solver_failures=int(getattr(coordinator, "solver_failures", 0)), **extra)


def mpc_scenario(horizon: int, backend: str, bounds: dict[str, float] | None = None
                 ) -> Scenario:
    """The ideal scenario's MPC (lag model, n = 1) at horizon N with ``backend``."""
    return _scenario("ideal", controller={"horizon": horizon, "backend": backend,
                                          **(bounds or {})})


def controller_rows(settings: Settings, rec: Recording,
                    horizons: Sequence[int] = MPC_HORIZONS,
                    backends: Sequence[str] = MPC_BACKENDS) -> list[dict[str, Any]]:
    rows = [controller_row("controller.closed_form", _scenario("mujoco"), rec, settings,
                           horizon=1),
            controller_row("controller.regulation_adaptive", _scenario("mujoco-adaptive"), rec,
                           settings, horizon=1)]
    for backend in backends:
        for horizon in horizons:
            rows.append(controller_row(f"controller.mpc.N{horizon}.{backend}",
                                       mpc_scenario(horizon, backend), rec, settings,
                                       horizon=horizon))
    for backend in backends:
        rows.append(controller_row(f"controller.mpc.N{ACTIVE_HORIZON}.{backend}.bounds_active",
                                   mpc_scenario(ACTIVE_HORIZON, backend, ACTIVE_BOUNDS), rec,
                                   settings, horizon=ACTIVE_HORIZON))
    for kind in BASELINE_KINDS:
        rows.append(controller_row(f"controller.{kind}", _scenario("mujoco", controller={
            "kind": kind}), rec, settings))
    return rows


class _StepClock:
    """Loop hook: the wall-clock instant (ns) at which each step completed."""

    def __init__(self, steps: int) -> None:
        self.ends = np.zeros(steps, dtype=np.int64)
        self._clock = time.perf_counter_ns

    def __call__(self, k: int, plant: Any, ns: Any) -> None:
        if k < self.ends.shape[0]:  # the steps of a safe stop after a trip are not timed
            self.ends[k] = self._clock()


def loop_row(scenario_name: str, backend: str, settings: Settings,
             variant: str = "") -> tuple[dict[str, Any], Any]:
    """``loop.<scenario>[.<variant>].<backend>``: per-step times of one run, and the plant it
    ran on; ``variant`` a key of :data:`SPECIMENS` (its links replace the scenario's)."""
    from bench.loop.hybrid import make_plant, run_hybrid
    from bench.scenarios import ring_of_links

    extra = {"specimen": {"links": ring_of_links(SPECIMENS[variant])}} if variant else {}
    scenario = _scenario(scenario_name, controller={"backend": backend},
                         run={"duration": settings.loop_duration}, **extra)
    plant = make_plant(scenario)
    warm = _scenario(scenario_name, controller={"backend": backend},
                     run={"duration": min(0.1, settings.loop_duration)}, **extra)
    run_hybrid(warm, plant=plant)
    clock = _StepClock(scenario.steps)
    with gc_off():
        result = run_hybrid(scenario, plant=plant, on_step=clock)
    steps = result.completed_steps
    per_step = np.diff(clock.ends[:steps]) * 1e-3
    simulated = steps * DT
    name = ".".join(part for part in ("loop", scenario_name, variant, backend) if part)
    out = row(name, per_step, links=scenario.links.n,
              realtime_factor=simulated / result.wall_s, wall_s=result.wall_s,
              mean_us=result.wall_s / steps * 1e6, steps=steps, status=result.status)
    return out, plant


def loop_rows(settings: Settings, loops: Sequence[tuple[str, str, str]] = LOOPS
              ) -> list[dict[str, Any]]:
    import mujoco

    rows = []
    for scenario_name, backend, variant in loops:
        out, plant = loop_row(scenario_name, backend, settings, variant)
        if hasattr(plant, "substeps"):  # the MuJoCo rig: against its bare mj_step
            bare = mj_step_row(plant, mujoco, settings)
            out["mj_step_bare_us"] = bare["median_us"]
            out["substeps"] = plant.substeps
            out["ratio_to_mj_step_bare"] = out["median_us"] / (plant.substeps * bare["median_us"])
        rows.append(out)
        if scenario_name == "mujoco" and not variant:
            rows.extend(loop_breakdown_rows(scenario_name, backend, settings, plant))
    return rows


class _TimedPlant:
    """A plant whose ``step`` is timed; the measurement arrays are the wrapped plant's own."""

    def __init__(self, plant: Any, steps: int) -> None:
        self._plant = plant
        for name in ("q", "qd", "lam", "q_true", "lam_true"):
            setattr(self, name, getattr(plant, name))
        self.times_ns = np.zeros(steps, dtype=np.int64)
        self._k = 0
        self._clock = time.perf_counter_ns

    def reset(self, seed: int = 0) -> None:
        self._plant.reset(seed)
        self._k = 0

    def step(self, u_ps: np.ndarray) -> None:
        start = self._clock()
        self._plant.step(u_ps)
        self.times_ns[self._k] = self._clock() - start
        self._k += 1


def loop_breakdown_rows(scenario_name: str, backend: str, settings: Settings, plant: Any
                        ) -> list[dict[str, Any]]:
    """Where a loop step's time goes, from a second run of the loop (per step, us):
    ``.plant_step`` (PS + TS: delay, IK, cord law, MuJoCo, truth, sensors), ``.controller``
    (NS linearization + cord gain + coordinator, as the loop logs it) and ``.other`` (the
    rest: NS integrator step, logging, hooks)."""
    from bench.loop.hybrid import run_hybrid

    scenario = _scenario(scenario_name, controller={"backend": backend},
                         run={"duration": settings.loop_duration})
    timed = _TimedPlant(plant, scenario.steps)
    clock = _StepClock(scenario.steps)
    with gc_off():
        result = run_hybrid(scenario, plant=timed, on_step=clock)
    n = result.completed_steps
    total = np.diff(clock.ends[:n]) * 1e-3
    plant_us = timed.times_ns[1:n] * 1e-3
    controller_us = result.log.controller_time_us[1:n]
    name = f"loop.{scenario_name}.{backend}"
    return [row(f"{name}.plant_step", plant_us), row(f"{name}.controller", controller_us),
            row(f"{name}.other", np.maximum(total - plant_us - controller_us, 1e-3))]


# -- whole commands ----------------------------------------------------------------------------
def _rtht_run(args: Sequence[str], out_dir: str, env: dict[str, str] | None = None
              ) -> tuple[float, dict[str, Any]]:
    """Wall time (s) of ``rtht run ARGS --quiet --out OUT_DIR`` as a subprocess, and the
    metrics it wrote. Raises RuntimeError with its stderr if it did not complete."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    scenario, *sets = args
    command = [sys.executable, "-m", "bench", "run", scenario, "--quiet", "--force",
               "--out", out_dir]
    for item in sets:
        command += ["--set", item]
    start = time.perf_counter()
    proc = subprocess.run(command, capture_output=True, text=True, env=env, timeout=3600)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} exited {proc.returncode}: {proc.stderr[-500:]}")
    return wall, json.loads((Path(out_dir) / "metrics.json").read_text())


def command_rows(settings: Settings) -> list[dict[str, Any]]:
    """``run.end_to_end``: a whole warm ``rtht run`` (start-up, loop, truth, scoring, files,
    plots), ``commands`` times; ``loop_wall_s`` is the loop's own wall time (metrics.json
    ``wall_s``) and ``ratio_to_loop`` the whole command over it (medians).
    ``startup.cold``: the first run of a scenario in an empty numba cache directory
    (``NUMBA_CACHE_DIR``), compilation included; ``wall_s`` is its wall time."""
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory(prefix="rtht-bench-") as tmp:
        _rtht_run(settings.end_to_end, f"{tmp}/warm")          # caches warm, files in place
        walls, loops = [], []
        for i in range(settings.commands):
            wall, metrics = _rtht_run(settings.end_to_end, f"{tmp}/run{i}")
            walls.append(wall)
            loops.append(float(metrics["wall_s"]))
        wall, loop = float(np.median(walls)), float(np.median(loops))
        rows.append(row("run.end_to_end", np.array(walls) * 1e6, wall_s=wall, loop_wall_s=loop,
                        ratio_to_loop=wall / loop if loop > 0 else math.inf,
                        scenario=" ".join(settings.end_to_end)))
        env = {**os.environ, "NUMBA_CACHE_DIR": f"{tmp}/numba-cache"}
        wall, _ = _rtht_run(settings.cold_start, f"{tmp}/cold", env=env)
        rows.append(row("startup.cold", np.array([wall * 1e6]), wall_s=wall,
                        scenario=" ".join(settings.cold_start)))
    return rows


# -- the suite -------------------------------------------------------------------------------
def run(settings: Settings = FULL, log: Callable[[str], None] | None = None
        ) -> list[dict[str, Any]]:
    """Every row of ``rtht bench``; with ``settings.repeat`` > 1 each row keeps its best run
    (lowest median) of the repetitions."""
    say = log or (lambda line: None)
    best: dict[str, dict[str, Any]] = {}
    order: list[str] = []

    def keep(rows: list[dict[str, Any]]) -> None:
        for r in rows:
            name = r["name"]
            if name not in best:
                order.append(name)
            if name not in best or r["median_us"] < best[name]["median_us"]:
                best[name] = r

    with one_core() as core:
        say(f"pinned to core {core}" if core is not None else "not pinned (no sched_setaffinity)")
        say(f"BLAS limited to one thread in {realtime.limit_blas_threads(1)} libraries")
        say("recording controller inputs from an ideal run")
        rec = record_states()
        for rep in range(settings.repeat):
            for label, make in (("ns", lambda: ns_rows(settings, rec)),
                                ("plants", lambda: plant_rows(settings, rec)),
                                ("controllers", lambda: controller_rows(settings, rec)),
                                ("loops", lambda: loop_rows(settings))):
                say(f"[{rep + 1}/{settings.repeat}] {label}")
                keep(make())
    # Whole commands unpinned, as a user runs them: `rtht run` uses the second core for the
    # truth beside the loop, and a cold start for compiling ahead.
    for rep in range(settings.repeat):
        say(f"[{rep + 1}/{settings.repeat}] whole commands (not pinned)")
        keep(command_rows(settings))
    return [best[name] for name in order]


#: ``rtht bench --sweep``: the stiffness scales of the 12 ideal cases of the timed sweep, 0.5
#: to 2 in geometric steps (assumed: 6 cases per worker of 2, so that the rows measure the
#: steady throughput of the cases more than the sweep's start-up and its last, unpaired case).
SWEEP_SCALES = (0.5, 0.567, 0.644, 0.73, 0.828, 0.94, 1.07, 1.21, 1.37, 1.56, 1.76, 2.0)


def bench_sweep(duration: float, scales: Sequence[float] = SWEEP_SCALES):
    """The timed sweep: a case of the ideal scenario for each k_model / k in ``scales``
    (:data:`SWEEP_SCALES`; one plant, so the truth is computed once and shared, as in any
    sweep)."""
    from bench.app import sweeps

    cases = [sweeps.Case(f"k{scale:g}", f"k_model = {scale:g} k",
                         {"controller.stiffness_scale": scale}) for scale in scales]
    return sweeps.build("bench", "rtht bench --sweep", "ideal", cases,
                        ("controller.stiffness_scale",), duration)


def _timed_sweep(sweep, out_dir: str, workers: int, scheduler: str | None = None) -> float:
    """Wall time (s) of :func:`bench.app.sweeps.run_sweep`; RuntimeError if a case failed."""
    from bench.app import sweeps

    start = time.perf_counter()
    rows = sweeps.run_sweep(sweep, out_dir, workers=workers, scheduler=scheduler)
    wall = time.perf_counter() - start
    failed = [r["id"] for r in rows if r["status"] != "completed"]
    if failed:
        raise RuntimeError(f"sweep cases {failed} did not complete: "
                           f"{rows[0]['status'] if rows else ''}")
    return wall


def sweep_rows(settings: Settings, log: Callable[[str], None] | None = None
               ) -> list[dict[str, Any]]:
    """``sweep.workers1`` / ``sweep.workers2``: the whole :func:`bench_sweep` (the parent's
    loading of the kernels and the shared truth, worker start-up, 12 cases, summary; no
    per-case figures, as ``rtht sweep``) on a process pool of 1 and 2 workers: with 6 cases
    per worker the figure is dominated by the steady throughput of the cases, the start-up
    is in it once. ``cases_per_minute``, and ``speedup`` (2 workers over 1) on the second.
    ``sweep.dask_local``: the same sweep on a Dask LocalCluster of 2 workers on 127.0.0.1;
    ``overhead_per_case_s`` is its wall time less the 2-worker pool's, per case (cluster
    start-up included). The median of a row is its wall time per case. Not pinned to a core:
    the workers need them all; a first untimed one-case sweep warms the numba cache."""
    import tempfile

    say = log or (lambda line: None)
    sweep = bench_sweep(settings.sweep_duration)
    cases = len(sweep.cases)
    rows = []
    with tempfile.TemporaryDirectory(prefix="rtht-bench-sweep-") as tmp:
        say("sweep: warming the compiled kernels")
        _timed_sweep(bench_sweep(settings.sweep_duration, SWEEP_SCALES[:1]), f"{tmp}/warm", 1)
        walls = {}
        for workers in (1, 2):
            say(f"sweep: {cases} cases on {workers} worker process(es)")
            walls[workers] = min(_timed_sweep(sweep, f"{tmp}/w{workers}-{rep}", workers)
                                 for rep in range(settings.repeat))
            extra = {"speedup": walls[1] / walls[2]} if workers == 2 else {}
            rows.append(row(f"sweep.workers{workers}", np.array([walls[workers] / cases * 1e6]),
                            wall_s=walls[workers], cases=cases, workers=workers,
                            cases_per_minute=60.0 * cases / walls[workers], **extra))
        say(f"sweep: {cases} cases on a Dask LocalCluster of 2 workers (127.0.0.1)")
        dask = min(_timed_sweep(sweep, f"{tmp}/dask-{rep}", 2, scheduler="local")
                   for rep in range(settings.repeat))
        rows.append(row("sweep.dask_local", np.array([dask / cases * 1e6]), wall_s=dask,
                        cases=cases, workers=2, cases_per_minute=60.0 * cases / dask,
                        overhead_per_case_s=(dask - walls[2]) / cases))
    return rows


def scaling_rows(settings: Settings, rec: Recording | None = None,
                 horizons: Sequence[int] = SCALING_HORIZONS,
                 backends: Sequence[str] = SCALING_BACKENDS,
                 cords: Sequence[int] = SCALING_CORDS,
                 cord_horizons: Sequence[int] = SCALING_CORD_HORIZONS) -> list[dict[str, Any]]:
    """Cost of the controller step against N, and of the generic condensed QP against n_c.

    ``scaling.N<N>.<backend>``: as ``controller.mpc`` (ideal scenario's MPC, linearization
    included). ``scaling.cords<n_c>.N<N>``: the controllers' kernels are compiled for 4 cords,
    so the cord count is varied on the generic, size-agnostic path: condensing (eq. (41),
    :func:`controllers.condensing.condense_into`) of a PS and an NS model with
    z = [q (6), qd (6), lam (n_c)] and u = (6 | n_c), the dense Hessian and gradient of
    eq. (42) from them (numpy), and a Cholesky solve (eq. (46)); the QP has (6 + n_c) N
    variables.
    """
    with one_core():
        realtime.limit_blas_threads(1)
        rec = record_states() if rec is None else rec
        rows = []
        for backend in backends:
            for horizon in horizons:
                rows.append(controller_row(f"scaling.N{horizon}.{backend}",
                                           mpc_scenario(horizon, backend), rec, settings,
                                           horizon=horizon, variables=10 * horizon))
        for n_c in cords:
            for horizon in cord_horizons:
                rows.append(generic_qp_row(n_c, horizon, settings))
    return rows


def generic_qp_row(n_cords: int, horizon: int, settings: Settings) -> dict[str, Any]:
    """``scaling.cords<n_c>.N<N>``: generic condensing + dense QP + closed-form solve."""
    from controllers.condensing import condense_into

    nz = 12 + n_cords
    rng = np.random.default_rng(n_cords)
    models = []
    for nu in (6, n_cords):
        a = np.eye(nz) + 1e-3 * rng.standard_normal((nz, nz))
        b = rng.standard_normal((nz, nu))
        c = 1e-3 * rng.standard_normal(nz)
        z0 = rng.standard_normal(nz)
        models.append((a, b, c, z0, np.empty((horizon * nz, nz)),
                       np.empty((horizon * nz, horizon * nu)), np.empty(horizon * nz)))
    sign = np.concatenate([-np.ones(12), np.ones(n_cords)])
    s_big = np.tile(sign, horizon)
    qdiag = np.tile(np.full(nz, 1e6), horizon)
    nv = (6 + n_cords) * horizon
    e_b = np.empty((horizon * nz, nv))
    free = np.empty(horizon * nz)
    (a_p, b_p, c_p, z_p, ca_p, cb_p, cc_p), (a_n, b_n, c_n, z_n, ca_n, cb_n, cc_n) = models
    cols_ps = 6 * horizon

    def fn(i: int) -> None:
        condense_into(a_p, b_p, c_p, ca_p, cb_p, cc_p)
        condense_into(a_n, b_n, c_n, ca_n, cb_n, cc_n)
        e_b[:, :cols_ps] = cb_p
        np.multiply(cb_n, s_big[:, None], out=e_b[:, cols_ps:])
        np.add(ca_p @ z_p + cc_p, s_big * (ca_n @ z_n + cc_n), out=free)
        weighted = e_b * qdiag[:, None]
        h = e_b.T @ weighted
        g = weighted.T @ free
        chol = np.linalg.cholesky(h + 1e-9 * np.eye(nv))
        np.linalg.solve(chol.T, np.linalg.solve(chol, -g))

    times = time_calls(fn, settings.calls, settings.warmup)
    return row(f"scaling.cords{n_cords}.N{horizon}", times, cords=n_cords, horizon=horizon,
               variables=nv)


# -- output ----------------------------------------------------------------------------------
def _extra(r: dict[str, Any]) -> str:
    parts = []
    if "realtime_factor" in r:
        parts.append(f"{r['realtime_factor']:.1f}x real time")
    if "ratio_to_loop" in r:
        parts.append(f"{r['wall_s']:.2f} s whole command, {r['ratio_to_loop']:.2f}x its loop "
                     f"({r['loop_wall_s']:.2f} s)")
    elif "cases_per_minute" in r:
        parts.append(f"{r['cases_per_minute']:.1f} cases/min ({r['cases']} cases, "
                     f"{r['wall_s']:.1f} s)")
        if "speedup" in r:
            parts.append(f"speedup {r['speedup']:.2f}x over 1 worker")
        if "overhead_per_case_s" in r:
            parts.append(f"{r['overhead_per_case_s']:+.2f} s per case against the process pool")
    elif r["name"] == "startup.cold":
        parts.append(f"{r['wall_s']:.1f} s, empty numba cache")
    if "ratio_to_mj_step_bare" in r:
        parts.append(f"{r['ratio_to_mj_step_bare']:.2f}x bare mj_step "
                     f"({r['mj_step_bare_us']:.1f} us, {r['substeps']} per step)")
    if r.get("active_share"):
        parts.append(f"bounds active in {100 * r['active_share']:.0f} % of calls")
    if r.get("over_period"):
        parts.append(f"{r['over_period']} calls over the period")
    if r.get("solver_failures"):
        parts.append(f"{r['solver_failures']} solver failures")
    return ", ".join(parts)


#: Rows that time a whole command (or a sweep's case): their columns are printed in seconds.
WHOLE_COMMAND_PREFIXES = ("run.end_to_end", "startup.cold", "sweep.")


def _budgets(r: dict[str, Any]) -> list[tuple[str, bool]]:
    """(budget, met) of a row, from docs/design.md §5 and the README's Performance table."""
    name, median, p99 = r["name"], r["median_us"], r["p99_us"]
    out: list[tuple[str, bool]] = []
    if name == "controller.closed_form":
        out.append(("median <= 25 us", median <= 25.0))
    elif name == "controller.regulation_adaptive":
        out += [("median <= 60 us", median <= 60.0), ("p99 <= 244 us", p99 <= 244.0)]
    elif name == "controller.mpc.N10.daqp":
        out += [("median <= 244 us", median <= 244.0), ("p99 < 488 us", p99 < PERIOD_US)]
    elif name in {f"controller.{kind}" for kind in BASELINE_KINDS}:
        out.append(("median < 488 us", median < PERIOD_US))
    elif name == "loop.mujoco.closed_form":
        if "realtime_factor" in r:
            out.append((">= 10x real time", r["realtime_factor"] >= 10.0))
        if "ratio_to_mj_step_bare" in r:
            out.append(("<= 2.0x bare mj_step", r["ratio_to_mj_step_bare"] <= 2.0))
    elif name == "run.end_to_end" and "ratio_to_loop" in r:
        out.append(("<= 2.0x its loop (targeted)", r["ratio_to_loop"] <= 2.0))
    elif name == "startup.cold":
        out.append(("<= 20 s", r["wall_s"] <= 20.0))
    elif name == "sweep.workers2" and "speedup" in r:
        out.append((">= 1.7x over 1 worker", r["speedup"] >= 1.7))
    return out


def over_budget(r: dict[str, Any]) -> list[str]:
    """The budgets a row misses (empty: none, or the row has none)."""
    return [budget for budget, met in _budgets(r) if not met]


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """A fixed-width table: name, median, p99, max (us; s for a whole command's rows), % of
    the control period, notes; a row over one of its budgets is marked ``OVER``, and a last
    line counts them (a smoke run's few repetitions make its medians rough)."""
    width = max(len("name"), *(len(r["name"]) for r in rows))
    lines = [f"{'name':<{width}}  {'median':>12}  {'p99':>12}  {'max':>12}  "
             f"{'% period':>8}  notes",
             "-" * (width + 66)]
    over = []
    for r in rows:
        whole = r["name"].startswith(WHOLE_COMMAND_PREFIXES)
        if whole:
            cells = [f"{r[k] / 1e6:.2f} s" for k in ("median_us", "p99_us", "max_us")]
            share = "-"
        else:
            cells = [f"{r['median_us']:.2f} us", f"{r['p99_us']:.2f} us", f"{r['max_us']:.1f} us"]
            share = f"{100.0 * r['median_us'] / PERIOD_US:.1f}"
        missed = over_budget(r)
        notes = _extra(r)
        if missed:
            over.append(r["name"])
            notes = f"OVER budget ({'; '.join(missed)})" + (f", {notes}" if notes else "")
        lines.append(f"{r['name']:<{width}}  {cells[0]:>12}  {cells[1]:>12}  {cells[2]:>12}  "
                     f"{share:>8}  {notes}".rstrip())
    if over:
        lines.append(f"over a budget (docs/design.md §5): {', '.join(over)}")
    return "\n".join(lines)


def check_rows(rows: Sequence[dict[str, Any]]) -> None:
    """Raise ValueError unless every timing is a finite positive number."""
    for r in rows:
        for key in ("median_us", "p99_us", "max_us"):
            value = r[key]
            if not (isinstance(value, float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{r['name']}: {key} = {value!r}")
