"""Pictures of a traverse: one strobe of every swing, energies across swings."""

from __future__ import annotations

import numpy as np

from ..io import Circle, colormaps, save_figure, subplots


def plot_traverse_strobe(path, ser: dict, *, title: str = "", grasp_radius=None,
                         every_s: float = 0.2) -> None:
    """Postures every ``every_s`` s (and at each catch) along the whole traverse, one colour
    per swing; bars as dots. ``ser`` as :func:`~jaxbrach.ladder.traverse_series`."""
    t, seg, sw = ser["t"], ser["segments"], ser["swing"]
    idx = list(np.unique(np.searchsorted(t, np.arange(0.0, t[-1] + 1e-9, every_s))))
    idx += [int(np.searchsorted(t, c - 1e-9)) for c in ser["catch_times_s"]]
    idx = sorted(set(min(i, len(t) - 1) for i in idx))
    pts = np.concatenate([seg.reshape(-1, 2), ser["bars"]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    width = max(hi[0] - lo[0], 1.0)
    fig, ax = subplots(figsize=(min(3.0 + 1.6 * width, 22.0), 3.8))
    cmap = colormaps["tab10"]
    for i in idx:
        c = cmap((int(sw[i]) - 1) % 10)
        for s in seg[i]:
            ax.plot(s[:, 0], s[:, 1], "-", color=c, lw=1.2, alpha=0.75,
                    solid_capstyle="round")
    bars = ser["bars"]
    ax.plot(bars[:, 0], bars[:, 1], "o", color="k", ms=6, zorder=5, label="bars")
    for k, b in enumerate(bars):
        ax.annotate(str(k), b, textcoords="offset points", xytext=(0, 6), ha="center",
                    fontsize=8)
    if grasp_radius is not None:
        for b in bars[1:]:
            ax.add_patch(Circle(b, grasp_radius, fill=False, ls=":", color="r", lw=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("x (forward) [m]")
    ax.set_ylabel("y (up) [m]")
    ax.grid(alpha=0.3)
    ax.set_title(title + f" (a posture every {every_s:g} s, one colour per swing)", fontsize=10)
    save_figure(fig, path)


def plot_traverse_energy(path, ser: dict, catches: list, *, title: str = "") -> None:
    """E_k, E_p (m g y_COM, world y = 0) and E_k + E_p against the traverse's clock, with
    every catch marked and the kinetic energy it removed (J) written beside it."""
    t = ser["t"]
    ke, pe = ser["kinetic_J"], ser["potential_J"]
    fig, ax = subplots(2, 1, figsize=(max(7.0, 0.9 * t[-1] + 3), 5.5), sharex=True)
    ax[0].plot(t, ke, color="tab:red", lw=1, label="kinetic E_k")
    ax[0].plot(t, pe - pe[0], color="tab:blue", lw=1, label="potential E_p - E_p(0)")
    ax[0].plot(t, ke + pe - pe[0], color="k", lw=1, label="E_k + E_p - E_p(0)")
    ax[0].set_ylabel("energy [J]")
    ax[0].legend(loc="upper left", fontsize=8, ncol=3)
    ax[1].plot(t, ser["palm_distance_m"], color="tab:green", lw=1)
    ax[1].set_ylabel("palm to its target bar [m]")
    ax[1].set_xlabel("time along the traverse [s]")
    ax[1].set_yscale("log")
    for k, (tc, c) in enumerate(zip(ser["catch_times_s"], catches, strict=False)):
        for a in ax:
            a.axvline(tc, color="grey", ls="--", lw=0.7)
        ax[0].annotate(f"catch {k + 1}\n-{c.energy_lost:.1f} J", (tc, ax[0].get_ylim()[0]),
                       textcoords="offset points", xytext=(2, 3), fontsize=7)
    for a in ax:
        a.grid(alpha=0.3)
    if title:
        ax[0].set_title(title)
    save_figure(fig, path)
