"""Servo-hydraulic legs of the mujoco plant (``hexapod.actuator = "hydraulic"``): per leg a
servo-valve, a double-ended cylinder with a compressible oil column, seal friction and the table
controller on the leg length, compiled and integrated at the physics rate.

Per leg, with x the stroke joint's extension about mid-stroke (m), v its rate, a its
acceleration (MuJoCo's ``qpos``, ``qvel``, ``qacc`` of the slide joint ``leg_i_stroke``) and
s the leg setpoint (m, about the neutral length, after the command path):

Table controller (once per physics step), valve command u (share of full opening):

- ``tvc`` (three-variable): u = K_d (s - x) - K_v v + F_v s' - K_a a + F_a s'';
- ``pid``: u = K_d (e + K_i int e dt + T_d e'), e = s - x.

Spool (position x_v, share of full opening), limited to |x_v| <= ``spool_limit``:

- order 1: x_v' = omega_v (u - x_v);  order 2: x_v'' = omega_v^2 (u - x_v) - 2 zeta_v omega_v x_v'.

Orifice flows with the square-root law (critically lapped four-way valve, K = Q_rated /
sqrt(dP_rated / 2), sqrt~(d) = sign(d) sqrt(|d|)), Q_a into chamber A, Q_b out of chamber B:

- x_v >= 0: Q_a = K x_v sqrt~(P_s - P_a),  Q_b = K x_v sqrt~(P_b - P_r);
- x_v <  0: Q_a = K x_v sqrt~(P_a - P_r),  Q_b = K x_v sqrt~(P_s - P_b).

Chambers (bulk modulus beta, volumes V_a = V_0 + A x, V_b = V_0 - A x, V_0 = dead volume + A
stroke, internal leakage C_l), pressures floored at 0 (cavitation):

- P_a' = beta / V_a (Q_a - A v - C_l (P_a - P_b)),
- P_b' = beta / V_b (A v - Q_b + C_l (P_a - P_b)).

Force on the rod, the leg actuator's force in MuJoCo (positive extends the leg):
F = A (P_a - P_b) - F_f(v), with the seal friction (Coulomb F_c, breakaway F_s, Stribeck
velocity v_s, viscous sigma; tanh(v / v_eps) regularizes the sign at rest)

    F_f(v) = (F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / v_eps) + sigma v.

The spool and the chambers are integrated with ``hydraulic.substeps`` explicit steps per physics
step (the rod's x and v held over the physics step); MuJoCo integrates the mechanics with the
force held. Locked valve, mid-stroke: the oil column is a spring of stiffness
k_h = beta A^2 (1 / V_a + 1 / V_b) = 4 beta A^2 / V_t, V_t = 2 V_0 the oil of both chambers,
and with a moving mass m resonates at omega_h = sqrt(4 beta A^2 / (V_t m)). At full opening and
no load (P_a - P_b = 0, Q_a = Q_b) the rod runs at v_0 = K sqrt((P_s - P_r) / 2) / A.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from bench.config import HydraulicConfig
from bench.rig import N_LEGS

#: Columns of a leg's hydraulic state (the rows of the (N_LEGS, N_STATE) state array).
P_A, P_B, SPOOL, SPOOL_RATE, INTEGRAL = range(5)
N_STATE = 5


class LegParams(NamedTuple):
    """The numbers of one leg model (SI), as the compiled kernels take them."""

    area: float
    chamber_volume: float       # V_0, one chamber at mid-stroke
    bulk_modulus: float
    supply_pressure: float
    return_pressure: float
    flow_coefficient: float     # K, m^3/s per sqrt(Pa) at full opening
    leakage: float
    valve_order: float
    valve_omega: float
    valve_damping: float
    spool_limit: float
    friction_coulomb: float
    friction_static: float
    stribeck_velocity: float
    friction_viscous: float
    friction_smoothing: float
    pid: float                  # 1.0: pid, 0.0: tvc
    gain_displacement: float
    gain_velocity: float
    gain_acceleration: float
    feedforward_velocity: float
    feedforward_acceleration: float
    pid_integral: float
    pid_derivative: float
    substeps: float


def leg_params(cfg: HydraulicConfig, stroke: float) -> LegParams:
    """The LegParams of ``cfg`` for a cylinder of half stroke ``stroke`` (m)."""
    return LegParams(
        area=cfg.area, chamber_volume=cfg.dead_volume + cfg.area * stroke,
        bulk_modulus=cfg.bulk_modulus, supply_pressure=cfg.supply_pressure,
        return_pressure=cfg.return_pressure,
        flow_coefficient=cfg.valve_rated_flow / math.sqrt(cfg.valve_rated_drop / 2),
        leakage=cfg.leakage, valve_order=float(cfg.valve_order),
        valve_omega=2 * math.pi * cfg.valve_frequency, valve_damping=cfg.valve_damping,
        spool_limit=cfg.spool_limit, friction_coulomb=cfg.friction_coulomb,
        friction_static=cfg.friction_static, stribeck_velocity=cfg.stribeck_velocity,
        friction_viscous=cfg.friction_viscous, friction_smoothing=cfg.friction_smoothing,
        pid=1.0 if cfg.controller == "pid" else 0.0, gain_displacement=cfg.gain_displacement,
        gain_velocity=cfg.gain_velocity, gain_acceleration=cfg.gain_acceleration,
        feedforward_velocity=cfg.feedforward_velocity,
        feedforward_acceleration=cfg.feedforward_acceleration, pid_integral=cfg.pid_integral,
        pid_derivative=cfg.pid_derivative, substeps=float(cfg.substeps))


def oil_column_stiffness(p: LegParams, x: float = 0.0) -> float:
    """Stiffness (N/m) of the locked oil column at extension x: beta A^2 (1/V_a + 1/V_b)."""
    a = p.area
    return p.bulk_modulus * a * a * (1.0 / (p.chamber_volume + a * x)
                                     + 1.0 / (p.chamber_volume - a * x))


def no_load_velocity(p: LegParams) -> float:
    """Rod speed (m/s) at full opening and no load: K sqrt((P_s - P_r) / 2) / A."""
    return (p.spool_limit * p.flow_coefficient
            * math.sqrt((p.supply_pressure - p.return_pressure) / 2) / p.area)


def initial_state(p: LegParams, legs: int = N_LEGS) -> np.ndarray:
    """State (legs, N_STATE): both chambers at (P_s + P_r) / 2, spool centred."""
    state = np.zeros((legs, N_STATE))
    state[:, P_A] = state[:, P_B] = 0.5 * (p.supply_pressure + p.return_pressure)
    return state


@numba.njit(cache=True, nogil=True, inline="always")
def _ssqrt(d):
    return math.sqrt(d) if d >= 0.0 else -math.sqrt(-d)


@numba.njit(cache=True, nogil=True)
def friction(p, v):
    """Seal friction force F_f(v) (N), opposing the rod velocity v (m/s)."""
    r = v / p.stribeck_velocity
    level = p.friction_coulomb + (p.friction_static - p.friction_coulomb) * math.exp(-r * r)
    return level * math.tanh(v / p.friction_smoothing) + p.friction_viscous * v


@numba.njit(cache=True, nogil=True)
def valve_command(p, st, j, error, error_rate, v, a, ref_v, ref_a, dt):
    """Valve command u of leg j (share of full opening) from the table controller; ``dt`` is the
    controller's period (the pid integrator's step)."""
    if p.pid != 0.0:
        st[j, INTEGRAL] += error * dt
        return p.gain_displacement * (error + p.pid_integral * st[j, INTEGRAL]
                                      + p.pid_derivative * error_rate)
    return (p.gain_displacement * error - p.gain_velocity * v + p.feedforward_velocity * ref_v
            - p.gain_acceleration * a + p.feedforward_acceleration * ref_a)


@numba.njit(cache=True, nogil=True)
def valve_cylinder(p, st, j, u, x, v, dt):
    """Advance leg j's spool and chambers by ``dt`` (in ``p.substeps`` steps) with the valve
    command u and the rod at extension x, velocity v (held); return the rod force (N)."""
    n = int(p.substeps)
    h = dt / n
    a = p.area
    va = p.chamber_volume + a * x
    vb = p.chamber_volume - a * x
    ka = p.bulk_modulus / va
    kb = p.bulk_modulus / vb
    ps, pr, k = p.supply_pressure, p.return_pressure, p.flow_coefficient
    lim = p.spool_limit
    w = p.valve_omega
    lag = 1.0 - math.exp(-w * h)
    pa, pb = st[j, P_A], st[j, P_B]
    xv, xvd = st[j, SPOOL], st[j, SPOOL_RATE]
    for _ in range(n):
        if p.valve_order == 1.0:
            xv += lag * (u - xv)
        else:
            xvd += h * (w * w * (u - xv) - 2.0 * p.valve_damping * w * xvd)
            xv += h * xvd
        if xv > lim:
            xv, xvd = lim, 0.0
        elif xv < -lim:
            xv, xvd = -lim, 0.0
        if xv >= 0.0:
            qa = k * xv * _ssqrt(ps - pa)
            qb = k * xv * _ssqrt(pb - pr)
        else:
            qa = k * xv * _ssqrt(pa - pr)
            qb = k * xv * _ssqrt(ps - pb)
        leak = p.leakage * (pa - pb)
        pa += h * ka * (qa - a * v - leak)
        pb += h * kb * (a * v - qb + leak)
        if pa < 0.0:
            pa = 0.0
        if pb < 0.0:
            pb = 0.0
    st[j, P_A], st[j, P_B] = pa, pb
    st[j, SPOOL], st[j, SPOOL_RATE] = xv, xvd
    return a * (pa - pb) - friction(p, v)


@numba.njit(cache=True, nogil=True)
def step_legs(p, st, qpos, qpos_adr, qvel, qacc, dof_adr, ref, ref_v, ref_a, ctrl, leg0, force,
              dt):
    """One physics step of the six legs: controller, valve and chambers over ``dt``; the rod
    forces into ``force`` (N_LEGS,) and the leg actuators' ``ctrl[leg0 + j]``."""
    for j in range(ref.shape[0]):
        x = qpos[qpos_adr[j]]
        v = qvel[dof_adr[j]]
        a = qacc[dof_adr[j]]
        u = valve_command(p, st, j, ref[j] - x, ref_v[j] - v, v, a, ref_v[j], ref_a[j], dt)
        f = valve_cylinder(p, st, j, u, x, v, dt)
        force[j] = f
        ctrl[leg0 + j] = f
