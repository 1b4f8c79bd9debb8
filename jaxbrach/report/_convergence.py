"""Is every shipped result converged in its step? (thesis §3.3 integrates with fixed-step
RK4.) Each shipped run at its own step and again at half of it, compared by
``jaxbrach.experiments`` (``convergence_measure``, ``half_step_compare``; bounds in
``TOLERANCES``): verdicts, located grasp times and closest approaches, the energy each
catch removes, peak E_k, the work-energy residual.

Sections (:data:`SECTIONS`), each a function of the results directory giving table rows:

* ``experiments``: the free swings and tailored experiments of ``configs/experiments/``;
* ``ladders``: every ladder of ``configs/ladders/``, the whole traverse simulated again at
  half the step (a tailored swing is its controller);
* ``compare``: each searched row of ``<results>/compare/*/``, its committed control
  points replayed open loop at the search's step and at half of it (the search itself
  is not repeated);
* ``robustness``: every searched cell (and nominal plan) of ``<results>/robustness/*/``,
  its control points replayed on its scene;
* ``gaits``: ``<results>/ladders/gait_*/``, from the half-step check ``jaxbrach gait``
  records; a solve that did not converge is no gait and fails here;
* ``recorded``: the sweep, integrate and interactive runs, from the half-step check each
  run recorded when it was made (their events as the run recorded them).
"""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import jax
import numpy as np

from .._configs import as_file, shipped_dir
from ..control import load_control_points
from ..experiments import (
    TOLERANCES,
    experiment_control,
    experiment_trajectory,
    half_step_rollout,
    load_experiment,
)
from ..experiments import convergence_measure as measure
from ..experiments import half_step_compare as compare
from ..ladder import load_ladder, measure_traverse, run_traverse
from ..search import load_problem, rollout, rollout_control

HEAD = ("| run | dt [s] | verdict at dt | at dt/2 | Δ grasp time [s] | Δ closest [m] | "
        "Δ lost at catch [J] | Δ peak E_k | residual at dt | converged |")
NOT_COVERED = [
    ("robustness/*", "the free swing and tailored cells (no control points; their "
     "controllers are checked on the nominal scene above); the cells' searches are not "
     "repeated, only their results replayed"),
    ("ladders/gait_*", "the solve is not repeated: the half-step check `jaxbrach gait` "
     "recorded is judged (its catch miss at dt/2 as the closest approach's change)"),
]


def _g(v, spec=".2g"):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def _verdict(m: dict) -> str:
    return (f"grasp {m['grasp_time_s']:.4f} s" if m["grasped"]
            else f"miss ({m['closest_approach_m']:.4f} m)")


def _row(name: str, dt: float, a: dict, b: dict, c: dict, verdict=None) -> str:
    verdict = verdict or _verdict
    ok = "yes" if c["ok"] else "**no**: " + ", ".join(c["fails"])
    return (f"| {name} | {dt:g} | {verdict(a)} | {verdict(b)} | {_g(c['d_grasp_time_s'])} | "
            f"{_g(c['d_closest_m'])} | {_g(c['d_energy_lost_J'])} | "
            f"{_g(100 * c['d_peak_rel'], '.2g')} % | {_g(c['residual'])} | {ok} |")


def experiments(results: Path, say) -> list[str]:
    rows = []
    for path in sorted((shipped_dir("experiments")).glob("*.toml")):
        cfg = load_experiment(path)
        ctl = experiment_control(cfg)
        a = measure(cfg.model, cfg.scene, experiment_trajectory(cfg), cfg.release, ctl)
        b = measure(cfg.model, cfg.scene, experiment_trajectory(cfg, refine=2), cfg.release,
                    ctl)
        c = compare(a, b)
        rows.append((_row(path.stem, cfg.dt, a, b, c), c["ok"]))
        say(f"experiment {path.stem}: {'ok' if c['ok'] else c['fails']}")
    return rows


def ladders(results: Path, say) -> list[str]:
    rows = []
    for path in sorted((shipped_dir("ladders")).glob("*.toml")):
        cfg = load_ladder(path)
        t0 = time.perf_counter()
        tra = measure_traverse(run_traverse(cfg))
        trb = measure_traverse(run_traverse(cfg.with_solver(cfg.solver.halved())))
        say(f"ladder {path.stem}: both steps in {time.perf_counter() - t0:.0f} s")
        for k in range(max(len(tra), len(trb))):
            if k >= len(tra) or k >= len(trb):
                rows.append((f"| {path.stem} swing {k + 1} | {cfg.dt:g} | "
                             f"{'-' if k >= len(tra) else _verdict(tra[k])} | "
                             f"{'-' if k >= len(trb) else _verdict(trb[k])} | - | - | - | - "
                             "| - | **no**: the traverses stop at different swings |", False))
                continue
            c = compare(tra[k], trb[k])
            rows.append((_row(f"{path.stem} swing {k + 1}", cfg.dt, tra[k], trb[k], c),
                         c["ok"]))
    return rows


def compares(results: Path, say) -> list[str]:
    rows = []
    for d in sorted((results / "compare").iterdir()):
        settings = json.loads((d / "settings.json").read_text())
        config = as_file(settings["config"])
        with open(d / "table.csv", newline="") as f:
            table = list(csv.DictReader(f))
        problems = {}
        for r in table:
            label, strategy = r["method"], r["strategy"]
            cp_path = d / label / "control_points.json"
            if strategy == "-" or not cp_path.exists():
                continue  # free swing and tailored: the experiments' own section
            if strategy not in problems:
                problems[strategy] = load_problem(config, strategy)
            prob = problems[strategy]
            cp, _ = load_control_points(cp_path, prob.model)
            pts = np.asarray(cp.points)
            ctl = rollout_control(prob, pts)
            a = measure(prob.model, prob.scene, rollout(prob, pts), 0.0, ctl)
            half = jax.device_get(half_step_rollout(prob, pts))
            b = measure(prob.model, prob.scene, half, 0.0, ctl)
            c = compare(a, b)
            rows.append((_row(f"compare/{d.name} {label}", prob.dt, a, b, c), c["ok"]))
        say(f"compare {d.name}: {len(table)} rows")
    return rows


def robustness(results: Path, say) -> list[str]:
    """Every searched cell of ``results/robustness/*/`` (and every ``<method>_plan`` cell:
    the nominal scene's points on a moved one), its committed control points replayed on
    its scene's search config (``scenes/<scene>/search.toml``) at the step and at half of
    it. The free swing and tailored cells have no points to replay."""
    rows = []
    for d in sorted((results / "robustness").iterdir()):
        if not (d / "results.json").exists():
            continue
        cells = json.loads((d / "results.json").read_text())["cells"]
        problems = {}
        for method, by_scene in cells.items():
            own = method.removesuffix("_plan")
            if "points" not in cells[own].get("nominal", {}):
                continue  # the free swing, tailored control: no control points
            strategy = own.split("_")[0]
            for scene in by_scene:
                cell = cells[own]["nominal" if method.endswith("_plan") else scene]
                key = (scene, strategy)
                if key not in problems:
                    problems[key] = load_problem(d / "scenes" / scene / "search.toml",
                                                 strategy)
                prob = problems[key]
                pts = np.asarray(cell["points"], float)
                ctl = rollout_control(prob, pts)
                a = measure(prob.model, prob.scene, rollout(prob, pts), 0.0, ctl)
                half = jax.device_get(half_step_rollout(prob, pts))
                b = measure(prob.model, prob.scene, half, 0.0, ctl)
                c = compare(a, b)
                rows.append((_row(f"robustness/{d.name} {method} @{scene}", prob.dt, a, b, c),
                             c["ok"]))
        say(f"robustness {d.name}: {len(problems)} scene problems")
    return rows


def _from_check(integration: dict, check: dict, grasped: bool) -> tuple[dict, dict, dict]:
    """(at dt, at dt/2, comparison) from a run's recorded half-step check: its deltas as
    the run measured them, judged by the same bounds as :func:`compare`."""
    half = check["half_step"]
    nan = float("nan")

    def num(v):
        return nan if v is None else float(v)

    res = num(integration.get("relative_to_peak_kinetic"))
    a = {"grasped": grasped, "grasp_time_s": nan, "closest_approach_m": nan,
         "peak_kinetic_J": nan, "residual": res}
    b = {"grasped": bool(half["grasped"]), "grasp_time_s": num(half.get("grasp_time_s")),
         "closest_approach_m": num(half["closest_approach_m"]),
         "peak_kinetic_J": num(half["peak_kinetic_J"]), "residual": res}
    peak = b["peak_kinetic_J"]
    c = {"verdict_kept": bool(check["grasp_kept"]),
         "d_grasp_time_s": num(check.get("grasp_time_change_s")),
         "d_closest_m": num(check.get("closest_approach_change_m")), "d_energy_lost_J": nan,
         "d_peak_rel": num(check.get("peak_kinetic_change_J")) / peak, "residual": res}
    fails = [] if c["verdict_kept"] else ["verdict"]
    for name, key, bound in (("grasp time", "d_grasp_time_s", TOLERANCES["grasp_time_s"]),
                             ("closest approach", "d_closest_m",
                              TOLERANCES["closest_approach_m"]),
                             ("peak E_k", "d_peak_rel", TOLERANCES["peak_kinetic_rel"])):
        if not (math.isnan(c[key]) or c[key] <= bound):
            fails.append(name)
    if not res <= TOLERANCES["residual"]:
        fails.append("residual")
    c.update(fails=fails, ok=not fails)
    return a, b, c


def gaits(results: Path, say) -> list[str]:
    """Every ``results/ladders/gait_*/gait.json``: the found swing played at half the step
    (recorded by ``jaxbrach gait``), its catch miss there against the closest-approach
    bound and the change of the energy the catch removes against the per-catch bound."""
    rows = []
    for f in sorted((results / "ladders").glob("gait_*/gait.json")):
        g = json.loads(f.read_text())
        name = f"ladders/{f.parent.name}"
        if not g.get("converged"):
            rows.append((f"| {name} | {_g(g.get('dt_s'), '.3g')} | no gait (state residual "
                         f"{g['residual']['state_norm']:.1e}) | - | - | - | - | - | - | "
                         "**no**: the solve did not converge |", False))
            continue
        h = g["half_step"]
        fails = [k for k, v, bound in (
            ("closest approach", h["catch_miss_m"], TOLERANCES["closest_approach_m"]),
            ("lost at catch", h["energy_lost_change_J"], TOLERANCES["energy_lost_J"]))
            if not v <= bound]
        ok = "yes" if not fails else "**no**: " + ", ".join(fails)
        rows.append((f"| {name} | {g['dt_s']:.3g} | gait (catch {g['catch_time_s']:.4f} s) | "
                     f"misses by {h['catch_miss_m']:.1e} m | - | {_g(h['catch_miss_m'])} | "
                     f"{_g(h['energy_lost_change_J'])} | - | - | {ok} |", not fails))
    say(f"gaits: {len(rows)}")
    return rows


def _verdict_only(m: dict) -> str:
    if not math.isnan(m["grasp_time_s"]):
        return _verdict(m)
    if m["grasped"]:
        return "grasp"
    return "miss" if math.isnan(m["closest_approach_m"]) else _verdict(m)


def recorded(results: Path, say) -> list[str]:
    rows = []
    res = results
    runs = []
    for kind in ("integrate", "interactive"):
        for f in sorted((res / kind).glob("*/summary.json")):
            s = json.loads(f.read_text())
            runs.append((f"{kind}/{f.parent.name} (events {s.get('events', 'sampled')})", s))
    for f in sorted((res / "sweep").glob("*/sweep.json")):
        for r in json.loads(f.read_text())["rows"]:
            runs.append((f"sweep/{f.parent.name} energy {r['energy']:g} gesture "
                         f"{r['gesture']:g} {r['method']}", r))
    for name, r in runs:
        if "half_step_check" not in r:
            continue
        a, b, c = _from_check(r["integration"], r["half_step_check"], bool(r["grasped"]))
        rows.append((_row(name, r["integration"]["dt_s"], a, b, c, _verdict_only), c["ok"]))
    say(f"recorded: {len(rows)} runs")
    return rows


SECTIONS = {"experiments": ("Experiments (`configs/experiments/`)", experiments),
            "ladders": ("Ladders (`configs/ladders/`), swing by swing", ladders),
            "compare": ("Searched compare rows (`results/compare/*/`), control replayed",
                        compares),
            "robustness": ("Robustness cells (`results/robustness/*/`), control replayed on "
                           "their scenes", robustness),
            "gaits": ("Gaits (`results/ladders/gait_*/`), from their recorded half-step "
                      "checks", gaits),
            "recorded": ("Sweep, integrate and interactive runs, from their recorded "
                         "half-step checks", recorded)}


def convergence_report(results: Path, only: list[str], previous: str | None = None,
                       say=print) -> tuple[str, int]:
    """``convergence.md`` with the sections ``only`` run afresh (``results``: the results
    directory read), the others kept from ``previous`` (the current file's text); and
    the number of rows not converged."""
    t0 = time.perf_counter()
    lines = ["# Convergence of the shipped results", "",
             "Made by `jaxbrach report convergence`: every shipped run at its own step and "
             "again at half of it (`jaxbrach.experiments._convergence`). Converged means: the "
             "same grasp/miss verdicts, grasp times within "
             f"{TOLERANCES['grasp_time_s'] * 1e3:g} ms, closest approaches within "
             f"{TOLERANCES['closest_approach_m'] * 1e3:g} mm, the energy a catch removes "
             f"within {TOLERANCES['energy_lost_J']:g} J, the peak kinetic energy within "
             f"{TOLERANCES['peak_kinetic_rel'] * 100:g} %, and a work-energy residual at the "
             f"run's step of at most {TOLERANCES['residual']:g} of its peak kinetic energy. "
             "Grasps and closest approaches are located between samples (a grasped run's "
             "closest approach is the grasp radius).", ""]
    sections = _existing_sections(previous) if set(only) != set(SECTIONS) else {}
    for key in only:
        title, fn = SECTIONS[key]
        rows = fn(Path(results), say)
        sections[title] = [f"## {title}", "", HEAD, "|" + "---|" * 10, *(r for r, _ in rows),
                           ""]
    body = [line for title, _ in SECTIONS.values() if title in sections
            for line in sections[title]]
    failed = sum(line.startswith("| ") and "| **no**" in line for line in body)
    kept = [SECTIONS[k][0] for k in SECTIONS if k not in only and SECTIONS[k][0] in sections]
    lines += body
    lines += ["## Not checked by this report yet", "",
              *(f"- `{name}`: {why}." for name, why in NOT_COVERED), "",
              f"{failed} row(s) not converged; this run ({', '.join(only)}) "
              f"{time.perf_counter() - t0:.0f} s (jax {jax.__version__})" +
              (f"; kept from the previous run: {', '.join(kept)}" if kept else "") + ".", ""]
    return "\n".join(lines), failed


def _existing_sections(previous: str | None) -> dict[str, list[str]]:
    """The sections of the current ``convergence.md`` by title (the sections not run
    are kept)."""
    if not previous:
        return {}
    out: dict[str, list[str]] = {}
    title = None
    for line in previous.splitlines():
        if line.startswith("## "):
            title = line[3:]
            out[title] = []
        if title is not None:
            out[title].append(line)
    titles = {t for t, _ in SECTIONS.values()}
    return {t: lines for t, lines in out.items() if t in titles}
