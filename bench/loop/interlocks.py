"""Interlocks and divergence detection of a hybrid test, and the safe stop after a trip.

Once per control step, before the step's commands are applied, :meth:`Interlocks.check`
looks at what a table controller would (one compiled call on preallocated arrays):

====================  ===================================================================
limit                 trips when (per channel, ``interlocks`` section)
====================  ===================================================================
non_finite            any NaN or Inf in the PS measurement, the NS state or the commands
                      (always checked, even with ``interlocks.enabled = false``)
max_displacement      |q_PS| > max_displacement (x, y, z) / max_rotation (angles)
max_velocity          |qd_PS| > max_velocity / max_angular_velocity
max_acceleration      |qd_PS[k] - qd_PS[k - 16]| / (16 DT) > max_(angular_)acceleration
max_leg_stroke        |leg extension| > max_leg_stroke (plants with legs: mujoco)
min_tension           load cell lam_PS < min_tension (a slack cord; per link of a cord law)
max_tension           load cell lam_PS > max_tension (overload; per link)
command               |u_PS| beyond max_displacement / max_rotation (refused, not applied)
ns_range              |q_NS|, |qd_NS| beyond ns_max_*; NS cord force -u_NS outside
                      [0, controller.bound_force] (a cord cannot push)
residual              |q_PS - q_NS| > residual_fraction x max_displacement / max_rotation
residual_growth       the window peak of max_i |q_PS,i - q_NS,i| / residual limit_i grew by
                      more than growth_ratio in growth_windows consecutive windows of
                      growth_window, all above growth_floor
solver_failures       max_solver_failures consecutive failed solves (counted by the loop)
====================  ===================================================================

The first limit in this order that is violated names the trip. Velocity-based checks
use the measured velocity (the backward difference of the conditioned pose on the mujoco
plant); the 16-step difference keeps the acceleration estimate's noise near 0.05 m/s² rms.

After a trip the loop calls :meth:`SafeStop.run`: the NS is frozen, and the table command
goes from the last applied (finite, checked) command to the neutral pose (``stop_mode =
"neutral"``) or stays there (``"hold"``) along a raised cosine over ``stop_time``, so the
command's rate is at most pi/2 |u_0| / stop_time and it starts and ends at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from bench.config import DOF_NAMES, DT, InterlocksConfig, Scenario
from bench.errors import ConfigError
from bench.rig import CORD_LAWS, LEG_NAMES, N_DOF, N_TRANSLATIONS

#: Velocity difference span of the acceleration estimate, control steps (7.8 ms; assumed).
ACCEL_SPAN = 16

# Trip codes, in the order they are checked; LIMITS[code] names them.
OK = 0
NON_FINITE_PS, NON_FINITE_NS, NON_FINITE_COMMAND = 1, 2, 3
DISPLACEMENT, VELOCITY, ACCELERATION, LEG_STROKE = 4, 5, 6, 7
MIN_TENSION, MAX_TENSION, COMMAND = 8, 9, 10
NS_RANGE, NS_FORCE, RESIDUAL, RESIDUAL_GROWTH = 11, 12, 13, 14
SOLVER_FAILURES, CONTROLLER_ERROR = 15, 16

LIMITS = {
    NON_FINITE_PS: ("divergence", "non-finite PS measurement"),
    NON_FINITE_NS: ("divergence", "non-finite NS state"),
    NON_FINITE_COMMAND: ("divergence", "non-finite command"),
    DISPLACEMENT: ("interlock", "max_displacement"),
    VELOCITY: ("interlock", "max_velocity"),
    ACCELERATION: ("interlock", "max_acceleration"),
    LEG_STROKE: ("interlock", "max_leg_stroke"),
    MIN_TENSION: ("interlock", "min_tension"),
    MAX_TENSION: ("interlock", "max_tension"),
    COMMAND: ("interlock", "command"),
    NS_RANGE: ("divergence", "NS state out of range"),
    NS_FORCE: ("divergence", "NS cord force out of range"),
    RESIDUAL: ("divergence", "residual"),
    RESIDUAL_GROWTH: ("divergence", "residual growing"),
    SOLVER_FAILURES: ("solver", "max_solver_failures"),
    CONTROLLER_ERROR: ("divergence", "controller error"),
}

_N_ROTATIONS = N_DOF - N_TRANSLATIONS
_POSE_UNITS = ("m",) * N_TRANSLATIONS + ("rad",) * _N_ROTATIONS
_NS_CHANNELS = tuple(f"q_{n}" for n in DOF_NAMES) + tuple(f"qd_{n}" for n in DOF_NAMES)
_NS_UNITS = _POSE_UNITS + ("m/s",) * N_TRANSLATIONS + ("rad/s",) * _N_ROTATIONS
#: Laws whose load cell has the slack check (min_tension): every cord law (bench/rig.py), never
#: a damper (it carries no pretension; its cell reads its force, negative in compression; the
#: max_tension check still applies to it).
SLACK_CHECKED_LAWS = CORD_LAWS


def _ps_channels(cells: tuple[str, ...]) -> tuple[str, ...]:
    return (tuple(f"q_{n}" for n in DOF_NAMES) + tuple(f"qd_{n}" for n in DOF_NAMES)
            + tuple(f"load_cell_{n}" for n in cells))


def _command_channels(cells: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"u_ps_{n}" for n in DOF_NAMES) + tuple(f"u_ns_{n}" for n in cells)


@structref.register
class _GuardStateType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class GuardState(structref.StructRefProxy):
    """What :func:`check_step` works on, by name (:data:`STATE_FIELDS`; built by
    :func:`state_fields`, whose arrays the :class:`Interlocks` shares).

    Limits (SI units): ``pose_limit``, ``velocity_limit``, ``acceleration_limit`` (6,) per
    DOF, ``ns_limit`` (12,) on the NS state, ``residual_limit`` (6,), ``leg_stroke_limit``,
    ``min_tension``, ``max_tension`` (n_links,) per load cell (-inf where a link has no
    slack check), ``ns_force_limit`` (float) and ``ns_force_floor`` (n_links,) the bounds of
    each NS link force -u_ns (0 for a cord, which never pushes; -ns_force_limit for a damper,
    which pushes in compression), ``growth_floor`` and
    ``growth_ratio`` of the residual-growth detector (float). Settings: ``enabled`` (bool),
    ``growth_steps`` control steps per window and ``growth_windows`` (int), ``leg_index``
    (n_legs,) int64, the qpos addresses of the leg strokes. Detector state, updated in place:
    ``velocity_history`` (ACCEL_SPAN, 6) of the acceleration estimate, ``growth_peak``,
    ``growth_last`` (1,) the current and the previous window's peak, ``growth_count`` (1,)
    int64 growing windows in a row. The record of a trip, written by :func:`check_step`:
    ``trip_channel`` (1,) int64, ``trip_value`` and ``trip_limit`` (1,)."""


STATE_FIELDS = ("pose_limit", "velocity_limit", "acceleration_limit", "ns_limit",
                "residual_limit", "leg_stroke_limit", "min_tension", "max_tension",
                "ns_force_limit", "ns_force_floor", "growth_floor", "growth_ratio", "enabled",
                "growth_steps", "growth_windows", "leg_index", "velocity_history", "growth_peak", "growth_last",
                "growth_count", "trip_channel", "trip_value", "trip_limit")
structref.define_proxy(GuardState, _GuardStateType, list(STATE_FIELDS))

#: The limit fields of a :class:`GuardState` (:attr:`Interlocks.limits`).
LIMIT_FIELDS = ("pose_limit", "velocity_limit", "acceleration_limit", "ns_limit",
                "residual_limit", "leg_stroke_limit", "min_tension", "max_tension",
                "ns_force_limit", "ns_force_floor")
#: The fields of a :class:`GuardState` that :meth:`Interlocks.reset` zeroes.
DETECTOR_FIELDS = ("velocity_history", "growth_peak", "growth_last", "growth_count",
                   "trip_channel", "trip_value", "trip_limit")


@njit(cache=True)
def _new_state(*fields):
    return GuardState(*fields)


@njit(cache=True, nogil=True)
def _record(s, channel, value, limit):
    """Write a trip's channel, value and limit into the record fields of ``s``."""
    s.trip_channel[0] = channel
    s.trip_value[0] = value
    s.trip_limit[0] = limit


@njit(cache=True, nogil=True)
def check_step(k, q, qd, lam, x_ns, u_ps, u_ns, qpos, s):
    """One step of every check; returns a trip code (OK = 0) and writes the channel, value
    and limit of a trip into ``s.trip_channel``, ``s.trip_value``, ``s.trip_limit``. ``s`` is
    the :class:`GuardState` (limits, settings, detector state; updated in place). Shapes: q,
    qd, u_ps (n_dof,); lam, u_ns (n_links,); x_ns (2 n_dof,); qpos: MuJoCo's qpos holding the
    leg strokes (any length if no legs)."""
    n_dof = q.shape[0]
    for i in range(n_dof):
        if not math.isfinite(q[i]):
            _record(s, i, q[i], math.nan)
            return NON_FINITE_PS
        if not math.isfinite(qd[i]):
            _record(s, n_dof + i, qd[i], math.nan)
            return NON_FINITE_PS
    for i in range(lam.shape[0]):
        if not math.isfinite(lam[i]):
            _record(s, 2 * n_dof + i, lam[i], math.nan)
            return NON_FINITE_PS
    for i in range(x_ns.shape[0]):
        if not math.isfinite(x_ns[i]):
            _record(s, i, x_ns[i], math.nan)
            return NON_FINITE_NS
    for i in range(n_dof):
        if not math.isfinite(u_ps[i]):
            _record(s, i, u_ps[i], math.nan)
            return NON_FINITE_COMMAND
    for i in range(u_ns.shape[0]):
        if not math.isfinite(u_ns[i]):
            _record(s, n_dof + i, u_ns[i], math.nan)
            return NON_FINITE_COMMAND
    # The acceleration estimate's history is kept even when the limits are off.
    history = s.velocity_history[k % ACCEL_SPAN]
    full = k >= ACCEL_SPAN
    enabled = s.enabled
    code = OK
    for i in range(n_dof):
        acc = (qd[i] - history[i]) / (ACCEL_SPAN * DT)
        history[i] = qd[i]
        if code == OK and enabled and full and abs(acc) > s.acceleration_limit[i]:
            code = ACCELERATION
            _record(s, i, acc, s.acceleration_limit[i])
    if not enabled:
        return OK
    for i in range(n_dof):
        if abs(q[i]) > s.pose_limit[i]:
            _record(s, i, q[i], s.pose_limit[i])
            return DISPLACEMENT
    for i in range(n_dof):
        if abs(qd[i]) > s.velocity_limit[i]:
            _record(s, i, qd[i], s.velocity_limit[i])
            return VELOCITY
    if code != OK:
        return code
    for i in range(s.leg_index.shape[0]):
        stroke = qpos[s.leg_index[i]]
        if abs(stroke) > s.leg_stroke_limit:
            _record(s, i, stroke, s.leg_stroke_limit)
            return LEG_STROKE
    for i in range(lam.shape[0]):
        if lam[i] < s.min_tension[i]:
            _record(s, i, lam[i], s.min_tension[i])
            return MIN_TENSION
    for i in range(lam.shape[0]):
        if lam[i] > s.max_tension[i]:
            _record(s, i, lam[i], s.max_tension[i])
            return MAX_TENSION
    for i in range(n_dof):
        if abs(u_ps[i]) > s.pose_limit[i]:
            _record(s, i, u_ps[i], s.pose_limit[i])
            return COMMAND
    for i in range(x_ns.shape[0]):
        if abs(x_ns[i]) > s.ns_limit[i]:
            _record(s, i, x_ns[i], s.ns_limit[i])
            return NS_RANGE
    for i in range(u_ns.shape[0]):
        if -u_ns[i] < s.ns_force_floor[i] or -u_ns[i] > s.ns_force_limit:
            _record(s, i, -u_ns[i], s.ns_force_limit)
            return NS_FORCE
    worst = 0.0
    worst_i = 0
    for i in range(n_dof):
        e = abs(q[i] - x_ns[i]) / s.residual_limit[i]
        if e > worst:
            worst = e
            worst_i = i
    if worst > 1.0:
        _record(s, worst_i, q[worst_i] - x_ns[worst_i], s.residual_limit[worst_i])
        return RESIDUAL
    if worst > s.growth_peak[0]:
        s.growth_peak[0] = worst
    if (k + 1) % s.growth_steps == 0:
        peak = s.growth_peak[0]
        last = s.growth_last[0]
        if peak > s.growth_floor and peak > s.growth_ratio * last:
            s.growth_count[0] += 1
        else:
            s.growth_count[0] = 0
        s.growth_last[0] = peak
        s.growth_peak[0] = 0.0
        if s.growth_count[0] >= s.growth_windows:
            _record(s, worst_i, peak, peak / last if last > 0.0 else math.inf)
            return RESIDUAL_GROWTH
    return OK


@dataclass(frozen=True)
class Trip:
    """Why and when a run was stopped. ``step`` is the control step k of the trip (its
    commands were not applied), ``t`` = k DT; ``value`` and ``limit`` in SI units."""

    kind: str          # "interlock", "divergence" or "solver"
    limit: str         # e.g. "max_displacement"
    channel: str       # e.g. "x", "load_cell_2", "qd_roll"
    step: int
    value: float
    threshold: float | None
    unit: str
    detail: str = ""

    @property
    def t(self) -> float:
        return self.step * DT

    @property
    def status(self) -> str:
        """The run's status line, e.g. ``aborted: interlock max_displacement on x at t =
        3.217 s (0.1512 m > 0.15 m)``."""
        return (f"aborted: {self.kind} {self.limit} on {self.channel} at t = {self.t:.3f} s "
                f"({self.describe()})")

    def describe(self) -> str:
        """The value against its limit, e.g. ``0.1512 m > 0.15 m`` or ``-0.31 rad < -0.3 rad``."""
        if self.detail:
            return self.detail
        unit = f" {self.unit}" if self.unit else ""
        value = f"{self.value:.5g}{unit}"
        if self.threshold is None or not math.isfinite(self.value):
            return value
        if self.limit == "min_tension":
            return f"{value} < {self.threshold:.5g}{unit}"
        if self.value < 0:
            return f"{value} < {-self.threshold:.5g}{unit}"
        return f"{value} > {self.threshold:.5g}{unit}"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "limit": self.limit, "channel": self.channel,
                "step": self.step, "t": self.t, "value": self.value,
                "threshold": self.threshold, "unit": self.unit}


def check_scenario(scenario: Scenario) -> None:
    """Refuse (ConfigError, exit 2) limits a hybrid test would trip at rest, before it runs:
    the load cells read the pretension at t = 0. (Not a Scenario check: a plant on its own
    may well run with slack cords.)"""
    lim = scenario.interlocks
    links = scenario.links
    if not lim.enabled:
        return
    for name, law, f0 in zip(links.names, links.laws, links.pretension):
        low = lim.min_tension if law in SLACK_CHECKED_LAWS else -math.inf
        if not low < f0 < lim.max_tension:
            raise ConfigError("interlocks.min_tension", f"the pretension {f0:g} N of link "
                              f"{name!r} must lie between interlocks.min_tension "
                              f"({lim.min_tension:g} N) and interlocks.max_tension "
                              f"({lim.max_tension:g} N)")


def _per_dof(translation: float, rotation: float) -> np.ndarray:
    """A (n_dof,) limit: ``translation`` for x, y, z, ``rotation`` for the angles."""
    return np.array([translation] * N_TRANSLATIONS + [rotation] * _N_ROTATIONS)


def state_fields(cfg: InterlocksConfig, ns_max_force: float, leg_index: np.ndarray,
                 laws: tuple[str, ...]) -> dict[str, object]:
    """The fields of a :class:`GuardState` (:data:`STATE_FIELDS`, in order) for the limits
    ``cfg``, the NS cord force bound ``ns_max_force`` (N), the legs' qpos addresses and the
    law of each link (a link without a slack check gets min_tension = -inf)."""
    pose = _per_dof(cfg.max_displacement, cfg.max_rotation)
    return {
        "pose_limit": pose,
        "velocity_limit": _per_dof(cfg.max_velocity, cfg.max_angular_velocity),
        "acceleration_limit": _per_dof(cfg.max_acceleration, cfg.max_angular_acceleration),
        "ns_limit": np.concatenate([_per_dof(cfg.ns_max_displacement, cfg.ns_max_rotation),
                                    _per_dof(cfg.ns_max_velocity, cfg.ns_max_angular_velocity)]),
        "residual_limit": cfg.residual_fraction * pose,
        "leg_stroke_limit": float(cfg.max_leg_stroke),
        "min_tension": np.array([cfg.min_tension if law in SLACK_CHECKED_LAWS else -math.inf
                                 for law in laws]),
        "max_tension": np.full(len(laws), float(cfg.max_tension)),
        "ns_force_limit": float(ns_max_force),
        "ns_force_floor": np.array([0.0 if law in SLACK_CHECKED_LAWS else -float(ns_max_force)
                                    for law in laws]),
        "growth_floor": float(cfg.growth_floor),
        "growth_ratio": float(cfg.growth_ratio),
        "enabled": bool(cfg.enabled),
        "growth_steps": int(max(1, round(cfg.growth_window / DT))),
        "growth_windows": int(cfg.growth_windows),
        "leg_index": np.ascontiguousarray(leg_index, dtype=np.int64),
        "velocity_history": np.zeros((ACCEL_SPAN, N_DOF)),
        "growth_peak": np.zeros(1),
        "growth_last": np.zeros(1),
        "growth_count": np.zeros(1, dtype=np.int64),
        "trip_channel": np.zeros(1, dtype=np.int64),
        "trip_value": np.zeros(1),
        "trip_limit": np.zeros(1),
    }


def new_state(cfg: InterlocksConfig, ns_max_force: float, leg_index: np.ndarray,
              laws: tuple[str, ...]) -> GuardState:
    """A :class:`GuardState` of :func:`state_fields` (e.g. a placeholder of the loop's type
    where no checks run)."""
    return _new_state(*state_fields(cfg, ns_max_force, leg_index, laws).values())


def _leg_addresses(plant) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, addresses of the six leg stroke joints in it) of a plant with legs, else an
    empty pair. Resolved by name once; checked against the plant's ``leg_extensions()``."""
    if not hasattr(plant, "leg_extensions"):
        return np.zeros(1), np.zeros(0, dtype=np.int64)
    model, qpos = plant.model, plant.data.qpos
    idx = np.array([model.jnt_qposadr[model.joint(f"leg_{n}_stroke").id] for n in LEG_NAMES],
                   dtype=np.int64)
    if not np.array_equal(qpos[idx], plant.leg_extensions()):
        raise RuntimeError("leg stroke joints do not match the plant's leg_extensions()")
    return qpos, idx


class Interlocks:
    """The per-step checks of a run, set from ``scenario.interlocks`` for ``plant``.

    ``check(k, q, qd, lam, x_ns, u_ps, u_ns)`` returns a :class:`Trip` or None; the solver
    streak is fed by ``solver_check(k, failures, last_status)``. All buffers preallocated.
    """

    def __init__(self, scenario: Scenario, plant) -> None:
        cfg = scenario.interlocks
        self.cfg = cfg
        self.qpos, leg_idx = _leg_addresses(plant)
        cells = scenario.links.cell_names
        self._cells = cells
        self._ps_channels = _ps_channels(cells)
        self._command_channels = _command_channels(cells)
        # The NS cord force is bounded like the coordinator's u_NS (controller.bound_force).
        self._fields = state_fields(cfg, scenario.controller.bound_force, leg_idx,
                                    scenario.links.laws)
        #: The compiled checks' state (:class:`GuardState`), sharing the arrays of ``_fields``.
        self.state = _new_state(*self._fields.values())
        #: Control steps per window of the residual-growth detector.
        self.growth_steps = self._fields["growth_steps"]
        self._failures = 0
        self.failure_streak = 0
        self.max_failure_streak = 0

    @property
    def limits(self) -> dict[str, object]:
        """The limits the checks compare against, by field name (pose, velocity,
        acceleration (n_dof,), NS range (2 n_dof,), residual (n_dof,), leg stroke, min and max
        tension (n_links,), NS cord force), SI units; the arrays are the state's own (do not
        write them)."""
        return {name: self._fields[name] for name in LIMIT_FIELDS}

    def reset(self) -> None:
        for name in DETECTOR_FIELDS:
            self._fields[name][...] = 0
        self._failures = 0
        self.failure_streak = 0
        self.max_failure_streak = 0

    def check(self, k: int, q, qd, lam, x_ns, u_ps, u_ns) -> Trip | None:
        """The checks of step k on the measurement, the NS state x_ns (2 n_dof,) and the
        commands."""
        code = check_step(k, q, qd, lam, x_ns, u_ps, u_ns, self.qpos, self.state)
        if code == OK:
            return None
        return self.trip(code, k)

    def solver_check(self, k: int, failures: int, last_status: str) -> Trip | None:
        """Count consecutive failed solves from the coordinator's running ``failures``."""
        if failures > self._failures:
            self.failure_streak += failures - self._failures
            self.max_failure_streak = max(self.max_failure_streak, self.failure_streak)
        else:
            self.failure_streak = 0
        self._failures = failures
        if self.failure_streak >= self.cfg.max_solver_failures:
            return Trip("solver", "max_solver_failures", "controller", k,
                        float(self.failure_streak), float(self.cfg.max_solver_failures), "",
                        f"{self.failure_streak} failed solves in a row; last: {last_status}")
        return None

    def controller_error(self, k: int, exc: BaseException) -> Trip:
        """A trip for an exception raised by the NS model or the controller (e.g. a singular
        or non-finite matrix)."""
        return Trip("divergence", "controller error", "controller", k, math.nan, None, "",
                    f"{type(exc).__name__}: {exc}".splitlines()[0])

    def trip(self, code: int, k: int) -> Trip:
        """The Trip of a non-zero code returned by :func:`check_step` at step k."""
        kind, limit = LIMITS[code]
        fields = self._fields
        ch = int(fields["trip_channel"][0])
        value, threshold = float(fields["trip_value"][0]), float(fields["trip_limit"][0])
        if code == NON_FINITE_PS:
            return Trip(kind, limit, self._ps_channels[ch], k, value, None, "")
        if code == NON_FINITE_NS:
            return Trip(kind, limit, _NS_CHANNELS[ch], k, value, None, "")
        if code == NON_FINITE_COMMAND:
            return Trip(kind, limit, self._command_channels[ch], k, value, None, "")
        if code in (DISPLACEMENT, COMMAND, RESIDUAL):
            channel = DOF_NAMES[ch] if code != COMMAND else f"u_ps_{DOF_NAMES[ch]}"
            return Trip(kind, limit, channel, k, value, threshold, _POSE_UNITS[ch])
        if code == VELOCITY:
            return Trip(kind, limit, DOF_NAMES[ch], k, value, threshold, _POSE_UNITS[ch] + "/s")
        if code == ACCELERATION:
            return Trip(kind, limit, DOF_NAMES[ch], k, value, threshold, _POSE_UNITS[ch] + "/s^2")
        if code == LEG_STROKE:
            return Trip(kind, limit, f"leg_{LEG_NAMES[ch]}", k, value, threshold, "m")
        if code in (MIN_TENSION, MAX_TENSION):
            return Trip(kind, limit, f"load_cell_{self._cells[ch]}", k, value, threshold, "N")
        if code == NS_RANGE:
            return Trip(kind, limit, _NS_CHANNELS[ch], k, value, threshold, _NS_UNITS[ch])
        if code == NS_FORCE:
            floor = float(self._fields["ns_force_floor"][ch])
            return Trip(kind, limit, f"cord_{self._cells[ch]}", k, value, threshold, "N",
                        f"-u_ns = {value:.4g} N outside [{floor:.4g}, {threshold:.4g}] N")
        # RESIDUAL_GROWTH: value = the window peak (share of the limit), threshold = its ratio
        # to the previous window's peak.
        res = float(self._fields["residual_limit"][ch])
        return Trip(kind, limit, DOF_NAMES[ch], k, value * res, res, _POSE_UNITS[ch],
                    f"peak |q_PS - q_NS| {value * res:.3g} {_POSE_UNITS[ch]}, x{threshold:.3g} on "
                    f"the previous {self.cfg.growth_window:g} s window, growing in "
                    f"{self.cfg.growth_windows} windows in a row")


@dataclass
class StopLog:
    """The safe stop after a trip, one row per control step from the trip step on:
    ``t`` (S,) s, ``q_ps`` (S, 6) the plant's measurement, ``q_ps_true`` (S, 6),
    ``lam_ps_true`` (S, n_links), the ramp command ``u_ps`` (S, 6) and the frozen NS pose
    ``q_ns`` (S, 6). Written to timeseries.npz as ``stop_*``."""

    t: np.ndarray
    q_ps: np.ndarray
    q_ps_true: np.ndarray
    lam_ps_true: np.ndarray
    u_ps: np.ndarray
    q_ns: np.ndarray
    mode: str
    completed: bool = True

    def series(self) -> dict[str, np.ndarray]:
        return {f"stop_{name}": getattr(self, name)
                for name in ("t", "q_ps", "q_ps_true", "lam_ps_true", "u_ps", "q_ns")}

    def summary(self) -> dict:
        """For metrics.json: mode, duration and the largest true table excursion per DOF."""
        peak = (np.nanmax(np.abs(self.q_ps_true), axis=0) if len(self.t)
                else np.full(N_DOF, np.nan))
        final = self.q_ps_true[-1] if len(self.t) else np.full(N_DOF, np.nan)
        return {"mode": self.mode, "duration_s": float(len(self.t) * DT),
                "completed": self.completed,
                "max_abs_q_ps_true": dict(zip(DOF_NAMES, peak.tolist())),
                "final_q_ps_true": dict(zip(DOF_NAMES, final.tolist()))}


class SafeStop:
    """Ramps the table to rest after a trip while the NS stays frozen (its state untouched)."""

    def __init__(self, cfg: InterlocksConfig) -> None:
        self.mode = cfg.stop_mode
        self.steps = max(1, round(cfg.stop_time / DT))

    def profile(self, u0: np.ndarray) -> np.ndarray:
        """The ramp commands (steps, 6): from u0 to the target along a raised cosine."""
        u0 = np.where(np.isfinite(u0), u0, 0.0)
        target = np.zeros_like(u0) if self.mode == "neutral" else u0
        s = 0.5 * (1.0 - np.cos(np.pi * np.arange(1, self.steps + 1) / self.steps))
        return u0 + np.outer(s, target - u0)

    def run(self, plant, ns, k: int, u0: np.ndarray, on_step=None) -> StopLog:
        """Step ``plant`` through the ramp from step k on, starting at the last applied u0;
        ``ns`` (anything with a ``q`` (6,)) is not stepped, only logged. ``on_step(k, plant,
        ns)`` (a video recorder, a pacer) is called after every stop step too."""
        commands = self.profile(u0)
        n = self.steps
        log = StopLog(t=(k + np.arange(n)) * DT, q_ps=np.full((n, N_DOF), np.nan),
                      q_ps_true=np.full((n, N_DOF), np.nan),
                      lam_ps_true=np.full((n, plant.lam_true.shape[0]), np.nan),
                      u_ps=commands, q_ns=np.full((n, N_DOF), np.nan), mode=self.mode)
        for j in range(n):
            log.q_ps[j] = plant.q
            log.q_ps_true[j] = plant.q_true
            log.lam_ps_true[j] = plant.lam_true
            log.q_ns[j] = ns.q
            try:
                plant.step(commands[j])
            except Exception:  # the stop must end; what was logged is kept
                log.completed = False
                break
            if on_step is not None:
                on_step(k + j, plant, ns)
        return log
