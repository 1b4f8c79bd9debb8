"""The forward dynamics on main before issue 11, kept for the benchmarks only (not in the
package), self-contained so that later changes to the package cannot move it: the reference
the per-link formulation must reproduce within 1e-12 rad in float64, and the baseline of
scripts/bench_rollout.py and scripts/bench_compile.py. Same equations as
jaxbrach.dynamics (thesis eq. 3.1), with ``n x n`` matrices of ``jnp.sin``/``jnp.cos`` of the
angle differences and the tree Cholesky unrolled over the matrix's ancestor entries.
"""

import jax.numpy as jnp
import numpy as np

from jaxbrach.dynamics._kinematics import ancestor_matrix, com_coefficients


def _tree_cholesky_solve(H, b, parents):
    """Solve ``H x = b`` on the ancestor entries of ``H`` (links in parent-first order)."""
    n = len(parents)
    assert all(p < i for i, p in enumerate(parents)), "parent-first link order expected"
    anc = []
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
    for k in reversed(range(n)):
        L[k, k] = jnp.sqrt(L[k, k])
        for i in anc[k]:
            L[k, i] = L[k, i] / L[k, k]
        for idx, i in enumerate(anc[k]):
            for j in anc[k][idx:]:
                L[i, j] = L[i, j] - L[k, i] * L[k, j]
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
    x = _tree_cholesky_solve(H, rhs, model.parents)
    return x - jnp.where(has, x[src], 0.0)
