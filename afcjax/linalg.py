"""Unrolled dense solvers for the small fixed-size systems of one simulation.

``jnp.linalg`` calls LAPACK / cuSOLVER kernels that neither fuse with the
surrounding element-wise work nor batch cheaply for 6x6 matrices. These
routines unroll over the (static) matrix size, so under ``vmap`` every
operation is an element-wise op across the batch and XLA fuses the whole step.
``matmul`` / ``matvec`` do the same for tiny products: on the CPU a vmapped
4x6 @ 6x4 ``dot_general`` costs about 3x the broadcast-and-sum form.
"""
from __future__ import annotations

import jax.numpy as jnp


def cholesky(a):
    """Lower Cholesky factor L (n, n) of a symmetric positive definite ``a`` (n, n)."""
    n = a.shape[-1]
    rows = [[None] * n for _ in range(n)]
    for j in range(n):
        s = a[j, j] - sum(rows[j][k] ** 2 for k in range(j))
        d = jnp.sqrt(jnp.maximum(s, jnp.finfo(a.dtype).tiny))
        rows[j][j] = d
        for i in range(j + 1, n):
            rows[i][j] = (a[i, j] - sum(rows[i][k] * rows[j][k] for k in range(j))) / d
    zero = jnp.zeros((), a.dtype)
    return jnp.stack([jnp.stack([rows[i][j] if j <= i else zero for j in range(n)]) for i in range(n)])


def cholesky_solve(chol, b):
    """Solve (L L^T) x = b for ``b`` of shape (n,) or (n, m), with L from ``cholesky``."""
    n = chol.shape[-1]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(chol[i, k] * y[k] for k in range(i))) / chol[i, i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(chol[k, i] * x[k] for k in range(i + 1, n))) / chol[i, i]
    return jnp.stack(x)


def lu_solve_nopivot(a, b):
    """Solve a x = b (n,) by Gaussian elimination without pivoting.

    Valid when every leading principal minor of ``a`` is positive, as for
    ``I + G W`` with G diagonal >= 0 and W symmetric positive semi-definite
    (the contact systems of ``afcjax.contact``): each minor equals
    det(I + G_k^(1/2) W_k G_k^(1/2)) >= 1.
    """
    n = a.shape[-1]
    m = [[a[i, j] for j in range(n)] for i in range(n)]
    r = [b[i] for i in range(n)]
    for k in range(n):
        for i in range(k + 1, n):
            f = m[i][k] / m[k][k]
            for j in range(k + 1, n):
                m[i][j] = m[i][j] - f * m[k][j]
            r[i] = r[i] - f * r[k]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (r[i] - sum(m[i][j] * x[j] for j in range(i + 1, n))) / m[i][i]
    return jnp.stack(x)


def matmul(a, b):
    """a (n, k) @ b (k, m) as broadcast multiply-and-sum (fuses under vmap, unlike dot_general)."""
    return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)


def matvec(a, x):
    """a (n, k) @ x (k,) as broadcast multiply-and-sum."""
    return jnp.sum(a * x[None, :], axis=1)
