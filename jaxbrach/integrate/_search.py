"""Heuristic control on one interval of a recipe, from an inherited state (thesis §7.1, §7.4).

A :class:`~jaxbrach.search.SearchProblem` searches control points over ``[0, T]`` from the
free-swing pose. An interval ``[t0, t1]`` of a recipe starts from the state the previous
interval handed over, so :func:`interval_problem` builds the problem with
``dataclasses.replace`` on the fields that define the rollout and the stages, in the
interval's *local* time ``s = t - t0`` (the search's rollouts start at s = 0):

* ``q0``, ``qd0`` the inherited state; ``dt`` the recipe's; ``duration = t1 - t0`` and
  ``n_steps``; ``n_points`` per joint over the interval; ``hold`` with its release shifted
  by ``-t0`` (none once released); ``model`` and ``scene`` the recipe's (the search config
  must describe the same model and target bar);
* ``stages``: the strategy's stages clipped to the interval. Phase spans come from the
  search config's phase ends, which are times on the same clock (both start from the
  free-swing pose at t = 0): SFD ``[0, SFD_end)``, SFU ``[SFD_end, SFU_end)``, GRP
  ``[SFU_end, t1]``, FHC's single stage the whole interval. A stage whose span misses the
  interval is dropped; the others get the columns whose Greville abscissa lies in their
  clipped span, their phase end clipped to ``t1``, and the closest-approach window is
  the part of GRP inside the interval, or the interval's last sample (the hand-over) when
  the interval ends before GRP starts;
* ``phase_ends`` the clipped ends in local time. Every other field (weights, desired
  gestures, greedy steps, surrogate settings) is the config's, unchanged, and nothing
  else in the problem depends on the replaced fields.

The search itself is the §5.2 greedy search (``greedy_search``, sequential mode) on the
exact stage costs, evaluated through ``staged_costs`` with the stage and the start state
as traced arguments: one compilation serves every stage and every interval of the same
length (``_cost_fn``). Its points, shifted back to
``[t0, t1]`` (the uniform B-spline depends on ``(t - t0) / (t1 - t0)`` only), replay the
searched rollout in the recipe's absolute time.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from ..control import ControlPoints
from ..dynamics import HoldingBar
from ..search import (
    GreedySettings,
    SearchProblem,
    greedy_search,
    greville_abscissae,
    load_problem,
    stage_params,
    staged_costs,
)


def base_problem(search_path: str, strategy: str, model, scene, source: str) -> SearchProblem:
    """The search config's problem for ``strategy``, checked against the recipe's model."""
    p = load_problem(search_path, strategy)
    same_target = np.allclose(np.asarray(p.scene.target_bar), np.asarray(scene.target_bar),
                              atol=1e-9)
    if p.model.name != model.name or not same_target:
        raise ConfigError(source, "recipe.search", f"a search config for the recipe's model "
                          f"{model.name!r} and target bar {np.asarray(scene.target_bar)}",
                          f"{search_path} ({p.model.name!r}, target "
                          f"{np.asarray(p.scene.target_bar)})")
    return p


def interval_problem(base: SearchProblem, q0, qd0, t0: float, t1: float, *, dt: float,
                     n_points: int, hold: HoldingBar | None, model, scene,
                     max_moves: int | None = None, source: str = "<recipe>",
                     field: str = "interval") -> SearchProblem:
    """``base`` re-targeted at the interval ``[t0, t1]`` from ``(q0, qd0)`` (module doc)."""
    T = t1 - t0
    n = int(round(T / dt))
    ends = {name: t for name, t, _ in base.phase_ends}
    e_sfd, e_sfu = ends["SFD"], ends["SFU"]
    spans = {"SFD": (0.0, e_sfd), "SFU": (e_sfd, e_sfu), "GRP": (e_sfu, math.inf),
             "ALL": (0.0, math.inf)}
    xi = greville_abscissae(n_points, 0.0, T)
    g0 = max(e_sfu, t0) - t0
    window = (int(round(g0 / dt)), n) if e_sfu < t1 else (n, n)
    stages, local_ends = [], []
    for st in base.stages:
        a, b = spans[st.name]
        a, b = max(a, t0) - t0, min(b, t1) - t0
        if b - a < dt / 2:
            continue
        last = b >= T - 1e-12
        cols = [j for j in range(n_points) if a - 1e-12 <= xi[j] < b - 1e-12
                or (last and xi[j] >= b - 1e-12)]
        if not cols:
            raise ConfigError(source, f"{field}.n_points", f"enough control points that stage "
                              f"{st.name} (local [{a:.4f}, {b:.4f}] s) owns one by Greville "
                              f"abscissa (abscissae {np.round(xi, 4).tolist()} s)", n_points)
        i_end = int(round(b / dt))
        stages.append(dataclasses.replace(
            st, columns=(cols[0], cols[-1] + 1), t_end=b, i_end=i_end, window=window,
            i_stop=n))
        local_ends.append((st.name, b, i_end))
    if not stages:
        raise ConfigError(source, f"{field}.t_end_s", f"an interval overlapping a stage of "
                          f"{base.strategy}", [t0, t1])
    greedy = base.greedy if max_moves is None else dataclasses.replace(base.greedy,
                                                                       max_moves=max_moves)
    dtype = model.mass.dtype
    return dataclasses.replace(
        base, model=model, scene=scene, q0=jnp.asarray(q0, dtype), qd0=jnp.asarray(qd0, dtype),
        dt=dt, duration=T, n_steps=n, hold=hold, n_points=n_points, stages=tuple(stages),
        phase_ends=tuple(local_ends), greedy=greedy)


_COSTS: dict = {}


def _cost_fn(problem: SearchProblem):
    """Jitted ``(candidates (B, J, n), stage, problem arrays) -> (B,)`` exact costs.

    The start state, model, scene, desired gestures and holding bar are traced arguments
    and the stage is traced (``stage_params``), so intervals of the same length, step and
    point count share one compilation whatever state they inherit (the key holds every
    other field ``staged_costs`` reads).
    """
    key = (problem.n_steps, problem.dt, problem.duration, problem.n_points, problem.joints,
           problem.temperature, problem.gesture_eps)
    if key not in _COSTS:
        def one(points, sp, q0, qd0, model, scene, gesture_params, hold):
            prob = dataclasses.replace(problem, q0=q0, qd0=qd0, model=model, scene=scene,
                                       gesture_params=gesture_params, hold=hold)
            return staged_costs(prob, sp, points)[1]
        _COSTS[key] = jax.jit(jax.vmap(one, in_axes=(0,) + (None,) * 7))
    f = _COSTS[key]
    args = (problem.q0, problem.qd0, problem.model, problem.scene, problem.gesture_params,
            problem.hold)
    return lambda c, sp: f(c, sp, *args)


def run_search(problem: SearchProblem, x0=None, *, max_rounds: int | None = None,
               progress=None) -> tuple[np.ndarray, dict]:
    """The §5.2 greedy search over every stage of ``problem``; ``(points (J, n), info)``.
    ``progress(stage_name, state, info)`` is called after every decision."""
    dtype = problem.model.mass.dtype
    cost = _cost_fn(problem)
    x = problem.initial_points() if x0 is None else np.asarray(x0, float).copy()
    lim = np.asarray([float(problem.model.torque_limit[j]) for j in problem.joints])
    x = np.clip(x, -lim[:, None], lim[:, None])
    stages, rollouts = [], 0
    for stage in problem.stages:
        sp = stage_params(stage, dtype=dtype)

        def evaluate(c, column, _sp=sp):
            return np.asarray(cost(jnp.asarray(c, dtype), _sp))

        kw = problem.greedy_kwargs(stage)
        if max_rounds is not None:
            kw["max_rounds"] = max_rounds
        prog = None if progress is None else (
            lambda state, d, _n=stage.name: progress(_n, state, d))
        st = greedy_search(evaluate, x, GreedySettings(**kw), mode="sequential", progress=prog)
        x = np.asarray(st.points, float)
        rollouts += int(st.rollouts)
        stages.append({"stage": stage.name, "equation": stage.equation,
                       "columns": list(stage.columns), "start_cost": float(st.history[0][1]),
                       "cost": float(st.cost), "rollouts": int(st.rollouts),
                       "accepted_moves": len(st.accepted), "converged": bool(st.converged),
                       "wall_time_s": float(st.wall_time_s)})
    info = {"strategy": problem.strategy, "n_points": problem.n_points,
            "max_moves": problem.greedy.max_moves,
            "max_rounds": max_rounds or problem.greedy.max_rounds, "rollouts": rollouts,
            "stages": stages}
    return x, info


def absolute_points(problem: SearchProblem, points, t0: float, t1: float) -> ControlPoints:
    """The searched points (local ``[0, T]``) as a set over ``[t0, t1]``."""
    dtype = problem.model.mass.dtype
    return ControlPoints(points=jnp.asarray(points, dtype), t0=jnp.asarray(t0, dtype),
                         t1=jnp.asarray(t1, dtype), joints=problem.joints,
                         model_name=problem.model.name)
