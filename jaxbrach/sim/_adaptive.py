"""Error-controlled integration of eq. 3.1 with diffrax, for checking and accurate runs.

The same rollout as :func:`jaxbrach.simulate`'s fixed-step RK4 (``_integrate``): the
state ``(q, qd)`` and the work ``W`` done on the body (joint torques plus the holding-bar
force) are integrated together, torques are masked and saturated by
:func:`applied_torque`, and the result is a :class:`Trajectory` sampled on the RK4 grid
``t0 + k dt`` (``SaveAt(ts=...)``), so every consumer of a trajectory takes either.

What differs: an embedded Runge–Kutta pair (``Dopri8`` by default, ``Tsit5`` and
``Dopri5`` on request) with a PID step-size controller keeps the local error of every
component below ``atol + rtol |y|``. The holding-bar force switches off at exactly
``hold.release`` (RK4 rounds it to the nearest step boundary): the release is a jump time
of the step-size controller (``ClipStepSizeController(jump_ts=...)``), so no step
straddles the discontinuity. Discontinuities of a controller are found by step
rejection: cheap for open-loop control points (smooth B-splines) and free swings, but a
controller whose torque switches with the state (the tailored control's phase machine,
``control._tailored``) can chatter on a switching surface and drive the step size down
until ``max_steps`` — use RK4 at a small step there.

A solve that fails (non-finite state, ``max_steps`` reached, step size underflow) keeps
the samples before the failure, freezes the state at the last finite sample after it and
sets ``Trajectory.failed_at`` to the first sample time it could not reach, like RK4.
"""

from __future__ import annotations

import functools

import diffrax
import jax
import jax.numpy as jnp

from ..dynamics._forces import HoldingBar
from ..model._model import Model
from ._integrate import Trajectory, _vector_field, applied_torque

SOLVERS = {"dopri8": diffrax.Dopri8, "tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5}
DEFAULT_RTOL = 1e-11
DEFAULT_MAX_STEPS = 1_000_000


@functools.partial(jax.jit, static_argnames=("n_steps", "controller", "method", "max_steps"))
def _simulate_adaptive(model: Model, q0, qd0, dt, params, hold: HoldingBar | None, t0,
                       rtol, atol, *, n_steps: int, controller, method: str, max_steps: int
                       ) -> Trajectory:
    f = _vector_field(model, controller, params, hold)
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


def simulate_adaptive(model: Model, q0, qd0, *, dt, n_steps: int, controller=None,
                      params=None, hold: HoldingBar | None = None, t0=0.0,
                      rtol: float = DEFAULT_RTOL, atol: float | None = None,
                      method: str = "dopri8", max_steps: int = DEFAULT_MAX_STEPS
                      ) -> Trajectory:
    """Error-controlled rollout sampled every ``dt`` s for ``n_steps`` samples after t0
    (module docstring). ``rtol``/``atol`` (default ``atol = rtol``) bound the local error
    of q (rad), qd (rad/s) and W (J); ``method`` names the Runge–Kutta pair; ``max_steps``
    caps the accepted and rejected steps of the whole solve. Arguments already validated
    and converted by :func:`jaxbrach.simulate`."""
    if method not in SOLVERS:
        raise ValueError(f"method: expected one of {sorted(SOLVERS)}, got {method!r}")
    if not rtol > 0:
        raise ValueError(f"rtol: expected a positive relative tolerance, got {rtol}")
    atol = rtol if atol is None else atol
    if not atol > 0:
        raise ValueError(f"atol: expected a positive absolute tolerance, got {atol}")
    dtype = q0.dtype
    return _simulate_adaptive(model, q0, qd0, dt, params, hold, jnp.asarray(t0, dtype),
                              jnp.asarray(rtol, dtype), jnp.asarray(atol, dtype),
                              n_steps=int(n_steps), controller=controller, method=method,
                              max_steps=int(max_steps))
