"""A periodic gait: one swing whose catch hands over the state it started from.

On a regular ladder (bars ``b_k = b_0 + k s``) a gait is a swing that repeats itself bar
after bar. Its unknowns ``z``: the control points ``P`` (J, n) N m played open loop over
``[0, T_c]``, the start state ``(q0, qd0)`` (the state just after a catch, hanging from
``b_k`` with the old hand on ``b_{k-1}``), the release time ``r`` (s; the old hand holds its
bar with the holding-bar force of eqs 4.8-4.9 until then) and the catch time ``T_c`` (s).
One swing is two fixed-step RK4 runs, ``[0, r]`` holding and ``[r, T_c]`` free, with
``n_1`` and ``n_2`` steps of ``r / n_1`` and ``(T_c - r) / n_2`` s, so the state at the
catch is a smooth function of ``r`` and ``T_c`` too. Its residual

    R(z) = [ palm(T_c) - b_{k+1}         (m: the catch is at the bar)
             wrap(q+ - q0), qd+ - qd0    (rad, rad/s: the caught state is the start) ]

with ``(q+, qd+)`` the state :func:`~jaxbrach.ladder.catch_state` hands over (the catch
at the palm, re-rooted and mirrored), is driven to zero by Levenberg-Marquardt
(``optimistix.LevenbergMarquardt``, Jacobians by forward-mode autodiff).

Stability. Played open loop, the gait's swing map is the *return map* ``x -> x+`` of the
state ``x = (q0, qd0, o)`` with ``o`` the offset of the pivot from its bar (m): the palm
catches the bar at its closest approach to the bar (the root of ``(p - b) . p' = 0`` near
``T_c``, found by Newton's method, differentiable), ``o+`` is where it caught it. Its
Jacobian at the gait (``jax.jacfwd``) has eigenvalues ``lambda``: all ``|lambda| < 1``
means small errors die out swing by swing without feedback. :func:`run_open_loop` plays
the gait over many swings from the found state, catching at the closest approach when it
is inside the grasp radius, and reports where it falls off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ..control._points import ControlPoints, open_loop
from ..dynamics._dynamics import energy
from ..dynamics._forces import HoldingBar
from ..dynamics._kinematics import palm, palm_velocity
from ..model._model import Model
from ..sim._integrate import _simulate
from ._reroot import catch_state, wrap_into


@dataclass(frozen=True, eq=False)
class GaitProblem:
    """A regular ladder's swing, its discretisation and the scaling of the residual."""

    model: Model              # anchor at the origin (the bar the swing hangs from)
    step: np.ndarray          # (2,) m, s = b_{k+1} - b_k
    joints: tuple[int, ...]   # actuated joints, one row of points each
    n_points: int
    n_hold: int               # RK4 steps of the holding part [0, r]
    n_free: int               # RK4 steps of [r, T_c]
    hold_kp: tuple[float, float]
    hold_kd: tuple[float, float]
    grasp_radius: float       # m
    velocity_scale: float = 0.1   # residual weight of rad/s against rad and m

    @property
    def n(self) -> int:
        return self.model.n

    def pack(self, points, q0, qd0, release, t_catch) -> jnp.ndarray:
        return jnp.concatenate([jnp.ravel(jnp.asarray(points)), jnp.asarray(q0),
                                jnp.asarray(qd0), jnp.asarray([release, t_catch])])

    def unpack(self, z):
        J, n = len(self.joints), self.n_points
        k = J * n
        return (z[:k].reshape(J, n), z[k:k + self.n], z[k + self.n:k + 2 * self.n],
                z[k + 2 * self.n], z[k + 2 * self.n + 1])


def _cp(gp: GaitProblem, points, t_catch) -> ControlPoints:
    dtype = gp.model.mass.dtype
    return ControlPoints(points=jnp.asarray(points, dtype), t0=jnp.asarray(0.0, dtype),
                         t1=jnp.asarray(t_catch, dtype), joints=gp.joints,
                         model_name=gp.model.name)


def swing_to(gp: GaitProblem, points, q0, qd0, release, t_catch, t_end, *, target_offset=None):
    """(q, qd) at ``t_end`` (s) of the swing from ``(q0, qd0)``: the control points live on
    ``[0, t_catch]``, the old hand holds its bar (where its palm starts) until ``release``."""
    m = gp.model
    dtype = m.mass.dtype
    cp = _cp(gp, points, t_catch)
    hold = HoldingBar(bar=palm(m, q0), kp=jnp.asarray(gp.hold_kp, dtype),
                      kd=jnp.asarray(gp.hold_kd, dtype), release=jnp.asarray(1e9, dtype))
    a = _simulate(m, q0, qd0, release / gp.n_hold, cp, hold, jnp.asarray(0.0, dtype),
                  n_steps=gp.n_hold, controller=open_loop)
    b = _simulate(m, a.q[-1], a.qd[-1], (t_end - release) / gp.n_free, cp, None, release,
                  n_steps=gp.n_free, controller=open_loop)
    return b.q[-1], b.qd[-1], a, b


def residual(z, gp: GaitProblem):
    """(2 + 2 n,) the scaled periodicity residual (module docstring)."""
    points, q0, qd0, r, tc = gp.unpack(z)
    m = gp.model
    qT, qdT, _, _ = swing_to(gp, points, q0, qd0, r, tc, tc)
    d = palm(m, qT) - jnp.asarray(gp.step, qT.dtype)
    _, q1, qd1, _, _ = catch_state(m, qT, qdT)
    dq = wrap_into(q1 - q0, -jnp.pi, jnp.pi)
    return jnp.concatenate([d, dq, gp.velocity_scale * (qd1 - qd0)])


def state_residual(z, gp: GaitProblem) -> dict:
    """Unscaled pieces of the residual: catch miss (m), angle (rad), velocity (rad/s)."""
    R = np.asarray(residual(z, gp))
    n = gp.n
    return {"catch_miss_m": float(np.linalg.norm(R[:2])),
            "angles_rad": float(np.linalg.norm(R[2:2 + n])),
            "velocities_rad_s": float(np.linalg.norm(R[2 + n:]) / gp.velocity_scale),
            "state_norm": float(np.linalg.norm(np.concatenate(
                [R[2:2 + n], R[2 + n:] / gp.velocity_scale])))}


# ------------------------------------------------------------ the return map

def _closest_time(gp, points, q0, qd0, r, tc, bar, iters: int = 4):
    """Newton on ``g(T) = (p(T) - bar) . p'(T)`` from ``tc``: the closest approach."""
    m = gp.model

    def g(T):
        q, qd, _, _ = swing_to(gp, points, q0, qd0, r, tc, T)
        return (palm(m, q) - bar) @ palm_velocity(m, q, qd)

    T = tc
    for _ in range(iters):
        val, slope = jax.jvp(g, (T,), (jnp.ones_like(T),))
        T = T - val / slope
    return T


def return_map(x, points, r, tc, gp: GaitProblem):
    """``x = (q0, qd0, o)`` -> the next swing's ``x+`` playing the gait open loop."""
    n = gp.n
    q0, qd0, o = x[:n], x[n:2 * n], x[2 * n:]
    m = gp.model
    bar = jnp.asarray(gp.step, x.dtype) - o      # the next bar from this pivot
    T = _closest_time(gp, points, q0, qd0, r, tc, bar)
    qT, qdT, _, _ = swing_to(gp, points, q0, qd0, r, tc, T)
    anchor, q1, qd1, _, _ = catch_state(m, qT, qdT)
    return jnp.concatenate([q1, qd1, anchor - bar])


def multipliers(gp: GaitProblem, z) -> np.ndarray:
    """Eigenvalues of the return map's Jacobian at the gait, by modulus (largest first)."""
    points, q0, qd0, r, tc = gp.unpack(z)
    x = jnp.concatenate([q0, qd0, jnp.zeros(2, q0.dtype)])
    J = jax.jacfwd(return_map)(x, points, r, tc, gp)
    lam = np.linalg.eigvals(np.asarray(J))
    return lam[np.argsort(-np.abs(lam))]


def run_open_loop(gp: GaitProblem, z, n_swings: int = 20) -> list[dict]:
    """Play the gait open loop swing after swing from its own start (module docstring):
    per swing the closest approach (m), its time (s), the catch offset and the state's
    distance from the gait's start, until a swing misses the grasp radius."""
    points, q0, qd0, r, tc = gp.unpack(z)
    x0 = np.concatenate([np.asarray(q0), np.asarray(qd0), np.zeros(2)])
    step = jax.jit(lambda x: _swing_report(x, points, r, tc, gp))
    x = jnp.asarray(x0)
    out = []
    for k in range(1, n_swings + 1):
        nxt, T, dist = step(x)
        rec = {"swing": k, "closest_m": float(dist), "closest_time_s": float(T),
               "caught": bool(dist < gp.grasp_radius)}
        if rec["caught"]:
            nxt = np.asarray(nxt)
            rec["offset_m"] = float(np.linalg.norm(nxt[2 * gp.n:]))
            dev = nxt[:2 * gp.n] - x0[:2 * gp.n]
            dev[:gp.n] = np.asarray(wrap_into(jnp.asarray(dev[:gp.n]), -np.pi, np.pi))
            rec["state_error"] = float(np.linalg.norm(dev))
            x = jnp.asarray(nxt)
        out.append(rec)
        if not rec["caught"]:
            break
    return out


def _swing_report(x, points, r, tc, gp):
    n = gp.n
    q0, qd0, o = x[:n], x[n:2 * n], x[2 * n:]
    bar = jnp.asarray(gp.step, x.dtype) - o
    T = _closest_time(gp, points, q0, qd0, r, tc, bar)
    qT, _, _, _ = swing_to(gp, points, q0, qd0, r, tc, T)
    dist = jnp.linalg.norm(palm(gp.model, qT) - bar)
    return return_map(x, points, r, tc, gp), T, dist


# ------------------------------------------------------------ solve

@dataclass
class GaitResult:
    z: np.ndarray
    problem: GaitProblem
    residual_start: dict
    residual: dict
    steps: int
    wall_time_s: float
    multipliers: np.ndarray
    open_loop: list[dict]
    history: list[float]

    @property
    def stable(self) -> bool:
        return bool(np.all(np.abs(self.multipliers) < 1.0))

    def unpacked(self):
        return self.problem.unpack(jnp.asarray(self.z))


def solve_gait(gp: GaitProblem, z0, *, max_steps: int = 200, rtol: float = 1e-12,
               atol: float = 1e-12, progress=None, chunk: int = 10) -> tuple[np.ndarray, int,
                                                                             list[float]]:
    """Levenberg-Marquardt on :func:`residual` from ``z0``; ``(z, steps, history of |R|)``.

    Runs in chunks of ``chunk`` steps (one compiled solve, warm-started) so progress can be
    shown; stops when ``|R|`` stops falling or ``max_steps`` is spent."""
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    fn = jax.jit(lambda z: residual(z, gp))

    @jax.jit
    def run(z):
        sol = optx.least_squares(lambda y, _: residual(y, gp), solver, z, max_steps=chunk,
                                 throw=False)
        return sol.value, sol.stats["num_steps"]

    z = jnp.asarray(z0)
    hist = [float(jnp.linalg.norm(fn(z)))]
    steps = 0
    while steps < max_steps:
        z1, k = run(z)
        steps += int(k)
        r1 = float(jnp.linalg.norm(fn(z1)))
        if np.isfinite(r1) and r1 <= hist[-1]:
            z = z1
        hist.append(min(r1, hist[-1]) if np.isfinite(r1) else hist[-1])
        if progress is not None:
            progress(f"gait: Levenberg-Marquardt step {steps}: |R| = {hist[-1]:.3e}")
        if hist[-1] < 1e-13 or hist[-1] > 0.999 * hist[-2] or int(k) < chunk:
            break
    return np.asarray(z), steps, hist


def gait_from_swing(cfg, res, *, n_points: int | None = None, dt: float | None = None):
    """A :class:`GaitProblem` and starting guess ``z0`` from a caught swing ``res`` of a
    traverse of ``cfg`` (a regular ladder): its start state, release and (tailored) applied
    torque fitted onto control points over ``[0, T_c]``, ``T_c`` its closest approach."""
    from ..control._points import fit_control_points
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
    cp = fit_control_points(t, np.asarray(traj.tau)[:, list(joints)], n_points, (0.0, tc),
                            joints, model.name)
    m0 = model.replace(anchor=jnp.zeros(2, model.mass.dtype))
    n_hold = max(1, int(round(plan.release / dt)))
    gp = GaitProblem(model=m0, step=step, joints=joints, n_points=n_points, n_hold=n_hold,
                     n_free=max(1, int(round((tc - plan.release) / dt))),
                     hold_kp=plan.hold_kp, hold_kd=plan.hold_kd,
                     grasp_radius=float(scene.grasp_radius))
    z0 = gp.pack(cp.points, res.q0, res.qd0, plan.release, tc)
    return gp, z0


def find_gait(cfg, res, *, max_steps: int = 200, n_swings: int = 20, progress=None,
              n_points: int | None = None) -> GaitResult:
    """Find a periodic gait near the caught swing ``res`` (:func:`gait_from_swing`), its
    multipliers and its open-loop run."""
    t0 = time.perf_counter()
    gp, z0 = gait_from_swing(cfg, res, n_points=n_points)
    r0 = state_residual(z0, gp)
    z, steps, hist = solve_gait(gp, z0, max_steps=max_steps, progress=progress)
    r1 = state_residual(jnp.asarray(z), gp)
    if progress is not None:
        progress("gait: multipliers of the return map (jacfwd)")
    lam = multipliers(gp, jnp.asarray(z))
    if progress is not None:
        progress(f"gait: open loop over {n_swings} swings")
    ol = run_open_loop(gp, jnp.asarray(z), n_swings)
    return GaitResult(z=np.asarray(z), problem=gp, residual_start=r0, residual=r1,
                      steps=steps, wall_time_s=time.perf_counter() - t0, multipliers=lam,
                      open_loop=ol, history=hist)


def gait_energy(gp: GaitProblem, z) -> dict:
    """Kinetic energy at the start, before and after the catch (J) of the gait's swing."""
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    m = gp.model
    qT, qdT, _, _ = swing_to(gp, points, q0, qd0, r, tc, tc)
    _, q1, qd1, _, _ = catch_state(m, qT, qdT)
    return {"kinetic_start_J": float(energy(m, q0, qd0)[0]),
            "kinetic_before_catch_J": float(energy(m, qT, qdT)[0]),
            "kinetic_after_catch_J": float(energy(m.replace(anchor=palm(m, qT)), q1, qd1)[0])}


__all__ = ["GaitProblem", "GaitResult", "find_gait", "gait_from_swing", "multipliers",
           "residual", "return_map", "run_open_loop", "solve_gait", "state_residual"]
