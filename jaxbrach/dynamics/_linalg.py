"""Small dense SPD solves, unrolled for batched use.

A batched ``jnp.linalg.solve`` of many 9x9 systems on CPU runs one LAPACK call
per matrix; an unrolled Cholesky written in array ops lets XLA fuse the whole
batch into vector loops (measured in scripts/bench_rollout.py).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def cholesky_solve(H: Array, b: Array) -> Array:
    """Solve ``H x = b`` for symmetric positive-definite ``H`` (n, n), ``b`` (n,).

    Unrolled over the (static) size ``n``; differentiable; vmap-friendly.
    """
    n = H.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = H[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        d = jnp.sqrt(s)
        inv = 1.0 / d
        L[j][j] = d
        for i in range(j + 1, n):
            s = H[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s * inv
    y = [None] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y[i] = s / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s / L[i][i]
    return jnp.stack(x)
