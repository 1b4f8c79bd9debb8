"""Figures of a run: energy/distance against time (thesis Figs 8.2, 8.4) and strobes
(Figs 8.1, 8.3). Matplotlib with the Agg backend; every axis carries its unit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ._files import atomic_write_bytes

# Figures are built on matplotlib's object API with the Agg canvas, never through pyplot:
# importing pyplot (its backend machinery) cost ~0.7 s of a CLI run's start-up, measured
# (issue 11 §4), and no global figure state is kept.


def subplots(*args, figsize=None, layout=None, **kwargs):
    """``(figure, axes)`` like ``pyplot.subplots``, on an Agg canvas (PNG output)."""
    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*args, **kwargs)


def save_figure(fig, path: str | Path, *, trim: bool = True) -> None:
    """Write ``fig`` as a PNG, atomically. ``trim`` crops the white margin
    (``bbox_inches="tight"``), which draws the figure twice: the two figures of every run
    directory skip it (measured ~0.6 s each of a CLI run), summary figures keep it."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, **({"bbox_inches": "tight"} if trim else {}))
    atomic_write_bytes(path, buf.getvalue())


def plot_energy_distance(path, t, kinetic, com_height, distance, *, weight_N, title="",
                         grasp_radius=None, release=0.0, reference: dict | None = None,
                         grasp_time: float | None = None) -> None:
    """Three stacked panels: kinetic energy (J), COM height (m) with potential energy (J)
    on a twin axis (``weight_N`` = m g converts), and palm-to-target distance (m).
    ``reference`` maps "kinetic"/"com"/"distance" to ``[(t, value), ...]`` thesis marks
    (``t`` None: a level, drawn as a dashed line) and "label" to their legend entry;
    ``grasp_time`` (s) draws the grasp on every panel (:func:`mark_grasp`)."""
    t = np.asarray(t)
    fig, ax = subplots(3, 1, figsize=(7, 7.5), sharex=True)
    ax[0].plot(t, kinetic, color="tab:red")
    ax[0].set_ylabel("kinetic energy E_K [J]")
    ax[1].plot(t, com_height, color="tab:blue", label="COM height")
    ax[1].set_ylabel("COM height above bar [m]\n(thesis's E_P)")
    tw = ax[1].twinx()
    tw.set_ylabel("potential energy m g y [J]")
    ax[2].plot(t, distance, color="tab:green")
    ax[2].set_ylabel("palm to target [m]")
    ax[2].set_xlabel("time [s]")
    if grasp_radius is not None:
        ax[2].axhline(grasp_radius, ls=":", color="k", lw=1, label="grasp radius")
    if release > 0:
        for a in ax:
            a.axvline(release, ls="--", color="grey", lw=0.8)
    for key, a in {"kinetic": ax[0], "com": ax[1], "distance": ax[2]}.items():
        for tt, yy in (reference or {}).get(key, []):
            if tt is None:
                a.axhline(yy, color="k", ls="--", lw=1.2)
            else:
                a.plot([tt], [yy], marker="x", color="k", ms=9, mew=2)
    lo, hi = ax[1].get_ylim()  # after every mark: the twin axis follows the final limits
    tw.set_ylim(lo * weight_N, hi * weight_N)
    if reference:
        levels = any(tt is None for v in reference.values() if isinstance(v, list)
                     for tt, _ in v)
        ax[0].plot([], [], "k--" if levels else "kx", label=reference.get("label", "thesis"))
    for a in ax:
        a.grid(alpha=0.3)
    mark_grasp(ax, grasp_time, legend=False)
    if title:
        ax[0].set_title(title)
    # one legend below the panels, clear of the peaks; room for the twin axis' label
    handles = [h for a in (ax[0], ax[2]) for h in zip(*a.get_legend_handles_labels())]
    fig.legend(*zip(*handles), loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.14, right=0.86, bottom=0.12, top=0.94)
    save_figure(fig, path, trim=False)


def mark_grasp(axes, grasp_time: float | None, *, legend_ax=None, legend: bool = True
               ) -> None:
    """The grasp as a solid vertical line on every time axis in ``axes``, labelled once
    (``grasp at 0.931 s``; the run's samples stop there); a miss says so in the first
    axis' legend ("no grasp"). ``legend_ax`` (default the first axis) gets the entry, and
    draws its legend unless ``legend`` is false (the caller then places it)."""
    axes = list(np.ravel(axes))
    lab = axes[0] if legend_ax is None else legend_ax
    if grasp_time is None or not np.isfinite(grasp_time):
        lab.plot([], [], " ", label="no grasp")
    else:
        for a in axes:
            a.axvline(grasp_time, color="tab:purple", lw=1.4)
        lab.plot([], [], color="tab:purple", lw=1.4, label=f"grasp at {grasp_time:.3f} s")
    if legend:
        lab.legend(loc="upper right", fontsize=8)


_BAR_COLORS = {"holding bar": "k", "rear bar": "tab:grey", "target bar": "tab:red"}
#: a strobe's legend: one row below the axes, clear of the postures
_BELOW = {"loc": "upper center", "bbox_to_anchor": (0.5, -0.12), "ncol": 2, "fontsize": 8,
          "frameon": False}


def draw_bars(ax, positions, labels=None, *, grasp_radius=None, ms=9) -> list:
    """Bars as filled circles on ``ax``: ``positions`` (B, 2) m, coloured by their
    ``labels`` (holding bar black, rear bar grey, target bar red; unlabelled bars black),
    non-finite positions skipped; a dotted circle of ``grasp_radius`` m around the target
    bar. The look of every strobe and animation. Returns the bars' Line2D artists."""
    labels = list(labels) if labels is not None else [None] * len(positions)
    out = []
    for label, p in zip(labels, positions, strict=True):
        p = np.asarray(p, dtype=float)
        if np.all(np.isfinite(p)):
            out += ax.plot(*p, "o", color=_BAR_COLORS.get(label, "k"), ms=ms, label=label)
        if grasp_radius is not None and label == "target bar":
            ax.add_patch(Circle(p, grasp_radius, fill=False, ls=":", color="r"))
    return out


def _draw_strobe(ax, frames, bars, grasp_radius, *, legend=True):
    """Stick figures (start and end postures bold, Fig. 8.1b) and bars on ``ax``."""
    cmap = colormaps["viridis"]
    k = max(len(frames) - 1, 1)
    for j, seg in enumerate(frames):
        c = cmap(j / k)
        ends = j in (0, len(frames) - 1)
        for s in seg:
            ax.plot(s[:, 0], s[:, 1], "-", color=c, lw=3.2 if ends else 1.6,
                    alpha=1.0 if ends else 0.6, solid_capstyle="round")
    draw_bars(ax, list(bars.values()), list(bars), grasp_radius=grasp_radius)
    ax.set_aspect("equal")
    ax.set_xlabel("x (forward) [m]")
    ax.set_ylabel("y (up) [m]")
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(**_BELOW)
    return cmap


def plot_strobe(path, frames: list[np.ndarray], bars: dict[str, np.ndarray], *, title="",
                grasp_radius=None, times=None, grasp_time: float | None = None,
                grasp_point=None) -> None:
    """Stick figures over time. ``frames`` is a list of (n, 2, 2) arrays of link
    segments ``[proximal, distal]`` in m; ``bars`` maps a label to a (2,) position.
    ``grasp_time`` (s): the last posture is the grasp, marked on the time colour bar
    and by a star at ``grasp_point`` ((2,) m, the palm) if given."""
    fig, ax = subplots(figsize=(7, 6))
    cmap = _draw_strobe(ax, frames, bars, grasp_radius)
    if grasp_time is not None and np.isfinite(grasp_time) and grasp_point is not None:
        ax.plot(*np.asarray(grasp_point, float), "*", color="tab:purple", ms=14,
                label=f"palm at the grasp ({grasp_time:.3f} s)")
        ax.legend(**_BELOW)
    if times is not None and len(times) > 1:
        sm = ScalarMappable(cmap=cmap, norm=Normalize(times[0], times[-1]))
        cb = fig.colorbar(sm, ax=ax, label="time [s]" + (
            "" if grasp_time is None else " (ends at the grasp)"))
        if grasp_time is not None and np.isfinite(grasp_time):
            cb.ax.axhline(grasp_time, color="tab:purple", lw=2)
    if title:
        ax.set_title(title)
    save_figure(fig, path, trim=False)


def plot_strobe_stages(path, panels: list[tuple[str, list[np.ndarray]]],
                       bars: dict[str, np.ndarray], *, title="", grasp_radius=None) -> None:
    """One strobe per stage of a piece of work (thesis Figs 8.25-8.26), side by side on
    shared axes: ``panels`` is a list of (caption, frames as in :func:`plot_strobe`),
    each from the start to the grasp or the end of the run (dark to light)."""
    n = max(len(panels), 1)
    ncol = min(n, 3)
    nrow = -(-n // ncol)
    fig, axes = subplots(nrow, ncol, figsize=(4.6 * ncol, 4.3 * nrow), sharex=True,
                             sharey=True, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(panels):
            ax.set_visible(False)
            continue
        caption, frames = panels[k]
        _draw_strobe(ax, frames, bars, grasp_radius, legend=False)
        ax.set_title(caption, fontsize=9)
    if title:
        fig.suptitle(title)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="lower center", ncol=4,
               fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))  # the legend's row below the panels
    save_figure(fig, path)


def place_labels(ax, points, texts, *, fontsize=7) -> list:
    """Annotate ``points`` (display order) with ``texts`` so that no two labels overlap:
    each label takes the first of a ring of offsets around its point whose box is clear of
    the labels placed before it and of every point (greedy; falls back to the first
    offset). Returns the annotations."""
    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    pts = ax.transData.transform(np.asarray(points, float).reshape(-1, 2))
    offsets = [(5, 4), (5, -11), (-5, 4), (-5, -11), (5, 14), (-5, 14), (5, -21),
               (-5, -21), (14, -3), (-14, -3), (5, 24), (-5, 24), (5, -31), (-5, -31)]
    placed, out = [], []
    for (px, py), text in zip(pts, texts, strict=True):
        ann = ax.annotate(text, ax.transData.inverted().transform((px, py)),
                          textcoords="offset points", xytext=offsets[0], fontsize=fontsize)

        def box_at(dx, dy, ann=ann):
            ann.xyann = (dx, dy)
            ann.set_horizontalalignment("left" if dx >= 0 else "right")
            return ann.get_window_extent(renderer).expanded(1.05, 1.1)

        for dx, dy in offsets:
            box = box_at(dx, dy)
            if not (any(box.overlaps(b) for b in placed)
                    or any(box.contains(qx, qy) for qx, qy in pts)):
                break
        else:
            box = box_at(*offsets[0])
        placed.append(box)
        out.append(ann)
    return out
