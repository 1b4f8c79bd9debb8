"""A run's directory (thesis Chapter 8 runs and every command that plays one): the
trajectory up to the grasp, its summary beside the thesis's figures, the energy and
distance plot (as Figs 8.2/8.4), the strobe (as Figs 8.1/8.3) and the resolved configs.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from ..dynamics import com_height, energy, link_frames, palm
from ..experiments import (
    FreeSwingConfig,
    accuracy_warning,
    energy_series,
    experiment_control,
    experiment_trajectory,
    half_step_check,
    half_step_trajectory,
    joint_report,
    located_features,
    palm_distance_series,
    reference_marks,
    run_thesis_row,
    thesis_summary,
    work_energy_residual,
)
from ..model import (
    model_to_dict,
)
from ..sim import (
    Control,
    Phase,
    Trajectory,
    cut_at_event,
    phase_sequence,
    stability,
    stability_warning,
)

#: why an experiment's ``[solver]`` must be RK4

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
                         grasp_time=grasp_t, reference=reference_marks(model.name, row))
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


def run_experiment(cfg: FreeSwingConfig, out: str | Path) -> dict:
    """Run ``cfg`` (and again at half the step) and write its run directory; returns the
    summary."""
    traj = experiment_trajectory(cfg)
    what = "free swing" if cfg.kind == "free_swing" else "tailored control"
    return write_run(Path(out), cfg, traj, title=f"{what}: {cfg.name} ({cfg.model.name})",
                     half_step=half_step_trajectory(cfg), control=experiment_control(cfg))


run_free_swing = run_experiment
