"""``jaxbrach animate RUN_DIR``: the stick-figure animation of any run directory.

What is read from a run directory (every command writes one via ``write_run``):

- ``trajectory.npz`` with ``segments`` (T, L, 2, 2) m world ``[proximal, distal]`` points,
  ``bars`` (B, 2) m and ``catch_times_s`` (K,) s (a traverse along a ladder of bars):
  played as it is, each catch marked, to its end;
- otherwise ``trajectory.npz`` ``t`` (T,) s and ``q`` (T, n) rad with ``model.toml``: the
  links by forward kinematics, the holding, rear and target bars from ``config.toml`` (its
  ``[scene]``, or the experiment an interactive or integrate config names), the grasping
  palm highlighted. When ``summary.json`` says grasped the animation ends at the grasp
  (after it the rollout swings the palm free, which is not physical) and marks it;
- a directory without ``trajectory.npz`` (``*.npz`` is not committed, e.g.
  ``results/compare/nine_link/<method>/``) whose ``config.toml`` is an experiment: the
  run is simulated again from it (with ``control_points.json`` played open loop when
  present, for the ``summary.json`` number of steps) and checked against ``summary.json``.

A directory holding run directories (a ``compare`` run: one per method) animates each
one, or only ``method``.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._configs import recorded_file
from .._errors import ConfigError
from .._toml import read_toml
from ._experiment import scene_bars


@dataclass
class AnimationData:
    """What an animation shows: ``segments`` (T, L, 2, 2) m, ``t`` (T,) s, ``bars``
    (B, 2) m, optional ``bar_labels`` (B,), ``marks`` [(s, label)], ``palm`` (T, 2) m."""

    segments: np.ndarray
    t: np.ndarray
    bars: np.ndarray
    title: str
    bar_labels: list[str] | None = None
    marks: list[tuple[float, str]] = field(default_factory=list)
    catches: list[float] = field(default_factory=list)
    palm: np.ndarray | None = None
    grasp_radius: float | None = None
    note: str = ""


def is_run_dir(path: Path) -> bool:
    return (path / "trajectory.npz").is_file() or (path / "summary.json").is_file()


def run_directories(path: str | Path, method: str | None = None) -> list[tuple[str, Path]]:
    """``[(name, run dir)]``: ``path`` itself if it is a run directory, else its
    sub-directories that are (one per method of a compare run), or only ``method``."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(str(path), "RUN_DIR", "an existing run directory")
    if not path.is_dir():
        raise ConfigError(str(path), "RUN_DIR", "a run directory, not a file")
    subs = sorted(d for d in path.iterdir() if d.is_dir() and is_run_dir(d))
    if method is not None:
        names = [d.name for d in subs]
        if method not in names:
            raise ConfigError(str(path), "--method", f"one of its run directories {names}",
                              method)
        return [(method, path / method)]
    if is_run_dir(path):
        return [(path.name, path)]
    if not subs:
        raise ConfigError(str(path / "trajectory.npz"), "<file>", "a run directory "
                          "written by jaxbrach (trajectory.npz) or a directory of them")
    return [(d.name, d) for d in subs]


def _summary(run: Path) -> dict:
    p = run / "summary.json"
    if not p.is_file():
        return {}
    try:
        s = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(str(p), "<file>", f"a readable JSON file ({exc})") from None
    if not isinstance(s, dict):
        raise ConfigError(str(p), "<file>", "a JSON object", type(s).__name__)
    return s


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    if not zipfile.is_zipfile(path):
        raise ConfigError(str(path), "<file>", "a .npz archive (this one is not a zip file, "
                          "or is cut short)")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: np.asarray(z[k]) for k in z.files}
    except Exception as exc:  # a truncated or foreign file: zip, pickle or format errors
        raise ConfigError(str(path), "<file>", f"a readable .npz archive ({exc})") from None


def _array(data: dict, key: str, src: Path, ndim: int, shape: str) -> np.ndarray:
    a = data.get(key)
    if a is None or a.ndim != ndim or not np.issubdtype(a.dtype, np.number):
        raise ConfigError(str(src), key, f"an array {shape}",
                          None if a is None else f"{a.dtype} {a.shape}")
    return a.astype(float)


def _from_segments(data: dict, src: Path, title: str) -> AnimationData:
    seg = _array(data, "segments", src, 4, "(T, L, 2, 2) m")
    t = _array(data, "t", src, 1, "(T,) s")
    bars = _array(data, "bars", src, 2, "(B, 2) m")
    catches = (_array(data, "catch_times_s", src, 1, "(K,) s") if "catch_times_s" in data
               else np.zeros(0))
    if seg.shape[2:] != (2, 2) or seg.shape[0] != t.shape[0]:
        raise ConfigError(str(src), "segments", f"shape (T, L, 2, 2) with T = len(t) = "
                          f"{len(t)}", seg.shape)
    if bars.shape[1] != 2:
        raise ConfigError(str(src), "bars", "shape (B, 2) m", bars.shape)
    _check_times(t, src)
    marks = [(float(c), f"catch {k + 1}/{len(catches)} at {c:.2f} s")
             for k, c in enumerate(np.sort(catches))]
    return AnimationData(seg, t, bars, title, marks=marks)


def _check_times(t: np.ndarray, src: Path) -> None:
    if len(t) < 2 or not np.all(np.diff(t) > 0) or not np.all(np.isfinite(t)):
        raise ConfigError(str(src), "t", "at least 2 increasing sample times in s")


def _experiment_of(run: Path):
    """The experiment behind a run's ``config.toml``: itself, or the one an interactive
    (``[interactive] experiment``) or integrate (``[recipe] start_from``) config names."""
    from ..experiments import load_experiment

    cpath = run / "config.toml"
    t = read_toml(cpath)
    if "experiment" in t.data:
        return load_experiment(cpath), True
    for table, key in (("interactive", "experiment"), ("recipe", "start_from")):
        if table in t.data:
            tb = t.table(table)
            ref = Path(tb.string(key))
            cands = [ref] if ref.is_absolute() else [recorded_file(ref), run / ref]
            for c in cands:
                if c.is_file():
                    return load_experiment(c), False
            raise tb.error(key, "an existing experiment file", str(ref))
    raise ConfigError(str(cpath), "<tables>", "an [experiment], [interactive] or [recipe] "
                      "table", sorted(t.data))


def _resimulate(run: Path, cfg, summary: dict, say: Callable[[str], None]):
    """Simulate the run again from its experiment (and control points), as written."""
    from ..control import load_control_points, open_loop
    from ..dynamics import JointLimits
    from ..experiments import swing_features
    from ..sim import RK4, simulate

    n = summary.get("n_steps")
    if not isinstance(n, int) or n < 2:
        raise ConfigError(str(run / "summary.json"), "n_steps", "the run's number of RK4 "
                          "steps (an integer >= 2)", n)
    cp_path = run / "control_points.json"
    if cp_path.is_file():
        controller, params = open_loop, load_control_points(cp_path, cfg.model)[0]
    else:
        controller, params = cfg.controller_params()
    say(f"  {run}: no trajectory.npz, simulating again from config.toml"
        + (" and control_points.json" if cp_path.is_file() else "") + f" ({n} steps)")
    jl = summary.get("joint_limits")  # a search run with joint-range limits on
    limits = None if not isinstance(jl, dict) else JointLimits(
        stiffness=jnp.asarray(jl["stiffness_Nm_per_rad"]),
        damping=jnp.asarray(jl["damping_Nms_per_rad"]), depth=jnp.asarray(jl["depth_rad"]))
    traj = simulate(cfg.model, cfg.q0, cfg.qd0, solver=RK4(cfg.dt), n_steps=n, hold=cfg.hold(),
                    controller=controller, params=params, limits=limits)
    f = swing_features(cfg.model, cfg.scene, traj, cfg.release)
    want = summary.get("closest_approach_m")
    got = float(f["closest_approach_m"])
    if isinstance(want, float) and not (abs(got - want) <= 1e-6
                                        and bool(f["grasped"]) == summary.get("grasped")):
        say(f"  WARNING: the simulated run differs from summary.json: closest approach "
            f"{got:.6f} m, grasped {bool(f['grasped'])} (summary: {want:.6f} m, "
            f"grasped {summary.get('grasped')})")
    return np.asarray(traj.t), np.asarray(traj.q)


@jax.jit
def _frames(model, q):
    """Every sample's link frames (:func:`link_frames`, each (T, n, 2) m) of ``q`` (T, n)."""
    from ..dynamics import link_frames

    return jax.vmap(lambda qq: link_frames(model, qq))(q)


def load_animation_data(run: str | Path, name: str | None = None,
                 say: Callable[[str], None] = print) -> AnimationData:
    """What :func:`jaxbrach.io.animate` needs, from one run directory (module docstring)."""
    from ..model import load_model

    run = Path(run)
    summary = _summary(run)
    label = name or summary.get("experiment") or run.name
    npz = run / "trajectory.npz"
    data = _load_npz(npz) if npz.is_file() else None
    if data is not None and "segments" in data:
        return _from_segments(data, npz, label)

    if not (run / "config.toml").is_file():
        raise ConfigError(str(npz if data is None else run / "config.toml"), "<file>",
                          "the run's file (the directory is not a complete jaxbrach run)")
    cfg, is_experiment = _experiment_of(run)
    if data is None:
        if not is_experiment:
            raise ConfigError(str(npz), "<file>", "the run's trajectory (*.npz files are not "
                              "committed: run the command that wrote this directory again)")
        t, q = _resimulate(run, cfg, summary, say)
        model = cfg.model
    else:
        t = _array(data, "t", npz, 1, "(T,) s")
        q = _array(data, "q", npz, 2, "(T, n) rad")
        _check_times(t, npz)
        model = load_model(run / "model.toml")
        if q.shape != (len(t), model.n):
            raise ConfigError(str(npz), "q", f"shape (len(t), n) = ({len(t)}, {model.n}) "
                              f"for the model in model.toml", q.shape)
    fr = jax.device_get(_frames(model, np.asarray(q)))
    seg = np.stack([fr["proximal"], fr["distal"]], axis=2)
    palm = np.asarray(fr["distal"][:, model.grasp_link])
    marks, catches = [], []
    bad = ~np.all(np.isfinite(seg), axis=(1, 2, 3))
    if bad.any():  # the run blew up (summary failed_at_s): show it up to the last good sample
        i = max(int(np.argmax(bad)), 2)
        marks.append((float(t[i - 1]), f"non-finite state after {t[i - 1]:.3f} s"))
        t, seg, palm = t[:i], seg[:i], palm[:i]
    if cfg.release > 0:
        marks.append((float(cfg.release), f"release at {cfg.release:.3f} s"))
    for k, iv in enumerate(summary.get("intervals") or []):
        if isinstance(iv, dict) and isinstance(iv.get("t_start_s"), int | float):
            marks.append((float(iv["t_start_s"]), f"interval {k + 1}: {iv.get('control', '')}"))
    tg = summary.get("grasp_time_s")
    if summary.get("grasped") is True and isinstance(tg, int | float) and math.isfinite(tg):
        keep = t <= tg + 1e-9
        if keep.sum() >= 2:
            t, seg, palm = t[keep], seg[keep], palm[keep]
        marks.append((float(tg), f"grasp at {tg:.3f} s"))
        catches.append(float(tg))
    bars = scene_bars(model, cfg.scene)
    if not np.all(np.isfinite(bars["rear bar"])):
        bars["rear bar"] = palm[0]  # the palm holds the rear bar at the start
    model_name = summary.get("model") or model.name
    return AnimationData(seg, t, np.stack(list(bars.values())), f"{label} ({model_name})",
                   bar_labels=list(bars), marks=marks, catches=catches, palm=palm,
                   grasp_radius=float(cfg.scene.grasp_radius))


def check_writable(out: Path) -> None:
    """Raise :class:`ConfigError` unless ``out`` (a file to be written) can be written."""
    if out.is_dir():
        raise ConfigError(str(out), "--out", "a .gif file name, not a directory")
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(str(out), "--out", f"a writable place ({exc.strerror})") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(str(out), "--out", f"a writable place ({parent} is not writable)")


def animate_run(run_dir: str | Path, out: str | Path | None = None, *, method: str | None = None,
                fps: int = 25, speed: float = 1.0, mp4: bool = True,
                say: Callable[[str], None] = print) -> list[Path]:
    """Animate a run directory, or each run of a directory of them (module docstring).
    ``out`` (.gif) defaults to ``<run>/animation.gif``; it names one file, so it needs a
    single run (``method`` picks one of a compare run). Returns the files written."""
    from ..io import animate

    runs = run_directories(run_dir, method)
    if out is not None:
        out = Path(out)
        if out.suffix.lower() != ".gif":
            raise ConfigError(str(out), "--out", "a file name ending in .gif")
        if len(runs) > 1:
            raise ConfigError(str(run_dir), "--out", f"a single run (it names one file): add "
                              f"--method, one of {[n for n, _ in runs]}")
    targets = [(name, run, out if out is not None else run / "animation.gif")
               for name, run in runs]
    for _, _, target in targets:
        check_writable(target)
    if len(runs) > 1:
        say(f"animating the {len(runs)} runs of {run_dir}: {', '.join(n for n, _ in runs)}")
    written: list[Path] = []
    for name, run, target in targets:
        sc = load_animation_data(run, name if run != Path(run_dir) else None, say)

        def started(n_frames: int, playback_s: float, run=run, sc=sc) -> None:
            sim = sc.t[-1] - sc.t[0]
            say(f'rendering "{sc.title}" from {run}: {n_frames} frames at {fps} fps, '
                f"{sim:.2f} s of motion played in {playback_s:.2f} s")

        paths = animate(target, sc.segments, sc.t, sc.bars, bar_labels=sc.bar_labels,
                        marks=sc.marks, catches=sc.catches, title=sc.title, fps=fps,
                        speed=speed, palm=sc.palm, grasp_radius=sc.grasp_radius, mp4=mp4,
                        on_start=started)
        for p in paths:
            say(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")
        written += paths
    return written
