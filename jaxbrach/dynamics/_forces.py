"""The holding-bar control: a PD force holding the grasping palm on a bar (eqs 4.8–4.9)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..model._model import Model
from ._dynamics import external_force
from ._kinematics import palm, palm_velocity


class HoldingBar(eqx.Module):
    """PD spring between the grasping palm and a bar, active while ``t < release``.

    ``F = kp (B - P) + kd (0 - P')`` with gains per axis (eq. 4.9, ``F_z = 0`` in 2-D).
    """

    bar: Array      # (2,) m, the bar the palm holds (the rear bar)
    kp: Array       # (2,) N/m
    kd: Array       # (2,) N s/m
    release: Array  # () s, time the palm lets go


def holding_force(model: Model, hold: HoldingBar, q: Array, qd: Array) -> Array:
    """(2,) N, the palm force of eq. 4.9."""
    return hold.kp * (hold.bar - palm(model, q)) - hold.kd * palm_velocity(model, q, qd)


def holding_generalised_force(model: Model, hold: HoldingBar, holding, q: Array, qd: Array
                              ) -> tuple[Array, Array]:
    """(n,) ``J^T F`` while ``holding`` (a bool), zero otherwise, and the force's power (W)."""
    f = jnp.asarray(holding, q.dtype) * holding_force(model, hold, q, qd)
    power = f @ palm_velocity(model, q, qd)
    return external_force(model, q, model.grasp_link, model.length[model.grasp_link], f), power
