"""Time integration (RK4 in lax.scan with located switches; adaptive), events located
between samples, the RK4 stability check, sensors and phases."""

from ._events import (
           SAMPLE_BUCKET,
           Control,
           bisect_entry,
           closest_approach,
           cut_at_event,
           first_crossing,
           golden_min,
           locate_swing,
           per_sample,
)
from ._flight import (
           Flight,
           flight_entry,
           flight_field,
           flight_palm,
           simulate_flight,
           simulate_flight_steps,
)
from ._integrate import (
           DEFAULT_DT,
           Controller,
           Trajectory,
           applied_torque,
           held_rk4_step,
           rk4_step,
           rk4_step_looped,
           simulate,
           simulate_steps,
           vector_field,
)
from ._sensors import Phase, holding_arm_angle, phase_sequence, read_sensors, swing_phase
from ._solvers import RK4, Adaptive, Solver, solver_from_table, step_from_table
from ._stability import merge_stability, stability, stability_warning
from ._switched import Switched

__all__ = ["DEFAULT_DT", "RK4", "SAMPLE_BUCKET", "Adaptive", "Control", "Controller", "Flight",
           "Phase", "flight_entry", "flight_field", "flight_palm", "simulate_flight",
           "simulate_flight_steps",
           "Solver", "Switched", "Trajectory", "applied_torque", "bisect_entry", "closest_approach",
           "cut_at_event", "first_crossing", "golden_min", "held_rk4_step", "holding_arm_angle",
           "locate_swing", "merge_stability", "per_sample", "phase_sequence", "read_sensors",
           "rk4_step", "rk4_step_looped", "simulate", "simulate_steps", "solver_from_table",
           "stability", "stability_warning", "step_from_table", "swing_phase", "vector_field"]
