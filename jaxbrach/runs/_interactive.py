"""An interactive-control run's directory (thesis §8.4; ``jaxbrach interactive``).

``write_run``'s files (``summary.json``, ``energy_distance.png``, ``strobe.png``,
``trajectory.npz``, ``config.toml``, ``model.toml``) plus ``points/start.json`` and
``points/edited.json``, ``edit_log.json`` (a copy), ``stages.png`` (a strobe after every
backup of the log and at its end: the stages of thesis Figs 8.25-8.26) and in the summary
the edit counts, each stage's outcome, the path of the grasping arm, the fastest joint
and any joint beyond its range, all from the release to the grasp.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from .._configs import display_path
from ..control import open_loop, save_control_points
from ..edit import (
    InteractiveConfig,
    interactive_features,
    open_interactive_session,
    stages,
)
from ..experiments import (
    table81_row,
)
from ..sim import RK4, Control, simulate
from ._experiment import scene_bars, strobe_frames, write_run


def _edit_counts(log: dict) -> dict:
    per: dict[str, int] = {}
    for op in log["ops"]:
        if op["op"] in ("raise", "lower"):
            per[op["joint"]] = per.get(op["joint"], 0) + 1
    return {"ops": len(log["ops"]), "raise_lower": sum(per.values()), "per_joint": per,
            "backups": sum(op["op"] == "backup" for op in log["ops"]),
            "restores": sum(op["op"] == "restore" for op in log["ops"])}


def run_interactive(cfg: InteractiveConfig, out) -> dict:
    """Replay the log, simulate every stage and the result, write the run directory
    (module docstring); returns the summary."""
    from ..io import atomic_write_text, plot_strobe_stages, to_toml, write_json

    out = Path(out)
    session = open_interactive_session(cfg)
    traj = session.trajectory
    exp = dataclasses.replace(cfg.experiment, name=cfg.name, kind="interactive", dt=cfg.dt,
                              duration=cfg.duration, controller=None, source=cfg.source)
    title = f"interactive control: {cfg.name} ({cfg.model.name})"
    half = simulate(session.model, session._q0, session._qd0, solver=RK4(session.dt / 2),
                    n_steps=2 * session.n_steps, chunks=2, controller=open_loop,
                    params=session.control_points, hold=session._hold)  # half-step check
    summary = write_run(out, exp, traj, title=title, half_step=half,
                        thesis=table81_row(cfg.model.name, cfg.table81),
                        control=Control(open_loop, session.control_points, session._hold))
    summary.update(interactive_features(cfg, traj))
    atomic_write_text(out / "config.toml", to_toml(
        cfg.resolved(), header=f"resolved from {display_path(cfg.source)}"))
    model, scene = cfg.model, cfg.scene
    start = session.start_cp
    save_control_points(out / "points/start.json", start, model,
                        {"made_by": "jaxbrach interactive (the starting set)",
                         "file": display_path(cfg.start_path)})
    save_control_points(out / "points/edited.json", session.control_points, model,
                        {"made_by": "jaxbrach interactive (the edit log replayed)",
                         "start": display_path(cfg.start_path),
                         "edit_log": display_path(cfg.log_path)})
    atomic_write_text(out / "edit_log.json", json.dumps(cfg.log, indent=2) + "\n")
    st_rows, panels = [], []
    for k, st in enumerate(stages(cfg)):
        tr = session.run_points(st["points"])
        f = interactive_features(cfg, tr)
        st_rows.append({"stage": k + 1, "after_ops": st["after_ops"], "note": st["note"],
                        **{key: f[key] for key in ("peak_kinetic_J", "com_upswing_max_m",
                                                   "closest_approach_m", "grasped",
                                                   "grasp_time_s", "over_head")}})
        t_last = f["grasp_time_s"] if f["grasped"] else float(tr.t[-1])
        label = f"({chr(ord('a') + k)}) {st['note'] or 'stage ' + str(k + 1)}"
        outcome = (f"grasp at {f['grasp_time_s']:.3f} s" if f["grasped"]
                   else f"miss, closest {f['closest_approach_m']:.3f} m")
        panels.append((f"{label}\n{st['after_ops']} ops; {outcome}",
                       strobe_frames(model, tr, t_last)[0]))
    plot_strobe_stages(out / "stages.png", panels, scene_bars(model, scene),
                       grasp_radius=float(scene.grasp_radius), title=title)
    summary.update({
        "kind": "interactive", "config": display_path(cfg.source), "table81": cfg.table81,
        "description": cfg.description, "start_points": display_path(cfg.start_path),
        "edit_log": display_path(cfg.log_path), "edits": _edit_counts(cfg.log), "stages": st_rows,
        "duration_s": cfg.duration,
        "control_point_files": ["points/start.json", "points/edited.json"],
    })
    write_json(out / "summary.json", summary)
    return summary
