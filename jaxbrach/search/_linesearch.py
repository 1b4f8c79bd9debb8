"""jaxopt's zoom line search with one objective evaluation per iteration (issue 11: the
LBFGSB baseline's compile time, run time and memory under ``vmap``).

``jaxopt.LBFGSB`` runs ``jaxopt.ZoomLineSearch`` (Nocedal & Wright Alg. 3.5/3.6 with
jaxopt's safeguards). Each of its iterations is a ``lax.cond`` between the interval search
and the zoom, then a second ``lax.cond`` for the safe step taken when the search fails,
and every one of these three branches evaluates the objective with its gradient; the
first iteration is traced again outside the ``while_loop``, and the initial state spends
one more rollout on the starting point's aux. Under ``vmap`` a ``lax.cond`` whose
predicate differs between rows runs every branch, so a batched 9-link LBFGSB step compiled
six copies of the rollout-with-gradient (plus one rollout) and ran three of them per
iteration.

:func:`one_point_zoom` keeps jaxopt's decisions and changes only when the objective is
called. Each iteration

1. traces the three branches (jaxopt's own methods) with a *probe* in place of the
   objective, which records the point each branch asks for (arithmetic on the step size
   only: the point a branch asks for does not depend on its evaluation);
2. evaluates the objective once, at the point of the branch this row takes;
3. runs the three branches again with that result in place of the objective and keeps the
   taken branch's outcome.

The safe step becomes one more iteration after the failing one (jaxopt takes it inside
that iteration, then stops: the same point and the same state). The starting point's aux
is a placeholder: it is returned only when the search ends neither done nor failed, which
the loop's condition excludes. The program holds one rollout-with-gradient; the counts
(``num_fun_eval``, ``num_grad_eval``) are the evaluations made, i.e. jaxopt's minus the
aux rollout of each step. Equality with jaxopt's zoom: tests/test_linesearch.py.

Measured on the 9-link compare's six LBFGSB runs as one batch (2 host devices): 3 steps
compiled the step in 18 s against 72 s (tracing 4.9 s against 18 s) and took 52 s against
128 s with every compilation, peaking at 1440 MB against 2267 MB; after 20 steps the stage
costs agreed with jaxopt's zoom to 1e-10 relative, with 20 evaluations fewer per run (the
aux rollouts). A cheaper search was tried before this one and not kept: backtracking to
the Armijo condition took a whole ``compare nine_link`` from 262 s to 235 s but ended
lower than zoom in only 6 of 16 LBFGSB rows (zoom in 9, one tie).
"""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import jaxopt


def _select(pred, a, b):
    """``a`` where ``pred`` (a scalar bool), else ``b``, leaf by leaf."""
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


@dataclasses.dataclass(eq=False)
class OnePointZoom(jaxopt.ZoomLineSearch):
    """``jaxopt.ZoomLineSearch`` evaluating the objective once per iteration (module doc)."""

    @classmethod
    def of(cls, zoom: jaxopt.ZoomLineSearch) -> OnePointZoom:
        """The same search (objective, constants, ``maxiter``) as ``zoom``."""
        return cls(**{f.name: getattr(zoom, f.name) for f in dataclasses.fields(zoom)})

    def _calling(self, **objectives) -> OnePointZoom:
        """A copy whose objective callables (``_value_and_grad_fun_with_aux``,
        ``_fun_with_aux``) are replaced."""
        other = copy.copy(self)
        for name, fn in objectives.items():
            setattr(other, name, fn)
        return other

    def _branches(self, stepsize, state, args, kwargs):
        """The interval search's, the zoom's and the safe step's ``(stepsize, state)``."""
        return tuple(tuple(out) for out in (
            self._search_interval(stepsize, state, args, kwargs),
            self._zoom_into_interval(stepsize, state, args, kwargs),
            self._make_safe_step(stepsize, state, args, kwargs)))

    def start(self, init_stepsize, params, value, grad, descent_direction, args, kwargs,
              value_aux_shapes=None):
        """The search's ``(stepsize, state)`` before its first iteration, as ``run`` begins
        it; ``value_aux_shapes``: the objective's ``(value, aux)`` shapes (default: traced
        from the objective)."""
        shapes = value_aux_shapes
        if shapes is None:
            shapes = jax.eval_shape(self._fun_with_aux, params, *args, **kwargs)
        blank_value_aux = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)
        given = value is not None and grad is not None
        state = self._calling(_fun_with_aux=lambda *a, **k: blank_value_aux).init_state(
            init_stepsize, params, value, grad, descent_direction, args, kwargs)
        if given and self.has_aux:  # jaxopt counted the aux rollout the placeholder saves
            state = state._replace(num_fun_eval=state.num_fun_eval - 1,
                                   num_grad_eval=state.num_grad_eval - 1)
        dtype = jnp.result_type(*jax.tree.leaves(params))
        return jnp.asarray(init_stepsize, dtype), state

    def ask(self, stepsize, st, args, kwargs):
        """The point this iteration evaluates (step 1 of the module docstring)."""
        asked = []
        blank_params = jax.tree.map(jnp.zeros_like, st.params)
        blank = ((jnp.zeros_like(st.value), jax.tree.map(jnp.zeros_like, st.aux)),
                 blank_params)

        def probe(point, *a, **k):
            asked.append(point)
            return blank

        self._calling(_value_and_grad_fun_with_aux=probe)._branches(stepsize, st, args, kwargs)
        at_search, at_zoom, at_safe = asked
        return _select(st.failed, at_safe, _select(st.interval_found, at_zoom, at_search))

    def tell(self, stepsize, st, result, args, kwargs):
        """``(stepsize, state, finished)`` after the iteration whose evaluation at
        :meth:`ask`'s point is ``result`` (``((value, aux), grad)``); the search goes on
        while ``~(state.done | finished)``."""
        search, zoom, safe = self._calling(
            _value_and_grad_fun_with_aux=lambda *a, **k: result)._branches(
                stepsize, st, args, kwargs)
        new_stepsize, new = _select(st.failed, safe, _select(st.interval_found, zoom, search))
        new = new._replace(num_fun_eval=new.num_fun_eval + 1,
                           num_grad_eval=new.num_grad_eval + 1)
        return new_stepsize.astype(stepsize.dtype), new, st.failed

    def run(self, init_stepsize, params, value=None, grad=None, descent_direction=None,
            fun_args=(), fun_kwargs=None):
        """``(stepsize, state)`` as ``ZoomLineSearch.run`` returns them."""
        args, kwargs = list(fun_args), dict(fun_kwargs or {})
        vg = self._value_and_grad_fun_with_aux
        stepsize, state = self.start(init_stepsize, params, value, grad, descent_direction,
                                     args, kwargs)

        def body(carry):
            stepsize, st, _ = carry
            return self.tell(stepsize, st, vg(self.ask(stepsize, st, args, kwargs), *args,
                                              **kwargs), args, kwargs)

        def cond(carry):
            _, st, finished = carry
            return ~(st.done | finished)

        stepsize, state, _ = jax.lax.while_loop(cond, body, (stepsize, state,
                                                             jnp.asarray(False)))
        return stepsize, state


def one_point_zoom(solver: jaxopt.LBFGSB) -> jaxopt.LBFGSB:
    """``solver`` (built with its default zoom line search) with that search evaluating
    once per iteration (module doc); the same solver object, returned for chaining."""
    zoom = solver.run_ls.__self__
    if type(zoom) is not jaxopt.ZoomLineSearch:
        raise TypeError(f"linesearch: expected jaxopt's zoom line search, got {type(zoom)}")
    solver.run_ls = OnePointZoom.of(zoom).run
    return solver
