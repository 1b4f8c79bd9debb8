"""Experiments of thesis Chapter 8 from TOML: free swing (§8.1) and tailored control (§8.2).

Free swing: start on both bars, release the grasping hand, no torque. Tailored: the same
start under a tailored controller (``kind = "tailored"``, ``controller = "<file>"``
relative to the experiment file, e.g. ``"../controllers/nine_link_tailored.toml"``);
its HLD phase, release time and holding-bar gains come from the controller file.
``start_from = "<experiment file>"`` takes ``[initial]`` and ``[scene]`` from another
experiment where this file has none (tailored runs start where the free swing starts).

Experiment config (TOML, e.g. configs/experiments/free_swing_nine_link.toml)::

    [experiment]
    kind = "free_swing"
    model = "nine_link"        # shipped name, or a path relative to this file
    duration_s = 1.2
    dt_s = 0.002               # the RK4 step (short form of [solver]); default DEFAULT_DT
    release_s = 0.0            # the palm holds the rear bar until this time
    dtype = "float64"          # or "float32"
    table81 = "9-Link FreeSwing"   # optional: its thesis Table 8.1 row (default: the
                                   # model's FreeSwing row for a free swing, else none)
    [initial]
    pose_deg = [...]           # angular sensors in DEGREES, model link order
    [scene]                    # see jaxbrach.model.Scene
    [hold]                     # holding-bar PD of eq. 4.9 while t < release_s
    kp = [3000.0, 3000.0]      # N/m
    kd = [15.0, 15.0]          # N s/m (a light palm: a much larger kd is stiff for RK4)
    [solver]                   # optional, instead of [experiment] dt_s (not both)
    method = "rk4"             # RK4 only: the grasp and closest approach are located by
                               # re-stepping RK4 between samples, and the tailored phase
                               # machine is a switched controller (Adaptive refuses it)
    dt_s = 0.00125             # the RK4 step, s (up to 0.05)

Bounds: ``dt_s`` up to 0.1 s (``[solver] dt_s`` up to 0.05 s); a run of at most
``jaxbrach._toml.MAX_STEPS`` steps (and ``MAX_RUN_BYTES`` of trajectory); pose within
+-720 deg, velocities within +-36000 deg/s; hold gains ``0 <= kp <= 1e7`` N/m,
``0 <= kd <= 1e5`` N s/m. The resolved config of a run (``config.toml``) gives the step
as ``[experiment] dt_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._configs import config_file
from .._errors import ConfigError
from .._toml import MAX_DT, Table, check_run_length, existing_file, read_toml
from ..control import TailoredConfig, load_tailored, tailored_controller
from ..dynamics import HoldingBar, absolute_angles, palm
from ..model import (
    Model,
    Scene,
    load_model,
    resolve_model_path,
    scene_from_table,
    to_device,
)
from ..sim import (
    DEFAULT_DT,
    RK4,
    Control,
    Trajectory,
    cut_at_event,
    locate_swing,
    simulate,
    step_from_table,
)
from ._metrics import swing_features
from ._report import TABLE_81, table81_row, thesis_figures

#: why an experiment's ``[solver]`` must be RK4
STEP_WHY = ("an experiment's grasp and closest approach are located by re-stepping RK4 "
            "between samples, and a tailored controller switches phases, which only RK4 "
            "locates; Adaptive refuses a switched controller")
_EXP_KEYS = {"kind", "name", "model", "controller", "duration_s", "dt_s", "release_s", "dtype",
             "description", "start_from", "table81"}
KINDS = {"free_swing", "tailored"}


@dataclass(frozen=True)
class FreeSwingConfig:
    """A validated experiment (free swing or tailored). Angles in rad, times in s."""

    source: str
    kind: str
    name: str
    model_path: str
    model: Model
    scene: Scene
    q0: np.ndarray
    qd0: np.ndarray
    duration: float
    dt: float
    release: float
    dtype: str
    hold_kp: tuple[float, float]
    hold_kd: tuple[float, float]
    raw: dict
    controller: TailoredConfig | None = None
    controller_path: str = ""
    table81: str = ""   # thesis Table 8.1 row ("" none; free swings default to theirs)

    @property
    def solver(self) -> RK4:
        """What the run integrates with: RK4 at ``dt`` (the only method of an experiment)."""
        return RK4(self.dt)

    def controller_params(self):
        """``(controller, params)`` for :func:`jaxbrach.simulate` (``(None, None)`` if free)."""
        if self.controller is None:
            return None, None
        return tailored_controller, (self.model, self.controller.params(self.model, self.scene))

    def hold(self) -> HoldingBar | None:
        if self.release <= 0:
            return None
        return HoldingBar(bar=self.scene.rear_bar, kp=jnp.asarray(self.hold_kp),
                          kd=jnp.asarray(self.hold_kd), release=jnp.asarray(self.release))

    def resolved(self, model_ref: str | None = None, controller_ref: str | None = None) -> dict:
        """The config as run: defaults filled in, rear bar placed. ``model_ref`` and
        ``controller_ref`` replace the references (a run directory points at its copies)."""
        s = self.scene
        exp = {"kind": self.kind, "name": self.name, "model": model_ref or self.model_path,
               "duration_s": self.duration, "dt_s": self.dt, "dtype": self.dtype}
        if self.controller is None:
            exp["release_s"] = self.release
        else:
            exp["controller"] = controller_ref or self.controller_path
        out = {
            "experiment": exp,
            "initial": {"pose_deg": [math.degrees(x) for x in self.q0],
                        "velocity_deg_s": [math.degrees(x) for x in self.qd0]},
            "scene": {"target_bar": np.asarray(s.target_bar).tolist(),
                      "rear_bar": np.asarray(s.rear_bar).tolist(),
                      "grasp_radius": float(s.grasp_radius),
                      "alert_radius": float(s.alert_radius),
                      "alert_angle_deg": math.degrees(float(s.alert_angle))},
        }
        if self.controller is None:
            out["hold"] = {"kp": list(self.hold_kp), "kd": list(self.hold_kd)}
        return out


def set_precision(dtype: str) -> None:
    """Switch JAX's float64 on or off; call before creating any arrays (the CLI does,
    from the experiment's ``dtype``; the loader never changes global config)."""
    jax.config.update("jax_enable_x64", dtype == "float64")


def peek_dtype(path: str | Path) -> str:
    """The ``experiment.dtype`` of a config file (``"float64"`` if absent or invalid)."""
    try:
        v = read_toml(path).data.get("experiment", {}).get("dtype", "float64")
    except Exception:
        return "float64"
    return v if v in ("float32", "float64") else "float64"


def load_free_swing(path: str | Path) -> FreeSwingConfig:
    """Read and validate a free-swing experiment config (see module docstring); ``path``
    may be a shipped name (``"free_swing_nine_link"``)."""
    path = config_file(path, "experiments")
    t = read_toml(path)
    t.check_keys({"experiment", "initial", "scene", "hold", "solver"})
    e = t.table("experiment")
    e.check_keys(_EXP_KEYS)
    kind = e.string("kind", choices=KINDS)
    dtype = e.string("dtype", "float64", choices={"float32", "float64"})
    if dtype == "float64" and not jax.config.jax_enable_x64:
        raise e.error("dtype", '"float32", or float64 enabled before loading '
                      '(jax.config.update("jax_enable_x64", True); the CLI does it)', dtype)
    mref = e.string("model")
    cand = (path.parent / mref) if mref.endswith(".toml") else Path(mref)
    try:
        mpath = resolve_model_path(cand if cand.exists() else mref)
        model = load_model(mpath).astype(jnp.float32 if dtype == "float32" else jnp.float64)
    except ConfigError as exc:
        if exc.field == "<model>":
            raise e.error("model", "a shipped model name or an existing model file", mref) from None
        if exc.field == "<file>":
            raise e.error("model", f"{exc.expected} (a shipped model name or a path relative "
                          "to this file)", f"{mref}: {exc.got}") from None
        raise
    step = step_from_table(t, e, default_dt=DEFAULT_DT, short_hi=MAX_DT, why=STEP_WHY)
    dt = step.dt
    duration = e.number("duration_s", 1.2, positive=True, unit="s")
    check_run_length(Table({}, str(path), ""), e.path("duration_s"), duration, dt, model.n,
                     dt_key=step.field or None)
    controller, cpath = None, ""
    if kind == "tailored":
        if "release_s" in e:
            raise e.error("release_s", "no release_s for a tailored run (the controller file "
                          "sets it)", e.data["release_s"])
        cpath = existing_file(e, "controller", path, "controller file")
        controller = load_tailored(cpath, model)
        release = controller.release
    else:
        if "controller" in e:
            raise e.error("controller", 'no controller for kind = "free_swing"', e.data[
                "controller"])
        release = e.number("release_s", 0.0, nonneg=True)
    if duration < 5 * dt:
        raise e.error("duration_s", f"at least 5 steps of dt_s = {dt} s", duration)
    base = t
    if "start_from" in e:  # take [initial] and [scene] from another experiment file
        base = read_toml(existing_file(e, "start_from", path, "experiment file"))
    ini = (t if "initial" in t else base).table("initial")
    ini.check_keys({"pose_deg", "velocity_deg_s"})
    q0 = np.radians(ini.numbers("pose_deg", length=model.n, lo=-720.0, hi=720.0, unit="deg"))
    qd0 = np.radians(ini.numbers("velocity_deg_s", (0.0,) * model.n, length=model.n,
                                 lo=-36000.0, hi=36000.0, unit="deg/s"))
    sc_t = (t if "scene" in t else base).table("scene")
    scene = scene_from_table(sc_t)
    p0 = np.asarray(jax.jit(palm)(model, q0))  # one program, not op by op
    rear = np.asarray(scene.rear_bar)
    if np.all(np.isnan(rear)):
        scene = scene.with_rear_bar(p0)
    elif np.linalg.norm(rear - p0) > float(scene.grasp_radius):
        raise sc_t.error("rear_bar", f"the starting palm position {p0.round(4).tolist()} "
                         "(within grasp_radius), or omit it to place the bar there",
                         rear.tolist())
    scene = jax.tree_util.tree_map(lambda x: to_device(x, model.mass.dtype), scene)
    if controller is not None:
        if "hold" in t:
            raise t.error("hold", "no [hold] for a tailored run (the controller file sets it)",
                          "a table")
        kp, kd = controller.hold_kp, controller.hold_kd
    else:
        h = t.table("hold", {})
        h.check_keys({"kp", "kd"})
        kp = h.numbers("kp", (3000.0, 3000.0), length=2, lo=0.0, hi=1e7, unit="N/m")
        kd = h.numbers("kd", (15.0, 15.0), length=2, lo=0.0, hi=1e5, unit="N s/m")
    name = e.string("name", path.stem)
    table81 = e.string("table81", "")
    if table81 and table81 not in TABLE_81:
        raise e.error("table81", f"a row of thesis Table 8.1, one of {sorted(TABLE_81)}",
                      table81)
    return FreeSwingConfig(table81=table81,
                           source=str(path), kind=kind, name=name, model_path=str(mpath),
                           model=model, scene=scene, q0=q0, qd0=qd0, duration=duration, dt=dt,
                           release=release, dtype=dtype, hold_kp=kp, hold_kd=kd, raw=t.data,
                           controller=controller, controller_path=cpath)


def experiment_control(cfg: FreeSwingConfig) -> Control:
    """What :func:`experiment_trajectory` simulates with (to locate its events)."""
    controller, params = cfg.controller_params()
    return Control(controller, params, cfg.hold())


def experiment_trajectory(cfg: FreeSwingConfig, *, refine: int = 1) -> Trajectory:
    """Simulate ``cfg``: its start, hold phase and (for tailored runs) controller.
    ``refine``: at ``dt / refine``, as ``refine`` calls of the run's own compiled program
    (``simulate(..., chunks=refine)``; the half-step check)."""
    controller, params = cfg.controller_params()
    n = int(round(cfg.duration / cfg.dt))
    return simulate(cfg.model, cfg.q0, cfg.qd0, solver=RK4(cfg.dt / refine), n_steps=refine * n,
                    chunks=refine, hold=cfg.hold(), controller=controller, params=params)


THESIS_FREE_SWING = {
    # thesis §8.1 and Table 8.1 (E_P read as COM height in m, E_K in J)
    "nine_link": {"com_start_m": -0.49, "com_min_m": -0.80, "com_min_time_s": 0.52,
                  "peak_kinetic_J": 19.6, "peak_kinetic_time_s": 0.52,
                  "closest_approach_m": 0.26, "closest_approach_time_s": 0.925,
                  "com_upswing_max_m": -0.63, "com_upswing_max_time_s": 0.995},
    "three_link": {"com_start_m": -0.78, "com_upswing_max_m": -0.89, "peak_kinetic_J": 24.7},
}


def reference_marks(model_name: str, row: str) -> dict | None:
    """Thesis marks of a run's plot (``plot_energy_distance``): a FreeSwing row's points of
    §8.1, another row's Table 8.1 E_k and E_p as levels; None without a row."""
    if row not in TABLE_81:
        return None
    if not row.endswith("FreeSwing"):
        ek, ep, _ = TABLE_81[row]
        return {"kinetic": [(None, ek)], "com": [(None, ep)], "distance": [],
                "label": f"thesis Table 8.1: {row}"}
    ref = THESIS_FREE_SWING.get(model_name, {})
    marks: dict = {"kinetic": [], "com": [], "distance": [], "label": "thesis §8.1"}
    if "peak_kinetic_time_s" in ref:
        marks["kinetic"].append((ref["peak_kinetic_time_s"], ref["peak_kinetic_J"]))
    if "com_min_time_s" in ref:
        marks["com"].append((ref["com_min_time_s"], ref["com_min_m"]))
    if "com_upswing_max_time_s" in ref:
        marks["com"].append((ref["com_upswing_max_time_s"], ref["com_upswing_max_m"]))
    if "com_start_m" in ref:
        marks["com"].append((0.0, ref["com_start_m"]))
    if "closest_approach_time_s" in ref:
        marks["distance"].append((ref["closest_approach_time_s"], ref["closest_approach_m"]))
    return marks


def run_thesis_row(cfg: FreeSwingConfig) -> str:
    """The Table 8.1 row of an experiment: its ``table81``, else a free swing's own row."""
    if cfg.table81:
        return cfg.table81
    return table81_row(cfg.model.name, "FreeSwing") if cfg.kind == "free_swing" else ""


def thesis_summary(model_name: str, row: str) -> dict:
    """The ``thesis`` entry of a summary: the row's Table 8.1 figures (for a FreeSwing row
    also §8.1's times and extrema), ``{}`` without a row."""
    out = thesis_figures(row)
    if out and row.endswith("FreeSwing"):
        out.update(THESIS_FREE_SWING.get(model_name, {}))
    return out


def located_features(model, scene, traj: Trajectory, release: float,
                     control: Control | None = None) -> tuple[dict, tuple | None]:
    """The swing's figures (``swing_features``, plain Python numbers) and its grasp event.

    With ``control`` (what ``traj`` was simulated with) the grasp and the closest approach
    are located between samples (``sim._events.locate_swing``) and replace the sampled
    ones, and the other figures are taken up to the grasp's instant (the trajectory cut
    there); ``feats["events"]`` says which (``"located"`` or ``"sampled"``)."""
    if control is None:
        feats = {k: v.item() for k, v in swing_features(model, scene, traj, release).items()}
        return {**feats, "events": "sampled"}, None
    loc = locate_swing(model, np.asarray(scene.target_bar), float(scene.grasp_radius), traj,
                       control, t_from=release)
    upto = traj if loc["event"] is None else cut_at_event(model, traj, loc["event"], control)
    feats = {k: v.item() for k, v in swing_features(model, scene, upto, release).items()}
    feats.update({k: loc[k] for k in ("grasped", "grasp_time_s", "closest_approach_m",
                                      "closest_approach_time_s")}, events="located")
    if loc["event"] is not None:  # the trunk at the grasp's instant
        feats["trunk_at_closest_deg"] = float(np.degrees(
            absolute_angles(model, upto.q[-1])[model.trunk_link]))
    return feats, loc["event"]


def half_step_trajectory(cfg: FreeSwingConfig) -> Trajectory:
    """:func:`experiment_trajectory` at half the step (``_accuracy`` half-step check)."""
    return experiment_trajectory(cfg, refine=2)


ExperimentConfig = FreeSwingConfig
load_experiment = load_free_swing
