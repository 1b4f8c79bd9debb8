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


def _link_terms(model: Model, q: Array, qd: Array | None = None):
    """The equations of motion in absolute coordinates, one loose value per link or pair.

    Returns ``(H, h, g)``: ``H`` a dict of the nonzero lower entries of the inertia
    matrix, ``H[k, k]`` and ``H[k, j]`` for every strict ancestor ``j`` of ``k`` (the
    zeros of ``C`` are never formed); ``h``, ``g`` lists of the n Coriolis/centrifugal and
    gravity terms (``h`` is ``None`` without ``qd``). Each value has shape ``()``, or
    ``(batch,)`` under ``vmap``: kept loose rather than stacked into ``(n, n)`` matrices,
    the rollout's inner loop is elementwise work on whole batch vectors, which XLA
    vectorises (not timed on its own: results/bench/rollout.md, "formulation", times the
    whole change, "prev f64" against "jax f64", and the trig tricks one by one).

    All trigonometry is one :func:`sincos` of the n absolute angles, computed once
    (:func:`computed_once`); the pairs follow by angle addition,
    ``cos(phi_k - phi_j) = c_k c_j + s_k s_j``, ``sin(phi_k - phi_j) = s_k c_j - c_k s_j``
    (2n trig evaluations instead of 2n^2).
    """
    n, par = model.n, model.parents
    anc = tree_ancestors(par)
    B = com_coefficients(model)
    C = B.T @ (model.mass[:, None] * B)
    w = B.T @ model.mass
    phi, phid = [None] * n, [None] * n
    for i in root_first(par):  # absolute angles and rates (phi = A q)
        phi[i] = q[i] if par[i] < 0 else phi[par[i]] + q[i]
        if qd is not None:
            phid[i] = qd[i] if par[i] < 0 else phid[par[i]] + qd[i]
    c, s = computed_once(*sincos(jnp.stack(phi)))
    c, s = [c[i] for i in range(n)], [s[i] for i in range(n)]
    pairs = [(k, j) for k in range(n) for j in anc[k]]  # j a strict ancestor of k
    H = {(k, k): C[k, k] + model.inertia[k] for k in range(n)}
    for k, j in pairs:
        H[k, j] = C[k, j] * (c[k] * c[j] + s[k] * s[j])
    g = [model.gravity * w[k] * s[k] for k in range(n)]
    if qd is None:
        return H, None, g
    # h_k = sum_j C[k, j] sin(phi_k - phi_j) phid_j^2 over the relatives j of k (j != k)
    h = [jnp.zeros_like(c[k]) for k in range(n)]
    for k, j in pairs:
        cs = C[k, j] * (s[k] * c[j] - c[k] * s[j])  # C[k, j] sin(phi_k - phi_j)
        h[k] = h[k] + cs * (phid[j] * phid[j])
        h[j] = h[j] - cs * (phid[k] * phid[k])
    return H, h, g


def _dense(H: dict, n: int) -> Array:
    """The symmetric (n, n) matrix of the lower entries ``H`` (zeros elsewhere)."""
    zero = jnp.zeros_like(H[0, 0])
    return jnp.stack([jnp.stack([H.get((i, j), H.get((j, i), zero)) for j in range(n)])
                      for i in range(n)])


def _H(model: Model, q: Array) -> Array:
    """(n, n) kg m^2, the inertia matrix in absolute coordinates."""
    return _dense(_link_terms(model, q)[0], model.n)


def mass_matrix(model: Model, q: Array) -> Array:
    """(n, n) kg m^2, the joint-space inertia matrix M(q); symmetric positive definite."""
    A = _A(model, q.dtype)
    return A.T @ _H(model, q) @ A


def bias_forces(model: Model, q: Array, qd: Array) -> Array:
    """(n,) N m, the centrifugal and Coriolis vector V(q, q')."""
    _, h, _ = _link_terms(model, q, qd)
    return _A(model, q.dtype).T @ jnp.stack(h)


def gravity_forces(model: Model, q: Array) -> Array:
    """(n,) N m, the gravity vector G(q) (= dU/dq)."""
    _, _, g = _link_terms(model, q)
    return _A(model, q.dtype).T @ jnp.stack(g)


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

    Solved in absolute coordinates, ``H phi'' = A^{-T} f - h - g``, with the tree-sparse
    Cholesky of ``_linalg`` on the loose entries of :func:`_link_terms`, then
    ``q'' = A^{-1} phi''``.
    """
    par = model.parents
    H, h, g = _link_terms(model, q, qd)
    f = tau if q_ext is None else tau + q_ext
    rhs = [f[k] - h[k] - g[k] for k in range(model.n)]  # A^{-T} f - h - g
    for k in range(model.n):
        if par[k] >= 0:
            rhs[par[k]] = rhs[par[k]] - f[k]
    x = tree_cholesky_solve_entries(H, rhs, par)
    return jnp.stack([x[i] if par[i] < 0 else x[i] - x[par[i]] for i in range(model.n)])


def energy(model: Model, q: Array, qd: Array) -> tuple[Array, Array]:
    """(kinetic J, potential J); potential ``M g y_COM`` is zero at world ``y = 0``, which is
    the holding bar only when ``model.anchor`` is at y = 0 (as in the shipped models)."""
    phi, _, w = _abs_terms(model, q)
    phid = _A(model, q.dtype) @ qd
    ke = 0.5 * phid @ (_H(model, q) @ phid)
    y_com = model.anchor[1] * jnp.sum(model.mass) + w @ (-jnp.cos(phi))
    return ke, model.gravity * y_com


def com_height(model: Model, q: Array) -> Array:
    """() m, world height ``y`` of the whole-body centre of mass (``y = 0`` is the holding bar
    only when ``model.anchor`` is at y = 0, as in the shipped models)."""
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
