"""Equations of motion of any planar link tree (thesis eq. 3.1).

``M(q) q'' + V(q, q') + G(q) = tau + Q_ext``, written once for every tree.

With absolute angles ``phi = A q`` and the COM of link ``i`` at
``anchor + sum_k B[i, k] u(phi_k)`` (see ``_kinematics``), the kinetic energy is
``T = 1/2 phi'^T H(phi) phi'`` with

    H[k, l] = C[k, l] cos(phi_k - phi_l) + delta_kl I_k,   C = B^T diag(m) B,

so that, in absolute coordinates, the Coriolis/centrifugal vector is
``h_k = sum_l C[k, l] sin(phi_k - phi_l) phi'_l^2`` and gravity is
``g_k = g (B^T m)_k sin(phi_k)``. Joint coordinates follow by the chain rule:
``M = A^T H A``, ``V = A^T h``, ``G = A^T g`` (:func:`mass_matrix`, :func:`bias_forces`,
:func:`gravity_forces`, as n x n arrays). :func:`forward_dynamics` solves in absolute
coordinates, ``H phi'' = A^{-T}(tau + Q) - h - g``, then ``q'' = A^{-1} phi''``; no inverse
is formed. ``C[k, l]`` is zero unless one of ``k``, ``l`` is an ancestor of the other, so
it works on those entries only (24 ancestor pairs and 9 diagonal entries for the 9-link
tree; ``H[k, k] = C[k, k] + I_k`` is constant), one scalar expression per entry, and
solves with the tree Cholesky (``_linalg.tree_solve``). The dense functions and the
entry-wise solve are checked against each other and against MuJoCo (tests).

The trigonometry is the ``sin`` and ``cos`` of the ``n`` absolute angles only
(``dynamics._trig.sincos``, a vectorisable polynomial in place of libm: its module
docstring has the measured reason); those of the differences follow by angle addition
(:func:`angle_trig` for the dense functions, :func:`link_trig` entry by entry).
Measured reasons (issue 11; 9-link, RK4; scripts/bench_rollout.py and
scripts/bench_compile.py, same-process ratios on a shared machine):

* **entry by entry, not n x n arrays.** Under ``vmap`` every array gains a leading batch
  axis, so an (n, n) matrix per rollout is a (batch, n, n) array whose entries the
  Cholesky reads with a stride of n^2 elements, and XLA's CPU loops do not vectorise
  strided reads. Written per entry, each is a contiguous (batch,) vector. Batch-1024
  rollouts ran 1.34-1.57x (float64) and 2.02-2.41x (float32) as fast on one device,
  1.18-1.98x and 1.42-2.22x on two (bench_rollout.py rows ``f64 matrix`` / ``f32 matrix``,
  two runs). The programs have more,
  smaller ops, so they trace and compile more slowly: a vmapped 9-link gradient through
  240 steps took 1.60x the pre-issue dynamics' lower + compile time, against 1.05x with
  the arrays (bench_compile.py, separate runs, both before the ``jnp.unstack`` calls in
  :func:`forward_dynamics`, which cut its traced ops from 532 to 299 per call, and with
  XLA's default emitters); 1.22x after them, compiled as the package compiles gradients
  (``jaxbrach.backend.gradient_options``; results/bench/compile.md).
* ``2n`` trigonometric evaluations per stage instead of ``2n^2``: on XLA's CPU backend
  ``sin``/``cos`` were scalar libm calls, 45-80 % of the rollout's time before issue 11.
* :func:`computed_once` on ``cos phi`` and ``sin phi``: without it XLA copies each
  evaluation into every fused kernel that consumes it (bench_rollout.py row
  ``f64 no once``).
* ``custom_jvp`` rules giving the derivatives of the difference terms directly,
  ``d cos(phi_k - phi_l) = -sin(phi_k - phi_l) (dphi_k - dphi_l)``, and of the tree
  solve as that of a linear solve, ``dx = H^{-1}(db - dH x)`` with the factor reused,
  so JAX differentiates neither the angle-addition products nor the factorisation's
  square roots and divisions (bench_compile.py variants ``no jvp``, ``no solve jvp``:
  without the solve's rule that 9-link gradient over 64 rollouts ran 159 ms against 96 ms
  and compiled in 13.4 s against 8.3 s, medians in results/bench/compile.md).

Tried and dropped for issue 11 (git history of this file): gathers at the tree's ancestor
pairs feeding the Cholesky as loose entries (with an earlier polynomial ``sincos``), which
made the compile-bound tests 1.2-1.4x slower with 1.6-2.3x the StableHLO ops; the tree
Cholesky with one reciprocal square root per column in place of its divisions, and
matrix-vector products as broadcast-and-sum in place of ``@``: both slower, measured in
the same process; the pairs' angle addition on gathered (pairs,) vectors, and ``sin`` /
``cos`` evaluated angle by angle (scratch runs: the first slower than the matrices, the
second slower than one stacked call).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..model import Model
from ._kinematics import ancestor_matrix, com_coefficients, point_coefficients, unit, unit_perp
from ._linalg import tree_paths, tree_solve
from ._trig import computed_once, sincos


def _A(model: Model, dtype) -> Array:
    return jnp.asarray(ancestor_matrix(model), dtype)


@jax.custom_jvp
def angle_trig(phi: Array) -> tuple[Array, Array, Array, Array]:
    """``(cos phi, sin phi, cos(phi_k - phi_l), sin(phi_k - phi_l))`` of the (n,) absolute
    angles ``phi`` (rad): two (n,) and two (n, n) arrays, from :func:`sincos` of the ``n``
    angles and angle addition (reasons measured in the module docstring)."""
    s, c = sincos(phi)
    c, s = computed_once(c), computed_once(s)
    cosd = c[:, None] * c[None, :] + s[:, None] * s[None, :]
    sind = s[:, None] * c[None, :] - c[:, None] * s[None, :]
    return c, s, cosd, sind


@angle_trig.defjvp
def _angle_trig_jvp(primals, tangents):
    (phi,), (dphi,) = primals, tangents
    c, s, cosd, sind = angle_trig(phi)
    dd = dphi[:, None] - dphi[None, :]
    return (c, s, cosd, sind), (-s * dphi, c * dphi, -sind * dd, cosd * dd)


def _mass_coefficients(model: Model) -> tuple[Array, Array]:
    """``C = B^T diag(m) B`` (n, n) kg m^2 and ``w = B^T m`` (n,) kg m."""
    B = com_coefficients(model)
    return B.T @ (model.mass[:, None] * B), B.T @ model.mass


def _abs_terms(model: Model, q: Array):
    """Absolute-coordinate pieces: phi, C (n,n), w = B^T m (n,)."""
    phi = _A(model, q.dtype) @ q
    return (phi, *_mass_coefficients(model))


def _H(model: Model, C: Array, cosd: Array) -> Array:
    """(n, n) kg m^2, the inertia matrix in absolute coordinates."""
    return C * cosd + jnp.diag(model.inertia)


def mass_matrix(model: Model, q: Array) -> Array:
    """(n, n) kg m^2, the joint-space inertia matrix M(q); symmetric positive definite."""
    phi, C, _ = _abs_terms(model, q)
    A = _A(model, q.dtype)
    return A.T @ _H(model, C, angle_trig(phi)[2]) @ A


def bias_forces(model: Model, q: Array, qd: Array) -> Array:
    """(n,) N m, the centrifugal and Coriolis vector V(q, q')."""
    phi, C, _ = _abs_terms(model, q)
    A = _A(model, q.dtype)
    phid = A @ qd
    h = (C * angle_trig(phi)[3]) @ (phid * phid)
    return A.T @ h


def gravity_forces(model: Model, q: Array) -> Array:
    """(n,) N m, the gravity vector G(q) (= dU/dq)."""
    phi, _, w = _abs_terms(model, q)
    return _A(model, q.dtype).T @ (model.gravity * w * sincos(phi)[0])


def parent_difference(model: Model, x: Array) -> Array:
    """``A^{-1} x``: each entry minus its parent's (relative from absolute)."""
    par = np.asarray(model.parents)
    has = par >= 0
    return x - jnp.where(has, x[np.where(has, par, 0)], 0.0)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def link_trig(pairs: tuple[tuple[int, int], ...], phi: tuple[Array, ...]):
    """Entry-wise :func:`angle_trig`: ``(c, s, cosd, sind)`` as tuples of scalars, ``c[i]``,
    ``s[i]`` the cos and sin of the absolute angle ``phi[i]`` (rad) and ``cosd[p]``,
    ``sind[p]`` those of ``phi_i - phi_j`` for each ``p = (i, j)`` of ``pairs``."""
    s, c = sincos(jnp.stack(phi))
    c, s = tuple(jnp.unstack(computed_once(c))), tuple(jnp.unstack(computed_once(s)))
    cosd = tuple(c[i] * c[j] + s[i] * s[j] for i, j in pairs)
    sind = tuple(s[i] * c[j] - c[i] * s[j] for i, j in pairs)
    return c, s, cosd, sind


@link_trig.defjvp
def _link_trig_jvp(pairs, primals, tangents):
    (phi,), (dphi,) = primals, tangents
    c, s, cosd, sind = link_trig(pairs, phi)
    dd = [dphi[i] - dphi[j] for i, j in pairs]
    return (c, s, cosd, sind), (tuple(-a * b for a, b in zip(s, dphi)),
                                tuple(a * b for a, b in zip(c, dphi)),
                                tuple(-a * b for a, b in zip(sind, dd)),
                                tuple(a * b for a, b in zip(cosd, dd)))


def forward_dynamics(model: Model, q: Array, qd: Array, tau: Array,
                     q_ext: Array | None = None) -> Array:
    """(n,) rad/s^2, ``q'' = M^{-1} (tau + q_ext - V - G)`` (eq. 3.1), solved not inverted.

    ``tau`` (n,) N m are joint torques (as given: mask passive joints yourself, or
    use the simulator, which does); ``q_ext`` (n,) generalised external forces,
    e.g. from :func:`external_force`. Computed entry by entry on the tree's nonzero
    entries (module docstring: why).
    """
    parents, n = model.parents, model.n
    order, anc = tree_paths(parents)
    pairs = tuple((i, j) for i in range(n) for j in anc[i])
    C, w = _mass_coefficients(model)
    # vectors into scalars with one op each (jnp.unstack) where that is bitwise neutral:
    # indexing traces a slice and a squeeze per entry. q and qd stay indexed: unstacking
    # them reorders the sums of their cotangents (gradients moved by ~4e-14; scratch run)
    c_pair = jnp.unstack(C[np.asarray([i for i, _ in pairs], int),
                           np.asarray([j for _, j in pairs], int)])
    h_diag = jnp.unstack(jnp.diagonal(C) + model.inertia)  # cos(phi_i - phi_i) = 1
    gw = jnp.unstack(model.gravity * w)
    f = jnp.unstack(tau if q_ext is None else tau + q_ext)
    phi, phid = [None] * n, [None] * n
    for i in order:  # absolute angles and rates: A q, A q'
        p = parents[i]
        phi[i] = q[i] if p < 0 else phi[p] + q[i]
        phid[i] = qd[i] if p < 0 else phid[p] + qd[i]
    _, s, cosd, sind = link_trig(pairs, tuple(phi))
    v2 = [v * v for v in phid]
    H = {(i, i): h_diag[i] for i in range(n)}
    rhs = []
    for i in range(n):
        r = f[i]  # A^{-T} f: minus the children's
        for k in range(n):
            if parents[k] == i:
                r = r - f[k]
        rhs.append(r - gw[i] * s[i])
    for p, (i, j) in enumerate(pairs):  # j an ancestor of i: C[i, j] couples both ways
        H[i, j] = c_pair[p] * cosd[p]
        rhs[i] = rhs[i] - c_pair[p] * sind[p] * v2[j]
        rhs[j] = rhs[j] + c_pair[p] * sind[p] * v2[i]
    x = tree_solve(H, rhs, parents)
    return jnp.stack([x[i] if parents[i] < 0 else x[i] - x[parents[i]] for i in range(n)])


def energy(model: Model, q: Array, qd: Array) -> tuple[Array, Array]:
    """(kinetic J, potential J); potential ``M g y_COM`` is zero at world ``y = 0``, which is
    the holding bar only when ``model.anchor`` is at y = 0 (as in the shipped models)."""
    phi, C, w = _abs_terms(model, q)
    phid = _A(model, q.dtype) @ qd
    c, _, cosd, _ = angle_trig(phi)
    ke = 0.5 * phid @ (_H(model, C, cosd) @ phid)
    y_com = model.anchor[1] * jnp.sum(model.mass) + w @ (-c)
    return ke, model.gravity * y_com


def com_height(model: Model, q: Array) -> Array:
    """() m, world height ``y`` of the whole-body centre of mass (``y = 0`` is the holding bar
    only when ``model.anchor`` is at y = 0, as in the shipped models)."""
    phi, _, w = _abs_terms(model, q)
    return model.anchor[1] + w @ (-sincos(phi)[1]) / jnp.sum(model.mass)


def external_force(model: Model, q: Array, link: int, s, force: Array) -> Array:
    """(n,) generalised force ``J^T F`` of a point force ``force`` (2,) N applied at
    distance ``s`` (m) along ``link``."""
    c = point_coefficients(model, link, s)
    phi = _A(model, q.dtype) @ q
    return _A(model, q.dtype).T @ (c * (unit_perp(phi) @ force))


__all__ = ["computed_once", "mass_matrix", "bias_forces", "gravity_forces",
           "forward_dynamics", "energy", "com_height", "external_force", "unit"]
