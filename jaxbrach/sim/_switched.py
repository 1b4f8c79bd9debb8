"""Switched controllers, and RK4 steps that locate their switches and the palm's release.

A *switched* controller has a discrete mode beside the state — the tailored control's
phase (thesis §4.2.1, §4.3.1: HLD, SFD, SFU, SBD, SBU, GRP). Within a mode its torque is a
smooth function of ``(t, q, qd)``; the mode changes where the state crosses a switching
surface. ``next_mode(t, q, qd, params, mode)`` is the mode the state is in, given that it
was in ``mode`` (``-1``: no history); hysteresis lives there.

One RK4 grid step ``[t, t + dt]`` is integrated in segments (:func:`switched_step`). Each
segment is one RK4 step with the mode held, ending at the step's end or at the
holding-bar release if that falls inside (a time event, so the palm force never switches
inside a segment). If the mode at the segment's end differs, the switch is located: a
bisection on the segment's continuous extension (the third-order dense output of
classical RK4, Hairer–Nørsett–Wanner II.6, no new force evaluations) finds the first
instant the mode changes, to ``2**-N_BISECT`` of the segment; the state there is the dense
output's (local error O(h^4), the order of the whole run's global error, for finitely
many switches); the mode switches and the next segment continues from there. At most
``N_SEGMENTS`` segments are taken per grid step; the last accepts a switch at its end
unlocated and counts it (``Trajectory.unlocated``), so a run can say whether every switch
was located (a chattering switching surface would show there).

Torques are continuous inside every segment, so RK4 keeps its order across the phase
machine's jumps. The segments are a ``lax.while_loop``: forward mode and ``vmap`` work
through it, reverse-mode differentiation does not (nothing in jaxbrach differentiates
through a switched controller; the searches play open-loop control points).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

#: segments (located switches + time events + 1) one grid step may take
N_SEGMENTS = 4
#: bisection steps locating a switch: the step's fraction to 2**-30
N_BISECT = 30


@dataclass(frozen=True)
class Switched:
    """A controller with a discrete mode (hashable: a static argument of ``jit``).

    ``torque(t, q, qd, params, mode) -> (n,)`` N m; ``next_mode(t, q, qd, params, mode) ->
    () int32``. Called as a plain controller ``(t, q, qd, params)``, the mode is read from
    the state alone (``mode = -1``)."""

    torque: Callable
    next_mode: Callable
    name: str = "switched"

    def __call__(self, t, q, qd, params):
        m = self.next_mode(t, q, qd, params, jnp.asarray(-1, jnp.int32))
        return self.torque(t, q, qd, params, m)


def rk4_stages(f, t, y, h, *args):
    """One classical RK4 step of length ``h`` (s) on ``y = (q, qd, w)``.

    Returns ``(y1, ks, tau1)``: the state after the step, the four stage derivatives (for
    the dense output) and the first stage's torque."""
    q, qd, w = y
    k1 = f(t, q, qd, *args)
    k2 = f(t + h / 2, q + h / 2 * k1[0], qd + h / 2 * k1[1], *args)
    k3 = f(t + h / 2, q + h / 2 * k2[0], qd + h / 2 * k2[1], *args)
    k4 = f(t + h, q + h * k3[0], qd + h * k3[1], *args)
    ks = tuple(k[:3] for k in (k1, k2, k3, k4))
    y1 = tuple(y[i] + h / 6 * (ks[0][i] + 2 * ks[1][i] + 2 * ks[2][i] + ks[3][i])
               for i in range(3))
    return y1, ks, k1[3]


def dense(y, ks, h, theta):
    """RK4's continuous extension at ``t + theta h`` (third order; ``theta`` in [0, 1])."""
    th2, th3 = theta * theta, theta * theta * theta
    b1 = theta - 1.5 * th2 + 2.0 / 3.0 * th3
    b23 = th2 - 2.0 / 3.0 * th3
    b4 = -0.5 * th2 + 2.0 / 3.0 * th3
    return tuple(y[i] + h * (b1 * ks[0][i] + b23 * (ks[1][i] + ks[2][i]) + b4 * ks[3][i])
                 for i in range(3))


def switched_step(f, mode_fn, t0, dt, y0, m0, release):
    """One grid step ``[t0, t0 + dt]`` of a switched controller (module docstring).

    ``f(t, q, qd, holding, mode) -> (qd, qdd, power, tau)``; ``mode_fn(t, q, qd, mode)``;
    ``release`` () s or None (no hold). Returns ``(y1, tau0, m1, switches, unlocated)``:
    the state at ``t0 + dt``, the torque at ``t0`` (mode ``m0``), the mode in force at
    ``t0 + dt``, the switches located in the step (int32) and whether one was not (bool)."""
    t_end = t0 + dt
    eps = dt * 1e-9
    zero = jnp.zeros((), jnp.int32)

    def segment(c):
        t, y, m, n_seg, n_sw, late, tau0 = c
        h = t_end - t
        if release is not None:  # the release is a time event: end the segment on it
            h = jnp.where((t < release - eps) & (release < t_end - eps), release - t, h)
        holding = None if release is None else (t + h / 2 < release)
        y1, ks, tau = rk4_stages(f, t, y, h, holding, m)
        tau0 = jnp.where(n_seg == 0, tau, tau0)
        m1 = mode_fn(t + h, y1[0], y1[1], m)
        last = n_seg >= N_SEGMENTS - 1

        def locate(_):
            def body(_, lh):
                lo, hi = lh
                mid = 0.5 * (lo + hi)
                yc = dense(y, ks, h, mid)
                moved = mode_fn(t + mid * h, yc[0], yc[1], m) != m
                return jnp.where(moved, lo, mid), jnp.where(moved, mid, hi)

            one = jnp.ones((), h.dtype)
            _, hi = jax.lax.fori_loop(0, N_BISECT, body, (0 * one, one))
            ye = dense(y, ks, h, hi)
            me = mode_fn(t + hi * h, ye[0], ye[1], m)
            return t + hi * h, ye, jnp.where(me != m, me, m1), n_sw + 1

        def accept(_):
            return t + h, y1, m1, n_sw

        t, y, m_new, n_sw = jax.lax.cond((m1 != m) & ~last, locate, accept, None)
        late = late | ((m1 != m) & last)
        return t, y, m_new, n_seg + 1, n_sw, late, tau0

    init = (t0, y0, m0, zero, zero, jnp.zeros((), bool), jnp.zeros_like(y0[0]))
    _, y, m, _, n_sw, late, tau0 = jax.lax.while_loop(lambda c: c[0] < t_end - eps, segment,
                                                      init)
    return y, tau0, m, n_sw, late
