"""Interactive control (thesis Chapter 6): an edit session over a control-point set,
its edit log and replay, and the matplotlib editor (``jaxbrach edit``).

The editor (:class:`Editor`, :func:`open_editor`) is imported on first use, so that
``import jaxbrach.edit`` does not load matplotlib.
"""

from ._run import (
    InteractiveConfig,
    arm_path,
    interactive_features,
    interactive_path,
    load_interactive,
    open_interactive_session,
    stages,
    start_points,
)
from ._session import (
    LOG_FORMAT,
    LOG_VERSION,
    SPEEDS,
    STEPS_PER_LIMIT,
    EditSession,
    control_point_span,
    control_point_times,
    load_log,
    points_hash,
    replay,
    save_log,
)

__all__ = ["HELP", "LOG_FORMAT", "LOG_VERSION", "NON_INTERACTIVE_BACKENDS", "SPEEDS",
           "STEPS_PER_LIMIT", "EditSession", "Editor", "InteractiveConfig", "arm_path",
           "control_point_span", "control_point_times", "interactive_features",
           "interactive_path", "load_interactive", "load_log", "open_editor",
           "open_interactive_session", "points_hash", "replay", "save_log", "stages",
           "start_points"]


def __getattr__(name):
    if name in ("Editor", "open_editor", "HELP", "NON_INTERACTIVE_BACKENDS"):
        from . import _editor

        return getattr(_editor, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
