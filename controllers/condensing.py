"""Condensed prediction over the horizon, eqs (39)-(41), and the dense regulation QP, eq. (42).

For one substructure with model z_{j+1} = A z_j + B u_j + c (prediction.py), the stacked
predictions Z = [z_1; ...; z_N] over the horizon N are affine in the stacked inputs
U = [u_0; ...; u_{N-1}], eq. (39): ``Z = calA z_0 + calB U + calC`` with the matrices of
eq. (41). :func:`condense` builds them by O(N) recursion (A^k B and the partial sums of
A^k c are each obtained from the previous one with one product).

The regulation cost of eqs (22)/(42)-(45) on the residuals
``y_j = [x_PS_j - x_NS_j; lam_PS_j + lam_NS_j] = z_PS_j + S z_NS_j``, S = diag(-I_12, I_{n_l})
(the diagonal block of S-/+ in eq. (43)), is a dense QP in the inputs. Here it is written as

    minimize  1/2 v^T H v + g^T v     (= J / 2 + const, the same minimiser as eq. (42))

in *time-major, scaled* variables: with nu = 6 + n_l inputs per step (n_l links),
v[nu j : nu j + 6] = u_PS_j / s_PS and v[nu j + 6 : nu (j + 1)] = u_NS_j / s_NS, with
``scale`` = (s_PS (6), s_NS (n_l)) (in this bench the box bounds, so that the bounds become
|v| <= 1), and H, g divided by
``sigma = max diag`` of the scaled Hessian so that solver tolerances see a unit-scaled
problem. :func:`regulation_qp_reference` is the literal, unscaled, paper-ordered
([U_PS; U_NS]) eqs (42)-(46), kept as the oracle that the fast kernel is tested against.

The fast kernel exploits the block-Toeplitz structure of eq. (41): with
P_m = [A_PS^m B_PS D_PS, S A_NS^m B_NS D_NS] (nz, nu) the sensitivity of y_{j+1} to input
block j - m, the Hessian blocks obey ``H_{a,b} = H_{a+1,b+1} + P_{N-1-a}^T Q P_{N-1-b}``,
so H costs O(N^2) block products instead of the O(N^3) of forming calB^T Q calB.

Sizes: nz = 12 + n_l rows of z = [q; qdot; lam] (prediction.py), nu = 6 + n_l for n_l
links (the paper's four cords: nz = 16, nu = 10). :func:`condense_into` reads them from the
shapes of the models it is handed; :func:`regulation_qp_into` from the length of its Q
diagonal, a tuple, so that numba compiles it once per link count with constant loop bounds
(its docstring says why).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controllers.linalg import FAST
from controllers.prediction import NQ, NX, state_size

#: PS inputs per prediction step (6 displacements); the NS has one interface force per link.
NU_PS = NQ


#: Rows of the scratch ``tmp`` of :func:`regulation_qp_into`: the PS and NS free responses,
#: the residual signs and one work row.
QP_SCRATCH_ROWS = 4


def input_size(n_links: int) -> int:
    """Inputs per prediction step, nu = 6 (u_PS) + n_links (u_NS)."""
    return NU_PS + n_links


def weight_tuple(qdiag) -> tuple[float, ...]:
    """The diagonal of Q as :func:`regulation_qp_into` takes it: a tuple of floats."""
    return tuple(float(x) for x in np.asarray(qdiag, dtype=float).ravel())


def residual_sign(n_links: int) -> np.ndarray:
    """Diagonal of S in eq. (43) (12 + n_links,): -1 on the state rows, +1 on the force rows
    of z_NS."""
    return np.concatenate([-np.ones(NX), np.ones(n_links)])


@njit(cache=True)
def condense_into(a: np.ndarray, b: np.ndarray, c: np.ndarray, cal_a: np.ndarray,
                  cal_b: np.ndarray, cal_c: np.ndarray) -> None:
    """Condensed prediction matrices of eq. (41) for the horizon N = cal_a.shape[0] // nz.

    ``a`` (nz, nz), ``b`` (nz, nu), ``c`` (nz,) -> ``cal_a`` (N nz, nz), ``cal_b`` (N nz, N nu)
    (block lower-triangular Toeplitz), ``cal_c`` (N nz,). O(N) recursion: row block j of
    cal_a is A times row block j-1; the first block column of cal_b is [B; A B; A^2 B; ...];
    cal_c_j = A cal_c_{j-1} + c.
    """
    nz = a.shape[0]
    nu = b.shape[1]
    n_h = cal_a.shape[0] // nz
    cal_b[:, :] = 0.0
    cal_a[0:nz, :] = a
    cal_b[0:nz, 0:nu] = b
    cal_c[0:nz] = c
    for j in range(1, n_h):
        r0 = (j - 1) * nz
        r1 = j * nz
        for r in range(nz):
            for s in range(nz):
                v = 0.0
                for k in range(nz):
                    v += a[r, k] * cal_a[r0 + k, s]
                cal_a[r1 + r, s] = v
            for s in range(nu):
                v = 0.0
                for k in range(nz):
                    v += a[r, k] * cal_b[r0 + k, s]
                cal_b[r1 + r, s] = v
            v = c[r]
            for k in range(nz):
                v += a[r, k] * cal_c[r0 + k]
            cal_c[r1 + r] = v
    for j in range(1, n_h):  # Toeplitz: block (j, k) = block (j - k, 0)
        for k in range(1, j + 1):
            src = cal_b[(j - k) * nz:(j - k + 1) * nz, 0:nu]
            cal_b[j * nz:(j + 1) * nz, k * nu:(k + 1) * nu] = src


def condense(a: np.ndarray, b: np.ndarray, c: np.ndarray, horizon: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(calA (N nz, nz), calB (N nz, N nu), calC (N nz,)) of eqs (39)-(41)."""
    nz, nu = b.shape
    cal_a = np.empty((horizon * nz, nz))
    cal_b = np.empty((horizon * nz, horizon * nu))
    cal_c = np.empty(horizon * nz)
    condense_into(np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float),
                  np.ascontiguousarray(c, dtype=float), cal_a, cal_b, cal_c)
    return cal_a, cal_b, cal_c


@njit(cache=True, fastmath=FAST)
def regulation_qp_into(a_ps: np.ndarray, b_ps: np.ndarray, c_ps: np.ndarray, z_ps: np.ndarray,
                       a_ns: np.ndarray, b_ns: np.ndarray, c_ns: np.ndarray, z_ns: np.ndarray,
                       qdiag: tuple[float, ...], wdiag: np.ndarray, scale: np.ndarray,
                       h: np.ndarray, g: np.ndarray, p_blk: np.ndarray, r0: np.ndarray,
                       tmp: np.ndarray) -> float:
    """Scaled, normalized dense QP of eq. (42) into ``h`` (nu N, nu N), ``g`` (nu N,); returns
    sigma. nz = 12 + n_l for n_l links, nu = 6 + n_l.

    Models (nz, nz) / (nz, 6 | n_l) / (nz,) of PS and NS, their initial states ``z_ps``,
    ``z_ns`` (nz,), ``qdiag`` the diagonal of Q (>= 0) as a *tuple* of nz floats, ``wdiag``
    (nu,) of W, ``scale`` (nu,) the input scaling. The sizes come from ``len(qdiag)``: a
    tuple's length is part of its numba type, so every loop bound below is a compile-time
    constant and each link count gets its own specialised machine code, as fast as code
    written for that count, and (with the reassociating FAST flags) with the rounding of
    code written for it (the paper's four cords: the bits of the kernel that had 16 and 10
    as constants). Scratch: ``p_blk`` (N, nu, nz) (left holding P_m^T Q^1/2), ``r0`` (N, nz)
    (left holding Q^1/2 y_j of the free response), ``tmp`` (QP_SCRATCH_ROWS, nz). The
    unscaled problem is H_u = sigma D^-1 H D^-1, g_u = sigma D^-1 g.
    """
    nz = len(qdiag)
    n_lam = nz - NX
    nu = NU_PS + n_lam
    n_h = g.shape[0] // nu
    sgn = tmp[2]
    for r in range(nz):
        sgn[r] = -1.0 if r < NX else 1.0
    # P_m^T, stored transposed so that the inner loops run along contiguous rows:
    # P_0 = [B_PS D_PS, S B_NS D_NS]; P_m = [A_PS P_{m-1}^PS, S A_NS S P_{m-1}^NS]
    for r in range(nz):
        for s in range(NU_PS):
            p_blk[0, s, r] = b_ps[r, s] * scale[s]
        for s in range(n_lam):
            p_blk[0, NU_PS + s, r] = sgn[r] * b_ns[r, s] * scale[NU_PS + s]
    for m in range(1, n_h):
        prev = p_blk[m - 1]
        cur = p_blk[m]
        for s in range(NU_PS):
            for r in range(nz):
                v = 0.0
                for k in range(nz):
                    v += a_ps[r, k] * prev[s, k]
                cur[s, r] = v
        for s in range(NU_PS, nu):
            for r in range(nz):
                v = 0.0
                for k in range(nz):
                    v += a_ns[r, k] * sgn[k] * prev[s, k]
                cur[s, r] = sgn[r] * v
    # free response (zero input) and its residual y_{j+1}
    zp = tmp[0]
    zn = tmp[1]
    zq = tmp[3]
    # (element loops rather than slice copies: a slice copy compiles numba's shape-mismatch
    # error formatting, seconds of a cold start)
    for r in range(nz):
        zp[r] = z_ps[r]
        zn[r] = z_ns[r]
    for j in range(n_h):
        for r in range(nz):
            v = c_ps[r]
            for k in range(nz):
                v += a_ps[r, k] * zp[k]
            zq[r] = v
        for r in range(nz):
            zp[r] = zq[r]
        for r in range(nz):
            v = c_ns[r]
            for k in range(nz):
                v += a_ns[r, k] * zn[k]
            zq[r] = v
        for r in range(nz):
            zn[r] = zq[r]
        for r in range(nz):
            r0[j, r] = zp[r] + sgn[r] * zn[r]
    # weight with Q^1/2 so that every product below is a plain dot product
    for r in range(nz):
        zq[r] = np.sqrt(qdiag[r])
    for m in range(n_h):
        for r in range(nz):
            r0[m, r] *= zq[r]
        for s in range(nu):
            for r in range(nz):
                p_blk[m, s, r] *= zq[r]
    # Hessian blocks, upper triangle by diagonals, H_{a,b} = H_{a+1,b+1} + P^T Q P
    for d in range(n_h):
        for a in range(n_h - 1 - d, -1, -1):
            b = a + d
            pa = p_blk[n_h - 1 - a]
            pb = p_blk[n_h - 1 - b]
            for i in range(nu):
                for k in range(nu):
                    v = 0.0
                    for r in range(nz):
                        v += pa[i, r] * pb[k, r]
                    if b + 1 < n_h:
                        v += h[nu * (a + 1) + i, nu * (b + 1) + k]
                    h[nu * a + i, nu * b + k] = v
        if d > 0:
            for a in range(n_h - d):
                b = a + d
                for i in range(nu):
                    for k in range(nu):
                        h[nu * b + k, nu * a + i] = h[nu * a + i, nu * b + k]
    # gradient g_a = sum_{j >= a} P_{j-a}^T Q y_j
    for a in range(n_h):
        for i in range(nu):
            v = 0.0
            for j in range(a, n_h):
                p = p_blk[j - a]
                for r in range(nz):
                    v += p[i, r] * r0[j, r]
            g[nu * a + i] = v
    # increment penalty of eq. (22), j = 1 .. N-1 (none for N = 1)
    for j in range(1, n_h):
        for i in range(nu):
            w = wdiag[i] * scale[i] * scale[i]
            h[nu * j + i, nu * j + i] += w
            h[nu * (j - 1) + i, nu * (j - 1) + i] += w
            h[nu * j + i, nu * (j - 1) + i] -= w
            h[nu * (j - 1) + i, nu * j + i] -= w
    sigma = 0.0
    for i in range(nu * n_h):
        if h[i, i] > sigma:
            sigma = h[i, i]
    if sigma > 0.0:
        inv = 1.0 / sigma
        for i in range(nu * n_h):
            g[i] *= inv
            for k in range(nu * n_h):
                h[i, k] *= inv
    return sigma


def regulation_qp(a_ps: np.ndarray, b_ps: np.ndarray, c_ps: np.ndarray, z_ps: np.ndarray,
                  a_ns: np.ndarray, b_ns: np.ndarray, c_ns: np.ndarray, z_ns: np.ndarray,
                  qdiag: np.ndarray, wdiag: np.ndarray, scale: np.ndarray, horizon: int
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    """Allocating wrapper of :func:`regulation_qp_into`: (H (nu N, nu N), g (nu N,), sigma),
    nu = 6 + n_l for ``b_ns`` (12 + n_l, n_l); ``qdiag`` any sequence of 12 + n_l numbers."""
    f = [np.ascontiguousarray(x, dtype=float) for x in
         (a_ps, b_ps, c_ps, z_ps, a_ns, b_ns, c_ns, z_ns, qdiag, wdiag, scale)]
    f[8] = weight_tuple(f[8])
    n_links = f[5].shape[1]
    if len(f[8]) != state_size(n_links):
        raise ValueError(f"qdiag has {len(f[8])} entries, expected {state_size(n_links)}")
    nz, nu = state_size(n_links), input_size(n_links)
    h = np.empty((nu * horizon, nu * horizon))
    g = np.empty(nu * horizon)
    sigma = regulation_qp_into(*f, h, g, np.empty((horizon, nu, nz)), np.empty((horizon, nz)),
                               np.empty((QP_SCRATCH_ROWS, nz)))
    return h, g, sigma


def time_major_to_paper(horizon: int, n_links: int) -> np.ndarray:
    """Index array ``p`` with U_paper = v_time_major[p] ([U_PS (6N); U_NS (n_links N)],
    eq. (40))."""
    nu = input_size(n_links)
    ps = [nu * j + i for j in range(horizon) for i in range(NU_PS)]
    ns = [nu * j + NU_PS + i for j in range(horizon) for i in range(n_links)]
    return np.array(ps + ns)


def regulation_qp_reference(a_ps: np.ndarray, b_ps: np.ndarray, c_ps: np.ndarray,
                            z_ps: np.ndarray, a_ns: np.ndarray, b_ns: np.ndarray,
                            c_ns: np.ndarray, z_ns: np.ndarray, q: np.ndarray, w: float,
                            horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Literal eqs (42)-(46): unscaled (H, g) of J/2 in the paper's order [U_PS; U_NS].

    ``q`` (nz, nz) is Q, nz = 12 + n_l for ``b_ns`` (nz, n_l); W = ``w`` I (with W a multiple
    of the identity the ordering of the increments in eq. (44) is immaterial). The closed
    form (46) is ``-solve(H, g)``. Dense and slow; an oracle for tests.
    """
    n = horizon
    n_lam = np.shape(b_ns)[1]
    nz = state_size(n_lam)
    cal = [condense(a, b, c, n) for a, b, c in ((a_ps, b_ps, c_ps), (a_ns, b_ns, c_ns))]
    (ca_ps, cb_ps, cc_ps), (ca_ns, cb_ns, cc_ns) = cal
    s_mp = np.kron(np.eye(n), np.diag(residual_sign(n_lam)))             # eq. (43)
    e = np.hstack([np.eye(nz * n), s_mp])
    b_blk = np.block([[cb_ps, np.zeros((nz * n, n_lam * n))],
                      [np.zeros((nz * n, NU_PS * n)), cb_ns]])
    free = np.concatenate([ca_ps @ z_ps + cc_ps, ca_ns @ z_ns + cc_ns])
    cal_q = np.kron(np.eye(n), q)                                         # eq. (45)
    d_n = np.zeros((max(n - 1, 0), n))                                    # eq. (44)
    for i in range(n - 1):
        d_n[i, i], d_n[i, i + 1] = -1.0, 1.0
    delta = np.block([[np.kron(d_n, np.eye(NU_PS)), np.zeros((NU_PS * (n - 1), n_lam * n))],
                      [np.zeros((n_lam * (n - 1), NU_PS * n)), np.kron(d_n, np.eye(n_lam))]])
    eb = e @ b_blk
    h = eb.T @ cal_q @ eb + w * delta.T @ delta
    g = eb.T @ cal_q @ (e @ free)
    return h, g
