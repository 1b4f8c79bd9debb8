"""Searches of many scenes at once: the scene as data (issue 13 §2, ``jaxbrach robustness``).

The lockstep engine (``_lockstep.PhysicsEngine``) and the gradient steps (``_gradient``)
close over their :class:`~jaxbrach.search._problem.SearchProblem`: its model, start state,
bars, gestures and joint-range springs are constants of the compiled program, so every
perturbed scene of a robustness run would compile its own programs and fill its own
batches. Here those values are *data*: :func:`scene_data` takes a problem's scene
(:data:`SCENE_FIELDS`: the model's parameters, the scene's bars and radii, the start
state, the holding bar, the gestures' parameters (their target), the joint-range springs)
as a pytree, and :func:`with_scene` puts such a pytree back into a template problem
inside traced code. Problems whose remaining, static parts agree (:func:`scene_key`:
grid, control points, stages' shapes, surrogate, margin, the pytrees' structure and the
torque limits) share

* one :class:`ScenePhysicsEngine` (greedy searches in lockstep: the rows of every scene's
  searches in one batched call per round; each row carries its scene), and
* one compiled set of gradient steps per method and one evaluation for all
  (:func:`scene_split`; ``_batch.gradient_runs`` with ``scenes=True``: every scene's run
  of a method in one batch).

A row computes what the problem's own engine computes, with the scene's numbers read
from its arguments instead of folded into the program, so costs agree to rounding
(~1e-15 relative) and, by the greedy rule's improvement margin (``_greedy.improves``),
every search decides what it decides alone (tests/test_robustness.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._gradient import _build_split, _build_vg, staged_costs
from ._lockstep import BUCKETS, PhysicsEngine, StageRows, _prefix_fn, _row_fn
from ._objectives import rollout
from ._problem import SearchProblem, Stage

#: the fields of a :class:`SearchProblem` that a scene changes (all pytrees)
SCENE_FIELDS = ("model", "scene", "q0", "qd0", "hold", "gesture_params", "limits")


def scene_data(problem: SearchProblem) -> dict:
    """``{field: value}`` of :data:`SCENE_FIELDS`: the problem's scene as a pytree."""
    return {f: getattr(problem, f) for f in SCENE_FIELDS}


def with_scene(template: SearchProblem, data: dict) -> SearchProblem:
    """``template`` with the scene ``data`` (:func:`scene_data`, leaves may be traced)."""
    return dataclasses.replace(template, **data)


def scene_key(problem: SearchProblem) -> tuple:
    """What a compiled scene program depends on besides the scene's values: problems of
    equal keys share programs and batches."""
    data = scene_data(problem)
    leaves, tree = jax.tree_util.tree_flatten(data)
    return (problem.dt, problem.n_steps, problem.n_points, problem.duration,
            problem.temperature, problem.gesture_eps, problem.joints, problem.grasp_margin,
            problem.margin_weight, str(tree),
            tuple((np.shape(x), str(np.asarray(x).dtype)) for x in leaves),
            tuple(float(problem.model.torque_limit[j]) for j in problem.joints))


class ScenePhysicsEngine(PhysicsEngine):
    """:class:`~jaxbrach.search._lockstep.PhysicsEngine` with the scene as data: the rows
    of searches on different scenes (of one :func:`scene_key`) share its calls."""

    def __init__(self, template: SearchProblem, buckets: Sequence[int] = BUCKETS):
        super().__init__(template, buckets)  # counters, buckets; programs replaced below
        self.key = scene_key(template)

        def base(data, p):
            return rollout(with_scene(template, data), p)

        def prefix(data, sp, s, q, qd, failed_at, work):
            return _prefix_fn(with_scene(template, data))(sp, s, q, qd, failed_at, work)

        def row(data, sp, s, carry, points):
            return _row_fn(with_scene(template, data))(sp, s, carry, points)

        self._base = jax.jit(base)
        self._prefix_scene = jax.jit(prefix)
        self._rows = jax.jit(jax.vmap(row))

    def scene_prefix(self, data, sp, points: np.ndarray, s: int):
        """The carry of a search's shared prefix up to step ``s`` on scene ``data``."""
        tr = self._base(data, jnp.asarray(points, self.dtype))
        return self._prefix_scene(data, sp, jnp.asarray(s, jnp.int32), tr.q, tr.qd,
                                  tr.failed_at, tr.work)


_ENGINES: dict = {}


def scene_engine(problem: SearchProblem) -> ScenePhysicsEngine:
    """The shared :class:`ScenePhysicsEngine` of ``problem``'s :func:`scene_key`."""
    key = scene_key(problem)
    if key not in _ENGINES:
        _ENGINES[key] = ScenePhysicsEngine(problem)
    return _ENGINES[key]


class SceneRows(StageRows):
    """Rows of one search on one stage of one scene: the scene's data, the stage as data
    and the search's cached prefix (``_lockstep.StageRows`` on a :class:`ScenePhysicsEngine`)."""

    def __init__(self, problem: SearchProblem, stage: Stage,
                 weights: tuple[float, float, float] | None = None,
                 engine: ScenePhysicsEngine | None = None):
        engine = engine or scene_engine(problem)
        if engine.key != scene_key(problem):
            raise ValueError("engine: compiled for another grid, control points or model "
                             "structure than this problem's (scene_key differs)")
        super().__init__(problem, stage, weights, engine)
        self.data = jax.tree.map(np.asarray, scene_data(problem))

    def _prefix(self, ref: np.ndarray, s: int):
        return self.engine.scene_prefix(self.data, self.sp, ref, s)

    def prepare(self, candidates: np.ndarray, column: int):
        """The row arguments ``(scene data, stage params, start step, prefix carry)``."""
        return (self.data, *super().prepare(candidates, column))


def scene_rows(problem: SearchProblem, stage: Stage) -> SceneRows:
    """``_run.greedy_run_steps``'s ``rows_of`` for searches in lockstep across scenes."""
    return SceneRows(problem, stage)


_COMPILED: dict = {}


def scene_split(problem: SearchProblem, method: str, rtol: float, atol: float):
    """``(steps, vg, exact)`` as ``_gradient.split_steps``, with the stage argument
    ``(stage params, scene data)``: shared by every scene of the problem's
    :func:`scene_key` (``vg`` and ``exact(((sp, data)), points)``, the exact cost, by
    every method too)."""
    key = (scene_key(problem), method, rtol, atol, "split")
    if key not in _COMPILED:
        def bind(arg):
            sp, data = arg
            return with_scene(problem, data), sp

        shared = (scene_key(problem), "vg, exact")
        if shared not in _COMPILED:
            def exact(arg, p):
                prob, sp = bind(arg)
                return staged_costs(prob, sp, p)[1]

            _COMPILED[shared] = (_build_vg(problem, bind), jax.jit(exact))
        _COMPILED[key] = (_build_split(problem, method, rtol, atol, bind=bind),
                          *_COMPILED[shared])
    return _COMPILED[key]


__all__ = ["SCENE_FIELDS", "ScenePhysicsEngine", "SceneRows", "scene_data",
           "scene_engine", "scene_key", "scene_rows", "scene_split", "with_scene"]
