"""Integration of eq. 3.1 (thesis §3.3): the time loop in ``jax.lax.scan``.

A controller is a pure function ``controller(t, q, qd, params) -> tau`` (n,) N m, or a
:class:`~jaxbrach.sim.Switched` controller with a discrete mode (the tailored phase
machine). It is evaluated at **every RK4 stage**, so RK4 stays fourth order for smooth
controllers; a switched controller's mode is held inside a step and its switches are
located (``_switched``). Torques on passive joints are zeroed and the rest are saturated
at ``±model.torque_limit`` by ``jnp.clip`` before they reach the dynamics.

The holding-bar force (eqs 4.8–4.9) acts while ``t < hold.release``; the release is a time
event: the step that contains it is split there.

Optional joint-range limits (``limits``, a one-sided spring-damper at each end of every
joint's range, :class:`~jaxbrach.dynamics.JointLimits`) act as one more generalised force.

The work done on the body (joint torques, the holding-bar force and any limit torques) is
integrated alongside the state by the same RK4 stages, so the work–energy
identity ``ΔE = W`` can be checked to integrator accuracy.

A rollout whose state becomes non-finite is not propagated: from the first
non-finite step on the state is frozen at the last finite one and
``Trajectory.failed_at`` holds the time (s) it happened (``inf`` if never).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._defaults import DEFAULT_DT  # 0.0025 s (jaxbrach report dt-convergence)
from .._errors import SimulationError
from ..dynamics import (
    HoldingBar,
    JointLimits,
    forward_dynamics,
    holding_generalised_force,
    limit_generalised_force,
)
from ..model import Model
from ._solvers import RK4, Adaptive, as_solver
from ._switched import Switched, rk4_stages, switched_step

Controller = Callable[[Array, Array, Array, object], Array]


class Trajectory(eqx.Module):
    """A rollout sampled at every step. ``T = n_steps + 1`` samples (t = 0 included)."""

    t: Array          # (T,) s
    q: Array          # (T, n) rad
    qd: Array         # (T, n) rad/s
    tau: Array        # (T, n) N m, applied joint torque at each sample (after mask and clip)
    work: Array       # (T,) J, work done by joint torques and external forces since t = 0
    failed_at: Array  # () s, first time the state became non-finite, inf if it never did
    mode: Array | None = None        # (T,) int32, a switched controller's mode at each sample
    switches: Array | None = None    # (T,) int32, switches located in the step ending there
    unlocated: Array | None = None   # () int32, steps whose switches ran out of segments

    @property
    def ok(self) -> Array:
        return jnp.isinf(self.failed_at)

    def check(self) -> Trajectory:
        """Raise :class:`SimulationError` if the rollout blew up (call outside jit)."""
        t = float(self.failed_at)
        if t != float("inf"):
            raise SimulationError(f"the state became non-finite at t = {t:.4f} s; try a smaller "
                                  "dt or smaller gains/torques")
        return self


def applied_torque(model: Model, controller: Controller | None, params, t, q, qd,
                   mode=None) -> Array:
    """Controller torque with passive joints zeroed and saturation at the torque limits.

    ``mode`` is a :class:`Switched` controller's mode (None: read from the state)."""
    if controller is None:
        return jnp.zeros_like(q)
    if isinstance(controller, Switched) and mode is not None:
        raw = controller.torque(t, q, qd, params, mode)
    else:
        raw = controller(t, q, qd, params)
    tau = jnp.asarray(raw, q.dtype) * model.actuated_mask
    return jnp.clip(tau, -model.torque_limit, model.torque_limit)


def vector_field(model, controller, params, hold, limits=None):
    """``f(t, q, qd, holding, mode=None) -> (qd, qdd, power, tau)``; ``holding`` switches the
    palm force, ``mode`` is a switched controller's, ``limits`` (optional
    :class:`JointLimits`) adds the joint-range springs."""
    def f(t, q, qd, holding, mode=None):
        tau = applied_torque(model, controller, params, t, q, qd, mode)
        power = tau @ qd
        q_ext = None
        if hold is not None:
            q_ext, p_ext = holding_generalised_force(model, hold, holding, q, qd)
            power = power + p_ext
        if limits is not None:
            q_lim, p_lim = limit_generalised_force(model, limits, q, qd)
            q_ext, power = (q_lim if q_ext is None else q_ext + q_lim), power + p_lim
        return qd, forward_dynamics(model, q, qd, tau, q_ext), power, tau
    return f


def _mode_fn(controller, params):
    """``mode_fn(t, q, qd, mode)`` of a switched controller, None for a plain one."""
    if not isinstance(controller, Switched):
        return None
    return lambda t, q, qd, m: controller.next_mode(t, q, qd, params, m).astype(jnp.int32)


def rk4_step(f, t, q, qd, dt, *args):
    """One classical RK4 step of ``(q, qd, work)``; returns increments and the stage-1 torque.

    ``args`` are passed to every stage unchanged (e.g. whether the palm holds)."""
    (q1, qd1, w1), _, tau = rk4_stages(f, t, (q, qd, jnp.zeros((), q.dtype)), dt, *args)
    return q1 - q, qd1 - qd, w1, tau


#: classical RK4's tableau: stage offsets (of the step and of the previous stage's
#: derivative) and weights
_RK4_C = (0.0, 0.5, 0.5, 1.0)
_RK4_B = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


def rk4_step_looped(f, t, q, qd, dt, *args):
    """(q1, qd1): one classical RK4 step as :func:`rk4_step`, its four stages one loop of
    one evaluation of ``f`` (``lax.fori_loop``), so a program holds the dynamics once per
    step instead of four times: a quarter of the compile, at a loop's small run-time
    cost. The same step to rounding (its weighted sum is accumulated stage by stage)."""
    c = jnp.asarray(_RK4_C, q.dtype)
    b = jnp.asarray(_RK4_B, q.dtype)

    def stage(i, carry):
        kq, kv, aq, av = carry
        h = c[i] * dt
        kq, kv = f(t + h, q + h * kq, qd + h * kv, *args)[:2]
        return kq, kv, aq + b[i] * kq, av + b[i] * kv

    zq, zv = jnp.zeros_like(q), jnp.zeros_like(qd)
    _, _, aq, av = jax.lax.fori_loop(0, 4, stage, (zq, zv, zq, zv))
    return q + dt * aq, qd + dt * av


def _finite_step(step_fn):
    """``step_fn(q, qd, w, m, t, dt) -> (q1, qd1, w1, tau, m1, n_sw, late)`` wrapped with the
    blow-up guard: from the first non-finite step on the state stays at the last finite one
    and ``failed_at`` records the step's end time."""
    def step(carry, x):
        q, qd, w, m, failed_at = carry
        t, h, valid = x
        q1, qd1, w1, tau, m1, n_sw, late = step_fn(q, qd, w, m, t, h)
        finite = jnp.all(jnp.isfinite(q1)) & jnp.all(jnp.isfinite(qd1)) & jnp.isfinite(w1)
        alive = jnp.isinf(failed_at)
        failed_at = jnp.where(valid & alive & ~finite, t + h, failed_at)
        keep = valid & alive & finite
        q1, qd1, w1 = (jnp.where(keep, a, b) for a, b in ((q1, q), (qd1, qd), (w1, w)))
        m1 = jnp.where(keep, m1, m)
        return (q1, qd1, w1, m1, failed_at), (q1, qd1, w1, tau, m1, n_sw, late & keep)
    return step


def _release_pieces(t0, dt, n_steps, release):
    """Start, length and validity of the ``n_steps + 1`` pieces of a run whose grid step
    ``k_r`` contains ``release`` strictly inside: that step is two pieces, split at the
    release. Without such a step (release outside the run or on a grid time) the extra
    piece lies past the end and is marked invalid. Returns ``(t, h, valid, k_r)``."""
    dtype = dt.dtype
    i = jnp.arange(n_steps + 1)
    x = (release - t0) / dt
    k = jnp.floor(x)
    frac = x - k
    split = (k >= 0) & (k < n_steps) & (frac > 1e-9) & (frac < 1 - 1e-9)
    k_r = jnp.where(split, k, n_steps).astype(i.dtype)
    grid = jnp.where(i <= k_r, i, i - 1).astype(dtype)
    start = jnp.where(split & (i == k_r + 1), release, t0 + grid * dt)
    stop = jnp.where(split & (i == k_r), release, t0 + (grid + 1) * dt)
    valid = split | (i < n_steps)
    return start, stop - start, valid, k_r


def held_rk4_step(f, t, q, qd, dt, release):
    """:func:`rk4_step` of a plain controller with the holding bar released at ``release``
    (None: no hold): a step that contains the release is two RK4 pieces split there (as
    :func:`simulate` steps), any other one step with the palm held or free throughout."""
    if release is None:
        return rk4_step(f, t, q, qd, dt, None)
    eps = dt * 1e-9

    def split(_):
        h1 = release - t
        dq1, dv1, dw1, tau = rk4_step(f, t, q, qd, h1, True)
        dq2, dv2, dw2, _ = rk4_step(f, release, q + dq1, qd + dv1, dt - h1, False)
        return dq1 + dq2, dv1 + dv2, dw1 + dw2, tau

    def whole(_):
        return rk4_step(f, t, q, qd, dt, t + dt / 2 < release)

    inside = (t < release - eps) & (release < t + dt - eps)
    return jax.lax.cond(inside, split, whole, None)


@functools.partial(jax.jit, static_argnames=("n_steps", "controller", "remat"))
def simulate_steps(model, q0, qd0, dt, params, hold, t0, limits=None, mode0=None, *, n_steps,
              controller, remat=False):
    f = vector_field(model, controller, params, hold, limits)
    mode_fn = _mode_fn(controller, params)
    dtype = q0.dtype
    dt = jnp.asarray(dt, dtype)
    release = None if hold is None else hold.release
    no = jnp.zeros((), jnp.int32), jnp.zeros((), bool)
    if mode_fn is None:
        m0 = jnp.zeros((), jnp.int32)
    else:  # the mode the start is in (mode0: the mode a previous run ended in)
        m0 = mode_fn(t0, q0, qd0, jnp.asarray(-1 if mode0 is None else mode0, jnp.int32))

    if mode_fn is not None:  # segments with located switches (and the release)
        def step_fn(q, qd, w, m, t, h):
            (q1, qd1, w1), tau, m1, n_sw, late = switched_step(f, mode_fn, t, h, (q, qd, w),
                                                               m, release)
            return q1, qd1, w1, tau, m1, n_sw, late
    else:  # one classical RK4 step; with a hold, the pieces never straddle the release
        def step_fn(q, qd, w, m, t, h):
            holding = None if release is None else (t + h / 2 < release)
            (q1, qd1, w1), _, tau = rk4_stages(f, t, (q, qd, w), h, holding, m)
            return (q1, qd1, w1, tau, m, *no)

    step = _finite_step(step_fn)
    if remat:  # reverse mode keeps only each step's carry and recomputes the step's inside
        step = jax.checkpoint(step, prevent_cse=False)
    grid = t0 + dt * jnp.arange(n_steps, dtype=dtype)
    if mode_fn is None and release is not None:
        starts, hs, valid, k_r = _release_pieces(t0, dt, n_steps, release)
    else:
        starts, hs, valid = grid, jnp.broadcast_to(dt, grid.shape), jnp.ones(n_steps, bool)
    init = (q0, qd0, jnp.zeros((), dtype), m0, jnp.asarray(jnp.inf, dtype))
    (qT, qdT, _, mT, failed_at), out = jax.lax.scan(step, init, (starts, hs, valid))
    if mode_fn is None and release is not None:  # drop the sample at the release
        j = jnp.arange(n_steps)
        ends, begins = j + (j >= k_r), j + (j > k_r)
        qs, qds, ws = (o[ends] for o in out[:3])
        taus = out[3][begins]
    else:
        qs, qds, ws, taus = out[:4]
    _, _, _, _, ms, sws, lates = out
    t_end = t0 + n_steps * dt
    tau_end = applied_torque(model, controller, params, t_end, qT, qdT,
                             None if mode_fn is None else mT)
    switched = mode_fn is not None
    return Trajectory(
        t=t0 + dt * jnp.arange(n_steps + 1, dtype=dtype),
        q=jnp.concatenate([q0[None], qs]), qd=jnp.concatenate([qd0[None], qds]),
        tau=jnp.concatenate([taus, tau_end[None]]), work=jnp.concatenate([jnp.zeros(1, dtype), ws]),
        failed_at=failed_at,
        mode=jnp.concatenate([m0[None], ms]) if switched else None,
        switches=jnp.concatenate([jnp.zeros(1, jnp.int32), sws]) if switched else None,
        unlocated=jnp.sum(lates.astype(jnp.int32)) if switched else None)


def _scalar(x, dtype):
    """``x`` as a ``dtype`` scalar: a Python/NumPy number stays on the host (``jnp.asarray``
    of one compiles a conversion program, a start-up cost); a JAX value (traced) stays."""
    return jnp.asarray(x, dtype) if isinstance(x, jax.Array) else np.asarray(x, dtype)


def simulate(model: Model, q0, qd0=None, *, solver: RK4 | Adaptive | None = None,
             duration: float = 1.2, n_steps: int | None = None,
             controller: Controller | None = None, params=None,
             hold: HoldingBar | None = None, t0: float = 0.0, remat: bool = False,
             limits: JointLimits | None = None, chunks: int = 1) -> Trajectory:
    """Integrate eq. 3.1 from ``(q0, qd0)`` with ``solver`` (``RK4(dt)`` by default).

    Parameters
    ----------
    model : the link tree; its dtype sets the computation dtype.
    q0, qd0 : (n,) rad and rad/s (``qd0`` defaults to rest).
    solver : :class:`~jaxbrach.RK4` (fixed step ``dt``, switches and the release located
        inside the step; default ``RK4(DEFAULT_DT)``) or :class:`~jaxbrach.Adaptive`
        (error-controlled, for smooth controllers; ``jaxbrach.sim._adaptive``). Samples
        are ``solver.dt`` s apart; ``duration`` (s) or ``n_steps`` sets the length.
    controller, params : torque law ``controller(t, q, qd, params) -> (n,)`` N m, or a
        :class:`~jaxbrach.sim.Switched` controller.
    hold : optional holding-bar PD force on the palm (eqs 4.8–4.9).
    remat : rematerialise each step under reverse-mode differentiation
        (``jax.checkpoint`` of the scan body): a gradient stores the (q, qd) of every
        step instead of every intermediate of its four RK4 stages, and recomputes them on
        the way back (same values, less memory, about one more rollout of work). RK4 only.
    limits : optional joint-range springs (:class:`~jaxbrach.dynamics.JointLimits`; off by
        default, as in the thesis); their work is part of ``Trajectory.work``.
    chunks : run the ``n_steps`` (a multiple of ``chunks``) as ``chunks`` consecutive calls
        of one compiled program of ``n_steps / chunks`` steps, each starting where the last
        ended (outside ``jit`` only; RK4 only). The half-step checks use ``chunks=2``: the
        run at ``dt / 2`` then reuses the program of the run at ``dt`` (``dt`` is an
        argument, the step count is compiled in) instead of compiling its own (~9 s for the
        9-link). The samples equal one call's up to the rounding of their times (``t0`` of
        each chunk is added on the host); after a blow-up the remaining chunks hold the
        last finite state.

    Jit-compiled per ``(n_steps, controller)``; vmap over any array argument.
    """
    solver = RK4() if solver is None else as_solver(solver)
    dtype = model.mass.dtype
    q0 = jnp.asarray(q0, dtype)
    if q0.shape != (model.n,):
        raise ValueError(f"q0: expected shape ({model.n},) for model {model.name!r}, "
                         f"got {q0.shape}")
    qd0 = jnp.zeros_like(q0) if qd0 is None else jnp.asarray(qd0, dtype)
    if qd0.shape != (model.n,):
        raise ValueError(f"qd0: expected shape ({model.n},), got {qd0.shape}")
    dt = solver.dt
    if n_steps is None:
        if not duration > 0:
            raise ValueError(f"duration: expected a positive time in s, got {duration}")
        n_steps = int(round(duration / dt))
    if isinstance(solver, Adaptive):
        for name, value, off in (("remat", remat, False), ("chunks", chunks, 1)):
            if value != off:
                raise ValueError(f"{name}: not available with the adaptive solver "
                                 f"{solver.method!r} (RK4 only); got {value!r}")
        if isinstance(controller, Switched):
            raise ValueError(f"controller: a switched controller ({controller.name}) needs "
                             "its mode switches located, which the adaptive solver does not "
                             "do; use RK4(dt), which locates them inside the step")
        from ._adaptive import simulate_adaptive
        return simulate_adaptive(model, q0, qd0, solver, n_steps=n_steps,
                                 controller=controller, params=params, hold=hold, t0=t0,
                                 limits=limits)
    if chunks != 1:
        return _chunked(model, q0, qd0, dt, params, hold, t0, limits, int(n_steps), int(chunks),
                        controller, bool(remat))
    return simulate_steps(model, q0, qd0, _scalar(dt, dtype), params, hold,
                     _scalar(t0, dtype), limits, _no_mode(controller), n_steps=int(n_steps),
                     controller=controller, remat=bool(remat))


def _no_mode(controller):
    """``mode0`` of a run without history: -1 for a switched controller (an array, as the
    mode a chunk hands to the next, so both share one program), None otherwise."""
    return np.asarray(-1, np.int32) if isinstance(controller, Switched) else None


def _chunked(model, q0, qd0, dt, params, hold, t0, limits, n_steps, chunks, controller, remat
             ) -> Trajectory:
    """:func:`simulate`'s ``chunks`` (its docstring): consecutive calls of one program; the
    pieces are joined on the host (op-by-op joins would each compile a program)."""
    if chunks < 1 or n_steps % chunks:
        raise ValueError(f"chunks: expected a whole divisor of n_steps ({n_steps}), got {chunks}")
    if isinstance(q0, jax.core.Tracer):
        raise ValueError("chunks: only outside jit/vmap (inside, one scan is compiled anyway)")
    dtype = model.mass.dtype
    m = n_steps // chunks
    switched = isinstance(controller, Switched)
    fields = ("t", "q", "qd", "tau", "work") + (("mode", "switches") if switched else ())
    pieces, q, qd, w0, mode, unlocated = [], q0, qd0, 0.0, _no_mode(controller), 0
    for c in range(chunks):
        tr = jax.device_get(simulate_steps(model, q, qd, _scalar(dt, dtype), params, hold,
                                      _scalar(t0 + c * m * dt, dtype), limits, mode, n_steps=m,
                                      controller=controller, remat=remat))
        piece = dict(zip(fields, (tr.t, tr.q, tr.qd, tr.tau, tr.work + w0, tr.mode,
                                  tr.switches), strict=False))
        if switched:
            mode = np.asarray(tr.mode[-1], np.int32)  # a host array like _no_mode's
            unlocated += int(tr.unlocated)
        failed_at = tr.failed_at
        if np.isfinite(failed_at) or c == chunks - 1:
            pieces.append(piece)  # all m + 1 samples
            rest = (chunks - c - 1) * m
            if rest:  # hold the last finite state to the end, as one call would
                pad = {k: np.repeat(v[-1:], rest, axis=0) for k, v in piece.items()}
                pad["t"] = piece["t"][-1] + dt * np.arange(1, rest + 1, dtype=dtype)
                if switched:
                    pad["switches"] = np.zeros_like(pad["switches"])
                pieces.append(pad)
            break
        pieces.append({k: v[:-1] for k, v in piece.items()})  # its last = the next's first
        q, qd, w0 = jax.device_put(tr.q[-1]), jax.device_put(tr.qd[-1]), piece["work"][-1]
    out = {k: np.concatenate([p[k] for p in pieces]) for k in fields}
    out = {k: jax.device_put(v if k in ("mode", "switches") else v.astype(dtype))
           for k, v in out.items()}
    if switched:
        out["unlocated"] = jax.device_put(np.asarray(unlocated, np.int32))
    return Trajectory(**out, failed_at=jax.device_put(np.asarray(failed_at, dtype)))


__all__ = ["DEFAULT_DT", "Trajectory", "simulate", "rk4_step", "applied_torque",
           "SimulationError", "RK4", "Adaptive", "Switched"]
