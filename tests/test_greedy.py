"""The §5.2 greedy control-point search on numpy objectives (no physics)."""

import json
import math
import os
import signal

import numpy as np
import pytest

from jaxbrach.search._greedy import (
    GreedySettings,
    SearchState,
    checkpoint_every,
    greedy_search,
    improves,
    load_search_state,
    save_search_state,
    state_from_json,
    state_to_json,
)

MODES = ["sequential", "batched", "paired"]


def settings(J=3, n=5, **kw):
    base = dict(step=[0.25] * J, lower=[-3.0] * J, upper=[3.0] * J, columns=(0, n),
                max_moves=3, max_rounds=50)
    base.update(kw)
    return GreedySettings(**base)


def quadratic(target):
    target = np.asarray(target, float)
    return lambda c, column: np.sum((c - target) ** 2, axis=(1, 2))


def coupled(seed, J=3, n=5):
    """Non-convex and coupled: sines of every entry plus a random quadratic cross term."""
    rng = np.random.default_rng(seed)
    a, ph = rng.uniform(0.5, 3.0, (J, n)), rng.uniform(0, 2 * np.pi, (J, n))
    W = rng.normal(size=(J * n, J * n)) * 0.1
    W = W + W.T

    def f(c, column):
        x = c.reshape(len(c), -1)
        return (np.sum(np.sin(a * c + ph), axis=(1, 2)) + 0.5 * np.einsum("bi,ij,bj->b", x, W, x)
                + 0.05 * np.sum(c**2, axis=(1, 2)))

    return f


def plateaus(seed, J=3, n=5):
    """Piecewise-constant (exact ties) plus batch-size-dependent noise of ~1e-14: the
    improvement margin must keep the two modes' decisions identical."""
    f = coupled(seed, J, n)

    def g(c, column):
        noise = 1e-14 * np.cos(np.arange(len(c)) * 2.1 + len(c))
        return np.floor(f(c, column) * 4) / 4 + noise

    return g


class Checked:
    """Wraps an objective and asserts the evaluator protocol on every call."""

    def __init__(self, f, x0, s, mode):
        self.f, self.current, self.s, self.mode = f, np.array(x0, float), s, mode
        self.calls = self.evaluated = 0

    def __call__(self, cand, column):
        K, (start, stop) = self.s.max_moves, self.s.columns
        assert cand.dtype == np.float64 and cand.shape[1:] == self.current.shape
        assert len(cand) == {"batched": 2 * K, "paired": 2, "sequential": 1}[self.mode]
        assert start <= column < stop
        diff = cand != self.current[None]
        others = np.arange(self.current.shape[1]) != column
        assert not diff[:, :, others].any()
        assert diff.reshape(len(cand), -1).sum(axis=1).max() <= 1
        inner = cand[:, :, start:stop]
        assert (inner >= np.asarray(self.s.lower)[:, None]).all()
        assert (inner <= np.asarray(self.s.upper)[:, None]).all()
        self.calls += 1
        self.evaluated += len(cand)
        return self.f(cand, column)

    def checkpoint(self, st):
        self.current = st.points.copy()


def run(f, x0, s, mode, **kw):
    ev = Checked(f, x0, s, mode)
    st = greedy_search(ev, x0, s, mode=mode, checkpoint=ev.checkpoint, **kw)
    assert st.rollouts == ev.evaluated
    return st


@pytest.mark.parametrize("mode", MODES)
def test_hand_derived_quadratic(mode):
    # step = (1, 0.5), K = 2, x0 = 0, cost = sum((x - target)^2); targets in steps:
    #   row 0: [ 3, 0, -1]      row 1: [-2, 1, 0]
    # Evaluations per decision (sequential rule), order (col, row) = (0,0) (0,1) (1,0) ...:
    #   d = +3: +1 ok, +2 ok, K reached                -> 2 evals, moves +2 (1 left)
    #   d = -2: +1 rejected, -1 ok, -2 ok              -> 3 evals, moves -2
    #   d =  0: +1 rejected, -1 rejected               -> 2 evals
    #   d = +1: +1 ok, +2 rejected                     -> 2 evals, moves +1
    #   d = -1: +1 rejected, -1 ok, -2 rejected        -> 3 evals, moves -1
    #   d =  0:                                        -> 2 evals
    # round 1: 2+3+2+2+3+2 = 14 evals, 4 moves; round 2: (0,0) has d = +1 -> 2 evals and
    # one move, the other five d = 0 -> 10: 12 evals; round 3: 6 x 2 = 12 evals, no move,
    # converged. Total 1 (x0) + 14 + 12 + 12 = 39; 3 rounds x 6 = 18 decisions.
    step = np.array([1.0, 0.5])
    target = np.array([[3, 0, -1], [-2, 1, 0]]) * step[:, None]
    s = GreedySettings(step=step, lower=[-10, -10], upper=[10, 10], columns=(0, 3),
                       max_moves=2, max_rounds=10)
    st = run(quadratic(target), np.zeros((2, 3)), s, mode)
    assert np.array_equal(st.points, target)
    assert st.cost == 0.0 and st.done and st.converged and not st.interrupted
    assert (st.round, st.decisions, st.rollouts_needed) == (3, 18, 39)
    # paired: 2 per call; a decision that moves asks again (2 more) per further step
    assert st.rollouts == {"sequential": 39, "batched": 2 * 2 * 19, "paired": 48}[mode]
    assert st.accepted == [(1, 0, 0, 2), (1, 0, 1, -2), (1, 1, 1, 1), (1, 2, 0, -1),
                           (2, 0, 0, 1)]
    assert [r for r, _ in st.history] == [1, 3, 6, 8, 10, 13, 15] + list(range(17, 41, 2))
    assert st.history[0] == (1, float(np.sum(target**2)))
    # max_rounds = 2 stops after round 2 (which still moved a point): done, not converged.
    st2 = run(quadratic(target), np.zeros((2, 3)), GreedySettings(
        step=step, lower=[-10, -10], upper=[10, 10], columns=(0, 3), max_moves=2,
        max_rounds=2), mode)
    assert np.array_equal(st2.points, target) and st2.done and not st2.converged
    assert (st2.round, st2.decisions, st2.rollouts_needed) == (2, 12, 27)


@pytest.mark.parametrize("objective", [coupled, plateaus])
@pytest.mark.parametrize("columns", [(0, 5), (1, 4), (4, 5)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_equals_sequential(objective, columns, seed):
    s = settings(columns=columns)
    x0 = np.random.default_rng(100 + seed).uniform(-1, 1, (3, 5)).round(1)
    f = objective(seed)
    seq, bat = run(f, x0, s, "sequential"), run(f, x0, s, "batched")
    pair = run(f, x0, s, "paired")
    assert np.array_equal(seq.points, pair.points) and seq.accepted == pair.accepted
    assert seq.rollouts_needed == pair.rollouts_needed
    assert seq.rollouts_needed <= pair.rollouts < bat.rollouts
    assert np.array_equal(seq.points, bat.points)
    assert seq.accepted == bat.accepted and len(seq.accepted) >= columns[1] - columns[0]
    assert (seq.round, seq.decisions, seq.rollouts_needed) == (
        bat.round, bat.decisions, bat.rollouts_needed)
    assert [r for r, _ in seq.history] == [r for r, _ in bat.history]
    np.testing.assert_allclose([c for _, c in seq.history], [c for _, c in bat.history],
                               rtol=1e-12, atol=1e-12)
    assert seq.rollouts == seq.rollouts_needed
    assert bat.rollouts == 2 * s.max_moves * (bat.decisions + 1)
    costs = [c for _, c in seq.history]
    assert all(b <= a for a, b in zip(costs, costs[1:]))
    frozen = np.ones(5, bool)
    frozen[columns[0]:columns[1]] = False
    assert np.array_equal(seq.points[:, frozen], x0[:, frozen])


@pytest.mark.parametrize("mode", MODES)
def test_bounds_and_failed_candidates(mode):
    # Pulled far outside the limits: ends on the last grid point inside them.
    s = GreedySettings(step=[0.5, 0.5], lower=[-1.3, -1.3], upper=[2.1, 2.1], columns=(0, 2),
                       max_moves=3, max_rounds=20)
    st = run(quadratic([[100, 100], [-100, -100]]), np.zeros((2, 2)), s, mode)
    assert np.array_equal(st.points, [[2.0, 2.0], [-1.0, -1.0]]) and st.converged
    # NaN or -inf beyond 1.2 counts as failure, however attractive.
    for bad in (np.nan, -np.inf):
        def f(c, column, bad=bad):
            cost = np.sum((c - 5.0) ** 2, axis=(1, 2))
            return np.where((c > 1.2).any(axis=(1, 2)), bad, cost)

        st = run(f, np.zeros((2, 2)), s, mode)
        assert np.array_equal(st.points, np.full((2, 2), 1.0)) and math.isfinite(st.cost)
    # A failed start: any finite neighbour is an improvement.
    def g(c, column):
        return np.where(c[:, 0, 0] < 0.25, np.nan, np.sum((c - 1.0) ** 2, axis=(1, 2)))

    st = run(g, np.zeros((2, 2)), s, mode)
    assert math.isinf(st.history[0][1]) and np.array_equal(st.points, np.ones((2, 2)))


def test_zero_margin_would_flip_decisions():
    # The plateau noise is what the margin is for: with tol = 0 the modes part ways.
    x0 = np.random.default_rng(100).uniform(-1, 1, (3, 5)).round(1)
    s = settings(tol=0.0)
    seq, bat = (greedy_search(plateaus(0), x0, s, mode=m) for m in ("sequential", "batched"))
    assert not np.array_equal(seq.points, bat.points)


def test_improves_margin():
    assert improves(1.0 - 1e-9, 1.0) and not improves(1.0 - 1e-13, 1.0)
    assert not improves(1.0, 1.0) and not improves(math.nan, 1.0)
    assert improves(5.0, math.inf) and not improves(math.inf, math.inf)
    assert not improves(1e6 * (1 - 1e-13), 1e6) and improves(-1e-11, 0.0)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stop_after", [1, 7, 15, 16])
def test_resume_identical(tmp_path, mode, stop_after):
    s, f = settings(), coupled(3)
    x0 = np.random.default_rng(7).uniform(-1, 1, (3, 5))
    ref = greedy_search(f, x0, s, mode=mode)
    path, st, pieces = tmp_path / "state.json", None, 0
    while st is None or not st.done:
        calls = [0]

        def should_stop(calls=calls):
            calls[0] += 1
            return calls[0] >= stop_after  # 15 = one full round (3 joints x 5 points)

        st = greedy_search(f, x0, s, mode=mode, state=st, should_stop=should_stop)
        assert st.interrupted != st.done
        save_search_state(path, st)
        st = load_search_state(path)
        pieces += 1
    assert pieces > 1 and not st.interrupted
    assert np.array_equal(st.points, ref.points) and st.cost == ref.cost
    assert st.history == ref.history and st.accepted == ref.accepted
    assert (st.rollouts, st.rollouts_needed, st.decisions, st.round) == (
        ref.rollouts, ref.rollouts_needed, ref.decisions, ref.round)
    # Resuming a finished state does nothing.
    again = greedy_search(f, x0, s, mode=mode, state=st)
    assert again.decisions == st.decisions and again is not st


def test_state_json_roundtrip_and_errors(tmp_path):
    s = settings(lower=[-math.inf] * 3, upper=[2.0, math.inf, 3.0])
    st = SearchState(points=np.zeros((3, 5)), cost=math.inf, history=[(1, math.inf)],
                     settings=s.to_json())
    d = json.loads(json.dumps(state_to_json(st), allow_nan=False))
    back = state_from_json(d)
    assert math.isinf(back.cost) and back.settings == s.to_json()
    assert GreedySettings.from_json(back.settings) == s
    save_search_state(tmp_path / "s.json", st)
    assert load_search_state(tmp_path / "s.json").history == [(1, math.inf)]
    for key, value in [("format", "other"), ("version", 2), ("points", [[1], [1, 2]]),
                       ("round", 0), ("history", [[1]]), ("extra", 1),
                       ("settings", {"step": [0.0]})]:
        with pytest.raises(ValueError, match=key):
            state_from_json({**d, key: value})
    del d["cost"]
    with pytest.raises(ValueError, match="cost"):
        state_from_json(d)
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="bad.json"):
        load_search_state(tmp_path / "bad.json")


@pytest.mark.parametrize("field, value", [
    ("step", [0.25, 0.0, 0.25]), ("step", [0.25, -1, 0.25]), ("step", "abc"),
    ("lower", [3.0, -3.0, -3.0]), ("lower", [-3.0]), ("upper", [3.0, 3.0]),
    ("columns", (3, 3)), ("columns", (-1, 2)), ("columns", (0,)), ("max_moves", 0),
    ("max_moves", 1.5), ("max_rounds", 0), ("tol", -1e-12)])
def test_bad_settings(field, value):
    with pytest.raises(ValueError, match=f"^{field}:"):
        settings(**{field: value})


def test_bad_arguments():
    f, x0 = coupled(0), np.zeros((3, 5))
    with pytest.raises(ValueError, match="^columns:"):
        greedy_search(f, x0, settings(columns=(0, 6)))
    with pytest.raises(ValueError, match="^mode:"):
        greedy_search(f, x0, settings(), mode="parallel")
    with pytest.raises(ValueError, match="^x0:"):
        greedy_search(f, np.zeros((2, 5)), settings())
    with pytest.raises(ValueError, match="^x0:"):
        greedy_search(f, np.full((3, 5), 4.0), settings())
    with pytest.raises(ValueError, match="^evaluate:"):
        greedy_search(lambda c, col: np.zeros(2), x0, settings(), mode="sequential")
    st = greedy_search(f, x0, settings(), should_stop=lambda: True)
    with pytest.raises(ValueError, match="different settings.*max_moves"):
        greedy_search(f, x0, settings(max_moves=2), state=st)
    st = greedy_search(f, x0, settings(columns=(1, 5)), should_stop=lambda: True)
    with pytest.raises(ValueError, match="frozen columns"):
        greedy_search(f, x0 + 0.5, settings(columns=(1, 5)), state=st)


def test_checkpoint_every_throttles(tmp_path):
    now, saved = [0.0], []
    cp = checkpoint_every(lambda st: saved.append(st.decisions), 10.0, clock=lambda: now[0])
    st = SearchState(points=np.zeros((1, 1)), cost=0.0)
    for t in range(25):
        now[0], st.decisions = float(t), t
        cp(st)
    st.done = True
    cp(st)
    assert saved == [10, 20, 24]
    path = tmp_path / "cp.json"
    greedy_search(coupled(0), np.zeros((3, 5)), settings(), checkpoint=checkpoint_every(path))
    assert load_search_state(path).done


def test_stop_on_signals_restores_handlers():
    from jaxbrach._interrupt import stop_on_signals

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    with stop_on_signals() as flag:
        assert not flag()
        os.kill(os.getpid(), signal.SIGTERM)
        assert flag() and flag.signum == signal.SIGTERM
        st = greedy_search(coupled(0), np.zeros((3, 5)), settings(), should_stop=flag)
        assert st.interrupted and st.decisions == 1
    assert {sig: signal.getsignal(sig) for sig in before} == before


