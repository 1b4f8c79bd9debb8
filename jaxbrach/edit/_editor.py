"""The interactive-control editor (thesis §6.3): ``jaxbrach edit <control-point file>``.

One matplotlib figure in three parts, as in thesis Fig. 6.3:

* **motion** (right): the stick figure (trunk blue, upper arms/legs red, lower green)
  and the three bars (holding bar at the model anchor, rear bar, target bar with its
  grasp radius), animated by a ``FuncAnimation`` looping over the repetition interval
  at the playback speed (wall-clock time x speed, so the rate holds at any frame rate);
* **information** (left): the state, redrawn every frame -- phase, kinetic and
  potential energy (J), the palm distance sensor and the closest approach so far (m,
  from the release on), the joint angles (deg); below it the controller (open-loop
  control points), the selection with its value, step and limit, the repetition
  interval, speed, backups and the last action, redrawn on a key;
* **torque curves** (bottom): every edited joint's B-spline with its control points
  (squares at their Greville abscissae), the selected joint framed in red and its
  selected point a large square, the ``±torque_limit`` bounds, a time cursor and the
  repetition interval shaded.

The animation blits: each frame redraws only the artists that change (stick figure,
state text, curves, cursors), so an edit needs no full figure draw.

Keys (thesis §6.3 plus backup/restore, repetition and save):

====================  =====================================================
``a`` / ``z``         raise / lower the selected point by the joint's step
``[`` / ``]``         previous / next joint (cyclic)
``<`` ``>`` (``,`` ``.``)  previous / next control point
``-`` / ``+`` (``=``) slower / faster playback (:data:`~jaxbrach.edit.SPEEDS`)
``b`` / ``r``         backup / restore the most recent backup (0 = the file)
``i``                 repetition interval, cycling: the selected point's span
                      (where it moves the torque) -> from that span's start to
                      the end of the run -> the whole run -> ...
``s``                 save the edited points and the edit log (atomic writes)
====================  =====================================================

Each edit re-simulates (the session's compiled rollout) and redraws. matplotlib's
own key bindings (``s`` save-figure, ``r`` home, ...) are disconnected from the figure.
Headless use: ``Editor(session, ...)`` works with the Agg backend and
``editor.handle_key(key)`` is what the key-press callback calls.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from matplotlib.transforms import BboxBase

from .._errors import ConfigError
from ..sim._sensors import Phase
from ._session import EditSession, control_point_span

_ROOT = Path(__file__).resolve().parents[2]
_EXPERIMENTS = _ROOT / "configs" / "experiments"
_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}
HELP = ("keys: a/z raise/lower   [ ] joint   < > point   - + speed\n"
        "      b backup   r restore   i repetition   s save")


class _Inset(BboxBase):
    """``bbox`` less ``px`` pixels plus ``pt`` points on each side, following it (resize,
    dpi). The blitted artists are clipped to their axes' ``_Inset(ax.bbox, fig, 1.5)``:
    the animation restores an axes' background over its bbox truncated to whole pixels
    but Agg clips drawing to the bbox rounded, so whatever an artist draws in the last
    pixel column (right) or row (top) is never erased -- a stale line at the panel edge
    (the old repetition shading, alpha piling up frame after frame)."""

    def __init__(self, bbox, fig, px: float, pt: float = 0.0):
        super().__init__()
        self._bbox, self._fig, self._px, self._pt = bbox, fig, float(px), float(pt)
        self.set_children(bbox)

    def get_points(self):
        d = self._px + self._pt * self._fig.dpi / 72.0
        return self._bbox.get_points() + np.array([[d, d], [-d, -d]])


def _link_color(model, i: int) -> str:
    name = model.names[i]
    if i == model.trunk_link:
        return "tab:blue"
    if len(name) == 3 and name[1] == "L":  # RLA, LLA, RLL, LLL: the lower links
        return "tab:green"
    return "tab:red"


class Editor:
    """The interactive-control figure over an :class:`EditSession` (module docstring).

    ``out_path`` / ``log_path``: where ``s`` writes the control points and the edit log.
    ``animate``: run a ``FuncAnimation`` (``fps`` frames per second, blitted); without it
    (headless use) keys and ``advance`` only update the artists: render with
    ``fig.canvas.draw()`` or ``fig.savefig``.
    """

    def __init__(self, session: EditSession, *, out_path=None, log_path=None,
                 animate: bool = True, fps: float = 25.0):
        import matplotlib.pyplot as plt

        if session.scene is None:
            raise ValueError("session: expected a session with a scene (bars, palm distance);"
                             " make it with EditSession.from_experiment")
        self.session, self.model, self.scene = session, session.model, session.scene
        self.out_path, self.log_path = out_path, log_path
        self.fps = float(fps)
        self.n_saved: int | None = None  # edits in the log at the last save
        self.message = "ready (" + HELP.splitlines()[0].removeprefix("keys: ") + " ...)"
        cp = session.start_cp
        self._t_end = session.duration
        self._t_curve = np.linspace(0.0, max(self._t_end, float(cp.t1)), 300)
        from ..control._bspline import basis_matrix

        self._B = np.asarray(basis_matrix(self._t_curve, cp.n_points, cp.t0, cp.t1))
        self._tk = session.point_times
        session.series  # noqa: B018  (simulate now: the figure needs a run)
        self.playback_time = session.repetition[0]
        self._last_wall = None
        self.fig = plt.figure(figsize=(13.5, 8.6))
        mgr = self.fig.canvas.manager
        hid = getattr(mgr, "key_press_handler_id", None) if mgr is not None else None
        if hid is not None:
            self.fig.canvas.mpl_disconnect(hid)
        self.anim = None
        self._status_bg = None
        self._build()
        self._key_cid = self.fig.canvas.mpl_connect("key_press_event", self._on_key)
        self.redraw()
        if animate:
            from matplotlib.animation import FuncAnimation

            self.status.set_animated(True)
            self.fig.canvas.mpl_connect("draw_event", self._on_draw)
            self.anim = FuncAnimation(self.fig, self._on_frame, interval=1000.0 / self.fps,
                                      blit=True, cache_frame_data=False)
            self.fig.canvas.draw()  # starts the animation (its first draw_event)

    # --- layout ---
    def _build(self) -> None:
        s, model, fig = self.session, self.model, self.fig
        J = len(s.joint_names)
        ncol = min(J, 4)
        nrow = math.ceil(J / ncol)
        gs = fig.add_gridspec(2, 1, height_ratios=[3.0, 1.05 * nrow], hspace=0.18,
                              left=0.05, right=0.98, top=0.97, bottom=0.06)
        top = gs[0].subgridspec(1, 2, width_ratios=[1.0, 1.5], wspace=0.05)
        left = top[0].subgridspec(2, 1, height_ratios=[1.0, 1.25], hspace=0.02)
        self.ax_info, self.ax_status = fig.add_subplot(left[0]), fig.add_subplot(left[1])
        txt = {"va": "top", "ha": "left", "family": "monospace", "fontsize": 8.6}
        self.ax_info.set_axis_off()
        self.ax_status.set_axis_off()
        self.info = self.ax_info.text(0.0, 1.0, "", transform=self.ax_info.transAxes, **txt)
        self.status = self.ax_status.text(0.0, 1.0, "", transform=self.ax_status.transAxes,
                                          **txt)
        ax = self.ax_motion = fig.add_subplot(top[1])
        bars = {"holding bar": np.asarray(model.anchor),
                "rear bar": np.asarray(self.scene.rear_bar),
                "target bar": np.asarray(self.scene.target_bar)}
        ser = s.series
        pts = np.concatenate([ser["proximal"].reshape(-1, 2), ser["distal"].reshape(-1, 2),
                              np.stack([b for b in bars.values() if np.all(np.isfinite(b))])])
        reach = float(np.sum(np.asarray(model.length))) * 0.6
        lo = np.minimum(pts.min(axis=0), np.asarray(model.anchor) - reach) - 0.15
        hi = np.maximum(pts.max(axis=0), np.asarray(model.anchor) + [reach, 0.0]) + 0.15
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], max(hi[1], 0.3))
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (forward) [m]")
        ax.set_ylabel("y (up) [m]")
        ax.grid(alpha=0.25)
        for label, p in bars.items():
            if np.all(np.isfinite(p)):
                ax.plot(*p, "o", ms=11, color="gold", mec="k", zorder=5, label=label)
                ax.annotate(label, p, xytext=(0, 9), textcoords="offset points", ha="center",
                            fontsize=8)
        import matplotlib.pyplot as plt

        ax.add_patch(plt.Circle(bars["target bar"], float(self.scene.grasp_radius), fill=False,
                                ls=":", color="r"))
        self.links = [ax.plot([], [], "-", lw=4, color=_link_color(model, i),
                              solid_capstyle="round", zorder=3)[0] for i in range(model.n)]
        self.palm_dot = ax.plot([], [], "o", ms=4, color="k", zorder=4)[0]
        from matplotlib.patches import Rectangle
        from matplotlib.transforms import BboxTransformTo, blended_transform_factory

        bottom = gs[1].subgridspec(nrow, ncol, hspace=0.55, wspace=0.18)
        self.tax, self.curves, self.marks, self.sel_mark, self.cursors = [], [], [], [], []
        self.spans, self.frames = [], []
        for r, name in enumerate(s.joint_names):
            a = fig.add_subplot(bottom[r // ncol, r % ncol])
            lim = s.limits[name]
            a.axhline(lim, ls="--", lw=0.8, color="grey")
            a.axhline(-lim, ls="--", lw=0.8, color="grey")
            a.axhline(0.0, lw=0.5, color="k", alpha=0.4)
            span = Rectangle((0.0, 0.0), 1.0, 1.0, color="gold", alpha=0.2, lw=0,
                             transform=blended_transform_factory(a.transData, a.transAxes))
            self.spans.append(a.add_patch(span))
            self.frames.append(a.add_patch(Rectangle(  # inside the clip (below), line and all
                (0.0, 0.0), 1.0, 1.0, fill=False, ec="tab:red", lw=2.5,
                transform=BboxTransformTo(_Inset(a.bbox, fig, 1.5, 1.5)))))
            self.curves.append(a.plot([], [], "-", color="tab:blue", lw=1.4)[0])
            self.marks.append(a.plot([], [], "s", ms=4, color="tab:blue", mfc="white")[0])
            self.sel_mark.append(a.plot([], [], "s", ms=10, color="tab:red", mfc="none",
                                        mew=2)[0])
            self.cursors.append(a.axvline(0.0, color="k", lw=0.8))
            a.set_xlim(self._t_curve[0], self._t_curve[-1])
            a.set_ylim(-1.15 * lim, 1.15 * lim)
            a.tick_params(labelsize=7)
            a.set_title(f"{name} torque [N m]", fontsize=8.5, pad=2)
            if r // ncol == nrow - 1:
                a.set_xlabel("time [s]", fontsize=8)
            self.tax.append(a)
        for art in self.frame_artists():  # see _Inset
            if art.axes is not self.ax_info:
                art.set_clip_box(_Inset(art.axes.bbox, fig, 1.5))

    # --- drawing ---
    def redraw(self) -> None:
        """Update the torque panel, selection, repetition shading, motion and info for the
        current points and run (after every key). Everything that changes is an artist
        the animation redraws each frame (blitting), so an edit needs no full redraw;
        without the animation nothing is rendered here (call ``fig.canvas.draw()``)."""
        s = self.session
        P = s.state.points
        ta, tb = s.repetition
        for r in range(len(self.tax)):
            sel = r == s.selected_joint
            self.curves[r].set_data(self._t_curve, self._B @ P[r])
            self.marks[r].set_data(self._tk, P[r])
            k = s.selected_point
            if sel:
                self.sel_mark[r].set_data([self._tk[k]], [P[r, k]])
            else:
                self.sel_mark[r].set_data([], [])
            self.frames[r].set_visible(sel)
            self.spans[r].set_x(ta)
            self.spans[r].set_width(tb - ta)
        self.status.set_text(self.status_text())
        self._blit_status()
        self.draw_motion()

    def _blit_status(self) -> None:
        """With the animation: redraw just the status panel (it is not part of the
        animation's frames, being fixed between keys)."""
        if self.anim is None or self._status_bg is None:
            return
        c = self.fig.canvas
        c.restore_region(self._status_bg)
        self.ax_status.draw_artist(self.status)
        c.blit(self.ax_status.bbox)

    def _on_draw(self, _event) -> None:
        # after a full draw (which leaves the animated status out): cache its background
        self._status_bg = self.fig.canvas.copy_from_bbox(self.ax_status.bbox)
        self.ax_status.draw_artist(self.status)

    def _index(self) -> int:
        ser = self.session.series
        i = int(round((self.playback_time - float(ser["t"][0])) / self.session.dt))
        return min(max(i, 0), ser["t"].shape[0] - 1)

    def draw_motion(self) -> list:
        """Draw the sample at ``playback_time``: stick figure, cursors, state text."""
        ser = self.session.series
        i = self._index()
        prox, dist = ser["proximal"][i], ser["distal"][i]
        for j, ln in enumerate(self.links):
            ln.set_data([prox[j, 0], dist[j, 0]], [prox[j, 1], dist[j, 1]])
        g = self.model.grasp_link
        self.palm_dot.set_data([dist[g, 0]], [dist[g, 1]])
        t = float(ser["t"][i])
        for c in self.cursors:
            c.set_xdata([t, t])
        self.info.set_text(self.info_text(i))
        return self.frame_artists()

    def frame_artists(self) -> list:
        """Every artist that changes (what the animation blits each frame)."""
        return [*self.links, self.palm_dot, self.info, *self.spans, *self.frames,
                *self.curves, *self.marks, *self.sel_mark, *self.cursors]

    def info_text(self, i: int | None = None) -> str:
        """The state panel at sample ``i`` (default: the playback time): time, phase,
        energies, distance sensor, joint angles -- redrawn every frame."""
        ser, model = self.session.series, self.model
        i = self._index() if i is None else i
        phase = Phase(int(ser["phase"][i])).name
        closest = ser["closest_so_far"][i]
        q = np.degrees(ser["q"][i])
        lines = [f"INTERACTIVE CONTROL ({model.name})   t {ser['t'][i]:6.3f} s   phase {phase}",
                 f"KE {ser['kinetic'][i]:7.2f} J   PE {ser['potential'][i]:7.2f} J",
                 f"palm distance {ser['palm_distance'][i]:6.3f} m   closest so far "
                 + (f"{closest:6.3f} m" if np.isfinite(closest) else "  -"),
                 "joint angles [deg]"]
        for a in range(0, model.n, 3):
            lines.append("  " + "   ".join(f"{model.names[j]:>3s} {q[j]:7.1f}"
                                           for j in range(a, min(a + 3, model.n))))
        return "\n".join(lines)

    def status_text(self) -> str:
        """The controller and selection panel -- changes only with a key."""
        s = self.session
        J, n = s.state.points.shape
        name, k = s.selected_name, s.selected_point
        a, b = control_point_span(s.start_cp, k)
        lines = [f"controller  open loop: control points, {J} joints x {n}",
                 f"file        {Path(s.source).name if s.source else '-'}"
                 + ("  [modified]" if s.ops else ""),
                 f"selected    {name} point {k}/{n - 1} at {self._tk[k]:.3f} s "
                 f"(span {a:.2f}-{b:.2f})",
                 f"            {s.selected_value:+.3f} N m  step {s.steps[name]:g}  "
                 f"limit +-{s.limits[name]:g} N m",
                 f"repetition  [{s.repetition[0]:.3f}, {s.repetition[1]:.3f}] s   speed "
                 f"x{s.speed:g}",
                 f"backups {s.n_backups - 1}   edits {len(s.ops)}",
                 f"> {self.message}", "", HELP]
        return "\n".join(lines)

    def advance(self, wall_seconds: float) -> float:
        """Move the playback by ``wall_seconds`` x speed, looping in the repetition interval."""
        ta, tb = self.session.repetition
        t = self.playback_time + self.session.speed * wall_seconds
        if t > tb or t < ta:
            t = ta
        self.playback_time = t
        return t

    def _on_frame(self, _frame):
        now = time.perf_counter()
        wall = 0.0 if self._last_wall is None else min(now - self._last_wall, 0.1)
        self._last_wall = now
        self.advance(wall)
        return self.draw_motion()

    # --- keys ---
    def _on_key(self, event) -> None:
        if event.key is not None:
            self.handle_key(event.key)

    def handle_key(self, key: str) -> bool:
        """Act on one key (see the module docstring); True if the key is bound."""
        s = self.session
        if key in ("a", "z"):
            s.raise_point() if key == "a" else s.lower_point()
        elif key in ("[", "]"):
            s.cycle_joint(1 if key == "]" else -1)
        elif key in ("<", ",", ">", "."):
            s.move_point(-1 if key in ("<", ",") else 1)
        elif key in ("-", "+", "="):
            sp = s.slower() if key == "-" else s.faster()
            self.message = f"playback speed x{sp:g}"
        elif key == "b":
            s.backup()
        elif key == "r":
            s.restore()
        elif key == "i":
            self.cycle_repetition()
        elif key == "s":
            self.save()
        else:
            return False
        if key not in ("-", "+", "=", "s"):
            self.message = s.message
        if s.stale:
            s.simulate()
            if s.failed_at != math.inf:
                self.message = s.message
        ta, tb = s.repetition
        if not ta <= self.playback_time <= tb:
            self.playback_time = ta
        self.redraw()
        return True

    def repetition_presets(self) -> list[tuple[float, float]]:
        """What ``i`` cycles through (module docstring), clipped to the run."""
        s = self.session
        a, b = control_point_span(s.start_cp, s.selected_point)
        T = s.duration
        a, b = min(max(a, 0.0), T), min(max(b, 0.0), T)
        out = []
        for p in ((a, b), (a, T), (0.0, T)):
            if p[1] > p[0] and p not in out:
                out.append(p)
        return out

    def cycle_repetition(self) -> None:
        pre = self.repetition_presets()
        cur = self.session.repetition
        hit = [j for j, p in enumerate(pre) if abs(p[0] - cur[0]) < 1e-12
               and abs(p[1] - cur[1]) < 1e-12]
        nxt = pre[(hit[0] + 1) % len(pre)] if hit else pre[0]
        self.session.set_repetition(*nxt)
        self.playback_time = nxt[0]

    def save(self) -> None:
        if self.out_path is None or self.log_path is None:
            self.message = "nowhere to save (no out_path / log_path)"
            return
        self.session.save(self.out_path, self.log_path)
        self.n_saved = len(self.session.ops)
        self.message = f"saved {Path(self.out_path).name} and {Path(self.log_path).name}"

    def close(self) -> None:
        import matplotlib.pyplot as plt

        if self.anim is not None and self.anim.event_source is not None:
            self.anim.event_source.stop()
        plt.close(self.fig)


def default_paths(cp_path) -> tuple[Path, Path]:
    """(edited points, edit log) beside the starting file: ``<stem>.edited.json`` and
    ``<stem>.edits.json``."""
    p = Path(cp_path)
    return p.with_name(f"{p.stem}.edited.json"), p.with_name(f"{p.stem}.edits.json")


def open_session(cp_path, experiment=None, log_path=None) -> EditSession:
    """Load a control-point file, its experiment and (if the file exists) an edit log to
    continue; errors name the file and field. ``experiment`` defaults to the shipped
    free-swing config of the file's model (configs/experiments/free_swing_<model>.toml).
    Float64 must be enabled if the experiment asks for it (the CLI does)."""
    from .._toml import read_json
    from ..control._points import load_control_points
    from ..experiments._free_swing import load_experiment
    from ._session import load_log

    src = str(cp_path)
    head = read_json(cp_path, "control-point file")
    if experiment is None:
        mname = head.data.get("model")
        cand = _EXPERIMENTS / f"free_swing_{mname}.toml"
        if not isinstance(mname, str) or not cand.exists():
            known = sorted(f.stem.removeprefix("free_swing_")
                           for f in _EXPERIMENTS.glob("free_swing_*.toml"))
            raise ConfigError(src, "model", f"a model with a shipped free-swing experiment "
                              f"{known}, or pass --experiment", mname)
        experiment = cand
    cfg = load_experiment(experiment)
    cp, _ = load_control_points(cp_path, cfg.model)
    log = None
    if log_path is not None and Path(log_path).exists():
        log = load_log(log_path)
    return EditSession.from_experiment(cfg, cp, source=src, log=log,
                                       log_source=str(log_path))


def open_editor(cp_path, experiment=None, log_path=None, out_path=None, *,
                animate: bool = True) -> Editor:
    """:func:`open_session` plus the figure; ``s`` saves to ``out_path`` / ``log_path``
    (defaults: :func:`default_paths`)."""
    d_out, d_log = default_paths(cp_path)
    out_path = Path(out_path) if out_path else d_out
    log_path = Path(log_path) if log_path else d_log
    if out_path.resolve() == Path(cp_path).resolve():
        raise ConfigError(str(out_path), "--out", "a file other than the starting "
                          "control-point file (the edit log refers to it)")
    session = open_session(cp_path, experiment, log_path)
    return Editor(session, out_path=out_path, log_path=log_path, animate=animate)


def run_editor(cp_path, experiment=None, log_path=None, out_path=None,
               keys: str | None = None) -> int:
    """The ``jaxbrach edit`` command: float64, the editor window (or, with ``keys``, those
    keys sent headless with the Agg backend), then a summary line."""
    import matplotlib

    from ..experiments._free_swing import set_precision

    set_precision("float64")  # before any array is made
    if keys is not None:
        matplotlib.use("Agg")
    elif matplotlib.get_backend().lower() in _NON_INTERACTIVE:
        raise ConfigError("<display>", "matplotlib backend", "an interactive backend (a "
                          "display); without one send keys with --keys",
                          matplotlib.get_backend())
    ed = open_editor(cp_path, experiment, log_path, out_path, animate=keys is None)
    s = ed.session
    if keys is not None:
        for k in keys:
            ed.handle_key(k)
        ed.close()
    else:
        import matplotlib.pyplot as plt

        print(f"editing {cp_path} on {s.model.name}; {HELP}")
        plt.show()
    n = len(s.ops)
    if ed.n_saved is None:
        print(f"edit {cp_path}: {n} edits, not saved (s saves)")
    else:
        print(f"edit {cp_path}: {n} edits; saved {ed.n_saved} to {ed.out_path} and "
              f"{ed.log_path}" + (f" ({n - ed.n_saved} later edits not saved)"
                                  if n > ed.n_saved else ""))
    return 0
