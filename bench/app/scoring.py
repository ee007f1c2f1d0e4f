"""Scoring of a run: the series and indices of a hybrid run's loop against its truth, and of a
monolithic simulation (metrics.json, docs/design.md §3)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from bench import plants
from bench.analysis import metrics as metrics_mod
from bench.config import DOF_NAMES, Scenario
from bench.loop.hybrid import LoopResult
from bench.ns import loads
from bench.rig import PLANTS


def monolithic(scenario: Scenario) -> tuple[dict[str, np.ndarray], dict[str, Any], float]:
    start = time.perf_counter()
    kind = PLANTS[scenario.run.plant]
    motion = plants.simulate(scenario)
    # A tension -> the NS interface force (paper sign)
    lam_ns = -np.asarray(motion["lam"]) if kind.lam_is_tension else motion["lam"]
    wall = time.perf_counter() - start
    series = {"t": motion["t"], "q_ns": motion["q"], "qd_ns": motion["qd"], "lam_ns": lam_ns}
    scores = null_scores(scenario.links.cell_names)
    q_ref = None
    if kind.truth is not None and scenario.run.compare_reference:
        truth = plants.simulate(scenario, kind.truth)
        series["q_ref"] = q_ref = truth["q"]
        scores["reference_error"] = metrics_mod.nrms_percent(
            series["q_ns"] - truth["q"], truth["q"], DOF_NAMES)
    _add_community_indices(scores, series, series["q_ns"], None, q_ref, loads.onset(scenario))
    return series, scores, wall


def null_scores(cells: tuple[str, ...] = ()) -> dict[str, Any]:
    """The indices of a run that has none (a monolithic simulation): every entry None;
    ``cells`` names the load cells of J3."""
    empty = {name: None for name in (*DOF_NAMES, "overall")}
    per_cell = {name: None for name in (*cells, "overall")}
    absolute = {name: None for name in (*DOF_NAMES, "translation", "rotation")}
    return {"J1": dict(empty), "J2": dict(empty), "J3": dict(per_cell),
            "J3_dynamic": dict(per_cell), "reference_error": dict(empty),
            "reference_error_rms": dict(absolute), "reference_error_peak": dict(absolute),
            "J2_true": dict(empty), "signals": dict(metrics_mod.SIGNALS)}


def _add_community_indices(scores: dict[str, Any], series: dict[str, np.ndarray],
                           q_ns: np.ndarray, q_ps: np.ndarray | None, q_ref: np.ndarray | None,
                           load_onset: float) -> None:
    """The RTHS community's indices (:func:`bench.analysis.metrics.community_indices`) into
    ``scores`` (their signals and null reasons too) and the tracking indicator over time into
    ``series`` (``tracking_indicator`` (T, 6), hybrid runs only)."""
    per_dof = {key: scores.get(key) or {} for key in ("reference_error", "J2", "J2_true")}
    extra, nulls, ti = metrics_mod.community_indices(series["t"], q_ns, q_ps, q_ref=q_ref,
                                                     load_onset=load_onset, per_dof=per_dof)
    scores.update(extra)
    scores["signals"] = {**scores.get("signals", {}), **metrics_mod.COMMUNITY_SIGNALS}
    if nulls or "null_reasons" in scores:
        scores["null_reasons"] = {**scores.get("null_reasons", {}), **nulls}
    if ti is not None:
        series["tracking_indicator"] = ti


def cord_elongations(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """Link elongations delta_i = |P_i Q_i| - l0_i (T, n), m, of table poses q (T, 6), eq. (9)
    (bench.ps.model.link_elongations)."""
    from bench.ps.model import link_elongations

    return link_elongations(scenario, q)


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
                                         load_onset=loads.onset(scenario),
                                         cell_names=scenario.links.cell_names)
    _add_community_indices(scores, series, series["q_ns"], series["q_ps"], q_ref,
                           loads.onset(scenario))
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
