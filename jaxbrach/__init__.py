"""jaxbrach: differentiable physics and control of brachiation in JAX.

Re-implements the system of Zhang Zheng's thesis (2006), "High Controllability
and Automaticity for Physically-based Animation of Brachiation".

Public API::

    model = jaxbrach.load_model("nine_link")
    M = jaxbrach.mass_matrix(model, q)
    qdd = jaxbrach.forward_dynamics(model, q, qd, tau)
    ke, pe = jaxbrach.energy(model, q, qd)
    traj = jaxbrach.simulate(model, q0, qd0, solver=jaxbrach.RK4(0.002), duration=1.2)

No global JAX config is changed on import: enable float64 yourself
(``jax.config.update("jax_enable_x64", True)``) before loading a model, or let the
CLI do it from the experiment config.
"""

import importlib

from ._defaults import DEFAULT_DT
from ._errors import ConfigError, SimulationError

# the rest loads on first use (PEP 562), so that ``import jaxbrach.cli`` is quick and the
# command line's signal handlers are in place before JAX is imported
_LAZY = {
    **{name: ".dynamics" for name in (
        "HoldingBar", "JointLimits", "absolute_angles", "bias_forces", "center_of_mass",
        "center_of_mass_velocity", "com_height", "energy", "external_force",
        "floating_energy", "floating_forward_dynamics", "floating_mass_matrix",
        "forward_dynamics", "gravity_forces", "link_frames", "mass_matrix", "palm",
        "point_jacobian", "point_position")},
    **{name: ".model" for name in ("Model", "Scene", "load_model")},
    **{name: ".sim" for name in ("Adaptive", "Flight", "Phase", "RK4", "Switched", "Trajectory",
                                 "phase_sequence", "read_sensors", "simulate",
                                 "simulate_flight")},
}

__version__ = "0.1.0"

__all__ = ["Adaptive", "ConfigError", "DEFAULT_DT", "Flight", "HoldingBar", "JointLimits", "Model",
           "Phase", "Scene", "SimulationError", "Trajectory", "absolute_angles", "bias_forces",
           "center_of_mass", "center_of_mass_velocity", "com_height", "energy",
           "external_force", "floating_energy", "floating_forward_dynamics",
           "floating_mass_matrix", "forward_dynamics", "gravity_forces", "link_frames",
           "load_model", "mass_matrix", "palm", "phase_sequence", "point_jacobian",
           "point_position", "RK4", "read_sensors", "simulate", "simulate_flight", "Switched"]


_SUBPACKAGES = {"backend", "cli", "commands", "control", "dynamics", "edit", "experiments",
                "integrate", "io", "ladder", "mjcf", "model", "report", "robustness", "runs",
                "search", "sim", "tune"}


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        return importlib.import_module(f".{name}", __name__)
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
