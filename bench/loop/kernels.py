"""The loop's per-step bookkeeping as a few compiled calls on one structref.

Every array the loop touches per step (the RunLog rows, the NS state and its model, the
predictive cords, the interlock work vector and, for the closed form, the coordinator's
workspace) is held by one :class:`LoopBuffers`, so that each compiled call unboxes one
object instead of tens of arrays (about 0.16 us each). The kernels write exactly what
:mod:`bench.loop.hybrid` would write with numpy row assignments; the logs are bit-identical.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Callable, NamedTuple

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from bench.loop.interlocks import check_step
from bench.ns.model import prediction_terms, step_rk2, step_rk4
from bench.ps.model import equilibrium_gain
from controllers.closed_form import closed_form_step


@structref.register
class _LoopBuffersType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class LoopBuffers(structref.StructRefProxy):
    """Arrays of one run's loop, shared (not copied) with their owners."""


FIELDS = ("l_q_ps", "l_qd_ps", "l_lam_ps", "l_q_true", "l_lam_true", "l_q_ns", "l_qd_ns",
          "l_lam_ns", "l_u_ps", "l_u_ns", "l_ctime", "q_true", "lam_true",
          "p", "lp", "x", "lam_ns", "M", "f", "J", "K", "C", "a", "chol", "k1", "k2", "xt",
          "lm", "rk4", "dt", "pc", "cJ", "cT", "G", "qpos", "work",
          "par", "ws", "h", "v", "u_ps", "u_ns")
structref.define_proxy(LoopBuffers, _LoopBuffersType, list(FIELDS))


@numba.njit(cache=True)
def _new(*fields):
    return LoopBuffers(*fields)


_NO_KERNEL_STATE = (np.zeros(1), np.zeros(1), np.zeros((1, 1)), np.zeros(1), np.zeros(6),
                    np.zeros(4))


def make(log, plant, ns, cords, dt: float, guard, kernel_state=None) -> LoopBuffers:
    """Bundle the arrays of a run; ``kernel_state`` is a closed-form coordinator's, or None."""
    par, ws, h, v, u_ps, u_ns = kernel_state if kernel_state is not None else _NO_KERNEL_STATE
    return _new(log.q_ps, log.qd_ps, log.lam_ps, log.q_ps_true, log.lam_ps_true, log.q_ns,
                log.qd_ns, log.lam_ns, log.u_ps, log.u_ns, log.controller_time_us,
                plant.q_true, plant.lam_true, ns.p, ns.lp, ns.x, ns.lam, ns.M, ns.f, ns.J, ns.K,
                ns.C, ns.a, ns.chol, ns.k1, ns.k2, ns.xt, ns.lam_mid, ns.integrator == "rk4",
                float(dt), cords.pc, cords.J, cords.tension, cords.G, guard.qpos,
                guard.work, par, ws, h, v, u_ps, u_ns)


def make_models(ns, cords, dt: float, kernel_state) -> LoopBuffers:
    """Buffers for :func:`models_closed_form` outside a run (``rtht bench`` times the
    controller step on recorded inputs): the NS, the predictive cords and the closed-form
    coordinator's ``kernel_state`` are shared; the log, plant and interlock fields, which
    that kernel does not touch, are one-row placeholders of the loop's types."""
    log = SimpleNamespace(**{name: np.zeros((1, width)) for name, width in (
        ("q_ps", 6), ("qd_ps", 6), ("lam_ps", 4), ("q_ps_true", 6), ("lam_ps_true", 4),
        ("q_ns", 6), ("qd_ns", 6), ("lam_ns", 4), ("u_ps", 6), ("u_ns", 4))},
        controller_time_us=np.zeros(1))
    plant = SimpleNamespace(q_true=np.zeros(6), lam_true=np.zeros(4))
    guard = SimpleNamespace(qpos=np.zeros(1), work=np.zeros(1))
    return make(log, plant, ns, cords, dt, guard, kernel_state)


@numba.njit(cache=True, nogil=True)
def log_inputs(b, k, q, qd, lam):
    """Step 1's log rows: the (possibly faulty) measurement, the truth and the NS state."""
    for i in range(6):
        b.l_q_ps[k, i] = q[i]
        b.l_qd_ps[k, i] = qd[i]
        b.l_q_true[k, i] = b.q_true[i]
        b.l_q_ns[k, i] = b.x[i]
        b.l_qd_ns[k, i] = b.x[6 + i]
    for i in range(4):
        b.l_lam_ps[k, i] = lam[i]
        b.l_lam_true[k, i] = b.lam_true[i]
        b.l_lam_ns[k, i] = b.lam_ns[i]


@numba.njit(cache=True, nogil=True)
def models(b, k, q):
    """Step 2: NS linearization at its state and time k dt, PS cord gain at the pose q."""
    prediction_terms(b.p, b.lp, b.x[:6], b.x[6:], b.lam_ns, k * b.dt, b.M, b.f, b.J, b.K, b.C,
                     b.a, b.chol)
    equilibrium_gain(b.pc, q, b.cJ, b.cT, b.G)


@numba.njit(cache=True, nogil=True)
def models_closed_form(b, k, q, qd, lam):
    """Steps 2-3 with the closed-form coordinator (eq. (46)); returns its status."""
    models(b, k, q)
    return closed_form_step(q, qd, lam, b.x[:6], b.x[6:], b.lam_ns, b.M, b.f, b.J, b.K, b.C,
                            b.G, b.par, b.ws, b.h, b.v, b.u_ps, b.u_ns)


@numba.njit(cache=True, nogil=True)
def log_and_check(b, k, q, qd, lam, u_ps, u_ns, ctime_us):
    """The commands' log rows, then every interlock (bench.loop.interlocks.check_step)."""
    b.l_ctime[k] = ctime_us
    for i in range(6):
        b.l_u_ps[k, i] = u_ps[i]
    for i in range(4):
        b.l_u_ns[k, i] = u_ns[i]
    return check_step(k, q, qd, lam, b.x, u_ps, u_ns, b.qpos, b.work)


@numba.njit(cache=True, nogil=True)
def log_step(b, k, q, qd, lam, u_ps, u_ns, ctime_us):
    """Every log row of step k, after the controller (which changes none of its inputs): the
    rows of :func:`log_inputs`, then those of :func:`log_and_check` and every interlock;
    returns the trip code."""
    log_inputs(b, k, q, qd, lam)
    return log_and_check(b, k, q, qd, lam, u_ps, u_ns, ctime_us)


@numba.njit(cache=True, nogil=True)
def ns_step_rk2(b, k, u_ns):
    """Step 4 of the NS with RK2: integrate from t_k with its force moving to u_ns;
    lam_ns = u_ns."""
    step_rk2(b.p, b.lp, b.x, b.lam_ns, u_ns, k * b.dt, b.dt, b.M, b.f, b.J, b.k1, b.k2,
             b.xt, b.chol)
    for i in range(4):
        b.lam_ns[i] = u_ns[i]


@numba.njit(cache=True, nogil=True)
def ns_step_rk4(b, k, u_ns):
    """Step 4 of the NS with RK4 (reference runs); as :func:`ns_step_rk2`."""
    step_rk4(b.p, b.lp, b.x, b.lam_ns, u_ns, k * b.dt, b.dt, b.M, b.f, b.J, b.k1, b.k2,
             b.xt, b.chol, b.lm)
    for i in range(4):
        b.lam_ns[i] = u_ns[i]


@numba.njit(cache=True, nogil=True)
def ns_step(b, k, u_ns):
    """Step 4 of the NS with the integrator of ``b.rk4`` (compiles both; the loop calls the
    one it needs, :func:`entry_points`)."""
    if b.rk4:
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
