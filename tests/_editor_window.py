"""Interactive control (thesis §6.3) in a real window: ``jaxbrach edit`` on a virtual X screen.

The editor has tests only headless (Agg, ``--keys``). This runs it as a user would:

* starts ``Xvfb`` on a free display (``-displayfd``) and, with ``DISPLAY`` set and
  ``MPLBACKEND=TkAgg``, ``python -m jaxbrach edit start.json --out edited.json --log
  edits.json`` on a fresh 9-link control-point file (configs/search/nine_link.toml's
  set: the eight actuated joints, 12 points on [0, 1] s, all zero = the free swing);
* waits for the window (``xdotool search --sync``), focuses it and sends :data:`KEYS`
  as X key events (``xdotool key --window``); after each key it waits until the status
  panel on screen changes (every key in :data:`KEYS` changes it), which is the measured
  key-to-screen latency;
* takes a screenshot (``screenshot.png``), closes the window as a window manager would
  (a ``WM_DELETE_WINDOW`` client message; there is no window manager on the screen and
  the editor unbinds matplotlib's quit keys) and waits for the process to exit;
* checks: exit status 0; the edit log lists the operations the keys mean, in order;
  replaying it on the starting file gives the saved points bit for bit; the edited
  points are the starting ones plus the steps the keys applied; the same keys sent
  headless (``--keys``) give the same log and points.

Needs ``Xvfb`` and ``xdotool`` (Debian: ``apt-get install xvfb xdotool``), Tk for
matplotlib's TkAgg backend, Pillow and libX11 (both come with matplotlib / Tk).

Run by tests/test_editor_window.py (slow), or by hand::

    python tests/_editor_window.py             # writes results/editor_window/
    python tests/_editor_window.py --out DIR   # report.md, screenshot.png in DIR
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import os
import platform
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxbrach  # noqa: E402
from jaxbrach.control import (  # noqa: E402
    load_control_points,
    make_control_points,
    save_control_points,
)
from jaxbrach.edit import control_point_span, load_log, replay  # noqa: E402
from jaxbrach.io import atomic_write_bytes, atomic_write_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "editor_window"
TOOLS = ("Xvfb", "xdotool")
SCREEN = (1440, 960)  # the editor's 13.5 x 8.6 in figure at 100 dpi plus toolbar fits
TITLE = "^jaxbrach edit - "  # the editor's window title: "jaxbrach edit - <file name>"
# (xdotool keysym, the character ``jaxbrach edit --keys`` takes for it)
KEYS = [("bracketright", "]"), ("a", "a"), ("a", "a"), ("a", "a"), ("z", "z"),
        ("period", "."), ("a", "a"), ("b", "b"), ("a", "a"), ("r", "r"), ("i", "i"),
        ("plus", "+"), ("plus", "+"), ("minus", "-"), ("s", "s")]
JOINT = "TRK"  # the joint "]" selects (the second of the set)
KEY_TIMEOUT_S = 60.0
START_TIMEOUT_S = 300.0  # import + first compile, on a loaded 2-core machine ~40 s


def missing_tools() -> list[str]:
    return [t for t in TOOLS if shutil.which(t) is None]


# --- X helpers ---
def start_xvfb(log_path: Path) -> tuple[subprocess.Popen, str]:
    """Xvfb on a free display number (it picks one and writes it to ``-displayfd``)."""
    r, w = os.pipe()
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            ["Xvfb", "-displayfd", str(w), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
             "-nolisten", "tcp", "-noreset"], pass_fds=(w,), stdout=log, stderr=log)
    os.close(w)
    buf, t0 = b"", time.perf_counter()
    try:  # up to the newline: Xvfb writes it separately and dies if the pipe is closed
        while not buf.endswith(b"\n") and time.perf_counter() - t0 < 30.0:
            if select.select([r], [], [], 1.0)[0]:
                chunk = os.read(r, 64)
                if not chunk:
                    break
                buf += chunk
    finally:
        os.close(r)
    num = buf.decode().strip()
    if not num.isdigit():
        proc.kill()
        proc.wait()
        raise RuntimeError(f"Xvfb did not start (see {log_path})")
    return proc, f":{num}"


def xdotool(*args: str, env: dict, timeout: float = 30.0) -> str:
    return subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True,
                          timeout=timeout, check=True).stdout.strip()


class _ClientMessage(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("serial", ctypes.c_ulong),
                ("send_event", ctypes.c_int), ("display", ctypes.c_void_p),
                ("window", ctypes.c_ulong), ("message_type", ctypes.c_ulong),
                ("format", ctypes.c_int), ("data", ctypes.c_long * 5)]


class _XEvent(ctypes.Union):
    _fields_ = [("xclient", _ClientMessage), ("pad", ctypes.c_long * 24)]


def wm_delete_window(display: str, window: int) -> None:
    """Ask ``window`` to close as a window manager does: a ``WM_PROTOCOLS`` /
    ``WM_DELETE_WINDOW`` client message (xdotool 3.2016 has no such command;
    ``windowclose`` destroys the window under Tk, which then dies of an X error)."""
    x = ctypes.cdll.LoadLibrary(ctypes.util.find_library("X11") or "libX11.so.6")
    x.XOpenDisplay.restype = ctypes.c_void_p
    x.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x.XInternAtom.restype = ctypes.c_ulong
    x.XInternAtom.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int]
    x.XSendEvent.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_long,
                             ctypes.POINTER(_XEvent)]
    x.XFlush.argtypes = x.XCloseDisplay.argtypes = [ctypes.c_void_p]
    d = x.XOpenDisplay(display.encode())
    if not d:
        raise RuntimeError(f"cannot open display {display}")
    try:
        ev = _XEvent()
        c = ev.xclient
        c.type, c.window, c.format = 33, window, 32  # ClientMessage
        c.message_type = x.XInternAtom(d, b"WM_PROTOCOLS", 0)
        c.data[0] = x.XInternAtom(d, b"WM_DELETE_WINDOW", 0)  # data[1] = CurrentTime
        if not x.XSendEvent(d, window, 0, 0, ctypes.byref(ev)):
            raise RuntimeError("XSendEvent failed")
        x.XFlush(d)
    finally:
        x.XCloseDisplay(d)


def grab(display: str, box=None):
    from PIL import ImageGrab

    return ImageGrab.grab(bbox=box, xdisplay=display)


def status_box(geom: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """Screen box of the editor's status panel (left column, below the state text,
    which animates): fractions of the figure, which fills the window above the toolbar."""
    x, y, w, h = geom
    return (x, y + int(0.20 * h), x + int(0.36 * w), y + int(0.50 * h))


def wait_change(display: str, box, before, timeout: float) -> float | None:
    """Seconds until the screen in ``box`` differs from ``before`` (None: timed out)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        if grab(display, box).tobytes() != before:
            return time.perf_counter() - t0
        time.sleep(0.05)  # polls at most 20 times a second: the editor shares the CPU
    return None


def frame_rate(display: str, box, seconds: float = 3.0) -> tuple[float, int]:
    """Visible updates per second of the animated state text in ``box`` (and samples;
    at most 20 a second, so more than about 10 updates a second would be undercounted)."""
    t0, last, changes, n = time.perf_counter(), None, 0, 0
    while time.perf_counter() - t0 < seconds:
        b = grab(display, box).tobytes()
        n += 1
        changes += last is not None and b != last
        last = b
        time.sleep(0.05)
    return changes / (time.perf_counter() - t0), n


# --- expectations ---
def expected(start_cp, model, duration: float) -> tuple[list[dict], np.ndarray]:
    """The ops and points :data:`KEYS` mean, from the editor's key table (module
    docstring of jaxbrach/edit/_editor.py), with the float sums in the same order."""
    names = [model.names[j] for j in start_cp.joints]
    r = names.index(JOINT)
    step = float(model.torque_limit[start_cp.joints[r]]) / 25.0
    pts = np.array(start_cp.points, np.float64)
    ops, k, backups = [], 0, [pts.copy()]
    a, b = control_point_span(start_cp, 1)
    for _sym, ch in KEYS:
        if ch == "]":
            ops.append({"op": "select", "joint": JOINT, "point": k})
        elif ch == ".":
            k += 1
            ops.append({"op": "select", "joint": JOINT, "point": k})
        elif ch in "az":
            ops.append({"op": "raise" if ch == "a" else "lower", "joint": JOINT, "point": k,
                        "step_Nm": step})
            pts[r, k] = pts[r, k] + step if ch == "a" else pts[r, k] - step
        elif ch == "b":
            ops.append({"op": "backup"})
            backups.append(pts.copy())
        elif ch == "r":
            ops.append({"op": "restore", "backup": len(backups) - 1})
            pts = backups[-1].copy()
        elif ch == "i":  # first preset: the selected point's span, clipped to the run
            ops.append({"op": "set_repetition", "t_a": max(a, 0.0), "t_b": min(b, duration)})
    return ops, pts


def versions(env: dict) -> dict:
    def out(cmd):
        try:
            p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
            return (p.stdout or p.stderr).strip() or "?"
        except (OSError, subprocess.SubprocessError) as exc:
            return f"? ({exc})"

    xvfb = out(["dpkg-query", "-W", "-f", "${Version}", "xvfb"])
    return {"Xvfb": f"xvfb package {xvfb}" if shutil.which("dpkg-query") else "?",
            "xdotool": out(["xdotool", "version"]),
            "backend": out([sys.executable, "-c", "import matplotlib, tkinter; print("
                            "f'matplotlib {matplotlib.__version__}, backend "
                            "{matplotlib.get_backend()}, Tk {tkinter.TkVersion}')"]),
            "python": sys.version.split()[0], "platform": platform.platform()}


# --- the run ---
def run_check(out_dir=OUT, *, headless_compare: bool = True, say=print) -> dict:
    """Run the editor in a window on Xvfb and check it (module docstring). Writes
    ``out_dir/report.md`` and ``out_dir/screenshot.png``; returns a dict with ``checks``
    (name, ok, detail), ``passed``, ``timings_s`` and what was found."""
    out_dir = Path(out_dir)
    t_run = time.perf_counter()
    checks: list[tuple[str, bool, str]] = []
    tm: dict[str, float] = {}
    res: dict = {"checks": checks, "timings_s": tm, "key_latency_s": [], "ops": []}

    def check(name: str, ok: bool, detail: str = "") -> bool:
        checks.append((name, bool(ok), detail))
        say(f"  [{'PASS' if ok else 'FAIL'}] {name}" + (f": {detail}" if detail else ""))
        return bool(ok)

    model = jaxbrach.load_model("nine_link")
    joints = [n for n, a in zip(model.names, model.actuated, strict=True) if a]
    tmp = Path(tempfile.mkdtemp(prefix="editor_window_"))
    start, edited, logp = tmp / "start.json", tmp / "edited.json", tmp / "edits.json"
    start_cp = make_control_points(model, joints, 12, (0.0, 1.0))
    save_control_points(start, start_cp, model, provenance={
        "made_by": "tests/_editor_window.py (zero torque = free swing)"})
    start_cp, _ = load_control_points(start, model)
    xvfb = editor = None
    rc = None
    try:
        xvfb, display = start_xvfb(tmp / "xvfb.log")
        env = {**os.environ, "DISPLAY": display, "MPLBACKEND": "TkAgg"}
        res["display"], res["versions"] = display, versions(env)
        say(f"Xvfb on {display}; {res['versions']['backend']}")
        cmd = [sys.executable, "-m", "jaxbrach", "edit", str(start), "--out", str(edited),
               "--log", str(logp)]
        res["command"] = cmd
        t0 = time.perf_counter()
        with open(tmp / "editor.out", "wb") as fo, open(tmp / "editor.err", "wb") as fe:
            editor = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=fo, stderr=fe)
        search = subprocess.Popen(["xdotool", "search", "--sync", "--onlyvisible", "--name",
                                   TITLE], env=env, stdout=subprocess.PIPE, text=True)
        try:
            while search.poll() is None:
                if xvfb.poll() is not None:
                    raise RuntimeError(f"Xvfb exited (status {xvfb.poll()})")
                if editor.poll() is not None or time.perf_counter() - t0 > START_TIMEOUT_S:
                    raise RuntimeError(f"no editor window (editor exit status {editor.poll()}"
                                       f" after {time.perf_counter() - t0:.0f} s)")
                time.sleep(0.1)
        finally:
            if search.poll() is None:
                search.kill()
            wins = search.communicate()[0].split()
        tm["launch_to_window"] = time.perf_counter() - t0
        if not wins:
            raise RuntimeError(f"xdotool search found no window {TITLE!r}")
        win = wins[0]
        check("window appears", True, f"{TITLE!r} after {tm['launch_to_window']:.1f} s")
        xdotool("windowfocus", "--sync", win, env=env)
        sh = dict(ln.split("=", 1) for ln in xdotool("getwindowgeometry", "--shell", win,
                                                      env=env).splitlines())
        g = [int(sh[k]) for k in ("X", "Y", "WIDTH", "HEIGHT")]
        box = status_box(g)
        res["geometry"] = g
        time.sleep(6.0)  # the first seconds go to full draws (here ~5 s, 2 loaded cores)
        head = (g[0], g[1], g[0] + int(0.36 * g[2]), g[1] + int(0.05 * g[3]))  # "t ... s"
        fps, _n = frame_rate(display, head)
        tm["frames_per_s_before"] = fps
        lat = res["key_latency_s"]
        for sym, _ch in KEYS:
            if editor.poll() is not None:
                raise RuntimeError(f"the editor exited (status {editor.poll()}) before key "
                                   f"{len(lat) + 1} ({sym})")
            before = grab(display, box).tobytes()
            xdotool("key", "--window", win, sym, env=env)
            lat.append(wait_change(display, box, before, KEY_TIMEOUT_S))
            time.sleep(0.3)
        seen = sum(x is not None for x in lat)
        check("every key redraws the status panel", seen == len(KEYS),
              f"{seen}/{len(KEYS)} keys seen on screen")
        t_s = time.perf_counter()
        while not logp.exists() and time.perf_counter() - t_s < KEY_TIMEOUT_S:
            time.sleep(0.05)
        time.sleep(1.0)
        shot = grab(display)
        fps2, _n = frame_rate(display, head)
        tm["frames_per_s_after"] = fps2
        png = _png(shot)
        atomic_write_bytes(out_dir / "screenshot.png", png)
        res["screenshot_bytes"] = len(png)
        t_c = time.perf_counter()
        wm_delete_window(display, int(win))
        try:
            rc = editor.wait(timeout=60)
        except subprocess.TimeoutExpired:
            rc = None
        tm["close_to_exit"] = time.perf_counter() - t_c
        tm["launch_to_exit"] = time.perf_counter() - t0
    except (RuntimeError, OSError, subprocess.SubprocessError, ValueError) as exc:
        check("editor run", False, f"{type(exc).__name__}: {exc}")
    finally:
        if editor is not None and editor.poll() is None:
            editor.kill()
            editor.wait()
        if xvfb is not None:
            xvfb.terminate()
            try:
                xvfb.wait(timeout=10)
            except subprocess.TimeoutExpired:
                xvfb.kill()
                xvfb.wait()
    eo = (tmp / "editor.out").read_text() if (tmp / "editor.out").exists() else ""
    ee = (tmp / "editor.err").read_text() if (tmp / "editor.err").exists() else ""
    res["stdout"], res["stderr"] = eo.strip(), ee.strip()
    check("closing the window ends the editor with exit status 0", rc == 0,
          f"exit status {rc}" + (f", stderr: {ee.strip()[-300:]}" if rc != 0 and ee else ""))
    check("editor reports the save", "saved" in eo and "later edits not saved" not in eo,
          eo.strip().splitlines()[-1] if eo.strip() else "no output")
    want_ops, want_pts = expected(start_cp, model, 1.0)
    if check("edit log and points saved", logp.exists() and edited.exists(), str(tmp)):
        log = load_log(logp)
        res["ops"] = log["ops"]
        check("log ops are what the keys mean, in order", log["ops"] == want_ops,
              " ".join(o["op"] for o in log["ops"]))
        check("log records where the points went", log.get("output") == str(edited))
        saved, _ = load_control_points(edited, model)
        got = np.asarray(saved.points, np.float64)
        rep = np.asarray(replay(log, start_cp, str(logp)).points, np.float64)
        check("replaying the log on the starting file gives the saved points bit for bit",
              np.array_equal(rep, got))
        r = joints.index(JOINT)
        diff = got - np.asarray(start_cp.points, np.float64)
        step = float(model.torque_limit[model.names.index(JOINT)]) / 25.0
        res["changed"] = {f"{JOINT}[{k}]": float(diff[r, k]) for k in np.flatnonzero(diff[r])}
        check(f"edited points = start + the steps the keys applied ({JOINT} step {step:g} N m)",
              np.array_equal(got, want_pts) and np.count_nonzero(diff) == 2
              and diff[r, 1] == step,
              ", ".join(f"{k} {v:+.6g} N m" for k, v in res["changed"].items()))
        if headless_compare:
            hl, hp = tmp / "headless.edits.json", tmp / "headless.edited.json"
            th = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "jaxbrach", "edit", str(start), "--keys",
                                "".join(ch for _s, ch in KEYS), "--out", str(hp), "--log",
                                str(hl)], cwd=ROOT, capture_output=True, text=True,
                               timeout=START_TIMEOUT_S)
            tm["headless_run"] = time.perf_counter() - th
            same = p.returncode == 0 and hl.exists() and load_log(hl)["ops"] == log["ops"]
            if same:
                hpts = np.asarray(load_control_points(hp, model)[0].points, np.float64)
                same = np.array_equal(hpts, got)
            check("the same keys headless (--keys, Agg) give the same ops and points", same,
                  f"exit status {p.returncode}, {tm['headless_run']:.1f} s")
    tm["whole_run"] = time.perf_counter() - t_run
    res["passed"] = all(ok for _n, ok, _d in checks)
    report(out_dir, res)
    shutil.rmtree(tmp, ignore_errors=True)
    return res


def _png(im) -> bytes:
    """The screenshot as a small PNG (a 128-colour palette if the full one is big)."""
    import io

    buf = io.BytesIO()
    im.save(buf, "PNG", optimize=True)
    if buf.tell() > 250_000:
        buf = io.BytesIO()
        im.quantize(128).save(buf, "PNG", optimize=True)
    return buf.getvalue()


def report(out_dir: Path, res: dict) -> None:
    tm, v = res["timings_s"], res.get("versions", {})
    lat = res["key_latency_s"]
    keys = " ".join(s for s, _c in KEYS)

    def sec(k):
        return f"{tm[k]:.2f} s" if k in tm else "-"

    lines = [
        "# The interactive editor in a real window (Xvfb, TkAgg, X key events)", "",
        "Generated by `python tests/_editor_window.py` -- do not edit.", "",
        f"**Result: {'PASS' if res['passed'] else 'FAIL'}** "
        f"({sum(ok for _n, ok, _d in res['checks'])}/{len(res['checks'])} checks)", "",
        "## What was run", "",
        f"- virtual screen: `Xvfb -displayfd ... -screen 0 {SCREEN[0]}x{SCREEN[1]}x24` "
        f"(display {res.get('display', '?')}), no window manager",
        f"- `DISPLAY={res.get('display', '?')} MPLBACKEND=TkAgg python -m jaxbrach edit "
        "start.json --out edited.json --log edits.json` (in a temporary directory)",
        "- start.json: the 9-link set of configs/search/nine_link.toml (the eight actuated "
        "joints, 12 points on [0, 1] s), all zero = the free swing",
        f"- window found with `xdotool search --sync --onlyvisible --name '{TITLE}'`, "
        f"geometry {res.get('geometry', '?')} (x, y, w, h), focused with `xdotool "
        "windowfocus`",
        f"- keys, each `xdotool key --window <id> <key>`: `{keys}`; after each key the "
        "script waits until the status panel changes on screen",
        "- screenshot after the save (Pillow `ImageGrab.grab(xdisplay=...)`): "
        f"[screenshot.png](screenshot.png), {res.get('screenshot_bytes', 0) / 1000:.0f} kB",
        "- closed with a `WM_DELETE_WINDOW` client message to the window (what a window "
        "manager's close button sends; the editor unbinds matplotlib's quit keys)", "",
        "## Versions", "",
        f"- {v.get('Xvfb', '?')}; xdotool: {v.get('xdotool', '?')}",
        f"- {v.get('backend', '?')}; Python {v.get('python', '?')}, {v.get('platform', '?')}",
        "",
        "## Timings (wall clock, this machine; other jobs may be running)", "",
        f"- launch to window visible (imports, loading, first simulation incl. compile, "
        f"figure): {sec('launch_to_window')}",
        "- key sent to status panel changed on screen: " + (
            f"median {1000 * float(np.median([x for x in lat if x is not None])):.0f} ms, "
            f"max {1000 * max(x for x in lat if x is not None):.0f} ms over "
            f"{sum(x is not None for x in lat)} keys" if any(x is not None for x in lat)
            else "-"),
        "- animation: visible updates of the state panel's first line per second (screen "
        "sampled 20 times a second for 3 s; the editor asks for 25 frames a second): "
        + (f"{tm['frames_per_s_before']:.1f} before the edits (from 6 s after the window), "
           f"{tm['frames_per_s_after']:.1f} after" if "frames_per_s_after" in tm else "-"),
        f"- close request to process exit: {sec('close_to_exit')}; launch to exit: "
        f"{sec('launch_to_exit')}",
        f"- headless run of the same keys (`--keys`, separate process): {sec('headless_run')}",
        f"- whole check: {sec('whole_run')}", "",
        "## Operations in the saved edit log", "",
        "| # | key | op | fields |", "|---:|---|---|---|",
    ]
    op_keys = [s for s, c in KEYS if c not in "+-s"]
    for i, op in enumerate(res["ops"]):
        f = ", ".join(f"{k} {v}" for k, v in op.items() if k != "op")
        lines.append(f"| {i + 1} | {op_keys[i] if i < len(op_keys) else '?'} | {op['op']} "
                     f"| {f} |")
    lines += ["", "`plus`, `plus`, `minus` (playback speed, a view setting) and `s` (save) "
              "are not operations of the log.", "", "## Checks", "",
              "| check | result | detail |", "|---|---|---|"]
    lines += [f"| {n} | {'PASS' if ok else 'FAIL'} | {d.replace('|', '/')} |"
              for n, ok, d in res["checks"]]
    lines += ["", "Editor output:", "", "```", res.get("stdout", ""), "```", ""]
    if res.get("stderr"):
        lines += ["Editor stderr:", "", "```", res["stderr"][-2000:], "```", ""]
    atomic_write_text(out_dir / "report.md", "\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT, help=f"output directory (default {OUT})")
    ap.add_argument("--no-headless", action="store_true",
                    help="skip the comparison with a headless --keys run")
    args = ap.parse_args()
    miss = missing_tools()
    if miss:
        print(f"_editor_window: {' and '.join(miss)} not found on PATH (Debian: apt-get "
              "install xvfb xdotool)", file=sys.stderr)
        return 2
    res = run_check(args.out, headless_compare=not args.no_headless)
    print(f"{'PASS' if res['passed'] else 'FAIL'}: wrote {args.out / 'report.md'} and "
          f"screenshot.png ({res['timings_s'].get('whole_run', 0):.0f} s)")
    return 0 if res["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
