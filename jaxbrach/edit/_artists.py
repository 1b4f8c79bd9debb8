"""The editor's fast-drawing pieces (thesis §6.3's interface redrawn every frame): a
monospace text artist that draws from a glyph cache, the control-point cursors, the
inset box of a panel, and the geometry of the screen regions to blit."""

from __future__ import annotations

import math

import matplotlib as mpl
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.text import Text
from matplotlib.transforms import Bbox, BboxBase, IdentityTransform


class Inset(BboxBase):
    """``bbox`` less ``px`` pixels plus ``pt`` points on each side, following it (resize,
    dpi). The blitted artists are clipped to their axes' ``Inset(ax.bbox, fig, 1.5)``:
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


_GLYPHS: dict = {}  # (font, dpi, rendering settings) -> advance, glyph bitmaps, layouts


class MonoText(Text):
    """Multi-line monospace text that the Agg renderer draws from cached glyph bitmaps.

    Each character is rendered once (by Agg's own ``draw_text``, at a quarter-pixel
    horizontal phase) and kept as a coverage bitmap; a draw pastes the characters of
    every line into one bitmap at ``column x advance`` and draws it with one
    ``draw_text_image`` -- the call Agg text drawing ends in, so colour, alpha and clip
    are applied as for any text. Baselines come from :class:`~matplotlib.text.Text`'s
    layout of the same number of lines (rounded to whole pixels; every line gets the
    font's line height, so lines do not shift as their characters change). Only
    ``ha="left"``, ``va="top"``, no rotation, math, TeX, path effects or box; anything
    else, and every other renderer (PDF, SVG, ...), draws as a plain Text.
    ``drawn_extent``: the display-pixel box ``(x0, y0, x1, y1)`` of the last fast draw
    (None if there was none), for blitting just the text.
    """

    PHASES = 4
    disabled = False  # set if the fast path ever fails (see draw)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.drawn_extent: tuple[int, int, int, int] | None = None

    def _fast(self, renderer) -> bool:
        return (hasattr(getattr(renderer, "_renderer", None), "draw_text_image")
                and hasattr(renderer, "buffer_rgba") and self.get_rotation() == 0
                and not self.get_usetex() and self.get_ha() == "left"
                and self.get_va() == "top" and not self.get_path_effects()
                and self.get_bbox_patch() is None and "$" not in self.get_text())

    def _font(self, renderer) -> dict:
        prop = self._fontproperties
        key = (hash(prop), renderer.dpi, bool(self._antialiased),
               mpl.rcParams["text.hinting"], mpl.rcParams["text.hinting_factor"])
        f = _GLYPHS.get(key)
        if f is None:
            w1 = renderer.get_text_width_height_descent("0", prop, False)[0]
            w = renderer.get_text_width_height_descent("0" * 101, prop, False)[0]
            _, h, _ = renderer.get_text_width_height_descent("lp", prop, False)
            f = _GLYPHS[key] = {"adv": (w - w1) / 100.0, "em": h, "glyphs": {},
                                "layouts": {}}
        return f

    def _glyph(self, f: dict, ch: str, phase: int, dpi: float):
        """(coverage, dx, dy) of ``ch``: its bitmap's top-left corner from the pen
        position on the baseline, pixels (y down); None for a blank character."""
        key = (ch, phase)
        if key not in f["glyphs"]:
            from matplotlib.backends.backend_agg import RendererAgg

            pad = int(math.ceil(2 * f["em"])) + 4
            r = RendererAgg(2 * pad, 2 * pad, dpi)
            gc = r.new_gc()
            gc.set_foreground("k")
            gc.set_antialiased(self._antialiased)
            r.draw_text(gc, pad + phase / self.PHASES, pad, ch, self._fontproperties, 0)
            gc.restore()
            a = np.asarray(r.buffer_rgba())[..., 3]
            ys, xs = np.nonzero(a)
            g = None
            if len(ys):
                y0, x0 = int(ys.min()), int(xs.min())
                g = (np.ascontiguousarray(a[y0:ys.max() + 1, x0:xs.max() + 1]), x0 - pad,
                     y0 - pad)
            f["glyphs"][key] = g
        return f["glyphs"][key]

    def _baselines(self, f: dict, n: int, renderer) -> list:
        """Offsets (x, y) of the ``n`` lines' baselines from the text position, display
        pixels: Text's own layout of ``n`` lines of one digit."""
        key = (n, self._linespacing)
        if key not in f["layouts"]:
            t = Text(0, 0, "\n".join(["0"] * n), fontproperties=self._fontproperties,
                     linespacing=self._linespacing, va="top", ha="left")
            t.set_figure(self.get_figure(root=True))
            f["layouts"][key] = [xy for _line, _wad, xy in t._get_layout(renderer)[1]]
        return f["layouts"][key]

    def draw(self, renderer):
        self.drawn_extent = None
        if MonoText.disabled or not self._fast(renderer):
            return super().draw(renderer)
        try:
            return self._draw_fast(renderer)
        except (AttributeError, TypeError, ValueError, IndexError, KeyError):
            # the matplotlib internals used here (Text._get_layout, the Agg renderer's
            # draw_text_image) changed: plain text from now on, slower but right
            MonoText.disabled = True
            self.drawn_extent = None
            return super().draw(renderer)

    def _draw_fast(self, renderer):
        self._renderer = renderer
        if not self.get_visible() or self.get_text() == "":
            return
        x, y = self.get_transform().transform(self.get_unitless_position())
        if not (np.isfinite(x) and np.isfinite(y)):
            return
        f = self._font(renderer)
        lines = self.get_text().split("\n")
        H, P, glyphs, dpi = renderer.height, self.PHASES, f["glyphs"], renderer.dpi
        cols = {}  # x offset of the line -> column -> (pixel, phase)
        placed = []
        for (ox, oy), line in zip(self._baselines(f, len(lines), renderer), lines,
                                  strict=True):
            by = round(H - (y + oy))  # baseline, rows from the top
            col = cols.get(ox)
            if col is None or len(col) < len(line):
                col = cols[ox] = []
                for j in range(max(len(ln) for ln in lines)):
                    px = x + ox + j * f["adv"]
                    ix = math.floor(px)
                    ph = round((px - ix) * P)
                    col.append((ix + 1, 0) if ph == P else (ix, ph))
            for ch, (ix, ph) in zip(line, col):
                if ch != " ":
                    g = glyphs[(ch, ph)] if (ch, ph) in glyphs else self._glyph(f, ch, ph, dpi)
                    if g is not None:
                        placed.append((g[0], ix + g[1], by + g[2]))
        if not placed:
            return
        xs = np.array([(gx, gy, gx + a.shape[1], gy + a.shape[0]) for a, gx, gy in placed])
        X0, Y0 = xs[:, :2].min(axis=0)
        X1, Y1 = xs[:, 2:].max(axis=0)
        X0, Y0, X1, Y1 = int(X0), int(Y0), int(X1), int(Y1)
        Z = np.zeros((Y1 - Y0, X1 - X0), np.uint8)
        for a, gx, gy in placed:
            sub = Z[gy - Y0:gy - Y0 + a.shape[0], gx - X0:gx - X0 + a.shape[1]]
            np.maximum(sub, a, out=sub)  # neighbours' antialiased edges may touch
        renderer.open_group("text", self.get_gid())
        gc = renderer.new_gc()
        gc.set_foreground(mpl.colors.to_rgba(self.get_color()), isRGBA=True)
        gc.set_alpha(self.get_alpha())
        gc.set_url(self._url)
        gc.set_antialiased(self._antialiased)
        self._set_gc_clip(gc)
        renderer._renderer.draw_text_image(Z, X0, Y1, 0, gc)  # y: the bitmap's bottom row
        gc.restore()
        renderer.close_group("text")
        self.drawn_extent = (X0, int(H) - Y1, X1, int(H) - Y0)


class Cursors(LineCollection):
    """The time cursor of every torque panel as one artist (one draw a frame, not one a
    panel): a vertical line at time ``t`` across each panel's inset box, placed in
    display pixels at draw time (so at any size and dpi). ``xs``: the lines' pixel x
    at the last draw (None for a panel whose view does not show ``t``)."""

    def __init__(self, panels: list, fig, **kwargs):
        super().__init__([], transform=IdentityTransform(), **kwargs)
        self.panels, self.t, self.xs = panels, 0.0, [None] * len(panels)
        self._boxes = [Inset(ax.bbox, fig, 1.5) for ax in panels]

    def draw(self, renderer):
        segs, self.xs = [], []
        for ax, box in zip(self.panels, self._boxes, strict=True):
            x = float(ax.transData.transform((self.t, 0.0))[0])
            (x0, y0), (x1, y1) = box.get_points()
            if np.isfinite(x) and x0 <= x <= x1:
                x = math.floor(x) + 0.5  # on a pixel column, crisp as a snapped line
                segs.append([(x, y0), (x, y1)])
                self.xs.append(x)
            else:
                self.xs.append(None)
        self.set_segments(segs)
        super().draw(renderer)


def link_color(model, i: int) -> str:
    name = model.names[i]
    if i == model.trunk_link:
        return "tab:blue"
    if len(name) == 3 and name[1] == "L":  # RLA, LLA, RLL, LLL: the lower links
        return "tab:green"
    return "tab:red"


def union_box(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def merge_boxes(boxes: list, overhead_px: float) -> list:
    """Fewer, larger boxes: merge two while their union adds under ``overhead_px``
    pixels to theirs (a blit's fixed cost, in pixels' worth; TkAgg's is large)."""
    bs = [tuple(b.extents) for b in boxes if b is not None]
    while len(bs) > 1:
        best = None
        for i, (a0, a1, a2, a3) in enumerate(bs):
            aa = (a2 - a0) * (a3 - a1)
            for j in range(i + 1, len(bs)):
                b0, b1, b2, b3 = bs[j]
                extra = ((max(a2, b2) - min(a0, b0)) * (max(a3, b3) - min(a1, b1))
                         - aa - (b2 - b0) * (b3 - b1))
                if extra < overhead_px and (best is None or extra < best[0]):
                    best = (extra, i, j)
        if best is None:
            break
        _, i, j = best
        u = union_box(bs[i], bs[j])
        bs = [b for k, b in enumerate(bs) if k != i and k != j] + [u]
    return [Bbox([b[:2], b[2:]]) for b in bs]


def clip_to(ext, bbox):
    """``ext`` (x0, y0, x1, y1) within ``bbox`` as a Bbox (None if empty)."""
    if ext is None:
        return None
    (bx0, by0), (bx1, by1) = bbox.get_points()
    x0, y0 = max(ext[0], bx0), max(ext[1], by0)
    x1, y1 = min(ext[2], bx1), min(ext[3], by1)
    return Bbox([[x0, y0], [x1, y1]]) if x1 > x0 and y1 > y0 else None
