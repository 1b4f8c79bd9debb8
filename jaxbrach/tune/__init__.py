"""Fitting and tuning what the package ships.

* ``calibrate`` pieces — the models fitted to the thesis's free swing, §8.1
  (``_calibrate``, its files and report ``_calibration_report``; ``jaxbrach calibrate``);
* ``tune_tailored`` — a tailored controller's gains by batched random search, §8.2.4
  (``_tailored``; ``jaxbrach tune tailored``), and ``scene_checks``, its grasp on the six
  target-bar placements under the tuner's checks (``_scenes``; ``jaxbrach tune
  scene-checks``);
* ``tune_ladder`` — a hold-arm phase for a ladder, §4.3.2 (``_ladder``; ``jaxbrach tune
  ladder``);
* ``ladders`` / ``random_bars`` — the shipped ladders' bars and random ones, crossed and
  reported (``_ladders``; ``jaxbrach make-ladders``, ``jaxbrach ladder make``).

The functions compute and return; the commands write and print. Everything runs in float64.
"""

from ._calibrate import (
    COMMAND as CALIBRATE_COMMAND,
)
from ._calibrate import (
    DT,
    FULL,
    PROBLEMS,
    QUICK,
    Problem,
    Settings,
    command_line,
    fit,
    problem,
)
from ._calibration_report import (
    check_unsaved,
    experiment_toml,
    model_toml,
    plot_png,
    report,
    table_lines,
    verify,
)
from ._ladder import HLD_ANGLES_DEG, LadderTune, tune_ladder
from ._ladder import header as ladder_header
from ._ladders import (
    bars_block,
    cross_ladder,
    crossing_csv,
    ladders,
    random_bars,
    random_ladder_toml,
    random_ladders_report,
    same_bars,
)
from ._scenes import scene_checks
from ._tailored import GROUPS as TAILORED_GROUPS
from ._tailored import TailoredOptions, TailoredTune, rewrite_gains, tune_tailored

__all__ = ["CALIBRATE_COMMAND", "DT", "FULL", "HLD_ANGLES_DEG", "PROBLEMS", "QUICK",
           "TAILORED_GROUPS", "LadderTune", "Problem", "Settings", "TailoredOptions",
           "TailoredTune", "bars_block", "check_unsaved", "command_line", "cross_ladder",
           "crossing_csv", "experiment_toml", "fit", "ladder_header", "ladders", "model_toml",
           "plot_png", "problem", "random_bars", "random_ladder_toml", "random_ladders_report",
           "report", "rewrite_gains", "same_bars", "scene_checks", "table_lines", "tune_ladder",
           "tune_tailored", "verify"]
