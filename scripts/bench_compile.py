"""Compile and run time of ``simulate`` under jit: today's dynamics against the previous ones.

What is measured, for the 3-link and the 9-link model, 240 RK4 steps at ``DEFAULT_DT``
from the shipped free-swing pose (float64):

* ``fwd``: ``jit(simulate)`` of one rollout; ``fwd b64``: ``jit(vmap(simulate))`` of 64;
* ``vag``: ``jit(value_and_grad(loss))`` of one rollout with ``remat=True``, ``loss`` the
  sum of squares of the final state, differentiated with respect to the initial pose;
  ``vag b64``: the same vmapped over 64 poses. The ``vag`` cases compile with the options of
  the package's gradient programs (``jaxbrach.backend.gradient_options``: XLA's LLVM IR
  emitters on CPU), the ``fwd`` cases with XLA's defaults, as the package does.

Each is traced and lowered (``jax.jit(f).lower``), compiled (``Lowered.compile``) and run
(median of 3 steady calls); wall time and process CPU time (all threads) are reported for
compile, and the program's size: ops in the lowered StableHLO, instructions and fused
kernels in the optimized HLO. Variants (formulations of ``forward_dynamics``), applied
while tracing only, interleaved in the same rounds: ``today`` (the package) and ``prev``
(the n x n formulation of libm sin/cos at revision ``--previous REV``, default
``PREVIOUS``, checked out from git by ``jaxbrach.io.module_at_revision``; skipped with a
note where the checkout lacks it, e.g. a shallow clone); on request
(``--variants today,prev,no jvp,no solve jvp``) also ``no jvp`` (today's without the
``custom_jvp`` of ``link_trig``) and ``no solve jvp`` (today's without that of the tree
solve).

Usage::

    python scripts/bench_compile.py                 # writes results/bench/compile.md
    python scripts/bench_compile.py --rounds 1 --out /tmp/c.md
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxbrach  # noqa: E402
import jaxbrach.sim._integrate as integ  # noqa: E402
from jaxbrach.backend import gradient_options  # noqa: E402
from jaxbrach.io import (  # noqa: E402
    Timed,
    machine_lines,
    md_table,
    module_at_revision,
    written,
)

ROOT = Path(__file__).resolve().parents[1]
N_STEPS = 240
BATCH = 64
CASES = ("fwd", "fwd b64", "vag", "vag b64")
PREVIOUS = "5a9824b"  # the last revision with the n x n formulation of libm sin/cos


def _patched(module: str, attr: str, *args, **kwargs):
    """Today's ``forward_dynamics`` with ``module.attr``, a ``custom_jvp`` function,
    replaced by its undecorated self (JAX differentiates what the rule stood for)."""
    import importlib

    mod = importlib.import_module(module)
    orig = getattr(mod, attr)
    setattr(mod, attr, orig.fun)
    try:
        return jaxbrach.forward_dynamics(*args, **kwargs)
    finally:
        setattr(mod, attr, orig)


def _without_custom_jvp(*args, **kwargs):
    """Without ``link_trig``'s rule: JAX differentiates the angle-addition products."""
    return _patched("jaxbrach.dynamics._dynamics", "link_trig", *args, **kwargs)


def _without_solve_jvp(*args, **kwargs):
    """Without the tree solve's rule: JAX differentiates the factorisation."""
    return _patched("jaxbrach.dynamics._linalg", "_tree_solve", *args, **kwargs)


def variants(previous: str) -> dict:
    """Name -> ``forward_dynamics`` replacement (None: today's); ``prev`` only if
    revision ``previous`` is in this checkout."""
    out = {"today": None, "no jvp": _without_custom_jvp, "no solve jvp": _without_solve_jvp}
    mod, note = module_at_revision(previous, "dynamics._dynamics")
    print(f"prev: {note}", flush=True)
    if mod is not None:
        out["prev"] = mod.forward_dynamics
    return out


def program(model, case: str):
    """(function, argument) of one case."""
    pose = jnp.asarray(model_pose(model.name))
    q0 = pose + 0.01 * jnp.asarray(np.random.default_rng(1).normal(size=(BATCH, model.n)))

    def fwd(q):
        return jaxbrach.simulate(model, q, n_steps=N_STEPS)

    def loss(q):
        tr = jaxbrach.simulate(model, q, n_steps=N_STEPS, remat=True)
        return jnp.sum(tr.q[-1] ** 2) + jnp.sum(tr.qd[-1] ** 2)

    vag = jax.value_and_grad(loss)
    return {"fwd": (fwd, pose), "fwd b64": (jax.vmap(fwd), q0),
            "vag": (vag, pose), "vag b64": (jax.vmap(vag), q0)}[case]


def _options_text(opts: dict) -> str:
    return ", ".join(f"`{k}={v}`" for k, v in opts.items()) or "none on this backend"


def model_pose(name: str) -> np.ndarray:
    from jaxbrach._toml import read_toml

    t = read_toml(ROOT / "configs" / "experiments" / f"free_swing_{name}.toml")
    return np.radians(np.asarray(t.table("initial").numbers("pose_deg"), float))


def measure(model, case: str, fd) -> dict:
    """Trace, lower, compile and run one case with ``forward_dynamics`` replaced by ``fd``."""
    fn, x = program(model, case)
    orig = integ.forward_dynamics
    jax.clear_caches()
    if fd is not None:
        integ.forward_dynamics = fd
    try:
        opts = gradient_options() if case.startswith("vag") else {}
        with Timed() as lower:
            lowered = jax.jit(fn, compiler_options=opts).lower(x)
        with Timed() as comp:
            compiled = lowered.compile()
    finally:
        integ.forward_dynamics = orig
        jax.clear_caches()
    out = jax.block_until_ready(compiled(x))
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(compiled(x))
        runs.append(time.perf_counter() - t)
    hlo = compiled.as_text()
    return {"lower_s": lower.wall_s, "lower_cpu": lower.cpu_s, "compile_s": comp.wall_s,
            "compile_cpu": comp.cpu_s, "run_s": statistics.median(runs),
            "stablehlo_ops": sum(1 for line in lowered.as_text().splitlines() if " = " in line),
            "hlo_instr": sum(1 for line in hlo.splitlines() if " = " in line),
            "fusions": len(re.findall(r"= \S+ fusion\(", hlo)),
            "out": out}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--models", default="three_link,nine_link")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--variants", default="today,prev")
    ap.add_argument("--previous", default=PREVIOUS, metavar="REV",
                    help=f"revision of the 'prev' variant (default {PREVIOUS})")
    ap.add_argument("--extra", action="append", default=[], metavar="NAME=MODULE:FUNC",
                    help="one more forward_dynamics to compare (an importable function)")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "compile.md"))
    args = ap.parse_args(argv)
    allv = variants(args.previous)
    for spec in args.extra:
        import importlib

        name, target = spec.split("=")
        mod, func = target.split(":")
        allv[name] = getattr(importlib.import_module(mod), func)
    names = [v for v in args.variants.split(",") if v in allv or v != "prev"]
    models = {m: jaxbrach.load_model(m) for m in args.models.split(",")}
    cases = args.cases.split(",")
    load0 = os.getloadavg()
    res: dict = {}
    for r in range(args.rounds):
        for m, model in models.items():
            for case in cases:
                order = names if r % 2 == 0 else names[::-1]
                for v in order:
                    d = measure(model, case, allv[v])
                    res.setdefault((m, case, v), []).append(d)
                    print(f"round {r + 1} {m} {case} {v}: lower {d['lower_s']:.2f} s, compile "
                          f"{d['compile_s']:.2f} s (cpu {d['compile_cpu']:.2f}), run "
                          f"{d['run_s'] * 1e3:.1f} ms, stablehlo {d['stablehlo_ops']}, hlo "
                          f"{d['hlo_instr']}, fusions {d['fusions']}", flush=True)
    load1 = os.getloadavg()

    def med(key, m, case, v):
        return statistics.median(d[key] for d in res[m, case, v])

    def mn(key, m, case, v):
        return min(d[key] for d in res[m, case, v])

    rows = []
    for m in models:
        for case in cases:
            for v in names:
                d = res[m, case, v][0]
                rows.append([m, case, v, f"{mn('lower_s', m, case, v):.2f} / "
                             f"{med('lower_s', m, case, v):.2f}",
                             f"{mn('compile_s', m, case, v):.2f} / "
                             f"{med('compile_s', m, case, v):.2f}",
                             f"{med('compile_cpu', m, case, v):.2f}",
                             f"{med('run_s', m, case, v) * 1e3:.1f}", d["stablehlo_ops"],
                             d["hlo_instr"], d["fusions"]])
    table = md_table(["model", "case", "variant", "lower s (min / med)", "compile s (min / med)",
                      "compile cpu s (med)", "run ms (med)", "StableHLO ops", "HLO instr",
                      "fusions"], rows, left=3)
    ratio = []
    if "prev" in names and "today" in names:
        for m in models:
            for case in cases:
                tot = {v: med("lower_s", m, case, v) + med("compile_s", m, case, v)
                       for v in ("today", "prev")}
                run = med("run_s", m, case, "today") / med("run_s", m, case, "prev")
                a = jax.tree_util.tree_leaves(res[m, case, "today"][0]["out"])
                b = jax.tree_util.tree_leaves(res[m, case, "prev"][0]["out"])
                diff = max(float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
                           for x, y in zip(a, b) if np.asarray(x).dtype.kind == "f"
                           and np.all(np.isfinite(np.asarray(y))))
                ratio.append([m, case, f"{tot['today'] / tot['prev']:.2f}", f"{run:.2f}",
                              f"{diff:.1e}"])
    ratio_table = md_table(["model", "case", "(lower + compile) today / prev, med",
                            "run today / prev, med", "max abs diff of outputs"], ratio,
                           left=2) if ratio else (
        f"(no `prev` rows: revision {args.previous} is not in this checkout)"
        if "prev" not in allv else "")
    opts_text = _options_text(gradient_options())
    md = f"""# Compile and run time of jit(simulate): today's dynamics vs the previous ones

Generated by `python scripts/bench_compile.py` — do not edit. {N_STEPS} RK4 steps, float64,
batch {BATCH} for the `b64` cases; `vag` = `value_and_grad` with `remat=True`, compiled with
the package's gradient options (`jaxbrach.backend.gradient_options`: {opts_text}),
the `fwd` cases with XLA's defaults. Variants
interleaved in {args.rounds} rounds in one process (order alternating per round); `today` is
the package's `forward_dynamics`, `prev` the one at revision {args.previous} (n x n matrices
of libm sin/cos). Compile cpu = process CPU time (all threads) during `Lowered.compile()`.

{chr(10).join(machine_lines(load0, load1))}

{table}

{ratio_table}
"""
    print(written(args.out, md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
