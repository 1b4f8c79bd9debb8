"""The interactive-control editor (thesis §6.3): ``jaxbrach edit <control-point file>``.

One matplotlib figure in three parts, as in thesis Fig. 6.3:

* **motion** (right): the stick figure (trunk blue, upper arms/legs red, lower green)
  and the three bars (holding bar at the model anchor, rear bar, target bar with its
  grasp radius), animated (``fps`` frames a second, by a canvas timer) looping over the
  repetition interval at the playback speed: each frame advances the playback by the
  wall-clock time since the previous frame x speed, so the speed holds at any frame
  rate down to 2 a second. Time the editor is not animating is not played: the clock
  restarts after a key (re-simulation and redraw) and after a full figure draw, and a
  longer gap between two frames than :data:`STALL_S` (the event loop held up: a window
  drag, a stalled machine) counts as :data:`STALL_S`;
* **information** (left): the state, redrawn every frame -- phase, kinetic and
  potential energy (J), the palm distance sensor and the closest approach so far (m,
  from the release on), the joint angles (deg); below it the controller (open-loop
  control points), the selection with its value, step and limit, the repetition
  interval, speed, backups and the last action, redrawn on a key;
* **torque curves** (bottom): every edited joint's B-spline with its control points
  (squares at their Greville abscissae), the selected joint framed in red and its
  selected point a large square, the ``±torque_limit`` bounds, a time cursor and the
  repetition interval shaded.

Drawing is layered so that a frame costs little (it ran at 2-4 frames a second when
every frame redrew every changing artist and blitted ten panels): a full figure draw
(start, resize, pan/zoom) leaves the animated artists out and keeps each panel's
background; a key redraws the torque panels' curves, points, selection and shading onto
their backgrounds once and keeps that as the panels' frame background, and the status
text; a frame restores the backgrounds and draws only the stick figure (one line
collection), the state text and the time cursors (one collection), and blits only the
boxes that changed (the figure's old and new box, the text's, a strip round each
cursor), merged into a few (:data:`BLIT_OVERHEAD_PX`); a frame whose sample did not
change (slow playback) draws nothing. The two text panels are monospace :class:`MonoText`, which
Agg draws from cached glyph bitmaps (matplotlib 3.11 renders text glyph by glyph in
Python, ~0.3 ms a glyph, ~100 ms for the state panel). The timer's interval is trimmed
each frame towards ``1 / fps`` between frame starts (backends wait the interval after
the callback).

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
from matplotlib.collections import LineCollection
from matplotlib.transforms import ScaledTranslation

from .._configs import as_file, shipped_dir, shipped_names, writable_default
from .._errors import ConfigError
from ..sim import Phase
from ._artists import Cursors, Inset, MonoText, clip_to, link_color, merge_boxes, union_box
from ._session import EditSession, control_point_span

NON_INTERACTIVE_BACKENDS = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}
HELP = ("keys: a/z raise/lower   [ ] joint   < > point   - + speed\n"
        "      b backup   r restore   i repetition   s save")
STALL_S = 0.5  # a longer gap between two frames is played as this long (module docstring)
BLIT_OVERHEAD_PX = 150_000  # what one blit costs beyond its pixels (TkAgg: Tk scans the
# whole image's alpha on every put, ~2.4 ms here, as much as ~180k pixels blitted)
X_MARGIN = 0.04  # torque panels: time axis margin (fraction of the run), for the end points


class Editor:
    """The interactive-control figure over an :class:`EditSession` (module docstring).

    ``out_path`` / ``log_path``: where ``s`` writes the control points and the edit log.
    ``animate``: play the motion (``fps`` frames per second, layered blitting; ``anim``
    is the canvas timer, ``n_frames`` counts the frames drawn); without it (headless
    use) keys and ``advance`` only update the artists: render with ``fig.canvas.draw()``
    or ``fig.savefig``.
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
        from ..control import basis_matrix

        self._B = np.asarray(basis_matrix(self._t_curve, cp.n_points, cp.t0, cp.t1))
        self._tk = session.point_times
        session.series  # noqa: B018  (simulate now: the figure needs a run)
        self.playback_time = session.repetition[0]
        self._last_wall = None
        self.fig = plt.figure(figsize=(13.5, 8.6))
        mgr = self.fig.canvas.manager
        if mgr is not None:
            name = Path(session.source).name if session.source else "control points"
            mgr.set_window_title(f"jaxbrach edit - {name}")
        hid = getattr(mgr, "key_press_handler_id", None) if mgr is not None else None
        if hid is not None:
            self.fig.canvas.mpl_disconnect(hid)
        self.anim = None  # the playback timer (with the animation)
        self.n_frames = 0
        self._bg = None  # panel -> background without the animated artists (full draw)
        self._bg_key = None  # torque panels' backgrounds with their key layer drawn
        self._views = None  # the panels' view limits the backgrounds were drawn for
        self._layer = 0  # bumped by every redraw (the key layer changed)
        self._shown = None  # (series, sample, layer) on screen
        self._ext: dict = {}  # part -> display box it occupies on screen (to erase)
        self._motion_xy = None
        self._interval_s = 1.0 / self.fps
        self._t_tick = None
        self._build()
        self._key_cid = self.fig.canvas.mpl_connect("key_press_event", self._on_key)
        self.redraw()
        if animate:
            for a in self._animated():
                a.set_animated(True)  # left out of full draws; drawn by the layers
            c = self.fig.canvas
            c.mpl_connect("draw_event", self._on_draw)
            c.mpl_connect("resize_event", self._on_resize)
            c.mpl_connect("close_event", lambda _e: self.anim.stop())
            self.anim = c.new_timer(interval=1000.0 / self.fps)
            self.anim.add_callback(self._tick)
            c.draw()  # the backgrounds and the first frame
            self.anim.start()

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
        # 3 pt in from the panel's corner: the first column's and line's glyphs clear
        # the clip (below)
        inset = ScaledTranslation(3 / 72, -3 / 72, fig.dpi_scale_trans)
        self.info = self.ax_info.add_artist(
            MonoText(0.0, 1.0, "", transform=self.ax_info.transAxes + inset, **txt))
        self.status = self.ax_status.add_artist(
            MonoText(0.0, 1.0, "", transform=self.ax_status.transAxes + inset, **txt))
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
        self.stick = ax.add_collection(LineCollection(  # one segment a link
            np.zeros((model.n, 2, 2)), colors=[link_color(model, i) for i in range(model.n)],
            linewidths=4, capstyle="round", zorder=3), autolim=False)
        self.palm_dot = ax.plot([], [], "o", ms=4, color="k", zorder=4)[0]
        from matplotlib.patches import Rectangle
        from matplotlib.transforms import BboxTransformTo, blended_transform_factory

        bottom = gs[1].subgridspec(nrow, ncol, hspace=0.55, wspace=0.18)
        self.tax, self.curves, self.marks, self.sel_mark = [], [], [], []
        self.spans, self.frames = [], []
        t0, t1 = self._t_curve[0], self._t_curve[-1]
        margin = X_MARGIN * (t1 - t0)  # the end points' markers inside the panel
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
                transform=BboxTransformTo(Inset(a.bbox, fig, 1.5, 1.5)))))
            self.curves.append(a.plot([], [], "-", color="tab:blue", lw=1.4)[0])
            self.marks.append(a.plot([], [], "s", ms=4, color="tab:blue", mfc="white")[0])
            self.sel_mark.append(a.plot([], [], "s", ms=10, color="tab:red", mfc="none",
                                        mew=2)[0])
            a.set_xlim(t0 - margin, t1 + margin)
            a.set_ylim(-1.15 * lim, 1.15 * lim)
            a.tick_params(labelsize=7)
            a.set_title(f"{name} torque [N m]", fontsize=8.5, pad=2)
            if r // ncol == nrow - 1:
                a.set_xlabel("time [s]", fontsize=8)
            self.tax.append(a)
        self.cursors = fig.add_artist(Cursors(self.tax, fig, colors="k", linewidths=0.8))
        for art in self._animated():  # see Inset
            if art is self.cursors:
                continue  # inside the insets by construction
            art.set_clip_on(True)
            art.set_clip_box(Inset(art.axes.bbox, fig, 1.5))

    # --- drawing ---
    def redraw(self) -> None:
        """Update the torque panel, selection, repetition shading, motion and info for the
        current points and run (after every key). With the animation the torque panels'
        key layer, the status text and a frame are drawn and blitted at once; without
        it nothing is rendered here (call ``fig.canvas.draw()``)."""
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
        self._layer += 1
        self.draw_motion()
        if self._layers_ok():
            self._draw_key_layer()
            box = self._draw_status()
            self._show_frame(blit=True, whole_torque=True, extra=[box])

    def frame_artists(self) -> list:
        """The artists that change every frame: stick figure, state text, time cursors."""
        return [self.stick, self.palm_dot, self.info, self.cursors]

    def key_artists(self, r: int | None = None) -> list:
        """The torque panels' artists that change only with a key (of panel ``r``, or
        all): repetition shading, selection frame, curve, points, selected point."""
        rs = range(len(self.tax)) if r is None else [r]
        return [a for i in rs for a in (self.spans[i], self.frames[i], self.curves[i],
                                        self.marks[i], self.sel_mark[i])]

    def _animated(self) -> list:
        return [*self.frame_artists(), *self.key_artists(), self.status]

    def _panels(self) -> list:
        return [self.ax_motion, self.ax_info, self.ax_status, *self.tax]

    def _view_state(self) -> tuple:
        return tuple(tuple(ax.viewLim.bounds) for ax in (self.ax_motion, *self.tax))

    def _layers_ok(self) -> bool:
        """Animating, with backgrounds for the current views (a pan or zoom changes a
        view: then ask for a full draw, which makes new ones)."""
        if self.anim is None or self._bg is None:
            return False
        if self._view_state() != self._views:
            self._bg = None
            self.fig.canvas.draw_idle()
            return False
        return True

    def _on_draw(self, event) -> None:
        """After a full draw (which leaves the animated artists out): keep the panels'
        backgrounds and draw the layers (the draw's own blit shows them)."""
        c = self.fig.canvas
        if c.is_saving():  # savefig: axes draw their animated artists when saving, a
            if self.cursors.get_visible():  # figure does not; the caches stay
                self.cursors.draw(event.renderer)
            return
        self._bg = {ax: c.copy_from_bbox(ax.bbox) for ax in self._panels()}
        self._views = self._view_state()
        self._ext = {}
        self._draw_key_layer()
        self._draw_status()
        self.draw_motion()
        self._show_frame(blit=False)
        self._last_wall = None  # the full draw was a stall: not played

    def _on_resize(self, _event) -> None:
        self._bg = None  # stale until the full draw that follows

    def _draw_key_layer(self) -> None:
        c = self.fig.canvas
        self._bg_key = []
        for r, ax in enumerate(self.tax):
            c.restore_region(self._bg[ax])
            for a in self.key_artists(r):
                ax.draw_artist(a)
            self._bg_key.append(c.copy_from_bbox(ax.bbox))

    def _draw_status(self):
        """Draw the status text on its background; returns the box to blit."""
        c, ax = self.fig.canvas, self.ax_status
        c.restore_region(self._bg[ax])
        ax.draw_artist(self.status)
        return self._dirty("status", self.status.drawn_extent, ax)

    def _dirty(self, part: str, ext, ax):
        """The box to blit for ``part`` now at display box ``ext`` (None: unknown, the
        whole panel): where it was plus where it is, within ``ax``."""
        if ext is None:
            ext = tuple(ax.bbox.extents)
        box = clip_to(union_box(self._ext.get(part), ext), ax.bbox)
        self._ext[part] = ext
        return box

    def _figure_extent(self):
        if self._motion_xy is None:
            return None
        p = self.ax_motion.transData.transform(self._motion_xy)
        lo, hi = p.min(axis=0), p.max(axis=0)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            return None
        ms = max([*self.stick.get_linewidth(), self.palm_dot.get_markersize()])
        pad = ms * self.fig.dpi / 72.0 + 2.0
        return (lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)

    def _cursor_boxes(self, r: int, blit_all: bool) -> list:
        """Boxes to blit for panel ``r``'s cursor: a strip where it was and one where it
        is (one if they are close), or the whole panel."""
        ax = self.tax[r]
        x = self.cursors.xs[r]
        pad = max(self.cursors.get_linewidth()) * self.fig.dpi / 72.0 + 2.0
        y0, y1 = ax.bbox.y0, ax.bbox.y1
        new = None if x is None else (x - pad, y0, x + pad, y1)
        old = self._ext.get(("cursor", r))
        self._ext[("cursor", r)] = new
        if blit_all or old is None or new is None:
            return [ax.bbox]
        if abs(old[0] - new[0]) < 8 * pad:
            return [clip_to(union_box(old, new), ax.bbox)]
        return [clip_to(old, ax.bbox), clip_to(new, ax.bbox)]

    def _show_frame(self, blit: bool = True, whole_torque: bool = False,
                    extra: tuple = ()) -> None:
        """Restore the backgrounds, draw the frame artists, blit what changed (all the
        torque panels with ``whole_torque``, and the ``extra`` boxes) in few blits."""
        if self._bg is None:
            return
        c = self.fig.canvas
        c.restore_region(self._bg[self.ax_motion])
        for a in (self.stick, self.palm_dot):
            self.ax_motion.draw_artist(a)
        boxes = [*extra, self._dirty("motion", self._figure_extent(), self.ax_motion)]
        c.restore_region(self._bg[self.ax_info])
        self.ax_info.draw_artist(self.info)
        boxes.append(self._dirty("info", self.info.drawn_extent, self.ax_info))
        for r in range(len(self.tax)):
            c.restore_region(self._bg_key[r])
        self.fig.draw_artist(self.cursors)
        for r in range(len(self.tax)):
            boxes += self._cursor_boxes(r, whole_torque)
        if blit:
            for b in merge_boxes(boxes, BLIT_OVERHEAD_PX):
                c.blit(b)
        self._shown = (id(self.session.series), self._index(), self._layer)
        self.n_frames += 1

    def _index(self) -> int:
        ser = self.session.series
        i = int(round((self.playback_time - float(ser["t"][0])) / self.session.dt))
        return min(max(i, 0), ser["t"].shape[0] - 1)

    def draw_motion(self) -> list:
        """Update the sample at ``playback_time``: stick figure, cursors, state text
        (returns :meth:`frame_artists`; the animation draws them)."""
        ser = self.session.series
        i = self._index()
        prox, dist = ser["proximal"][i], ser["distal"][i]
        self.stick.set_segments(np.stack([prox, dist], axis=1))
        g = self.model.grasp_link
        self.palm_dot.set_data([dist[g, 0]], [dist[g, 1]])
        self._motion_xy = np.concatenate([prox, dist])
        t = float(ser["t"][i])
        self.cursors.t = t
        self.info.set_text(self.info_text(i))
        return self.frame_artists()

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

    def _on_frame(self, _frame=None) -> list:
        """One animation frame: advance the playback by the wall-clock time since the
        last frame (module docstring), draw and blit it if its sample changed."""
        now = time.perf_counter()
        wall = 0.0 if self._last_wall is None else min(now - self._last_wall, STALL_S)
        self._last_wall = now
        self.advance(wall)
        if self.anim is None:
            return self.draw_motion()
        if (id(self.session.series), self._index(), self._layer) != self._shown \
                and self._layers_ok():
            self.draw_motion()
            self._show_frame()
        return self.frame_artists()

    def _tick(self) -> None:
        start = time.perf_counter()
        self._on_frame()
        self._pace(start)

    def _pace(self, start: float) -> None:
        """Trim the timer's interval so that frames start ``1 / fps`` apart: Tk and GTK
        wait the interval after the frame's callback, Qt from its start; the measured
        period from frame start to frame start corrects either."""
        prev, self._t_tick = self._t_tick, start
        if prev is None or self.anim is None or start - prev > STALL_S:
            return
        target = 1.0 / self.fps
        self._interval_s = min(max(self._interval_s + 0.3 * (target - (start - prev)),
                                   0.001), target)
        ms = max(1, round(1000.0 * self._interval_s))
        if abs(ms - self.anim.interval) >= 2:
            self.anim.interval = ms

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
        if self._last_wall is not None:
            self._last_wall = time.perf_counter()  # re-simulating and redrawing: not played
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

        if self.anim is not None:
            self.anim.stop()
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
    from ..control import load_control_points
    from ..experiments import load_experiment
    from ._session import load_log

    src = str(cp_path)
    head = read_json(cp_path, "control-point file")
    if experiment is None:
        mname = head.data.get("model")
        cand = shipped_dir("experiments") / f"free_swing_{mname}.toml"
        if not isinstance(mname, str) or not cand.exists():
            known = shipped_names("experiments", "free_swing_")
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
    (defaults: :func:`default_paths`). ``cp_path`` may instead be an interactive-control
    config (``.toml``, :mod:`jaxbrach.edit._run`): its start points on its run, its log
    continued, ``s`` saving to that log (default) and ``<config>.edited.json``. A default
    output that would land in an installed package's configs goes to the current
    directory instead (:func:`jaxbrach._configs.writable_default`)."""
    cp_path = as_file(cp_path)
    experiment = as_file(experiment) if experiment is not None else None
    if Path(cp_path).suffix == ".toml":
        from ._run import load_interactive, open_interactive_session

        if experiment is not None:
            raise ConfigError(str(cp_path), "--experiment", "no --experiment with an "
                              "interactive config (it names its own)", str(experiment))
        cfg = load_interactive(cp_path)
        log_path = Path(log_path) if log_path else writable_default(cfg.log_path)
        out_path = Path(out_path) if out_path else writable_default(
            Path(cp_path).with_suffix(".edited.json"))
        _check_outputs(out_path, log_path)
        return Editor(open_interactive_session(cfg), out_path=out_path, log_path=log_path,
                      animate=animate)
    d_out, d_log = default_paths(cp_path)
    out_path = Path(out_path) if out_path else writable_default(d_out)
    log_path = Path(log_path) if log_path else writable_default(d_log)
    if out_path.resolve() == Path(cp_path).resolve():
        raise ConfigError(str(out_path), "--out", "a file other than the starting "
                          "control-point file (the edit log refers to it)")
    session = open_session(cp_path, experiment, log_path)
    _check_outputs(out_path, log_path)
    return Editor(session, out_path=out_path, log_path=log_path, animate=animate)


def _check_outputs(out_path: Path, log_path: Path) -> None:
    """Where ``s`` saves must be writable: refused now, not after the editing."""
    from ..io import check_output_file

    check_output_file(out_path, "--out")
    check_output_file(log_path, "--log")
