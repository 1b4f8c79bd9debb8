"""Run directory of an integrative-control recipe (thesis Chapter 7; ``jaxbrach integrate``).

The same files as the other commands (:func:`~jaxbrach.runs.write_run`):
``summary.json`` (peak kinetic energy, highest COM after the lowest point, closest
approach, grasp, ...), ``trajectory.npz``, ``energy_distance.png``, ``strobe.png``,
``model.toml``; ``config.toml`` is the resolved recipe. Beside them:

* ``start.toml`` — the resolved start experiment (pose, bars);
* ``controller_<k>.toml`` — the resolved tailored controller of interval k;
* ``points/interval<k>_<role>.json`` — every control-point set the recipe made
  (``played``: what the interval played; ``transferred``: fitted to the tailored torque;
  ``searched``: the heuristic search's result), in the control-point file format;
* ``states/interval<k>_start.json`` — the state each interval inherited (the kinematic
  database of §7.1) and ``states/final.json``.

``summary.json`` adds the recipe (code, kind, Table 7.1 verdict), each interval's
control, start state, search statistics and, for parallel intervals, the first
control's own outcome on the interval (``reference``).

The grasp and the closest approach are located between samples (``events =
"located"``, :func:`locate_run`): each in the interval it happens in, by re-stepping
that interval's own control (``Segment.control``) from the sample before; the half-step
check locates them the same way in the recipe replayed at ``dt / 2`` (``_halfstep``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..control import save_control_points, save_state
from ..experiments import (
    half_step_check,
)
from ..integrate import IntegrateResult, grasp_features, half_step_replay, locate_run
from ..io import atomic_write_text, to_toml, write_json
from ..sim import (
    merge_stability,
    stability,
    stability_warning,
)
from ._experiment import write_run


def write_integrate_run(out: str | Path, result: IntegrateResult, *, wall_time_s=None
                        ) -> dict:
    """Write the run directory of ``result`` (module docstring); returns the summary."""
    out = Path(out)
    cfg = result.config
    model, scene = cfg.model, cfg.scene
    rec = cfg.recipe
    exp = dataclasses.replace(cfg.experiment, name=cfg.name, kind="integrate", dt=cfg.dt,
                              release=result.release, controller=None, source=cfg.source)
    title = f"{rec.code} ({rec.kind} {rec.first} + {rec.second}): {cfg.name}"
    parts = [(seg.traj, seg.control) for seg in result.segments]
    feats, upto = locate_run(model, scene, parts, result.release)
    half, _ = locate_run(model, scene, half_step_replay(result, 2), result.release)
    # write_run reads the run up to the located grasp (its last sample the grasp's state,
    # inside the radius by GRASP_MARGIN_M); the located figures replace its sampled ones
    summary = write_run(out, exp, upto, title=title, thesis=cfg.table81)
    summary.update(feats, n_steps=int(result.traj.t.shape[0] - 1))
    # RK4 stability, interval by interval with each interval's control, up to the grasp
    grasp_t = feats["grasp_time_s"] if feats["grasped"] else None
    st = merge_stability([
        stability(model, ctl.controller, ctl.params, tr, cfg.dt, hold=ctl.hold,
                  limits=ctl.limits, t_end=grasp_t)
        for tr, ctl in parts if grasp_t is None or float(tr.t[0]) < grasp_t])
    summary["integration"]["stability"] = st
    warn = stability_warning(st, cfg.name)
    if warn:
        summary["warnings"] = [*summary.get("warnings", []), warn]
    items = list(summary.items())
    at = list(summary).index("integration") + 1  # where write_run puts the check
    summary = dict(items[:at] + [("half_step_check", {
        "dt_s": cfg.dt / 2, **half_step_check(feats, half)})] + items[at:])
    atomic_write_text(out / "start.toml", to_toml(
        cfg.experiment.resolved("model.toml"), header=f"resolved from {cfg.start_path}"))
    atomic_write_text(out / "config.toml", to_toml(
        cfg.resolved(), header=f"resolved from {cfg.source} (thesis Table 7.1: {rec.code})"))
    intervals, files, states = [], [], []
    for seg in result.segments:
        iv = seg.spec
        k = iv.index
        t0, q0, qd0 = seg.start
        sname = f"states/interval{k}_start.json"
        save_state(out / sname, model, t0, q0, qd0,
                   {"recipe": cfg.source, "interval": k,
                    "inherited_from": f"interval {k - 1}" if k else "start experiment"})
        states.append(sname)
        d = {"index": k, "t_start_s": iv.t0, "t_end_s": iv.t1, "control": iv.control,
             "start_state": {"file": sname, "q_deg": np.degrees(np.asarray(q0)).tolist(),
                             "qd_deg_s": np.degrees(np.asarray(qd0)).tolist()}}
        if iv.controls:
            d["controls"] = list(iv.controls)
        if iv.controller is not None:
            cname = f"controller_{k}.toml"
            atomic_write_text(out / cname, to_toml(iv.controller.resolved(),
                                                   header=f"resolved from {iv.controller_path}"))
            d["controller"] = cname
        if iv.mode:
            d["mode"] = iv.mode
            if iv.tailored_joints:
                d["tailored_joints"] = list(iv.tailored_joints)
        if iv.points is not None and iv.points.edits:
            d["edits"] = len(iv.points.edits)
        pts = {}
        for role, cp in seg.points.items():
            name = f"points/interval{k}_{role}.json"
            save_control_points(out / name, cp, model, {
                "made_by": f"jaxbrach integrate ({rec.code}, {role})", "config": cfg.source,
                "interval": k, "control": iv.label, "quick": result.quick})
            pts[role] = name
            files.append(name)
        if pts:
            d["control_points"] = pts
        if seg.search is not None:
            d["search"] = seg.search
        if seg.reference is not None:
            first = iv.controls[0] if iv.controls else "tailored"
            d["reference"] = {"control": f"{first} alone on the interval",
                              **grasp_features(model, scene, seg.reference,
                                          seg.reference_control, result.release)}
        d["outcome"] = grasp_features(model, scene, seg.traj, seg.control, result.release)
        intervals.append(d)
    tN = float(result.traj.t[-1])
    save_state(out / "states/final.json", model, tN, result.traj.q[-1], result.traj.qd[-1],
               {"recipe": cfg.source, "interval": len(result.segments) - 1})
    states.append("states/final.json")
    summary.update({
        "recipe": {"code": rec.code, "kind": rec.kind, "first": rec.first,
                   "second": rec.second, "verdict": rec.verdict, "name": cfg.name,
                   "description": cfg.description, "config": cfg.source},
        "quick": result.quick, "duration_s": cfg.duration, "intervals": intervals,
        "control_point_files": files, "state_files": states,
    })
    if wall_time_s is not None:
        summary["wall_time_s"] = float(wall_time_s)
    write_json(out / "summary.json", summary)
    return summary
