"""Prediction models of the two substructures at the prediction step dtp = n DT.

Each substructure s in {PS, NS} is predicted in the affine form of eqs (23) and (26),

    z_{j+1} = A z_j + B u_j + c,        z = [q (6); qdot (6); lam (n_l)]  (12 + n_l,),

with ``u`` the PS displacement command (6,) or the next NS interface force (n_l,), eq. (32),
n_l the number of links of the specimen (the paper's four cords: z (16,)). Every
kernel takes n_l from the shapes of the arrays it is handed (G (n_l, 6), J (n_l, 6)).
Units: q in m and rad, qdot in m/s and rad/s, lam in N, dtp and tau in s.

PS + transfer system (Sec. 4.1):

- ``lag``: the first-order lag of eq. (28), sampled exactly over dtp, eq. (29); the
  predicted load-cell force follows the linear cords, eq. (30), written here as
  ``lam_{j+1} = lam_j - G (q_{j+1} - q_j)`` with ``G = (J^T)^+ K_PS`` (n_l, 6) the map from a
  pose increment to the tension increment and K_PS the positive tangent stiffness of the
  predictive PS model. With this bench's sign convention (``lam_ps`` = tension > 0) a
  positive stiffness *lowers* the tension when the table rises, hence the minus sign. The
  matrices of eq. (31) as printed carry ``(e - 1) K`` in A and ``(1 - e) K`` in B, i.e. the
  opposite sign on their 'K': the paper's K_i^PS there stands for ``-(J^T)^-1 K_PS`` of eq.
  (30). The model below is eq. (29)-(30) literally; it equals eq. (31) with K -> -G.
- ``delay``: the reduced model of Sec. 5.1: the command is realised one prediction step
  later, ``q_{j+1} = u_j``, ``qdot_{j+1} = (u_j - q_j) / dtp``, and eq. (30) for lam.

NS (eqs (32)-(35)): the equation of motion (14), ``M qdd + f + J^T lam = 0``, linearized at
the current state with K_ns = d(M a + f + J^T lam)/dq (at the current acceleration a) and
C_ns = df/dqdot, gives the continuous model ``xdot = At x + Bt lam + ct`` of eq. (35),
x = [q; qdot] (12,). One Heun (RK2) step of length dtp with lam varying linearly from
lam_j to u_j gives A_NS, B_NS, c_NS of eqs (33)-(34); the last n_l rows realise
``lam_{j+1} = u_j``, eq. (32). The mass matrix is factorized (Cholesky), never inverted.

The ``fill_*`` kernels write into preallocated arrays and are what the controllers call;
the functions without the prefix allocate and are for tests and interactive use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controllers.linalg import cholesky_inplace, cholesky_solve_mat

#: Generalized coordinates and the kinematic state [q; qdot] of one substructure.
NQ = 6
NX = 2 * NQ
#: Slices of z = [q; qdot; lam] (the lam rows run to the end, one per link).
Q_ROWS = slice(0, NQ)
QD_ROWS = slice(NQ, NX)
LAM_ROWS = slice(NX, None)


def state_size(n_links: int) -> int:
    """Rows of z = [q (6); qdot (6); lam (n_links)] for a specimen of ``n_links`` links."""
    return NX + n_links


def ns_work_shape(n_links: int) -> tuple[int, int]:
    """Shape of the scratch of :func:`fill_ns_continuous`: (6, 6 + 6 + 6 + n_links + 1)."""
    return (NQ, 3 * NQ + n_links + 1)


@njit(cache=True)
def fill_ps_lag(g_ps: np.ndarray, dtp: float, tau: float, a: np.ndarray, b: np.ndarray,
                c: np.ndarray) -> None:
    """First-order-lag PS-TS model, eqs (29)-(30), into ``a`` (nz, nz), ``b`` (nz, 6), ``c``
    (nz,), nz = 12 + n_l.

    ``g_ps`` (n_l, 6) in N/m and N/rad is G = (J^T)^+ K_PS; ``tau`` the model time constant.
    """
    nlam = g_ps.shape[0]
    e = math.exp(-dtp / tau)
    a[:, :] = 0.0
    b[:, :] = 0.0
    c[:] = 0.0
    for i in range(NQ):
        a[i, i] = e                         # q_{j+1} = e q_j + (1 - e) u_j
        b[i, i] = 1.0 - e
        a[NQ + i, i] = -e / tau             # qdot_{j+1} = e (u_j - q_j) / tau
        b[NQ + i, i] = e / tau
    for r in range(nlam):                   # lam_{j+1} = lam_j - G (q_{j+1} - q_j)
        a[NX + r, NX + r] = 1.0
        for k in range(NQ):
            a[NX + r, k] = (1.0 - e) * g_ps[r, k]
            b[NX + r, k] = -(1.0 - e) * g_ps[r, k]


@njit(cache=True)
def fill_ps_delay(g_ps: np.ndarray, dtp: float, a: np.ndarray, b: np.ndarray,
                  c: np.ndarray) -> None:
    """Pure-delay PS-TS model of the reduced form (Sec. 5.1) into ``a``, ``b``, ``c``.

    q_{j+1} = u_j, qdot_{j+1} = (u_j - q_j) / dtp, lam_{j+1} = lam_j - G (u_j - q_j);
    ``g_ps`` (n_l, 6), ``a`` (nz, nz), ``b`` (nz, 6), ``c`` (nz,), nz = 12 + n_l.
    """
    nlam = g_ps.shape[0]
    a[:, :] = 0.0
    b[:, :] = 0.0
    c[:] = 0.0
    for i in range(NQ):
        b[i, i] = 1.0
        a[NQ + i, i] = -1.0 / dtp
        b[NQ + i, i] = 1.0 / dtp
    for r in range(nlam):
        a[NX + r, NX + r] = 1.0
        for k in range(NQ):
            a[NX + r, k] = g_ps[r, k]
            b[NX + r, k] = -g_ps[r, k]


@njit(cache=True)
def fill_ns_continuous(m: np.ndarray, f: np.ndarray, j: np.ndarray, k_ns: np.ndarray,
                       c_ns: np.ndarray, q: np.ndarray, qd: np.ndarray, at: np.ndarray,
                       bt: np.ndarray, ct: np.ndarray, work: np.ndarray) -> bool:
    """Continuous NS model of eq. (35) into ``at`` (12, 12), ``bt`` (12, n_l), ``ct`` (12,).

    ``m`` (6, 6) kg / kg m^2, ``f`` (6,), ``j`` (n_l, 6), ``k_ns`` (6, 6), ``c_ns`` (6, 6),
    ``q``, ``qd`` (6,). ``work`` (6, 6 + 6 + 6 + n_l + 1) scratch (:func:`ns_work_shape`):
    [L | M^-1 K | M^-1 C | M^-1 J^T | M^-1 (f - K q - C qd)]. Returns False if M is not
    positive definite.
    """
    nlam = j.shape[0]
    lmat = work[:, 0:NQ]
    rhs = work[:, NQ:]
    for r in range(NQ):
        for s in range(NQ):
            lmat[r, s] = m[r, s]
            rhs[r, s] = k_ns[r, s]
            rhs[r, NQ + s] = c_ns[r, s]
        for s in range(nlam):
            rhs[r, 2 * NQ + s] = j[s, r]
        v = f[r]
        for s in range(NQ):
            v -= k_ns[r, s] * q[s] + c_ns[r, s] * qd[s]
        rhs[r, 2 * NQ + nlam] = v
    if not cholesky_inplace(lmat):
        return False
    cholesky_solve_mat(lmat, rhs)
    at[:, :] = 0.0
    bt[:, :] = 0.0
    ct[:] = 0.0
    for r in range(NQ):
        at[r, NQ + r] = 1.0
        for s in range(NQ):
            at[NQ + r, s] = -rhs[r, s]
            at[NQ + r, NQ + s] = -rhs[r, NQ + s]
        for s in range(nlam):
            bt[NQ + r, s] = -rhs[r, 2 * NQ + s]
        ct[NQ + r] = -rhs[r, 2 * NQ + nlam]
    return True


@njit(cache=True)
def fill_ns_rk2(at: np.ndarray, bt: np.ndarray, ct: np.ndarray, dtp: float, a: np.ndarray,
                b: np.ndarray, c: np.ndarray) -> None:
    """RK2 (Heun) discretisation of the continuous NS model, eqs (33)-(34).

    ``at`` (12, 12), ``bt`` (12, n_l), ``ct`` (12,) into ``a`` (nz, nz), ``b`` (nz, n_l),
    ``c`` (nz,), nz = 12 + n_l; the lam rows of ``a`` are zero and those of ``b`` the identity,
    eq. (32).
    """
    nlam = bt.shape[1]
    h = dtp
    hh = 0.5 * h * h
    a[:, :] = 0.0
    b[:, :] = 0.0
    c[:] = 0.0
    for r in range(NX):
        for s in range(NX):
            v = 0.0
            for k in range(NX):
                v += at[r, k] * at[k, s]
            a[r, s] = h * at[r, s] + hh * v
        a[r, r] += 1.0
        for s in range(nlam):
            v = 0.0
            for k in range(NX):
                v += at[r, k] * bt[k, s]
            a[r, NX + s] = 0.5 * h * bt[r, s] + hh * v
            b[r, s] = 0.5 * h * bt[r, s]
        v = 0.0
        for k in range(NX):
            v += at[r, k] * ct[k]
        c[r] = h * ct[r] + hh * v
    for s in range(nlam):
        b[NX + s, s] = 1.0


def ps_lag_model(g_ps: np.ndarray, dtp: float, tau: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (nz, nz), B (nz, 6), c (nz,)) of the first-order-lag PS-TS model, eqs (29)-(30),
    for ``g_ps`` (n_l, 6); nz = 12 + n_l."""
    g_ps = np.ascontiguousarray(g_ps, dtype=float)
    nz = state_size(g_ps.shape[0])
    a, b, c = np.empty((nz, nz)), np.empty((nz, NQ)), np.empty(nz)
    fill_ps_lag(g_ps, float(dtp), float(tau), a, b, c)
    return a, b, c


def ps_delay_model(g_ps: np.ndarray, dtp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (nz, nz), B (nz, 6), c (nz,)) of the pure-delay PS-TS model (Sec. 5.1), for ``g_ps``
    (n_l, 6); nz = 12 + n_l."""
    g_ps = np.ascontiguousarray(g_ps, dtype=float)
    nz = state_size(g_ps.shape[0])
    a, b, c = np.empty((nz, nz)), np.empty((nz, NQ)), np.empty(nz)
    fill_ps_delay(g_ps, float(dtp), a, b, c)
    return a, b, c


def ns_continuous_model(m: np.ndarray, f: np.ndarray, j: np.ndarray, k_ns: np.ndarray,
                        c_ns: np.ndarray, q: np.ndarray, qd: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(At (12, 12), Bt (12, n_l), ct (12,)) of eq. (35) for ``j`` (n_l, 6); raises ValueError
    if M is not SPD."""
    arrays = [np.ascontiguousarray(x, dtype=float) for x in (m, f, j, k_ns, c_ns, q, qd)]
    n_links = arrays[2].shape[0]
    at, bt, ct = np.empty((NX, NX)), np.empty((NX, n_links)), np.empty(NX)
    work = np.empty(ns_work_shape(n_links))
    if not fill_ns_continuous(*arrays, at, bt, ct, work):
        raise ValueError("NS mass matrix is not positive definite")
    return at, bt, ct


def ns_model(m: np.ndarray, f: np.ndarray, j: np.ndarray, k_ns: np.ndarray, c_ns: np.ndarray,
             q: np.ndarray, qd: np.ndarray, dtp: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_NS (nz, nz), B_NS (nz, n_l), c_NS (nz,)) of eqs (33)-(35) at prediction step ``dtp``
    for ``j`` (n_l, 6); nz = 12 + n_l."""
    at, bt, ct = ns_continuous_model(m, f, j, k_ns, c_ns, q, qd)
    n_links = bt.shape[1]
    nz = state_size(n_links)
    a, b, c = np.empty((nz, nz)), np.empty((nz, n_links)), np.empty(nz)
    fill_ns_rk2(at, bt, ct, float(dtp), a, b, c)
    return a, b, c
