"""A sweep's definition: its cases (field overrides of a base scenario), the built-in sweeps
and sweep files (TOML), validated before anything runs (bench/app/sweeps/__init__.py has the
file format). The names of a sweep folder's files are defined here too.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import types
import typing
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench import limits, scenarios
from bench.analysis.paper import TABLE_3
from bench.config import SECTIONS, Scenario
from bench.errors import ConfigError

#: A sweep's name (it names the default output folder, runs/sweep-<name>): the rule of
#: scenario names in bench/scenarios.py, one path component that cannot climb out of runs/.
NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")

SUMMARY_CSV, SUMMARY_MD, SUMMARY_PNG, SWEEP_JSON = ("summary.csv", "summary.md", "summary.png",
                                                    "sweep.json")
#: The statistics of an uncertainty sweep (one row per coordinator and index) and its figure.
TRIALS_CSV, TRIALS_PNG = "trials.csv", "trials.png"
CASES_DIR = "cases"
#: Columns of every summary naming the coordinator of a case.
COORDINATOR_KEYS = ("controller.kind", "controller.backend")
KINDS = ("grid", "monte_carlo", "uncertainty")


@dataclass(frozen=True)
class Trials:
    """What an uncertainty sweep drew: ``count`` plants from ``uncertainty`` (its name
    ``uncertainty_name``; {"section.field": distribution}) with ``seed``, each run by every
    one of ``coordinators`` (controller.kind values), beside the nominal plant; ``trial``
    {case id: 0 for the nominal plant, 1..count for a drawn one}."""

    seed: int
    count: int
    uncertainty_name: str
    uncertainty: dict[str, dict[str, Any]]
    coordinators: tuple[str, ...]
    trial: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "count": self.count, "uncertainty_name": self.uncertainty_name,
                "uncertainty": {k: dict(v) for k, v in self.uncertainty.items()},
                "coordinators": list(self.coordinators), "trial": dict(self.trial)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trials:
        return cls(seed=int(data["seed"]), count=int(data["count"]),
                   uncertainty_name=str(data["uncertainty_name"]),
                   uncertainty={k: dict(v) for k, v in data["uncertainty"].items()},
                   coordinators=tuple(data["coordinators"]),
                   trial={k: int(v) for k, v in data["trial"].items()})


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
    #: An uncertainty sweep (kind "uncertainty"): what it drew; its summary adds trials.csv,
    #: a statistics table in summary.md and trials.png (bench/app/sweeps/summary.py).
    trials: Trials | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {"name": self.name, "description": self.description, "base": self.base,
               "keys": list(self.keys),
               "cases": [{"id": c.id, "label": c.label, "overrides": c.overrides}
                         for c in self.cases],
               "league": self.league, "variants": dict(self.variants)}
        if self.trials is not None:
            out["trials"] = self.trials.to_dict()
        return out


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


def format_value(value: Any) -> str:
    if isinstance(value, (tuple, list)):
        return " ".join(format_value(v) for v in value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def build(name: str, description: str, base: str, cases: Sequence[Case], keys: Sequence[str],
          duration: float | None = None, fixed: dict[str, Any] | None = None,
          one_at_a_time: bool = False, paper: dict | None = None, league: bool = False,
          variants: dict[str, str] | None = None, trials: Trials | None = None) -> Sweep:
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
                 paper=dict(paper or {}), league=league, variants=dict(variants or {}),
                 trials=trials)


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
                format_value(value).replace(" ", "_")
            cases.append(Case(f"{key.split('.')[1]}-{tag}", f"{short} = {format_value(value)}",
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


# -- uncertainty trials ----------------------------------------------------------------------
#: Sections an uncertainty set may draw: the plant's (cords, the transfer system, the hexapod
#: and its hydraulics, the sensors). Never the coordinator's own model (controller), the
#: numerical substructure (ns: it is simulated, known exactly), the run, the interlocks, the
#: faults or the specimen's link tables.
PLANT_SECTIONS = ("cords", "transfer", "hexapod", "hydraulic", "sensors")
#: The distributions of a drawn field, each a map of one uniform draw u in [0, 1):
#: ``relative = r``: nominal (1 + r (2u - 1)), 0 <= r < 1; ``uniform = [low, high]``:
#: low + (high - low) u; ``log_uniform = [low, high]`` (0 < low): low (high / low)^u, so that
#: x0.5 and x2 are as likely. ``scale = true`` (uniform, log_uniform) multiplies the nominal
#: value by the draw. A list field (transfer.delay_steps) draws each entry on its own.
DISTRIBUTIONS = ("relative", "uniform", "log_uniform")
#: The name of the uncertainty set of the built-in ``uncertainty`` sweep (and of a sweep file
#: of kind "uncertainty" without its own).
DEFAULT_UNCERTAINTY = "mujoco-default"
#: name -> (description, {"section.field": distribution}). Every spread is assumed (no lab
#: data for this rig): a servo table's transport delay shifts with payload and oil
#: temperature; bungee cords stiffen and soften with elongation, age and temperature, their
#: hysteresis with them; a load cell's noise floor with its cabling and amplifier gain (a
#: factor of 2 either way, log-uniform); the servo loop's bandwidth with the oil and supply
#: pressure.
UNCERTAINTY_SETS: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {
    DEFAULT_UNCERTAINTY: (
        ("per-DOF transport delay +-15 % (uniform, rounded to whole steps), cord stiffness and "
         "hysteresis share +-20 %, load-cell noise x0.5..x2 (log-uniform), servo frequency "
         "+-10 % (all assumed)"),
        {"transfer.delay_steps": {"relative": 0.15},
         "cords.stiffness": {"uniform": [0.8, 1.2], "scale": True},
         "cords.hysteresis": {"uniform": [0.8, 1.2], "scale": True},
         "sensors.force_noise": {"log_uniform": [0.5, 2.0], "scale": True},
         "hexapod.servo_frequency": {"relative": 0.10}}),
}
#: Trials of the built-in ``uncertainty`` sweep and their seed.
DEFAULT_TRIALS, DEFAULT_TRIALS_SEED = 10, 0


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_distribution(key: str, spec: Any) -> dict[str, Any]:
    """A distribution of :data:`DISTRIBUTIONS` for the plant field ``key``, checked (its
    shape, its numbers, the field's section and type); ConfigError naming ``key``."""
    section, _ = split_key(key)
    if section not in PLANT_SECTIONS:
        raise ConfigError(key, f"an uncertainty set draws plant fields only (sections "
                               f"{', '.join(PLANT_SECTIONS)}); the coordinator's model "
                               "(controller), the NS and the run are never drawn")
    kind = _draw_kind(key)
    if kind is None:
        raise ConfigError(key, "is not a number or a list of numbers; it cannot be drawn")
    usage = ("a distribution is a table: {relative = r}, {uniform = [low, high]} or "
             "{log_uniform = [low, high]}, the last two with an optional scale = true")
    if not isinstance(spec, dict):
        raise ConfigError(key, f"{usage}; got {spec!r:.60}")
    for entry in spec:
        if entry not in (*DISTRIBUTIONS, "scale"):
            raise ConfigError(key, f"unknown entry {entry!r:.40}; {usage}")
    given = [d for d in DISTRIBUTIONS if d in spec]
    if len(given) != 1:
        raise ConfigError(key, f"needs exactly one of {', '.join(DISTRIBUTIONS)}; {usage}")
    dist, value = given[0], spec[given[0]]
    scale = spec.get("scale", False)
    if not isinstance(scale, bool):
        raise ConfigError(key, f"scale must be true or false, got {scale!r:.40}")
    if dist == "relative":
        if "scale" in spec:
            raise ConfigError(key, "relative = r is already relative to the nominal value; "
                                   "scale is for uniform and log_uniform")
        if not _is_number(value) or not 0 <= value < 1:
            raise ConfigError(key, f"relative takes a number r with 0 <= r < 1 (nominal x "
                                   f"(1 +- r)), got {value!r:.60}")
        return {"relative": float(value)}
    if (not isinstance(value, list) or len(value) != 2 or not all(map(_is_number, value))
            or not value[0] <= value[1]):
        raise ConfigError(key, f"{dist} takes [low, high] with low <= high, got {value!r:.60}")
    limits.check_uniform_range(key, *value)
    if dist == "log_uniform" and not value[0] > 0:
        raise ConfigError(key, f"log_uniform takes 0 < low <= high, got {value!r:.60}")
    return {dist: [float(value[0]), float(value[1])], "scale": scale}


def _draw_kind(key: str) -> tuple[type, bool] | None:
    """(element type int or float, whether the field is a list) of a drawable field, else
    None (a bool or a string)."""
    hint = _field_type(key)
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 1:
        hint = args[0]
    if hint in (int, float):
        return hint, False
    if typing.get_origin(hint) is tuple and typing.get_args(hint)[0] in (int, float):
        return typing.get_args(hint)[0], True
    return None


def _stream(seed: int, key: str) -> np.random.Generator:
    """The random stream of one field: ``numpy.random.default_rng([seed, crc32(key)])``, so a
    field's draws depend on the seed and its name only (not on the other fields, their order
    in the set, the coordinators or the number of cases)."""
    return np.random.default_rng([seed, zlib.crc32(key.encode("utf-8"))])


def draw_plants(uncertainty: dict[str, dict[str, Any]], nominal: Scenario, count: int,
                seed: int) -> list[dict[str, Any]]:
    """The overrides {"section.field": value} of ``count`` plants drawn from ``uncertainty``
    (checked distributions, :func:`check_distribution`) about the ``nominal`` scenario's
    values. Field by field, trial i takes row i of a (count, entries) array of uniform draws
    of that field's stream (:func:`_stream`): the first k trials are the same for any count
    >= k. Integer fields are rounded to the nearest integer (half to even); the values are
    validated when the cases are built, like any input."""
    plants: list[dict[str, Any]] = [{} for _ in range(count)]
    for key, dist in uncertainty.items():
        element, is_list = _draw_kind(key)
        current = value_of(nominal, key)
        relative = "relative" in dist or dist.get("scale")
        if current is None and relative:
            raise ConfigError(key, "has no nominal value (empty) to scale; give an absolute "
                                   "uniform range")
        centre = np.atleast_1d(np.asarray(0.0 if current is None else current, dtype=float))
        u = _stream(seed, key).random((count, centre.size))
        if "relative" in dist:
            values = centre * (1.0 + dist["relative"] * (2.0 * u - 1.0))
        else:
            low, high = dist.get("uniform") or dist["log_uniform"]
            draw = (low + (high - low) * u if "uniform" in dist
                    else low * (high / low) ** u)
            values = centre * draw if dist["scale"] else draw
        for i in range(count):
            row = [int(v) for v in np.rint(values[i])] if element is int else \
                [float(v) for v in values[i]]
            plants[i][key] = tuple(row) if is_list else row[0]
    return plants


def _case_tag(kind: str, taken: set[str]) -> str:
    """A case-id part for a coordinator kind: its letters, digits, '_' and '-' (a plug-in's
    path and class otherwise), unique among ``taken``."""
    tag = re.sub(r"[^A-Za-z0-9_-]+", "_", kind).strip("_") or "coordinator"
    unique, n = tag, 2
    while unique in taken:
        unique, n = f"{tag}_{n}", n + 1
    taken.add(unique)
    return unique


def uncertainty_sweep(duration: float | None, trials: int = DEFAULT_TRIALS,
                      seed: int = DEFAULT_TRIALS_SEED, kinds: Sequence[str] | None = None,
                      uncertainty: str | dict[str, Any] = DEFAULT_UNCERTAINTY,
                      base: str = "mujoco", fixed: dict[str, Any] | None = None,
                      name: str = "uncertainty", description: str | None = None,
                      allow_large: bool = False) -> Sweep:
    """Seeded uncertainty trials: every coordinator of ``kinds`` (controller.kind values; by
    default every built-in kind, read from :data:`bench.coordinators.BUILDERS` when called)
    on the nominal plant (``base`` with ``fixed``) and on ``trials`` plants drawn with
    ``seed`` from ``uncertainty`` (a name of :data:`UNCERTAINTY_SETS` or a table
    {"section.field": distribution}). Every coordinator runs the same plants (common random
    numbers), drawn by :func:`draw_plants` whatever the coordinators; the controller section
    is never drawn. Case ids: ``nominal-<kind>``, ``trial01-<kind>``, ...; the drawn fields
    are the sweep's keys (summary.csv's value columns)."""
    from bench.coordinators import BUILDERS

    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError("sweep.trials", f"must be an integer >= 1, got {trials!r:.40}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("sweep.seed", f"must be an integer >= 0, got {seed!r:.40}")
    limits.check_int("sweep.seed", seed)
    if isinstance(uncertainty, str):
        if uncertainty not in UNCERTAINTY_SETS:
            raise ConfigError("sweep.uncertainty", f"unknown uncertainty set {uncertainty!r:.60}; "
                                                   f"named sets: {', '.join(UNCERTAINTY_SETS)}")
        set_name, table = uncertainty, UNCERTAINTY_SETS[uncertainty][1]
    elif isinstance(uncertainty, dict):
        set_name, table = "custom", uncertainty
    else:
        raise ConfigError("sweep.uncertainty", f"must be the name of an uncertainty set or a "
                                               f"table of \"section.field\" keys, got "
                                               f"{uncertainty!r:.60}")
    if not table:
        raise ConfigError("sweep.uncertainty", "needs at least one plant field to draw")
    checked = {key: check_distribution(key, spec) for key, spec in table.items()}
    kinds = list(BUILDERS) if kinds is None else list(kinds)
    if not kinds:
        raise ConfigError("sweep.coordinators", "needs at least one coordinator")
    for kind in kinds:
        if not isinstance(kind, str) or not kind:
            raise ConfigError("sweep.coordinators", f"takes controller.kind names, got "
                                                    f"{kind!r:.60}")
        if ":" not in kind and kind not in BUILDERS:
            raise ConfigError("sweep.coordinators", f"unknown coordinator {kind!r:.60}; built-in: "
                                                    f"{', '.join(BUILDERS)} (or a plug-in "
                                                    "'package.module:Class')")
    if len(set(kinds)) != len(kinds):
        raise ConfigError("sweep.coordinators", "lists a coordinator twice")
    fixed = dict(fixed or {})
    if "controller.kind" in fixed:
        raise ConfigError("sweep.set", "controller.kind comes from sweep.coordinators in an "
                                       "uncertainty sweep")
    limits.check_case_count(len(kinds) * (trials + 1), allow_large, "sweep.trials")
    nominal = scenarios.load(base, extra=_tables(fixed))
    plants = draw_plants(checked, nominal, trials, seed)
    width = max(2, len(str(trials)))
    taken: set[str] = set()
    tags = [_case_tag(kind, taken) for kind in kinds]
    cases, variants, trial_of = [], {}, {}
    for i, plant in enumerate([{}, *plants]):
        variant = "nominal" if i == 0 else f"trial {i:0{width}d}"
        for kind, tag in zip(kinds, tags):
            case_id = f"nominal-{tag}" if i == 0 else f"trial{i:0{width}d}-{tag}"
            cases.append(Case(case_id, f"{kind} on the {variant} plant" if i == 0 else
                              f"{kind} on {variant}", {**plant, "controller.kind": kind}))
            variants[case_id], trial_of[case_id] = variant, i
    record = Trials(seed=seed, count=trials, uncertainty_name=set_name, uncertainty=checked,
                    coordinators=tuple(kinds), trial=trial_of)
    if description is None:
        description = (f"uncertainty trials: {len(kinds)} coordinators on the nominal plant and "
                       f"{trials} plants drawn (seed {seed}) from the uncertainty set "
                       f"{set_name!r}")
    return build(name, description, base, cases, list(checked), duration, fixed=fixed,
                 league=True, variants=variants, trials=record)


def _uncertainty(duration: float | None) -> Sweep:
    return uncertainty_sweep(duration, description=BUILTIN["uncertainty"][0])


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
    "uncertainty": ("seeded uncertainty trials: every built-in coordinator on the mujoco plant "
                    f"and {DEFAULT_TRIALS} plants drawn (seed {DEFAULT_TRIALS_SEED}) from the "
                    f"uncertainty set {DEFAULT_UNCERTAINTY!r} (delays, cords, noise, servo); "
                    "mean, std, min and max of every index per coordinator", _uncertainty),
}


def builtin_descriptions() -> dict[str, str]:
    return {name: description for name, (description, _) in BUILTIN.items()}


# -- sweep files -----------------------------------------------------------------------------
_FILE_KEYS = ("name", "description", "base", "kind", "samples", "seed", "duration", "set",
              "grid", "uniform", "choice", "trials", "coordinators", "uncertainty")
#: The keys of [sweep] that only a kind = "uncertainty" file takes, and those it refuses.
_UNCERTAINTY_ONLY = ("trials", "coordinators", "uncertainty")
_NOT_UNCERTAINTY = ("samples", "grid", "uniform", "choice")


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
    if spec.get("duration") is not None and duration is None:
        duration = spec["duration"]
    if kind == "uncertainty":
        return _load_uncertainty(spec, path, base, fixed, duration, allow_large)
    for key in _UNCERTAINTY_ONLY:
        if key in spec:
            raise ConfigError(f"sweep.{key}", f"is for kind = \"uncertainty\", not {kind!r}")
    grid, uniform, choice = (_table(spec, n, path) for n in ("grid", "uniform", "choice"))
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
            label = ", ".join(f"{k.split('.')[1]} = {format_value(v)}" for k, v in overrides.items())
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
            label = ", ".join(f"{k.split('.')[1]} = {format_value(v)}" for k, v in overrides.items())
            cases.append(Case(f"{i:03d}", label, overrides))
    name = spec.get("name", path.stem)
    description = spec.get("description", f"{kind} sweep over {', '.join(keys)} on {spec.get('base', base)}")
    for key, value in (("sweep.name", name), ("sweep.description", description)):
        if not isinstance(value, str):
            raise ConfigError(key, f"must be a string, got {value!r}")
    if not NAME.fullmatch(name):
        # The name is the default output folder, runs/sweep-<name>: one path component.
        raise ConfigError("sweep.name", f"must be letters, digits, '.', '_' or '-' (not starting "
                          f"with '.'), at most 100 characters, in {path}; got {name!r:.120}")
    _check_duration(duration)
    return build(name, description, base, cases, keys, duration, fixed)


def _check_duration(duration: Any) -> None:
    if duration is not None and (isinstance(duration, bool)
                                 or not isinstance(duration, (int, float))):
        raise ConfigError("sweep.duration", f"must be a number of seconds, got {duration!r}")


def _load_uncertainty(spec: dict, path: Path, base: str, fixed: dict[str, Any],
                      duration: Any, allow_large: bool) -> Sweep:
    """The [sweep] table of a kind = "uncertainty" file (bench/app/sweeps/__init__.py)."""
    for key in _NOT_UNCERTAINTY:
        if key in spec:
            raise ConfigError(f"sweep.{key}", "is for kind = \"grid\" or \"monte_carlo\"; an "
                                              "uncertainty sweep takes trials, seed, "
                                              "coordinators and [sweep.uncertainty]")
    coordinators = spec.get("coordinators")
    if coordinators is not None and not isinstance(coordinators, list):
        raise ConfigError("sweep.coordinators", f"must be a list of controller.kind names, got "
                                                f"{coordinators!r:.60}")
    uncertainty = spec.get("uncertainty", DEFAULT_UNCERTAINTY)
    name = spec.get("name", path.stem)
    description = spec.get("description")
    for key, value in (("sweep.name", name), ("sweep.description", description)):
        if value is not None and not isinstance(value, str):
            raise ConfigError(key, f"must be a string, got {value!r}")
    _check_duration(duration)
    return uncertainty_sweep(duration, trials=spec.get("trials", DEFAULT_TRIALS),
                             seed=spec.get("seed", DEFAULT_TRIALS_SEED), kinds=coordinators,
                             uncertainty=uncertainty, base=base, fixed=fixed, name=name,
                             description=description, allow_large=allow_large)


def load(name_or_path: str, duration: float | None = None, allow_large: bool = False) -> Sweep:
    """A built-in sweep by name, or a sweep file; every case validated, nothing run."""
    if name_or_path in BUILTIN:
        return BUILTIN[name_or_path][1](duration)
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        raise ConfigError("sweep", f"unknown sweep {name_or_path!r}; built-in: "
                                   f"{', '.join(BUILTIN)} (or give the path of a .toml file)")
    return load_file(path, duration, allow_large)
