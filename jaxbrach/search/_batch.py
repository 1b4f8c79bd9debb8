"""Many searches of one config at once: greedy runs in lockstep, gradient runs as one batch
(issue 11 §3; used by ``compare`` and ``sweep``).

* :func:`greedy_runs` — staged greedy runs (``_run.greedy_run_steps``) advanced together
  by ``_lockstep.run_lockstep``: one batched physics call per round answers every live
  run's candidates, and each run decides exactly what it decides alone.
* :func:`gradient_runs` — staged gradient runs of one method (``_gradient``): the runs'
  stage ``k`` optimised together by one ``vmap`` of the method's jitted step over the
  runs (start points, frozen columns and stage weights are data), padded to the group's
  size so the program compiles once; LBFGSB's batch is split over the devices
  (``_devices.shard_batch``; optimistix's BFGS state has non-array leaves, so BFGS runs
  on one device). A row that converged is held: its record stops
  there, as ``gradient_search`` alone stops. Rows of a vmapped optimiser start as the
  run alone does but are not bitwise equal to it (the batch rounds differently, and the
  line search amplifies it: the 3-link runs agree to ~1e-7, tests/test_lockstep.py;
  after 3 LBFGSB steps of the 9-link compare's runs the costs differed from the runs
  alone by up to 19 %).

  Measured against each run alone, the runs spread over 2 host devices by one worker
  thread per device (scripts/bench_gradient_runs.py, results/bench/gradient_runs.md; the
  9-link compare's six LBFGSB runs, 3 steps each; LBFGSB's line search evaluates once per
  iteration under ``vmap`` too, ``_linesearch``): the batch ran in 3.4 s against 15.7 s
  (2 devices) and 17.9 s (one after another) once compiled, and compiled in 44 s against
  69 s (2 devices). A single 9-link rollout-with-gradient is latency-bound; six rows cost
  little more than one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._devices import shard_batch
from .._startup import drop_compiled_programs, release_memory
from ._gradient import _compiled, _exact_cost, stage_params
from ._lockstep import run_lockstep
from ._problem import SearchProblem
from ._progress import LockstepStatus, Reporter
from ._run import RunResult, StageResult, greedy_run_steps

GRAD_RTOL = GRAD_ATOL = 1e-6  # gradient_search's defaults


def greedy_runs(jobs: dict[str, tuple[SearchProblem, np.ndarray, dict]],
                reporter: Reporter | None = None, *, scenes: bool = False
                ) -> dict[str, RunResult]:
    """``{label: (problem, x0, run_greedy keyword arguments)}`` -> ``{label: RunResult}``,
    all in lockstep. ``scenes``: the problems' scenes are data (``_scenes``), so runs on
    different scenes of one physics share every batched call."""
    if scenes:
        from ._scenes import scene_rows

        jobs = {lab: (p, x0, {"rows_of": scene_rows, **kw}) for lab, (p, x0, kw) in
                jobs.items()}
    reporter = reporter or Reporter(False)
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
                  reporter: Reporter | None = None, scenes: bool = False,
                  drop_programs: bool = False) -> dict[str, RunResult]:
    """``{label: (problem, method, x0)}`` -> ``{label: RunResult}``; the runs of one method
    (and one physics) are batched (module docstring). ``scenes``: the problems' scenes are
    data (``_scenes.scene_compiled``), so runs on different scenes share a batch.
    ``drop_programs``: every compiled program is dropped before each method's batch
    (``_startup.drop_compiled_programs``; ``compare``)."""
    reporter = reporter or Reporter(False)
    groups: dict[tuple, list[str]] = {}
    for label, (prob, method, _) in jobs.items():
        groups.setdefault((method, id(_steps(prob, method, scenes)[1])), []).append(label)
    out: dict[str, RunResult] = {}
    for (method, _), labels in groups.items():
        if drop_programs:
            drop_compiled_programs()
        out.update(_group(method, {lab: jobs[lab] for lab in labels}, max_steps, should_stop,
                          reporter, scenes))
        if should_stop is not None and should_stop():
            break
    return out


def _steps(prob: SearchProblem, method: str, scenes: bool):
    """``(init, step, exact)`` of ``method``: the problem's own, or with the scene as data
    (the stage argument then is ``(stage params, scene data)``)."""
    if scenes:
        from ._scenes import scene_compiled

        return scene_compiled(prob, method, GRAD_RTOL, GRAD_ATOL)
    init, step, _ = _compiled(prob, method, GRAD_RTOL, GRAD_ATOL)
    return init, step, _exact_cost(prob)


_BATCHED: dict = {}  # method -> ((init, step), (batched init, batched step))


def _batched(method: str, init, step):
    """The batched ``(init, step)`` of one method's compiled steps. The last pair made per
    method is kept, so that another ``gradient_runs`` call on the same config (and batch
    size) reuses its programs instead of compiling them again; one pair per method, so that
    a process going through many configs does not keep every config's programs. LBFGSB's
    state is arrays only: its batch is split over the devices; optimistix's BFGS state
    holds non-array leaves: one device."""
    kept = _BATCHED.get(method)
    if kept is None or kept[0][0] is not init or kept[0][1] is not step:
        if method == "lbfgsb":
            pair = (shard_batch(jax.vmap(init)), shard_batch(jax.vmap(step)))
        else:
            pair = (eqx.filter_jit(eqx.filter_vmap(init)), eqx.filter_jit(eqx.filter_vmap(step)))
        kept = _BATCHED[method] = ((init, step), pair)
    return kept[1]


def _group(method, jobs, max_steps, should_stop, reporter, scenes=False
           ) -> dict[str, RunResult]:
    labels = list(jobs)
    probs = [jobs[lab][0] for lab in labels]
    p0 = probs[0]
    dtype = p0.model.mass.dtype
    init, step, exact = _steps(p0, method, scenes)
    if scenes:
        from ._scenes import scene_data

        def arg(lab, sp):
            return (sp, scene_data(jobs[lab][0]))
    else:
        def arg(lab, sp):
            return sp
    vinit, vstep = _batched(method, init, step)
    lim = np.asarray([float(p0.model.torque_limit[j]) for j in p0.joints])[:, None]
    x = {lab: np.clip(np.asarray(jobs[lab][2], float), -lim, lim) for lab in labels}
    stages: dict[str, list[StageResult]] = {lab: [] for lab in labels}
    size = len(labels)
    n_stages = max(len(p.stages) for p in probs)
    stopped = False
    for k in range(n_stages):
        active = [lab for lab, p in zip(labels, probs, strict=True) if k < len(p.stages)]
        if not active or stopped:
            break
        reporter.phase(f"{method} batch: stage {k + 1}/{n_stages} of {len(active)} runs "
                       f"({', '.join(active)})")
        t0 = time.perf_counter()
        rows = active + [active[0]] * (size - len(active))  # pad: one compiled size
        pst = {lab: jobs[lab][0].stages[k] for lab in active}
        base = np.stack([x[lab] for lab in rows])
        mask = np.zeros(base.shape, bool)
        for i, lab in enumerate(rows):
            a, b = pst[lab].columns
            mask[i, :, a:b] = True
        sps = [arg(lab, stage_params(pst[lab], dtype=dtype)) for lab in rows]
        sp = jax.tree.map(lambda *xs: jnp.stack(xs), *sps)
        start = {lab: float(exact(sps[i], jnp.asarray(base[i], dtype)))
                 for i, lab in enumerate(active)}
        best = {lab: [start[lab], x[lab].copy()] for lab in active}
        hist = {lab: [(0, start[lab])] for lab in active}
        evals = {lab: 0 for lab in active}
        iters = {lab: 0 for lab in active}
        conv = {lab: False for lab in active}
        base_j, mask_j = jnp.asarray(base, dtype), jnp.asarray(mask)
        y, state = vinit(base_j, base_j, mask_j, sp)
        release_memory()  # init's compilation garbage, before the step compiles
        for it in range(1, max_steps + 1):
            live = [lab for lab in active if not conv[lab]]
            if not live:
                break
            y, state, aux, evaluated, done = vstep(y, state, base_j, mask_j, sp)
            aux, done = np.asarray(aux), np.asarray(done)
            nfe = np.asarray(state.num_fun_eval) if method == "lbfgsb" else None
            ev_pts = None
            for i, lab in enumerate(active):
                if conv[lab]:
                    continue
                iters[lab] = it
                evals[lab] = int(nfe[i]) if nfe is not None else evals[lab] + 1
                c = float(aux[i])
                if np.isfinite(c) and c < best[lab][0]:
                    if ev_pts is None:
                        ev_pts = np.asarray(evaluated)
                    best[lab] = [c, ev_pts[i].copy()]
                hist[lab].append((evals[lab], best[lab][0]))
                if bool(done[i]):
                    conv[lab] = True
            reporter.status(f"{method} batch stage {k + 1}: step {it}/{max_steps} | " +
                            " | ".join(f"{lab} {best[lab][0]:.4g}" for lab in active))
            if should_stop is not None and should_stop():
                stopped = True
                break
        wall = time.perf_counter() - t0
        for lab in active:
            st = pst[lab]
            stages[lab].append(StageResult(st.name, st.columns, start[lab], best[lab][0],
                                           evals[lab], hist[lab], wall, conv[lab]))
            x[lab] = best[lab][1]
    return {lab: RunResult(method, jobs[lab][0].strategy, x[lab], stages[lab],
                           interrupted=stopped) for lab in labels}
