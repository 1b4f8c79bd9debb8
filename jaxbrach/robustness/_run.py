"""Every method on many scenes at once: the rollouts of all scenes as one ``vmap``, the
searches of all scenes in lockstep, and what is measured of each rollout.

Scenes, starts and models are pytrees, so the free swings, the tailored runs and the
replayed plans of every scene are one batched rollout per time step
(:func:`batch_simulate`). :func:`run_searches` advances every greedy search of every
method and scene together with the scene as data (``search.greedy_runs``, paired mode;
each search decides exactly what it decides alone), then each optimiser's gradient runs
of every scene as one batch (``search.gradient_runs``); ``lockstep=False`` runs them one
by one instead (the reference of ``scripts/bench_robustness.py``).

Measured per rollout (:func:`measure`; events located between samples): grasped (palm
within the grasp radius R after the release), the grasp time, the closest approach over
the whole rollout (not stopped at the grasp, so a miss shows by how much and a grasp how
deep), the margin = closest / R, the peak kinetic energy up to the grasp, the trunk's
angle from the vertical at the grasp, and whether the grasp came on the first pass
(before the swing first turns back). Success (:func:`success`) = grasped with margin <=
the required margin.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..control import open_loop
from ..dynamics import center_of_mass_velocity
from ..experiments import (
    FreeSwingConfig,
    palm_distance_series,
    swing_features,
)
from ..search import (
    Budget,
    gradient_runs,
    greedy_runs,
    run_gradient,
    run_greedy,
)
from ..sim import Control, closest_approach, locate_swing, simulate_steps

SEARCHES = ("greedy", "bfgs", "lbfgsb", "greedy_tailored", "lbfgsb_tailored")
DEFAULT_SEARCHES = ("greedy", "lbfgsb")


# ---------------------------------------------------------------- batched rollouts

def _stack(items):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *items)


def _unstack(tree, n: int):
    return [jax.tree_util.tree_map(lambda x, i=i: x[i], tree) for i in range(n)]


def batch_simulate(runs: list[tuple]) -> list:
    """Trajectories of ``runs``, each ``(model, q0, qd0, dt, n_steps, controller, params,
    hold)``: runs that share ``(dt, n_steps, controller)`` go through one ``vmap``-ed
    rollout (their models, starts, params and holding bars stacked as pytrees)."""
    out: list = [None] * len(runs)
    groups: dict = {}
    for i, r in enumerate(runs):
        groups.setdefault((float(r[3]), int(r[4]), r[5]), []).append(i)
    for (dt, n_steps, controller), idx in groups.items():
        m0 = runs[idx[0]][0]
        dtype = m0.mass.dtype
        args = _stack([(runs[i][0], jnp.asarray(runs[i][1], dtype),
                        jnp.asarray(runs[i][2], dtype), runs[i][6], runs[i][7]) for i in idx])

        def one(m, q0, qd0, params, hold, _dt=dt, _n=n_steps, _c=controller, _d=dtype):
            return simulate_steps(m, q0, qd0, jnp.asarray(_dt, _d), params, hold,
                             jnp.asarray(0.0, _d), n_steps=_n, controller=_c)

        trajs = jax.vmap(one)(*args)
        for i, tr in zip(idx, _unstack(trajs, len(idx)), strict=True):
            out[i] = tr
    return out


def experiment_run(cfg: FreeSwingConfig) -> tuple:
    """``cfg`` as a :func:`batch_simulate` run."""
    controller, params = cfg.controller_params()
    return (cfg.model, cfg.q0, cfg.qd0, cfg.dt, int(round(cfg.duration / cfg.dt)), controller,
            params, cfg.hold())


def plan_run(problem, points) -> tuple:
    """Control points ``points`` (J, n) played open loop on ``problem``'s start."""
    return (problem.model, problem.q0, problem.qd0, problem.dt, problem.n_steps, open_loop,
            problem.control_points(points), problem.hold)


# ---------------------------------------------------------------- measurements

def run_control(run: tuple) -> Control:
    """What a :func:`batch_simulate` run is simulated with (to locate its events)."""
    return Control(run[5], run[6], run[7])


def measure(model, scene, traj, release: float = 0.0, control: Control | None = None
            ) -> dict:
    """The per-cell measurements of the module docstring (floats and bools); with
    ``control`` (what ``traj`` was simulated with) the grasp and the closest approach over
    the whole rollout are located between samples (``sim._events``)."""
    f = swing_features(model, scene, traj, release)
    t = np.asarray(traj.t)
    d = np.asarray(palm_distance_series(model, scene, traj))
    after = t >= release - 1e-12
    dd = np.where(after & np.isfinite(d), d, np.inf)
    i = int(np.argmin(dd))
    closest, t_closest = float(dd[i]), float(t[i])
    grasped, tg = bool(f["grasped"]), float(f["grasp_time_s"])
    if control is not None:
        target, radius = np.asarray(scene.target_bar), float(scene.grasp_radius)
        loc = locate_swing(model, target, radius, traj, control, t_from=release)
        grasped, tg = loc["grasped"], loc["grasp_time_s"]
        t_closest, closest, _ = closest_approach(model, traj, target, t_from=release,
                                                 **control._asdict())
    vx = np.asarray(jax.vmap(lambda q, qd: center_of_mass_velocity(model, q, qd)[0])(
        traj.q, traj.qd))
    on = np.cumsum((t > release) & (vx > 0)) > 0
    back = on & (vx < 0)
    t_back = float(t[np.argmax(back)]) if back.any() else math.inf
    radius = float(scene.grasp_radius)
    return {"grasped": grasped, "grasp_time_s": tg if grasped else None,
            "closest_m": closest, "closest_time_s": t_closest,
            "margin": closest / radius,
            "peak_kinetic_J": float(f["peak_kinetic_J"]),
            "trunk_deg": float(f["trunk_at_closest_deg"]),
            "first_pass": bool(grasped and tg < t_back),
            "ok": bool(np.isinf(float(traj.failed_at)))}


# ---------------------------------------------------------------- scenes


# ---------------------------------------------------------------- the run


def run_searches(jobs: dict, budget: Budget, checkpoints: Path, stop, reporter, timing: dict,
                 *, lockstep: bool = True, resume: bool = False) -> dict:
    """``{(method, scene): (problem, algorithm, x0)} -> {(method, scene): RunResult}``.

    ``lockstep``: every greedy search of every method and scene advances together
    (``_batch.greedy_runs`` with the scene as data: one batched physics call per round),
    then the gradient runs of each optimiser over every scene and strategy are one
    ``vmap``-ed batch (``_batch.gradient_runs``, ``scenes=True``). Otherwise each search
    runs alone, scene by scene (``run_greedy`` / ``run_gradient``), as a reference. Wall
    times of the phases go into ``timing``; greedy searches checkpoint into
    ``checkpoints/<method>@<scene>.json`` (``resume`` continues them)."""
    greedy = {k: v for k, v in jobs.items() if v[1] == "greedy"}
    grad = {k: v for k, v in jobs.items() if v[1] != "greedy"}
    out: dict = {}
    t = time.perf_counter()
    if lockstep:
        kw = {f"{m}@{lab}": (prob, x0, dict(
            max_rounds=budget.max_rounds, mode="paired", should_stop=stop, resume=resume,
            checkpoint_path=checkpoints / f"{m}@{lab}.json"))
            for (m, lab), (prob, _, x0) in greedy.items()}
        if kw:
            checkpoints.mkdir(parents=True, exist_ok=True)
        timing["greedy_resumed"] = sum(resume and Path(v[2]["checkpoint_path"]).exists()
                                       for v in kw.values())
        res = greedy_runs(kw, reporter, scenes=True)
        out.update({tuple(k.split("@", 1)): r for k, r in res.items()})
    else:
        for (m, lab), (prob, _, x0) in greedy.items():
            reporter.phase(f"{m} on {lab} (alone)")
            out[(m, lab)] = run_greedy(prob, x0, max_rounds=budget.max_rounds, mode="paired",
                                       should_stop=stop)
            if stop():
                break
    timing["greedy_s"] = time.perf_counter() - t
    timing["greedy_searches"] = len(greedy)
    t = time.perf_counter()
    if not stop():
        if lockstep:
            res = gradient_runs({f"{m}@{lab}": (prob, algo, x0) for (m, lab), (prob, algo, x0)
                                 in grad.items()}, max_steps=budget.max_steps,
                                should_stop=stop, reporter=reporter, scenes=True)
            out.update({tuple(k.split("@", 1)): r for k, r in res.items()})
        else:
            for (m, lab), (prob, algo, x0) in grad.items():
                reporter.phase(f"{m} on {lab} (alone)")
                out[(m, lab)] = run_gradient(prob, x0, method=algo,
                                             max_steps=budget.max_steps, should_stop=stop)
                if stop():
                    break
    timing["gradient_s"] = time.perf_counter() - t
    timing["gradient_runs"] = len(grad)
    for k, r in out.items():  # an interrupted search's checkpoint stays, for --resume
        if not r.interrupted:
            (checkpoints / f"{k[0]}@{k[1]}.json").unlink(missing_ok=True)
    return out


def success(rec: dict, f_req: float) -> bool:
    return bool(rec["grasped"] and rec["margin"] <= f_req)




