"""Equations of motion of any planar link tree (thesis eq. 3.1).

``M(q) q'' + V(q, q') + G(q) = tau + Q_ext``, written once for every tree.

With absolute angles ``phi = A q`` and the COM of link ``i`` at
``anchor + sum_k B[i, k] u(phi_k)`` (see ``_kinematics``), the kinetic energy is
``T = 1/2 phi'^T H(phi) phi'`` with

    H[k, l] = C[k, l] cos(phi_k - phi_l) + delta_kl I_k,   C = B^T diag(m) B,

so that, in absolute coordinates, the Coriolis/centrifugal vector is
``h_k = sum_l C[k, l] sin(phi_k - phi_l) phi'_l^2`` and gravity is
``g_k = g (B^T m)_k sin(phi_k)``. Joint coordinates follow by the chain rule:
``M = A^T H A``, ``V = A^T h``, ``G = A^T g``. Forward dynamics solves in absolute
coordinates, ``H phi'' = A^{-T}(tau + Q) - h - g``, with an unrolled, tree-sparse
Cholesky (``H`` is SPD; ``_linalg.tree_cholesky_solve``), then
``q'' = A^{-1} phi''`` — no inverse is formed.

All trigonometry is one :func:`~._trig.sincos` of the ``n`` absolute angles; the angle
differences follow by angle addition. :func:`forward_dynamics`, the rollout's inner
loop, writes the same equations per link (see its docstring for why).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array

from ..model._model import Model
from ._kinematics import ancestor_matrix, com_coefficients, point_coefficients, unit, unit_perp
from ._linalg import root_first, tree_ancestors, tree_cholesky_solve_entries
from ._trig import computed_once, sincos


def _A(model: Model, dtype) -> Array:
    return jnp.asarray(ancestor_matrix(model), dtype)


def _abs_terms(model: Model, q: Array):
    """Absolute-coordinate pieces: phi, C (n,n), w = B^T m (n,)."""
    B = com_coefficients(model)
    phi = _A(model, q.dtype) @ q
    C = B.T @ (model.mass[:, None] * B)
    w = B.T @ model.mass
    return phi, C, w


def _H(model: Model, phi: Array, C: Array) -> Array:
    c, s = sincos(phi)
    return _H_cs(model, c, s, C)


def _H_cs(model: Model, c: Array, s: Array, C: Array) -> Array:
    # cos(phi_k - phi_l) = c_k c_l + s_k s_l, and exactly 1 on the diagonal
    cos_kl = jnp.where(np.eye(len(c), dtype=bool), 1.0,
                       c[:, None] * c[None, :] + s[:, None] * s[None, :])
    return C * cos_kl + jnp.diag(model.inertia)


def _h_cs(c: Array, s: Array, C: Array, phid: Array) -> Array:
    # sum_l C[k, l] sin(phi_k - phi_l) w_l = s_k (C (c w))_k - c_k (C (s w))_k, w = phid^2
    w = phid * phid
    return s * (C @ (c * w)) - c * (C @ (s * w))


def mass_matrix(model: Model, q: Array) -> Array:
    """(n, n) kg m^2, the joint-space inertia matrix M(q); symmetric positive definite."""
    phi, C, _ = _abs_terms(model, q)
    A = _A(model, q.dtype)
    return A.T @ _H(model, phi, C) @ A


def bias_forces(model: Model, q: Array, qd: Array) -> Array:
    """(n,) N m, the centrifugal and Coriolis vector V(q, q')."""
    phi, C, _ = _abs_terms(model, q)
    A = _A(model, q.dtype)
    c, s = sincos(phi)
    return A.T @ _h_cs(c, s, C, A @ qd)


def gravity_forces(model: Model, q: Array) -> Array:
    """(n,) N m, the gravity vector G(q) (= dU/dq)."""
    phi, _, w = _abs_terms(model, q)
    return _A(model, q.dtype).T @ (model.gravity * w * jnp.sin(phi))


def _parent_difference(model: Model, x: Array) -> Array:
    """``A^{-1} x``: each entry minus its parent's (relative from absolute)."""
    par = np.asarray(model.parents)
    has = par >= 0
    return x - jnp.where(has, x[np.where(has, par, 0)], 0.0)


def _children_difference(model: Model, f: Array) -> Array:
    """``A^{-T} f``: each entry minus the sum over its children."""
    par = np.asarray(model.parents)
    has = par >= 0
    return f - jnp.zeros_like(f).at[np.where(has, par, 0)].add(jnp.where(has, f, 0.0))


def forward_dynamics(model: Model, q: Array, qd: Array, tau: Array,
                     q_ext: Array | None = None) -> Array:
    """(n,) rad/s^2, ``q'' = M^{-1} (tau + q_ext - V - G)`` (eq. 3.1), solved not inverted.

    ``tau`` (n,) N m are joint torques (as given: mask passive joints yourself, or
    use the simulator, which does); ``q_ext`` (n,) generalised external forces,
    e.g. from :func:`external_force`.

    The same equations as :func:`mass_matrix`, :func:`bias_forces` and
    :func:`gravity_forces`, written per link for the rollout's inner loop:

    * every quantity is a loose per-link value (shape ``()``, or ``(batch,)`` under
      ``vmap``) rather than a slice of an ``(n, n)`` matrix, and only the ancestor
      pairs of the tree (the nonzeros of ``C``) are formed;
    * one :func:`sincos` of the ``n`` absolute angles, and the angle-addition formulas
      for the pairs, ``cos(phi_k - phi_l) = c_k c_l + s_k s_l`` and
      ``sin(phi_k - phi_l) = s_k c_l - c_k s_l`` (2n trig evaluations instead of 2n^2);
    * the tree-sparse Cholesky of ``_linalg`` on those entries.

    Measured reasons in results/bench/rollout.md ("formulation").
    """
    n, par = model.n, model.parents
    anc = tree_ancestors(par)
    B = com_coefficients(model)
    C = B.T @ (model.mass[:, None] * B)
    w = B.T @ model.mass
    f = tau if q_ext is None else tau + q_ext
    phi, phid = [None] * n, [None] * n
    for i in root_first(par):  # absolute angles and rates (phi = A q)
        phi[i] = q[i] if par[i] < 0 else phi[par[i]] + q[i]
        phid[i] = qd[i] if par[i] < 0 else phid[par[i]] + qd[i]
    c, s = computed_once(*sincos(jnp.stack(phi)))
    c, s = [c[i] for i in range(n)], [s[i] for i in range(n)]
    pairs = [(k, j) for k in range(n) for j in anc[k]]  # j a strict ancestor of k
    H = {(k, k): C[k, k] + model.inertia[k] for k in range(n)}
    for k, j in pairs:
        H[k, j] = C[k, j] * (c[k] * c[j] + s[k] * s[j])
    # right-hand side in absolute coordinates: A^{-T} f - h - g, with
    # h_k = sum_j C[k, j] sin(phi_k - phi_j) phid_j^2 over the relatives j of k
    rhs = [f[k] - model.gravity * w[k] * s[k] for k in range(n)]
    for k in range(n):
        if par[k] >= 0:
            rhs[par[k]] = rhs[par[k]] - f[k]
    for k, j in pairs:
        cs = C[k, j] * (s[k] * c[j] - c[k] * s[j])  # C[k, j] sin(phi_k - phi_j)
        rhs[k] = rhs[k] - cs * (phid[j] * phid[j])
        rhs[j] = rhs[j] + cs * (phid[k] * phid[k])
    x = tree_cholesky_solve_entries(H, rhs, par)
    return jnp.stack([x[i] if par[i] < 0 else x[i] - x[par[i]] for i in range(n)])


def energy(model: Model, q: Array, qd: Array) -> tuple[Array, Array]:
    """(kinetic J, potential J); potential is zero at the level ``y = 0`` (the holding bar)."""
    phi, C, w = _abs_terms(model, q)
    phid = _A(model, q.dtype) @ qd
    ke = 0.5 * phid @ (_H(model, phi, C) @ phid)
    y_com = model.anchor[1] * jnp.sum(model.mass) + w @ (-jnp.cos(phi))
    return ke, model.gravity * y_com


def com_height(model: Model, q: Array) -> Array:
    """() m, height of the whole-body centre of mass above the holding bar (y = 0)."""
    phi, _, w = _abs_terms(model, q)
    return model.anchor[1] + w @ (-jnp.cos(phi)) / jnp.sum(model.mass)


def external_force(model: Model, q: Array, link: int, s, force: Array) -> Array:
    """(n,) generalised force ``J^T F`` of a point force ``force`` (2,) N applied at
    distance ``s`` (m) along ``link``."""
    c = point_coefficients(model, link, s)
    phi = _A(model, q.dtype) @ q
    return _A(model, q.dtype).T @ (c * (unit_perp(phi) @ force))


__all__ = ["mass_matrix", "bias_forces", "gravity_forces", "forward_dynamics", "energy",
           "com_height", "external_force", "unit"]
