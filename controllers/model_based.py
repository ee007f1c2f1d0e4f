"""Model-based delay compensation: the NS model predicts where the NS will be after the delay.

In the spirit of Carrion and Spencer (2007), "Model-based strategies for real-time hybrid
testing" (paper ref. [21]): instead of extrapolating past displacements (controllers/horiuchi.py),
the response one delay ahead is predicted from the model of the numerical substructure,
including its structural properties and the known external excitation (the paper, Sec. 1).
The transfer system is represented by its delay alone, ``controller.delay_steps``.

At step k the NS model given to the coordinator (NSTerms: M, f, J, K_ns, C_ns at the current
state, the loop's linearization of eqs (33)-(35)) gives the continuous model of eq. (35),

    xdot = At x + Bt lam + ct + [0; M^-1 L (F(t) - F(t_k))],      x = [q; qdot] (12,),

where the last term is the change of the known external load F (RunInfo.load, (3,) at the
centre C of the box in the fixed frame, eq. (5)) since t_k, mapped to generalized forces by
the partial velocities of C at the current pose (:func:`load_map`): L = [I_3; W^T [r]_x] (6, 3)
with r = -h/2 a_z the offset of C from the top-face centre T (whose position is q_x..q_z) and
W the map from the Euler-angle rates (space-fixed X-Y-Z, paper eq. (A.1)) to the angular
velocity, W = [R_z R_y e_x, R_z e_y, e_z]. The interface force moves from lam_NS(t_k) to
u_NS = -lam_PS over the first step (eq. (32)) and is then held. The model is integrated
with Heun's method (RK2, the NS's own integrator, eqs (33)-(34)) at the control period dt,
with F linear between its samples, for d_i steps per DOF (``controller.delay_steps``), and
the table is commanded there:

    u_PS,i(t_k) = q_i(t_k + d_i dt),      u_NS(t_k) = -lam_PS(t_k).

:func:`predict_into` is also the reference generator of controllers/tracking_mpc.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.base import CoordinatorBase, RunInfo
from controllers.closed_form import _ns_arrays
from controllers.linalg import cholesky_solve_mat
from controllers.params import link_count
from controllers.prediction import NQ, NX, fill_ns_continuous, ns_work_shape

__all__ = ["ModelBasedCoordinator", "ModelBasedParams", "NSPredictor", "load_map"]


@dataclass(frozen=True)
class ModelBasedParams:
    """``n_links`` the specimen's links (J (n_links, 6), lam and u_NS (n_links,)); ``height``
    h of the NS box (m, ns.height: C lies h/2 below the top face); ``known_load``: use the
    known future external load (False: hold the load at F(t_k))."""

    n_links: int
    height: float = 0.5
    known_load: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_links", link_count(self.n_links))


@njit(cache=True)
def load_map_into(q: np.ndarray, height: float, lmap: np.ndarray) -> None:
    """Generalized forces (6,) = lmap (6, 3) @ F of a force F (3,) at C, fixed frame."""
    cf, sf = math.cos(q[3]), math.sin(q[3])
    ct, st = math.cos(q[4]), math.sin(q[4])
    cp, sp = math.cos(q[5]), math.sin(q[5])
    # a_z = R_z R_y R_x e_z and r = -h/2 a_z
    half = -0.5 * height
    rx = half * (cp * st * cf + sp * sf)
    ry = half * (sp * st * cf - cp * sf)
    rz = half * (ct * cf)
    # columns of W: the angular velocity per unit rate of phi, theta, psi
    w = ((cp * ct, sp * ct, -st), (-sp, cp, 0.0), (0.0, 0.0, 1.0))
    lmap[:, :] = 0.0
    for i in range(3):
        lmap[i, i] = 1.0
    # row j of W^T [r]_x: w_j . (r x e_c) = e_c . (w_j x r)
    for jj in range(3):
        wx, wy, wz = w[jj]
        lmap[3 + jj, 0] = wy * rz - wz * ry
        lmap[3 + jj, 1] = wz * rx - wx * rz
        lmap[3 + jj, 2] = wx * ry - wy * rx


def load_map(q: np.ndarray, height: float) -> np.ndarray:
    """L (6, 3): generalized forces of a unit force at C along the fixed axes, at pose ``q``."""
    out = np.empty((NQ, 3))
    load_map_into(np.ascontiguousarray(q, dtype=float), float(height), out)
    return out


@njit(cache=True)
def _derivative_lower(at, bt, ct, minv_l, x, lam, df, out):
    for r in range(NQ):
        out[r] = x[NQ + r]
        v = ct[NQ + r]
        for s in range(NX):
            v += at[NQ + r, s] * x[s]
        for s in range(lam.shape[0]):
            v += bt[NQ + r, s] * lam[s]
        for c in range(3):
            v += minv_l[r, c] * df[c]
        out[NQ + r] = v


@njit(cache=True)
def predict_into(m, f, j, k_ns, c_ns, q, qd, lam0, lam1, load, k, dt, height, use_load,
                 targets, at, bt, ct, work, minv_l, x, xt, k1, k2, df0, df1, out) -> bool:
    """Poses ``out[r, i] = q_i(t_k + targets[r, i] dt)`` of the linearized NS (eq. (35)).

    ``m, f, j, k_ns, c_ns`` the NS terms at (q, qd) (6,), J (n_l, 6) for n_l links; interface
    force from ``lam0`` to ``lam1`` (n_l,) over the first step, then held; ``load`` (rows, 3)
    the known external force at C, row k at t_k (held after the last row); ``targets`` (n, 6)
    step counts >= 0. Scratch: at (12, 12), bt (12, n_l), ct (12,), work (6, 19 + n_l),
    minv_l (6, 3), x, xt, k1, k2 (12,), df0, df1 (3,). Returns False if M is not positive
    definite.
    """
    if not fill_ns_continuous(m, f, j, k_ns, c_ns, q, qd, at, bt, ct, work):
        return False
    load_map_into(q, height, minv_l)
    cholesky_solve_mat(work[:, 0:NQ], minv_l)     # M^-1 L with the factor left in work
    n_t = targets.shape[0]
    steps = 0
    for r in range(n_t):
        for i in range(NQ):
            if targets[r, i] > steps:
                steps = targets[r, i]
            if targets[r, i] == 0:
                out[r, i] = q[i]
    for i in range(NQ):
        x[i] = q[i]
        x[NQ + i] = qd[i]
    last = load.shape[0] - 1
    base = min(k, last)
    df0[:] = 0.0
    df1[:] = 0.0
    for step in range(steps):
        if use_load:
            a0 = min(k + step, last)
            a1 = min(k + step + 1, last)
            for c in range(3):
                df0[c] = load[a0, c] - load[base, c]
                df1[c] = load[a1, c] - load[base, c]
        _derivative_lower(at, bt, ct, minv_l, x, lam0 if step == 0 else lam1, df0, k1)
        for s in range(NX):
            xt[s] = x[s] + dt * k1[s]
        _derivative_lower(at, bt, ct, minv_l, xt, lam1, df1, k2)
        for s in range(NX):
            x[s] += 0.5 * dt * (k1[s] + k2[s])
        for r in range(n_t):
            for i in range(NQ):
                if targets[r, i] == step + 1:
                    out[r, i] = x[i]
    return True


#: The (12,) scratch vectors of :func:`predict_into`, rows of ``NSPredictor._vec``.
_STATE_SCRATCH = ("x", "xt", "k1", "k2")


class NSPredictor:
    """Preallocated :func:`predict_into` for fixed ``targets`` (n, 6) step counts and
    ``n_links`` links."""

    def __init__(self, targets: np.ndarray, dt: float, height: float, known_load: bool,
                 n_links: int) -> None:
        self.targets = np.ascontiguousarray(targets, dtype=np.int64)
        self.dt = float(dt)
        self.height = float(height)
        self.known_load = bool(known_load)
        self.n_links = n = link_count(n_links)
        self.load = np.zeros((1, 3))
        self.out = np.zeros((self.targets.shape[0], NQ))
        self.lam1 = np.zeros(n)
        self._at, self._bt, self._ct = np.zeros((NX, NX)), np.zeros((NX, n)), np.zeros(NX)
        self._work = np.zeros(ns_work_shape(n))
        self._minv_l = np.zeros((NQ, 3))
        self._vec = np.zeros((len(_STATE_SCRATCH), NX))
        self._df = np.zeros((2, 3))

    def predict(self, q, qd, lam0, lam1, ns_terms, k: int) -> bool:
        """Fill ``out`` (n, 6); False if the NS mass matrix is not positive definite.
        ValueError unless J is (n_links, 6) and ``lam0``, ``lam1`` (n_links,)."""
        m, f, j, k_ns, c_ns = _ns_arrays(ns_terms)
        n = self.n_links
        if np.shape(j) != (n, NQ) or np.shape(lam0) != (n,) or np.shape(lam1) != (n,):
            raise ValueError(f"NSPredictor is built for {n} links: J must be ({n}, 6) and the "
                             f"interface forces ({n},), got {np.shape(j)}, {np.shape(lam0)}, "
                             f"{np.shape(lam1)}")
        v, d = self._vec, self._df
        return predict_into(m, f, j, k_ns, c_ns, q, qd, lam0, lam1, self.load, k, self.dt,
                            self.height, self.known_load, self.targets, self._at, self._bt,
                            self._ct, self._work, self._minv_l, v[0], v[1], v[2], v[3], d[0],
                            d[1], self.out)


class PredictingCoordinator(CoordinatorBase):
    """A coordinator whose table command comes from an :class:`NSPredictor`: ``bind`` rebuilds
    it for the run's per-DOF delays and hands it the known load and the live clock."""

    predictor: NSPredictor
    _clock = None

    def _make_predictor(self, delay_steps) -> None:
        raise NotImplementedError

    def bind(self, info: RunInfo) -> None:
        self.info = info
        self._make_predictor(info.delay_steps)
        self.predictor.load = np.ascontiguousarray(info.load, dtype=float)
        self._clock = info.clock


class ModelBasedCoordinator(PredictingCoordinator):
    """u_PS,i = the NS model's q_i one delay d_i ahead; u_NS = -lam_PS (n_links,).

    If the NS mass matrix is not positive definite the last command is held and
    ``solver_failures`` counts it. ``step`` returns internal buffers.
    """

    def __init__(self, params: ModelBasedParams, dt: float,
                 delay_steps=(0, 0, 0, 0, 0, 0)) -> None:
        self.params = params
        self.dt = dt
        self.u_ps = np.zeros(NQ)
        self.u_ns = np.zeros(params.n_links)
        self._clock = None
        self._make_predictor(delay_steps)
        self.reset()

    def _make_predictor(self, delay_steps) -> None:
        targets = np.asarray(delay_steps, dtype=np.int64).reshape(1, NQ)
        self.predictor = NSPredictor(targets, self.dt, self.params.height,
                                     self.params.known_load, self.params.n_links)

    def reset(self) -> None:
        self.reset_outputs()

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        np.negative(lam_ps, out=self.u_ns)
        k = 0 if self._clock is None else self._clock.k
        if self.predictor.predict(q_ns, qd_ns, lam_ns, self.u_ns, ns_terms, k):
            self.u_ps[:] = self.predictor.out[0]
            self.last_status = "solved"
        else:
            self.solver_failures += 1
            self.last_status = "NS mass matrix not positive definite"
        return self.u_ps, self.u_ns
