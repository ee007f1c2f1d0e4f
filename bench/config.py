"""Scenario configuration: frozen dataclasses, one per parameter group.

Every field carries its unit and the source of its default value (a paper equation or
table, or "assumed") in its metadata; `rtht run --set section.field=value` and TOML files
address fields by these names. Validation happens in ``__post_init__`` and raises
:class:`bench.errors.ConfigError` naming the key. Parsing of TOML and ``--set`` strings lives
in :mod:`bench.scenarios`, the one place that turns text into a :class:`Scenario`.

Angles are radians, lengths metres, forces newtons, times seconds.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench import limits, rig
from bench.errors import ConfigError
# The rig's one home (bench/rig.py): the control period and the DOFs' names, re-exported here
# for the modules that read the configuration.
from bench.rig import (CONTROL_RATE_HZ, CORD_LAWS, DOF_NAMES, DT, LINK_LAWS, MAX_LINKS,
                       MR_VOLTAGE_MAX, PLANTS, Specimen)

#: The paper's load cells, P1..P4 (the default specimen's; a scenario's own are
#: ``scenario.links.cell_names``).
CELL_NAMES = rig.PAPER_LINK_NAMES


#: Built-in coordinators (``controller.kind``): the one list of their names, with the line
#: ``rtht list`` gives each; bench/coordinators.py maps each to its builder.
COORDINATOR_KINDS: dict[str, str] = {
    "regulation": "the paper's regulation MPC, eq. (27) (controller.backend = osqp, daqp) or "
        "its closed form, eq. (46) (closed_form)",
    "naive": "no delay compensation: u_PS = q_NS, u_NS = -lam_PS (the lower bound)",
    "horiuchi": "polynomial extrapolation of q_NS over controller.delay_steps (Horiuchi et "
        "al. 1999, paper ref. [19])",
    "model_based": "the NS model predicts q_NS over controller.delay_steps, known load "
        "included (Carrion and Spencer 2007, paper ref. [21])",
    "tracking_mpc": "trajectory-tracking MPC of the table towards the predicted NS pose "
        "(Tsokanas et al., paper ref. [27])",
    "regulation_adaptive": "multi-rate regulation with a per-DOF delay + lag TS model and "
        "online delay and stiffness estimates (controllers/"
        "regulation_adaptive.py)",
    "ats": "adaptive time series: u_PS = a0 q_NS + a1 qd_NS + a2 qdd_NS per DOF, a0..a2 "
        "by moving-window least squares (Chae et al. 2013; OpenFresco ATS_setup.m)",
    "rls_fir": "RLS-FIR: an FIR of q_NS per DOF (controller.rls_taps), adapted online by "
        "recursive least squares (Quiroz, Galmez and Fermandois 2024; RoDeAC "
        "S3_Controller.m)",
}


def param(
    default: Any,
    *,
    unit: str,
    source: str,
    doc: str,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[str, ...] | None = None,
    length: int | None = None,
    max_length: int | None = None,
) -> Any:
    """A configuration field with its unit, source and admissible range."""
    meta = dict(unit=unit, source=source, doc=doc, gt=gt, ge=ge, lt=lt, le=le,
                choices=choices, length=length, max_length=max_length)
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed; use a tuple")
    return field(default=default, metadata=meta)


def _check_number(key: str, value: Any, want: type) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(key, f"must be a number, got {_short_repr(value)}")
    if isinstance(value, int):
        limits.check_int(key, value)  # before float(): huge integers overflow it
    if want is int:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(key, f"must be an integer, got {_short_repr(value)}")
            limits.check_float(key, value)
            value = int(value)
        return value
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(key, f"must be finite, got {_short_repr(value)}")
    return limits.check_float(key, value)


def _short_repr(value: Any) -> str:
    """``repr(value)``, cut to 60 characters (a hostile value may be megabytes long)."""
    try:
        text = repr(value)
    except ValueError:  # an integer of more than 4300 digits
        return "a huge integer"
    return text if len(text) <= 60 else text[:57] + "..."


def _check_range(key: str, value: float, meta: dict) -> None:
    if meta["gt"] is not None and not value > meta["gt"]:
        raise ConfigError(key, f"must be > {meta['gt']:g}, got {value:g}")
    if meta["ge"] is not None and not value >= meta["ge"]:
        raise ConfigError(key, f"must be >= {meta['ge']:g}, got {value:g}")
    if meta["lt"] is not None and not value < meta["lt"]:
        raise ConfigError(key, f"must be < {meta['lt']:g}, got {value:g}")
    if meta["le"] is not None and not value <= meta["le"]:
        raise ConfigError(key, f"must be <= {meta['le']:g}, got {value:g}")


def coerce(key: str, value: Any, annotation: Any, meta: dict) -> Any:
    """Check ``value`` against a field's type and range; return it in canonical form."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Union or origin is types.UnionType:
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return coerce(key, value, inner[0], meta)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"must be true or false, got {_short_repr(value)}")
        return value
    if annotation in (int, float):
        number = _check_number(key, value, annotation)
        _check_range(key, number, meta)
        return number
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"must be a string, got {_short_repr(value)}")
        if meta["choices"] is not None and value not in meta["choices"]:
            raise ConfigError(key, f"must be one of {', '.join(meta['choices'])}; got {_short_repr(value)}")
        return value
    if isinstance(annotation, type) and issubclass(annotation, Section):
        return annotation.from_table(key, value)
    if origin is tuple:
        if not isinstance(value, (tuple, list)):
            raise ConfigError(key, f"must be a list, got {_short_repr(value)}")
        if meta["length"] is not None and len(value) != meta["length"]:
            raise ConfigError(key, f"must have {meta['length']} entries, got {len(value)}")
        if meta.get("max_length") is not None and len(value) > meta["max_length"]:
            raise ConfigError(key, f"at most {meta['max_length']} entries, got {len(value)}")
        item = args[0]
        return tuple(coerce(f"{key}[{i}]", v, item, meta) for i, v in enumerate(value))
    raise TypeError(f"unsupported field type {annotation!r} for {key}")


class Section:
    """Base of every configuration group: validates fields against their metadata."""

    #: The TOML table / ``--set`` prefix of this group.
    KEY: typing.ClassVar[str] = ""

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            key = f"{self.KEY}.{f.name}"
            value = coerce(key, getattr(self, f.name), hints[f.name], f.metadata)
            object.__setattr__(self, f.name, value)
        self.check()

    def check(self) -> None:
        """Cross-field checks of a group; raise ConfigError naming the key."""

    @classmethod
    def from_table(cls, key: str, value: Any) -> "Section":
        """An instance from a TOML table (a dict) or an instance, its errors named under
        ``key`` (``specimen.links[2].law``)."""
        if isinstance(value, cls):
            return value
        if not isinstance(value, dict):
            raise ConfigError(key, f"must be a table of fields, got {_short_repr(value)}")
        names = {f.name for f in dataclasses.fields(cls)}
        for name in value:
            if name not in names:
                raise ConfigError(f"{key}.{name}", f"unknown field; a {cls.KEY} has: "
                                  f"{', '.join(sorted(names))}")
        try:
            return cls(**value)
        except ConfigError as exc:
            field_name = exc.key.rpartition(".")[2]
            message = str(exc).partition(": ")[2]
            raise ConfigError(f"{key}.{field_name}", message) from None

    @classmethod
    def describe(cls) -> list[tuple[str, str, str, str]]:
        """(key, unit, source, doc) of every field, for documentation and `rtht list`."""
        return [(f"{cls.KEY}.{f.name}", f.metadata["unit"], f.metadata["source"],
                 f.metadata["doc"]) for f in dataclasses.fields(cls)]


@dataclass(frozen=True)
class NSConfig(Section):
    """Numerical substructure: the 6-DOF rigid box, paper eqs (1)-(5), App. A."""

    KEY = "ns"
    mass: float = param(550.0, unit="kg", source="paper eq. (5)", doc="mass m of the box", gt=0)
    gravity: float = param(9.81, unit="m/s^2", source="paper eq. (5)", doc="gravitational acceleration g", ge=0)
    damping_translational: float = param(300.0, unit="N/(m/s)", source="paper eq. (5)",
                                         doc="added translational damping c_t", ge=0)
    damping_rotational: float = param(30.0, unit="N m/(rad/s)", source="paper eq. (5)",
                                      doc="added rotational damping c_r", ge=0)
    yaw_stiffness: float = param(800.0, unit="N m/rad", source="paper eq. (5)",
                                 doc="added yaw stiffness k_psi", ge=0)
    width: float = param(1.0, unit="m", source="load-cell layout 1000 x 1100 mm, paper Sec. 2.2",
                         doc="box extent w along a_x (P1..P4 spacing in x)", gt=0)
    depth: float = param(1.1, unit="m", source="load-cell layout 1000 x 1100 mm, paper Sec. 2.2",
                         doc="box extent b along a_y (P1..P4 spacing in y)", gt=0)
    height: float = param(0.5, unit="m", source="assumed", doc="box extent h along a_z", gt=0)
    support_height: float = param(0.91, unit="m", source="support 910 mm above the table, paper Sec. 2.2",
                                  doc="height l of the cord support point O above the top face", gt=0)
    load_x: float = param(300.0, unit="N", source="paper eq. (5)", doc="amplitude of f_x(t)")
    load_y: float = param(150.0, unit="N", source="paper eq. (5)", doc="amplitude of f_y(t)")
    pulse_center: float = param(2.0, unit="s", source="paper eq. (5)", doc="centre of the pulse "
                                "Gamma(t) (within +-3600 s, the longest run: t - centre must stay "
                                "representable next to t)", ge=-3600.0, le=3600.0)
    pulse_width: float = param(0.25, unit="s", source="assumed",
                               doc="standard deviation of the Gaussian pulse Gamma(t) (at least "
                                   "one control step: a narrower pulse falls between the "
                                   "samples and (t - centre) / width overflows)", ge=DT)
    integrator: str = param("rk2", unit="-", source="paper eqs (33)-(34)",
                            doc="fixed-step NS integrator", choices=("rk2", "rk4"))
    load_kind: str = param("pulse", unit="-", source="paper eq. (5) (pulse); assumed (others)",
                           doc="external load f(t) at C (bench/ns/loads.py): the Gaussian pulse, a "
                               "multi-sine, band-limited random, a train of pulses or a file",
                           choices=("pulse", "multisine", "random", "pulse_train", "file"))
    load_frequencies: tuple[float, ...] = param((0.45, 1.1, 2.2), unit="Hz",
                                                source="assumed (near the modes 0.44-2.2 Hz)",
                                                doc="multisine: frequencies of the sines", gt=0)
    load_band: tuple[float, ...] = param((0.2, 3.0), unit="Hz",
                                         source="assumed (covers the modes 0.44-2.2 Hz)",
                                         doc="random: [f_low, f_high] of the band-limited load",
                                         ge=0, length=2)
    load_seed: int = param(-1, unit="-", source="assumed",
                           doc="random: seed of the load (-1: run.seed)", ge=-1)
    load_ramp: float = param(1.0, unit="s", source="assumed",
                             doc="multisine, random: half-cosine fade-in from t = 0", ge=0)
    load_period: float = param(2.0, unit="s", source="assumed",
                               doc="pulse_train: time between pulse centres", gt=0)
    load_count: int = param(4, unit="-", source="assumed", doc="pulse_train: number of pulses",
                            ge=1)
    load_file: str = param("", unit="-", source="user",
                           doc="file: CSV (t, f_x, f_y) or npz (t (T,), force (T, 2)); s, N")

    def check(self) -> None:
        if self.load_band[0] >= self.load_band[1]:
            raise ConfigError("ns.load_band", f"f_low must be below f_high, got "
                              f"{self.load_band[0]:g} >= {self.load_band[1]:g}")
        nyquist = CONTROL_RATE_HZ  # of the DT/2 load table (bench/ns/loads.py)
        for key, values in (("ns.load_band", self.load_band),
                            ("ns.load_frequencies", self.load_frequencies)):
            if max(values, default=0.0) >= nyquist:
                raise ConfigError(key, f"must be below {nyquist} Hz (the load table's Nyquist "
                                  f"frequency), got {max(values):g}")
        if not self.load_frequencies:
            raise ConfigError("ns.load_frequencies", "needs at least one frequency")
        if self.load_kind == "file" and not self.load_file:
            raise ConfigError("ns.load_file", "is required when ns.load_kind = \"file\"")


@dataclass(frozen=True)
class CordsConfig(Section):
    """The plant's bungee cords (the physical substructure)."""

    KEY = "cords"
    stiffness: float = param(1.0e4, unit="N/m", source="assumed (modes 0.44-2.4 Hz)",
                             doc="axial stiffness k of one cord", gt=0)
    pretension: float | None = param(None, unit="N", source="paper eq. (8): m g l0 / (4 l)",
                                     doc="pretension f0 of one cord; empty = balance gravity at q = 0",
                                     gt=0)
    law: str = param("linear", unit="-", source="assumed",
                     doc="cord force law of the plant's links (a damper law is a link's own, "
                         "specimen.links[i].law)",
                     choices=CORD_LAWS)
    damping: float = param(0.0, unit="N/(m/s)", source="assumed",
                           doc="axial viscous damping of one cord (tension_only, hysteretic)", ge=0)
    hysteresis: float = param(0.3, unit="-", source="assumed",
                              doc="share of the stiffness carried by the hysteretic (Bouc-Wen) branch",
                              ge=0, le=1)
    yield_elongation: float = param(0.004, unit="m", source="assumed",
                                    doc="Bouc-Wen characteristic elongation of the hysteretic branch", gt=0)


_T1 = "empty = Spencer et al. 1997, Table 1"


def _mr(unit: str, table: str, doc: str, **limits_) -> Any:
    """An MR damper field of a link (empty = Spencer et al.'s Table 1 value, bench/ps/linklaws.py
    MRDamper; the force fields are multiplied by force_scale)."""
    return param(None, unit=unit, source=f"{_T1}: {table}", doc=doc, **limits_)


@dataclass(frozen=True)
class LinkConfig(Section):
    """One link of the specimen (bench/rig.py): a load cell on the test bench, the link from it
    to a fixed anchor, and the link's law.

    A cord link (``linear``, ``tension_only``, ``hysteretic``, ``kelvin_voigt``) takes the cord
    fields; one left empty takes the ``cords`` value (``cords.*`` sets every cord link that
    does not set its own). A damper link (``viscous``, ``mr_damper``, bench/ps/linklaws.py)
    takes only its law's fields (a ``viscous`` link's ``damping`` is its c); one left empty
    takes the law's default there. A field of another law is refused, naming it. Ranges are
    those of bench/ps/linklaws.py (tests/test_dampers.py holds the two to one another)."""

    KEY = "link"
    name: str = param("", unit="-", source="user", doc="the link's and its load cell's name "
                      "(letters, digits, '_', '-')")
    anchor: tuple[float, ...] = param((0.0, 0.0, 0.0), unit="m", source="user",
                                      doc="bench anchor (the load cell) in the table frame: "
                                          "origin at the table-surface centre, z up", length=3)
    fixed: tuple[float, ...] | None = param(None, unit="m", source="user",
                                            doc="fixed anchor in the table frame at the neutral "
                                                "pose; empty = the support point O, "
                                                "ns.support_height above the surface; the "
                                                "floor is at z = -hexapod.surface_height",
                                            length=3)
    law: str | None = param(None, unit="-", source="user",
                            doc="the link's law; empty = cords.law", choices=LINK_LAWS)
    stiffness: float | None = param(None, unit="N/m", source="user",
                                    doc="cord links: axial stiffness; empty = cords.stiffness",
                                    gt=0)
    pretension: float | None = param(None, unit="N", source="user",
                                     doc="cord links: tension at q = 0; empty = "
                                         "cords.pretension, else the share that holds the box "
                                         "at rest at q = 0 (a damper's is 0)", gt=0)
    damping: float | None = param(None, unit="N/(m/s) (viscous: N (s/m)^alpha)", source="user",
                                  doc="cord links: axial viscous damping, empty = "
                                      "cords.damping; viscous: the damper's c, empty = 150 "
                                      "(bench/ps/linklaws.py, assumed)", ge=0)
    hysteresis: float | None = param(None, unit="-", source="user",
                                     doc="cord links: Bouc-Wen share of the stiffness; empty = "
                                         "cords.hysteresis", ge=0, le=1)
    yield_elongation: float | None = param(None, unit="m", source="user",
                                           doc="cord links: Bouc-Wen characteristic "
                                               "elongation; empty = cords.yield_elongation",
                                           gt=0)
    tension_only: bool | None = param(None, unit="-", source="empty = false (assumed)",
                                      doc="kelvin_voigt: true = never pushes (a slack cord)")
    alpha: float | None = param(None, unit="-", source="empty = 1, linear (assumed; fluid "
                                "viscous dampers 0.3-1, Constantinou and Symans 1992)",
                                doc="viscous: velocity exponent of T = c |v|^alpha sign(v)",
                                gt=0, le=2)
    v_lin: float | None = param(None, unit="m/s", source="empty = 1e-3 (assumed)",
                                doc="viscous: speed below which the native damping is the "
                                    "tangent at v_lin (the split only)", gt=0)
    c0a: float | None = _mr("N s/m", "21.0 N s/cm", "mr_damper: viscous damping at large "
                            "velocity, at 0 V", ge=0)
    c0b: float | None = _mr("N s/(m V)", "3.50 N s/(cm V)", "mr_damper: its increase per volt",
                            ge=0)
    k0: float | None = _mr("N/m", "46.9 N/cm", "mr_damper: stiffness at large velocity", ge=0)
    c1a: float | None = _mr("N s/m", "283 N s/cm", "mr_damper: viscous damping for force "
                            "roll-off at low velocity, at 0 V", gt=0)
    c1b: float | None = _mr("N s/(m V)", "2.95 N s/(cm V)", "mr_damper: its increase per volt",
                            ge=0)
    k1: float | None = _mr("N/m", "5.00 N/cm", "mr_damper: accumulator stiffness", ge=0)
    x0: float | None = _mr("m", "14.3 cm", "mr_damper: initial displacement of the "
                           "accumulator spring k1 (the link is installed where k1 is "
                           "unstrained, bench/ps/cordlaw.py)")
    alpha_a: float | None = _mr("N/m", "140 N/cm", "mr_damper: Bouc-Wen force gain at 0 V",
                                ge=0)
    alpha_b: float | None = _mr("N/(m V)", "695 N/(cm V)", "mr_damper: its increase per volt",
                                ge=0)
    gamma: float | None = _mr("1/m^n", "363 cm^-2 (n = 2)", "mr_damper: Bouc-Wen shape "
                              "parameter on |r|", gt=0)
    beta: float | None = _mr("1/m^n", "363 cm^-2 (n = 2)", "mr_damper: Bouc-Wen shape "
                             "parameter on r; |beta| <= gamma")
    A: float | None = _mr("-", "301", "mr_damper: Bouc-Wen gain", gt=0)
    n: float | None = _mr("-", "2", "mr_damper: Bouc-Wen exponent", ge=1, le=10)
    eta: float | None = _mr("1/s", "190 s^-1", "mr_damper: rate of the voltage's first-order "
                            "filter", gt=0)
    voltage: float | None = param(None, unit="V", source="empty = 0, passive-off (assumed; "
                                  "the model holds for 0-2.25 V, Spencer et al. 1997)",
                                  doc="mr_damper: command voltage from t = 0", ge=0,
                                  le=MR_VOLTAGE_MAX)
    voltage_schedule: tuple[tuple[float, ...], ...] | None = param(
        None, unit="(s, V)", source="user",
        doc="mr_damper: switches [t_j, v_j]: the command becomes v_j at t_j (times > 0 "
            "increasing, voltages in 0-2.25 V)")
    force_scale: float | None = param(None, unit="-", source="empty = 1 (assumed)",
                                      doc="mr_damper: factor on the force parameters c0a, c0b, "
                                          "c1a, c1b, k0, k1, alpha_a, alpha_b", gt=0)

    @classmethod
    def from_table(cls, key: str, value: Any) -> "Section":
        """As :meth:`Section.from_table`, the link's name (when it has one) in every error."""
        try:
            return super().from_table(key, value)
        except ConfigError as exc:
            name = value.get("name") if isinstance(value, dict) else None
            if not isinstance(name, str) or not name:
                raise
            message = str(exc).partition(": ")[2]
            raise ConfigError(exc.key, f"{message} (link {name[:40]!r})") from None


@dataclass(frozen=True)
class SpecimenConfig(Section):
    """The specimen: its links (bench/rig.py). Empty: the paper's four cords P1..P4 at the
    corners of the ns.width x ns.depth load-cell rectangle, up to the support point O, with the
    ``cords`` section's law and parameters (paper Sec. 2.2, eqs (A.3)-(A.4))."""

    KEY = "specimen"
    links: tuple[LinkConfig, ...] = param((), unit="-", source="paper Sec. 2.2 (empty: the "
                                          "paper's four cords)",
                                          doc="the links, [[specimen.links]] tables of name, "
                                              "anchor, fixed, law and the law's parameters",
                                          max_length=MAX_LINKS)


@dataclass(frozen=True)
class TransferConfig(Section):
    """Transfer system: the actuators that move the table."""

    KEY = "transfer"
    tau: float = param(0.045, unit="s", source="assumed (about the identified delay, paper Table 4)",
                       doc="time constant of the ideal plant's first-order lag, eq. (28)", gt=0)
    delay_steps: tuple[int, ...] = param((0, 0, 0, 0, 0, 0), unit="control steps", source="calibrated so "
                                         "that identification gives paper Table 4",
                                         doc="per-DOF transport delay of the mujoco plant", ge=0,
                                         length=6)
    # Nonlinearities of the command path of the mujoco plant (bench/plants/nonlinearities.py),
    # for either hexapod.actuator; the defaults leave the plant as it is.
    delay_jitter: int = param(0, unit="control steps", source="assumed (0: off)",
                              doc="seeded jitter of the transport delay: each control step all "
                                  "DOFs' delays change by a uniform whole number in "
                                  "[-delay_jitter, +delay_jitter]", ge=0, le=64)
    delay_drift: float = param(0.0, unit="control steps", source="assumed (0: off)",
                               doc="amplitude of a slow sinusoidal drift of the transport delay "
                                   "(rounded to whole steps)", ge=0, le=256)
    delay_drift_period: float = param(10.0, unit="s", source="assumed",
                                      doc="period of the delay drift", gt=0)
    dead_band: float = param(0.0, unit="m", source="assumed (0: off)",
                             doc="dead zone of each leg setpoint about the neutral length: "
                                 "|e| <= dead_band gives 0, beyond it e - dead_band sign(e)",
                             ge=0, le=0.01)
    backlash: float = param(0.0, unit="m", source="assumed (0: off)",
                            doc="half-width of the play between each leg setpoint and the leg: "
                                "the leg follows only once the setpoint has moved this far back",
                            ge=0, le=0.01)
    rate_limit: float | None = param(None, unit="m/s", source="assumed (empty: off)",
                                     doc="largest rate of change of each leg setpoint", gt=0)


@dataclass(frozen=True)
class HexapodConfig(Section):
    """The six-actuator hexapod table of the mujoco plant (MTS 353.20-like; numbers assumed).

    Geometry of a Stewart platform: base joints (universal) on a circle of ``base_radius`` at
    ``base_joint_height`` above the floor, platform joints (spherical) on a circle of
    ``platform_radius`` at ``platform_joint_height``; joints come in three pairs spread by
    ``base_spread`` / ``platform_spread`` about directions 120 degrees apart, the platform
    pairs turned by 60 degrees against the base pairs. The table surface (the plane of the
    load cells' cord anchors, P1..P4) is ``surface_height`` above the floor.
    """

    KEY = "hexapod"
    base_radius: float = param(1.25, unit="m", source="assumed (MTS 353.20-like footprint)",
                               doc="radius of the circle of base (universal) joints", gt=0)
    platform_radius: float = param(0.85, unit="m", source="assumed",
                                   doc="radius of the circle of platform (spherical) joints", gt=0)
    base_spread: float = param(0.35, unit="rad", source="assumed",
                               doc="angle between the two base joints of a pair", gt=0, lt=2.0)
    platform_spread: float = param(0.35, unit="rad", source="assumed",
                                   doc="angle between the two platform joints of a pair", gt=0, lt=2.0)
    base_joint_height: float = param(0.25, unit="m", source="assumed",
                                     doc="height of the base joint centres above the floor", gt=0)
    platform_joint_height: float = param(1.25, unit="m", source="assumed",
                                         doc="height of the platform joint centres above the floor at "
                                             "the neutral pose", gt=0)
    surface_height: float = param(1.45, unit="m", source="assumed",
                                  doc="height of the table surface above the floor at the neutral pose",
                                  gt=0)
    stroke: float = param(0.125, unit="m", source="assumed (MTS 353.20-like, +-125 mm)",
                          doc="leg stroke about the neutral length, each way", gt=0)
    table_mass: float = param(900.0, unit="kg", source="assumed",
                              doc="moving mass of the table plate and the test bench on it", gt=0)
    cylinder_mass: float = param(60.0, unit="kg", source="assumed",
                                 doc="mass of one leg's cylinder (swings on the base joint)", gt=0)
    rod_mass: float = param(25.0, unit="kg", source="assumed",
                            doc="moving mass of one leg's piston rod", gt=0)
    load_cell_mass: float = param(0.1, unit="kg", source="assumed",
                                  doc="live mass of a load cell above its sensing element (tared)", gt=0)
    servo_frequency: float = param(20.0, unit="Hz", source="assumed",
                                   doc="natural frequency of the leg position loop (sets kp)", gt=0)
    servo_damping: float = param(1.0, unit="-", source="assumed (critically damped: no tracking overshoot)",
                                 doc="damping ratio of the leg position loop (sets kv)", gt=0)
    servo_integral: float = param(0.2, unit="1/s", source="assumed (slow: a 4 /s integrator makes the "
                                  "table overshoot its command by 2-10 % at 0.45-2.2 Hz)",
                                  doc="integral rate of the leg position loop, ki = kp * servo_integral",
                                  ge=0)
    timestep: float = param(DT, unit="s", source="assumed (one physics step per control step: loop gap "
                                                  "< 5 um, the cost budget of docs/design.md §5)",
                            doc="physics timestep; must divide the control period DT (at most "
                                "64 physics steps per control step: the cost budget)",
                            ge=DT / 64)
    pose_from: str = param("legs", unit="-", source="assumed (the table controller measures its legs)",
                           doc="the measured table pose: forward kinematics of the leg lengths, or "
                               "the plate's own pose", choices=("legs", "plate"))
    loop_timeconst: float = param(2.0, unit="physics steps", source="docs/design.md §6 (solref about 2 dt)",
                                  doc="solref time constant of the loop-closure connects, in timesteps",
                                  ge=2.0)
    actuator: str = param("servo", unit="-", source="assumed (servo: the PID position servos of "
                                                    "the default plant)",
                          doc="leg actuators: PID position servos, or servo-hydraulic cylinders "
                              "(the hydraulic section, bench/plants/hydraulics.py)",
                          choices=("servo", "hydraulic"))

    @property
    def substeps(self) -> int:
        """Physics steps per control step (DT / timestep, an integer)."""
        return round(DT / self.timestep)

    def check(self) -> None:
        ratio = DT / self.timestep
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ConfigError("hexapod.timestep", f"must divide the control period DT = 1/"
                              f"{CONTROL_RATE_HZ} s an integer number of times, got {self.timestep:g} s "
                              f"(DT/timestep = {ratio:g})")
        if not self.base_joint_height < self.platform_joint_height < self.surface_height:
            raise ConfigError("hexapod.platform_joint_height",
                              "must lie between hexapod.base_joint_height and hexapod.surface_height")


#: Merritt, H. E., Hydraulic Control Systems, Wiley 1967, Sec. 2.8: an effective bulk modulus of
#: 100 000 psi for design (oil with entrained air, hoses and cylinder walls), in Pa.
MERRITT_BULK_MODULUS = 100_000 * 6894.757


@dataclass(frozen=True)
class HydraulicConfig(Section):
    """Servo-hydraulic legs of the mujoco plant (``hexapod.actuator = "hydraulic"``), sized like
    an MTS 353.20-class table: each leg a double-ended cylinder fed by a servo-valve, under a
    table controller on the leg length (bench/plants/hydraulics.py has the equations).

    The valve opening is the spool position normalized to its full stroke (1 = fully open);
    ``valve_rated_flow`` flows at full opening across ``valve_rated_drop`` (both lands).
    """

    KEY = "hydraulic"
    area: float = param(1.6e-3, unit="m^2", source="assumed (MTS 353.20-class leg: 33 kN at "
                                                   "21 MPa)",
                        doc="piston area A of each side of the double-ended cylinder", gt=0)
    dead_volume: float = param(2.0e-4, unit="m^3", source="assumed (manifold, hoses, end "
                                                          "clearance)",
                               doc="oil volume of one chamber beyond the swept volume; a chamber "
                                   "holds dead_volume + A (stroke +- x)", gt=0)
    bulk_modulus: float = param(MERRITT_BULK_MODULUS, unit="Pa",
                                source="Merritt 1967, Sec. 2.8 (100 000 psi effective, design value)",
                                doc="effective bulk modulus beta of the oil column", gt=0)
    supply_pressure: float = param(21.0e6, unit="Pa", source="assumed (3000 psi, the usual "
                                                             "industrial supply)",
                                   doc="supply pressure P_s", gt=0)
    return_pressure: float = param(0.3e6, unit="Pa", source="assumed",
                                   doc="return pressure P_r", ge=0)
    valve_rated_flow: float = param(3.7e-4, unit="m^3/s", source="assumed (22 l/min: a no-load "
                                                                 "leg speed of 0.40 m/s)",
                                    doc="flow of the fully open valve at valve_rated_drop", gt=0)
    valve_rated_drop: float = param(6.9e6, unit="Pa", source="assumed (1000 psi, the usual "
                                                             "servo-valve rating)",
                                    doc="pressure drop across both lands at which valve_rated_flow "
                                        "is rated", gt=0)
    valve_order: int = param(2, unit="-", source="assumed",
                             doc="spool dynamics: 1 first-order lag, 2 second-order", ge=1, le=2)
    valve_frequency: float = param(80.0, unit="Hz", source="assumed (two-stage servo-valve)",
                                   doc="spool bandwidth: natural frequency (order 2) or corner "
                                       "frequency (order 1)", gt=0)
    valve_damping: float = param(0.7, unit="-", source="assumed",
                                 doc="damping ratio of the second-order spool", gt=0)
    spool_limit: float = param(1.0, unit="-", source="assumed (the spool's end stops)",
                               doc="largest valve opening (share of full opening)", gt=0, le=1)
    leakage: float = param(2.0e-12, unit="m^3/(s Pa)", source="assumed",
                           doc="internal leakage coefficient across the piston", ge=0)
    friction_coulomb: float = param(150.0, unit="N", source="assumed (about 0.5 % of P_s A)",
                                    doc="Coulomb seal friction F_c", ge=0)
    friction_static: float = param(250.0, unit="N", source="assumed",
                                   doc="breakaway (static) seal friction F_s, >= F_c", ge=0)
    stribeck_velocity: float = param(0.01, unit="m/s", source="assumed",
                                     doc="Stribeck velocity v_s", gt=0)
    friction_viscous: float = param(2000.0, unit="N/(m/s)", source="assumed",
                                    doc="viscous seal friction sigma", ge=0)
    friction_smoothing: float = param(0.002, unit="m/s", source="assumed (numerical: stable "
                                                               "with an explicit force at DT)",
                                      doc="velocity scale of the tanh that regularizes the "
                                          "friction sign at rest", gt=0)
    controller: str = param("tvc", unit="-", source="assumed",
                            doc="table controller on the leg length: three-variable (tvc) or pid "
                                "(without acceleration feedback a pid needs gain_displacement "
                                "below about 90 /m: the oil column's damping limits it)",
                            choices=("tvc", "pid"))
    gain_displacement: float = param(150.0, unit="1/m", source="assumed (position loop gain "
                                                               "150 x 0.40 m/s = 60 /s)",
                                     doc="valve opening per metre of leg-length error", ge=0)
    gain_velocity: float = param(0.0, unit="s/m", source="assumed",
                                 doc="tvc: valve opening per m/s of leg velocity fed back", ge=0)
    gain_acceleration: float = param(0.018, unit="s^2/m", source="assumed (damps the "
                                                                  "oil-column modes: +6 dB at "
                                                                  "13 Hz in x)",
                                     doc="tvc: valve opening per m/s^2 of leg acceleration fed "
                                         "back", ge=0)
    feedforward_velocity: float = param(0.0, unit="s/m", source="assumed (0: feedback only)",
                                        doc="tvc: valve opening per m/s of setpoint velocity",
                                        ge=0)
    feedforward_acceleration: float = param(0.0, unit="s^2/m", source="assumed (0: feedback "
                                                                      "only)",
                                            doc="tvc: valve opening per m/s^2 of setpoint "
                                                "acceleration", ge=0)
    pid_integral: float = param(0.5, unit="1/s", source="assumed",
                                doc="pid: integral rate, Ki = gain_displacement * pid_integral",
                                ge=0)
    pid_derivative: float = param(0.002, unit="s", source="assumed",
                                  doc="pid: derivative time, Kd = gain_displacement * "
                                      "pid_derivative (on the error rate)", ge=0)
    substeps: int = param(8, unit="-", source="assumed (the spool and chamber pressures are "
                                              "stiffer than the mechanics)",
                          doc="integration steps of the valve and chambers per physics step",
                          ge=1, le=256)

    def check(self) -> None:
        if self.return_pressure >= self.supply_pressure:
            raise ConfigError("hydraulic.return_pressure", f"must be below "
                              f"hydraulic.supply_pressure ({self.supply_pressure:g} Pa), got "
                              f"{self.return_pressure:g}")
        if self.friction_static < self.friction_coulomb:
            raise ConfigError("hydraulic.friction_static", f"must be at least "
                              f"hydraulic.friction_coulomb ({self.friction_coulomb:g} N), got "
                              f"{self.friction_static:g}")


@dataclass(frozen=True)
class SensorsConfig(Section):
    """Load cells, pose measurement and the conditioning filter (paper Sec. 5.1)."""

    KEY = "sensors"
    enabled: bool = param(True, unit="-", source="assumed", doc="add noise, hum and quantization")
    force_noise: float = param(2.0, unit="N", source="assumed", doc="white-noise std of a load cell", ge=0)
    hum_amplitude: float = param(5.0, unit="N", source="assumed", doc="50 Hz mains hum amplitude on a load cell",
                                 ge=0)
    hum_frequency: float = param(50.0, unit="Hz", source="paper Sec. 5.1", doc="mains frequency", gt=0)
    force_resolution: float = param(0.1, unit="N", source="assumed", doc="load-cell quantization step", ge=0)
    pose_noise: float = param(2.0e-5, unit="m or rad", source="assumed",
                              doc="white-noise std of the measured table pose", ge=0)
    filter: bool = param(True, unit="-", source="paper Sec. 5.1", doc="apply the Chebyshev II conditioning filter")
    filter_pass: float = param(20.0, unit="Hz", source="paper Sec. 5.1", doc="filter passband edge "
                               "(>= 0.01 Hz: below it the filter design is singular)", ge=0.01)
    filter_stop: float = param(30.0, unit="Hz", source="paper Sec. 5.1", doc="filter stopband edge", gt=0)
    filter_ripple: float = param(1.0, unit="dB", source="assumed", doc="max passband loss (<= 10 "
                                 "dB: more is no longer a passband)", gt=0, le=10)
    filter_attenuation: float = param(40.0, unit="dB", source="assumed", doc="min stopband "
                                      "attenuation (<= 150 dB: below float64's precision "
                                      "beyond)", gt=0, le=150)

    def check(self) -> None:
        if self.filter_stop <= self.filter_pass:
            raise ConfigError("sensors.filter_stop", f"must exceed sensors.filter_pass "
                              f"({self.filter_pass:g} Hz), got {self.filter_stop:g}")
        if self.filter_stop >= CONTROL_RATE_HZ / 2:
            raise ConfigError("sensors.filter_stop", f"must be below the Nyquist frequency "
                              f"{CONTROL_RATE_HZ / 2:g} Hz, got {self.filter_stop:g}")
        if self.filter_attenuation <= self.filter_ripple:
            raise ConfigError("sensors.filter_attenuation", f"must exceed sensors.filter_ripple "
                              f"({self.filter_ripple:g} dB), got {self.filter_attenuation:g}")
        order = limits.chebyshev_order(self.filter_pass, self.filter_stop, self.filter_ripple,
                                       self.filter_attenuation, CONTROL_RATE_HZ)
        if self.filter and order > limits.MAX_FILTER_ORDER:
            raise ConfigError("sensors.filter_attenuation", f"the filter specification needs "
                              f"order {order:.3g} > {limits.MAX_FILTER_ORDER} (bench/limits.py); "
                              "widen the transition band or relax the attenuation")


@dataclass(frozen=True)
class ControllerConfig(Section):
    """The coordinator: by default the paper's regulation MPC (Sec. 3) and its reduced closed
    form (Sec. 5.2); ``kind`` chooses another (bench/coordinators.py)."""

    KEY = "controller"
    kind: str = param("regulation", unit="-", source="paper Sec. 3 (regulation MPC)",
                      doc="the coordinator: a built-in kind (rtht list) or a plug-in "
                          "'package.module:Class' / 'path/to/file.py:Class'")
    backend: str = param("closed_form", unit="-", source="paper eq. (46) / eq. (27)",
                         doc="closed_form (unconstrained, eq. 46) or a QP solver for eq. (27)",
                         choices=("closed_form", "osqp", "daqp"))
    horizon: int = param(1, unit="prediction steps", source="paper Sec. 5.2 (N = 1)",
                         doc="prediction horizon N", ge=1, le=200)
    prediction_steps: int = param(92, unit="control steps", source="paper Sec. 5.1 (n = 92)",
                                  doc="prediction step n, dt_pred = n dt", ge=1)
    ts_model: str = param("delay", unit="-", source="paper Sec. 5.1 / eq. (29)",
                          doc="transfer-system prediction model: n-step delay or first-order lag",
                          choices=("delay", "lag"))
    tau_model: float = param(0.045, unit="s", source="assumed (equal to transfer.tau)",
                             doc="time constant of the lag model (ts_model = lag)", gt=0)
    stiffness_scale: float = param(1.0, unit="-", source="paper Table 3",
                                   doc="k_model / k_plant of the predictive PS model", gt=0)
    weight_state: float = param(1.0e6, unit="-", source="paper Sec. 4.2",
                                doc="Q = weight_state I on the residuals of eq. (19)", gt=0)
    weight_velocity: float = param(1.0, unit="-", source="assumed",
                                   doc="extra factor on the velocity entries of Q", ge=0)
    weight_force: float = param(1.0, unit="-", source="assumed",
                                doc="extra factor on the force entries of Q", ge=0)
    weight_increment: float = param(0.0, unit="-", source="paper Sec. 5.2 (W = 0)",
                                    doc="W = weight_increment I on input increments", ge=0)
    bound_displacement: float = param(0.2, unit="m", source="assumed",
                                      doc="|u_PS| bound of the translational commands", gt=0)
    bound_rotation: float = param(0.35, unit="rad", source="assumed",
                                  doc="|u_PS| bound of the rotational commands", gt=0)
    bound_force: float = param(2.0e4, unit="N", source="assumed", doc="|u_NS| bound", gt=0)
    delay_steps: tuple[int, ...] = param((103, 97, 92, 84, 89, 90), unit="control steps",
                                         source="paper Table 4",
                                         doc="per-DOF lag from command to measured pose that "
                                             "the coordinator is told (RunInfo.delay_steps)",
                                         ge=0, le=4096, length=6)
    horiuchi_order: int = param(3, unit="-", source="Horiuchi et al. 1999, paper ref. [19] "
                                "(third-order polynomial)",
                                doc="order p of the extrapolating polynomial (kind horiuchi)",
                                ge=0, le=6)
    horiuchi_sample_spacing: int = param(31, unit="control steps",
                                         source="assumed (the fit spans 3 x 31 = 93 steps, "
                                                "about the mean delay of paper Table 4)",
                                         doc="steps between the NS poses the polynomial is "
                                             "fitted to (kind horiuchi)", ge=1, le=1024)
    model_based_known_load: bool = param(True, unit="-", source="Carrion and Spencer 2007, "
                                         "paper ref. [21] (excitation in the prediction)",
                                         doc="predict with the known future external load; "
                                             "false holds it (kind model_based)")
    tracking_mpc_horizon: int = param(5, unit="prediction steps", source="assumed",
                                      doc="horizon N of the tracking MPC (kind tracking_mpc)",
                                      ge=1, le=50)
    tracking_mpc_weight_increment: float = param(0.01, unit="-", source="assumed",
                                                 doc="R on command increments, Q = I on the "
                                                     "pose error (kind tracking_mpc)", ge=0)
    ts_lag: tuple[float, ...] = param((0.0,) * 6, unit="s", source="assumed (pure delay)",
                                      doc="regulation_adaptive: per-DOF first-order lag of the "
                                          "TS model after the delay (0 = pure delay)",
                                      ge=0, le=1, length=6)
    ts_model_file: str = param("", unit="-", source="assumed",
                               doc="regulation_adaptive: a ts_model.json of rtht identify "
                                   "(per-DOF delay and lag); empty = delay_steps, ts_lag")
    adapt: bool = param(True, unit="-", source="assumed",
                        doc="regulation_adaptive: estimate delays and cord stiffness online "
                            "(false = frozen at the initial model)")
    adapt_start: float = param(0.5, unit="s", source="assumed",
                               doc="regulation_adaptive: time before the estimates move", ge=0)
    adapt_memory: float = param(1.0, unit="s", source="assumed",
                                doc="regulation_adaptive: forgetting time of the estimates",
                                gt=0, le=100)
    adapt_delay_range: int = param(40, unit="control steps", source="assumed",
                                   doc="regulation_adaptive: delays searched either side of "
                                       "the initial model", ge=1, le=400)
    adapt_delay_rate: float = param(20.0, unit="control steps/s", source="assumed",
                                    doc="regulation_adaptive: largest rate of change of a "
                                        "delay estimate", ge=0)
    adapt_stiffness_rate: float = param(0.5, unit="1/s", source="assumed",
                                        doc="regulation_adaptive: largest rate of change of "
                                            "the stiffness factor k_seen / k_model", ge=0)
    adapt_gain_rate: float = param(0.05, unit="1/s", source="assumed",
                                   doc="regulation_adaptive: largest rate of change of a "
                                       "DOF's transfer-system gain estimate", ge=0)
    adaptive_horizon: int = param(1, unit="control steps", source="paper eq. (27) (horizon N)",
                                  doc="regulation_adaptive: horizon N of the multi-rate "
                                      "regulation QP (1 = separable, clipped closed form; "
                                      "N > 1 solved by controller.backend)", ge=1, le=50)
    ats_window: float = param(1.0, unit="s", source="OpenFresco ATS_setup.m (tl = 1.0 s: "
                              "Nl = 2048 steps at 2048 Hz)",
                              doc="ats: length of the moving least-squares window", gt=0, le=10)
    ats_skip: int = param(16, unit="control steps", source="OpenFresco ATS_setup.m (SN = 16)",
                          doc="ats: every skip-th sample of the window enters the fit", ge=1,
                          le=1024)
    ats_threshold_displacement: float = param(2.54e-4, unit="m", source="OpenFresco "
                                              "ATS_setup.m (0.01 in)",
                                              doc="ats: |filtered x, y, z| that starts "
                                                  "adaptation", ge=0)
    ats_threshold_rotation: float = param(3.49e-5, unit="rad", source="OpenFresco "
                                          "SCRAMNetGT-xPCTarget-MTS_469D/ATS_setup.m (0.002 "
                                          "deg)",
                                          doc="ats: |filtered roll, pitch, yaw| that starts "
                                              "adaptation", ge=0)
    ats_initial_a1: float | None = param(None, unit="s", source="OpenFresco ATS_setup.m (a1 "
                                         "about the expected delay; shipped 0.020 s)",
                                         doc="ats: initial a1 of every DOF (a0 = 1, a2 = "
                                             "a1^2 / 2); empty = controller.delay_steps dt "
                                             "per DOF", ge=0, le=1)
    ats_a0_range: tuple[float, ...] = param((0.9, 1.1), unit="-", source="OpenFresco "
                                            "ATS_setup.m (P_range)",
                                            doc="ats: [min, max] of a0", ge=0, le=10, length=2)
    ats_a1_range: tuple[float, ...] = param((0.0, 0.060), unit="s", source="OpenFresco "
                                            "ATS_setup.m (P_range)",
                                            doc="ats: [min, max] of a1", ge=0, le=1, length=2)
    ats_a2_range: tuple[float, ...] = param((0.0, 0.0032), unit="s^2", source="OpenFresco "
                                            "ATS_setup.m (P_range)",
                                            doc="ats: [min, max] of a2", ge=0, le=1, length=2)
    ats_rate_limit: tuple[float, ...] = param((0.2, 0.005, 0.0001), unit="1, s, s^2 per "
                                              "control step", source="OpenFresco ATS_setup.m "
                                              "(MRC = [2 0.05 0.001] / 10 at 2048 Hz)",
                                              doc="ats: largest change of a0, a1, a2 per "
                                                  "step", gt=0, length=3)
    ats_filter_order: int = param(6, unit="-", source="OpenFresco ATS_setup.m",
                                  doc="ats: order of the Butterworth filter on the measured "
                                      "pose and the command", ge=1, le=12)
    ats_filter_cutoff: float = param(20.0, unit="Hz", source="OpenFresco ATS_setup.m",
                                     doc="ats: cutoff of that filter", gt=0, lt=1024)
    ats_target_derivatives: str = param("ns", unit="-", source="OpenFresco ATS compensator "
                                        "subsystem (switches on the NS-supplied target "
                                        "velocity and acceleration)",
                                        doc="ats: the target rate and acceleration: the NS's "
                                            "(ns) or backward differences (difference)",
                                        choices=("ns", "difference"))
    rls_taps: int = param(4, unit="-", source="RoDeAC Offline_calibration.m (4 regressor "
                          "columns)", doc="rls_fir: taps n of the FIR per DOF", ge=1, le=64)
    rls_tap_spacing: int = param(2, unit="control steps", source="RoDeAC at fs = 1024 Hz "
                                 "(one sample = 2 steps at 2048 Hz)",
                                 doc="rls_fir: steps between the FIR taps", ge=1, le=1024)
    rls_forgetting: float = param(1.0, unit="-", source="RoDeAC S3_Controller.m (forgfact "
                                  "= 1)", doc="rls_fir: forgetting factor lambda", gt=0, le=1)
    rls_filter_order: int = param(4, unit="-", source="RoDeAC S3_Controller.m",
                                  doc="rls_fir: order of the digital Butterworth noise filter",
                                  ge=1, le=12)
    rls_filter_cutoff: float = param(20.0, unit="Hz", source="RoDeAC S3_Controller.m",
                                     doc="rls_fir: cutoff of that filter", gt=0, lt=1024)
    rls_initial: str = param("calibrated", unit="-", source="RoDeAC Offline_calibration.m "
                             "(batch least squares on a calibration run)",
                             doc="rls_fir: initial FIR and covariance: calibrated on a "
                                 "delay of controller.delay_steps, or identity (u = q_NS, "
                                 "P0 = rls_initial_covariance I)",
                             choices=("calibrated", "identity"))
    rls_initial_covariance: float = param(1.0e5, unit="1/m^2 or 1/rad^2",
                                          source="assumed (the order of RoDeAC's "
                                                 "Initial_parameters.mat P0 diagonal)",
                                          doc="rls_fir: P0 = this I when rls_initial = "
                                              "identity", gt=0)
    plugin_step_budget: float = param(limits.PLUGIN_STEP_BUDGET, unit="s",
                                      source="assumed (bench/limits.py: 2048 control periods, "
                                      "generous for any coordinator meant to run in real time)",
                                      doc="wall-clock budget of one step() of a plug-in "
                                          "coordinator; a step that takes longer aborts the run "
                                          "with its results written", gt=0, le=3600)

    def check(self) -> None:
        for name in ("ats_a0_range", "ats_a1_range", "ats_a2_range"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"controller.{name}", f"must be [min, max], got [{lo:g}, "
                                  f"{hi:g}]")
        if math.floor(self.ats_window * CONTROL_RATE_HZ) < 3 * self.ats_skip:
            raise ConfigError("controller.ats_window", f"must hold at least 3 samples of "
                              f"controller.ats_skip ({self.ats_skip} steps), got "
                              f"{self.ats_window:g} s")
        kind = self.kind
        if ":" in kind:
            target, _, name = kind.rpartition(":")
            if not target.strip() or not name.isidentifier():
                raise ConfigError("controller.kind", f"a plug-in is 'package.module:Class' or "
                                  f"'path/to/file.py:Class', got {kind!r}")
        elif kind not in COORDINATOR_KINDS:
            raise ConfigError("controller.kind", f"must be one of {', '.join(COORDINATOR_KINDS)} "
                              f"or a plug-in 'package.module:Class'; got {kind!r}")


@dataclass(frozen=True)
class RunConfig(Section):
    """What to run and for how long."""

    KEY = "run"
    plant: str = param("mujoco", unit="-", source="docs/design.md §1", doc="the PS + TS stand-in",
                       choices=tuple(PLANTS))
    duration: float = param(10.0, unit="s", source="assumed", doc="simulated time", gt=0, le=3600)
    seed: int = param(0, unit="-", source="assumed", doc="seed of every random stream", ge=0)
    compare_reference: bool = param(True, unit="-", source="docs/design.md §3",
                                    doc="also run the plant's monolithic truth for reference_error")


@dataclass(frozen=True)
class InterlocksConfig(Section):
    """Limits of the table controller and the divergence checks (bench/loop/interlocks.py).

    Tripping one ends the test safely: the NS is frozen, the table command is ramped to the
    neutral pose (or held) over ``stop_time``, and the run ends "aborted: <limit, when, value>".
    The table limits act on the measurement the coordinator sees (faults included); the
    command limits on u_PS before it is applied.
    """

    KEY = "interlocks"
    enabled: bool = param(True, unit="-", source="assumed",
                          doc="check the limits below; non-finite values always abort")
    max_displacement: float = param(0.15, unit="m", source="assumed",
                                    doc="|q_PS| and |u_PS| per translational DOF", gt=0)
    max_rotation: float = param(0.3, unit="rad", source="assumed",
                                doc="|q_PS| and |u_PS| per rotational DOF", gt=0)
    max_velocity: float = param(0.5, unit="m/s", source="assumed (MTS 353.20-like table)",
                                doc="|qd_PS| per translational DOF", gt=0)
    max_angular_velocity: float = param(1.0, unit="rad/s", source="assumed",
                                        doc="|qd_PS| per rotational DOF", gt=0)
    max_acceleration: float = param(10.0, unit="m/s^2", source="assumed (about 1 g)",
                                    doc="|qdd_PS| per translational DOF (velocity difference "
                                        "over 16 control steps)", gt=0)
    max_angular_acceleration: float = param(20.0, unit="rad/s^2", source="assumed",
                                            doc="|qdd_PS| per rotational DOF", gt=0)
    max_leg_stroke: float = param(0.12, unit="m", source="assumed (5 mm inside the +-125 mm "
                                                         "end stops of hexapod.stroke)",
                                  doc="|leg extension| about the neutral length (mujoco plant)",
                                  gt=0)
    min_tension: float = param(200.0, unit="N", source="assumed (about 11 % of the pretension)",
                               doc="slack limit of a load cell (lam_PS below it trips)", ge=0)
    max_tension: float = param(5000.0, unit="N", source="assumed (load-cell capacity)",
                               doc="overload limit of a load cell", gt=0)
    residual_fraction: float = param(0.25, unit="-", source="assumed",
                                     doc="|q_PS - q_NS| may reach this share of max_displacement "
                                         "/ max_rotation", gt=0, le=1)
    growth_window: float = param(0.125, unit="s", source="assumed",
                                 doc="window of the residual-growth detector", gt=0, le=10)
    growth_ratio: float = param(1.5, unit="-", source="assumed",
                                doc="peak |q_PS - q_NS| growing by this factor from window to "
                                    "window counts as growth", gt=1)
    growth_windows: int = param(4, unit="windows", source="assumed",
                                doc="consecutive growing windows that abort", ge=1)
    growth_floor: float = param(0.1, unit="-", source="assumed",
                                doc="growth is only counted above this share of the residual "
                                    "limit", gt=0, le=1)
    ns_max_displacement: float = param(0.5, unit="m", source="assumed (cords 1.08 m long)",
                                       doc="physical range of |q_NS| per translational DOF", gt=0)
    ns_max_rotation: float = param(1.0, unit="rad", source="assumed (the xyz Euler angles are "
                                                             "singular at pitch = pi/2)",
                                   doc="physical range of |q_NS| per rotational DOF", gt=0,
                                   lt=math.pi / 2)
    ns_max_velocity: float = param(2.0, unit="m/s", source="assumed",
                                   doc="physical range of |qd_NS| per translational DOF", gt=0)
    ns_max_angular_velocity: float = param(5.0, unit="rad/s", source="assumed",
                                           doc="physical range of |qd_NS| per rotational DOF", gt=0)
    max_solver_failures: int = param(20, unit="control steps", source="assumed",
                                     doc="consecutive failed controller solves that abort", ge=1)
    stop_mode: str = param("neutral", unit="-", source="assumed",
                           doc="after a trip: ramp the table command to the neutral pose, or "
                               "hold the last good command", choices=("neutral", "hold"))
    stop_time: float = param(0.5, unit="s", source="assumed",
                             doc="duration of the raised-cosine safe-stop ramp", gt=0, le=10)
    max_spurious_energy: float | None = param(None, unit="J", source="assumed",
                                              doc="trip when the energy the coupling has "
                                                  "created at the interface exceeds this "
                                                  "(bench/loop/energy.py); empty = off", gt=0)

    def check(self) -> None:
        if self.min_tension >= self.max_tension:
            raise ConfigError("interlocks.min_tension", f"must be below interlocks.max_tension "
                              f"({self.max_tension:g} N), got {self.min_tension:g}")
        if self.growth_window < DT:
            raise ConfigError("interlocks.growth_window", f"must be at least one control step "
                              f"({DT:g} s), got {self.growth_window:g}")


#: Channels a sensor fault can act on in the paper's specimen: a load cell, or one DOF of the
#: measured table pose (a scenario's own: :meth:`Scenario.fault_channels`).
FAULT_CHANNELS = tuple(f"load_cell_{n}" for n in CELL_NAMES) + DOF_NAMES
#: Longest extra delay of a ``delay_step`` fault, control steps (2 s; assumed).
MAX_FAULT_DELAY_STEPS = 4096


@dataclass(frozen=True)
class FaultsConfig(Section):
    """One injected sensor fault on the measurement the coordinator sees (bench/ps/faults.py).

    ``kind``: dropout (the channel reads 0), stuck (it holds the value it had at ``start``),
    spike (``magnitude`` is added), stale (the sample is refreshed only every ``magnitude``
    control steps), saturation (clipped to +-``magnitude``), delay_step (delayed by
    ``magnitude`` extra control steps); all act during [start, start + duration).
    """

    KEY = "faults"
    kind: str = param("none", unit="-", source="assumed", doc="the fault to inject",
                      choices=("none", "dropout", "stuck", "spike", "stale", "saturation",
                               "delay_step"))
    channel: str = param("load_cell_1", unit="-", source="assumed",
                         doc="load_cell_<link name> (N; load_cell_1..4 for the paper's "
                             "cords) or a DOF of the measured pose x..yaw (m, rad)")
    start: float = param(1.0, unit="s", source="assumed", doc="onset of the fault", ge=0)
    duration: float = param(0.1, unit="s", source="assumed",
                            doc="how long the fault lasts (at least one control step)", gt=0)
    magnitude: float = param(0.0, unit="N, m, rad or control steps", source="assumed",
                             doc="spike height, saturation level, or the step count of stale "
                                 "and delay_step")

    @property
    def start_step(self) -> int:
        return round(self.start * CONTROL_RATE_HZ)

    @property
    def duration_steps(self) -> int:
        return round(self.duration * CONTROL_RATE_HZ)

    def check(self) -> None:
        if self.kind == "none":
            return
        if self.duration_steps < 1:
            raise ConfigError("faults.duration", f"must be at least one control step ({DT:g} s), "
                              f"got {self.duration:g}")
        m = self.magnitude
        if self.kind == "spike" and m == 0:
            raise ConfigError("faults.magnitude", "a spike needs a non-zero magnitude")
        if self.kind == "saturation" and not m > 0:
            raise ConfigError("faults.magnitude", f"a saturation level must be > 0, got {m:g}")
        if self.kind in ("stale", "delay_step"):
            low = 2 if self.kind == "stale" else 1
            if not (m.is_integer() and low <= m <= MAX_FAULT_DELAY_STEPS):
                raise ConfigError("faults.magnitude", f"{self.kind} takes a whole number of "
                                  f"control steps in [{low}, {MAX_FAULT_DELAY_STEPS}], got {m:g}")


SECTIONS: dict[str, type[Section]] = {
    cls.KEY: cls for cls in (NSConfig, CordsConfig, SpecimenConfig, TransferConfig, HexapodConfig,
                             HydraulicConfig, SensorsConfig, ControllerConfig, RunConfig,
                             InterlocksConfig, FaultsConfig)
}


@dataclass(frozen=True)
class Scenario:
    """A whole resolved configuration: one instance of every section."""

    name: str = "custom"
    description: str = ""
    ns: NSConfig = field(default_factory=NSConfig)
    cords: CordsConfig = field(default_factory=CordsConfig)
    specimen: SpecimenConfig = field(default_factory=SpecimenConfig)
    transfer: TransferConfig = field(default_factory=TransferConfig)
    hexapod: HexapodConfig = field(default_factory=HexapodConfig)
    hydraulic: HydraulicConfig = field(default_factory=HydraulicConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    run: RunConfig = field(default_factory=RunConfig)
    interlocks: InterlocksConfig = field(default_factory=InterlocksConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)

    def __post_init__(self) -> None:
        steps = round(self.run.duration * CONTROL_RATE_HZ)
        if steps < 1:
            raise ConfigError("run.duration", f"must be at least one control step, got {self.run.duration:g}")
        try:
            links = self.links  # resolved and checked once (bench/rig.py)
        except (OverflowError, ZeroDivisionError, FloatingPointError):
            links = None
        geometry = (np.concatenate([links.rest_length, links.pretension])
                    if links is not None else np.array([math.inf]))
        if not (np.all(np.isfinite(geometry)) and np.all(links.rest_length > 0)):
            raise ConfigError("ns", "the link geometry (ns.width, ns.depth, ns.support_height, "
                              "specimen.links) and pretension (ns.mass, ns.gravity, "
                              "cords.pretension) must give finite link lengths and pretensions")
        # The explicit integrators at DT (NS RK2/RK4, the reference) need the fastest mode of
        # the links, at most omega = sqrt(sum k / m) (every link in parallel on the mass),
        # well inside their stability limit (|omega DT| < 2 for RK2 with damping, 2.8 for
        # RK4): omega DT <= 0.5 (assumed margin).
        omega_dt = math.sqrt(float(np.sum(links.stiffness)) / self.ns.mass) * DT
        if omega_dt > 0.5:
            raise ConfigError("cords.stiffness", f"the link mode sqrt(sum k / m) = "
                              f"{omega_dt / DT:.4g} rad/s is too fast for the fixed control "
                              f"step (omega DT = {omega_dt:.3g} > 0.5)")
        hybrid = PLANTS[self.run.plant].hybrid
        c = self.controller
        if hybrid and c.prediction_steps * c.horizon > steps:
            raise ConfigError("controller.prediction_steps",
                              f"horizon x prediction step ({c.horizon} x {c.prediction_steps} "
                              f"steps) is longer than the run ({steps} steps)")
        if hybrid and max(self.transfer.delay_steps) >= steps:
            raise ConfigError("transfer.delay_steps", f"a transport delay of "
                              f"{max(self.transfer.delay_steps)} steps is not shorter than the "
                              f"run ({steps} steps)")
        self._check_safety(steps, hybrid)
        if self.ns.load_kind == "pulse_train":  # the DT/2 load table (bench/ns/loads.py)
            limits.check_pulse_train(self.ns, self.run.duration, 2 * steps + 1)
        if self.ns.load_kind == "file":
            from bench.load_files import read_history

            read_history(self.ns.load_file)  # validated before anything runs

    def _check_safety(self, steps: int, hybrid: bool) -> None:
        """Interlocks and faults against the rest of the scenario (bench/loop/interlocks.py)."""
        lim = self.interlocks
        if PLANTS[self.run.plant].hexapod and lim.max_leg_stroke > self.hexapod.stroke:
            raise ConfigError("interlocks.max_leg_stroke", f"must not exceed hexapod.stroke "
                              f"({self.hexapod.stroke:g} m), got {lim.max_leg_stroke:g}")
        fault = self.faults
        # The default channel (the paper's first cell) needs no link of that name while no
        # fault is injected.
        untouched = fault.kind == "none" and fault.channel == FaultsConfig.channel
        if not untouched and fault.channel not in self.fault_channels():
            raise ConfigError("faults.channel", f"must be one of "
                              f"{', '.join(self.fault_channels())}; got {fault.channel!r:.60}")
        if fault.kind != "none":
            if not hybrid:
                raise ConfigError("faults.kind", f"sensor faults need a hybrid-test plant "
                                  f"(ideal, mujoco), not {self.run.plant!r}")
            if fault.start_step >= steps:
                raise ConfigError("faults.start", f"must fall inside the run "
                                  f"({self.run.duration:g} s), got {fault.start:g}")

    @property
    def steps(self) -> int:
        """Number of control steps of the run (time is k dt, k an integer)."""
        return round(self.run.duration * CONTROL_RATE_HZ)

    def fault_channels(self) -> tuple[str, ...]:
        """The channels a sensor fault can act on: each load cell, each DOF of the pose."""
        return tuple(f"load_cell_{n}" for n in self.links.cell_names) + DOF_NAMES

    @functools.cached_property
    def links(self) -> Specimen:
        """The resolved specimen (bench/rig.py): the links' names, anchors, laws, parameters,
        rest lengths and pretensions, one entry per link."""
        return rig.resolve(self.specimen.links, self.ns, self.cords)

    @property
    def cord_rest_length(self) -> float:
        """Link length l0 at q = 0 (paper eq. (9)) shared by every link (ValueError if they
        differ: read ``links.rest_length``)."""
        return self._shared("rest_length")

    @property
    def pretension(self) -> float:
        """Pretension f0 shared by every link; by default it balances gravity at q = 0, paper
        eq. (8) (ValueError if they differ: read ``links.pretension``)."""
        return self._shared("pretension")

    def _shared(self, name: str) -> float:
        value = self.links.uniform(name)
        if value is None:
            raise ValueError(f"the links' {name} differ; read Scenario.links.{name}")
        return value

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration as plain data (for metrics.json and TOML round trips)."""
        def plain(v):
            if isinstance(v, Section):
                return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
            return [plain(x) for x in v] if isinstance(v, tuple) else v

        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for key in SECTIONS:
            out[key] = plain(getattr(self, key))
        return out
