"""Run a scenario end to end: simulate, score, write the run directory, plot.

This is what ``rtht run`` does; scripts and sweeps call :func:`execute` too. The truth
(bench/app/truth.py) and the scoring (bench/app/scoring.py) are modules of their own; their
public names are re-exported here.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.analysis import results
from bench.app.processes import ForkedCallFailed, fork_helps
from bench.app.scoring import cord_elongations, monolithic, null_scores, score  # noqa: F401
from bench.app.signals import Interrupts, NoInterrupts
from bench.app.truth import (MONOLITHIC, TruthJob, cached_truth, truth_file,  # noqa: F401
                             truth_key, truth_name, truth_of)
from bench.config import DT, Scenario
from bench.errors import ConfigError
from bench.loop import realtime
from bench.loop.hybrid import LoopResult, StepHook, run_hybrid
from bench.loop.interlocks import check_scenario

Progress = Callable[[int, int, float], None]

def execute(scenario: Scenario | str | os.PathLike, out_dir: str | os.PathLike | None = None,
            progress: Progress | None = None, plots: bool = True,
            on_step: StepHook | None = None,
            pacer: realtime.Pacer | None = None, coordinator: Any = None,
            interrupts: Interrupts | None = None,
            truth_cache: str | os.PathLike | None = None,
            log: Callable[[str], None] | None = None,
            plot_format: str = "png", parallel_truth: bool | None = None,
            parallel_plots: bool | None = None, force: bool = False) -> dict[str, Any]:
    """Simulate ``scenario``; write ``out_dir`` (metrics.json, timeseries.npz, plots) if given.

    This is the one public call for a whole run, with the same metrics as ``rtht run``:
    ``scenario`` is a :class:`bench.config.Scenario`, or what ``rtht run`` takes (a built-in
    name such as ``"ideal"``, or a TOML file), loaded by :func:`bench.scenarios.load`.
    ``coordinator`` (any object with ``reset()`` and the eight-argument ``step`` of
    :mod:`controllers.base`) replaces the one ``controller.kind`` names, e.g. from a notebook::

        metrics = runner.execute("mujoco", coordinator=MyCoordinator(), out_dir="runs/mine",
                                 log=print)
        print(metrics["status"], metrics["J2"]["overall"], metrics["reference_error"])

    ``log=print`` prints what ``rtht run`` prints of its phases (below); without it a run is
    silent. An ``out_dir`` that exists and is not empty is refused (ConfigError "out_dir"),
    as ``rtht run --out`` refuses it, unless ``force=True``, which writes into it over the
    files of the same names.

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
    if isinstance(scenario, (str, os.PathLike)):
        from bench import scenarios

        scenario = scenarios.load(scenario)
    if out_dir is not None and not force:
        _check_empty(Path(out_dir))
    say = log if log is not None else (lambda line: None)
    interrupts = interrupts if interrupts is not None else NoInterrupts()
    stages: dict[str, str] = {}
    if scenario.run.plant in MONOLITHIC:
        try:
            series, scores, wall = monolithic(scenario)
            status, steps = "completed", scenario.steps
            stages["simulation"] = "completed"
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            # Aborted, and said so in metrics.json (exit 1): the simulation keeps no series
            # of its own to write, so the folder holds the status and the scenario.
            status = f"aborted: the {scenario.run.plant} simulation failed: {_one_line(exc)}"
            series, scores, wall, steps = ({"t": np.zeros(0)},
                                           null_scores(scenario.links.cell_names), 0.0, 0)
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
                say(f"simulating the monolithic truth ({truth_name(scenario)}) beside the "
                    "loop, in a second process")
        try:
            say(_building_line())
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
                # The cells' names label the force panels (not an array of the npz file).
                named = {**series, "cell_names": scenario.links.cell_names}
                plots_mod.draw_figures(out_dir, named, out, plot_format,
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


def _check_empty(out_dir: Path) -> None:
    """ConfigError ("out_dir") unless ``out_dir`` is missing or an empty folder."""
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ConfigError("out_dir", f"{str(out_dir)!r} exists and is not empty: a run there "
                                     "would overwrite it; pass force=True to write into it")


def _building_line() -> str:
    """The phase line of the plant's construction: a cold numba cache (no kernel compiled
    yet, controllers/numba_cache.py) is said to compile, a warm one to load."""
    from controllers import numba_cache

    if numba_cache.holds_kernels():
        return "building the plant and the coordinator, loading the compiled kernels"
    return ("building the plant and the coordinator, compiling the numba kernels into an "
            "empty cache (once: about 20 s on an idle 2-core machine)")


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
                say(f"waiting for the monolithic truth ({truth_name(scenario)})")
                truth = job.result()
            else:
                say(f"simulating the monolithic truth ({truth_name(scenario)}) for the "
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
