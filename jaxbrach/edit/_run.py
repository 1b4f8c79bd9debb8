"""Interactive control on its own (thesis §8.4): ``jaxbrach interactive <config>``.

A run of interactive control is a starting control-point file plus the edit log an
animator made from it (:mod:`jaxbrach.edit._session`); nothing else decides a torque.
The config names them and the experiment they were edited on::

    [interactive]
    experiment = "../experiments/free_swing_nine_link.toml"  # pose, bars, holding bar
    start_points = "nine_link_zero.json"    # control-point file (all zero: the free swing)
    edit_log = "nine_link_over_head.edits.json"
    dt_s = 0.0025          # optional RK4 step, default the experiment's
    duration_s = 1.0       # optional, default the experiment's; must equal the log's
    table81 = "9-Link Interactive Over-Head"   # optional: the thesis Table 8.1 row
    description = "..."    # optional
    [solver]               # optional, instead of [interactive] dt_s (not both)
    method = "rk4"         # RK4 only: every edit re-simulates the run with fixed-step RK4
    dt_s = 0.0025

Paths are relative to the config. ``--dt`` (``load_interactive(..., dt=)``) replaces the
step; the resolved config (``config.toml``) records it as ``dt_s``. The log must have
been made from exactly the start file's points (``start.points_sha256``) over the same
run length (``duration_s``).
``jaxbrach edit <config>`` opens the same session in the editor to continue the log.

What this module computes for a run: each backup stage's outcome (:func:`stages`), the
path of the grasping arm (:func:`arm_path`) and the figures from the release to the grasp
(:func:`interactive_features`); the run directory is ``jaxbrach.runs.run_interactive``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np

from .._configs import config_file, display_path, resolve_config
from .._errors import ConfigError
from .._toml import (
    MAX_DT,
    MAX_STEPS,
    Table,
    check_run_length,
    existing_file,
    read_toml,
)
from ..control import ControlPoints, load_control_points
from ..dynamics import link_frames
from ..experiments import (
    ExperimentConfig,
    joint_report,
    load_experiment,
    swing_features,
)
from ..sim import Trajectory, step_from_table
from ._session import EditSession, load_log, replay_state

TOL_S = 1e-9
#: why an interactive config's ``[solver]`` must be RK4
STEP_WHY = ("an interactive run replays its edit log and re-simulates every edit with "
            "fixed-step RK4 on one grid of samples (its duration a whole number of steps)")


@dataclasses.dataclass(frozen=True)
class InteractiveConfig:
    """A validated interactive-control run (module docstring)."""

    name: str
    source: str
    experiment: ExperimentConfig
    experiment_path: str
    start_path: str
    log_path: str
    log: dict
    dt: float
    duration: float
    table81: str = ""
    description: str = ""

    @property
    def model(self):
        return self.experiment.model

    @property
    def scene(self):
        return self.experiment.scene

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.dt))

    def resolved(self) -> dict:
        """The config as run: defaults filled in, paths relative to the project root."""
        d = {"experiment": rel(self.experiment_path), "start_points": rel(self.start_path),
             "edit_log": rel(self.log_path), "dt_s": self.dt, "duration_s": self.duration,
             "n_edits": len(self.log["ops"])}
        if self.table81:
            d["table81"] = self.table81
        if self.description:
            d["description"] = self.description
        return {"interactive": d}


rel = display_path  # run files stay portable: shipped configs as configs/<kind>/<file>


def interactive_path(ref: str) -> Path:
    """A config path, or a shipped name resolved to ``configs/interactive/<name>.toml``."""
    return resolve_config(ref, "interactive", field="<config>",
                          expected="an interactive-control .toml file or a shipped name")


_file = existing_file


def load_interactive(path, *, dt: float | None = None) -> InteractiveConfig:
    """Read and validate an interactive-control config (module docstring); the edit log
    is checked against the start file here, before anything runs. ``dt`` (s, a checked
    ``--dt``) replaces its step. ``path`` may be a shipped name (``"nine_link_normal"``)."""
    path = config_file(path, "interactive")
    top = read_toml(path)
    top.check_keys({"interactive", "solver"})
    t = top.table("interactive")
    t.check_keys({"experiment", "start_points", "edit_log", "dt_s", "duration_s", "table81",
                  "description"})
    exp_path = _file(t, "experiment", path, "experiment config")
    exp = load_experiment(exp_path)
    start = _file(t, "start_points", path, "control-point file")
    log_path = _file(t, "edit_log", path, "edit log (JSON)")
    step = step_from_table(top, t, default_dt=exp.dt, short_hi=MAX_DT, why=STEP_WHY, override=dt)
    dt = step.dt
    duration = t.number("duration_s", exp.duration, positive=True, unit="s")
    if step.field == "--dt" and duration / dt > MAX_STEPS:
        raise step.error(f"a step giving at most {MAX_STEPS} steps over the run's "
                         f"{duration} s")
    n = check_run_length(Table({}, str(path), ""), t.path("duration_s"), duration, dt,
                         exp.model.n, dt_key=step.field if step.field != "--dt" else None)
    if n < 2 or abs(n * dt - duration) > TOL_S:
        if step.field == "--dt":  # the config's own step divided it: the step is wrong
            raise step.error(f"a step dividing the run's duration_s = {duration} s into a "
                             "whole number (at least 2) of steps")
        raise t.error("duration_s", f"a whole number (at least 2) of dt_s = {dt} s steps",
                      duration)
    log = load_log(log_path)
    if abs(float(log["duration_s"]) - duration) > TOL_S:
        raise ConfigError(log_path, "duration_s", f"{duration} s, the run length of "
                          f"{path} (the log was made on a run of another length)",
                          log["duration_s"])
    cp, _ = load_control_points(start, exp.model)
    replay_state(log, cp, log_path)  # a log made from other points fails here, by field
    return InteractiveConfig(
        name=path.stem, source=str(path.resolve()), experiment=exp, experiment_path=exp_path,
        start_path=start, log_path=log_path, log=log, dt=dt, duration=duration,
        table81=t.string("table81", ""), description=t.string("description", ""))


def start_points(cfg: InteractiveConfig) -> ControlPoints:
    return load_control_points(cfg.start_path, cfg.model)[0]


def open_interactive_session(cfg: InteractiveConfig, *, continue_log: bool = True
                             ) -> EditSession:
    """The config's edit session: its start points on its run (experiment, dt, duration),
    the log replayed (``continue_log``) so that new edits extend it."""
    e = cfg.experiment
    return EditSession(cfg.model, start_points(cfg), q0=e.q0, qd0=e.qd0, dt=cfg.dt,
                       n_steps=cfg.n_steps, hold=e.hold(), scene=e.scene, release=e.release,
                       source=cfg.start_path, log=cfg.log if continue_log else None,
                       log_source=cfg.log_path)


def _arm_root(model) -> int:
    """The first link of the grasping arm: the grasp link's ancestor on the trunk."""
    i = model.grasp_link
    while model.parents[i] not in (model.trunk_link, -1):
        i = model.parents[i]
    return i


def arm_path(model, traj: Trajectory, release: float, t_end: float) -> dict:
    """Where the grasping arm went between ``release`` and ``t_end`` (s): the palm's
    lowest height above the shoulder (m) and the range of the shoulder-to-palm direction
    (deg from +x, anticlockwise, unwrapped from its start). ``over_head`` is True when
    the palm never dropped below the shoulder and its direction passed straight up
    (90 deg): the arm went up and over, not down and forward (thesis §8.4.2)."""
    root = _arm_root(model)
    t = np.asarray(traj.t)
    fr = jax.device_get(jax.vmap(lambda q: link_frames(model, q))(traj.q))
    rel_ = np.asarray(fr["distal"])[:, model.grasp_link] - np.asarray(fr["proximal"])[:, root]
    sel = (t >= release - TOL_S) & (t <= t_end + TOL_S)
    ang = np.degrees(np.unwrap(np.arctan2(rel_[sel, 1], rel_[sel, 0])))
    lo, hi = float(ang.min()), float(ang.max())
    above = float(rel_[sel, 1].min())
    crossed = np.floor((hi - 90.0) / 360.0) >= np.ceil((lo - 90.0) / 360.0)  # 90 + 360 k
    return {"palm_above_shoulder_min_m": above, "arm_direction_deg": [lo, hi],
            "over_head": bool(above > 0.0 and bool(crossed))}


def interactive_features(cfg: InteractiveConfig, traj: Trajectory) -> dict:
    f = {k: v.item() for k, v in jax.jit(swing_features)(
        cfg.model, cfg.scene, traj, cfg.experiment.release).items()}
    f["grasped"] = bool(f["grasped"])
    t_end = f["grasp_time_s"] if f["grasped"] else float(traj.t[-1])
    rel_ = cfg.experiment.release
    return {**f, **arm_path(cfg.model, traj, rel_, t_end),
            **joint_report(cfg.model, traj, rel_, t_end)}


def stages(cfg: InteractiveConfig) -> list[dict]:
    """The work in stages: the points after every ``backup`` of the log and at its end,
    each with the op count so far and the backup's note."""
    cp = start_points(cfg)
    state = replay_state({**cfg.log, "ops": []}, cp, cfg.log_path)
    out = []
    for i, op in enumerate(cfg.log["ops"]):
        state.apply(op, Table(op, cfg.log_path, f"ops[{i}]"))
        if op["op"] == "backup":
            out.append({"after_ops": i + 1, "note": op.get("note", ""),
                        "points": state.points.copy()})
    if not out or out[-1]["after_ops"] != len(cfg.log["ops"]):
        out.append({"after_ops": len(cfg.log["ops"]), "note": "final",
                    "points": state.points.copy()})
    return out


