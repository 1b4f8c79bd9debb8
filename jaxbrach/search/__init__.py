"""Heuristic control (thesis Chapter 5) and the gradient baseline on the same objectives.

* ``load_problem(config, strategy)`` — a search problem (start, control points, phases,
  stage weights) from ``configs/search/*.toml``; strategies ``phc``, ``fhc``, ``pfhc``;
* ``stage_cost`` / ``make_evaluator`` — the exact objectives (§5.1, §5.3–5.6);
* ``greedy_search`` — the parallel-prior greedy search of §5.2 (sequential or batched);
* ``gradient_search`` — optimistix BFGS / jaxopt LBFGSB on the smooth surrogate (LBFGSB's
  zoom line search evaluating once per iteration: ``_linesearch``);
* ``run_greedy`` / ``run_gradient`` — a whole strategy, stage after stage;
* ``tailored_experiment`` / ``tailored_points`` / ``run_features`` — the methods of thesis
  Chapter 8 side by side (Table 8.1), as ``jaxbrach compare`` runs them;
* ``parse_grid`` / ``vmapped_gradient`` — objective weights over a grid, every point
  optimised at once (``jaxbrach sweep``: ``jaxbrach.runs.sweep``).
"""

from ._batch import gradient_runs, greedy_runs
from ._gradient import gradient_search, stage_params, staged_costs
from ._greedy import GreedySettings, SearchState, greedy_search, load_search_state
from ._methods import (
           THESIS_TABLE,
           Budget,
           input_files,
           method_features,
           refused_note,
           run_features,
           search_config_path,
           strategies_in,
           tailored_experiment,
           tailored_points,
           thesis_row,
)
from ._objectives import (
           RESIDUAL_BOUND,
           make_evaluator,
           rollout,
           rollout_control,
           stage_cost,
           stage_terms,
           surrogate_cost,
)
from ._problem import (
           MAX_ITER,
           MAX_WEIGHT,
           STRATEGIES,
           TERMS,
           SearchProblem,
           Stage,
           greville_abscissae,
           load_problem,
           search_as_run,
           with_step,
)
from ._run import RunResult, load_checkpoint, run_gradient, run_greedy
from ._sweep import parse_grid, sweep_point_problem, vmapped_gradient

__all__ = ["MAX_ITER", "MAX_WEIGHT", "RESIDUAL_BOUND", "STRATEGIES", "TERMS", "THESIS_TABLE",
           "Budget", "GreedySettings", "RunResult", "SearchProblem", "SearchState", "Stage",
           "gradient_runs", "gradient_search", "greedy_runs", "greedy_search",
           "greville_abscissae", "input_files", "load_checkpoint", "load_problem",
           "load_search_state", "make_evaluator", "method_features", "parse_grid", "refused_note",
           "rollout", "rollout_control", "run_features", "run_gradient", "run_greedy",
           "search_as_run", "search_config_path", "stage_cost", "stage_params", "stage_terms",
           "staged_costs", "strategies_in", "surrogate_cost", "sweep_point_problem",
           "tailored_experiment", "tailored_points", "thesis_row", "vmapped_gradient",
           "with_step"]
