"""Interactive control (thesis §6): time of one edit + re-simulation, of the redraw and
of an animation frame, headless and in a real window.

What is timed, after warm-up, in this one process:

* **edit + re-simulation** -- ``session.raise_point()`` or ``lower_point()`` on a
  random joint and point, then ``session.simulate()``: the session's compiled rollout of
  the 9-link free-swing start (configs/experiments/free_swing_nine_link.toml) over its
  1.0 s at its dt (200 RK4 steps) under the open-loop control points, plus the series the
  editor shows (energies, palm distance, phase, link ends) copied to numpy;
* **baseline** -- the same rollout without the session: ``jaxbrach.simulate(...,
  controller=open_loop, params=cp)`` (its jit cache warm) until ``block_until_ready``;
  interleaved with the edits, round by round;
* **drawing** (separately; the animated editor on Agg, figure 13.5 x 8.6 in at 100 dpi):
  ``editor.redraw()`` after an edit (the torque panels' key layer, the status text and
  a frame, blitted), one **animation frame** -- ``editor._tick()``, what the editor's
  timer calls: advance the playback, restore the backgrounds, draw the stick figure,
  state text and cursors, blit (a no-op on Agg: the window's blit cost is in the next
  part) -- 40 ms after the previous one, as at 25 frames a second, and a **full figure
  draw** (``fig.canvas.draw()``, with the layers on top).

And, in a child process on a virtual X screen (``Xvfb``, skipped if it is not installed,
or with ``--no-window``): the editor in a real TkAgg window as ``jaxbrach edit`` opens
it, left to animate; counted in the process over :data:`WINDOW_S` seconds (after
:data:`SETTLE_S` s of start-up draws): frames drawn per second (it asks for 25), the
CPU time of a frame (the timer callback, Tk blits included), the process's CPU share,
the playback played per wall-clock second at speed 1 (1.0 = honest), then five keys
(``a``/``z``) each timed from the key call to its blits done.

Target: edit + re-simulation under 50 ms (median). The control points: 12 per joint
on the eight actuated joints, N(0, 2 N m), seeded.

Usage::

    python scripts/bench_edit.py               # 50 edits + window, writes results/bench/edit.md
    python scripts/bench_edit.py --quick       # 10 edits, no window, prints only
    python scripts/bench_edit.py --no-window   # without the Xvfb part
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

import jaxbrach  # noqa: E402
from jaxbrach.control import make_control_points, open_loop  # noqa: E402
from jaxbrach.edit import Editor, EditSession  # noqa: E402
from jaxbrach.experiments import load_experiment  # noqa: E402
from jaxbrach.io import atomic_write_text, machine_lines, md_table, timed_call  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "experiments" / "free_swing_nine_link.toml"
OUT = ROOT / "results" / "bench" / "edit.md"
TARGET_S = 0.050
FRAME_GAP_S = 0.040  # between timed headless frames: the editor's 25 frames a second
SETTLE_S = 6.0  # window: start-up full draws before counting
WINDOW_S = 10.0  # window: counting
WINDOW_KEYS = "azaza"


def timed(fn) -> float:
    return timed_call(fn)[1].wall_s


def make_session(rng) -> tuple:
    cfg = load_experiment(CONFIG)
    m = cfg.model
    joints = [n for n, a in zip(m.names, m.actuated, strict=True) if a]
    cp = make_control_points(m, joints, 12, (0.0, cfg.duration)).with_points(
        rng.normal(0.0, 2.0, (len(joints), 12)))
    return cfg, joints, EditSession.from_experiment(cfg, cp, source="<bench>")


def frame_step(ed):
    """What the editor's timer calls for one frame."""
    return ed._tick


# --- the window part (child process on Xvfb) ---
def window_child(seconds: float) -> int:
    """In the child (DISPLAY set, MPLBACKEND=TkAgg): animate, count, print one JSON line."""
    matplotlib.use("TkAgg")
    import matplotlib.pyplot as plt

    from jaxbrach.experiments._free_swing import set_precision

    set_precision("float64")
    _cfg, _joints, s = make_session(np.random.default_rng(2006))
    s.simulate()
    ticks: list[float] = []
    played = [0.0]

    class Counted(Editor):
        def _tick(self):
            t = time.perf_counter()
            super()._tick()
            ticks.append(time.perf_counter() - t)

        def advance(self, wall_seconds):
            played[0] += self.session.speed * wall_seconds
            return super().advance(wall_seconds)

    ed = Counted(s)
    res: dict = {"load_start": os.getloadavg()}
    tk = ed.fig.canvas.get_tk_widget()
    mark: dict = {}
    keys: list[float] = []

    def start():
        ticks.clear()
        played[0] = 0.0
        mark.update(t=time.perf_counter(), cpu=time.process_time(), n=ed.n_frames)

    def stop():
        T = time.perf_counter() - mark["t"]
        res.update(seconds=T, frames_per_s=(ed.n_frames - mark["n"]) / T,
                   ticks_per_s=len(ticks) / T, cpu_share=(time.process_time() - mark["cpu"]) / T,
                   tick_ms_median=1000 * statistics.median(ticks),
                   tick_ms_max=1000 * max(ticks), played_per_s=played[0] / T,
                   interval_ms=ed.anim.interval, load_end=os.getloadavg())
        press(0)

    def press(k):
        if k < len(WINDOW_KEYS):
            keys.append(timed(lambda: ed.handle_key(WINDOW_KEYS[k])))
            tk.after(300, press, k + 1)
        else:
            res["key_ms"] = [1000 * x for x in keys]
            print("WINDOW " + json.dumps(res), flush=True)
            ed.close()

    tk.after(int(1000 * SETTLE_S), start)
    tk.after(int(1000 * (SETTLE_S + seconds)), stop)
    plt.show()
    return 0


def window_measure(seconds: float, say=print) -> dict:
    """Start Xvfb, run :func:`window_child` there; its numbers, or ``{"skipped": why}``."""
    if shutil.which("Xvfb") is None:
        return {"skipped": "Xvfb not installed (apt-get install xvfb)"}
    sys.path.insert(0, str(ROOT / "tests"))  # the editor window check's Xvfb helpers
    import _editor_window as ewc

    tmp = Path(tempfile.mkdtemp(prefix="bench_edit_"))
    xvfb, display = ewc.start_xvfb(tmp / "xvfb.log")
    try:
        say(f"window: Xvfb on {display}, {SETTLE_S:g} s settling + {seconds:g} s counting")
        env = {**os.environ, "DISPLAY": display, "MPLBACKEND": "TkAgg"}
        p = subprocess.run([sys.executable, __file__, "--window-child", str(seconds)], env=env,
                           capture_output=True, text=True, timeout=600)
    finally:
        xvfb.kill()
        xvfb.wait()
    for line in p.stdout.splitlines():
        if line.startswith("WINDOW "):
            return json.loads(line.removeprefix("WINDOW "))
    return {"skipped": f"the window run failed (exit {p.returncode}): "
                       + (p.stderr.strip().splitlines() or ["?"])[-1]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 edits, no window, no results file")
    ap.add_argument("--no-window", action="store_true", help="skip the Xvfb window part")
    ap.add_argument("--window-child", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.window_child is not None:
        return window_child(args.window_child)
    matplotlib.use("Agg")
    n_edits = 10 if args.quick else 50
    load0 = os.getloadavg()
    rng = np.random.default_rng(2006)
    cfg, joints, s = make_session(rng)
    m = cfg.model
    t_first = timed(s.simulate)  # compile + first run
    hold = cfg.hold()

    def baseline():
        traj = jaxbrach.simulate(m, cfg.q0, cfg.qd0, solver=jaxbrach.RK4(cfg.dt), n_steps=s.n_steps,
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

    ed = Editor(s, animate=True)  # Agg: the timer never fires; frames are called here
    canvas = ed.fig.canvas
    step = frame_step(ed)

    def frame():
        time.sleep(FRAME_GAP_S)
        return timed(step)

    for _ in range(3):
        ed.redraw()
        frame()
        canvas.draw()
    n_draw = 5 if args.quick else 20
    n_frame = 20 if args.quick else 100
    t_redraw, t_full = [], []
    for _ in range(n_draw):
        edit()
        t_redraw.append(timed(ed.redraw))
        t_full.append(timed(canvas.draw))
    n0 = ed.n_frames
    t_frame = [frame() for _ in range(n_frame)]
    drawn = ed.n_frames - n0
    ed.close()
    load1 = os.getloadavg()
    win = ({"skipped": "--quick / --no-window"} if args.quick or args.no_window
           else window_measure(WINDOW_S))

    def ms(x):
        return f"{1000 * x:.1f}"

    rows = [("edit + re-simulation (session)", t_edit),
            ("baseline: `jaxbrach.simulate` alone", t_base),
            ("redraw after an edit: `editor.redraw()` (key layer, status, frame)", t_redraw),
            ("one animation frame: `editor._tick()` (Agg)", t_frame),
            ("full figure draw (Agg, layers included)", t_full)]
    med = statistics.median(t_edit)
    verdict = "MET" if med < TARGET_S else "NOT MET"
    f_med = statistics.median(t_frame)
    lines = [
        "# Interactive control: edit + re-simulation time, animation frames (9-link)", "",
        "Generated by `python scripts/bench_edit.py` -- do not edit.", "",
        "Workload: the 9-link free-swing start of configs/experiments/"
        "free_swing_nine_link.toml,",
        f"{cfg.duration:g} s at dt = {cfg.dt:g} s ({s.n_steps} RK4 steps), open-loop control "
        f"points (8 joints x 12, N(0, 2 N m)). One *edit* = select a random joint and point, "
        f"raise or lower it by the joint's step, `session.simulate()` (the session's "
        f"ahead-of-time compiled rollout plus the editor's series, copied to numpy). "
        f"Baseline = the same rollout by `jaxbrach.simulate` alone, interleaved with the "
        f"edits. {n_edits} edits after 5 warm-up rounds; redraw timings over {n_draw} "
        f"edits, {n_frame} animation frames {1000 * FRAME_GAP_S:.0f} ms apart (Agg, "
        "13.5 x 8.6 in figure at 100 dpi).", "",
        "## Machine", "", *machine_lines(load0, load1, matplotlib=matplotlib.__version__), "",
        "## Results", "",
        md_table(["what", "median ms", "min ms", "max ms"],
                 [[name, ms(statistics.median(t)), ms(min(t)), ms(max(t))] for name, t in rows]),
        "",
        f"First `simulate()` of the session (compile + run): {t_first:.2f} s; first "
        f"`jaxbrach.simulate` call of the baseline (its own compile): {t_base_first:.2f} s.", "",
        f"**Target: edit + re-simulation under {1000 * TARGET_S:.0f} ms (median): {verdict}** "
        f"(median {ms(med)} ms, min {ms(min(t_edit))} ms; the session costs "
        f"{ms(med - statistics.median(t_base))} ms over the bare rollout, for the series the "
        "editor draws).", "",
        "## Animation", "",
        f"Headless (Agg): an animation frame costs {ms(f_med)} ms (median; "
        f"{drawn}/{n_frame} frames drew, a frame whose sample did not change draws "
        f"nothing), i.e. the drawing alone would allow {1 / f_med:.0f} frames a second; "
        "the window's blits come on top.", "",
    ]
    if "skipped" in win:
        lines += [f"Window (Xvfb, TkAgg): not measured -- {win['skipped']}.", ""]
    else:
        km = win["key_ms"]
        lines += [
            f"Window (Xvfb, TkAgg, `jaxbrach edit`'s figure, counted in the process over "
            f"{win['seconds']:.1f} s after {SETTLE_S:g} s of start-up; load average "
            f"{' '.join(f'{x:.2f}' for x in win['load_start'])} at its start, "
            f"{' '.join(f'{x:.2f}' for x in win['load_end'])} at its end):", "",
            "| what | value |", "|---|---:|",
            f"| frames drawn per second (asked: 25) | {win['frames_per_s']:.1f} |",
            f"| CPU time of a frame, Tk blits included: median / max ms | "
            f"{win['tick_ms_median']:.1f} / {win['tick_ms_max']:.1f} |",
            f"| the editor process's CPU share (1 = one core) | {win['cpu_share']:.2f} |",
            f"| timer interval it settled at, ms | {win['interval_ms']} |",
            f"| playback played per wall-clock second at speed 1 (s) | "
            f"{win['played_per_s']:.3f} |",
            f"| a key (`{WINDOW_KEYS}`): edit, re-simulation, redraw, blits: median / max ms | "
            f"{statistics.median(km):.0f} / {max(km):.0f} |", "",
        ]
    lines += [
        "How a frame is drawn: a full figure draw (start, resize, pan/zoom) leaves the "
        "animated artists out and keeps every panel's background; a key draws the torque "
        "panels' curves, points, selection and shading onto those once (their frame "
        "background) and the status text; a frame restores the backgrounds, draws the stick "
        "figure (one line collection), the state text (monospace, from cached glyph "
        "bitmaps) and the cursors (one collection), and blits only the boxes that changed, "
        "merged into a few (each TkAgg blit costs ~2-3 ms however small: Tk scans the "
        "whole image's alpha channel on every put).", "",
    ]
    text = "\n".join(lines)
    print(text)
    if not args.quick:
        atomic_write_text(OUT, text)
        print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
