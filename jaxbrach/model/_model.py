"""The physical description of a planar link tree (thesis §3.2).

:class:`Model` is an immutable pytree: the numbers (masses, lengths, inertias,
gravity, limits) are JAX arrays that ``jax.grad`` and ``jax.vmap`` reach; the
topology (parents, which joints are actuated, sensor links) is static.

Coordinates (the thesis's angular sensors, Tables 3.3 and 3.6): ``q[0]`` is the
root (holding) link's angle from the downward vertical, every other ``q[i]`` is
link ``i``'s angle relative to its parent. Anticlockwise is positive (thesis
Fig. 6.2); x points forward (towards the target bar), y up. A link at absolute
angle ``phi`` points along ``(sin phi, -cos phi)`` from its proximal joint.

The tree is rooted at a fixed pivot (the holding bar). Re-rooting after a grasp
is a new ``Model`` built from the same links with the chain reversed; nothing
here assumes which link is the root beyond ``parents[root] == -1``.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array


def to_device(x, dtype=None) -> Array:
    """``x`` (a number or host array) as a JAX array of ``dtype`` (default: the default
    float): cast on the host, then one transfer. ``jnp.asarray`` of a host array compiles a
    small conversion program per shape and dtype, ``jax.device_put`` none (start-up cost,
    issue 11 §4)."""
    dtype = jax.dtypes.canonicalize_dtype(np.float64 if dtype is None else dtype)
    return jax.device_put(np.asarray(x, dtype))


class Model(eqx.Module):
    """A planar kinematic tree with ``n`` links, one revolute joint per link.

    Array fields have shape ``(n,)`` unless stated; SI units.
    """

    mass: Array          # kg
    length: Array        # m, proximal joint to distal end
    com: Array           # m, centre of mass measured from the proximal joint along the link
    inertia: Array       # kg m^2, about the link's centre of mass
    attach: Array        # fraction of the parent's length at the joint (0 proximal, 1 distal)
    torque_limit: Array  # N m, |tau| bound of an actuated joint (0 for passive)
    angle_lower: Array   # rad, joint-angle limits (reported, not enforced by the dynamics)
    angle_upper: Array   # rad
    anchor: Array        # (2,) m, position of the root pivot (the holding bar)
    gravity: Array       # () m/s^2, magnitude, acting along -y

    name: str = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    parents: tuple[int, ...] = eqx.field(static=True)
    actuated: tuple[bool, ...] = eqx.field(static=True)
    grasp_link: int = eqx.field(static=True)   # its distal end is the grasping palm
    trunk_link: int = eqx.field(static=True)   # orientation sensor (trunk against vertical)
    shoulder_link: int = eqx.field(static=True)  # distal end of the holding arm = shoulder

    @property
    def n(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the link called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"model {self.name!r} has no link {name!r}; "
                           f"links: {self.names}") from None

    @property
    def actuated_mask(self) -> Array:
        """(n,) 1.0 where the joint is actuated, 0.0 for passive joints."""
        return jnp.asarray(self.actuated, dtype=self.mass.dtype)

    @property
    def total_mass(self) -> Array:
        return jnp.sum(self.mass)

    def astype(self, dtype) -> Model:
        """The same model with every floating array cast to ``dtype``."""
        import jax

        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def replace(self, **changes) -> Model:
        """A copy with the given fields replaced (e.g. ``model.replace(mass=m)``)."""
        names = list(changes)
        return eqx.tree_at(lambda m: [getattr(m, k) for k in names], self,
                           [jnp.asarray(changes[k]) for k in names])


@functools.lru_cache(maxsize=64)
def topology(parents: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Static tree matrices for ``parents``.

    Returns
    -------
    ancestor : (n, n) float array, ``ancestor[i, k] = 1`` if link ``k`` is on the
        path from the root to link ``i`` (``i`` included). Absolute angles are
        ``phi = ancestor @ q``.
    via : (n, n) int array, ``via[i, k]`` is the child of ``k`` on the path to
        ``i`` for a strict ancestor ``k`` of ``i``, else ``-1``.
    """
    n = len(parents)
    ancestor = np.zeros((n, n))
    via = -np.ones((n, n), dtype=int)
    for i in range(n):
        child, k = i, i
        ancestor[i, i] = 1.0
        while parents[k] >= 0:
            child, k = k, parents[k]
            ancestor[i, k] = 1.0
            via[i, k] = child
    return ancestor, via
