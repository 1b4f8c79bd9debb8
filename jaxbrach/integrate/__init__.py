"""Integrative control (thesis Chapter 7): tailored, heuristic and interactive control
blended over intervals, by kinematic-data inheritance and control-point transfer (§7.1).

* ``load_recipe(path)`` — a recipe from ``configs/integrate/*.toml`` (``_config``);
* ``run_recipe(cfg, quick=...)`` — run it interval by interval (``_engine``);
* ``locate_run`` / ``grasp_features`` — a joined run's grasp located between samples and
  its figures (``_run``; the run directory is ``jaxbrach.runs.write_integrate_run``);
* ``decode`` / ``refusal`` / ``VERDICTS`` — the names of Table 7.1 and the naming
  convention (``_table``: the first letter is the control applied first);
* ``real_parallel`` / ``real_parallel_controller`` / ``apply_edits`` — the combined
  controller of real-parallel control and the interactive edit (``_controllers``);
* ``interval_problem`` / ``run_search`` — heuristic control on an interval (``_search``).
"""

from ._config import Edit, IntegrateConfig, IntervalSpec, PointsSpec, load_recipe, recipe_path
from ._controllers import (
    RealParallel,
    apply_edits,
    real_parallel,
    real_parallel_controller,
)
from ._engine import IntegrateResult, Segment, join, run_interval, run_recipe
from ._halfstep import replay as half_step_replay
from ._run import GRASP_MARGIN_M, grasp_features, locate_run
from ._search import interval_problem, run_search
from ._table import REASONS, RUNNABLE, VERDICTS, Recipe, decode, encode, refusal

__all__ = ["GRASP_MARGIN_M", "REASONS", "RUNNABLE", "VERDICTS", "Edit", "IntegrateConfig",
           "IntegrateResult", "IntervalSpec", "PointsSpec", "RealParallel", "Recipe", "Segment",
           "apply_edits", "decode", "encode", "grasp_features", "half_step_replay",
           "interval_problem", "join", "load_recipe", "locate_run", "real_parallel",
           "real_parallel_controller", "recipe_path", "refusal", "run_interval", "run_recipe",
           "run_search"]
