"""The bars and the grasp geometry (thesis §3.1, §4.2.1, §4.3.1).

The holding bar is the model's anchor (the origin by default). The rear bar is
where the grasping palm holds at the start (HLD); the target bar is ahead, at
``+x``. Distances in m; the alert angle is stored in radians (configs give
degrees, field ``alert_angle_deg``). Bounds: bars within 1000 m of the origin, grasp
radius up to 10 m, alert radius up to 100 m.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from .._toml import Table, read_toml
from ._model import to_device


class Scene(eqx.Module):
    """Bar positions and grasp thresholds. Positions are (2,) arrays in m."""

    target_bar: Array    # (2,) m
    rear_bar: Array      # (2,) m; NaN until placed at the starting palm (see ``with_rear_bar``)
    grasp_radius: Array  # () m, palm within this of the target = grasped (success)
    alert_radius: Array  # () m, palm within this of the target = GRP phase (R_grp, D_GRP)
    alert_angle: Array   # () rad, holding-arm angle beyond which GRP starts (alpha_grp)

    def with_rear_bar(self, position) -> Scene:
        return eqx.tree_at(lambda s: s.rear_bar, self, jnp.asarray(position, self.target_bar.dtype))


_KEYS = {"target_bar", "rear_bar", "grasp_radius", "alert_radius", "alert_angle_deg"}


def scene_from_table(t: Table) -> Scene:
    """Build a :class:`Scene` from a ``[scene]`` table (see configs/experiments/)."""
    t.check_keys(_KEYS)
    target = t.numbers("target_bar", length=2, lo=-1e3, hi=1e3, unit="m")
    rear = (t.numbers("rear_bar", length=2, lo=-1e3, hi=1e3, unit="m") if "rear_bar" in t
            else (math.nan, math.nan))
    grasp = t.number("grasp_radius", 0.04, positive=True, hi=10.0, unit="m")
    alert = t.number("alert_radius", 0.25, positive=True, hi=100.0, unit="m")
    if alert < grasp:
        raise t.error("alert_radius", f"a radius >= grasp_radius ({grasp})", alert)
    angle = t.number("alert_angle_deg", 45.0, lo=-180.0, hi=180.0)
    return Scene(target_bar=to_device(target), rear_bar=to_device(rear),
                 grasp_radius=to_device(grasp), alert_radius=to_device(alert),
                 alert_angle=to_device(math.radians(angle)))


def load_scene(path) -> Scene:
    """Load the ``[scene]`` table of a TOML file."""
    return scene_from_table(read_toml(path).table("scene"))
