"""Run directory of an integrative-control recipe (``jaxbrach integrate``).

The same files as the other commands (``experiments._free_swing.write_run``):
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
from ..dynamics import absolute_angles
from ..experiments import half_step_check, swing_features, write_run
from ..io import atomic_write_text, to_toml, write_json
from ..sim import (
    Control,
    Trajectory,
    closest_approach,
    cut_at_event,
    first_crossing,
    merge_stability,
    stability,
    stability_warning,
)
from ._engine import IntegrateResult, join
from ._halfstep import replay

#: m, how far inside the grasp radius a located grasp's state is taken: the first
#: crossing of ``radius - GRASP_MARGIN_M``, some 2e-13 s after that of the radius, so
#: that every evaluation of the palm distance at it (they differ in the last bits) finds
#: the palm inside, ``write_run``'s reading of the cut run's samples too
GRASP_MARGIN_M = 1e-12


def _bar(scene) -> tuple[np.ndarray, float]:
    return np.asarray(scene.target_bar, float), float(scene.grasp_radius)


def locate_run(model, scene, parts: list[tuple[Trajectory, Control]], release: float
               ) -> tuple[dict, Trajectory]:
    """The run's grasp and closest approach, each located in the interval it happens in.

    ``parts`` are the intervals' ``(trajectory, control)`` in order (consecutive: each
    starts at the previous one's last sample). The grasp is the first interval's first
    entry of the palm into the grasp radius after ``release``, located by
    ``sim._events.first_crossing`` with that interval's control (the entry lies in
    ``(t[k-1], t[k]]`` of that interval's samples, so no search crosses an interval's
    end); a missed run's closest approach is the least of every interval's own
    ``closest_approach`` (a minimum at an interval's end is that sample's: neither
    interval's stepping is taken across it). Returns ``(feats, upto)``: the figures as
    ``experiments._free_swing.located_features`` gives them (``events = "located"``)
    and the joined run up to the sample before the grasp, then the grasp's state
    (``cut_at_event``; the whole run on a miss)."""
    target, radius = _bar(scene)
    trajs = [tr for tr, _ in parts]
    loc = None
    for i, (tr, ctl) in enumerate(parts):
        ev = first_crossing(model, tr, target, radius - GRASP_MARGIN_M, t_from=release,
                            **ctl._asdict())
        if ev is not None:
            upto = join(trajs[:i] + [cut_at_event(model, tr, ev, ctl)])
            loc = {"grasped": True, "grasp_time_s": ev[1], "closest_approach_m": radius,
                   "closest_approach_time_s": ev[1]}
            break
    if loc is None:
        upto = join(trajs)
        t_c, d_c = float("nan"), float("inf")
        for tr, ctl in parts:
            t_i, d_i, _ = closest_approach(model, tr, target, t_from=release,
                                           **ctl._asdict())
            if d_i < d_c:
                t_c, d_c = t_i, d_i
        loc = {"grasped": False, "grasp_time_s": float("nan"),
               "closest_approach_m": d_c if np.isfinite(d_c) else float("nan"),
               "closest_approach_time_s": t_c}
    feats = {k: v.item() for k, v in swing_features(model, scene, upto, release).items()}
    feats.update(loc, events="located")
    if loc["grasped"]:  # the trunk at the grasp's instant
        feats["trunk_at_closest_deg"] = float(np.degrees(
            absolute_angles(model, upto.q[-1])[model.trunk_link]))
    return feats, upto


def _features(model, scene, traj: Trajectory, control: Control, release: float) -> dict:
    """Outcome of one interval's trajectory (:func:`locate_run` on it alone): peak kinetic
    energy, highest COM after the lowest point, closest approach, grasp; up to the
    grasp."""
    f, _ = locate_run(model, scene, [(traj, control)], release)
    com = f["com_upswing_max_m"]
    return {"peak_kinetic_J": f["peak_kinetic_J"],
            "com_upswing_max_m": com if np.isfinite(com) else None,
            "closest_approach_m": f["closest_approach_m"],
            "closest_approach_time_s": f["closest_approach_time_s"],
            "grasped": bool(f["grasped"]),
            "grasp_time_s": f["grasp_time_s"] if f["grasped"] else None}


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
    half, _ = locate_run(model, scene, replay(result, 2), result.release)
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
                              **_features(model, scene, seg.reference,
                                          seg.reference_control, result.release)}
        d["outcome"] = _features(model, scene, seg.traj, seg.control, result.release)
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
