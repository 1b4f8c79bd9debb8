"""Rollout throughput of the 9-link free swing: jaxbrach (jit + vmap) against MuJoCo.

What is timed (thesis §8.1 free swing, §3.3 fixed-step RK4): 1.2 s at
``DEFAULT_DT`` (``round(1.2 s / DEFAULT_DT)`` RK4 steps) of the 9-link model with no
joint torque, from the pose of configs/experiments/free_swing_nine_link.toml
perturbed by N(0, 0.01 rad) per joint and per rollout, at rest. One *rollout* is
one such trajectory; every engine returns every step's state (jaxbrach a full
``Trajectory``, MuJoCo its ``state`` array, preallocated: MuJoCo's best case).

Engines, all in this one process and interleaved in repeated rounds so that the
shared machine's noise falls on all of them alike:

* ``jax f32`` / ``jax f64``: ``jax.jit(jax.vmap(simulate))`` over the initial
  poses, the model cast with ``Model.astype`` (x64 is on; the f32 program is
  checked to contain no f64 value after compilation);
* formulation study (batch 1024, in the same rounds): ``prev f64``, the dynamics before
  the entry-wise formulation (``--previous REV``, default ``PREVIOUS``: n x n matrices of
  ``jnp.sin``/``jnp.cos`` of angle differences), checked out from git
  (``jaxbrach.io.module_at_revision``) and patched into today's integrator; the reference
  today's rollout must reproduce within 1e-12 rad in float64; ``f64 matrix`` / ``f32
  matrix``: the intermediate formulation (``--matrix REV``, default ``MATRIX``: today's
  trigonometry, ``H`` and ``C sin(phi_k - phi_l)`` as n x n arrays); ``f64 no once``:
  today's without ``computed_once``; ``f64 libm`` / ``f32 libm``: today's with XLA's libm
  ``sin``/``cos`` in place of ``dynamics._trig``'s polynomial. Each patch is applied while
  tracing only; a revision missing from the checkout (a shallow clone) is reported and its
  rows skipped;
* ``jax f32 2 dev`` / ``jax f64 2 dev`` (batch >= 64): the same program with the
  batch sharded over two host devices (``--xla_force_host_platform_device_count=2``),
  because one XLA CPU program runs this scan on one core while MuJoCo's pool uses
  both (a 1-D mesh over the batch with ``jax.sharding``);
* ``mujoco 1 thr`` / ``mujoco 2 thr``: ``mujoco.rollout.Rollout`` (C engine, RK4,
  same dt) on the model from ``jaxbrach.mjcf.export_mjcf``.

Reported: min and median rollouts/s over all timed calls (each call is one batch;
rollouts/s = batch / seconds), the ratio jax / ``mujoco 2 thr`` (by median), and
compile time = first call minus median steady call. Goals (batch 1024,
against ``mujoco 2 thr``): on two devices f32 >= 15x, f64 >= 10x; on one device f32 >= 8x,
f64 >= 5x. A ratio is printed **invalid** when the 2-thread MuJoCo reference did not get its
two cores (its median cpu/wall below ``MIN_REF_CPU``); a goal is then "not shown", never met.

Usage::

    python scripts/bench_rollout.py            # full run, writes results/bench/rollout.md
    python scripts/bench_rollout.py --quick    # smoke run (batches 1 and 64, 2 rounds)
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

# two host devices (one per core) for the "2 dev" engines; plain engines use device 0
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                           + " --xla_force_host_platform_device_count=2").strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout as mj_rollout  # noqa: E402

import jaxbrach  # noqa: E402
import jaxbrach.dynamics._dynamics as dyn  # noqa: E402
import jaxbrach.dynamics._trig as trig  # noqa: E402
import jaxbrach.sim._integrate as integ  # noqa: E402
from jaxbrach.io import (  # noqa: E402  # noqa: E402
    Timed,
    machine_lines,
    md_table,
    module_at_revision,
    rotated,
    written,
)
from jaxbrach.mjcf import export_mjcf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "experiments" / "free_swing_nine_link.toml"
DURATION = 1.2  # s
SPREAD = 0.01   # rad, per-rollout perturbation of the starting pose
MIN_CALL_S = 0.3  # each timed sample repeats small batches up to about this long
MIN_REF_CPU = 1.6  # the 2-thread MuJoCo reference must reach this cpu/wall for a valid ratio
GOAL_BATCH = 1024
GOALS = (("jax f32 2 dev", 15.0), ("jax f64 2 dev", 10.0), ("jax f32", 8.0), ("jax f64", 5.0))
PREVIOUS = "5a9824b"  # the last revision with the n x n formulation of libm sin/cos
MATRIX = "79491fc"  # the last revision with H and h as n x n arrays


def load_pose() -> np.ndarray:
    # read the pose without load_free_swing's global precision switch
    from jaxbrach._toml import read_toml

    t = read_toml(CONFIG)
    return np.radians(np.asarray(t.table("initial").numbers("pose_deg"), float))


class Engine:
    """A callable ``run()`` on a fixed batch; ``first`` holds the first call's time."""

    def __init__(self, name: str, batch: int, run, kind: str):
        self.name, self.batch, self.run, self.kind = name, batch, run, kind
        self.first = None
        self.times: list[float] = []
        self.cpu_ratio: list[float] = []
        self.result = None

    def call(self) -> float:
        """Run once; returns wall seconds and records cpu/wall (all threads)."""
        with Timed() as t:
            self.result = self.run()
        self.cpu_ratio.append(t.cpu_wall)
        return t.wall_s


# variant name -> {(module, attribute): replacement} applied while tracing
VARIANTS = {
    None: {},
    "no once": {(dyn, "computed_once"): lambda x: x},
    "libm": {(trig, "_sincos"): lambda x: (jnp.sin(x), jnp.cos(x))},
}


def add_revision(name: str, rev: str, log) -> bool:
    """VARIANTS[name]: the ``forward_dynamics`` of revision ``rev``; False if unavailable."""
    mod, note = module_at_revision(rev, "dynamics._dynamics")
    log(f"{name}: {note}")
    if mod is not None:
        VARIANTS[name] = {(integ, "forward_dynamics"): mod.forward_dynamics}
    return mod is not None


def jax_engine(model, q0: np.ndarray, n_steps: int, dtype, name: str, variant=None,
               shard: bool = False) -> Engine:
    """``jit(vmap(simulate))`` compiled ahead of time, so that each engine keeps its own
    executable (a patched variant cannot leak into, or be lost from, another engine).
    ``first`` = trace + compile + first run, what a plain ``jax.jit`` first call costs."""
    m = model.astype(dtype)
    x = jnp.asarray(q0, dtype)
    if shard:  # split the batch over the host devices: XLA runs one half per core
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        mesh = Mesh(np.array(jax.devices()), ("batch",))
        x = jax.device_put(x, NamedSharding(mesh, PartitionSpec("batch")))

    def one(q):
        return jaxbrach.simulate(m, q, n_steps=n_steps)

    patches = VARIANTS[variant]
    originals = {k: getattr(*k) for k in patches}
    jax.clear_caches()  # no inner jaxpr traced with another variant may be reused
    for (mod, attr), new in patches.items():
        setattr(mod, attr, new)
    try:
        jaxpr = str(jax.make_jaxpr(jax.vmap(one))(x))
        t = time.perf_counter()
        compiled = jax.jit(jax.vmap(one)).lower(x).compile()
        result = jax.block_until_ready(compiled(x))
        first = time.perf_counter() - t
    finally:
        for (mod, attr), old in originals.items():
            setattr(mod, attr, old)
        jax.clear_caches()
    if dtype == jnp.float32:  # (the jaxpr has weak-typed f64 literals; XLA folds them)
        assert "f64" not in compiled.as_text(), "the float32 rollout computes in float64"
        assert result.q.dtype == jnp.float32

    def run():
        return jax.block_until_ready(compiled(x))

    eng = Engine(name, len(q0), run, "jax")
    eng.first, eng.result = first, result
    eng.hlo = compiled.as_text()
    eng.n_div = jaxpr.count(" div ")  # computed_once divides: fewer without it (checked)
    return eng


def mujoco_engine(mj, q0: np.ndarray, n_steps: int, nthread: int, name: str) -> Engine:
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(mj, spec)
    data = mujoco.MjData(mj)
    init = np.zeros((len(q0), nstate))
    for b, q in enumerate(q0):
        mujoco.mj_resetData(mj, data)
        data.qpos[:] = q
        mujoco.mj_getState(mj, data, init[b], spec)
    ctrl = np.zeros((len(q0), n_steps, mj.nu))
    out = np.empty((len(q0), n_steps, nstate))
    pool = mj_rollout.Rollout(nthread=nthread)
    datas = [mujoco.MjData(mj) for _ in range(nthread)]

    def run():
        pool.rollout(mj, datas, init, ctrl, nstep=n_steps, state=out)
        return out

    eng = Engine(name, len(q0), run, "mujoco")
    eng.pool = pool
    eng.first = eng.call()
    return eng


def timed_rounds(engines: list[Engine], rounds: int, log) -> None:
    """Each round calls every engine in turn (order rotated per round)."""
    for r in range(rounds):
        for e in rotated(engines, r):
            est = statistics.median(e.times) if e.times else e.first
            reps = max(1, int(MIN_CALL_S / max(est, 1e-6))) if e.batch < 1024 else 1
            for _ in range(reps):
                e.times.append(e.call())
        log(f"  round {r + 1}/{rounds} done")


def rates(e: Engine) -> tuple[float, float, float]:
    """(min, median, max) rollouts/s over the timed calls."""
    return (e.batch / max(e.times), e.batch / statistics.median(e.times),
            e.batch / min(e.times))


def fmt_rate(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.1f}"


def hlo_stats(text: str) -> tuple[int, int]:
    """(fused kernels, sin/cos evaluations) in a compiled program's text: its libm calls
    (``sine``/``cosine`` ops, each copy in a fused kernel counted)."""
    import re

    kernels = len(re.findall(r"= \S+ fusion\(", text))
    trig = sum(text.count(f" {op}(") for op in ("sine", "cosine"))
    return kernels, trig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: batches 1, 64; 2 rounds")
    ap.add_argument("--rounds", type=int, default=None, help="timed rounds (default 5, quick 2)")
    ap.add_argument("--previous", default=PREVIOUS, metavar="REV",
                    help=f"revision of the 'prev' formulation (default {PREVIOUS})")
    ap.add_argument("--matrix", default=MATRIX, metavar="REV",
                    help=f"revision of the 'matrix' formulation (default {MATRIX})")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "rollout.md"))
    args = ap.parse_args(argv)
    batches = (1, 64) if args.quick else (1, 64, 1024)
    rounds = args.rounds or (2 if args.quick else 5)
    big = max(batches)

    def log(msg):
        print(msg, flush=True)

    load0 = os.getloadavg()
    has_prev = add_revision("prev", args.previous, log)
    has_matrix = add_revision("matrix", args.matrix, log)
    dt = jaxbrach.DEFAULT_DT
    n_steps = int(round(DURATION / dt))
    model = jaxbrach.load_model("nine_link")
    mj = mujoco.MjModel.from_xml_string(export_mjcf(model, dt=dt))
    assert mj.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and mj.opt.timestep == dt
    pose = load_pose()
    rng = np.random.default_rng(8_1)
    q_all = pose + rng.normal(0.0, SPREAD, (max(batches), model.n))

    engines: list[Engine] = []
    t_setup = time.perf_counter()

    def add(q0, dtype, label, **kw):
        log(f"compiling {label} batch {len(q0)}")
        engines.append(jax_engine(model, q0, n_steps, dtype, label, **kw))
        log(f"  first call {engines[-1].first:.2f} s")

    for b in batches:
        q0 = q_all[:b]
        for dtype, label in ((jnp.float32, "jax f32"), (jnp.float64, "jax f64")):
            add(q0, dtype, label)
        if b >= 64 and len(jax.devices()) >= 2:
            for dtype, label in ((jnp.float32, "jax f32 2 dev"), (jnp.float64, "jax f64 2 dev")):
                add(q0, dtype, label, shard=True)
        if b == big:  # the formulation study
            if has_prev:
                add(q0, jnp.float64, "prev f64", variant="prev")
            if has_matrix:
                add(q0, jnp.float64, "f64 matrix", variant="matrix")
                add(q0, jnp.float32, "f32 matrix", variant="matrix")
            if has_matrix and len(jax.devices()) >= 2:
                add(q0, jnp.float64, "f64 matrix 2 dev", variant="matrix", shard=True)
                add(q0, jnp.float32, "f32 matrix 2 dev", variant="matrix", shard=True)
            add(q0, jnp.float64, "f64 no once", variant="no once")
            add(q0, jnp.float64, "f64 libm", variant="libm")
            add(q0, jnp.float32, "f32 libm", variant="libm")
        for nt in (1, 2):
            engines.append(mujoco_engine(mj, q0, n_steps, nt, f"mujoco {nt} thr"))
    if any(e.name == "f64 no once" for e in engines):  # the patch reached the program
        assert (next(e for e in engines if e.name == "f64 no once").n_div
                < next(e for e in engines if e.name == "jax f64" and e.batch == big).n_div)
    log(f"setup {time.perf_counter() - t_setup:.1f} s; timing {rounds} rounds")
    timed_rounds(engines, rounds, log)
    load1 = os.getloadavg()

    def find(name, b=big):
        return next(e for e in engines if e.name == name and e.batch == b)

    # agreement on the last step of the largest batch
    q_jax = np.asarray(find("jax f64").result.q[:, -1])
    q_mj = find("mujoco 2 thr").result[:, -1, 1:1 + model.n]
    agree = float(np.abs(q_jax - q_mj).max())
    f32_err = float(np.abs(np.asarray(find("jax f32").result.q[:, -1], np.float64) - q_jax).max())

    def cpu(e):
        return statistics.median(e.cpu_ratio)

    def ref_ok(b):
        return cpu(find("mujoco 2 thr", b)) >= MIN_REF_CPU

    def compile_s(e):
        return e.first - statistics.median(e.times)

    # ---- table: every ratio with its reference's cpu/wall beside it
    lines = []
    for e in engines:
        lo, md_, hi = rates(e)
        ref = find("mujoco 2 thr", e.batch)
        ratio = md_ / rates(ref)[1]
        rtxt = f"{ratio:.2f}" if ref_ok(e.batch) else f"invalid ({ratio:.2f})"
        comp = f"{compile_s(e):.2f}" if e.kind == "jax" else "-"
        lines.append([e.batch, e.name, fmt_rate(lo), fmt_rate(md_), fmt_rate(hi), rtxt,
                      f"{cpu(ref):.2f}", f"{cpu(e):.2f}", f"{e.first:.2f}", comp])
    table = md_table(["batch", "engine", "min rollouts/s", "median rollouts/s",
                      "max rollouts/s", "median / mujoco 2 thr", "mujoco 2 thr cpu/wall",
                      "cpu/wall", "first call s", "compile s"], lines, left=0)

    # ---- goals at the goal batch
    vlines = []
    if big == GOAL_BATCH:
        ref = find("mujoco 2 thr")
        for label, factor in GOALS:
            r = rates(find(label))[1] / rates(ref)[1]
            if ref_ok(big):
                verdict = "MET" if r >= factor else "NOT MET"
            else:
                verdict = "NOT SHOWN (reference invalid)"
            vlines.append(f"- **{verdict}**: {label} >= {factor:g}x MuJoCo 2 threads at batch "
                          f"{big}, by median — measured {r:.2f}x, MuJoCo 2 thr cpu/wall "
                          f"{cpu(ref):.2f} (valid if >= {MIN_REF_CPU})")
        # what the 2-thread reference would be with both cores: twice its 1-thread rate
        mj1 = rates(find("mujoco 1 thr"))[1]
        vlines.append(f"- Fallback estimate (not a goal verdict): against 2 x MuJoCo 1 thread "
                      f"(perfect 2-core scaling, cpu/wall of the 1-thread run "
                      f"{cpu(find('mujoco 1 thr')):.2f}): " + ", ".join(
                          f"{label} {rates(find(label))[1] / (2 * mj1):.2f}x"
                          for label, _ in GOALS))
    if has_prev:
        prev, new = find("prev f64").result, find("jax f64").result
        err = float(np.abs(np.asarray(new.q) - np.asarray(prev.q)).max())
        err_qd = float(np.abs(np.asarray(new.qd) - np.asarray(prev.qd)).max())
        vlines.append(f"- **{'MET' if err <= 1e-12 else 'NOT MET'}**: float64 batch-{big} "
                      f"rollout agrees with the previous formulation ({args.previous}) within "
                      f"1e-12 rad — max |q - q_prev| over all {n_steps + 1} samples "
                      f"{err:.1e} rad (|qd - qd_prev| {err_qd:.1e} rad/s)")
    else:
        vlines.append(f"- agreement with the previous formulation not shown: revision "
                      f"{args.previous} is not in this checkout")
    jx = [e for e in engines if e.kind == "jax"]
    worst = max(jx, key=lambda e: e.first)
    vlines.append(f"- first call (trace + compile + one run), worst: {worst.first:.2f} s "
                  f"({worst.name}, batch {worst.batch}); worst compile "
                  f"{max(compile_s(e) for e in jx):.2f} s")

    # ---- formulation study
    flines = []
    base = rates(find("jax f64"))[1]
    for name in ("jax f64", "f64 matrix", "f64 libm", "f64 no once", "prev f64", "jax f32",
                 "f32 matrix", "f32 libm", "jax f64 2 dev", "f64 matrix 2 dev", "jax f32 2 dev",
                 "f32 matrix 2 dev"):
        if not any(e.name == name and e.batch == big for e in engines):
            continue
        e = find(name)
        k, trig = hlo_stats(e.hlo)
        flines.append([name, fmt_rate(rates(e)[1]), f"{rates(e)[1] / base:.2f}",
                       f"{cpu(e):.2f}", k, trig, f"{compile_s(e):.2f}"])
    ftable = md_table([f"engine (batch {big})", "median rollouts/s", "vs jax f64", "cpu/wall",
                       "fused kernels", "sin/cos ops in program", "compile s"], flines)

    md = f"""# Rollout throughput: jaxbrach vs MuJoCo (9-link free swing)

Generated by `python scripts/bench_rollout.py{' --quick' if args.quick else ''}` — do not edit.

Workload: the 9-link model (configs/models/nine_link.toml), {DURATION} s free swing
(thesis §8.1) at dt = {dt} s, i.e. {n_steps} RK4 steps (thesis §3.3), no torque, from the
pose of configs/experiments/free_swing_nine_link.toml + N(0, {SPREAD} rad) per joint,
at rest; every step's state is returned by every engine. jax: `jax.jit(jax.vmap(simulate))`
over the initial poses ("2 dev": the batch sharded over two forced host devices, one per
core); MuJoCo: `mujoco.rollout.Rollout(nthread=k)` on `jaxbrach.mjcf.export_mjcf(model)`
(RK4, same dt, output preallocated).
{rounds} interleaved rounds; each timed call is one batch (small batches repeated up to
~{MIN_CALL_S} s per round); rollouts/s = batch / call time: "min" from the slowest call,
"median" from the median call, "max" from the fastest. Compile = first call − median call.
cpu/wall = process CPU time / wall time of a call (median): ~1 for one busy core, ~2 for two.
A ratio is **invalid** when the 2-thread MuJoCo reference of its batch ran below
{MIN_REF_CPU} cpu/wall (it did not get its two cores; the value is shown in brackets).

## Machine

{chr(10).join(machine_lines(load0, load1, mujoco=mujoco.__version__))}

## Results

{table}

Sanity: after {DURATION} s, max |q_jax f64 − q_mujoco| over the batch of {big} =
{agree:.1e} rad; max |q_jax f32 − q_jax f64| = {f32_err:.1e} rad.

## Goals

{chr(10).join(vlines)}

## Formulation: what each trick buys (batch {big}, same rounds)

`prev`: the dynamics at revision {args.previous} (n x n matrices of `jnp.sin`/`jnp.cos`
of angle differences), checked out from git. `jax f64`: today's
`forward_dynamics` (sin and cos of the n absolute angles by `dynamics._trig.sincos`, a
polynomial XLA vectorises, `computed_once`; then entry by entry on the tree's nonzero
entries: the cos/sin of the 24 ancestor pairs' differences by angle addition, `H`, the
right-hand side and the tree Cholesky). `f64 matrix` / `f32 matrix`: the dynamics at
revision {args.matrix} (the same trigonometry, but the n x n matrices `H` and
`C sin(phi_k - phi_l)` as arrays, the Cholesky reading `H`'s entries from the array),
also on 2 devices. `f64 libm` / `f32 libm`:
today's with `jnp.sin`/`jnp.cos` (XLA's scalar libm calls) in place of the polynomial.
`f64 no once`: today's without `computed_once`. Fused kernels and sin/cos ops are
counted in the compiled program's text (`compile().as_text()`, whole program, i.e. the 4
RK4 stages of the loop body): each sin/cos op is one array-wide libm `sine`/`cosine`,
XLA's copies of the same values into several kernels included (0 with the polynomial;
with libm the lean count is 8, one cos and one sin of the n angles per stage).

{ftable}
"""
    print(written(args.out, md))
    for e in engines:
        if e.kind == "mujoco":
            e.pool.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
