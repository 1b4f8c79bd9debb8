"""Time integration (RK4 in lax.scan, located events; adaptive), sensors and phases."""

from ._integrate import DEFAULT_DT, Controller, Trajectory, applied_torque, rk4_step, simulate
from ._sensors import Phase, holding_arm_angle, phase_sequence, read_sensors, swing_phase
from ._solvers import RK4, Adaptive, Solver, solver_from_table
from ._switched import Switched

__all__ = ["DEFAULT_DT", "RK4", "Adaptive", "Controller", "Phase", "Solver", "Switched",
           "Trajectory", "applied_torque", "holding_arm_angle", "phase_sequence",
           "read_sensors", "rk4_step", "simulate", "solver_from_table", "swing_phase"]
