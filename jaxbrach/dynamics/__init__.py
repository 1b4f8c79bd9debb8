"""Kinematics and dynamics of planar link trees (thesis §3.3, eq. 3.1)."""

from ._dynamics import (
    bias_forces,
    com_height,
    energy,
    external_force,
    forward_dynamics,
    gravity_forces,
    mass_matrix,
)
from ._forces import (
    HoldingBar,
    JointLimits,
    holding_force,
    holding_generalised_force,
    limit_torque,
)
from ._kinematics import (
    absolute_angles,
    center_of_mass,
    center_of_mass_velocity,
    link_frames,
    palm,
    palm_velocity,
    point_jacobian,
    point_position,
    point_velocity,
    shoulder,
)

__all__ = ["HoldingBar", "JointLimits", "limit_torque",
           "absolute_angles", "bias_forces", "center_of_mass",
           "center_of_mass_velocity", "com_height", "energy", "external_force",
           "forward_dynamics", "gravity_forces", "holding_force", "holding_generalised_force",
           "link_frames", "mass_matrix", "palm", "palm_velocity", "point_jacobian",
           "point_position", "point_velocity", "shoulder"]
