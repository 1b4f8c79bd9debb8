"""Stick-figure animations of a run: the moving counterpart of the strobes (thesis Figs
8.1, 8.3), as a GIF (matplotlib's Pillow writer) and an MP4 when ffmpeg is installed.

Small files by construction: one frame per ``1/fps`` s of playback (the trajectories are
sampled every 2.5-5 ms), a 480-pixel-wide figure, a handful of flat colours and no
anti-aliasing, so consecutive frames differ only where the body moves.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from ._files import atomic_path  # noqa: E402
from ._plots import draw_bars  # noqa: E402

BODY_COLOR = "#31688e"   # viridis's blue, the strobes' early postures
PALM_COLOR = "tab:orange"
_FLAT = {"lines.antialiased": False, "patch.antialiased": False, "text.antialiased": False}
MARGIN_M = 0.15


def frame_times(t, fps: float = 25, speed: float = 1.0) -> np.ndarray:
    """(F,) s: the simulated times shown, evenly spaced from ``t[0]`` to ``t[-1]`` (both
    shown), ``F = round(duration * fps / speed)`` (at least 2) so that playing them at
    ``fps`` frames/s lasts ``duration / speed`` s."""
    t = np.asarray(t, dtype=float)
    n = max(2, int(round((t[-1] - t[0]) * fps / speed))) if t[-1] > t[0] else 1
    return np.linspace(t[0], t[-1], n)


def _nearest(t: np.ndarray, tf: np.ndarray) -> np.ndarray:
    """Index of the sample of ``t`` nearest each of ``tf``."""
    i = np.clip(np.searchsorted(t, tf), 1, len(t) - 1) if len(t) > 1 else np.zeros(len(tf), int)
    if len(t) > 1:
        i = np.where(tf - t[i - 1] < t[i] - tf, i - 1, i)
    return i.astype(int)


def camera(segments, bars, *, window_m: float = 3.0, follow_above_m: float = 4.5,
           smooth: int = 1) -> tuple[np.ndarray, tuple[float, float]]:
    """Per-frame x limits (F, 2) m and fixed y limits (m) with equal aspect in mind.

    A scene (all ``segments`` (F, L, 2, 2) and ``bars`` (B, 2)) at most
    ``follow_above_m`` wide is shown whole in every frame; a wider one (a ladder of bars)
    through a ``window_m``-wide window centred on the mean x of the frame's points,
    averaged over ``smooth`` frames and kept inside the scene.
    """
    pts = np.asarray(segments, dtype=float).reshape(len(segments), -1, 2)
    b = np.asarray(bars, dtype=float).reshape(-1, 2)
    b = b[np.all(np.isfinite(b), axis=1)]
    allx = np.concatenate([pts[..., 0].ravel(), b[:, 0]])
    ally = np.concatenate([pts[..., 1].ravel(), b[:, 1]])
    x0, x1 = np.nanmin(allx) - MARGIN_M, np.nanmax(allx) + MARGIN_M
    ylim = (float(np.nanmin(ally) - MARGIN_M), float(np.nanmax(ally) + MARGIN_M))
    if x1 - x0 <= follow_above_m:
        return np.tile([x0, x1], (len(pts), 1)), ylim
    fin = np.isfinite(pts[..., 0])
    c = np.where(fin, pts[..., 0], 0.0).sum(axis=1) / np.maximum(fin.sum(axis=1), 1)
    c = np.where(fin.any(axis=1), c, (x0 + x1) / 2)
    k = max(1, int(smooth))
    if k > 1:  # centred moving average, edges padded with the end values
        cp = np.pad(c, (k // 2, k - 1 - k // 2), mode="edge")
        c = np.convolve(cp, np.ones(k) / k, mode="valid")
    c = np.clip(c, x0 + window_m / 2, x1 - window_m / 2)
    return np.stack([c - window_m / 2, c + window_m / 2], axis=1), ylim


def _still_layer(fig, ax):
    """Render ``fig`` once, show that picture in place of ``ax`` and the figure's texts,
    and return an empty axes over the same data area for what moves: a frame then draws
    one image and the moving artists instead of every tick label."""
    fig.canvas.draw()
    still = np.asarray(fig.canvas.buffer_rgba()).copy()
    top = fig.add_axes(ax.get_position(), xlim=ax.get_xlim(), ylim=ax.get_ylim())
    top.patch.set_visible(False)
    for artist in [ax, *fig.texts]:
        artist.set_visible(False)
    fig.figimage(still, origin="upper", zorder=-1)
    return top


def _mark_label(marks: Sequence[tuple[float, str]], t: float) -> str:
    """The label of the latest mark at or before ``t`` s ("" if none)."""
    past = [lab for tm, lab in sorted(marks, key=lambda m: m[0]) if tm <= t + 1e-9]
    return past[-1] if past else ""


def animate(path: str | Path, segments, t, bars, *, bar_labels: Sequence[str] | None = None,
            marks: Sequence[tuple[float, str]] = (), catches: Sequence[float] = (),
            title: str = "", fps: int = 25,
            speed: float = 1.0, palm=None, grasp_radius: float | None = None,
            mp4: bool = True, window_m: float = 3.0, follow_above_m: float = 4.5,
            width_px: int = 640, dpi: int = 100,
            on_start: Callable[[int, float], None] | None = None) -> list[Path]:
    """Render a stick-figure animation; returns the paths written (GIF first).

    ``segments`` (T, L, 2, 2) m: per sample per link its ``[proximal, distal]`` points in
    world coordinates; ``t`` (T,) s; ``bars`` (B, 2) m, drawn as the strobes draw them
    (``bar_labels`` (B,) e.g. "holding bar"/"rear bar"/"target bar" colour them and make
    a legend). ``marks``: ``(time s, label)`` events (release, grasp, catches): the
    latest one's label joins the caption ``t = 0.535 s`` from its time on. ``palm``
    (T, 2) m: the grasping palm, drawn as a dot; the bar within 0.1 m of it at each of
    the ``catches`` times (s) is ringed from then on.
    ``fps`` frames/s of playback, ``speed`` simulated seconds per second of playback.
    The scene is shown whole, or followed through a ``window_m``-wide window when it is
    wider than ``follow_above_m`` m (:func:`camera`). Writes ``path`` (.gif, Pillow) and,
    if ``mp4`` and ffmpeg is available, the same name with .mp4 (H.264), each atomically.
    ``on_start(frames, playback_s)`` is called before rendering.
    """
    path = Path(path)
    seg = np.asarray(segments, dtype=float)
    t = np.asarray(t, dtype=float)
    bars = np.asarray(bars, dtype=float).reshape(-1, 2)
    if seg.ndim != 4 or seg.shape[2:] != (2, 2) or seg.shape[0] != t.shape[0]:
        raise ValueError(f"segments: expected shape (T, L, 2, 2) with T = len(t) = {len(t)}, "
                         f"got {seg.shape}")
    if t.ndim != 1 or len(t) < 1 or not np.all(np.diff(t) > 0):
        raise ValueError("t: expected increasing sample times (T,) s")
    if fps <= 0 or speed <= 0:
        raise ValueError(f"fps and speed: expected positive numbers, got {fps}, {speed}")
    if path.suffix.lower() != ".gif":
        raise ValueError(f"path: expected a .gif file name, got {path}")
    if bar_labels is not None and len(bar_labels) != len(bars):
        raise ValueError(f"bar_labels: expected {len(bars)} labels, got {len(bar_labels)}")

    tf = frame_times(t, fps, speed)
    idx = _nearest(t, tf)
    seg = seg[idx]
    pal = None if palm is None else np.asarray(palm, dtype=float)[idx]
    xlim, ylim = camera(seg, bars, window_m=window_m, follow_above_m=follow_above_m,
                        smooth=round(0.5 * fps / speed))
    rings = []  # (time s, bar index): the bar caught at a mark
    if palm is not None and len(bars):
        pfull = np.asarray(palm, dtype=float)
        for tm in catches:
            p = pfull[_nearest(t, np.array([tm]))[0]]
            d = np.linalg.norm(bars - p, axis=1)
            if np.nanmin(d) < 0.1:
                rings.append((tm, int(np.nanargmin(d))))

    width_m = xlim[0, 1] - xlim[0, 0]
    height_m = ylim[1] - ylim[0]
    # title; tick labels, x label and the bars' legend below the axes
    top_px, bottom_px = (34 if title else 12), (70 if bar_labels is not None else 50)
    axes_h = (width_px - 90) * height_m / width_m
    h_px = 2 * round(min(max(axes_h + top_px + bottom_px, 240), 600) / 2)  # even for H.264
    fig = plt.figure(figsize=(width_px / dpi, h_px / dpi), dpi=dpi)
    with plt.rc_context(_FLAT):
        ax = fig.add_axes((78 / width_px, bottom_px / h_px, (width_px - 90) / width_px,
                           (h_px - top_px - bottom_px) / h_px))
        follow = np.ptp(xlim, axis=0).max() > 0
        ax.set_xlim(*xlim[0])
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_ylabel("y (up) [m]", fontsize=10)
        ax.tick_params(labelsize=9)
        if title:
            fig.text(0.5, 1 - 8 / h_px, title, ha="center", va="top", fontsize=11)

        def scene(a) -> None:  # bars, their legend and the x label: still or moving
            a.set_xlabel("x (forward) [m]", fontsize=10, labelpad=2)
            draw_bars(a, bars, bar_labels, grasp_radius=grasp_radius, ms=8)
            if bar_labels is not None:  # a row below the x label, clear of the body
                a.legend(loc="upper center", bbox_to_anchor=(0.5, -38 / (h_px - top_px
                         - bottom_px)), ncol=4, fontsize=9, frameon=False,
                         borderaxespad=0, handletextpad=0.3)

        if follow:  # the x axis and the bars move with the camera
            ax.tick_params(axis="x", bottom=False, labelbottom=False)
            top = _still_layer(fig, ax)
            top.set_frame_on(False)
            top.yaxis.set_visible(False)
            top.tick_params(labelsize=9)
            scene(top)
        else:
            scene(ax)
            top = _still_layer(fig, ax)
            top.set_axis_off()
        (body,) = top.plot([], [], "-o", color=BODY_COLOR, lw=3, ms=3.5,
                           solid_capstyle="round")
        (hand,) = top.plot([], [], "o", color=PALM_COLOR, ms=6)
        (ring,) = top.plot([], [], "o", mfc="none", mec="r", mew=2, ms=14)
        caption = top.text(0.02, 0.97, "", transform=top.transAxes, ha="left", va="top",
                           fontsize=10, family="monospace")

        def draw(k: int) -> None:
            s = seg[k]  # (L, 2, 2)
            xy = np.concatenate([s, np.full((len(s), 1, 2), np.nan)], axis=1).reshape(-1, 2)
            body.set_data(xy[:, 0], xy[:, 1])
            if pal is not None:
                hand.set_data([pal[k, 0]], [pal[k, 1]])
            on = [b for tm, b in rings if tm <= tf[k] + 1e-9]
            ring.set_data(bars[on, 0], bars[on, 1]) if on else ring.set_data([], [])
            label = _mark_label(marks, tf[k])
            speed_txt = f" (x{speed:g})" if speed != 1 else ""
            caption.set_text(f"t = {tf[k]:.3f} s{speed_txt}" + (f"   {label}" if label else ""))
            if follow:
                top.set_xlim(*xlim[k])

        if on_start is not None:
            on_start(len(tf), len(tf) / fps)
        writers = [(path, animation.PillowWriter(fps=fps))]
        if mp4 and animation.writers.is_available("ffmpeg"):
            writers.append((path.with_suffix(".mp4"),
                            animation.FFMpegWriter(fps=fps, codec="libx264", bitrate=-1,
                                                   extra_args=["-pix_fmt", "yuv420p"])))
        written = []
        try:
            for out, writer in writers:
                with atomic_path(out) as tmp, writer.saving(fig, str(tmp), dpi):
                    for k in range(len(tf)):
                        draw(k)
                        writer.grab_frame()
                written.append(out)
        finally:
            plt.close(fig)
    return written
