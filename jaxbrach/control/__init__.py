"""Torque generation: B-spline control points (thesis §5.1, §6.2) and hand-over (§7.1)."""

from ._bspline import basis, basis_matrix, evaluate, knots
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

__all__ = ["ControlPoints", "basis", "basis_matrix", "curve_torque", "evaluate",
           "fit_control_points", "knots", "load_control_points", "load_state",
           "make_control_points", "open_loop", "save_control_points", "save_state", "state_at"]
