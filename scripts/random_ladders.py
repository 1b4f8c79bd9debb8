"""Benchmark: random ladders crossed by today's controllers -> results/ladders/random.md
(+ random.csv).

For each model, N ladders of 10 bars (seeds S .. S+N-1) are made by ``jaxbrach ladder make``
with the ranges of :data:`jaxbrach.tune._ladders.RANGES` (9-link gaps 0.85-1.25 m, heights
±0.12 m; 3-link gaps 1.00-1.35 m, heights ±0.10 m) and each is crossed by
``python -m jaxbrach brachiate <config> --no-animation`` in a fresh process at the shipped
regular ladder's step. The report gives per model the fraction crossed against the goal
(:data:`~jaxbrach.tune._ladders.GOAL`), swings caught per ladder, and where and why the
misses happened (each traverse's summary.json).

The configs and run directories go under ``--work`` (default
``results/runs/random_ladders``); a ladder whose ``result.json`` is there is not run again
unless ``--fresh``, so an interrupted benchmark continues where it stopped.

Usage::

    python scripts/random_ladders.py [--model M] [--n 50] [--seed 0] [--jobs 1] [--fresh]
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import shlex
import shutil
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from jaxbrach.cli import main as jaxbrach  # noqa: E402
from jaxbrach.io import atomic_write_text, machine_lines, time_child, write_json  # noqa: E402
from jaxbrach.tune._ladders import (  # noqa: E402
    BENCH_BARS,
    MODELS,
    RANGES,
    crossing_report,
    ladder_row,
)

N_GOAL = 50  # ladders per model the goal is measured over


def make(model: str, seed: int, cfg: Path) -> None:
    (lo, hi), h = RANGES[model]
    rc = jaxbrach(["ladder", "make", "--model", model, "--gaps", f"{lo:g},{hi:g}",
                   "--heights", f"{h:g}", "--bars", str(BENCH_BARS), "--seed", str(seed),
                   "--out", str(cfg)])
    if rc:
        raise SystemExit(f"ladder make {model} seed {seed}: exit {rc}")


def cross(model: str, seed: int, work: Path, fresh: bool) -> dict:
    """Cross one ladder (or read the result a previous run left)."""
    cfg = work / model / f"seed_{seed}.toml"
    run = work / model / f"seed_{seed}"
    res = run / "result.json"
    if res.exists() and not fresh:
        return {**json.loads(res.read_text()), "earlier": True}
    if run.exists():
        shutil.rmtree(run)  # an interrupted or stale run: from the start
    cmd = [sys.executable, "-m", "jaxbrach", "brachiate", str(cfg), "--no-animation",
           "--out", str(run)]
    t = time_child(cmd, cwd=ROOT)
    s = run / "summary.json"
    out = {"model": model, "seed": seed, "rc": t.returncode, "wall_s": t.wall_s,
           "cpu_wall": t.cpu_wall, "summary": json.loads(s.read_text()) if s.exists()
           else None, "stderr": t.stderr[-2000:] if t.returncode not in (0, 1) else ""}
    (run / "checkpoint.json").unlink(missing_ok=True)
    write_json(res, out)
    caught = (out["summary"] or {}).get("swings_caught", "-")
    print(f"{model} seed {seed}: rc {t.returncode}, {caught} swings caught, "
          f"{t.wall_s:.0f} s", flush=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", choices=MODELS, help="one model (default: both)")
    ap.add_argument("--n", type=int, default=N_GOAL, help="ladders per model "
                    "(default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="first seed (default: %(default)s)")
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
    if a.n < 1 or a.jobs < 1 or a.seed < 0:
        ap.error("--n and --jobs must be >= 1, --seed >= 0")
    models = [a.model] if a.model else list(MODELS[::-1])
    jobs = [(m, s) for m in models for s in range(a.seed, a.seed + a.n)]
    for m, s in jobs:  # here, not in the pool: the command sets signal handlers
        if a.fresh or not (a.work / m / f"seed_{s}" / "result.json").exists():
            make(m, s, a.work / m / f"seed_{s}.toml")
    load0 = os.getloadavg()
    with ThreadPoolExecutor(a.jobs) as pool:
        results = list(pool.map(lambda j: cross(*j, a.work, a.fresh), jobs))
    import tomllib

    import numpy as np

    rows, bars = [], {}
    for r in results:
        with open(a.work / r["model"] / f"seed_{r['seed']}.toml", "rb") as fh:
            b = np.asarray(tomllib.load(fh)["ladder"]["bars"])
        bars[(r["model"], r["seed"])] = b
        rows.append(ladder_row(r["model"], r["seed"], b, r["summary"], r["wall_s"]))
        if r.get("stderr"):
            print(f"{r['model']} seed {r['seed']}: exit {r['rc']}\n{r['stderr']}")
    shown = ["--note", "TEXT"] if a.note else []  # the text is the report's own paragraph
    argv = [x for x in sys.argv[1:] if x != a.note and not x.startswith("--note")]
    command = "python " + shlex.join(["scripts/random_ladders.py", *argv, *shown])
    note = a.note
    if a.n < N_GOAL:
        note = (f"**A smaller sample: {a.n} ladders per model (seeds {a.seed}-"
                f"{a.seed + a.n - 1}), not the {N_GOAL} the goal is measured over**; a goal "
                f"is marked met only over {N_GOAL}. " + note).strip()
    walls = [r["wall_s"] for r in results]
    machine = [*machine_lines(load0, os.getloadavg()),
               f"- traverses: {len(results)} ({sum(bool(r.get('earlier')) for r in results)}"
               " of them run by an earlier, interrupted or smaller invocation, read from "
               f"--work; the load above is this one's), {a.jobs} at a time, wall per traverse "
               f"{min(walls):.0f}-{max(walls):.0f} s (compile included, compilation cache "
               f"on), {sum(walls) / 60:.1f} min in all"]
    a.out.mkdir(parents=True, exist_ok=True)
    md = crossing_report(rows, bars, command=command, n_goal=N_GOAL, machine=machine,
                         note=note)
    atomic_write_text(a.out / "random.md", md)
    buf = io.StringIO()
    fields = [*rows[0], "gaps_m", "heights_m"]
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in rows:
        b = bars[(r["model"], r["seed"])]
        w.writerow({**r, "gaps_m": " ".join(f"{g:.4f}" for g in np.diff(b[:, 0])),
                    "heights_m": " ".join(f"{y:+.4f}" for y in b[1:, 1])})
    atomic_write_text(a.out / "random.csv", buf.getvalue())
    print(md)
    print(f"wrote {a.out / 'random.md'} and random.csv")
    bad = [r for r in results if r["rc"] not in (0, 1)]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
