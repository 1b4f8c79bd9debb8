"""The floating planar tree: the body in flight, no hand on a bar (issue 28).

Generalised coordinates ``(x, y, q)``: the root link's proximal joint at ``(x, y)`` m (the
pinned tree's ``model.anchor``, now free) and the same joint angles ``q`` (n,) rad as the
pinned tree. With ``w = B^T m`` and absolute angles ``phi = A q`` (``_dynamics``), the
kinetic energy is

    T = 1/2 m_tot |r'|^2 + r' . S q' + 1/2 q'^T M(q) q',   S = U'(phi)^T diag(w) A,

``U'`` the (n, 2) rows ``(cos phi_k, sin phi_k)``, ``M`` the pinned tree's mass matrix; the
potential is the pinned tree's with its anchor at ``r``. Lagrange's equations:

    m_tot r'' + S q'' = F - m_tot g e_y + sum_k w_k u(phi_k) phi'_k^2
    S^T r''  + M q''  = tau + Q - V(q, q') - G(q)

(``u = (sin, -cos)``; the base's velocity enters neither: the equations are invariant under
translation). :func:`floating_forward_dynamics` eliminates ``r''`` (a Schur complement on
the 2 x 2 block: ``M - S^T S / m_tot`` is the mass matrix about the centre of mass) and
solves for ``q''`` with a dense Cholesky. The centre of mass then moves on a parabola and
the angular momentum about it stays constant under any joint torques (tests, float64).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from ..model import Model
from ._dynamics import bias_forces, gravity_forces, mass_matrix
from ._kinematics import (
    absolute_angles,
    ancestor_matrix,
    com_coefficients,
    link_frames,
    unit,
    unit_perp,
)
from ._linalg import cholesky_solve


def com_velocities(model: Model, q: Array, qd: Array, anchor_velocity=None) -> Array:
    """(n, 2) m/s, every link's COM velocity; the pivot moves at ``anchor_velocity``."""
    A = jnp.asarray(ancestor_matrix(model), q.dtype)
    phi, phid = A @ q, A @ qd
    v = com_coefficients(model) @ (unit_perp(phi) * phid[:, None])
    return v if anchor_velocity is None else v + anchor_velocity


def kinetic_energy(model: Model, q: Array, qd: Array, anchor_velocity=None) -> Array:
    """() J, kinetic energy of the tree whose pivot moves at ``anchor_velocity`` (2,) m/s
    (the floating tree; ``None``: a fixed pivot, as :func:`jaxbrach.energy`)."""
    v = com_velocities(model, q, qd, anchor_velocity)
    phid = jnp.asarray(ancestor_matrix(model), q.dtype) @ qd
    return 0.5 * jnp.sum(model.mass * jnp.sum(v * v, axis=1)) + 0.5 * model.inertia @ (
        phid * phid)


def angular_momentum(model: Model, q: Array, qd: Array, point, anchor_velocity=None) -> Array:
    """() kg m^2/s, angular momentum about the fixed world point ``point`` (2,) m
    (anticlockwise positive)."""
    r = link_frames(model, q)["com"] - jnp.asarray(point, q.dtype)
    v = com_velocities(model, q, qd, anchor_velocity)
    phid = jnp.asarray(ancestor_matrix(model), q.dtype) @ qd
    return jnp.sum(model.mass * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0])) + model.inertia @ phid


def _coupling(model: Model, q: Array) -> tuple[Array, Array, Array]:
    """``S`` (2, n) kg m, ``w`` (n,) kg m and ``phi`` (n,) rad (module docstring)."""
    A = jnp.asarray(ancestor_matrix(model), q.dtype)
    phi = A @ q
    w = model.mass @ com_coefficients(model)
    return (w[:, None] * unit_perp(phi)).T @ A, w, phi


def floating_mass_matrix(model: Model, q: Array) -> Array:
    """(n + 2, n + 2), the floating tree's inertia matrix in ``(x, y, q)`` (kg, kg m,
    kg m^2 blocks); symmetric positive definite."""
    S, _, _ = _coupling(model, q)
    m = jnp.sum(model.mass)
    top = jnp.concatenate([m * jnp.eye(2, dtype=q.dtype), S], axis=1)
    return jnp.concatenate([top, jnp.concatenate([S.T, mass_matrix(model, q)], axis=1)])


def floating_forward_dynamics(model: Model, q: Array, qd: Array, tau: Array,
                              q_ext: Array | None = None) -> tuple[Array, Array]:
    """``(r'' (2,) m/s^2, q'' (n,) rad/s^2)`` of the floating tree under joint torques
    ``tau`` (n,) N m and an optional generalised force ``q_ext`` (n + 2,) in ``(x, y, q)``
    (module docstring). ``model.anchor`` is not read."""
    S, w, phi = _coupling(model, q)
    m = jnp.sum(model.mass)
    phid = jnp.asarray(ancestor_matrix(model), q.dtype) @ qd
    f_r = (w * phid * phid) @ unit(phi) - jnp.stack([jnp.zeros((), q.dtype),
                                                    m * model.gravity])
    f_q = tau - bias_forces(model, q, qd) - gravity_forces(model, q)
    if q_ext is not None:
        f_r, f_q = f_r + q_ext[:2], f_q + q_ext[2:]
    qdd = cholesky_solve(mass_matrix(model, q) - S.T @ S / m, f_q - S.T @ f_r / m)
    return (f_r - S @ qdd) / m, qdd


def floating_energy(model: Model, base: Array, q: Array, base_velocity: Array, qd: Array
                    ) -> tuple[Array, Array]:
    """(kinetic J, potential J) of the floating tree with its root joint at ``base`` (2,) m
    moving at ``base_velocity`` (2,) m/s; potential zero at world ``y = 0``."""
    ke = kinetic_energy(model, q, qd, base_velocity)
    c = base[None, :] + com_coefficients(model) @ unit(absolute_angles(model, q))
    return ke, model.gravity * model.mass @ c[:, 1]


def com_state(model: Model, base: Array, q: Array, base_velocity: Array, qd: Array
              ) -> tuple[Array, Array]:
    """``(position (2,) m, velocity (2,) m/s)`` of the whole body's centre of mass."""
    B, m = com_coefficients(model), jnp.sum(model.mass)
    phi = absolute_angles(model, q)
    phid = jnp.asarray(ancestor_matrix(model), q.dtype) @ qd
    c = base + model.mass @ (B @ unit(phi)) / m
    v = base_velocity + model.mass @ (B @ (unit_perp(phi) * phid[:, None])) / m
    return c, v


__all__ = ["angular_momentum", "com_state", "com_velocities", "floating_energy",
           "floating_forward_dynamics", "floating_mass_matrix", "kinetic_energy"]
