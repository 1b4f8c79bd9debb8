"""Fitting and tuning what the package ships: calibrate, tune tailored / ladder /
scene-checks, make-ladders (the library is :mod:`jaxbrach.tune`)."""

from __future__ import annotations

from pathlib import Path

from ._common import experiment_path

CALIBRATE_MODELS = ("all", "nine_link", "three_link")


def _error(field: str, expected: str, got=None):
    from .._errors import ConfigError

    return ConfigError("command line", field, expected, got)


def _float_list(text: str, field: str) -> None:
    """Refuse a ``--target-x``/``--target-y`` that is not comma-separated numbers."""
    import math

    for v in filter(None, text.split(",")):
        try:
            x = float(v)
        except ValueError:
            raise _error(field, "comma-separated offsets in m, e.g. -0.1,0.05", text) from None
        if not math.isfinite(x):
            raise _error(field, "finite offsets in m", text)


# --------------------------------------------------------------------------- calibrate


def cmd_calibrate(args) -> int:
    import tempfile
    import time

    from ..io import check_output_dir

    if args.free_joints and not (args.out or args.quick):
        raise _error("--out", "an output root with --free-joints (its fit is a diagnostic "
                     "and never replaces the shipped configs)")
    root = Path(args.out) if args.out else (
        Path(tempfile.mkdtemp(prefix="calibrate_quick_")) if args.quick else Path("."))
    dirs = [root / "configs" / "models", root / "configs" / "experiments", root / "results"]
    for d in dirs:  # before the fit, not after it
        check_output_dir(d)
    from ..experiments import set_precision

    set_precision("float64")
    from .._configs import configs_dir
    from ..io import atomic_write_bytes, atomic_write_text
    from ..tune import (
        FULL,
        QUICK,
        check_unsaved,
        command_line,
        experiment_toml,
        fit,
        model_toml,
        plot_png,
        problem,
        report,
        table_lines,
        verify,
    )

    for d in dirs:
        d.mkdir(parents=True, exist_ok=True)
    # the shipped experiments name the shipped model; anywhere else, the model beside them
    shipped = (root / "configs").resolve() == configs_dir().resolve()
    settings = QUICK if args.quick else FULL
    names = ["nine_link", "three_link"] if args.model == "all" else [args.model]
    t0 = time.time()
    results, checks = {}, {}
    for name in names:
        prob = problem(name, free_joints=args.free_joints)
        res = fit(prob, settings[name], log=print)
        v = res["best"]["v"]
        mpath = root / "configs" / "models" / f"{name}.toml"
        epath = root / "configs" / "experiments" / f"free_swing_{name}.toml"
        atomic_write_text(mpath, model_toml(prob, v))
        ref = name if shipped else f"../models/{name}.toml"
        atomic_write_text(epath, experiment_toml(prob, v, ref))
        print(f"wrote {mpath}\nwrote {epath}")
        checks[name] = verify(epath, mpath)
        results[name] = {"problem": prob, "fit": res}
        print("\n".join(table_lines(prob, checks[name])))
        atomic_write_bytes(root / "results" / f"calibration_{name}.png",
                           plot_png(prob, checks[name]))
        if name == "nine_link" and not args.quick and not args.free_joints:
            # for the report: the same fit with the thesis's free joints, not shipped
            alt = problem(name, free_joints=True)
            alt_fit = fit(alt, settings[name], log=print)
            alt_check = check_unsaved(alt, alt_fit["best"]["v"])
            print("\n".join("[free joints] " + x for x in table_lines(alt, alt_check)))
            atomic_write_bytes(root / "results" / f"calibration_{name}_free_joints.png",
                               plot_png(alt, alt_check,
                                        note="\nwithout the joint-range guard: NOT shipped"))
            results[name]["free_joints"] = {"problem": alt, "fit": alt_fit, "check": alt_check}
    wall = time.time() - t0
    rpath = root / "results" / "calibration.md"
    cmd = command_line(quick=args.quick, model=args.model, free_joints=args.free_joints,
                       out=args.out)
    atomic_write_text(rpath, report(results, checks, cmd, wall, args.quick))
    print(f"wrote {rpath} ({wall:.0f} s)")
    return 0


# --------------------------------------------------------------------------- tune


def cmd_tune_tailored(args) -> int:
    from .._errors import ConfigError

    for field, v, lo in (("--n", args.n, 1), ("--refine", args.refine, 0)):
        if v < lo:
            raise _error(field, f"an integer >= {lo}", v)
    if not 0 <= args.angles <= 180:
        raise _error("--angles", "a range in [0, 180] deg", args.angles)
    if args.max_trunk_deg is not None and not 0 < args.max_trunk_deg <= 180:
        raise _error("--max-trunk-deg", "an angle in (0, 180] deg", args.max_trunk_deg)
    _float_list(args.target_x, "--target-x")
    _float_list(args.target_y, "--target-y")
    path = experiment_path(args.experiment, "tailored")
    from ..experiments import set_precision

    set_precision("float64")
    from ..control import TailoredConfig
    from ..experiments import load_experiment
    from ..tune import TAILORED_GROUPS as GROUPS
    from ..tune import TailoredOptions, tune_tailored

    cfg = load_experiment(path)
    if not isinstance(cfg.controller, TailoredConfig):
        raise ConfigError(str(path), "experiment.controller", "a tailored controller",
                          type(cfg.controller).__name__)
    if cfg.model.name not in GROUPS:
        raise ConfigError(str(path), "experiment.model", "a model with tailored control "
                          f"groups ({', '.join(GROUPS)})", cfg.model.name)
    opt = TailoredOptions(n=args.n, seed=args.seed, target_x=args.target_x,
                          target_y=args.target_y, first_pass=args.first_pass,
                          max_trunk_deg=args.max_trunk_deg, grp_gains=args.grp_gains,
                          grp_damping=args.grp_damping, refine=args.refine,
                          angles=args.angles)
    res = tune_tailored(cfg, opt, experiment=args.experiment,
                        log=lambda m: print(m, flush=True))
    if args.save:
        import numpy as np

        np.savez(args.save, **res.population)
    for line in res.lines:
        print(line)
    if args.write and res.text is not None:
        from ..io import atomic_write_text

        atomic_write_text(cfg.controller_path, res.text)
        print(f"wrote {cfg.controller_path}")
    return 0 if res.good else 1


def cmd_tune_ladder(args) -> int:
    from .._configs import resolve_config
    from .._errors import ConfigError
    from ..ladder import ladder_path

    if args.n < 1:
        raise _error("--n", "an integer >= 1", args.n)
    path = ladder_path(args.ladder)
    cpath = resolve_config(args.controller, "controllers", field="<controller>",
                           expected="a tailored controller .toml file or a shipped name")
    if args.write:
        from ..io import check_output_dir

        check_output_dir(Path(args.write).parent, "--write")
    from ..experiments import set_precision

    set_precision("float64")
    from ..control import load_tailored
    from ..io import atomic_write_text, to_toml
    from ..ladder import load_ladder
    from ..tune import HLD_ANGLES_DEG, ladder_header, tune_ladder

    cfg = load_ladder(path)
    if cfg.model.name not in HLD_ANGLES_DEG:
        raise ConfigError(str(path), "ladder.start", "a ladder of a model with HLD search "
                          f"ranges ({', '.join(HLD_ANGLES_DEG)})", cfg.model.name)
    if not 1 <= args.swings <= cfg.n_swings:
        raise _error("--swings", f"1..{cfg.n_swings} swings of the ladder", args.swings)
    tc = load_tailored(cpath, cfg.model)
    res = tune_ladder(cfg, tc, n=args.n, seed=args.seed, swings=args.swings,
                      log=lambda m: print(m, flush=True))
    for line in res.lines:
        print(line)
    if res.controller is None:
        return 1
    if args.write:
        header = ladder_header(args.ladder, args.controller, args.n, args.seed, args.swings,
                               args.write)
        atomic_write_text(args.write, to_toml(res.controller, header=header))
        print(f"wrote {args.write}")
    return 0


def cmd_scene_checks(args) -> int:
    path = experiment_path(args.experiment, "tailored")
    from ..experiments import set_precision

    set_precision("float64")
    from ..experiments import load_experiment
    from ..io import atomic_write_text, check_output_dir
    from ..tune import scene_checks

    cfg = load_experiment(path)
    out = Path(args.out) if args.out else (
        Path("results") / "tailored" / f"{cfg.name.removeprefix('tailored_')}_checks.md")
    check_output_dir(out.parent)
    md = scene_checks(cfg)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, md)
    print(md)
    return 0


# --------------------------------------------------------------------------- ladders


def cmd_make_ladders(args) -> int:
    import tomllib

    import numpy as np

    from .._configs import shipped_dir
    from ..tune import bars_block, ladders, same_bars

    bad = 0
    for name, bars in ladders().items():
        if args.check:
            with open(shipped_dir("ladders") / f"{name}.toml", "rb") as fh:
                shipped = np.asarray(tomllib.load(fh)["ladder"]["bars"])
            ok = same_bars(shipped, bars)
            print(f"{name}: {'matches' if ok else 'DIFFERS'}")
            bad += not ok
        else:
            print(bars_block(name, bars))
    return 1 if bad else 0


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
    ca = sub.add_parser(
        "calibrate", help="fit the shipped models to the thesis's free swing (§8.1) and "
        "write configs/models/, configs/experiments/free_swing_*.toml and "
        "results/calibration.md under --out", description="Fit the 9-link and 3-link models "
        "to the free-swing figures of thesis §8.1 by least squares through the rollout "
        "(deterministic; the full fit takes a long time). Writes "
        "OUT/configs/models/<model>.toml, OUT/configs/experiments/free_swing_<model>.toml, "
        "OUT/results/calibration.md and OUT/results/calibration_<model>.png.")
    ca.add_argument("--quick", action="store_true", help="smoke test: a tiny search (NOT a "
                    "real fit); without --out it writes to a fresh temporary directory")
    ca.add_argument("--model", choices=CALIBRATE_MODELS, default="all",
                    help="fit one model (default: %(default)s; the report covers what ran)")
    ca.add_argument("--free-joints", action="store_true",
                    help="drop the joint-range guard and the target weights (the thesis's "
                    "unconstrained chain, see results/calibration.md, Notes); needs --out")
    ca.add_argument("--out", metavar="DIR", help="root to write configs/ and results/ under "
                    "(default: the current directory, so run it from a checkout's top to "
                    "replace the shipped files; with --quick a fresh temporary directory)")
    ca.set_defaults(func=cmd_calibrate)

    tu = sub.add_parser("tune", help="tune controllers: tailored gains, a ladder's hold-arm "
                        "phase, the tailored grasp's scene checks")
    tsub = tu.add_subparsers(dest="tune_command", required=True, metavar="{tailored,ladder,"
                             "scene-checks}")
    ta = tsub.add_parser("tailored", help="a tailored controller's gains by batched random "
                         "search (thesis §8.2.4)", description="Batched random search of a "
                         "tailored controller's gains: grasp with margin first, then the "
                         "trunk near vertical; the best re-checked at dt/2 and with the "
                         "start pose moved. Exit 1 when no candidate qualifies.")
    ta.add_argument("experiment", help="tailored experiment (.toml) or a model name, e.g. "
                    "nine_link for configs/experiments/tailored_nine_link.toml")
    ta.add_argument("--n", type=int, default=512, help="candidates per generation "
                    "(default: %(default)s)")
    ta.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    ta.add_argument("--write", action="store_true", help="replace the experiment's "
                    "controller file with the best candidate's numbers (rules kept)")
    ta.add_argument("--target-x", default="", metavar="DX,...", help="comma-separated "
                    "target-bar x offsets, m, each a scene every candidate also runs")
    ta.add_argument("--target-y", default="", metavar="DY,...", help="comma-separated "
                    "target-bar y offsets, m")
    ta.add_argument("--first-pass", action="store_true", help="count a grasp only before the "
                    "swing first turns back")
    ta.add_argument("--max-trunk-deg", type=float, default=None, metavar="DEG",
                    help="count a grasp only with the trunk within DEG of vertical")
    ta.add_argument("--grp-gains", action="store_true", help="the GRP row's own gain "
                    "multiplier per control group")
    ta.add_argument("--grp-damping", action="store_true", help="the GRP row's own damping "
                    "multiplier per control group")
    ta.add_argument("--refine", type=int, default=0, metavar="K", help="K more generations "
                    "drawn around the best (default: %(default)s)")
    ta.add_argument("--angles", type=float, default=0.0, metavar="DEG", help="also offset "
                    "the fixed SFD/SFU desired angles by up to ±DEG")
    ta.add_argument("--save", default="", metavar="F.npz", help="write the last "
                    "generation's candidates and per-scene results (for inspection)")
    ta.set_defaults(func=cmd_tune_tailored)

    la = tsub.add_parser("ladder", help="a hold-arm phase (HLD, thesis §4.3.2) for a ladder, "
                         "scored on whole traverses", description="Batched random search "
                         "of a tailored controller's HLD row and release time over a "
                         "ladder's first swings; the best re-run over every bar at dt and "
                         "dt/2. Exit 1 when none catches every bar.")
    la.add_argument("ladder", help="ladder config (.toml) or a shipped name, e.g. "
                    "three_link_regular")
    la.add_argument("controller", help="tailored controller (.toml) or a shipped name, e.g. "
                    "three_link_tailored")
    la.add_argument("--n", type=int, default=1024, help="candidates (default: %(default)s)")
    la.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    la.add_argument("--swings", type=int, default=5, help="swings scored in the first pass "
                    "(default: %(default)s)")
    la.add_argument("--write", metavar="FILE", help="controller file to write")
    la.set_defaults(func=cmd_tune_ladder)

    sc = tsub.add_parser("scene-checks", help="the tailored grasp on the six target-bar "
                         "placements at dt/2 and with the start pose moved, then a finer "
                         "sweep of the placement")
    sc.add_argument("experiment", nargs="?", default="three_link", help="tailored "
                    "experiment (.toml) or a model name (default: %(default)s)")
    sc.add_argument("--out", metavar="FILE", help="markdown to write (default: "
                    "./results/tailored/<model>_checks.md)")
    sc.set_defaults(func=cmd_scene_checks)

    ml = sub.add_parser("make-ladders", help="print the bars of the shipped ladders "
                        "(configs/ladders), generated; --check compares them")
    ml.add_argument("--check", action="store_true", help="compare with the shipped configs "
                    "(exit 1 on a difference) instead of printing")
    ml.set_defaults(func=cmd_make_ladders)

