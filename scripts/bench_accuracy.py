"""Accuracy against cost: fixed-step RK4 and the error-controlled solver (diffrax Dopri8).

What is measured (thesis §3.3 integration): 9-link free swings of
``DURATION`` s in float64 from ``POSES`` random poses uniform within the joint ranges
(the holding link within ±π), at rest, no torque — the runs where the legs whip to
100–300 rad/s. Every engine returns the same :class:`jaxbrach.Trajectory` on the same
sample grid (every ``DEFAULT_DT``; RK4 at a finer step is sampled every step, so it
returns more samples). Per engine:

* drift: max over the poses of ``max_t |E(t) − E(0) − W(t)| / max_t E_K``
  (``experiments._accuracy.work_energy_residual``, W = 0 here);
* wall time of one call = the ``POSES`` rollouts one after the other (jitted, compiled
  before timing), in rounds interleaved with every other engine (order rotated per
  round); min and median; ratios to the reference engine ``rk4 dt`` (RK4 at the default
  step) by min and by median; process cpu/wall of each call. A ratio is printed
  **invalid** when the reference's median cpu/wall is below 0.8 (it did not get its core:
  one XLA CPU program runs the scan on one core).

Usage::

    python scripts/bench_accuracy.py           # writes results/bench/accuracy.md
    python scripts/bench_accuracy.py --quick   # 2 poses, 0.4 s, 2 rounds (smoke run)
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxbrach  # noqa: E402
from jaxbrach.experiments._accuracy import work_energy_residual  # noqa: E402
from jaxbrach.io import (  # noqa: E402
    Timed,
    got_cores,
    machine_lines,
    md_table,
    ratio_text,
    rotated,
    written,
)

ROOT = Path(__file__).resolve().parents[1]
SEED = 12


def random_poses(model, k: int, seed: int) -> np.ndarray:
    lo, hi = np.asarray(model.angle_lower), np.asarray(model.angle_upper)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(k, model.n))


class Engine:
    def __init__(self, name: str, run):
        self.name, self.run = name, run
        self.times: list[float] = []
        self.cpu: list[float] = []
        self.first = 0.0
        self.trajs = None

    def call(self) -> None:
        with Timed() as t:
            self.trajs = self.run()
        self.times.append(t.wall_s)
        self.cpu.append(t.cpu_wall)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 poses, 0.4 s, 2 rounds")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "accuracy.md"))
    args = ap.parse_args(argv)
    n_poses, duration, rounds = (2, 0.4, 2) if args.quick else (4, 1.2, 5)
    dt = jaxbrach.DEFAULT_DT
    model = jaxbrach.load_model("nine_link")
    poses = random_poses(model, n_poses, SEED)
    load0 = os.getloadavg()

    def rk4(step):
        def run():
            return [jax.block_until_ready(jaxbrach.simulate(model, q, solver=jaxbrach.RK4(step),
                                                            duration=duration))
                    for q in poses]
        return run

    def adaptive(rtol):
        def run():
            return [jax.block_until_ready(jaxbrach.simulate(
                model, q, solver=jaxbrach.Adaptive(rtol, dt=dt), duration=duration))
                for q in poses]
        return run

    engines = [Engine("rk4 dt", rk4(dt))]
    engines += [Engine(f"rk4 dt/{k}", rk4(dt / k)) for k in (2, 4, 8)]
    engines += [Engine(f"adaptive rtol {r:.0e}", adaptive(r))
                for r in (1e-6, 1e-8, 1e-10, 1e-11, 1e-12)]
    for e in engines:
        e.call()
        e.first = e.times.pop()
        e.cpu.pop()
        print(f"{e.name}: first call (with compilation) {e.first:.2f} s", flush=True)
    for r in range(rounds):
        for e in rotated(engines, r):
            e.call()
        print(f"round {r + 1}/{rounds} done", flush=True)
    load1 = os.getloadavg()

    ref = engines[0]
    ref_med, ref_min = statistics.median(ref.times), min(ref.times)
    ref_cpu = statistics.median(ref.cpu)
    valid = got_cores(ref_cpu)
    rows = []
    for e in engines:
        drift = max(work_energy_residual(model, tr)["relative_to_peak_kinetic"]
                    for tr in e.trajs)
        med = statistics.median(e.times)
        ratios = [ratio_text(x, valid) for x in (min(e.times) / ref_min, med / ref_med)]
        qd_max = max(float(np.abs(np.asarray(tr.qd)).max()) for tr in e.trajs)
        rows.append([e.name, f"{drift:.2e}", f"{min(e.times) / n_poses * 1e3:.1f}",
                     f"{med / n_poses * 1e3:.1f}", *ratios, f"{statistics.median(e.cpu):.2f}",
                     f"{e.first:.1f}", f"{qd_max:.0f}"])
    table = md_table(["engine", "drift (of peak E_K)", "min ms/rollout", "median ms/rollout",
                      "min / rk4 dt min", "median / rk4 dt median", "cpu/wall", "first call s",
                      "max abs qd rad/s"], rows)
    md = f"""# Integration accuracy against cost: RK4 and the adaptive solver

Generated by `python scripts/bench_accuracy.py{' --quick' if args.quick else ''}` — do not
edit.

Workload: the 9-link model, {duration} s free swings in float64 from {n_poses} random poses
uniform within the joint ranges (seed {SEED}), at rest, no torque. Drift: max over the poses of
max_t |E(t) − E(0) − W(t)| / max_t E_K. Wall time per rollout = one call (the {n_poses}
rollouts in turn) / {n_poses}, over {rounds} rounds interleaved with every engine; ratios:
against the reference `rk4 dt` (dt = {dt} s), fastest call to fastest call and median to
median, **invalid** when the
reference's median cpu/wall is below 0.8. First call includes compilation (the adaptive
engines share one compiled program: rtol is an argument). `adaptive` is
`simulate(..., solver=Adaptive(r, dt=dt))`: diffrax Dopri8 with a PID controller,
atol = rtol, sampled every {dt} s.

{chr(10).join(machine_lines(load0, load1))}
- reference cpu/wall {ref_cpu:.2f} ({'valid' if valid else 'ratios invalid'})

{table}
"""
    print(written(args.out, md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
