"""Unrolled dense solvers for the small fixed-size systems of one simulation.

``jnp.linalg`` calls LAPACK / cuSOLVER kernels that neither fuse with the
surrounding element-wise work nor batch cheaply for 6x6 matrices. These
routines unroll over the (static) matrix size, so under ``vmap`` every
operation is an element-wise op across the batch and XLA fuses the whole step.
``matmul`` / ``matvec`` do the same for tiny products: on the CPU a vmapped
4x6 @ 6x4 ``dot_general`` costs about 3x the broadcast-and-sum form, and an
unrolled sum of columns fuses further than a ``reduce``.
"""
from __future__ import annotations

import jax.numpy as jnp


def lu_solve_nopivot(a, b):
    """Solve a x = b (n,) by Gaussian elimination without pivoting.

    Valid when every leading principal minor of ``a`` is positive, as for
    ``I + G W`` with G diagonal >= 0 and W symmetric positive semi-definite
    (the contact systems of ``afcjax.physics.contact``): each minor equals
    det(I + G_k^(1/2) W_k G_k^(1/2)) >= 1.

    One reciprocal per pivot, reused by the elimination and the back
    substitution: on XLA:CPU a division with several users is a kernel
    boundary, and n divisions instead of n (n + 1) / 2 made the physics step
    1.4x faster at batch 1 (benchmarks/RESULTS.md).
    """
    n = a.shape[-1]
    m = [[a[i, j] for j in range(n)] for i in range(n)]
    r = [b[i] for i in range(n)]
    inv = [None] * n
    for k in range(n):
        inv[k] = 1.0 / m[k][k]
        for i in range(k + 1, n):
            f = m[i][k] * inv[k]
            for j in range(k + 1, n):
                m[i][j] = m[i][j] - f * m[k][j]
            r[i] = r[i] - f * r[k]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (r[i] - sum(m[i][j] * x[j] for j in range(i + 1, n))) * inv[i]
    return jnp.stack(x)


def matmul(a, b):
    """a (n, k) @ b (k, m) as an unrolled sum of broadcast products (fuses under vmap, unlike dot_general)."""
    return sum((a[:, j, None] * b[None, j, :] for j in range(1, a.shape[1])), a[:, 0, None] * b[None, 0, :])


def matvec(a, x):
    """a (n, k) @ x (k,) as an unrolled sum of column products."""
    return sum((a[:, j] * x[j] for j in range(1, a.shape[1])), a[:, 0] * x[0])


def _inverse_2x2(a, b, c):
    """Entries (p, q, r) of [[a, b], [b, c]]^-1 = [[p, q], [q, r]] (symmetric, positive determinant)."""
    inv_det = 1.0 / (a * c - b * b)
    return c * inv_det, -b * inv_det, a * inv_det


def arrow_factor(a):
    """Block factor of a symmetric positive definite (6, 6) ``a`` with a[2:4, 4:6] = 0 (2x2 blocks).

    The floating-base biped's mass matrix has this arrow pattern (base rows
    0:2 coupled to each leg, legs 2:4 and 4:6 not to each other). Returns the
    pieces ``arrow_solve`` needs: per leg the base coupling C (2, 2 nested
    lists), the inverse leg block D^-1 (p, q, r) and E = D^-1 C^T, and the
    inverse Schur complement S^-1 of the base block.
    """
    legs = []
    schur = [[a[0, 0], a[0, 1]], [a[1, 0], a[1, 1]]]
    for k in (2, 4):
        c = [[a[0, k], a[0, k + 1]], [a[1, k], a[1, k + 1]]]
        p, q, r = _inverse_2x2(a[k, k], a[k, k + 1], a[k + 1, k + 1])
        d_inv = [[p, q], [q, r]]
        e = [[d_inv[i][0] * c[j][0] + d_inv[i][1] * c[j][1] for j in range(2)] for i in range(2)]
        for j in range(2):
            for l in range(2):
                schur[j][l] = schur[j][l] - (c[j][0] * e[0][l] + c[j][1] * e[1][l])
        legs.append((c, d_inv, e))
    s_inv = _inverse_2x2(schur[0][0], 0.5 * (schur[0][1] + schur[1][0]), schur[1][1])
    return legs, s_inv


def arrow_solve(factor, b):
    """Solve a x = b for ``b`` of shape (6,) or (6, m), with ``factor`` from ``arrow_factor``."""
    legs, (p, q, r) = factor
    y = [b[0], b[1]]
    z = []
    for (c, d_inv, _), k in zip(legs, (2, 4)):
        zk = [d_inv[i][0] * b[k] + d_inv[i][1] * b[k + 1] for i in range(2)]
        y = [y[j] - (c[j][0] * zk[0] + c[j][1] * zk[1]) for j in range(2)]
        z.append(zk)
    base = [p * y[0] + q * y[1], q * y[0] + r * y[1]]
    x = list(base)
    for (_, _, e), zk in zip(legs, z):
        x += [zk[i] - (e[i][0] * base[0] + e[i][1] * base[1]) for i in range(2)]
    return jnp.stack(x)
