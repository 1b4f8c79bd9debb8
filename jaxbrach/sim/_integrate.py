"""Fixed-step RK4 (thesis §3.3) with the time loop in ``jax.lax.scan``.

A controller is a pure function ``controller(t, q, qd, params) -> tau`` (n,) N m.
It is evaluated at **every RK4 stage** (the torque is a function of the
integrator's stage state, so RK4 stays fourth order for smooth controllers).
Torques on passive joints are zeroed and the rest are saturated at
``±model.torque_limit`` by ``jnp.clip`` before they reach the dynamics.

The holding-bar force (eqs 4.8–4.9) is switched per step: a step is held when
its midpoint is before ``hold.release``, i.e. the release time is rounded to the
nearest step boundary.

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

from .._defaults import DEFAULT_DT  # 0.0025 s (scripts/dt_convergence.py)
from .._errors import SimulationError
from ..dynamics._dynamics import forward_dynamics
from ..dynamics._forces import (
    HoldingBar,
    JointLimits,
    holding_generalised_force,
    limit_generalised_force,
)
from ..model._model import Model

Controller = Callable[[Array, Array, Array, object], Array]


class Trajectory(eqx.Module):
    """A rollout sampled at every step. ``T = n_steps + 1`` samples (t = 0 included)."""

    t: Array          # (T,) s
    q: Array          # (T, n) rad
    qd: Array         # (T, n) rad/s
    tau: Array        # (T, n) N m, applied joint torque at each sample (after mask and clip)
    work: Array       # (T,) J, work done by joint torques and external forces since t = 0
    failed_at: Array  # () s, first time the state became non-finite, inf if it never did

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


def applied_torque(model: Model, controller: Controller | None, params, t, q, qd) -> Array:
    """Controller torque with passive joints zeroed and saturation at the torque limits."""
    if controller is None:
        return jnp.zeros_like(q)
    tau = jnp.asarray(controller(t, q, qd, params), q.dtype) * model.actuated_mask
    return jnp.clip(tau, -model.torque_limit, model.torque_limit)


def _vector_field(model, controller, params, hold, limits=None):
    """``f(t, q, qd, holding) -> (qd, qdd, power, tau)``; ``holding`` switches the palm force,
    ``limits`` (optional :class:`JointLimits`) adds the joint-range springs."""
    def f(t, q, qd, holding):
        tau = applied_torque(model, controller, params, t, q, qd)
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


def rk4_step(f, t, q, qd, dt, *args):
    """One classical RK4 step of ``(q, qd, work)``; returns increments and the stage-1 torque.

    ``args`` are passed to every stage unchanged (e.g. whether the palm holds)."""
    k1q, k1v, k1w, tau = f(t, q, qd, *args)
    k2q, k2v, k2w, _ = f(t + dt / 2, q + dt / 2 * k1q, qd + dt / 2 * k1v, *args)
    k3q, k3v, k3w, _ = f(t + dt / 2, q + dt / 2 * k2q, qd + dt / 2 * k2v, *args)
    k4q, k4v, k4w, _ = f(t + dt, q + dt * k3q, qd + dt * k3v, *args)
    dq = dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    dv = dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    dw = dt / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
    return dq, dv, dw, tau


@functools.partial(jax.jit, static_argnames=("n_steps", "controller", "remat"))
def _simulate(model, q0, qd0, dt, params, hold, t0, limits=None, *, n_steps, controller,
              remat=False):
    f = _vector_field(model, controller, params, hold, limits)
    dtype = q0.dtype

    def step(carry, k):
        q, qd, w, failed_at = carry
        t = t0 + k * dt
        # the palm holds over whole steps: release rounds to the nearest step boundary,
        # so no step straddles the switch (which would cost RK4 its order)
        holding = None if hold is None else (t + dt / 2 < hold.release)
        dq, dv, dw, tau = rk4_step(f, t, q, qd, dt, holding)
        q1, qd1, w1 = q + dq, qd + dv, w + dw
        finite = jnp.all(jnp.isfinite(q1)) & jnp.all(jnp.isfinite(qd1)) & jnp.isfinite(w1)
        alive = jnp.isinf(failed_at)
        failed_at = jnp.where(alive & ~finite, t + dt, failed_at)
        keep = alive & finite
        q1, qd1, w1 = (jnp.where(keep, a, b) for a, b in ((q1, q), (qd1, qd), (w1, w)))
        return (q1, qd1, w1, failed_at), (q1, qd1, w1, tau)

    if remat:  # reverse mode keeps only each step's carry and recomputes the step's inside
        step = jax.checkpoint(step, prevent_cse=False)
    init = (q0, qd0, jnp.zeros((), dtype), jnp.asarray(jnp.inf, dtype))
    (qT, qdT, _, failed_at), (qs, qds, ws, taus) = jax.lax.scan(
        step, init, jnp.arange(n_steps, dtype=dtype))
    t_end = t0 + n_steps * dt
    tau_end = applied_torque(model, controller, params, t_end, qT, qdT)
    return Trajectory(
        t=t0 + dt * jnp.arange(n_steps + 1, dtype=dtype),
        q=jnp.concatenate([q0[None], qs]), qd=jnp.concatenate([qd0[None], qds]),
        tau=jnp.concatenate([taus, tau_end[None]]), work=jnp.concatenate([jnp.zeros(1, dtype), ws]),
        failed_at=failed_at)


def _scalar(x, dtype):
    """``x`` as a ``dtype`` scalar: a Python/NumPy number stays on the host (``jnp.asarray``
    of one compiles a conversion program, a start-up cost); a JAX value (traced) stays."""
    return jnp.asarray(x, dtype) if isinstance(x, jax.Array) else np.asarray(x, dtype)


def simulate(model: Model, q0, qd0=None, *, dt: float = DEFAULT_DT, duration: float = 1.2,
             n_steps: int | None = None, controller: Controller | None = None, params=None,
             hold: HoldingBar | None = None, t0: float = 0.0, solver: str = "rk4",
             rtol: float | None = None, atol: float | None = None, remat: bool = False,
             limits: JointLimits | None = None, chunks: int = 1) -> Trajectory:
    """Integrate eq. 3.1 from ``(q0, qd0)`` with fixed-step RK4 (or an adaptive solver).

    Parameters
    ----------
    model : the link tree; its dtype sets the computation dtype.
    q0, qd0 : (n,) rad and rad/s (``qd0`` defaults to rest).
    dt : s, step. ``duration`` (s) or ``n_steps`` sets the length.
    controller, params : torque law ``controller(t, q, qd, params) -> (n,)`` N m.
    hold : optional holding-bar PD force on the palm (eqs 4.8–4.9).
    solver : ``"rk4"`` (fixed step ``dt``), or ``"adaptive"``: diffrax's error-controlled
        Dopri8 with local tolerances ``rtol``/``atol`` (default 1e-11, ``atol = rtol``),
        sampled on the same grid (``jaxbrach.sim._adaptive``); for checks and accurate runs.
    remat : rematerialise each step under reverse-mode differentiation
        (``jax.checkpoint`` of the scan body): a gradient stores the (q, qd) of every
        step instead of every intermediate of its four RK4 stages, and recomputes them on
        the way back (same values, less memory, about one more rollout of work).
    limits : optional joint-range springs (:class:`~jaxbrach.dynamics.JointLimits`; off by
        default, as in the thesis); their work is part of ``Trajectory.work``.
    chunks : run the ``n_steps`` (a multiple of ``chunks``) as ``chunks`` consecutive calls
        of one compiled program of ``n_steps / chunks`` steps, each starting where the last
        ended (outside ``jit`` only). The half-step checks use ``chunks=2``: the run at
        ``dt / 2`` then reuses the program of the run at ``dt`` (``dt`` is an argument, the
        step count is compiled in) instead of compiling its own (~9 s for the 9-link). The
        samples equal one call's up to the rounding of their times (``t0`` of each chunk is
        added on the host); after a blow-up the remaining chunks hold the last finite state.

    Jit-compiled per ``(n_steps, controller)``; vmap over any array argument.
    """
    dtype = model.mass.dtype
    q0 = jnp.asarray(q0, dtype)
    if q0.shape != (model.n,):
        raise ValueError(f"q0: expected shape ({model.n},) for model {model.name!r}, "
                         f"got {q0.shape}")
    qd0 = jnp.zeros_like(q0) if qd0 is None else jnp.asarray(qd0, dtype)
    if qd0.shape != (model.n,):
        raise ValueError(f"qd0: expected shape ({model.n},), got {qd0.shape}")
    if not dt > 0:
        raise ValueError(f"dt: expected a positive step in s, got {dt}")
    if n_steps is None:
        if not duration > 0:
            raise ValueError(f"duration: expected a positive time in s, got {duration}")
        n_steps = int(round(duration / dt))
    if solver == "adaptive":
        from ._adaptive import DEFAULT_RTOL, simulate_adaptive
        return simulate_adaptive(model, q0, qd0, dt=jnp.asarray(dt, dtype), n_steps=n_steps,
                                 controller=controller, params=params, hold=hold, t0=t0,
                                 rtol=DEFAULT_RTOL if rtol is None else rtol, atol=atol)
    if solver != "rk4":
        raise ValueError(f'solver: expected "rk4" or "adaptive", got {solver!r}')
    if rtol is not None or atol is not None:
        raise ValueError('rtol/atol: only for solver="adaptive" (RK4 has a fixed step dt)')
    if chunks != 1:
        return _chunked(model, q0, qd0, dt, params, hold, t0, limits, int(n_steps), int(chunks),
                        controller, bool(remat))
    return _simulate(model, q0, qd0, _scalar(dt, dtype), params, hold,
                     _scalar(t0, dtype), limits, n_steps=int(n_steps), controller=controller,
                     remat=bool(remat))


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
    fields = ("t", "q", "qd", "tau", "work")
    pieces, q, qd, w0 = [], q0, qd0, 0.0
    for c in range(chunks):
        tr = jax.device_get(_simulate(model, q, qd, _scalar(dt, dtype), params, hold,
                                      _scalar(t0 + c * m * dt, dtype), limits, n_steps=m,
                                      controller=controller, remat=remat))
        piece = dict(zip(fields, (tr.t, tr.q, tr.qd, tr.tau, tr.work + w0), strict=True))
        failed_at = tr.failed_at
        if np.isfinite(failed_at) or c == chunks - 1:
            pieces.append(piece)  # all m + 1 samples
            rest = (chunks - c - 1) * m
            if rest:  # hold the last finite state to the end, as one call would
                pad = {k: np.repeat(v[-1:], rest, axis=0) for k, v in piece.items()}
                pad["t"] = piece["t"][-1] + dt * np.arange(1, rest + 1, dtype=dtype)
                pieces.append(pad)
            break
        pieces.append({k: v[:-1] for k, v in piece.items()})  # its last = the next's first
        q, qd, w0 = jax.device_put(tr.q[-1]), jax.device_put(tr.qd[-1]), piece["work"][-1]
    return Trajectory(**{k: jax.device_put(np.concatenate([p[k] for p in pieces]).astype(dtype))
                         for k in fields}, failed_at=jax.device_put(np.asarray(failed_at, dtype)))


__all__ = ["DEFAULT_DT", "Trajectory", "simulate", "rk4_step", "applied_torque", "SimulationError"]
