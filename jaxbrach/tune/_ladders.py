"""Ladders: the bars of the shipped ones, random ones, and how a set of them was crossed.

Each model's regular ladder spaces ten bars at its calibrated bar spacing (the target bar
of its shipped free swing, thesis §8.1), all at the holding bar's height. The irregular
9-link ladder draws each gap within ±20 % of that spacing and each bar's height within
±0.1 m (bar 0 at the origin) from a seeded generator, :func:`random_bars`.

A random ladder (:func:`random_bars`, :func:`random_ladder_toml`; ``jaxbrach ladder make``)
puts bar 0 at the origin; each gap, the horizontal distance from one bar to the next, is
uniform in ``[lo, hi]`` m and each later bar's height (its y, relative to bar 0) uniform in
``[-h, h]`` m, all drawn from ``numpy.random.default_rng(seed)``: the gaps first, then the
heights. Its start, solver and per-swing plans are those of the model's shipped regular
ladder, so ``jaxbrach brachiate`` runs it as it is. :func:`crossing_report` summarises the
traverses of many such ladders (``scripts/random_ladders.py``).
"""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import numpy as np

#: m, the bar spacings of the calibrated models: the target-bar x of
#: configs/experiments/free_swing_{nine_link,three_link}.toml
S9, S3 = 1.045512, 1.167722
#: the irregular ladder's generator seed (``numpy.random.default_rng``)
SEED = 2026
#: the models a random ladder can be made for (each has a shipped ``<model>_regular``)
MODELS = ("three_link", "nine_link")
#: the random-ladder benchmark's ranges per model: (gap lo, gap hi) m, height half-range m
RANGES = {"nine_link": ((0.85, 1.25), 0.12), "three_link": ((1.00, 1.35), 0.10)}
#: bars of a benchmark ladder
BENCH_BARS = 10
#: the [plan] of an adaptive random ladder per model (``ladder make --strategy adaptive``)
#: beside the regular ladder's: the 3-link's swing window leaves room for a second pumping
#: swing when one is not enough (its swing period is about 2 s; a caught swing ends at its
#: catch); the 9-link's search is smaller and ranks without the lookahead, for time (its
#: rollouts are 3,200 steps of a 9-link tree: one candidate costs ~10x a 3-link's)
ADAPTIVE_PLAN = {"three_link": {"duration_s": 4.0},
                 "nine_link": {"adapt_batch": 32, "adapt_rounds": 2,
                               "adapt_lookahead": False}}
#: [plan] keys of a ricochetal ladder (issue 28: let go, fly, catch; _ricochet)
RICOCHETAL_PLAN = {"nine_link": {"adapt_batch": 64, "adapt_rounds": 6, "adapt_max_rounds": 16,
                                 "let_go_s": [0.6, 1.7], "flight_max_s": 0.7},
                   "three_link": {"adapt_batch": 64, "adapt_rounds": 6, "adapt_max_rounds": 16,
                                  "let_go_s": [0.6, 3.0], "flight_max_s": 0.8}}
_PLAN_FOR = {"adaptive": ADAPTIVE_PLAN, "ricochetal": RICOCHETAL_PLAN}
#: fraction of random ladders a model's controllers should cross
GOAL = 0.95
#: the fields of a ladder config naming another file, relative to the config
_PATH_KEYS = ("start", "search", "controller")


def random_bars(n_bars: int, gaps: tuple[float, float], height: float,
                seed: int) -> np.ndarray:
    """``(n_bars, 2)`` bars in m (module docstring): bar 0 at the origin, gaps uniform in
    ``gaps = (lo, hi)``, later bars' heights uniform in ``[-height, height]``."""
    rng = np.random.default_rng(seed)
    dx = rng.uniform(gaps[0], gaps[1], n_bars - 1)
    ys = rng.uniform(-height, height, n_bars - 1)
    return np.stack([np.concatenate([[0.0], np.cumsum(dx)]),
                     np.concatenate([[0.0], ys])], axis=1)


def ladders() -> dict[str, np.ndarray]:
    """Every shipped ladder's bars, ``(n_bars, 2)`` in m, by config name."""
    irr = random_bars(10, (0.8 * S9, 1.2 * S9), 0.1, SEED)
    return {"nine_link_regular": np.stack([S9 * np.arange(10), np.zeros(10)], axis=1),
            "nine_link_irregular": irr,
            "three_link_regular": np.stack([S3 * np.arange(10), np.zeros(10)], axis=1)}


def bars_block(name: str, bars: np.ndarray) -> str:
    """The ``bars = [...]`` block of a ladder config, headed by its name."""
    return f"# {name}\nbars = [\n" + "".join(f"    [{x:.6f}, {y:.6f}],\n"
                                             for x, y in bars) + "]"


def same_bars(shipped, bars: np.ndarray) -> bool:
    """Whether a config's ``bars`` are these (to the six decimals written)."""
    shipped = np.asarray(shipped)
    return shipped.shape == bars.shape and bool(np.allclose(shipped, bars, atol=5e-7))


def _rebase(ref: str, src: Path, out_dir: Path | None) -> str:
    """A path field of config ``src`` as seen from ``out_dir`` (absolute if None)."""
    p = (src.parent / ref).resolve() if not Path(ref).is_absolute() else Path(ref)
    if out_dir is None:
        return str(p)
    return Path(os.path.relpath(p, out_dir.resolve())).as_posix()


def random_ladder_toml(model: str, bars: np.ndarray, *, header: str = "",
                       out_dir: str | Path | None = None, strategy: str | None = None) -> str:
    """A ladder config with these ``bars`` and everything else (start, solver, plans,
    quick budgets) from ``configs/ladders/<model>_regular.toml``, its ``[plan]`` strategy
    replaced by ``strategy`` if given; the files it names are relative to ``out_dir``
    (where the config will be written), absolute without it."""
    from .._configs import shipped_dir
    from ..io import to_toml

    src = shipped_dir("ladders") / f"{model}_regular.toml"
    with open(src, "rb") as fh:
        data = tomllib.load(fh)
    out_dir = Path(out_dir) if out_dir is not None else None
    tables = [data["ladder"], data.get("plan", {}), *data.get("swing", [])]
    for t in tables:
        for key in _PATH_KEYS:
            if key in t:
                t[key] = _rebase(t[key], src, out_dir)
    if strategy is not None:
        data.setdefault("plan", {})["strategy"] = strategy
    if strategy in _PLAN_FOR:
        data["plan"].update(_PLAN_FOR[strategy][model])
    gaps = np.diff(bars[:, 0])
    lad = data["ladder"]
    lad["description"] = (f"{model}, {len(bars)} random bars: gaps {gaps.min():.3f}-"
                          f"{gaps.max():.3f} m, heights {bars[1:, 1].min():+.3f} to "
                          f"{bars[1:, 1].max():+.3f} m (start and plans of {src.stem})")
    lad["bars"] = [[round(float(x), 6), round(float(y), 6)] for x, y in bars]
    data = {"ladder": lad, **{k: v for k, v in data.items() if k != "ladder"}}
    import textwrap

    changed = ({"strategy": strategy} if strategy else {}) | (
        _PLAN_FOR[strategy][model] if strategy in _PLAN_FOR else {})
    lines = [*header.splitlines(),
             *textwrap.wrap(f"Start, [solver], [plan] and [quick] as configs/ladders/"
                            f"{src.name}" + "".join(", " + to_toml({k: v}).strip()
                                                    for k, v in changed.items()) + ".", 90),
             "Gaps: " + ", ".join(f"{g:.3f}" for g in gaps) + " m."]
    text = to_toml(data, header="\n".join(lines))
    block = bars_block("", bars).split("\n", 1)[1]
    return re.sub(r"^bars = .*$", lambda _: block, text, count=1, flags=re.M)


# --------------------------------------------------------------------------- crossing them

_OFFSET = re.compile(r"([\d.]+) m (short of|beyond) the bar, ([\d.]+) m (below|above)")


def miss_offset(why: str) -> tuple[float, float] | None:
    """The palm's (dx, dy) from the missed bar at its closest approach, m (negative: short
    of it, below it), read from a traverse's failure reason; None if it has none."""
    m = _OFFSET.search(why or "")
    if not m:
        return None
    dx = float(m[1]) * (-1 if m[2] == "short of" else 1)
    dy = float(m[3]) * (-1 if m[4] == "below" else 1)
    return dx, dy


def miss_kind(why: str) -> str:
    """One word for why a swing missed: ``short``, ``beyond``, ``below``, ``above`` (the
    larger of the palm's offsets at its closest approach), ``non-finite`` or ``other``."""
    if "non-finite" in (why or ""):
        return "non-finite"
    off = miss_offset(why)
    if off is None:
        return "other"
    dx, dy = off
    if abs(dx) >= abs(dy):
        return "short" if dx < 0 else "beyond"
    return "below" if dy < 0 else "above"


def ladder_row(model: str, seed: int, bars: np.ndarray, summary: dict | None,
               wall_s: float = float("nan"), strategy: str = "") -> dict:
    """One random ladder's line of the crossing table, from its traverse's summary.json
    (None: the run left none)."""
    s = summary or {}
    k = s.get("failed_swing")
    row = {"model": model, "seed": seed, "strategy": strategy, "bars": len(bars),
           "swings": len(bars) - 1, "caught": s.get("swings_caught", 0),
           "crossed": bool(s.get("completed", False)), "failed_swing": k or "",
           "gap_m": "", "step_m": "", "closest_m": "", "miss": "", "why": s.get("why", ""),
           "wall_s": round(float(wall_s), 1)}
    acc = s.get("integration") or {}
    row["residual"] = acc.get("relative_to_peak_kinetic", "")
    row["residual_ok"] = bool(acc.get("within_tolerance", False))
    row["residual_swing"] = acc.get("worst_swing", "")
    row["tolerance"] = acc.get("tolerance", "")
    if summary is None:
        row["miss"], row["why"] = "no-run", "the traverse left no summary.json"
    elif k:
        d = bars[k] - bars[k - 1]
        row["gap_m"], row["step_m"] = round(float(d[0]), 4), round(float(d[1]), 4)
        sw = next((x for x in s.get("swings", []) if x.get("swing") == k), {})
        if "closest_m" in sw:
            row["closest_m"] = round(float(sw["closest_m"]), 4)
        row["miss"] = miss_kind(row["why"])
    return row


def _residual_cell(r: dict) -> str:
    if r.get("residual", "") == "":
        return "-"
    flag = "" if r.get("residual_ok") else f" **> {r['tolerance']:g}**"
    return f"{r['residual']:.2g} ({r['residual_swing']}){flag}"


def _pct(a: int, n: int) -> str:
    return f"{100 * a / n:.0f} %" if n else "-"


def crossing_report(rows: list[dict], bars: dict, *, command: str, n_goal: int,
                    machine: list[str] = (), note: str = "") -> str:
    """``results/ladders/random.md``: per model the fraction of ladders crossed against
    :data:`GOAL`, swings caught per ladder, and where and why the misses happened.
    ``rows``: :func:`ladder_row` s; ``bars``: each row's bars by ``(model, seed)``;
    ``n_goal``: the number of ladders per model the goal is to be measured over."""
    from ..io import md_table

    lines = ["# Ladders: random ladders crossed by today's controllers", "",
             f"Generated by `{command}` — do not edit. Each ladder is made by "
             "`jaxbrach ladder make --model M --gaps LO,HI --heights H --bars 10 --seed S "
             "--strategy X` (gaps, the horizontal bar-to-bar distances, uniform in [LO, HI] "
             "m; every bar after the first at a height uniform in [-H, H] m relative to it) "
             "and crossed by `jaxbrach brachiate` in a fresh process at the shipped regular "
             "ladder's step, start and plans (tailored control with the hold-arm phase, "
             "thesis §4.3.2, §8.2.3), with the strategy the table names: `tailored` plays "
             "the controller tuned for the regular ladder as it is; `adaptive` re-tunes it "
             "before every swing for that swing's start and bar (release, downswing pump, "
             "alert angle and hold posture chosen by a batched cross-entropy search over "
             "whole rollouts at the same step, `jaxbrach.ladder._adapt`); the swing played "
             "is the ordinary one, its grasp located between samples. A crossing counts "
             "toward the goal only when every swing's work-energy residual (the energy the "
             "integrator gains or loses against the work done, relative to peak E_k, "
             "`jaxbrach.experiments._accuracy`) is within its tolerance: a traverse the "
             "step does not resolve is not a result.", ""]
    if note:
        lines += [note, ""]
    models = [m for m in MODELS[::-1] if any(r["model"] == m for r in rows)]
    summary = []
    for m in models:
        rs = [r for r in rows if r["model"] == m]
        n, crossed = len(rs), sum(r["crossed"] for r in rs)
        ok = sum(r["crossed"] and r.get("residual_ok", False) for r in rs)
        (lo, hi), h = RANGES[m]
        caught = [r["caught"] for r in rs]
        met = "met" if n >= n_goal and ok / n >= GOAL else (
            "not met" if ok / n < GOAL else f"not measured (N = {n} < {n_goal})")
        strat = ", ".join(sorted({r.get("strategy") or "?" for r in rs}))
        summary.append([m, strat, f"{lo:.2f}-{hi:.2f}", f"±{h:.2f}", n,
                        f"{crossed} ({_pct(crossed, n)})", f"{ok} ({_pct(ok, n)})",
                        f"{np.mean(caught):.1f} of {rs[0]['swings']}", min(caught),
                        f"≥ {100 * GOAL:.0f} %: {met}"])
    lines += ["## Crossing rate", "",
              md_table(["model", "strategy", "gaps m", "heights m", "ladders", "crossed",
                        "crossed within the integration tolerance",
                        "swings caught, mean", "fewest", "goal"], summary), ""]
    for m in models:
        rs = [r for r in rows if r["model"] == m]
        miss = [r for r in rs if not r["crossed"]]
        lines += [f"## {m}", ""]
        if miss:
            kinds = {}
            for r in miss:
                kinds[r["miss"]] = kinds.get(r["miss"], 0) + 1
            at = {}
            for r in miss:
                at[r["failed_swing"]] = at.get(r["failed_swing"], 0) + 1
            lines += ["Misses by kind (the palm's larger offset from the bar at its closest "
                      "approach): " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items()))
                      + "; by swing: " + ", ".join(f"swing {k}: {v}" for k, v in
                                                  sorted(at.items(), key=lambda x: str(x[0])))
                      + "."]
            caught_gaps, caught_steps = [], []
            for r in rs:
                b = bars[(m, r["seed"])]
                n_ok = r["caught"]
                caught_gaps += list(np.diff(b[:, 0])[:n_ok])
                caught_steps += list(np.diff(b[:, 1])[:n_ok])
            mg = [r["gap_m"] for r in miss if r["gap_m"] != ""]
            ms = [r["step_m"] for r in miss if r["step_m"] != ""]
            if caught_gaps and mg:
                lines += ["", f"Swings caught had gaps {min(caught_gaps):.3f}-"
                          f"{max(caught_gaps):.3f} m and height changes "
                          f"{min(caught_steps):+.3f} to {max(caught_steps):+.3f} m; the "
                          f"missed swings' gaps {min(mg):.3f}-{max(mg):.3f} m, height "
                          f"changes {min(ms):+.3f} to {max(ms):+.3f} m."]
            lines.append("")
        table = [[r["seed"], f"{r['caught']} of {r['swings']}", "yes" if r["crossed"] else
                  "no", r["failed_swing"] or "-", f"{r['gap_m']:.3f}" if r["gap_m"] != "" else "-",
                  f"{r['step_m']:+.3f}" if r["step_m"] != "" else "-",
                  f"{r['closest_m']:.3f}" if r["closest_m"] != "" else "-", r["miss"] or "-",
                  _residual_cell(r), f"{r['wall_s']:.0f}", r["why"] or "-"] for r in rs]
        lines += [md_table(["seed", "swings caught", "crossed", "missed swing",
                            "its gap m", "its height change m", "closest approach m",
                            "miss", "worst work-energy residual (swing)", "wall s",
                            "why (summary.json)"], table), ""]
    if machine:
        lines += ["## Machine", "", *machine, ""]
    return "\n".join(lines)


def cross_ladder(model: str, seed: int, work: Path, *, fresh: bool = False,
                 root: Path | None = None, log=None) -> dict:
    """Cross the random ladder ``work/<model>/seed_<seed>.toml`` with ``jaxbrach brachiate
    --no-animation`` in a fresh process (or read the ``result.json`` a previous run left
    there, unless ``fresh``): exit code, wall time, cpu/wall and the traverse's summary."""
    import json
    import shutil
    import sys

    from ..io import time_child, write_json

    run = work / model / f"seed_{seed}"
    res = run / "result.json"
    if res.exists() and not fresh:
        return {**json.loads(res.read_text()), "earlier": True}
    if run.exists():
        shutil.rmtree(run)  # an interrupted or stale run: from the start
    cmd = [sys.executable, "-m", "jaxbrach", "brachiate", str(work / model / f"seed_{seed}.toml"),
           "--no-animation", "--out", str(run)]
    t = time_child(cmd, cwd=root)
    s = run / "summary.json"
    out = {"model": model, "seed": seed, "rc": t.returncode, "wall_s": t.wall_s,
           "cpu_wall": t.cpu_wall, "summary": json.loads(s.read_text()) if s.exists()
           else None, "stderr": t.stderr[-2000:] if t.returncode not in (0, 1) else ""}
    (run / "checkpoint.json").unlink(missing_ok=True)
    write_json(res, out)
    if log is not None:
        log(f"{model} seed {seed}: rc {t.returncode}, "
            f"{(out['summary'] or {}).get('swings_caught', '-')} swings caught, "
            f"{t.wall_s:.0f} s")
    return out


def crossing_csv(rows: list[dict], bars: dict) -> str:
    """``random.csv``: every row of :func:`ladder_row` with its ladder's gaps and heights."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=[*rows[0], "gaps_m", "heights_m"], lineterminator="\n")
    w.writeheader()
    for r in rows:
        b = bars[(r["model"], r["seed"])]
        w.writerow({**r, "gaps_m": " ".join(f"{g:.4f}" for g in np.diff(b[:, 0])),
                    "heights_m": " ".join(f"{y:+.4f}" for y in b[1:, 1])})
    return buf.getvalue()


def random_ladders_report(results: list[dict], work: Path, *, command: str, n, seed: int,
                          n_goal: int, jobs: int, load0, note: str = "", log=None
                          ) -> tuple[str, str]:
    """``random.md`` and ``random.csv`` from :func:`cross_ladder`'s ``results`` (the ladders'
    configs read from ``work``); ``n`` ladders per model (an int, or a dict by model): a
    sample smaller than ``n_goal`` says so."""
    import os

    from ..io import machine_lines

    rows, bars = [], {}
    for r in results:
        with open(work / r["model"] / f"seed_{r['seed']}.toml", "rb") as fh:
            data = tomllib.load(fh)
        b = np.asarray(data["ladder"]["bars"])
        bars[(r["model"], r["seed"])] = b
        rows.append(ladder_row(r["model"], r["seed"], b, r["summary"], r["wall_s"],
                               strategy=data.get("plan", {}).get("strategy", "")))
        if r.get("stderr") and log is not None:
            log(f"{r['model']} seed {r['seed']}: exit {r['rc']}\n{r['stderr']}")
    n = n if isinstance(n, dict) else {r["model"]: n for r in results}
    small = [f"{k}: {v} ladders (seeds {seed}-{seed + v - 1})" for k, v in n.items()
             if v < n_goal]
    if small:
        note = (f"**A smaller sample — {'; '.join(small)} — not the {n_goal} the goal is "
                f"measured over**; a goal is marked met only over {n_goal}. " + note).strip()
    walls = [r["wall_s"] for r in results]
    machine = [*machine_lines(load0, os.getloadavg()),
               f"- traverses: {len(results)} ({sum(bool(r.get('earlier')) for r in results)}"
               " of them run by an earlier, interrupted or smaller invocation, read from "
               f"--work; the load above is this one's), {jobs} at a time, wall per traverse "
               f"{min(walls):.0f}-{max(walls):.0f} s (compile included, compilation cache "
               f"on), {sum(walls) / 60:.1f} min in all"]
    md = crossing_report(rows, bars, command=command, n_goal=n_goal, machine=machine,
                         note=note)
    return md, crossing_csv(rows, bars)

