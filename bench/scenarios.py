"""Built-in scenarios, TOML scenario files and ``--set`` overrides: the one place where text
becomes a :class:`bench.config.Scenario`.

A TOML scenario file may start from a built-in and override any field::

    base = "mujoco"
    description = "softer cords"
    [cords]
    stiffness = 8000.0

``--set section.field=value`` takes a TOML value (``1.5``, ``true``, ``"osqp"``, ``[1, 2]``);
a bare word that is not TOML is taken as a string (``--set controller.backend=osqp``).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import typing
from pathlib import Path
from typing import Any

from bench import limits
from bench.config import SECTIONS, Scenario
from bench.errors import ConfigError, ScenarioNotFound

#: The plant of the ``mujoco`` scenarios. Bouc-Wen branch of half the stiffness yielding at
#: 1 mm (assumed): at the +-3 mm cord motions of a run it opens a visible loop like paper
#: Fig. 15. The twin hangs the box from the same cords.
_HYSTERETIC_CORDS = {"law": "hysteretic", "damping": 40.0, "hysteresis": 0.5,
                     "yield_elongation": 0.001}
#: Paper Table 4 lags (103, 97, 92, 84, 89, 90 steps, commanded -> filtered) minus the lag of
#: the servo plant without transport delay (servo + filter + one sample: 80, 80, 77, 77, 77,
#: 77 steps, measured by bench.analysis.identify; models/README.md).
_SERVO_DELAYS = (23, 17, 15, 7, 12, 13)
#: Paper Sec. 5.2: N = 1, n = 92, W = 0; Q is not given (assumed Q = 1e6 diag(I_q, 0 I_qd,
#: I_lam): weighting the delay model's velocity (u - q)/dtp like the positions makes u chase
#: velocities and J2 rises from 2.8 % to 29 %, README).
_PAPER_REDUCED_FORM = {"backend": "closed_form", "horizon": 1, "prediction_steps": 92,
                       "ts_model": "delay", "weight_velocity": 0.0, "weight_increment": 0.0}

#: Radius of the paper's cord anchors about the table-surface centre, m: the corners of its
#: 1000 x 1100 mm load-cell rectangle (paper Sec. 2.2), so that a ring of cords on it has the
#: paper's cord length and slope.
_PAPER_ANCHOR_RADIUS = math.hypot(0.5, 0.55)


def ring_of_links(count: int, radius: float = _PAPER_ANCHOR_RADIUS,
                  phase: float = 0.0) -> tuple[dict[str, Any], ...]:
    """``specimen.links`` tables of ``count`` cords named "1".."count" on a ring of ``radius``
    (m) in the table plane, the first at angle ``phase`` (rad) from x, every one up to the
    support point O with the ``cords.*`` parameters."""
    out = []
    for i in range(count):
        angle = phase + 2 * math.pi * i / count
        out.append({"name": str(i + 1),
                    "anchor": (round(radius * math.cos(angle), 12),
                               round(radius * math.sin(angle), 12), 0.0)})
    return tuple(out)


def paper_cords() -> tuple[dict[str, Any], ...]:
    """The paper's four cords P1..P4 as ``specimen.links`` tables (bench/rig.py's default
    layout: the corners of the 1000 x 1100 mm load-cell rectangle, paper eqs (A.3)-(A.4), up
    to O, the ``cords.*`` parameters), for a specimen that adds links to them."""
    return tuple({"name": str(i + 1), "anchor": (sx * 0.5, sy * 0.55, 0.0)}
                 for i, (sx, sy) in enumerate(((-1, 1), (1, 1), (1, -1), (-1, -1))))


#: Bench anchors of the scenario dampers, m from the table-surface centre along x or y
#: (assumed: outside the load-cell rectangle, on the table plate), and how far beyond them
#: their fixed anchors (posts standing on the floor) are, m (assumed).
_DAMPER_ANCHOR = 0.6
_DAMPER_LENGTH = 1.0
#: c of each damper of the x pair and of the y pair of ``mujoco-damper``, N s/m: the x and the
#: y pendulum modes of the true system (the twin: the NS's own damping, paper eq. (5), plus the
#: dampers) then have the damping ratio 0.20 each (scripts/damper_design.py, from the
#: linearization at q = 0; tests/test_dampers.py measures it on the twin's free decay). The NS
#: alone gives them 0.097 and 0.097.
_DAMPER_C = {"x": 285.13, "y": 288.77}


def damper_pairs(c_x: float, c_y: float, law: str = "viscous") -> tuple[dict[str, Any], ...]:
    """Two horizontal dampers along x and two along y, ``specimen.links`` tables: from the
    bench anchors (+-_DAMPER_ANCHOR, 0, 0) and (0, +-_DAMPER_ANCHOR, 0) on the table surface to
    posts _DAMPER_LENGTH further out at the same height, the linear dashpot c_x or c_y."""
    out = []
    a, far = _DAMPER_ANCHOR, _DAMPER_ANCHOR + _DAMPER_LENGTH
    for axis, c in (("x", c_x), ("y", c_y)):
        for sign, tag in ((1, "p"), (-1, "n")):
            unit = (sign, 0.0, 0.0) if axis == "x" else (0.0, sign, 0.0)
            out.append({"name": f"damper_{axis}{tag}", "law": law, "damping": c,
                        "anchor": tuple(a * u for u in unit),
                        "fixed": tuple(far * u for u in unit)})
    return tuple(out)


#: The MR damper of ``mujoco-mr``: Spencer et al. (1997) Table 1 (bench/ps/linklaws.py) with
#: every force parameter scaled by 0.1 (a damper a tenth the size of their prototype: at 1 V
#: its Bouc-Wen yield force alpha z_max is 54 N and its c0 245 N s/m, so the 300 N pulse moves
#: the 550 kg box instead of the damper locking it), at a constant 1 V (assumed; the model holds
#: for 0-2.25 V), along x from the bench anchor (0.6, 0, 0) to a post 1 m further out.
_MR_DAMPER = {"name": "mr_x", "law": "mr_damper", "voltage": 1.0, "force_scale": 0.1,
              "anchor": (0.6, 0.0, 0.0), "fixed": (1.6, 0.0, 0.0)}

#: name -> (one-line description, overrides as {section: {field: value}}).
BUILTIN: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {
    "mujoco": (
        "reduced closed-form MPC (N = 1, n = 92, W = 0) on the MuJoCo hexapod plant, paper Sec. 5",
        {"run": {"plant": "mujoco"}, "cords": dict(_HYSTERETIC_CORDS),
         "transfer": {"delay_steps": _SERVO_DELAYS}, "controller": dict(_PAPER_REDUCED_FORM)},
    ),
    "mujoco-hydraulic": (
        "the mujoco scenario with servo-hydraulic legs (valves, oil columns, seal friction, "
        "three-variable controllers; bench/plants/hydraulics.py)",
        {
            "run": {"plant": "mujoco"},
            "hexapod": {"actuator": "hydraulic"},
            "cords": dict(_HYSTERETIC_CORDS),
            # Paper Table 4 lags (103, 97, 92, 84, 89, 90 steps) minus the lag of the hydraulic
            # plant without transport delay (legs + filter + one sample: 79 steps in every DOF,
            # measured by bench.analysis.identify; models/README.md).
            "transfer": {"delay_steps": (24, 18, 13, 5, 10, 11)},
            "controller": dict(_PAPER_REDUCED_FORM),
        },
    ),
    "mujoco-adaptive": (
        "the mujoco plant with the multi-rate adaptive regulation coordinator "
        "(controllers/regulation_adaptive.py), started from the configured delays",
        {
            "run": {"plant": "mujoco"},
            "cords": dict(_HYSTERETIC_CORDS),
            "transfer": {"delay_steps": _SERVO_DELAYS},
            # The initial TS model is the configured default (paper Table 4 delays as pure
            # delays, ts_lag = 0), not an identification of this plant: adaptation has work.
            "controller": {"kind": "regulation_adaptive"},
        },
    ),
    "mujoco-six-cords": (
        "the mujoco scenario with six cords on a hexagon (the paper's cord length and slope) "
        "up to O instead of the paper's four",
        {"run": {"plant": "mujoco"}, "cords": dict(_HYSTERETIC_CORDS),
         "specimen": {"links": ring_of_links(6)},
         "transfer": {"delay_steps": _SERVO_DELAYS}, "controller": dict(_PAPER_REDUCED_FORM)},
    ),
    "mujoco-three-cords": (
        "the mujoco scenario with three cords 120 degrees apart (the paper's cord length and "
        "slope) up to O",
        {"run": {"plant": "mujoco"}, "cords": dict(_HYSTERETIC_CORDS),
         "specimen": {"links": ring_of_links(3, phase=math.pi / 2)},
         "transfer": {"delay_steps": _SERVO_DELAYS}, "controller": dict(_PAPER_REDUCED_FORM)},
    ),
    "mujoco-damper": (
        "the paper's four linear cords plus four viscous dampers, a pair along x and a pair "
        "along y from the table to posts on the floor, c giving the true system's pendulum "
        "modes 20 % damping",
        {"run": {"plant": "mujoco"},
         "specimen": {"links": paper_cords() + damper_pairs(_DAMPER_C["x"], _DAMPER_C["y"])},
         "transfer": {"delay_steps": _SERVO_DELAYS}, "controller": dict(_PAPER_REDUCED_FORM)},
    ),
    "mujoco-mr": (
        "the paper's four linear cords plus one MR damper along x (Spencer et al. 1997, "
        "forces scaled by 0.1, constant 1 V)",
        {"run": {"plant": "mujoco"}, "specimen": {"links": paper_cords() + (_MR_DAMPER,)},
         "transfer": {"delay_steps": _SERVO_DELAYS}, "controller": dict(_PAPER_REDUCED_FORM)},
    ),
    "ideal": (
        "general MPC on the ideal plant (first-order-lag TS, linear cords), paper Sec. 4 vRTHT",
        {
            "run": {"plant": "ideal"},
            "sensors": {"enabled": False, "filter": False},
            # Paper Sec. 4.2: Q = 1e6 I; horizon and prediction step are not given (assumed
            # N = 5, n = 1). The velocity and increment weights are 0: with the literal
            # Q = 1e6 I and W = I the one-input-per-DOF lag model cannot match position and
            # velocity at once and J2 rises to 0.55 % (N = 1) and J1_z to -2 (see README).
            # delay_steps: the lag's time constant, tau = 45 ms = 92 control steps, is the
            # ideal TS's low-frequency delay (what a delay-compensating coordinator is told).
            "controller": {"backend": "daqp", "horizon": 5, "prediction_steps": 1,
                           "ts_model": "lag", "weight_velocity": 0.0, "weight_increment": 0.0,
                           "delay_steps": (92, 92, 92, 92, 92, 92)},
        },
    ),
    "twin": (
        "monolithic truth of the mujoco plant: the box hanging in MuJoCo from the same cords",
        {"run": {"plant": "twin"}, "cords": dict(_HYSTERETIC_CORDS)},
    ),
    "reference": (
        "monolithic nonlinear system (NS + linear-elastic cords) under the pulse load of eq. (5)",
        {"run": {"plant": "reference"}},
    ),
    "reference-linear": (
        "monolithic system linearized about q = 0 under the pulse load of eq. (5)",
        {"run": {"plant": "reference-linear"}},
    ),
}

DEFAULT_SCENARIO = "mujoco"
#: A scenario name given in a TOML file (it names the default output directory).
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")


def builtin_names() -> list[str]:
    return list(BUILTIN)


def _printable(key: str) -> str:
    """A key as it can be shown on one line of an error message (escaped if it must be)."""
    return key if key.isprintable() else repr(key)


def _merge(base: dict[str, dict[str, Any]], extra: dict[str, Any], origin: str) -> None:
    """Merge section tables of ``extra`` into ``base`` in place, rejecting unknown keys."""
    for section, table in extra.items():
        if section in ("base", "name", "description"):
            continue
        if section not in SECTIONS:
            raise ConfigError(_printable(section),
                              f"unknown section in {origin}; known: {', '.join(SECTIONS)}")
        if not isinstance(table, dict):
            raise ConfigError(section, f"must be a table of fields in {origin}, got {table!r:.60}")
        names = {f.name for f in dataclasses.fields(SECTIONS[section])}
        for name, value in table.items():
            if name not in names:
                raise ConfigError(_printable(f"{section}.{name}"),
                                  f"unknown field in {origin}; {section} has: {', '.join(sorted(names))}")
            base.setdefault(section, {})[name] = value


def build(name: str, description: str, tables: dict[str, dict[str, Any]]) -> Scenario:
    """Construct a validated Scenario from section tables."""
    sections = {key: cls(**tables.get(key, {})) for key, cls in SECTIONS.items()}
    return Scenario(name=name, description=description, **sections)


def _builtin_tables(name: str) -> tuple[str, dict[str, dict[str, Any]]]:
    description, overrides = BUILTIN[name]
    tables: dict[str, dict[str, Any]] = {}
    _merge(tables, overrides, f"built-in scenario {name!r}")
    return description, tables


def _file_tables(path: Path, seen: tuple[Path, ...] = ()) -> tuple[str, str, dict[str, dict[str, Any]]]:
    # A regular file of bounded size only (never /dev/zero or a FIFO), bench/limits.py.
    text = limits.read_text_file(path, "scenario" if len(seen) <= 1 else "base")
    data = loads_toml(text, path, "scenario" if len(seen) <= 1 else "base")
    for key in data:
        if key not in ("base", "name", "description") and key not in SECTIONS:
            raise ConfigError(_printable(key), f"unknown key in {path}; top level takes base, "
                                               f"name, description and the sections "
                                               f"{', '.join(SECTIONS)}")
    tables: dict[str, dict[str, Any]] = {}
    description = ""
    base = data.get("base")
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError("base", f"must be a scenario name or path in {path}, got {base!r:.60}")
        if base in BUILTIN:
            description, tables = _builtin_tables(base)
        else:
            base_path = (path.parent / base).resolve()
            if len(seen) > limits.MAX_BASE_DEPTH:
                raise ConfigError("base", f"the base chain is deeper than "
                                  f"{limits.MAX_BASE_DEPTH} files (at {path})")
            if base_path in seen:
                raise ConfigError("base", f"circular base chain through {base_path}")
            _, description, tables = _file_tables(base_path, seen + (base_path,))
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise ConfigError(key, f"must be a string in {path}, got {data[key]!r:.60}")
    name = data.get("name")
    if name is not None and not _NAME.fullmatch(name):
        # The name is the default output directory, runs/<name>.
        raise ConfigError("name", f"must be letters, digits, '.', '_' or '-' (not starting with "
                          f"'.'), at most 100 characters, in {path}; got {name!r}")
    _merge(tables, data, str(path))
    return data.get("name", path.stem), data.get("description", description), tables


def loads_toml(text: str, path: Path, key: str) -> dict[str, Any]:
    """Parsed TOML; ConfigError naming ``key`` for bad syntax or an integer too long to parse."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(key, f"{path} is not valid TOML: {exc}") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(key, f"{path}: {exc}".splitlines()[0]) from None


def parse_value(text: str, key: str = "--set") -> Any:
    """A ``--set`` value: TOML syntax, or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except ValueError:  # an integer of more than 4300 digits: Python refuses to parse it
        raise ConfigError(_failing_item(text, key), f"integer too large: at most "
                                                    f"{limits.MAX_INT_DIGITS} digits") from None


def _failing_item(text: str, key: str) -> str:
    """``key[i]`` for the item of a list value that cannot be parsed, else ``key``."""
    body = text.strip()
    if not (body.startswith("[") and body.endswith("]")):
        return key
    for i, item in enumerate(body[1:-1].split(",")):
        try:
            tomllib.loads(f"v = {item.strip() or 0}")
        except ValueError:
            return f"{key}[{i}]"
    return key


def parse_overrides(items: typing.Iterable[str]) -> dict[str, dict[str, Any]]:
    """``["ns.mass=600", ...]`` -> ``{"ns": {"mass": 600}}``; the key is checked later."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep:
            raise ConfigError(_printable(key or item),
                              "an override takes the form section.field=value")
        section, dot, name = key.partition(".")
        if not dot or not name or "." in name:
            raise ConfigError(_printable(key), "an override key takes the form section.field")
        out.setdefault(section, {})[name] = parse_value(value.strip(), _printable(key))
    return out


def load(name_or_path: str | None = None, overrides: typing.Iterable[str] = (),
         extra: dict[str, dict[str, Any]] | None = None) -> Scenario:
    """Resolve a built-in name or a TOML path, then apply ``--set`` strings and ``extra`` tables."""
    name_or_path = name_or_path or DEFAULT_SCENARIO
    if name_or_path in BUILTIN:
        name = name_or_path
        description, tables = _builtin_tables(name)
    else:
        path = Path(name_or_path)
        if path.suffix != ".toml" and not path.exists():
            raise ScenarioNotFound(name_or_path, builtin_names())
        name, description, tables = _file_tables(path.resolve(), (path.resolve(),))
    _merge(tables, parse_overrides(overrides), "--set")
    if extra:
        _merge(tables, extra, "overrides")
    return build(name, description, tables)


def replace(scenario: Scenario, tables: dict[str, dict[str, Any]]) -> Scenario:
    """A copy of ``scenario`` with some fields changed (validated like any other input)."""
    current = {key: dataclasses.asdict(getattr(scenario, key)) for key in SECTIONS}
    _merge(current, tables, "overrides")
    return build(scenario.name, scenario.description, current)


def from_dict(data: dict[str, Any]) -> Scenario:
    """Inverse of :meth:`Scenario.to_dict` (used to reload a run's metrics.json)."""
    tables = {key: value for key, value in data.items() if key in SECTIONS}
    checked: dict[str, dict[str, Any]] = {}
    _merge(checked, tables, "metrics.json")
    return build(data.get("name", "custom"), data.get("description", ""), checked)
