"""Feedback that holds a periodic gait (beyond the thesis, whose swings are open loop).

A gait found by :mod:`._gait` is a fixed point ``x*`` of the open-loop return map
``F(x, P)``: ``x = (q0, qd0, o)`` the state just after a catch and the pivot's offset from
its bar, ``P`` (J, n) N m the swing's control points. Played open loop it is unstable when
a multiplier of ``A = dF/dx`` lies outside the unit circle: an error grows swing by swing.

The controller here corrects the *next swing's* control points from the state the last
catch left, once per swing (a discrete, swing-to-swing controller)::

    P_k = P* - K (x_k - x*) - K_b e_k      (angles wrapped; clipped at the torque limits)

with ``K`` the discrete LQR gain of the linearised return map ``x+ - x* = A dx + B dP +
E e`` (``A``, ``B``, ``E`` by ``jax.jacfwd`` of the return map at the gait, not finite
differences), from the Riccati equation solved by iteration (:func:`dlqr`), and ``e`` the
next bar's displacement from where the gait expects it (the animal sees the bar it swings
to): ``K_b = (R + B'SB)^-1 B'S E`` is the same cost's optimal answer to a disturbance
known one swing ahead. The closed-loop multipliers are the eigenvalues of ``A - B K``. A
mode of ``A`` that ``B`` cannot reach keeps its multiplier whatever the gain;
:func:`linearise` reports how far each mode is within ``B``'s reach.

:func:`run_closed_loop` plays the controlled gait swing after swing with the next bar
misplaced and the joint velocities disturbed after every catch, catching at the palm's
closest approach to the (misplaced) bar when it is within the grasp radius, and reports
where it falls. :func:`basin` measures by bisection the largest disturbance of each kind
the controller still holds over a number of swings.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics import palm
from ._gait import GaitProblem, _closest_time, swing_to
from ._reroot import catch_state, wrap_into


def _swing(x, points, bar_shift, r, tc, gp: GaitProblem):
    """One swing from ``x`` with control points ``points`` to the next bar moved by
    ``bar_shift`` (2,) m: ``(x+, closest approach m, its time s)``; ``x+`` is only
    meaningful when the closest approach is within the grasp radius."""
    n = gp.n
    q0, qd0, o = x[:n], x[n:2 * n], x[2 * n:]
    bar = jnp.asarray(gp.step, x.dtype) + bar_shift - o      # the next bar from this pivot
    T = _closest_time(gp, points, q0, qd0, r, tc, bar)
    qT, qdT = swing_to(gp, points, q0, qd0, r, tc, T)
    anchor, q1, qd1, _, _ = catch_state(gp.model, qT, qdT)
    dist = jnp.linalg.norm(palm(gp.model, qT) - bar)
    return jnp.concatenate([q1, qd1, anchor - bar]), dist, T


def _deviation(gp: GaitProblem, x, xs):
    n = gp.n
    d = x - xs
    return d.at[:n].set(wrap_into(d[:n], -jnp.pi, jnp.pi))


# compiled once per gait problem (hashed by identity) and reused by every closed-loop run
# of it: basin's bisection plays the gait dozens of times
_swing_jit = jax.jit(_swing, static_argnums=5)
_deviation_jit = jax.jit(_deviation, static_argnums=0)


@dataclass
class Linearisation:
    """The return map linearised at the gait: ``A`` (m, m), ``B`` (m, J n), ``E`` (m, 2)
    (the next bar's displacement) with ``m = 2 n + 2``; the open-loop multipliers and, per
    mode of ``A``, how much of it ``B`` reaches (``reach``: ``|w^H B| / |B|`` for the mode's
    left eigenvector ``w``, 0 = unreachable)."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    x_star: np.ndarray
    multipliers: np.ndarray
    reach: np.ndarray


def linearise(gp: GaitProblem, z) -> Linearisation:
    """``A = dF/dx`` and ``B = dF/dP`` of the return map at the gait ``z`` (``jax.jacfwd``)."""
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    xs = jnp.concatenate([q0, qd0, jnp.zeros(2, q0.dtype)])
    zero = jnp.zeros(2, q0.dtype)

    def fx(x):
        return _swing(x, points, zero, r, tc, gp)[0]

    def fp(p):
        return _swing(xs, p.reshape(points.shape), zero, r, tc, gp)[0]

    def fe(e):
        return _swing(xs, points, e, r, tc, gp)[0]

    A = np.asarray(jax.jacfwd(fx)(xs))
    B = np.asarray(jax.jacfwd(fp)(jnp.ravel(points)))
    E = np.asarray(jax.jacfwd(fe)(zero))
    lam, W = np.linalg.eig(A.T)               # left eigenvectors of A
    order = np.argsort(-np.abs(lam))
    lam, W = lam[order], W[:, order]
    scale = np.linalg.norm(B) or 1.0
    reach = np.array([np.linalg.norm(W[:, i].conj() @ B) / np.linalg.norm(W[:, i]) / scale
                      for i in range(len(lam))])
    return Linearisation(A=A, B=B, E=E, x_star=np.asarray(xs), multipliers=lam, reach=reach)


def dlqr(A, B, Q, R, *, tol: float = 1e-12, max_iter: int = 100_000):
    """The discrete LQR gain ``K`` (minimising sum x'Qx + u'Ru under x+ = A x + B u) and the
    Riccati solution ``S``, by iterating ``S = Q + A'S A - A'S B (R + B'S B)^-1 B'S A`` from
    ``S = Q`` until it stops changing (relative ``tol``)."""
    A, B, Q, R = (np.asarray(a, float) for a in (A, B, Q, R))
    S = Q.copy()
    for _ in range(max_iter):
        G = R + B.T @ S @ B
        K = np.linalg.solve(G, B.T @ S @ A)
        S1 = Q + A.T @ S @ (A - B @ K)
        S1 = 0.5 * (S1 + S1.T)
        if not np.all(np.isfinite(S1)) or np.max(np.abs(S1)) > 1e150:
            raise RuntimeError("dlqr: the Riccati iteration did not settle (it grows without "
                               "bound: a mode outside the unit circle the input cannot reach)")
        if np.max(np.abs(S1 - S)) <= tol * max(1.0, np.max(np.abs(S1))):
            S = S1
            break
        S = S1
    else:
        raise RuntimeError(f"dlqr: the Riccati iteration did not settle in {max_iter} steps")
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    return K, S


@dataclass
class Feedback:
    """A swing-to-swing controller around a gait: the gains ``K`` (J n, m) on the state and
    ``K_bar`` (J n, 2) on the next bar's displacement, the weights and the closed-loop
    multipliers (eigenvalues of ``A - B K``, largest first)."""

    K: np.ndarray
    K_bar: np.ndarray
    lin: Linearisation
    closed_loop: np.ndarray
    q_weights: np.ndarray
    r_weight: float


def design_feedback(gp: GaitProblem, z, *, angle_rad: float = 0.01,
                    velocity_rad_s: float = 0.1, offset_m: float = 0.002,
                    torque_frac: float = 0.2) -> Feedback:
    """The LQR gain of :func:`dlqr` on :func:`linearise`'s map, with Bryson's weights: an
    error of ``angle_rad``, ``velocity_rad_s``, ``offset_m`` and a correction of
    ``torque_frac`` of each joint's torque limit all cost alike."""
    lin = linearise(gp, z)
    n = gp.n
    q = np.concatenate([np.full(n, angle_rad), np.full(n, velocity_rad_s), np.full(2, offset_m)])
    lim = np.repeat([float(gp.model.torque_limit[j]) for j in gp.joints], gp.n_points)
    Q = np.diag(1.0 / q ** 2)
    R = np.diag(1.0 / (torque_frac * lim) ** 2)
    K, S = dlqr(lin.A, lin.B, Q, R)
    K_bar = np.linalg.solve(R + lin.B.T @ S @ lin.B, lin.B.T @ S @ lin.E)
    cl = np.linalg.eigvals(lin.A - lin.B @ K)
    return Feedback(K=K, K_bar=K_bar, lin=lin, closed_loop=cl[np.argsort(-np.abs(cl))],
                    q_weights=q, r_weight=torque_frac)


def run_closed_loop(gp: GaitProblem, z, fb: Feedback | None, *, n_swings: int = 100,
                    velocity_noise: float = 0.0, bar_error: float = 0.0, seed: int = 0
                    ) -> dict:
    """Play the gait ``n_swings`` times with (``fb``) or without (None) the feedback: after
    every catch each joint velocity gets a N(0, ``velocity_noise``^2) rad/s kick and every
    bar is misplaced by a uniform offset in ``[-bar_error, bar_error]`` m in x and y. Per
    swing: the closest approach (m), caught, the correction's largest share of a torque
    limit; the run stops at the first miss. Torques are clipped at the limits."""
    points, q0, qd0, r, tc = gp.unpack(jnp.asarray(z))
    P = np.asarray(points)
    shape = P.shape
    lim = np.asarray([float(gp.model.torque_limit[j]) for j in gp.joints])[:, None]
    xs = np.concatenate([np.asarray(q0), np.asarray(qd0), np.zeros(2)])
    xs_j = jnp.asarray(xs)

    def one(x, shift):
        dx = np.asarray(_deviation_jit(gp, jnp.asarray(x), xs_j))
        corr = (np.zeros(shape) if fb is None else
                -(fb.K @ dx + fb.K_bar @ shift).reshape(shape))
        p = np.clip(P + corr, -lim, lim)
        nxt, dist, T = _swing_jit(jnp.asarray(x), jnp.asarray(p), jnp.asarray(shift), r, tc,
                                  gp)
        return nxt, {"closest_m": float(dist), "closest_time_s": float(T),
                     "state_error": float(np.linalg.norm(dx[:2 * gp.n])),
                     "correction_of_limit": float(np.max(np.abs(p - P) / lim)),
                     "clipped": bool(np.any(np.abs(P + corr) > lim))}

    out = disturbed_run(gp, xs, one, n_swings=n_swings, velocity_noise=velocity_noise,
                        bar_error=bar_error, seed=seed)
    return {**out, "clipped_swings": sum(s["clipped"] for s in out["swings"])}


def disturbed_run(gp: GaitProblem, x0, one, *, n_swings: int, velocity_noise: float,
                  bar_error: float, seed: int) -> dict:
    """Swings ``x -> one(x, shift) = (x+, row)`` from ``x0`` until one misses (``row``'s
    ``closest_m`` beyond the grasp radius): before every swing the next bar is moved by a
    uniform ``shift`` in ``[-bar_error, bar_error]`` m (x and y), after every catch each
    joint velocity gets a N(0, ``velocity_noise``^2) rad/s kick, from one seeded
    generator. The rows, whether all ``n_swings`` were caught, and the largest
    ``correction_of_limit``."""
    rng = np.random.default_rng(seed)
    n = gp.n
    x = np.array(x0, float)
    rows = []
    for k in range(1, n_swings + 1):
        shift = rng.uniform(-bar_error, bar_error, 2) if bar_error else np.zeros(2)
        nxt, row = one(x, shift)
        caught = bool(row["closest_m"] < gp.grasp_radius)
        rows.append({"swing": k, **row, "caught": caught})
        if not caught:
            break
        x = np.array(nxt)  # a writable copy
        if velocity_noise:
            x[n:2 * n] += rng.normal(0.0, velocity_noise, n)
    held = len(rows) == n_swings and rows[-1]["caught"]
    return {"swings": rows, "held": held, "caught": sum(s["caught"] for s in rows),
            "velocity_noise_rad_s": velocity_noise, "bar_error_m": bar_error, "seed": seed,
            "largest_correction_of_limit": max((s["correction_of_limit"] for s in rows),
                                               default=0.0)}


#: halvings and bounds tried of every basin search (:func:`bisect_basin`)
BASIN_HALVINGS, BASIN_BOUNDS = 6, 4


def bisect_basin(holds, hi: float, *, iters: int = BASIN_HALVINGS, expand: int = BASIN_BOUNDS
                 ) -> tuple[float, float]:
    """The largest disturbance ``v >= 0`` with ``holds(v)``: ``hi`` doubled while it still
    holds (up to ``expand`` bounds tried), then ``iters`` halvings between the last held
    and the first lost. ``(reach, searched_up_to)``: the last held and the first lost (both
    the last held if every bound tried held)."""
    lo, up = 0.0, hi
    for _ in range(expand):
        if not holds(up):
            break
        lo, up = up, 2.0 * up
    else:
        return lo, lo
    first_lost = up
    for _ in range(iters):
        mid = 0.5 * (lo + up)
        lo, up = (mid, up) if holds(mid) else (lo, mid)
    return lo, first_lost


def basin(gp: GaitProblem, z, fb: Feedback | None, kind: str, *, n_swings: int = 100,
          hi: float, iters: int = BASIN_HALVINGS, expand: int = BASIN_BOUNDS,
          seed: int = 0) -> tuple[float, float]:
    """The largest disturbance of ``kind`` ("velocity_noise" rad/s or "bar_error" m) that
    the swing-to-swing controller still holds over ``n_swings`` swings (same seed), by
    :func:`bisect_basin` from ``hi``: ``(reach, searched_up_to)``."""
    if kind not in ("velocity_noise", "bar_error"):
        raise ValueError(f"kind: expected 'velocity_noise' or 'bar_error', got {kind!r}")

    def holds(v):
        return run_closed_loop(gp, z, fb, n_swings=n_swings, seed=seed, **{kind: v})["held"]

    return bisect_basin(holds, hi, iters=iters, expand=expand)


def _complex(lam) -> list[list[float]]:
    return [[float(x.real), float(x.imag)] for x in lam]


def hold_gait(gp: GaitProblem, z, *, n_swings: int = 100, velocity_noise: float = 0.1,
              bar_error: float = 0.02, seed: int = 0, basin_hi: tuple[float, float] = (
                  1.0, 0.04), tracking: bool = True, ref=None, progress=None) -> dict:
    """Design the feedback (:func:`design_feedback`) and measure it: the closed-loop
    multipliers, ``n_swings`` swings with the given disturbances with and without it, and
    the basin of each disturbance (:func:`basin`, up to ``basin_hi`` = (rad/s, m)); with
    ``tracking``, the same for the time-varying LQR along the swing
    (``_tracking.hold_tracked``, under ``"tracking"``; ``ref`` the gait's
    ``_tracking.Reference`` if made already). A JSON-ready record
    (``gait.json``'s ``"closed_loop"``)."""
    from .._progress import meter

    progress = meter(progress)
    progress.phase("gait feedback: the return map's Jacobians (jacfwd) and the LQR gain")
    fb = design_feedback(gp, z)
    lin = fb.lin
    progress.phase(f"gait feedback: {n_swings} swings, closed and open loop, disturbed")
    closed = run_closed_loop(gp, z, fb, n_swings=n_swings, velocity_noise=velocity_noise,
                             bar_error=bar_error, seed=seed)
    opened = run_closed_loop(gp, z, None, n_swings=n_swings, velocity_noise=velocity_noise,
                             bar_error=bar_error, seed=seed)
    nominal = run_closed_loop(gp, z, fb, n_swings=n_swings, seed=seed)
    progress.phase("gait feedback: the basin of each disturbance (bisection)")
    found = {kind: basin(gp, z, fb, kind, n_swings=n_swings, hi=hi, seed=seed)
             for kind, hi in zip(("velocity_noise", "bar_error"), basin_hi, strict=True)}
    tracked = None
    if tracking:
        from ._tracking import hold_tracked

        tracked = hold_tracked(gp, z, n_swings=n_swings, velocity_noise=velocity_noise,
                               bar_error=bar_error, seed=seed, basin_hi=basin_hi,
                               ref=ref, progress=progress)
    return {
        **({"tracking": tracked} if tracked is not None else {}),
        "controller": "discrete LQR on the return map, once per swing: "
                      "P_k = P* - K (x_k - x*) - K_b e_k",
        "weights": {"angle_rad": float(fb.q_weights[0]),
                    "velocity_rad_s": float(fb.q_weights[gp.n]),
                    "offset_m": float(fb.q_weights[-1]),
                    "correction_of_torque_limit": fb.r_weight},
        "open_loop_abs": np.abs(lin.multipliers).tolist(),
        "open_loop_reach": lin.reach.tolist(),
        "closed_loop_abs": np.abs(fb.closed_loop).tolist(),
        "closed_loop": _complex(fb.closed_loop),
        "gain_max_N_m_per_unit": float(np.abs(fb.K).max()),
        "n_swings": n_swings, "seed": seed,
        "disturbed": {k: v for k, v in closed.items() if k != "swings"},
        "disturbed_swings": closed["swings"],
        "open_loop_disturbed": {k: v for k, v in opened.items() if k != "swings"},
        "undisturbed": {k: v for k, v in nominal.items() if k != "swings"},
        "basin": {"velocity_noise_rad_s": found["velocity_noise"][0],
                  "bar_error_m": found["bar_error"][0],
                  "searched_up_to": [found["velocity_noise"][1], found["bar_error"][1]],
                  "halvings": BASIN_HALVINGS, "n_swings": n_swings, "seed": seed},
    }


__all__ = ["Feedback", "Linearisation", "basin", "bisect_basin", "design_feedback",
           "disturbed_run", "dlqr", "hold_gait", "linearise", "run_closed_loop"]
