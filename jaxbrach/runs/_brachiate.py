"""``jaxbrach brachiate``: a traverse's run directory, checkpoint and resume.

Run directory::

    config.toml        the ladder config as resolved (every swing's plan, paths absolute)
    swings.md / .csv   one row per swing: bars, strategy, closest approach, grasp time,
                       peak E_k, energy lost at the catch, the palm's speed there, the
                       holding hand's largest drift from its bar during the hand-over,
                       positive actuator work, cost of transport, rollouts, wall time
    summary.json       completed or not, the failing swing and why, totals (and the rows)
    trajectory.npz     the whole traverse: t (s, one clock), swing (index per sample),
                       q, qd, tau (each swing's model coordinates), kinetic_J,
                       potential_J, com_height_m (world y = 0 zero), palm_distance_m,
                       segments (T, n, 2, 2) m world [proximal, distal] of every link,
                       bars (B, 2) m, anchors (K, 2) m, catch_times_s (K,)
    strobe.png         the whole traverse, a posture every ``strobe_every_s``
    energy.png         E_k, E_p and their sum across swings, the catches marked
    animation.gif      (and .mp4 with ffmpeg) the traverse, when an animator is available
    points/swing_KK.json   each searched swing's control points
    checkpoint.json    finished swings (start state, control), for ``--resume``

A checkpoint is written after every swing; ``resume`` replays its swings (each is
deterministic given its start and control, so the replay is exact) and goes on. It refuses
a checkpoint of another config (sha256 of the config and the files it names) or of the
other budget (``--quick``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._errors import ConfigError
from .._progress import meter
from ..experiments import accuracy_line
from ..io import Column, Table, atomic_write_text, save_npz, to_toml, write_json
from ..ladder import (
    CHECKPOINT_FORMAT,
    LadderConfig,
    SwingResult,
    Traverse,
    finish_swing,
    first_start,
    next_start,
    plot_traverse_energy,
    plot_traverse_strobe,
    run_traverse,
    swing_model,
    swing_rows,
    traverse_accuracy,
    traverse_economy,
    traverse_series,
)


def _swing_record(s: SwingResult) -> dict:
    return {"index": s.index, "anchor": s.anchor.tolist(), "rear_bar": s.rear_bar.tolist(),
            "q0": s.q0.tolist(), "qd0": s.qd0.tolist(),
            "points": None if s.points is None else s.points.tolist(),
            "adapt": None if s.adapt is None else s.adapt.tolist(),
            "rollouts": s.rollouts, "wall_time_s": s.wall_time, "search": s.search}


def write_checkpoint(path: Path, tr: Traverse) -> None:
    write_json(path, {"format": CHECKPOINT_FORMAT, "version": 1, "config": tr.config.source,
                      "digest": tr.config.digest(), "quick": tr.quick,
                      "swings": [_swing_record(s) for s in tr.swings]})


def load_checkpoint(path: Path, cfg: LadderConfig, quick: bool, *, force: bool = False
                    ) -> list[SwingResult]:
    """The finished swings of a checkpoint, replayed (module docstring); ``force`` accepts
    a checkpoint of the config as it was (its swings replayed on the config as it is)."""
    src = str(path)
    try:
        rec = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(src, "<file>", "a readable traverse checkpoint (delete it to start "
                          "afresh)", type(exc).__name__) from None
    if not isinstance(rec, dict) or rec.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(src, "format", f'"{CHECKPOINT_FORMAT}" (a jaxbrach brachiate '
                          "checkpoint)", rec.get("format") if isinstance(rec, dict) else rec)
    if not force and rec.get("digest") != cfg.digest():
        raise ConfigError(src, "digest", f"the checkpoint of {cfg.source} as it is now (the "
                          "config or a file it names changed since; --force-resume "
                          "resumes anyway, or start a new run directory)", rec.get("config"))
    if bool(rec.get("quick")) != quick:
        raise ConfigError(src, "quick", f"a run with{'' if quick else 'out'} --quick, like "
                          "this one", f"a run with{'' if rec.get('quick') else 'out'} --quick")
    out: list[SwingResult] = []
    start = first_start(cfg)
    try:
        for r in rec["swings"]:
            k = int(r["index"])
            if k != len(out) + 1:
                raise ValueError("swings out of order")
            saved = (np.asarray(r["anchor"], float), np.asarray(r["rear_bar"], float),
                     np.asarray(r["q0"], float), np.asarray(r["qd0"], float))
            if not all(np.allclose(a, b, rtol=0, atol=1e-12, equal_nan=True)
                       for a, b in zip(saved, start, strict=True)):
                raise ValueError(f"swing {k}'s start differs from the state handed over")
            pts = None if r["points"] is None else np.asarray(r["points"], float)
            th = r.get("adapt")
            res = finish_swing(cfg, k, start, pts, rollouts=int(r["rollouts"]),
                               wall_time=float(r["wall_time_s"]), search=r.get("search", {}),
                               adapt=None if th is None else np.asarray(th, float))
            out.append(res)
            if not res.grasped:
                break
            start = next_start(res)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(src, "swings", "the swings of this config, each starting where the "
                          "one before handed over", str(exc)) from None
    return out


def _fmt(v, spec):
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def _pct(v):
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.0f} %"


def swing_table(rows: list[dict]) -> Table:
    """The per-swing table: formatted cells in the markdown, every field of the rows raw in
    the CSV (one description of both)."""
    def md(key, header, cell):
        return Column(f"md:{key}", header, cell=cell, csv=False)

    cols = [md("swing", "swing", lambda r: str(r["swing"])),
            md("bars", "bars", lambda r: f"{r['from_bar']} -> {r['to_bar']}"),
            md("strategy", "strategy", lambda r: str(r["strategy"])),
            md("init", "init", lambda r: str(r["init"])),
            md("kind", "kind", lambda r: str(r["kind"])),
            md("closest", "closest approach [m]", lambda r: f"{r['closest_m']:.4f}"),
            md("grasp", "grasp [s]", lambda r: _fmt(r["grasp_time_s"], ".3f")),
            md("peak", "peak E_k [J]", lambda r: f"{r['peak_kinetic_J']:.1f}"),
            md("before", "E_k at the catch [J]",
               lambda r: _fmt(r["catch_kinetic_before_J"], ".2f")),
            md("lost", "lost at the catch [J]", lambda r: _fmt(r["catch_energy_lost_J"], ".2f")),
            md("share", "share lost", lambda r: _pct(r["catch_loss_fraction"])),
            md("pm_share", "point mass: share lost",
               lambda r: _pct(r["point_mass_fraction"])),
            md("offset", "catch offset [m]", lambda r: _fmt(r["catch_offset_m"], ".4f")),
            md("speed", "palm speed at the catch [m/s]",
               lambda r: _fmt(r["catch_palm_speed_m_s"], ".2f")),
            md("let_go", "let go [s]", lambda r: _fmt(r["let_go_s"], ".3f")),
            md("let_go_speed", "COM speed at the let-go [m/s]",
               lambda r: _fmt(r["let_go_speed_m_s"], ".2f")),
            md("flight", "flight [s]", lambda r: _fmt(r["flight_s"], ".3f")),
            md("flight_length", "flight length [m]",
               lambda r: _fmt(r["flight_length_m"], ".3f")),
            md("drift", "hold drift [m]", lambda r: _fmt(r["hold_drift_max_m"], ".4f")),
            md("work", "positive work [J]", lambda r: _fmt(r["positive_work_J"], ".2f")),
            md("cot", "cost of transport", lambda r: _fmt(r["cost_of_transport"], ".3f")),
            md("fastest", "fastest joint [rad/s]",
               lambda r: f"{r['fastest_joint']} {r['fastest_joint_rad_s']:.1f}"),
            md("rollouts", "rollouts", lambda r: str(r["rollouts"])),
            md("wall", "wall [s]", lambda r: f"{r['wall_time_s']:.1f}")]
    cols += [Column(k, md=False) for k in (list(rows[0]) if rows else ["swing"])]
    return Table(cols, rows)


def write_tables(out: Path, tr: Traverse) -> None:
    cfg = tr.config
    table = swing_table(swing_rows(tr))
    lines = [f"# jaxbrach brachiate: {cfg.name}", "",
             f"{cfg.description}. Config `{_rel(cfg.source)}`, {len(cfg.bars)} bars, "
             f"{cfg.n_swings} swings, dt {cfg.dt} s{', --quick budgets' if tr.quick else ''}.",
             "Grasp: the instant the palm enters the grasp radius "
             f"({float(cfg.scene.grasp_radius)} m) of the target bar, located between "
             "samples; the catch stops the palm there (angular momentum about it kept) and "
             "the next swing hangs from that point. Times are each swing's own clock (0 at "
             "its start). Hold drift: the largest distance of the holding hand from its "
             "bar while the holding-bar force (eqs 4.8-4.9) holds it, up to the release. "
             "Positive work: ∫ max(0, τ·q̇) dt up to the catch. Cost of transport: (lost at "
             f"the catch + positive work) / (m g d), m g = {_weight(cfg):.2f} N, d the "
             "horizontal distance between the two bars. A ricochetal swing lets go of its "
             "bar at the let-go and flies (the floating tree) until the palm's entry, "
             "caught from flight; flight length: its COM's forward travel. Share lost: of "
             "the kinetic energy just before the catch. Point mass: Usherwood and Bertram "
             "(2003)'s collisional model of the same catch, the body's mass at its COM "
             "(position and velocity just before the catch) caught by a rigid massless arm "
             "from the new bar, which removes the velocity along the arm; its share is of "
             "the point mass's own kinetic energy (`jaxbrach.ladder.point_mass_catch`).", "",
             *table.markdown_lines()]
    f = tr.failure
    lines.append("")
    if tr.completed:
        lines.append(f"**Crossed all {len(cfg.bars)} bars** in {tr.wall_time:.0f} s.")
    elif f is not None:
        lines.append(f"**Stopped at swing {f.index}** (bar {f.index - 1} -> {f.index}): {f.why}.")
    else:
        lines.append(f"Interrupted after {len(tr.swings)} of {cfg.n_swings} swings "
                     "(`--resume` continues).")
    if (ec := traverse_economy(tr)) is not None:
        lines += ["", f"Economy over the {ec['catches']} catches: mean speed along the "
                  f"ladder {ec['mean_speed_m_s']:.3f} m/s ({ec['distance_m']:.3f} m in "
                  f"{ec['time_s']:.3f} s of swing), cost of transport "
                  f"{ec['cost_of_transport']:.3f}; the catches remove "
                  f"{100 * ec['loss_fraction']:.0f} % of the kinetic energy before them "
                  f"(total over total; {100 * ec['loss_fraction_min']:.0f}-"
                  f"{100 * ec['loss_fraction_max']:.0f} % per catch), the point-mass "
                  f"model {100 * ec['point_mass_fraction']:.0f} %."]
    acc = traverse_accuracy(tr)
    if tr.swings:
        lines += ["", accuracy_line(acc["integration"]) + " — the worst swing's "
                  "work-energy residual up to its catch (jaxbrach.experiments._accuracy)"]
        st = acc["integration"].get("stability")
        if st:
            lines += ["", f"RK4 stability (jaxbrach.sim._stability): {st['stable_swings']} of "
                      f"{st['checked_swings']} swings inside the region up to their catch; "
                      f"the worst, swing {st['worst_swing']}: |R(λ dt)| up to "
                      f"{st['max_amplification_damped']:.6g}, Re(λ) dt down to "
                      f"{st['min_real_lambda_dt']:.3g}."]
    lines += acc.get("warnings", [])
    atomic_write_text(out / "swings.md", "\n".join(lines) + "\n")
    atomic_write_text(out / "swings.csv", table.to_csv())


def _weight(cfg: LadderConfig) -> float:
    return float(np.sum(np.asarray(cfg.model.mass)) * float(cfg.model.gravity))


def _rel(path) -> str:
    from .._configs import display_path

    return display_path(path)


def resolved_config(cfg: LadderConfig) -> dict:
    plans = []
    for k, p in enumerate(cfg.plans, 1):
        plans.append({"index": k, "strategy": p.strategy, "objective": p.objective,
                      "search": _rel(p.search), "controller": _rel(p.controller),
                      "init": p.init, "duration_s": p.duration,
                      **({"SFD_end_s": p.sfd_end} if p.sfd_end is not None else {}),
                      **({"SFU_end_s": p.sfu_end} if p.sfu_end is not None else {}),
                      "release_s": p.release, "hold_kp": list(p.hold_kp),
                      "hold_kd": list(p.hold_kd),
                      **({"max_moves": p.max_moves} if p.max_moves is not None else {}),
                      **({"max_rounds": p.max_rounds} if p.max_rounds is not None else {}),
                      "max_steps": p.max_steps,
                      **({"adapt_batch": p.adapt.batch, "adapt_rounds": p.adapt.rounds,
                          "adapt_max_rounds": p.adapt.max_rounds,
                          "adapt_margin": p.adapt.margin, "adapt_seed": p.adapt.seed,
                          "adapt_lookahead": p.adapt.lookahead}
                         if p.strategy in ("adaptive", "ricochetal") else {}),
                      **({"let_go_s": list(p.let_go), "flight_max_s": p.flight_max}
                         if p.ricochetal else {})})
    return {"ladder": {"name": cfg.name, "description": cfg.description,
                       "start": _rel(cfg.start_ref) if cfg.start_ref != "pose" else "pose",
                       "bars": np.asarray(cfg.bars).tolist(),
                       "pose_deg": np.degrees(cfg.q0).tolist(),
                       "velocity_deg_s": np.degrees(cfg.qd0).tolist()},
            "solver": {"method": "rk4", "dt_s": cfg.dt},
            "quick": cfg.quick, "swing": plans}


def write_outputs(out: Path, tr: Traverse, *, animate: bool = True, mp4: bool = True,
                  progress=None) -> dict:
    """Every file of the run directory but the checkpoint; returns the summary."""
    progress = meter(progress)
    from ..control import make_control_points, save_control_points

    cfg = tr.config
    out.mkdir(parents=True, exist_ok=True)
    write_tables(out, tr)
    atomic_write_text(out / "config.toml", to_toml(resolved_config(cfg),
                                                   header=f"resolved from {cfg.source}"))
    f = tr.failure
    ec = traverse_economy(tr)
    summary = {"ladder": cfg.name, "model": cfg.model.name, "config": _rel(cfg.source),
               "bars": len(cfg.bars), "swings_planned": cfg.n_swings,
               "swings_caught": sum(s.grasped for s in tr.swings), "completed": tr.completed,
               "failed_swing": f.index if f else None, "why": f.why if f else "",
               "quick": tr.quick, "wall_time_s": tr.wall_time,
               "rollouts": sum(s.rollouts for s in tr.swings),
               "energy_lost_at_catches_J": sum(s.catch.energy_lost for s in tr.swings
                                               if s.catch),
               "positive_work_J": sum(s.positive_work for s in tr.swings),
               "weight_N": _weight(cfg),
               "cost_of_transport": None if ec is None else ec["cost_of_transport"],
               "economy": ec,
               "swings": swing_rows(tr)}
    summary.update(traverse_accuracy(tr))
    write_json(out / "summary.json", summary)
    if not tr.swings:
        return summary
    ser = traverse_series(tr)
    save_npz(out / "trajectory.npz", **ser)
    for s in tr.swings:
        if s.points is None:
            continue
        model, _ = swing_model(cfg, s)
        cp = make_control_points(model, [j for j in range(model.n) if model.actuated[j]],
                                 s.points.shape[1], (0.0, s.plan.duration)).with_points(
                                     s.points)
        (out / "points").mkdir(exist_ok=True)
        save_control_points(out / "points" / f"swing_{s.index:02d}.json", cp, model,
                            {"made_by": f"jaxbrach brachiate, swing {s.index} "
                             f"({s.plan.strategy}, init {s.plan.init})",
                             "config": _rel(cfg.source)})
    title = f"{cfg.name}: {summary['swings_caught']} of {cfg.n_swings} swings caught"
    plot_traverse_strobe(out / "strobe.png", ser, title=title,
                         grasp_radius=float(cfg.scene.grasp_radius))
    plot_traverse_energy(out / "energy.png", ser, [s.catch for s in tr.swings if s.catch],
                         title=title)
    if animate:
        summary["animation"] = _animate(out, ser, title, mp4, progress)
    return summary


def _animate(out: Path, ser: dict, title: str, mp4: bool, progress) -> list[str]:
    from ..io import animate

    marks = [(float(t), f"catch {k + 1}") for k, t in enumerate(ser["catch_times_s"])]
    progress.phase(f"animation: {ser['t'][-1]:.1f} s of traverse")
    paths = animate(out / "animation.gif", ser["segments"], ser["t"], ser["bars"],
                    marks=marks, catches=[float(t) for t in ser["catch_times_s"]],
                    title=title, mp4=mp4)
    return [str(Path(p).name) for p in paths]


def brachiate(cfg: LadderConfig, out: str | Path, *, quick: bool = False, resume: bool = False,
              force_resume: bool = False, animate: bool = True, progress=None
              ) -> tuple[Traverse, dict]:
    """Run (or resume) the traverse of ``cfg`` into the run directory ``out``;
    ``force_resume`` (implies ``resume``) accepts a checkpoint of a changed config."""
    resume = resume or force_resume
    progress = meter(progress)
    out = Path(out)
    ck = out / "checkpoint.json"
    done = None
    if resume and ck.exists():
        done = load_checkpoint(ck, cfg, quick, force=force_resume)
        progress.phase(f"resumed {len(done)} finished swing(s) from {ck}")
    elif not resume and ck.exists():
        raise ConfigError(str(out), "--out", "a new run directory, or --resume to continue "
                          "the traverse checkpointed there", "a directory with a checkpoint")
    from ..io import prepare_output_dir

    prepare_output_dir(out)
    try:
        tr = run_traverse(cfg, quick=quick, done=done, progress=progress,
                          on_swing=lambda t: write_checkpoint(ck, t))
    except KeyboardInterrupt:
        if ck.exists():
            part = Traverse(cfg, load_checkpoint(ck, cfg, quick, force=True), quick)
            write_outputs(out, part, animate=False)
        raise
    summary = write_outputs(out, tr, animate=animate, progress=progress)
    return tr, summary
