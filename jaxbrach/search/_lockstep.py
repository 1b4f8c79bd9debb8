"""Greedy searches in lockstep: many independent §5.2 searches, one batched call per round.

One greedy decision needs only ~2.4 rollouts by the sequential rule (2K = 10 in batched
mode), so a single search cannot fill a big batch (``results/bench/search.md``). The
searches of a ``compare`` (methods), a ``sweep`` (grid points) or restarts are
independent, so they advance together: every search is a generator
(:func:`~jaxbrach.search._greedy.greedy_steps`, or a whole staged run,
``_run.greedy_run_steps``) that yields the candidates it needs evaluated; the driver
(:func:`run_lockstep`) collects the requests of every live search, answers them all with
one call of their engine, and sends each search its own costs. A search's decisions
depend only on its own costs, and each row of a vmapped call is computed independently,
so every search decides exactly what it decides alone (tests/test_lockstep.py); running
one search alone is the driver with one search.

Requests carry a *rows* object naming what to evaluate them with. :class:`StageRows` is
the physics: the exact cost of one stage of a :class:`SearchProblem` with the stage's
weights, energy kind, gesture row, phase end and window as data (``_gradient.StageParams``),
so PHC, FHC and PFHC stages and every weight of a sweep share one compiled program per
physics (model, start, step, points: ``_gradient._physics_key``) and batch size.

Each row reuses its search's trajectory prefix as ``make_evaluator(fast=True)`` does: a
candidate differs from its search's points only in column ``col``, whose B-spline basis
is zero before knot ``u_col``, so the rollout up to the step before it is the same for
all of the search's candidates. That prefix is rolled out once per search and column
(cached on the points before the column) and reduced to the state at the start step and
the measurements so far (state at the phase end, closest approach and the state there,
blow-up flag); every row then integrates from its own start step to its own stage's last
sample (a ``fori_loop`` with traced bounds; under ``vmap`` the batch runs to the latest
row's end, rows that are done are held).

Batch sizes are padded up to one of a few fixed *buckets* (``BUCKETS``; larger batches
are split into calls of the largest bucket), so a shrinking set of live searches does
not compile a program for every size.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from ..control import open_loop
from ..sim import vector_field
from ._gradient import GESTURE_ROWS, PHASE_ROW, StageParams, _physics_key, stage_params
from ._objectives import (
    BLOWUP_SPEED,
    gesture,
    margin_term,
    measured_bad,
    measured_prefix_accuracy,
    measured_step,
    palm_distance,
    rollout,
)
from ._problem import SearchProblem, Stage

#: padded batch sizes of one call (rows); a larger batch is split into calls of the last
BUCKETS = (16, 32, 64)


class Rows(Protocol):
    """What a request is evaluated with: requests of rows sharing an ``engine`` are
    answered together by ``engine.evaluate``."""

    engine: Engine


class Engine(Protocol):
    def evaluate(self, requests: Sequence[tuple[Any, np.ndarray, int]]) -> list[np.ndarray]:
        """``[(rows, candidates (B_i, J, n), column), ...] -> [(B_i,) costs, ...]``."""
        ...


# ---------------------------------------------------------------- a plain-callable engine

class _CallEngine:
    def evaluate(self, requests):
        return [np.asarray(rows.evaluate(c, col), float) for rows, c, col in requests]


_CALL_ENGINE = _CallEngine()


@dataclass(eq=False)
class CallRows:
    """Rows answered one request at a time by ``evaluate(candidates, column)`` (the
    protocol of ``greedy_search``): tests and non-physics objectives."""

    evaluate: Callable[[np.ndarray, int], np.ndarray]
    engine: Any = _CALL_ENGINE


# ---------------------------------------------------------------- the physics engine

def _bucket(n: int, buckets: Sequence[int]) -> int:
    for b in buckets:
        if n <= b:
            return b
    return buckets[-1]


class PhysicsEngine:
    """The batched exact stage costs of every search on one physics (module docstring).

    ``calls``/``rows``/``padded`` count batched calls, rows asked for and rows computed
    (padding included); ``compiled`` the bucket sizes compiled so far.
    """

    def __init__(self, problem: SearchProblem, buckets: Sequence[int] = BUCKETS):
        self.problem = problem
        self.buckets = tuple(sorted(buckets))
        self.dtype = problem.model.mass.dtype
        self._base = jax.jit(lambda p: rollout(problem, p))
        self._prefix = jax.jit(_prefix_fn(problem))
        self._rows = jax.jit(jax.vmap(_row_fn(problem)))
        self.calls = self.rows = self.padded = 0
        self.compiled: set[int] = set()

    def prefix(self, sp: StageParams, points: np.ndarray, s: int):
        """The carry of a search's shared prefix up to step ``s`` (module docstring)."""
        tr = self._base(jnp.asarray(points, self.dtype))
        return self._prefix(sp, jnp.asarray(s, jnp.int32), tr.q, tr.qd, tr.failed_at, tr.work)

    def evaluate(self, requests):
        """Every request's rows in calls of the bucket sizes: ``rows.prepare`` gives a
        row's arguments (pytrees, broadcast to the request's B rows), then ``_rows``."""
        args, cands, sizes = [], [], []
        for rows, c, col in requests:
            a = rows.prepare(c, col)
            B = c.shape[0]
            sizes.append(B)
            cands.append(c)
            args.append(jax.tree.map(lambda x, B=B: np.broadcast_to(x, (B,) + np.shape(x)), a))
        total = sum(sizes)
        args_all = jax.tree.map(lambda *xs: np.concatenate(xs), *args)
        c_all = np.concatenate(cands)
        out = np.empty(total)
        big = self.buckets[-1]
        for lo in range(0, total, big):
            hi = min(total, lo + big)
            b = _bucket(hi - lo, self.buckets)
            idx = np.arange(lo, hi)
            idx = np.concatenate([idx, np.full(b - len(idx), hi - 1)])  # pad: repeat a row
            res = self._rows(*jax.tree.map(lambda x: jnp.asarray(x[idx]), args_all),
                             jnp.asarray(c_all[idx], self.dtype))
            out[lo:hi] = np.asarray(res)[: hi - lo]
            self.compiled.add(b)
            self.calls += 1
            self.padded += b
        self.rows += total
        return np.split(out, np.cumsum(sizes)[:-1])


_ENGINES: dict = {}


def physics_engine(problem: SearchProblem) -> PhysicsEngine:
    """The shared :class:`PhysicsEngine` of ``problem``'s physics (one per process)."""
    key = _physics_key(problem)
    if key not in _ENGINES:
        _ENGINES[key] = PhysicsEngine(problem)
    return _ENGINES[key]


class StageRows:
    """Rows of one search on one stage, with weights ``weights`` (w_E, w_G, w_D) if given
    (else the stage's): its stage as data and its cached prefix."""

    def __init__(self, problem: SearchProblem, stage: Stage,
                 weights: tuple[float, float, float] | None = None,
                 engine: PhysicsEngine | None = None):
        if stage.i_stop > problem.n_steps:
            raise ValueError(f"stage: {stage.name} needs {stage.i_stop} steps, the problem "
                             f"has {problem.n_steps}")
        self.problem, self.stage = problem, stage
        self.engine = engine or physics_engine(problem)
        self.sp = jax.tree.map(np.asarray, stage_params(stage, weights,
                                                        problem.model.mass.dtype))
        self._key: tuple | None = None
        self._carry = None

    def prepare(self, candidates: np.ndarray, column: int):
        """The row arguments ``(stage params, start step, prefix carry)`` of a request
        (all rows differ from the search's points only in ``column``)."""
        p = self.problem
        J, n = p.shape
        if candidates.ndim != 3 or candidates.shape[1:] != (J, n):
            raise ValueError(f"candidates: expected shape (B, {J}, {n}), got "
                             f"{candidates.shape}")
        col = int(column)
        s = min(p.support_start_step(col), self.stage.i_stop)
        ref = np.array(candidates[0], float)
        ref[:, col] = 0.0  # the prefix does not depend on the column
        key = (col, ref[:, :col].tobytes())
        if key != self._key:
            self._carry = jax.tree.map(np.asarray, self._prefix(ref, s))
            self._key = key
        return self.sp, np.asarray(s, np.int32), self._carry

    def _prefix(self, ref: np.ndarray, s: int):
        return self.engine.prefix(self.sp, ref, s)


def _gesture_at(problem: SearchProblem, sp: StageParams, q):
    """G of the stage's desired-angle row at ``q`` (the one-hot ``sp.row`` selects)."""
    gs = jnp.stack([gesture(problem, PHASE_ROW[r], q) for r in GESTURE_ROWS])
    return jnp.sum(jnp.where(sp.row > 0, gs, 0.0))


def _prefix_fn(problem: SearchProblem):
    """``(sp, s, base q, base qd, base failed_at, base work) -> carry`` on the base samples
    0..s."""
    dt = problem.dt

    def prefix(sp, s, base_q, base_qd, base_failed_at, base_work):
        idx = jnp.arange(base_q.shape[0])
        before = idx <= s
        bad = (base_failed_at <= (s + 0.5) * dt) | jnp.any(
            before[:, None] & (jnp.abs(base_qd) > BLOWUP_SPEED))
        d = jax.vmap(lambda q: palm_distance(problem, q))(base_q)
        d = jnp.where(before & (idx >= sp.win[0]) & (idx <= sp.win[1]), d, jnp.inf)
        j = jnp.argmin(d)
        return (base_q[s], base_qd[s], base_q[sp.i_end], base_qd[sp.i_end], d[j], base_q[j],
                bad, measured_prefix_accuracy(problem.model, base_q, base_qd, base_work, s))
    return prefix


def _row_fn(problem: SearchProblem):
    """``(sp, s, carry, points) -> exact cost`` of one row: integrate from step ``s`` to
    the stage's ``i_stop`` keeping the measurements; the cost as ``staged_costs``'s exact
    one (``-w_E E + w_G G + w_D D``, ``inf`` for a blown-up rollout)."""
    model, hold = problem.model, problem.hold
    from ..dynamics import energy

    def one(sp, s, carry, points):
        dtype = carry[0].dtype
        dt = jnp.asarray(problem.dt, dtype)
        f = vector_field(model, open_loop, problem.control_points(points), hold,
                          problem.limits)

        body = measured_step(problem, f, dt, sp.i_end, sp.win)

        i_stop = sp.i_stop.astype(s.dtype)
        out = jax.lax.fori_loop(s, i_stop, body, carry)
        _, _, q_e, qd_e, dmin, qbest, _, _ = out
        bad = measured_bad(out)
        ke, pe = energy(model, q_e, qd_e)
        E = jnp.where(sp.kinetic > 0, ke, pe)
        G = _gesture_at(problem, sp, jnp.where(sp.at_closest > 0, qbest, q_e))
        needs_d = (sp.w[2] > 0) | (sp.at_closest > 0)
        D = jnp.where(needs_d, dmin, 0.0)
        cost = -sp.w[0] * E + sp.w[1] * G + sp.w[2] * D
        if problem.grasp_margin and problem.margin_weight:  # as _objectives._combine
            cost = cost + jnp.where(sp.w[2] > 0,
                                    problem.margin_weight * margin_term(problem, D), 0.0)
        return jnp.where(bad | ~jnp.isfinite(cost), jnp.inf, cost)
    return one


# ---------------------------------------------------------------- the driver

@dataclass
class Live:
    """One search the driver advances: its label, generator and pending request."""

    label: str
    search: Generator
    request: tuple | None = None
    result: Any = None
    done: bool = False


def run_lockstep(searches: dict[str, Generator], *,
                 progress: Callable[[dict], None] | None = None) -> dict[str, Any]:
    """Advance every search generator together until each returns (module docstring).

    A generator yields ``(rows, candidates (B, J, n), column)`` and is sent the ``(B,)``
    costs (non-finite mapped to +inf). Each round answers the pending request of every
    live search, grouped by ``rows.engine`` into one ``engine.evaluate`` call per engine.
    ``progress(info)`` is called after every round with ``round``, ``live`` (labels),
    ``rows`` (rows asked for) and ``wall_s``. Returns ``{label: return value}``.
    """
    t0 = time.perf_counter()
    live = [Live(label, gen) for label, gen in searches.items()]
    for s in live:
        _advance(s, None)
    round_ = 0
    while True:
        pending = [s for s in live if not s.done]
        if not pending:
            break
        round_ += 1
        groups: dict[int, list[Live]] = {}
        engines = {}
        for s in pending:
            eng = s.request[0].engine
            groups.setdefault(id(eng), []).append(s)
            engines[id(eng)] = eng
        n_rows = 0
        for key, group in groups.items():
            replies = engines[key].evaluate([s.request for s in group])
            for s, costs in zip(group, replies, strict=True):
                c = s.request[1]
                n_rows += c.shape[0]
                costs = np.asarray(costs, float)
                if costs.shape != (c.shape[0],):
                    raise ValueError(f"evaluate: expected costs of shape ({c.shape[0]},), got "
                                     f"{costs.shape}")
                _advance(s, np.where(np.isfinite(costs), costs, np.inf))
        if progress is not None:
            progress({"round": round_, "live": [s.label for s in pending], "rows": n_rows,
                      "wall_s": time.perf_counter() - t0})
    return {s.label: s.result for s in live}


def _advance(s: Live, costs) -> None:
    try:
        s.request = next(s.search) if costs is None else s.search.send(costs)
    except StopIteration as stop:
        s.result, s.done, s.request = stop.value, True, None


def tagged(rows, search: Generator) -> Generator:
    """A :func:`~jaxbrach.search._greedy.greedy_steps` generator whose requests are tagged
    with ``rows`` (what :func:`run_lockstep` expects); returns the search's state."""
    try:
        req = next(search)
        while True:
            cand, col = req
            req = search.send((yield rows, cand, col))
    except StopIteration as stop:
        return stop.value


__all__ = ["BUCKETS", "CallRows", "PhysicsEngine", "StageRows", "physics_engine",
           "run_lockstep", "tagged"]
