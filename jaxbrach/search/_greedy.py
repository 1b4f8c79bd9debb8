"""The thesis's greedy control-point search (§5.2), generic over a cost function.

The search knows nothing about physics: it adjusts a control-point array ``x`` of shape
``(J, n)`` (J joints as rows, n control points as columns, N m) to lower a cost returned by
an evaluator with the protocol::

    evaluate(candidates: (B, J, n) float64, column: int) -> (B,) costs

Lower is better; a non-finite cost marks a failed candidate, which is never accepted.
Every candidate of one call differs from the current points only in column ``column``.

The rule (thesis §5.2, "heuristic control algorithm")
-----------------------------------------------------
One *round* visits the columns ``settings.columns = (start, stop)`` in order and, inside
each column, every joint (row) in order before moving to the next column: the thesis's
"parallel-prior" order (all DOFs at one control point, then the next point). Columns
outside the range are frozen (a PHC stage adjusts only its own phase's points).

At each (row, col) the *decision* is: with ``v = x[row, col]`` and ``s = step[row]``, try
``v + s, v + 2s, ...`` (at most ``max_moves`` = K values), accepting each while it
improves on the best cost so far and stopping at the first that does not. Only if the
very first increase is rejected is the original value restored and ``v - s, v - 2s, ...``
tried the same way. A candidate outside ``[lower[row], upper[row]]`` (torque limits)
counts as rejected and ends its direction without being evaluated. The thesis caps the
number of adjustments per point "to guarantee control efficiency"; that cap is K.

After the last column another round starts from ``(start, row 0)`` unless the round
accepted nothing (converged: the thesis's "no better solution exists") or ``max_rounds``
rounds have run. Candidate values are always computed as ``v + k * s`` from the value at
the start of the decision, so both modes below produce bit-identical points.

"Improves" is defined by :func:`improves`: a cost ``c`` improves on ``best`` iff ``c`` is
finite and ``c < best - tol * max(1, |best|)`` (``settings.tol``, default 1e-12); when
``best`` is non-finite (a failed start), any finite ``c`` improves. A relative margin of
1e-12 is far above the ~1e-16 rounding differences between a batched and a single
evaluation, so such noise cannot flip a decision unless two costs differ by about the
margin itself, and exact ties (plateaus) are always rejected.

Three modes, same decisions
---------------------------
* ``mode="sequential"``: the thesis's loop, one ``evaluate`` call per candidate (B = 1),
  stopping as early as the rule allows.
* ``mode="batched"``: one call per decision with B = 2K candidates, always: rows
  ``0..K-1`` are ``v + (k+1) s``, rows ``K..2K-1`` are ``v - (k+1) s``; out-of-bounds
  candidates are replaced by the current points and their costs ignored, so a jitted
  evaluator sees one shape. The sequential rule is then applied to the returned costs.
* ``mode="paired"``: calls of B = 2: first ``v + s`` and ``v - s`` together, then, only
  if the rule goes on in a direction, that direction's next two values. Most decisions
  (no move) take one call of 2 rollouts instead of 2K; for searches in lockstep
  (``_lockstep``), where many searches fill one batch, this is the mode that wastes
  least work.

The initial cost is one call on ``x0``: B = 1 in sequential mode; in batched (paired)
mode a batch of 2K (2) copies of ``x0`` (the same shape as every later call; the first
cost is used).

Every mode is a generator of evaluation requests (:func:`greedy_steps`): it yields the
candidates it needs and is sent their costs. :func:`greedy_search` drives it with one
evaluator; ``_lockstep.run_lockstep`` drives many searches together, answering all their
requests of a round in one batched call.

Counting rollouts
-----------------
``rollouts`` counts candidates actually evaluated (batched: 2K per call, paired: 2,
padding included). ``rollouts_needed`` counts what the sequential rule evaluates (the initial
point counts 1); in sequential mode the two agree. ``history`` holds
``(rollouts_needed, cost)``, starting with the initial point and then one entry after
every decision, so the objective-vs-rollouts curve is the same in both modes and
comparable to the thesis's one-at-a-time loop.
"""

from __future__ import annotations

import copy
import json
import math
import operator
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

STATE_FORMAT = "jaxbrach-greedy-state"
STATE_VERSION = 1
MODES = ("sequential", "batched", "paired")

_STATE_KEYS = {"format", "version", "points", "cost", "round", "position",
               "accepted_in_round", "decisions", "rollouts", "rollouts_needed", "history",
               "accepted", "done", "interrupted", "wall_time_s", "settings"}


class Evaluate(Protocol):
    """Cost of each candidate: ``(B, J, n)`` float64 control points -> ``(B,)`` costs."""

    def __call__(self, candidates: np.ndarray, column: int) -> np.ndarray: ...


def improves(cost: float, best: float, tol: float = 1e-12) -> bool:
    """True iff ``cost`` is finite and ``cost < best - tol * max(1, |best|)``.

    A non-finite ``best`` (failed start) is improved on by any finite ``cost``.
    """
    if not math.isfinite(cost):
        return False
    if not math.isfinite(best):
        return True
    return cost < best - tol * max(1.0, abs(best))


def _vector(name: str, value) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a list of numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.size == 0 or np.isnan(arr).any():
        raise ValueError(f"{name}: expected a non-empty 1-D list of numbers, got {value!r}")
    return tuple(float(x) for x in arr)


def _integer(name: str, value, lo: int) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected an integer >= {lo}, got {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        raise ValueError(f"{name}: expected an integer >= {lo}, got {value!r}") from None
    if v < lo:
        raise ValueError(f"{name}: expected an integer >= {lo}, got {v}")
    return v


def _enc_float(x: float) -> float | str:
    """JSON-safe float: infinities as "inf"/"-inf" (NaN never reaches here)."""
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _dec_float(x) -> float:
    return float(x) if isinstance(x, str) else x


@dataclass(frozen=True, kw_only=True)
class GreedySettings:
    """Parameters of the §5.2 search (joints in row order).

    step: (J,) adjustment per move, N m, > 0. lower, upper: (J,) torque limits, N m, with
    lower < upper (infinite allowed). columns: (start, stop), the control points adjusted
    (``0 <= start < stop <= n``). max_moves: K >= 1, moves per direction per decision.
    max_rounds: >= 1. tol: relative improvement margin of :func:`improves`, >= 0.
    """

    step: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    columns: tuple[int, int]
    max_moves: int
    max_rounds: int
    tol: float = 1e-12

    def __post_init__(self):
        step = _vector("step", self.step)
        if not all(math.isfinite(s) and s > 0 for s in step):
            raise ValueError(f"step: expected positive finite numbers (N m), got {step}")
        lower, upper = _vector("lower", self.lower), _vector("upper", self.upper)
        for name, v in (("lower", lower), ("upper", upper)):
            if len(v) != len(step):
                raise ValueError(f"{name}: expected {len(step)} values (one per joint, like "
                                 f"step), got {len(v)}")
        if not all(lo < hi for lo, hi in zip(lower, upper, strict=True)):
            raise ValueError(f"lower: expected lower < upper for every joint, got "
                             f"lower={lower}, upper={upper}")
        try:
            start, stop = self.columns
        except (TypeError, ValueError):
            raise ValueError(f"columns: expected a pair (start, stop), got "
                             f"{self.columns!r}") from None
        start = _integer("columns", start, 0)
        stop = _integer("columns", stop, 0)
        if not start < stop:
            raise ValueError(f"columns: expected 0 <= start < stop, got ({start}, {stop})")
        tol = self.tol
        if isinstance(tol, bool) or not isinstance(tol, int | float) or not (
                math.isfinite(tol) and tol >= 0):
            raise ValueError(f"tol: expected a finite number >= 0, got {tol!r}")
        for name, v in (("step", step), ("lower", lower), ("upper", upper),
                        ("columns", (start, stop)), ("tol", float(tol)),
                        ("max_moves", _integer("max_moves", self.max_moves, 1)),
                        ("max_rounds", _integer("max_rounds", self.max_rounds, 1))):
            object.__setattr__(self, name, v)

    @property
    def joints(self) -> int:
        """J, the number of rows."""
        return len(self.step)

    def to_json(self) -> dict:
        """Plain JSON dict (infinite bounds as "inf"/"-inf")."""
        return {"step": list(self.step), "lower": [_enc_float(x) for x in self.lower],
                "upper": [_enc_float(x) for x in self.upper], "columns": list(self.columns),
                "max_moves": self.max_moves, "max_rounds": self.max_rounds, "tol": self.tol}

    @classmethod
    def from_json(cls, d: dict) -> GreedySettings:
        if not isinstance(d, dict):
            raise ValueError(f"settings: expected an object, got {d!r}")
        unknown = set(d) - {"step", "lower", "upper", "columns", "max_moves", "max_rounds",
                            "tol"}
        if unknown:
            raise ValueError(f"settings: unknown fields {sorted(unknown)}")
        try:
            return cls(step=d["step"], lower=[_dec_float(x) for x in d["lower"]],
                       upper=[_dec_float(x) for x in d["upper"]], columns=d["columns"],
                       max_moves=d["max_moves"], max_rounds=d["max_rounds"],
                       tol=d.get("tol", 1e-12))
        except KeyError as exc:
            raise ValueError(f"settings: missing field {exc.args[0]!r}") from None
        except TypeError as exc:
            raise ValueError(f"settings: malformed ({exc})") from None


@dataclass
class SearchState:
    """Progress and result of :func:`greedy_search` (JSON: :func:`state_to_json`).

    points: (J, n) current best control points, N m. cost: their cost (inf = failed).
    round: current round, from 1 (when done, the number of rounds run). position:
    (col, row) of the next decision ((stop, 0) when done). accepted_in_round: decisions
    that moved a point in the current round. decisions: decisions made. rollouts /
    rollouts_needed: candidates evaluated / needed by the sequential rule (module doc).
    history: (rollouts_needed, cost) initially and after each decision. accepted:
    (round, col, row, steps) per moving decision, ``steps`` signed, in units of step[row].
    done: the search finished; interrupted: stopped by ``should_stop``. wall_time_s: total
    over resumed runs. settings: :meth:`GreedySettings.to_json` of the run.
    """

    points: np.ndarray
    cost: float
    round: int = 1
    position: tuple[int, int] = (0, 0)
    accepted_in_round: int = 0
    decisions: int = 0
    rollouts: int = 0
    rollouts_needed: int = 0
    history: list[tuple[int, float]] = field(default_factory=list)
    accepted: list[tuple[int, int, int, int]] = field(default_factory=list)
    done: bool = False
    interrupted: bool = False
    wall_time_s: float = 0.0
    settings: dict | None = None

    @property
    def converged(self) -> bool:
        """Done because a full round accepted nothing (not because of max_rounds)."""
        return self.done and self.accepted_in_round == 0


# ---------------------------------------------------------------------------- JSON


def state_to_json(state: SearchState) -> dict:
    """Strict-JSON dict of ``state`` (a failed, non-finite cost is written as null)."""

    def cost(c: float):
        return float(c) if math.isfinite(c) else None

    return {"format": STATE_FORMAT, "version": STATE_VERSION,
            "points": np.asarray(state.points, dtype=float).tolist(), "cost": cost(state.cost),
            "round": int(state.round), "position": [int(p) for p in state.position],
            "accepted_in_round": int(state.accepted_in_round),
            "decisions": int(state.decisions), "rollouts": int(state.rollouts),
            "rollouts_needed": int(state.rollouts_needed),
            "history": [[int(r), cost(c)] for r, c in state.history],
            "accepted": [[int(v) for v in a] for a in state.accepted],
            "done": bool(state.done), "interrupted": bool(state.interrupted),
            "wall_time_s": float(state.wall_time_s), "settings": state.settings}


def state_from_json(d: dict, source: str = "greedy search state", prefix: str = ""
                    ) -> SearchState:
    """Inverse of :func:`state_to_json`; a malformed dict raises
    :class:`~jaxbrach.ConfigError` (a ValueError) naming ``source`` and the field (under
    ``prefix``, e.g. ``"state"`` inside a checkpoint)."""
    from .._errors import ConfigError
    from .._toml import Table

    if not isinstance(d, dict):
        raise ConfigError(source, prefix or "<file>", "a JSON object (a greedy search state)",
                          type(d).__name__)
    t = Table(d, source, prefix)
    if d.get("format") != STATE_FORMAT:
        raise t.error("format", f'"{STATE_FORMAT}"', d.get("format"))
    if d.get("version") != STATE_VERSION:
        raise t.error("version", str(STATE_VERSION), d.get("version"))
    t.check_keys(_STATE_KEYS)
    missing = sorted(_STATE_KEYS - set(d))
    if missing:
        raise t.error(missing[0], "this field to be present", "nothing (missing)")

    def is_int(x) -> bool:
        return isinstance(x, int) and not isinstance(x, bool)

    def cost(key: str, v) -> float:
        if v is None:
            return math.inf
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise t.error(key, "a finite number or null (failed)", v)
        return float(v)

    rows = d["points"]
    if not (isinstance(rows, list) and rows and all(isinstance(r, list) and r for r in rows)
            and len({len(r) for r in rows}) == 1
            and all(isinstance(x, int | float) and not isinstance(x, bool)
                    and math.isfinite(x) for r in rows for x in r)):
        raise t.error("points", "a non-empty (J, n) list of lists of finite numbers")
    position = d["position"]
    if not (isinstance(position, list) and len(position) == 2 and all(map(is_int, position))):
        raise t.error("position", "[col, row] (two integers)", position)
    history = d["history"]
    if not (isinstance(history, list) and all(
            isinstance(h, list) and len(h) == 2 and is_int(h[0]) for h in history)):
        raise t.error("history", "a list of [rollouts, cost] pairs")
    accepted = d["accepted"]
    if not (isinstance(accepted, list) and all(
            isinstance(a, list) and len(a) == 4 and all(map(is_int, a)) for a in accepted)):
        raise t.error("accepted", "a list of [round, col, row, steps] integer lists")
    settings = d["settings"]
    if settings is not None:
        try:
            settings = GreedySettings.from_json(settings).to_json()
        except ValueError as exc:
            raise t.error("settings", f"valid search settings ({exc})") from None
    return SearchState(
        points=np.asarray(rows, dtype=float), cost=cost("cost", d["cost"]),
        round=t.integer("round", lo=1), position=(position[0], position[1]),
        accepted_in_round=t.integer("accepted_in_round", lo=0),
        decisions=t.integer("decisions", lo=0), rollouts=t.integer("rollouts", lo=0),
        rollouts_needed=t.integer("rollouts_needed", lo=0),
        history=[(h[0], cost("history", h[1])) for h in history],
        accepted=[tuple(a) for a in accepted],
        done=t.boolean("done"), interrupted=t.boolean("interrupted"),
        wall_time_s=t.number("wall_time_s", nonneg=True), settings=settings)


def save_search_state(path: str | Path, state: SearchState) -> None:
    """Write ``state`` as strict JSON to ``path`` atomically (temporary file + rename)."""
    from ..io import atomic_write_text

    d = state_to_json(state)
    body = ",\n".join(f"  {json.dumps(k)}: {json.dumps(v, allow_nan=False)}"
                      for k, v in d.items())
    atomic_write_text(path, "{\n" + body + "\n}\n")


def load_search_state(path: str | Path) -> SearchState:
    """Read a file written by :func:`save_search_state`; errors name the file and field."""
    from .._toml import read_json

    t = read_json(path, "greedy search state file")
    return state_from_json(t.data, source=str(path))


# ---------------------------------------------------------------------------- search


def _clean(costs, n: int) -> np.ndarray:
    """Check a reply's shape, map every non-finite cost to +inf."""
    out = np.asarray(costs, dtype=float)
    if out.shape != (n,):
        raise ValueError(f"evaluate: expected costs of shape ({n},), got {out.shape}")
    return np.where(np.isfinite(out), out, np.inf)


def _walk(values: np.ndarray, ok: np.ndarray, cost_at, best: float, tol: float):
    """One direction of a decision (a generator; ``cost_at(k)`` is one too):
    returns (moves accepted, best cost, candidates evaluated)."""
    taken = evaluated = 0
    for k in range(len(values)):
        if not ok[k]:
            break
        c = yield from cost_at(k)
        evaluated += 1
        if not improves(c, best, tol):
            break
        best, taken = c, k + 1
    return taken, best, evaluated


def _decide(points: np.ndarray, cost: float, row: int, col: int, s: GreedySettings,
            mode: str):
    """One (row, col) decision as a generator of requests ``(candidates, col)``; returns
    (signed steps, new value, new cost, needed, evaluated)."""
    v0, step, k_max = float(points[row, col]), s.step[row], s.max_moves
    ks = np.arange(1, k_max + 1, dtype=float)
    up, down = v0 + ks * step, v0 - ks * step
    lo, hi = s.lower[row], s.upper[row]
    up_ok, down_ok = (up >= lo) & (up <= hi), (down >= lo) & (down <= hi)
    calls = [0]
    if mode == "batched":
        cand = np.repeat(points[None], 2 * k_max, axis=0)
        cand[:k_max, row, col] = np.where(up_ok, up, v0)
        cand[k_max:, row, col] = np.where(down_ok, down, v0)
        costs = _clean((yield cand, col), 2 * k_max)
        calls[0] = 2 * k_max

        def up_cost(k):
            return float(costs[k])
            yield  # a generator that asks for nothing

        def down_cost(k):
            return float(costs[k_max + k])
            yield
    elif mode == "paired":
        known: dict[tuple[int, int], float] = {}
        vals = (up, down)
        oks = (up_ok, down_ok)

        def ask(pairs):
            cand = np.repeat(points[None], 2, axis=0)
            for i, (d, k) in enumerate(pairs):
                cand[i, row, col] = vals[d][k] if oks[d][k] else v0
            costs = _clean((yield cand, col), 2)
            calls[0] += 2
            for i, pair in enumerate(pairs):
                known.setdefault(pair, float(costs[i]))

        def lookup(d, k):
            if (d, k) not in known:
                if not known:  # the first request: one step each way
                    yield from ask([(0, 0), (1, 0)])
                else:  # further along one direction: this step and the next
                    yield from ask([(d, k), (d, min(k + 1, k_max - 1))])
            return known[(d, k)]

        def up_cost(k):
            return (yield from lookup(0, k))

        def down_cost(k):
            return (yield from lookup(1, k))
    else:
        def one(value: float):
            cand = points[None].copy()
            cand[0, row, col] = value
            calls[0] += 1
            return float(_clean((yield cand, col), 1)[0])

        def up_cost(k):
            return (yield from one(up[k]))

        def down_cost(k):
            return (yield from one(down[k]))
    taken, best, needed = yield from _walk(up, up_ok, up_cost, cost, s.tol)
    if taken:
        steps, value = taken, up[taken - 1]
    else:
        taken, best, more = yield from _walk(down, down_ok, down_cost, cost, s.tol)
        needed += more
        steps, value = -taken, (down[taken - 1] if taken else v0)
    return steps, float(value), float(best), needed, calls[0]


def _check_resume(state: SearchState, x0: np.ndarray, s: GreedySettings) -> SearchState:
    st = copy.deepcopy(state)
    st.points = np.array(st.points, dtype=float)
    if st.settings is not None and st.settings != s.to_json():
        saved = st.settings
        diff = sorted(k for k in set(saved) | set(s.to_json()) if saved.get(k) !=
                      s.to_json().get(k))
        raise ValueError(f"state: saved with different settings (fields {diff})")
    if st.points.shape != x0.shape:
        raise ValueError(f"state: points have shape {st.points.shape}, x0 has {x0.shape}")
    start, stop = s.columns
    frozen = np.ones(x0.shape[1], bool)
    frozen[start:stop] = False
    if not np.array_equal(st.points[:, frozen], x0[:, frozen]):
        raise ValueError("state: frozen columns (outside settings.columns) differ from x0")
    col, row = st.position
    if not st.done and not (start <= col < stop and 0 <= row < s.joints):
        raise ValueError(f"state: position (col, row) = {st.position} is outside columns "
                         f"{s.columns} x rows [0, {s.joints})")
    st.position = (int(col), int(row))
    st.interrupted = False
    return st


def _checked_start(x0, settings: GreedySettings, mode: str) -> np.ndarray:
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    if not isinstance(settings, GreedySettings):
        raise ValueError(f"settings: expected GreedySettings, got {type(settings).__name__}")
    x0 = np.array(x0, dtype=float)
    s = settings
    if x0.ndim != 2 or x0.shape[0] != s.joints or not np.isfinite(x0).all():
        raise ValueError(f"x0: expected finite control points of shape (J={s.joints}, n), got "
                         f"shape {x0.shape}")
    start, stop = s.columns
    if stop > x0.shape[1]:
        raise ValueError(f"columns: expected stop <= n = {x0.shape[1]} control points, got "
                         f"{s.columns}")
    lo, hi = np.asarray(s.lower)[:, None], np.asarray(s.upper)[:, None]
    adjusted = x0[:, start:stop]
    if ((adjusted < lo) | (adjusted > hi)).any():
        raise ValueError("x0: the adjusted columns must lie within [lower, upper]")
    return x0


#: what a search generator yields: ``(candidates (B, J, n), column)``; it is sent back
#: the ``(B,)`` costs of the candidates.
Request = tuple[np.ndarray, int]


def greedy_steps(x0, settings: GreedySettings, *, mode: str = "batched",
                 state: SearchState | None = None,
                 checkpoint: Callable[[SearchState], None] | None = None,
                 should_stop: Callable[[], bool] | None = None,
                 progress: Callable[[SearchState, dict], None] | None = None
                 ) -> Generator[Request, np.ndarray, SearchState]:
    """The §5.2 search as a generator: it yields every evaluation it needs as a request
    ``(candidates (B, J, n), column)``, is sent back the ``(B,)`` costs, and returns the
    final :class:`SearchState` (``StopIteration.value``). Arguments as
    :func:`greedy_search`, which is this generator driven by one evaluator; a lockstep
    driver (``_lockstep``) advances many of them together, answering all their requests
    in one batched call, so each search's decisions are those it makes alone.
    Arguments are checked when the generator is created (a ValueError)."""
    x0 = _checked_start(x0, settings, mode)
    if state is not None:
        state = _check_resume(state, x0, settings)
    return _steps(x0, settings, mode, state, checkpoint, should_stop, progress)


def _steps(x0, s: GreedySettings, mode: str, state, checkpoint, should_stop, progress):
    start, stop = s.columns
    t0 = time.perf_counter()
    if state is None:
        st = SearchState(points=x0, cost=math.inf, position=(start, 0),
                         settings=s.to_json())
        k2 = {"batched": 2 * s.max_moves, "paired": 2, "sequential": 1}[mode]
        st.cost = float(_clean((yield np.repeat(x0[None], k2, axis=0), start), k2)[0])
        st.rollouts, st.rollouts_needed = k2, 1
        st.history.append((1, st.cost))
    else:
        st = state
    wall0 = st.wall_time_s

    while not st.done:
        col, row = st.position
        steps, value, best, needed, actual = yield from _decide(st.points, st.cost, row, col,
                                                                s, mode)
        info = {"round": st.round, "col": col, "row": row, "steps": steps,
                "evaluated": needed}
        st.decisions += 1
        st.rollouts += actual
        st.rollouts_needed += needed
        if steps:
            st.points[row, col] = value
            st.cost = best
            st.accepted_in_round += 1
            st.accepted.append((st.round, col, row, steps))
        st.history.append((st.rollouts_needed, st.cost))
        row += 1
        if row == s.joints:
            col, row = col + 1, 0
        if col == stop:
            if st.accepted_in_round == 0 or st.round >= s.max_rounds:
                st.done = True
            else:
                st.round, st.accepted_in_round, col = st.round + 1, 0, start
        st.position = (col, row)
        st.wall_time_s = wall0 + time.perf_counter() - t0
        if should_stop is not None and not st.done and should_stop():
            st.interrupted = True
        if progress is not None:
            progress(st, info)
        if checkpoint is not None:
            checkpoint(st)
        if st.interrupted:
            break
    return st


def drive(search: Generator[Request, np.ndarray, Any], evaluate: Evaluate):
    """Run one search generator to its end, answering each request with
    ``evaluate(candidates, column)``; returns the generator's return value."""
    try:
        request = next(search)
        while True:
            cand, col = request
            request = search.send(_clean(evaluate(cand, col), cand.shape[0]))
    except StopIteration as stop:
        return stop.value


def greedy_search(evaluate: Evaluate, x0, settings: GreedySettings, *,
                  mode: str = "batched", state: SearchState | None = None,
                  checkpoint: Callable[[SearchState], None] | None = None,
                  should_stop: Callable[[], bool] | None = None,
                  progress: Callable[[SearchState, dict], None] | None = None) -> SearchState:
    """Run the §5.2 greedy search from ``x0`` ((J, n) control points, N m).

    ``state`` resumes a saved run (same settings and x0); the result is identical to an
    uninterrupted run (except wall time). After every decision: ``should_stop()`` is
    checked (True: return with ``interrupted=True``, resumable), then
    ``progress(state, info)`` and ``checkpoint(state)`` are called with the live state,
    updated in place (serialise it, don't keep it). ``info`` holds the decision's
    ``round``, ``col``, ``row``, ``steps`` (signed moves) and ``evaluated`` (sequential
    count). See the module docstring for the rule, the modes and rollout counting.
    (:func:`greedy_steps` driven by ``evaluate``.)
    """
    return drive(greedy_steps(x0, settings, mode=mode, state=state, checkpoint=checkpoint,
                              should_stop=should_stop, progress=progress), evaluate)


# ---------------------------------------------------------------------------- helpers


class _Throttled:
    def __init__(self, save: Callable[[SearchState], None], every_s: float, clock):
        self.save, self.every_s, self.clock = save, every_s, clock
        self.last = clock()
        self.writes = 0

    def __call__(self, state: SearchState) -> None:
        now = self.clock()
        if state.done or state.interrupted or now - self.last >= self.every_s:
            self.save(state)
            self.last, self.writes = now, self.writes + 1


def checkpoint_every(target: str | Path | Callable[[SearchState], None],
                     every_s: float = 30.0, *, clock: Callable[[], float] = time.monotonic
                     ) -> Callable[[SearchState], None]:
    """A ``checkpoint`` callback that saves at most every ``every_s`` seconds, and always
    when the state is done or interrupted. ``target``: a file path (saved with
    :func:`save_search_state`) or a callable taking the state."""
    if not (isinstance(every_s, int | float) and every_s >= 0):
        raise ValueError(f"every_s: expected a number >= 0 (s), got {every_s!r}")
    if callable(target):
        return _Throttled(target, float(every_s), clock)
    path = Path(target)
    return _Throttled(lambda st: save_search_state(path, st), float(every_s), clock)


