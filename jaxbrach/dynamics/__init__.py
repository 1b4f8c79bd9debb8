"""Kinematics and dynamics of planar link trees (thesis §3.3, eq. 3.1)."""

from ._dynamics import (
    bias_forces,
    com_height,
    energy,
    external_force,
    forward_dynamics,
    gravity_forces,
    mass_matrix,
    parent_difference,
)
from ._floating import (
    angular_momentum,
    com_state,
    com_velocities,
    floating_energy,
    floating_forward_dynamics,
    floating_mass_matrix,
    kinetic_energy,
)
from ._forces import (
    HoldingBar,
    JointLimits,
    holding_force,
    holding_generalised_force,
    limit_frequency,
    limit_generalised_force,
    limit_torque,
    scaled_joint_limits,
)
from ._kinematics import (
    absolute_angles,
    ancestor_matrix,
    center_of_mass,
    center_of_mass_velocity,
    com_coefficients,
    link_frames,
    palm,
    palm_velocity,
    point_jacobian,
    point_position,
    point_velocity,
    shoulder,
    unit_perp,
)
from ._linalg import cholesky_solve

__all__ = ["HoldingBar", "JointLimits", "absolute_angles", "ancestor_matrix", "angular_momentum",
           "bias_forces", "com_state", "com_velocities", "floating_energy",
           "floating_forward_dynamics", "floating_mass_matrix", "kinetic_energy",
           "center_of_mass", "center_of_mass_velocity", "cholesky_solve", "com_coefficients",
           "com_height", "energy", "external_force", "forward_dynamics", "gravity_forces",
           "holding_force", "holding_generalised_force", "limit_frequency",
           "limit_generalised_force", "limit_torque", "link_frames", "mass_matrix", "palm",
           "palm_velocity", "parent_difference", "point_jacobian", "point_position",
           "point_velocity", "scaled_joint_limits", "shoulder", "unit_perp"]
