"""Economical gaits: what the catch costs against the reach it leaves (issue 28 §3).

A periodic gait (:mod:`._gait`) is one point of a manifold of them: its control points are
more unknowns than the periodicity fixes. The *economy family* moves along that manifold
in one direction, the share of kinetic energy the catch removes: one more residual row
holds it at a target (``GaitProblem.loss_target``), and the targets are reached by
continuation from the ladder's gait (:func:`._family.continuation`).

What a gait that loses little at the catch gives up is reach. A catch that removes
nothing stops a palm that was already at rest: the swing only just gets there, and a bar
a little farther is missed. Gibbons overshoot the collision-free path for a safety margin
(Usherwood and Bertram 2003). The margin measured here is the **reach margin**: how much
farther along the ladder the next bar could be, and the same open-loop swing from the
gait's start would still bring the palm within the grasp radius of it. The palm's path is
the swing on its own RK4 grid continued past the catch to the end of the control points'
interval (``T_c + tail_s``); between samples it is the cubic Hermite of the palm's
positions and velocities. A margin that reaches the end of that path is reported as a
lower bound. It includes the grasp radius: a palm that stops at the bar leaves the radius
itself, and what a faster one adds is its overshoot.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._progress import meter
from ..dynamics import palm, palm_velocity
from ._family import continuation, gait_row
from ._gait import (
    GaitProblem,
    gait_control_points,
    gait_step,
    shot_path,
    solve_gait,
)
from ._reroot import catch
from ._tracking import reference_grid

#: interpolation points per RK4 step of the palm's path
_DENSE = 32


def palm_path(gp: GaitProblem, z) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The open-loop swing of the gait ``z`` from its start on its own grid continued
    ``tail_s`` past the catch: ``(t (N + 1,) s, palm (N + 1, 2) m, palm velocity
    (N + 1, 2) m/s, the catch's sample)``."""
    ref = reference_grid(gp, z)
    m, n = gp.model, gp.n
    dtype = m.mass.dtype

    @jax.jit
    def run(z, t, h, hold):
        points, q0, qd0, r, tc = gp.unpack(z)
        cp = gait_control_points(gp, points, tc)
        bar = palm(m, q0)

        def body(x, inp):
            x1 = gait_step(gp, cp, x, *inp, bar)
            return x1, x1

        x0 = jnp.concatenate([q0, qd0])
        X = jnp.concatenate([x0[None], jax.lax.scan(body, x0, (t, h, hold))[1]])
        return (jax.vmap(lambda x: palm(m, x[:n]))(X),
                jax.vmap(lambda x: palm_velocity(m, x[:n], x[n:]))(X))

    P, V = run(jnp.asarray(z, dtype), *(jnp.asarray(a) for a in (ref.t, ref.h, ref.hold)))
    t = np.concatenate([ref.t, [ref.t[-1] + ref.h[-1]]])
    return t, np.asarray(P), np.asarray(V), ref.i_catch


def _dense(t, P, V, k0: int):
    """The palm's path from sample ``k0`` on, ``_DENSE`` points per step (cubic Hermite)."""
    s = np.linspace(0.0, 1.0, _DENSE, endpoint=False)[:, None]
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    out = []
    for k in range(k0, len(t) - 1):
        h = t[k + 1] - t[k]
        out.append(h00 * P[k] + h10 * h * V[k] + h01 * P[k + 1] + h11 * h * V[k + 1])
    out.append(P[-1:])
    return np.concatenate(out)


def reach_margin(gp: GaitProblem, z, *, resolution_m: float = 1e-4) -> dict:
    """The gait's reach margin (module docstring): the largest ``d`` m such that, the next
    bar moved ``d`` farther along the ladder, the palm's free path still passes within the
    grasp radius of it, for every move up to ``d`` (to ``resolution_m``); the palm's speed
    at the catch (m/s); ``"bounded"`` False when the path ended still inside the radius
    (``d`` is then a lower bound)."""
    t, P, V, i_c = palm_path(gp, z)
    step = np.asarray(gp.step, float)
    u = step / np.linalg.norm(step)
    D = _dense(t, P, V, gp.n_hold)          # the free part: the rear hand has let go
    r = gp.grasp_radius

    def dist(d):
        return np.linalg.norm(D - (step + d * u), axis=1)

    lo, hi = 0.0, 0.005            # the bar where it is: the palm passes through it
    while np.min(dist(hi)) < r:     # ends: beyond the path's farthest point + r, outside
        lo, hi = hi, hi + 0.005
    while hi - lo > resolution_m:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.min(dist(mid)) < r else (lo, mid)
    # the path's end nearest the bar just out of reach: the margin is the path's, not
    # the swing's (a lower bound)
    bounded = int(np.argmin(dist(hi))) < len(D) - 1 - _DENSE
    return {"reach_margin_m": lo, "bounded": bool(bounded),
            "palm_speed_at_catch_m_s": float(np.linalg.norm(V[i_c]))}


def _record(gp: GaitProblem, z, target, steps: int, wall: float) -> dict:
    row = gait_row(gp, z, {"loss_target": target}, steps, wall)
    if row["converged"]:
        end = shot_path(gp, z)[-1]      # the catch's books, the point-mass model's too
        c = catch(gp.model, end[:gp.n], end[gp.n:])
        row.update({"point_mass_fraction": c.point_mass_fraction, **reach_margin(gp, z),
                    "z": np.asarray(z).tolist()})
    return row


def economy_family(gp: GaitProblem, z, targets, *, max_steps: int = 80,
                   halvings: int = 2, progress=None) -> list[dict]:
    """Gaits of the ladder of ``gp`` whose catch removes each share in ``targets`` (0-1)
    of the kinetic energy before it, by continuation from the gait ``z`` (module
    docstring); the gait ``z`` itself first (``"base"``, its own share, no target). Rows
    sorted by the share lost, each with its reach margin (:func:`reach_margin`), largest
    open-loop multiplier and cost of transport (lost / (m g gap))."""
    progress = meter(progress)
    t0 = time.perf_counter()
    base = _record(gp, np.asarray(z), None, 0, 0.0)
    base["base"] = True

    def solve(target, z0):
        t1 = time.perf_counter()
        gq = dataclasses.replace(gp, loss_target=float(target))
        zq, steps, _ = solve_gait(gq, z0, max_steps=max_steps, progress=progress)
        return _record(gq, zq, float(target), steps, time.perf_counter() - t1)

    rows = continuation(z, base["loss_fraction"], targets, solve, halvings=halvings,
                        progress=progress, label="economy: catch loss share")
    progress.phase(f"economy: {len(rows)} gaits in {time.perf_counter() - t0:.0f} s")
    return sorted([base, *rows], key=lambda r: r.get("loss_fraction", r["loss_target"]))


__all__ = ["economy_family", "palm_path", "reach_margin"]
