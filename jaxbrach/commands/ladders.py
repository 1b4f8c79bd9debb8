"""Ladders to cross: ``jaxbrach ladder make`` writes a random one (the library is
:mod:`jaxbrach.tune._ladders`)."""

from __future__ import annotations

import math
import shlex
import sys
import textwrap
from pathlib import Path

MODELS = ("three_link", "nine_link")
MAX_GAP = 10.0    # m, the widest gap a random ladder may ask for
MAX_HEIGHT = 5.0  # m


def _error(field: str, expected: str, got=None):
    from .._errors import ConfigError

    return ConfigError("command line", field, expected, got)


def _gaps(text: str) -> tuple[float, float]:
    """``--gaps LO,HI`` checked: 0.05 <= LO <= HI <= MAX_GAP m."""
    expected = f"LO,HI: two gaps in m with 0.05 <= LO <= HI <= {MAX_GAP:g}, e.g. 0.85,1.25"
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise _error("--gaps", expected, text) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.05 <= lo <= hi <= MAX_GAP):
        raise _error("--gaps", expected, text)
    return lo, hi


def cmd_ladder_make(args) -> int:
    if args.model not in MODELS:
        raise _error("--model", f"one of {list(MODELS)}", args.model)
    lo, hi = _gaps(args.gaps)
    if not (math.isfinite(args.heights) and 0 <= args.heights <= MAX_HEIGHT):
        raise _error("--heights", f"a height half-range in [0, {MAX_HEIGHT:g}] m",
                     args.heights)
    from ..ladder import MAX_BARS

    if not 2 <= args.bars <= MAX_BARS:
        raise _error("--bars", f"2..{MAX_BARS} bars", args.bars)
    if args.seed < 0:
        raise _error("--seed", "an integer >= 0", args.seed)
    out = Path(args.out) if args.out else None
    if out is not None:
        from ..io import check_output_dir

        if out.is_dir():
            raise _error("--out", "a file to write (not a folder)", str(out))
        check_output_dir(out.parent, "--out")
    from ..tune import random_bars, random_ladder_toml

    bars = random_bars(args.bars, (lo, hi), args.heights, args.seed)
    cmd = ["jaxbrach", "ladder", "make", "--model", args.model, "--gaps", args.gaps,
           "--heights", f"{args.heights:g}", "--bars", str(args.bars), "--seed",
           str(args.seed), "--strategy", args.strategy] + (["--out", str(out)] if out else [])
    header = (f"Written by `{shlex.join(cmd)}`: {args.bars} bars, bar 0 at the origin, gaps "
              f"(bar to bar in x) uniform in [{lo:g}, {hi:g}] m, later bars' heights uniform "
              f"in [-{args.heights:g}, {args.heights:g}] m relative to bar 0 "
              f"(numpy default_rng({args.seed}): gaps first, then heights).")
    text = random_ladder_toml(args.model, bars, header=textwrap.fill(header, 90),
                              out_dir=out.parent if out else None, strategy=args.strategy)
    if out is None:
        sys.stdout.write(text)
        return 0
    from ..io import atomic_write_text

    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, text)
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    """Add this module's sub-commands to ``sub`` (argparse sub-parsers)."""
    la = sub.add_parser("ladder", help="ladders to cross: make a random one (brachiate "
                        "crosses it)")
    lsub = la.add_subparsers(dest="ladder_command", required=True, metavar="{make}")
    mk = lsub.add_parser(
        "make", help="write a random ladder config", description="Write a random ladder "
        "config: bar 0 at the origin, each gap (the x distance from one bar to the next) "
        "uniform in [LO, HI] m, each later bar's height uniform in [-H, H] m relative to "
        "bar 0, from numpy's default_rng(S) (the same seed, the same ladder). Start, "
        "solver and per-swing plans are those of configs/ladders/<model>_regular.toml "
        "(its strategy replaced by --strategy), so `jaxbrach brachiate FILE` crosses it as "
        "it is.")
    mk.add_argument("--model", required=True, metavar="{" + ",".join(MODELS) + "}",
                    help="the model (its shipped regular ladder gives start and plans)")
    mk.add_argument("--gaps", required=True, metavar="LO,HI",
                    help="range of the gaps, m, e.g. 0.85,1.25")
    mk.add_argument("--heights", required=True, type=float, metavar="H",
                    help="bars after the first at heights in [-H, H] m relative to it")
    mk.add_argument("--bars", type=int, default=10, metavar="N",
                    help="number of bars (default: %(default)s; N - 1 swings)")
    mk.add_argument("--seed", type=int, default=0, metavar="S",
                    help="random seed (default: %(default)s)")
    mk.add_argument("--strategy", choices=("adaptive", "tailored", "ricochetal"),
                    default="adaptive",
                    help="every swing's control: the regular ladder's tailored controller "
                    "re-tuned per swing for its bar (adaptive, default), as it is, or "
                    "re-tuned to let go and fly to a bar beyond reach (ricochetal)")
    mk.add_argument("--out", metavar="FILE", help="config to write (its file paths "
                    "relative to it); default: print it, with absolute paths")
    mk.set_defaults(func=cmd_ladder_make)
