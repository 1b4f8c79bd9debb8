"""Torque generation: B-spline control points (thesis §5.1, §6.2) and hand-over (§7.1)."""

from ._bspline import basis, basis_matrix, degree, evaluate, knots
from ._points import (
    ControlPoints,
    curve_torque,
    fit_control_points,
    load_control_points,
    make_control_points,
    open_loop,
    save_control_points,
)
from ._state import load_state, save_state, state_at
from ._tailored import (
    PHASES,
    TailoredParams,
    desired_angles,
    tailored,
    tailored_controller,
    tailored_phase,
)
from ._tailored_config import TailoredConfig, load_tailored

__all__ = ["PHASES", "ControlPoints", "TailoredConfig", "TailoredParams", "basis",
           "basis_matrix", "curve_torque", "degree", "desired_angles", "evaluate",
           "fit_control_points", "knots", "load_control_points", "load_state", "load_tailored",
           "make_control_points", "open_loop", "save_control_points", "save_state", "state_at",
           "tailored", "tailored_controller", "tailored_phase"]
