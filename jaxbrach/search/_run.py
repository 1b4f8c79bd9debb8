"""Staged runs of one strategy (thesis §5.3–5.6, §8.3): the greedy search of §5.2 or the
gradient baseline, stage after stage on the same :class:`SearchProblem`.

A strategy's stages run in order (PHC/PFHC: SFD, SFU, GRP; FHC: one stage over every
column); each stage adjusts its own columns, starting from the points the previous stage
left, so earlier phases are frozen exactly as in §5.3.1. Both kinds of run report the
*exact* stage costs (``_objectives.stage_cost``), the rollouts used and a history of
``(rollouts so far, best exact cost of the current stage)``.

Long greedy runs checkpoint: ``checkpoint_path`` receives a JSON record after every
finished stage and (throttled) during a stage; ``resume=True`` continues from it and ends
where an uninterrupted run ends (the greedy search is deterministic).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from ..io._files import write_json
from ._gradient import gradient_search
from ._greedy import (
    GreedySettings,
    greedy_search,
    state_from_json,
    state_to_json,
)
from ._objectives import make_evaluator
from ._problem import SearchProblem

RUN_FORMAT = "jaxbrach-search-run"


@dataclasses.dataclass
class StageResult:
    name: str
    columns: tuple[int, int]
    start_cost: float
    cost: float
    rollouts: int            # rollouts (or gradient evaluations) this stage used
    history: list[tuple[int, float]]  # (rollouts within the stage, best exact cost)
    wall_time_s: float
    converged: bool


@dataclasses.dataclass
class RunResult:
    method: str              # e.g. "greedy", "bfgs", "lbfgsb"
    strategy: str
    points: np.ndarray       # (J, n) N m
    stages: list[StageResult]
    interrupted: bool = False

    @property
    def rollouts(self) -> int:
        return sum(s.rollouts for s in self.stages)

    @property
    def wall_time_s(self) -> float:
        return sum(s.wall_time_s for s in self.stages)

    @property
    def final_cost(self) -> float:
        return self.stages[-1].cost if self.stages else float("nan")

    def to_json(self) -> dict:
        return {"format": RUN_FORMAT, "version": 1, "method": self.method,
                "strategy": self.strategy, "points": np.asarray(self.points).tolist(),
                "interrupted": self.interrupted,
                "stages": [dataclasses.asdict(s) for s in self.stages]}

    @classmethod
    def from_json(cls, d: dict) -> RunResult:
        if d.get("format") != RUN_FORMAT:
            raise ValueError(f"not a {RUN_FORMAT} record")
        stages = [StageResult(**{**s, "columns": tuple(s["columns"]),
                                 "history": [tuple(h) for h in s["history"]]})
                  for s in d["stages"]]
        return cls(method=d["method"], strategy=d["strategy"], points=np.asarray(d["points"]),
                   stages=stages, interrupted=d.get("interrupted", False))


def run_greedy(problem: SearchProblem, x0, *, mode: str = "batched", max_rounds: int | None = None,
               checkpoint_path: str | Path | None = None, resume: bool = False,
               should_stop=None, progress=None, every_s: float = 10.0) -> RunResult:
    """The §5.2 greedy search over every stage of ``problem.strategy``."""
    x = np.asarray(x0, float).copy()
    done: list[StageResult] = []
    partial = None
    if resume and checkpoint_path is not None and Path(checkpoint_path).exists():
        rec = json.loads(Path(checkpoint_path).read_text())
        done = RunResult.from_json(rec["run"]).stages
        x = np.asarray(rec["run"]["points"], float)
        partial = state_from_json(rec["state"]) if rec.get("state") else None

    def save(stages, points, state=None):
        if checkpoint_path is None:
            return
        run = RunResult("greedy", problem.strategy, points, stages).to_json()
        write_json(checkpoint_path, {"run": run,
                                     "state": state_to_json(state) if state else None})

    last_write = [0.0]
    for k, stage in enumerate(problem.stages):
        if k < len(done):
            continue
        kw = problem.greedy_kwargs(stage)
        if max_rounds is not None:
            kw["max_rounds"] = max_rounds
        settings = GreedySettings(**kw)
        evaluate = make_evaluator(problem, stage, fast=True)

        def checkpoint(state, _stages=list(done), _x=x):
            now = time.monotonic()
            if state.done or state.interrupted or now - last_write[0] >= every_s:
                last_write[0] = now
                save(_stages, _x, state)

        state = greedy_search(evaluate, x, settings, mode=mode, state=partial,
                              checkpoint=checkpoint if checkpoint_path else None,
                              should_stop=should_stop,
                              progress=(lambda s, info, _n=stage.name:
                                        progress(s, {**info, "stage": _n})) if progress else None)
        partial = None
        if state.interrupted:
            save(done, x, state)
            return RunResult("greedy", problem.strategy, state.points, done, interrupted=True)
        h0 = state.history[0][1] if state.history else state.cost
        done.append(StageResult(stage.name, stage.columns, float(h0), float(state.cost),
                                int(state.rollouts), [(int(r), float(c)) for r, c in
                                                      state.history],
                                float(state.wall_time_s), bool(state.converged)))
        x = np.asarray(state.points, float)
        save(done, x)
    return RunResult("greedy", problem.strategy, x, done)


def run_gradient(problem: SearchProblem, x0, *, method: str = "lbfgsb", max_steps: int = 100,
                 should_stop=None, progress=None) -> RunResult:
    """The gradient baseline (``_gradient``) over every stage of ``problem.strategy``."""
    x = np.asarray(x0, float).copy()
    stages = []
    for stage in problem.stages:
        r = gradient_search(problem, stage, x, method=method, max_steps=max_steps,
                            should_stop=should_stop,
                            progress=(lambda info, _n=stage.name:
                                      progress(None, {**info, "stage": _n})) if progress
                            else None)
        stages.append(StageResult(stage.name, stage.columns, r.start_cost, r.cost,
                                  r.evaluations, r.history, r.wall_time_s, r.converged))
        x = r.points
        if should_stop is not None and should_stop():
            return RunResult(method, problem.strategy, x, stages, interrupted=True)
    return RunResult(method, problem.strategy, x, stages)
