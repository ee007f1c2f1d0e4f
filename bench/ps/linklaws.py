"""Rate-dependent force laws of one link: viscous (linear and power-law) dampers, Kelvin-Voigt
links and Spencer et al.'s MR damper.

A *link* joins two anchors; its elongation delta (m) is its length minus its reference length
and its rate d(delta)/dt (m/s). Each law returns the axial force T (N, positive = tension,
pulling the two anchors together), for n links at once, with per-link parameters.

Laws
----
``viscous`` (:class:`Viscous`): the fluid-viscous power law ::

    T = c |v|^alpha sign(v),   0 < alpha <= 2,   v = d(delta)/dt,

c (field ``damping``) in N (s/m)^alpha; alpha = 1 is the linear dashpot T = c v (c in
N s/m). Fluid viscous
dampers are built with alpha about 0.3-1 (Constantinou and Symans 1992);
alpha up to 2 covers the orifice (quadratic) law.

``kelvin_voigt`` (:class:`KelvinVoigt`): a spring and a dashpot in parallel, with pretension ::

    T = f0 + k delta + c v,     or   T = max(0, f0 + k delta + c v) if tension_only,

with f0, k, c the fields ``pretension``, ``stiffness``, ``damping`` (the names of a link's
fields in bench/rig.py): the bench's cord laws ``linear`` (c = 0) and ``tension_only`` of
bench/ps/cordlaw.py as special cases, and a cord-like link that also dissipates.

``mr_damper`` (:class:`MRDamper`): the phenomenological model of Spencer, Dyke, Sain and
Carlson, "Phenomenological model for magnetorheological dampers", J. Eng. Mech. 123(3),
230-238, 1997 (the model it proposes, a Bouc-Wen element with an internal dashpot c1 in
series), with x = delta ::

    T  = c1 dy/dt + k1 (x - x0)
    dy/dt = (alpha z + c0 dx/dt + k0 (x - y)) / (c0 + c1)
    dz/dt = -gamma |r| z |z|^(n-1) - beta r |z|^n + A r,        r = dx/dt - dy/dt
    alpha = alpha_a + alpha_b u,   c1 = c1a + c1b u,   c0 = c0a + c0b u
    du/dt = -eta (u - v_cmd)

with the command voltage v_cmd (V) constant or a piecewise-constant schedule and u (V) the
first-order lag of the current driver and the fluid. Defaults: the paper's Table 1 (identified
on a Lord prototype damper at 0-2.25 V), converted from N, cm to N, m. The model is trusted
only where it was identified, so a command outside [0, :data:`MR_VOLTAGE_MAX`] is refused.
``force_scale`` s multiplies the force parameters (c0a, c0b, c1a, c1b, k0, k1, alpha_a,
alpha_b): every force of the model scales by s exactly and its kinematics (x0, gamma, beta,
A, n, eta) stay the paper's. The default s = 1: the model's peak forces under the paper's test
stroke (15 mm at 2.5 Hz), 0.6 kN at 0 V and 1.7 kN at 2.25 V as the tests measure them, are
already of the order of this rig's cord forces (pretension about 1.7 kN), so no scaling is
needed to reach them.
-k1 x0 (about -72 N) is the accumulator's push at delta = 0: the layout should put delta = 0 at
the damper's mid-stroke.

Time stepping (once per control step, dt = DT = 1/2048 s)
--------------------------------------------------------
The viscous and Kelvin-Voigt laws are algebraic in the current sample. The MR damper's state
(z, y, u) is integrated over each control step by the classical fourth-order Runge-Kutta
scheme on m equal sub-steps, with delta(t) inside the step the cubic Hermite interpolant of the
two samples (delta, d(delta)/dt) at its ends (error O(dt^4) for a smooth stroke) and the
command held over the step. The ODE is stiff: its Jacobian's largest rate is bounded by ::

    lambda = (gamma + |beta|) n |r| zm^(n-1) + (A + (gamma + |beta|) zm^n) alpha / (c0 + c1)
             + k0 / (c0 + c1) + eta,         zm = max(|z|, (A / (gamma + |beta|))^(1/n)),

with |r| bounded over the step by the interpolant's largest speed (so a sample that jumps
gets the sub-steps its jump needs) plus |dy/dt| at the start,

about 1.3e4 1/s for the paper's parameters at 2.25 V and 0.1 m/s (lambda dt = 6: explicit
schemes at dt alone are unstable; RK4 is stable for lambda h < 2.78 on the real axis). So m is
chosen at every step as ceil(lambda dt / :data:`MR_RATE_STEP`), lambda h <= 0.5, at most
:data:`MR_MAX_SUBSTEPS`: stable with a margin of 5, and accurate (the tests measure the force
within 2e-5 of its peak against ``scipy.integrate.solve_ivp``, Radau, rtol 1e-9). About 11
sub-steps at 2.25 V and 6 at 0 V for a 63 mm/s stroke, 57 at 0.5 m/s; the count used is kept
in the state for diagnostics. Beyond the cap (a speed bound above about 10 m/s with Table 1,
or a sample that jumps more than about 2 mm from the last) stability is no longer guaranteed;
a 9 mm jump still stays bounded (tested). Reset the law at the true first sample.

Native split (what the plant's MuJoCo carries)
----------------------------------------------
Every law returns, per link, besides the tension T the native stiffness k_n (N/m) and damping
c_n (N s/m) and the offset, with the identity at the sample ::

    T = k_n delta + c_n d(delta)/dt + offset                    (exact)

A link is then a MuJoCo ``general`` actuator on its tendon of force ``ctrl + k_n l0 - k_n L -
c_n dL/dt`` (biasprm = (k_n l0, -k_n, -c_n), as the cords', models/scene.py ``cord_values``) with
``ctrl = -offset`` set once per control step: k_n and c_n act at every physics step (and MuJoCo's
implicit integrators see c_n), the offset is held over the control step. The split:

- ``viscous``: k_n = 0, c_n = c alpha max(|v|, v_lin)^(alpha - 1), the law's tangent at the
  sample (regularised below ``v_lin``); alpha = 1 gives c_n = c and offset = 0, exact at every
  physics step. For alpha != 1 the error inside a step is the Taylor remainder
  T(v) - T(v_k) - c_n (v - v_k) = O(|dv|^2) for |v_k| > v_lin.
- ``kelvin_voigt``: k_n = k, c_n = c, offset = f0: exact at every physics step (the clamp of a
  tension-only link is the actuator's ``forcerange`` <= 0, as the cords').
- ``mr_damper``: k_n = k1 + c1 k0 / (c0 + c1) and c_n = c0 c1 / (c0 + c1), the linear parts
  of T in (x, dx/dt) at fixed (z, y) (c_n is the damper's instantaneous viscous coefficient);
  offset = c1 (alpha z - k0 y) / (c0 + c1) - k1 x0 carries the hysteretic and internal states.
  The error inside a control step is the change of the offset over it (at most its change
  from one sample to the next where it is monotone over the step). For the paper's stroke
  (15 mm, 2.5 Hz) and 8 physics steps per control step the tests measure 2.8 % of the peak
  force at 0 V and 2.5 % at 2.25 V, against 3.3 % and 2.7 % if the whole force were held: the
  Bouc-Wen branch's fast turn at each reversal dominates, and the native part's main gain is
  that MuJoCo's implicit integrators see c_n. With one physics step per control step (the
  bench's default ``hexapod.timestep``) MuJoCo evaluates the force only at the samples, where
  the split is exact. k_n and c_n depend on u, so they change while the voltage does.

A plant whose tendon gains stay fixed keeps any (k_n, c_n) it likes (e.g. those of
:func:`law_reset`) and sets offset = T - k_n delta - c_n d(delta)/dt (:func:`resplit`).

API for a compiled caller (no allocation per step)
--------------------------------------------------
``kinds`` (n,) int64 of :data:`VISCOUS`, :data:`KELVIN_VOIGT`, :data:`MR_DAMPER`;
``params`` (n, :data:`N_PARAMS`) float64, a row per link from :meth:`Viscous.row` etc. (columns
``P_*``); ``state`` (n, :data:`N_STATE`) float64 (columns ``S_*``); voltage schedules padded to
(n, M) by :func:`schedules` ::

    law_reset(kinds, params, state, delta, delta_dot, command, native_k, native_c, offset, tension)
    schedule_command(times, volts, counts, t, command)      # the command held from t on
    law_step(kinds, params, state, delta, delta_dot, command, dt,
             native_k, native_c, offset, tension)           # advance to the new sample

:class:`LinkLaws` wraps them for Python callers (the twin, tests) and :func:`stroke_loop`
returns the loop of one law under a sinusoidal stroke.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass
from typing import Any, ClassVar

import numba
import numpy as np

from bench.config import DT, coerce, param
from bench.errors import ConfigError

#: Law names, in the order of their codes.
KINDS = ("viscous", "kelvin_voigt", "mr_damper")
VISCOUS, KELVIN_VOIGT, MR_DAMPER = 0, 1, 2

#: Columns of a ``viscous`` row of ``params``.
P_VIS_C, P_VIS_ALPHA, P_VIS_V_LIN = 0, 1, 2
#: Columns of a ``kelvin_voigt`` row.
P_KV_F0, P_KV_K, P_KV_C, P_KV_TENSION_ONLY = 0, 1, 2, 3
#: Columns of an ``mr_damper`` row (SI, force parameters already scaled).
(P_MR_C0A, P_MR_C0B, P_MR_K0, P_MR_C1A, P_MR_C1B, P_MR_K1, P_MR_X0, P_MR_ALPHA_A, P_MR_ALPHA_B,
 P_MR_GAMMA, P_MR_BETA, P_MR_A, P_MR_N, P_MR_ETA) = range(14)
#: Width of ``params``.
N_PARAMS = 14

#: Columns of ``state``: the MR damper's Bouc-Wen variable z (m), internal displacement y (m),
#: filtered voltage u (V), the last sample of delta (m) and of its rate (m/s), and the number of
#: RK4 sub-steps of the last step (diagnostic). Unused by the algebraic laws.
S_Z, S_Y, S_U, S_X, S_V, S_SUBSTEPS = range(6)
#: Width of ``state``.
N_STATE = 6

#: Largest MR command voltage, V: Spencer et al. (1997) identified Table 1 from tests at 0,
#: 0.75, 1.5 and 2.25 V; 2.25 V is the largest input of their tests.
MR_VOLTAGE_MAX = 2.25
#: Target lambda h of an RK4 sub-step of the MR ODE (RK4's real stability bound is 2.785).
MR_RATE_STEP = 0.5
#: Cap on the RK4 sub-steps per control step (reached only above about 10 m/s with Table 1).
MR_MAX_SUBSTEPS = 1024

_CM = 1.0e-2  # m per cm: Table 1 of Spencer et al. (1997) is in N, cm, s, V.


class _Law:
    """Validation shared by the laws: every field checked by :func:`bench.config.coerce`
    against its unit and range, then :meth:`_check` for the cross-field rules."""

    KIND: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for name, value in _checked(type(self), {f.name: getattr(self, f.name)
                                                 for f in dataclasses.fields(self)},
                                    "link").items():
            object.__setattr__(self, name, value)

    def _check(self, key: str) -> None:
        """Cross-field rules; raise ConfigError naming ``key.field``."""

    def row(self) -> np.ndarray:
        """The law's row of ``params`` (:data:`N_PARAMS`,), SI."""
        raise NotImplementedError


def _checked(cls: type, values: dict[str, Any], key: str) -> dict[str, Any]:
    """``values`` checked field by field (``key.field`` in each error) and across fields."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(f"{key}.{unknown[0]}", f"is not a field of the {cls.KIND} law; it has "
                                                 f"{', '.join(fields)}")
    out = {name: coerce(f"{key}.{name}", values[name], hints[name], fields[name].metadata)
           for name in values}
    probe = object.__new__(cls)
    for f in dataclasses.fields(cls):
        object.__setattr__(probe, f.name, out.get(f.name, f.default))
    probe._check(key)
    return out


@dataclass(frozen=True)
class Viscous(_Law):
    """Fluid-viscous damper T = c |v|^alpha sign(v) (alpha = 1: linear dashpot T = c v)."""

    KIND: ClassVar[str] = "viscous"
    damping: float = param(150.0, unit="N (s/m)^alpha", ge=0,
                     source="assumed (about 5 % of critical damping of the 550 kg box's "
                            "slowest pendulum mode, 0.44 Hz, by one damper)",
                           doc="damping coefficient c")
    alpha: float = param(1.0, unit="-", gt=0, le=2,
                         source="assumed (linear; fluid viscous dampers 0.3-1, Constantinou "
                                "and Symans 1992)",
                         doc="velocity exponent")
    v_lin: float = param(1.0e-3, unit="m/s", gt=0, source="assumed",
                         doc="speed below which the native damping is the tangent at v_lin "
                             "(the split only; the force is the power law at every speed)")

    def row(self) -> np.ndarray:
        r = np.zeros(N_PARAMS)
        r[[P_VIS_C, P_VIS_ALPHA, P_VIS_V_LIN]] = self.damping, self.alpha, self.v_lin
        return r


@dataclass(frozen=True)
class KelvinVoigt(_Law):
    """Spring and dashpot in parallel with pretension: T = f0 + k delta + c v."""

    KIND: ClassVar[str] = "kelvin_voigt"
    pretension: float = param(0.0, unit="N", source="assumed (the layout sets it, e.g. to "
                                                    "balance gravity)",
                              doc="pretension f0, the tension at delta = 0")
    stiffness: float = param(1.0e4, unit="N/m", ge=0, source="assumed (the cords' stiffness, "
                                                             "docs/design.md §4)",
                             doc="stiffness k")
    damping: float = param(40.0, unit="N s/m", ge=0, source="assumed", doc="damping coefficient c")
    tension_only: bool = param(False, unit="-", source="assumed",
                               doc="true: T = max(0, ...), never pushes (a slack cord)")

    def row(self) -> np.ndarray:
        r = np.zeros(N_PARAMS)
        r[[P_KV_F0, P_KV_K, P_KV_C, P_KV_TENSION_ONLY]] = (self.pretension, self.stiffness,
                                                           self.damping,
                                                           float(self.tension_only))
        return r


_T1 = "Spencer et al. 1997, Table 1"


@dataclass(frozen=True)
class MRDamper(_Law):
    """Spencer et al.'s (1997) phenomenological MR damper; defaults their Table 1 in SI."""

    KIND: ClassVar[str] = "mr_damper"
    c0a: float = param(21.0e2, unit="N s/m", ge=0, source=f"{_T1}: 21.0 N s/cm",
                       doc="viscous damping at large velocity, at 0 V")
    c0b: float = param(3.50e2, unit="N s/(m V)", ge=0, source=f"{_T1}: 3.50 N s/(cm V)",
                       doc="its increase per volt")
    k0: float = param(46.9e2, unit="N/m", ge=0, source=f"{_T1}: 46.9 N/cm",
                      doc="stiffness at large velocity")
    c1a: float = param(283.0e2, unit="N s/m", gt=0, source=f"{_T1}: 283 N s/cm",
                       doc="viscous damping for force roll-off at low velocity, at 0 V")
    c1b: float = param(2.95e2, unit="N s/(m V)", ge=0, source=f"{_T1}: 2.95 N s/(cm V)",
                       doc="its increase per volt")
    k1: float = param(5.00e2, unit="N/m", ge=0, source=f"{_T1}: 5.00 N/cm",
                      doc="accumulator stiffness")
    x0: float = param(14.3e-2, unit="m", source=f"{_T1}: 14.3 cm",
                      doc="initial displacement of the accumulator spring k1")
    alpha_a: float = param(140.0e2, unit="N/m", ge=0, source=f"{_T1}: 140 N/cm",
                           doc="Bouc-Wen force gain at 0 V")
    alpha_b: float = param(695.0e2, unit="N/(m V)", ge=0, source=f"{_T1}: 695 N/(cm V)",
                           doc="its increase per volt")
    gamma: float = param(363.0e4, unit="1/m^n", gt=0, source=f"{_T1}: 363 cm^-2 (n = 2)",
                         doc="Bouc-Wen shape parameter on |r| (Spencer's naming)")
    beta: float = param(363.0e4, unit="1/m^n", source=f"{_T1}: 363 cm^-2 (n = 2)",
                        doc="Bouc-Wen shape parameter on r; |beta| <= gamma")
    A: float = param(301.0, unit="-", gt=0, source=f"{_T1}: 301", doc="Bouc-Wen gain")
    n: float = param(2.0, unit="-", ge=1, le=10, source=f"{_T1}: 2",
                     doc="Bouc-Wen exponent (gamma and beta are in 1/m^n)")
    eta: float = param(190.0, unit="1/s", gt=0, source=f"{_T1}: 190 s^-1",
                       doc="rate of the first-order filter of the voltage")
    voltage: float = param(0.0, unit="V", ge=0, le=MR_VOLTAGE_MAX,
                           source="assumed (passive-off; the model holds for 0-2.25 V, "
                                  f"{_T1})", doc="command voltage from t = 0")
    voltage_schedule: tuple[tuple[float, float], ...] = param(
        (), unit="(s, V)", source="assumed",
        doc="switches (t_j, v_j): the command becomes v_j at t_j, times > 0 increasing")
    force_scale: float = param(1.0, unit="-", gt=0,
                               source="assumed (the model's 0.6-1.7 kN peaks are the rig's force "
                                      "level already)",
                               doc="factor on the force parameters c0a, c0b, c1a, c1b, k0, k1, "
                                   "alpha_a, alpha_b")

    def _check(self, key: str) -> None:
        if abs(self.beta) > self.gamma:
            raise ConfigError(f"{key}.beta", f"must satisfy |beta| <= gamma = {self.gamma:g} "
                                             f"(a bounded Bouc-Wen loop), got {self.beta:g}")
        last = 0.0
        for j, pair in enumerate(self.voltage_schedule):
            where = f"{key}.voltage_schedule[{j}]"
            if len(pair) != 2:
                raise ConfigError(where, f"must be a pair (time s, voltage V), got {len(pair)} "
                                         "entries")
            t, v = pair
            if not t > last:
                raise ConfigError(where, f"times must be > 0 and increasing, got {t:g} s "
                                         f"after {last:g} s")
            if not 0.0 <= v <= MR_VOLTAGE_MAX:
                raise ConfigError(where, f"voltage must be in [0, {MR_VOLTAGE_MAX:g}] V (the "
                                         f"range Spencer et al. 1997 identified), got {v:g} V")
            last = t

    def row(self) -> np.ndarray:
        s = self.force_scale
        r = np.zeros(N_PARAMS)
        r[P_MR_C0A], r[P_MR_C0B], r[P_MR_K0] = s * self.c0a, s * self.c0b, s * self.k0
        r[P_MR_C1A], r[P_MR_C1B], r[P_MR_K1] = s * self.c1a, s * self.c1b, s * self.k1
        r[P_MR_ALPHA_A], r[P_MR_ALPHA_B] = s * self.alpha_a, s * self.alpha_b
        r[P_MR_X0], r[P_MR_GAMMA], r[P_MR_BETA] = self.x0, self.gamma, self.beta
        r[P_MR_A], r[P_MR_N], r[P_MR_ETA] = self.A, self.n, self.eta
        return r

    def schedule(self) -> tuple[np.ndarray, np.ndarray]:
        """(times (M,) s, voltages (M,) V) of the command, the first at t = 0."""
        pairs = ((0.0, self.voltage),) + tuple(self.voltage_schedule)
        return (np.array([p[0] for p in pairs], float), np.array([p[1] for p in pairs], float))


LAW_CLASSES: dict[str, type[_Law]] = {"viscous": Viscous, "kelvin_voigt": KelvinVoigt,
                                      "mr_damper": MRDamper}

Law = Viscous | KelvinVoigt | MRDamper


def build_law(kind: Any, fields: dict[str, Any], key: str) -> Law:
    """The law ``kind`` with ``fields`` (e.g. a TOML table), validated; every error is a
    :class:`bench.errors.ConfigError` naming ``key.field`` (``key`` e.g.
    ``"specimen.links[2]"``), or ``key.law`` for an unknown kind."""
    if kind not in LAW_CLASSES:
        raise ConfigError(f"{key}.law", f"must be one of {', '.join(KINDS)}; got {kind!r}")
    cls = LAW_CLASSES[kind]
    return cls(**_checked(cls, dict(fields), key))


def native_clamp(laws: typing.Sequence[Law]) -> np.ndarray:
    """(n,) bool: the links whose actuator clamps its force to tension (``forcerange``)."""
    return np.array([isinstance(law, KelvinVoigt) and law.tension_only for law in laws])


def schedules(laws: typing.Sequence[Law]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The command schedules padded to (n, M): times (s), voltages (V) and counts (n,) int64
    (one entry, 0 V at t = 0, for a law without a voltage)."""
    pairs = [law.schedule() if isinstance(law, MRDamper) else (np.zeros(1), np.zeros(1))
             for law in laws]
    m = max((len(t) for t, _ in pairs), default=1)
    times = np.full((len(laws), m), np.inf)
    volts = np.zeros((len(laws), m))
    counts = np.zeros(len(laws), np.int64)
    for i, (t, v) in enumerate(pairs):
        times[i, :len(t)], volts[i, :len(v)], counts[i] = t, v, len(t)
    return times, volts, counts


# ---------------------------------------------------------------------------------------------
# Kernels


@numba.njit(cache=True, nogil=True)
def schedule_command(times, volts, counts, t, command):
    """command (n,) <- each link's scheduled voltage at time ``t`` (s): the value of the last
    switch with times[i, j] <= t. Call it with t = k DT before :func:`law_step` advances from
    sample k to k + 1 (the command is held over that step)."""
    for i in range(counts.shape[0]):
        v = volts[i, 0]
        for j in range(1, counts[i]):
            if times[i, j] <= t:
                v = volts[i, j]
            else:
                break
        command[i] = v


@numba.njit(cache=True, nogil=True, inline="always")
def _mr_rates(p, x, xd, z, y, u, cmd):
    """(dz/dt, dy/dt, du/dt) of the MR model at displacement x, velocity xd."""
    c0 = p[P_MR_C0A] + p[P_MR_C0B] * u
    c1 = p[P_MR_C1A] + p[P_MR_C1B] * u
    al = p[P_MR_ALPHA_A] + p[P_MR_ALPHA_B] * u
    yd = (al * z + c0 * xd + p[P_MR_K0] * (x - y)) / (c0 + c1)
    r = xd - yd
    az = abs(z)
    n = p[P_MR_N]
    azn1 = az ** (n - 1.0)
    zd = -p[P_MR_GAMMA] * abs(r) * z * azn1 - p[P_MR_BETA] * r * az * azn1 + p[P_MR_A] * r
    return zd, yd, -p[P_MR_ETA] * (u - cmd)


@numba.njit(cache=True, nogil=True, inline="always")
def _hermite(x0, v0, x1, v1, dt, s):
    """Cubic Hermite interpolant through (x0, v0) at s = 0 and (x1, v1) at s = 1: (x, dx/dt)."""
    s2 = s * s
    s3 = s2 * s
    x = ((2 * s3 - 3 * s2 + 1) * x0 + (s3 - 2 * s2 + s) * dt * v0 + (-2 * s3 + 3 * s2) * x1
         + (s3 - s2) * dt * v1)
    xd = ((6 * s2 - 6 * s) * x0 + (3 * s2 - 4 * s + 1) * dt * v0 + (-6 * s2 + 6 * s) * x1
          + (3 * s2 - 2 * s) * dt * v1) / dt
    return x, xd


@numba.njit(cache=True, nogil=True)
def _mr_substeps(p, z, y, u, x0, x1, v0, v1, cmd, dt):
    """RK4 sub-steps for one control step (the stiffness bound of the module docstring).

    |r| is bounded by the Hermite interpolant's largest speed plus |dy/dt| at the start: with
    the secant m = (x1 - x0) / dt, dx/dt(s) = m + (v0 - m)(1 - 4s + 3s^2) + (v1 - m)(3s^2 - 2s)
    and both brackets lie in [-1, 1] on [0, 1], so |dx/dt| <= |m| + |v0 - m| + |v1 - m| (about
    |v| for consistent samples, the jump's speed for a sample that jumps)."""
    g = p[P_MR_GAMMA] + abs(p[P_MR_BETA])
    n = p[P_MR_N]
    hi, lo = max(u, cmd), min(u, cmd)  # u moves between them over the step
    c0 = p[P_MR_C0A] + p[P_MR_C0B] * hi
    cs = p[P_MR_C0A] + p[P_MR_C1A] + (p[P_MR_C0B] + p[P_MR_C1B]) * lo  # c0 + c1, smallest
    al = p[P_MR_ALPHA_A] + p[P_MR_ALPHA_B] * hi
    zm = max(abs(z), (p[P_MR_A] / g) ** (1.0 / n))
    yd = abs(al * z + c0 * v0 + p[P_MR_K0] * (x0 - y)) / cs
    m = (x1 - x0) / dt
    r = abs(m) + abs(v0 - m) + abs(v1 - m) + yd
    lam = (g * n * r * zm ** (n - 1.0) + (p[P_MR_A] + g * zm ** n) * al / cs
           + p[P_MR_K0] / cs + p[P_MR_ETA])
    count = int(math.ceil(lam * dt / MR_RATE_STEP))
    return min(max(count, 1), MR_MAX_SUBSTEPS)


@numba.njit(cache=True, nogil=True, inline="always")
def _mr_force(p, s, x, xd, native_k, native_c, offset, tension, i):
    """T, k_n, c_n and the offset of link i from its state row ``s`` at (x, xd)."""
    u = s[S_U]
    c0 = p[P_MR_C0A] + p[P_MR_C0B] * u
    c1 = p[P_MR_C1A] + p[P_MR_C1B] * u
    al = p[P_MR_ALPHA_A] + p[P_MR_ALPHA_B] * u
    cs = c0 + c1
    kn = p[P_MR_K1] + c1 * p[P_MR_K0] / cs
    cn = c0 * c1 / cs
    off = c1 * (al * s[S_Z] - p[P_MR_K0] * s[S_Y]) / cs - p[P_MR_K1] * p[P_MR_X0]
    native_k[i] = kn
    native_c[i] = cn
    offset[i] = off
    tension[i] = kn * x + cn * xd + off


@numba.njit(cache=True, nogil=True)
def _mr_advance(p, s, x1, v1, cmd, dt):
    """Integrate the state row ``s`` of one MR link from its last sample to (x1, v1)."""
    x0, v0 = s[S_X], s[S_V]
    z, y, u = s[S_Z], s[S_Y], s[S_U]
    m = _mr_substeps(p, z, y, u, x0, x1, v0, v1, cmd, dt)
    h = 1.0 / m
    for j in range(m):
        sa = j * h
        xa, xda = _hermite(x0, v0, x1, v1, dt, sa)
        xb, xdb = _hermite(x0, v0, x1, v1, dt, sa + 0.5 * h)
        xc, xdc = _hermite(x0, v0, x1, v1, dt, sa + h)
        hd = h * dt
        k1z, k1y, k1u = _mr_rates(p, xa, xda, z, y, u, cmd)
        k2z, k2y, k2u = _mr_rates(p, xb, xdb, z + 0.5 * hd * k1z, y + 0.5 * hd * k1y,
                                  u + 0.5 * hd * k1u, cmd)
        k3z, k3y, k3u = _mr_rates(p, xb, xdb, z + 0.5 * hd * k2z, y + 0.5 * hd * k2y,
                                  u + 0.5 * hd * k2u, cmd)
        k4z, k4y, k4u = _mr_rates(p, xc, xdc, z + hd * k3z, y + hd * k3y, u + hd * k3u, cmd)
        z += hd / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        y += hd / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        u += hd / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
    s[S_Z] = z
    s[S_Y] = y
    s[S_U] = u
    s[S_X] = x1
    s[S_V] = v1
    s[S_SUBSTEPS] = m


@numba.njit(cache=True, nogil=True, inline="always")
def _algebraic(kind, p, x, xd, native_k, native_c, offset, tension, i):
    """The viscous and Kelvin-Voigt laws at one sample."""
    if kind == VISCOUS:
        c, a = p[P_VIS_C], p[P_VIS_ALPHA]
        t = c * abs(xd) ** a
        if xd < 0.0:
            t = -t
        cn = c * a * max(abs(xd), p[P_VIS_V_LIN]) ** (a - 1.0)
        native_k[i] = 0.0
        native_c[i] = cn
        offset[i] = t - cn * xd
        tension[i] = t
    else:
        t = p[P_KV_F0] + p[P_KV_K] * x + p[P_KV_C] * xd
        if p[P_KV_TENSION_ONLY] != 0.0 and t < 0.0:
            t = 0.0
        native_k[i] = p[P_KV_K]
        native_c[i] = p[P_KV_C]
        offset[i] = p[P_KV_F0]
        tension[i] = t


@numba.njit(cache=True, nogil=True)
def law_step(kinds, params, state, delta, delta_dot, command, dt, native_k, native_c, offset,
             tension):
    """Advance every link to the new sample, in place.

    ``kinds`` (n,) int64 law codes; ``params`` (n, N_PARAMS); ``state`` (n, N_STATE), updated;
    ``delta`` (n,) m and ``delta_dot`` (n,) m/s the new sample; ``command`` (n,) V the MR
    voltage command held since the last sample (ignored by the other laws); ``dt`` s the time
    since the last sample. Outputs (n,): ``native_k`` N/m, ``native_c`` N s/m, ``offset`` N
    and ``tension`` N, with tension = native_k delta + native_c delta_dot + offset except where
    a tension-only Kelvin-Voigt link is clamped at 0.
    """
    for i in range(kinds.shape[0]):
        p = params[i]
        if kinds[i] == MR_DAMPER:
            s = state[i]
            _mr_advance(p, s, delta[i], delta_dot[i], command[i], dt)
            _mr_force(p, s, delta[i], delta_dot[i], native_k, native_c, offset, tension, i)
        else:
            _algebraic(kinds[i], p, delta[i], delta_dot[i], native_k, native_c, offset,
                       tension, i)


@numba.njit(cache=True, nogil=True)
def law_reset(kinds, params, state, delta, delta_dot, command, native_k, native_c, offset,
              tension):
    """Rest state at the sample (delta, delta_dot), and the outputs there (as :func:`law_step`).

    An MR link starts with z = 0, y = delta (no internal strain) and u = command (the driver
    settled on its first command before the test: assumed).
    """
    for i in range(kinds.shape[0]):
        s = state[i]
        s[:] = 0.0
        if kinds[i] == MR_DAMPER:
            s[S_Y] = delta[i]
            s[S_U] = command[i]
            s[S_X] = delta[i]
            s[S_V] = delta_dot[i]
            _mr_force(params[i], s, delta[i], delta_dot[i], native_k, native_c, offset,
                      tension, i)
        else:
            _algebraic(kinds[i], params[i], delta[i], delta_dot[i], native_k, native_c,
                       offset, tension, i)


@numba.njit(cache=True, nogil=True)
def resplit(native_k, native_c, delta, delta_dot, tension, offset):
    """offset (n,) <- tension - native_k delta - native_c delta_dot: the remainder for tendon
    gains the plant holds fixed (the tension of a clamped link included)."""
    for i in range(delta.shape[0]):
        offset[i] = tension[i] - native_k[i] * delta[i] - native_c[i] * delta_dot[i]


# ---------------------------------------------------------------------------------------------
# Python wrapper


class LinkLaws:
    """The laws of n links with their state and command schedules, for Python callers.

    ``reset(delta, delta_dot)`` goes to the rest state at that sample (step count 0);
    ``step(delta, delta_dot)`` advances by one control step ``dt`` to the new sample (step
    count k + 1, the command held over the step being the schedule's at k dt) and returns
    :attr:`tension` (n,), N; :attr:`native_k`, :attr:`native_c`, :attr:`offset` (n,) are the
    native split of the same sample. Buffers are preallocated and updated in place.
    """

    def __init__(self, laws: typing.Sequence[Law], dt: float = DT) -> None:
        self.laws = tuple(laws)
        n = len(self.laws)
        self.dt = float(dt)
        self.kinds = np.array([KINDS.index(law.KIND) for law in self.laws], np.int64)
        self.params = np.array([law.row() for law in self.laws]).reshape(n, N_PARAMS)
        self.state = np.zeros((n, N_STATE))
        self.times, self.volts, self.counts = schedules(self.laws)
        self.clamped = native_clamp(self.laws)
        self.command = np.zeros(n)
        self.native_k = np.zeros(n)
        self.native_c = np.zeros(n)
        self.offset = np.zeros(n)
        self.tension = np.zeros(n)
        self.steps = 0
        self.reset(np.zeros(n), np.zeros(n))

    def reset(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """Rest state at (delta, delta_dot) (n,); returns the tension (n,), N."""
        self.steps = 0
        schedule_command(self.times, self.volts, self.counts, 0.0, self.command)
        law_reset(self.kinds, self.params, self.state, np.asarray(delta, float),
                  np.asarray(delta_dot, float), self.command, self.native_k, self.native_c,
                  self.offset, self.tension)
        return self.tension

    def step(self, delta: np.ndarray, delta_dot: np.ndarray) -> np.ndarray:
        """Advance one control step to the sample (delta, delta_dot) (n,); the tension (n,)."""
        schedule_command(self.times, self.volts, self.counts, self.steps * self.dt,
                         self.command)
        law_step(self.kinds, self.params, self.state, np.asarray(delta, float),
                 np.asarray(delta_dot, float), self.command, self.dt, self.native_k,
                 self.native_c, self.offset, self.tension)
        self.steps += 1
        return self.tension


def stroke_loop(law: Law, amplitude: float, frequency: float, cycles: float = 3.0,
                dt: float = DT) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The loop of ``law`` under the stroke delta = X sin(2 pi f t), from rest at t = 0.

    Returns (t, delta, delta_dot, tension), each (K + 1,), t = k dt for k = 0 .. K,
    K = round(cycles / (f dt)); SI units.
    """
    steps = int(round(cycles / (frequency * dt)))
    w = 2.0 * math.pi * frequency
    t = np.arange(steps + 1) * dt
    delta = amplitude * np.sin(w * t)
    rate = amplitude * w * np.cos(w * t)
    tension = np.empty(steps + 1)
    laws = LinkLaws([law], dt)
    tension[0] = laws.reset(delta[:1], rate[:1])[0]
    for k in range(1, steps + 1):
        tension[k] = laws.step(delta[k:k + 1], rate[k:k + 1])[0]
    return t, delta, rate, tension
