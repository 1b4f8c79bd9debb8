"""Interactive control (thesis §6): time of one edit + re-simulation, and of the redraw.

What is timed, after warm-up, in this one process:

* **edit + re-simulation** -- ``session.raise_point()`` or ``lower_point()`` on a
  random joint and point, then ``session.simulate()``: the session's compiled rollout of
  the 9-link free-swing start (configs/experiments/free_swing_nine_link.toml) over its
  1.0 s at its dt (200 RK4 steps) under the open-loop control points, plus the series the
  editor shows (energies, palm distance, phase, link ends) copied to numpy;
* **baseline** -- the same rollout without the session: ``jaxbrach.simulate(...,
  controller=open_loop, params=cp)`` (its jit cache warm) until ``block_until_ready``;
  interleaved with the edits, round by round;
* **redraw** (separately; Agg, figure 13.5 x 8.6 in at 100 dpi): ``editor.redraw()``
  (update every changing artist after an edit) plus drawing the status panel (which
  the editor blits on a key), one **blitted frame** as the
  ``FuncAnimation`` draws it (restore the axes backgrounds, draw the changing artists,
  blit), and a **full figure draw** (``fig.canvas.draw()``).

Target: edit + re-simulation under 50 ms (median). The control points: 12 per joint
on the eight actuated joints, N(0, 2 N m), seeded.

Usage::

    python scripts/bench_edit.py           # 50 edits, writes results/bench/edit.md
    python scripts/bench_edit.py --quick   # 10 edits, prints only
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import jaxbrach  # noqa: E402
from jaxbrach.control import make_control_points, open_loop  # noqa: E402
from jaxbrach.edit import Editor, EditSession  # noqa: E402
from jaxbrach.experiments import load_experiment  # noqa: E402
from jaxbrach.io import atomic_write_text  # noqa: E402
from jaxbrach.io._machine import machine_info as _machine_info  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "experiments" / "free_swing_nine_link.toml"
OUT = ROOT / "results" / "bench" / "edit.md"
TARGET_S = 0.050


def machine_info() -> dict:
    info = _machine_info(matplotlib=matplotlib.__version__)
    info["backend"] = info["jax_backend"]
    return info


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 edits, no results file")
    args = ap.parse_args()
    n_edits = 10 if args.quick else 50
    load0 = os.getloadavg()
    rng = np.random.default_rng(2006)
    cfg = load_experiment(CONFIG)
    m = cfg.model
    joints = [n for n, a in zip(m.names, m.actuated, strict=True) if a]
    cp = make_control_points(m, joints, 12, (0.0, cfg.duration)).with_points(
        rng.normal(0.0, 2.0, (len(joints), 12)))
    s = EditSession.from_experiment(cfg, cp, source="<bench>")
    t_first = timed(s.simulate)  # compile + first run
    hold = cfg.hold()

    def baseline():
        traj = jaxbrach.simulate(m, cfg.q0, cfg.qd0, dt=cfg.dt, n_steps=s.n_steps,
                                 controller=open_loop, params=s.control_points, hold=hold)
        jax.block_until_ready(traj)

    t_base_first = timed(baseline)

    def edit():
        s.select(int(rng.integers(len(joints))), int(rng.integers(12)))
        s.raise_point() if rng.random() < 0.5 else s.lower_point()
        s.simulate()

    for _ in range(5):  # warm-up
        edit()
        baseline()
    t_edit, t_base = [], []
    for _ in range(n_edits):
        t_edit.append(timed(edit))
        t_base.append(timed(baseline))
    assert s._compiled is not None and s.failed_at == float("inf")

    ed = Editor(s, animate=False)
    canvas = ed.fig.canvas
    canvas.draw()
    arts = ed.frame_artists()
    for a in arts:
        a.set_animated(True)  # as FuncAnimation(blit=True) marks them
    canvas.draw()
    axes = list(dict.fromkeys(a.axes for a in arts))
    bg = {ax: canvas.copy_from_bbox(ax.bbox) for ax in axes}

    def blit_frame():
        for ax in axes:
            canvas.restore_region(bg[ax])
        ed.advance(0.04)
        for a in ed.draw_motion():
            a.axes.draw_artist(a)
        for ax in axes:
            canvas.blit(ax.bbox)

    for a in arts:
        a.set_animated(False)
    for _ in range(3):
        ed.redraw()
        blit_frame()
        canvas.draw()
    n_draw = 5 if args.quick else 20
    t_redraw, t_blit, t_full = [], [], []
    for _ in range(n_draw):
        edit()
        t_redraw.append(timed(lambda: (ed.redraw(), ed.ax_status.draw_artist(ed.status))))
        for a in arts:
            a.set_animated(True)
        t_blit.append(timed(blit_frame))
        for a in arts:
            a.set_animated(False)
        t_full.append(timed(canvas.draw))
    ed.close()
    load1 = os.getloadavg()

    def ms(x):
        return f"{1000 * x:.1f}"

    rows = [("edit + re-simulation (session)", t_edit),
            ("baseline: `jaxbrach.simulate` alone", t_base),
            ("redraw after an edit: `editor.redraw()` + status panel", t_redraw),
            ("redraw: one blitted animation frame", t_blit),
            ("redraw: full figure draw (Agg)", t_full)]
    med = statistics.median(t_edit)
    verdict = "MET" if med < TARGET_S else "NOT MET"
    info = machine_info()
    lines = [
        "# Interactive control: edit + re-simulation time (9-link)", "",
        "Generated by `python scripts/bench_edit.py` -- do not edit.", "",
        "Workload: the 9-link free-swing start of configs/experiments/"
        "free_swing_nine_link.toml,",
        f"{cfg.duration:g} s at dt = {cfg.dt:g} s ({s.n_steps} RK4 steps), open-loop control "
        f"points (8 joints x 12, N(0, 2 N m)). One *edit* = select a random joint and point, "
        f"raise or lower it by the joint's step, `session.simulate()` (the session's "
        f"ahead-of-time compiled rollout plus the editor's series, copied to numpy). "
        f"Baseline = the same rollout by `jaxbrach.simulate` alone, interleaved with the "
        f"edits. {n_edits} edits after 5 warm-up rounds; redraw timings over {n_draw} "
        "edits (Agg, 13.5 x 8.6 in figure at 100 dpi).", "",
        "## Machine", "",
        f"- CPU: {info['cpu']}, {info['cores']} logical cores, backend {info['backend']}",
        f"- {info['platform']}, Python {info['python']}",
        f"- jax {info['jax']}, jaxlib {info['jaxlib']}, numpy {info['numpy']}, matplotlib "
        f"{info['matplotlib']}",
        f"- load average (1, 5, 15 min) at start {' '.join(f'{x:.2f}' for x in load0)}, at end "
        f"{' '.join(f'{x:.2f}' for x in load1)} (shared machine: other jobs were running)", "",
        "## Results", "",
        "| what | median ms | min ms | max ms |", "|---|---:|---:|---:|",
        *[f"| {name} | {ms(statistics.median(t))} | {ms(min(t))} | {ms(max(t))} |"
          for name, t in rows],
        "",
        f"First `simulate()` of the session (compile + run): {t_first:.2f} s; first "
        f"`jaxbrach.simulate` call of the baseline (its own compile): {t_base_first:.2f} s.", "",
        f"**Target: edit + re-simulation under {1000 * TARGET_S:.0f} ms (median): {verdict}** "
        f"(median {ms(med)} ms, min {ms(min(t_edit))} ms; the session costs "
        f"{ms(med - statistics.median(t_base))} ms over the bare rollout, for the series the "
        "editor draws).", "",
        "The editor animates with blitting: after an edit it updates the changed artists "
        "(`redraw`) and the next animation frame shows them, so what the animator waits for "
        "is edit + re-simulation + redraw + one blitted frame; a full figure draw happens "
        "only when the window is exposed or resized.", "",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.quick:
        atomic_write_text(OUT, text)
        print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
