"""The §5.2 greedy search on real physics: the 3-link PHC GRP stage (thesis eq. 5.4).

tests/test_greedy.py checks the search rule on numpy objectives; here the evaluator is the
brachiator itself (``make_evaluator``), so rounding differences between a vmapped batch of
2K rollouts and a single rollout, and between the fast (cached prefix) and plain (from
t = 0) evaluators, are real. Every variant must still take the same decisions and end at
bit-identical control points (candidates are ``v + k * step`` in every mode), and a run
interrupted, saved, loaded and resumed must end where an uninterrupted run ends.

Kept small (GRP's three columns, one round, K = 4: 6 decisions) so the module runs in
seconds; the evaluators are compiled once per module. The plain evaluator (a compilation
of its own) is only used by the slow tests; tests/test_objectives.py checks fast against
plain in the default suite.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from jaxbrach.search._greedy import (
    GreedySettings,
    greedy_search,
    load_search_state,
    save_search_state,
)
from jaxbrach.search._objectives import make_evaluator
from jaxbrach.search._problem import load_problem

ROOT = Path(__file__).resolve().parents[1]
MODES = ("sequential", "batched")
KINDS = ("fast", "plain")
PLAIN_IS_SLOW = pytest.mark.slow  # ~7 s: compiles the plain evaluator


@pytest.fixture(scope="module")
def grp():
    """(problem, settings, evaluators): PHC's GRP stage of the 3-link config, one round,
    K = 4, from zero torque."""
    problem = load_problem(ROOT / "configs" / "search" / "three_link.toml", "phc")
    stage = problem.stage("GRP")
    settings = GreedySettings(**problem.greedy_kwargs(stage))
    settings = replace(settings, max_moves=4, max_rounds=1)
    evaluators = {kind: make_evaluator(problem, stage, fast=kind == "fast") for kind in KINDS}
    return problem, settings, evaluators


@pytest.fixture(scope="module")
def runs(grp):
    """Uninterrupted searches, memoised by (mode, evaluator kind)."""
    problem, settings, evaluators = grp
    done = {}

    def run(mode, kind):
        if (mode, kind) not in done:
            done[mode, kind] = greedy_search(evaluators[kind], problem.initial_points(),
                                             settings, mode=mode)
        return done[mode, kind]

    return run


def test_setup_is_a_real_search(grp, runs):
    problem, settings, _ = grp
    start, stop = settings.columns
    assert (start, stop) == problem.stage("GRP").columns and stop - start >= 2
    st = runs("sequential", "fast")
    assert st.done and st.decisions == problem.shape[0] * (stop - start)
    # the search moved points, lowered the cost, and left the frozen columns alone
    assert len(st.accepted) >= 2 and np.isfinite(st.cost)
    assert st.cost < st.history[0][1]
    frozen = np.ones(problem.n_points, bool)
    frozen[start:stop] = False
    assert not st.points[:, frozen].any() and st.points[:, start:stop].any()


@pytest.mark.parametrize("kind", ["fast", pytest.param("plain", marks=PLAIN_IS_SLOW)])
def test_batched_equals_sequential(runs, kind):
    seq, bat = runs("sequential", kind), runs("batched", kind)
    np.testing.assert_array_equal(bat.points, seq.points)
    assert bat.accepted == seq.accepted
    assert bat.decisions == seq.decisions
    assert bat.rollouts_needed == seq.rollouts_needed == seq.rollouts
    assert [r for r, _ in bat.history] == [r for r, _ in seq.history]
    np.testing.assert_allclose([c for _, c in bat.history], [c for _, c in seq.history],
                               rtol=1e-12, atol=0)
    assert bat.rollouts == (bat.decisions + 1) * 2 * 4  # every call is one batch of 2K


@PLAIN_IS_SLOW
@pytest.mark.parametrize("mode", MODES)
def test_fast_equals_plain(runs, mode):
    fast, plain = runs(mode, "fast"), runs(mode, "plain")
    np.testing.assert_array_equal(fast.points, plain.points)
    assert fast.accepted == plain.accepted
    assert fast.rollouts == plain.rollouts and fast.rollouts_needed == plain.rollouts_needed
    np.testing.assert_allclose([c for _, c in fast.history], [c for _, c in plain.history],
                               rtol=1e-10, atol=0)


@pytest.mark.parametrize("mode", MODES)
def test_resume_after_interrupt(grp, runs, tmp_path, mode):
    problem, settings, evaluators = grp
    full = runs(mode, "fast")
    n_first = 3
    assert full.decisions > n_first
    x0 = problem.initial_points()
    made = [0]

    def stop_after():
        made[0] += 1
        return made[0] >= n_first

    part = greedy_search(evaluators["fast"], x0, settings, mode=mode, should_stop=stop_after)
    assert part.interrupted and not part.done and part.decisions == n_first
    path = tmp_path / "state.json"
    save_search_state(path, part)
    loaded = load_search_state(path)
    assert loaded.decisions == n_first and loaded.position == part.position
    np.testing.assert_array_equal(loaded.points, part.points)
    rest = greedy_search(evaluators["fast"], x0, settings, mode=mode, state=loaded)
    assert rest.done and not rest.interrupted
    np.testing.assert_array_equal(rest.points, full.points)
    assert rest.accepted == full.accepted
    assert (rest.decisions, rest.rollouts, rest.rollouts_needed) == (
        full.decisions, full.rollouts, full.rollouts_needed)
    assert [r for r, _ in rest.history] == [r for r, _ in full.history]
    np.testing.assert_allclose([c for _, c in rest.history], [c for _, c in full.history],
                               rtol=1e-12, atol=0)
