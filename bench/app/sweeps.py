"""Robustness sweeps: many runs of one scenario with some fields changed, and their summary.

A sweep is a base scenario and a list of cases, each a set of field overrides; every case is
validated by the scenario machinery (:mod:`bench.scenarios`) before anything runs, so a bad
key or value is a ConfigError (exit 2) naming it. The cases run through
:func:`bench.app.runner.execute` in a process pool (``workers``), or on Dask (``scheduler`` an
address, or ``"local"`` for a LocalCluster on 127.0.0.1; the optional ``dask`` extra). Each case
writes its own run directory ``DIR/cases/<id>/``; the sweep writes ``DIR/sweep.json`` (the
definition), ``DIR/summary.csv``, ``DIR/summary.md`` (a table like the paper's Table 3) and
``DIR/summary.png`` (J2 and J3 over the swept values, unstable cases marked). A case that
raises, aborts or ends with non-finite metrics is recorded as such and never stops the sweep.

Built-in sweeps (:data:`BUILTIN`): ``paper-table3`` (model mismatch on the ideal plant, paper
Table 3) and ``robustness`` (plant nonlinearity and mismatch on the mujoco plant). A sweep
file (TOML)::

    [sweep]
    base = "ideal"              # a built-in scenario or a scenario file (relative to this one)
    kind = "monte_carlo"        # or "grid"
    samples = 8                 # monte_carlo: number of cases
    seed = 1                    # monte_carlo: seed of the draws
    [sweep.set]                 # fixed overrides of every case
    "run.duration" = 3.0
    [sweep.grid]                # grid: every combination of these values
    "controller.stiffness_scale" = [0.5, 1.0, 2.0]
    [sweep.uniform]             # monte_carlo: uniform draws in [low, high] (ints rounded)
    "ns.mass" = [500.0, 600.0]
    [sweep.choice]              # monte_carlo: draws from a list
    "controller.prediction_steps" = [1, 2]
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import os
import shutil
import tempfile
import tomllib
import traceback
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench import limits, scenarios
from bench.config import SECTIONS, Scenario
from bench.analysis.paper import TABLE_3
from bench.errors import ConfigError

SUMMARY_CSV, SUMMARY_MD, SUMMARY_PNG, SWEEP_JSON = ("summary.csv", "summary.md", "summary.png",
                                                    "sweep.json")
CASES_DIR = "cases"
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
#: Columns of every summary naming the coordinator of a case.
COORDINATOR_KEYS = ("controller.kind", "controller.backend")
KINDS = ("grid", "monte_carlo")
#: summary.png: panels per row; a log axis when the values span more than LOG_SPAN.
PLOT_COLUMNS = 3
LOG_SPAN = 20.0

Log = Callable[[str], None]


@dataclass(frozen=True)
class Case:
    """One run of a sweep: ``overrides`` {"section.field": value} on the sweep's base."""

    id: str
    label: str
    overrides: dict[str, Any]


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: ``scenarios[i]`` is the resolved scenario of ``cases[i]``.

    ``keys`` are the swept fields (the summary's value columns and the plot's panels);
    ``one_at_a_time`` says each case changes at most one of them (a panel then shows the cases
    that change its key and the unchanged ones); ``paper`` optional {case id: (J2, J3)}.
    """

    name: str
    description: str
    base: str
    cases: tuple[Case, ...]
    keys: tuple[str, ...]
    scenarios: tuple[Scenario, ...]
    one_at_a_time: bool = False
    paper: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: A league table: summary.md ranked by reference error, summary.png per coordinator
    #: across the plant variants (``variants`` {case id: variant label}).
    league: bool = False
    variants: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "base": self.base,
                "keys": list(self.keys),
                "cases": [{"id": c.id, "label": c.label, "overrides": c.overrides}
                          for c in self.cases],
                "league": self.league, "variants": dict(self.variants)}


# -- keys and values -------------------------------------------------------------------------
def split_key(key: str) -> tuple[str, str]:
    """"section.field" -> (section, field); ConfigError naming the key if it is not a field."""
    section, dot, name = str(key).partition(".")
    if not dot or not name or "." in name:
        raise ConfigError(str(key), "a sweep key takes the form section.field")
    if section not in SECTIONS:
        raise ConfigError(key, f"unknown section {section!r}; known: {', '.join(SECTIONS)}")
    names = [f.name for f in dataclasses.fields(SECTIONS[section])]
    if name not in names:
        raise ConfigError(key, f"unknown field; {section} has: {', '.join(sorted(names))}")
    return section, name


def _field_type(key: str) -> Any:
    section, name = split_key(key)
    return typing.get_type_hints(SECTIONS[section])[name]


def value_of(scenario: Scenario, key: str) -> Any:
    section, name = split_key(key)
    return getattr(getattr(scenario, section), name)


def _tables(overrides: dict[str, Any]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        section, name = split_key(key)
        out.setdefault(section, {})[name] = list(value) if isinstance(value, tuple) else value
    return out


def _format_value(value: Any) -> str:
    if isinstance(value, (tuple, list)):
        return " ".join(_format_value(v) for v in value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def build(name: str, description: str, base: str, cases: Sequence[Case], keys: Sequence[str],
          duration: float | None = None, fixed: dict[str, Any] | None = None,
          one_at_a_time: bool = False, paper: dict | None = None, league: bool = False,
          variants: dict[str, str] | None = None) -> Sweep:
    """Validate every case (keys and values) by resolving its scenario; nothing runs."""
    if not cases:
        raise ConfigError("sweep", f"sweep {name!r} has no cases")
    for key in keys:
        split_key(key)
    ids = [c.id for c in cases]
    if len(set(ids)) != len(ids):
        raise ConfigError("sweep", f"case ids must be unique in sweep {name!r}")
    common = dict(fixed or {})
    if duration is not None:
        common["run.duration"] = duration
    resolved = []
    for case in cases:
        overrides = {**common, **case.overrides}
        resolved.append(scenarios.load(base, extra=_tables(overrides)))
    return Sweep(name=name, description=description, base=base, cases=tuple(cases),
                 keys=tuple(keys), scenarios=tuple(resolved), one_at_a_time=one_at_a_time,
                 paper=dict(paper or {}), league=league, variants=dict(variants or {}))


# -- built-in sweeps -------------------------------------------------------------------------
def _paper_table3(duration: float | None) -> Sweep:
    base = scenarios.load("ideal")
    tau = base.transfer.tau
    cases = [
        Case("baseline", "k_model = k, tau_model = tau", {"controller.tau_model": tau}),
        Case("k_half", "k_model = k / 2", {"controller.tau_model": tau,
                                            "controller.stiffness_scale": 0.5}),
        Case("k_double", "k_model = 2 k", {"controller.tau_model": tau,
                                            "controller.stiffness_scale": 2.0}),
        Case("tau_half", "tau_model = tau / 2", {"controller.tau_model": tau / 2}),
        Case("tau_double", "tau_model = 2 tau", {"controller.tau_model": 2 * tau}),
    ]
    # paper Table 3 (J2 overall %, J3 overall %), bench/analysis/paper.py.
    paper = {case: values[1:] for case, values in TABLE_3.items()}
    return build("paper-table3", BUILTIN["paper-table3"][0], "ideal", cases,
                 ("controller.stiffness_scale", "controller.tau_model"), duration,
                 one_at_a_time=True, paper=paper)


def _robustness(duration: float | None) -> Sweep:
    base = scenarios.load("mujoco")
    delays = np.array(base.transfer.delay_steps)
    mean = int(round(delays.mean()))
    no_spread = tuple([mean] * len(delays))
    double_spread = tuple(int(v) for v in np.maximum(0, mean + 2 * (delays - mean)))
    h, n = base.cords.hysteresis, base.controller.prediction_steps
    cases = [Case("baseline", "the mujoco scenario", {})]
    one = [("cords.hysteresis", "hysteresis", (0.0, min(1.0, 2 * h))),
           ("controller.stiffness_scale", "k_model/k", (0.8, 1.25)),
           ("controller.prediction_steps", "n", (n - 12, n + 12)),
           ("transfer.delay_steps", "delays", (no_spread, double_spread)),
           ("sensors.force_noise", "noise", (0.0, 5 * base.sensors.force_noise)),
           ("ns.mass", "mass", (0.8 * base.ns.mass, 1.2 * base.ns.mass))]
    for key, short, values in one:
        for i, value in enumerate(values):
            tag = ("no_spread", "double_spread")[i] if key == "transfer.delay_steps" else \
                _format_value(value).replace(" ", "_")
            cases.append(Case(f"{key.split('.')[1]}-{tag}", f"{short} = {_format_value(value)}",
                              {key: value}))
    return build("robustness", BUILTIN["robustness"][0], "mujoco", cases,
                 [key for key, _, _ in one], duration, one_at_a_time=True)


def coordinator_variants(base: Scenario) -> list[tuple[str, str, dict[str, Any]]]:
    """(id, label, overrides) of the plant variants of the ``coordinators`` sweep: the mujoco
    scenario, its cords linear, tension-only and fully hysteretic, the plant's transport delays
    15 steps shorter (clipped at 0) and longer than the calibration (the coordinator keeps
    controller.delay_steps), sensors off and their noise doubled, and a band-limited random
    load (RMS 100 N / 50 N, a third of the pulse's peak, assumed) instead of the pulse."""
    delays = np.array(base.transfer.delay_steps)
    sensors = base.sensors
    return [
        ("default", "the mujoco scenario", {}),
        ("cords_linear", "linear cords", {"cords.law": "linear"}),
        ("cords_tension_only", "tension-only cords", {"cords.law": "tension_only"}),
        ("cords_hysteretic", "fully hysteretic cords",
         {"cords.law": "hysteretic", "cords.hysteresis": 1.0}),
        ("delay_minus15", "plant delays -15 steps",
         {"transfer.delay_steps": tuple(int(v) for v in np.maximum(0, delays - 15))}),
        ("delay_plus15", "plant delays +15 steps",
         {"transfer.delay_steps": tuple(int(v) for v in delays + 15)}),
        ("noise_off", "sensors off", {"sensors.enabled": False}),
        ("noise_double", "noise x2", {"sensors.force_noise": 2 * sensors.force_noise,
                                      "sensors.hum_amplitude": 2 * sensors.hum_amplitude,
                                      "sensors.pose_noise": 2 * sensors.pose_noise}),
        ("load_random", "random load", {"ns.load_kind": "random", "ns.load_x": 100.0,
                                        "ns.load_y": 50.0}),
    ]


def coordinator_entries() -> list[tuple[str, str, dict[str, Any]]]:
    """(id, label, overrides) of every built-in coordinator, read from the registry
    (:data:`bench.coordinators.BUILDERS`) when called; ``regulation`` twice, with its closed
    form (eq. (46)) and the constrained MPC on DAQP (eq. (27))."""
    from bench.coordinators import BUILDERS

    entries = []
    for kind in BUILDERS:
        if kind == "regulation":
            entries.append(("regulation", "regulation/closed_form",
                            {"controller.kind": kind, "controller.backend": "closed_form"}))
            entries.append(("regulation_daqp", "regulation/daqp",
                            {"controller.kind": kind, "controller.backend": "daqp"}))
        else:
            entries.append((kind, kind, {"controller.kind": kind}))
    return entries


def coordinators_sweep(duration: float | None, variants: Sequence[str] | None = None,
                       kinds: Sequence[str] | None = None,
                       fixed: dict[str, Any] | None = None) -> Sweep:
    """The league of coordinators: every built-in coordinator on every plant variant.

    ``variants`` / ``kinds`` keep only those variant ids / coordinator ids (e.g. a smoke
    run); by default all of :func:`coordinator_variants` x :func:`coordinator_entries`.
    ``fixed`` overrides of every case (e.g. an earlier pulse for a short run).
    """
    base = scenarios.load("mujoco")
    plants = [v for v in coordinator_variants(base) if variants is None or v[0] in variants]
    entries = [e for e in coordinator_entries() if kinds is None or e[0] in kinds]
    cases, labels = [], {}
    for variant, variant_label, plant in plants:
        for entry, entry_label, overrides in entries:
            case_id = f"{variant}-{entry}"
            cases.append(Case(case_id, f"{entry_label} on {variant_label}", {**plant, **overrides}))
            labels[case_id] = variant_label
    return build("coordinators", BUILTIN["coordinators"][0], "mujoco", cases,
                 COORDINATOR_KEYS, duration, fixed=fixed, league=True, variants=labels)


#: name -> (one-line description, factory(duration) -> Sweep).
BUILTIN: dict[str, tuple[str, Callable[[float | None], Sweep]]] = {
    "paper-table3": ("model mismatch on the ideal plant: k_model = k/2, 2k; tau_model = tau/2, "
                     "2 tau (paper Table 3)", _paper_table3),
    "robustness": ("mujoco plant, one factor at a time: cord hysteresis, stiffness and delay "
                   "mismatch, per-DOF delay spread, load-cell noise, NS mass", _robustness),
    "coordinators": ("a league table: every built-in coordinator (controller.kind) on the "
                     "mujoco plant and 8 variants (cord laws, delays +-15 steps, noise off / "
                     "x2, a random load), ranked by the error against the monolithic truth",
                     coordinators_sweep),
}


def builtin_descriptions() -> dict[str, str]:
    return {name: description for name, (description, _) in BUILTIN.items()}


# -- sweep files -----------------------------------------------------------------------------
_FILE_KEYS = ("name", "description", "base", "kind", "samples", "seed", "duration", "set",
              "grid", "uniform", "choice")


def _table(spec: dict, name: str, path: Path) -> dict[str, Any]:
    value = spec.get(name, {})
    if not isinstance(value, dict):
        raise ConfigError(f"sweep.{name}", f"must be a table of \"section.field\" keys in {path}")
    for key in value:
        split_key(key)
    return value


def _int(spec: dict, name: str, default: int, low: int) -> int:
    value = spec.get(name, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"sweep.{name}", f"must be an integer >= {low}, got {value!r}")
    return value


def _draw(key: str, rng: np.random.Generator, low_high: Any) -> Any:
    if (not isinstance(low_high, list) or len(low_high) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in low_high)
            or not low_high[0] <= low_high[1]):
        raise ConfigError(key, f"a uniform range takes [low, high] with low <= high, got "
                               f"{low_high!r:.60}")
    limits.check_uniform_range(key, *low_high)
    value = float(rng.uniform(low_high[0], low_high[1]))
    return int(round(value)) if _field_type(key) is int else value


def load_file(path: Path, duration: float | None = None, allow_large: bool = False) -> Sweep:
    """A sweep from a TOML file (see the module docstring); more than
    :data:`bench.limits.MAX_SWEEP_CASES` cases are refused unless ``allow_large``."""
    data = scenarios.loads_toml(limits.read_text_file(path, "sweep"), path, "sweep")
    for key in data:
        if key != "sweep":
            raise ConfigError(key, f"unknown key in {path}; a sweep file holds one [sweep] table")
    spec = data.get("sweep")
    if not isinstance(spec, dict):
        raise ConfigError("sweep", f"{path} has no [sweep] table")
    for key in spec:
        if key not in _FILE_KEYS:
            raise ConfigError(f"sweep.{key}", f"unknown key in {path}; [sweep] takes "
                                              f"{', '.join(_FILE_KEYS)}")
    base = spec.get("base", scenarios.DEFAULT_SCENARIO)
    if not isinstance(base, str):
        raise ConfigError("sweep.base", f"must be a scenario name or path, got {base!r}")
    if base not in scenarios.BUILTIN:
        base = str((path.parent / base).resolve())
    kind = spec.get("kind", "grid")
    if kind not in KINDS:
        raise ConfigError("sweep.kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    fixed = _table(spec, "set", path)
    grid, uniform, choice = (_table(spec, n, path) for n in ("grid", "uniform", "choice"))
    if spec.get("duration") is not None and duration is None:
        duration = spec["duration"]
    cases: list[Case] = []
    if kind == "grid":
        if uniform or choice:
            raise ConfigError("sweep.kind", "a grid sweep takes [sweep.grid]; uniform and choice "
                                            "are for kind = \"monte_carlo\"")
        if not grid:
            raise ConfigError("sweep.grid", f"a grid sweep needs at least one key in {path}")
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise ConfigError(key, f"grid values must be a non-empty list, got {values!r}")
        keys = list(grid)
        limits.check_case_count(math.prod(len(v) for v in grid.values()), allow_large)
        for i, combo in enumerate(itertools.product(*(grid[k] for k in keys))):
            overrides = dict(zip(keys, combo))
            label = ", ".join(f"{k.split('.')[1]} = {_format_value(v)}" for k, v in overrides.items())
            cases.append(Case(f"{i:03d}", label, overrides))
    else:
        if grid:
            raise ConfigError("sweep.grid", "a monte_carlo sweep draws from [sweep.uniform] and "
                                            "[sweep.choice]; [sweep.grid] is for kind = \"grid\"")
        if not uniform and not choice:
            raise ConfigError("sweep.uniform", f"a monte_carlo sweep needs [sweep.uniform] or "
                                               f"[sweep.choice] keys in {path}")
        for key, values in choice.items():
            if not isinstance(values, list) or not values:
                raise ConfigError(key, f"choice values must be a non-empty list, got {values!r}")
        samples = _int(spec, "samples", 8, 1)
        limits.check_case_count(samples, allow_large, "sweep.samples")
        rng = np.random.default_rng(_int(spec, "seed", 0, 0))
        keys = list(uniform) + [k for k in choice if k not in uniform]
        for i in range(samples):
            overrides = {key: _draw(key, rng, low_high) for key, low_high in uniform.items()}
            for key, values in choice.items():
                overrides[key] = values[int(rng.integers(len(values)))]
            label = ", ".join(f"{k.split('.')[1]} = {_format_value(v)}" for k, v in overrides.items())
            cases.append(Case(f"{i:03d}", label, overrides))
    name = spec.get("name", path.stem)
    description = spec.get("description", f"{kind} sweep over {', '.join(keys)} on {spec.get('base', base)}")
    for key, value in (("sweep.name", name), ("sweep.description", description)):
        if not isinstance(value, str):
            raise ConfigError(key, f"must be a string, got {value!r}")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float))):
        raise ConfigError("sweep.duration", f"must be a number of seconds, got {duration!r}")
    return build(name, description, base, cases, keys, duration, fixed)


def load(name_or_path: str, duration: float | None = None, allow_large: bool = False) -> Sweep:
    """A built-in sweep by name, or a sweep file; every case validated, nothing run."""
    if name_or_path in BUILTIN:
        return BUILTIN[name_or_path][1](duration)
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        raise ConfigError("sweep", f"unknown sweep {name_or_path!r}; built-in: "
                                   f"{', '.join(BUILTIN)} (or give the path of a .toml file)")
    return load_file(path, duration, allow_large)


# -- running ---------------------------------------------------------------------------------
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
    j2, j3 = row["J2"], row["J3"]
    row["stable"] = bool(row["status"] == "completed" and j2 is not None and j3 is not None
                         and j2 < STABLE_J2_LIMIT)
    row["error"] = ""
    return row


def _failed(message: str) -> dict[str, Any]:
    row: dict[str, Any] = {"status": f"failed: {message}", "stable": False, "wall_s": None,
                           "error": message, "reference_error_null": ""}
    for _, _, column, _, _ in METRIC_COLUMNS:
        row[column] = None
    return row


def _stopped(started: bool) -> dict[str, Any]:
    """The row of a case whose worker was stopped on a signal before it reported: it had
    started (its folder exists) or it was still queued."""
    if not started:
        return _failed("not run (the sweep was interrupted)")
    return {**_failed("its worker was stopped"),
            "status": "aborted: interrupted, its worker was stopped"}


def run_case(scenario: Scenario, out_dir: str | None,
             truth_dir: str | None = None, plots: bool = False,
             plot_format: str = "png") -> dict[str, Any]:
    """Run one case (in a worker); never raises. With ``out_dir`` None the run directory is
    returned as {"files": {name: bytes}} for the caller to write (remote Dask workers).
    ``truth_dir``: a folder shared by the cases to compute the truth once per distinct plant
    (:func:`bench.app.runner.cached_truth`). ``plots``: draw the case's figures too (off by
    default: a sweep is read from its summary, and the figures cost wall time per case), in
    ``plot_format`` (png, svg or pdf)."""
    tmp = None
    from bench.app.workers import told_to_stop

    if told_to_stop():  # a stopped worker handed a queued case
        return _failed("not run (the sweep was interrupted)")
    try:
        from bench.loop import realtime
        from bench.app import runner

        realtime.limit_blas_threads(1)  # as rtht run: tiny matrices, and workers share cores
        target = out_dir
        if target is None:
            tmp = tempfile.mkdtemp(prefix="rtht-case-")
            target = tmp
        Path(target).mkdir(parents=True, exist_ok=True)
        try:
            metrics = runner.execute(scenario, target, plots=plots, truth_cache=truth_dir,
                                     plot_format=plot_format)
            row = summary_row(metrics)
        except KeyboardInterrupt:  # told to stop (bench/app/workers.py) before its loop ran
            row = {**_failed("interrupted before its loop"),
                   "status": "aborted: interrupted before its loop"}
        except Exception as exc:  # a failed case is recorded, never raised
            row = _failed(f"{type(exc).__name__}: {exc}".splitlines()[0])
            Path(target, "error.txt").write_text(traceback.format_exc())
        if tmp is not None:
            row["files"] = {p.name: p.read_bytes() for p in Path(tmp).iterdir() if p.is_file()}
        return row
    except Exception as exc:
        return _failed(f"{type(exc).__name__}: {exc}".splitlines()[0])
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _run_pool(jobs: list[tuple[int, Scenario, str]], workers: int,
              done: Callable[[int, dict], None], truth_dir: str | None = None,
              interrupts=None, plots: bool = False, plot_format: str = "png") -> None:
    """Run ``jobs`` (index, scenario, out_dir) in a process pool; a case whose worker dies
    is retried alone in a fresh pool, and recorded as failed if its worker dies again.

    The pool forks where the system can (bench/app/workers.py start_method), after this process
    has loaded the cases' kernels and computed the truths they share (warm_kernels): a worker
    starts with nothing to import, load or compile. Workers never outlive this process
    (bench/app/workers.py). On a signal (KeyboardInterrupt
    here) nothing more is dispatched: queued cases are cancelled, running ones are told to
    stop (they end "aborted: interrupted" and are recorded as such), and the interrupt is
    raised again once every case that ended is recorded.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from bench.app import workers as workers_mod
    from bench.app.signals import NoInterrupts

    interrupts = interrupts if interrupts is not None else NoInterrupts()
    context = multiprocessing.get_context(workers_mod.start_method())
    # Kernels and shared truths once, here: forked workers inherit them, spawned ones load
    # them from the cache (bench/app/workers.py warm_kernels).
    from bench.loop import realtime

    realtime.limit_blas_threads(1)  # as every case does; and no BLAS pool across a fork
    workers_mod.warm_kernels([scenario for _, scenario, _ in jobs], truth_dir)
    pending = list(jobs)
    alone = False
    while pending:
        batch, pending = (pending[:1], pending[1:]) if alone else (pending, [])
        broken: list[tuple[int, Scenario, str]] = []
        with ProcessPoolExecutor(max_workers=1 if alone else min(workers, len(batch)),
                                 mp_context=context, initializer=workers_mod.init_worker,
                                 initargs=(os.getpid(),)) as pool:
            futures = {pool.submit(run_case, scenario, out, truth_dir, plots, plot_format):
                       (i, scenario, out)
                       for i, scenario, out in batch}
            finished: set = set()

            def collect(future) -> None:
                job = futures[future]
                finished.add(future)
                try:
                    done(job[0], future.result())
                except (BrokenProcessPool, KeyboardInterrupt):
                    if interrupts.interrupted:
                        done(job[0], _stopped(Path(job[2]).exists()))
                    else:
                        broken.append(job)
                except Exception as exc:
                    done(job[0], _failed(f"{type(exc).__name__}: {exc}"))

            try:
                for future in as_completed(futures):
                    collect(future)
            except KeyboardInterrupt:
                with interrupts.deferred():
                    rest = {f: job for f, job in futures.items() if f not in finished}
                    for future in workers_mod.stop_pool(pool, rest, collect):
                        i, _, out = futures[future]
                        done(i, _stopped(Path(out).exists()))
                raise
        if alone:
            for job in broken:
                done(job[0], _failed("the worker process died"))
        else:
            pending = sorted(broken) + pending
            alone = True


def _dask_client(scheduler: str, workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--scheduler", "Dask is not installed; install the extra with "
                                         "pip install 'rtht-bench[dask]'") from None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout=30), None
    except (OSError, TimeoutError) as exc:
        raise ConfigError("--scheduler", f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None


def _run_dask(jobs: list[tuple[int, Scenario, str]], scheduler: str, workers: int,
              done: Callable[[int, dict], None], truth_dir: str | None = None,
              plots: bool = False, plot_format: str = "png") -> None:
    """Run ``jobs`` on Dask. A LocalCluster shares this filesystem, so its workers write their
    run directories; remote workers send them back and they are written here."""
    from distributed import as_completed

    from bench.app import workers as workers_mod

    if scheduler == "local":  # one compilation into the cache the local workers load from
        workers_mod.warm_kernels([scenario for _, scenario, _ in jobs], truth_dir)
    client, cluster = _dask_client(scheduler, workers)
    local = cluster is not None
    try:
        futures = {}
        for i, scenario, out in jobs:
            future = client.submit(run_case, scenario, out if local else None,
                                   truth_dir if local else None, plots, plot_format,
                                   pure=False,
                                   key=f"rtht-case-{os.getpid()}-{i}-{Path(out).name}")
            futures[future] = (i, out)
        try:
            for future in as_completed(list(futures)):
                _record_dask(future, futures[future], done)
        except KeyboardInterrupt:
            client.cancel(list(futures))  # queued and running cases alike
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _record_dask(future, job: tuple[int, str], done: Callable[[int, dict], None]) -> None:
    """Record a finished Dask case, writing a remote worker's files here."""
    i, out = job
    try:
        row = future.result()
    except Exception as exc:  # e.g. KilledWorker
        row = _failed(f"{type(exc).__name__}: {exc}".splitlines()[0])
    files = row.pop("files", None)
    if files:
        Path(out).mkdir(parents=True, exist_ok=True)
        for name, blob in files.items():
            Path(out, name).write_bytes(blob)
    done(i, row)


def run_sweep(sweep: Sweep, out_dir: str | os.PathLike, workers: int = 2,
              scheduler: str | None = None, log: Log | None = None,
              interrupts=None, plots: bool = False,
              plot_format: str = "png") -> list[dict[str, Any]]:
    """Run every case of ``sweep`` into ``out_dir/cases/<id>/``; write the summary files.

    ``plots``: also draw every case's figures (:func:`bench.app.plots.plot_run`); summary.png is
    always drawn. ``plot_format``: png, svg or pdf, of the cases' figures and the summary's.

    Returns the summary rows in case order (see :func:`summary_row`, plus "id", "label" and
    the swept values).
    """
    out = Path(out_dir)
    (out / CASES_DIR).mkdir(parents=True, exist_ok=True)
    (out / SWEEP_JSON).write_text(json.dumps(_jsonable(sweep.to_dict()), indent=2) + "\n")
    jobs = [(i, scenario, str(out / CASES_DIR / case.id))
            for i, (case, scenario) in enumerate(zip(sweep.cases, sweep.scenarios))]
    rows: list[dict[str, Any] | None] = [None] * len(jobs)

    def done(i: int, row: dict[str, Any]) -> None:
        case, scenario = sweep.cases[i], sweep.scenarios[i]
        row.pop("files", None)
        full = {"id": case.id, "label": case.label,
                **{key: value_of(scenario, key) for key in row_keys(sweep)}, **row}
        rows[i] = full
        if log is not None:
            finished = sum(r is not None for r in rows)
            log(f"  [{finished}/{len(rows)}] {case.id}: {full['status']}, "
                f"J2 {_cell(full['J2'])} %, ref. error {_cell(full['reference_error'])} %")

    def summarize(missing: str) -> list[dict[str, Any]]:
        final = [row if row is not None else {"id": c.id, "label": c.label,
                                              **{k: value_of(s, k) for k in row_keys(sweep)},
                                              **_failed(missing)}
                 for row, c, s in zip(rows, sweep.cases, sweep.scenarios)]
        write_summary(sweep, final, out, plot_format)
        return final

    # The monolithic truth once per distinct plant, shared by the cases through this folder
    # (fresh for every sweep run, so never stale; removed at the end).
    truth_dir = tempfile.mkdtemp(dir=out, prefix=".truth-")
    from bench.app.signals import NoInterrupts

    interrupts = interrupts if interrupts is not None else NoInterrupts()
    try:
        if scheduler:
            _run_dask(jobs, scheduler, workers, done, truth_dir, plots, plot_format)
        else:
            _run_pool(jobs, workers, done, truth_dir, interrupts, plots, plot_format)
    except KeyboardInterrupt:
        with interrupts.deferred():  # each case as it ended; the queued ones never ran
            summarize("not run (the sweep was interrupted)")
        raise
    finally:
        shutil.rmtree(truth_dir, ignore_errors=True)
    return summarize("not run")


def read_sweep(out_dir: str | os.PathLike) -> tuple[Sweep, list[dict[str, Any]]]:
    """A finished (or interrupted) sweep folder: its definition (sweep.json, without resolved
    scenarios) and the summary rows rebuilt from each case's metrics.json (a case without
    one is "not run"). ConfigError ("--from") if the folder holds no sweep."""
    from bench.analysis import results

    out = Path(out_dir)
    try:
        spec = json.loads((out / SWEEP_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError("--from", f"{str(out)!r} holds no readable {SWEEP_JSON}: {exc}") from None
    cases = tuple(Case(c["id"], c["label"], c.get("overrides", {})) for c in spec["cases"])
    sweep = Sweep(name=spec["name"], description=spec["description"], base=spec["base"],
                  cases=cases, keys=tuple(spec["keys"]), scenarios=(),
                  league=bool(spec.get("league")), variants=dict(spec.get("variants") or {}))
    rows = []
    for case in cases:
        head = {"id": case.id, "label": case.label}
        try:
            run = results.load(out / CASES_DIR / case.id)
        except results.ResultsNotFound:
            rows.append({**head, **_failed("not run")})
            continue
        scenario = run.scenario
        for key in row_keys(sweep):
            section, name = key.split(".")
            value = (scenario.get(section) or {}).get(name)
            head[key] = tuple(value) if isinstance(value, list) else value
        rows.append({**head, **summary_row(run.metrics)})
    return sweep, rows


# -- summaries -------------------------------------------------------------------------------
def _jsonable(value: Any) -> Any:
    from bench.analysis.results import to_json_data

    return to_json_data(value)


def _cell(value: Any, digits: int = 3) -> str:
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


def ranked(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows sorted by reference error overall (ascending); cases without one go last."""
    return sorted(rows, key=lambda r: (r.get("reference_error") is None,
                                       r.get("reference_error") or 0.0))


def _rank(row: dict[str, Any], rows: list[dict[str, Any]]) -> int:
    """1 + the number of rows with a smaller reference error (ties share a rank)."""
    value = row["reference_error"]
    return 1 + sum(r.get("reference_error") is not None and r["reference_error"] < value
                   for r in rows)


def write_summary(sweep: Sweep, rows: list[dict[str, Any]], out_dir: str | os.PathLike,
                  plot_format: str = "png") -> None:
    """summary.csv (SI units, named in the columns), summary.md and summary.png of ``rows``
    (summary.svg or summary.pdf with that ``plot_format``)."""
    from bench.app.plots import figure_path

    out = Path(out_dir)
    keys = row_keys(sweep)
    columns = ["id", "label", *(["variant"] if sweep.league else []), *keys, "status", "stable",
               *(c for _, _, c, _, _ in METRIC_COLUMNS), "reference_error_null", "wall_s",
               "error"]
    order = ranked(rows) if sweep.league else rows
    with open(out / SUMMARY_CSV, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in order:
            full = {**row, "variant": _variant(sweep, row)}
            writer.writerow(["" if full.get(c) is None else
                             _format_value(full[c]) if c in keys else full[c]
                             for c in columns])
    (out / SUMMARY_MD).write_text(format_markdown(sweep, rows) + "\n")
    if sweep.league:
        plot_league(sweep, rows, figure_path(out, SUMMARY_PNG, plot_format))
    else:
        plot_summary(sweep, rows, figure_path(out, SUMMARY_PNG, plot_format))


def _metric_cells(row: dict[str, Any]) -> list[str]:
    cells = []
    for _, _, column, _, scale in METRIC_COLUMNS:
        value = row.get(column)
        if column == "J1":
            cells.append(_cell(value, 0))
        else:
            cells.append(_cell(None if value is None else scale * value, 3))
    return cells


def format_markdown(sweep: Sweep, rows: list[dict[str, Any]]) -> str:
    """A Markdown table of the cases: the coordinator (controller.kind, backend), overall J1,
    J2 (measured and true pose), J3, J3 dynamic, the reference error (%, RMS and peak in mm
    and mrad), stability and status; a league sweep ranks the cases by reference error and
    adds a table per coordinator (and the paper's J2 and J3 where the sweep reproduces it)."""
    head = ["case", "coordinator", *(label for _, _, _, label, _ in METRIC_COLUMNS)]
    if sweep.league:
        head = ["rank", "coordinator", "plant variant",
                *(label for _, _, _, label, _ in METRIC_COLUMNS)]
    if sweep.paper:
        # The paper's J3 fits an index on the dynamic force: compare it with J3 dynamic
        # (bench/analysis/paper.py).
        head += ["paper J2 [%]", "paper J3 [%] (cf. J3 dynamic)"]
    head += ["stable", "status"]
    lines = [f"### Sweep `{sweep.name}`: {sweep.description}", "",
             f"Base scenario `{Path(sweep.base).name}`; {len(rows)} cases"
             + (", ranked by the reference error" if sweep.league else "") + ". "
             "J1 in control steps; J2, J3 on the measured signals (paper eqs (36)-(38)); "
             "J2 true pose on the noise- and filter-free table pose; ref. error: q_NS against "
             "the monolithic truth (twin for mujoco, reference for ideal), NRMS in percent, "
             "RMS and peak of the error vector in mm (translation) and mrad (rotation).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = ranked(rows) if sweep.league else rows
    for row in order:
        if sweep.league:
            cells = [str(_rank(row, rows)) if row.get("reference_error") is not None else "-",
                     coordinator_name(row), _variant(sweep, row)]
        else:
            cells = [f"{row['id']} ({row['label']})", coordinator_name(row)]
        cells += _metric_cells(row)
        if sweep.paper:
            j2, j3 = sweep.paper.get(row["id"], (None, None))
            cells += [_cell(j2), _cell(j3)]
        status = str(row["status"]).replace("|", "/")
        if row.get("reference_error_null"):
            status += f" (ref. error null: {row['reference_error_null']})"
        cells += ["yes" if row.get("stable") else "**no**", status]
        lines.append("| " + " | ".join(cells) + " |")
    if sweep.league:
        lines += ["", *format_coordinator_table(sweep, rows)]
    return "\n".join(lines)


def format_coordinator_table(sweep: Sweep, rows: list[dict[str, Any]]) -> list[str]:
    """Markdown lines: per coordinator, the median and worst reference error over the plant
    variants, its mean rank among the coordinators on each variant, and its stable cases."""
    by_name: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_name.setdefault(coordinator_name(row), []).append(row)
    variants: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        variants.setdefault(_variant(sweep, row), []).append(row)
    ranks: dict[str, list[int]] = {name: [] for name in by_name}
    for members in variants.values():
        for row in members:
            if row.get("reference_error") is not None:
                ranks[coordinator_name(row)].append(_rank(row, members))
    table = []
    for name, members in by_name.items():
        errors = [r["reference_error"] for r in members if r.get("reference_error") is not None]
        table.append((float(np.median(errors)) if errors else math.inf, name, errors, members))
    table.sort(key=lambda item: item[0])
    lines = ["| coordinator | median ref. error [%] | worst ref. error [%] | mean rank per "
             "variant | stable cases |", "|---|---|---|---|---|"]
    for median, name, errors, members in table:
        mean_rank = f"{np.mean(ranks[name]):.2f}" if ranks[name] else "-"
        lines.append(f"| {name} | {_cell(median if errors else None)} | "
                     f"{_cell(max(errors) if errors else None)} | {mean_rank} | "
                     f"{sum(bool(r.get('stable')) for r in members)}/{len(members)} |")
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
LEAGUE_PANELS = (("reference_error", 1.0, "ref. error overall [%]"),
                 ("reference_error_rms_translation_m", 1e3, "ref. RMS translation [mm]"),
                 ("reference_error_rms_rotation_rad", 1e3, "ref. RMS rotation [mrad]"),
                 ("J2_true", 1.0, "J2 true pose overall [%]"),
                 ("J2", 1.0, "J2 measured overall [%]"),
                 ("J3_dynamic", 1.0, "J3 dynamic overall [%]"))
MARKERS = "osD^vP*Xh<>"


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
            labels = list(dict.fromkeys(_format_value(v) for v in raw))
            xs = [float(labels.index(_format_value(v))) for v in raw]
            ticks = labels
        for row_ax, (metric, colour, label) in enumerate(PLOT_METRICS):
            ax = grid[2 * (col // ncols) + row_ax][col % ncols]
            values = [rows[i].get(metric) for i in members]
            finite = [v for v in values if v is not None and v > 0]
            top = max(finite) * 3 if finite else 1.0
            for x, v, i in zip(xs, values, members):
                if rows[i].get("stable"):
                    ax.plot(x, v, "o", color=colour, ms=6)
                else:
                    ax.plot(x, v if v is not None else top, "x", color="tab:red", ms=9, mew=2)
            if (finite and len(finite) == len([v for v in values if v is not None])
                    and max(finite) > LOG_SPAN * min(finite)):
                ax.set_yscale("log")
            else:
                ax.ticklabel_format(axis="y", useOffset=False)
            if ticks is not None:
                ax.set_xticks(range(len(ticks)), ticks, rotation=20, fontsize=7)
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
    """One panel per index (reference error in %, mm and mrad; J2 on the true and the
    measured pose; J3 dynamic), the plant variants along x, one colour and marker per
    coordinator (legend); a failed or unstable case is a hollow marker at its value (at the
    panel's top edge when it has none)."""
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
