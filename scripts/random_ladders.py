"""Benchmark: random ladders crossed by today's controllers -> results/ladders/random.md
(+ random.csv). N ladders of 10 bars per model (seeds S..S+N-1, the ranges of
``jaxbrach.tune._ladders.RANGES``) by ``jaxbrach ladder make``, each crossed by ``jaxbrach
brachiate`` in a fresh process (``tune.cross_ladder``); ladders already crossed in ``--work``
are read back unless ``--fresh``.

    python scripts/random_ladders.py [--model M] [--n 50] [--strategy S] [--jobs 1] [--fresh]
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from jaxbrach.cli import main as jaxbrach  # noqa: E402
from jaxbrach.io import atomic_write_text  # noqa: E402
from jaxbrach.tune._ladders import (  # noqa: E402
    BENCH_BARS,
    MODELS,
    RANGES,
    cross_ladder,
    random_ladders_report,
)

N_GOAL = 50  # ladders per model the goal is measured over


def make(model: str, seed: int, cfg: Path, strategy: str) -> None:
    (lo, hi), h = RANGES[model]
    rc = jaxbrach(["ladder", "make", "--model", model, "--gaps", f"{lo:g},{hi:g}",
                   "--heights", f"{h:g}", "--bars", str(BENCH_BARS), "--seed", str(seed),
                   "--strategy", strategy, "--out", str(cfg)])
    if rc:
        raise SystemExit(f"ladder make {model} seed {seed}: exit {rc}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", choices=MODELS, help="one model (default: both)")
    ap.add_argument("--n", default=str(N_GOAL), help="ladders per model, or per model as "
                    "MODEL=N,... (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="first seed (default: %(default)s)")
    ap.add_argument("--strategy", choices=("adaptive", "tailored"), default="adaptive",
                    help="every swing's control (ladder make --strategy; %(default)s)")
    ap.add_argument("--jobs", type=int, default=1, help="traverses at once (default: "
                    "%(default)s; each is mostly one core)")
    ap.add_argument("--fresh", action="store_true", help="rerun ladders already crossed "
                    "in --work")
    ap.add_argument("--work", type=Path, default=ROOT / "results" / "runs" / "random_ladders",
                    help="configs and run directories (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "ladders",
                    help="where random.md and random.csv go (default: %(default)s)")
    ap.add_argument("--note", default="", help="a paragraph for the report (e.g. why N is "
                    "smaller than the goal's)")
    a = ap.parse_args()
    models = [a.model] if a.model else list(MODELS[::-1])
    try:
        pairs = [x.split("=") for x in a.n.split(",")] if "=" in a.n else None
        n = {m: int(v) for m, v in pairs} if pairs else dict.fromkeys(models, int(a.n))
    except ValueError:
        ap.error(f"--n: expected N or MODEL=N,... got {a.n!r}")
    if set(n) != set(models) or min(n.values()) < 1 or a.jobs < 1 or a.seed < 0:
        ap.error(f"--n (one per model: {models}) and --jobs must be >= 1, --seed >= 0")
    jobs = [(m, s) for m in models for s in range(a.seed, a.seed + n[m])]
    for m, s in jobs:  # here, not in the pool: the command sets signal handlers
        if a.fresh or not (a.work / m / f"seed_{s}" / "result.json").exists():
            make(m, s, a.work / m / f"seed_{s}.toml", a.strategy)
    load0 = os.getloadavg()
    with ThreadPoolExecutor(a.jobs) as pool:
        results = list(pool.map(lambda j: cross_ladder(*j, a.work, fresh=a.fresh, root=ROOT,
                                                       log=print), jobs))
    shown = ["--note", "TEXT"] if a.note else []  # the text is the report's own paragraph
    argv = [x for x in sys.argv[1:] if x != a.note and not x.startswith("--note")]
    command = "python " + shlex.join(["scripts/random_ladders.py", *argv, *shown])
    md, table = random_ladders_report(results, a.work, command=command, n=n, seed=a.seed,
                                      n_goal=N_GOAL, jobs=a.jobs, load0=load0, note=a.note,
                                      log=print)
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "random.md", md)
    atomic_write_text(a.out / "random.csv", table)
    print(md)
    print(f"wrote {a.out / 'random.md'} and random.csv")
    bad = [r for r in results if r["rc"] not in (0, 1)]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
