"""The committed results tables: ``jaxbrach report <name>`` (re)makes one report's runs
and writes its tables; ``jaxbrach stage-edits <plan>`` writes an interactive run's edit
log from its plan."""

from __future__ import annotations

from pathlib import Path

#: report name -> (default output directory, the options it takes besides --out)
REPORTS = {
    "integrate": (Path("results") / "integrate", {"jobs", "only", "table_only"}),
    "tailored": (Path("results") / "tailored", set()),
    "interactive": (Path("results") / "interactive", {"only", "table_only"}),
    "robustness": (Path("results") / "robustness",
                   {"only", "quick", "no_gradient", "gradient_steps", "summary_only", "fresh"}),
    "transfer": (Path("results"), {"n"}),
    "convergence": (Path("results"), {"only"}),
    "dt-convergence": (Path("results"), set()),
}
#: the options of some reports only, as spelled on the command line
OPTIONS = {"jobs": "--jobs", "only": "--only", "table_only": "--table-only", "quick": "--quick",
           "no_gradient": "--no-gradient", "gradient_steps": "--gradient-steps",
           "summary_only": "--summary-only", "fresh": "--fresh", "n": "--n"}


def _write(out: Path, files: dict[str, str]) -> None:
    from ..io import atomic_write_text

    for name, text in files.items():
        atomic_write_text(out / name, text)


def _check_only(only: list[str] | None, names: list[str], what: str) -> None:
    from .._errors import ConfigError

    bad = [n for n in only or [] if n not in names]
    if bad:
        raise ConfigError("command line", "--only", f"{what} among {', '.join(names)}",
                          " ".join(bad))


def _integrate(args, out: Path) -> int:
    from concurrent.futures import ThreadPoolExecutor

    from .._errors import ConfigError
    from ..report import integrate_recipes, integrate_report, run_integrate_recipe

    cfgs = integrate_recipes()
    names = sorted(c.stem for c in cfgs)
    _check_only(args.only, names, "recipe names")
    jobs = 2 if args.jobs is None else args.jobs
    if not 1 <= jobs <= 64:
        raise ConfigError("command line", "--jobs", "1..64 recipes at a time", jobs)
    out.mkdir(parents=True, exist_ok=True)
    failed: dict[str, int] = {}
    if not args.table_only:
        todo = [c for c in cfgs if not args.only or c.stem in args.only]
        with ThreadPoolExecutor(jobs) as ex:
            for name, rc, wall in ex.map(lambda c: run_integrate_recipe(c, out), todo):
                print(f"{name}: rc={rc} ({wall:.0f} s)", flush=True)
                if rc:
                    failed[name] = rc
    files = integrate_report(out, names, failed)
    _write(out, files)
    print(files["table.md"])
    return 1 if failed else 0


def _tailored(args, out: Path) -> int:
    from .._configs import shipped_dir
    from ..report import (
        TAILORED_PERTURB,
        tailored_experiments,
        tailored_report,
        tailored_runs,
        tailored_scene_lines,
    )
    from ._robustness import robustness

    show = _say()
    res = tailored_runs(out, say=show)
    scenes = {}
    for name in tailored_experiments():
        scenes[name] = robustness(shipped_dir("experiments") / f"{name}.toml",
                                  out / "scenes" / name, TAILORED_PERTURB, progress=False)
        show(tailored_scene_lines(name, scenes[name]))
    files = tailored_report(res, scenes)
    _write(out, files)
    print(files["table.md"])
    return 0


def _interactive(args, out: Path) -> int:
    from .._configs import shipped_names

    names = shipped_names("interactive")
    _check_only(args.only, names, "interactive config names")
    from ..report import interactive_report, run_interactive_config

    if not args.table_only:
        for name in args.only or names:
            s = run_interactive_config(name, out)
            print(f"{name}: grasped {s['grasped']}, closest {s['closest_approach_m']:.4f} m",
                  flush=True)
    files = interactive_report(out, [n for n in names if (out / n / "summary.json").exists()])
    _write(out, files)
    print(files["table.md"])
    return 0


def _robustness(args, out: Path) -> int:
    import shutil

    from .._errors import ConfigError
    from ..experiments import set_precision
    from ..report import ROBUSTNESS_RUNS, robustness_run, robustness_summary

    runs = list(ROBUSTNESS_RUNS)
    _check_only(args.only, runs, "robustness runs")
    if args.gradient_steps is not None and not 1 <= args.gradient_steps <= 10_000:
        raise ConfigError("command line", "--gradient-steps", "1..10000 steps per stage",
                          args.gradient_steps)
    set_precision("float64")
    from ._robustness import rewrite, robustness

    if args.summary_only:  # re-render every run's tables and heat map from its results
        for run in args.only or runs:
            if (out / run / "results.json").exists():
                rewrite(out / run)
    else:
        for run in args.only or runs:
            cfg, opts = robustness_run(run, quick=bool(args.quick),
                                       gradient_steps=args.gradient_steps,
                                       gradient=not args.no_gradient)
            if args.fresh and (out / run).exists():
                shutil.rmtree(out / run)
            res = robustness(cfg, out / run, **opts)
            print(f"{run}: {len(res['methods'])} methods x {len(res['scenes'])} scenes in "
                  f"{res['wall_time_s']:.0f} s", flush=True)
    _write(out, {"README.md": robustness_summary(out)})
    print(f"wrote {out / 'README.md'}")
    return 0


def _transfer(args, out: Path) -> int:
    from .._errors import ConfigError
    from ..experiments import set_precision

    ns = args.n
    if ns is not None and not all(2 <= n <= 1000 for n in ns):
        raise ConfigError("command line", "--n", "numbers of control points in 2..1000", ns)
    set_precision("float64")
    from ..report import TRANSFER_N, transfer_report

    text = transfer_report(ns or TRANSFER_N, say=_say())
    _write(out, {"transfer.md": text})
    print(text)
    return 0


def _convergence(args, out: Path) -> int:
    from .._errors import ConfigError
    from ..experiments import set_precision

    set_precision("float64")
    from ..report import CONVERGENCE_SECTIONS, convergence_report

    only = [s for part in args.only or [",".join(CONVERGENCE_SECTIONS)]
            for s in part.split(",") if s]
    bad = [s for s in only if s not in CONVERGENCE_SECTIONS]
    if bad or not only:
        raise ConfigError("command line", "--only", "sections among "
                          f"{', '.join(CONVERGENCE_SECTIONS)}", " ".join(bad))
    path = out / "convergence.md"
    text, failed = convergence_report(out, only, path.read_text() if path.exists() else None,
                                      say=lambda m: print(m, flush=True))
    _write(out, {"convergence.md": text})
    print(f"wrote {path}: {failed} row(s) not converged")
    return 0


def _dt_convergence(args, out: Path) -> int:
    from ..experiments import set_precision

    set_precision("float64")
    from ..io import save_figure
    from ..report import dt_convergence_report

    text, fig, same = dt_convergence_report(say=_say())
    save_figure(fig, out / "dt_convergence.png")
    _write(out, {"dt_convergence.md": text})
    print(text)
    return 0 if same else 1


RUN = {"integrate": _integrate, "tailored": _tailored, "interactive": _interactive,
       "robustness": _robustness, "transfer": _transfer, "convergence": _convergence,
       "dt-convergence": _dt_convergence}


def _say():
    return lambda msg: print(msg, flush=True)


def cmd_report(args) -> int:
    from .._errors import ConfigError

    if args.name not in REPORTS:
        raise ConfigError("command line", "<name>", f"a report among {', '.join(REPORTS)}",
                          args.name)
    default, takes = REPORTS[args.name]
    given = [o for o in OPTIONS if getattr(args, o) not in (None, False)]
    for o in given:
        if o not in takes:
            raise ConfigError("command line", OPTIONS[o], "an option of "
                              + (", ".join(f"report {n}" for n, (_, t) in REPORTS.items()
                                           if o in t)), f"report {args.name}")
    out = Path(args.out) if args.out else default
    return RUN[args.name](args, out)


def cmd_stage_edits(args) -> int:
    import sys

    from .._configs import display_path
    from ..report import stage_edit_log

    staged = stage_edit_log(args.plan, say=_say())
    if not staged.ok:
        print(f"error: the replayed log differs from the plan by {staged.replay_error:g} N m",
              file=sys.stderr)
        return 1
    staged.session.save_log(staged.log_path)
    print(f"wrote {display_path(staged.log_path)}: {len(staged.session.ops)} ops; replay = "
          f"plan (found by: {staged.found_by[:60]}...)")
    return 0


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
    rp = sub.add_parser("report", help="(re)make a committed results report: "
                        + ", ".join(REPORTS))
    rp.add_argument("name", help="the report: " + ", ".join(
        f"{n} (writes {d})" for n, (d, _) in REPORTS.items()))
    rp.add_argument("--out", help="output directory (default: ./results/<name> for the "
                    "tables of integrate, tailored, interactive, robustness; ./results for "
                    "transfer, convergence, dt-convergence; convergence also reads the runs "
                    "there)")
    rp.add_argument("--only", nargs="+", metavar="NAME", help="integrate, interactive: the "
                    "recipes or configs to (re)run; robustness: the runs; convergence: the "
                    "sections to re-run (the others are kept from the current file)")
    rp.add_argument("--table-only", action="store_true", help="integrate, interactive: only "
                    "rewrite the table from the run summaries")
    rp.add_argument("--jobs", type=int, help="integrate: recipes run at a time (default 2)")
    rp.add_argument("--quick", action="store_true", help="robustness: the quick search budget")
    rp.add_argument("--no-gradient", action="store_true", help="robustness: leave out the "
                    "LBFGSB rows")
    rp.add_argument("--gradient-steps", type=int, help="robustness: gradient steps per stage "
                    "(default: the budget's, 60 or 10 with --quick)")
    rp.add_argument("--summary-only", action="store_true", help="robustness: re-render every "
                    "run's tables and the summary from their results, no runs")
    rp.add_argument("--fresh", action="store_true", help="robustness: delete each chosen run's "
                    "directory first (without it a finished run is only resumed)")
    rp.add_argument("--n", type=int, nargs="+", help="transfer: numbers of control points per "
                    "joint (default: 4 8 12 16 24 32 48 64)")
    rp.set_defaults(func=cmd_report)
    st = sub.add_parser("stage-edits", help="thesis §6.3: write an interactive run's edit log "
                        "from its plan (configs/interactive/<name>.plan.json) through the "
                        "editor's API")
    st.add_argument("plan", help="edit plan (.plan.json)")
    st.set_defaults(func=cmd_stage_edits)
