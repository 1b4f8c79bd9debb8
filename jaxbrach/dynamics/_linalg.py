"""SPD solves for the dynamics: the tree-sparse inertia matrix, and a small dense Cholesky.

Both are unrolled over the (static) entries, each entry one value: under ``vmap`` every
entry is a whole batch vector, so a batched solve is elementwise work on contiguous
vectors that XLA fuses into a few loops (a batched ``jnp.linalg.solve`` of many 9x9
systems on CPU runs one LAPACK call per matrix: the LU study that scripts/bench_rollout.py
ran before issue 11, see the git history of results/bench/rollout.md).

Measured against a factorisation by depth levels in array operations (gathers at static
indices and sums into the ancestors as products with 0/1 matrices: 5 steps of ~10 array
operations for the 9-link tree instead of ~250 scalar ones; tried for issue 11, see the
git history of this file): the level version compiled about as fast and ran a single
rollout faster, but a batch of 1024 9-link dynamics evaluations took 4.5 ms of CPU time
against 1.4 ms unrolled (the gathers on ``(batch, entries)`` arrays do not vectorise), so
the unrolled one stays.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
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
    anc = tree_ancestors(parents)
    entries = {(i, j): H[i, j] for i in range(n) for j in [i, *anc[i]]}
    return jnp.stack(tree_cholesky_solve_entries(entries, [b[i] for i in range(n)], parents))


def tree_ancestors(parents: tuple[int, ...]) -> list[list[int]]:
    """Strict ancestors of each link, nearest first."""
    anc = []
    for i in range(len(parents)):
        a, p = [], parents[i]
        while p >= 0:
            a.append(p)
            p = parents[p]
        anc.append(a)
    return anc


@dataclass(frozen=True, eq=False)
class TreeIndex:
    """Static index tables of the nonzero entries of a link tree's inertia matrix.

    ``k[p]``, ``j[p]`` (P,): the ancestor pairs, ``j[p]`` a strict ancestor of ``k[p]``,
    in link order of ``k`` and nearest ancestor first. ``sum_k``, ``sum_j`` (n, P) 0/1:
    a value per pair summed into link ``k[p]`` or ``j[p]`` (``sum_k @ v``).
    """

    n: int
    k: np.ndarray
    j: np.ndarray
    sum_k: np.ndarray
    sum_j: np.ndarray


@functools.lru_cache(maxsize=64)
def tree_index(parents: tuple[int, ...]) -> TreeIndex:
    """The :class:`TreeIndex` of ``parents`` (any link order; cached per tree)."""
    n = len(parents)
    anc = tree_ancestors(parents)
    pairs = [(k, j) for k in range(n) for j in anc[k]]
    P = len(pairs)
    k = np.array([pr[0] for pr in pairs], dtype=np.int32)
    j = np.array([pr[1] for pr in pairs], dtype=np.int32)
    sum_k, sum_j = np.zeros((n, P)), np.zeros((n, P))
    sum_k[k, np.arange(P)] = 1.0
    sum_j[j, np.arange(P)] = 1.0
    return TreeIndex(n, k, j, sum_k, sum_j)


def root_first(parents: tuple[int, ...]) -> list[int]:
    """The links ordered so that every parent comes before its children (index order
    where it already is so)."""
    order, placed = [], set()
    while len(order) < len(parents):
        for i, p in enumerate(parents):
            if i not in placed and (p < 0 or p in placed):
                order.append(i)
                placed.add(i)
    return order


def tree_cholesky_solve_entries(H: dict, b: list, parents: tuple[int, ...]) -> list:
    """:func:`tree_cholesky_solve` on loose entries: ``H[i, j]`` for ``j`` = ``i`` and each
    strict ancestor of ``i``, ``b`` a list of ``n`` values; returns the list of ``n``
    solution values (any link order: the sweeps follow :func:`root_first`). Every entry
    may carry the same batch shape: on loose per-entry arrays a vmapped solve works on
    whole batch vectors, not on strided slices of a ``(batch, n, n)`` array.
    """
    order = root_first(parents)
    anc = tree_ancestors(parents)
    L = dict(H)
    for k in reversed(order):  # leaves first: column k only feeds its ancestors
        L[k, k] = jnp.sqrt(L[k, k])
        for i in anc[k]:
            L[k, i] = L[k, i] / L[k, k]
        for idx, i in enumerate(anc[k]):
            for j in anc[k][idx:]:  # i and its ancestors, all on k's root path
                L[i, j] = L[i, j] - L[k, i] * L[k, j]
    # H = L^T L with L lower triangular in this order: solve L^T y = b, then L x = y
    y = list(b)
    for i in reversed(order):
        y[i] = y[i] / L[i, i]
        for j in anc[i]:
            y[j] = y[j] - L[i, j] * y[i]
    x = [None] * len(order)
    for i in order:
        s = y[i]
        for j in anc[i]:
            s = s - L[i, j] * x[j]
        x[i] = s / L[i, i]
    return x
