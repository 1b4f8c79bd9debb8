"""The committed robustness runs and their summary: every method of ``jaxbrach compare``
(free swing, tailored control, every strategy's greedy search and LBFGSB from zero torque
and from the tailored run's torques, thesis Chapter 5 and Table 8.1) on the target bar
moved, for the 9-link and the 3-link, without and with a required grasp margin.

Each run is ``jaxbrach robustness`` (:func:`robustness_run`: its config and options) into
``<out>/<run>/``; :func:`robustness_summary` renders ``README.md`` from the runs'
``results.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._configs import shipped_dir
from ..experiments import format_energy
from ..io import Column, Table

PERTURB = ["target_x=-0.1,-0.05,0.05,0.1", "target_y=0.05"]
SEARCHES = ("greedy", "lbfgsb", "greedy_tailored", "lbfgsb_tailored")
NINE = ["free_swing", "tailored"] + [f"{s}_{m}" for s in ("phc", "fhc", "pfhc")
                                     for m in SEARCHES]
THREE = ["free_swing", "tailored"] + [f"phc_{m}" for m in SEARCHES]  # the 3-link: PHC only
#: run name -> (search config in configs/search/, required margin or None, methods)
RUNS = {
    "nine_link": ("nine_link.toml", None, NINE),
    "nine_link_margin_0.75": ("nine_link.toml", 0.75, NINE),
    "three_link": ("three_link.toml", None, THREE),
    "three_link_margin_0.75": ("three_link.toml", 0.75, THREE),
}


def robustness_run(run: str, *, quick: bool = False, gradient_steps: int | None = None,
                   gradient: bool = True) -> tuple[Path, dict]:
    """The search config and the ``jaxbrach robustness`` options of one run of
    :data:`RUNS`: the full budget of ``compare`` (``quick``: its quick one;
    ``gradient_steps``: gradient steps per stage instead; ``gradient=False``: without the
    LBFGSB rows), resuming what the run directory holds."""
    from ..search import Budget

    cfg, margin, methods = RUNS[run]
    budget = Budget.of(quick)
    if gradient_steps:
        budget = Budget(budget.max_rounds, gradient_steps)
    if not gradient:
        methods = [m for m in methods if "lbfgsb" not in m]
    return shipped_dir("search") / cfg, {"perturb": PERTURB, "methods": methods,
                                         "quick": quick, "margin": margin, "resume": True,
                                         "budget": budget}


def _load(out: Path, run: str) -> dict | None:
    """A run's results.json and timing.json, or None if it has not run."""
    d = out / run
    if not (d / "results.json").exists():
        return None
    res = json.loads((d / "results.json").read_text())
    t = d / "timing.json"
    res["timing"] = json.loads(t.read_text()) if t.exists() else {}
    return res


def _budget(settings: dict) -> str:
    if settings["quick"]:
        return "quick budget (greedy 2 rounds per stage, gradient 10 steps per stage)"
    if not any("lbfgsb" in m or "bfgs" in m for m in settings["methods"]):
        return ("the full greedy budget (at most the config's max_rounds, 20, per stage); "
                "no gradient rows (made with `jaxbrach report robustness --no-gradient`: "
                "the LBFGSB batch did not fit in the time on the loaded machine)")
    if settings["gradient_max_steps"] != 60:
        return (f"the full greedy budget (at most the config's max_rounds, 20, per stage) "
                f"with {settings['gradient_max_steps']} gradient steps per stage (the full "
                "60 did not fit in the time on the loaded machine)")
    rounds = settings["greedy_max_rounds"] or "the config's max_rounds, 20,"
    return (f"full budget (greedy at most {rounds} rounds per stage, gradient "
            f"{settings['gradient_max_steps']} steps per stage)")


def _stats(cells: dict, m: str, f: float) -> dict:
    rs = list(cells[m].values())
    return {"n": len(rs), "grasped": sum(r["grasped"] for r in rs),
            "within": sum(r["grasped"] and r["margin"] <= f for r in rs),
            "mean": float(np.mean([r["margin"] for r in rs])),
            "worst": float(np.max([r["margin"] for r in rs])),
            # a peak written as null is not a number (a rollout that went to NaN): the
            # mean over the scenes is then not a number either
            "peak": float(np.mean([np.nan if r["peak_kinetic_J"] is None
                                   else r["peak_kinetic_J"] for r in rs])),
            "rollouts": sum(int(r.get("rollouts") or 0) for r in rs)}


MARGIN_COLUMNS = [  # x_: the run without a margin term, y_: the searches requiring one
    Column("method"), Column("x_grasped", "grasped"), Column("x_within", "within 0.75"),
    Column("y_grasped", "grasped, requiring"), Column("y_within", "within 0.75, requiring"),
    Column("x_mean", "mean margin", ".2f"), Column("y_mean", "mean, requiring", ".2f"),
    Column("x_worst", "worst", ".2f"), Column("y_worst", "worst, requiring", ".2f"),
    Column("x_peak", "peak E_k [J]"), Column("y_peak", "peak E_k, requiring"),
    Column("x_rollouts", "rollouts"), Column("y_rollouts", "rollouts, requiring")]


def _margin_section(model: str, plain: dict, strict: dict) -> list[str]:
    """What requiring a margin of 0.75 of the searches changes, measured."""
    f = 0.75
    a, b = plain["cells"], strict["cells"]
    methods = [m for m in a if m in b]
    md = [f"### {model}: what requiring a margin of {f} changes", "",
          f"Left: the run without a margin term; right: the searches require {f} "
          f"(`[search] grasp_margin = {f}`: every stage with a distance weight pays "
          f"`w_M max(0, D - {f} R)`). Within {f} = grasped with the closest approach "
          f"<= {f} R = {f * 0.04:.3f} m. Mean/worst margin over the six scenes; peak E_k "
          "averaged over the scenes; rollouts summed over the scenes.", ""]
    tot = {"plain": [0, 0, 0], "strict": [0, 0, 0]}
    up, down, rows = [], [], []
    for m in methods:
        x, y = _stats(a, m, f), _stats(b, m, f)
        n = x["n"]
        rows.append({"method": m, "x_grasped": f"{x['grasped']}/{n}",
                     "x_within": f"{x['within']}/{n}", "y_grasped": f"{y['grasped']}/{n}",
                     "y_within": f"{y['within']}/{n}", "x_mean": x["mean"],
                     "y_mean": y["mean"], "x_worst": x["worst"], "y_worst": y["worst"],
                     "x_peak": format_energy(x["peak"]), "y_peak": format_energy(y["peak"]),
                     "x_rollouts": x["rollouts"] or "-", "y_rollouts": y["rollouts"] or "-"})
        if m in ("free_swing", "tailored") or m.endswith("_plan"):
            continue
        for k, st in (("plain", x), ("strict", y)):
            tot[k] = [tot[k][0] + st["n"], tot[k][1] + st["grasped"], tot[k][2] + st["within"]]
        if y["within"] > x["within"]:
            up.append(f"{m} ({x['within']} -> {y['within']})")
        elif y["within"] < x["within"]:
            down.append(f"{m} ({x['within']} -> {y['within']})")
    md += Table(MARGIN_COLUMNS, rows).markdown_lines()

    def measured(c):  # a cell's measurements (its wall time aside)
        return {lab: {k: v for k, v in r.items() if k != "wall_time_s"} for lab, r in c.items()}

    same_fixed = all(measured(a[m]) == measured(b[m]) for m in ("free_swing", "tailored")
                     if m in a and m in b)
    n, g0, w0 = tot["plain"]
    _, g1, w1 = tot["strict"]
    md += ["", f"Measured, over the {n} search cells (every search method x scene, plans "
           f"excluded): grasped {g0} -> {g1}, within {f} of the radius {w0} -> {w1} when the "
           f"searches require {f}. More cells within {f}: {', '.join(up) or 'none'}. Fewer: "
           f"{', '.join(down) or 'none'}. The free swing and tailored rows do not search: "
           + ("identical in both runs (checked)." if same_fixed else
              "**they differ between the runs** (they should not)."), ""]
    return md


SUCCESS_COLUMNS = [Column("method"), Column("success"), Column("worst", "worst margin", ".2f"),
                   Column("success_req", "success, requiring 0.75"),
                   Column("worst_req", "worst margin, requiring 0.75")]


def robustness_summary(out: Path) -> str:
    """``README.md`` of the robustness runs under ``out``, from their results."""
    from ..search import RESIDUAL_BOUND

    out = Path(out)
    md = ["# Robustness: every method on moved target bars", "",
          "Generated by `jaxbrach report robustness` — do not edit. Each run is "
          "`jaxbrach robustness <config> --perturb " + " ".join(PERTURB) +
          " [--margin 0.75]` (its directory holds the table, rates, heat map, timing and "
          "every scene's configs). The searches of all scenes run together with the scene "
          "as data (`jaxbrach/search/_scenes.py`): every greedy search of every method and "
          "scene in lockstep, one batched physics call per round, then each optimiser's "
          "runs over every scene as one vmapped batch (lockstep against scene by scene: "
          "[results/bench/robustness.md](../bench/robustness.md)).", "",
          "Margin achieved = closest approach over the rollout / grasp radius (0.04 m); "
          "success = grasped with margin <= the required one (1, or 0.75 in the runs "
          "requiring it). `<method>_plan`: the control points the search found on the "
          "nominal scene replayed on each scene. Methods: the free swing, tailored control, "
          "and for every strategy of the config the greedy search and LBFGSB, each from "
          "zero torque and from the tailored run's torques.", ""]
    for model in ("nine_link", "three_link"):
        plain, strict = _load(out, model), _load(out, f"{model}_margin_0.75")
        if plain is None:
            continue
        md += [f"## {model}", ""]
        # made before the cells' events were located and the searches refused rollouts
        # unresolved over the whole interval (settings.json says how a run was made)
        stale = [r for r in (plain, strict) if r and (
            r["settings"].get("events") != "located"
            or r["settings"].get("search_residual_bound") != RESIDUAL_BOUND)]
        if stale:
            md += [f"**Stale**: the {model} tables below were made before the cells' events "
                   "were located and before the searches refused rollouts unresolved by "
                   "their step over the whole control interval (their settings.json has no "
                   "`events`/`search_residual_bound`); `results/convergence.md` replays "
                   "their cells at half the step. Regenerate with `jaxbrach report "
                   f"robustness --only {model} {model}_margin_0.75 --fresh`.", ""]
        for run, r in ((model, plain), (f"{model}_margin_0.75", strict)):
            if r is None:
                continue
            t = r["timing"]
            wall = (f"; whole run {t['whole_run_s']:.0f} s (greedy lockstep of "
                    f"{t['greedy_searches']} searches {t['greedy_s']:.0f} s, gradient "
                    f"batches of {t['gradient_runs']} runs {t['gradient_s']:.0f} s)"
                    if "whole_run_s" in t else "")
            if t.get("greedy_resumed"):
                wall += (f"; the run was interrupted and resumed: {t['greedy_resumed']} greedy "
                         "searches continued from their checkpoints, so these times cover "
                         "the last part only")
            md.append(f"- [{run}]({run}/table.md): {_budget(r['settings'])}{wall}.")
        rows = []
        for m in plain["cells"]:
            x = _stats(plain["cells"], m, plain["settings"]["required_margin"])
            y = _stats(strict["cells"], m, 0.75) if strict and m in strict["cells"] else None
            rows.append({"method": m, "success": f"{x['within']}/{x['n']}", "worst": x["worst"],
                         "success_req": f"{y['within']}/{y['n']}" if y else "-",
                         "worst_req": f"{y['worst']:.2f}" if y else "-"})
        md += ["", *Table(SUCCESS_COLUMNS, rows).markdown_lines()]
        md += ["", f"![{model}]({model}/heatmap.png)", ""]
        if strict is not None:
            md += [f"![{model}, requiring 0.75]({model}_margin_0.75/heatmap.png)", ""]
            if not stale:
                md += _margin_section(model, plain, strict)
    return "\n".join(md)
