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


def tree_cholesky_solve(H: Array, b: Array, parents: tuple[int, ...]) -> Array:
    """Solve ``H x = b`` for the SPD inertia matrix of a link tree, skipping its zeros.

    In absolute coordinates ``H[i, j]`` is structurally zero unless one of ``i``, ``j`` is
    an ancestor of the other (sibling branches share no mass). Factorising
    ``H = L^T L`` from the leaves towards the root (the "LTL" order of Featherstone,
    *Rigid Body Dynamics Algorithms*, §6.5) creates no fill-in when every parent comes
    before its children, so only the ancestor pairs are touched: for the 9-link tree
    28 of the 81 entries are never computed. Falls back to :func:`cholesky_solve` if
    the links are not in parent-first order.
    """
    n = len(parents)
    if any(p >= i for i, p in enumerate(parents)):
        return cholesky_solve(H, b)
    anc = []  # strict ancestors of each link, nearest first
    for i in range(n):
        a, p = [], parents[i]
        while p >= 0:
            a.append(p)
            p = parents[p]
        anc.append(a)
    L = {(i, i): H[i, i] for i in range(n)}
    for i in range(n):
        for j in anc[i]:
            L[i, j] = H[i, j]
    for k in reversed(range(n)):  # leaves first: column k only feeds its ancestors
        L[k, k] = jnp.sqrt(L[k, k])
        for i in anc[k]:
            L[k, i] = L[k, i] / L[k, k]
        for idx, i in enumerate(anc[k]):
            for j in anc[k][idx:]:  # i and its ancestors, all on k's root path
                L[i, j] = L[i, j] - L[k, i] * L[k, j]
    # H = L^T L with L lower triangular in this order: solve L^T y = b, then L x = y
    y = [b[i] for i in range(n)]
    for i in reversed(range(n)):
        y[i] = y[i] / L[i, i]
        for j in anc[i]:
            y[j] = y[j] - L[i, j] * y[i]
    x = [None] * n
    for i in range(n):
        s = y[i]
        for j in anc[i]:
            s = s - L[i, j] * x[j]
        x[i] = s / L[i, i]
    return jnp.stack(x)
