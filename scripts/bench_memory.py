"""Peak memory of a vmapped ``value_and_grad`` of the search objective, with and without
rematerialised RK4 steps (issue 11 §4), written to ``results/bench/memory.md``.

Each case runs in its own process (peak RSS is per process): load the 9-link search
problem, then one compiled ``jax.vmap(jax.value_and_grad(surrogate))`` over B random
candidates (control points within the torque limits) of the FHC stage, run twice. The
numbers are the process's peak resident memory (``ru_maxrss``, compilation included), the
resident memory before the gradient (imports, problem), their difference, and the
compile+first-run and second-run wall times. The gradients of both variants are compared
in the same process on the first 8 candidates.

    python scripts/bench_memory.py [--batch 1 1024] [--config configs/search/nine_link.toml]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "bench" / "memory.md"


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def child(config: str, batch: int, remat: bool) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxbrach.search._gradient import stage_params, staged_costs
    from jaxbrach.search._problem import load_problem

    problem = load_problem(config, "fhc")
    stage = problem.stages[0]
    sp = stage_params(stage)
    lim = np.asarray([float(problem.model.torque_limit[j]) for j in problem.joints])
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.2, 0.2, (batch,) + problem.shape) * lim[:, None]
    base = _rss_mb()

    def f(p):
        return staged_costs(problem, sp, p, remat=remat)[0]

    g = jax.jit(jax.vmap(jax.value_and_grad(f)))
    t0 = time.perf_counter()
    v, dx = jax.block_until_ready(g(x))
    t1 = time.perf_counter()
    v, dx = jax.block_until_ready(g(x))
    t2 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"batch": batch, "remat": remat, "base_mb": base, "peak_mb": peak,
            "first_s": t1 - t0, "second_s": t2 - t1, "value": np.asarray(v[:8]).tolist(),
            "grad": np.asarray(dx[:8]).tolist(), "load": os.getloadavg()[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 1024])
    ap.add_argument("--config", default=str(ROOT / "configs" / "search" / "nine_link.toml"))
    ap.add_argument("--child", nargs=2, metavar=("BATCH", "REMAT"),
                    help="run one case in this process and print its JSON line")
    ap.add_argument("--rows", nargs="+", metavar="FILE",
                    help="write the table from the JSON lines of earlier --child runs (cases "
                    "run side by side) instead of running them one after the other")
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.config, int(a.child[0]), a.child[1] == "1")))
        return
    import numpy as np

    rows = []
    if a.rows:
        rows = [json.loads(Path(f).read_text().strip().splitlines()[-1]) for f in a.rows]
        a.batch = sorted({r["batch"] for r in rows})
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": ""}
    for b in ([] if a.rows else a.batch):
        for remat in (False, True):
            r = subprocess.run([sys.executable, __file__, "--config", a.config, "--child",
                                str(b), "1" if remat else "0"], capture_output=True, text=True,
                               env=env, check=True)
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
            print({k: v for k, v in rows[-1].items() if k not in ("value", "grad")}, flush=True)
    lines = ["# Peak memory of a vmapped value_and_grad (scripts/bench_memory.py)", "",
             "9-link FHC stage (`configs/search/nine_link.toml`, 400 RK4 steps of 2.5 ms, "
             "float64), `jax.jit(jax.vmap(jax.value_and_grad(surrogate)))` over B random "
             "candidates, one process per row, CPU, one device. Peak RSS includes the "
             "imports and the compilation; 'before' is the RSS after loading the problem.",
             "", "| B | remat | RSS before [MB] | peak RSS [MB] | peak - before [MB] | "
             "compile + 1st run [s] | 2nd run [s] | load avg |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['batch']} | {'yes' if r['remat'] else 'no'} | "
                     f"{r['base_mb']:.0f} | {r['peak_mb']:.0f} | "
                     f"{r['peak_mb'] - r['base_mb']:.0f} | "
                     f"{r['first_s']:.1f} | {r['second_s']:.2f} | {r['load']:.1f} |")
    lines.append("")
    for b in a.batch:
        off, on = (next(r for r in rows if r["batch"] == b and r["remat"] is m)
                   for m in (False, True))
        gv, gr = np.asarray(off["grad"]), np.asarray(on["grad"])
        dv = np.max(np.abs(np.asarray(off["value"]) - np.asarray(on["value"])))
        dg = np.max(np.abs(gv - gr)) / max(np.max(np.abs(gv)), 1e-300)
        lines.append(f"- B = {b}: values differ by at most {dv:.2e}, gradients by "
                     f"{dg:.2e} relative to their largest entry (first 8 candidates).")
    lines += ["", "Timings under the load shown are indicative only; re-run on a quiet "
              "machine.", ""]
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
