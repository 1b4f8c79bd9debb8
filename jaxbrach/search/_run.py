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
import time
from collections.abc import Generator
from pathlib import Path

import numpy as np

from .._toml import finite, read_json
from ..io import write_json
from ._gradient import gradient_search
from ._greedy import (
    GreedySettings,
    SearchState,
    _check_resume,
    greedy_steps,
    state_from_json,
    state_to_json,
)
from ._lockstep import StageRows, run_lockstep, tagged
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


def _settings(problem: SearchProblem, stage, max_rounds: int | None) -> GreedySettings:
    kw = problem.greedy_kwargs(stage)
    if max_rounds is not None:
        kw["max_rounds"] = max_rounds
    return GreedySettings(**kw)


def load_checkpoint(path: str | Path, problem: SearchProblem, max_rounds: int | None = None
                    ) -> tuple[list[StageResult], np.ndarray, SearchState | None]:
    """The finished stages, points and interrupted stage's state that :func:`run_greedy`
    checkpointed at ``path``, checked against ``problem`` and the budget ``max_rounds``:
    a truncated, foreign or mismatched file raises :class:`~jaxbrach.ConfigError` naming
    the file and the field."""
    hint = " (a checkpoint of this search; delete the file to restart the search)"
    t = read_json(path, "search checkpoint")
    t.check_keys({"run", "state"})
    run = t.table("run")
    for key, want in (("format", RUN_FORMAT), ("method", "greedy"),
                      ("strategy", problem.strategy)):
        if run.data.get(key) != want:
            raise run.error(key, f'"{want}"{hint}', run.data.get(key))
    pts = run.data.get("points")
    J, n = problem.shape
    if not (isinstance(pts, list) and len(pts) == J and all(
            isinstance(r, list) and len(r) == n and all(finite(v) is not None for v in r)
            for r in pts)):
        raise run.error("points", f"{J} rows of {n} finite numbers (N m){hint}", pts)
    try:
        done = RunResult.from_json(run.data).stages
    except (KeyError, TypeError, ValueError) as exc:
        raise run.error("stages", f"records of finished stages{hint}", str(exc)) from None
    if len(done) > len(problem.stages):
        raise run.error("stages", f"at most {len(problem.stages)} stages{hint}", len(done))
    for k, (st, ps) in enumerate(zip(done, problem.stages, strict=False)):
        if st.name != ps.name or tuple(st.columns) != ps.columns:
            raise run.error(f"stages[{k}]", f"stage {ps.name} over columns {ps.columns}{hint}",
                            f"{st.name} over {st.columns}")
    x = np.asarray(pts, float)
    state = None
    if t.data.get("state") is not None:
        if len(done) == len(problem.stages):
            raise t.error("state", f"null after the last stage{hint}", "a search state")
        state = state_from_json(t.data["state"], str(path), "state")
        try:
            _check_resume(state, x, _settings(problem, problem.stages[len(done)], max_rounds))
        except ValueError as exc:
            raise t.error("state", f"a state of this search with these settings and budget "
                          f"(same --quick){hint}", str(exc)) from None
    return done, x, state


def stage_rows(problem: SearchProblem, stage):
    """What a greedy stage's candidates are evaluated with: the shared physics engine of
    ``_lockstep`` (exact stage cost, stage as data)."""
    return StageRows(problem, stage)


def greedy_run_steps(problem: SearchProblem, x0, *, mode: str = "batched",
                     max_rounds: int | None = None, checkpoint_path: str | Path | None = None,
                     resume: bool = False, should_stop=None, progress=None,
                     every_s: float = 10.0, rows_of=None) -> Generator:
    """:func:`run_greedy` as a generator of requests ``(rows, candidates, column)`` for
    ``_lockstep.run_lockstep``; returns the :class:`RunResult`. The checkpoint is read
    and checked when the generator starts. ``rows_of(problem, stage)``: what the stage's
    candidates are evaluated with (default :func:`stage_rows`; ``_scenes.scene_rows``:
    the scene as data, for searches of many scenes in lockstep)."""
    rows_of = rows_of or stage_rows
    x = np.asarray(x0, float).copy()
    done: list[StageResult] = []
    partial = None
    if resume and checkpoint_path is not None and Path(checkpoint_path).exists():
        done, x, partial = load_checkpoint(checkpoint_path, problem, max_rounds)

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
        settings = _settings(problem, stage, max_rounds)
        rows = rows_of(problem, stage)

        def checkpoint(state, _stages=list(done), _x=x):
            now = time.monotonic()
            if state.done or state.interrupted or now - last_write[0] >= every_s:
                last_write[0] = now
                save(_stages, _x, state)

        search = greedy_steps(x, settings, mode=mode, state=partial,
                              checkpoint=checkpoint if checkpoint_path else None,
                              should_stop=should_stop,
                              progress=(lambda s, info, _n=stage.name:
                                        progress(s, {**info, "stage": _n})) if progress
                              else None)
        state = yield from tagged(rows, search)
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


def run_greedy(problem: SearchProblem, x0, *, mode: str = "batched", max_rounds: int | None = None,
               checkpoint_path: str | Path | None = None, resume: bool = False,
               should_stop=None, progress=None, every_s: float = 10.0) -> RunResult:
    """The §5.2 greedy search over every stage of ``problem.strategy``; ``resume``
    continues from ``checkpoint_path`` if it exists (:func:`load_checkpoint`). The
    lockstep driver with this one search (:func:`greedy_run_steps`)."""
    run = greedy_run_steps(problem, x0, mode=mode, max_rounds=max_rounds,
                           checkpoint_path=checkpoint_path, resume=resume,
                           should_stop=should_stop, progress=progress, every_s=every_s)
    return run_lockstep({"run": run})["run"]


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
