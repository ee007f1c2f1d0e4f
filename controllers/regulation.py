"""The regulation problem of eq. (27) assembled from the measurements in one compiled call.

At every control step the coordinator (Sec. 3.4, steps 2-3) builds the PS-TS model
(eqs (29)-(30) or the delay model), the NS model linearized at the current NS state
(eqs (33)-(35)) and the condensed dense QP of eq. (42) (condensing.py). This module packs
the controller configuration into one parameter vector and all scratch into one
workspace, so that the whole assembly is a single ``@njit`` call on preallocated arrays.

Weights (RegulationParams): Q = weight_state diag(1 (q, 6), weight_velocity (qdot, 6),
weight_force (lam, 4)) on y_j, paper Sec. 4.2 (Q = 1e6 I); W = weight_increment I (10) on
the increments u_j - u_{j-1}, j = 1 .. N-1, exactly as eq. (22) is printed: the first
input u_0 is not tied to the previously applied input, so W has no effect for N = 1.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.base import NSTerms
from controllers.condensing import NU, NU_NS, NU_PS, regulation_qp_into
from controllers.params import RegulationParams
from controllers.prediction import (NLAM, NQ, NX, NZ, fill_ns_continuous, fill_ns_rk2,
                                    fill_ps_delay, fill_ps_lag)

#: Layout of the parameter vector.
PAR_DTP = 0          # prediction step dtp = n DT, s
PAR_TAU = 1          # lag-model time constant, s
PAR_MODEL = 2        # 0 = delay model, 1 = first-order lag
PAR_Q = 3            # diagonal of Q (16,)
PAR_W = PAR_Q + NZ   # diagonal of W (10,)
PAR_SCALE = PAR_W + NU   # input scaling = box bounds (10,)
PAR_SIZE = PAR_SCALE + NU

TS_MODELS = {"delay": 0, "lag": 1}

#: Layout of the fixed part of the workspace (offsets into a 1-D float64 array).
_SIZES = (("a_ps", NZ * NZ), ("b_ps", NZ * NU_PS), ("c_ps", NZ), ("a_ns", NZ * NZ),
          ("b_ns", NZ * NU_NS), ("c_ns", NZ), ("at", NX * NX), ("bt", NX * NLAM), ("ct", NX),
          ("ns_work", NQ * (3 * NQ + NLAM + 1)), ("z_ps", NZ), ("z_ns", NZ), ("tmp", 4 * NZ))
_OFFSETS: dict[str, int] = {}
_o = 0
for _name, _n in _SIZES:
    _OFFSETS[_name] = _o
    _o += _n
FIXED_SIZE = _o
O_A_PS, O_B_PS, O_C_PS = _OFFSETS["a_ps"], _OFFSETS["b_ps"], _OFFSETS["c_ps"]
O_A_NS, O_B_NS, O_C_NS = _OFFSETS["a_ns"], _OFFSETS["b_ns"], _OFFSETS["c_ns"]
O_AT, O_BT, O_CT, O_NSW = _OFFSETS["at"], _OFFSETS["bt"], _OFFSETS["ct"], _OFFSETS["ns_work"]
O_Z_PS, O_Z_NS, O_TMP = _OFFSETS["z_ps"], _OFFSETS["z_ns"], _OFFSETS["tmp"]

#: Status codes of the compiled kernels.
OK = 0
MASS_NOT_PD = 1
HESSIAN_NOT_PD = 2


def input_scale(cfg: RegulationParams) -> np.ndarray:
    """Box bounds (10,): bound_displacement (x, y, z), bound_rotation (angles), bound_force."""
    return np.array([cfg.bound_displacement] * 3 + [cfg.bound_rotation] * 3
                    + [cfg.bound_force] * NU_NS)


def parameters(cfg: RegulationParams) -> np.ndarray:
    """Pack the parameters into the kernels' parameter vector (PAR_SIZE,)."""
    par = np.zeros(PAR_SIZE)
    par[PAR_DTP] = cfg.prediction_steps * cfg.dt
    par[PAR_TAU] = cfg.tau_model
    par[PAR_MODEL] = TS_MODELS[cfg.ts_model]
    q = np.concatenate([np.ones(NQ), np.full(NQ, cfg.weight_velocity),
                        np.full(NLAM, cfg.weight_force)])
    par[PAR_Q:PAR_Q + NZ] = cfg.weight_state * q
    par[PAR_W:PAR_W + NU] = cfg.weight_increment
    par[PAR_SCALE:PAR_SCALE + NU] = input_scale(cfg)
    return par


def workspace(horizon: int) -> np.ndarray:
    """A zeroed workspace for horizon N (1-D float64)."""
    return np.zeros(FIXED_SIZE + horizon * NZ * NU + horizon * NZ)


def model_views(ws: np.ndarray) -> dict[str, np.ndarray]:
    """Named views of the model matrices held in a workspace after :func:`assemble`."""
    shapes = {"a_ps": (NZ, NZ), "b_ps": (NZ, NU_PS), "c_ps": (NZ,), "a_ns": (NZ, NZ),
              "b_ns": (NZ, NU_NS), "c_ns": (NZ,), "at": (NX, NX), "bt": (NX, NLAM), "ct": (NX,),
              "z_ps": (NZ,), "z_ns": (NZ,)}
    out = {}
    for name, shape in shapes.items():
        o = _OFFSETS[name]
        out[name] = ws[o:o + int(np.prod(shape))].reshape(shape)
    return out


@njit(cache=True)
def assemble(q_ps: np.ndarray, qd_ps: np.ndarray, lam_ps: np.ndarray, q_ns: np.ndarray,
             qd_ns: np.ndarray, lam_ns: np.ndarray, m: np.ndarray, f: np.ndarray, j: np.ndarray,
             k_ns: np.ndarray, c_ns: np.ndarray, g_ps: np.ndarray, par: np.ndarray,
             ws: np.ndarray, h: np.ndarray, g: np.ndarray) -> int:
    """Models and the scaled dense QP (h (10N, 10N), g (10N,)) from the measurements.

    States (6,) and forces (4,) of both substructures, the NS terms, ``g_ps`` (4, 6) and the
    packed parameters; returns OK or MASS_NOT_PD.
    """
    n_h = g.shape[0] // NU
    a_ps = ws[O_A_PS:O_A_PS + NZ * NZ].reshape((NZ, NZ))
    b_ps = ws[O_B_PS:O_B_PS + NZ * NU_PS].reshape((NZ, NU_PS))
    c_ps = ws[O_C_PS:O_C_PS + NZ]
    a_ns = ws[O_A_NS:O_A_NS + NZ * NZ].reshape((NZ, NZ))
    b_ns = ws[O_B_NS:O_B_NS + NZ * NU_NS].reshape((NZ, NU_NS))
    c_ns_v = ws[O_C_NS:O_C_NS + NZ]
    at = ws[O_AT:O_AT + NX * NX].reshape((NX, NX))
    bt = ws[O_BT:O_BT + NX * NLAM].reshape((NX, NLAM))
    ct = ws[O_CT:O_CT + NX]
    nsw = ws[O_NSW:O_NSW + NQ * (3 * NQ + NLAM + 1)].reshape((NQ, 3 * NQ + NLAM + 1))
    z_ps = ws[O_Z_PS:O_Z_PS + NZ]
    z_ns = ws[O_Z_NS:O_Z_NS + NZ]
    tmp = ws[O_TMP:O_TMP + 4 * NZ].reshape((4, NZ))
    o = FIXED_SIZE
    p_blk = ws[o:o + n_h * NZ * NU].reshape((n_h, NU, NZ))
    o += n_h * NZ * NU
    r0 = ws[o:o + n_h * NZ].reshape((n_h, NZ))

    dtp = par[PAR_DTP]
    if par[PAR_MODEL] == 0.0:
        fill_ps_delay(g_ps, dtp, a_ps, b_ps, c_ps)
    else:
        fill_ps_lag(g_ps, dtp, par[PAR_TAU], a_ps, b_ps, c_ps)
    if not fill_ns_continuous(m, f, j, k_ns, c_ns, q_ns, qd_ns, at, bt, ct, nsw):
        return MASS_NOT_PD
    fill_ns_rk2(at, bt, ct, dtp, a_ns, b_ns, c_ns_v)
    for i in range(NQ):
        z_ps[i] = q_ps[i]
        z_ps[NQ + i] = qd_ps[i]
        z_ns[i] = q_ns[i]
        z_ns[NQ + i] = qd_ns[i]
    for i in range(NLAM):
        z_ps[NX + i] = lam_ps[i]
        z_ns[NX + i] = lam_ns[i]
    regulation_qp_into(a_ps, b_ps, c_ps, z_ps, a_ns, b_ns, c_ns_v, z_ns,
                       par[PAR_Q:PAR_Q + NZ], par[PAR_W:PAR_W + NU],
                       par[PAR_SCALE:PAR_SCALE + NU], h, g, p_blk, r0, tmp)
    return OK
