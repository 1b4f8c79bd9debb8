"""Many searches of one config at once: greedy runs in lockstep, gradient runs as one batch
(issue 11 §3; used by ``compare`` and ``sweep``).

* :func:`greedy_runs` — staged greedy runs (``_run.greedy_run_steps``) advanced together
  by ``_lockstep.run_lockstep``: one batched physics call per round answers every live
  run's candidates, and each run decides exactly what it decides alone.
* :func:`gradient_runs` — staged gradient runs of one method (``_gradient``): the runs'
  stage ``k`` optimised together, every batch padded to the largest one's rows (start
  points, frozen columns and stage weights are data), so that each program compiles once.
  The objective is evaluated *outside* the optimisers' steps (``_gradient._build_split``):
  one batched rollout-with-gradient ``vg``, split over the devices
  (``_devices.shard_batch``), serves BFGS's steps, LBFGSB's start and every iteration of
  LBFGSB's line search (driven from here, :func:`_lbfgsb_step`), so the 9-link rollout
  with its gradient compiles once per compare instead of three times (BFGS's step,
  LBFGSB's init and step), and the optimisers' own programs hold no rollout. LBFGSB's
  steps are split over the devices too; optimistix's BFGS state has non-array leaves, so
  its steps run on one device (they are small). A row that converged is held: its record
  stops there, as ``gradient_search`` alone stops. Rows of a batch start as the run alone
  does (``gradient_search``, the fused step) but are not bitwise equal to it (the batch
  rounds differently, and the line search amplifies it: the 3-link runs agree to ~1e-7
  after 3 steps, tests/test_lockstep.py; after 60 steps per stage the 9-link compare's
  rows end at different points, with the same grasps).

  Measured on ``jaxbrach --no-cache compare nine_link`` (process wall, 2 host devices,
  one after the other in one hour): 142 s and 1145 MB peak with the evaluation outside
  the steps, against 173 s and 1386 MB with the fused steps; the batches compiled one
  rollout-with-gradient program (tracing 6.8 s, XLA 12.5 s; ``JAX_LOG_COMPILES``)
  against three (BFGS step 5.6 + 11.5 s, LBFGSB init 6.6 + 12.3 s, step 2.6 + 15.8 s).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._compile import gradient_options
from .._devices import shard_batch
from .._startup import drop_compiled_programs, release_memory
from ._gradient import split_steps, stage_params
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
    (and one physics) are batched (module docstring), every batch padded to the largest
    one's rows, so that all batches of one physics share one compiled evaluation.
    ``scenes``: the problems' scenes are data (``_scenes.scene_split``), so runs on
    different scenes share a batch. ``drop_programs``: every compiled program is dropped
    before the batches (``_startup.drop_compiled_programs``; ``compare``: its greedy
    phase's programs)."""
    reporter = reporter or Reporter(False)
    groups = _groups(jobs, scenes)
    if not groups:
        return {}
    size = max(len(labels) for labels in groups.values())
    if drop_programs:
        drop_compiled_programs()
    out: dict[str, RunResult] = {}
    for (method, _), labels in groups.items():
        out.update(_group(method, {lab: jobs[lab] for lab in labels}, max_steps, should_stop,
                          reporter, scenes, size))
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


def _groups(jobs, scenes: bool) -> dict[tuple, list[str]]:
    """The batches of ``jobs``: ``{(method, physics): labels}``, in the jobs' order."""
    groups: dict[tuple, list[str]] = {}
    for label, (prob, method, _) in jobs.items():
        groups.setdefault((method, id(_split(prob, method, scenes)[1])), []).append(label)
    return groups


_BATCHED: dict = {}  # (method, steps) -> batched steps; (vg,) -> batched vg


def _batched(method: str, steps: dict, vg):
    """The batched steps of one method (``_gradient._build_split``) and the batched
    evaluation. The last ones made per method (and for the evaluation) are kept, so that
    another ``gradient_runs`` call on the same config reuses their programs instead of
    compiling them again; one set per method, so that a process going through many
    configs does not keep every config's programs. The evaluation's batch is split over
    the devices (``_devices.shard_batch``), and so are LBFGSB's steps (arrays only);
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


def _stage_inputs(jobs, x, k: int, size: int, dtype, scenes: bool):
    """Stage ``k``'s batch of ``size`` rows (the active runs, padded with the first):
    ``(active labels, stages by label, base (size, J, n), mask, per-row stage arguments,
    stacked)``."""
    labels = list(jobs)
    active = [lab for lab in labels if k < len(jobs[lab][0].stages)]
    rows = active + [active[0]] * (size - len(active))  # pad: one compiled size
    pst = {lab: jobs[lab][0].stages[k] for lab in active}
    base = np.stack([x[lab] for lab in rows])
    mask = np.zeros(base.shape, bool)
    for i, lab in enumerate(rows):
        a, b = pst[lab].columns
        mask[i, :, a:b] = True
    if scenes:
        from ._scenes import scene_data

        sps = [(stage_params(pst[lab], dtype=dtype), scene_data(jobs[lab][0])) for lab in rows]
    else:
        sps = [stage_params(pst[lab], dtype=dtype) for lab in rows]
    sp = jax.tree.map(lambda *xs: jnp.stack(xs), *sps)
    return active, pst, base, mask, sps, sp


def _group(method, jobs, max_steps, should_stop, reporter, scenes=False, size=None
           ) -> dict[str, RunResult]:
    """The runs of one batch (``size`` rows, default one per run), stage by stage."""
    labels = list(jobs)
    probs = [jobs[lab][0] for lab in labels]
    p0 = probs[0]
    dtype = p0.model.mass.dtype
    steps, vg, exact = _split(p0, method, scenes)
    f, vg = _batched(method, steps, vg)
    x = _clipped_starts(jobs)
    stages: dict[str, list[StageResult]] = {lab: [] for lab in labels}
    size = size or len(labels)
    n_stages = max(len(p.stages) for p in probs)
    stopped = False
    for k in range(n_stages):
        if stopped or not any(k < len(p.stages) for p in probs):
            break
        active, pst, base, mask, sps, sp = _stage_inputs(jobs, x, k, size, dtype, scenes)
        reporter.phase(f"{method} batch: stage {k + 1}/{n_stages} of {len(active)} runs "
                       f"({', '.join(active)})")
        t0 = time.perf_counter()
        base_j, mask_j = jnp.asarray(base, dtype), jnp.asarray(mask)
        start = {lab: float(exact(sps[i], jnp.asarray(base[i], dtype)))
                 for i, lab in enumerate(active)}
        best = {lab: [start[lab], x[lab].copy()] for lab in active}
        hist = {lab: [(0, start[lab])] for lab in active}
        evals = {lab: 0 for lab in active}
        conv = {lab: False for lab in active}
        if method == "lbfgsb":
            y, state = f["init"](base_j, base_j, mask_j, sp, *vg(base, sp))
        else:
            y, state = f["init"](base_j, base_j, mask_j, sp)
        release_memory()  # the compilation's garbage, before the next program compiles
        for it in range(1, max_steps + 1):
            live = [lab for lab in active if not conv[lab]]
            if not live:
                break
            if method == "lbfgsb":
                y, state, aux, evaluated, done = _lbfgsb_step(f, vg, y, state, base_j, mask_j,
                                                              sp, steps["live"])
            else:
                pts = np.asarray(f["ask"](y, state, base_j, mask_j))
                ev = [np.asarray(a) for a in vg(pts, sp)]
                y, state, aux, evaluated, done = f["tell"](y, state, base_j, mask_j, sp, *ev)
            aux, done = np.asarray(aux), np.asarray(done)
            nfe = np.asarray(state.num_fun_eval) if method == "lbfgsb" else None
            ev_pts = None
            for i, lab in enumerate(active):
                if conv[lab]:
                    continue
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


def _lbfgsb_step(f, vg, x, state, base, mask, sp, live):
    """One batched LBFGSB iteration (``_gradient._build_split``): the line search driven
    from here, every row's evaluation in one ``vg`` call per search iteration, until no
    row's search goes on (as ``vmap`` of its ``while_loop`` runs)."""
    stepsize, ls = f["begin"](x, state, base, mask, sp)
    finished = np.zeros(base.shape[0], bool)
    while np.any(live(np.asarray(ls.done), finished)):
        pts = np.asarray(f["ask"](stepsize, ls, base, mask, sp))  # as BFGS passes them:
        # one compiled vg for both (an argument's placement is part of a program's key)
        stepsize, ls, finished = f["tell"](stepsize, ls, finished, base, mask, sp,
                                           *vg(pts, sp))
        finished = np.asarray(finished)
    return f["finish"](x, state, base, mask, sp, stepsize, ls)

