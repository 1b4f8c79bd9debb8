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
* SPD solve study (batch 1024, after the main rounds): the same rollout with
  ``jnp.linalg.solve`` (LU) monkeypatched in for the unrolled Cholesky
  ``jaxbrach.dynamics._dynamics.tree_cholesky_solve``, timed interleaved with the
  Cholesky version in a *subprocess* with a timeout: in jaxlib 0.10.2 on this
  2-core machine the batched LAPACK ``getrf`` custom call inside ``lax.scan``
  intermittently deadlocks the XLA CPU thread pool (all threads parked in
  ``jax::ParallelBatchMap`` -> ``BlockingCounter::Wait``), so a hung attempt is
  killed, counted and retried;
* ``jax f32 2 dev`` / ``jax f64 2 dev`` (batch >= 64): the same program with the
  batch sharded over two host devices (``--xla_force_host_platform_device_count=2``),
  because one XLA CPU program runs this scan on one core while MuJoCo's pool uses
  both; not part of the targets, which are stated for the plain engines;
* ``mujoco 1 thr`` / ``mujoco 2 thr``: ``mujoco.rollout.Rollout`` (C engine, RK4,
  same dt) on the model from ``jaxbrach.mjcf.export_mjcf``.

Reported: min and median rollouts/s over all timed calls (each call is one batch;
rollouts/s = batch / seconds), the ratio jax / ``mujoco 2 thr`` (by median), and
compile time = first call minus median steady call. Targets: float64 batched
>= MuJoCo 2 threads, float32 >= 2x it (batch >= 64), first compile < 20 s.

Usage::

    python scripts/bench_rollout.py            # full run, writes results/bench/rollout.md
    python scripts/bench_rollout.py --quick    # smoke run (batches 1 and 64, 2 rounds)
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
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
from jaxbrach.io import atomic_write_text  # noqa: E402
from jaxbrach.io._machine import machine_info as _machine_info  # noqa: E402
from jaxbrach.mjcf import export_mjcf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "experiments" / "free_swing_nine_link.toml"
DURATION = 1.2  # s
SPREAD = 0.01   # rad, per-rollout perturbation of the starting pose
MIN_CALL_S = 0.3  # each timed sample repeats small batches up to about this long


def machine_info() -> dict:
    return _machine_info(mujoco=mujoco.__version__)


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
        """Run once; returns wall seconds and records process CPU seconds / wall seconds
        (all threads: ~2 when two cores really worked, ~1 when one did)."""
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        t = time.perf_counter()
        self.result = self.run()
        wall = time.perf_counter() - t
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        self.cpu_ratio.append(cpu / wall)
        return wall


def jax_engine(model, q0: np.ndarray, n_steps: int, dtype, name: str, solve=None,
               shard: bool = False) -> Engine:
    """``jit(vmap(simulate))`` compiled ahead of time, so that each engine keeps its own
    executable (the patched solve cannot leak into, or be lost from, another engine).
    ``first`` = trace + compile + first run, what a plain ``jax.jit`` first call costs."""
    m = model.astype(dtype)
    x = jnp.asarray(q0, dtype)
    if shard:  # split the batch over the host devices: XLA runs one half per core
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        mesh = Mesh(np.array(jax.devices()), ("batch",))
        x = jax.device_put(x, NamedSharding(mesh, PartitionSpec("batch")))

    def one(q):
        return jaxbrach.simulate(m, q, n_steps=n_steps)

    original = dyn.tree_cholesky_solve
    jax.clear_caches()  # no inner jaxpr traced with the other solve may be reused
    if solve is not None:
        dyn.tree_cholesky_solve = lambda H, b, parents: solve(H, b)
    try:
        jaxpr = str(jax.make_jaxpr(jax.vmap(one))(x))
        t = time.perf_counter()
        compiled = jax.jit(jax.vmap(one)).lower(x).compile()
        result = jax.block_until_ready(compiled(x))
        first = time.perf_counter() - t
    finally:
        dyn.tree_cholesky_solve = original
        jax.clear_caches()
    if dtype == jnp.float32:  # (the jaxpr has weak-typed f64 literals; XLA folds them)
        assert "f64" not in compiled.as_text(), "the float32 rollout computes in float64"
        assert result.q.dtype == jnp.float32
    has_lu = "lu_pivots_to_permutation" in jaxpr or " lu[" in jaxpr or "= lu " in jaxpr
    assert has_lu == (solve is not None), f"{name}: the patched solve is not in the program"

    def run():
        return jax.block_until_ready(compiled(x))

    eng = Engine(name, len(q0), run, "jax")
    eng.first, eng.result = first, result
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
        order = engines[r % len(engines):] + engines[:r % len(engines)]
        for e in order:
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


SOLVE_TIMEOUT_S = 120  # s; a finishing attempt takes under a minute (5 rounds at batch 1024)
SOLVE_ATTEMPTS = 3


def solve_worker(dname: str, batch: int, rounds: int) -> None:
    """Subprocess body: Cholesky vs LU rollouts, interleaved; prints one JSON line."""
    import json

    dtype = {"f32": jnp.float32, "f64": jnp.float64}[dname]
    model = jaxbrach.load_model("nine_link")
    n_steps = int(round(DURATION / jaxbrach.DEFAULT_DT))
    rng = np.random.default_rng(8_1)
    q0 = (load_pose() + rng.normal(0.0, SPREAD, (batch, model.n)))

    def lu_solve(H, b):
        return jnp.linalg.solve(H, b)

    engs = [jax_engine(model, q0, n_steps, dtype, "cholesky"),
            jax_engine(model, q0, n_steps, dtype, "lu", solve=lu_solve)]
    timed_rounds(engs, rounds, lambda msg: None)
    print(json.dumps({e.name: {"first": e.first, "times": e.times} for e in engs}), flush=True)


def run_solve_worker(dname: str, batch: int, rounds: int) -> dict | None:
    """Run :func:`solve_worker` in a subprocess; ``None`` if it hung (timed out)."""
    import json
    import subprocess

    cmd = [sys.executable, str(Path(__file__).resolve()), "--solve-worker", dname,
           str(batch), str(rounds)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=SOLVE_TIMEOUT_S,
                             check=True)
    except subprocess.TimeoutExpired:
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: batches 1, 64; 2 rounds")
    ap.add_argument("--rounds", type=int, default=None, help="timed rounds (default 5, quick 2)")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "rollout.md"))
    ap.add_argument("--solve-worker", nargs=3, metavar=("DTYPE", "BATCH", "ROUNDS"),
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.solve_worker:
        d, b, r = args.solve_worker
        solve_worker(d, int(b), int(r))
        return 0
    batches = (1, 64) if args.quick else (1, 64, 1024)
    rounds = args.rounds or (2 if args.quick else 5)
    solve_batch = 64 if args.quick else 1024

    def log(msg):
        print(msg, flush=True)

    info = machine_info()
    load0 = os.getloadavg()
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
    for b in batches:
        q0 = q_all[:b]
        for dtype, label in ((jnp.float32, "jax f32"), (jnp.float64, "jax f64")):
            log(f"compiling {label} batch {b}")
            engines.append(jax_engine(model, q0, n_steps, dtype, label))
            log(f"  first call {engines[-1].first:.2f} s")
        if b >= 64 and len(jax.devices()) >= 2:
            for dtype, label in ((jnp.float32, "jax f32 2 dev"), (jnp.float64, "jax f64 2 dev")):
                log(f"compiling {label} batch {b}")
                engines.append(jax_engine(model, q0, n_steps, dtype, label, shard=True))
                log(f"  first call {engines[-1].first:.2f} s")
        for nt in (1, 2):
            engines.append(mujoco_engine(mj, q0, n_steps, nt, f"mujoco {nt} thr"))
    log(f"setup {time.perf_counter() - t_setup:.1f} s; timing {rounds} rounds")
    timed_rounds(engines, rounds, log)
    load1 = os.getloadavg()

    # agreement of the engines (float64 jax vs MuJoCo) on the last step of the largest batch
    big = max(batches)
    ej = next(e for e in engines if e.name == "jax f64" and e.batch == big)
    em = next(e for e in engines if e.name == "mujoco 2 thr" and e.batch == big)
    q_jax = np.asarray(ej.result.q[:, -1])
    q_mj = em.result[:, -1, 1:1 + model.n]
    agree = float(np.abs(q_jax - q_mj).max())
    ef = next(e for e in engines if e.name == "jax f32" and e.batch == big)
    f32_err = float(np.abs(np.asarray(ef.result.q[:, -1], np.float64) - q_jax).max())

    # ---- table
    def find(name, b):
        return next(e for e in engines if e.name == name and e.batch == b)

    def compile_s(e):
        return e.first - statistics.median(e.times)

    lines = ["| batch | engine | min rollouts/s | median rollouts/s | max rollouts/s "
             "| median / mujoco 2 thr | cpu/wall | first call s | compile s |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for e in engines:
        lo, md_, hi = rates(e)
        ratio = md_ / rates(find("mujoco 2 thr", e.batch))[1]
        comp = f"{compile_s(e):.2f}" if e.kind == "jax" else "-"
        lines.append(f"| {e.batch} | {e.name} | {fmt_rate(lo)} | {fmt_rate(md_)} | "
                     f"{fmt_rate(hi)} | {ratio:.2f} | {statistics.median(e.cpu_ratio):.2f} | "
                     f"{e.first:.2f} | {comp} |")
    table = "\n".join(lines)

    # ---- targets (batch >= 64)
    tb = [b for b in batches if b >= 64]
    verdicts = []
    for label, factor in (("jax f64", 1.0), ("jax f32", 2.0)):
        for which, k in (("median", 1), ("min", 0)):
            r = {b: rates(find(label, b))[k] / rates(find("mujoco 2 thr", b))[k] for b in tb}
            verdicts.append((f"{label} >= {factor:g}x MuJoCo 2 threads, batch >= 64, by {which} "
                             "rollouts/s", all(v >= factor for v in r.values()),
                             ", ".join(f"batch {b}: {v:.2f}x" for b, v in r.items())))
        # conservative: against twice MuJoCo's single-thread median, i.e. perfect 2-core
        # scaling, whatever share of the second core the shared machine gave the pool
        r = {b: rates(find(label, b))[1] / (2 * rates(find("mujoco 1 thr", b))[1]) for b in tb}
        verdicts.append((f"  conservative: {label} >= {factor:g}x (2 x MuJoCo 1 thread), median",
                         all(v >= factor for v in r.values()),
                         ", ".join(f"batch {b}: {v:.2f}x" for b, v in r.items())))
    jx = [e for e in engines if e.kind == "jax"]
    worst = max(jx, key=lambda e: e.first)
    verdicts.append(("first compile < 20 s", worst.first < 20.0,
                     f"worst first call (trace + compile + one run) {worst.first:.2f} s "
                     f"({worst.name}, batch {worst.batch}); worst compile "
                     f"{max(compile_s(e) for e in jx):.2f} s"))
    vlines = [f"- **{'MET' if ok else 'NOT MET'}**: {what} — {detail}"
              for what, ok, detail in verdicts]
    mj2_cpu = {b: statistics.median(find("mujoco 2 thr", b).cpu_ratio) for b in tb}
    vlines.append("- MuJoCo 2 threads got cpu/wall " + ", ".join(
        f"{v:.2f} at batch {b}" for b, v in mj2_cpu.items())
        + (" (< 1.6: the second core was busy with other jobs part of the time, so the "
           "conservative lines are the fairer ones)" if min(mj2_cpu.values()) < 1.6 else ""))

    # ---- solve comparison (subprocesses, after the main rounds)
    sl = []
    for d in ("f32", "f64"):
        log(f"solve study {d}, batch {solve_batch}")
        res, hangs = None, 0
        for _attempt in range(SOLVE_ATTEMPTS):
            res = run_solve_worker(d, solve_batch, rounds)
            if res is not None:
                break
            hangs += 1
            log(f"  attempt timed out after {SOLVE_TIMEOUT_S} s (hang), retrying")
        if res is None:
            sl.append(f"| {d} | - | - | - | - | - | {hangs}/{SOLVE_ATTEMPTS} hung |")
            continue
        ch, lu = res["cholesky"], res["lu"]
        rc = solve_batch / statistics.median(ch["times"])
        rl = solve_batch / statistics.median(lu["times"])
        sl.append(f"| {d} | {fmt_rate(rc)} | {fmt_rate(rl)} | {rc / rl:.2f}x | "
                  f"{ch['first'] - statistics.median(ch['times']):.2f} | "
                  f"{lu['first'] - statistics.median(lu['times']):.2f} | "
                  f"{hangs} hung of {hangs + 1} |")

    md = f"""# Rollout throughput: jaxbrach vs MuJoCo (9-link free swing)

Generated by `python scripts/bench_rollout.py{' --quick' if args.quick else ''}` — do not edit.

Workload: the 9-link model (configs/models/nine_link.toml), {DURATION} s free swing
(thesis §8.1) at dt = {dt} s, i.e. {n_steps} RK4 steps (thesis §3.3), no torque, from the
pose of configs/experiments/free_swing_nine_link.toml + N(0, {SPREAD} rad) per joint,
at rest; every step's state is returned by every engine. jax: `jax.jit(jax.vmap(simulate))`
over the initial poses; MuJoCo: `mujoco.rollout.Rollout(nthread=k)` on
`jaxbrach.mjcf.export_mjcf(model)` (RK4, same dt, output preallocated).
{rounds} interleaved rounds; each timed call is one batch (small batches repeated up to
~{MIN_CALL_S} s per round); rollouts/s = batch / call time: "min" from the slowest call,
"median" from the median call, "max" from the fastest. Compile = first call − median call.
cpu/wall = process CPU time / wall time of a call (median): ~1 for one busy core, ~2 for two.

## Machine

- CPU: {info['cpu']}, {info['cores']} logical cores, backend {info['jax_backend']}
- {info['platform']}, Python {info['python']}
- jax {info['jax']}, jaxlib {info['jaxlib']}, mujoco {info['mujoco']}, numpy {info['numpy']}
- load average (1, 5, 15 min) at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, at end
  {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} (shared machine: other jobs were running)

## Results

{table}

Sanity: after {DURATION} s, max |q_jax f64 − q_mujoco| over the batch of {big} =
{agree:.1e} rad; max |q_jax f32 − q_jax f64| = {f32_err:.1e} rad.

## Targets

{chr(10).join(vlines)}

## SPD solve: unrolled Cholesky vs `jnp.linalg.solve` (batch {solve_batch})

`jaxbrach.dynamics._dynamics.tree_cholesky_solve` monkeypatched to `jnp.linalg.solve` (LU with
pivoting, a batched LAPACK `getrf` + 2 `trsm` custom calls per dynamics evaluation) while
tracing; both timed interleaved, {rounds} rounds, in a fresh subprocess per dtype (median
rollouts/s). A subprocess that does not finish in {SOLVE_TIMEOUT_S} s is killed and counted
as hung: the batched LAPACK custom call intermittently deadlocks XLA's CPU thread pool here
(jaxlib 0.10.2, 2 cores; gdb shows both pool threads parked in `jax::ParallelBatchMap` ->
`BlockingCounter::Wait` under `lapack_dgetrf_ffi`, the main thread in `block_until_ready`).

| dtype | Cholesky rollouts/s | LU rollouts/s | Chol. / LU | compile Chol. s | compile LU s | runs |
|---|---:|---:|---:|---:|---:|---|
{chr(10).join(sl)}
"""
    atomic_write_text(args.out, md)
    print(md)
    print(f"wrote {args.out}")
    for e in engines:
        if e.kind == "mujoco":
            e.pool.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
