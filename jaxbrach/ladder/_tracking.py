"""Time-varying LQR along the swing: feedback inside every swing of a gait.

The swing-to-swing controller of :mod:`._feedback` corrects a swing's control points once,
from the state the last catch left; everything that happens during the swing (a kick, the
linearisation's error over 1-2 s of an unstable swing) goes uncorrected until the next
catch. Here the torque is corrected at every RK4 step, as AcroMonk and RicMonk (DFKI,
2023-24) do on their trajectory-optimised swings::

    tau_k = clip(P*(t_k) - K_k (x_k - x*_k) + G_k e,  torque limits)   held over step k

``P*(t)`` the gait's open-loop B-spline torque, ``x*_k`` the gait's own state at step
``k`` (the swing played from its fixed point on its own grid: the hand-over part at
``r / n_hold``, the free part at ``(T_c - r) / n_free``, continued ``tail_s`` past the
catch), and ``e`` (2,) m the next bar's displacement from where the gait's swing meets it
(a misplaced bar, and the offset of the pivot the last catch left). The gains come from
the Riccati recursion of the swing's step maps linearised along the reference
(``A_k = d x_{k+1} / d x_k``, ``B_k = d x_{k+1} / d u_k`` by ``jax.jacfwd``, a torque offset
``u_k`` held over the step), with Bryson's weights per second of swing and a terminal cost
at the gait's catch step on the state and on the palm's miss of the (moved) bar::

    sum_k (dx' Q dx + u' R u) h_k  +  dx_N' Q_N dx_N  +  w |J_palm dx_N - e|^2

``G_k e`` is the same cost's optimal answer to a bar known at the start of the swing (the
linear term of the recursion). Past the gait's catch step the last gain is held. The
swing is caught at the palm's closest approach to the real bar (located by Newton on
``(p - bar) . v`` as a partial RK4 step from the sample before the closest one) when it
is within the grasp radius. With zero gains the same swing is the gait open loop
(:func:`open_loop_gait`): its multipliers by ``jax.jacfwd`` through that swing (the
tracked map's by the chain rule along the step maps, :func:`tracked_jacobian`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from ..control import open_loop
from ..dynamics import palm, palm_velocity
from ._feedback import BASIN_BOUNDS, BASIN_HALVINGS, bisect_basin, disturbed_run
from ._gait import GaitProblem, gait_control_points, gait_step
from ._reroot import catch_state, wrap_into


def _tracked(t, q, qd, params):
    """Controller: the gait's open-loop torque plus an offset held over the step."""
    cp, du = params
    return open_loop(t, q, qd, cp) + du


@dataclass
class Tracking:
    """Gains along one swing: ``K`` (N, a, 2 n), ``G`` (N, a, 2) over the N steps of the
    reference ``ref`` (:class:`Reference`; ``a`` actuated joints), ``weights`` as designed.
    Zero gains (:func:`open_loop_tracking`) play the gait open loop."""

    K: np.ndarray
    G: np.ndarray
    weights: dict
    ref: Reference

    @property
    def i_catch(self) -> int:
        return self.ref.i_catch


def _parts(gp: GaitProblem, z):
    """(points, q0, qd0, r, tc, cp, steps): ``steps`` lists (t (N,), h (N,), hold (N,)) of
    the reference grid, hand-over part then free part and its tail."""
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    r, tc = float(r), float(tc)
    cp = gait_control_points(gp, points, tc)
    ha, hb = r / gp.n_hold, (tc - r) / gp.n_free
    n_tail = int(np.ceil(gp.tail_s / hb)) - 1
    t = np.concatenate([ha * np.arange(gp.n_hold), r + hb * np.arange(gp.n_free + n_tail)])
    h = np.concatenate([np.full(gp.n_hold, ha), np.full(gp.n_free + n_tail, hb)])
    holding = np.arange(t.size) < gp.n_hold
    return points, q0, qd0, r, tc, cp, (t, h, holding)


def _step_fn(gp: GaitProblem, cp):
    """``step(x, u, t, h, holding, bar) -> x+``: one RK4 step (:func:`._gait.gait_step`)
    with the torque offset ``u`` (n,) held, in the hand-over part (``holding``) the old hand
    on its bar at ``bar`` (2,) m (where its palm was at the swing's start: it holds where
    it let the previous swing end)."""
    dtype = gp.model.mass.dtype

    def step(x, u, t, h, holding, bar):
        t, h = jnp.asarray(t, dtype), jnp.asarray(h, dtype)
        return gait_step(gp, (cp, u), x, t, h, holding, bar, controller=_tracked)

    return step


@dataclass
class Reference:
    """The gait's swing played from its fixed point on its own grid and linearised along
    it: ``t`` (N,) s the step starts, ``h`` (N,) s, ``hold`` (N,) bool (the hand-over part),
    ``x`` (N + 1, 2 n) the states, ``i_catch`` the gait's catch step, the step maps
    ``A`` (N, 2 n, 2 n) = dx+/dx, ``B`` (N, 2 n, a) = dx+/du (``a`` actuated joints, a
    torque offset held over the step) and ``C`` (N, 2 n, 2) = dx+/d(held bar) (0 in the
    free part), ``bar`` (2,) m the held bar (the start's rear palm); ``maps(k, h)`` the
    same maps and ``dx+/dh`` of a step of ``h`` s from sample ``k`` (the compiled program
    they came from). :func:`reference_grid` has the grid only (``x``, the maps None)."""

    t: np.ndarray
    h: np.ndarray
    hold: np.ndarray
    x: np.ndarray | None
    i_catch: int
    A: np.ndarray | None
    B: np.ndarray | None
    C: np.ndarray | None
    bar: np.ndarray
    maps: Callable = field(repr=False, default=None)


def reference_grid(gp: GaitProblem, z) -> Reference:
    """The gait's grid alone (``t``, ``h``, ``hold``, ``i_catch``, ``bar``; no states, no
    step maps): all the open loop needs."""
    points, q0, qd0, r, tc, cp, (t, h, holding) = _parts(gp, z)
    return Reference(t=t, h=h, hold=holding, x=None, i_catch=gp.n_hold + gp.n_free,
                     A=None, B=None, C=None, bar=np.asarray(palm(gp.model, q0)))


def swing_reference(gp: GaitProblem, z, *, chunk: int = 64) -> Reference:
    """The :class:`Reference` of the gait ``z``: the swing by one scan of :func:`_step_fn`,
    its step maps by ``jax.jacfwd`` of one step, vmapped over ``chunk`` steps at a time
    (one batch of every step's tangents does not fit in memory on the 9-link)."""
    m, n = gp.model, gp.n
    dtype = m.mass.dtype
    points, q0, qd0, r, tc, cp, (t, h, holding) = _parts(gp, z)
    step = _step_fn(gp, cp)
    N = t.size
    bar = palm(m, q0)
    x0 = jnp.concatenate([q0, qd0])
    ts, hs, hd = (jnp.asarray(a) for a in (t, h, holding))
    zero_u = jnp.zeros(n, dtype)

    def body(x, inp):
        tk, hk, dk = inp
        x1 = step(x, zero_u, tk, hk, dk, bar)
        return x1, x1

    _, xs = jax.jit(lambda: jax.lax.scan(body, x0, (ts, hs, hd)))()
    x_ref = jnp.concatenate([x0[None], xs])
    jac = jax.jit(jax.vmap(jax.jacfwd(step, argnums=(0, 1, 3, 5)),
                           in_axes=(0, 0, 0, 0, 0, None)))
    act = np.asarray(m.actuated, bool)

    def run(rows, h_rows):  # the maps of the steps from samples ``rows``, ``h_rows`` s long
        sl = [jnp.asarray(v)[rows] for v in (x_ref, ts, hs, hd)]
        sl[2] = jnp.asarray(h_rows, dtype)
        pad = chunk - rows.size                    # one compiled shape: pad the last chunk
        sl = [jnp.concatenate([v, jnp.repeat(v[-1:], pad, axis=0)]) if pad else v
              for v in sl]
        out = jac(sl[0], jnp.zeros((chunk, n), dtype), *sl[1:], bar)
        A, B, H, C = (np.asarray(v)[:rows.size] for v in out)
        return A, B[:, :, act], C, H

    parts = [run(np.arange(a, min(a + chunk, N)), h[a:a + chunk]) for a in range(0, N, chunk)]
    A, B, C = (np.concatenate([p[i] for p in parts]) for i in range(3))

    def maps(k, sub):
        return tuple(v[0] for v in run(np.asarray([k]), np.asarray([sub])))

    return Reference(t=t, h=h, hold=holding, x=np.asarray(x_ref), i_catch=gp.n_hold + gp.n_free,
                     A=A, B=B, C=C, bar=np.asarray(bar), maps=maps)


def riccati(A, B, Q, R, h, S_N, s_N):
    """Gains of the finite-horizon LQR with costs ``sum_k (x'Qx + u'Ru) h_k + x_N' S_N x_N
    + 2 s_N' x_N e`` under ``x_{k+1} = A_k x_k + B_k u_k``: ``u_k = -K_k x_k + G_k e``.
    ``A`` (N, m, m), ``B`` (N, m, J), ``h`` (N,) s, ``s_N`` (m, p) the terminal linear
    term per unit of ``e`` (p,); returns ``K`` (N, J, m), ``G`` (N, J, p)."""
    N = len(A)
    K = np.zeros((N, B.shape[2], A.shape[1]))
    G = np.zeros((N, B.shape[2], s_N.shape[1]))
    S, s = np.asarray(S_N, float), np.asarray(s_N, float)
    for k in range(N - 1, -1, -1):
        Ak, Bk, hk = A[k], B[k], float(h[k])
        M = R * hk + Bk.T @ S @ Bk
        K[k] = np.linalg.solve(M, Bk.T @ S @ Ak)
        G[k] = -np.linalg.solve(M, Bk.T @ s)
        Acl = Ak - Bk @ K[k]
        s = Acl.T @ s
        S = Q * hk + Ak.T @ S @ Acl
        S = 0.5 * (S + S.T)
    return K, G


def design_tracking(gp: GaitProblem, z, *, angle_rad: float = 0.01,
                    velocity_rad_s: float = 0.1, torque_frac: float = 0.2,
                    terminal_s: float = 0.1, palm_m: float = 0.002,
                    ref: Reference | None = None) -> Tracking:
    """The gains of the module docstring along ``ref`` (default :func:`swing_reference`).
    Bryson's weights: an error of ``angle_rad`` or ``velocity_rad_s`` held for a second
    costs as much as a correction of ``torque_frac`` of each joint's limit held for a
    second; the terminal state cost is ``terminal_s`` seconds of it, and a palm miss of
    ``palm_m`` costs one unit."""
    m, n = gp.model, gp.n
    ref = swing_reference(gp, z) if ref is None else ref
    N, a = ref.B.shape[0], ref.B.shape[2]
    lim = np.asarray(m.torque_limit, float)[np.asarray(m.actuated, bool)]
    Q = np.diag(np.concatenate([np.full(n, angle_rad ** -2), np.full(n, velocity_rad_s ** -2)]))
    R = np.diag((torque_frac * lim) ** -2.0)
    i_c = ref.i_catch
    Jp = np.asarray(jax.jacfwd(lambda x: palm(m, x[:n]))(jnp.asarray(ref.x[i_c])))  # (2, 2 n)
    w = palm_m ** -2.0
    K = np.zeros((N, a, 2 * n))
    G = np.zeros((N, a, 2))
    K[:i_c], G[:i_c] = riccati(ref.A[:i_c], ref.B[:i_c], Q, R, ref.h[:i_c],
                               terminal_s * Q + w * Jp.T @ Jp, -w * Jp.T)
    K[i_c:] = K[i_c - 1]
    return Tracking(K=K, G=G, ref=ref,
                    weights={"angle_rad": angle_rad, "velocity_rad_s": velocity_rad_s,
                             "correction_of_torque_limit": torque_frac,
                             "terminal_s": terminal_s, "palm_m": palm_m})


def open_loop_tracking(gp: GaitProblem, z, ref: Reference | None = None) -> Tracking:
    """Zero gains along ``ref`` (default :func:`reference_grid`): the gait open loop."""
    ref = reference_grid(gp, z) if ref is None else ref
    N, a = ref.t.size, int(np.sum(np.asarray(gp.model.actuated, bool)))
    return Tracking(K=np.zeros((N, a, 2 * gp.n)), G=np.zeros((N, a, 2)), weights={}, ref=ref)


class _Parts:
    """What a tracked swing is built of (:func:`tracked_swing_fn`, :func:`tracked_jacobian`):
    ``offset(k, x, e) -> (du (n,), share)`` the applied correction at step ``k`` (and its
    mask: 1 where the torque is not clipped), ``step`` the RK4 step, ``held(x)`` the bar
    the old hand holds in a swing from ``x`` (where its palm starts), ``locate(xk, duk, k,
    bar)`` the closest approach from sample ``k`` (a free step), ``finish(y, bar)`` the
    catch."""

    def __init__(self, gp: GaitProblem, z, tr: Tracking):
        m, n = gp.model, gp.n
        self.m, self.n = m, n
        dtype = self.dtype = m.mass.dtype
        points, q0, qd0, r, tc, cp, _ = _parts(gp, z)
        self.step = _step_fn(gp, cp)
        self.idx = jnp.asarray(np.flatnonzero(np.asarray(m.actuated, bool)))
        self.lim = jnp.asarray(np.asarray(m.torque_limit, float)[np.asarray(self.idx)], dtype)
        ref = tr.ref
        ref_u = jax.jit(jax.vmap(lambda t: open_loop(t, q0, qd0, cp)))(jnp.asarray(ref.t, dtype))
        self.ref_u = ref_u[:, self.idx]
        self.K, self.G = jnp.asarray(tr.K, dtype), jnp.asarray(tr.G, dtype)
        # open loop (a grid without states: zero gains) the state's error is not needed
        self.x_ref = (jnp.zeros((ref.t.size + 1, 2 * n), dtype) if ref.x is None
                      else jnp.asarray(ref.x, dtype))
        self.ts, self.hs, self.hd = (jnp.asarray(a) for a in (ref.t, ref.h, ref.hold))
        self.step_dir = jnp.asarray(gp.step, dtype)
        self.bar0 = jnp.asarray(ref.bar, dtype)

    def held(self, x):
        return palm(self.m, x[:self.n])

    def offset(self, k, x, e):
        n = self.n
        d = x - self.x_ref[k]
        d = d.at[:n].set(wrap_into(d[:n], -jnp.pi, jnp.pi))
        u = -self.K[k] @ d + self.G[k] @ e
        total = jnp.clip(self.ref_u[k] + u, -self.lim, self.lim)  # applied: inside limits
        du = total - self.ref_u[k]
        free = (jnp.abs(self.ref_u[k] + u) < self.lim).astype(self.dtype)
        return (jnp.zeros(n, self.dtype).at[self.idx].set(du),
                jnp.max(jnp.abs(du) / self.lim), free)

    def locate(self, xk, duk, k, bar, sub0=None):
        """The closest approach within two steps from sample ``k`` (a partial RK4 step of
        ``s`` in ``[0, 2 h_k]``, ``duk`` held): the root ``s*`` of ``g = (p - bar) . v``,
        by 6 Newton iterations from ``h_k`` (the next sample) on values alone (or
        ``sub0``, a root already found), then one more
        as a first-order correction of the state, ``y = y(s*) - g / g' * y'(s*)`` with
        ``g'``, ``y'`` held: its value is the root's and its derivative in ``xk``, ``duk``
        and ``bar`` the implicit function theorem's, ``dy = y_x - y' g_x / g'`` (so
        differentiating a located catch costs one step, not the loop); (distance m,
        state (2 n,), time s)."""
        m, n = self.m, self.n
        sg = jax.lax.stop_gradient

        def g(x, u, b, sub):  # a free step: no bar held (bar0 only fills the argument)
            y = self.step(x, u, self.ts[k], sub, self.hd[k], self.bar0)
            return (palm(m, y[:n]) - b) @ palm_velocity(m, y[:n], y[n:]), y

        const = (sg(xk), sg(duk), sg(bar))

        def newton(_, sub):
            val, slope = jax.jvp(lambda h: g(*const, h)[0], (sub,), (jnp.ones_like(sub),))
            return jnp.clip(sub - val / slope, 0.0, 2.0 * self.hs[k])

        if sub0 is None:
            sub0 = jax.lax.fori_loop(0, 6, newton, self.hs[k])
        _, (gs, ys) = jax.jvp(lambda h: g(*const, h), (sub0,), (jnp.ones_like(sub0),))
        gx, yx = g(xk, duk, bar, sub0)
        d = -gx / gs
        y = yx + d * ys
        return jnp.linalg.norm(palm(m, y[:n]) - bar), y, self.ts[k] + sub0 + d

    def finish(self, y, bar):
        anchor, q1, qd1, _, _ = catch_state(self.m, y[:self.n], y[self.n:])
        return jnp.concatenate([q1, qd1, anchor - bar])


def tracked_swing_fn(gp: GaitProblem, z, tr: Tracking):
    """A jitted ``swing(x, bar_shift) -> (x+, closest m, its time s, the largest applied
    correction's share of a torque limit, the sample the catch is located from)``: one
    tracked swing from ``x = (q0, qd0, o)`` to the next bar moved by ``bar_shift`` (2,) m
    (``x+`` meaningful when caught)."""
    P = _Parts(gp, z, tr)
    n = P.n

    @jax.jit
    def swing(x, shift):
        o = x[2 * n:]
        e = shift - o                                 # where the bar is vs the gait's
        bar = P.step_dir + e
        xs0 = x[:2 * n]
        held = P.held(xs0)

        def body(c, inp):
            k, tk, hk, dk = inp
            du, share, _ = P.offset(k, c, e)
            x1 = P.step(c, du, tk, hk, dk, held)
            return x1, (x1, du, share)

        ks = jnp.arange(P.ts.size)
        _, (xs, dus, shares) = jax.lax.scan(body, xs0, (ks, P.ts, P.hs, P.hd))
        X = jnp.concatenate([xs0[None], xs])
        d = jnp.linalg.norm(jax.vmap(lambda y: palm(P.m, y[:n]))(X) - bar, axis=1)
        free = jnp.arange(X.shape[0]) >= gp.n_hold
        j = jnp.argmin(jnp.where(free, d, jnp.inf))
        # the catch is located from the sample before the closest one, over up to two
        # steps: a gait's catch falls on a sample (T_c ends its grid), and one partial step
        # from one base keeps the map smooth there (switching base samples at the catch
        # would make its second derivative jump)
        k0 = jnp.clip(j - 1, gp.n_hold, P.ts.size - 1)
        dist, y, t_c = P.locate(X[k0], dus[k0], k0, bar)
        upto = ks < k0 + 1
        return P.finish(y, bar), dist, t_c, jnp.max(jnp.where(upto, shares, 0.0)), k0

    return swing


def tracked_jacobian(gp: GaitProblem, z, tr: Tracking, k0: int, t_catch: float
                     ) -> np.ndarray:
    """(2 n + 2, 2 n + 2) Jacobian of the tracked return map at the gait, by the chain rule
    along the swing instead of ``jax.jacfwd`` through it (whose tangents of the whole scan
    do not fit in memory for the 9-link): with the step maps ``A_k``, ``B_k``, ``C_k`` of
    the reference (:class:`Reference`; the gait's own swing is the reference), the
    correction's mask ``D_k`` (0 where the torque is clipped) and ``J_b`` the held bar's
    derivative in the start state (it is the start's rear palm),
    ``Phi_{k+1} = (A_k - B_k D_k K_k) Phi_k + C_k J_b``, ``Psi_{k+1} = (A_k - B_k D_k K_k)
    Psi_k + B_k D_k G_k`` carry the state's and the bar's (``e = -o``) tangents to the
    sample ``k0`` the catch is located from (``swing(...)[4]``, at ``t_catch`` s, its
    ``[2]``). There the located catch is differentiated by the implicit function theorem
    on the partial step's maps (``Reference.maps``) and ``jax.jacfwd`` of the catch."""
    P = _Parts(gp, z, tr)
    m, n = P.m, P.n
    ref = tr.ref
    zero_e = jnp.zeros(2, P.dtype)
    D = np.asarray(jax.jit(jax.vmap(lambda k, x: P.offset(k, x, zero_e)[2]))(
        jnp.arange(k0 + 1), P.x_ref[:k0 + 1]))       # (k0 + 1, a) the clip mask per step
    Jb = np.asarray(jax.jacfwd(P.held)(P.x_ref[0]))  # (2, 2 n)
    Phi, Psi = np.eye(2 * n), np.zeros((2 * n, 2))
    for k in range(k0):
        BD = ref.B[k] * D[k]
        Acl = ref.A[k] - BD @ tr.K[k]
        Phi, Psi = Acl @ Phi + ref.C[k] @ Jb, Acl @ Psi + BD @ tr.G[k]
    # the catch: a partial step of s* from sample k0, s* the root of g = (p - bar) . v
    sub = float(t_catch - ref.t[k0])
    Ap, Bp, _, Hp = ref.maps(k0, sub)                 # d y / d (x, u, h) of that step
    y = np.asarray(P.step(P.x_ref[k0], jnp.zeros(n, P.dtype), P.ts[k0],
                          jnp.asarray(sub, P.dtype), P.hd[k0], P.bar0))
    bar = np.asarray(P.step_dir)

    def g(yy, b):
        return (palm(m, yy[:n]) - b) @ palm_velocity(m, yy[:n], yy[n:])

    gy, gb = (np.asarray(v) for v in jax.jit(jax.grad(g, argnums=(0, 1)))(y, bar))
    slope = gy @ Hp                                   # dg/ds along the partial step
    Dy_x = Ap - np.outer(Hp, gy @ Ap) / slope
    Dy_u = Bp - np.outer(Hp, gy @ Bp) / slope
    Dy_b = -np.outer(Hp, gb) / slope
    Fy, Fb = (np.asarray(v) for v in jax.jit(jax.jacfwd(P.finish, argnums=(0, 1)))(y, bar))
    M = D[k0][:, None]                                # the correction at k0: -K dx + G e
    Jy_x = Dy_x - Dy_u @ (M * tr.K[k0])
    Jy_e = Dy_u @ (M * tr.G[k0]) + Dy_b               # the bar is step + e
    Jx, Je = Fy @ Jy_x, Fy @ Jy_e + Fb
    dX = np.concatenate([Phi, -Psi], axis=1)          # d x_k0 / d (q0, qd0, o)
    dE = np.concatenate([np.zeros((2, 2 * n)), -np.eye(2)], axis=1)  # e = -o
    return Jx @ dX + Je @ dE


def run_tracked(gp: GaitProblem, z, tr: Tracking, *, n_swings: int = 100,
                velocity_noise: float = 0.0, bar_error: float = 0.0, seed: int = 0,
                swing=None) -> dict:
    """:func:`._feedback.run_closed_loop` with the tracking controller: the same kicks and
    misplaced bars from the same seed, per swing the closest approach, caught, the largest
    correction's share of a torque limit; stops at the first miss."""
    swing = tracked_swing_fn(gp, z, tr) if swing is None else swing
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    x0 = np.concatenate([np.asarray(q0), np.asarray(qd0), np.zeros(2)])

    def one(x, shift):
        nxt, dist, T, share, _ = swing(jnp.asarray(x), jnp.asarray(shift))
        return nxt, {"closest_m": float(dist), "closest_time_s": float(T),
                     "correction_of_limit": float(share)}

    return disturbed_run(gp, x0, one, n_swings=n_swings, velocity_noise=velocity_noise,
                         bar_error=bar_error, seed=seed)


def tracked_multipliers(gp: GaitProblem, z, tr: Tracking, swing) -> np.ndarray:
    """Eigenvalues of the tracked return map's Jacobian at the gait
    (:func:`tracked_jacobian`), by modulus, largest first."""
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    xs = jnp.concatenate([q0, qd0, jnp.zeros(2, q0.dtype)])
    out = swing(xs, jnp.zeros(2, xs.dtype))
    lam = np.linalg.eigvals(tracked_jacobian(gp, z, tr, int(out[4]), float(out[2])))
    return lam[np.argsort(-np.abs(lam))]


def open_loop_gait(gp: GaitProblem, z, *, n_swings: int = 20, ref: Reference | None = None
                   ) -> tuple[np.ndarray, list[dict]]:
    """The gait played open loop (zero gains, :func:`open_loop_tracking`): the multipliers
    of its return map (by modulus, largest first: the eigenvalues of ``jax.jacfwd`` through
    the swing at the gait's start, its located catch included) and its run swing after
    swing from its own start, per swing the closest approach (m), its time (s), the catch
    offset (m) and the state's distance from the gait's start, until a swing misses the
    grasp radius. One compiled program serves both: the swing's value is the Jacobian's
    auxiliary output (forward mode through the scan: 2 n + 2 tangents, none of the scan
    stored)."""
    tr = open_loop_tracking(gp, z, ref)
    swing = tracked_swing_fn(gp, z, tr)
    n = gp.n
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    x0 = np.concatenate([np.asarray(q0), np.asarray(qd0)])
    x = jnp.concatenate([jnp.asarray(x0), jnp.zeros(2, x0.dtype)])
    zero = jnp.zeros(2, x.dtype)

    def value_and_map(y):
        out = swing(y, zero)
        return out[0], out

    jac = jax.jit(jax.jacfwd(value_and_map, has_aux=True))
    lam = None
    rows = []
    for k in range(1, max(n_swings, 1) + 1):
        Jk, (nxt, dist, T, _, _) = jac(x)
        if lam is None:                   # at the gait's start: its return map's Jacobian
            lam = np.linalg.eigvals(np.asarray(Jk))
            lam = lam[np.argsort(-np.abs(lam))]
            if n_swings == 0:
                break
        rec = {"swing": k, "closest_m": float(dist), "closest_time_s": float(T),
               "caught": bool(dist < gp.grasp_radius)}
        if rec["caught"]:
            nxt = np.asarray(nxt)
            rec["offset_m"] = float(np.linalg.norm(nxt[2 * n:]))
            dev = nxt[:2 * n] - x0
            dev[:n] = np.asarray(wrap_into(jnp.asarray(dev[:n]), -np.pi, np.pi))
            rec["state_error"] = float(np.linalg.norm(dev))
            x = jnp.asarray(nxt)
        rows.append(rec)
        if not rec["caught"]:
            break
    return lam, rows


def hold_tracked(gp: GaitProblem, z, *, n_swings: int = 100, velocity_noise: float = 0.1,
                 bar_error: float = 0.02, seed: int = 0,
                 basin_hi: tuple[float, float] = (1.0, 0.04),
                 basin_iters: int = BASIN_HALVINGS, basin_doublings: int = BASIN_BOUNDS,
                 ref: Reference | None = None, progress=None) -> dict:
    """Design the tracking controller (:func:`design_tracking`) and measure it as
    ``_feedback.hold_gait`` measures the swing-to-swing one: closed-loop multipliers,
    ``n_swings`` disturbed and undisturbed swings, and the basin of each disturbance
    (``_feedback.bisect_basin`` from ``basin_hi`` = (rad/s, m), ``basin_doublings`` bounds
    tried, ``basin_iters`` halvings); ``ref`` the gait's :class:`Reference` if made already.
    JSON-ready (``gait.json``'s ``"closed_loop"["tracking"]``)."""
    from .._progress import meter

    progress = meter(progress)
    progress.phase("gait tracking: the swing's step maps linearised (jacfwd), Riccati "
                   "recursion")
    tr = design_tracking(gp, z, ref=ref)
    swing = tracked_swing_fn(gp, z, tr)
    lam = tracked_multipliers(gp, z, tr, swing)
    progress.phase(f"gait tracking: {n_swings} swings, disturbed and not")

    def run(**kw):
        return run_tracked(gp, z, tr, n_swings=n_swings, seed=seed, swing=swing, **kw)

    disturbed = run(velocity_noise=velocity_noise, bar_error=bar_error)
    nominal = run()
    progress.phase("gait tracking: the basin of each disturbance (bisection)")
    found = {kind: bisect_basin(lambda v, kind=kind: run(**{kind: v})["held"], hi,
                                iters=basin_iters, expand=basin_doublings)
             for kind, hi in zip(("velocity_noise", "bar_error"), basin_hi, strict=True)}
    strip = lambda r: {k: v for k, v in r.items() if k != "swings"}  # noqa: E731
    return {
        "controller": "time-varying LQR along the swing, every RK4 step: tau_k = "
                      "clip(P*(t_k) - K_k (x_k - x*_k) + G_k e)",
        "weights": tr.weights, "steps": int(tr.K.shape[0]), "catch_step": tr.i_catch,
        "gain_max": float(np.abs(tr.K).max()),
        "closed_loop_abs": np.abs(lam).tolist(),
        "closed_loop": [[float(x.real), float(x.imag)] for x in lam],
        "n_swings": n_swings, "seed": seed,
        "disturbed": strip(disturbed), "disturbed_swings": disturbed["swings"],
        "undisturbed": strip(nominal),
        "basin": {"velocity_noise_rad_s": found["velocity_noise"][0],
                  "bar_error_m": found["bar_error"][0],
                  "searched_up_to": [found["velocity_noise"][1], found["bar_error"][1]],
                  "halvings": basin_iters, "n_swings": n_swings, "seed": seed},
    }
