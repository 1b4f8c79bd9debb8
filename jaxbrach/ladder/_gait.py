"""A periodic gait: one swing whose catch hands over the state it started from.

On a regular ladder (bars ``b_k = b_0 + k s``) a gait is a swing that repeats itself bar
after bar. Its unknowns ``z``: the control points ``P`` (J, n) N m played open loop over
``[0, T_c + tail_s]`` (the catch strictly inside their interval), the start state
``(q0, qd0)`` (the state just after a catch, hanging from ``b_k`` with the old hand on
``b_{k-1}``), the release time ``r`` (s; the old hand holds its
bar with the holding-bar force of eqs 4.8-4.9 until then) and the catch time ``T_c`` (s).
One swing is two fixed-step RK4 runs (:func:`gait_step`), ``[0, r]`` holding and
``[r, T_c]`` free, with
``n_1`` and ``n_2`` steps of ``r / n_1`` and ``(T_c - r) / n_2`` s, so the state at the
catch is a smooth function of ``r`` and ``T_c`` too. Its residual

    R(z) = [ palm(T_c) - b_{k+1}         (m: the catch is at the bar)
             wrap(q+ - q0), qd+ - qd0    (rad, rad/s: the caught state is the start) ]

with ``(q+, qd+)`` the state :func:`~jaxbrach.ladder.catch_state` hands over (the catch
at the palm, re-rooted and mirrored), is driven to zero by Levenberg-Marquardt
(``optimistix.LevenbergMarquardt``, Jacobians by forward-mode autodiff, segment by
segment: :func:`residual_blocked`). The swing is
solved by multiple shooting: both parts are cut into segments of about 0.05-0.1 s whose
start states are unknowns too, and the residual adds the gaps between consecutive
segments. Played open loop from a guessed state the swing diverges within a fraction of
a second (single shooting from the tailored run's transferred torques missed the bar by
1.2-1.4 m and no Levenberg-Marquardt step was accepted); over one segment it does not.

Stability (:mod:`._find`, :mod:`._tracking`). Played open loop, the gait's swing map is
the *return map* ``x -> x+`` of the state ``x = (q0, qd0, o)`` with ``o`` the offset of
the pivot from its bar (m): the palm catches the bar at its closest approach to the bar
(the root of ``(p - b) . p' = 0``, located inside its RK4 step), ``o+`` is where it caught
it. Its Jacobian at the gait, by ``jax.jacfwd`` through the swing, has eigenvalues
``lambda``: all ``|lambda| < 1`` means small errors die out swing by swing without
feedback.

A solve counts as a gait only when every part of the residual (catch miss, periodicity,
segment gaps) is under :data:`TOLERANCE`; otherwise :func:`find_gait` reports the last
iterate as what it is, with no multipliers, open loop or half-step check.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._progress import meter
from ..control import ControlPoints, open_loop
from ..dynamics import HoldingBar, energy, palm, palm_velocity
from ..model import Model
from ..sim import rk4_step_looped, vector_field
from ._reroot import catch_state, wrap_into


def to_unbounded(points, limit):
    """``u = limit atanh(points / limit)`` per row (points at or beyond a limit first
    brought 0.1 % inside it); ``points`` as they are when ``limit`` is None."""
    u = jnp.asarray(points)
    if limit is None:
        return u
    lim = jnp.asarray(limit, u.dtype)[:, None]
    return lim * jnp.arctanh(jnp.clip(u / lim, -0.999, 0.999))


def to_bounded(u, limit):
    """``points = limit tanh(u / limit)`` per row, inside the torque limits (the inverse of
    :func:`to_unbounded`); ``u`` as it is when ``limit`` is None."""
    if limit is None:
        return u
    lim = jnp.asarray(limit, u.dtype)[:, None]
    return lim * jnp.tanh(u / lim)


@dataclass(frozen=True, eq=False)
class GaitProblem:
    """A regular ladder's swing, its multiple-shooting discretisation and residual scaling.

    The hold part ``[0, r]`` is cut into ``seg_hold`` segments of ``steps_hold`` RK4 steps,
    the free part ``[r, T_c]`` into ``seg_free`` segments of ``steps_free`` steps; the state
    at the start of every segment is an unknown (multiple shooting), so the open loop is
    never integrated over more than one segment from a guessed state.
    """

    model: Model              # anchor at the origin (the bar the swing hangs from)
    step: np.ndarray          # (2,) m, s = b_{k+1} - b_k
    joints: tuple[int, ...]   # actuated joints, one row of points each
    n_points: int
    seg_hold: int
    steps_hold: int
    seg_free: int
    steps_free: int
    hold_kp: tuple[float, float]
    hold_kd: tuple[float, float]
    grasp_radius: float       # m
    velocity_scale: float = 0.1   # residual weight of rad/s against rad and m
    #: s, the control points live on [0, T_c + tail_s]: the catch (and the return map's
    #: closest approach near it) strictly inside the clamped B-spline's interval, whose end
    #: is a kink of the torque (its slope jumps to 0), so the map is differentiable there
    tail_s: float = 0.1
    #: N m per joint row: the control points are ``limit tanh(u / limit)`` of unknowns ``u``,
    #: so every gait keeps its torques inside the limits (None: unbounded points)
    torque_limit: tuple[float, ...] | None = None
    #: the share of the kinetic energy the catch removes, held by one more residual row
    #: when set (an economical gait, :mod:`._economy`); None: free
    loss_target: float | None = None

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def nodes(self) -> int:
        return self.seg_hold + self.seg_free

    @property
    def n_hold(self) -> int:
        return self.seg_hold * self.steps_hold

    @property
    def n_free(self) -> int:
        return self.seg_free * self.steps_free

    def pack(self, points, nodes, release, t_catch) -> jnp.ndarray:
        """``z``: points (J, n), node states (nodes, 2 n), r, T_c; node 0 is the start. With
        torque limits the points are stored as ``u = limit atanh(points / limit)`` (points
        at or beyond a limit are first brought 0.1 % inside it)."""
        u = to_unbounded(points, self.torque_limit)
        return jnp.concatenate([jnp.ravel(u), jnp.ravel(jnp.asarray(nodes)),
                                jnp.asarray([release, t_catch])])

    def unpack_nodes(self, z):
        """(points (J, n) N m, node states, r, T_c) of ``z`` (:meth:`pack`)."""
        J, n = len(self.joints), self.n_points
        k = J * n
        m = self.nodes * 2 * self.n
        points = to_bounded(z[:k].reshape(J, n), self.torque_limit)
        return points, z[k:k + m].reshape(self.nodes, 2 * self.n), z[k + m], z[k + m + 1]

    def unpack(self, z):
        """(points, q0, qd0, r, T_c)."""
        points, X, r, tc = self.unpack_nodes(z)
        return points, X[0, :self.n], X[0, self.n:], r, tc


def gait_control_points(gp: GaitProblem, points, t_catch) -> ControlPoints:
    """The control points over ``[0, t_catch + gp.tail_s]``."""
    dtype = gp.model.mass.dtype
    return ControlPoints(points=jnp.asarray(points, dtype), t0=jnp.asarray(0.0, dtype),
                         t1=jnp.asarray(t_catch + gp.tail_s, dtype), joints=gp.joints,
                         model_name=gp.model.name)


def _hold_at(gp: GaitProblem, bar) -> HoldingBar:
    """The old hand's holding-bar force (eqs 4.8-4.9) on the bar at ``bar`` (2,) m, kept
    for the whole run (each run of the swing ends its hand-over part itself)."""
    dtype = gp.model.mass.dtype
    return HoldingBar(bar=bar, kp=jnp.asarray(gp.hold_kp, dtype),
                      kd=jnp.asarray(gp.hold_kd, dtype), release=jnp.asarray(1e9, dtype))


def _hold(gp: GaitProblem, q0) -> HoldingBar:
    """:func:`_hold_at` the rear palm's place at the start ``q0``: it holds where it is."""
    return _hold_at(gp, palm(gp.model, q0))


def gait_step(gp: GaitProblem, params, x, t, h, holding, bar, controller=open_loop):
    """(2 n,) the state ``x`` (q, qd) after one classical RK4 step of ``h`` s from ``t``
    under ``controller`` with ``params`` (the gait's: :func:`open_loop` of its control
    points), the old hand's holding force (eqs 4.8-4.9) on its bar at ``bar`` (2,) m
    while ``holding`` (a traced bool). One step body for the hand-over and free parts, its
    stages one loop (:func:`~jaxbrach.sim.rk4_step_looped`): the gait's programs hold the
    dynamics once per step."""
    m, n = gp.model, gp.n
    f = vector_field(m, controller, params, _hold_at(gp, bar))
    q1, qd1 = rk4_step_looped(f, t, x[:n], x[n:], h, holding)
    return jnp.concatenate([q1, qd1])


def swing_path(gp: GaitProblem, points, q0, qd0, release, t_catch, t_end):
    """``(t (N + 1,) s, X (N + 1, 2 n))``: the swing from ``(q0, qd0)`` in one shot to
    ``t_end`` s, ``N = n_hold + n_free`` RK4 steps (:func:`gait_step`: ``release / n_hold``
    s while the old hand holds its bar, where its palm starts, then ``(t_end - release) /
    n_free``); the control points live on ``[0, t_catch + tail_s]``."""
    m = gp.model
    dtype = m.mass.dtype
    cp = gait_control_points(gp, points, t_catch)
    k = jnp.arange(gp.n_hold + gp.n_free)
    holding = k < gp.n_hold
    ha, hb = release / gp.n_hold, (t_end - release) / gp.n_free
    t = jnp.where(holding, ha * k, release + hb * (k - gp.n_hold)).astype(dtype)
    h = jnp.where(holding, ha, hb).astype(dtype)
    bar = palm(m, q0)

    def body(x, inp):
        tk, hk, dk = inp
        x1 = gait_step(gp, cp, x, tk, hk, dk, bar)
        return x1, x1

    x0 = jnp.concatenate([q0, qd0])
    _, xs = jax.lax.scan(body, x0, (t, h, holding))
    return (jnp.concatenate([t, jnp.asarray(t_end, dtype)[None]]),
            jnp.concatenate([x0[None], xs]))


def swing_to(gp: GaitProblem, points, q0, qd0, release, t_catch, t_end):
    """(q, qd) at ``t_end`` s of the swing from ``(q0, qd0)`` in one shot
    (:func:`swing_path`)."""
    x = swing_path(gp, points, q0, qd0, release, t_catch, t_end)[1][-1]
    return x[:gp.n], x[gp.n:]


def node_times(gp: GaitProblem, release, t_catch):
    """(nodes,) s, the start time of every segment."""
    ta = release / gp.seg_hold * jnp.arange(gp.seg_hold)
    tb = release + (t_catch - release) / gp.seg_free * jnp.arange(gp.seg_free)
    return jnp.concatenate([ta, tb])


def _segment_end(gp: GaitProblem, points, X, r, tc, i):
    """(2 n,) the state at the end of segment ``i`` (a traced index) started from its node
    ``X[i]``: every segment is one scan of ``max(steps_hold, steps_free)`` RK4 steps, the
    ones beyond its own count of length 0 (the identity), and the old hand holds its bar
    (where node 0's palm is) in the hand-over segments only, so all segments share one
    compiled step (:func:`gait_step`)."""
    m, n = gp.model, gp.n
    dtype = m.mass.dtype
    cp = gait_control_points(gp, points, tc)
    holding = i < gp.seg_hold
    t0 = node_times(gp, r, tc)[i]
    dt = jnp.where(holding, r / gp.n_hold, (tc - r) / gp.n_free)
    steps = jnp.where(holding, gp.steps_hold, gp.steps_free)
    bar = palm(m, X[0, :n])

    def body(x, k):
        h = jnp.where(k < steps, dt, jnp.zeros((), dtype))
        return gait_step(gp, cp, x, t0 + dt * k, h, holding, bar), None

    k = jnp.arange(max(gp.steps_hold, gp.steps_free), dtype=dtype)
    return jax.lax.scan(body, X[i], k)[0]


def _segment_ends(gp: GaitProblem, points, X, r, tc):
    """(nodes, 2 n) the state at the end of every segment started from its node."""
    return jax.vmap(lambda i: _segment_end(gp, points, X, r, tc, i))(jnp.arange(gp.nodes))


def _state_gap(gp, a, b):
    n = gp.n
    return jnp.concatenate([wrap_into(a[..., :n] - b[..., :n], -jnp.pi, jnp.pi),
                            gp.velocity_scale * (a[..., n:] - b[..., n:])], axis=-1)


def residual(z, gp: GaitProblem):
    """The scaled residual: catch miss (2, m), periodicity (2 n: rad, scaled rad/s) and the
    continuity of the segments ((nodes - 1) x 2 n)."""
    points, X, r, tc = gp.unpack_nodes(z)
    return _outer(gp, _segment_ends(gp, points, X, r, tc), z)


def _catch_energies(gp: GaitProblem, qT, qdT):
    """``(q+, qd+, kinetic energy before the catch J, after it J)`` of a catch at the
    state ``(qT, qdT)`` of the swing (the pivot at the origin)."""
    m = gp.model
    _, q1, qd1, _, _ = catch_state(m, qT, qdT)
    return (q1, qd1, energy(m, qT, qdT)[0],
            energy(m.replace(anchor=palm(m, qT)), q1, qd1)[0])


def _outer(gp: GaitProblem, E, z):
    """The residual from the segment ends ``E`` (nodes, 2 n) and ``z`` (:func:`residual`);
    with ``gp.loss_target`` a last row, the catch's share of kinetic energy lost minus
    the target."""
    _, X, _, _ = gp.unpack_nodes(z)
    m, n = gp.model, gp.n
    qT, qdT = E[-1, :n], E[-1, n:]
    d = palm(m, qT) - jnp.asarray(gp.step, qT.dtype)
    q1, qd1, ke0, ke1 = _catch_energies(gp, qT, qdT)
    per = _state_gap(gp, jnp.concatenate([q1, qd1]), X[0])
    cont = _state_gap(gp, E[:-1], X[1:])
    rows = [d, per, jnp.ravel(cont)]
    if gp.loss_target is not None:
        rows.append(jnp.reshape(1.0 - ke1 / ke0 - gp.loss_target, (1,)))
    return jnp.concatenate(rows)


def _segment_jacobian(gp: GaitProblem, z):
    """``(E, dE/dz)``: the segment ends (nodes, 2 n) and their Jacobian (nodes, 2 n, Z) by
    blocks. Segment ``i`` depends only on its own node, the control points, the release
    and catch times and (through the held bar) node 0's angles, so each is differentiated
    by ``jax.jacfwd`` in those entries of ``z`` alone (about a fifth of them on the 9-link)
    instead of forward mode in all of ``z`` through every segment; one vmapped scan for
    all segments (:func:`_segment_end`), its end and tangents in one pass."""
    J, n2 = len(gp.joints) * gp.n_points, 2 * gp.n
    m_nodes = gp.nodes * n2
    shared = np.concatenate([np.arange(J), [J + m_nodes, J + m_nodes + 1], J + np.arange(gp.n)])
    ix = np.stack([np.concatenate([J + i * n2 + np.arange(n2), shared])
                   for i in range(gp.nodes)])

    def block(i, ix):
        def f(w):  # z with its entries ix moved to w (a repeated index: the same column)
            points, X, r, tc = gp.unpack_nodes(z.at[ix].add(w - z[ix]))
            e = _segment_end(gp, points, X, r, tc, i)
            return e, e
        return jax.jacfwd(f, has_aux=True)(z[ix])

    Jb, E = jax.vmap(block)(jnp.arange(gp.nodes), jnp.asarray(ix))
    dense = jnp.zeros((gp.nodes, n2, z.size), z.dtype)
    dense = jax.vmap(lambda d, j, x: d.at[:, x].set(j))(dense, Jb, jnp.asarray(ix))
    return E, dense


@jax.custom_jvp
def _fast_residual(z, gp_box):
    return residual(z, gp_box.gp)


@_fast_residual.defjvp
def _fast_residual_jvp(primals, tangents):
    z, gp_box = primals
    dz, _ = tangents
    gp = gp_box.gp
    E, dE = _segment_jacobian(gp, z)
    R = _outer(gp, E, z)
    gE, gz = jax.jacfwd(lambda e, y: _outer(gp, e, y), argnums=(0, 1))(E, z)
    JR = jnp.tensordot(gE, dE, axes=((1, 2), (0, 1))) + gz
    return R, JR @ dz


class _Box(eqx.Module):
    """A gait problem passed through ``custom_jvp`` as a static leaf."""

    gp: GaitProblem = eqx.field(static=True)


def residual_blocked(z, gp: GaitProblem):
    """:func:`residual`, whose derivative (any ``jvp``, hence ``jacfwd``) is assembled from
    :func:`_segment_jacobian`'s blocks: the Levenberg-Marquardt step's Jacobian at a
    fraction of the cost and memory (the same Jacobian: a test)."""
    return _fast_residual(z, _Box(gp))


_residual_jit = jax.jit(residual, static_argnums=1)  # one program per gait problem


def state_residual(z, gp: GaitProblem) -> dict:
    """Unscaled pieces of the residual: catch miss (m), periodicity of the angles (rad) and
    velocities (rad/s), their norm, and the largest gap between segments."""
    R = np.asarray(_residual_jit(jnp.asarray(z), gp))
    n, s = gp.n, gp.velocity_scale
    per = R[2:2 + 2 * n]
    k = 2 + 2 * n + (gp.nodes - 1) * 2 * n
    cont = R[2 + 2 * n:k].reshape(-1, 2 * n)
    if len(cont):
        cont = np.concatenate([cont[:, :n], cont[:, n:] / s], axis=1)
    out = {"catch_miss_m": float(np.linalg.norm(R[:2])),
           "angles_rad": float(np.linalg.norm(per[:n])),
           "velocities_rad_s": float(np.linalg.norm(per[n:]) / s),
           "state_norm": float(np.linalg.norm(np.concatenate([per[:n], per[n:] / s]))),
           "segment_gap": float(np.abs(cont).max()) if len(cont) else 0.0}
    if gp.loss_target is not None:
        out["loss_gap"] = float(abs(R[k]))
    return out


# ------------------------------------------------------------ the return map

def _closest_time(gp, points, q0, qd0, r, tc, bar, iters: int = 4):
    """Newton on ``g(T) = (p(T) - bar) . p'(T)`` from ``tc``: the closest approach."""
    m = gp.model

    def g(T):
        q, qd = swing_to(gp, points, q0, qd0, r, tc, T)
        return (palm(m, q) - bar) @ palm_velocity(m, q, qd)

    T = tc
    for _ in range(iters):
        val, slope = jax.jvp(g, (T,), (jnp.ones_like(T),))
        T = T - val / slope
    return T


# ------------------------------------------------------------ solve

#: s, the gait's RK4 step unless one is given: its swing is open loop (smooth B-spline
#: torques, no PD gains whose stiffness sets the traverse's step), and every solve checks its
#: swing in one shot at half the step (:func:`half_step_check`, judged by
#: ``scripts/convergence.py``)
GAIT_DT_S = 0.0025
#: a gait is found when the catch miss (m), the periodicity of the state (rad, rad/s) and
#: every gap between shooting segments are all below this
TOLERANCE = 1e-10


def levenberg_marquardt(fn, z0, norm, *, max_steps: int = 100, rtol: float = 1e-13,
                        atol: float = 1e-13, progress=None, label: str = "gait"
                        ) -> tuple[np.ndarray, int, list[float]]:
    """``optimistix.LevenbergMarquardt`` on the residual ``fn(z)`` (forward-mode Jacobian)
    from ``z0``, one compiled step at a time (progress per step, ``norm(z)`` the residual's
    norm from its own program); ``(z, steps, history of |R|)``, ``z`` the best iterate."""
    progress = meter(progress)
    # optimistix's Levenberg-Marquardt widens its trust region (lowers the damping) only
    # after a step achieved 99 % of the reduction its linear model predicted, so on this
    # strongly nonlinear residual it crept for tens of steps at one damping; here half the
    # predicted reduction is enough to double the region (a step under 1 % of it is
    # rejected and the region shrinks fourfold, as before)
    solver = eqx.tree_at(lambda s: s.search, optx.LevenbergMarquardt(rtol=rtol, atol=atol),
                         optx.ClassicalTrustRegion(high_cutoff=0.5, low_cutoff=0.01,
                                                   high_constant=2.0, low_constant=0.25))

    def f(y, _):
        return fn(y), None

    z = jnp.asarray(z0)
    f_struct = jax.ShapeDtypeStruct(jax.eval_shape(fn, z).shape, z.dtype)
    opts = {"jac": "fwd"}
    init = eqx.filter_jit(lambda y: solver.init(f, y, None, opts, f_struct, None,
                                                 frozenset()))

    @eqx.filter_jit
    def step(y, state):
        y1, state1, _ = solver.step(f, y, None, opts, state, frozenset())
        done, _ = solver.terminate(f, y1, None, opts, state1, frozenset())
        return y1, state1, done

    state = init(z)
    best = (float(norm(z)), z)
    hist = [best[0]]
    steps = 0
    for steps in range(1, max_steps + 1):
        z, state, done = step(z, state)
        r = float(norm(z))
        if np.isfinite(r) and r < best[0]:
            best = (r, z)
        hist.append(best[0])
        progress.status(f"{label}: Levenberg-Marquardt step {steps}: |R| = {best[0]:.3e}")
        if bool(done) or best[0] < 1e-12:
            break
    return np.asarray(best[1]), steps, hist


def solve_gait(gp: GaitProblem, z0, *, max_steps: int = 100, rtol: float = 1e-13,
               atol: float = 1e-13, progress=None) -> tuple[np.ndarray, int, list[float]]:
    """:func:`levenberg_marquardt` on :func:`residual` from ``z0``, its Jacobian assembled
    by blocks (:func:`residual_blocked`, the same as ``jacfwd``'s: a test); ``(z, steps,
    history of |R|)``."""
    def norm(y):  # the residual's program, shared with state_residual's
        return np.linalg.norm(np.asarray(_residual_jit(y, gp)))

    return levenberg_marquardt(lambda y: residual_blocked(y, gp), z0, norm,
                               max_steps=max_steps, rtol=rtol, atol=atol, progress=progress)


def gait_from_swing(cfg, res, *, n_points: int | None = None, dt: float | None = None,
                    segment_s: float = 0.1):
    """A :class:`GaitProblem` and starting guess ``z0`` from a caught swing ``res`` of a
    traverse of ``cfg`` (a regular ladder): its start state and states at the segment
    starts (segments of about ``segment_s`` s), its release and its (tailored) applied
    torque fitted onto control points over ``[0, T_c]``, ``T_c`` its closest approach."""
    from ..control import fit_control_points
    from ._traverse import play_swing, swing_model

    bars = np.asarray(cfg.bars)
    step = bars[1] - bars[0]
    if not np.allclose(np.diff(bars, axis=0), step, atol=1e-9):
        raise ValueError("gait: a regular ladder is needed (equal steps between bars)")
    model, scene = swing_model(cfg, res)
    plan = res.plan
    dt = dt or cfg.dt
    start = (res.anchor, res.rear_bar, res.q0, res.qd0)
    traj = play_swing(cfg, res.index, start, res.points)
    t = np.asarray(traj.t)
    d = np.linalg.norm(np.asarray(jax.vmap(lambda q: palm(model, q))(traj.q))
                       - np.asarray(scene.target_bar), axis=1)
    after = t >= plan.release
    tc = float(t[int(np.argmin(np.where(after, d, np.inf)))])
    joints = tuple(j for j in range(model.n) if model.actuated[j])
    if n_points is None:
        n_points = 12
    tail = GaitProblem.tail_s
    cp = fit_control_points(t, np.asarray(traj.tau)[:, list(joints)], n_points,
                            (0.0, tc + tail), joints, model.name)
    m0 = model.replace(anchor=jnp.zeros(2, model.mass.dtype))
    r = plan.release
    seg_hold = max(1, int(round(r / segment_s)))
    seg_free = max(1, int(round((tc - r) / segment_s)))
    gp = GaitProblem(model=m0, step=step, joints=joints, n_points=n_points,
                     seg_hold=seg_hold, steps_hold=max(1, int(round(r / seg_hold / dt))),
                     seg_free=seg_free,
                     steps_free=max(1, int(round((tc - r) / seg_free / dt))),
                     hold_kp=plan.hold_kp, hold_kd=plan.hold_kd,
                     grasp_radius=float(scene.grasp_radius),
                     torque_limit=tuple(float(model.torque_limit[j]) for j in joints))
    # node states: the tailored run's samples nearest to the segment starts (the tailored
    # run's own pivot is the origin of the gait's frame: positions are relative to it)
    tn = np.asarray(node_times(gp, r, tc))
    idx = np.abs(t[None, :] - tn[:, None]).argmin(axis=1)
    X = np.concatenate([np.asarray(traj.q)[idx], np.asarray(traj.qd)[idx]], axis=1)
    z0 = gp.pack(cp.points, X, r, tc)
    return gp, z0


def is_converged(res: dict) -> bool:
    """Every part of a :func:`state_residual` below :data:`TOLERANCE`."""
    return all(res[k] < TOLERANCE for k in ("catch_miss_m", "state_norm", "segment_gap",
                                             "loss_gap") if k in res)


def _shot(z, gp: GaitProblem):
    """The gait's swing in one shot from its start (no shooting nodes), to its catch:
    its path ``X`` (N + 1, 2 n), the caught state's gap from the start (2 n,: rad, scaled
    rad/s), the palm's miss of the bar (2,) m and the kinetic energy at the start, before
    and after the catch (3,) J."""
    points, q0, qd0, r, tc = gp.unpack(z)
    m, n = gp.model, gp.n
    X = swing_path(gp, points, q0, qd0, r, tc, tc)[1]
    qT, qdT = X[-1, :n], X[-1, n:]
    q1, qd1, ke0, ke1 = _catch_energies(gp, qT, qdT)
    gap = _state_gap(gp, jnp.concatenate([q1, qd1]), jnp.concatenate([q0, qd0]))
    ke = jnp.stack([energy(m, q0, qd0)[0], ke0, ke1])
    return X, gap, palm(m, qT) - jnp.asarray(gp.step, qT.dtype), ke


_shot_jit = jax.jit(_shot, static_argnums=1)  # one program per gait problem


def shot_path(gp: GaitProblem, z) -> np.ndarray:
    """(N + 1, 2 n) the gait's swing in one shot from its start to its catch."""
    return np.asarray(_shot_jit(jnp.asarray(z), gp)[0])


def _single_shot(gp: GaitProblem, z) -> dict:
    """The gait's swing in one shot from its start (:func:`_shot`): the catch miss (m),
    the periodicity of the caught state (rad and rad/s, as :func:`state_residual`'s
    ``state_norm``) and the energy the catch removes (J)."""
    _, gap, miss, ke = (np.asarray(a) for a in _shot_jit(jnp.asarray(z), gp))
    n = gp.n
    return {"catch_miss_m": float(np.linalg.norm(miss)),
            "state_norm": float(np.linalg.norm(np.concatenate([gap[:n],
                                                                gap[n:] / gp.velocity_scale]))),
            "energy_lost_J": float(ke[1] - ke[2])}


def half_step_check(gp: GaitProblem, z) -> dict:
    """The found gait's swing in one shot from its start at its step and at half of it
    (:func:`_single_shot`): the catch miss and periodicity at both, and how far the energy
    the catch removes moves (J). A gait of the integrator rather than of the body would not
    hold at dt/2; in one shot the swing's own growth of errors (the multipliers) counts
    too."""
    import dataclasses

    half = dataclasses.replace(gp, steps_hold=2 * gp.steps_hold, steps_free=2 * gp.steps_free)
    a, b = _single_shot(gp, z), _single_shot(half, z)
    return {"dt_s": float(gp_dt(gp, z) / 2), "catch_miss_m": b["catch_miss_m"],
            "state_norm": b["state_norm"], "catch_miss_at_dt_m": a["catch_miss_m"],
            "state_norm_at_dt": a["state_norm"], "energy_lost_J": b["energy_lost_J"],
            "energy_lost_change_J": abs(b["energy_lost_J"] - a["energy_lost_J"])}


def gp_dt(gp: GaitProblem, z) -> float:
    """s, the longest RK4 step of the gait's swing (hold and free parts)."""
    _, _, r, tc = gp.unpack_nodes(jnp.asarray(z))
    return max(float(r) / gp.n_hold, float(tc - r) / gp.n_free)


def gait_energy(gp: GaitProblem, z) -> dict:
    """Kinetic energy at the start, before and after the catch (J) of the gait's swing."""
    ke = np.asarray(_shot_jit(jnp.asarray(z), gp)[3])
    return {"kinetic_start_J": float(ke[0]), "kinetic_before_catch_J": float(ke[1]),
            "kinetic_after_catch_J": float(ke[2])}


__all__ = ["GAIT_DT_S", "TOLERANCE", "GaitProblem", "gait_from_swing", "half_step_check",
           "is_converged", "levenberg_marquardt", "residual", "solve_gait", "state_residual"]


# ------------------------------------------------------------ jaxbrach gait


