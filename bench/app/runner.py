"""Run a scenario end to end: simulate, score, write the run directory, plot.

This is what ``rtht run`` does; scripts and sweeps call :func:`execute` too.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.analysis import metrics as metrics_mod
from bench.analysis import results
from bench.app.signals import Interrupts, NoInterrupts
from bench.app.workers import ForkedCall, ForkedCallFailed, fork_helps
from bench.config import DOF_NAMES, DT, Scenario
from bench.loop import realtime
from bench.loop.hybrid import LoopResult, StepHook, run_hybrid
from bench.loop.interlocks import check_scenario
from bench.ns import loads, reference

Progress = Callable[[int, int, float], None]

#: Plants that are monolithic simulations, not hybrid tests.
MONOLITHIC = ("reference", "reference-linear", "twin")


def truth_of(scenario: Scenario, steps: int | None = None) -> dict[str, np.ndarray] | None:
    """The plant's monolithic truth: the reference (ideal plant) or the twin (mujoco plant)."""
    if scenario.run.plant == "ideal":
        return reference.simulate(scenario, steps)
    if scenario.run.plant == "mujoco":
        from bench.plants.twin import simulate_twin

        return simulate_twin(scenario)
    return None


def truth_key(scenario: Scenario) -> str:
    """A name for the monolithic truth of ``scenario``: a hash of what the truth depends on
    (the plant, the NS and its load, the cords, the duration and the seed), not of the
    coordinator, transfer system or sensors."""
    data = scenario.to_dict()
    inputs = {"plant": scenario.run.plant, "ns": data["ns"], "cords": data["cords"],
              "steps": scenario.steps, "seed": scenario.run.seed}
    text = json.dumps(inputs, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:24]


def truth_file(scenario: Scenario, cache_dir: str | os.PathLike) -> Path:
    """Where :func:`cached_truth` keeps the truth of ``scenario`` in ``cache_dir``."""
    return Path(cache_dir) / f"{truth_key(scenario)}.npz"


def cached_truth(scenario: Scenario,
                 cache_dir: str | os.PathLike | None) -> dict[str, np.ndarray] | None:
    """:func:`truth_of`, read from ``cache_dir/<truth_key>.npz`` when an earlier case of the
    same plant wrote it (written atomically otherwise); no cache when ``cache_dir`` is None.

    The cache is only valid for one version of the code: a sweep makes a fresh one per run.
    """
    if cache_dir is None:
        return truth_of(scenario)
    path = truth_file(scenario, cache_dir)
    if path.is_file():
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    truth = truth_of(scenario)
    if truth is not None:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **{k: np.asarray(v) for k, v in truth.items()})
        os.replace(tmp, path)
    return truth


def _monolithic(scenario: Scenario) -> tuple[dict[str, np.ndarray], dict[str, Any], float]:
    start = time.perf_counter()
    plant = scenario.run.plant
    if plant == "twin":
        from bench.plants.twin import simulate_twin

        motion = simulate_twin(scenario)
        lam_ns = -np.asarray(motion["lam"])  # tension -> the NS interface force (paper sign)
    else:
        motion = reference.simulate(scenario, linear=plant == "reference-linear")
        lam_ns = motion["lam"]
    wall = time.perf_counter() - start
    series = {"t": motion["t"], "q_ns": motion["q"], "qd_ns": motion["qd"], "lam_ns": lam_ns}
    cells = tuple(str(i + 1) for i in range(np.shape(lam_ns)[1]))
    scores = _null_scores(cells)
    if plant == "reference-linear" and scenario.run.compare_reference:
        truth = reference.simulate(scenario)
        series["q_ref"] = truth["q"]
        scores["reference_error"] = metrics_mod.nrms_percent(
            series["q_ns"] - truth["q"], truth["q"], DOF_NAMES)
    return series, scores, wall


def _null_scores(cells: tuple[str, ...] = ()) -> dict[str, Any]:
    """The indices of a run that has none (a monolithic simulation): every entry None;
    ``cells`` names the load cells of J3."""
    empty = {name: None for name in (*DOF_NAMES, "overall")}
    per_cell = {name: None for name in (*cells, "overall")}
    absolute = {name: None for name in (*DOF_NAMES, "translation", "rotation")}
    return {"J1": dict(empty), "J2": dict(empty), "J3": dict(per_cell),
            "J3_dynamic": dict(per_cell), "reference_error": dict(empty),
            "reference_error_rms": dict(absolute), "reference_error_peak": dict(absolute),
            "J2_true": dict(empty), "signals": dict(metrics_mod.SIGNALS)}


def cord_elongations(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Cord elongations delta_i = |P_i O| - l0 (T, 4), m, of table poses q (T, 6), eq. (9)."""
    from bench.ns import generated as gen
    from bench.ns.model import cord_parameters

    pc = cord_parameters(scenario, 1.0)
    pc[4] = 0.0  # unit stiffness, no pretension: the "tension" is the elongation itself
    out = np.empty((len(q), 4))
    J = np.empty((4, 6))
    for k, pose in enumerate(np.ascontiguousarray(q, dtype=float)):
        gen.cord_state(pc, pose, J, out[k])
    return out


def score(scenario: Scenario, result: LoopResult,
          truth: dict[str, np.ndarray] | None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Series for timeseries.npz and the metrics of docs/design.md §3 for a hybrid run."""
    series = result.series()
    q_ref = None
    if truth is not None:
        q_ref = truth["q"][: result.completed_steps]
        series["q_ref"] = q_ref
    if len(series["q_ps"]):
        # From the measured pose: filtered like the load cells, so the loop of Fig. 15 shows
        # the cords' dissipation, not the conditioning filter's lag.
        series["elongation"] = cord_elongations(scenario, series["q_ps"])
    scores = metrics_mod.compute_metrics(series["t"], series["q_ns"], series["q_ps"],
                                         series["lam_ns"], series["lam_ps"], q_ref=q_ref,
                                         q_ps_true=series.get("q_ps_true"),
                                         load_onset=loads.onset(scenario))
    timing, misses = metrics_mod.timing_summary(series["controller_time_us"])
    scores["controller_time_us"] = timing
    scores["deadline_misses"] = misses
    scores["solver_failures"] = result.solver_failures
    # Safety (bench/loop/interlocks.py, bench/ps/faults.py): what stopped the run, the safe stop
    # after it, and the injected fault; None where there was none.
    scores["solver_failures_max_in_row"] = result.max_solver_failure_streak
    scores["trip"] = result.trip.to_dict() if result.trip is not None else None
    scores["safe_stop"] = result.stop.summary() if result.stop is not None else None
    scores["fault"] = result.fault.summary() if result.fault is not None else None
    scores["coordinator"] = result.coordinator_summary or None
    return series, scores


def execute(scenario: Scenario, out_dir: str | os.PathLike | None = None,
            progress: Progress | None = None, plots: bool = True,
            on_step: StepHook | None = None,
            pacer: realtime.Pacer | None = None, coordinator: Any = None,
            interrupts: Interrupts | None = None,
            truth_cache: str | os.PathLike | None = None,
            log: Callable[[str], None] | None = None,
            plot_format: str = "png", parallel_truth: bool | None = None,
            parallel_plots: bool | None = None) -> dict[str, Any]:
    """Simulate ``scenario``; write ``out_dir`` (metrics.json, timeseries.npz, plots) if given.

    This is the one public call for a whole run, with the same metrics as ``rtht run``:
    ``coordinator`` (any object with ``reset()`` and the eight-argument ``step`` of
    :mod:`controllers.base`) replaces the one ``controller.kind`` names, e.g. from a notebook::

        metrics = runner.execute(scenarios.load("mujoco"), coordinator=MyCoordinator(),
                                 out_dir="runs/mine")
        print(metrics["status"], metrics["J2"]["overall"], metrics["reference_error"])

    ``on_step(k, plant, ns)`` is passed to :func:`bench.loop.hybrid.run_hybrid` (e.g. a video
    recorder); monolithic plants have no loop and never call it. A ``pacer``
    (:class:`bench.loop.realtime.Pacer`) runs after ``on_step`` at every step and its summary
    becomes the ``"realtime"`` section of the metrics (jitter, late starts, deadline misses).

    After the loop (hybrid plants) its series are written first; the truth, scoring and
    plots follow, and a failure or an interrupt in any of them is recorded in ``"stages"``
    and the status ("failed after the loop: ..." or "aborted: interrupted ..."), never losing
    what the loop produced. ``interrupts`` (:class:`bench.app.signals.Interrupts`, the CLI's
    handler) tells whether a signal arrived, and its deferred spans protect the writes.

    ``truth_cache``: a folder where the monolithic truth is shared between runs of the same
    plant (:func:`cached_truth`; a sweep passes one).

    ``log(line)`` hears of every phase that can take more than a moment (building the plant
    and loading the compiled kernels, the truth, scoring, writing, plots), so that no phase
    of a long run is silent.

    ``plot_format``: the figures' file format, png, svg or pdf (:data:`bench.app.plots.FORMATS`).

    ``parallel_truth``: simulate the monolithic truth of a hybrid run in a forked child
    process beside the loop (it depends only on what :func:`truth_key` hashes), collected
    after the loop; False simulates it after the loop in this process (the same series, bit
    for bit). None (default) chooses the child where it can help: ``fork`` available, more
    than one core allowed, no ``pacer`` (a paced run keeps the machine to itself), and this
    process not itself a worker of a process pool (a sweep's cases are already parallel).

    ``parallel_plots``: draw about half of the figures in a forked child process while this
    one draws the others (:func:`bench.app.plots.draw_figures`: the same files, byte for
    byte); False draws them all here. None (default) chooses as for ``parallel_truth`` (the
    loop is over: a ``pacer`` does not matter). A failing figure is recorded in
    ``stages["plots"]`` by its file name, from either process.

    Returns the metrics dict (with "status", "scenario", "wall_s", "realtime_factor").
    """
    say = log if log is not None else (lambda line: None)
    interrupts = interrupts if interrupts is not None else NoInterrupts()
    stages: dict[str, str] = {}
    if scenario.run.plant in MONOLITHIC:
        try:
            series, scores, wall = _monolithic(scenario)
            status, steps = "completed", scenario.steps
            stages["simulation"] = "completed"
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            # Aborted, and said so in metrics.json (exit 1): the simulation keeps no series
            # of its own to write, so the folder holds the status and the scenario.
            status = f"aborted: the {scenario.run.plant} simulation failed: {_one_line(exc)}"
            series, scores, wall, steps = {"t": np.zeros(0)}, _null_scores(), 0.0, 0
            stages["simulation"] = f"failed: {_one_line(exc)}"
            plots = False
    else:
        check_scenario(scenario)  # before the truth's child is forked: a refusal is exit 2 here
        if pacer is not None:
            pacer.reset()
        job = None
        if scenario.run.compare_reference and fork_helps(parallel_truth, pacer is not None):
            job = TruthJob.start(scenario, truth_cache)
            if job is not None:
                say(f"simulating the monolithic truth ({_truth_name(scenario)}) beside the "
                    "loop, in a second process")
        try:
            say("building the plant and the coordinator, loading the compiled kernels (the "
                "first run compiles them: 20-30 s)")
            result = run_hybrid(scenario, progress=_watching(progress, interrupts),
                                on_step=realtime.chain(on_step, pacer), coordinator=coordinator)
            status, steps, wall = result.status, result.completed_steps, result.wall_s
            series = result.series()
            loop_state = "interrupted" if result.interrupted else "completed"
            base = {"status": status if status != "completed" else
                    "incomplete: the run stopped after its loop, before scoring",
                    "scenario": scenario.to_dict(), "wall_s": wall,
                    "stages": {"loop": loop_state, "truth": "pending", "scoring": "pending"}}
            if out_dir is not None:  # the loop's results first: nothing after the loop loses them
                with interrupts.deferred():
                    results.write_run(out_dir, base, series)
            status, series, scores = _after_loop(scenario, result, interrupts, stages, pacer,
                                                 truth_cache, say, job)
        finally:
            if job is not None:
                with interrupts.deferred():  # a signal while the child is reaped only counts
                    job.stop()
    simulated = steps * DT
    out: dict[str, Any] = {"status": status, "scenario": scenario.to_dict(), **scores,
                           "wall_s": wall,
                           "realtime_factor": simulated / wall if wall > 0 else None}
    out["stages"] = stages
    if out_dir is not None:
        say("writing metrics.json and timeseries.npz")
        with interrupts.deferred():
            results.write_run(out_dir, out, series)
        if plots:
            say("drawing the plots")
            from bench.app import plots as plots_mod

            try:
                plots_mod.draw_figures(out_dir, series, out, plot_format,
                                       scenario.interlocks.max_spurious_energy,
                                       parallel=fork_helps(parallel_plots, False))
            except KeyboardInterrupt:  # the results are written; the figures are not all
                _record(out, stages, "plots", "skipped (interrupted)", None)
                if out["status"] == "completed":
                    out["status"] = "aborted: interrupted by the user while drawing the plots"
            except Exception as exc:  # the results are on disk; say what is missing
                line = str(exc) if isinstance(exc, plots_mod.FigureFailed) else _one_line(exc)
                _record(out, stages, "plots", f"failed: {line}", "plots")
            if "plots" in stages:  # only a failed or skipped plot stage is recorded
                with interrupts.deferred():
                    results.write_metrics(out_dir, out)
    return out


def _watching(progress: Progress | None, interrupts: Interrupts) -> Progress:
    """``progress`` that also raises KeyboardInterrupt once a signal has been counted: a
    backstop (every 2048 steps) for a KeyboardInterrupt that native code swallowed."""

    def call(k: int, steps: int, wall: float) -> None:
        if interrupts.interrupted:
            raise KeyboardInterrupt
        if progress is not None:
            progress(k, steps, wall)

    return call


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:300]


def _record(out: dict, stages: dict, stage: str, what: str, failed: str | None) -> None:
    """Note what happened to a stage after the loop; a failure makes a completed run failed."""
    stages[stage] = what
    if failed is not None and out["status"] == "completed":
        out["status"] = f"failed after the loop: {failed} {what}"


def _after_loop(scenario: Scenario, result: LoopResult, interrupts, stages: dict,
                pacer, truth_cache=None, say=lambda line: None, job: "TruthJob | None" = None
                ) -> tuple[str, dict[str, np.ndarray], dict[str, Any]]:
    """Truth and scoring of a finished loop. A failure or an interrupt here is recorded in
    ``stages`` and the status; it never loses the loop's series. ``job``: the truth already
    being simulated in a child process (:class:`TruthJob`), else it is simulated here."""
    status = result.status
    stages["loop"] = "interrupted" if result.interrupted else "completed"
    truth = None
    if not scenario.run.compare_reference:
        stages["truth"] = "not asked (run.compare_reference = false)"
    elif result.interrupted or interrupts.interrupted:
        stages["truth"] = "skipped (interrupted)"
    else:
        try:
            if job is not None:
                say(f"waiting for the monolithic truth ({_truth_name(scenario)})")
                truth = job.result()
            else:
                say(f"simulating the monolithic truth ({_truth_name(scenario)}) for the "
                    "reference error")
                truth = cached_truth(scenario, truth_cache)
            stages["truth"] = "completed"
        except KeyboardInterrupt:
            stages["truth"] = "skipped (interrupted)"
            if status == "completed":
                status = "aborted: interrupted by the user during the truth simulation"
        except Exception as exc:
            line = exc.line if isinstance(exc, ForkedCallFailed) else _one_line(exc)
            stages["truth"] = f"failed: {line}"
            if status == "completed":
                status = f"failed after the loop: truth simulation {line}"
    try:
        say("scoring")
        series, scores = score(scenario, result, truth)
        if result.energy is not None:
            scores["energy"] = result.energy.summary()
        if pacer is not None:
            scores["realtime"] = pacer.summary(series["controller_time_us"])
        stages["scoring"] = "completed"
    except KeyboardInterrupt:
        series, scores = result.series(), {}
        stages["scoring"] = "skipped (interrupted)"
        if status == "completed":
            status = "aborted: interrupted by the user during scoring"
    except Exception as exc:
        series, scores = result.series(), {}
        stages["scoring"] = f"failed: {_one_line(exc)}"
        if status == "completed":
            status = f"failed after the loop: scoring {_one_line(exc)}"
    return status, series, scores


def default_out_dir(scenario: Scenario) -> Path:
    """``runs/<scenario name>`` under the working directory."""
    return Path("runs") / scenario.name


# -- the truth beside the loop ------------------------------------------------------------------
def _truth_name(scenario: Scenario) -> str:
    return "twin" if scenario.run.plant == "mujoco" else "reference"


class TruthJob(ForkedCall):
    """The monolithic truth (:func:`cached_truth`) simulated in a forked child process
    (:class:`bench.app.workers.ForkedCall`) while the parent runs the loop."""

    @classmethod
    def start(cls, scenario: Scenario,
              truth_cache: str | os.PathLike | None) -> "TruthJob | None":
        """Fork the child; None when there is nothing to simulate (no truth for this plant,
        or a cached one: :func:`cached_truth` reads it after the loop)."""
        if scenario.run.plant not in ("ideal", "mujoco"):
            return None
        if truth_cache is not None and truth_file(scenario, truth_cache).is_file():
            return None
        return super().start(cached_truth, (scenario, truth_cache), "truth")
