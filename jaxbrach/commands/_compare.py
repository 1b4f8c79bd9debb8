"""``jaxbrach compare``: every controller of thesis Chapter 8 on one model, side by side
in the shape of Table 8.1 (§8.1–8.3).

Methods, in order: the free swing (§8.1); tailored control (§8.2: ``[search] tailored``,
or the shipped tailored controller played from the search's start; every row runs on the
scene of the search config, :func:`tailored_experiment`); for every strategy the search
config defines (9-link: PHC, FHC, PFHC; 3-link: PHC) the greedy search of §5.2 from zero
torque (as §8.3), the gradient baseline from zero torque with ``optimistix.BFGS`` and with
``jaxopt.LBFGSB``, and the greedy search and LBFGSB from the tailored run's torques
transferred onto the same control points (§7.1). Every search is scored by the same ruler:
its strategy's exact stage costs (``_objectives``), the features of its rollout over
``[0, T]`` up to the grasp (``swing_features``: a swing ends where the palm catches the bar),
its fastest joint and excursions beyond the joint ranges, and the rollouts it used. A
search config with a ``[joint_limits]`` table runs every search with joint-range springs
(``configs/search/nine_link_joint_limits.toml``).

Execution (issue 11 §3): every greedy search runs in lockstep with the others
(``_batch.greedy_runs``: one batched physics call per round answers all their candidates;
each decides exactly what it decides alone, in the paired mode), then the gradient runs
of both optimisers as one vmapped batch (``_batch.gradient_runs``: each run at its own
pace). A method's wall time is the span of its search inside its batch, so the wall times
overlap. Progress
lines go to stderr throughout (``_console``: a heartbeat while a program compiles).

Run directory::

    table.md, table.csv      Table 8.1 shape, with the thesis's numbers and claims
    objective_vs_rollouts.png
    search.toml, settings.json   the search config as run and the budgets
    <method>/                summary.json, energy_distance.png, strobe.png,
                             control_points.json, result.json (+ the free swing's files)
    checkpoints/             greedy state while a search runs (for --resume)

Long runs lose nothing: SIGINT/SIGTERM stop the current search after its current
decision, write its best control points so far and exit; ``resume=True`` skips finished
methods and continues the interrupted greedy search from its checkpoint (the search is
deterministic, so it ends where an uninterrupted run ends). A resume is refused, before
any work, when the search config differs from the run's ``search.toml`` (the first
changed field is named), when a file it depends on changed (``settings.json`` records
their sha256), when the budget differs (``--quick``), and when a checkpoint or a finished
method's ``result.json`` is truncated or foreign; ``force_resume=True`` accepts a changed
config or input file (not a changed budget).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from .._configs import display_path
from .._errors import ConfigError
from .._interrupt import stop_on_signals
from .._toml import read_json, read_toml
from ..backend import device_count, drop_compiled_programs
from ..control import save_control_points
from ..experiments import (
    TABLE_81,
    TABLE_HEAD,
    TABLE_NOTE,
    experiment_control,
    experiment_trajectory,
    format_beyond,
    half_step_rollout,
    half_step_trajectory,
    spin_note,
    table_cells,
)
from ..io import Table, atomic_write_text, prepare_output_dir, write_json
from ..runs import check_inputs, file_hashes, write_run
from ..search import (
    STRATEGIES,
    Budget,
    RunResult,
    SearchProblem,
    gradient_runs,
    greedy_runs,
    input_files,
    load_checkpoint,
    load_problem,
    method_features,
    refused_note,
    rollout,
    rollout_control,
    run_features,
    search_as_run,
    search_config_path,
    strategies_in,
    tailored_experiment,
    tailored_points,
    thesis_row,
)
from ._console import Console


def _inputs(problem: SearchProblem, tailored) -> dict[str, str]:
    """sha256 of every file the results depend on (:func:`search.input_files`)."""
    return file_hashes(input_files(problem, tailored))


def _diff(old, new, prefix: str = "") -> list[tuple[str, object, object]]:
    """(dotted field, old, new) of every difference between two parsed TOML tables."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in old or k not in new:
                out.append((key, old.get(k, "nothing"), new.get(k, "nothing")))
            else:
                out += _diff(old[k], new[k], key)
        return out
    return [] if old == new else [(prefix, old, new)]


_BUDGET_KEYS = ("quick", "greedy_max_rounds", "gradient_max_steps")


def check_resume(out: Path, path: Path, settings: dict, *, force: bool = False,
                 dt: float | None = None) -> None:
    """Refuse to resume the run in ``out`` with a changed search config (as run with the
    step ``dt``, ``--dt``), input file (unless ``force``) or budget; module docstring."""
    old_cfg = out / "search.toml"
    if not old_cfg.exists():
        return  # nothing was started here: a fresh run
    hint = f"as in the run being resumed ({old_cfg}); --force-resume resumes anyway"
    if not force:
        diffs = _diff(read_toml(old_cfg).data, search_as_run(path, dt)[1])
        if diffs:
            key, a, b = diffs[0]
            more = f"; also changed: {[d[0] for d in diffs[1:]]}" if diffs[1:] else ""
            raise ConfigError(str(path), key, f"{a!r} {hint}{more}", b)
    sfile = out / "settings.json"
    if not sfile.exists():
        return
    old = read_json(sfile, "settings file")
    for key in _BUDGET_KEYS:
        if key in old and old.data[key] != settings[key]:
            flag = ("; resume with --quick" if old.data.get("quick") else
                    "; resume without --quick") if key == "quick" else ""
            raise ConfigError(str(sfile), key, f"{old.data[key]!r}, the budget the run "
                              f"started with{flag}", settings[key])
    check_inputs(out, old.data.get("inputs", {}), settings["inputs"], force=force)


def _load_result(path: Path) -> dict:
    """A finished method's ``result.json``, with the fields compare reads checked."""
    t = read_json(path, "method result")

    def value(tab, key):  # write_json stores inf as "inf"/"-inf" and NaN as null
        v = tab.data.get(key, "missing")
        if v is not None and v not in ("inf", "-inf"):
            tab.number(key)

    value(t, "final_cost")
    t.number("wall_time_s", nonneg=True)
    t.integer("rollouts", lo=0)
    f = t.table("features")
    for key in ("peak_kinetic_J", "com_upswing_max_m", "closest_approach_m"):
        value(f, key)
    f.boolean("grasped")
    for st in t.tables("stages"):
        st.string("name")
        value(st, "cost")
        st.integer("rollouts", lo=0)
        h = st.data.get("history")
        if not (isinstance(h, list) and all(isinstance(x, list) and len(x) == 2 for x in h)):
            raise st.error("history", "a list of [rollouts, cost] pairs", h)
    return t.data


def _history(rec: dict) -> tuple[list, list]:
    """A method's objective history over its stages, on one x axis, and the x of each
    stage's end: greedy x counts the rollouts the one-at-a-time rule needs (its history's
    own count, not the batched evaluations of ``rollouts``), gradient x its evaluations."""
    hist, ends, off = [], [], 0
    for st in rec["stages"]:
        hist += [(off + r, c) for r, c in st["history"]]
        off += st["history"][-1][0] if st["history"] else st["rollouts"]
        ends.append((st["name"], off))
    return hist, ends


HISTORY_POINTS = 300


def _thin(history: list) -> list:
    """Every k-th entry (first and last kept) so at most ``HISTORY_POINTS`` remain."""
    if len(history) <= HISTORY_POINTS:
        return history
    idx = np.unique(np.linspace(0, len(history) - 1, HISTORY_POINTS).round().astype(int))
    return [history[i] for i in idx]


def _write_method(out: Path, problem: SearchProblem, label: str, res: RunResult,
                  provenance: dict) -> dict:
    d = out / label
    traj = rollout(problem, res.points)
    row = thesis_row(problem.model.name, label, problem.strategy, provenance.get("start",
                                                                                "zeros"))
    limits = " with joint limits" if problem.limits is not None else ""
    summary = write_run(d, problem.experiment, traj,
                        title=f"{label}{limits} ({problem.model.name})", method=label,
                        thesis=row, half_step=half_step_rollout(problem, res.points),
                        control=rollout_control(problem, res.points))
    if problem.limits is not None:  # what the rollout ran with (animate re-simulates it)
        lim = problem.limits
        summary["joint_limits"] = {
            "stiffness_Nm_per_rad": np.broadcast_to(np.asarray(lim.stiffness), (
                problem.model.n,)).tolist(),
            "damping_Nms_per_rad": np.broadcast_to(np.asarray(lim.damping), (
                problem.model.n,)).tolist(), "depth_rad": float(lim.depth)}
        write_json(d / "summary.json", summary)
    save_control_points(d / "control_points.json", problem.control_points(res.points),
                        problem.model, provenance={**provenance, "method": label})
    rec = res.to_json()
    for st in rec["stages"]:  # the history is for plotting: at most HISTORY_POINTS entries
        st["history"] = _thin(st["history"])
    rec = {**rec, "label": label, "features": method_features(problem, traj, res.points),
           "rollouts": res.rollouts, "wall_time_s": res.wall_time_s,
           "final_cost": res.final_cost,
           **{k: summary[k] for k in ("integration", "half_step_check", "warnings")
              if k in summary}}
    write_json(d / "result.json", rec)
    return rec


def _experiment_rows(out: Path, p0: SearchProblem, tailored, model: str, reporter
                     ) -> list[dict]:
    """The free swing and tailored control, run as experiments into ``out``: their rows."""
    rows = []
    for key, cfg in (("free_swing", p0.experiment), ("tailored", tailored)):
        reporter.phase(f"{key}: rollout and figures")
        t = time.perf_counter()
        traj = experiment_trajectory(cfg)
        ctl = experiment_control(cfg)
        summ = write_run(out / key, cfg, traj, title=f"{key} ({model})", method=key,
                         thesis=thesis_row(model, key, key), half_step=half_step_trajectory(cfg),
                         control=ctl)
        rows.append({"label": key, "key": key, "strategy": "-", "method": key,
                     "features": run_features(cfg.model, cfg.scene, traj, cfg.release, ctl),
                     "final_cost": float("nan"), "rollouts": 1,
                     "wall_time_s": time.perf_counter() - t, "history": [],
                     **{k: summ[k] for k in ("integration", "half_step_check") if k in summ}})
        for w in summ.get("warnings", []):
            print(f"  {w}", flush=True)
    return rows


def compare(config: str | Path, out: str | Path, *, quick: bool = False, resume: bool = False,
            force_resume: bool = False, refresh: bool = False, progress: bool = True,
            budget: Budget | None = None, dt: float | None = None) -> dict:
    """Run every method (module docstring) and write the run directory; returns the rows.
    ``budget`` overrides the quick/full budgets (tests use a tiny one); ``dt`` (s,
    ``--dt``) replaces the search config's step for every method (``search.toml`` records
    it as ``[solver]``). Every config and the output place are checked before any work.
    ``refresh`` (with ``resume``) rewrites every finished method's run directory from its
    ``result.json`` by this version's reporting; the searches are not rerun."""
    path = search_config_path(str(config))
    strategies = strategies_in(path)
    if not strategies:
        raise ConfigError(str(path), "<strategies>", f"at least one of {list(STRATEGIES)}",
                          "none")
    problems = {s: load_problem(path, s, dt=dt) for s in strategies}
    p0 = problems[strategies[0]]
    model = p0.model.name
    budget = budget or Budget.of(quick)
    tailored = tailored_experiment(p0)  # on the search's scene (issue 13)
    settings = {"config": display_path(path), "quick": quick,
                "greedy_max_rounds": budget.max_rounds or p0.greedy.max_rounds,
                "gradient_max_steps": budget.max_steps, "inputs": _inputs(p0, tailored),
                "devices": device_count()}  # the gradient batches' rounding depends on it
    runs = []
    for s in strategies:
        runs += [(f"{s}_greedy", s, "greedy", "zeros"), (f"{s}_bfgs", s, "bfgs", "zeros"),
                 (f"{s}_lbfgsb", s, "lbfgsb", "zeros"),
                 (f"{s}_greedy_tailored", s, "greedy", "tailored"),
                 (f"{s}_lbfgsb_tailored", s, "lbfgsb", "tailored")]
    out = Path(out)
    if resume:  # every check before any work
        check_resume(out, path, settings, force=force_resume, dt=dt)
        for label, s, method, _ in runs:
            if (out / label / "result.json").exists():
                _load_result(out / label / "result.json")
            elif method == "greedy" and (out / "checkpoints" / f"{label}.json").exists():
                load_checkpoint(out / "checkpoints" / f"{label}.json", problems[s],
                                budget.max_rounds)
    prepare_output_dir(out)
    atomic_write_text(out / "search.toml", search_as_run(path, dt)[0])
    write_json(out / "settings.json", settings)
    rows: list[dict] = []
    t_all = time.perf_counter()

    reporter = Console(progress)  # progress lines (and heartbeat) from here
    with reporter:  # its heartbeat stops also when an experiment below raises
        rows += _experiment_rows(out, p0, tailored, model, reporter)

    x_tail, prov_tail = tailored_points(p0, tailored)
    with stop_on_signals() as stop, reporter:
        pending = [r for r in runs if not (resume and (out / r[0] / "result.json").exists())]
        greedy_jobs, grad_jobs = {}, {}
        for label, s, method, start in pending:
            x0 = problems[s].initial_points() if start == "zeros" else x_tail
            if method == "greedy":
                greedy_jobs[label] = (problems[s], x0, dict(
                    max_rounds=budget.max_rounds, resume=resume, should_stop=stop, mode="paired",
                    checkpoint_path=out / "checkpoints" / f"{label}.json"))
            else:
                grad_jobs[label] = (problems[s], method, x0)
        # every greedy run in lockstep, then the gradient runs as one batch
        # the greedy phase's programs are dropped before the gradient batches compile
        # (backend.drop_compiled_programs; the batches share their evaluation program);
        # not after the last: writing the methods' runs then compiled ~9 s of programs
        # again for no lower peak
        drop_compiled_programs()
        results = greedy_runs(greedy_jobs, reporter)
        if not stop():
            results.update(gradient_runs(grad_jobs, max_steps=budget.max_steps,
                                         should_stop=stop, reporter=reporter,
                                         drop_programs=True))
        reporter.phase("writing the methods' runs")
        stopped, kept = [], 0
        for label, s, method, start in runs:
            prob = problems[s]
            rec_path = out / label / "result.json"
            if resume and rec_path.exists():
                kept += 1
                rec = _load_result(rec_path)
                if refresh or _stale(out / label, prob, rec):  # or by an older jaxbrach
                    rec = _refresh(out, prob, label, rec, start)
            else:
                prov = {"made_by": f"jaxbrach compare: {method} search, strategy {s}",
                        "config": display_path(path), "start": start,
                        **({"start_from": prov_tail} if start == "tailored" else {})}
                res = results.get(label)
                if res is None or res.interrupted:
                    if res is not None:
                        save_control_points(out / label / "best_so_far.json",
                                            prob.control_points(res.points), prob.model,
                                            provenance={**prov, "interrupted": True})
                    stopped.append(label)
                    continue
                rec = _write_method(out, prob, label, res, prov)
                (out / "checkpoints" / f"{label}.json").unlink(missing_ok=True)
                (out / label / "best_so_far.json").unlink(missing_ok=True)  # now stale
            hist, ends = _history(rec)
            rows.append({"label": label, "key": s, "strategy": s, "method": method,
                         "start": start, "stage_ends": ends, "features": rec["features"],
                         "final_cost": rec["final_cost"], "rollouts": rec["rollouts"],
                         "wall_time_s": rec["wall_time_s"], "history": hist,
                         "stage_costs": {st["name"]: st["cost"] for st in rec["stages"]},
                         **{k: rec[k] for k in ("integration", "half_step_check") if k in rec}})
            f = rec["features"]
            print(f"{label}: closest {f['closest_approach_m']:.4f} m, grasped {f['grasped']}, "
                  f"final objective {rec['final_cost']:.4g}, {rec['rollouts']} rollouts, "
                  f"{rec['wall_time_s']:.1f} s", flush=True)
            for w in rec.get("warnings", []):  # every warning on the console, named
                print(f"  {w}", flush=True)
            if note := refused_note(rows[-1]):
                print(f"  WARNING: {label}: {note}", flush=True)
    if stopped:
        raise KeyboardInterrupt(
            f"{', '.join(stopped)} unfinished (best control points so far in "
            f"<method>/best_so_far.json where one exists); rerun with --resume")
    wall = time.perf_counter() - t_all
    write_tables(out, model, rows, p0, wall, quick, tailored.dt, kept=kept)
    plot_histories(out / "objective_vs_rollouts.png", rows, strategies, model)
    return {"rows": rows, "wall_time_s": wall}


def _stale(d: Path, prob: SearchProblem, rec: dict) -> bool:
    """True if a finished method's directory lacks what this version reports."""
    if "fastest_joint" not in rec["features"] or "integration" not in rec:
        return True  # (integration: the work-energy residual and half-step check, issue 12)
    try:
        summary = read_json(d / "summary.json", "run summary").data
    except ConfigError:
        return True
    return prob.limits is not None and "joint_limits" not in summary


def _refresh(out: Path, prob: SearchProblem, label: str, rec: dict, start: str) -> dict:
    """A finished method's run directory rewritten from its own points by this version's
    reporting (labels, thesis row, joint report); the search is not rerun."""
    prov = {"made_by": f"jaxbrach compare: {rec['method']} search, strategy {prob.strategy} "
            "(run directory refreshed on --resume from its result.json)",
            "config": display_path(prob.source), "start": start}
    res = RunResult.from_json(rec)
    return _write_method(out, prob, label, res, prov)


def claims(model: str, rows: list[dict], radius: float) -> list[tuple[str, bool | None, str]]:
    """The thesis's §8.3 claims about the greedy searches from zero torque."""
    by = {r["label"]: r for r in rows}

    def ca(label):
        return by[label]["features"]["closest_approach_m"] if label in by else math.nan

    out = []
    if model == "nine_link":  # (only the strategies the config ran)
        if "phc_greedy" in by:
            out.append(("9-link PHC fails to grasp (closest approach above 0.04 m, §8.3.2)",
                        ca("phc_greedy") > 0.04, f"{ca('phc_greedy'):.4f} m"))
        for s in ("fhc", "pfhc"):
            if f"{s}_greedy" not in by:  # a config without this strategy
                continue
            out.append((f"9-link {s.upper()} grasps (closest approach below 0.04 m)",
                        ca(f"{s}_greedy") < 0.04, f"{ca(f'{s}_greedy'):.4f} m"))
    elif "phc_greedy" in by:
        out.append(("3-link PHC grasps (§8.3.1)", ca("phc_greedy") < radius,
                    f"{ca('phc_greedy'):.4f} m"))
    return out


def _diagnosis(model: str, rows: list[dict], checked, radius: float) -> list[str]:
    """Measured reasons for a claim that does not hold (what the run directory shows)."""
    by = {r["label"]: r for r in rows}
    out = []
    for claim, ok, _ in checked:
        if ok:
            continue
        s = "phc"  # every claim is about a greedy search from zero torque
        for key in ("PHC", "FHC", "PFHC"):
            if f" {key} " in f" {claim} ":
                s = key.lower()
        run, free = by.get(f"{s}_greedy"), by.get("free_swing")
        if run is None or free is None:
            continue
        f, g = run["features"], free["features"]
        text = (f"**Why \"{claim}\" does not hold here.** The {s.upper()} greedy run's closest "
                f"approach is {f['closest_approach_m']:.4f} m (grasp radius {radius} m); its "
                f"peak kinetic energy is {f['peak_kinetic_J']:.1f} J against the free swing's "
                f"{g['peak_kinetic_J']:.1f} J.")
        if f["peak_kinetic_J"] > 3 * g["peak_kinetic_J"]:
            text += (" The energy term of the configured weights (PHC SFD/SFU: -w_E E, no "
                     "upper bound) pays for spinning links more than the gesture term charges "
                     "for them, the exertion thesis §5.3.2 warns of; the thesis's weights are "
                     "not given (§5.2). `jaxbrach sweep` maps the weight dependence.")
        out += ["", text]
    return out


def _needed(r: dict) -> str:
    """Rollouts the one-at-a-time rule needs (greedy), the plot's x; else the count."""
    ends = r.get("stage_ends")
    return str(ends[-1][1]) if r["method"] == "greedy" and ends else str(r["rollouts"])


def write_tables(out: Path, model: str, rows: list[dict], p0: SearchProblem, wall: float,
                 quick: bool, tailored_dt: float, kept: int = 0) -> None:
    """table.md and table.csv; ``kept`` finished methods came from an earlier session."""
    head = ["method", "strategy", "start", "peak E_k [J]", "highest COM after the lowest "
            "point (thesis E_p) [m]", "closest approach [m]", "grasped", "fastest joint "
            "[rad/s]", "beyond joint range [deg]", "note", "final objective", "rollouts",
            "rollouts one at a time", "wall time [s]", "thesis row", "thesis E_k [J]",
            "thesis E_p [m]", *TABLE_HEAD]
    radius = float(p0.scene.grasp_radius)
    free = next((r["features"] for r in rows if r["label"] == "free_swing"), None)
    body = []
    for r in rows:
        f = r["features"]
        row = thesis_row(model, r["label"], r["key"], r.get("start", "zeros"))
        thesis = [row.split(" ", 1)[1], f"{TABLE_81[row][0]:.1f}",
                  f"{TABLE_81[row][1]:.2f}"] if row else ["", "", ""]
        fj = f.get("fastest_joint")
        body.append([r["label"], r["strategy"], r.get("start", "-"),
                     f"{f['peak_kinetic_J']:.1f}", f"{f['com_upswing_max_m']:.3f}",
                     f"{f['closest_approach_m']:.4f}", "yes" if f["grasped"] else "no",
                     f"{fj['joint']} {fj['rad_s']:.0f}" if fj else "-",
                     format_beyond(f["beyond_range_deg"]) if "beyond_range_deg" in f else "-",
                     "; ".join(n for n in (refused_note(r), spin_note(f, free) if
                                           r["label"] != "free_swing" else "") if n),
                     "-" if np.isnan(r["final_cost"]) else f"{r['final_cost']:.4g}",
                     str(r["rollouts"]), _needed(r), f"{r['wall_time_s']:.1f}"] + thesis
                    + table_cells(r))
    table = Table.text(head, body)  # one description: the CSV and the markdown
    atomic_write_text(out / "table.csv", table.to_csv())
    limits = p0.limits is not None
    md = [f"# jaxbrach compare: {model}{' with joint limits' if limits else ''}"
          f"{' (quick)' if quick else ''}", "",
          f"Search config `{display_path(p0.source)}`; control interval [0, {p0.duration}] s with "
          f"{p0.n_points} control points per actuated joint, dt {p0.dt} s (the tailored "
          f"row: {tailored_dt} s, its experiment's step). Every search is "
          "scored on its strategy's exact objective (final objective: the exact cost of its "
          "last stage; lower is better). Rollouts: greedy candidates evaluated (paired mode: "
          "2 per call, lockstep batches); gradient function+gradient evaluations. Rollouts "
          "one at a time: what the thesis's sequential greedy loop needs for the same "
          "decisions (the x axis of the plot below). Features from the rollout over "
          f"[0, T] up to the grasp; grasped = palm within {radius} m of the target; the "
          "highest COM after the lowest point is the thesis's E_p (a height in m, Table "
          "8.1). Fastest joint and excursions beyond the joint ranges (the model's "
          "angle_limits_deg, worst three) over the same span, as `jaxbrach interactive` "
          "reports them. Note: a peak E_k over 3x the free swing's or the COM above the "
          "holding bar marks a run that spins the body rather than swinging it. "
          + (f"Whole run {wall:.0f} s (the methods' wall times overlap: they run in lockstep)."
           if not kept else f"This session (a resume) {wall:.0f} s; {kept} finished methods "
           "kept their searches and wall times from the session that ran them, the free "
           "swing and tailored rows ran again (the methods' wall times overlap: they run "
           "in lockstep)."),
          "", TABLE_NOTE, ""]
    if limits:
        k = np.asarray(p0.limits.stiffness)
        md += [f"**Joint limits on** (`[joint_limits]` of the search config): every search "
               "rollout has a stiff, damped one-sided spring at both ends of every joint's "
               f"range (stiffness {k.min():.0f}-{k.max():.0f} N m/rad, "
               "`dynamics.JointLimits`); the free swing and tailored rows run without them, "
               "as in the thesis.", ""]
    md += table.markdown_lines()
    md += ["", "## The thesis's claims (§8.3), checked, not tuned for", "",
           "| claim | holds | measured |", "|---|---|---|"]
    checked = claims(model, rows, radius)
    for c, ok, m in checked:
        md.append(f"| {c} | {'yes' if ok else '**no**'} | {m} |")
    md += _diagnosis(model, rows, checked, radius)
    md += ["", "![objective against rollouts](objective_vs_rollouts.png)", ""]
    atomic_write_text(out / "table.md", "\n".join(md))


def plot_histories(path: Path, rows: list[dict], strategies: list[str], model: str) -> None:
    """Each strategy's objective against its rollouts (greedy) or evaluations (gradient),
    one panel per strategy, one legend below them all (each method keeps its colour)."""
    from ..io import save_figure, subplots

    fig, axes = subplots(1, len(strategies), figsize=(5.6 * len(strategies), 4.8),
                         squeeze=False)
    names = list(dict.fromkeys(r["label"].removeprefix(f"{r['strategy']}_") for r in rows
                               if r["history"]))
    colour = {n: f"C{k}" for k, n in enumerate(names)}
    handles: dict = {}
    ends = None
    for ax, s in zip(axes[0], strategies):
        for r in rows:
            if r["strategy"] != s or not r["history"]:
                continue
            h = np.asarray(r["history"], float)
            ok = np.isfinite(h[:, 1])
            name = r["label"].removeprefix(f"{s}_")
            (line,) = ax.plot(h[ok, 0], h[ok, 1], color=colour[name], drawstyle="steps-post")
            handles.setdefault(name, line)
            for name_end, x in r.get("stage_ends", [])[:-1]:
                # the cost jumps at a stage end: the next stage measures its own objective
                mark = ax.axvline(x, color=line.get_color(), ls=":", lw=0.9, alpha=0.8)
                ends = mark
                if r["method"] == "greedy" and r.get("start") == "zeros":
                    ax.annotate(f"{name_end} end", (x, 1.0), xycoords=("data", "axes fraction"),
                                fontsize=7, rotation=90, va="top", ha="right")
        ax.set_title(f"{model} {s.upper()}")
        ax.set_xlabel("rollouts one at a time (greedy: what the sequential rule needs)\n"
                      "function+gradient evaluations (gradient)")
        ax.set_ylabel("exact objective of the current stage")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlim(left=0)  # symlog's margin would reach below zero evaluations
        ax.grid(alpha=0.3)
    if ends is not None:
        handles["stage end (dotted, the method's colour)"] = ends
    fig.legend(list(handles.values()), list(handles), loc="lower center",
               ncol=min(len(handles), 7), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.09, 1, 1))  # the legend's row below the panels
    save_figure(fig, path)
