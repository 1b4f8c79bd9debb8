"""Small SPD solves, unrolled for batched use.

A batched ``jnp.linalg.solve`` of many 9x9 systems on CPU runs one LAPACK call
per matrix; an unrolled Cholesky written in scalar expressions lets XLA fuse the whole
batch into vector loops (measured in scripts/bench_rollout.py). :func:`cholesky_solve`
is the dense one; :func:`tree_solve` works on a link tree's nonzero entries, given one by
one (``dynamics._dynamics.forward_dynamics`` says why), with :func:`tree_factor` and
:func:`tree_substitute` its two halves.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
from jax import Array

from ..model import topology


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


@functools.lru_cache(maxsize=64)
def tree_paths(parents: tuple[int, ...]) -> tuple[tuple[int, ...], tuple[tuple[int, ...], ...]]:
    """Static topology for the tree solves, from ``model.topology``: ``(order, ancestors)``,
    ``order`` the links shallowest first (every parent before its children),
    ``ancestors[i]`` link ``i``'s strict ancestors, nearest first."""
    ancestor, _ = topology(parents)
    n = len(parents)
    depth = ancestor.sum(axis=1)  # links on the path from the root, the link included
    anc = tuple(tuple(sorted((k for k in range(n) if k != i and ancestor[i, k]),
                             key=lambda k: -depth[k])) for i in range(n))
    order = tuple(sorted(range(n), key=lambda i: (depth[i], i)))
    return order, anc


def tree_factor(H: Mapping[tuple[int, int], Array],
                parents: tuple[int, ...]) -> dict[tuple[int, int], Array]:
    """``L`` with ``H = L^T L``, for the SPD inertia matrix of a link tree, entry by entry.

    In absolute coordinates ``H[i, j]`` is structurally zero unless one of ``i``, ``j`` is
    an ancestor of the other (sibling branches share no mass). Factorising from the leaves
    towards the root (the "LTL" order of Featherstone, *Rigid Body Dynamics Algorithms*,
    §6.5) creates no fill-in, so only those entries are touched: for the 9-link tree its
    9 diagonal entries and 24 ancestor pairs (of 36 pairs).

    ``H`` maps ``(i, i)`` and ``(i, j)``, ``j`` a strict ancestor of ``i``, to scalars (or
    arrays of one batch shape); ``L`` has the same keys.
    """
    order, anc = tree_paths(tuple(parents))
    L = dict(H)
    for k in reversed(order):  # leaves first: column k only feeds its ancestors
        L[k, k] = jnp.sqrt(L[k, k])
        for i in anc[k]:
            L[k, i] = L[k, i] / L[k, k]
        for idx, i in enumerate(anc[k]):
            for j in anc[k][idx:]:  # i and its ancestors, all on k's root path
                L[i, j] = L[i, j] - L[k, i] * L[k, j]
    return L


def tree_substitute(L: Mapping[tuple[int, int], Array], b: Sequence[Array],
                    parents: tuple[int, ...]) -> list[Array]:
    """``x`` with ``L^T L x = b`` (``L`` from :func:`tree_factor`); linear in ``b``."""
    order, anc = tree_paths(tuple(parents))
    y = list(b)  # L lower triangular in this order: L^T y = b, then L x = y
    for i in reversed(order):
        y[i] = y[i] / L[i, i]
        for j in anc[i]:
            y[j] = y[j] - L[i, j] * y[i]
    x = [None] * len(y)
    for i in order:
        s = y[i]
        for j in anc[i]:
            s = s - L[i, j] * x[j]
        x[i] = s / L[i, i]
    return x


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _tree_solve(parents, H, b):
    return tree_substitute(tree_factor(H, parents), b, parents)


@_tree_solve.defjvp
def _tree_solve_jvp(parents, primals, tangents):
    (H, b), (dH, db) = primals, tangents
    L = tree_factor(H, parents)
    x = tree_substitute(L, b, parents)
    r = list(db)  # d x = H^{-1} (d b - d H x), with the factor already at hand
    for (i, j), d in dH.items():
        r[i] = r[i] - d * x[j]
        if i != j:
            r[j] = r[j] - d * x[i]
    return x, tree_substitute(L, r, parents)


def tree_solve(H: Mapping[tuple[int, int], Array], b: Sequence[Array],
               parents: tuple[int, ...]) -> list[Array]:
    """Solve ``H x = b`` (``H`` as for :func:`tree_factor`, ``b`` ``n`` scalars or arrays
    of one batch shape); returns ``x`` as a list of ``n``.

    Its derivative is that of a linear solve, ``dx = H^{-1} (db - dH x)``, reusing the
    factor (``custom_jvp``) rather than differentiating the factorisation's square roots
    and divisions.
    """
    return _tree_solve(tuple(parents), dict(H), list(b))


def tree_cholesky_solve(H: Array, b: Array, parents: tuple[int, ...]) -> Array:
    """:func:`tree_solve` of a dense (n, n) ``H`` and (n,) ``b``; returns (n,)."""
    _, anc = tree_paths(tuple(parents))
    entries = {(i, i): H[i, i] for i in range(len(parents))}
    entries.update({(i, j): H[i, j] for i in range(len(parents)) for j in anc[i]})
    return jnp.stack(tree_solve(entries, [b[i] for i in range(len(parents))], parents))
