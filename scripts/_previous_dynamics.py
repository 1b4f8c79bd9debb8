"""The forward dynamics on main before issue 11, kept for the benchmarks only (not in the
package): the reference today's formulation must reproduce within 1e-12 rad in float64, and
the baseline of scripts/bench_rollout.py and scripts/bench_compile.py. Same equations as
jaxbrach.dynamics (thesis eq. 3.1), with ``n x n`` matrices of ``jnp.sin``/``jnp.cos`` of the
angle differences; the tree Cholesky solve below is the package's as it was before
issue 11 (``jaxbrach.dynamics._linalg``, where issue 11 later made it entry-wise with a
hand-written derivative; the dense ``cholesky_solve`` it falls back on is unchanged).
"""

import jax.numpy as jnp
import numpy as np
from jax import Array

from jaxbrach.dynamics._kinematics import ancestor_matrix, com_coefficients
from jaxbrach.dynamics._linalg import cholesky_solve


def previous_forward_dynamics(model, q, qd, tau, q_ext=None):
    """(n,) rad/s^2, the forward dynamics as on main before issue 11."""
    Bc = com_coefficients(model)
    A = jnp.asarray(ancestor_matrix(model), q.dtype)
    par = np.asarray(model.parents)
    has = par >= 0
    src = np.where(has, par, 0)
    phi = A @ q
    C = Bc.T @ (model.mass[:, None] * Bc)
    w = Bc.T @ model.mass
    phid = A @ qd
    diff = phi[:, None] - phi[None, :]
    h = (C * jnp.sin(diff)) @ (phid * phid)
    g = model.gravity * w * jnp.sin(phi)
    f = tau if q_ext is None else tau + q_ext
    rhs = f - jnp.zeros_like(f).at[src].add(jnp.where(has, f, 0.0)) - h - g
    H = C * jnp.cos(diff) + jnp.diag(model.inertia)
    x = tree_cholesky_solve(H, rhs, model.parents)
    return x - jnp.where(has, x[src], 0.0)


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


def matrix_forward_dynamics(model, q, qd, tau, q_ext=None):
    """(n,) rad/s^2, the forward dynamics of issue 11's earlier stops: the polynomial
    ``sincos`` and angle addition of today (``angle_trig``), but ``n x n`` arrays for
    ``H`` and ``h`` and the tree Cholesky above on the array, differentiated by JAX."""
    from jaxbrach.dynamics._dynamics import _A, _H, _abs_terms, angle_trig

    par = np.asarray(model.parents)
    has = par >= 0
    src = np.where(has, par, 0)
    phi, C, w = _abs_terms(model, q)
    phid = _A(model, q.dtype) @ qd
    _, s, cosd, sind = angle_trig(phi)
    h = (C * sind) @ (phid * phid)
    g = model.gravity * w * s
    f = tau if q_ext is None else tau + q_ext
    rhs = f - jnp.zeros_like(f).at[src].add(jnp.where(has, f, 0.0)) - h - g
    x = tree_cholesky_solve(_H(model, C, cosd), rhs, model.parents)
    return x - jnp.where(has, x[src], 0.0)
