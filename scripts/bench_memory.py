"""Peak memory of a vmapped ``value_and_grad`` of the search objective, with and without
rematerialised RK4 steps, written to ``results/bench/memory.md``.

Each case runs in its own process (peak RSS is per process): load the 9-link search
problem, then one compiled ``jax.vmap(jax.value_and_grad(surrogate))`` over B random
candidates (control points within the torque limits) of the FHC stage: compiled ahead,
the compiler's freed heap handed back, run twice. The numbers are the resident memory
before the gradient (imports, problem), the high-water marks through compilation and
through the runs, XLA's scratch size for the program, and the compile and run wall times.
The gradients with and without remat are compared on the first 8 candidates. The program
is compiled with the options the package's gradient searches use
(``_compile.gradient_options``: XLA's LLVM IR emitters on CPU); one more row, batch 1024
with remat, compiles it with XLA's default options for comparison.

    python scripts/bench_memory.py [--batch 1 1024] [--config configs/search/nine_link.toml]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from jaxbrach.io import (
    atomic_write_text,
    md_table,
    process_memory_mb,
    reset_peak_memory,
    time_child,
)

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "bench" / "memory.md"


def child(config: str, batch: int, remat: bool, package_options: bool) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxbrach.backend import gradient_options, release_memory
    from jaxbrach.search._gradient import stage_params, staged_costs
    from jaxbrach.search._problem import load_problem

    problem = load_problem(config, "fhc")
    stage = problem.stages[0]
    sp = stage_params(stage)
    lim = np.asarray([float(problem.model.torque_limit[j]) for j in problem.joints])
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.2, 0.2, (batch,) + problem.shape) * lim[:, None]
    base = process_memory_mb("VmRSS")

    def f(p):
        return staged_costs(problem, sp, p, remat=remat)[0]

    t0 = time.perf_counter()
    opts = gradient_options() if package_options else {}
    g = jax.jit(jax.vmap(jax.value_and_grad(f)), compiler_options=opts).lower(x).compile()
    t_compile = time.perf_counter() - t0
    compile_peak = process_memory_mb("VmHWM")
    temp = g.memory_analysis().temp_size_in_bytes / 2**20
    release_memory()  # the compiler's freed heap back to the system, as the searches do
    reset_peak_memory()
    t0 = time.perf_counter()
    v, dx = jax.block_until_ready(g(x))
    t1 = time.perf_counter()
    v, dx = jax.block_until_ready(g(x))
    t2 = time.perf_counter()
    run_peak = process_memory_mb("VmHWM")
    return {"batch": batch, "remat": remat, "options": "package" if package_options else
            "XLA default", "base_mb": base, "compile_peak_mb": compile_peak,
            "run_peak_mb": run_peak, "peak_mb": max(compile_peak, run_peak), "temp_mb": temp,
            "compile_s": t_compile, "first_s": t1 - t0, "second_s": t2 - t1,
            "value": np.asarray(v[:8]).tolist(), "grad": np.asarray(dx[:8]).tolist(),
            "load": os.getloadavg()[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 1024])
    ap.add_argument("--config", default=str(ROOT / "configs" / "search" / "nine_link.toml"))
    ap.add_argument("--child", nargs=3, metavar=("BATCH", "REMAT", "OPTIONS"),
                    help="run one case in this process and print its JSON line")
    ap.add_argument("--rows", nargs="+", metavar="FILE",
                    help="write the table from the JSON lines of earlier --child runs (cases "
                    "run side by side) instead of running them one after the other")
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.config, int(a.child[0]), a.child[1] == "1",
                               a.child[2] == "package")))
        return
    import numpy as np

    rows = []
    if a.rows:
        rows = [json.loads(Path(f).read_text().strip().splitlines()[-1]) for f in a.rows]
        a.batch = sorted({r["batch"] for r in rows})
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": ""}
    cases = [(b, remat, "package") for b in a.batch for remat in (False, True)]
    cases += [(b, True, "default") for b in a.batch if b == 1024]
    for b, remat, opts in ([] if a.rows else cases):
        r = time_child([sys.executable, __file__, "--config", a.config, "--child", str(b),
                        "1" if remat else "0", opts], env=env, check=True)
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
        print({k: v for k, v in rows[-1].items() if k not in ("value", "grad")}, flush=True)
    lines = ["# Peak memory of a vmapped value_and_grad (scripts/bench_memory.py)", "",
             "Generated by `python scripts/bench_memory.py` — do not edit. 9-link FHC stage "
             "(`configs/search/nine_link.toml`, float64), "
             "`jax.jit(jax.vmap(jax.value_and_grad(surrogate)))` over B random candidates, "
             "one process per row, CPU, one device. The program is compiled ahead "
             "(`.lower().compile()`), the compiler's freed heap handed back "
             "(`_startup.release_memory`, as the searches do between stages), then run "
             "twice. RSS before: after the imports and loading the problem; compile peak: "
             "the resident high-water mark through compilation; run peak: the high-water "
             "mark of the two runs (reset after the compilation); XLA temp: the compiled "
             "program's scratch buffers (`memory_analysis`). XLA options: `package`, "
             "those the gradient searches compile with (`jaxbrach.backend."
             "gradient_options`: on CPU `xla_cpu_use_fusion_emitters=False`, XLA's LLVM IR "
             "emitters), or XLA's defaults (its MLIR fusion emitters).", "",
             md_table(["B", "remat", "XLA options", "RSS before [MB]", "compile peak [MB]",
                       "run peak [MB]", "process peak [MB]", "XLA temp [MB]", "compile [s]",
                       "1st run [s]", "2nd run [s]", "load avg"],
                      [[r["batch"], "yes" if r["remat"] else "no",
                        r.get("options", "XLA default"), f"{r['base_mb']:.0f}",
                        f"{r['compile_peak_mb']:.0f}", f"{r['run_peak_mb']:.0f}",
                        f"**{r['peak_mb']:.0f}**", f"{r['temp_mb']:.0f}", f"{r['compile_s']:.1f}",
                        f"{r['first_s']:.2f}", f"{r['second_s']:.2f}", f"{r['load']:.1f}"]
                       for r in rows], left=3)]
    big = [r for r in rows if r["batch"] == 1024 and r["remat"]
           and r.get("options") == "package"]
    if big:
        pk = big[0]["peak_mb"]
        lines += ["", f"Goal: a vmapped value_and_grad over 1024 candidates under "
                  f"1 GB — read as 1 GiB (1024 MB here: MB = 2^20 bytes throughout): "
                  f"{'MET' if pk < 1024 else 'NOT MET'}, process peak {pk:.0f} MB "
                  f"({pk * 2**20 / 1e9:.2f} x 10^9 bytes) with remat and the package's "
                  f"options, imports and compilation included."]
    lines.append("")
    for b in a.batch:
        off, on = (next(r for r in rows if r["batch"] == b and r["remat"] is m
                        and r.get("options") == "package") for m in (False, True))
        gv, gr = np.asarray(off["grad"]), np.asarray(on["grad"])
        dv = np.max(np.abs(np.asarray(off["value"]) - np.asarray(on["value"])))
        dg = np.max(np.abs(gv - gr)) / max(np.max(np.abs(gv)), 1e-300)
        lines.append(f"- B = {b}: values differ by at most {dv:.2e}, gradients by "
                     f"{dg:.2e} relative to their largest entry (first 8 candidates).")
        for d in (r for r in rows if r["batch"] == b and r.get("options") == "XLA default"):
            gd = np.asarray(d["grad"])
            dvd = np.max(np.abs(np.asarray(d["value"]) - np.asarray(on["value"])))
            dgd = np.max(np.abs(gd - gr)) / max(np.max(np.abs(gr)), 1e-300)
            lines.append(f"- B = {b}, remat, XLA default options against the package's: "
                         f"values differ by at most {dvd:.2e}, gradients by {dgd:.2e} "
                         f"relative.")
    lines += ["", "Timings under a load above ~2 are indicative only.", ""]
    atomic_write_text(OUT, "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
