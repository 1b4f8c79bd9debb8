"""Free swing and tailored control (thesis §8.1, §8.2), MJCF export and animation."""

from __future__ import annotations

import sys
from pathlib import Path

from .._defaults import DEFAULT_DT
from ._common import DT_HELP, RUNS, dt_override, experiment_path, positive_float, print_accuracy


def _run(args, prefix: str, what: str) -> int:
    from ..experiments import load_experiment, peek_dtype, set_precision
    from ..runs import run_experiment

    path = experiment_path(args.config, prefix)
    set_precision(peek_dtype(path))  # before any array is made
    cfg = load_experiment(path)
    if (dt := dt_override(args)) is not None:
        import dataclasses

        from .._errors import ConfigError
        from .._toml import MAX_STEPS

        if cfg.duration / dt > MAX_STEPS:
            raise ConfigError("command line", "--dt", f"a step giving at most {MAX_STEPS} "
                              f"steps over the run's {cfg.duration} s", args.dt)
        cfg = dataclasses.replace(cfg, dt=dt)
    if cfg.kind != prefix:
        from .._errors import ConfigError

        raise ConfigError(cfg.source, "experiment.kind", f'"{prefix}" for `jaxbrach {what}`',
                          cfg.kind)
    out = Path(args.out) if args.out else RUNS / cfg.name
    from ..io import prepare_output_dir

    prepare_output_dir(out)  # before the run, not after it
    from ._console import Console

    with Console(quiet_s=10.0) as console:
        console.phase(f"{what} {cfg.name}: simulating {cfg.duration} s at dt {cfg.dt} s "
                      "(compiling first) ...")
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
    print_accuracy(summary)
    print(f"wrote {out}")
    return 0


def cmd_free_swing(args) -> int:
    return _run(args, "free_swing", "free-swing")


def cmd_tailored(args) -> int:
    return _run(args, "tailored", "tailored")


def cmd_export_mjcf(args) -> int:
    from ..experiments import set_precision

    set_precision("float64")  # before the model is loaded: the TOML's numbers, exactly
    from ..mjcf import export_mjcf
    from ..model import load_model

    model = load_model(args.model)
    if args.out:
        from ..io import check_output_file

        check_output_file(args.out)
    text = export_mjcf(model, dt=args.dt)
    if args.out:
        from ..io import atomic_write_text

        atomic_write_text(args.out, text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_animate(args) -> int:
    from .._errors import ConfigError
    from ..experiments import set_precision

    if args.fps <= 0:
        raise ConfigError("command line", "--fps", "a positive number of frames per second",
                          args.fps)
    if not (args.speed > 0 and args.speed < float("inf")):
        raise ConfigError("command line", "--speed", "a positive playback speed factor",
                          args.speed)
    set_precision("float64")  # before the model is loaded
    from ..runs import animate_run

    animate_run(args.run_dir, args.out, method=args.method, fps=args.fps, speed=args.speed,
                mp4=not args.no_mp4)
    return 0


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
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
    ex = sub.add_parser("export-mjcf", help="write a model as MuJoCo MJCF XML")
    ex.add_argument("model", help="model name or model .toml")
    ex.add_argument("--out", help="output .xml (default: stdout)")
    ex.add_argument("--dt", type=positive_float, default=None,
                    help=f"timestep in s (default: {DEFAULT_DT}, jaxbrach.DEFAULT_DT)")
    ex.set_defaults(func=cmd_export_mjcf)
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
