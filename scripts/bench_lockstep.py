"""Greedy searches in lockstep against the same searches one after another.

Problem: configs/search/nine_link.toml (thesis §5.2-5.6, §8.3.2). Six independent greedy
searches, the first stage of each greedy run of ``jaxbrach compare`` (PHC SFD, FHC,
PFHC SFD, each from zero torque and from the tailored run's transferred points), each
for its first ``--decisions`` decisions (default one round of FHC's 96; a stage with
fewer columns stops at its round's end):

* reference ``alone, batched``: what ``compare`` did before: one search after another,
  each decision one call of 2K = 10 candidates (``mode="batched"``);
* ``alone, paired``: one search after another in the paired mode (calls of 2);
* ``lockstep, paired`` and ``lockstep, batched``: all six advanced together by
  ``_lockstep.run_lockstep``, one batched physics call per round.

Every variant uses the same physics engine (stage as data, buckets compiled before the
timing) and is checked to end every search at bit-identical control points with the same
accepted moves and rollout counts as the reference mode alone. Variants are interleaved
over ``--rounds`` rounds (order rotated); ratios are reference wall / variant wall per
round, min and median; cpu/wall (process CPU time / wall) of every variant is printed
beside it and a ratio whose reference got less than 0.9 of a core is marked invalid.

Usage: python scripts/bench_lockstep.py [--rounds 3] [--decisions 96]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxbrach.io import (  # noqa: E402
    Timed,
    got_cores,
    machine_lines,
    md_table,
    rotated,
    written,
)
from jaxbrach.search import tailored_points  # noqa: E402
from jaxbrach.search._greedy import GreedySettings, greedy_steps  # noqa: E402
from jaxbrach.search._lockstep import StageRows, physics_engine, run_lockstep, tagged  # noqa: E402
from jaxbrach.search._problem import load_problem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "search" / "nine_link.toml"
TAILORED = ROOT / "configs" / "experiments" / "tailored_nine_link.toml"
REFERENCE = "alone, batched"
VARIANTS = (("alone, batched", False, "batched"), ("alone, paired", False, "paired"),
            ("lockstep, batched", True, "batched"), ("lockstep, paired", True, "paired"))


def stopper(n):
    made = [0]

    def should_stop():
        made[0] += 1
        return made[0] >= n
    return should_stop


def searches(jobs, mode, decisions):
    return {label: tagged(rows, greedy_steps(x0, s, mode=mode,
                                             should_stop=stopper(decisions)))
            for label, (rows, x0, s) in jobs.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--decisions", type=int, default=96)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "lockstep.md"))
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    t_all = time.perf_counter()
    probs = {s: load_problem(CONFIG, s) for s in ("phc", "fhc", "pfhc")}
    x_tail, _ = tailored_points(probs["fhc"], TAILORED)
    jobs = {}
    for s, p in probs.items():
        st = p.stages[0]
        kw = p.greedy_kwargs(st)
        kw["max_rounds"] = 1
        for start, x0 in (("zeros", p.initial_points()), ("tailored", x_tail)):
            jobs[f"{s} {st.name} from {start}"] = (StageRows(p, st), x0, GreedySettings(**kw))
    engine = physics_engine(probs["fhc"])
    assert all(rows.engine is engine for rows, _, _ in jobs.values())
    # compile every bucket first (one warm-up run of each variant); in lockstep also the
    # first k searches for every k, whose calls are narrower: the timed rounds reach them
    # as searches end
    t = time.perf_counter()
    labels = list(jobs)
    for _, lock, mode in VARIANTS:
        if lock:
            for k in range(1, len(labels) + 1):
                run_lockstep(searches({lab: jobs[lab] for lab in labels[:k]}, mode, 3))
        else:
            for label in jobs:
                run_lockstep(searches({label: jobs[label]}, mode, 3))
    compile_s = time.perf_counter() - t
    warm = sorted(engine.compiled)
    print(f"warm-up (compiles buckets {warm}): {compile_s:.1f} s", flush=True)

    walls = {v[0]: [] for v in VARIANTS}
    cpus = {v[0]: [] for v in VARIANTS}
    calls = {}
    finals = {}
    for r in range(args.rounds):
        for name, lock, mode in rotated(VARIANTS, r):
            k0 = engine.calls
            with Timed() as t:
                if lock:
                    out = run_lockstep(searches(jobs, mode, args.decisions))
                else:
                    out = {}
                    for label in jobs:
                        out.update(run_lockstep(searches({label: jobs[label]}, mode,
                                                         args.decisions)))
            walls[name].append(t.wall_s)
            cpus[name].append(t.cpu_wall)
            calls[name] = engine.calls - k0
            finals[name] = out
        print(f"round {r + 1}/{args.rounds}: " + ", ".join(
            f"{n} {walls[n][-1]:.2f} s" for n, _, _ in VARIANTS), flush=True)
    # identical decisions: every variant against the same mode alone
    for name, _lock, mode in VARIANTS:
        ref = finals[f"alone, {mode}"]
        for label, st in finals[name].items():
            assert np.array_equal(st.points, ref[label].points), (name, label)
            assert st.accepted == ref[label].accepted, (name, label)
            assert (st.rollouts, st.rollouts_needed) == (ref[label].rollouts,
                                                         ref[label].rollouts_needed)
        for label, st in finals[name].items():  # and across modes
            assert np.array_equal(st.points, finals[REFERENCE][label].points)
    load1 = os.getloadavg()

    ref_w, ref_cpu = walls[REFERENCE], statistics.median(cpus[REFERENCE])
    ok = got_cores(ref_cpu, 1, 0.9)
    lines = []
    for name, _, _ in VARIANTS:
        ratios = [a / b for a, b in zip(ref_w, walls[name], strict=True)]
        ev = sum(st.rollouts for st in finals[name].values())
        valid = "" if ok else " (invalid: the reference got < 0.9 of a core)"
        lines.append([name, calls[name], ev, f"{min(walls[name]):.2f}",
                      f"{statistics.median(walls[name]):.2f}",
                      f"{statistics.median(cpus[name]):.2f}", f"{min(ratios):.2f}x",
                      f"{statistics.median(ratios):.2f}x{valid}"])
    table = md_table(["variant", "calls", "rollouts evaluated", "min s", "median s",
                      "cpu/wall (median)", "speed-up vs reference, min", "median"], lines)
    needed = sum(st.rollouts_needed for st in finals[REFERENCE].values())
    decisions = sum(st.decisions for st in finals[REFERENCE].values())
    warn = ("" if ok else " — below 0.9: the machine was loaded, the ratios are "
            "invalid; re-run on a quiet machine")
    extra = sorted(set(engine.compiled) - set(warm))
    late = (f"; **buckets {extra} compiled during the timed rounds** (their rounds include "
            "a compilation)") if extra else ""
    md = f"""# Greedy searches in lockstep (9-link)

Generated by `python scripts/bench_lockstep.py` — do not edit. Problem
`configs/search/nine_link.toml`, float64; six searches (the first stage of each greedy
run of `compare`: PHC SFD, FHC, PFHC SFD from zeros and from the tailored transfer), each
for at most {args.decisions} decisions of its first round ({decisions} decisions in all,
{needed} rollouts needed by the sequential rule). Reference `{REFERENCE}` (what compare
did before). Script-checked: every variant ends every search at bit-identical points with
the same accepted moves and rollout counts as its mode alone, and at the same points as the
reference. {args.rounds} interleaved rounds, buckets {warm} compiled
before timing ({compile_s:.0f} s warm-up){late}.

{chr(10).join(machine_lines(load0, load1))}
- whole benchmark {time.perf_counter() - t_all:.0f} s
- reference cpu/wall {ref_cpu:.2f}{warn}

{table}
"""
    print(written(args.out, md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
