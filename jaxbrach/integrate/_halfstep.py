"""An integrative-control result played again at half the step (the half-step check of
``experiments._accuracy``): every interval's control as it was played — the tailored PD,
the played (or searched) control points, the real-parallel mix — from the state the
previous half-step interval ended in, nothing searched again."""

from __future__ import annotations

from ..control._points import open_loop
from ..control._tailored import tailored_controller
from ..sim._integrate import Trajectory, simulate
from ..sim._solvers import RK4
from ._controllers import real_parallel, real_parallel_controller
from ._engine import IntegrateResult, _hold, join


def _played(result: IntegrateResult, seg):
    """``(controller, params)`` the segment played."""
    cfg, iv = result.config, seg.spec
    model = cfg.model
    if iv.control == "tailored":
        return tailored_controller, (model, iv.controller.params(model, cfg.scene))
    if iv.control == "real_parallel":
        tp = iv.controller.params(model, cfg.scene)
        return real_parallel_controller, real_parallel(
            model, tp, seg.points["played"], iv.mode,
            [model.index(j) for j in iv.tailored_joints])
    return open_loop, seg.points.get("played", seg.points.get("searched"))


def half_step_replay(result: IntegrateResult) -> Trajectory:
    """The whole recipe's trajectory at ``dt / 2`` (module docstring)."""
    cfg = result.config
    q, qd = result.segments[0].start[1], result.segments[0].start[2]
    trajs = []
    for seg in result.segments:
        iv = seg.spec
        controller, params = _played(result, seg)
        tr = simulate(cfg.model, q, qd, solver=RK4(cfg.dt / 2), n_steps=2 * iv.n_steps, chunks=2,
                      controller=controller, params=params, hold=_hold(cfg, iv), t0=iv.t0)
        trajs.append(tr)
        q, qd = tr.q[-1], tr.qd[-1]
    return join(trajs)
