"""Forward kinematics of a planar link tree (thesis §3.2, Figs 3.4–3.5).

Every point of the tree is the anchor plus a constant-coefficient sum of the
links' unit vectors: ``p = anchor + sum_k c[k] * u(phi[k])`` with
``u(phi) = (sin phi, -cos phi)`` and absolute angles ``phi = A @ q`` (``A`` the
ancestor matrix). This linear structure gives the mass matrix its closed form
in ``_dynamics.py``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array

from ..model import Model, topology
from ._trig import sincos


def ancestor_matrix(model: Model) -> np.ndarray:
    """(n, n) static 0/1 matrix with ``phi = A @ q``."""
    return topology(model.parents)[0]


def absolute_angles(model: Model, q: Array) -> Array:
    """(n,) rad, each link's angle from the downward vertical (anticlockwise +)."""
    return jnp.asarray(ancestor_matrix(model), q.dtype) @ q


def joint_coefficients(model: Model) -> Array:
    """(n, n) m: ``J[i, k]`` = length along link ``k`` from its proximal joint to the
    point where the path towards link ``i``'s proximal joint leaves it."""
    _, via = topology(model.parents)
    child = np.where(via >= 0, via, 0)
    return jnp.where(via >= 0, model.attach[child] * model.length[None, :], 0.0)


def com_coefficients(model: Model) -> Array:
    """(n, n) m: coefficients of each link's centre of mass."""
    return joint_coefficients(model) + jnp.diag(model.com)


def point_coefficients(model: Model, link: int, s) -> Array:
    """(n,) m: coefficients of the point at distance ``s`` (m) along ``link``."""
    e = jnp.zeros(model.n, model.length.dtype).at[link].set(1.0)
    return joint_coefficients(model)[link] + s * e


def unit(phi: Array) -> Array:
    """(..., 2) link direction ``(sin phi, -cos phi)``."""
    s, c = sincos(phi)
    return jnp.stack([s, -c], axis=-1)


def unit_perp(phi: Array) -> Array:
    """(..., 2) derivative of :func:`unit` with respect to ``phi``: ``(cos, sin)``."""
    s, c = sincos(phi)
    return jnp.stack([c, s], axis=-1)


def link_frames(model: Model, q: Array) -> dict[str, Array]:
    """Positions (m) of every link's proximal joint, distal end and COM, each (n, 2)."""
    u = unit(absolute_angles(model, q))
    prox = model.anchor + joint_coefficients(model) @ u
    return {"proximal": prox,
            "distal": prox + model.length[:, None] * u,
            "com": prox + model.com[:, None] * u}


def point_position(model: Model, q: Array, link: int, s) -> Array:
    """(2,) m, the point at distance ``s`` along ``link``."""
    return model.anchor + point_coefficients(model, link, s) @ unit(absolute_angles(model, q))


def point_velocity(model: Model, q: Array, qd: Array, link: int, s) -> Array:
    """(2,) m/s, velocity of the point at distance ``s`` along ``link``."""
    A = jnp.asarray(ancestor_matrix(model), q.dtype)
    c = point_coefficients(model, link, s)
    return (c * (A @ qd)) @ unit_perp(A @ q)


def point_jacobian(model: Model, q: Array, link: int, s) -> Array:
    """(2, n) m/rad, ``d point / d q``."""
    A = jnp.asarray(ancestor_matrix(model), q.dtype)
    c = point_coefficients(model, link, s)
    return (c[:, None] * unit_perp(A @ q)).T @ A


def palm(model: Model, q: Array) -> Array:
    """(2,) m, the grasping palm: free end of the grasp link (LA or LLA)."""
    return point_position(model, q, model.grasp_link, model.length[model.grasp_link])


def palm_velocity(model: Model, q: Array, qd: Array) -> Array:
    return point_velocity(model, q, qd, model.grasp_link, model.length[model.grasp_link])


def shoulder(model: Model, q: Array) -> Array:
    """(2,) m, distal end of the holding arm."""
    return point_position(model, q, model.shoulder_link, model.length[model.shoulder_link])


def center_of_mass(model: Model, q: Array) -> Array:
    """(2,) m, the whole body's centre of mass."""
    c = model.anchor + com_coefficients(model) @ unit(absolute_angles(model, q))
    return model.mass @ c / jnp.sum(model.mass)


def center_of_mass_velocity(model: Model, q: Array, qd: Array) -> Array:
    """(2,) m/s."""
    A = jnp.asarray(ancestor_matrix(model), q.dtype)
    w = model.mass @ com_coefficients(model) / jnp.sum(model.mass)
    return (w * (A @ qd)) @ unit_perp(A @ q)
