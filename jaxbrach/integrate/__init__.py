"""Integrative control (thesis Chapter 7): tailored, heuristic and interactive control
blended over intervals, by kinematic-data inheritance and control-point transfer (§7.1).

* ``load_recipe(path)`` — a recipe from ``configs/integrate/*.toml`` (``_config``);
* ``run_recipe(cfg, quick=...)`` — run it interval by interval (``_engine``);
* ``write_integrate_run(out, result)`` — its run directory (``_run``);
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
from ._run import write_integrate_run
from ._search import interval_problem, run_search
from ._table import REASONS, RUNNABLE, VERDICTS, Recipe, decode, encode, refusal

__all__ = ["REASONS", "RUNNABLE", "VERDICTS", "Edit", "IntegrateConfig", "IntegrateResult",
           "IntervalSpec", "PointsSpec", "RealParallel", "Recipe", "Segment", "apply_edits",
           "decode", "encode", "interval_problem", "join", "load_recipe", "real_parallel",
           "real_parallel_controller", "recipe_path", "refusal", "run_interval", "run_recipe",
           "run_search", "write_integrate_run"]
