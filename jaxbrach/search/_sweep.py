"""Objective weights over a grid (thesis §5.7: "the relation between the energy term and
the gesture term in the objective function is very sensitive"): :func:`parse_grid` reads
``--grid``, :func:`sweep_point_problem` is a problem with one grid point's weights, and
:func:`vmapped_gradient` optimises every grid point at once (``jaxopt.LBFGSB``, one
``vmap`` of the step over the weights). ``jaxbrach.runs.sweep`` runs and reports them."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError
from .._progress import Meter
from ..backend import gradient_options, padded_size, shard_batch
from ._gradient import _build, stage_params, staged_costs
from ._problem import MAX_WEIGHT, TERMS, SearchProblem

_INDEX = {"energy": 0, "gesture": 1, "distance": 2}


def parse_grid(specs: list[str], source: str = "--grid") -> dict[str, list[float]]:
    """``["distance=10,100", "gesture=0.3,1"]`` -> ``{"distance": [10, 100], ...}``."""
    grid: dict[str, list[float]] = {}
    for spec in specs:
        name, _, values = spec.partition("=")
        if name not in TERMS:
            raise ConfigError(source, name or spec, f"a term name, one of {list(TERMS)}", spec)
        try:
            vals = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            raise ConfigError(source, name, "comma-separated numbers", values) from None
        if not vals or not all(0 <= v <= MAX_WEIGHT for v in vals):  # (nan fails too)
            raise ConfigError(source, name, f"one or more weights in [0, {MAX_WEIGHT:g}]",
                              values)
        grid[name] = vals
    if len(grid) != 2:
        raise ConfigError(source, "<grid>", "exactly two terms, e.g. distance=10,100 "
                          "gesture=0.3,1", list(grid))
    return grid


def _weights(stage, point: dict[str, float]) -> tuple[float, float, float]:
    w = [stage.w_energy, stage.w_gesture, stage.w_distance]
    for name, v in point.items():
        if w[_INDEX[name]] > 0:
            w[_INDEX[name]] = v
    return tuple(w)


def vmapped_gradient(problem: SearchProblem, points: list[dict], max_steps: int,
                      reporter: Meter | None = None):
    """LBFGSB over every grid point at once, stage after stage; (G, J, n) points. The
    grid is split over the devices (``backend.shard_batch``; padded with copies of its
    last point, dropped at the end)."""
    init, step, _ = _build(problem, "lbfgsb", 1e-6, 1e-6)  # jitted below, options and all
    n_grid = len(points)
    points = points + [points[-1]] * (padded_size(n_grid) - n_grid)
    G = len(points)
    dtype = problem.model.mass.dtype
    x = jnp.zeros((G,) + problem.shape, dtype)
    opts = gradient_options()
    vinit = shard_batch(jax.vmap(init, in_axes=(0, 0, None, 0)), (0, 0, None, 0),
                        compiler_options=opts)
    vstep = shard_batch(jax.vmap(step, in_axes=(0, 0, 0, None, 0)), (0, 0, 0, None, 0),
                        compiler_options=opts)
    vcost = shard_batch(jax.vmap(lambda sp, p: staged_costs(problem, sp, p)[1]))
    for stage in problem.stages:
        a, b = stage.columns
        mask = jnp.zeros(problem.shape, bool).at[:, a:b].set(True)
        sps = jax.tree.map(lambda *xs: jnp.stack(xs),
                           *[stage_params(stage, _weights(stage, pt), dtype) for pt in points])
        best_c = np.asarray(vcost(sps, x))
        best_x = np.asarray(x)
        y, state = vinit(x, x, mask, sps)
        for it in range(max_steps):
            if reporter is not None:
                reporter.status(f"lbfgsb vmapped: stage {stage.name} step {it + 1}/{max_steps}, "
                                f"best exact costs {np.array2string(best_c, precision=3)}")
            y, state, aux, evaluated, _done = vstep(y, state, x, mask, sps)
            c = np.asarray(aux)
            better = np.isfinite(c) & (c < best_c)
            best_c = np.where(better, c, best_c)
            best_x = np.where(better[:, None, None], np.asarray(evaluated), best_x)
        x = jnp.asarray(best_x)
    return np.asarray(x)[:n_grid]


def sweep_point_problem(problem: SearchProblem, point: dict[str, float]) -> SearchProblem:
    import dataclasses

    stages = tuple(dataclasses.replace(s, **{f"w_{k}": w for k, w in zip(
        ("energy", "gesture", "distance"), _weights(s, point))}) for s in problem.stages)
    return dataclasses.replace(problem, stages=stages)


