"""Sensors and phase detection (thesis §3.2 Tables 3.3/3.6, §4.2.1, §4.3.1).

Angular sensors are the coordinates ``q`` themselves. The collision sensor is the
palm-to-target distance, the orientation sensor the trunk's absolute angle from
the vertical (0 = trunk hanging straight below the shoulder).
"""

from __future__ import annotations

from enum import IntEnum

import jax
import jax.numpy as jnp
from jax import Array

from ..dynamics import absolute_angles, center_of_mass, center_of_mass_velocity, palm, shoulder
from ..model import Model, Scene


class Phase(IntEnum):
    """Brachiation phases (thesis Fig. 3.2) plus the terminal grasped state."""

    HLD = 0      # both hands hold
    SFD = 1      # swing forward down: COM behind the bar, moving forward
    SFU = 2      # swing forward up: COM ahead of the bar, moving forward
    SBD = 3      # swing backward down: COM ahead of the bar, moving back
    SBU = 4      # swing backward up: COM behind the bar, moving back
    GRP = 5      # grasp: palm inside the alert radius or alert angle passed
    GRASPED = 6  # palm within the grasp radius of the target


def holding_arm_angle(model: Model, q: Array) -> Array:
    """() rad, angle of the bar-to-shoulder line from the downward vertical (3-link: theta_ra)."""
    d = shoulder(model, q) - model.anchor
    return jnp.arctan2(d[0], -d[1])


def read_sensors(model: Model, scene: Scene, q: Array, qd: Array) -> dict[str, Array]:
    """All sensors of one state; lengths m, angles rad, velocities m/s."""
    p = palm(model, q)
    return {
        "angles": q,
        "palm": p,
        "palm_distance": jnp.linalg.norm(p - scene.target_bar),
        "trunk_orientation": absolute_angles(model, q)[model.trunk_link],
        "com": center_of_mass(model, q),
        "com_velocity": center_of_mass_velocity(model, q, qd),
        "holding_arm_angle": holding_arm_angle(model, q),
    }


def swing_phase(model: Model, com: Array, com_velocity: Array, forward=None) -> Array:
    """SFD/SFU/SBD/SBU from the COM's side of the bar and its horizontal velocity (Fig. 4.2).

    ``forward`` (bool) overrides the direction read from the velocity (the tailored
    controller's, with hysteresis)."""
    behind = com[0] < model.anchor[0]
    if forward is None:
        forward = com_velocity[0] >= 0  # at rest counts as forward: a release starts SFD
    return jnp.where(behind, jnp.where(forward, Phase.SFD, Phase.SBU),
                     jnp.where(forward, Phase.SFU, Phase.SBD)).astype(jnp.int32)


@jax.jit
def phase_sequence(model: Model, scene: Scene, t: Array, q: Array, qd: Array,
                   release: float | Array = 0.0) -> Array:
    """(T,) int32 :class:`Phase` of every sample of a trajectory.

    HLD while ``t < release``; afterwards the swing phase, GRP from the first sample
    the palm is inside ``scene.alert_radius`` or the holding-arm angle reaches
    ``scene.alert_angle`` (latched), GRASPED from the first sample within
    ``scene.grasp_radius`` (latched).
    """
    s = jax.vmap(lambda a, b: read_sensors(model, scene, a, b))(q, qd)
    swing = jax.vmap(lambda c, v: swing_phase(model, c, v))(s["com"], s["com_velocity"])
    free = t >= release
    alert = free & ((s["palm_distance"] < scene.alert_radius)
                    | (s["holding_arm_angle"] >= scene.alert_angle))
    grasp = free & (s["palm_distance"] < scene.grasp_radius)
    alert = jnp.cumsum(alert) > 0
    grasp = jnp.cumsum(grasp) > 0
    ph = jnp.where(free, swing, Phase.HLD)
    ph = jnp.where(alert, Phase.GRP, ph)
    return jnp.where(grasp, Phase.GRASPED, ph).astype(jnp.int32)
