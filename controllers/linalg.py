"""Small dense factorizations compiled with numba, for the controller's hot path.

The coordinator solves a 6 x 6 system with the NS mass matrix and a (6 + n_l) N square
system (n_l links, horizon N) with the condensed Hessian at every control step. Calling
``np.linalg`` from Python for such tiny systems costs more in dispatch than in arithmetic,
so these kernels work in place on preallocated arrays and are called from other ``@njit``
kernels.

Both matrices are symmetric positive definite by construction (the Kane mass matrix; the
Gauss-Newton Hessian of a least-squares cost), so a Cholesky factorization is used; it
reports failure instead of raising, so that a caller can fall back.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: LLVM fast-math flags for the kernels: reassociation lets reductions vectorize; no
#: 'nnan'/'ninf', so that the positive-definiteness checks still see NaN.
FAST = {"reassoc", "contract", "nsz"}


@njit(cache=True, fastmath=FAST)
def cholesky_inplace(a: np.ndarray) -> bool:
    """Overwrite the lower triangle of the SPD matrix ``a`` (n, n) with its Cholesky factor L.

    Only the lower triangle of ``a`` is read; the strict upper triangle is left untouched.
    Returns False (and leaves ``a`` partly overwritten) if a pivot is not positive, i.e. the
    matrix is not numerically positive definite.
    """
    n = a.shape[0]
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        a[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s * inv
    return True


@njit(cache=True, fastmath=FAST)
def cholesky_solve_vec(l: np.ndarray, b: np.ndarray) -> None:
    """Solve (L L^T) x = b in place; ``l`` (n, n) from :func:`cholesky_inplace`, ``b`` (n,)."""
    n = l.shape[0]
    for i in range(n):  # forward: L y = b
        s = b[i]
        for k in range(i):
            s -= l[i, k] * b[k]
        b[i] = s / l[i, i]
    for i in range(n - 1, -1, -1):  # backward: L^T x = y
        s = b[i]
        for k in range(i + 1, n):
            s -= l[k, i] * b[k]
        b[i] = s / l[i, i]


@njit(cache=True, fastmath=FAST)
def cholesky_solve_mat(l: np.ndarray, b: np.ndarray) -> None:
    """Solve (L L^T) X = B in place for every column of ``b`` (n, m)."""
    n = l.shape[0]
    m = b.shape[1]
    for i in range(n):
        for c in range(m):
            s = b[i, c]
            for k in range(i):
                s -= l[i, k] * b[k, c]
            b[i, c] = s / l[i, i]
    for i in range(n - 1, -1, -1):
        for c in range(m):
            s = b[i, c]
            for k in range(i + 1, n):
                s -= l[k, i] * b[k, c]
            b[i, c] = s / l[i, i]


@njit(cache=True, fastmath=FAST)
def lower_inverse(l: np.ndarray, y: np.ndarray) -> None:
    """Y = L^-1 (n, n) of the lower-triangular factor ``l`` (strict upper triangle of Y zeroed).

    Row by row, Y[i, :i+1] = (e_i - sum_k L[i, k] Y[k, :]) / L[i, i], so that the inner
    loops run along contiguous rows.
    """
    n = l.shape[0]
    y[:, :] = 0.0
    for i in range(n):
        for k in range(i):
            lik = l[i, k]
            for c in range(k + 1):
                y[i, c] -= lik * y[k, c]
        y[i, i] += 1.0
        inv = 1.0 / l[i, i]
        for c in range(i + 1):
            y[i, c] *= inv
