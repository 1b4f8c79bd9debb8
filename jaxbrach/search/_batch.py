"""Many searches of one config at once: greedy runs in lockstep, gradient runs as one batch
(used by ``compare``, ``sweep`` and ``robustness``).

* :func:`greedy_runs` — staged greedy runs (``_run.greedy_run_steps``) advanced together
  by ``_lockstep.run_lockstep``: one batched physics call per round answers every live
  run's candidates, and each run decides exactly what it decides alone.
* :func:`gradient_runs` — staged gradient runs (``_gradient``) of every method on one
  physics as one batch (start points, frozen columns and stage weights are data, so each
  program compiles once). The objective is evaluated *outside* the optimisers' steps
  (``_gradient._build_split``): one batched rollout-with-gradient ``vg``, split over the
  devices (``backend.shard_batch``), answers in each call every run's next point —
  a BFGS step's, an LBFGSB line-search iteration's (the search driven from here) or an
  LBFGSB stage start's — and each run then goes on by itself (:class:`_Batch`): a run
  whose line search ended takes its step while another's search goes on, and a run that
  finished a stage starts its next one, so the batch takes as many evaluations as its
  longest run, not the sum over steps of the longest line search. The optimisers' own
  programs hold no rollout; LBFGSB's steps are split over the devices too (optimistix's
  BFGS state has non-array leaves, so its steps run on one device: they are small).
  Every run takes the steps it takes alone (``gradient_search``, the fused step) but not
  bitwise (the batch rounds differently, and the line search amplifies it: the 3-link
  runs agree to ~1e-7 after 3 steps, tests/test_lockstep.py).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._progress import Meter, meter
from ..backend import drop_compiled_programs, gradient_options, release_memory, shard_batch
from ._gradient import split_steps, stage_params
from ._lockstep import run_lockstep
from ._problem import SearchProblem
from ._progress import LockstepStatus
from ._run import RunResult, StageResult, greedy_run_steps

GRAD_RTOL = GRAD_ATOL = 1e-6  # gradient_search's defaults


def greedy_runs(jobs: dict[str, tuple[SearchProblem, np.ndarray, dict]],
                reporter: Meter | None = None, *, scenes: bool = False
                ) -> dict[str, RunResult]:
    """``{label: (problem, x0, run_greedy keyword arguments)}`` -> ``{label: RunResult}``,
    all in lockstep. ``scenes``: the problems' scenes are data (``_scenes``), so runs on
    different scenes of one physics share every batched call."""
    if scenes:
        from ._scenes import scene_rows

        jobs = {lab: (p, x0, {"rows_of": scene_rows, **kw}) for lab, (p, x0, kw) in
                jobs.items()}
    reporter = meter(reporter)
    status = LockstepStatus(reporter)
    gens = {}
    for label, (prob, x0, kw) in jobs.items():
        gens[label] = greedy_run_steps(prob, x0, progress=status.search_progress(label), **kw)
    if not gens:
        return {}
    reporter.phase(f"greedy lockstep: {len(gens)} searches ({', '.join(gens)})")
    return run_lockstep(gens, progress=status)


def gradient_runs(jobs: dict[str, tuple[SearchProblem, str, np.ndarray]], *, max_steps: int,
                  should_stop: Callable[[], bool] | None = None,
                  reporter: Meter | None = None, scenes: bool = False,
                  drop_programs: bool = False) -> dict[str, RunResult]:
    """``{label: (problem, method, x0)}`` -> ``{label: RunResult}``. The runs of one physics
    (every method) share each batched evaluation, and each run goes its own way through its
    stages (module docstring). ``scenes``: the problems' scenes are data
    (``_scenes.scene_split``), so runs on different scenes share a batch. ``drop_programs``:
    every compiled program is dropped before the batches (``backend.drop_compiled_programs``;
    ``compare``: its greedy phase's programs)."""
    reporter = meter(reporter)
    groups = _groups(jobs, scenes)
    if not groups:
        return {}
    if drop_programs:
        drop_compiled_programs()
    out: dict[str, RunResult] = {}
    for labels in groups.values():
        out.update(_Batch({lab: jobs[lab] for lab in labels}, max_steps, scenes,
                          reporter).run(should_stop))
        if should_stop is not None and should_stop():
            break
    return out


def _split(prob: SearchProblem, method: str, scenes: bool):
    """``(steps, vg, exact)`` of ``method`` (``_gradient.split_steps``), or with the scene
    as data (the stage argument then is ``(stage params, scene data)``)."""
    if scenes:
        from ._scenes import scene_split

        return scene_split(prob, method, GRAD_RTOL, GRAD_ATOL)
    return split_steps(prob, method, GRAD_RTOL, GRAD_ATOL)


def _groups(jobs, scenes: bool) -> dict[int, list[str]]:
    """The batches of ``jobs``: ``{physics: labels}`` (one shared evaluation ``vg`` per
    physics, whichever the method), in the jobs' order."""
    groups: dict[int, list[str]] = {}
    for label, (prob, method, _) in jobs.items():
        groups.setdefault(id(_split(prob, method, scenes)[1]), []).append(label)
    return groups


_BATCHED: dict = {}  # method -> (steps, batched steps); "vg" -> (vg, batched vg)


def _batched(method: str, steps: dict, vg):
    """The batched steps of one method (``_gradient._build_split``) and the batched
    evaluation. The last ones made per method (and for the evaluation) are kept, so that
    another ``gradient_runs`` call on the same config reuses their programs instead of
    compiling them again; one set per method, so that a process going through many
    configs does not keep every config's programs. The evaluation's batch is split over
    the devices (``backend.shard_batch``), and so are LBFGSB's steps (arrays only);
    optimistix's BFGS state holds non-array leaves: its steps run on one device."""
    kept = _BATCHED.get(method)
    if kept is None or kept[0] is not steps:
        if method == "lbfgsb":
            wrap = {k: shard_batch(jax.vmap(f)) for k, f in steps.items() if k != "live"}
        else:
            wrap = {k: eqx.filter_jit(eqx.filter_vmap(f)) for k, f in steps.items()}
        kept = _BATCHED[method] = (steps, wrap)
    kv = _BATCHED.get("vg")
    if kv is None or kv[0] is not vg:
        kv = _BATCHED["vg"] = (vg, shard_batch(jax.vmap(vg),
                                                compiler_options=gradient_options()))
    return kept[1], kv[1]


def _clipped_starts(jobs) -> dict[str, np.ndarray]:
    """Every run's start points (J, n) N m, inside the torque limits."""
    p0 = next(iter(jobs.values()))[0]
    lim = np.asarray([float(p0.model.torque_limit[j]) for j in p0.joints])[:, None]
    return {lab: np.clip(np.asarray(job[2], float), -lim, lim) for lab, job in jobs.items()}


@eqx.filter_jit
def _keep(rows, new, old):
    """``new`` in the rows where ``rows`` (m,) is true, ``old`` elsewhere, leaf by leaf
    (array leaves; the others are ``new``'s)."""
    def pick(a, b):
        if not eqx.is_array(a):
            return a
        return jnp.where(rows.reshape(rows.shape + (1,) * (a.ndim - 1)), a, b)

    return jax.tree.map(pick, new, old)


class _Row:
    """One staged run's progress through its stages (host side)."""

    def __init__(self, label: str, prob: SearchProblem, x0: np.ndarray):
        self.label, self.prob, self.x = label, prob, x0
        self.k = -1            # stage index
        self.mode = "idle"     # "start": its next evaluation is the stage's start (LBFGSB)
        self.stages: list[StageResult] = []

    def begin_stage(self, exact, arg_of) -> bool:
        """Enter the next stage (False: no stage left); ``arg_of(row)`` is the stage's
        argument of ``exact(arg, points)``, the exact cost of its start."""
        self.k += 1
        self.mode = "idle"
        if self.k >= len(self.prob.stages):
            return False
        self.stage = self.prob.stages[self.k]
        self.t0 = time.perf_counter()
        self.start = float(exact(arg_of(self), jnp.asarray(self.x, self.prob.model.mass.dtype)))
        self.best = [self.start, self.x.copy()]
        self.hist = [(0, self.start)]
        self.evals, self.steps, self.conv = 0, 0, False
        return True

    def record(self, evals: int, cost: float, evaluated: Callable[[], np.ndarray],
               done: bool, max_steps: int) -> bool:
        """One optimiser step's outcome; True when the stage is over (converged, or
        ``max_steps`` steps)."""
        self.evals, self.steps = evals, self.steps + 1
        if np.isfinite(cost) and cost < self.best[0]:
            self.best = [cost, evaluated().copy()]
        self.hist.append((self.evals, self.best[0]))
        self.conv = bool(done)
        return self.conv or self.steps >= max_steps

    def end_stage(self) -> None:
        st = self.stage
        self.stages.append(StageResult(st.name, st.columns, self.start, self.best[0],
                                       self.evals, self.hist, time.perf_counter() - self.t0,
                                       self.conv))
        self.x = self.best[1]

    def status(self) -> str:
        if self.mode == "idle":
            return f"{self.label} done"
        return (f"{self.label} {self.stage.name} {self.steps} "
                f"{self.best[0]:.4g}")


class _Lane:
    """The runs of one method in a batch: their optimiser states stacked (m rows), advanced
    by the method's vmapped steps (``_gradient._build_split``); a row's update is kept
    only where that row is due (``_keep``), so every run takes its own steps."""

    def __init__(self, method, rows: list[_Row], steps, f, dtype, stage_arg):
        self.method, self.rows, self.steps, self.f = method, rows, steps, f
        self.dtype, self.stage_arg = dtype, stage_arg
        m = len(rows)
        shape = rows[0].x.shape
        self.base = np.zeros((m, *shape))
        self.mask = np.zeros((m, *shape), bool)
        self.args: list = [None] * m
        self._inputs = None   # (base, mask, stage arguments) as device arrays, until a place
        self.y = self.state = self.stepsize = self.ls = self.finished = None

    def place(self, i: int) -> None:
        """Row ``i``'s current stage as its base, mask and stage argument."""
        r = self.rows[i]
        a, b = r.stage.columns
        self.base[i] = r.x
        self.mask[i] = False
        self.mask[i, :, a:b] = True
        self.args[i] = self.stage_arg(r)
        self._inputs = None

    def inputs(self):
        """``(base, mask, stage arguments)`` of every row, stacked; rebuilt only after a
        row's stage changed (:meth:`place`)."""
        if self._inputs is None:
            sp = jax.tree.map(lambda *xs: jnp.stack(xs), *self.args)
            self._inputs = jnp.asarray(self.base, self.dtype), jnp.asarray(self.mask), sp
        return self._inputs

    def due(self, mode: str) -> np.ndarray:
        return np.asarray([r.mode == mode for r in self.rows])

    def started(self, starting: np.ndarray) -> None:
        """The rows ``starting`` entered a stage: BFGS's state for them at its start (an
        LBFGSB row's state waits for its start's evaluation)."""
        if self.method != "bfgs" or not starting.any():
            return
        base, mask, sp = self.inputs()
        new = self.f["init"](base, base, mask, sp)
        self.y, self.state = new if self.y is None else _keep(jnp.asarray(starting), new,
                                                              (self.y, self.state))

    def points(self) -> np.ndarray:
        """Every row's next evaluation point (m, J, n): the line search's (LBFGSB) or the
        step's (BFGS); a starting LBFGSB row's stage start."""
        base, mask, sp = self.inputs()
        if self.method == "bfgs":
            return np.asarray(self.f["ask"](self.y, self.state, base, mask))
        if self.ls is None:
            return self.base.copy()
        pts = np.asarray(self.f["ask"](self.stepsize, self.ls, base, mask, sp))
        return np.where(self.due("start")[:, None, None], self.base, pts)

    def tell(self, ev, max_steps: int) -> list[int]:
        """The evaluation ``ev`` (smooth, exact, grad) of :meth:`points`; returns the rows
        whose stage ended."""
        return self._tell_bfgs(ev, max_steps) if self.method == "bfgs" else \
            self._tell_lbfgsb(ev, max_steps)

    def _tell_bfgs(self, ev, max_steps):
        base, mask, sp = self.inputs()
        searching = self.due("search")
        y, state, aux, evaluated, done = self.f["tell"](self.y, self.state, base, mask, sp, *ev)
        self.y, self.state = _keep(jnp.asarray(searching), (y, state), (self.y, self.state))
        aux, done = np.asarray(aux), np.asarray(done)
        ended = []
        for i in np.flatnonzero(searching):
            r = self.rows[i]
            if r.record(r.evals + 1, float(aux[i]), lambda i=i: np.asarray(evaluated[i]),
                        done[i], max_steps):
                ended.append(i)
        return ended

    def _tell_lbfgsb(self, ev, max_steps):
        f = self.f
        base, mask, sp = self.inputs()
        starting, searching = self.due("start"), self.due("search")
        if starting.any():  # the stage's start evaluated: the optimiser's state
            new = f["init"](base, base, mask, sp, *ev)
            self.y, self.state = new if self.y is None else _keep(
                jnp.asarray(starting), new, (self.y, self.state))
        ended, stepped = [], np.zeros(len(self.rows), bool)
        if searching.any():
            new = f["tell"](self.stepsize, self.ls, self.finished, base, mask, sp, *ev)
            self.stepsize, self.ls, self.finished = _keep(
                jnp.asarray(searching), new, (self.stepsize, self.ls, self.finished))
            stepped = searching & ~np.asarray(self.steps["live"](np.asarray(self.ls.done),
                                                                 np.asarray(self.finished)))
        if stepped.any():  # a line search ended: its step
            x1, state, aux, evaluated, done = f["finish"](self.y, self.state, base, mask, sp,
                                                          self.stepsize, self.ls)
            self.y, self.state = _keep(jnp.asarray(stepped), (x1, state), (self.y, self.state))
            aux, done = np.asarray(aux), np.asarray(done)
            nfe = np.asarray(self.state.num_fun_eval)
            for i in np.flatnonzero(stepped):
                r = self.rows[i]
                if r.record(int(nfe[i]), float(aux[i]), lambda i=i: np.asarray(evaluated[i]),
                            done[i], max_steps):
                    ended.append(i)
        begin = starting | (stepped & ~np.isin(np.arange(len(self.rows)), ended))
        for i in np.flatnonzero(starting):
            self.rows[i].mode = "search"
        if begin.any():  # the next line search
            new = f["begin"](self.y, self.state, base, mask, sp)
            fresh = (*new, np.zeros(len(self.rows), bool))
            keep = jnp.asarray(begin)
            self.stepsize, self.ls, self.finished = fresh if self.ls is None else _keep(
                keep, fresh, (self.stepsize, self.ls, self.finished))
            self.finished = np.asarray(self.finished)
        return ended


class _Batch:
    """The staged gradient runs of one physics (every method) as one batch: each call of
    the shared evaluation ``vg`` answers every run's next point, whether it is a BFGS step,
    an LBFGSB line-search iteration or an LBFGSB stage start, and each run then goes on by
    itself (its next iteration, step or stage), so no run waits for another's line search
    or stages. Every run takes the steps it takes alone; only the batch's rounding differs
    (``gradient_search`` alone calls the fused step)."""

    def __init__(self, jobs, max_steps: int, scenes: bool, reporter: Meter):
        self.jobs, self.max_steps, self.scenes, self.reporter = jobs, max_steps, scenes, reporter
        labels = list(jobs)
        p0 = jobs[labels[0]][0]
        self.dtype = p0.model.mass.dtype
        x = _clipped_starts(jobs)
        self.rows = {lab: _Row(lab, jobs[lab][0], x[lab]) for lab in labels}
        self.lanes: list[_Lane] = []
        for method in dict.fromkeys(jobs[lab][1] for lab in labels):
            steps, vg, exact = _split(p0, method, scenes)
            f, self.vg = _batched(method, steps, vg)
            self.exact = exact
            rows = [self.rows[lab] for lab in labels if jobs[lab][1] == method]
            self.lanes.append(_Lane(method, rows, steps, f, self.dtype, self._stage_arg))

    def _stage_arg(self, row: _Row):
        sp = stage_params(row.stage, dtype=self.dtype)
        if self.scenes:
            from ._scenes import scene_data

            return sp, scene_data(row.prob)
        return sp

    def _enter(self, lane: _Lane, i: int) -> bool:
        """Row ``i`` of ``lane`` into its next stage; False when it has none left."""
        r = lane.rows[i]
        if not r.begin_stage(self.exact, self._stage_arg):
            return False
        lane.place(i)
        r.mode = "start" if lane.method == "lbfgsb" else "search"
        return True

    def run(self, should_stop) -> dict[str, RunResult]:
        names = ", ".join(self.rows)
        self.reporter.phase(f"gradient batch: {len(self.rows)} runs ({names})")
        for lane in self.lanes:
            lane.started(np.asarray([self._enter(lane, i) for i in range(len(lane.rows))]))
        stopped, first = False, True
        while any(r.mode != "idle" for r in self.rows.values()):
            pts = [lane.points() for lane in self.lanes]
            sps = [lane.inputs()[2] for lane in self.lanes]
            sp = jax.tree.map(lambda *xs: jnp.concatenate(xs), *sps)
            ev = [np.asarray(a) for a in self.vg(np.concatenate(pts).astype(self.dtype),
                                                 sp)]
            if first:
                release_memory()  # the compilation's garbage, before the next program
                first = False
            at = 0
            for lane, p in zip(self.lanes, pts, strict=True):
                part = [a[at:at + len(p)] for a in ev]
                at += len(p)
                entered = np.zeros(len(lane.rows), bool)
                for i in lane.tell(part, self.max_steps):
                    lane.rows[i].end_stage()
                    entered[i] = self._enter(lane, i)
                lane.started(entered)
            self.reporter.status("gradient batch: " + " | ".join(
                r.status() for r in self.rows.values()))
            if should_stop is not None and should_stop():
                stopped = True
                break
        if stopped:
            for r in self.rows.values():
                if r.mode != "idle":
                    r.end_stage()
        return {lab: RunResult(self.jobs[lab][1], self.jobs[lab][0].strategy, r.x, r.stages,
                               interrupted=stopped) for lab, r in self.rows.items()}
