"""Time integration (RK4 in lax.scan with located switches; adaptive), events located
between samples, the RK4 stability check, sensors and phases."""

from ._events import Control, closest_approach, cut_at_event, first_crossing, locate_swing
from ._integrate import DEFAULT_DT, Controller, Trajectory, applied_torque, rk4_step, simulate
from ._sensors import Phase, holding_arm_angle, phase_sequence, read_sensors, swing_phase
from ._solvers import RK4, Adaptive, Solver, solver_from_table
from ._stability import stability, stability_warning
from ._switched import Switched

__all__ = ["DEFAULT_DT", "RK4", "Adaptive", "Control", "Controller", "Phase", "Solver",
           "Switched", "Trajectory", "applied_torque", "closest_approach", "cut_at_event",
           "first_crossing", "holding_arm_angle", "locate_swing", "phase_sequence",
           "read_sensors", "rk4_step", "simulate", "solver_from_table", "stability",
           "stability_warning", "swing_phase"]
