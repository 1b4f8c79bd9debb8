"""The gradient runs of the 9-link compare: one vmapped batch against runs one after
another and runs spread over two host devices, rematerialisation on and off, written
to results/bench/gradient_runs.md.

Problem: configs/search/nine_link.toml, the LBFGSB stage 1 of every LBFGSB run of
``jaxbrach compare nine_link`` (PHC SFD, FHC, PFHC SFD; each from zero torque and from
the tailored run's transferred points: six runs), each for ``--steps`` LBFGSB steps (the
compare runs up to 60 per stage). Variants:

* ``vmap`` (reference; what compare does): ``_batch.gradient_runs``, the six runs as one
  batch with the objective evaluated outside the LBFGSB step (``_gradient._build_split``:
  one vmapped rollout-with-gradient per line-search iteration), the batch split over the
  process's 2 host devices (``_devices.shard_batch``);
* ``alone``: ``_run.run_gradient`` for one run after another on one device;
* ``2 devices``: the runs alone, spread over 2 host devices by one worker thread per
  device (:func:`on_devices` below: each thread takes the next run and runs it with its
  device as ``jax.default_device``);

each with the rollout rematerialised under the gradient (``remat``, ``jax.checkpoint``
of the RK4 step; ``_gradient.REMAT``) or not. The process runs with 2
host devices (``XLA_FLAGS``) from the start; the ``alone`` variants use the first.

Round 1 compiles every program (the 2-device variants first, so both devices compile at
once as they do in a compare; the ``alone`` variants then reuse the first device's
programs); its wall minus the median of the later rounds is the variant's compile time.
Rounds 2.. are interleaved (order rotated); the ratio is the reference's wall over the
variant's per round, min and median. cpu/wall is printed beside every variant; a ratio
is **invalid** when the reference or the variant got less than 0.8 of the cores it can
use (1 for one device, 2 for two). Peak RSS: the process's resident high-water mark,
reset before every variant's first round (``/proc/self/clear_refs``), so it includes
that variant's compilation on top of what the earlier variants left resident. Results:
each run's points and exact cost after the steps, against the same run alone with the
same ``remat`` (``alone``) and against the reference.

Usage: python scripts/bench_gradient_runs.py [--steps 3] [--rounds 3]
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = " ".join(
    [f for f in os.environ.get("XLA_FLAGS", "").split()
     if not f.startswith("--xla_force_host_platform_device_count")]
    + ["--xla_force_host_platform_device_count=2"])

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import threading  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxbrach.io import (  # noqa: E402
    Timed,
    atomic_write_text,
    got_cores,
    machine_lines,
    md_table,
    process_memory_mb,
    reset_peak_memory,
    rotated,
)
from jaxbrach.search import (  # noqa: E402
    _gradient,  # noqa: E402
    strategies_in,
    tailored_experiment,
    tailored_points,
)
from jaxbrach.search._batch import gradient_runs  # noqa: E402
from jaxbrach.search._problem import load_problem  # noqa: E402
from jaxbrach.search._run import run_gradient  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = "vmap, remat"
#: (name, kind, remat, cores it can use)
VARIANTS = (("2 devices, remat", "devices", True, 2), ("2 devices, no remat", "devices", False, 2),
            ("vmap, remat", "vmap", True, 2), ("alone, remat", "alone", True, 1),
            ("alone, no remat", "alone", False, 1))



def jobs_of(config: Path) -> dict:
    """The LBFGSB runs of the compare (six for nine_link), cut to their first stage."""
    problems = {s: load_problem(config, s) for s in strategies_in(config)}
    p0 = next(iter(problems.values()))
    x_tail, _ = tailored_points(p0, tailored_experiment(p0))
    jobs = {}
    for s, p in problems.items():
        p1 = dataclasses.replace(p, stages=p.stages[:1])
        jobs[f"{s}_lbfgsb"] = (p1, "lbfgsb", p1.initial_points())
        jobs[f"{s}_lbfgsb_tailored"] = (p1, "lbfgsb", x_tail)
    return jobs


def on_devices(tasks: dict, devices) -> dict:
    """``{label: task}`` -> ``{label: task()}``: one worker thread per device takes the
    next task and runs it with that device as JAX's default device (thread-local; JAX
    releases the GIL while a program runs). An exception is raised after all end."""
    labels, out, errors, lock = list(tasks), {}, [], threading.Lock()

    def worker(dev):
        with jax.default_device(dev):
            while True:
                with lock:
                    if not labels or errors:
                        return
                    lab = labels.pop(0)
                try:
                    res = tasks[lab]()
                except BaseException as e:  # noqa: BLE001 (re-raised below)
                    errors.append(e)
                    return
                with lock:
                    out[lab] = res

    threads = [threading.Thread(target=worker, args=(d,), daemon=True) for d in devices]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return {lab: out[lab] for lab in tasks}


def run_variant(kind: str, remat: bool, jobs: dict, steps: int) -> dict:
    # the defaults the compiled steps are built with (vmapped, alone)
    _gradient.REMAT = _gradient.REMAT_ALONE = remat
    if kind == "vmap":
        return gradient_runs(jobs, max_steps=steps)
    alone = {lab: (lambda p=p, m=m, x0=x0: run_gradient(p, x0, method=m, max_steps=steps))
             for lab, (p, m, x0) in jobs.items()}
    if kind == "devices":
        return on_devices(alone, jax.devices()[:2])
    return {lab: run() for lab, run in alone.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--model", default="nine_link", help="a search config's name (smoke "
                    "runs: three_link; writes gradient_runs_<model>.md)")
    args = ap.parse_args(argv)
    assert len(jax.devices()) == 2, jax.devices()
    jobs = jobs_of(ROOT / "configs" / "search" / f"{args.model}.toml")
    walls = {v[0]: [] for v in VARIANTS}
    cws = {v[0]: [] for v in VARIANTS}
    loads = {v[0]: [] for v in VARIANTS}
    first, peak, results, evals = {}, {}, {}, {}
    load0 = os.getloadavg()
    for r in range(args.rounds):
        for name, kind, remat, _ in rotated(VARIANTS, r):
            if r == 0:
                reset_peak_memory()
            with Timed() as t:
                res = run_variant(kind, remat, jobs, args.steps)
            wall, cw, load = t.wall_s, t.cpu_wall, t.load_start[0]
            if r == 0:
                first[name] = (wall, cw, load)
                peak[name] = process_memory_mb("VmHWM") or t.peak_mb
                results[name] = {lab: (np.asarray(x.points), x.stages[0].cost)
                                 for lab, x in res.items()}
                evals[name] = sum(x.rollouts for x in res.values())
            else:
                walls[name].append(wall)
                cws[name].append(cw)
                loads[name].append(load)
            print(f"round {r + 1} {name}: {wall:.1f} s, cpu/wall {cw:.2f}, load {load:.2f}",
                  flush=True)
    load1 = os.getloadavg()
    print("raw", {"walls": walls, "cws": cws, "loads": loads, "first": first, "peak": peak,
                  "evals": evals}, flush=True)
    cores = {v[0]: v[3] for v in VARIANTS}
    lines = [f"# Gradient runs of the {args.model} compare: vmapped batch, one after "
             "another, two devices; remat on and off", "",
             "Generated by `python scripts/bench_gradient_runs.py"
             f"{'' if args.steps == 3 else f' --steps {args.steps}'}"
             f"{'' if args.rounds == 3 else f' --rounds {args.rounds}'}"
             f"{'' if args.model == 'nine_link' else f' --model {args.model}'}` — do not "
             f"edit. {len(jobs)} LBFGSB runs (stage 1 of every strategy, from zero torque "
             f"and from the tailored transfer), {args.steps} LBFGSB steps each; the "
             "script's docstring says how each figure is measured.", "",
             *machine_lines(load0, load1), "- 2 host devices", ""]
    table = []
    ref = walls[REFERENCE]
    for name, _, _, _ in VARIANTS:
        w = walls[name]
        med = statistics.median(w) if w else float("nan")
        comp = first[name][0] - med if w else float("nan")
        ratios = [a / b for a, b in zip(ref, w, strict=True)] if w else []
        valid = all(got_cores(cws[REFERENCE][i], cores[REFERENCE]) and
                    got_cores(cws[name][i], cores[name]) for i in range(len(w)))
        rtext = (f"{statistics.median(ratios):.2f} / {min(ratios):.2f}" if ratios else "-")
        if ratios and not valid:
            rtext += " **invalid**"
        cw = statistics.median(cws[name]) if w else first[name][1]
        ld = statistics.median(loads[name]) if w else first[name][2]
        table.append([name, f"{first[name][0]:.1f}", f"{comp:.0f}",
                      f"{med:.1f} / {min(w) if w else float('nan'):.1f}",
                      f"{med / (len(jobs) * args.steps):.2f}", evals[name], f"{cw:.2f}",
                      f"{ld:.2f}", rtext, f"{peak[name]:.0f}"])
    lines += [md_table(["variant", "round-1 wall (compile + run) [s]", "compile [s]",
                        "run: median / min [s]", "per LBFGSB step [s]",
                        "function+gradient evaluations", "cpu/wall", "load",
                        "speed-up vs reference: median / min", "peak RSS after compile [MB]"],
                       table)]
    lines += ["", "Per LBFGSB step: the median run wall over (runs x steps). Results "
              "after the steps (max over the runs):", "",
              "| variant | vs the runs alone (same remat): max abs Δ points [N m] / max rel Δ "
              "cost | vs the reference: max abs Δ points / max rel Δ cost |", "|---|---|---|"]

    def diff(a, b):
        dp = max(float(np.max(np.abs(a[k][0] - b[k][0]))) for k in a)
        dc = max(abs(a[k][1] - b[k][1]) / max(abs(b[k][1]), 1e-300) for k in a)
        return f"{dp:.2g} / {dc:.2g}" if dp or dc else "0 / 0 (bitwise)"

    for name, _, remat, _ in VARIANTS:
        alone = "alone, remat" if remat else "alone, no remat"
        lines.append(f"| {name} | {diff(results[name], results[alone])} | "
                     f"{diff(results[name], results[REFERENCE])} |")
    lines.append("")
    text = "\n".join(lines)
    name = "gradient_runs" + ("" if args.model == "nine_link" else f"_{args.model}")
    atomic_write_text(ROOT / "results" / "bench" / f"{name}.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
