"""jaxbrach: differentiable physics and control of brachiation in JAX.

Re-implements the system of Zhang Zheng's thesis (2006), "High Controllability
and Automaticity for Physically-based Animation of Brachiation".

Public API::

    model = jaxbrach.load_model("nine_link")
    M = jaxbrach.mass_matrix(model, q)
    qdd = jaxbrach.forward_dynamics(model, q, qd, tau)
    ke, pe = jaxbrach.energy(model, q, qd)
    traj = jaxbrach.simulate(model, q0, qd0, dt=0.002, duration=1.2)

No global JAX config is changed on import: enable float64 yourself
(``jax.config.update("jax_enable_x64", True)``) before loading a model, or let the
CLI do it from the experiment config.
"""

from ._errors import ConfigError, SimulationError
from .dynamics import (
    HoldingBar,
    absolute_angles,
    bias_forces,
    center_of_mass,
    center_of_mass_velocity,
    com_height,
    energy,
    external_force,
    forward_dynamics,
    gravity_forces,
    link_frames,
    mass_matrix,
    palm,
    point_jacobian,
    point_position,
)
from .model import Model, Scene, load_model
from .sim import DEFAULT_DT, Phase, Trajectory, phase_sequence, read_sensors, simulate

__version__ = "0.1.0"

__all__ = ["ConfigError", "DEFAULT_DT", "HoldingBar", "Model", "Phase", "Scene",
           "SimulationError", "Trajectory", "absolute_angles", "bias_forces", "center_of_mass",
           "center_of_mass_velocity", "com_height", "energy", "external_force",
           "forward_dynamics", "gravity_forces", "link_frames", "load_model", "mass_matrix",
           "palm", "phase_sequence", "point_jacobian", "point_position", "read_sensors",
           "simulate"]
