"""A periodic ricochetal gait: hang by one hand, let go, fly, catch with the other (issue 28).

The ricochetal counterpart of :mod:`._gait`. On a regular ladder (bars ``b_k = b_0 + k s``,
``|s|`` beyond the arms' reach) the swing starts just after a catch from flight: hanging
from ``b_k`` by the catching hand alone (the other let go of ``b_{k-1}`` a flight ago).
Its unknowns ``z``: control points ``P`` (J, n) N m played open loop over ``[0, T_c +
tail_s]`` on the bar and in flight alike, the start state ``(q0, qd0)``, the let-go time
``t_r`` (s: the holding hand opens) and the catch time ``T_c`` (s). ``[0, t_r]`` is the
pinned tree, ``[t_r, T_c]`` the floating one (:mod:`jaxbrach.dynamics._floating`: state
``(base, q, base', q')``, let go with the base at the bar and at rest), both classical RK4
with ``t_r / n_bar`` and ``(T_c - t_r) / n_fly`` s steps, so the state at the catch is
smooth in ``t_r`` and ``T_c``. Residual:

    R(z) = [ palm(T_c) - b_{k+1}          (m: the flying palm meets the bar)
             wrap(q+ - q0), qd+ - qd0     (the state the catch from flight hands over,
                                           re-rooted and mirrored, is the start) ]

plus the gaps of the multiple-shooting segments (the bar part's and the flight's, and at
the let-go the pinned end against the flight's first node), and with ``loss_target`` the
share of the kinetic energy the catch removes minus that target (an economical gait).
Solved by Levenberg-Marquardt (:func:`._gait.levenberg_marquardt`, forward-mode
Jacobians). A solve is a gait only when every part is under :data:`._gait.TOLERANCE`.

The same residual with the start fixed instead of periodic is a *transfer*: one ricochetal
swing from the state a catch left to a bar anywhere (:func:`transfer`, the gradient
counterpart of the cross-entropy search in :mod:`._ricochet`), optionally pulled towards a
chosen caught state (e.g. a gait's start) by soft rows.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..backend import drop_compiled_programs
from ..control import ControlPoints, open_loop
from ..dynamics import energy, floating_energy, palm
from ..model import Model
from ..sim import flight_field, flight_palm, rk4_step_looped, vector_field
from ._gait import TOLERANCE, levenberg_marquardt, to_bounded, to_unbounded
from ._reroot import catch_state, wrap_into


@dataclass(frozen=True, eq=False)
class RicochetProblem:
    """A regular ricochetal ladder's swing and its multiple-shooting discretisation.

    The bar part ``[0, t_r]`` is ``seg_bar`` segments of ``steps_bar`` RK4 steps, the
    flight ``[t_r, T_c]`` ``seg_fly`` segments of ``steps_fly``; every segment's start
    state is an unknown (bar nodes (2 n,), flight nodes (2 (n + 2),))."""

    model: Model              # anchor at the origin (the bar the swing hangs from)
    step: np.ndarray          # (2,) m, s = b_{k+1} - b_k
    joints: tuple[int, ...]   # actuated joints, one row of points each
    n_points: int
    seg_bar: int
    steps_bar: int
    seg_fly: int
    steps_fly: int
    velocity_scale: float = 0.1   # residual weight of rad/s and m/s against rad and m
    tail_s: float = 0.1           # s, the points live on [0, T_c + tail_s] (no kink at T_c)
    torque_limit: tuple[float, ...] | None = None  # N m per row: points = lim tanh(u / lim)
    loss_target: float | None = None  # share of kinetic energy the catch removes, or free
    grasp_radius: float = 0.04    # m, the scene's (only the reach margin reads it)
    #: a transfer swing instead of a gait (:func:`transfer`): the start state (2 n,) it
    #: must leave from, replacing the periodicity rows; None for a gait
    start: np.ndarray | None = None
    #: with ``start``: a state (2 n,) the catch should hand over, pulled towards by rows of
    #: weight ``aim_weight`` (soft: the catch and the segments come first); None: free
    aim: np.ndarray | None = None
    aim_weight: float = 0.0

    @property
    def n(self) -> int:
        return self.model.n

    def sizes(self) -> tuple[int, int, int]:
        """(points, bar node entries, flight node entries) of ``z``."""
        n = self.n
        return len(self.joints) * self.n_points, self.seg_bar * 2 * n, self.seg_fly * 2 * (n + 2)

    def pack(self, points, bar_nodes, fly_nodes, let_go, t_catch) -> jnp.ndarray:
        u = to_unbounded(points, self.torque_limit)
        return jnp.concatenate([jnp.ravel(u), jnp.ravel(jnp.asarray(bar_nodes)),
                                jnp.ravel(jnp.asarray(fly_nodes)),
                                jnp.asarray([let_go, t_catch])])

    def unpack(self, z):
        """(points (J, n_points) N m, bar nodes (seg_bar, 2 n), flight nodes (seg_fly,
        2 (n + 2)), t_r s, T_c s)."""
        k, b, f = self.sizes()
        n = self.n
        points = to_bounded(z[:k].reshape(len(self.joints), self.n_points), self.torque_limit)
        return (points, z[k:k + b].reshape(self.seg_bar, 2 * n),
                z[k + b:k + b + f].reshape(self.seg_fly, 2 * (n + 2)), z[-2], z[-1])


def _points(rp: RicochetProblem, points, t_catch) -> ControlPoints:
    dtype = rp.model.mass.dtype
    return ControlPoints(points=jnp.asarray(points, dtype), t0=jnp.asarray(0.0, dtype),
                         t1=jnp.asarray(t_catch + rp.tail_s, dtype), joints=rp.joints,
                         model_name=rp.model.name)


def _run(f, x, t0, h, steps, path: bool):
    """``steps`` RK4 steps of ``h`` s from ``t0`` on the field ``f`` from ``x = (q, v)``:
    the state after them, or with ``path`` every state after a step (steps, len(x))."""
    half = x.shape[0] // 2

    def body(y, kk):
        q1, v1 = rk4_step_looped(f, t0 + h * kk, y[:half], y[half:], h)
        y1 = jnp.concatenate([q1, v1])
        return y1, (y1 if path else None)

    end, ys = jax.lax.scan(body, x, jnp.arange(steps, dtype=x.dtype))
    return ys if path else end


def _fields(rp: RicochetProblem, points, t_c):
    """The pinned and the floating tree's fields under the points on ``[0, t_c + tail_s]``."""
    cp = _points(rp, points, t_c)
    pinned = vector_field(rp.model, open_loop, cp, None)
    return (lambda t, q, v: pinned(t, q, v, False), flight_field(rp.model, open_loop, cp))


def _bar_runs(rp: RicochetProblem, points, Xb, t_r, t_c, path: bool):
    """Every bar segment played from its node (:func:`_run`), RK4 steps of ``t_r /
    (seg_bar steps_bar)`` s; ``(ends or paths, step s)``."""
    pinned, _ = _fields(rp, points, t_c)
    hb = t_r / (rp.seg_bar * rp.steps_bar)
    return jax.vmap(lambda i, x: _run(pinned, x, i * rp.steps_bar * hb, hb, rp.steps_bar,
                                      path))(jnp.arange(rp.seg_bar), Xb), hb


def _fly_runs(rp: RicochetProblem, points, Xf, t_r, t_end, t_c, path: bool):
    """Every flight segment played from its node over ``[t_r, t_end]`` (RK4 steps of
    ``(t_end - t_r) / (seg_fly steps_fly)`` s), the points on ``[0, t_c + tail_s]``;
    ``(ends or paths, step s)``."""
    _, flying = _fields(rp, points, t_c)
    hf = (t_end - t_r) / (rp.seg_fly * rp.steps_fly)
    return jax.vmap(lambda j, x: _run(flying, x, t_r + j * rp.steps_fly * hf, hf,
                                      rp.steps_fly, path))(jnp.arange(rp.seg_fly), Xf), hf


def _segments(rp: RicochetProblem, points, Xb, Xf, t_r, t_c, path: bool):
    """Every segment played from its node, the bar's and the flight's, and their steps."""
    B, hb = _bar_runs(rp, points, Xb, t_r, t_c, path)
    F, hf = _fly_runs(rp, points, Xf, t_r, t_c, t_c, path)
    return B, F, hb, hf


def segment_ends(rp: RicochetProblem, points, Xb, Xf, t_r, t_c):
    """((seg_bar, 2 n), (seg_fly, 2 (n + 2))): every segment's end from its node."""
    return _segments(rp, points, Xb, Xf, t_r, t_c, False)[:2]


def segment_paths(rp: RicochetProblem, points, Xb, Xf, t_r, t_c):
    """``(t_bar (seg_bar steps_bar + 1,) s, bar states (.., 2 n), t_fly s, flight states
    (.., 2 (n + 2)))``: every segment played from its node, its samples joined (at a
    solution the segments meet, so this is the swing on the gait's RK4 grid)."""
    Pb, Pf, hb, hf = _segments(rp, points, Xb, Xf, t_r, t_c, True)
    Nb, Nf = rp.seg_bar * rp.steps_bar, rp.seg_fly * rp.steps_fly
    tb = hb * jnp.arange(Nb + 1, dtype=Xb.dtype)
    tf = t_r + hf * jnp.arange(Nf + 1, dtype=Xb.dtype)
    return (tb, jnp.concatenate([Xb[:1], Pb.reshape(Nb, -1)]),
            tf, jnp.concatenate([Xf[:1], Pf.reshape(Nf, -1)]))


_paths_jit = jax.jit(segment_paths, static_argnums=0)


def ricochet_paths(rp: RicochetProblem, z):
    """:func:`segment_paths` of the gait ``z`` (one program per problem)."""
    return _paths_jit(rp, *rp.unpack(jnp.asarray(z)))


def mesh(t_r: float, t_c: float, dt: float, segment_s: float) -> dict:
    """Segments of about ``segment_s`` s and RK4 steps of about ``dt`` s for a bar part of
    ``t_r`` s and a flight to ``t_c``: :class:`RicochetProblem`'s four counts."""
    seg_bar = max(1, int(round(t_r / segment_s)))
    seg_fly = max(1, int(round((t_c - t_r) / segment_s)))
    return {"seg_bar": seg_bar, "steps_bar": max(1, int(round(t_r / seg_bar / dt))),
            "seg_fly": seg_fly, "steps_fly": max(1, int(round((t_c - t_r) / seg_fly / dt)))}


def remesh(rp: RicochetProblem, z, *, step=None, dt: float, segment_s: float):
    """``(rp', z')``: the gait ``z`` on new segments of about ``segment_s`` s and RK4 steps
    of about ``dt`` s for its own ``t_r`` and ``T_c`` (e.g. after a continuation step lengthened
    its flight), optionally for a new bar ``step``; the new nodes are the old segments'
    samples interpolated linearly at the new node times (gaps of order ``dt^2``, which the
    next solve closes)."""
    points, Xb, Xf, t_r, t_c = rp.unpack(jnp.asarray(z))
    tb, Pb, tf, Pf = (np.asarray(a) for a in _paths_jit(rp, points, Xb, Xf, t_r, t_c))
    t_r, t_c = float(t_r), float(t_c)
    new = dataclasses.replace(rp, step=rp.step if step is None else np.asarray(step, float),
                              **mesh(t_r, t_c, dt, segment_s))
    seg_bar, seg_fly = new.seg_bar, new.seg_fly

    def at(ts, t, P):
        return np.stack([np.interp(ts, t, P[:, i]) for i in range(P.shape[1])], axis=1)

    nb = at(t_r / seg_bar * np.arange(seg_bar), tb, Pb)
    nf = at(t_r + (t_c - t_r) / seg_fly * np.arange(seg_fly), tf, Pf)
    return new, new.pack(np.asarray(points), nb, nf, t_r, t_c)


def let_go_state(q, qd):
    """(2 (n + 2),) the floating state at the let-go: base at the bar (the origin), at rest."""
    z2 = jnp.zeros(2, q.dtype)
    return jnp.concatenate([z2, q, z2, qd])


def catch_of(rp: RicochetProblem, y):
    """``(miss (2,) m, q+, qd+, kinetic before J, after J)`` of the catch at the floating
    state ``y`` (2 (n + 2),): the palm's miss of the next bar and the state the catch hands
    over (re-rooted at the palm, mirrored; :func:`._reroot.catch_state`)."""
    m, n = rp.model, rp.n
    base, q, vb, qd = y[:2], y[2:n + 2], y[n + 2:n + 4], y[n + 4:]
    pal = flight_palm(m, base, q)
    mb = m.replace(anchor=base)
    anchor, q1, qd1, _, _ = catch_state(mb, q, qd, base_velocity=vb)
    ke0 = floating_energy(m, base, q, vb, qd)[0]
    ke1 = energy(m.replace(anchor=anchor), q1, qd1)[0]
    return pal - jnp.asarray(rp.step, y.dtype), q1, qd1, ke0, ke1


def _gap(rp: RicochetProblem, a, b, angles: slice):
    """Scaled state gap: positions as they are but ``angles`` wrapped, velocities times
    ``velocity_scale``."""
    half = a.shape[-1] // 2
    d = a[..., :half] - b[..., :half]
    d = d.at[..., angles].set(wrap_into(d[..., angles], -jnp.pi, jnp.pi))
    return jnp.concatenate([d, rp.velocity_scale * (a[..., half:] - b[..., half:])], axis=-1)


def residual(z, rp: RicochetProblem):
    """The scaled residual (module docstring)."""
    n = rp.n
    points, Xb, Xf, t_r, t_c = rp.unpack(z)
    Eb, Ef = segment_ends(rp, points, Xb, Xf, t_r, t_c)
    miss, q1, qd1, ke0, ke1 = catch_of(rp, Ef[-1])
    bar_angles, fly_angles = slice(0, n), slice(2, n + 2)
    caught = jnp.concatenate([q1, qd1])
    first = (_gap(rp, caught, Xb[0], bar_angles) if rp.start is None else
             _gap(rp, Xb[0], jnp.asarray(rp.start, z.dtype), bar_angles))
    rows = [miss, first,
            jnp.ravel(_gap(rp, Eb[:-1], Xb[1:], bar_angles)),
            _gap(rp, let_go_state(Eb[-1, :n], Eb[-1, n:]), Xf[0], fly_angles),
            jnp.ravel(_gap(rp, Ef[:-1], Xf[1:], fly_angles))]
    if rp.loss_target is not None:
        rows.append(jnp.reshape(1.0 - ke1 / ke0 - rp.loss_target, (1,)))
    if rp.aim is not None and rp.aim_weight > 0:
        rows.append(rp.aim_weight * _gap(rp, caught, jnp.asarray(rp.aim, z.dtype), bar_angles))
    return jnp.concatenate(rows)


def state_residual(z, rp: RicochetProblem) -> dict:
    """Unscaled pieces: catch miss (m), periodicity (angles rad, velocities rad/s, norm),
    the largest segment gap (scaled) and, with a loss target, the loss gap."""
    R = np.asarray(_residual_jit(jnp.asarray(z), rp))
    n, s = rp.n, rp.velocity_scale
    per = R[2:2 + 2 * n]
    k = 2 + 2 * n + (rp.seg_bar - 1) * 2 * n + rp.seg_fly * 2 * (n + 2)
    gaps = R[2 + 2 * n:k]
    out = {"catch_miss_m": float(np.linalg.norm(R[:2])),
           "angles_rad": float(np.linalg.norm(per[:n])),
           "velocities_rad_s": float(np.linalg.norm(per[n:]) / s),
           "state_norm": float(np.linalg.norm(np.concatenate([per[:n], per[n:] / s]))),
           "segment_gap": float(np.abs(gaps).max() / s) if len(gaps) else 0.0}
    if rp.loss_target is not None:
        out["loss_gap"] = float(abs(R[k]))
    return out


_residual_jit = jax.jit(residual, static_argnums=1)


def _single_shot(z, rp: RicochetProblem):
    """The swing in one shot from its start (no nodes): (miss (2,), periodicity gap,
    kinetic energy before and after the catch (2,))."""
    n = rp.n
    points, Xb, _, t_r, t_c = rp.unpack(z)
    one = dataclasses.replace(rp, seg_bar=1, steps_bar=rp.seg_bar * rp.steps_bar, seg_fly=1,
                              steps_fly=rp.seg_fly * rp.steps_fly)
    Eb = _bar_runs(one, points, Xb[:1], t_r, t_c, False)[0]
    x = let_go_state(Eb[0, :n], Eb[0, n:])
    Ef = _fly_runs(one, points, x[None], t_r, t_c, t_c, False)[0]
    miss, q1, qd1, ke0, ke1 = catch_of(rp, Ef[-1])
    gap = _gap(rp, jnp.concatenate([q1, qd1]), Xb[0], slice(0, n))
    return miss, gap, jnp.stack([ke0, ke1])


_single_jit = jax.jit(_single_shot, static_argnums=1)


def single_shot(rp: RicochetProblem, z, refine: int = 1) -> dict:
    """The gait's swing in one shot at its step divided by ``refine``: catch miss (m),
    periodicity (as ``state_residual``'s ``state_norm``), kinetic energy before the catch
    and the share the catch removes."""
    r = dataclasses.replace(rp, steps_bar=rp.steps_bar * refine, steps_fly=rp.steps_fly * refine)
    miss, gap, ke = (np.asarray(a) for a in _single_jit(jnp.asarray(z), r))
    n, s = rp.n, rp.velocity_scale
    return {"catch_miss_m": float(np.linalg.norm(miss)),
            "state_norm": float(np.linalg.norm(np.concatenate([gap[:n], gap[n:] / s]))),
            "kinetic_before_catch_J": float(ke[0]), "share_lost": float(1 - ke[1] / ke[0])}


def is_converged(res: dict) -> bool:
    return all(res[k] < TOLERANCE for k in ("catch_miss_m", "state_norm", "segment_gap",
                                             "loss_gap") if k in res)


def solve(rp: RicochetProblem, z0, *, max_steps: int = 100, progress=None):
    """Levenberg-Marquardt on :func:`residual` from ``z0`` (Jacobians by ``jacfwd``):
    ``(z, steps, history of |R|)``."""
    return levenberg_marquardt(lambda y: residual(y, rp), z0,
                               lambda y: np.linalg.norm(np.asarray(_residual_jit(y, rp))),
                               max_steps=max_steps, progress=progress, label="ricochetal gait")


def ricochet_from_swing(cfg, res, *, step, n_points: int = 12, dt: float = 0.0025,
                        segment_s: float = 0.05):
    """A :class:`RicochetProblem` and guess ``z0`` from a caught ricochetal swing ``res`` of
    a traverse of ``cfg`` that started hanging by one hand (a swing after a catch from
    flight): its samples at the segment starts, its applied torque (bar part and flight)
    fitted onto control points, its let-go and catch times; ``step`` (2,) m the gait's bar
    step."""
    from ..control import fit_control_points
    from ._traverse import swing_model

    model, _ = swing_model(cfg, res)
    anchor = np.asarray(res.anchor, float)
    fl = res.flight
    t_b, t_f = np.asarray(res.traj.t), np.asarray(fl.t)
    t_r, t_c = float(t_b[-1]), float(t_f[-1])
    joints = tuple(j for j in range(model.n) if model.actuated[j])
    t = np.concatenate([t_b, t_f[1:]])
    tau = np.concatenate([np.asarray(res.traj.tau), np.asarray(fl.tau)[1:]])[:, list(joints)]
    cp = fit_control_points(t, tau, n_points, (0.0, t_c + RicochetProblem.tail_s), joints,
                            model.name)
    rp = RicochetProblem(
        model=model.replace(anchor=jnp.zeros(2, model.mass.dtype)),
        step=np.asarray(step, float), joints=joints, n_points=n_points,
        **mesh(t_r, t_c, dt, segment_s),
        torque_limit=tuple(float(model.torque_limit[j]) for j in joints))
    seg_bar, seg_fly = rp.seg_bar, rp.seg_fly
    tb = t_r / seg_bar * np.arange(seg_bar)
    ib = np.abs(t_b[None, :] - tb[:, None]).argmin(axis=1)
    Xb = np.concatenate([np.asarray(res.traj.q)[ib], np.asarray(res.traj.qd)[ib]], axis=1)
    tf = t_r + (t_c - t_r) / seg_fly * np.arange(seg_fly)
    jf = np.abs(t_f[None, :] - tf[:, None]).argmin(axis=1)
    Xf = np.concatenate([np.asarray(fl.base)[jf] - anchor, np.asarray(fl.q)[jf],
                         np.asarray(fl.base_velocity)[jf], np.asarray(fl.qd)[jf]], axis=1)
    return rp, rp.pack(cp.points, Xb, Xf, t_r, t_c)


# ------------------------------------------------------------ the return map

def return_map_fn(rp: RicochetProblem, z):
    """``F(x) -> (x+, closest distance m, T s)``: one open-loop swing of the gait ``z`` as a
    map of ``x = (q0, qd0, o)`` (2 n + 2,), ``o`` (2,) m the pivot's offset from its bar:
    the bar part to ``t_r`` in ``seg_bar steps_bar`` RK4 steps, let go, the flight to the
    palm's closest approach to the next bar ``T`` (the root of ``(p - b) . p' = 0`` by
    Newton from ``T_c``, differentiated as an implicit function; the flight in ``seg_fly
    steps_fly`` equal steps to ``T``, so the state at ``T`` is smooth in ``T``), caught
    there: ``x+ = (q+, qd+, palm(T) - b)``."""
    from ..dynamics import palm_velocity

    n, m = rp.n, rp.model
    points, _, _, t_r, t_c = rp.unpack(jnp.asarray(z))
    one = dataclasses.replace(rp, seg_bar=1, steps_bar=rp.seg_bar * rp.steps_bar, seg_fly=1,
                              steps_fly=rp.seg_fly * rp.steps_fly)
    step = jnp.asarray(rp.step, points.dtype)

    def fly_to(y0, T):  # the flight to T, the points as the gait plays them
        return _fly_runs(one, points, y0[None], t_r, T, t_c, False)[0][0]

    def F(x):
        q0, qd0, o = x[:n], x[n:2 * n], x[2 * n:]
        Eb = _bar_runs(one, points, jnp.concatenate([q0, qd0])[None], t_r, t_c, False)[0]
        y0 = let_go_state(Eb[0, :n], Eb[0, n:]).at[:2].add(o)

        def g(T):
            y = fly_to(y0, T)
            mb = m.replace(anchor=y[:2])
            p = palm(mb, y[2:n + 2])
            v = palm_velocity(mb, y[2:n + 2], y[n + 4:]) + y[n + 2:n + 4]
            return (p - step) @ v

        def newton(_, T):
            val, slope = jax.jvp(g, (T,), (jnp.ones_like(T),))
            return T - val / slope

        # Newton to the root outside the derivative, then one step in it: at the root
        # that step's derivative is the implicit function's, -dg / g'
        T = newton(0, jax.lax.stop_gradient(jax.lax.fori_loop(0, 3, newton, t_c)))
        y = fly_to(y0, T)
        miss, q1, qd1, _, _ = catch_of(rp, y)
        return jnp.concatenate([q1, qd1, miss]), jnp.linalg.norm(miss), T

    return F


def palm_beyond(rp: RicochetProblem, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flying palm from the let-go to ``tail_s`` past the catch (open loop, on the
    flight's own RK4 step): ``(t (N,) s, palm (N, 2) m, palm velocity (N, 2) m/s)``."""
    from ..dynamics import palm_velocity

    n, m = rp.n, rp.model

    @jax.jit
    def run(z):
        points, Xb, Xf, t_r, t_c = rp.unpack(z)
        _, _, tf, Pf = segment_paths(rp, points, Xb, Xf, t_r, t_c)
        hf = (t_c - t_r) / (rp.seg_fly * rp.steps_fly)
        _, flying = _fields(rp, points, t_c)
        k = jnp.arange(_BEYOND, dtype=z.dtype)

        def body(y, kk):
            h = jnp.minimum(hf, jnp.maximum(t_c + rp.tail_s - (t_c + hf * kk), 0.0))
            q1, v1 = rk4_step_looped(flying, t_c + hf * kk,
                                     y[:n + 2], y[n + 2:], h)
            y1 = jnp.concatenate([q1, v1])
            return y1, (y1, t_c + hf * kk + h)

        _, (Y, T) = jax.lax.scan(body, Pf[-1], k)
        P = jnp.concatenate([Pf, Y])
        t = jnp.concatenate([tf, T])

        def pv(y):
            mb = m.replace(anchor=y[:2])
            return (palm(mb, y[2:n + 2]),
                    palm_velocity(mb, y[2:n + 2], y[n + 4:]) + y[n + 2:n + 4])

        p, v = jax.vmap(pv)(P)
        return t, p, v

    t, p, v = (np.asarray(a) for a in run(jnp.asarray(z)))
    keep = np.concatenate([[True], np.diff(t) > 1e-12])  # steps past the tail have length 0
    return t[keep], p[keep], v[keep]


#: RK4 steps the flight is continued past the catch (at most; ``tail_s`` ends it sooner)
_BEYOND = 200


def ricochet_reach_margin(rp: RicochetProblem, z, *, resolution: float = 1e-3) -> float:
    """m, how much farther along the ladder (+x) the next bar could be and the same
    open-loop flight would still bring the palm within the grasp radius of it (the palm's
    path from the let-go to ``tail_s`` past the catch, cubic Hermite between RK4 samples);
    a lower bound when it reaches the path's end. The ricochetal counterpart of
    :func:`._economy.reach_margin`."""
    t, p, v = palm_beyond(rp, z)
    u = np.linspace(0.0, 1.0, 33)[:-1]
    h = np.diff(t)[:, None, None]
    h00, h10 = (2 * u**3 - 3 * u**2 + 1), (u**3 - 2 * u**2 + u)
    h01, h11 = (-2 * u**3 + 3 * u**2), (u**3 - u**2)
    dense = (h00[None, :, None] * p[:-1, None] + h10[None, :, None] * h * v[:-1, None]
             + h01[None, :, None] * p[1:, None] + h11[None, :, None] * h * v[1:, None])
    dense = np.concatenate([dense.reshape(-1, 2), p[-1:]])
    bar = np.asarray(rp.step, float)
    d, best = 0.0, 0.0
    while d < 1.0:
        if np.min(np.linalg.norm(dense - (bar + [d, 0.0]), axis=1)) <= rp.grasp_radius:
            best = d
        elif d > best + 0.05:
            break
        d += resolution
    return best


def ricochet_multipliers(rp: RicochetProblem, z) -> np.ndarray:
    """Eigenvalues of ``jax.jacfwd`` of :func:`return_map_fn` at the gait's start (``o =
    0``), largest modulus first."""
    F = return_map_fn(rp, z)
    _, Xb, _, _, _ = rp.unpack(jnp.asarray(z))
    x = jnp.concatenate([Xb[0], jnp.zeros(2, Xb.dtype)])
    J = jax.jit(jax.jacfwd(lambda y: F(y)[0]))(x)
    lam = np.linalg.eigvals(np.asarray(J))
    return lam[np.argsort(-np.abs(lam))]


# ------------------------------------------------------------ find, continue


@dataclass
class RicochetGait:
    """A ricochetal gait solve; ``half_step`` and ``row`` only of a converged one."""

    z: np.ndarray
    problem: RicochetProblem
    residual_start: dict
    residual: dict
    steps: int
    wall_time_s: float
    history: list[float]
    converged: bool = False
    row: dict | None = None          # :func:`gait_row` of the gait
    half_step: dict | None = None    # :func:`single_shot` at half the step


def gait_row(rp: RicochetProblem, z) -> dict:
    """What a ricochetal gait is: its bar step, let-go and flight (s), the flight's COM
    travel (m), the kinetic energy before the catch, what the catch removes (J, share),
    cost of transport lost / (m g |step_x|), the swing in one shot at its step, and how far
    its joints go beyond the model's ranges (deg; not imposed on the solve)."""
    from ..dynamics import com_state

    points, Xb, Xf, t_r, t_c = rp.unpack(jnp.asarray(z))
    n, m = rp.n, rp.model
    _, Pb, tf, Pf = _paths_jit(rp, points, Xb, Xf, t_r, t_c)
    # the joints' ranges (the model's angle_lower / angle_upper) are not imposed on the
    # solve: how far the swing goes beyond them, the root link (absolute) left out
    q = np.concatenate([np.asarray(Pb[:, :n]), np.asarray(Pf[:, 2:n + 2])])
    lo, hi = np.asarray(m.angle_lower, float), np.asarray(m.angle_upper, float)
    over = np.maximum(np.maximum(lo - q, q - hi), 0.0).max(axis=0)
    over[0] = 0.0
    worst = int(np.argmax(over))
    c0, v0 = com_state(rp.model, Pf[0, :2], Pf[0, 2:n + 2], Pf[0, n + 2:n + 4], Pf[0, n + 4:])
    c1, _ = com_state(rp.model, Pf[-1, :2], Pf[-1, 2:n + 2], Pf[-1, n + 2:n + 4],
                      Pf[-1, n + 4:])
    _, _, _, ke0, ke1 = catch_of(rp, Pf[-1])
    shot = single_shot(rp, z)
    weight = float(jnp.sum(rp.model.mass) * rp.model.gravity)
    lost = float(ke0 - ke1)
    return {"gap_m": float(rp.step[0]), "height_m": float(rp.step[1]),
            "let_go_s": float(t_r), "flight_s": float(t_c - t_r),
            "flight_length_m": float(c1[0] - c0[0]),
            "let_go_speed_m_s": float(jnp.linalg.norm(v0)),
            "kinetic_before_catch_J": float(ke0), "energy_lost_J": lost,
            "loss_fraction": lost / float(ke0),
            "cost_of_transport": lost / (weight * abs(float(rp.step[0]))),
            "single_shot_miss_m": shot["catch_miss_m"],
            "single_shot_state_norm": shot["state_norm"],
            "range_excess_deg": float(np.degrees(over[worst])),
            "range_excess_joint": m.names[worst] if over[worst] > 0 else None,
            "range_deg": {m.names[j]: [float(np.degrees(q[:, j].min())),
                                       float(np.degrees(q[:, j].max()))] for j in range(1, n)}}


def find_ricochet_gait(cfg, res, *, max_steps: int = 120, n_points: int = 12,
                       dt: float = 0.0025, segment_s: float = 0.05, progress=None
                       ) -> RicochetGait:
    """A periodic ricochetal gait near the caught ricochetal swing ``res`` of a traverse of
    the regular ladder ``cfg`` (:func:`ricochet_from_swing`), solved and, if converged,
    described (:func:`gait_row`) and played in one shot at half its step."""
    import time

    from .._progress import meter

    progress = meter(progress)
    t0 = time.perf_counter()
    bars = np.asarray(cfg.bars)
    step = bars[1] - bars[0]
    if not np.allclose(np.diff(bars, axis=0), step, atol=1e-9):
        raise ValueError("ricochetal gait: a regular ladder is needed (equal steps)")
    rp, z0 = ricochet_from_swing(cfg, res, step=step, n_points=n_points, dt=dt,
                                 segment_s=segment_s)
    r0 = state_residual(z0, rp)
    z, steps, hist = solve(rp, z0, max_steps=max_steps, progress=progress)
    r1 = state_residual(z, rp)
    out = RicochetGait(z=np.asarray(z), problem=rp, residual_start=r0, residual=r1,
                       steps=steps, wall_time_s=0.0, history=hist, converged=is_converged(r1))
    if out.converged:
        progress.phase("ricochetal gait: the swing in one shot at its step and half of it")
        out.row = gait_row(rp, z)
        out.half_step = single_shot(rp, z, 2)
    out.wall_time_s = time.perf_counter() - t0
    return out


def continue_ricochet(rp: RicochetProblem, z, values, *, what: str, max_steps: int = 60,
                      dt: float = 0.0025, segment_s: float = 0.05, margins: bool = False,
                      progress=None) -> list[dict]:
    """Ricochetal gaits by continuation from the gait ``z`` of ``rp``: over the bar gap
    (``what="gap"``, ``values`` in m, the height kept) or over the share of kinetic energy
    the catch removes (``what="loss"``). Each value is solved from the last converged gait
    remeshed to its own let-go and flight (:func:`remesh`); values are taken outward from
    the start in both directions and a side stops at its first failure. One row per value
    (:func:`gait_row` plus ``converged``, ``steps`` and the residual, and with ``margins``
    the :func:`ricochet_reach_margin`); rows in ``values``'s order."""
    from .._progress import meter

    progress = meter(progress)
    start = float(rp.step[0]) if what == "gap" else None
    if what == "loss":
        start = gait_row(rp, z)["loss_fraction"]
    values = [float(v) for v in values]
    rows: dict[float, dict] = {}
    for side in (sorted([v for v in values if v >= start]),
                 sorted([v for v in values if v < start], reverse=True)):
        cur, zc = rp, np.asarray(z)
        for v in side:
            # every value is a new problem (its remesh), so its programs compile anew and
            # are not used again: dropped first, or the process accumulates them until LLVM
            # cannot map more (a 12-value 9-link run died so at its 10th)
            drop_compiled_programs()
            progress.phase(f"ricochetal gait: {what} {v:g}")
            if what == "gap":
                nxt, zn = remesh(cur, zc, step=(v, float(rp.step[1])), dt=dt,
                                 segment_s=segment_s)
            else:
                nxt, zn = remesh(cur, zc, dt=dt, segment_s=segment_s)
                nxt = dataclasses.replace(nxt, loss_target=v)
            zs, steps, _ = solve(nxt, zn, max_steps=max_steps, progress=progress)
            res = state_residual(zs, nxt)
            ok = is_converged(res)
            row = {"value": v, "converged": ok, "steps": steps, "residual": res}
            if ok:
                row.update(gait_row(nxt, zs))
                if margins:
                    row["reach_margin_m"] = ricochet_reach_margin(nxt, zs)
                cur, zc = nxt, zs
            rows[v] = row
            if not ok:
                break
    return [rows.get(v, {"value": v, "converged": False, "steps": 0,
                         "skipped": "an earlier value on its side failed"}) for v in values]


# ------------------------------------------------------------ a transfer swing

def transfer(rp: RicochetProblem, z, start, step, *, aim=None, aim_weight: float = 0.01,
             dt: float, segment_s: float = 0.05, soft_steps: int = 20, max_steps: int = 100,
             progress=None):
    """One ricochetal swing from the state ``start`` (2 n,) (hanging by one hand from the
    origin) to the bar at ``step`` (2,) m, from the gait (or swing) ``z`` of ``rp`` as the
    guess, remeshed to ``dt``: Levenberg-Marquardt first (``soft_steps`` steps) with rows
    pulling the caught state towards ``aim`` (weight ``aim_weight``: e.g. the start of the
    next swing's gait, so a ladder's swings stay near the gaits), then without them (up to
    ``max_steps``), so the catch and the segments close to the tolerance. ``(problem, z,
    state_residual, steps)``: converged when :func:`is_converged` of the residual."""
    new, zn = remesh(rp, z, step=step, dt=dt, segment_s=segment_s)
    start = np.asarray(start, float)
    points, Xb, Xf, t_r, t_c = new.unpack(jnp.asarray(zn))
    Xb = np.asarray(Xb).copy()
    Xb[0] = start
    zn = new.pack(np.asarray(points), Xb, Xf, t_r, t_c)
    steps = 0
    if aim is not None and aim_weight > 0:
        soft = dataclasses.replace(new, start=start, aim=np.asarray(aim, float),
                                   aim_weight=aim_weight)
        zn, steps, _ = solve(soft, zn, max_steps=soft_steps, progress=progress)
    hard = dataclasses.replace(new, start=start, aim=None, aim_weight=0.0)
    zs, more, _ = solve(hard, zn, max_steps=max_steps, progress=progress)
    return hard, zs, state_residual(zs, hard), steps + more


__all__ = ["RicochetGait", "RicochetProblem", "catch_of", "continue_ricochet", "find_ricochet_gait",
           "gait_row", "palm_beyond", "remesh", "residual", "return_map_fn", "ricochet_from_swing",
           "ricochet_multipliers", "ricochet_paths", "ricochet_reach_margin", "single_shot",
           "solve", "state_residual", "transfer"]
