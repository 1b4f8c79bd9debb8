"""Gradient-based baseline on the greedy search's own objectives (issue: heuristic vs
gradient on the same ruler).

The variables are the same control points the greedy search adjusts (thesis §5.2): the
columns of one stage, every other column frozen at its current value, so PHC and PFHC
are staged exactly as the greedy search stages them (earlier phases frozen, later ones
still at their starting values). The optimiser sees the *smooth surrogate* of the stage
cost (softmin closest approach, smoothed ``|x|``; ``_objectives``); what is reported and
compared is the *exact* stage cost of the same rollout, carried along as auxiliary output,
and the result is the evaluated point with the lowest exact cost (the optimisers' own
iterate can be worse in the exact ruler when surrogate and exact disagree).

Two optimisers:

* ``"bfgs"`` — ``optimistix.BFGS`` on unbounded ``z`` with
  ``points = lower + (upper - lower) * sigmoid(z / Z_SCALE)``, so every iterate is inside
  the torque limits (optimistix has no bounds);
* ``"lbfgsb"`` — ``jaxopt.LBFGSB`` on the points themselves with the torque limits as
  box bounds (jaxopt's zoom line search, evaluating the objective once per iteration:
  ``_linesearch``).

Both run step by step from Python (one jitted step per iteration) so a history of
``(function evaluations, best exact cost)`` is recorded for the objective-vs-rollouts
plot and a run can stop between steps. A run alone (:func:`gradient_search`) calls the
fused step (:func:`_build`: the objective inside); a batch of runs (``_batch``) calls
the same optimisers split around one shared evaluation (:func:`_build_split`). One
function evaluation is one rollout with its reverse-mode gradient (roughly three rollouts
of work).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import jaxopt
import numpy as np
import optimistix as optx
from jax import Array

from ..backend import gradient_options, program, release_memory, value_key
from ..control import PHASES
from ..dynamics import energy
from ._linesearch import one_point_zoom
from ._objectives import (
    BLOWUP_SPEED,
    gesture,
    margin_term,
    palm_distance,
    residual_upto,
    rollout,
    unresolved,
)
from ._problem import SearchProblem, Stage

GESTURE_ROWS = ("SFD", "SFU", "GRP")
#: BFGS works on z with points = lower + (upper - lower) sigmoid(z / Z_SCALE): a fixed
#: preconditioner so that BFGS's first step (along -grad, unit step) moves the control
#: points by a fraction of a N m rather than to the torque limits. Chosen on the 9-link
#: FHC stage from zero torque (exact cost 34.13), best after 40 BFGS steps for
#: Z_SCALE = 1, 30, 300, 1000, 3000: 24.96, 14.83, 1.31, 9.90, 28.45.
Z_SCALE = 300.0
PHASE_ROW = {p.name: i for i, p in enumerate(PHASES)}
#: samples per chunk of the surrogate's gesture term over the trajectory (``staged_costs``:
#: ``lax.map`` of a ``jax.checkpoint``-ed function). 9-link FHC stage, ``vmap`` of
#: ``value_and_grad`` over 1024 candidates (``_compile.gradient_options``), XLA scratch /
#: median of 4 runs, one process: all 201 samples in one vmap 477 MB / 2.42 s, checkpointed
#: 471 MB / 2.51 s; chunks of 3: 137 MB / 2.20 s; of 1: 137 MB / 2.29 s (chunks of 67, in
#: another run: 210 MB). The values move at rounding level against the plain vmap (5.7e-14
#: of a cost of ~30; gradients 4e-16 relative).
GESTURE_CHUNK = 3

METHODS = ("bfgs", "lbfgsb")


@dataclasses.dataclass
class GradientResult:
    """Outcome of one staged gradient run (one stage)."""

    points: np.ndarray            # (J, n) N m, the evaluated point with the lowest exact cost
    cost: float                   # its exact cost
    start_cost: float             # exact cost of the starting points
    evaluations: int              # function (+ gradient) evaluations
    iterations: int
    history: list[tuple[int, float]]  # (evaluations so far, best exact cost so far)
    wall_time_s: float
    converged: bool
    method: str


class StageParams(eqx.Module):
    """A stage as traced numbers, so one compiled objective serves every stage of every
    strategy (and a vmapped batch of weights, for the sweep)."""

    w: Array            # (3,) w_E [1/J], w_G [1/rad], w_D [1/m]
    kinetic: Array      # () 1.0: E is the kinetic energy, 0.0: the potential energy
    row: Array          # (3,) one-hot over GESTURE_ROWS: the desired-angle row of G
    at_closest: Array   # () 1.0: G at the closest approach, 0.0: at the phase end
    i_end: Array        # () int, sample of the phase end
    win: Array          # (2,) int, first and last sample of the closest-approach window
    i_stop: Array       # () int, last sample the stage needs


def stage_params(stage: Stage, weights: tuple[float, float, float] | None = None,
                 dtype=jnp.float64) -> StageParams:
    """``stage`` as :class:`StageParams`; ``weights`` (w_E, w_G, w_D) replace its own."""
    w = weights if weights is not None else (stage.w_energy, stage.w_gesture, stage.w_distance)
    return StageParams(
        w=jnp.asarray(w, dtype), kinetic=jnp.asarray(stage.energy_kind == "kinetic", dtype),
        row=jnp.asarray([stage.gesture_phase == r for r in GESTURE_ROWS], dtype),
        at_closest=jnp.asarray(stage.gesture_at == "closest_approach", dtype),
        i_end=jnp.asarray(stage.i_end), win=jnp.asarray(stage.window),
        i_stop=jnp.asarray(stage.i_stop))


def _row(x, onehot):
    """``x[i]`` for the one ``i`` where ``onehot`` (T,) is true, from ``x`` (T, n): the
    same value as indexing; its gradient is a select that fuses with the trajectory's
    other cotangents, where an indexed read's is a scatter into a (T, n) buffer of its own."""
    return jnp.sum(jnp.where(onehot[:, None], x, 0.0), axis=0)


def staged_costs(problem: SearchProblem, sp: StageParams, points, *, remat: bool = True
                 ) -> tuple[Array, Array]:
    """``(surrogate, exact)`` cost of ``points`` (J, n) for the stage ``sp``, from one
    rollout over ``[0, T]``. The exact cost equals ``_objectives.stage_cost``; the
    surrogate is ``_objectives.surrogate_cost``'s smoothing (softmin closest approach,
    smooth ``|x|``). ``remat``: the rollout's steps are rematerialised under a gradient
    (``simulate``): the same gradient (to 2e-14 relative) without storing every RK4 stage
    of every step. The smooth gesture term goes over the trajectory in chunks of
    :data:`GESTURE_CHUNK` samples. Memory of a vmapped ``value_and_grad`` with and without
    remat: results/bench/memory.md."""
    traj = rollout(problem, points, remat=remat)
    dtype = traj.q.dtype
    idx = jnp.arange(traj.t.shape[0])
    rows = [PHASE_ROW[r] for r in GESTURE_ROWS]
    q_end, qd_end = _row(traj.q, idx == sp.i_end), _row(traj.qd, idx == sp.i_end)
    ke, pe = energy(problem.model, q_end, qd_end)
    E = sp.kinetic * ke + (1 - sp.kinetic) * pe
    d = jax.vmap(lambda q: palm_distance(problem, q))(traj.q)
    inwin = (idx >= sp.win[0]) & (idx <= sp.win[1])
    d_in = jnp.where(inwin, d, jnp.inf)
    j = jnp.argmin(d_in)
    D = d_in[j]
    q_g = jnp.where(sp.at_closest > 0, _row(traj.q, idx == j), q_end)
    G = sum(sp.row[k] * gesture(problem, r, q_g) for k, r in enumerate(rows))
    exact = -sp.w[0] * E + sp.w[1] * G + sp.w[2] * D
    use_margin = bool(problem.grasp_margin and problem.margin_weight)
    if use_margin:  # the grasp-margin term of stages with a distance weight (_objectives)
        exact = exact + jnp.where(sp.w[2] > 0, problem.margin_weight * margin_term(problem, D),
                                  0.0)
    # smooth: softmin over the window, G weighted alike, smooth |x|
    eps = problem.gesture_eps
    logits = jnp.where(inwin, -(d - jax.lax.stop_gradient(D)) / problem.temperature, -jnp.inf)
    wts = jax.nn.softmax(logits)
    D_s = jnp.sum(jnp.where(inwin, wts * d, 0.0))

    def g_smooth(q):
        return sum(sp.row[k] * gesture(problem, r, q, eps) for k, r in enumerate(rows))

    # a few samples at a time, recomputed on the way back: as one vmap over the T samples
    # this term's reverse pass held most of the program's scratch memory (GESTURE_CHUNK)
    g_t = jax.lax.map(jax.checkpoint(g_smooth), traj.q, batch_size=GESTURE_CHUNK)
    G_close = jnp.sum(jnp.where(inwin, wts * g_t, 0.0))
    G_s = jnp.where(sp.at_closest > 0, G_close, g_smooth(q_end))
    smooth = -sp.w[0] * E + sp.w[1] * G_s + sp.w[2] * D_s
    if use_margin:
        smooth = smooth + jnp.where(sp.w[2] > 0, problem.margin_weight * margin_term(
            problem, D_s, smooth=True), 0.0)
    upto = idx <= sp.i_stop
    finite = jnp.all(jnp.where(upto[:, None], jnp.isfinite(traj.q) & jnp.isfinite(traj.qd),
                               True))
    spin = jnp.any(jnp.where(upto[:, None], jnp.abs(traj.qd) > BLOWUP_SPEED, False))
    r, ke = residual_upto(problem.model, traj.q, traj.qd, traj.work, upto)
    bad = ((traj.failed_at <= (sp.i_stop + 0.5) * problem.dt) | spin | ~finite
           | jax.lax.stop_gradient(unresolved(r, ke)))
    inf = jnp.asarray(jnp.inf, dtype)
    return (jnp.where(bad | ~jnp.isfinite(smooth), inf, smooth),
            jnp.where(bad | ~jnp.isfinite(exact), inf, exact))


def _check(method: str, x0, columns) -> None:
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    a, b = columns
    if not 0 <= a < b <= x0.shape[1]:
        raise ValueError(f"columns: expected 0 <= start < stop <= {x0.shape[1]}, got {columns}")


def _physics_key(problem: SearchProblem) -> tuple:
    """What the compiled objective depends on besides the stage (which is traced): the
    same config file gives the same key for every strategy. The start state, model, scene,
    gestures and holding bar are constants of the compiled program, so their values are
    part of the key (a problem re-targeted at another start, e.g. a later swing of a
    ladder, must not reuse another start's program)."""
    digest = value_key(problem.q0, problem.qd0, problem.model, problem.scene,
                       problem.gesture_params, problem.hold, problem.limits)
    return ("search", problem.source, problem.dt, problem.n_steps, problem.n_points,
            problem.duration, problem.temperature, problem.gesture_eps, problem.joints,
            problem.grasp_margin, problem.margin_weight, digest)


#: whether the optimisers' rollouts are rematerialised under the gradient (``staged_costs``):
#: :data:`REMAT` for the vmapped batches (compare's and robustness's ``_batch.gradient_runs``,
#: the sweep's: a wide batch's stored RK4 stages cost GBs, results/bench/memory.md),
#: :data:`REMAT_ALONE` for a run alone (``gradient_search``: one row's memory is dominated by
#: compilation; without the recomputation a 9-link LBFGSB step took 2.95 against 3.02 s,
#: results/bench/gradient_runs.md)
REMAT = True
REMAT_ALONE = False


def _compiled(problem: SearchProblem, method: str, rtol: float, atol: float, *,
              remat: bool | None = None):
    """Jitted ``(init, step, full)`` of ``method`` for ``problem`` (:func:`_build`'s, with
    :func:`~jaxbrach._compile.gradient_options`): compiled once and shared by every stage,
    strategy, start and weight of one config (they are traced arguments). ``remat``:
    rematerialise the rollout under the gradient (default :data:`REMAT`)."""
    remat = REMAT if remat is None else bool(remat)
    def build():
        init, step, full = _build(problem, method, rtol, atol, remat=remat)
        # optimistix's BFGS state holds non-array leaves: eqx.filter_jit treats them as static
        jit = eqx.filter_jit if method == "bfgs" else jax.jit
        opts = gradient_options()
        return jit(init, compiler_options=opts), jit(step, compiler_options=opts), full

    return program((_physics_key(problem), method, rtol, atol, remat), build)


def _exact_cost(problem: SearchProblem):
    """Jitted ``(sp, points) -> exact cost``, compiled once per config like the steps."""
    return program((_physics_key(problem), "exact"),
                   lambda: jax.jit(lambda sp, p: staged_costs(problem, sp, p)[1]))


def _parts(problem: SearchProblem, method: str, bind, remat: bool, atol: float):
    """What both step builders share: ``(lo, hi)`` the torque limits as (J, n) boxes, N m;
    for ``"bfgs"`` ``(full, to_z)``, the map from the unbounded variables to the points
    and its inverse at a start; for ``"lbfgsb"`` ``(fun, solver)``, the line search's
    objective and jaxopt's LBFGSB with the one-evaluation zoom search (``_linesearch``:
    under ``vmap`` jaxopt's own runs all three of its evaluating branches)."""
    lim = jnp.asarray([float(problem.model.torque_limit[j]) for j in problem.joints])
    lo = -lim[:, None] * jnp.ones((1, problem.n_points))
    hi = -lo
    if method == "bfgs":
        def full(z, base, mask):
            return jnp.where(mask, lo + (hi - lo) * jax.nn.sigmoid(z / Z_SCALE), base)

        def to_z(x):
            frac = jnp.clip((x - lo) / (hi - lo), 1e-6, 1 - 1e-6)
            return Z_SCALE * (jnp.log(frac) - jnp.log1p(-frac))

        return lo, hi, full, to_z

    def fun(x, base, mask, sp):
        prob, sp = bind(sp)
        return staged_costs(prob, sp, jnp.where(mask, x, base), remat=remat)

    return lo, hi, fun, one_point_zoom(jaxopt.LBFGSB(fun=fun, has_aux=True,
                                                     maxiter=1_000_000, tol=atol))


def _build(problem: SearchProblem, method: str, rtol: float, atol: float, bind=None, *,
           remat: bool | None = None):
    """``(init, step, full)`` of ``method``, not jitted: :func:`_compiled` jits them, the
    sweep jits them inside its own sharded program (JAX takes compiler options from the
    outermost jit only, and rejects them on a nested one).
    ``bind(sp) -> (problem, stage params)``: what the traced stage argument ``sp`` of the
    steps stands for (default: ``problem`` itself; ``_scenes``: a scene as data too).
    ``remat``: the rollout's steps rematerialised under the gradient (default :data:`REMAT`)."""
    bind = bind or (lambda sp: (problem, sp))
    remat = REMAT if remat is None else bool(remat)

    if method == "bfgs":
        lo, _, full, to_z = _parts(problem, method, bind, remat, atol)

        def fn(z, args):
            base, mask, sp = args
            prob, sp = bind(sp)
            return staged_costs(prob, sp, full(z, base, mask), remat=remat)

        solver = optx.BFGS(rtol=rtol, atol=atol)
        fs = jax.ShapeDtypeStruct((), lo.dtype)

        def init(x, base, mask, sp):
            z = to_z(x)
            return z, solver.init(fn, z, (base, mask, sp), {}, fs, fs, frozenset())

        def step(z, state, base, mask, sp):
            z1, state, aux = solver.step(fn, z, (base, mask, sp), {}, state, frozenset())
            done, _ = solver.terminate(fn, z1, (base, mask, sp), {}, state, frozenset())
            return z1, state, aux, full(z, base, mask), done

        return init, step, full

    lo, hi, _, solver = _parts(problem, method, bind, remat, atol)

    def init(x, base, mask, sp):
        return x, solver.init_state(x, (lo, hi), base, mask, sp)

    def step(x, state, base, mask, sp):
        x1, state = solver.update(x, state, (lo, hi), base, mask, sp)
        # the aux of the accepted iterate x1 (its exact cost)
        return x1, state, state.aux, jnp.where(mask, x1, base), state.error <= atol

    return init, step, None


@jax.custom_jvp
def _given(z, value, grad):
    """``value`` as a function of ``z`` whose derivative is ``grad`` (same tree as ``z``):
    an objective already evaluated, for an optimiser that differentiates it itself."""
    return value


@_given.defjvp
def _given_jvp(primals, tangents):
    _, value, grad = primals
    dz = tangents[0]
    return value, sum(jnp.sum(g * t) for g, t in zip(jax.tree.leaves(grad),
                                                       jax.tree.leaves(dz), strict=True))


def _build_split(problem: SearchProblem, method: str, rtol: float, atol: float, bind=None,
                 *, remat: bool | None = None) -> dict[str, Callable]:
    """``method``'s step with the objective evaluated outside it (``_batch``): per-row
    functions (``_batch`` vmaps them) around one shared evaluation (:func:`_build_vg`),
    so that a batch compiles the rollout with its gradient once for both optimisers and
    every stage, and the optimisers' own programs hold no rollout. The same optimisers as
    :func:`_build`, step for step; only the place of the evaluation moves, so the results
    agree with the fused steps to rounding (tests/test_lockstep.py).

    * ``"bfgs"`` (optimistix evaluates once per step, at ``state.y_eval``):
      ``init(x, base, mask, sp) -> (z, state)``; ``ask(z, state, base, mask) -> points``;
      ``tell(z, state, base, mask, sp, smooth, exact, grad) -> (z1, state, aux,
      evaluated, done)`` as :func:`_build`'s ``step``.
    * ``"lbfgsb"`` (the line search evaluates once per iteration, ``_linesearch``):
      ``init(x, base, mask, sp, smooth, exact, grad) -> (x, state)`` with the evaluation at
      the start; ``begin(x, state, base, mask, sp) -> (stepsize, ls)``; ``ask(stepsize,
      ls, base, mask, sp) -> points``; ``tell(stepsize, ls, finished, base, mask, sp,
      smooth, exact, grad) -> (stepsize, ls, finished)`` (rows whose search ended keep
      theirs); ``live(ls.done, finished)``: whose search goes on; ``finish(x, state, base,
      mask, sp, stepsize, ls) -> (x1, state, aux, evaluated, done)`` as :func:`_build`'s
      ``step``.
    """
    bind = bind or (lambda sp: (problem, sp))
    remat = REMAT if remat is None else bool(remat)

    if method == "bfgs":
        lo, _, full, to_z = _parts(problem, method, bind, remat, atol)
        solver = optx.BFGS(rtol=rtol, atol=atol)
        fs = jax.ShapeDtypeStruct((), lo.dtype)

        def init(x, base, mask, sp):
            z = to_z(x)
            return z, solver.init(None, z, None, {}, fs, fs, frozenset())

        def ask(z, state, base, mask):
            return full(state.y_eval, base, mask)

        def tell(z, state, base, mask, sp, smooth, exact, grad):
            _, pull = jax.vjp(lambda y: full(y, base, mask), state.y_eval)
            (gz,) = pull(grad)

            def fn(y, args):
                return _given(y, smooth, gz), exact

            z1, state, aux = solver.step(fn, z, None, {}, state, frozenset())
            done, _ = solver.terminate(fn, z1, None, {}, state, frozenset())
            return z1, state, aux, full(z, base, mask), done

        return {"init": init, "ask": ask, "tell": tell}

    # the solver's objective is _build's; here it is never called (``calling`` replaces it)
    lo, hi, _, solver = _parts(problem, method, bind, remat, atol)
    zoom = solver.run_ls.__self__

    def calling(**attrs):
        """A copy of the solver with ``attrs`` replaced; its ``update`` is the class's
        (``solver.update`` is jaxopt's ``jax.jit`` of the original's bound method)."""
        other = copy.copy(solver)
        for k, v in attrs.items():
            setattr(other, k, v)
        other.update = type(solver).update.__get__(other)
        return other

    def result(mask, smooth, exact, grad):  # jaxopt's ((value, aux), grad) of fun at x
        return (smooth, exact), jnp.where(mask, grad, 0.0)

    def init(x, base, mask, sp, smooth, exact, grad):
        given = result(mask, smooth, exact, grad)
        s = calling(_value_and_grad_with_aux=lambda *a, **k: given)
        return x, s.init_state(x, (lo, hi), base, mask, sp)

    def begin(x, state, base, mask, sp):
        began = []

        def capture(init_stepsize, params, value=None, grad=None, descent_direction=None,
                    fun_args=(), fun_kwargs=None):
            out = zoom.start(init_stepsize, params, value, grad, descent_direction,
                             list(fun_args), dict(fun_kwargs or {}),
                             value_aux_shapes=(value, state.aux))
            began.append(out)
            return out

        calling(run_ls=capture).update(x, state, (lo, hi), base, mask, sp)
        return began[0]

    def ask(stepsize, ls, base, mask, sp):
        return jnp.where(mask, zoom.ask(stepsize, ls, [base, mask, sp], {}), base)

    def tell(stepsize, ls, finished, base, mask, sp, smooth, exact, grad):
        new = zoom.tell(stepsize, ls, result(mask, smooth, exact, grad), [base, mask, sp], {})
        return jax.tree.map(lambda a, b: jnp.where(live(ls.done, finished), a, b), new,
                            (stepsize, ls, finished))

    def live(done, finished):
        return ~(done | finished)

    def finish(x, state, base, mask, sp, stepsize, ls):
        x1, state = calling(run_ls=lambda *a, **k: (stepsize, ls)).update(
            x, state, (lo, hi), base, mask, sp)
        return x1, state, state.aux, jnp.where(mask, x1, base), state.error <= atol

    return {"init": init, "begin": begin, "ask": ask, "tell": tell, "live": live,
            "finish": finish}


def _build_vg(problem: SearchProblem, bind=None, *, remat: bool | None = None):
    """``vg(points, sp) -> (smooth, exact, d smooth / d points)``: the staged cost of
    ``points`` (J, n) N m with its gradient (:func:`staged_costs`), the evaluation
    :func:`_build_split`'s steps share; ``bind`` as for :func:`_build`."""
    bind = bind or (lambda sp: (problem, sp))
    remat = REMAT if remat is None else bool(remat)

    def vg(points, sp):
        prob, sp = bind(sp)
        (smooth, exact), grad = jax.value_and_grad(
            lambda p: staged_costs(prob, sp, p, remat=remat), has_aux=True)(points)
        return smooth, exact, grad

    return vg


def split_steps(problem: SearchProblem, method: str, rtol: float, atol: float):
    """``(steps, vg, exact)``: :func:`_build_split`'s steps of ``method``, the evaluation
    they share (:func:`_build_vg`, one function object per config, whichever the method)
    and the jitted exact cost; built once per config (cached like :func:`_compiled`)."""
    vg = program((_physics_key(problem), REMAT, "vg"), lambda: _build_vg(problem))
    return program((_physics_key(problem), method, rtol, atol, REMAT, "split"),
                   lambda: (_build_split(problem, method, rtol, atol), vg,
                            _exact_cost(problem)))


def gradient_search(problem: SearchProblem, stage: Stage, x0, *, method: str = "lbfgsb",
                    max_steps: int = 100, rtol: float = 1e-6, atol: float = 1e-6,
                    weights: tuple[float, float, float] | None = None,
                    should_stop: Callable[[], bool] | None = None,
                    progress: Callable[[dict], None] | None = None) -> GradientResult:
    """Minimise the surrogate of ``stage`` over ``x0[:, stage.columns]`` (other columns
    frozen at ``x0``), within the torque limits; report the exact cost (module doc).
    The rollout is rematerialised under the gradient as :data:`REMAT_ALONE` says (the same
    values, gradients to ~1e-14 relative)."""
    x0 = np.asarray(x0, float)
    _check(method, x0, stage.columns)
    a, b = stage.columns
    dtype = problem.model.mass.dtype
    lim = np.asarray([float(problem.model.torque_limit[j]) for j in problem.joints])
    x0 = np.clip(x0, -lim[:, None], lim[:, None])
    mask = np.zeros(x0.shape, bool)
    mask[:, a:b] = True
    base, mask_j = jnp.asarray(x0, dtype), jnp.asarray(mask)
    sp = stage_params(stage, weights, dtype)
    release_memory()  # earlier compilations' garbage, before this method's programs compile
    init, step, _ = _compiled(problem, method, rtol, atol, remat=REMAT_ALONE)
    t_start = time.perf_counter()
    start_exact = float(_exact_cost(problem)(sp, base))
    best = [start_exact, x0.copy()]
    history = [(0, start_exact)]
    y, state = init(base, base, mask_j, sp)
    release_memory()  # init's compilation garbage, before the step compiles
    evals, iters, converged = 0, 0, False
    for iters in range(1, max_steps + 1):
        y, state, aux, evaluated, done = step(y, state, base, mask_j, sp)
        evals = int(state.num_fun_eval) if method == "lbfgsb" else evals + 1
        exact = float(aux)
        if np.isfinite(exact) and exact < best[0]:
            best = [exact, np.asarray(evaluated)]
        history.append((evals, best[0]))
        if progress is not None:
            progress({"method": method, "iteration": iters, "evaluations": evals,
                      "cost": best[0]})
        if bool(done):
            converged = True
            break
        if should_stop is not None and should_stop():
            break
    return GradientResult(points=best[1], cost=best[0], start_cost=start_exact,
                          evaluations=evals, iterations=iters, history=history,
                          wall_time_s=time.perf_counter() - t_start, converged=converged,
                          method=method)
