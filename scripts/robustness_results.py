"""The committed robustness results (issue 13): every method of ``jaxbrach compare``
(free swing, tailored, and for every strategy greedy and LBFGSB from zero torque and from
the tailored run's torques) on the target bar moved by -0.10, -0.05, +0.05, +0.10 m in x
and +0.05 m in y, for the 9-link and the 3-link, without and with a required grasp margin
of 0.75 (the searches then require it too). Each run is ``jaxbrach robustness``
(jaxbrach.robustness.robustness: the searches of all scenes in lockstep, the scene as
data) into results/robustness/<run>/; a summary is results/robustness/README.md.

Usage: python scripts/robustness_results.py [--only RUN ...] [--quick] [--gradient-steps N]
[--summary-only] [--fresh]
(``--fresh``: each chosen run's directory is deleted first; without it a run resumes, and
a finished run stays as it is)
(``--quick``: greedy 2 rounds per stage, gradient 10 steps per stage; default: the full
budget of ``compare``, the config's greedy rounds and 60 gradient steps per stage;
``--gradient-steps N``: N gradient steps per stage instead; ``--no-gradient``: without the
LBFGSB rows. Every committed run is the full budget with its LBFGSB rows, made with
``--fresh``: the 9-link runs took 573 s and 673 s, the 3-link runs 82 s and 69 s (with the
gradient batches' shared evaluation, ``_batch``; 621 s and 1181 s, 93 s and 76 s with
the fused steps). Before LBFGSB's line search evaluated once per iteration
(``jaxbrach/search/_linesearch.py``), the 9-link's vmapped LBFGSB batch of 36 runs (3
strategies x 2 starts x 6 scenes) took ~15 min to compile and ~2.5 min per step on a
loaded machine, and the 9-link runs were committed without their LBFGSB rows.)
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from jaxbrach.experiments._report import format_energy  # noqa: E402
from jaxbrach.io import atomic_write_text  # noqa: E402
from jaxbrach.robustness import robustness  # noqa: E402
from jaxbrach.robustness._run import rewrite  # noqa: E402
from jaxbrach.search._compare import Budget  # noqa: E402
from jaxbrach.search._objectives import RESIDUAL_BOUND  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "robustness"
PERTURB = ["target_x=-0.1,-0.05,0.05,0.1", "target_y=0.05"]
SEARCHES = ("greedy", "lbfgsb", "greedy_tailored", "lbfgsb_tailored")
NINE = ["free_swing", "tailored"] + [f"{s}_{m}" for s in ("phc", "fhc", "pfhc")
                                     for m in SEARCHES]
THREE = ["free_swing", "tailored"] + [f"phc_{m}" for m in SEARCHES]  # the 3-link: PHC only
#: run name -> (search config, required margin or None, methods)
RUNS = {
    "nine_link": ("configs/search/nine_link.toml", None, NINE),
    "nine_link_margin_0.75": ("configs/search/nine_link.toml", 0.75, NINE),
    "three_link": ("configs/search/three_link.toml", None, THREE),
    "three_link_margin_0.75": ("configs/search/three_link.toml", 0.75, THREE),
}


def _load(run: str) -> dict | None:
    """A run's results.json and timing.json, or None if it has not run."""
    d = OUT / run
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
                "no gradient rows (see scripts/robustness_results.py: the LBFGSB batch did "
                "not fit in the time on the loaded machine)")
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


def _margin_section(model: str, plain: dict, strict: dict) -> list[str]:
    """What requiring a margin of 0.75 of the searches changes, measured (issue 13 §4)."""
    f = 0.75
    a, b = plain["cells"], strict["cells"]
    methods = [m for m in a if m in b]
    md = [f"### {model}: what requiring a margin of {f} changes", "",
          f"Left: the run without a margin term; right: the searches require {f} "
          f"(`[search] grasp_margin = {f}`: every stage with a distance weight pays "
          f"`w_M max(0, D - {f} R)`). Within {f} = grasped with the closest approach "
          f"<= {f} R = {f * 0.04:.3f} m. Mean/worst margin over the six scenes; peak E_k "
          "averaged over the scenes; rollouts summed over the scenes.", "",
          "| method | grasped | within 0.75 | grasped, requiring | within 0.75, requiring | "
          "mean margin | mean, requiring | worst | worst, requiring | peak E_k [J] | "
          "peak E_k, requiring | rollouts | rollouts, requiring |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    tot = {"plain": [0, 0, 0], "strict": [0, 0, 0]}
    up, down = [], []
    for m in methods:
        x, y = _stats(a, m, f), _stats(b, m, f)
        n = x["n"]
        md.append(f"| {m} | {x['grasped']}/{n} | {x['within']}/{n} | {y['grasped']}/{n} | "
                  f"{y['within']}/{n} | {x['mean']:.2f} | {y['mean']:.2f} | "
                  f"{x['worst']:.2f} | {y['worst']:.2f} | {format_energy(x['peak'])} | "
                  f"{format_energy(y['peak'])} | "
                  f"{x['rollouts'] or '-'} | {y['rollouts'] or '-'} |")
        if m in ("free_swing", "tailored") or m.endswith("_plan"):
            continue
        for k, st in (("plain", x), ("strict", y)):
            tot[k] = [tot[k][0] + st["n"], tot[k][1] + st["grasped"], tot[k][2] + st["within"]]
        if y["within"] > x["within"]:
            up.append(f"{m} ({x['within']} -> {y['within']})")
        elif y["within"] < x["within"]:
            down.append(f"{m} ({x['within']} -> {y['within']})")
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


def summary() -> str:
    md = ["# Robustness: every method on moved target bars", "",
          "Generated by `python scripts/robustness_results.py` — do not edit. Each run is "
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
    for model, methods in (("nine_link", NINE), ("three_link", THREE)):
        plain, strict = _load(model), _load(f"{model}_margin_0.75")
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
                   "their cells at half the step. Regenerate with `python "
                   f"scripts/robustness_results.py --only {model} {model}_margin_0.75 "
                   "--fresh`.", ""]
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
        md += ["", "| method | success | worst margin | success, requiring 0.75 | worst "
               "margin, requiring 0.75 |", "|---|---|---|---|---|"]
        for m in plain["cells"]:
            x = _stats(plain["cells"], m, plain["settings"]["required_margin"])
            y = _stats(strict["cells"], m, 0.75) if strict and m in strict["cells"] else None
            md.append(f"| {m} | {x['within']}/{x['n']} | {x['worst']:.2f} | "
                      + (f"{y['within']}/{y['n']} | {y['worst']:.2f} |" if y else "- | - |"))
        md += ["", f"![{model}]({model}/heatmap.png)", ""]
        if strict is not None:
            md += [f"![{model}, requiring 0.75]({model}_margin_0.75/heatmap.png)", ""]
            if not stale:
                md += _margin_section(model, plain, strict)
    return "\n".join(md)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(RUNS))
    ap.add_argument("--quick", action="store_true", help="the quick search budget")
    ap.add_argument("--no-gradient", action="store_true", help="leave out the LBFGSB rows")
    ap.add_argument("--gradient-steps", type=int, help="gradient steps per stage (default: "
                    "the budget's, 60 or 10 with --quick); the greedy rounds stay the budget's")
    ap.add_argument("--summary-only", action="store_true")
    ap.add_argument("--fresh", action="store_true", help="delete each chosen run's directory "
                    "first (without it a finished run is only resumed, which changes nothing)")
    args = ap.parse_args(argv)
    if args.summary_only:  # re-render every run's tables and heat map from its results
        for run in args.only or RUNS:
            if (OUT / run / "results.json").exists():
                rewrite(OUT / run)
    else:
        for run in args.only or RUNS:
            cfg, margin, methods = RUNS[run]
            budget = Budget.of(args.quick)
            if args.gradient_steps:
                budget = Budget(budget.max_rounds, args.gradient_steps)
            if args.no_gradient:
                methods = [m for m in methods if "lbfgsb" not in m]
            if args.fresh and (OUT / run).exists():
                shutil.rmtree(OUT / run)
            res = robustness(ROOT / cfg, OUT / run, PERTURB, methods=methods,
                             quick=args.quick, margin=margin, resume=True, budget=budget)
            print(f"{run}: {len(res['methods'])} methods x {len(res['scenes'])} scenes in "
                  f"{res['wall_time_s']:.0f} s", flush=True)
    atomic_write_text(OUT / "README.md", summary())
    print(f"wrote {OUT / 'README.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
