"""Energy monitor of the interface: the work each substructure receives, and the spurious
energy the coupling (delay, model mismatch) creates or destroys.

The links' generalized force on a body with link Jacobian J (n, 6) and tensions T (n,) is
J^T T (bench/ns/model.py: M qdd + f + J^T lam_NS = 0 with lam_NS = -T). At every control step k,
from what each side has at t_k:

    P_NS(k) = -(J_NS^T lam_NS) . qd_NS      power the interface force delivers to the NS
    P_PS(k) =  (J_PS^T lam_PS) . qd_PS      power the PS cords deliver to the table
                                            (the measured tension, pose and velocity)

with J_NS at the NS pose and J_PS at the measured table pose. In a perfect coupling
(q_NS = q_PS, lam_NS = -lam_PS, eq. (18)) the two are equal: the NS receives exactly what
the physical cords give. The spurious energy is the running integral of their difference,

    E_spurious(k) = sum_{j <= k} (P_NS(j) - P_PS(j)) DT     (J; rectangle rule, online)

E_spurious > 0: the coupling has created energy the physical cords never released (a lagging
table under a delayed command feeds the NS, like negative damping); < 0: it has dissipated
energy. A delay tau on a harmonic motion of amplitude X, frequency w, through a spring k
injects pi k X^2 sin(w tau) per cycle (tests/test_energy.py checks this and that the
NS-side work equals minus the change of the cords' potential energy on the monolithic
reference).

``interlocks.max_spurious_energy`` (J, empty = off) trips the run when E_spurious exceeds
it: the energy a delay injects grows before any displacement limit is reached.

Dissipative links (dampers, bench/ps/linklaws.py). lam_PS is every link's measured force, a
damper's among them (negative in compression), and the NS receives it through the coupling,
so the energy a damper dissipates is in both P_NS and P_PS and cancels out of their
difference: E_spurious stays the coupling's error, not the specimen's physical dissipation,
and the monitor needs no per-law term. Measured on ``mujoco-damper`` (default coordinator,
10 s): the four dampers absorb 9.13 J (their measured force times their elongation rate),
work_ns -9.103 J, work_ps -9.106 J, E_spurious 0.003 J at the end and 0.19 J at its largest
(the four cords alone, ``mujoco``: 0.21 J); told the wrong delay
(``controller.prediction_steps=20``) it reads 1.97 J at its largest.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bench.config import DT

# Layout of the monitor's state vector.
_E_NS, _E_PS, _E_SPUR, _E_MAX, _E_MIN, _K_MAX, _LIMIT, _N = 0, 1, 2, 3, 4, 5, 6, 7


@njit(cache=True, nogil=True)
def interface_power(J, lam, qd) -> float:
    """(J^T lam) . qd = sum_j lam_j (J qd)_j for J (4, 6), lam (4,), qd (6,)."""
    p = 0.0
    for j in range(J.shape[0]):
        s = 0.0
        for i in range(J.shape[1]):
            s += J[j, i] * qd[i]
        p += lam[j] * s
    return p


@njit(cache=True, nogil=True)
def update(e, k, J_ns, lam_ns, qd_ns, J_ps, lam_ps, qd_ps, p_ns_log, p_ps_log, e_log) -> bool:
    """Step k of the monitor: log the powers and the running spurious energy; True when it
    exceeds the limit (e[_LIMIT], +inf when off)."""
    p_ns = -interface_power(J_ns, lam_ns, qd_ns)
    p_ps = interface_power(J_ps, lam_ps, qd_ps)
    e[_E_NS] += p_ns * DT
    e[_E_PS] += p_ps * DT
    spur = e[_E_NS] - e[_E_PS]
    e[_E_SPUR] = spur
    if spur > e[_E_MAX]:
        e[_E_MAX] = spur
        e[_K_MAX] = k
    if spur < e[_E_MIN]:
        e[_E_MIN] = spur
    p_ns_log[k] = p_ns
    p_ps_log[k] = p_ps
    e_log[k] = spur
    return spur > e[_LIMIT]


class EnergyMonitor:
    """The monitor of one run of ``steps`` control steps; ``limit`` J or None (off)."""

    def __init__(self, steps: int, limit: float | None) -> None:
        self.limit = limit
        self.state = np.zeros(_N)
        self.state[_LIMIT] = math.inf if limit is None else float(limit)
        self.power_ns = np.full(steps, np.nan)
        self.power_ps = np.full(steps, np.nan)
        self.spurious = np.full(steps, np.nan)
        self.steps_done = 0

    def step(self, k: int, J_ns, lam_ns, qd_ns, J_ps, lam_ps, qd_ps) -> bool:
        """Account for step k; True when the spurious energy exceeds the limit."""
        self.steps_done = k + 1
        return update(self.state, k, J_ns, lam_ns, qd_ns, J_ps, lam_ps, qd_ps, self.power_ns,
                      self.power_ps, self.spurious)

    @property
    def value(self) -> float:
        return float(self.state[_E_SPUR])

    def series(self, upto: int) -> dict[str, np.ndarray]:
        """``energy_power_ns``, ``energy_power_ps`` (W) and ``energy_spurious`` (J), rows < upto."""
        return {"energy_power_ns": self.power_ns[:upto], "energy_power_ps": self.power_ps[:upto],
                "energy_spurious": self.spurious[:upto]}

    def summary(self) -> dict:
        """metrics.json "energy": the work each side received and the spurious energy."""
        s = self.state
        done = self.steps_done > 0
        return {"work_ns_J": float(s[_E_NS]), "work_ps_J": float(s[_E_PS]),
                "spurious_J": float(s[_E_SPUR]),
                "spurious_max_J": float(s[_E_MAX]) if done else None,
                "spurious_max_t_s": float(s[_K_MAX] * DT) if done else None,
                "spurious_min_J": float(s[_E_MIN]) if done else None,
                "limit_J": self.limit}


def spurious_energy(J_ns, lam_ns, qd_ns, J_ps, lam_ps, qd_ps) -> np.ndarray:
    """E_spurious (T,) of whole series (J (T, 4, 6), lam (T, 4), qd (T, 6)), as the monitor."""
    monitor = EnergyMonitor(len(lam_ns), None)
    for k in range(len(lam_ns)):
        monitor.step(k, np.ascontiguousarray(J_ns[k]), np.ascontiguousarray(lam_ns[k]),
                     np.ascontiguousarray(qd_ns[k]), np.ascontiguousarray(J_ps[k]),
                     np.ascontiguousarray(lam_ps[k]), np.ascontiguousarray(qd_ps[k]))
    return monitor.spurious.copy()
