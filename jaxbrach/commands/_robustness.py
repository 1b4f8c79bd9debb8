"""``jaxbrach robustness``: every chosen method on every perturbed scene.

A method is a row of ``jaxbrach compare`` (``free_swing``, ``tailored``,
``<strategy>_<greedy|bfgs|lbfgsb>`` from zero torque, ``<strategy>_greedy_tailored`` /
``<strategy>_lbfgsb_tailored`` from the tailored run's torques on the same scene) or, given
an experiment config, that experiment. Every search also gets a ``<method>_plan`` row: the
control points it found on the nominal scene played unchanged on every scene (how far an
open-loop plan carries). Scenes: the nominal one and one per perturbation value
(``_perturb``), each written as config copies under ``scenes/<label>/``.

Batched: the free swings, the tailored runs and the replayed plans of all scenes are one
``vmap``-ed rollout per time step (scenes, starts and models are pytrees). The searches
(budget of ``compare``; ``--quick``: 2 greedy rounds per stage, 10 gradient steps) take
the scene as data (``search._scenes``): every greedy search of every method and scene
advances in lockstep, one batched physics call per round (``_batch.greedy_runs``, paired
mode; each search decides exactly what it decides alone), then each optimiser's gradient
runs of every scene are one ``vmap``-ed batch (``_batch.gradient_runs``).
:func:`run_searches` with ``lockstep=False`` runs them scene by scene instead (the
reference of ``scripts/bench_robustness.py``).

Measured per method x scene (events located between samples, ``sim._events``): grasped
(palm within the grasp radius R after the release), the grasp time, the closest approach
over the whole rollout (not stopped at the grasp, so a miss shows by how much and a
grasp how deep), the margin achieved = closest / R, the peak kinetic energy up to the
grasp, the trunk's angle from the vertical at the grasp, and whether the grasp came on the
first pass (before the swing first turns back: the COM's horizontal velocity negative
after it was positive).
The step: every run of a scene is at its search config's step (``[solver]``, else its
start experiment's; the tailored replay at it too when the search config gives one) or,
given an experiment config, that experiment's; ``--dt`` (``robustness(..., dt=)``)
replaces it for every scene and a ``dt`` perturbation for its own scene, and the scene's
config copies record it.

Success = grasped with margin <= f, f the required margin (``--margin``, else the search
config's ``grasp_margin``, else 1). With ``--margin f`` the search copies require it too
(``[search] grasp_margin``).

Run directory::

    table.md, table.csv      success table (method x scene) and every measurement
    rates.csv                success rate per method
    heatmap.png              margin achieved per method x scene, successes marked
    results.json             every cell (written after each, reused by ``resume``)
    timing.json              wall times of the whole run, the greedy lockstep, the gradient
                             batches (summed over the sessions of a resumed run)
    checkpoints/             greedy states while the searches run (``resume``)
    settings.json            config, perturbations, methods, budget, margin, device count
    scenes/<label>/          experiment.toml, tailored.toml, model.toml, gestures.toml,
                             controller.toml, search.toml: the configs each scene ran with
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import time
from pathlib import Path

import numpy as np

from .._configs import as_file, display_path, resolve_config
from .._errors import ConfigError
from .._interrupt import stop_on_signals
from .._toml import MAX_STEPS, read_json, read_toml
from ..backend import device_count
from ..control import load_tailored
from ..experiments import (
    FreeSwingConfig,
    format_energy,
    load_experiment,
)
from ..io import atomic_write_text, prepare_output_dir, to_toml, write_json
from ..model import model_to_dict
from ..robustness import (
    DEFAULT_SEARCHES,
    SEARCHES,
    Perturbation,
    batch_simulate,
    experiment_run,
    measure,
    parse_perturbations,
    perturbed_start,
    plan_run,
    run_control,
    run_searches,
    success,
)
from ..runs import check_inputs, file_hashes
from ..search import (
    RESIDUAL_BOUND,
    STRATEGIES,
    Budget,
    input_files,
    load_problem,
    search_as_run,
    strategies_in,
    tailored_experiment,
    tailored_points,
    with_step,
)
from ._console import Console

_rel = display_path


def _config_path(ref: str) -> Path:
    p = as_file(ref)
    if p.suffix == ".toml":
        if not p.exists():
            raise ConfigError(ref, "<config>", "an existing search or experiment .toml file")
        return p
    return resolve_config(ref, "search", field="<config>",
                          expected="a search config, an experiment .toml file or a model name")


def write_scene(d: Path, p: Perturbation | None, *, search_path: Path | None, search_data,
                start: FreeSwingConfig, tailored: FreeSwingConfig | None, gestures_path: str,
                margin: float | None) -> dict:
    """Write scene ``p``'s config copies into ``d`` (module docstring); returns their paths."""
    d.mkdir(parents=True, exist_ok=True)
    md = model_to_dict(start.model)
    head = f"jaxbrach robustness: scene {p.label if p else 'nominal'}"
    out = {}
    exp, md2 = perturbed_start(start.resolved("model.toml"), md, start.model, p)
    atomic_write_text(d / "model.toml", to_toml(md2 or md,
                                                header=f"{head} (of {start.model_path})"))
    atomic_write_text(d / "experiment.toml", to_toml(exp, header=f"{head} (of {start.source})"))
    out["experiment"] = d / "experiment.toml"
    if tailored is not None:
        atomic_write_text(d / "controller.toml", to_toml(
            tailored.controller.resolved(), header=f"{head} (of {tailored.controller_path})"))
        texp, _ = perturbed_start(tailored.resolved("model.toml", "controller.toml"), md,
                                  tailored.model, p)
        atomic_write_text(d / "tailored.toml", to_toml(texp, header=f"{head} (of "
                                                       f"{tailored.source})"))
        out["tailored"] = d / "tailored.toml"
    if search_path is not None:
        import copy

        data = copy.deepcopy(search_data)
        g = load_tailored(gestures_path, start.model)
        atomic_write_text(d / "gestures.toml", to_toml(g.resolved(), header=f"{head} (of "
                                                       f"{gestures_path})"))
        s = data["search"]
        s.update(start_from="experiment.toml", controller="gestures.toml",
                 tailored="tailored.toml")
        if margin is not None:
            s["grasp_margin"] = margin
        if p is not None and p.kind == "dt" and "solver" in data:  # the search's own step
            data = with_step(data, p.value)
        atomic_write_text(d / "search.toml", to_toml(data, header=f"{head} (of {search_path})"))
        out["search"] = d / "search.toml"
    return out


def _methods(strategies: list[str], kind: str | None, methods: list[str] | None) -> list[str]:
    if kind is not None:  # an experiment config: that experiment only
        allowed = [kind]
        default = allowed
    else:
        allowed = ["free_swing", "tailored"] + [f"{s}_{m}" for s in strategies for m in SEARCHES]
        default = ["free_swing", "tailored"] + [f"{s}_{m}" for s in strategies
                                                for m in DEFAULT_SEARCHES]
    if not methods:
        return default
    for m in methods:
        if m not in allowed:
            raise ConfigError("--methods", m, f"one of {allowed}")
    return list(dict.fromkeys(methods))


def robustness(config: str | Path, out: str | Path, perturb: list[str], *,
               methods: list[str] | None = None, quick: bool = False,
               margin: float | None = None, resume: bool = False, force_resume: bool = False,
               progress: bool = True,
               budget: Budget | None = None, lockstep: bool = True,
               dt: float | None = None) -> dict:
    """Run every method on every scene and write the run directory (module docstring);
    returns ``{"cells": {method: {scene: measurements}}, "scenes": [...], ...}``; ``dt``
    (s, ``--dt``) replaces the config's step. Every input is checked before any work.
    ``resume`` follows the rules of every run directory (``runs.check_inputs``): refused
    when a setting or an input file changed; ``force_resume`` accepts changed files (and
    implies resume)."""
    resume = resume or force_resume
    path = _config_path(str(config))
    data = read_toml(path).data
    if margin is not None and not (isinstance(margin, float | int) and 0 < margin <= 1):
        raise ConfigError("--margin", "<value>", "a fraction of the grasp radius in (0, 1]",
                          margin)
    if "search" in data:
        strategies = strategies_in(path)
        if not strategies:
            raise ConfigError(str(path), "<strategies>", f"at least one of {list(STRATEGIES)}")
        p0 = load_problem(path, strategies[0], dt=dt)
        problems0 = [load_problem(path, s, dt=dt) for s in strategies]
        data = search_as_run(path, dt)[1]  # the scenes' copies: with --dt as [solver]
        start, kind, search_path = p0.experiment, None, path
        tailored = tailored_experiment(p0)
        gestures = p0.controller_path
        f_req = margin or p0.grasp_margin or 1.0
    else:
        start = load_experiment(path)
        if dt is not None:
            if start.duration / dt > MAX_STEPS:
                raise ConfigError("command line", "--dt", f"a step giving at most {MAX_STEPS} "
                                  f"steps over the run's {start.duration} s", dt)
            start = dataclasses.replace(start, dt=dt)
        strategies, kind, search_path, gestures = [], start.kind, None, ""
        tailored = start if start.kind == "tailored" else None
        if margin is not None:
            f_req = margin
        else:
            f_req = 1.0
    chosen = _methods(strategies, kind, methods)
    perts = parse_perturbations(list(perturb), start.model)
    scenes: list[Perturbation | None] = [None] + perts
    labels = ["nominal"] + [p.label for p in perts]
    budget = budget or Budget.of(quick)
    settings = {"config": _rel(path), "perturb": list(perturb), "methods": chosen,
                "quick": quick, "greedy_max_rounds": budget.max_rounds,
                "gradient_max_steps": budget.max_steps, "margin": margin,
                "required_margin": f_req, "scenes": labels,
                "devices": device_count(),  # the gradient batches' rounding depends on it
                # how its cells were measured and searched: a run made otherwise is stale
                "events": "located", "search_residual_bound": RESIDUAL_BOUND}
    if dt is not None:
        settings["dt_s"] = dt
    if search_path is not None:
        files = [f for p in problems0 for f in input_files(p, tailored)]
    else:
        sref = start.raw.get("experiment", {}).get("start_from")
        files = [start.source, start.model_path, start.controller_path,
                 str(Path(start.source).parent / sref) if isinstance(sref, str) else None]
    inputs = file_hashes(files)
    for p in perts:  # a perturbation the start cannot take (a rear bar out of reach) fails now
        perturbed_start(start.resolved("model.toml"), model_to_dict(start.model), start.model, p)
    out = prepare_output_dir(Path(out))
    cells: dict = {}
    rfile = out / "results.json"
    if resume and rfile.exists():
        old = read_json(rfile, "robustness results").data
        was = old.get("settings") or {}
        check_resume_settings(str(rfile), was, settings)
        check_inputs(out, was.get("inputs"), inputs, force=force_resume)
        cells = {m: c for m, c in old.get("cells", {}).items()
                 if m in chosen or m.removesuffix("_plan") in chosen}
    settings["inputs"] = inputs
    write_json(out / "settings.json", settings)

    # scene configs, then everything loaded (bad perturbations fail here, before any run)
    paths = [write_scene(out / "scenes" / lab, p, search_path=search_path, search_data=data,
                         start=start, tailored=tailored, gestures_path=gestures,
                         margin=margin)
             for lab, p in zip(labels, scenes, strict=True)]
    starts = [load_experiment(ps["experiment"]) for ps in paths]
    tails = [load_experiment(ps["tailored"]) if "tailored" in ps else None for ps in paths]
    problems = {s: [load_problem(ps["search"], s) for ps in paths] for s in strategies}

    def save():
        write_json(rfile, {"settings": settings, "cells": cells})

    def record(method, lab, rec):
        cells.setdefault(method, {})[lab] = rec
        if progress:
            print(f"{method} on {lab}: grasped {rec['grasped']}, closest {rec['closest_m']:.4f} m "
                  f"(margin {rec['margin']:.2f})", flush=True)
        save()

    t_all = time.perf_counter()
    # batched: the free swings and the tailored runs of every scene
    for method, cfgs in (("free_swing", starts), ("tailored", tails)):
        if method not in chosen or all(lab in cells.get(method, {}) for lab in labels):
            continue
        t = time.perf_counter()
        runs = [experiment_run(c) for c in cfgs]
        trajs = batch_simulate(runs)
        wall = time.perf_counter() - t
        for lab, c, tr, r in zip(labels, cfgs, trajs, runs, strict=True):
            record(method, lab, {**measure(c.model, c.scene, tr, c.release, run_control(r)),
                                 "wall_time_s": wall / len(cfgs), "batched": True})
    # the searches: in lockstep across scenes (or scene by scene); then every search's
    # nominal points replayed on every scene (batched)
    searches = [m for m in chosen if m not in ("free_swing", "tailored")]
    timing: dict = {"lockstep": lockstep}
    with stop_on_signals() as stop, Console(progress) as reporter:
        jobs: dict = {}
        x_tail: dict = {}  # per scene: the tailored run's torques on the control points
        for method in searches:
            s, how = method.split("_", 1)
            for k, lab in enumerate(labels):
                if lab in cells.get(method, {}):
                    continue
                prob = problems[s][k]
                if how.endswith("_tailored") and k not in x_tail:  # same points, every strategy
                    x_tail[k] = tailored_points(prob, tailored_experiment(prob))[0]
                x0 = x_tail[k] if how.endswith("_tailored") else prob.initial_points()
                jobs[(method, lab)] = (prob, how.split("_")[0], x0)
        results = run_searches(jobs, budget, out / "checkpoints", stop, reporter, timing,
                               lockstep=lockstep, resume=resume)
        stopped = []
        for (method, lab), res in results.items():
            if res.interrupted:
                stopped.append(f"{method} on {lab}")
                continue
            prob = jobs[(method, lab)][0]
            run = plan_run(prob, res.points)
            tr = batch_simulate([run])[0]
            record(method, lab, {**measure(prob.model, prob.scene, tr, 0.0, run_control(run)),
                                 "rollouts": res.rollouts, "wall_time_s": res.wall_time_s,
                                 "final_cost": res.final_cost,
                                 "points": np.asarray(res.points).tolist()})
        if stopped or stop():
            raise KeyboardInterrupt(f"{', '.join(stopped) or 'the searches'} "
                                    f"unfinished; finished cells in {rfile}, greedy "
                                    f"checkpoints in {out / 'checkpoints'}; rerun with --resume")
        for method in searches:
            s = method.split("_", 1)[0]
            plan = f"{method}_plan"
            if not all(lab in cells.get(plan, {}) for lab in labels):
                pts = np.asarray(cells[method]["nominal"]["points"])
                probs = problems[s]
                t = time.perf_counter()
                runs = [plan_run(p, pts) for p in probs]
                trajs = batch_simulate(runs)
                wall = time.perf_counter() - t
                for lab, p, tr, r in zip(labels, probs, trajs, runs, strict=True):
                    record(plan, lab, {**measure(p.model, p.scene, tr, 0.0, run_control(r)),
                                       "wall_time_s": wall / len(probs), "batched": True})
    timing["whole_run_s"] = time.perf_counter() - t_all
    if resume and (out / "timing.json").exists():  # the times of the sessions before
        timing = _add_timing(read_json(out / "timing.json", "robustness timing").data, timing)
    wall = timing["whole_run_s"]
    write_json(out / "timing.json", timing)
    rows = _render(out, cells, settings, str(start.model.name), wall)
    return {"cells": cells, "scenes": labels, "methods": rows, "settings": settings,
            "wall_time_s": wall}


def _add_timing(before: dict, now: dict) -> dict:
    """A resumed run's timing: every time and count summed over its sessions (a resume
    that finds every cell done adds about nothing), ``sessions`` counting them."""
    out = dict(now)
    for k, v in before.items():
        if k.endswith(("_s", "_searches", "_runs", "_resumed")) and isinstance(v, int | float):
            out[k] = v + now.get(k, 0)
    out["sessions"] = int(before.get("sessions", 1)) + 1
    return out


def check_resume_settings(source: str, was: dict, now: dict) -> None:
    """Refuse (:class:`ConfigError`) to resume a run whose settings ``was`` differ from
    ``now`` in anything but the methods (a resume may add methods). A run written before
    the device count was recorded (no ``devices``) is not refused for it."""
    skip = {"methods", "inputs"} | ({"devices"} if "devices" not in was else set())
    same = {k: v for k, v in now.items() if k not in skip}
    old = {k: v for k, v in was.items() if k not in skip}
    if old != same:
        raise ConfigError(source, "settings", "the settings of this run to resume it (same "
                          "config, --perturb, --quick, --margin, --dt, device count)", old)


def _render(out: Path, cells: dict, settings: dict, model: str, wall: float) -> list[str]:
    """The tables and heat map of a run from its cells; returns the rows (every chosen
    method, each followed by its replayed plan where there is one)."""
    labels, chosen = settings["scenes"], settings["methods"]
    rows = [m for c in chosen for m in (c, f"{c}_plan") if m in cells]
    write_tables(out, cells, rows, labels, settings, model, wall)
    plot_heatmap(out / "heatmap.png", cells, rows, labels, settings["required_margin"],
                 title=heatmap_title(model, settings))
    return rows


def write_tables(out: Path, cells: dict, rows: list[str], labels: list[str], settings: dict,
                 model: str, wall: float) -> None:
    f_req = settings["required_margin"]
    keys = ["grasped", "first_pass", "closest_m", "margin", "grasp_time_s", "peak_kinetic_J",
            "trunk_deg", "rollouts", "wall_time_s"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method", "scene", "success"] + keys)
    for m in rows:
        for lab in labels:
            r = cells[m][lab]
            w.writerow([m, lab, success(r, f_req)] + [
                "" if r.get(k) is None else (f"{r[k]:.6g}" if isinstance(r[k], float)
                                             else r[k]) for k in keys])
    atomic_write_text(out / "table.csv", buf.getvalue())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method", "successes", "scenes", "success_rate", "grasped", "mean_margin",
                "worst_margin"])
    rates = {}
    for m in rows:
        rs = [cells[m][lab] for lab in labels]
        n_ok = sum(success(r, f_req) for r in rs)
        margins = [r["margin"] for r in rs]
        rates[m] = (n_ok, len(rs), sum(r["grasped"] for r in rs), float(np.mean(margins)),
                    float(np.max(margins)))
        w.writerow([m, n_ok, len(rs), f"{n_ok / len(rs):.3f}", rates[m][2],
                    f"{rates[m][3]:.4f}", f"{rates[m][4]:.4f}"])
    atomic_write_text(out / "rates.csv", buf.getvalue())
    budget = _budget_text(settings)
    md = [f"# jaxbrach robustness: {model}", "",
          f"Config `{_rel(settings['config'])}`; perturbations `{' '.join(settings['perturb'])}`"
          f" (one at a time; `scenes/` holds each scene's configs); {budget}"
          + (f"; searches require a grasp margin of {settings['margin']}"
             if settings["margin"] else "") + f". Whole run {wall:.0f} s.", "",
          "Cell: margin achieved = closest approach over the whole rollout / grasp radius "
          "(below 1: the palm came inside the radius), then the grasp time (s) with * when "
          "the grasp is on the first pass; **bold** = success (grasped with margin <= "
          f"{f_req:g}). `<method>_plan`: the control points the search found on the nominal "
          "scene, played unchanged on each scene.", "",
          "| method | " + " | ".join(labels) + " | success rate |",
          "|---|" + "---|" * (len(labels) + 1)]
    for m in rows:
        cs = []
        for lab in labels:
            r = cells[m][lab]
            txt = f"{r['margin']:.2f}"
            if r["grasped"]:
                txt += f" ({r['grasp_time_s']:.2f} s{'*' if r['first_pass'] else ''})"
            cs.append(f"**{txt}**" if success(r, f_req) else txt)
        n_ok, n = rates[m][:2]
        md.append(f"| {m} | " + " | ".join(cs) + f" | {n_ok}/{n} |")
    md += ["", "Peak kinetic energy up to the grasp [J] and the trunk's angle from the "
           "vertical at the grasp (closest approach if none) [deg]:", "",
           "| method | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for m in rows:
        md.append(f"| {m} | " + " | ".join(
            f"{format_energy(cells[m][lab]['peak_kinetic_J'])} J, "
            f"{cells[m][lab]['trunk_deg']:+.0f} deg"
            for lab in labels) + " |")
    md += ["", "![margin per method and scene](heatmap.png)", ""]
    atomic_write_text(out / "table.md", "\n".join(md))


def plot_heatmap(path: Path, cells: dict, rows: list[str], labels: list[str], f_req: float,
                 title: str) -> None:
    """Margin achieved per method x scene: the searches on each scene (left) and, for the
    searches, their nominal plan replayed on each scene (right, same rows); each cell
    shows the margin, a check mark for a success; rows are labelled with their successes."""
    from matplotlib.colors import TwoSlopeNorm

    from ..io import save_figure, subplots

    main = [m for m in rows if not m.endswith("_plan")]
    plans = [f"{m}_plan" if f"{m}_plan" in rows else None for m in main]
    panels = [("searched (or run) on each scene", main)]
    if any(plans):
        panels.append(("nominal plan replayed on each scene", plans))
    norm = TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=3.0)
    fig, axes = subplots(1, len(panels), squeeze=False, sharey=True, layout="constrained",
                             figsize=(1.05 * len(labels) * len(panels) + 4.2,
                                      0.46 * len(main) + 2.2))
    im = None
    for ax, (name, ms) in zip(axes[0], panels, strict=True):
        z = np.array([[cells[m][lab]["margin"] if m else np.nan for lab in labels]
                      for m in ms], float)
        im = ax.imshow(np.clip(z, 0, 3), cmap="RdYlGn_r", norm=norm, aspect="auto")
        for i, m in enumerate(ms):
            if m is None:
                ax.text(len(labels) / 2 - 0.5, i, "(not a search)", ha="center",
                        va="center", fontsize=7.5, color="0.4")
                continue
            for j, lab in enumerate(labels):
                r = cells[m][lab]
                ok = success(r, f_req)
                v = r["margin"]
                dark = v > 2.2 or v < 0.25  # white on the ends of the colour map
                ax.text(j, i, (f"{v:.2f}" if v < 10 else f"{v:.0f}") + (" ✓" if ok else ""),
                        ha="center", va="center", fontsize=7.5,
                        color="white" if dark else "black",
                        fontweight="bold" if ok else "normal")
        ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=8)
        ax.set_xticks(np.arange(len(labels) + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(len(ms) + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", lw=1.2)
        ax.tick_params(which="minor", length=0)
        ax.set_title(name, fontsize=9)

    def lab_of(m):
        n_ok = sum(success(cells[m][lab], f_req) for lab in labels)
        return f"{m}  ({n_ok}/{len(labels)})"

    axes[0][0].set_yticks(range(len(main)), [lab_of(m) for m in main], fontsize=8)
    if len(panels) > 1:
        right = axes[0][1].secondary_yaxis("right")
        counts = [f"({sum(success(cells[p][lab], f_req) for lab in labels)}/{len(labels)})"
                  if p else "" for p in plans]
        right.set_yticks(range(len(main)), counts, fontsize=8)
        right.tick_params(length=0)
    fig.suptitle(title, fontsize=9.5)
    cb = fig.colorbar(im, ax=axes[0].tolist(), fraction=0.03, pad=0.02)
    cb.set_label("closest approach / grasp radius (clipped at 3; ✓ = success)", fontsize=8)
    save_figure(fig, path)


def rewrite(out: str | Path) -> dict:
    """Re-render a finished run's tables and heat map from its ``results.json``."""
    out = Path(out)
    res = read_json(out / "results.json", "robustness results").data
    timing = read_json(out / "timing.json", "robustness timing").data \
        if (out / "timing.json").exists() else {}
    _render(out, res["cells"], res["settings"], _config_model(out),
            timing.get("whole_run_s", math.nan))
    return res


def _config_model(out: Path) -> str:
    """The model's name, from the nominal scene's ``model.toml``."""
    return str(read_toml(out / "scenes" / "nominal" / "model.toml").data["name"])


def _budget_text(settings: dict) -> str:
    grad = any("bfgs" in m for m in settings["methods"])
    if settings["quick"]:
        return "quick budget: greedy 2 rounds" + (", gradient 10 steps" if grad else "") + \
            " per stage"
    r = settings["greedy_max_rounds"]
    rounds = f"at most {r} rounds" if r else "at most the config's max_rounds"
    return (f"greedy {rounds} per stage" + (
        f", gradient {settings['gradient_max_steps']} steps per stage" if grad
        else "; no gradient rows"))


def heatmap_title(model: str, settings: dict) -> str:
    budget = _budget_text(settings)
    req = settings["required_margin"]
    need = f"searches require {settings['margin']:g}" if settings["margin"] else \
        "no margin required of the searches"
    return (f"{model}: margin achieved = closest approach / grasp radius\n({budget}; {need}; "
            f"success = grasped with margin <= {req:g})")
