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
from ..dynamics import HoldingBar, absolute_angles, com_height, energy, link_frames, palm
from ..model import (
    Model,
    Scene,
    load_model,
    model_to_dict,
    resolve_model_path,
    scene_from_table,
    to_device,
)
from ..sim import (
    DEFAULT_DT,
    RK4,
    Control,
    Phase,
    Trajectory,
    cut_at_event,
    locate_swing,
    phase_sequence,
    simulate,
    stability,
    stability_warning,
    step_from_table,
)
from ._accuracy import accuracy_warning, half_step_check, work_energy_residual
from ._metrics import energy_series, palm_distance_series, swing_features
from ._report import TABLE_81, joint_report, table81_row, thesis_figures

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


def _reference_marks(model_name: str, row: str) -> dict | None:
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


def write_run(out: Path, cfg: FreeSwingConfig, traj: Trajectory, *, title: str,
              method: str | None = None, thesis: str | None = None,
              half_step: Trajectory | None = None, control: Control | None = None) -> dict:
    """Write the run directory: trajectory.npz, summary.json, plots, resolved config.

    ``method`` labels a run that is not the experiment itself (e.g. a search started from
    it: ``summary.json`` then says ``method`` and ``start_experiment``); ``thesis`` is its
    Table 8.1 row (default :func:`run_thesis_row`; ``""`` none), whose figures the summary
    and the plot show.

    The run's integration error (``_accuracy.work_energy_residual``, up to the grasp) is
    in ``summary["integration"]``, with a warning in ``summary["warnings"]`` beyond its
    tolerance; ``half_step`` (the same controls simulated at ``dt / 2``) adds
    ``summary["half_step_check"]``. The grasp rule (:data:`AFTER_GRASP`): the rollout
    is cut at the grasp, so ``trajectory.npz`` and the plots end there (the grasp is
    marked on each); ``summary["n_steps"]`` stays the number simulated."""
    from ..io import (
        atomic_write_text,
        plot_energy_distance,
        plot_strobe,
        save_npz,
        to_toml,
        write_json,
    )

    model, scene = cfg.model, cfg.scene
    out.mkdir(parents=True, exist_ok=True)
    feats, event = located_features(model, scene, traj, cfg.release, control)
    traj = jax.device_get(traj)  # host arrays: cutting and indexing compile nothing
    grasp_t = float(feats["grasp_time_s"]) if feats["grasped"] else None
    n_sim = int(traj.t.shape[0] - 1)
    run = method or cfg.name
    acc = {"solver": "rk4", "dt_s": cfg.dt, **work_energy_residual(model, traj, grasp_t)}
    warns = [w for w in [accuracy_warning(acc, run)] if w]
    if control is not None:  # up to the grasp: RK4 inside its stability region?
        acc["stability"] = stability(model, control.controller, control.params, traj, cfg.dt,
                                     hold=control.hold, limits=control.limits, t_end=grasp_t)
        warns += [w for w in [stability_warning(acc["stability"], run)] if w]
    # the series of the whole run, then cut: one compiled program per run length
    e = energy_series(model, traj)
    dist = palm_distance_series(model, scene, traj)
    phases = phase_sequence(model, scene, traj.t, traj.q, traj.qd, cfg.release)
    if event is not None:  # up to the sample before the grasp, then the grasp's instant
        k = event[0]
        traj = jax.device_get(cut_at_event(model, traj, event, control))
        at = _energies_at(model, traj.q[-1], traj.qd[-1])  # by key: jit sorts a dict's keys
        e = {key: np.append(np.asarray(v)[:k], at[key]) for key, v in e.items()}
        dist = np.append(np.asarray(dist)[:k], float(scene.grasp_radius))
        phases = np.append(np.asarray(phases)[:k], Phase.GRASPED)
    else:
        traj = cut_at_grasp(traj, grasp_t)
        n = traj.t.shape[0]
        e = {k: np.asarray(v)[:n] for k, v in e.items()}
        dist, phases = np.asarray(dist)[:n], np.asarray(phases)[:n]
    row = run_thesis_row(cfg) if thesis is None else thesis
    label = {"experiment": cfg.name} if method is None else {
        "experiment": method, "method": method, "start_experiment": cfg.name}
    summary = {
        **label, "model": model.name,
        "units": {"energy": "J", "height": "m (COM height y; world y = 0, the holding bar of "
                  "the shipped models)", "distance": "m",
                  "time": "s"},
        **{k: (bool(v) if k == "grasped" else v) for k, v in feats.items()},
        "thesis": thesis_summary(model.name, row),
        "dt_s": cfg.dt, "n_steps": n_sim,
        "after_grasp": AFTER_GRASP, "trajectory_end_s": float(traj.t[-1]),
        "integration": acc,
    }
    if half_step is not None:
        hf, _ = located_features(model, scene, half_step, cfg.release, control)
        summary["half_step_check"] = {"dt_s": cfg.dt / 2, **half_step_check(feats, hf)}
    if warns:
        summary["warnings"] = warns
    t_end = float(feats["grasp_time_s"]) if feats["grasped"] else float(traj.t[-1])
    summary.update(joint_report(model, traj, cfg.release, t_end))  # release to grasp
    save_npz(out / "trajectory.npz", t=traj.t, q=traj.q, qd=traj.qd, tau=traj.tau,
             work=traj.work, kinetic_J=e["kinetic"], potential_J=e["potential"],
             com_height_m=e["com_height"], palm_distance_m=dist, phase=phases,
             after_grasp=np.asarray(AFTER_GRASP),
             grasp_time_s=np.asarray(np.nan if grasp_t is None else grasp_t))
    write_json(out / "summary.json", summary)
    atomic_write_text(out / "config.toml", to_toml(
        cfg.resolved("model.toml", "controller.toml" if cfg.controller else None),
        header=f"resolved from {cfg.source}"))
    if cfg.controller is not None:
        atomic_write_text(out / "controller.toml", to_toml(
            cfg.controller.resolved(), header=f"resolved from {cfg.controller_path}"))
    atomic_write_text(out / "model.toml", to_toml(model_to_dict(model),
                                                  header=f"resolved from {cfg.model_path}"))
    weight = float(np.sum(np.asarray(model.mass))) * float(model.gravity)
    plot_energy_distance(out / "energy_distance.png", traj.t, e["kinetic"], e["com_height"],
                         dist, weight_N=weight, title=title,
                         grasp_radius=float(scene.grasp_radius), release=cfg.release,
                         grasp_time=grasp_t, reference=_reference_marks(model.name, row))
    t_last = float(feats["grasp_time_s"]) if feats["grasped"] else float(traj.t[-1])
    frames, times = strobe_frames(model, traj, t_last)
    plot_strobe(out / "strobe.png", frames, scene_bars(model, scene), title=title,
                grasp_radius=float(scene.grasp_radius), times=times, grasp_time=grasp_t,
                grasp_point=None if grasp_t is None else
                np.asarray(jax.jit(palm)(model, traj.q[-1])))
    return summary


#: What a run's saved trajectory and plots show after the grasp (``summary["after_grasp"]``
#: and ``trajectory.npz["after_grasp"]``): nothing. The open-loop torques would go on
#: playing with the palm free (a 9-link FHC run was reported climbing to ~106 J by 1 s),
#: which is no part of the swing; every figure of Table 8.1 is taken up to the grasp.
AFTER_GRASP = "cut at the grasp: samples after the first grasp are not kept"


def _energies_at(model, q, qd) -> dict[str, float]:
    """Kinetic J, potential J and COM height m of one state, by ``energy_series``'s keys."""
    ke, pe = energy(model, q, qd)
    return {"kinetic": float(ke), "potential": float(pe),
            "com_height": float(com_height(model, q))}


def cut_at_grasp(traj: Trajectory, grasp_time: float | None) -> Trajectory:
    """``traj`` up to and including the sample of ``grasp_time`` (s; None: all of it)."""
    if grasp_time is None:
        return traj
    n = int(np.searchsorted(np.asarray(traj.t), grasp_time + 1e-12, side="right"))
    n = max(n, 2)
    return Trajectory(t=traj.t[:n], q=traj.q[:n], qd=traj.qd[:n], tau=traj.tau[:n],
                      work=traj.work[:n], failed_at=traj.failed_at)


@jax.jit
def _frames(model, q):
    """link_frames of every posture of ``q`` (k, n) rad."""
    return jax.vmap(lambda a: link_frames(model, a))(q)


def strobe_frames(model, traj: Trajectory, t_last: float, n: int = 9):
    """``n`` postures evenly spaced from the start to ``t_last`` (s; e.g. the grasp): a
    list of (links, 2, 2) m segments ``[proximal, distal]`` and their (n,) times, s."""
    t = np.asarray(traj.t)
    last = int(np.searchsorted(t, t_last - 1e-12))
    idx = np.linspace(0, last, n).round().astype(int)
    fr = jax.device_get(_frames(model, np.asarray(traj.q)[idx]))
    return [np.stack([fr["proximal"][k], fr["distal"][k]], axis=1)
            for k in range(len(idx))], t[idx]


def scene_bars(model, scene) -> dict[str, np.ndarray]:
    """The three bars by label, (2,) m each, as the strobes draw them."""
    return {"holding bar": np.asarray(model.anchor), "rear bar": np.asarray(scene.rear_bar),
            "target bar": np.asarray(scene.target_bar)}


def half_step_trajectory(cfg: FreeSwingConfig) -> Trajectory:
    """:func:`experiment_trajectory` at half the step (``_accuracy`` half-step check)."""
    return experiment_trajectory(cfg, refine=2)


def run_experiment(cfg: FreeSwingConfig, out: str | Path) -> dict:
    """Run ``cfg`` (and again at half the step) and write its run directory; returns the
    summary."""
    traj = experiment_trajectory(cfg)
    what = "free swing" if cfg.kind == "free_swing" else "tailored control"
    return write_run(Path(out), cfg, traj, title=f"{what}: {cfg.name} ({cfg.model.name})",
                     half_step=half_step_trajectory(cfg), control=experiment_control(cfg))


ExperimentConfig = FreeSwingConfig
load_experiment = load_free_swing
run_free_swing = run_experiment
