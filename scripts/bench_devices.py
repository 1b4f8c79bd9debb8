"""Batched work on one device against the same work split over N host devices
(``jaxbrach.backend.shard_batch``), written to ``results/bench/devices.md``.

One process with ``--xla_force_host_platform_device_count=N``: each case is compiled for
one device (the reference) and for N, and the two are timed interleaved, ``--repeats``
times each. Cases: a greedy decision's candidates (9-link FHC evaluator, B = 10, as
``run_greedy`` calls it, and B = 40, several searches' decisions together) and B = 256
free 9-link rollouts of 400 RK4 steps. Reported: min and median wall time, the speed-up
min(ref) / min(N), and each side's cpu/wall; a speed-up whose sharded side did not get
its cores (cpu/wall below 0.8 N) or whose reference did not get one (below 0.8) is
printed as invalid. The machine's load average is printed beside, and the largest
difference between the two results (the devices' programs see batches of another width,
which XLA may vectorise differently).

    python scripts/bench_devices.py [--devices 2] [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "bench" / "devices.md"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--devices", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={a.devices}")
    sys.path.insert(0, str(ROOT))
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jaxbrach as jb
    from jaxbrach.backend import shard_batch
    from jaxbrach.io import atomic_write_text, got_cores, md_table, timed_call
    from jaxbrach.search._objectives import _fast_costs, rollout
    from jaxbrach.search._problem import load_problem

    n = a.devices
    assert jax.device_count() == n, jax.devices()
    p = load_problem(ROOT / "configs" / "search" / "nine_link.toml", "fhc")
    st = p.stages[0]
    rng = np.random.default_rng(0)
    lim = np.asarray([float(p.model.torque_limit[j]) for j in p.joints])
    x = rng.uniform(-0.1, 0.1, p.shape) * lim[:, None]
    col = 6
    ref = x.copy()
    ref[:, col] = 0.0
    base = jax.jit(lambda q: rollout(p, q, st.i_stop))(ref)
    s = np.int32(min(p.support_start_step(col), st.i_stop))
    fast = _fast_costs(p, st)
    m = p.model
    sim = jax.vmap(lambda q: jb.simulate(m, q, p.qd0, solver=jb.RK4(p.dt), n_steps=400).q[-1])
    cases = []
    for b in (10, 40):
        c = np.repeat(x[None], b, 0)
        c[:, :, col] += np.linspace(-3, 3, b)[:, None]
        cases.append((f"greedy candidates, 9-link FHC, B = {b}", fast, (None,) * 5 + (0,),
                      (base.q, base.qd, base.failed_at, base.work, s, c)))
    q0 = np.asarray(p.q0)[None] + rng.normal(0, 0.05, (256, m.n))
    cases.append(("free rollouts, 9-link, 400 steps, B = 256", sim, 0, (q0,)))
    rows = []
    for name, f, axes, args in cases:
        one, many = shard_batch(f, axes, n_devices=1), shard_batch(f, axes, n_devices=n)
        diff = float(np.max(np.abs(np.asarray(many(*args)) - np.asarray(one(*args)))))
        r = {1: [], n: []}
        for _ in range(a.repeats):
            for k, g in ((1, one), (n, many)):
                r[k].append(timed_call(lambda g=g: jax.block_until_ready(g(*args)))[1])
        row = {"case": name, "load": os.getloadavg()[0], "diff": diff}
        for k in (1, n):
            w = sorted(t.wall_s for t in r[k])
            row[k] = (w[0], w[len(w) // 2], float(np.median([t.cpu_wall for t in r[k]])))
        valid = got_cores(row[1][2]) and got_cores(row[n][2], n)
        row["speedup"] = row[1][0] / row[n][0]
        row["valid"] = valid
        rows.append(row)
        print(row, flush=True)
    lines = ["# One device against N host devices (scripts/bench_devices.py)", "",
             f"CPU, float64, {n} forced host devices in one process, {a.repeats} interleaved "
             f"repeats. Wall times in s; max |N devices - 1 device| of the results.", "",
             md_table(["case", "1 device min / median", "cpu/wall",
                       f"{n} devices min / median", "cpu/wall", "speed-up", "max difference",
                       "load avg"],
                      [[r["case"], f"{r[1][0]:.4f} / {r[1][1]:.4f}", f"{r[1][2]:.2f}",
                        f"{r[n][0]:.4f} / {r[n][1]:.4f}", f"{r[n][2]:.2f}",
                        f"{r['speedup']:.2f}" + ("" if r["valid"] else " **invalid**"),
                        f"{r['diff']:.1e}", f"{r['load']:.1f}"] for r in rows]),
             "", "A speed-up is **invalid** when a side did not get its cores (re-run on a "
             "quiet machine).", ""]
    atomic_write_text(OUT, "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
