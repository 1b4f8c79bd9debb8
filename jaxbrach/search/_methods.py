"""The methods of thesis Chapter 8 as ``jaxbrach compare`` lines them up (Table 8.1):
their Table 8.1 rows, search budgets, the tailored run on a search's scene (§8.2) and its
torques transferred onto control points (§7.1), and the figures every method is scored by.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._configs import display_path, resolve_config, shipped_dir
from .._errors import ConfigError
from .._toml import MAX_STEPS, read_toml
from ..control import fit_control_points
from ..experiments import (
    TABLE_81,
    FreeSwingConfig,
    experiment_trajectory,
    joint_report,
    load_experiment,
    located_features,
)
from ._objectives import rollout_control
from ._problem import STRATEGIES, SearchProblem

_THESIS_ROWS = {  # (model, method key) -> Table 8.1 row (experiments._report.TABLE_81)
    ("three_link", "free_swing"): "3-Link FreeSwing", ("three_link", "tailored"):
    "3-Link Tailored", ("three_link", "phc"): "3-Link Heuristic",
    ("nine_link", "free_swing"): "9-Link FreeSwing", ("nine_link", "tailored"):
    "9-Link Tailored Normal", ("nine_link", "phc"): "9-Link Heuristic PHC",
    ("nine_link", "fhc"): "9-Link Heuristic FHC", ("nine_link", "pfhc"): "9-Link Heuristic PFHC",
}


#: Table 8.1 rows: (model, method key) -> (thesis row, E_k [J], E_p [m])
THESIS_TABLE = {k: (row.split(" ", 1)[1], *TABLE_81[row][:2])
                for k, row in _THESIS_ROWS.items()}


def thesis_row(model: str, label: str, key: str, start: str = "zeros") -> str:
    """The Table 8.1 row of a compare method: the free swing, tailored control and the
    greedy searches from zero torque (the thesis's own runs, §8.3); ``""`` for the rest."""
    if label in ("free_swing", "tailored") or (label.endswith("_greedy") and start == "zeros"):
        return _THESIS_ROWS.get((model, key), "")
    return ""


@dataclass(frozen=True)
class Budget:
    """Search budgets: greedy rounds per stage, gradient steps per stage."""

    max_rounds: int | None   # None: the config's max_rounds
    max_steps: int

    @staticmethod
    def of(quick: bool) -> Budget:
        return Budget(max_rounds=2, max_steps=10) if quick else Budget(None, 60)


def search_config_path(ref: str) -> Path:
    """A search config path, or a model name resolved to configs/search/<name>.toml."""
    return resolve_config(ref, "search", field="<config>",
                          expected="a search .toml file or a model name")


def strategies_in(path: Path) -> list[str]:
    data = read_toml(path).data
    return [s for s in STRATEGIES if s in data]


def refused_note(row: dict) -> str:
    """A plain-words flag for a search that ended on an infinite cost: its last stage
    refused every control it tried (blown up, or not resolved by the step:
    ``_objectives.unresolved``), so its row replays control points no objective accepted;
    ``""`` otherwise (also for the free swing and tailored rows, whose cost is nan)."""
    if float(row["final_cost"]) != float("inf"):
        return ""
    refused = [k for k, c in row.get("stage_costs", {}).items() if float(c) == float("inf")]
    return (f"no accepted control: every rollout of {', '.join(refused) or 'its last stage'} "
            "refused (blown up or unresolved by the step)")


def tailored_points(problem: SearchProblem, tailored) -> tuple[np.ndarray, dict]:
    """The tailored run's torques fitted onto the problem's control points (§7.1);
    ``tailored`` an experiment (:func:`tailored_experiment`) or its file."""
    cfg = tailored if isinstance(tailored, FreeSwingConfig) else load_experiment(tailored)
    traj = experiment_trajectory(cfg)
    cp = fit_control_points(traj.t, traj.tau[:, list(problem.joints)], problem.n_points,
                            (0.0, problem.duration), problem.joints, problem.model.name)
    lim = np.asarray([float(problem.model.torque_limit[j]) for j in problem.joints])
    pts = np.clip(np.asarray(cp.points, float), -lim[:, None], lim[:, None])
    return pts, {"made_by": "control-point transfer of the tailored run (thesis §7.1)",
                 "config": display_path(Path(cfg.source))}


def _same_start(a: FreeSwingConfig, b: FreeSwingConfig) -> str:
    """"" if ``a`` and ``b`` start alike on the same scene, else the first difference."""
    sa, sb = a.scene, b.scene
    for name in ("target_bar", "rear_bar", "grasp_radius", "alert_radius", "alert_angle"):
        x, y = np.asarray(getattr(sa, name)), np.asarray(getattr(sb, name))
        if x.shape != y.shape or not np.allclose(x, y, rtol=0, atol=1e-9):
            return f"scene.{name} {np.round(x, 6).tolist()} (search: {np.round(y, 6).tolist()})"
    for name in ("q0", "qd0"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        if not np.allclose(x, y, rtol=0, atol=1e-9):
            return f"initial pose/velocity {np.round(np.degrees(x), 4).tolist()} deg"
    if a.model.name != b.model.name:
        return f"model {a.model.name}"
    return ""


def tailored_experiment(problem: SearchProblem) -> FreeSwingConfig:
    """The experiment of compare's ``tailored`` row, on the search config's scene.

    ``[search] tailored`` given: that experiment, refused (:class:`ConfigError`) unless it
    starts on the search's scene with its pose and model. Otherwise the shipped
    ``configs/experiments/tailored_<model>.toml`` (its controller, duration and dt) played
    from the search's start: its model, pose, velocities and scene (bars, radii). A
    search config's step (``[solver]`` or ``--dt``: ``problem.step_given``) replaces the
    tailored run's where it is the finer one: the tailored run never steps coarser than
    its own experiment, at whose step its phase machine and PD gains are converged
    (``results/convergence.md``).
    """
    start = problem.experiment
    if problem.tailored_path:
        cfg = load_experiment(problem.tailored_path)
        diff = _same_start(cfg, start)
        if diff:
            raise ConfigError(problem.source, "search.tailored", f"a tailored experiment on "
                              f"the scene and start of search.start_from ({start.source}); "
                              f"{Path(cfg.source).name} has {diff}", Path(cfg.source).name)
    else:
        cfg = load_experiment(shipped_dir("experiments") / f"tailored_{start.model.name}.toml")
        cfg = dataclasses.replace(cfg, model=start.model, model_path=start.model_path,
                                  scene=start.scene, q0=start.q0, qd0=start.qd0)
    if problem.step_given and problem.dt < cfg.dt:
        if cfg.duration / problem.dt > MAX_STEPS:
            raise ConfigError(problem.source, "solver.dt_s", f"a step giving at most "
                              f"{MAX_STEPS} steps over the tailored run's {cfg.duration} s",
                              problem.dt)
        cfg = dataclasses.replace(cfg, dt=problem.dt)
    return cfg


def method_features(problem: SearchProblem, traj, points) -> dict:
    return run_features(problem.model, problem.scene, traj, 0.0,
                        rollout_control(problem, points))


def run_features(model, scene, traj, release: float, control=None) -> dict:
    """Table 8.1 figures of a rollout plus its fastest joint and excursions beyond the
    joint ranges (``experiments._report.joint_report``), from the release to the grasp;
    with ``control`` (what ``traj`` was simulated with) the grasp and closest approach
    are located between samples (``experiments._free_swing.located_features``)."""
    f, _ = located_features(model, scene, traj, release, control)
    out = {k: (v if k == "events" else bool(v) if k == "grasped" else float(v))
           for k, v in f.items()}
    t_end = out["grasp_time_s"] if out["grasped"] else float(traj.t[-1])
    return {**out, **joint_report(model, traj, release, t_end)}


def input_files(problem: SearchProblem, tailored: FreeSwingConfig | None) -> list[str]:
    """Every file a method's results depend on: the search config and the experiments,
    models and controllers it and the tailored run (``tailored``, or None) load."""
    files = [problem.source, problem.controller_path]
    for cfg in (problem.experiment, tailored):
        if cfg is None:
            continue
        files += [cfg.source, cfg.model_path, cfg.controller_path]
        sref = cfg.raw.get("experiment", {}).get("start_from")
        if isinstance(sref, str):
            files.append(str(Path(cfg.source).parent / sref))
    return [f for f in files if f]
