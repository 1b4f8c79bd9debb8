"""Locomotion along a ladder: brachiate and gait."""

from __future__ import annotations

from pathlib import Path

from ._common import RUNS, dt_override, positive_float
from ._console import Console


def cmd_brachiate(args) -> int:
    from ..experiments import set_precision
    from ..ladder import ladder_path

    path = ladder_path(args.config)
    set_precision("float64")  # searches and their physics run in float64
    from ..ladder import load_ladder
    from ..runs import brachiate

    cfg = load_ladder(path)
    if (dt := dt_override(args)) is not None:
        from ..sim import RK4

        cfg = cfg.with_solver(RK4(dt))
    out = Path(args.out) if args.out else RUNS / (
        f"brachiate_{cfg.name}" + ("_quick" if args.quick else ""))
    from ..io import check_output_dir

    check_output_dir(out)  # before the traverse, not after it
    print(f"brachiate {cfg.name}: {len(cfg.bars)} bars, {cfg.n_swings} swings, model "
          f"{cfg.model.name}{' [quick]' if args.quick else ''} -> {out}", flush=True)
    with Console() as console:
        tr, s = brachiate(cfg, out, quick=args.quick, resume=args.resume,
                          force_resume=args.force_resume,
                          animate=not args.no_animation, progress=console)
    print((out / "swings.md").read_text())
    print(f"wrote {out}")
    return 0 if tr.completed else 1


def cmd_gait(args) -> int:
    import dataclasses

    from .._errors import ConfigError
    from ..experiments import set_precision
    from ..ladder import ladder_path

    path = ladder_path(args.config)
    set_precision("float64")
    from ..ladder import find_gait, load_ladder, run_traverse
    from ..runs import write_gait

    cfg = load_ladder(path)
    if (dt := dt_override(args)) is not None:
        from ..sim import RK4

        cfg = cfg.with_solver(RK4(dt))
    for key in ("from_swing", "segment", "points"):  # unset: the ladder's [gait] table
        if getattr(args, key) is None:
            setattr(args, key, cfg.gait["segment_s" if key == "segment" else key])
    if not 1 <= args.from_swing <= cfg.n_swings:
        raise ConfigError("command line", "--from-swing", f"a swing in 1..{cfg.n_swings}",
                          args.from_swing)
    if not 1 <= args.swings <= 1000:
        raise ConfigError("command line", "--swings", "1..1000 open-loop swings", args.swings)
    if not 4 <= args.points <= 100:
        raise ConfigError("command line", "--points", "4..100 control points per joint",
                          args.points)
    if args.family is not None:
        lo, hi, count = args.family
        if not (0.1 <= lo < hi <= 5.0 and count == int(count) and 2 <= count <= 50):
            raise ConfigError("command line", "--family", "LO,HI,N: gaps 0.1 <= LO < HI <= 5 "
                              "m and 2..50 gaits", ",".join(f"{v:g}" for v in args.family))
    if args.economy is not None and not all(0.0 < v < 1.0 for v in args.economy):
        raise ConfigError("command line", "--economy", "shares of the kinetic energy lost at "
                          "the catch, each strictly between 0 and 1",
                          ",".join(f"{v:g}" for v in args.economy))
    for name, v, hi in (("--noise", args.noise, 10.0), ("--bar-error", args.bar_error, 0.2)):
        if not 0 <= v <= hi:
            raise ConfigError("command line", name, f"a disturbance in [0, {hi:g}]", v)
    k = args.from_swing
    if cfg.plans[k - 1].ricochetal:  # refused before the traverse, not after it
        if k == 1 or not cfg.plans[k - 2].ricochetal:
            raise ConfigError("command line", "--from-swing", "a ricochetal swing that starts "
                              "hanging by one hand, after a catch from flight (its swing "
                              "before ricochetal too)", k)
        if args.feedback:
            raise ConfigError("command line", "--feedback", "a continuous ladder: feedback "
                              "around a ricochetal gait is not built yet", "--feedback")
    out = Path(args.out) if args.out else RUNS / f"gait_{cfg.name}"
    from ..io import prepare_output_dir

    prepare_output_dir(out)  # before the solve, not after it
    short = dataclasses.replace(cfg, bars=cfg.bars[:k + 1], plans=cfg.plans[:k])
    with Console() as console:
        # the traverse is only the gait's starting point: no stability reports
        tr = run_traverse(short, quick=args.quick, progress=console, stability_check=False)
        if not tr.completed:
            f = tr.failure
            raise ConfigError(str(path), "--from-swing", f"a swing the traverse reaches "
                              f"(swing {f.index} missed: {f.why})", k)
        if tr.swings[-1].plan.ricochetal:
            return _ricochet_gait(args, path, short, tr.swings[-1], out, console)
        res = find_gait(short, tr.swings[-1], max_steps=args.max_steps, n_swings=args.swings,
                        progress=console, n_points=args.points, segment_s=args.segment,
                        dt=args.gait_dt, drop_programs=True)
        family = None
        if args.family is not None and res.converged:
            import numpy as np

            from ..ladder import gait_family

            family = gait_family(res.problem, res.z, np.linspace(*args.family[:2],
                                                                  int(args.family[2])),
                                 max_steps=args.max_steps, progress=console)
        economy = None
        if args.economy is not None and res.converged:
            from ..ladder import economy_family

            economy = economy_family(res.problem, res.z, args.economy,
                                     max_steps=args.max_steps, progress=console)
        closed = None
        if args.feedback and res.converged:
            from ..ladder import hold_gait

            closed = hold_gait(res.problem, res.z, n_swings=args.swings,
                               velocity_noise=args.noise, bar_error=args.bar_error,
                               tracking=not args.no_tracking,
                               progress=console)
    command = _gait_command(args)
    write_gait(out, cfg, res, source_swing=k, closed_loop=closed, command=command)
    if family is not None:
        from ..runs import write_gait_family

        write_gait_family(out, cfg, family, base_gap=float(res.problem.step[0]),
                          command=command)
        ok = sum(r["converged"] for r in family)
        print(f"gait family: {ok} of {len(family)} gaps converged "
              f"({out / 'gait_family.md'})")
    if economy is not None:
        from .._configs import display_path
        from ..io import write_json
        from ..runs import write_economy

        write_json(out / "economy.json", {"config": display_path(path), "model": cfg.model.name,
                                          "command": command, "gaits": economy})
        write_economy(out, {cfg.model.name: {"command": command, "rows": economy}},
                      command=command)
        ok = [r for r in economy if r["converged"]]
        least = min((r["loss_fraction"] for r in ok), default=float("nan"))
        print(f"gait economy: {len(ok)} of {len(economy)} gaits converged, least share lost "
              f"at the catch {100 * least:.1f} % ({out / 'economy.md'})")
    figures = _verdict(out, "gait", res)
    if figures is None:
        return 1
    print(f"gait: converged in {res.steps} steps ({figures})")
    if closed is not None:
        held = False
        for name, rec in (("swing-to-swing LQR", closed),
                          ("LQR along the swing", closed.get("tracking"))):
            if rec is None:
                continue
            c = rec["disturbed"]
            held = held or c["held"]
            print(f"gait feedback ({name}): closed-loop |lambda| max "
                  f"{rec['closed_loop_abs'][0]:.3g}; {c['caught']} of {args.swings} swings "
                  f"caught with velocity noise {args.noise:g} rad/s and bars misplaced by up "
                  f"to {args.bar_error:g} m")
        if not held:
            return 1
    return 0


def _ricochet_gait(args, path, cfg, swing, out, console) -> int:
    """``jaxbrach gait`` on a ricochetal ladder: the periodic ricochetal gait near the
    traverse's swing ``swing`` (``ladder.find_ricochet_gait``), its multipliers and reach
    margin, and with ``--family`` / ``--economy`` its continuations."""
    import numpy as np

    from .._errors import ConfigError
    from ..ladder import (
        continue_ricochet,
        find_ricochet_gait,
        ricochet_multipliers,
        ricochet_reach_margin,
    )
    from ..runs import write_ricochet_family, write_ricochet_gait

    if swing.release > 0 or swing.flight is None:  # cmd_gait checked the plans already
        raise ConfigError(str(path), "--from-swing", "a ricochetal swing that starts hanging "
                          "by one hand, after a catch from flight", args.from_swing)
    res = find_ricochet_gait(cfg, swing, max_steps=args.max_steps, n_points=args.points,
                             dt=args.gait_dt or 0.0025, segment_s=args.segment,
                             progress=console)
    lam = reach = None
    if res.converged:
        console.phase("ricochetal gait: multipliers (jacfwd through the swing), reach margin")
        lam = ricochet_multipliers(res.problem, res.z)
        reach = ricochet_reach_margin(res.problem, res.z)
    command = _gait_command(args)
    families = []
    if res.converged and args.family is not None:
        gaps = np.linspace(*args.family[:2], int(args.family[2]))
        families.append(("gap", continue_ricochet(res.problem, res.z, gaps, what="gap",
                                                  max_steps=args.max_steps,
                                                  progress=console)))
    if res.converged and args.economy is not None:
        rows = continue_ricochet(res.problem, res.z, args.economy, what="loss",
                                 max_steps=args.max_steps, progress=console, margins=True)
        families.append(("loss", rows))
    write_ricochet_gait(out, cfg, res, source_swing=args.from_swing, command=command,
                        multipliers=lam, reach=reach)
    for what, rows in families:
        write_ricochet_family(out, rows, what=what, command=command)
        ok = [r for r in rows if r["converged"]]
        least = min((r["loss_fraction"] for r in ok), default=float("nan"))
        print(f"ricochetal gaits over the {what}: {len(ok)} of {len(rows)} converged, least "
              f"share lost at the catch {100 * least:.1f} %")
    figures = _verdict(out, "ricochetal gait", res)
    if figures is None:
        return 1
    print(f"ricochetal gait: converged in {res.steps} steps ({figures}); the catch removes "
          f"{100 * res.row['loss_fraction']:.1f} % of the kinetic energy")
    return 0


def _verdict(out, label: str, res) -> str | None:
    """Print gait.md and where the run went; the residual's figures of a converged solve,
    None (after saying so) of one that is not."""
    print((out / "gait.md").read_text())
    print(f"wrote {out}")
    r = res.residual
    figures = (f"catch miss {r['catch_miss_m']:.2e} m, state residual {r['state_norm']:.2e}, "
               f"segment gaps {r['segment_gap']:.2e}")
    if not res.converged:
        print(f"{label}: NOT converged after {res.steps} Levenberg-Marquardt steps ({figures}; "
              "all must be under 1e-10): no gait found")
        return None
    return figures


def _floats3(text: str) -> tuple[float, float, float]:
    import argparse

    try:
        lo, hi, n = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI,N (three numbers), got {text!r}"
                                         ) from None
    return lo, hi, n


def _shares(text: str) -> tuple[float, ...]:
    import argparse

    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}"
                                         ) from None


def _gait_command(args) -> str:
    """The ``jaxbrach gait`` command line that reproduces this run (every option spelled)."""
    import shlex

    cmd = ["jaxbrach", "gait", args.config, "--from-swing", str(args.from_swing), "--swings",
           str(args.swings), "--max-steps", str(args.max_steps), "--points", str(args.points),
           "--segment", f"{args.segment:g}"]
    cmd += [f"--{k.replace('_', '-')}={getattr(args, k):g}" for k in ("dt", "gait_dt")
            if getattr(args, k) is not None]
    cmd += ["--quick"] * args.quick
    if args.family is not None:
        cmd += ["--family", ",".join(f"{v:g}" for v in args.family)]
    if args.economy is not None:
        cmd += ["--economy", ",".join(f"{v:g}" for v in args.economy)]
    if args.feedback:
        cmd += ["--feedback", "--noise", f"{args.noise:g}", "--bar-error",
                f"{args.bar_error:g}"] + ["--no-tracking"] * args.no_tracking
    return shlex.join(cmd)


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
    br = sub.add_parser("brachiate", help="locomotion along a ladder of bars: swing after "
                        "swing, each caught and handed over (configs/ladders)")
    br.add_argument("config", help="ladder config (.toml) or a shipped name in configs/ladders,"
                    " e.g. nine_link_regular")
    br.add_argument("--quick", action="store_true", help="small search budgets (the config's "
                    "[quick] table)")
    br.add_argument("--resume", action="store_true", help="continue the traverse checkpointed "
                    "in the run directory")
    br.add_argument("--force-resume", action="store_true", help="--resume even though the "
                    "config or a file it names changed (the finished swings are replayed on "
                    "the config as it is; implies --resume)")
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
    ga.add_argument("--from-swing", type=int, help="start from this swing of the ladder's "
                    "own traverse (default: the ladder's [gait] from_swing, else 5)")
    ga.add_argument("--swings", type=int, default=20, help="open-loop swings to play "
                    "(default: %(default)s)")
    ga.add_argument("--max-steps", type=int, default=200, help="Levenberg-Marquardt steps")
    ga.add_argument("--points", type=int, help="control points per joint (default: the "
                    "ladder's [gait] points, else 12)")
    ga.add_argument("--segment", type=positive_float, help="multiple-shooting segment length "
                    "in s (default: the ladder's [gait] segment_s, else 0.1)")
    ga.add_argument("--quick", action="store_true", help="the traverse's quick budgets")
    ga.add_argument("--out", help="output directory (default: ./results/runs/gait_<name>)")
    ga.add_argument("--dt", type=float, metavar="S", help="RK4 step in s, instead of the "
                    "ladder's [solver] dt_s")
    ga.add_argument("--gait-dt", type=positive_float, metavar="S", help="RK4 step in s of the "
                    "gait's own open-loop swing (default: 0.0025; checked at half of it)")
    ga.add_argument("--feedback", action="store_true", help="close the loop around the gait, "
                    "two ways: a discrete LQR on the return map corrects the next swing's "
                    "control points from the state the last catch left, and a time-varying "
                    "LQR corrects the torque at every step along the swing; each played "
                    "--swings times with --noise and --bar-error, and its basin measured "
                    "(exit 1 if neither holds)")
    ga.add_argument("--no-tracking", action="store_true", help="with --feedback: only the "
                    "swing-to-swing LQR (skip the time-varying LQR along the swing)")
    ga.add_argument("--noise", type=float, default=0.1, metavar="RAD_S", help="with "
                    "--feedback: joint-velocity noise (standard deviation, rad/s) after every "
                    "catch (default: %(default)s)")
    ga.add_argument("--bar-error", type=float, default=0.02, metavar="M", help="with "
                    "--feedback: every bar misplaced by up to this much in x and y, m "
                    "(default: %(default)s)")
    ga.add_argument("--family", type=_floats3, metavar="LO,HI,N", help="also N gaits over "
                    "the gap from LO to HI m, by continuation from this one "
                    "(gait_family.md, .json, .png)")
    ga.add_argument("--economy", type=_shares, metavar="S1,S2,...", help="also the gaits "
                    "whose catch removes these shares (0-1) of the kinetic energy before it, "
                    "by continuation from this one, each with the reach margin it leaves "
                    "(economy.md, .json, .png)")
    ga.set_defaults(func=cmd_gait)
