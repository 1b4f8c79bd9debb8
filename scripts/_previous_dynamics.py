"""The forward dynamics on main before issue 11, kept for the benchmarks only (not in the
package): the reference today's formulation must reproduce within 1e-12 rad in float64, and
the baseline of scripts/bench_rollout.py and scripts/bench_compile.py. Same equations as
jaxbrach.dynamics (thesis eq. 3.1), with ``n x n`` matrices of ``jnp.sin``/``jnp.cos`` of the
angle differences; the tree Cholesky is the package's (``_linalg.tree_cholesky_solve``,
unchanged by issue 11), so only the trigonometry differs.
"""

import jax.numpy as jnp
import numpy as np

from jaxbrach.dynamics._kinematics import ancestor_matrix, com_coefficients
from jaxbrach.dynamics._linalg import tree_cholesky_solve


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
