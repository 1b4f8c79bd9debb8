"""``_linesearch.one_point_zoom`` against jaxopt's own zoom line search: the same LBFGSB
iterates, line-search failures and evaluation counts (minus the aux rollout jaxopt spends
per step), alone and under ``vmap``; and the objective traced once per step instead of
once per branch."""

import functools
import warnings

import jax
import jax.numpy as jnp
import jaxopt
import numpy as np
import pytest

from jaxbrach.search._linesearch import one_point_zoom

STEPS = 25
LO, HI = -1.5 * jnp.ones(6), 1.2 * jnp.ones(6)


def _fun(x, a):
    """A bounded Rosenbrock valley with ripples; aux: twice the value."""
    v = (jnp.sum(a * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
         + 0.1 * jnp.sum(jnp.sin(3 * x)))
    return v, 2.0 * v


def _solver(maxls, one_point, fun=_fun):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = jaxopt.LBFGSB(fun=fun, has_aux=True, maxiter=10**6, tol=1e-9, maxls=maxls)
    return one_point_zoom(s) if one_point else s


@functools.cache
def _steppers(maxls, one_point, batched=False):
    """Jitted ``(init, update)`` of one solver (compiled once per test session)."""
    solver = _solver(maxls, one_point)

    def init(x, a):
        return solver.init_state(x, (LO, HI), a)

    def update(x, st, a):
        return solver.update(x, st, (LO, HI), a)

    if batched:
        init, update = jax.vmap(init), jax.vmap(update)
    return jax.jit(init), jax.jit(update)


def _run(maxls, one_point, x0, a, batched=False):
    """``STEPS`` LBFGSB steps: iterates (STEPS, [B,] 6), evaluations, failures, ls
    iterations, aux."""
    init, update = _steppers(maxls, one_point, batched)
    x, st = x0, init(x0, a)
    xs, fails = [], 0
    for _ in range(STEPS):
        x, st = update(x, st, a)
        xs.append(np.asarray(x))
        fails = fails + np.asarray(st.failed_linesearch, int)
    return (np.array(xs), np.asarray(st.num_fun_eval), fails,
            np.asarray(st.num_linesearch_iter), np.asarray(st.aux))


def _start(seed):
    return jnp.asarray(np.random.default_rng(seed).uniform(-1, 1, 6))


@pytest.mark.parametrize("maxls, a", [pytest.param(30, 1.0, marks=pytest.mark.slow),
                                       (30, 100.0), (2, 100.0)])
def test_one_point_zoom_takes_jaxopts_steps(maxls, a):
    ref = _run(maxls, False, _start(int(a)), a)
    new = _run(maxls, True, _start(int(a)), a)
    np.testing.assert_allclose(new[0], ref[0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(new[4], ref[4], rtol=1e-10)
    assert int(ref[1]) - int(new[1]) == STEPS  # jaxopt's aux rollout, once per step
    assert int(new[2]) == int(ref[2]) and int(new[3]) == int(ref[3])
    assert int(ref[3]) > STEPS  # some steps searched (interval search, zoom) more than once
    if maxls == 2:
        assert int(ref[2]) > 0  # the safe step was taken


@pytest.mark.slow
def test_one_point_zoom_under_vmap_equals_rows_alone():
    starts = jnp.stack([_start(s) for s in range(4)])
    weights = jnp.asarray([1.0, 30.0, 100.0, 100.0])
    batch = _run(2, True, starts, weights, batched=True)
    for i in range(4):
        alone = _run(2, True, starts[i], weights[i])
        np.testing.assert_allclose(batch[0][:, i], alone[0], rtol=0, atol=1e-8)
        assert int(batch[1][i]) == int(alone[1]) and int(batch[2][i]) == int(alone[2])


def test_one_point_zoom_traces_the_objective_once_per_step():
    calls = {"n": 0}

    def counted(x, a):
        calls["n"] += 1
        return _fun(x, a)

    traced = {}
    for one_point in (False, True):
        s = _solver(30, one_point, counted)
        st = s.init_state(_start(0), (LO, HI), 1.0)
        calls["n"] = 0
        jax.jit(lambda x, st, s=s: s.update(x, st, (LO, HI), 1.0)).lower(_start(0), st)
        traced[one_point] = calls["n"]
    # jaxopt: 3 evaluating branches, twice (first iteration unrolled), + the aux rollout;
    # one point: the evaluation, + one shape-only trace of the value
    assert traced[False] == 7
    assert traced[True] == 2


def test_one_point_zoom_rejects_another_line_search():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = jaxopt.LBFGSB(fun=_fun, has_aux=True, linesearch="backtracking")
    with pytest.raises(TypeError, match="zoom"):
        one_point_zoom(s)
