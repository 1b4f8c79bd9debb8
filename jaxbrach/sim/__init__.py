"""Time integration (RK4 in lax.scan), sensors and phases."""

from ._integrate import DEFAULT_DT, Controller, Trajectory, applied_torque, rk4_step, simulate
from ._sensors import Phase, holding_arm_angle, phase_sequence, read_sensors, swing_phase

__all__ = ["DEFAULT_DT", "Controller", "Phase", "Trajectory", "applied_torque",
           "holding_arm_angle", "phase_sequence", "read_sensors", "rk4_step", "simulate",
           "swing_phase"]
