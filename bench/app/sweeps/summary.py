"""A sweep's summary: one row of metrics per case (stable or not), ``summary.csv``,
``summary.md`` (a table like the paper's Table 3, or a league table ranking coordinators) and
``summary.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from bench import scenarios
from bench.app.sweeps.spec import (COORDINATOR_KEYS, SUMMARY_CSV, SUMMARY_MD, SUMMARY_PNG,
                                   TRIALS_CSV, TRIALS_PNG, Case, Sweep, format_value, split_key,
                                   value_of)
from bench.config import SECTIONS, Scenario

#: A completed case counts as stable when every metric is finite and J2 overall (the NRMS
#: synchronization error, %) stays below this (assumed: a coupling that does not keep the
#: substructures within the size of the motion itself has lost them).
STABLE_J2_LIMIT = 100.0
#: The metrics of a summary row: (metrics.json key, entry, column name in summary.csv (SI
#: units, named in it), label in summary.md, display scale of summary.md).
METRIC_COLUMNS = (
    ("J1", "overall", "J1", "J1 overall [steps]", 1.0),
    ("J2", "overall", "J2", "J2 overall [%]", 1.0),
    ("J2_true", "overall", "J2_true", "J2 true pose overall [%]", 1.0),
    ("J3", "overall", "J3", "J3 overall [%]", 1.0),
    ("J3_dynamic", "overall", "J3_dynamic", "J3 dynamic [%]", 1.0),
    ("reference_error", "overall", "reference_error", "ref. error [%]", 1.0),
    ("reference_error_rms", "translation", "reference_error_rms_translation_m",
     "ref. RMS transl. [mm]", 1e3),
    ("reference_error_rms", "rotation", "reference_error_rms_rotation_rad",
     "ref. RMS rot. [mrad]", 1e3),
    ("reference_error_peak", "translation", "reference_error_peak_translation_m",
     "ref. peak transl. [mm]", 1e3),
    ("reference_error_peak", "rotation", "reference_error_peak_rotation_rad",
     "ref. peak rot. [mrad]", 1e3),
)
#: The RTHS community's indices and the unit-free aggregates in summary.csv (after the columns
#: above; SI units or percent, named in the column): one overall and one worst value per index,
#: not one column per DOF. (column, path into metrics.json); "overall" is the RMS over the
#: DOFs (each weighed equally), "worst" the value of the DOF of largest magnitude, signed
#: (bench.analysis.metrics.unitless_aggregate).
INDEX_COLUMNS = (
    ("reference_error_unitless", ("reference_error_unitless", "overall")),
    ("reference_error_worst_dof", ("reference_error_unitless", "worst_dof", "name")),
    ("reference_error_worst_dof_value", ("reference_error_unitless", "worst_dof", "value")),
    ("J2_unitless", ("J2_unitless", "overall")),
    ("J2_true_unitless", ("J2_true_unitless", "overall")),
    *((f"bench_{group}_{index}{suffix}", ("benchmark_indices", group, index, *where))
      for group, indices in (("tracking", ("nrms_std", "peak", "delay_ms")),
                             ("truth", ("nrms_std", "peak")))
      for index in indices
      for suffix, where in (("", ("overall",)), ("_worst", ("worst_dof", "value")))),
    ("sprague_geers_C", ("sprague_geers", "overall", "C")),
    ("sprague_geers_C_worst", ("sprague_geers", "worst_dof", "value")),
)
#: Columns computed from the per-DOF entries (:func:`_derived_indices`), after INDEX_COLUMNS.
DERIVED_COLUMNS = ("sprague_geers_M_worst", "sprague_geers_P_worst",
                   "tracking_indicator_min_translation_m2", "tracking_indicator_min_rotation_rad2",
                   "fei_delay_ms_worst", "fei_amplitude_worst")
#: What a league ranks by: the unit-free reference error (the RMS over the DOFs of the per-DOF
#: reference error, each DOF weighed equally, where "reference_error" overall adds m^2 and
#: rad^2 and barely sees z); ties (and rows without it) by the reference error overall.
RANK_COLUMN = "reference_error_unitless"
RANKED_BY = ("the unit-free reference error (RMS over the DOFs of the per-DOF reference "
             "error, each DOF weighed equally; ties by the reference error overall)")
#: summary.png: panels per row; a log axis when the values span more than LOG_SPAN.
PLOT_COLUMNS = 3
LOG_SPAN = 20.0


def _finite(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def summary_row(metrics: dict[str, Any]) -> dict[str, Any]:
    """Overall metrics, status and stability of one case from its metrics dict."""
    row: dict[str, Any] = {"status": metrics.get("status", "failed: no status")}
    for key, entry, column, _, _ in METRIC_COLUMNS:
        row[column] = _finite((metrics.get(key) or {}).get(entry))
    reasons = (metrics.get("null_reasons") or {}).get("reference_error") or {}
    row["reference_error_null"] = reasons.get("overall", "")
    row["wall_s"] = _finite(metrics.get("wall_s"))
    for column, path in INDEX_COLUMNS:
        value = _dig(metrics, path)
        row[column] = value if isinstance(value, str) else _finite(value)
    row.update(_derived_indices(metrics))
    j2, j3 = row["J2"], row["J3"]
    row["stable"] = bool(row["status"] == "completed" and j2 is not None and j3 is not None
                         and j2 < STABLE_J2_LIMIT)
    row["error"] = ""
    return row


def _dig(data: Any, path: tuple[str, ...]) -> Any:
    for key in path:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data


def _signed_worst(values: list[float | None]) -> float | None:
    """The value of largest magnitude, with its sign (None without a value)."""
    finite = [v for v in (_finite(x) for x in values) if v is not None]
    return max(finite, key=abs) if finite else None


def _derived_indices(metrics: dict[str, Any]) -> dict[str, float | None]:
    """The columns of :data:`DERIVED_COLUMNS` from the per-DOF entries of metrics.json: the
    signed worst M and the worst P of Sprague and Geers; the smallest (most negative: most
    damping lost) tracking indicator of the translations (m^2) and of the rotations (rad^2);
    the FEI delay of largest magnitude (ms, signed) and the FEI amplitude farthest from 1
    (by |log amplitude|)."""
    from bench.config import DOF_NAMES

    sg = metrics.get("sprague_geers") or {}
    ti = metrics.get("tracking_indicator") or {}
    fei = metrics.get("fei") or {}

    def each(index: dict, key: str | None, names=DOF_NAMES) -> list[float | None]:
        return [_finite(((index.get(n) or {}).get(key)) if key else index.get(n)) for n in names]

    def smallest(values: list[float | None]) -> float | None:
        finite = [v for v in values if v is not None]
        return min(finite) if finite else None

    amplitudes = [a for a in each(fei, "amplitude") if a is not None and a > 0]
    return {
        "sprague_geers_M_worst": _signed_worst(each(sg, "M")),
        "sprague_geers_P_worst": _signed_worst(each(sg, "P")),
        "tracking_indicator_min_translation_m2": smallest(each(ti, None, DOF_NAMES[:3])),
        "tracking_indicator_min_rotation_rad2": smallest(each(ti, None, DOF_NAMES[3:])),
        "fei_delay_ms_worst": _signed_worst(each(fei, "delay_ms")),
        "fei_amplitude_worst": (max(amplitudes, key=lambda a: abs(math.log(a)))
                                if amplitudes else None),
    }


def jsonable(value: Any) -> Any:
    from bench.analysis.results import to_json_data

    return to_json_data(value)


def format_cell(value: Any, digits: int = 3) -> str:
    """A table cell: "-" for a missing value, else ``digits`` decimals, or three significant
    digits for values too small for them (the ideal plant's errors are ~1e-4 %)."""
    if value is None:
        return "-"
    if isinstance(value, float):
        if digits and value != 0 and abs(value) < 10.0 ** (1 - digits):
            return f"{value:.3g}"
        return f"{value:.{digits}f}"
    return str(value)


def row_keys(sweep: Sweep) -> list[str]:
    """The scenario fields of a summary row: the swept keys, then the coordinator's."""
    return list(dict.fromkeys((*sweep.keys, *COORDINATOR_KEYS)))


def _variant(sweep: Sweep, row: dict[str, Any]) -> str:
    return sweep.variants.get(row["id"], row.get("label", row["id"]))


def coordinator_name(row: dict[str, Any]) -> str:
    """controller.kind, with its backend for the regulation MPC (closed form or a QP)."""
    kind = str(row.get("controller.kind", "?"))
    return f"{kind}/{row['controller.backend']}" if kind == "regulation" else kind


def _has_rank(row: dict[str, Any]) -> bool:
    return row.get(RANK_COLUMN) is not None or row.get("reference_error") is not None


def _rank_key(row: dict[str, Any]) -> tuple:
    """Ascending: the unit-free reference error (:data:`RANK_COLUMN`), then the reference
    error overall; rows with neither last."""
    unitless, overall = row.get(RANK_COLUMN), row.get("reference_error")
    return (not _has_rank(row), unitless is None, unitless or 0.0, overall is None,
            overall or 0.0)


def ranked(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows sorted by :data:`RANKED_BY` (ascending); cases without a reference error go last."""
    return sorted(rows, key=_rank_key)


def _rank(row: dict[str, Any], rows: list[dict[str, Any]]) -> int:
    """1 + the number of rows ranked before ``row`` by :data:`RANKED_BY` (ties share a
    rank)."""
    key = _rank_key(row)
    return 1 + sum(_has_rank(r) and _rank_key(r) < key for r in rows)


def write_summary(sweep: Sweep, rows: list[dict[str, Any]], out_dir: str | os.PathLike,
                  plot_format: str = "png") -> None:
    """summary.csv (SI units, named in the columns), summary.md and summary.png of ``rows``
    (summary.svg or summary.pdf with that ``plot_format``); an uncertainty sweep also
    trials.csv and trials.png (:func:`write_trials`)."""
    from bench.app.plots import figure_path

    out = Path(out_dir)
    keys = row_keys(sweep)
    columns = ["id", "label", *(["variant"] if sweep.league else []), *keys, "status", "stable",
               *(c for _, _, c, _, _ in METRIC_COLUMNS), "reference_error_null", "wall_s",
               "error", *(c for c, _ in INDEX_COLUMNS), *DERIVED_COLUMNS,
               *(["rank", "ranked_by"] if sweep.league else [])]
    order = ranked(rows) if sweep.league else rows
    with open(out / SUMMARY_CSV, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in order:
            full = {**row, "variant": _variant(sweep, row)}
            if sweep.league:
                full["rank"] = _rank(row, rows) if _has_rank(row) else None
                full["ranked_by"] = RANK_COLUMN
            writer.writerow(["" if full.get(c) is None else
                             format_value(full[c]) if c in keys else full[c]
                             for c in columns])
    markdown = format_markdown(sweep, rows) + "\n"
    (out / SUMMARY_MD).write_text(markdown)
    figure = figure_path(out, SUMMARY_PNG, plot_format)
    try:
        if sweep.league:
            plot_league(sweep, rows, figure)
        else:
            plot_summary(sweep, rows, figure)
    except Exception as exc:  # noqa: BLE001 - the tables are written; say what is missing
        line = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        (out / SUMMARY_MD).write_text(markdown + f"\n{figure.name} not drawn: {line}\n")
    if sweep.trials is not None:
        write_trials(sweep, rows, out, plot_format)


def _metric_cells(row: dict[str, Any]) -> list[str]:
    cells = []
    for _, _, column, _, scale in METRIC_COLUMNS:
        value = row.get(column)
        if column == "J1":
            cells.append(format_cell(value, 0))
        else:
            cells.append(format_cell(None if value is None else scale * value, 3))
    return cells


def format_markdown(sweep: Sweep, rows: list[dict[str, Any]]) -> str:
    """A Markdown table of the cases: the coordinator (controller.kind, backend), overall J1,
    J2 (measured and true pose), J3, J3 dynamic, the reference error (%, RMS and peak in mm
    and mrad), stability and status; a league sweep ranks the cases by :data:`RANKED_BY`
    (with the unit-free reference error and its worst DOF as columns) and adds a table per
    coordinator and one in the RTHS community's indices (and the paper's J2 and J3 where the
    sweep reproduces it)."""
    head = ["case", "coordinator", *(label for _, _, _, label, _ in METRIC_COLUMNS)]
    if sweep.league:
        head = ["rank", "coordinator", "plant variant",
                *(label for _, _, _, label, _ in METRIC_COLUMNS),
                "unit-free ref. error [%]", "worst DOF [%]"]
    if sweep.paper:
        # The paper's J3 fits an index on the dynamic force: compare it with J3 dynamic
        # (bench/analysis/paper.py).
        head += ["paper J2 [%]", "paper J3 [%] (cf. J3 dynamic)"]
    head += ["stable", "status"]
    lines = [f"### Sweep `{sweep.name}`: {sweep.description}", "",
             f"Base scenario `{Path(sweep.base).name}`; {len(rows)} cases"
             + (f", ranked by {RANKED_BY}" if sweep.league else "") + ". "
             "J1 in control steps; J2, J3 on the measured signals (paper eqs (36)-(38)); "
             "J2 true pose on the noise- and filter-free table pose; ref. error: q_NS against "
             "the monolithic truth (twin for mujoco, reference for ideal), NRMS in percent, "
             "RMS and peak of the error vector in mm (translation) and mrad (rotation).", "",
             *([*format_trials_table(sweep, rows), ""] if sweep.trials is not None else []),
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = ranked(rows) if sweep.league else rows
    for row in order:
        if sweep.league:
            cells = [str(_rank(row, rows)) if _has_rank(row) else "-",
                     coordinator_name(row), _variant(sweep, row)]
        else:
            cells = [f"{row['id']} ({row['label']})", coordinator_name(row)]
        cells += _metric_cells(row)
        if sweep.league:
            worst = row.get("reference_error_worst_dof")
            cells += [format_cell(row.get(RANK_COLUMN)),
                      f"{worst} {format_cell(row.get('reference_error_worst_dof_value'))}"
                      if worst else "-"]
        if sweep.paper:
            j2, j3 = sweep.paper.get(row["id"], (None, None))
            cells += [format_cell(j2), format_cell(j3)]
        status = str(row["status"]).replace("|", "/")
        if row.get("reference_error_null"):
            status += f" (ref. error null: {row['reference_error_null']})"
        cells += ["yes" if row.get("stable") else "**no**", status]
        lines.append("| " + " | ".join(cells) + " |")
    if sweep.league:
        lines += ["", *format_coordinator_table(sweep, rows), "",
                  *format_community_table(sweep, rows)]
    return "\n".join(lines)


#: The league's table in the RTHS community's indices: (summary row column, label, scale).
COMMUNITY_COLUMNS = (
    ("bench_tracking_nrms_std", "tracking std NRMS [%]", 1.0),
    ("bench_tracking_peak", "tracking peak [%]", 1.0),
    ("bench_tracking_delay_ms_worst", "tracking delay, worst [ms]", 1.0),
    ("bench_truth_nrms_std", "truth std NRMS [%]", 1.0),
    ("bench_truth_peak", "truth peak [%]", 1.0),
    ("tracking_indicator_min_translation_m2", "TI min transl. [mm^2]", 1e6),
    ("tracking_indicator_min_rotation_rad2", "TI min rot. [mrad^2]", 1e6),
    ("fei_delay_ms_worst", "FEI delay, worst [ms]", 1.0),
    ("fei_amplitude_worst", "FEI amplitude, worst [-]", 1.0),
    ("sprague_geers_C", "S&G C", 1.0),
    ("sprague_geers_M_worst", "S&G M, worst", 1.0),
)


def format_community_table(sweep: Sweep, rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines: every case (by its id), in the league's order, in the RTHS community's
    indices (std NRMS and peak of the vRTHS / maRTHS benchmarks, overall = RMS over the DOFs; the
    tracking delay and FEI delay of the worst DOF; the smallest tracking indicator; Sprague
    and Geers)."""
    head = ["rank", "case (variant-coordinator)",
            *(label for _, label, _ in COMMUNITY_COLUMNS)]
    lines = ["In the RTHS community's indices (tracking: measured q_PS against q_NS; truth: "
             "q_NS against the monolithic truth; overall = RMS over the DOFs, worst = the DOF "
             "of largest magnitude, signed; TI < 0: the PS lags, damping lost):", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in ranked(rows):
        cells = [str(_rank(row, rows)) if _has_rank(row) else "-", str(row.get("id", "?"))]
        for column, _, scale in COMMUNITY_COLUMNS:
            value = row.get(column)
            cells.append(format_cell(None if value is None else scale * value, 3))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def format_coordinator_table(sweep: Sweep, rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines: per coordinator, the median and worst reference error over the plant
    variants, its mean rank among the coordinators on each variant (by :data:`RANKED_BY`),
    its stable cases, and the median and worst unit-free reference error; sorted by the
    median unit-free reference error (then the median reference error)."""
    by_name: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_name.setdefault(coordinator_name(row), []).append(row)
    variants: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        variants.setdefault(_variant(sweep, row), []).append(row)
    ranks: dict[str, list[int]] = {name: [] for name in by_name}
    for members in variants.values():
        for row in members:
            if _has_rank(row):
                ranks[coordinator_name(row)].append(_rank(row, members))
    table = []
    for name, members in by_name.items():
        errors = [r["reference_error"] for r in members if r.get("reference_error") is not None]
        unitless = [r[RANK_COLUMN] for r in members if r.get(RANK_COLUMN) is not None]
        median = float(np.median(errors)) if errors else math.inf
        median_unitless = float(np.median(unitless)) if unitless else math.inf
        table.append(((median_unitless, median), name, errors, unitless, members))
    table.sort(key=lambda item: item[0])
    lines = ["| coordinator | median ref. error [%] | worst ref. error [%] | mean rank per "
             "variant | stable cases | median unit-free ref. error [%] | worst unit-free ref. "
             "error [%] |", "|---|---|---|---|---|---|---|"]
    for (median_unitless, median), name, errors, unitless, members in table:
        mean_rank = f"{np.mean(ranks[name]):.2f}" if ranks[name] else "-"
        lines.append(f"| {name} | {format_cell(median if errors else None)} | "
                     f"{format_cell(max(errors) if errors else None)} | {mean_rank} | "
                     f"{sum(bool(r.get('stable')) for r in members)}/{len(members)} | "
                     f"{format_cell(median_unitless if unitless else None)} | "
                     f"{format_cell(max(unitless) if unitless else None)} |")
    return lines


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def axis_label(key: str) -> str:
    """A swept key with its unit from the configuration, e.g. "ns.mass [kg]"."""
    if key == "case":
        return "case"
    section, name = split_key(key)
    unit = next(f.metadata["unit"] for f in dataclasses.fields(SECTIONS[section])
                if f.name == name)
    return f"{key} [{unit or '-'}]"  # "-": dimensionless


#: summary.png of a plain sweep: (row metric, colour, label).
PLOT_METRICS = (("J2", "tab:blue", "J2 overall [%]"),
                ("J3_dynamic", "tab:orange", "J3 dynamic overall [%]"))
#: summary.png of a league: (column, scale, axis label).
LEAGUE_PANELS = (("reference_error_unitless", 1.0, "unit-free ref. error [%] (ranked by)"),
                 ("reference_error", 1.0, "ref. error overall [%]"),
                 ("reference_error_rms_translation_m", 1e3, "ref. RMS translation [mm]"),
                 ("reference_error_rms_rotation_rad", 1e3, "ref. RMS rotation [mrad]"),
                 ("J2_true", 1.0, "J2 true pose overall [%]"),
                 ("J2", 1.0, "J2 measured overall [%]"),
                 ("J3_dynamic", 1.0, "J3 dynamic overall [%]"))
MARKERS = "osD^vP*Xh<>"


#: Most category labels on a summary figure's x axis (assumed: what stays legible).
MAX_TICKS = 40


def plot_summary(sweep: Sweep, rows: list[dict[str, Any]], path: str | os.PathLike) -> Path:
    """J2 (top) and J3 dynamic (bottom) overall against each swept key; unstable cases as red
    crosses (drawn at the top edge when their metric is not finite)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    keys = list(sweep.keys) or ["case"]
    ncols = min(len(keys), PLOT_COLUMNS)
    nrows = -(-len(keys) // ncols)
    fig = Figure(figsize=(max(4.0, 3.4 * ncols), 2.6 * 2 * nrows + 0.4), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.subplots(2 * nrows, ncols, squeeze=False)
    for extra in range(len(keys), nrows * ncols):
        grid[2 * (extra // ncols)][extra % ncols].set_visible(False)
        grid[2 * (extra // ncols) + 1][extra % ncols].set_visible(False)
    fig.suptitle(f"sweep {sweep.name}: {len(rows)} cases", fontsize=10)
    base_scenario = scenarios.load(sweep.base) if sweep.one_at_a_time else None
    for col, key in enumerate(keys):
        if key == "case":
            members = list(range(len(rows)))
        elif sweep.one_at_a_time:
            members = [i for i, c in enumerate(sweep.cases)
                       if set(c.overrides) - {key} <= _unchanged(c, base_scenario, key)]
        else:
            members = list(range(len(rows)))
        raw = [rows[i].get(key, rows[i]["id"]) if key != "case" else rows[i]["id"]
               for i in members]
        if _numeric(raw):
            xs = [float(v) for v in raw]
            ticks = None
        else:
            position = {label: i for i, label in enumerate(dict.fromkeys(format_value(v)
                                                                        for v in raw))}
            xs = [float(position[format_value(v)]) for v in raw]
            ticks = list(position)
        for row_ax, (metric, colour, label) in enumerate(PLOT_METRICS):
            ax = grid[2 * (col // ncols) + row_ax][col % ncols]
            values = [rows[i].get(metric) for i in members]
            finite = [v for v in values if v is not None and v > 0]
            top = max(finite) * 3 if finite else 1.0
            # One call per marker kind (a sweep of 10 000 cases draws in a moment); a stable
            # case without this metric (e.g. no load yet) has no marker.
            good = [(x, v) for x, v, i in zip(xs, values, members)
                    if rows[i].get("stable") and v is not None]
            bad = [(x, v if v is not None else top) for x, v, i in zip(xs, values, members)
                   if not rows[i].get("stable")]
            if good:
                ax.plot(*zip(*good), "o", color=colour, ms=6, linestyle="none")
            if bad:
                ax.plot(*zip(*bad), "x", color="tab:red", ms=9, mew=2, linestyle="none")
            if (finite and len(finite) == len([v for v in values if v is not None])
                    and max(finite) > LOG_SPAN * min(finite)):
                ax.set_yscale("log")
            else:
                ax.ticklabel_format(axis="y", useOffset=False)
            if ticks is not None:  # at most MAX_TICKS labels (every n-th of a long sweep)
                every = -(-len(ticks) // MAX_TICKS)
                ax.set_xticks(range(0, len(ticks), every), ticks[::every], rotation=20,
                              fontsize=7)
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            if row_ax == 1:
                ax.set_xlabel(axis_label(key), fontsize=8)
    for metric, colour, label in PLOT_METRICS:
        grid[0][0].plot([], [], "o", color=colour, label=f"{label.split(' overall')[0]}, stable")
    grid[0][0].plot([], [], "x", color="tab:red", mew=2, label="unstable / failed")
    grid[0][0].legend(fontsize=7, loc="best")
    from bench.app.plots import save_figure

    return save_figure(fig, Path(path), dpi=110)


def plot_league(sweep: Sweep, rows: list[dict[str, Any]], path: str | os.PathLike) -> Path:
    """One panel per index (the unit-free reference error the league ranks by; reference
    error in %, mm and mrad; J2 on the true and the measured pose; J3 dynamic), the plant
    variants along x, one colour and marker per coordinator (legend); a failed or unstable
    case is a hollow marker at its value (at the panel's top edge when it has none)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    variants = list(dict.fromkeys(_variant(sweep, r) for r in rows))
    names = list(dict.fromkeys(coordinator_name(r) for r in rows))
    colours = [f"C{i % 10}" for i in range(len(names))]
    ncols = 3
    nrows = -(-len(LEAGUE_PANELS) // ncols)
    fig = Figure(figsize=(max(9.0, 0.9 * len(variants) * ncols), 3.2 * nrows + 0.8),
                 layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    fig.suptitle(f"sweep {sweep.name}: {len(names)} coordinators x {len(variants)} plant "
                 "variants", fontsize=10)
    width = 0.6 / max(1, len(names))
    for ax, (column, scale, label) in zip(axes, LEAGUE_PANELS):
        values = [r.get(column) for r in rows]
        finite = [scale * v for v in values if v is not None and v > 0]
        top = max(finite) * 2 if finite else 1.0
        for j, name in enumerate(names):
            for r in rows:
                if coordinator_name(r) != name:
                    continue
                x = variants.index(_variant(sweep, r)) + (j - (len(names) - 1) / 2) * width
                v = r.get(column)
                y = scale * v if v is not None else top
                filled = bool(r.get("stable")) and v is not None
                ax.plot(x, y, MARKERS[j % len(MARKERS)], color=colours[j], ms=6,
                        mfc=colours[j] if filled else "none")
        if finite and max(finite) > LOG_SPAN * min(finite):
            ax.set_yscale("log")
        ax.set_xticks(range(len(variants)), variants, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel(label, fontsize=8)
        ax.set_xlabel("plant variant", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for extra in axes[len(LEAGUE_PANELS):]:
        extra.set_visible(False)
    for j, name in enumerate(names):
        axes[0].plot([], [], MARKERS[j % len(MARKERS)], color=colours[j], label=name)
    axes[0].plot([], [], "o", color="grey", mfc="none", label="unstable / failed")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
               ncols=min(6, len(names) + 1), fontsize=8, title="coordinator (controller.kind)",
               title_fontsize=8)
    from bench.app.plots import save_figure

    return save_figure(fig, Path(path), dpi=110)


# -- uncertainty trials ----------------------------------------------------------------------
#: The indices of trials.csv: every numeric column of a summary row (the metrics, the RTHS
#: community's indices and the unit-free aggregates, the derived worst values; SI units or
#: percent, named in the column).
TRIAL_INDICES = (*(c for _, _, c, _, _ in METRIC_COLUMNS),
                 *(c for c, _ in INDEX_COLUMNS if c != "reference_error_worst_dof"),
                 *DERIVED_COLUMNS)
#: The columns of trials.csv.
TRIAL_COLUMNS = ("coordinator", "index", "nominal", "mean", "std", "min", "max", "n", "trials",
                 "completed", "aborted", "failed", "nominal_status")
#: The indices of summary.md's statistics table: (column, label, display scale).
TRIAL_TABLE = (("reference_error_unitless", "unit-free ref. error [%]", 1.0),
               ("reference_error", "ref. error overall [%]", 1.0),
               ("J2", "J2 overall [%]", 1.0),
               ("J3_dynamic", "J3 dynamic [%]", 1.0))


def _outcome(row: dict[str, Any]) -> str:
    status = str(row.get("status", ""))
    return ("completed" if status == "completed" else
            "aborted" if status.startswith("aborted") else "failed")


def trial_groups(sweep: Sweep, rows: list[dict[str, Any]]
                 ) -> list[tuple[str, dict[str, Any] | None, list[dict[str, Any]]]]:
    """(coordinator name, its nominal row or None, its rows of the drawn plants in trial
    order) per coordinator, in the sweep's order of coordinators."""
    trial = sweep.trials.trial if sweep.trials is not None else {}
    groups: dict[str, tuple[list, list]] = {}
    for row in rows:
        nominal, drawn = groups.setdefault(coordinator_name(row), ([], []))
        (nominal if trial.get(row["id"], 0) == 0 else drawn).append(row)
    return [(name, nominal[0] if nominal else None,
             sorted(drawn, key=lambda r: trial.get(r["id"], 0)))
            for name, (nominal, drawn) in groups.items()]


def trial_statistics(sweep: Sweep, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """trials.csv's rows: per coordinator and index of :data:`TRIAL_INDICES`, the mean, the
    sample standard deviation (ddof = 1, as MATLAB's std of the vRTHS / maRTHS evaluation
    scripts; None with fewer than 2 values), min and max over the drawn plants whose case
    completed and has the index (``n`` of them), the nominal plant's value beside them (what
    its case reported, completed or not), and the counts of the drawn plants' cases that
    completed, aborted (an interlock; their indices cover a shorter run and are left out) or
    failed."""
    out = []
    for name, nominal, drawn in trial_groups(sweep, rows):
        outcomes = [_outcome(r) for r in drawn]
        counts = {k: outcomes.count(k) for k in ("completed", "aborted", "failed")}
        for index in TRIAL_INDICES:
            values = np.array([v for r, o in zip(drawn, outcomes)
                               if o == "completed" and (v := _finite(r.get(index))) is not None])
            n = len(values)
            out.append({"coordinator": name, "index": index,
                        "nominal": _finite(nominal.get(index)) if nominal else None,
                        "mean": float(np.mean(values)) if n else None,
                        "std": float(np.std(values, ddof=1)) if n >= 2 else None,
                        "min": float(np.min(values)) if n else None,
                        "max": float(np.max(values)) if n else None,
                        "n": n, "trials": len(drawn), **counts,
                        "nominal_status": nominal.get("status") if nominal else "not run"})
    return out


def write_trials(sweep: Sweep, rows: list[dict[str, Any]], out_dir: str | os.PathLike,
                 plot_format: str = "png") -> list[dict[str, Any]]:
    """trials.csv (:func:`trial_statistics`, full float precision) and trials.png (or .svg,
    .pdf) of an uncertainty sweep; returns the statistics."""
    from bench.app.plots import figure_path, plot_trials

    out = Path(out_dir)
    stats = trial_statistics(sweep, rows)
    with open(out / TRIALS_CSV, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(TRIAL_COLUMNS)
        for row in stats:
            writer.writerow(["" if row[c] is None else repr(row[c]) if isinstance(row[c], float)
                             else row[c] for c in TRIAL_COLUMNS])
    groups = []
    for name, nominal, drawn in trial_groups(sweep, rows):
        values = [v for r in drawn if _outcome(r) == "completed"
                  and (v := _finite(r.get(RANK_COLUMN))) is not None]
        groups.append((f"{name} ({len(values)}/{len(drawn)})", values,
                       _finite(nominal.get(RANK_COLUMN)) if nominal else None))
    trials = sweep.trials
    title = (f"sweep {sweep.name}: {trials.count} plants drawn (seed {trials.seed}) from "
             f"{trials.uncertainty_name!r}" if trials is not None else f"sweep {sweep.name}")
    plot_trials(groups, figure_path(out, TRIALS_PNG, plot_format), title,
                "unit-free ref. error [%]")
    return stats


def format_trials_table(sweep: Sweep, rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines: one row per coordinator (sorted by the mean unit-free reference error):
    how many of its drawn plants' cases completed, aborted or failed; the unit-free reference
    error on the nominal plant and its mean, std, min and max over the drawn plants; and the
    other indices of :data:`TRIAL_TABLE` as mean +- std (nominal). trials.csv has the min and
    max of those and every other index."""
    stats = trial_statistics(sweep, rows)
    trials = sweep.trials
    by = {(s["coordinator"], s["index"]): s for s in stats}
    names = list(dict.fromkeys(s["coordinator"] for s in stats))

    def order(name: str) -> tuple:
        mean = by[(name, RANK_COLUMN)]["mean"]
        return (mean is None, mean or 0.0)

    def cell(s: dict[str, Any], key: str, scale: float) -> str:
        return format_cell(None if s[key] is None else scale * s[key])

    (first, first_label, first_scale), *others = TRIAL_TABLE
    spread = "; ".join(f"{k} {_describe(v)}" for k, v in trials.uncertainty.items())
    head = ["coordinator", "trials completed / aborted / failed",
            f"{first_label}: nominal", "mean", "std", "min", "max",
            *(f"{label}: mean +- std (nominal)" for _, label, _ in others)]
    lines = [(f"Uncertainty trials: {trials.count} plants drawn with seed {trials.seed} from "
              f"the uncertainty set `{trials.uncertainty_name}` ({spread}); every coordinator "
              "runs the same plants. Mean, sample std (ddof = 1), min and max over the drawn "
              "plants whose case completed; nominal: the undrawn plant. Every index, with its "
              f"min and max, in `{TRIALS_CSV}`."), "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in sorted(names, key=order):
        s = by[(name, first)]
        cells = [name, f"{s['completed']} / {s['aborted']} / {s['failed']}",
                 *(cell(s, k, first_scale) for k in ("nominal", "mean", "std", "min", "max"))]
        for column, _, scale in others:
            o = by[(name, column)]
            spread = (f"{cell(o, 'mean', scale)} +- {cell(o, 'std', scale)}"
                      if o["mean"] is not None else "-")
            cells.append(f"{spread} ({cell(o, 'nominal', scale)})")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _describe(dist: dict[str, Any]) -> str:
    """A distribution in words: "+-15 %", "x[0.8, 1.2]", "log-uniform x[0.5, 2]"."""
    if "relative" in dist:
        return f"+-{100 * dist['relative']:g} %"
    low, high = dist.get("uniform") or dist["log_uniform"]
    shape = "uniform" if "uniform" in dist else "log-uniform"
    return f"{shape} {'x' if dist.get('scale') else ''}[{low:g}, {high:g}]"


def _unchanged(case: Case, base: Scenario | None, key: str) -> set[str]:
    """Keys of ``case.overrides`` (other than ``key``) that only restate the base value."""
    if base is None:
        return set()
    same = set()
    for other, value in case.overrides.items():
        if other == key:
            continue
        current = value_of(base, other)
        if isinstance(current, tuple):
            value = tuple(value)
        if current == value or (isinstance(value, float) and isinstance(current, float)
                                and math.isclose(current, value)):
            same.add(other)
    return same
