"""Prediction models of the two substructures at the prediction step dtp = n DT.

Each substructure s in {PS, NS} is predicted in the affine form of eqs (23) and (26),

    z_{j+1} = A z_j + B u_j + c,        z = [q (6); qdot (6); lam (4)]  (16,),

with ``u`` the PS displacement command (6,) or the next NS interface force (4,), eq. (32).
Units: q in m and rad, qdot in m/s and rad/s, lam in N, dtp and tau in s.

PS + transfer system (Sec. 4.1):

- ``lag``: the first-order lag of eq. (28), sampled exactly over dtp, eq. (29); the
  predicted load-cell force follows the linear cords, eq. (30), written here as
  ``lam_{j+1} = lam_j - G (q_{j+1} - q_j)`` with ``G = (J^T)^+ K_PS`` (4, 6) the map from a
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
lam_j to u_j gives A_NS, B_NS, c_NS of eqs (33)-(34); the last four rows realise
``lam_{j+1} = u_j``, eq. (32). The mass matrix is factorized (Cholesky), never inverted.

The ``fill_*`` kernels write into preallocated arrays and are what the controllers call;
the functions without the prefix allocate and are for tests and interactive use.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controllers.linalg import cholesky_inplace, cholesky_solve_mat

#: Generalized coordinates, interface forces and the state of one substructure.
NQ = 6
NLAM = 4
NX = 2 * NQ
NZ = NX + NLAM
#: Slices of z = [q; qdot; lam].
Q_ROWS = slice(0, NQ)
QD_ROWS = slice(NQ, NX)
LAM_ROWS = slice(NX, NZ)


@njit(cache=True)
def fill_ps_lag(g_ps: np.ndarray, dtp: float, tau: float, a: np.ndarray, b: np.ndarray,
                c: np.ndarray) -> None:
    """First-order-lag PS-TS model, eqs (29)-(30), into ``a`` (16, 16), ``b`` (16, 6), ``c`` (16,).

    ``g_ps`` (4, 6) in N/m and N/rad is G = (J^T)^+ K_PS; ``tau`` the model time constant.
    """
    e = math.exp(-dtp / tau)
    a[:, :] = 0.0
    b[:, :] = 0.0
    c[:] = 0.0
    for i in range(NQ):
        a[i, i] = e                         # q_{j+1} = e q_j + (1 - e) u_j
        b[i, i] = 1.0 - e
        a[NQ + i, i] = -e / tau             # qdot_{j+1} = e (u_j - q_j) / tau
        b[NQ + i, i] = e / tau
    for r in range(NLAM):                   # lam_{j+1} = lam_j - G (q_{j+1} - q_j)
        a[NX + r, NX + r] = 1.0
        for k in range(NQ):
            a[NX + r, k] = (1.0 - e) * g_ps[r, k]
            b[NX + r, k] = -(1.0 - e) * g_ps[r, k]


@njit(cache=True)
def fill_ps_delay(g_ps: np.ndarray, dtp: float, a: np.ndarray, b: np.ndarray,
                  c: np.ndarray) -> None:
    """Pure-delay PS-TS model of the reduced form (Sec. 5.1) into ``a``, ``b``, ``c``.

    q_{j+1} = u_j, qdot_{j+1} = (u_j - q_j) / dtp, lam_{j+1} = lam_j - G (u_j - q_j).
    """
    a[:, :] = 0.0
    b[:, :] = 0.0
    c[:] = 0.0
    for i in range(NQ):
        b[i, i] = 1.0
        a[NQ + i, i] = -1.0 / dtp
        b[NQ + i, i] = 1.0 / dtp
    for r in range(NLAM):
        a[NX + r, NX + r] = 1.0
        for k in range(NQ):
            a[NX + r, k] = g_ps[r, k]
            b[NX + r, k] = -g_ps[r, k]


@njit(cache=True)
def fill_ns_continuous(m: np.ndarray, f: np.ndarray, j: np.ndarray, k_ns: np.ndarray,
                       c_ns: np.ndarray, q: np.ndarray, qd: np.ndarray, at: np.ndarray,
                       bt: np.ndarray, ct: np.ndarray, work: np.ndarray) -> bool:
    """Continuous NS model of eq. (35) into ``at`` (12, 12), ``bt`` (12, 4), ``ct`` (12,).

    ``m`` (6, 6) kg / kg m^2, ``f`` (6,), ``j`` (4, 6), ``k_ns`` (6, 6), ``c_ns`` (6, 6), ``q``,
    ``qd`` (6,). ``work`` (6, 6 + 6 + 6 + 4 + 1) scratch: [L | M^-1 K | M^-1 C | M^-1 J^T |
    M^-1 (f - K q - C qd)]. Returns False if M is not positive definite.
    """
    lmat = work[:, 0:NQ]
    rhs = work[:, NQ:]
    for r in range(NQ):
        for s in range(NQ):
            lmat[r, s] = m[r, s]
            rhs[r, s] = k_ns[r, s]
            rhs[r, NQ + s] = c_ns[r, s]
        for s in range(NLAM):
            rhs[r, 2 * NQ + s] = j[s, r]
        v = f[r]
        for s in range(NQ):
            v -= k_ns[r, s] * q[s] + c_ns[r, s] * qd[s]
        rhs[r, 2 * NQ + NLAM] = v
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
        for s in range(NLAM):
            bt[NQ + r, s] = -rhs[r, 2 * NQ + s]
        ct[NQ + r] = -rhs[r, 2 * NQ + NLAM]
    return True


@njit(cache=True)
def fill_ns_rk2(at: np.ndarray, bt: np.ndarray, ct: np.ndarray, dtp: float, a: np.ndarray,
                b: np.ndarray, c: np.ndarray) -> None:
    """RK2 (Heun) discretisation of the continuous NS model, eqs (33)-(34).

    Into ``a`` (16, 16), ``b`` (16, 4), ``c`` (16,); the lam rows of ``a`` are zero and those
    of ``b`` the identity, eq. (32).
    """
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
        for s in range(NLAM):
            v = 0.0
            for k in range(NX):
                v += at[r, k] * bt[k, s]
            a[r, NX + s] = 0.5 * h * bt[r, s] + hh * v
            b[r, s] = 0.5 * h * bt[r, s]
        v = 0.0
        for k in range(NX):
            v += at[r, k] * ct[k]
        c[r] = h * ct[r] + hh * v
    for s in range(NLAM):
        b[NX + s, s] = 1.0


def ps_lag_model(g_ps: np.ndarray, dtp: float, tau: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (16, 16), B (16, 6), c (16,)) of the first-order-lag PS-TS model, eqs (29)-(30)."""
    a, b, c = np.empty((NZ, NZ)), np.empty((NZ, NQ)), np.empty(NZ)
    fill_ps_lag(np.ascontiguousarray(g_ps, dtype=float), float(dtp), float(tau), a, b, c)
    return a, b, c


def ps_delay_model(g_ps: np.ndarray, dtp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (16, 16), B (16, 6), c (16,)) of the pure-delay PS-TS model (Sec. 5.1)."""
    a, b, c = np.empty((NZ, NZ)), np.empty((NZ, NQ)), np.empty(NZ)
    fill_ps_delay(np.ascontiguousarray(g_ps, dtype=float), float(dtp), a, b, c)
    return a, b, c


def ns_continuous_model(m: np.ndarray, f: np.ndarray, j: np.ndarray, k_ns: np.ndarray,
                        c_ns: np.ndarray, q: np.ndarray, qd: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(At (12, 12), Bt (12, 4), ct (12,)) of eq. (35); raises ValueError if M is not SPD."""
    at, bt, ct = np.empty((NX, NX)), np.empty((NX, NLAM)), np.empty(NX)
    work = np.empty((NQ, 3 * NQ + NLAM + 1))
    arrays = [np.ascontiguousarray(x, dtype=float) for x in (m, f, j, k_ns, c_ns, q, qd)]
    if not fill_ns_continuous(*arrays, at, bt, ct, work):
        raise ValueError("NS mass matrix is not positive definite")
    return at, bt, ct


def ns_model(m: np.ndarray, f: np.ndarray, j: np.ndarray, k_ns: np.ndarray, c_ns: np.ndarray,
             q: np.ndarray, qd: np.ndarray, dtp: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_NS (16, 16), B_NS (16, 4), c_NS (16,)) of eqs (33)-(35) at prediction step ``dtp``."""
    at, bt, ct = ns_continuous_model(m, f, j, k_ns, c_ns, q, qd)
    a, b, c = np.empty((NZ, NZ)), np.empty((NZ, NLAM)), np.empty(NZ)
    fill_ns_rk2(at, bt, ct, float(dtp), a, b, c)
    return a, b, c
