"""Command-line interface: ``jaxbrach <command> ...`` (also ``python -m jaxbrach``).

User errors (a bad config, a missing file, an output place that cannot be written)
print one line naming the file and field and exit with status 2, before any work where
they can be seen then; they never end in a traceback. Ctrl-C exits 130, SIGTERM 143,
each with a line saying so, from the first moment (the handlers are installed before JAX is
imported) and within about two seconds even inside a long compiled call
(``_interrupt.Watchdog``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._defaults import DEFAULT_DT
from ._interrupt import Watchdog, acknowledge  # light: no JAX

#: where a command writes by default: ``results/runs/<name>`` under the current directory
RUNS = Path("results") / "runs"


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (``--dt -1``, ``nan`` and ``inf`` are refused
    with argparse's one-line usage error)."""
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite positive number, got {text!r}")
    return v


def _experiment_path(ref: str, prefix: str) -> Path:
    """An experiment config path, or a model name resolved to ``<prefix>_<name>.toml``."""
    from ._configs import resolve_config

    return resolve_config(ref, "experiments", prefix=f"{prefix}_", field="<experiment>",
                          expected="an experiment .toml file or a model name with a shipped "
                          f"{prefix} config")


DT_HELP = ("RK4 step in s (1e-5 to 0.05) replacing the config's ([solver] dt_s or dt_s, "
           "or the step it inherits) for the whole run, recorded in the run directory's "
           "resolved config (e.g. half of it, to check that a result is converged)")


def _dt_override(args):
    """``args.dt`` checked (a step in [1e-5, 0.05] s), or None."""
    if getattr(args, "dt", None) is None:
        return None
    from ._errors import ConfigError

    if not 1e-5 <= args.dt <= 0.05:
        raise ConfigError("command line", "--dt", "a step in [1e-5, 0.05] s", args.dt)
    return float(args.dt)


def _run(args, prefix: str, what: str) -> int:
    from .experiments import load_experiment, peek_dtype, run_experiment, set_precision

    path = _experiment_path(args.config, prefix)
    set_precision(peek_dtype(path))  # before any array is made
    cfg = load_experiment(path)
    if (dt := _dt_override(args)) is not None:
        import dataclasses

        from ._errors import ConfigError
        from ._toml import MAX_STEPS

        if cfg.duration / dt > MAX_STEPS:
            raise ConfigError("command line", "--dt", f"a step giving at most {MAX_STEPS} "
                              f"steps over the run's {cfg.duration} s", args.dt)
        cfg = dataclasses.replace(cfg, dt=dt)
    if cfg.kind != prefix:
        from ._errors import ConfigError

        raise ConfigError(cfg.source, "experiment.kind", f'"{prefix}" for `jaxbrach {what}`',
                          cfg.kind)
    out = Path(args.out) if args.out else RUNS / cfg.name
    from .io import prepare_output_dir

    prepare_output_dir(out)  # before the run, not after it
    from ._interrupt import heartbeat

    print(f"{what} {cfg.name}: simulating {cfg.duration} s at dt {cfg.dt} s (compiling "
          "first) ...", file=sys.stderr, flush=True)
    with heartbeat(what):
        summary = run_experiment(cfg, out)
    th = summary["thesis"]
    print(f"{what} {cfg.name}, model {summary['model']} ({summary['total_mass_kg']:.2f} kg), "
          f"dt {cfg.dt} s, {summary['n_steps']} RK4 steps")
    rows = [("peak kinetic energy [J]", "peak_kinetic_J", "peak_kinetic_time_s"),
            ("COM height at start [m]", "com_start_m", None),
            ("lowest COM height [m]", "com_min_m", "com_min_time_s"),
            ("highest COM on the up-swing [m]", "com_upswing_max_m", "com_upswing_max_time_s"),
            ("closest approach to target [m]", "closest_approach_m", "closest_approach_time_s")]
    if th.get("row"):
        print(f"  thesis: Table 8.1 row \"{th['row']}\" (E_k {th['peak_kinetic_J']} J, E_p "
              f"{th['com_upswing_max_m']} m: the highest COM after the lowest point)")
    print(f"  {'':34s} {'jaxbrach':>10s} {'at [s]':>7s} {'thesis':>8s} {'at [s]':>7s}")
    for label, key, tkey in rows:
        tv = th.get(key)
        tt = th.get(tkey) if tkey else None
        print(f"  {label:34s} {summary[key]:10.3f} "
              f"{(f'{summary[tkey]:.3f}' if tkey else ''):>7s} "
              f"{(f'{tv:.3f}' if tv is not None else '-'):>8s} "
              f"{(f'{tt:.3f}' if tt is not None else '-'):>7s}")
    print(f"  trunk from vertical at closest approach: {summary['trunk_at_closest_deg']:.1f} deg")
    print(f"  grasped: {summary['grasped']}" + (f" at {summary['grasp_time_s']:.3f} s"
                                                 if summary["grasped"] else ""))
    if summary["failed_at_s"] != float("inf"):
        print(f"  WARNING: the state became non-finite at t = {summary['failed_at_s']} s")
    _print_accuracy(summary)
    print(f"wrote {out}")
    return 0



def _print_accuracy(summary: dict) -> None:
    """The run's integration error, half-step check and warnings (``_accuracy``)."""
    from .experiments import summary_lines

    for line in summary_lines(summary):
        print(line)

def cmd_free_swing(args) -> int:
    return _run(args, "free_swing", "free-swing")


def cmd_tailored(args) -> int:
    return _run(args, "tailored", "tailored")


def cmd_export_mjcf(args) -> int:
    from .experiments import set_precision

    set_precision("float64")  # before the model is loaded: the TOML's numbers, exactly
    from .mjcf import export_mjcf
    from .model import load_model

    model = load_model(args.model)
    if args.out:
        from .io import check_output_file

        check_output_file(args.out)
    text = export_mjcf(model, dt=args.dt)
    if args.out:
        from .io import atomic_write_text

        atomic_write_text(args.out, text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_compare(args) -> int:
    from .experiments import set_precision
    from .search import compare, search_config_path

    path = search_config_path(args.config)
    dt = _dt_override(args)
    set_precision("float64")  # searches and their physics run in float64
    out = Path(args.out) if args.out else RUNS / (
        f"compare_{path.stem}" + ("_quick" if args.quick else ""))
    res = compare(path, out, quick=args.quick, resume=args.resume or args.force_resume,
                  force_resume=args.force_resume, progress=not args.no_progress, dt=dt)
    print(f"compare {path.stem}: {len(res['rows'])} methods in {res['wall_time_s']:.0f} s")
    print((out / "table.md").read_text())
    print(f"wrote {out}")
    return 0


def cmd_robustness(args) -> int:
    from .experiments import set_precision
    from .robustness import robustness

    dt = _dt_override(args)
    set_precision("float64")  # searches and their physics run in float64
    name = Path(args.config).stem
    out = Path(args.out) if args.out else RUNS / (
        f"robustness_{name}" + ("_quick" if args.quick else ""))
    methods = [m for m in (args.methods or "").split(",") if m] or None
    res = robustness(args.config, out, args.perturb, methods=methods, quick=args.quick,
                     margin=args.margin, resume=args.resume, progress=not args.no_progress,
                     dt=dt)
    print(f"robustness {name}: {len(res['methods'])} methods x {len(res['scenes'])} scenes "
          f"in {res['wall_time_s']:.0f} s")
    print((out / "table.md").read_text())
    print(f"wrote {out}")
    return 0


def cmd_sweep(args) -> int:
    from ._errors import ConfigError
    from .experiments import set_precision
    from .search import parse_grid, search_config_path, sweep

    path = search_config_path(args.config)
    grid = parse_grid(args.grid)
    dt = _dt_override(args)
    set_precision("float64")
    out = Path(args.out) if args.out else RUNS / (
        f"sweep_{path.stem}_{args.strategy}" + ("_quick" if args.quick else ""))
    if args.no_greedy and args.no_gradient:
        raise ConfigError("command line", "--no-greedy, --no-gradient", "at most one of them "
                          "(both leave nothing to run)")
    sweep(path, out, grid, strategy=args.strategy, quick=args.quick, greedy=not args.no_greedy,
          gradient=not args.no_gradient, dt=dt)
    print((out / "table.md").read_text())
    print(f"wrote {out}")
    return 0


def cmd_edit(args) -> int:
    from .edit import run_editor

    return run_editor(args.control_points, args.experiment, args.log, args.out, keys=args.keys)


def cmd_integrate(args) -> int:
    import time

    from .experiments import set_precision
    from .integrate import recipe_path

    path = recipe_path(args.config)
    dt = _dt_override(args)
    set_precision("float64")  # searches and their physics run in float64
    from .integrate import load_recipe, run_recipe, write_integrate_run

    t0 = time.perf_counter()
    cfg = load_recipe(path, dt=dt)
    out = Path(args.out) if args.out else RUNS / (
        cfg.name + ("_quick" if args.quick else ""))
    from .io import prepare_output_dir

    prepare_output_dir(out)
    res = run_recipe(cfg, quick=args.quick, progress=lambda m: print(f"  {m}", flush=True))
    s = write_integrate_run(out, res, wall_time_s=time.perf_counter() - t0)
    r = s["recipe"]
    print(f"integrate {cfg.name}: {r['code']} ({r['kind']}, {r['first']} then {r['second']}; "
          f"Table 7.1: {r['verdict']}){' [quick]' if args.quick else ''}")
    print(f"  peak kinetic energy {s['peak_kinetic_J']:.2f} J, highest COM after the lowest "
          f"point {s['com_upswing_max_m']:.3f} m, closest approach "
          f"{s['closest_approach_m']:.4f} m at {s['closest_approach_time_s']:.3f} s")
    print(f"  grasped: {s['grasped']}" + (f" at {s['grasp_time_s']:.3f} s" if s["grasped"]
                                          else ""))
    _print_accuracy(s)
    th = s.get("thesis", {})
    if th.get("row"):
        print(f"  thesis Table 8.1 row \"{th['row']}\": peak kinetic energy "
              f"{th['peak_kinetic_J']} J, highest COM after the lowest point (E_p) "
              f"{th['com_upswing_max_m']} m")
    print(f"wrote {out} ({s['wall_time_s']:.0f} s)")
    return 0


def cmd_interactive(args) -> int:
    from .edit import interactive_path
    from .experiments import set_precision

    path = interactive_path(args.config)
    dt = _dt_override(args)
    set_precision("float64")
    from .edit import load_interactive, run_interactive

    cfg = load_interactive(path, dt=dt)
    out = Path(args.out) if args.out else RUNS / cfg.name
    from .io import prepare_output_dir

    prepare_output_dir(out)
    from ._interrupt import heartbeat

    print(f"interactive {cfg.name}: replaying {len(cfg.log['ops'])} edits and simulating "
          "every stage ...", file=sys.stderr, flush=True)
    with heartbeat("interactive"):
        s = run_interactive(cfg, out)
    e = s["edits"]
    print(f"interactive {cfg.name}: {e['raise_lower']} point edits in {e['ops']} ops "
          f"({e['backups']} backups) replayed from {s['edit_log']}")
    for st in s["stages"]:
        note = f": {st['note']}" if st["note"] else ""
        print(f"  stage {st['stage']} (after {st['after_ops']} ops{note}): "
              f"peak E_k {st['peak_kinetic_J']:.1f} J, COM after lowest "
              f"{st['com_upswing_max_m']:.3f} m, closest {st['closest_approach_m']:.4f} m"
              + (", grasped" if st["grasped"] else "") + (", over-head" if st["over_head"] else ""))
    print(f"  peak kinetic energy {s['peak_kinetic_J']:.2f} J, highest COM after the lowest "
          f"point {s['com_upswing_max_m']:.3f} m, closest approach "
          f"{s['closest_approach_m']:.4f} m at {s['closest_approach_time_s']:.3f} s")
    print(f"  grasped: {s['grasped']}" + (f" at {s['grasp_time_s']:.3f} s" if s["grasped"]
                                          else "") + f"; arm over the head: {s['over_head']}")
    _print_accuracy(s)
    print(f"wrote {out}")
    return 0


def _progress_printer():
    """A progress callback printing ``[elapsed] message`` lines, greedy rounds at most every
    5 s."""
    import time

    t0, last = time.monotonic(), [0.0]

    def show(msg: str) -> None:
        now = time.monotonic()
        if (" round " in msg or " step " in msg) and now - last[0] < 5.0:
            return
        last[0] = now
        print(f"  [{now - t0:6.1f} s] {msg}", flush=True)
    return show


def cmd_brachiate(args) -> int:
    from .experiments import set_precision
    from .ladder import ladder_path

    path = ladder_path(args.config)
    set_precision("float64")  # searches and their physics run in float64
    from .ladder import brachiate, load_ladder

    cfg = load_ladder(path)
    if (dt := _dt_override(args)) is not None:
        from .sim import RK4

        cfg = cfg.with_solver(RK4(dt))
    out = Path(args.out) if args.out else RUNS / (
        f"brachiate_{cfg.name}" + ("_quick" if args.quick else ""))
    from .io import check_output_dir

    check_output_dir(out)  # before the traverse, not after it
    print(f"brachiate {cfg.name}: {len(cfg.bars)} bars, {cfg.n_swings} swings, model "
          f"{cfg.model.name}{' [quick]' if args.quick else ''} -> {out}", flush=True)
    tr, s = brachiate(cfg, out, quick=args.quick, resume=args.resume,
                      animate=not args.no_animation, progress=_progress_printer())
    print((out / "swings.md").read_text())
    print(f"wrote {out}")
    return 0 if tr.completed else 1


def cmd_animate(args) -> int:
    from ._errors import ConfigError
    from .experiments import set_precision

    if args.fps <= 0:
        raise ConfigError("command line", "--fps", "a positive number of frames per second",
                          args.fps)
    if not (args.speed > 0 and args.speed < float("inf")):
        raise ConfigError("command line", "--speed", "a positive playback speed factor",
                          args.speed)
    set_precision("float64")  # before the model is loaded
    from .experiments import animate_run

    animate_run(args.run_dir, args.out, method=args.method, fps=args.fps, speed=args.speed,
                mp4=not args.no_mp4)
    return 0


def cmd_gait(args) -> int:
    import dataclasses

    from ._errors import ConfigError
    from .experiments import set_precision
    from .ladder import ladder_path

    path = ladder_path(args.config)
    set_precision("float64")
    from .ladder import find_gait, load_ladder, run_traverse, write_gait

    cfg = load_ladder(path)
    if (dt := _dt_override(args)) is not None:
        from .sim import RK4

        cfg = cfg.with_solver(RK4(dt))
    if not 1 <= args.from_swing <= cfg.n_swings:
        raise ConfigError("command line", "--from-swing", f"a swing in 1..{cfg.n_swings}",
                          args.from_swing)
    if not 1 <= args.swings <= 1000:
        raise ConfigError("command line", "--swings", "1..1000 open-loop swings", args.swings)
    if not 4 <= args.points <= 100:
        raise ConfigError("command line", "--points", "4..100 control points per joint",
                          args.points)
    out = Path(args.out) if args.out else RUNS / f"gait_{cfg.name}"
    from .io import prepare_output_dir

    prepare_output_dir(out)  # before the solve, not after it
    show = _progress_printer()
    k = args.from_swing
    short = dataclasses.replace(cfg, bars=cfg.bars[:k + 1], plans=cfg.plans[:k])
    tr = run_traverse(short, quick=args.quick, progress=show)
    if not tr.completed:
        f = tr.failure
        raise ConfigError(str(path), "--from-swing", f"a swing the traverse reaches (swing "
                          f"{f.index} missed: {f.why})", k)
    res = find_gait(short, tr.swings[-1], max_steps=args.max_steps, n_swings=args.swings,
                    progress=show, n_points=args.points, segment_s=args.segment,
                    dt=args.gait_dt)
    write_gait(out, cfg, res, source_swing=k)
    print((out / "gait.md").read_text())
    print(f"wrote {out}")
    r = res.residual
    figures = (f"catch miss {r['catch_miss_m']:.2e} m, state residual {r['state_norm']:.2e}, "
               f"segment gaps {r['segment_gap']:.2e}")
    if not res.converged:
        print(f"gait: NOT converged after {res.steps} Levenberg-Marquardt steps ({figures}; "
              "all must be under 1e-10): no gait found")
        return 1
    print(f"gait: converged in {res.steps} steps ({figures})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxbrach", description="jaxbrach: differentiable "
                                "physics and control of brachiation (Zhang 2006).")
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="split batched work over N CPU devices, one core each (default: "
                   "$JAXBRACH_DEVICES, else the number of cores)")
    p.add_argument("--no-cache", action="store_true",
                   help="no persistent compilation cache (default: on, in $JAXBRACH_CACHE, "
                   "else $XDG_CACHE_HOME/jaxbrach/jax or ~/.cache/jaxbrach/jax)")
    sub = p.add_subparsers(dest="command", required=True)
    fs = sub.add_parser("free-swing", help="thesis §8.1: release the grasping hand, no torque")
    fs.add_argument("config", nargs="?", default="nine_link",
                    help="experiment config (.toml) or model name (default: nine_link)")
    fs.add_argument("--out", help="run directory (default: ./results/runs/<experiment name>)")
    fs.add_argument("--dt", type=float, metavar="S", help=DT_HELP)
    fs.set_defaults(func=cmd_free_swing)
    tl = sub.add_parser("tailored", help="thesis §8.2: tailored phase-based PD control")
    tl.add_argument("config", nargs="?", default="nine_link",
                    help="experiment config (.toml) or one of three_link, nine_link, "
                    "nine_link_hold_arm (default: nine_link)")
    tl.add_argument("--out", help="run directory (default: ./results/runs/<experiment name>)")
    tl.add_argument("--dt", type=float, metavar="S", help=DT_HELP)
    tl.set_defaults(func=cmd_tailored)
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
    rb.add_argument("--resume", action="store_true", help="reuse finished cells of --out")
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
    ex = sub.add_parser("export-mjcf", help="write a model as MuJoCo MJCF XML")
    ex.add_argument("model", help="model name or model .toml")
    ex.add_argument("--out", help="output .xml (default: stdout)")
    ex.add_argument("--dt", type=positive_float, default=None,
                    help=f"timestep in s (default: {DEFAULT_DT}, jaxbrach.DEFAULT_DT)")
    ex.set_defaults(func=cmd_export_mjcf)
    ed = sub.add_parser("edit", help="thesis §6: interactive control, edit control points by "
                        "key while the swing replays")
    ed.add_argument("control_points", help="control-point file (.json) to start from, or an "
                    "interactive config (configs/interactive/*.toml: its start points, run "
                    "and edit log, continued)")
    ed.add_argument("--experiment", help="experiment config (default: the shipped "
                    "free_swing_<model>.toml of the file's model)")
    ed.add_argument("--log", help="edit log (default: <file>.edits.json); an existing one is "
                    "replayed and continued")
    ed.add_argument("--out", help="where s saves the points (default: <file>.edited.json)")
    ed.add_argument("--keys", help="send these keys (one character each) without a window, "
                    "e.g. 'aa]zs', then exit")
    ed.set_defaults(func=cmd_edit)
    it = sub.add_parser("interactive", help="thesis §8.4: interactive control alone, a start "
                        "control-point file plus its edit log, replayed and simulated")
    it.add_argument("config", help="interactive config (.toml) or a shipped name "
                    "(configs/interactive/<name>.toml)")
    it.add_argument("--out", help="run directory (default: ./results/runs/<config name>)")
    it.add_argument("--dt", type=float, metavar="S", help=DT_HELP)
    it.set_defaults(func=cmd_interactive)
    ig = sub.add_parser("integrate", help="thesis Chapter 7: integrative control, a Table 7.1 "
                        "recipe (e.g. TISC) over intervals")
    ig.add_argument("config", help="recipe (.toml) or a shipped name in configs/integrate, "
                    "e.g. nine_link_tisc")
    ig.add_argument("--quick", action="store_true", help="tiny search budgets (seconds)")
    ig.add_argument("--out", help="run directory (default: ./results/runs/<recipe name>)")
    ig.add_argument("--dt", type=float, metavar="S", help=DT_HELP)
    ig.set_defaults(func=cmd_integrate)
    br = sub.add_parser("brachiate", help="locomotion along a ladder of bars: swing after "
                        "swing, each caught and handed over (configs/ladders)")
    br.add_argument("config", help="ladder config (.toml) or a shipped name in configs/ladders,"
                    " e.g. nine_link_regular")
    br.add_argument("--quick", action="store_true", help="small search budgets (the config's "
                    "[quick] table)")
    br.add_argument("--resume", action="store_true", help="continue the traverse checkpointed "
                    "in the run directory")
    br.add_argument("--no-animation", action="store_true", help="skip the GIF/MP4")
    br.add_argument("--dt", type=float, metavar="S", help="RK4 step in s, instead of the "
                    "config's [solver] dt_s (e.g. half of it, to check convergence)")
    br.add_argument("--out", help="run directory (default: ./results/runs/brachiate_<name>)")
    br.set_defaults(func=cmd_brachiate)
    ga = sub.add_parser("gait", help="a periodic gait on a regular ladder: one swing whose "
                        "catch hands over its own start (Levenberg-Marquardt), its return-map "
                        "multipliers and an open-loop run")
    ga.add_argument("config", help="regular ladder config (.toml) or a shipped name, e.g. "
                    "nine_link_regular")
    ga.add_argument("--from-swing", type=int, default=5, help="start from this swing of the "
                    "ladder's own traverse (default: %(default)s)")
    ga.add_argument("--swings", type=int, default=20, help="open-loop swings to play "
                    "(default: %(default)s)")
    ga.add_argument("--max-steps", type=int, default=200, help="Levenberg-Marquardt steps")
    ga.add_argument("--points", type=int, default=12, help="control points per joint "
                    "(default: %(default)s)")
    ga.add_argument("--segment", type=positive_float, default=0.1, help="multiple-shooting "
                    "segment length in s (default: %(default)s)")
    ga.add_argument("--quick", action="store_true", help="the traverse's quick budgets")
    ga.add_argument("--out", help="output directory (default: ./results/runs/gait_<name>)")
    ga.add_argument("--dt", type=float, metavar="S", help="RK4 step in s, instead of the "
                    "ladder's [solver] dt_s")
    ga.add_argument("--gait-dt", type=positive_float, metavar="S", help="RK4 step in s of the "
                    "gait's own open-loop swing (default: 0.0025; checked at half of it)")
    ga.set_defaults(func=cmd_gait)
    an = sub.add_parser("animate", help="stick-figure animation (GIF, and MP4 when ffmpeg is "
                        "installed) of a run directory, or of each run of a compare directory")
    an.add_argument("run_dir", help="a run directory any command wrote (free-swing, tailored, "
                    "interactive, integrate, a compare method, brachiate), or a compare "
                    "directory: every method's run is animated")
    an.add_argument("--out", help="the GIF to write (default: <run>/animation.gif; the MP4 "
                    "beside it)")
    an.add_argument("--method", help="one run of a compare directory (its sub-directory name)")
    an.add_argument("--fps", type=int, default=25, help="frames per second (default: 25)")
    an.add_argument("--speed", type=float, default=1.0,
                    help="playback speed, 0.5 = half speed (default: 1, real time)")
    an.add_argument("--no-mp4", action="store_true", help="GIF only, even if ffmpeg exists")
    an.set_defaults(func=cmd_animate)
    return p


class Terminated(BaseException):
    """SIGTERM arrived (outside a search, which stops cleanly on it by itself)."""


def _on_sigterm(signum, frame):
    acknowledge(signum)
    raise Terminated


def _on_sigint(signum, frame):
    acknowledge(signum)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    old, watchdog = {}, None
    try:  # first, before anything slow is imported (the commands import JAX)
        if threading.current_thread() is threading.main_thread():
            for sig, h in ((signal.SIGTERM, _on_sigterm), (signal.SIGINT, _on_sigint)):
                old[sig] = signal.signal(sig, h)
            watchdog = Watchdog()  # a signal in a long compiled call: out within ~2 s
        return _main(argv)
    except KeyboardInterrupt:  # (arrived before _main's own handlers)
        print("jaxbrach: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("jaxbrach: terminated (SIGTERM)", file=sys.stderr)
        return 143
    finally:
        if watchdog is not None:
            watchdog.close()
        for sig, h in old.items():
            signal.signal(sig, signal.SIG_DFL if h is None else h)


def _main(argv: list[str] | None) -> int:
    from ._errors import ConfigError, SimulationError
    from ._startup import configure, parse_devices

    try:
        args = build_parser().parse_args(argv)
        # before JAX starts (see _startup)
        configure(None if args.devices is None else
                  parse_devices(str(args.devices), "command line", "--devices"), args.no_cache)
        return args.func(args)
    except (ConfigError, SimulationError) as exc:
        print(f"jaxbrach: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a failure of the system, not of a config: still one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"jaxbrach: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"jaxbrach: interrupted{': ' + str(exc) if str(exc) else ''}", file=sys.stderr)
        return 130
    except Terminated:
        print("jaxbrach: terminated (SIGTERM)", file=sys.stderr)
        return 143


if __name__ == "__main__":
    raise SystemExit(main())
