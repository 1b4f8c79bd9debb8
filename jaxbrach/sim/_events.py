"""Events located between samples: the palm reaching a radius, the closest approach.

A trajectory is sampled every step; an event (the palm entering the grasp radius of a
bar, the palm's closest approach to it) happens between samples. Both are located by
integrating again from the sample before the event with the run's own stepping (RK4, the
controller's mode, the holding-bar release; :func:`advance`) for a fraction of a step:

* :func:`first_crossing` — the first instant after ``t_from`` at which the palm is within
  ``radius`` of ``target``: the sampled first entry brackets it, a bisection on the
  length of the partial step finds it (to ``2**-N_ITER`` of the step);
* :func:`closest_approach` — the true minimum of the palm-to-target distance around the
  sample minimum (golden-section search over the partial step, across the two steps
  either side of it).

Both return the state at the event, so a catch is applied to the state at that instant.
The partial step is the run's step at a smaller length, so an event is as accurate as
the integration itself (tests compare with a fine-step reference).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import palm
from ._integrate import Trajectory, _mode_fn, applied_torque, vector_field
from ._switched import switched_step

N_ITER = 48  # bisection / golden-section iterations: the step's fraction to ~1e-10
_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


class Control(NamedTuple):
    """What a trajectory was simulated with, for locating its events again."""

    controller: object = None
    params: object = None
    hold: object = None
    limits: object = None


def _advance(model, controller, params, hold, limits, t, y, m, h):
    """The state ``h`` s (0 <= h, a step or two) after ``(t, y = (q, qd, w), m)``."""
    f = vector_field(model, controller, params, hold, limits)
    mode_fn = _mode_fn(controller, params)
    if mode_fn is None:
        def mode_fn(t, q, qd, m):  # a plain controller: one mode, never switching
            return m
    release = None if hold is None else hold.release
    h = jnp.maximum(h, 0.0)
    y1, _, m1, _, _ = jax.lax.cond(
        h > 0, lambda _: switched_step(f, mode_fn, t, jnp.where(h > 0, h, 1.0), y, m, release),
        lambda _: (y, jnp.zeros_like(y[0]), m, jnp.zeros((), jnp.int32), jnp.zeros((), bool)),
        None)
    return y1, m1


@functools.partial(jax.jit, static_argnames=("controller",))
def advance(model, controller, params, hold, limits, t, q, qd, w, mode, h):
    """``(q, qd, w, mode, palm)`` ``h`` s after the state ``(t, q, qd, w, mode)`` under the
    run's stepping (module docstring); ``h`` at most a few steps; ``palm`` (2,) m."""
    (q1, qd1, w1), m1 = _advance(model, controller, params, hold, limits, t, (q, qd, w),
                                 mode, h)
    return q1, qd1, w1, m1, palm(model, q1)


@functools.partial(jax.jit, static_argnames=("controller",))
def bisect_entry(model, controller, params, hold, limits, t, y, m, h_max, target, radius):
    def inside(h):
        (q, _, _), _ = _advance(model, controller, params, hold, limits, t, y, m, h)
        return jnp.linalg.norm(palm(model, q) - target) < radius

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        ins = inside(mid)
        return jnp.where(ins, lo, mid), jnp.where(ins, mid, hi)

    _, hi = jax.lax.fori_loop(0, N_ITER, body, (0.0 * h_max, h_max))
    (q, qd, w), m1 = _advance(model, controller, params, hold, limits, t, y, m, hi)
    return hi, q, qd, w, m1


@functools.partial(jax.jit, static_argnames=("controller",))
def golden_min(model, controller, params, hold, limits, t, y, m, h_max, target):
    def dist(h):
        (q, _, _), _ = _advance(model, controller, params, hold, limits, t, y, m, h)
        return jnp.linalg.norm(palm(model, q) - target)

    def body(_, c):
        a, b, x1, x2, f1, f2 = c
        left = f1 < f2  # the minimum is in [a, x2]
        a2, b2 = jnp.where(left, a, x1), jnp.where(left, x2, b)
        n1 = jnp.where(left, b2 - _GOLD * (b2 - a2), x2)
        n2 = jnp.where(left, x1, a2 + _GOLD * (b2 - a2))
        fn = dist(jnp.where(left, n1, n2))
        return (a2, b2, n1, n2, jnp.where(left, fn, f2), jnp.where(left, f1, fn))

    a, b = 0.0 * h_max, h_max
    x1, x2 = b - _GOLD * (b - a), a + _GOLD * (b - a)
    a, b, x1, x2, f1, f2 = jax.lax.fori_loop(0, N_ITER, body,
                                             (a, b, x1, x2, dist(x1), dist(x2)))
    h = jnp.where(f1 < f2, x1, x2)
    (q, qd, w), m1 = _advance(model, controller, params, hold, limits, t, y, m, h)
    return h, jnp.minimum(f1, f2), q, qd, w, m1


def _host_bisect_entry(model, controller, params, hold, limits, t, y, m, h_max, target,
                       radius):
    """:func:`bisect_entry` as a host loop over the one compiled :func:`advance` (a
    search's other programs are not compiled for it)."""
    ctl = (model, controller, params, hold, limits)
    target = np.asarray(target, float)
    lo, hi = 0.0, float(h_max)
    for _ in range(N_ITER):
        mid = 0.5 * (lo + hi)
        p = advance(*ctl, t, *y, m, jnp.asarray(mid, y[0].dtype))[4]
        if np.linalg.norm(np.asarray(p) - target) < radius:
            hi = mid
        else:
            lo = mid
    q, qd, w, m1, _ = advance(*ctl, t, *y, m, jnp.asarray(hi, y[0].dtype))
    return hi, q, qd, w, m1


def _host_golden_min(model, controller, params, hold, limits, t, y, m, h_max, target):
    """:func:`golden_min` as a host loop over :func:`advance`."""
    ctl = (model, controller, params, hold, limits)
    target = np.asarray(target, float)

    def dist(h):
        p = advance(*ctl, t, *y, m, jnp.asarray(h, y[0].dtype))[4]
        return float(np.linalg.norm(np.asarray(p) - target))

    a, b = 0.0, float(h_max)
    x1, x2 = b - _GOLD * (b - a), a + _GOLD * (b - a)
    f1, f2 = dist(x1), dist(x2)
    for _ in range(N_ITER):
        if f1 < f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - _GOLD * (b - a)
            f1 = dist(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _GOLD * (b - a)
            f2 = dist(x2)
    h = x1 if f1 < f2 else x2
    q, qd, w, m1, _ = advance(*ctl, t, *y, m, jnp.asarray(h, y[0].dtype))
    return h, min(f1, f2), q, qd, w, m1


def _sample(traj: Trajectory, k: int):
    mode = 0 if traj.mode is None else int(traj.mode[k])
    return (float(traj.t[k]), (traj.q[k], traj.qd[k], traj.work[k]),
            jnp.asarray(mode, jnp.int32))


#: rows per compiled program of :func:`per_sample` (a run cut at its event has a length of
#: its own; padded up to a multiple of this, every cut of a run shares one program)
SAMPLE_BUCKET = 512


@functools.partial(jax.jit, static_argnums=0)
def _vmapped(fn, model, *xs):
    return jax.vmap(lambda *row: fn(model, *row))(*xs)


def per_sample(fn, model, *xs):
    """``fn(model, *row)`` at every row of ``xs`` (arrays (T, ...)), as numpy arrays: one
    compiled program per ``fn`` (a module-level function: it is the cache key) and length
    bucket of :data:`SAMPLE_BUCKET` rows, the rows padded with the last one and the
    results cut back to T."""
    T = int(xs[0].shape[0])
    L = -(-T // SAMPLE_BUCKET) * SAMPLE_BUCKET
    xs = [np.asarray(x) for x in xs]
    xs = [np.concatenate([x, np.repeat(x[-1:], L - T, axis=0)]) for x in xs]
    return jax.tree.map(lambda a: np.asarray(a)[:T], _vmapped(fn, model, *xs))


def palm_distances(model, traj: Trajectory, target) -> np.ndarray:
    """(T,) m, the palm's distance to ``target`` at every sample."""
    return np.linalg.norm(per_sample(palm, model, traj.q) - np.asarray(target), axis=1)


def first_crossing(model, traj: Trajectory, target, radius: float, *, controller=None,
                   params=None, hold=None, limits=None, t_from: float = 0.0):
    """The first instant in ``[t_from, failure)`` the palm is within ``radius`` m of
    ``target`` (module docstring), or None. A pass through the disc between two samples,
    neither of them inside, counts too: every interior minimum of the sampled distance
    that the palm's travel over the two steps around it could bring inside the radius
    (within twice the longer step's chord) is refined (:func:`_host_golden_min`), and an
    entry found there is bisected between the step's start and that minimum.

    Returns ``(k, t, q, qd, w, mode)``: the event lies in ``(t[k-1], t[k]]``, then the
    event's time (s) and state."""
    d = palm_distances(model, traj, target)
    t = np.asarray(traj.t)
    win = t >= t_from - 1e-12
    if np.isfinite(float(traj.failed_at)):
        win &= t < float(traj.failed_at)
    idx = np.nonzero(win & (d < radius))[0]
    k_in = int(idx[0]) if len(idx) else len(t)
    ctl = (model, controller, params, hold, limits)
    dtype = traj.q.dtype
    chord = np.linalg.norm(np.diff(per_sample(palm, model, traj.q), axis=0), axis=1)
    for j in range(1, min(k_in, len(t) - 1)):  # fly-throughs before the first sample inside
        if not (win[j - 1] and win[j + 1] and d[j] <= d[j - 1] and d[j] <= d[j + 1]):
            continue
        if d[j] - radius >= 2.0 * max(chord[j - 1], chord[j]):
            continue
        t0, y, m = _sample(traj, j - 1)
        h, dist, *_ = _host_golden_min(*ctl, jnp.asarray(t0, dtype), y, m, t[j + 1] - t0,
                                       target)
        if dist < radius:
            he, q, qd, w, m1 = _host_bisect_entry(*ctl, jnp.asarray(t0, dtype), y, m, h,
                                                  target, radius)
            t_e = t0 + float(he)
            return (j if t_e <= t[j] else j + 1), t_e, q, qd, w, int(m1)
    if k_in == len(t):
        return None
    k = k_in
    if k == 0 or t[k - 1] < t_from - 1e-12:  # inside from the first sample it may count
        tk = float(t[k])
        return (k, tk, traj.q[k], traj.qd[k], traj.work[k],
                0 if traj.mode is None else int(traj.mode[k]))
    t0, y, m = _sample(traj, k - 1)
    h, q, qd, w, m1 = _host_bisect_entry(*ctl, jnp.asarray(t0, dtype), y, m, t[k] - t0,
                                         target, radius)
    return k, t0 + float(h), q, qd, w, int(m1)


def closest_approach(model, traj: Trajectory, target, *, controller=None, params=None,
                     hold=None, limits=None, t_from: float = 0.0, until: int | None = None):
    """The palm's closest approach to ``target`` over samples ``t >= t_from`` up to sample
    ``until`` (inclusive; default the last finite one): ``(t, distance m, q)``. An interior
    sample minimum is refined over the two steps around it; one at either end of the
    window is the sample's own."""
    d = palm_distances(model, traj, target)
    t = np.asarray(traj.t)
    ok = t >= t_from - 1e-12
    if np.isfinite(float(traj.failed_at)):
        ok &= t < float(traj.failed_at)
    if until is not None:
        ok &= np.arange(len(t)) <= until
    if not ok.any():
        return float("nan"), float("nan"), None
    j = int(np.argmin(np.where(ok, d, np.inf)))
    lo, hi = j - 1, j + 1
    if lo < 0 or hi >= len(t) or not (ok[lo] and ok[hi]):
        return float(t[j]), float(d[j]), traj.q[j]
    t0, y, m = _sample(traj, lo)
    dtype = traj.q.dtype
    h, dist, q, _, _, _ = _host_golden_min(model, controller, params, hold, limits,
                                           jnp.asarray(t0, dtype), y, m, t[hi] - t0, target)
    if float(dist) > d[j]:  # never worse than the sample (a kink at the window's edge)
        return float(t[j]), float(d[j]), traj.q[j]
    return t0 + float(h), float(dist), q


def cut_at_event(model, traj: Trajectory, event, control: Control) -> Trajectory:
    """``traj`` up to the sample before the event, then the event's state as its last sample
    (``event`` from :func:`first_crossing`)."""
    k, t_e, q_e, qd_e, w_e, m_e = event
    dtype = traj.q.dtype
    t_e = jnp.asarray(t_e, dtype)
    tau_e = applied_torque(model, control.controller, control.params, t_e, q_e, qd_e,
                           None if traj.mode is None else jnp.asarray(m_e, jnp.int32))

    def cat(a, b):  # on the host: a device concatenate compiles anew for every cut length
        a = np.asarray(a)
        return jnp.asarray(np.concatenate([a[:k], np.asarray(b, a.dtype)[None]]))

    return Trajectory(t=cat(traj.t, t_e), q=cat(traj.q, q_e), qd=cat(traj.qd, qd_e),
                      tau=cat(traj.tau, tau_e), work=cat(traj.work, w_e),
                      failed_at=traj.failed_at,
                      mode=None if traj.mode is None else cat(traj.mode, m_e),
                      switches=None if traj.switches is None else cat(traj.switches, 0),
                      unlocated=traj.unlocated)


def locate_swing(model, target, radius: float, traj: Trajectory, control: Control,
                 t_from: float = 0.0) -> dict:
    """A swing's grasp and closest approach, located: ``{"grasped", "grasp_time_s",
    "closest_approach_m", "closest_approach_time_s", "event"}`` (``event`` for
    :func:`cut_at_event`, None on a miss). The closest approach is taken up to the grasp
    (where it is the grasp radius) or over the whole run after ``t_from``."""
    kw = control._asdict()
    ev = first_crossing(model, traj, target, radius, t_from=t_from, **kw)
    if ev is not None:
        return {"grasped": True, "grasp_time_s": ev[1], "closest_approach_m": float(radius),
                "closest_approach_time_s": ev[1], "event": ev}
    t_c, d_c, _ = closest_approach(model, traj, target, t_from=t_from, **kw)
    return {"grasped": False, "grasp_time_s": float("nan"), "closest_approach_m": d_c,
            "closest_approach_time_s": t_c, "event": None}
