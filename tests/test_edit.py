"""Interactive control (thesis Ch. 6): edit session, edit log and replay, the editor by keys."""

import copy
import io
import json
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backend_bases import KeyEvent  # noqa: E402

import jaxbrach as jb  # noqa: E402
from jaxbrach import ConfigError  # noqa: E402
from jaxbrach.cli import main  # noqa: E402
from jaxbrach.control import (  # noqa: E402
    load_control_points,
    make_control_points,
    save_control_points,
)
from jaxbrach.edit import (  # noqa: E402
    STEPS_PER_LIMIT,
    Editor,
    EditSession,
    load_log,
    open_editor,
    points_hash,
    replay,
    save_log,
)
from jaxbrach.edit._artists import MonoText as _MonoText  # noqa: E402
from jaxbrach.edit._editor import STALL_S  # noqa: E402
from jaxbrach.experiments import load_experiment  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXP3 = ROOT / "configs" / "experiments" / "free_swing_three_link.toml"
CFG3 = load_experiment(EXP3)
M3 = CFG3.model


def _start_cp():
    cp = make_control_points(M3, ["TK", "LA"], 6, (0.0, 1.0))
    return cp.with_points([[2.0, -3.0, 5.0, 0.5, 0.0, 1.0], [0.0, 1.5, -2.0, 4.0, 3.0, 0.0]])


@pytest.fixture(scope="module")
def cp_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("edit") / "start.json"
    save_control_points(path, _start_cp(), M3, provenance={"made_by": "tests"})
    return path


@pytest.fixture(scope="module")
def editor(cp_file):
    """One headless editor (one compiled 3-link rollout) shared by the key tests; each
    test checks changes relative to the state it finds."""
    ed = open_editor(cp_file, EXP3, animate=False)
    yield ed
    ed.close()


def _session(**kw):  # no simulation: cheap
    return EditSession.from_experiment(CFG3, _start_cp(), source="start.json", **kw)


def test_keys_change_points_by_exactly_the_step_and_resimulate(editor):
    s = editor.session
    c0 = s._compiled
    assert editor.handle_key("]")  # to the other joint, then to point 2
    for k in ">.":
        editor.handle_key(k)
    r, k = s.selected_joint, s.selected_point
    step = s.steps[s.selected_name]
    assert step == M3.torque_limit[M3.names.index(s.selected_name)] / STEPS_PER_LIMIT
    p0, q0 = s.points, s.series["q"].copy()
    assert editor.handle_key("a")
    want = p0.copy()
    want[r, k] = p0[r, k] + step
    np.testing.assert_array_equal(s.points, want)  # exactly one point, exactly one step
    q1 = s.series["q"]
    assert not s.stale and np.max(np.abs(q1 - q0)) > 1e-3  # re-simulated: the motion changed
    ref = jb.simulate(M3, CFG3.q0, CFG3.qd0, solver=jb.RK4(CFG3.dt), n_steps=s.n_steps,
                      controller=jb.control.open_loop, params=s.control_points, hold=CFG3.hold())
    np.testing.assert_allclose(q1, np.asarray(ref.q), rtol=1e-10, atol=1e-10)
    assert editor.handle_key("z")
    want[r, k] = want[r, k] - step
    np.testing.assert_array_equal(s.points, want)
    assert s._compiled is c0  # compiled once per session, reused by every re-simulation


def test_navigation_and_speed_keys(editor):
    s = editor.session
    names = s.joint_names
    j = s.selected_joint
    editor.handle_key("]")
    assert s.selected_joint == (j + 1) % len(names)
    editor.handle_key("[")
    editor.handle_key("[")
    assert s.selected_joint == (j - 1) % len(names)
    for _ in range(10):
        editor.handle_key("<")
    assert s.selected_point == 0  # stops at the first point
    editor.handle_key(".")
    editor.handle_key(">")
    assert s.selected_point == 2
    editor.handle_key(",")
    assert s.selected_point == 1
    v = s.speed
    editor.handle_key("-")
    assert s.speed == v / 2
    editor.handle_key("+")
    editor.handle_key("=")
    assert s.speed == 2 * v
    editor.handle_key("-")
    assert not editor.handle_key("x")  # unbound keys do nothing
    assert "phase" in editor.info_text() and "TK" in editor.status_text()


def test_key_event_through_the_canvas_callback(editor):
    s = editor.session
    r, k = s.selected_joint, s.selected_point
    before = s.points[r, k]
    editor.fig.canvas.callbacks.process("key_press_event",
                                        KeyEvent("key_press_event", editor.fig.canvas, "a"))
    assert s.points[r, k] == before + s.steps[s.selected_name]
    assert s.ops[-1]["op"] == "raise"


def test_backup_restore_keys(editor):
    s = editor.session
    editor.handle_key("b")
    saved = s.points
    editor.handle_key("a")
    editor.handle_key("]")
    editor.handle_key("a")
    assert not np.array_equal(s.points, saved)
    q_edit = s.series["q"].copy()
    editor.handle_key("r")
    np.testing.assert_array_equal(s.points, saved)
    assert not np.array_equal(s.series["q"], q_edit)  # restoring re-simulates too
    editor.handle_key("r")  # the backup is kept: restoring again is harmless
    np.testing.assert_array_equal(s.points, saved)


def test_repetition_key_cycles_presets_and_playback_loops(editor):
    s = editor.session
    pre = editor.repetition_presets()
    a, b = pre[0]
    assert (a, b) == pytest.approx(s.selected_span()) and pre[-1] == (0.0, s.duration)
    while s.repetition != pre[0]:
        editor.handle_key("i")
    assert s.repetition == pre[0]
    for p in pre[1:] + pre[:1]:  # i cycles through the presets
        editor.handle_key("i")
        assert s.repetition == p
    assert editor.playback_time == a
    s.set_speed(1.0)
    editor.advance(0.5 * (b - a))
    assert editor.playback_time == pytest.approx(a + 0.5 * (b - a))
    editor.advance(b - a)  # past the end: back to the start of the loop
    assert editor.playback_time == a
    editor.draw_motion()


def test_save_key_writes_loadable_points_and_log(editor, cp_file, tmp_path):
    s = editor.session
    editor.out_path, editor.log_path = tmp_path / "edited.json", tmp_path / "edits.json"
    editor.handle_key("a")
    assert editor.handle_key("s")
    cp, prov = load_control_points(editor.out_path, M3)
    np.testing.assert_array_equal(np.asarray(cp.points), s.points)
    assert prov["edit_log"] == str(editor.log_path) and prov["start"] == str(cp_file)
    log = load_log(editor.log_path)
    assert log["format"] == "jaxbrach-edit-log" and log["version"] == 1
    assert log["start"]["path"] == str(cp_file) and len(log["ops"]) == len(s.ops)
    start, _ = load_control_points(cp_file, M3)  # the log plus its start is the whole record
    assert np.asarray(replay(log, start).points).tobytes() == np.asarray(cp.points).tobytes()


def test_animated_editor_and_second_figure(editor):
    ed = Editor(editor.session, animate=True)  # the same session: nothing recompiles
    try:
        assert ed.anim is not None
        arts = ed._on_frame(0)
        assert ed.stick in arts and ed.info in arts
        ed.handle_key("a")
        ed.fig.canvas.draw()
    finally:
        ed.close()


def _frame(ed, wall_s):
    """One animation frame ``wall_s`` of wall clock after the previous one."""
    ed._last_wall = time.perf_counter() - wall_s
    return ed._on_frame()


def test_layered_frames_match_a_full_draw(editor):
    """Frames and keys redraw only layers and boxes: the boxes they blit cover every
    pixel they changed, and what they leave in the canvas is what a full draw of the
    same state gives, pixel for pixel (no stale pixels)."""
    ed = Editor(editor.session, animate=True)
    try:
        c = ed.fig.canvas
        screen = np.asarray(c.buffer_rgba()).copy()  # what a window shows: the full draw,
        H, W = screen.shape[:2]

        def blit(bbox=None):  # then what is blitted, whole pixels out (as TkAgg does)
            (x0, y0), (x1, y1) = bbox.get_points()
            r0, r1 = max(H - math.ceil(y1), 0), min(H - math.floor(y0), H)
            c0, c1 = max(math.floor(x0), 0), min(math.ceil(x1), W)
            screen[r0:r1, c0:c1] = np.asarray(c.buffer_rgba())[r0:r1, c0:c1]

        c.blit = blit
        ed.session.set_speed(1.0)
        n0 = ed.n_frames
        for _ in range(5):
            _frame(ed, 0.037)
        assert ed.n_frames == n0 + 5
        for k in "a]i>z":
            ed.handle_key(k)
            _frame(ed, 0.021)
        _frame(ed, 0.013)
        shown = np.asarray(c.buffer_rgba()).copy()
        np.testing.assert_array_equal(screen, shown)  # every change was blitted
        del c.blit
        c.draw()
        np.testing.assert_array_equal(np.asarray(c.buffer_rgba()), shown)
        n1 = ed.n_frames
        ed._last_wall = None  # no time passed: the same sample, nothing drawn
        ed._on_frame()
        assert ed.n_frames == n1
        buf = io.BytesIO()  # savefig puts the animated artists in the file, once
        ed.fig.savefig(buf, format="png", dpi=ed.fig.dpi)
        buf.seek(0)
        saved = (plt.imread(buf) * 255).round().astype(np.uint8)
        x0, y0, x1, y1 = ed.info.drawn_extent
        H = shown.shape[0]
        np.testing.assert_array_equal(saved[H - y1:H - y0, x0:x1], shown[H - y1:H - y0, x0:x1])
        # elsewhere only z-order: on screen the animated layer lies on top (the repetition
        # shading over the limit lines, the stick figure over the bars)
        assert np.mean(np.any(saved != shown, axis=2)) < 0.01
    finally:
        ed.close()


def test_playback_runs_at_wall_clock_times_speed(editor):
    ed = Editor(editor.session, animate=True)
    try:
        s = ed.session
        s.set_speed(0.5)
        a, b = s.repetition
        ed.playback_time = a
        _frame(ed, 0.3)  # a slow frame still plays its whole wall-clock time
        assert ed.playback_time == pytest.approx(a + 0.15, abs=2e-3) or b - a < 0.15
        t = ed.playback_time
        _frame(ed, 30.0)  # a stall plays as STALL_S
        want = t + 0.5 * STALL_S
        assert ed.playback_time == pytest.approx(want, abs=2e-3) or want > b
        ed.handle_key("-")  # a key restarts the clock: its time is not played
        assert time.perf_counter() - ed._last_wall < 0.05
    finally:
        s.set_speed(1.0)
        ed.close()


def test_mono_text_draws_as_text():
    s = "KE   12.34 J   PE  -5.67 J\n  RLA   -48.0   TRK    4.1\nxyz 0123456789 m"
    ink, boxes = [], []
    for mono in (False, True):
        fig = plt.figure(figsize=(3.0, 0.8), dpi=100)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        kw = {"va": "top", "ha": "left", "family": "monospace", "fontsize": 8.6,
              "transform": ax.transAxes}
        t = ax.add_artist(_MonoText(0.05, 0.9, s, **kw)) if mono else ax.text(0.05, 0.9, s, **kw)
        fig.canvas.draw()
        a = 255 - np.asarray(fig.canvas.buffer_rgba())[..., 0].astype(int)
        ys, xs = np.nonzero(a > 64)
        ink.append(a.sum())
        boxes.append(np.array([xs.min(), ys.min(), xs.max(), ys.max()]))
        if mono:
            x0, y0, x1, y1 = t.drawn_extent  # display pixels, y up
            H = fig.canvas.get_width_height()[1]
            assert x0 <= xs.min() and xs.max() < x1 and H - y1 <= ys.min() and ys.max() < H - y0
            with matplotlib.rc_context({"svg.fonttype": "none"}):  # other renderers: Text
                out = io.StringIO()
                fig.savefig(out, format="svg")
            assert "0123456789" in out.getvalue() and t.drawn_extent is None
        plt.close(fig)
    assert np.all(np.abs(boxes[0] - boxes[1]) <= 2), boxes
    assert abs(ink[1] / ink[0] - 1.0) < 0.05


def test_end_points_inside_the_torque_panels(editor):
    ed = Editor(editor.session, animate=False)
    try:
        ed.fig.canvas.draw()
        tk = editor.session.point_times
        half = 0.5 * (ed.sel_mark[0].get_markersize() + ed.sel_mark[0].get_markeredgewidth())
        half_px = half * ed.fig.dpi / 72.0
        for ax in ed.tax:
            x0, x1 = ax.get_xlim()
            assert x0 < tk[0] and tk[-1] < x1
            px = ax.transData.transform([(tk[0], 0.0), (tk[-1], 0.0)])[:, 0]
            assert px[0] - half_px > ax.bbox.x0 + 1.5 and px[1] + half_px < ax.bbox.x1 - 1.5
    finally:
        ed.close()


def test_limits_hold():
    s = _session()
    s.select("LA", 3)
    lim = float(M3.torque_limit[2])
    for _ in range(3 * STEPS_PER_LIMIT):
        s.raise_point()
    assert s.selected_value == lim and "clamped" in s.message
    for _ in range(3 * STEPS_PER_LIMIT):
        s.lower_point()
    assert s.selected_value == -lim
    assert np.all(np.abs(s.points) <= np.array([[40.0], [30.0]]))
    with pytest.raises(ValueError, match="step_Nm"):
        s.set_step("LA", 2 * lim)
    with pytest.raises(ValueError, match="joint"):
        s.select("RA")  # passive: not in the set
    with pytest.raises(ValueError, match="joint"):
        s.select(5)


def test_backup_restore_api():
    s = _session()
    start = s.points
    s.restore()  # backup 0 is the starting set
    np.testing.assert_array_equal(s.points, start)
    s.raise_point()
    i = s.backup()
    mid = s.points
    s.lower_point()
    s.lower_point()
    s.restore()
    np.testing.assert_array_equal(s.points, mid)
    s.restore(0)
    np.testing.assert_array_equal(s.points, start)
    s.restore(i)
    np.testing.assert_array_equal(s.points, mid)
    with pytest.raises(ValueError, match="backup"):
        s.restore(7)


def _random_edits(s, rng, n=120):
    for _ in range(n):
        c = rng.integers(9)
        if c < 3:
            s.raise_point()
        elif c < 5:
            s.lower_point()
        elif c == 5:
            s.cycle_joint(int(rng.choice([-1, 1])))
        elif c == 6:
            s.move_point(int(rng.integers(-2, 3)))
        elif c == 7:
            s.set_step(s.selected_name, float(rng.uniform(0.05, 3.0)))
        else:
            [s.backup, s.restore, lambda: s.set_repetition(0.1, float(rng.uniform(0.2, 1.0))),
             lambda: s.restore(0)][rng.integers(4)]()


def test_edit_log_replays_bit_identically(rng, tmp_path, cp_file):
    start, _ = load_control_points(cp_file, M3)
    s = EditSession.from_experiment(CFG3, start, source=str(cp_file),
                                    steps={"TK": 0.37, "LA": 1.1})
    _random_edits(s, rng)
    assert len(s.ops) == 120
    got = np.asarray(replay(s.log(), start).points)
    assert got.tobytes() == np.asarray(s.control_points.points).tobytes()
    save_log(tmp_path / "log.json", s.log())
    log = load_log(tmp_path / "log.json")
    assert np.asarray(replay(log, start).points).tobytes() == got.tobytes()
    # continuing a saved log restores the whole session state, then appends
    s2 = EditSession.from_experiment(CFG3, start, source=str(cp_file), log=log)
    assert (s2.selected_name, s2.selected_point, s2.steps, s2.repetition, s2.n_backups) == (
        s.selected_name, s.selected_point, s.steps, s.repetition, s.n_backups)
    s2.raise_point()
    s.raise_point()
    assert np.asarray(replay(s2.log(), start).points).tobytes() == s.points.tobytes()


def _good_log():
    s = _session()
    s.select("LA", 2)
    s.raise_point()
    s.backup()
    s.set_repetition(0.2, 0.6)
    return s.log()


@pytest.mark.parametrize("path, value, field", [
    (("format",), "jaxbrach-control-points", "format"),
    (("version",), 2, "version"),
    (("start", "points_sha256"), "0" * 64, "start.points_sha256"),
    (("start", "points_sha256"), "xyz", "start.points_sha256"),
    (("limits_Nm",), {"TK": 40.0}, "limits_Nm"),
    (("initial", "steps_Nm", "LA"), -1.0, "initial.steps_Nm.LA"),
    (("initial", "steps_Nm", "TK"), 41.0, "initial.steps_Nm.TK"),
    (("initial", "repetition_s"), [0.5, 0.2], "initial.repetition_s"),
    (("ops",), "raise", "ops"),
    (("ops", 0, "op"), "jump", r"ops\[0\]\.op"),
    (("ops", 0, "joint"), "RA", r"ops\[0\]\.joint"),
    (("ops", 1, "point"), 6, r"ops\[1\]\.point"),
    (("ops", 1, "step_Nm"), 0.0, r"ops\[1\]\.step_Nm"),
    (("ops", 1, "oops"), 1, r"ops\[1\]\.oops"),
    (("ops", 2, "op"), "restore", r"ops\[2\]\.backup"),  # restore without its index
    (("ops", 3, "t_b"), 5.0, r"ops\[3\]\.t_b"),
])
def test_bad_logs_rejected_naming_the_field(path, value, field):
    log = copy.deepcopy(_good_log())
    d = log
    for p in path[:-1]:
        d = d[p]
    d[path[-1]] = value
    with pytest.raises(ConfigError, match=field):
        replay(log, _start_cp())


def test_bad_log_files(tmp_path):
    p = tmp_path / "log.json"
    p.write_text("{not json")
    with pytest.raises(ConfigError, match=r"log.json: <syntax>"):
        load_log(p)
    log = _good_log()
    log["ops"][1]["op"] = "raise!"
    p.write_text(json.dumps(log))
    with pytest.raises(ConfigError, match=r"log.json: ops\[1\]\.op"):
        load_log(p)
    other = _start_cp().with_points(np.zeros((2, 6)))  # not the start the log was made from
    with pytest.raises(ConfigError, match="start.points_sha256"):
        replay(_good_log(), other)
    assert points_hash(_start_cp().points) == _good_log()["start"]["points_sha256"]


def test_cli_edit(cp_file, tmp_path, capsys):
    out, log = tmp_path / "o.json", tmp_path / "l.json"
    args = ["edit", str(cp_file), "--experiment", str(EXP3), "--out", str(out), "--log",
            str(log)]
    assert main(args + ["--keys", "]>aas"]) == 0
    cp, _ = load_control_points(out, M3)
    start = _start_cp()
    step = 30.0 / STEPS_PER_LIMIT
    assert float(cp.points[1, 1]) == (float(start.points[1, 1]) + step) + step
    assert len(load_log(log)["ops"]) == 4
    # a bad control-point file or a model mismatch: exit 2, one line naming file and field
    bad = tmp_path / "bad.json"
    data = json.loads(Path(cp_file).read_text())
    bad.write_text(json.dumps({**data, "points": [[1.0, "x"]]}))
    capsys.readouterr()
    assert main(["edit", str(bad), "--keys", "a"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.json: points: expected" in err
    nine = ROOT / "configs" / "experiments" / "free_swing_nine_link.toml"
    assert main(["edit", str(cp_file), "--experiment", str(nine), "--keys", "a"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "start.json: model: expected 'nine_link'" in err
    assert main(args + ["--out", str(cp_file), "--keys", "a"]) == 2  # never overwrite the start
    assert "--out" in capsys.readouterr().err


def test_fast_text_falls_back_when_matplotlib_internals_change(editor, monkeypatch):
    """The editor's glyph-cached text reads matplotlib internals (Text._get_layout); if
    that breaks (here: the baseline lookup raises as a changed signature would), the
    figure still draws, with plain matplotlib text from then on."""
    from jaxbrach.edit import _artists

    def broken(self, *a, **k):
        raise TypeError("_get_layout() changed")

    monkeypatch.setattr(_artists.MonoText, "_baselines", broken)
    monkeypatch.setattr(_artists.MonoText, "disabled", False)
    editor.fig.canvas.draw()  # no exception
    assert _artists.MonoText.disabled
    texts = [t for t in editor.fig.findobj(_artists.MonoText) if t.get_text()]
    assert texts and all(t.drawn_extent is None for t in texts)  # drawn the plain way
