"""Error-controlled integration of eq. 3.1 with diffrax, for checking and accurate runs.

The same rollout as :func:`jaxbrach.simulate`'s fixed-step RK4 (``_integrate``): the
state ``(q, qd)`` and the work ``W`` done on the body (joint torques, the holding-bar
force and any joint-limit springs) are integrated together, torques are masked and saturated by
:func:`applied_torque`, and the result is a :class:`Trajectory` sampled on the RK4 grid
``t0 + k dt`` (``SaveAt(ts=...)``), so every consumer of a trajectory takes either.

What differs: an embedded Runge–Kutta pair (``Dopri8`` by default, ``Tsit5`` and
``Dopri5`` on request) with a PID step-size controller keeps the local error of every
component below ``atol + rtol |y|``. The holding-bar force switches off at exactly
``hold.release`` (RK4 rounds it to the nearest step boundary): the release is a jump time
of the step-size controller (``ClipStepSizeController(jump_ts=...)``), so no step
straddles the discontinuity. A switched controller (the tailored control's phase
machine) is refused by :func:`jaxbrach.simulate`: this solver does not locate its mode
switches (RK4 does).

A solve that fails (non-finite state, ``max_steps`` reached, step size underflow) keeps
the samples before the failure, freezes the state at the last finite sample after it and
sets ``Trajectory.failed_at`` to the first sample time it could not reach, like RK4.
"""

from __future__ import annotations

import functools

import diffrax
import jax
import jax.numpy as jnp

from ..dynamics import HoldingBar
from ..model import Model
from ._integrate import Trajectory, applied_torque, vector_field

SOLVERS = {"dopri8": diffrax.Dopri8, "tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5}


@functools.partial(jax.jit, static_argnames=("n_steps", "controller", "method", "max_steps"))
def _simulate_adaptive(model: Model, q0, qd0, dt, params, hold: HoldingBar | None, t0,
                       rtol, atol, limits=None, *, n_steps: int, controller, method: str,
                       max_steps: int) -> Trajectory:
    f = vector_field(model, controller, params, hold, limits)
    dtype = q0.dtype
    ts = t0 + dt * jnp.arange(n_steps + 1, dtype=dtype)

    def field(t, y, args):
        q, qd, _ = y
        holding = None if hold is None else (t < hold.release)
        dq, dv, dw, _ = f(t, q, qd, holding)
        return dq, dv, dw

    pid = diffrax.PIDController(rtol=rtol, atol=atol)
    if hold is not None:  # the palm lets go at exactly hold.release: never step across it
        jump = jnp.clip(hold.release, ts[0], ts[-1])[None]
        ctrl = diffrax.ClipStepSizeController(pid, jump_ts=jump)
    else:
        ctrl = pid
    y0 = (q0, qd0, jnp.zeros((), dtype))
    sol = diffrax.diffeqsolve(diffrax.ODETerm(field), SOLVERS[method](), ts[0], ts[-1], dt,
                              y0, saveat=diffrax.SaveAt(ts=ts), stepsize_controller=ctrl,
                              max_steps=max_steps, throw=False)
    qs, qds, ws = sol.ys
    finite = (jnp.all(jnp.isfinite(qs), axis=1) & jnp.all(jnp.isfinite(qds), axis=1)
              & jnp.isfinite(ws))
    good = jnp.cumprod(finite.astype(jnp.int32)).astype(bool)  # finite up to here
    n_good = jnp.sum(good)
    last = jnp.maximum(n_good - 1, 0)
    failed_at = jnp.where(n_good == ts.shape[0], jnp.asarray(jnp.inf, dtype),
                          ts[jnp.minimum(n_good, ts.shape[0] - 1)])
    qs = jnp.where(good[:, None], qs, qs[last])
    qds = jnp.where(good[:, None], qds, qds[last])
    ws = jnp.where(good, ws, ws[last])
    taus = jax.vmap(lambda t, q, qd: applied_torque(model, controller, params, t, q, qd))(
        ts, qs, qds)
    return Trajectory(t=ts, q=qs, qd=qds, tau=taus, work=ws, failed_at=failed_at)


def simulate_adaptive(model: Model, q0, qd0, solver, *, n_steps: int, controller=None,
                      params=None, hold: HoldingBar | None = None, t0=0.0, limits=None
                      ) -> Trajectory:
    """Error-controlled rollout with ``solver`` (a :class:`~jaxbrach.Adaptive`) sampled every
    ``solver.dt`` s for ``n_steps`` samples after ``t0`` (module docstring). Arguments
    already validated and converted by :func:`jaxbrach.simulate`."""
    dtype = q0.dtype
    return _simulate_adaptive(model, q0, qd0, jnp.asarray(solver.dt, dtype), params, hold,
                              jnp.asarray(t0, dtype), jnp.asarray(solver.rtol, dtype),
                              jnp.asarray(solver.atol, dtype), limits, n_steps=int(n_steps),
                              controller=controller, method=solver.method,
                              max_steps=int(solver.max_steps))
