"""The regulation problem of eq. (27) assembled from the measurements in one compiled call.

At every control step the coordinator (Sec. 3.4, steps 2-3) builds the PS-TS model
(eqs (29)-(30) or the delay model), the NS model linearized at the current NS state
(eqs (33)-(35)) and the condensed dense QP of eq. (42) (condensing.py). This module packs
the controller configuration into one structref of named fields
(:class:`RegulationParameters`) and all scratch into another (:class:`RegulationWorkspace`),
so that the whole assembly is a single ``@njit`` call on preallocated arrays.

Weights (RegulationParams): Q = weight_state diag(1 (q, 6), weight_velocity (qdot, 6),
weight_force (lam, n_l)) on y_j, paper Sec. 4.2 (Q = 1e6 I); W = weight_increment I
(6 + n_l) on the increments u_j - u_{j-1}, j = 1 .. N-1, exactly as eq. (22) is printed: the
first input u_0 is not tied to the previously applied input, so W has no effect for N = 1.

Sizes: n_l = ``RegulationParams.n_links`` links; the parameters and the workspace are built
for it (:func:`parameters`, :func:`workspace`), and the kernels read it from the shapes of G
(n_l, 6) and of the workspace, and from the length of the Q diagonal (a tuple: the parameters'
type, and so the compiled code, is specialised to the link count).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from controllers.condensing import (NU_PS, QP_SCRATCH_ROWS, input_size, regulation_qp_into,
                                    weight_tuple)
from controllers.params import RegulationParams, link_count
from controllers.prediction import (NQ, NX, fill_ns_continuous, fill_ns_rk2, fill_ps_delay,
                                    fill_ps_lag, ns_work_shape, state_size)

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
    ``ts_model`` TS_DELAY or TS_LAG (int), ``state_weight`` the diagonal of Q, a tuple of
    12 + n_l floats (its length, part of the compiled type, gives the kernels their sizes as
    constants: :func:`controllers.condensing.regulation_qp_into`),
    ``increment_weight`` (6 + n_l,) the diagonal of W, ``input_scale`` (6 + n_l,) the input
    scaling (the box bounds, :func:`input_scale`)."""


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


def workspace_shapes(horizon: int, n_links: int) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every workspace array for horizon N and ``n_links`` links (the one
    table of its layout; nz = 12 + n_links, nu = 6 + n_links)."""
    nz, nu = state_size(n_links), input_size(n_links)
    return {"a_ps": (nz, nz), "b_ps": (nz, NU_PS), "c_ps": (nz,), "a_ns": (nz, nz),
            "b_ns": (nz, n_links), "c_ns": (nz,), "at": (NX, NX), "bt": (NX, n_links),
            "ct": (NX,), "ns_work": ns_work_shape(n_links), "z_ps": (nz,), "z_ns": (nz,),
            "tmp": (QP_SCRATCH_ROWS, nz), "p_blk": (horizon, nu, nz), "r0": (horizon, nz)}


WORKSPACE_FIELDS = tuple(workspace_shapes(1, 1))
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


#: Status codes of the compiled kernels. SIZE_MISMATCH: an input's link count (G, J, lam) or
#: the QP's size differs from the workspace's (numba does not check bounds: nothing is written).
OK = 0
MASS_NOT_PD = 1
HESSIAN_NOT_PD = 2
SIZE_MISMATCH = 3


def input_scale(cfg: RegulationParams) -> np.ndarray:
    """Box bounds (6 + n_links,): bound_displacement (x, y, z), bound_rotation (angles),
    bound_force (one per link)."""
    return np.array([cfg.bound_displacement] * 3 + [cfg.bound_rotation] * 3
                    + [cfg.bound_force] * cfg.n_links)


def parameter_fields(cfg: RegulationParams) -> dict[str, object]:
    """The kernels' parameters by name (:data:`PARAMETER_FIELDS`, in order), for
    ``cfg.n_links`` links."""
    q = np.concatenate([np.ones(NQ), np.full(NQ, cfg.weight_velocity),
                        np.full(cfg.n_links, cfg.weight_force)])
    return {"prediction_step": float(cfg.prediction_steps * cfg.dt),
            "lag_time_constant": float(cfg.tau_model), "ts_model": TS_MODELS[cfg.ts_model],
            "state_weight": weight_tuple(cfg.weight_state * q),
            "increment_weight": np.full(input_size(cfg.n_links), cfg.weight_increment),
            "input_scale": input_scale(cfg)}


def parameters(cfg: RegulationParams) -> RegulationParameters:
    """The kernels' parameters (:class:`RegulationParameters`) of ``cfg``."""
    return _new_parameters(*parameter_fields(cfg).values())


def workspace(horizon: int, n_links: int) -> RegulationWorkspace:
    """A zeroed workspace for horizon N and ``n_links`` links (:class:`RegulationWorkspace`)."""
    shapes = workspace_shapes(horizon, link_count(n_links))
    return _new_workspace(*(np.zeros(shape) for shape in shapes.values()))


def model_views(ws: RegulationWorkspace) -> dict[str, np.ndarray]:
    """The model matrices and initial states held in a workspace after :func:`assemble`
    (:data:`MODEL_FIELDS`; the arrays themselves, not copies)."""
    return dict(zip(MODEL_FIELDS, _model_arrays(ws)))


@njit(cache=True)
def assemble(q_ps: np.ndarray, qd_ps: np.ndarray, lam_ps: np.ndarray, q_ns: np.ndarray,
             qd_ns: np.ndarray, lam_ns: np.ndarray, m: np.ndarray, f: np.ndarray, j: np.ndarray,
             k_ns: np.ndarray, c_ns: np.ndarray, g_ps: np.ndarray, par: RegulationParameters,
             ws: RegulationWorkspace, h: np.ndarray, g: np.ndarray) -> int:
    """Models and the scaled dense QP (h (nu N, nu N), g (nu N,), nu = 6 + n_l) from the
    measurements.

    States (6,) and forces (n_l,) of both substructures, the NS terms (J (n_l, 6)), ``g_ps``
    (n_l, 6), the parameters ``par`` (:class:`RegulationParameters`) and the workspace ``ws``
    (:class:`RegulationWorkspace`, for n_l links and a horizon of at least N, the N of ``g``);
    returns OK, MASS_NOT_PD or SIZE_MISMATCH (then nothing is written).
    """
    n_l = ws.bt.shape[1]
    nv = g.shape[0]
    if (g_ps.shape[0] != n_l or j.shape[0] != n_l or lam_ps.shape[0] != n_l
            or lam_ns.shape[0] != n_l or len(par.state_weight) != NX + n_l
            or par.input_scale.shape[0] != NU_PS + n_l
            or nv % (NU_PS + n_l) != 0 or nv // (NU_PS + n_l) > ws.r0.shape[0]
            or h.shape[0] != nv or h.shape[1] != nv):
        return SIZE_MISMATCH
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
    for i in range(g_ps.shape[0]):
        z_ps[NX + i] = lam_ps[i]
        z_ns[NX + i] = lam_ns[i]
    regulation_qp_into(ws.a_ps, ws.b_ps, ws.c_ps, z_ps, ws.a_ns, ws.b_ns, ws.c_ns, z_ns,
                       par.state_weight, par.increment_weight, par.input_scale, h, g,
                       ws.p_blk, ws.r0, ws.tmp)
    return OK
