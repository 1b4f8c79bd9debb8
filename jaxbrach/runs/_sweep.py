"""``jaxbrach sweep``: objective weights over a grid, each grid point optimised
(thesis §5.7: "the relation between the energy term and the gesture term in the objective
function is very sensitive" — this maps it).

Two terms' weights (e.g. the collision weight w_D against the gesture weight w_G) take
every combination of the given values. A weight given for a term replaces that term's
weight in every stage of the strategy that uses the term (weight > 0 in the config); the
other weights stay as configured. Each grid point is optimised twice from zero torque
(either can be left out: ``gradient=False`` / ``--no-gradient``, ``greedy=False`` /
``--no-greedy``):

* the gradient baseline (``jaxopt.LBFGSB``, torque limits as bounds) — all grid points at
  once: one ``vmap`` of the optimiser step over the weights, one compilation;
* the greedy search of §5.2 — all grid points in lockstep (``_lockstep``: one batched
  physics call per round answers every point's candidates; each point's search decides
  exactly what it decides alone), in the paired mode.

Reported per point and method: closest approach, the gesture error G at that moment
(rad, eq. 5.1), grasped, and the exact objective of the last stage. Output: ``table.md``,
``table.csv``, ``tradeoff.png`` (closest approach against gesture error), ``sweep.json``
(every row, the grid and the device count) and ``search.toml`` (the config as run: a
``--dt``, ``sweep(..., dt=)``, replaces its step and is recorded as its ``[solver]``).

The greedy rows do not depend on how many devices the grid is split over (their candidate
costs are bitwise equal, tests/test_devices.py). The LBFGSB rows do, at rounding level: a
device runs a narrower batch, which XLA vectorises differently, and the optimiser's line
searches amplify the difference. The same device count twice gives
bitwise equal rows, so the device count is recorded with the rows.
"""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path

import numpy as np

from .._configs import display_path as _rel
from .._errors import ConfigError
from .._progress import Meter, meter
from ..backend import device_count
from ..experiments import TABLE_HEAD, TABLE_NOTE, run_accuracy, table_cells
from ..io import Table, atomic_write_text, prepare_output_dir, write_json
from ..search import (
    greedy_runs,
    load_problem,
    rollout,
    search_as_run,
    stage_terms,
    sweep_point_problem,
    vmapped_gradient,
)


def sweep(config: str | Path, out: str | Path, grid: dict[str, list[float]], *,
          strategy: str = "fhc", quick: bool = False, greedy: bool = True,
          gradient: bool = True, progress: Meter | None = None, dt: float | None = None
          ) -> list[dict]:
    if not (greedy or gradient):
        raise ConfigError("sweep", "greedy, gradient", "at least one of them true (nothing "
                          "to run)", (greedy, gradient))
    base = load_problem(config, strategy, dt=dt)
    out = prepare_output_dir(out)  # after the config is known good, before the work
    names = list(grid)
    points = [dict(zip(names, vals)) for vals in itertools.product(*grid.values())]
    max_steps = 10 if quick else 60
    max_rounds = 1 if quick else None
    reporter = meter(progress)
    if gradient:
        reporter.phase(f"lbfgsb vmapped over {len(points)} grid points")
        t0 = time.perf_counter()
        xg = vmapped_gradient(base, points, max_steps, reporter)
        t_grad = time.perf_counter() - t0
    greedy_res = {}
    if greedy:  # every grid point's greedy search in lockstep
        jobs = {f"point {i + 1}": (sweep_point_problem(base, pt), base.initial_points(),
                                   {"max_rounds": max_rounds, "mode": "paired"})
                for i, pt in enumerate(points)}
        greedy_res = greedy_runs(jobs, reporter)
    reporter.phase("scoring the grid points")
    rows = []
    last = base.stages[-1]
    for i, pt in enumerate(points):
        runs = [("lbfgsb (vmapped)", xg[i], t_grad)] if gradient else []
        if greedy:
            r = greedy_res[f"point {i + 1}"]
            runs.append(("greedy", r.points, r.wall_time_s))
        for method, pts, wall in runs:
            prob = sweep_point_problem(base, pt)
            traj = rollout(prob, pts)
            terms = stage_terms(prob, prob.stages[-1], traj)
            d = float(terms["distance_m"])
            rows.append({**pt, "method": method, "closest_m": d,
                         "gesture_rad": float(terms["gesture_rad"]),
                         "grasped": d < float(base.scene.grasp_radius),
                         "cost": float(terms["cost"]), "wall_s": wall,
                         **run_accuracy(prob, pts, traj)})
        reporter.phase(f"grid point {i + 1}/{len(points)} {pt}: " + ", ".join(
            f"{r['method']} closest {r['closest_m']:.4f} m" for r in rows[-len(runs):]))
    devices = device_count()
    _write(out, rows, names, base, strategy, last.name, quick, devices)
    atomic_write_text(out / "search.toml", search_as_run(base.source, dt)[0])
    write_json(out / "sweep.json", {"config": _rel(Path(config)), "strategy": strategy,
                                    "grid": grid, "quick": quick, "devices": devices,
                                    "dt_s": base.dt, "rows": rows})
    return rows


def _write(out: Path, rows, names, problem, strategy, stage_name, quick, devices) -> None:
    head = names + ["method", "closest approach [m]", "gesture error G [rad]", "grasped",
                    f"exact objective ({stage_name})", "wall time [s]", *TABLE_HEAD]
    body = [[f"{r[n]:g}" for n in names] + [r["method"], f"{r['closest_m']:.4f}",
                                             f"{r['gesture_rad']:.3f}",
                                             "yes" if r["grasped"] else "no",
                                             f"{r['cost']:.4g}", f"{r['wall_s']:.1f}"]
            + table_cells(r) for r in rows]
    table = Table.text(head, body)  # one description: the CSV and the markdown
    atomic_write_text(out / "table.csv", table.to_csv())
    md = [f"# jaxbrach sweep: {problem.model.name} {strategy.upper()}"
          f"{' (quick)' if quick else ''}", "",
          f"Search config `{_rel(problem.source)}`. Weights of {', '.join(names)} replaced in "
          "every stage that uses the term; gradient runs (LBFGSB) vmapped over the grid; "
          f"the gesture error is G at the closest approach of the last stage ({stage_name}).",
          "", f"Run on {devices} device(s): the LBFGSB rows depend on the device count at "
          "rounding level, which the optimiser amplifies (jaxbrach/runs/_sweep.py); the "
          "greedy rows do not.", "", TABLE_NOTE, "", *table.markdown_lines()]
    md += ["", "![trade-off](tradeoff.png)", ""]
    atomic_write_text(out / "table.md", "\n".join(md))


    from ..io import place_labels, save_figure, subplots

    fig, ax = subplots(figsize=(7.0, 5.2))
    cap = _axis_cap([r["gesture_rad"] for r in rows])
    shown, texts = [], []
    for method, marker in (("lbfgsb (vmapped)", "o"), ("greedy", "s")):
        rs = [r for r in rows if r["method"] == method]
        if not rs:
            continue
        xs = [r["closest_m"] for r in rs]
        ys = [min(r["gesture_rad"], cap) for r in rs]
        (pts,) = ax.plot(xs, ys, marker, ls="none", label=method)
        over = [r for r in rs if r["gesture_rad"] > cap]
        if over:  # outliers sit on the axis top, their value in the label
            ax.plot([r["closest_m"] for r in over], [cap] * len(over), "^", ms=10, mfc="none",
                    color=pts.get_color())
        for r, y in zip(rs, ys, strict=True):
            w = ", ".join(f"{r[n]:g}" for n in names)
            shown.append((r["closest_m"], y))
            texts.append(w + (f" (G {r['gesture_rad']:.3g} rad, off scale)"
                              if r["gesture_rad"] > cap else ""))
    if cap < math.inf:
        ax.set_ylim(top=cap * 1.08)
        ax.plot([], [], "k^", mfc="none", label="above the axis (value in its label)")
    ax.axvline(float(problem.scene.grasp_radius), ls=":", color="k", label="grasp radius")
    ax.set_xlabel("closest approach [m]")
    ax.set_ylabel("gesture error G at the closest approach [rad]")
    ax.set_title(f"{problem.model.name} {strategy.upper()}: weights ({', '.join(names)})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    place_labels(ax, shown, texts)  # after the limits are final: no two labels overlap
    save_figure(fig, out / "tradeoff.png")


def _axis_cap(values: list[float]) -> float:
    """The top of an axis that one outlier must not flatten: 1.2 times the largest value
    within 4 times the median (values above it are drawn on the axis top); inf unless the
    largest value is over 2.5 times that (it would squeeze the rest into 40 % of the axis)."""
    v = np.asarray([x for x in values if np.isfinite(x)], float)
    if v.size < 3:
        return math.inf
    med = max(float(np.median(v)), 1e-9)
    inside = v[v <= 4 * med]
    if not inside.size or v.max() <= 2.5 * inside.max():
        return math.inf
    return 1.2 * float(inside.max())
