"""Heuristic control (thesis Chapter 5, Table 8.1): compare, sweep and robustness."""

from __future__ import annotations

from pathlib import Path

from ._common import DT_HELP, RUNS, dt_override, positive_float


def cmd_compare(args) -> int:
    from ..experiments import set_precision
    from ..search import search_config_path
    from ._compare import compare

    path = search_config_path(args.config)
    dt = dt_override(args)
    if args.refresh and not (args.resume or args.force_resume):
        from .._errors import ConfigError

        raise ConfigError("command line", "--refresh", "--resume or --force-resume with it "
                          "(it rewrites the finished methods of a run)")
    set_precision("float64")  # searches and their physics run in float64
    out = Path(args.out) if args.out else RUNS / (
        f"compare_{path.stem}" + ("_quick" if args.quick else ""))
    res = compare(path, out, quick=args.quick, resume=args.resume or args.force_resume,
                  force_resume=args.force_resume, refresh=args.refresh,
                  progress=not args.no_progress, dt=dt)
    print(f"compare {path.stem}: {len(res['rows'])} methods in {res['wall_time_s']:.0f} s")
    print((out / "table.md").read_text())
    print(f"wrote {out}")
    return 0


def cmd_robustness(args) -> int:
    from ..experiments import set_precision
    from ._robustness import robustness

    dt = dt_override(args)
    set_precision("float64")  # searches and their physics run in float64
    name = Path(args.config).stem
    out = Path(args.out) if args.out else RUNS / (
        f"robustness_{name}" + ("_quick" if args.quick else ""))
    methods = [m for m in (args.methods or "").split(",") if m] or None
    res = robustness(args.config, out, args.perturb, methods=methods, quick=args.quick,
                     margin=args.margin, resume=args.resume,
                     force_resume=args.force_resume, progress=not args.no_progress,
                     dt=dt)
    print(f"robustness {name}: {len(res['methods'])} methods x {len(res['scenes'])} scenes "
          f"in {res['wall_time_s']:.0f} s")
    print((out / "table.md").read_text())
    print(f"wrote {out}")
    return 0


def cmd_sweep(args) -> int:
    from .._errors import ConfigError
    from ..experiments import set_precision
    from ..runs import sweep
    from ..search import parse_grid, search_config_path

    path = search_config_path(args.config)
    grid = parse_grid(args.grid)
    dt = dt_override(args)
    set_precision("float64")
    out = Path(args.out) if args.out else RUNS / (
        f"sweep_{path.stem}_{args.strategy}" + ("_quick" if args.quick else ""))
    if args.no_greedy and args.no_gradient:
        raise ConfigError("command line", "--no-greedy, --no-gradient", "at most one of them "
                          "(both leave nothing to run)")
    from ._console import Console

    with Console() as console:
        sweep(path, out, grid, strategy=args.strategy, quick=args.quick,
              greedy=not args.no_greedy, gradient=not args.no_gradient, dt=dt,
              progress=console)
    print((out / "table.md").read_text())
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
    cp = sub.add_parser("compare", help="thesis Table 8.1: free swing, tailored, PHC/FHC/PFHC "
                        "greedy search and the gradient baselines side by side")
    cp.add_argument("config", nargs="?", default="nine_link",
                    help="search config (.toml) or model name (default: nine_link)")
    cp.add_argument("--quick", action="store_true", help="small budgets (a few minutes)")
    cp.add_argument("--resume", action="store_true",
                    help="skip finished methods and continue an interrupted search; refused "
                    "if the config, its input files or the budget changed since the run "
                    "started")
    cp.add_argument("--force-resume", action="store_true",
                    help="--resume even though the config or its input files changed (the "
                    "finished methods keep their old results; implies --resume)")
    cp.add_argument("--refresh", action="store_true",
                    help="with --resume: rewrite every finished method's run directory (plots, "
                    "summary) from its result.json; the searches are not rerun")
    cp.add_argument("--out", help="run directory (default: ./results/runs/compare_<config>)")
    cp.add_argument("--no-progress", action="store_true", help="no progress lines")
    cp.add_argument("--dt", type=float, metavar="S", help=DT_HELP)
    cp.set_defaults(func=cmd_compare)
    rb = sub.add_parser("robustness", help="every method on perturbed scenes: success table, "
                        "rates and heat map")
    rb.add_argument("config", help="search config or experiment (.toml), or a model name")
    rb.add_argument("--perturb", nargs="+", required=True, metavar="NAME=V1,V2",
                    help="target_x, target_y, rear_x, rear_y (m), pose / pose_<joint> (deg), "
                    "mass / mass_<link> (%%), dt (s)")
    rb.add_argument("--methods", help="comma-separated methods (default: free_swing, "
                    "tailored, every strategy's greedy and lbfgsb)")
    rb.add_argument("--margin", type=positive_float, help="required grasp margin, a fraction "
                    "of the grasp radius (the searches require it too)")
    rb.add_argument("--quick", action="store_true", help="small search budgets")
    rb.add_argument("--resume", action="store_true", help="reuse finished cells of --out; "
                    "refused if the settings or an input file changed since the run started")
    rb.add_argument("--force-resume", action="store_true", help="--resume even though an "
                    "input file changed (the finished cells keep their old results; implies "
                    "--resume)")
    rb.add_argument("--out", help="run directory (default: ./results/runs/robustness_<config>)")
    rb.add_argument("--no-progress", action="store_true", help="no progress lines")
    rb.add_argument("--dt", type=float, metavar="S", help=DT_HELP + "; a dt perturbation "
                    "replaces it in its own scene")
    rb.set_defaults(func=cmd_robustness)
    sw = sub.add_parser("sweep", help="objective weights over a grid, each point optimised "
                        "(gradient runs vmapped over the grid)")
    sw.add_argument("config", nargs="?", default="nine_link",
                    help="search config (.toml) or model name (default: nine_link)")
    sw.add_argument("--strategy", default="fhc", choices=["phc", "fhc", "pfhc"],
                    help="the strategy whose stage weights are swept: phc, fhc or pfhc, as "
                    "configured in the search config (default: %(default)s)")
    sw.add_argument("--grid", nargs="+", default=["distance=30,100,300", "gesture=0.3,1,3"],
                    help="two terms with comma-separated weights (default: %(default)s)")
    sw.add_argument("--quick", action="store_true", help="small budgets")
    sw.add_argument("--no-greedy", action="store_true", help="gradient runs only")
    sw.add_argument("--no-gradient", action="store_true", help="greedy runs only")
    sw.add_argument("--out", help="run directory (default: ./results/runs/sweep_<config>_<s>)")
    sw.add_argument("--dt", type=float, metavar="S", help=DT_HELP)
    sw.set_defaults(func=cmd_sweep)
