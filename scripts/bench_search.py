"""Greedy control-point search speed and wall time to a grasp on the 9-link model
(configs/search/nine_link.toml, thesis §5.4-5.6, §8.3.2, from zero torque).

a) Search speed: one round of the greedy FHC search (§5.2, eq. 5.8: 12 x 8 control points;
   ``--quick``: 12 decisions) as the thesis's one-at-a-time loop (the baseline) and batched
   (all K increases and K decreases of a decision in one vmapped call), each with the plain
   evaluator and the fast one (``make_evaluator(fast=True)``: the trajectory prefix before a
   column's B-spline support reused). Compiled before the timed rounds (compile time
   reported apart), interleaved over ``--rounds`` rounds in rotated order; min and median
   wall time. Every variant must end at bit-identical points with the same moves.
   "Rollouts evaluated" counts candidates rolled out, "needed" those the sequential rule
   needs. Target: batched + fast >= 5x the baseline; single evaluator calls (B = 1 vs
   B = 2K) explain the batching factor.

b) Wall time to a grasp (palm within the grasp radius on the full 1 s rollout of the
   running best points) for greedy FHC, greedy PFHC (SFD, SFU, GRP: eqs 5.9-5.11) and
   ``jaxopt.LBFGSB`` on the FHC surrogate, checked after every move (greedy) or improving
   step (gradient; the checks' time excluded), stopping at the first grasp; *cold*
   (compiled inside the timed span, one sample) and *warm* (compiled functions reused).
   Budgets: the config's ``max_rounds`` per stage, ``GRAD_STEPS`` gradient steps. The
   gradient loop is ``search._gradient.gradient_search``'s restated (its best point is
   private); the script asserts ``run_gradient`` ends at the same point.

Usage::

    python scripts/bench_search.py            # full run, writes results/bench/search.md
    python scripts/bench_search.py --quick    # smoke run (12 decisions, 2 rounds)
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxbrach.experiments import swing_features  # noqa: E402
from jaxbrach.io import Timed, machine_lines, md_table, rotated, written  # noqa: E402
from jaxbrach.search._gradient import (  # noqa: E402
    REMAT_ALONE,
    _compiled,
    stage_params,
    staged_costs,
)
from jaxbrach.search._greedy import GreedySettings, greedy_search  # noqa: E402
from jaxbrach.search._objectives import make_evaluator, rollout  # noqa: E402
from jaxbrach.search._problem import load_problem  # noqa: E402
from jaxbrach.search._run import run_gradient, run_greedy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "search" / "nine_link.toml"
VARIANTS = (("sequential + plain", "sequential", False), ("sequential + fast", "sequential", True),
            ("batched + plain", "batched", False), ("batched + fast", "batched", True))
BASELINE = "sequential + plain"
TARGET = 5.0
GRAD_METHOD, GRAD_RTOL, GRAD_ATOL = "lbfgsb", 1e-6, 1e-6  # gradient_search's defaults
GRAD_STEPS = 150
CALL_REPS = 20  # single evaluator calls per variant and round in the call study


def stop_after(n: int | None):
    """``should_stop`` that stops a search after ``n`` decisions (never if None)."""
    made = [0]

    def should_stop():
        made[0] += 1
        return n is not None and made[0] >= n

    return should_stop


# ---------------------------------------------------------------- a) search speed

def speed_study(problem, rounds: int, decisions: int | None, log) -> dict:
    stage = problem.stages[0]
    kw = problem.greedy_kwargs(stage)
    kw["max_rounds"] = 1
    settings = GreedySettings(**kw)
    K = settings.max_moves
    x0 = problem.initial_points()
    evals, compile_s = {}, {}
    for name, mode, fast in VARIANTS:
        ev = make_evaluator(problem, stage, fast=fast)
        B = 2 * K if mode == "batched" else 1
        c = np.repeat(x0[None], B, axis=0)
        t = time.perf_counter()
        ev(c, 0)
        first = time.perf_counter() - t
        t = time.perf_counter()
        ev(c, 0)
        compile_s[name] = first - (time.perf_counter() - t)
        evals[name] = ev
        log(f"  compiled {name}: {compile_s[name]:.2f} s")

    runs: dict[str, list] = {name: [] for name, _, _ in VARIANTS}
    cpu: dict[str, list] = {name: [] for name, _, _ in VARIANTS}
    for r in range(rounds):
        for name, mode, _fast in rotated(VARIANTS, r):
            with Timed() as t:
                st = greedy_search(evals[name], x0, settings, mode=mode,
                                   should_stop=stop_after(decisions))
            runs[name].append((t.wall_s, st))
            cpu[name].append(t.cpu_wall)
        log(f"  round {r + 1}/{rounds}: " + ", ".join(
            f"{n} {runs[n][-1][0]:.2f} s" for n, _, _ in VARIANTS))

    # every run of every variant must end at the same control points (the search's contract)
    ref = runs[BASELINE][0][1]
    for name, rs in runs.items():
        for _, st in rs:
            assert np.array_equal(st.points, ref.points), f"{name}: different control points"
            assert st.accepted == ref.accepted, f"{name}: different accepted moves"
            assert st.decisions == ref.decisions and st.rollouts_needed == ref.rollouts_needed
    # single calls, B = 1 vs B = 2K, per evaluator kind, at every column of the stage
    # (the base of the fast evaluator cached: the prefix is the same for every call)
    calls = {}
    cols = range(*settings.columns)
    for fast in (False, True):
        for mode in ("sequential", "batched"):
            name = f"{mode} + {'fast' if fast else 'plain'}"
            B = 2 * K if mode == "batched" else 1
            c = np.repeat(ref.points[None], B, axis=0)
            per_col = []
            for col in cols:
                evals[name](c, col)  # fill the fast evaluator's prefix cache for this column
                ts = []
                for _ in range(CALL_REPS // 4):
                    t = time.perf_counter()
                    evals[name](c, col)
                    ts.append(time.perf_counter() - t)
                per_col.append(statistics.median(ts))
            calls[name] = (B, statistics.mean(per_col))
    return {"settings": settings, "runs": runs, "compile": compile_s, "ref": ref,
            "calls": calls, "cpu": cpu}


# ---------------------------------------------------------------- b) time to grasp

class GraspWatch:
    """Checks the running best for a grasp; keeps its own time out of the measurement."""

    def __init__(self, problem):
        self.problem = problem
        self.feat = jax.jit(lambda p: swing_features(problem.model, problem.scene,
                                                     rollout(problem, p), 0.0))

    def start(self):
        self.t0 = time.perf_counter()
        self.excluded = 0.0
        self.hit = None
        self.checks = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0 - self.excluded

    def check(self, points, **where) -> bool:
        """True (and records where) if ``points`` grasp; the first grasp is kept."""
        now = self.elapsed()
        t = time.perf_counter()
        f = self.feat(np.asarray(points, float))
        grasped = bool(f["grasped"])
        self.checks += 1
        self.excluded += time.perf_counter() - t
        if grasped and self.hit is None:
            self.hit = {"time_s": now, "closest_m": float(f["closest_approach_m"]), **where}
        return grasped


def greedy_to_grasp(problem, watch: GraspWatch, evaluators: dict | None,
                    decisions: int | None, mode: str) -> dict:
    """Greedy search over the strategy's stages in ``mode`` with the fast evaluator,
    until the running best grasps. ``evaluators`` None: ``run_greedy`` (compiles its own,
    cold); a dict: reuse/compile per stage name (warm once filled)."""
    made = [0]
    watch.start()

    def progress(st, info):
        made[0] += 1
        if info["steps"]:
            watch.check(st.points, stage=info["stage"], decision=made[0],
                        needed=st.rollouts_needed, evaluated=st.rollouts)

    def should_stop():
        return watch.hit is not None or (decisions is not None and made[0] >= decisions)

    if evaluators is None:
        res = run_greedy(problem, problem.initial_points(), mode=mode,
                         should_stop=should_stop,
                         progress=lambda st, info: progress(st, info))
        return {"hit": watch.hit, "elapsed_s": watch.elapsed(), "points": res.points}
    x = problem.initial_points()
    for stage in problem.stages:
        if stage.name not in evaluators:
            evaluators[stage.name] = make_evaluator(problem, stage, fast=True)
        settings = GreedySettings(**problem.greedy_kwargs(stage))
        st = greedy_search(evaluators[stage.name], x, settings, mode=mode,
                           should_stop=should_stop,
                           progress=lambda s, info, _n=stage.name: progress(
                               s, {**info, "stage": _n}))
        x = st.points
        if st.interrupted:
            break
    return {"hit": watch.hit, "elapsed_s": watch.elapsed(), "points": x}


_START: dict = {}


def gradient_to_grasp(problem, watch: GraspWatch, steps: int) -> dict:
    """``gradient_search``'s loop (lbfgsb, FHC stage, from zeros) until the best grasps."""
    stage = problem.stages[0]
    watch.start()
    x0 = problem.initial_points()
    a, b = stage.columns
    dtype = problem.model.mass.dtype
    mask = np.zeros(x0.shape, bool)
    mask[:, a:b] = True
    base, mask_j = jnp.asarray(x0, dtype), jnp.asarray(mask)
    sp = stage_params(stage, None, dtype)
    # as gradient_search compiles its steps (a run alone: REMAT_ALONE)
    init, step, _ = _compiled(problem, GRAD_METHOD, GRAD_RTOL, GRAD_ATOL, remat=REMAT_ALONE)
    if problem not in _START:  # gradient_search jits this per call; here once (warm reuse)
        _START[problem] = jax.jit(lambda p, s: staged_costs(problem, s, p))
    start_exact = float(_START[problem](base, sp)[1])
    best_cost, best = start_exact, x0.copy()
    y, state = init(base, base, mask_j, sp)
    it = evals = 0
    for it in range(1, steps + 1):
        y, state, aux, evaluated, done = step(y, state, base, mask_j, sp)
        evals = int(state.num_fun_eval)
        exact = float(aux)
        if np.isfinite(exact) and exact < best_cost:
            best_cost, best = exact, np.asarray(evaluated)
            if watch.check(best, step=it, evaluations=evals):
                break
        if bool(done):
            break
    return {"hit": watch.hit, "elapsed_s": watch.elapsed(), "points": best, "steps": it,
            "evaluations": evals}


WARM_REPEATS = 3


def warm_runs(run, log) -> dict:
    """``WARM_REPEATS`` runs of ``run()``; the first one's record with the min and median
    of the times to the grasp (or of the time spent, without a grasp)."""
    out = [run() for _ in range(WARM_REPEATS)]
    ts = [(r["hit"]["time_s"] if r["hit"] is not None else r["elapsed_s"]) for r in out]
    log(f"    warm: {out[0]['hit']}; times " + ", ".join(f"{t:.2f}" for t in ts) + " s")
    return {**out[0], "all": out, "min_s": min(ts), "median_s": statistics.median(ts)}


def grasp_study(decisions: int | None, grad_steps: int, log) -> list:
    fhc = load_problem(CONFIG, "fhc")
    pfhc = load_problem(CONFIG, "pfhc")
    rows = []
    for problem, mode in ((fhc, "batched"), (pfhc, "batched"), (fhc, "sequential"),
                          (pfhc, "sequential")):
        watch = GraspWatch(problem)
        watch.feat(problem.initial_points())  # compile the checker outside every timing
        free = watch.feat(problem.initial_points())
        log(f"  greedy {problem.strategy} {mode}: free swing closest "
            f"{float(free['closest_approach_m']):.3f} m")
        cold = greedy_to_grasp(problem, watch, None, decisions, mode)
        log(f"    cold: {cold['hit']} after {cold['elapsed_s']:.2f} s")
        evaluators: dict = {}
        greedy_to_grasp(problem, watch, evaluators, decisions, mode)  # compile (same run)
        warm = warm_runs(lambda: greedy_to_grasp(problem, watch, evaluators, decisions, mode),
                         log)
        for w in warm["all"]:
            assert (cold["hit"] is None) == (w["hit"] is None), "cold and warm runs differ"
            if cold["hit"] is not None:
                assert (cold["hit"]["stage"], cold["hit"]["decision"]) == (
                    w["hit"]["stage"], w["hit"]["decision"]), "cold and warm runs differ"
        rows.append({"method": f"greedy {problem.strategy.upper()} ({mode}, fast)",
                     "cold": cold, "warm": warm, "closest0": float(free["closest_approach_m"])})
    watch = GraspWatch(fhc)
    watch.feat(fhc.initial_points())
    log(f"  gradient {GRAD_METHOD} fhc (cold: compiles the jitted optimiser step)")
    cold = gradient_to_grasp(fhc, watch, grad_steps)
    log(f"    cold: {cold['hit']} after {cold['elapsed_s']:.2f} s")
    warm = warm_runs(lambda: gradient_to_grasp(fhc, watch, grad_steps), log)
    for w in warm["all"]:
        assert np.array_equal(cold["points"], w["points"]) and cold["steps"] == w["steps"]
    # the restated loop must be gradient_search's: run_gradient, same number of steps
    ref = run_gradient(fhc, fhc.initial_points(), method=GRAD_METHOD, max_steps=warm["steps"])
    assert np.allclose(ref.points, warm["points"], rtol=0, atol=1e-12), \
        "the restated gradient loop differs from gradient_search"
    rows.append({"method": f"gradient {GRAD_METHOD} FHC (surrogate)", "cold": cold,
                 "warm": warm, "closest0": rows[0]["closest0"]})
    return rows


# ---------------------------------------------------------------- report

def fmt_s(x: float) -> str:
    return f"{x:.2f}" if x < 100 else f"{x:.0f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 12 decisions, 2 rounds, tiny grasp budgets")
    ap.add_argument("--rounds", type=int, default=None, help="timed rounds (default 7, quick 2)")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "search.md"))
    args = ap.parse_args(argv)
    rounds = args.rounds or (2 if args.quick else 7)
    decisions = 12 if args.quick else None       # a): None = the whole first round
    grasp_decisions = 12 if args.quick else None  # b): None = the config's max_rounds
    grad_steps = 3 if args.quick else GRAD_STEPS

    def log(msg):
        print(msg, flush=True)

    load0 = os.getloadavg()
    t_all = time.perf_counter()
    log("b) time to grasp")
    grasp = grasp_study(grasp_decisions, grad_steps, log)
    problem = load_problem(CONFIG, "fhc")
    log("a) search speed")
    sp = speed_study(problem, rounds, decisions, log)
    load1 = os.getloadavg()
    total = time.perf_counter() - t_all

    # ---- a) table
    runs, ref, settings = sp["runs"], sp["ref"], sp["settings"]
    K = settings.max_moves

    def walls(name):
        return [w for w, _ in runs[name]]

    base_min, base_med = min(walls(BASELINE)), statistics.median(walls(BASELINE))
    lines = []
    speed = {}
    for name, mode, _fast in VARIANTS:
        w = walls(name)
        st = runs[name][0][1]
        lo, md = min(w), statistics.median(w)
        speed[name] = (base_med / md, base_min / lo)
        lines.append([name, 2 * K if mode == "batched" else 1, f"{lo:.3f}", f"{md:.3f}",
                      st.rollouts, st.rollouts_needed, f"{st.rollouts / md:,.0f}",
                      f"{1000 * md / st.decisions:.1f}", f"{speed[name][0]:.2f}x",
                      f"{speed[name][1]:.2f}x", f"{statistics.median(sp['cpu'][name]):.2f}",
                      f"{sp['compile'][name]:.2f}"])
    table_a = md_table(["variant", "B per call", "min s", "median s", "rollouts evaluated",
                        "rollouts needed", "rollouts/s (median)", "ms / decision",
                        "speed-up, median", "speed-up, min", "cpu/wall", "compile s"], lines)

    def ratio(num, den):
        return statistics.median(walls(num)) / statistics.median(walls(den))

    batching = (ratio("sequential + plain", "batched + plain"),
                ratio("sequential + fast", "batched + fast"))
    prefix = (ratio("sequential + plain", "sequential + fast"),
              ratio("batched + plain", "batched + fast"))
    calls = sp["calls"]
    per_dec = (ref.rollouts_needed - 1) / ref.decisions  # without the initial point
    call_table = md_table(["evaluator", "B", "median ms / call (mean over columns)",
                           "ms / rollout"], [[name, B, f"{1000 * t:.2f}", f"{1000 * t / B:.2f}"]
                                             for name, (B, t) in calls.items()])
    vm = {kind: calls[f"sequential + {kind}"][1] * 2 * K / calls[f"batched + {kind}"][1]
          for kind in ("plain", "fast")}
    ceiling = {kind: calls[f"sequential + {kind}"][1] * per_dec / calls[f"batched + {kind}"][1]
               for kind in ("plain", "fast")}
    bf_med, bf_min = speed["batched + fast"]
    cpu_med = statistics.median(c for v in sp["cpu"].values() for c in v)
    contention = (f"\nThe searches got a median cpu/wall of {cpu_med:.2f} (< 0.9): other jobs "
                  "took CPU time from this process during the rounds, so the median times are "
                  "inflated and noisier; the min times are closer to an idle machine.\n"
                  if cpu_med < 0.9 else "")
    why = ("Why batching does not pay off here:" if batching[1] < 1 else
           "Why batching pays no more than this here:")
    cores = (f"cpu/wall (process CPU time / wall time, median) {cpu_med:.2f}: " + (
        "the process never kept more than one core busy, i.e. the vmapped batch does not "
        "spread over the second core." if cpu_med <= 1.1 else
        "both cores were busy in every variant, the single calls too (XLA splits a "
        "program's kernels over the machine's threads), so the second core is no spare "
        "capacity for the batch."))
    verdict = (f"- **{'MET' if bf_med >= TARGET else 'NOT MET'}**: batched greedy search "
               f">= {TARGET:g}x the one-at-a-time loop (batched + fast vs sequential + plain, "
               f"same decisions, same final points): {bf_med:.2f}x by median, {bf_min:.2f}x "
               f"by min wall time.")

    # ---- b) table
    def when(run, gradient=False):
        h = run["hit"]
        many = "all" in run  # warm: min / median of the repeats
        if h is None:
            spent = (f"{fmt_s(run['min_s'])} / {fmt_s(run['median_s'])}" if many
                     else fmt_s(run["elapsed_s"]))
            return "no grasp within budget", f"({spent} s spent)", "-", "-"
        if many:
            return (f"{fmt_s(run['min_s'])} / {fmt_s(run['median_s'])}", "", None,
                    f"{h['closest_m']:.4f}")
        if gradient:
            at = f"step {h['step']}, {h['evaluations']} f+grad evaluations"
        else:
            at = (f"stage {h['stage']}, decision {h['decision']}, {h['needed']} rollouts "
                  f"needed / {h['evaluated']} evaluated")
        return fmt_s(h["time_s"]), "", at, f"{h['closest_m']:.4f}"

    glines = []
    for row in grasp:
        g = row["method"].startswith("gradient")
        c_t, c_note, at, closest = when(row["cold"], g)
        w_t, w_note, _, _ = when(row["warm"], g)
        glines.append([row["method"], f"{c_t} {c_note}".strip(), f"{w_t} {w_note}".strip(), at,
                       closest])
    table_b = md_table(["method", "to grasp, incl. compile (cold, 1 run) s",
                        f"to grasp, excl. compile (warm, min / median of {WARM_REPEATS}) s",
                        "first grasp at", "closest approach there m"], glines)
    radius = float(problem.scene.grasp_radius)
    n_dec = ref.decisions
    what_a = (f"the first {n_dec} decisions of round 1" if decisions is not None
              else f"one full round ({n_dec} decisions)")

    md = f"""# Greedy search speed and time to a grasp (9-link model)

Generated by `python scripts/bench_search.py{' --quick' if args.quick else ''}` — do not edit.

Problem: `configs/search/nine_link.toml` (9-link model, 1.0 s control interval at dt =
{problem.dt} s, i.e. {problem.n_steps} RK4 steps; {problem.shape[0]} actuated joints x
{problem.n_points} control points), float64, from zero torque. Greedy settings from the
config: K = max_moves = {K}, per-joint steps {list(settings.step)} N m.

## Machine

{chr(10).join(machine_lines(load0, load1))}
- whole benchmark {total:.0f} s

## a) Greedy search speed: FHC, {what_a}, from zeros

The same search (thesis §5.2, eq. 5.8) in four variants, {rounds} interleaved rounds
(order rotated per round), wall time of the whole `greedy_search` call, min and median
over the rounds; compile (first call − second call of each variant's evaluator) excluded
and listed separately. Checked by the script: every run of every variant ends at
bit-identical control points with the same {len(ref.accepted)} accepted moves (final
cost {ref.cost:.6f}). Rollouts/s = rollouts evaluated / median wall time (the batched
modes evaluate 2K = {2 * K} per decision whatever the rule needs); speed-up = baseline
(`{BASELINE}`) wall time / the variant's.

{table_a}
{contention}
Where the speed-up comes from (ratios of median wall times):

- batching (sequential / batched, same evaluator): {batching[0]:.2f}x with the plain
  evaluator, {batching[1]:.2f}x with the fast one;
- prefix reuse (plain / fast, same mode): {prefix[0]:.2f}x sequential, {prefix[1]:.2f}x
  batched;
- product for batched + fast: {batching[0]:.2f} x {prefix[1]:.2f} = {batching[0] * prefix[1]:.2f}x
  (= the measured {bf_med:.2f}x).

{why} one vmapped call of B = 2K = {2 * K} rollouts costs
{vm['plain']:.2f}x less than {2 * K} single calls (plain; {vm['fast']:.2f}x fast), but
the sequential rule stops early and needs only {per_dec:.2f} rollouts per decision on
average in this round, so the batched call does {2 * K / per_dec:.1f}x the work; the
ceiling from single-call timings is (rollouts needed per decision x single-call time) /
batched-call time = {ceiling['plain']:.2f}x plain, {ceiling['fast']:.2f}x fast.
Even a batched call that cost no more than a single one would make batching at most
{per_dec:.2f}x faster (the rollouts needed per decision), and at most
{per_dec * prefix[0]:.1f}x with the measured prefix-reuse factor: with K = {K} on this
2-core CPU the {TARGET:g}x target is out of reach of these two factors.
{cores}
The fast evaluator's base rollouts (recomputed when the points before the column change)
are not counted as rollouts.
Single calls (median over {CALL_REPS // 4} calls per column, mean over the
{settings.columns[1] - settings.columns[0]} columns, at the final points of the search;
fast: prefix cached):

{call_table}

### Target

{verdict}

## b) Wall time to a grasp, from zeros

Grasp: the palm within the scene's grasp radius ({radius} m) on the full 1 s rollout of
the running best points (`swing_features(model, scene, traj, 0.0)["grasped"]`); the free
swing's closest approach is {grasp[0]['closest0']:.3f} m. The running best is checked after
every greedy decision that moved a point, every gradient step that improved the best
exact cost; the checks' time is excluded and the run stops at the first grasp. Cold =
evaluators / optimiser created and compiled inside the timed span (greedy: `run_greedy`
in the mode shown, fast evaluator; both modes take the same decisions; gradient: the
first `{GRAD_METHOD}` run of the process, which compiles its jitted step); warm = the
same run again with everything compiled, {WARM_REPEATS} times
(the greedy warm runs reuse one evaluator per stage, compiled by an untimed identical
run). The cold figure is a single sample and its compile part varies by seconds from run
to run on this shared machine; cold − warm is roughly the compile time.
Budgets: greedy the config's max_rounds = {problem.greedy.max_rounds} rounds per
stage{' (quick: 12 decisions)' if args.quick else ''}, gradient {grad_steps} optimiser
steps on the FHC surrogate (`run_gradient(..., method="{GRAD_METHOD}")`; the script checks
that the restated loop ends where `run_gradient` with the same steps does). The greedy
counts are the sequential rule's rollouts (needed) and the batched mode's (evaluated);
one gradient evaluation is one rollout with its reverse-mode gradient.

{table_b}
"""
    print(written(args.out, md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
