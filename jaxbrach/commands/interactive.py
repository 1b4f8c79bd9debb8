"""Interactive and integrative control (thesis Chapters 6, 7, §8.4): edit, interactive and
integrate."""

from __future__ import annotations

from pathlib import Path

from ._common import DT_HELP, RUNS, dt_override, print_accuracy


def cmd_edit(args) -> int:
    """``jaxbrach edit``: float64, the editor window (or, with ``--keys``, those keys sent
    headless with the Agg backend), then a summary line."""
    import matplotlib

    from .._errors import ConfigError
    from ..experiments import set_precision

    set_precision("float64")  # before any array is made
    if args.keys is not None:
        matplotlib.use("Agg")
    from ..edit import HELP, NON_INTERACTIVE_BACKENDS, open_editor

    if args.keys is None and matplotlib.get_backend().lower() in NON_INTERACTIVE_BACKENDS:
        raise ConfigError("<display>", "matplotlib backend", "an interactive backend (a "
                          "display); without one send keys with --keys",
                          matplotlib.get_backend())
    cp_path = args.control_points
    ed = open_editor(cp_path, args.experiment, args.log, args.out, animate=args.keys is None)
    s = ed.session
    if args.keys is not None:
        for k in args.keys:
            ed.handle_key(k)
        ed.close()
    else:
        import matplotlib.pyplot as plt

        print(f"editing {cp_path} on {s.model.name}; {HELP}")
        plt.show()
    n = len(s.ops)
    if ed.n_saved is None:
        print(f"edit {cp_path}: {n} edits, not saved (s saves)")
    else:
        print(f"edit {cp_path}: {n} edits; saved {ed.n_saved} to {ed.out_path} and "
              f"{ed.log_path}" + (f" ({n - ed.n_saved} later edits not saved)"
                                  if n > ed.n_saved else ""))
    return 0


def cmd_interactive(args) -> int:
    from ..edit import interactive_path
    from ..experiments import set_precision

    path = interactive_path(args.config)
    dt = dt_override(args)
    set_precision("float64")
    from ..edit import load_interactive
    from ..runs import run_interactive

    cfg = load_interactive(path, dt=dt)
    out = Path(args.out) if args.out else RUNS / cfg.name
    from ..io import prepare_output_dir

    prepare_output_dir(out)
    from ._console import Console

    with Console(quiet_s=10.0) as console:
        console.phase(f"interactive {cfg.name}: replaying {len(cfg.log['ops'])} edits and "
                      "simulating every stage ...")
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
    print_accuracy(s)
    print(f"wrote {out}")
    return 0


def cmd_integrate(args) -> int:
    import time

    from ..experiments import set_precision
    from ..integrate import recipe_path

    path = recipe_path(args.config)
    dt = dt_override(args)
    set_precision("float64")  # searches and their physics run in float64
    from ..integrate import load_recipe, run_recipe
    from ..runs import write_integrate_run

    t0 = time.perf_counter()
    cfg = load_recipe(path, dt=dt)
    out = Path(args.out) if args.out else RUNS / (
        cfg.name + ("_quick" if args.quick else ""))
    from ..io import prepare_output_dir

    prepare_output_dir(out)
    from ._console import Console

    with Console() as console:
        res = run_recipe(cfg, quick=args.quick, progress=console)
    s = write_integrate_run(out, res, wall_time_s=time.perf_counter() - t0)
    r = s["recipe"]
    print(f"integrate {cfg.name}: {r['code']} ({r['kind']}, {r['first']} then {r['second']}; "
          f"Table 7.1: {r['verdict']}){' [quick]' if args.quick else ''}")
    print(f"  peak kinetic energy {s['peak_kinetic_J']:.2f} J, highest COM after the lowest "
          f"point {s['com_upswing_max_m']:.3f} m, closest approach "
          f"{s['closest_approach_m']:.4f} m at {s['closest_approach_time_s']:.3f} s")
    print(f"  grasped: {s['grasped']}" + (f" at {s['grasp_time_s']:.3f} s" if s["grasped"]
                                          else ""))
    print_accuracy(s)
    th = s.get("thesis", {})
    if th.get("row"):
        print(f"  thesis Table 8.1 row \"{th['row']}\": peak kinetic energy "
              f"{th['peak_kinetic_J']} J, highest COM after the lowest point (E_p) "
              f"{th['com_upswing_max_m']} m")
    print(f"wrote {out} ({s['wall_time_s']:.0f} s)")
    return 0


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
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
