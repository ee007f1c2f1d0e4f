"""The loop's per-step bookkeeping as a few compiled calls on one structref.

Every array the loop touches per step (the RunLog rows, the NS state and its model, the
predictive cords, the interlocks' state, the energy monitor and, for the closed form, the
coordinator's workspace) is held by one :class:`LoopBuffers`, so that each compiled call
unboxes one object instead of tens of arrays (about 0.16 us each). Its fields are named by
the block they come from (:data:`BLOCKS`: ``log_*``, ``plant_*``, ``ns_*``, ``cords_*``,
``interlock_*``, ``energy_*``, ``coordinator_*``), each taken from that block's public
attributes. The kernels write exactly what :mod:`bench.loop` would write with numpy row
assignments and what :meth:`bench.loop.energy.EnergyMonitor.step` would record; the logs are
bit-identical.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Callable, NamedTuple

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from bench.config import DT, InterlocksConfig
from bench.loop.energy import update as energy_update
from bench.loop.interlocks import check_step, new_state
from bench.ns.model import prediction_terms, step_rk2, step_rk4
from bench.ps.model import equilibrium_gain
from bench.rig import LINK_LAWS, N_DOF
from controllers.closed_form import closed_form_step
from controllers.params import RegulationParams
from controllers.regulation import parameters, workspace


@structref.register
class _LoopBuffersType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class LoopBuffers(structref.StructRefProxy):
    """Arrays of one run's loop, shared (not copied) with their owners."""


#: Field names of LoopBuffers by block, in constructor order: the RunLog rows (``log_*``),
#: the plant's truth (``plant_*``), the NS (``ns_*``), the predictive cords (``cords_*``), the
#: interlocks (``interlock_*``), the energy monitor (``energy_*``, bench/loop/energy.py) and the
#: closed-form coordinator's arrays (``coordinator_*``, controllers/closed_form.py).
BLOCKS = {
    "log": ("log_q_ps", "log_qd_ps", "log_lam_ps", "log_q_ps_true", "log_lam_ps_true",
            "log_q_ns", "log_qd_ns", "log_lam_ns", "log_u_ps", "log_u_ns",
            "log_controller_time_us"),
    "plant": ("plant_q_true", "plant_lam_true"),
    "ns": ("ns_params", "ns_links", "ns_load_params", "ns_state", "ns_lam", "ns_M", "ns_f", "ns_J", "ns_K",
           "ns_C", "ns_qdd", "ns_chol", "ns_k1", "ns_k2", "ns_k3", "ns_k4", "ns_x_trial",
           "ns_lam_mid", "ns_rk4", "ns_dt"),
    "cords": ("cords_params", "cords_links", "cords_jacobian", "cords_tension", "cords_gain"),
    "interlock": ("interlock_leg_qpos", "interlock_state"),
    "energy": ("energy_on", "energy_state", "energy_power_ns", "energy_power_ps",
               "energy_spurious"),
    "coordinator": ("coordinator_params", "coordinator_workspace", "coordinator_hessian",
                    "coordinator_solution", "coordinator_u_ps", "coordinator_u_ns"),
}
FIELDS = tuple(name for block in BLOCKS.values() for name in block)
structref.define_proxy(LoopBuffers, _LoopBuffersType, list(FIELDS))

#: What :func:`log_step` returns when no interlock tripped but the spurious energy exceeds
#: its limit (the interlocks' codes are positive, bench/loop/interlocks.py).
ENERGY_EXCEEDED = -1


@numba.njit(cache=True)
def _new(*fields):
    return LoopBuffers(*fields)


def _no_kernel_state(n_links: int) -> tuple:
    """Placeholders of a closed-form coordinator's kernel state for ``n_links`` links, of its
    types (so that a run with another coordinator shares the compiled loop kernels of a
    closed-form run of the same specimen: the parameters' type carries the link count)."""
    return (parameters(RegulationParams(dt=DT, n_links=n_links)), workspace(1, n_links),
            np.zeros((1, 1)), np.zeros(1), np.zeros(N_DOF), np.zeros(n_links))


def _no_energy():
    return SimpleNamespace(state=np.zeros(1), power_ns=np.zeros(1), power_ps=np.zeros(1),
                           spurious=np.zeros(1))


def make(log, plant, ns, cords, dt: float, guard, kernel_state=None,
         energy=None) -> LoopBuffers:
    """Bundle the arrays of a run; ``kernel_state`` is a closed-form coordinator's, or None;
    ``energy`` the run's :class:`bench.loop.energy.EnergyMonitor` (updated by :func:`log_step`),
    or None (not updated)."""
    par, ws, h, v, u_ps, u_ns = (kernel_state if kernel_state is not None
                                 else _no_kernel_state(cords.G.shape[0]))
    monitor = energy if energy is not None else _no_energy()
    fields = {
        "log": (log.q_ps, log.qd_ps, log.lam_ps, log.q_ps_true, log.lam_ps_true, log.q_ns,
                log.qd_ns, log.lam_ns, log.u_ps, log.u_ns, log.controller_time_us),
        "plant": (plant.q_true, plant.lam_true),
        "ns": (ns.p, ns.pl, ns.lp, ns.x, ns.lam, ns.M, ns.f, ns.J, ns.K, ns.C, ns.a, ns.chol, ns.k1,
               ns.k2, ns.k3, ns.k4, ns.xt, ns.lam_mid, ns.integrator == "rk4", float(dt)),
        "cords": (cords.pc, cords.pcl, cords.J, cords.tension, cords.G),
        "interlock": (guard.qpos, guard.state),
        "energy": (energy is not None, monitor.state, monitor.power_ns, monitor.power_ps,
                   monitor.spurious),
        "coordinator": (par, ws, h, v, u_ps, u_ns),
    }
    if any(len(fields[name]) != len(names) for name, names in BLOCKS.items()):
        raise RuntimeError("LoopBuffers fields out of step with their blocks")
    return _new(*(value for block in fields.values() for value in block))


def make_models(ns, cords, dt: float, kernel_state) -> LoopBuffers:
    """Buffers for :func:`models_closed_form` outside a run (``rtht bench`` times the
    controller step on recorded inputs): the NS, the predictive cords and the closed-form
    coordinator's ``kernel_state`` are shared; the log, plant and interlock fields, which
    that kernel does not touch, are one-row placeholders of the loop's types."""
    n = ns.lam.shape[0]
    log = SimpleNamespace(**{name: np.zeros((1, width)) for name, width in (
        ("q_ps", N_DOF), ("qd_ps", N_DOF), ("lam_ps", n), ("q_ps_true", N_DOF),
        ("lam_ps_true", n), ("q_ns", N_DOF), ("qd_ns", N_DOF), ("lam_ns", n), ("u_ps", N_DOF),
        ("u_ns", n))}, controller_time_us=np.zeros(1))
    plant = SimpleNamespace(q_true=np.zeros(N_DOF), lam_true=np.zeros(n))
    guard = SimpleNamespace(qpos=np.zeros(1),
                            state=new_state(InterlocksConfig(), 0.0, np.zeros(0, dtype=np.int64),
                                            (LINK_LAWS[0],) * n))
    return make(log, plant, ns, cords, dt, guard, kernel_state)


@numba.njit(cache=True, nogil=True)
def log_inputs(b, k, q, qd, lam):
    """Step 1's log rows: the (possibly faulty) measurement, the truth and the NS state."""
    x = b.ns_state
    n_dof = q.shape[0]
    for i in range(n_dof):
        b.log_q_ps[k, i] = q[i]
        b.log_qd_ps[k, i] = qd[i]
        b.log_q_ps_true[k, i] = b.plant_q_true[i]
        b.log_q_ns[k, i] = x[i]
        b.log_qd_ns[k, i] = x[n_dof + i]
    for i in range(lam.shape[0]):
        b.log_lam_ps[k, i] = lam[i]
        b.log_lam_ps_true[k, i] = b.plant_lam_true[i]
        b.log_lam_ns[k, i] = b.ns_lam[i]


@numba.njit(cache=True, nogil=True)
def models(b, k, q):
    """Step 2: NS linearization at its state and time k dt, PS cord gain at the pose q."""
    x = b.ns_state
    prediction_terms(b.ns_params, b.ns_links, b.ns_load_params, x[:6], x[6:], b.ns_lam,
                     k * b.ns_dt, b.ns_M, b.ns_f, b.ns_J, b.ns_K, b.ns_C, b.ns_qdd, b.ns_chol)
    equilibrium_gain(b.cords_params, b.cords_links, q, b.cords_jacobian, b.cords_tension,
                     b.cords_gain)


@numba.njit(cache=True, nogil=True)
def models_closed_form(b, k, q, qd, lam):
    """Steps 2-3 with the closed-form coordinator (eq. (46)); returns its status."""
    models(b, k, q)
    x = b.ns_state
    return closed_form_step(q, qd, lam, x[:6], x[6:], b.ns_lam, b.ns_M, b.ns_f, b.ns_J,
                            b.ns_K, b.ns_C, b.cords_gain, b.coordinator_params,
                            b.coordinator_workspace, b.coordinator_hessian,
                            b.coordinator_solution, b.coordinator_u_ps, b.coordinator_u_ns)


@numba.njit(cache=True, nogil=True)
def log_and_check(b, k, q, qd, lam, u_ps, u_ns, ctime_us):
    """The commands' log rows, then every interlock (bench.loop.interlocks.check_step)."""
    b.log_controller_time_us[k] = ctime_us
    for i in range(u_ps.shape[0]):
        b.log_u_ps[k, i] = u_ps[i]
    for i in range(u_ns.shape[0]):
        b.log_u_ns[k, i] = u_ns[i]
    return check_step(k, q, qd, lam, b.ns_state, u_ps, u_ns, b.interlock_leg_qpos,
                      b.interlock_state)


@numba.njit(cache=True, nogil=True)
def energy_step(b, k, qd, lam):
    """Step k of the energy monitor (bench.loop.energy.update) on the NS's interface and the
    measured one (cord Jacobian at the measured pose); True when over its limit."""
    if not b.energy_on:
        return False
    return energy_update(b.energy_state, k, b.ns_J, b.ns_lam, b.ns_state[6:], b.cords_jacobian,
                         lam, qd, b.energy_power_ns, b.energy_power_ps, b.energy_spurious)


@numba.njit(cache=True, nogil=True)
def log_step(b, k, q, qd, lam, u_ps, u_ns, ctime_us):
    """Every log row of step k, after the controller (which changes none of its inputs): the
    rows of :func:`log_inputs`, then those of :func:`log_and_check` and every interlock,
    then the energy monitor's step; returns the interlocks' trip code, else ENERGY_EXCEEDED
    if the spurious energy is over its limit, else 0."""
    log_inputs(b, k, q, qd, lam)
    code = log_and_check(b, k, q, qd, lam, u_ps, u_ns, ctime_us)
    exceeded = energy_step(b, k, qd, lam)
    if code == 0 and exceeded:
        return ENERGY_EXCEEDED
    return code


@numba.njit(cache=True, nogil=True)
def ns_step_rk2(b, k, u_ns):
    """Step 4 of the NS with RK2: integrate from t_k with its force moving to u_ns;
    lam_ns = u_ns."""
    step_rk2(b.ns_params, b.ns_links, b.ns_load_params, b.ns_state, b.ns_lam, u_ns,
             k * b.ns_dt, b.ns_dt, b.ns_M, b.ns_f, b.ns_J, b.ns_k1, b.ns_k2, b.ns_x_trial,
             b.ns_chol)
    for i in range(b.ns_lam.shape[0]):
        b.ns_lam[i] = u_ns[i]


@numba.njit(cache=True, nogil=True)
def ns_step_rk4(b, k, u_ns):
    """Step 4 of the NS with RK4 (reference runs); as :func:`ns_step_rk2`."""
    step_rk4(b.ns_params, b.ns_links, b.ns_load_params, b.ns_state, b.ns_lam, u_ns,
             k * b.ns_dt, b.ns_dt, b.ns_M, b.ns_f, b.ns_J, b.ns_k1, b.ns_k2, b.ns_k3, b.ns_k4,
             b.ns_x_trial, b.ns_chol, b.ns_lam_mid)
    for i in range(b.ns_lam.shape[0]):
        b.ns_lam[i] = u_ns[i]


@numba.njit(cache=True, nogil=True)
def ns_step(b, k, u_ns):
    """Step 4 of the NS with the integrator of ``b.ns_rk4`` (compiles both; the loop calls the
    one it needs, :func:`entry_points`)."""
    if b.ns_rk4:
        ns_step_rk4(b, k, u_ns)
    else:
        ns_step_rk2(b, k, u_ns)


class Calls(NamedTuple):
    """The loop's kernels, called as ``models(b, k, q)``, ``models_closed_form(b, k, q, qd,
    lam)``, ``log_step(b, k, q, qd, lam, u_ps, u_ns, ctime_us)`` and ``ns_step(b, k, u_ns)``
    (the run's integrator)."""

    models: Callable[..., Any]
    models_closed_form: Callable[..., Any]
    log_step: Callable[..., Any]
    ns_step: Callable[..., Any]


def _exact(arrays) -> bool:
    return arrays is not None and all(
        isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1
        and a.flags.c_contiguous for a in arrays)


def entry_points(b: LoopBuffers, rk4: bool, fused: bool, measurement=None,
                 commands=None) -> Calls:
    """The kernels for one run on the buffers ``b``: those it calls loaded (or compiled) now,
    ``models_closed_form`` if ``fused`` (a closed-form coordinator's state is in ``b``), else
    ``models``; the other one is left uncompiled.

    ``measurement`` (q, qd, lam) are the arrays every step passes (a plant's own buffers,
    never reallocated, bench.plants.base), ``commands`` (u_ps, u_ns) likewise (a fused
    coordinator's output buffers); either may be None when the step's arrays are not known
    in advance (a sensor fault's copies, a coordinator's return values). A kernel whose
    arguments are all known is returned as the compiled entry point for exactly their types
    (it must be called with those arrays, or arrays of the same type); any other kernel as
    its dispatcher, which types its arguments at every call.
    """
    meas = tuple(measurement) if _exact(measurement) else None
    cmds = tuple(commands) if _exact(commands) else None
    step = ns_step_rk4 if rk4 else ns_step_rk2

    def bind(kernel, *args, used=True):
        if not used or any(a is None for a in args):
            return kernel
        return kernel.compile(tuple(numba.typeof(a) for a in args))

    q = meas[0] if meas else None
    return Calls(models=bind(models, b, 0, q, used=not fused),
                 models_closed_form=bind(models_closed_form, b, 0, *(meas or (None,)),
                                         used=fused),
                 log_step=bind(log_step, b, 0, *(meas or (None,)), *(cmds or (None,)), 0.0),
                 ns_step=bind(step, b, 0, cmds[1] if cmds else None))
