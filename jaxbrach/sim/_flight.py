"""Flight: the floating tree integrated as the pinned one is (issue 28 §1).

After the release of the only holding hand the body is the floating planar tree of
:mod:`jaxbrach.dynamics._floating`: state ``(base, q, base', q')``, ``base`` (2,) m the root
joint's position. The time loop is :func:`jaxbrach.simulate`'s: classical RK4 in
``lax.scan`` with the controller at every stage, a switched controller's switches located
inside the step (``_switched``), torques masked and saturated by :func:`applied_torque`,
the work of the joint torques integrated with the state and the blow-up guard. The
controller sees the joint state ``(t, q, q', params)`` only, as on the bar, so the same
controllers (a posture PD in flight, control points) serve both.

:func:`flight_entry` locates the first instant the palm comes within a radius of a bar:
the first sample inside brackets it and a bisection on the length of a partial RK4 step
from the sample before finds it (as :func:`jaxbrach.sim.first_crossing` does on the bar).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._errors import SimulationError
from ..dynamics import floating_forward_dynamics, palm
from ..model import Model
from ._integrate import _finite_step, _mode_fn, _scalar, applied_torque
from ._solvers import RK4, Adaptive, as_solver
from ._switched import Switched, rk4_stages, switched_step

N_BISECT = 48  # bisection iterations on the partial step: its fraction to ~4e-15


class Flight(eqx.Module):
    """A flight sampled at every step; ``T = n_steps + 1`` samples (t = 0 included)."""

    t: Array              # (T,) s
    base: Array           # (T, 2) m, the root joint's position
    base_velocity: Array  # (T, 2) m/s
    q: Array              # (T, n) rad, joint angles (q[0] the root link's absolute angle)
    qd: Array             # (T, n) rad/s
    tau: Array            # (T, n) N m, applied joint torque (after mask and clip)
    work: Array           # (T,) J, work of the joint torques since the start
    failed_at: Array      # () s, first time the state became non-finite, inf if never
    mode: Array | None = None  # (T,) int32, a switched controller's mode

    def check(self) -> Flight:
        """Raise :class:`SimulationError` if the flight blew up (call outside jit)."""
        t = float(self.failed_at)
        if t != float("inf"):
            raise SimulationError(f"the flight's state became non-finite at t = {t:.4f} s; "
                                  "try a smaller dt or smaller gains/torques")
        return self


def flight_field(model: Model, controller, params):
    """``f(t, x, v, holding=None, mode=None) -> (v, a, power, tau)`` on the stacked
    coordinates ``x = (base, q)`` (n + 2,); ``tau`` is padded with the base's two zeros so
    the switched stepping (which sizes the torque like ``x``) takes it unchanged."""
    def f(t, x, v, holding=None, mode=None):
        q, qd = x[2:], v[2:]
        tau = applied_torque(model, controller, params, t, q, qd, mode)
        rdd, qdd = floating_forward_dynamics(model, q, qd, tau)
        pad = jnp.zeros(2, x.dtype)
        return v, jnp.concatenate([rdd, qdd]), tau @ qd, jnp.concatenate([pad, tau])
    return f


def _joint_mode_fn(controller, params):
    mode_fn = _mode_fn(controller, params)
    if mode_fn is None:
        return None
    return lambda t, x, v, m: mode_fn(t, x[2:], v[2:], m)


def flight_step(f, mode_fn, t, h, y, m):
    """One RK4 step (switches located for a switched controller) of ``y = (x, v, w)``:
    ``(y1, tau (n + 2,), m1)``."""
    if mode_fn is None:
        y1, _, tau = rk4_stages(f, t, y, h, None, m)
        return y1, tau, m
    y1, tau, m1, _, _ = switched_step(f, mode_fn, t, h, y, m, None)
    return y1, tau, m1


@functools.partial(jax.jit, static_argnames=("n_steps", "controller"))
def simulate_flight_steps(model, x0, v0, dt, params, t0, mode0, *, n_steps, controller) -> Flight:
    """The traceable core of :func:`simulate_flight` on the stacked state ``x0 = (base,
    q)``, ``v0 = (base', q')`` (n + 2,) with every argument an array (for use inside
    ``jit``/``vmap``; ``mode0`` () int32, ignored by a plain controller)."""
    f = flight_field(model, controller, params)
    mode_fn = _joint_mode_fn(controller, params)
    dtype = x0.dtype
    m0 = (jnp.zeros((), jnp.int32) if mode_fn is None
          else mode_fn(t0, x0, v0, jnp.asarray(mode0, jnp.int32)))
    no = jnp.zeros((), jnp.int32), jnp.zeros((), bool)

    def step_fn(x, v, w, m, t, h):
        (x1, v1, w1), tau, m1 = flight_step(f, mode_fn, t, h, (x, v, w), m)
        return x1, v1, w1, tau, m1, *no

    ts = t0 + dt * jnp.arange(n_steps, dtype=dtype)
    init = (x0, v0, jnp.zeros((), dtype), m0, jnp.asarray(jnp.inf, dtype))
    xs = (ts, jnp.broadcast_to(dt, ts.shape), jnp.ones(n_steps, bool))
    (xT, vT, _, mT, failed_at), out = jax.lax.scan(_finite_step(step_fn), init, xs)
    x, v, w, tau, m = out[:5]
    tau_end = applied_torque(model, controller, params, t0 + n_steps * dt, xT[2:], vT[2:],
                             None if mode_fn is None else mT)
    x, v = jnp.concatenate([x0[None], x]), jnp.concatenate([v0[None], v])
    return Flight(t=t0 + dt * jnp.arange(n_steps + 1, dtype=dtype), base=x[:, :2],
                  base_velocity=v[:, :2], q=x[:, 2:], qd=v[:, 2:],
                  tau=jnp.concatenate([tau[:, 2:], tau_end[None]]),
                  work=jnp.concatenate([jnp.zeros(1, dtype), w]), failed_at=failed_at,
                  mode=None if mode_fn is None else jnp.concatenate([m0[None], m]))


@functools.partial(jax.jit, static_argnames=("n_steps", "controller", "method", "max_steps"))
def _flight_adaptive(model, x0, v0, dt, params, t0, rtol, atol, *, n_steps, controller,
                     method, max_steps) -> Flight:
    """The flight with diffrax's error-controlled ``method`` (``_adaptive.SOLVERS``),
    sampled on the RK4 grid; a failed solve keeps its samples before the failure and
    freezes the state after it, as :func:`jaxbrach.simulate` does."""
    import diffrax

    from ._adaptive import SOLVERS

    f = flight_field(model, controller, params)
    dtype = x0.dtype
    ts = t0 + dt * jnp.arange(n_steps + 1, dtype=dtype)

    def field(t, y, args):
        return f(t, y[0], y[1])[:3]

    sol = diffrax.diffeqsolve(diffrax.ODETerm(field), SOLVERS[method](), ts[0], ts[-1], dt,
                              (x0, v0, jnp.zeros((), dtype)), saveat=diffrax.SaveAt(ts=ts),
                              stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                              max_steps=max_steps, throw=False)
    xs, vs, ws = sol.ys
    finite = (jnp.all(jnp.isfinite(xs), axis=1) & jnp.all(jnp.isfinite(vs), axis=1)
              & jnp.isfinite(ws))
    good = jnp.cumprod(finite.astype(jnp.int32)).astype(bool)
    n_good = jnp.sum(good)
    last = jnp.maximum(n_good - 1, 0)
    failed_at = jnp.where(n_good == ts.shape[0], jnp.asarray(jnp.inf, dtype),
                          ts[jnp.minimum(n_good, ts.shape[0] - 1)])
    xs, vs = jnp.where(good[:, None], xs, xs[last]), jnp.where(good[:, None], vs, vs[last])
    ws = jnp.where(good, ws, ws[last])
    tau = jax.vmap(lambda t, x, v: applied_torque(model, controller, params, t, x[2:], v[2:]))(
        ts, xs, vs)
    return Flight(t=ts, base=xs[:, :2], base_velocity=vs[:, :2], q=xs[:, 2:], qd=vs[:, 2:],
                  tau=tau, work=ws, failed_at=failed_at)


def simulate_flight(model: Model, q0, qd0, base0, base_velocity0, *,
                    solver: RK4 | Adaptive | None = None,
                    duration: float = 0.5, n_steps: int | None = None, controller=None,
                    params=None, t0: float = 0.0, mode0: int = -1) -> Flight:
    """Integrate the floating tree from joint state ``(q0, qd0)`` (n,) rad, rad/s and the
    root joint at ``base0`` (2,) m moving at ``base_velocity0`` (2,) m/s, with ``solver``
    (``RK4(dt)``, default the simulator's step; or :class:`~jaxbrach.Adaptive`,
    error-controlled and sampled every ``dt``) for ``duration`` s or ``n_steps`` samples,
    under ``controller(t, q, qd, params)`` (or, with RK4, a
    :class:`~jaxbrach.sim.Switched` one starting in ``mode0``; -1: the mode its start
    reads). Jit-compiled per ``(n_steps, controller)``; vmap over any array argument."""
    solver = RK4() if solver is None else as_solver(solver)
    if isinstance(solver, Adaptive) and isinstance(controller, Switched):
        raise ValueError(f"controller: a switched controller ({controller.name}) needs its "
                         "mode switches located, which the adaptive solver does not do; use "
                         "RK4(dt)")
    dtype = model.mass.dtype
    vecs = {}
    for name, val, size in (("q0", q0, model.n), ("qd0", qd0, model.n), ("base0", base0, 2),
                            ("base_velocity0", base_velocity0, 2)):
        a = jnp.asarray(val, dtype)
        if a.shape != (size,):
            raise ValueError(f"{name}: expected shape ({size},) for model {model.name!r}, "
                             f"got {a.shape}")
        vecs[name] = a
    if n_steps is None:
        if not duration > 0:
            raise ValueError(f"duration: expected a positive time in s, got {duration}")
        n_steps = int(round(duration / solver.dt))
    x0 = jnp.concatenate([vecs["base0"], vecs["q0"]])
    v0 = jnp.concatenate([vecs["base_velocity0"], vecs["qd0"]])
    if isinstance(solver, Adaptive):
        return _flight_adaptive(model, x0, v0, _scalar(solver.dt, dtype), params,
                                _scalar(t0, dtype), _scalar(solver.rtol, dtype),
                                _scalar(solver.atol, dtype), n_steps=int(n_steps),
                                controller=controller, method=solver.method,
                                max_steps=int(solver.max_steps))
    mode0 = np.asarray(mode0 if isinstance(controller, Switched) else 0, np.int32)
    return simulate_flight_steps(model, x0, v0, _scalar(solver.dt, dtype), params,
                         _scalar(t0, dtype), mode0, n_steps=int(n_steps),
                         controller=controller)


def flight_palm(model: Model, base: Array, q: Array) -> Array:
    """(2,) m, the grasping palm of the floating tree with its root joint at ``base``."""
    return palm(model.replace(anchor=base), q)


@functools.partial(jax.jit, static_argnames=("controller",))
def _bisect_entry(model, controller, params, t, x, v, m, h_max, target, radius):
    f = flight_field(model, controller, params)
    mode_fn = _joint_mode_fn(controller, params)
    y = (x, v, jnp.zeros((), x.dtype))

    def inside(h):
        (x1, _, _), _, _ = flight_step(f, mode_fn, t, h, y, m)
        return jnp.linalg.norm(flight_palm(model, x1[:2], x1[2:]) - target) <= radius

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        hit = inside(mid)
        return jnp.where(hit, lo, mid), jnp.where(hit, mid, hi)

    _, hi = jax.lax.fori_loop(0, N_BISECT, body, (jnp.zeros((), x.dtype), h_max))
    (x1, v1, w1), _, m1 = flight_step(f, mode_fn, t, hi, y, m)
    return t + hi, x1, v1, m1, w1


def flight_entry(model: Model, flight: Flight, target, radius: float, *, controller=None,
                 params=None) -> dict | None:
    """The first instant the palm is within ``radius`` m of ``target`` (2,) m during
    ``flight`` (simulated with ``controller``, ``params``): ``{"t", "base", "q",
    "base_velocity", "qd", "mode", "work"}`` at that instant (``work`` J: the joint torques'
    since the flight's start), or None if it never is. Located by bisection on a partial
    RK4 step from the sample before the sampled entry."""
    target = np.asarray(target, np.float64)
    pal = np.asarray(jax.vmap(lambda b, q: flight_palm(model, b, q))(flight.base, flight.q))
    d = np.linalg.norm(pal - target, axis=1)
    hits = np.nonzero(d <= radius)[0]
    if not hits.size:
        return None
    k = int(hits[0])
    mode = None if flight.mode is None else int(flight.mode[max(k - 1, 0)])
    if k == 0:
        x, v = (np.concatenate([np.asarray(a[0]), np.asarray(b[0])]) for a, b in
                ((flight.base, flight.q), (flight.base_velocity, flight.qd)))
        return _entry(float(flight.t[0]), x, v, mode, float(flight.work[0]))
    j, dtype = k - 1, model.mass.dtype
    x = jnp.concatenate([flight.base[j], flight.q[j]])
    v = jnp.concatenate([flight.base_velocity[j], flight.qd[j]])
    t, x1, v1, m1, w1 = _bisect_entry(model, controller, params, flight.t[j], x, v,
                                  jnp.asarray(mode or 0, jnp.int32),
                                  jnp.asarray(flight.t[k] - flight.t[j], dtype),
                                  jnp.asarray(target, dtype), jnp.asarray(radius, dtype))
    return _entry(float(t), np.asarray(x1), np.asarray(v1), None if mode is None else int(m1),
                  float(flight.work[j]) + float(w1))


def _entry(t, x, v, mode, work) -> dict:
    return {"t": t, "base": x[:2], "q": x[2:], "base_velocity": v[:2], "qd": v[2:],
            "mode": mode, "work": work}


__all__ = ["Flight", "flight_entry", "flight_field", "flight_palm", "simulate_flight",
           "simulate_flight_steps"]
