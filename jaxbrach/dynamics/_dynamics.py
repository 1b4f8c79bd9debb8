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
differences follow by angle addition, as array operations over the tree's ancestor pairs
(:func:`_link_terms`). :func:`forward_dynamics`, the rollout's inner loop, hands the
entries to the unrolled tree Cholesky as separate values (see its docstring for why).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array

from ..model._model import Model
from ._kinematics import ancestor_matrix, com_coefficients, point_coefficients, unit, unit_perp
from ._linalg import tree_cholesky_solve_entries, tree_index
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
    """The equations of motion in absolute coordinates, on the nonzero entries only.

    Returns ``(d, o, h, g)``: ``d`` (n,) the diagonal of the inertia matrix ``H`` and
    ``o`` (P,) its entries ``H[k, j]`` at the ancestor pairs of ``_linalg.tree_index`` (the
    zeros of ``C`` are never formed); ``h`` (n,) the Coriolis/centrifugal and ``g`` (n,)
    the gravity terms (``h`` is ``None`` without ``qd``).

    All trigonometry is one :func:`sincos` of the n absolute angles, computed once
    (:func:`computed_once`); the pairs follow by angle addition,
    ``cos(phi_k - phi_j) = c_k c_j + s_k s_j``, ``sin(phi_k - phi_j) = s_k c_j - c_k s_j``
    (2n trig evaluations instead of 2n^2).

    Written as array operations over the P pairs (gathers at the static indices of
    ``tree_index``, sums into the links as products with its 0/1 matrices), not as Python
    loops over links and pairs: measured on a scan of 100 9-link evaluations (float64,
    ``jax.grad``, shared machine at load ~10), XLA compiled the gradient in 5.9 s of CPU
    time against 14.3 s for the per-link loops (2065 StableHLO ops against 3755; 8.7 s for
    the n x n matrices of libm sin/cos before issue 11), and called op by op (the public
    ``mass_matrix``, ``bias_forces``, ...) it dispatches a few dozen operations, not
    hundreds.
    """
    ix = tree_index(model.parents)
    phi, C, w = _abs_terms(model, q)
    c, s = computed_once(*sincos(phi))
    ck, sk, cj, sj = c[ix.k], s[ix.k], c[ix.j], s[ix.j]
    Ckj = C[ix.k, ix.j]
    d = jnp.diagonal(C) + model.inertia
    o = Ckj * (ck * cj + sk * sj)  # C[k, j] cos(phi_k - phi_j)
    g = model.gravity * w * s
    if qd is None:
        return d, o, None, g
    # h_k = sum_l C[k, l] sin(phi_k - phi_l) phid_l^2 over the relatives l of k (l != k)
    phid = _A(model, q.dtype) @ qd
    cs = Ckj * (sk * cj - ck * sj)  # C[k, j] sin(phi_k - phi_j)
    h = (jnp.asarray(ix.sum_k, q.dtype) @ (cs * phid[ix.j] ** 2)
         - jnp.asarray(ix.sum_j, q.dtype) @ (cs * phid[ix.k] ** 2))
    return d, o, h, g


def _H(model: Model, q: Array) -> Array:
    """(n, n) kg m^2, the inertia matrix in absolute coordinates."""
    ix = tree_index(model.parents)
    d, o, _, _ = _link_terms(model, q)
    return (jnp.diag(d) + jnp.zeros((model.n, model.n), d.dtype).at[ix.k, ix.j].set(o)
            .at[ix.j, ix.k].set(o))


def mass_matrix(model: Model, q: Array) -> Array:
    """(n, n) kg m^2, the joint-space inertia matrix M(q); symmetric positive definite."""
    A = _A(model, q.dtype)
    return A.T @ _H(model, q) @ A


def bias_forces(model: Model, q: Array, qd: Array) -> Array:
    """(n,) N m, the centrifugal and Coriolis vector V(q, q')."""
    h = _link_terms(model, q, qd)[2]
    return _A(model, q.dtype).T @ h


def gravity_forces(model: Model, q: Array) -> Array:
    """(n,) N m, the gravity vector G(q) (= dU/dq)."""
    g = _link_terms(model, q)[3]
    return _A(model, q.dtype).T @ g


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
    Cholesky of ``_linalg`` unrolled on the entries of :func:`_link_terms` split into
    separate values, then ``q'' = A^{-1} phi''``. Separate values because under ``vmap``
    each is one contiguous batch vector: a batch of 1024 9-link evaluations took 0.90 ms
    of CPU time against 4.5 ms with the Cholesky by depth levels in array operations
    on ``(batch, entries)`` arrays, and 3.4 ms with the formulation before issue 11
    (scripts/_previous_dynamics.py; same measurement as in :func:`_link_terms`).
    """
    n, par = model.n, model.parents
    ix = tree_index(par)
    d, o, h, g = _link_terms(model, q, qd)
    f = tau if q_ext is None else tau + q_ext
    rhs = _children_difference(model, f) - h - g  # A^{-T} f - h - g
    H = dict(zip(zip(range(n), range(n)), _entries(d)))
    H.update(zip(zip(ix.k.tolist(), ix.j.tolist()), _entries(o)))
    x = jnp.stack(tree_cholesky_solve_entries(H, _entries(rhs), par))
    return _parent_difference(model, x)


def _entries(x: Array) -> list[Array]:
    """The entries of a vector as separate values (one ``split``, not one slice each)."""
    return [v.reshape(v.shape[1:]) for v in jnp.split(x, x.shape[0])]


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
