"""The regulation problem of eq. (27) assembled from the measurements in one compiled call.

At every control step the coordinator (Sec. 3.4, steps 2-3) builds the PS-TS model
(eqs (29)-(30) or the delay model), the NS model linearized at the current NS state
(eqs (33)-(35)) and the condensed dense QP of eq. (42) (condensing.py). This module packs
the controller configuration into one structref of named fields
(:class:`RegulationParameters`) and all scratch into another (:class:`RegulationWorkspace`),
so that the whole assembly is a single ``@njit`` call on preallocated arrays.

Weights (RegulationParams): Q = weight_state diag(1 (q, 6), weight_velocity (qdot, 6),
weight_force (lam, 4)) on y_j, paper Sec. 4.2 (Q = 1e6 I); W = weight_increment I (10) on
the increments u_j - u_{j-1}, j = 1 .. N-1, exactly as eq. (22) is printed: the first
input u_0 is not tied to the previously applied input, so W has no effect for N = 1.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from controllers.base import NSTerms
from controllers.condensing import NU, NU_NS, NU_PS, regulation_qp_into
from controllers.params import RegulationParams
from controllers.prediction import (NLAM, NQ, NX, NZ, fill_ns_continuous, fill_ns_rk2,
                                    fill_ps_delay, fill_ps_lag)

#: Codes of ``RegulationParameters.ts_model``: the n-step delay model (Sec. 5.1) or the
#: first-order lag of eqs (29)-(30).
TS_DELAY = 0
TS_LAG = 1
TS_MODELS = {"delay": TS_DELAY, "lag": TS_LAG}


@structref.register
class _RegulationParametersType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class RegulationParameters(structref.StructRefProxy):
    """The kernels' parameters by name (:data:`PARAMETER_FIELDS`, from :func:`parameters`):
    ``prediction_step`` dtp = n DT (s), ``lag_time_constant`` tau of the lag model (s),
    ``ts_model`` TS_DELAY or TS_LAG (int), ``state_weight`` (16,) the diagonal of Q,
    ``increment_weight`` (10,) the diagonal of W, ``input_scale`` (10,) the input scaling
    (the box bounds, :func:`input_scale`)."""


PARAMETER_FIELDS = ("prediction_step", "lag_time_constant", "ts_model", "state_weight",
                    "increment_weight", "input_scale")
structref.define_proxy(RegulationParameters, _RegulationParametersType, list(PARAMETER_FIELDS))


@structref.register
class _RegulationWorkspaceType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class RegulationWorkspace(structref.StructRefProxy):
    """The scratch of :func:`assemble` by name (:func:`workspace_shapes`): the PS and NS
    models ``a_ps``, ``b_ps``, ``c_ps``, ``a_ns``, ``b_ns``, ``c_ns``, the continuous NS
    model ``at``, ``bt``, ``ct`` and its scratch ``ns_work``, the initial states ``z_ps``,
    ``z_ns`` and the condensing scratch ``tmp``, ``p_blk``, ``r0``."""


def workspace_shapes(horizon: int) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every workspace array for horizon N (the one table of its layout)."""
    return {"a_ps": (NZ, NZ), "b_ps": (NZ, NU_PS), "c_ps": (NZ,), "a_ns": (NZ, NZ),
            "b_ns": (NZ, NU_NS), "c_ns": (NZ,), "at": (NX, NX), "bt": (NX, NLAM), "ct": (NX,),
            "ns_work": (NQ, 3 * NQ + NLAM + 1), "z_ps": (NZ,), "z_ns": (NZ,), "tmp": (4, NZ),
            "p_blk": (horizon, NU, NZ), "r0": (horizon, NZ)}


WORKSPACE_FIELDS = tuple(workspace_shapes(1))
structref.define_proxy(RegulationWorkspace, _RegulationWorkspaceType, list(WORKSPACE_FIELDS))

#: The model matrices and initial states of a workspace, as :func:`model_views` names them.
MODEL_FIELDS = ("a_ps", "b_ps", "c_ps", "a_ns", "b_ns", "c_ns", "at", "bt", "ct", "z_ps",
                "z_ns")


@njit(cache=True)
def _new_parameters(*fields):
    return RegulationParameters(*fields)


@njit(cache=True)
def _new_workspace(*fields):
    return RegulationWorkspace(*fields)


@njit(cache=True)
def _model_arrays(ws):
    return (ws.a_ps, ws.b_ps, ws.c_ps, ws.a_ns, ws.b_ns, ws.c_ns, ws.at, ws.bt, ws.ct,
            ws.z_ps, ws.z_ns)


#: Status codes of the compiled kernels.
OK = 0
MASS_NOT_PD = 1
HESSIAN_NOT_PD = 2


def input_scale(cfg: RegulationParams) -> np.ndarray:
    """Box bounds (10,): bound_displacement (x, y, z), bound_rotation (angles), bound_force."""
    return np.array([cfg.bound_displacement] * 3 + [cfg.bound_rotation] * 3
                    + [cfg.bound_force] * NU_NS)


def parameter_fields(cfg: RegulationParams) -> dict[str, object]:
    """The kernels' parameters by name (:data:`PARAMETER_FIELDS`, in order)."""
    q = np.concatenate([np.ones(NQ), np.full(NQ, cfg.weight_velocity),
                        np.full(NLAM, cfg.weight_force)])
    return {"prediction_step": float(cfg.prediction_steps * cfg.dt),
            "lag_time_constant": float(cfg.tau_model), "ts_model": TS_MODELS[cfg.ts_model],
            "state_weight": cfg.weight_state * q,
            "increment_weight": np.full(NU, cfg.weight_increment), "input_scale": input_scale(cfg)}


def parameters(cfg: RegulationParams) -> RegulationParameters:
    """The kernels' parameters (:class:`RegulationParameters`) of ``cfg``."""
    return _new_parameters(*parameter_fields(cfg).values())


def workspace(horizon: int) -> RegulationWorkspace:
    """A zeroed workspace for horizon N (:class:`RegulationWorkspace`)."""
    return _new_workspace(*(np.zeros(shape) for shape in workspace_shapes(horizon).values()))


def model_views(ws: RegulationWorkspace) -> dict[str, np.ndarray]:
    """The model matrices and initial states held in a workspace after :func:`assemble`
    (:data:`MODEL_FIELDS`; the arrays themselves, not copies)."""
    return dict(zip(MODEL_FIELDS, _model_arrays(ws)))


@njit(cache=True)
def assemble(q_ps: np.ndarray, qd_ps: np.ndarray, lam_ps: np.ndarray, q_ns: np.ndarray,
             qd_ns: np.ndarray, lam_ns: np.ndarray, m: np.ndarray, f: np.ndarray, j: np.ndarray,
             k_ns: np.ndarray, c_ns: np.ndarray, g_ps: np.ndarray, par: RegulationParameters,
             ws: RegulationWorkspace, h: np.ndarray, g: np.ndarray) -> int:
    """Models and the scaled dense QP (h (10N, 10N), g (10N,)) from the measurements.

    States (6,) and forces (4,) of both substructures, the NS terms, ``g_ps`` (4, 6), the
    parameters ``par`` (:class:`RegulationParameters`) and the workspace ``ws``
    (:class:`RegulationWorkspace`, for a horizon of at least N); returns OK or MASS_NOT_PD.
    """
    dtp = par.prediction_step
    if par.ts_model == TS_DELAY:
        fill_ps_delay(g_ps, dtp, ws.a_ps, ws.b_ps, ws.c_ps)
    else:
        fill_ps_lag(g_ps, dtp, par.lag_time_constant, ws.a_ps, ws.b_ps, ws.c_ps)
    if not fill_ns_continuous(m, f, j, k_ns, c_ns, q_ns, qd_ns, ws.at, ws.bt, ws.ct, ws.ns_work):
        return MASS_NOT_PD
    fill_ns_rk2(ws.at, ws.bt, ws.ct, dtp, ws.a_ns, ws.b_ns, ws.c_ns)
    z_ps = ws.z_ps
    z_ns = ws.z_ns
    for i in range(NQ):
        z_ps[i] = q_ps[i]
        z_ps[NQ + i] = qd_ps[i]
        z_ns[i] = q_ns[i]
        z_ns[NQ + i] = qd_ns[i]
    for i in range(NLAM):
        z_ps[NX + i] = lam_ps[i]
        z_ns[NX + i] = lam_ns[i]
    regulation_qp_into(ws.a_ps, ws.b_ps, ws.c_ps, z_ps, ws.a_ns, ws.b_ns, ws.c_ns, z_ns,
                       par.state_weight, par.increment_weight, par.input_scale, h, g,
                       ws.p_blk, ws.r0, ws.tmp)
    return OK
