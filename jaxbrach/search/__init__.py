"""Heuristic control (thesis Chapter 5) and the gradient baseline on the same objectives.

* ``load_problem(config, strategy)`` — a search problem (start, control points, phases,
  stage weights) from ``configs/search/*.toml``; strategies ``phc``, ``fhc``, ``pfhc``;
* ``stage_cost`` / ``make_evaluator`` — the exact objectives (§5.1, §5.3–5.6);
* ``greedy_search`` — the parallel-prior greedy search of §5.2 (sequential or batched);
* ``gradient_search`` — optimistix BFGS / jaxopt LBFGSB on the smooth surrogate (LBFGSB's
  zoom line search evaluating once per iteration: ``_linesearch``);
* ``run_greedy`` / ``run_gradient`` — a whole strategy, stage after stage;
* ``compare`` / ``sweep`` — the ``jaxbrach compare`` and ``jaxbrach sweep`` commands.
"""

from ._compare import compare
from ._gradient import gradient_search, stage_params, staged_costs
from ._greedy import GreedySettings, SearchState, greedy_search, load_search_state
from ._objectives import make_evaluator, rollout, stage_cost, stage_terms, surrogate_cost
from ._problem import SearchProblem, Stage, load_problem
from ._run import RunResult, run_gradient, run_greedy
from ._sweep import sweep

__all__ = ["GreedySettings", "RunResult", "SearchProblem", "SearchState", "Stage", "compare",
           "gradient_search", "greedy_search", "load_problem", "load_search_state",
           "make_evaluator", "rollout", "run_greedy", "run_gradient", "stage_cost",
           "stage_params", "stage_terms", "staged_costs", "surrogate_cost", "sweep"]
