"""A ricochetal swing: hang, let go, fly, catch (issue 28 §2).

The swing starts as a continuous one: hanging from its pivot under the tailored control
of Chapter 4 (the hand-over, then the phase machine's pumping), re-tuned by the numbers
of strategy ``adaptive`` (``_adapt``: hand-over length, pumping, alert shift, hand-over
posture). At the let-go time ``t_r`` (a grid time after the hand-over) the pivot hand
opens and the body is the floating tree (``dynamics._floating``, ``sim.simulate_flight``):
in flight a PD law with the GRP row's gains holds a posture -- the posture at the let-go
plus searched offsets, as a gibbon shapes its inertia with its legs and free arm -- until
the grasping palm enters the target bar's grasp radius. That entry is located between
samples (``sim.flight_entry``) and caught with the same palm impulse as on the bar, from
the floating state (:func:`._reroot.catch` with the base's velocity).

θ = (the adaptive numbers, ``t_r`` s, the flight posture offsets rad) is chosen per swing
by the same cross-entropy search over whole batched rollouts as ``_adapt``. A candidate
that brings the palm within ``margin x grasp radius`` of the bar in flight, whose
work-energy residual on the bar and in flight stays within ``_adapt.RESIDUAL_BOUND``,
whose rear hand stays within :data:`HOLD_DRIFT_MAX` of its bar during the hand-over and
whose joints stay under :data:`SPEED_MAX`, beats every one that does not; among those
the swing energy the catch leaves about the new pivot decides (the more, the easier the
next flight), the catch's loss thereby included. The chosen θ is played again on the
ladder's grid with the catch located.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..backend import program, value_key
from ..control import TailoredParams, tailored_controller
from ..dynamics import HoldingBar, energy, floating_energy, palm
from ..model import Model
from ..sim import flight_palm, simulate_flight_steps, simulate_steps
from ._adapt import (
    RESIDUAL_BOUND,
    Adapt,
    adapted,
    cross_entropy,
    nominal_theta,
    theta_bounds,
    theta_names,
)
from ._reroot import _catch_core, mirror_map, reroot

#: rad, bound of every flight posture offset
FLIGHT_RANGE = 1.0
#: m, the largest drift of the rear hand from its bar during the hand-over a swing may have:
#: the holding-bar force is a stiff spring (eq. 4.9), and a hand torn far from its bar
#: stores energy the body does not have (the first, unconstrained searches found swings
#: that pulled it 0.6-1.6 m away and whipped a forearm at up to 870 rad/s). The tailored
#: continuous swings drift 0.03-0.07 m.
HOLD_DRIFT_MAX = 0.1
#: rad/s, the fastest any joint may turn up to the catch (the continuous swings: 45-70)
SPEED_MAX = 100.0
#: row of TailoredParams (control._tailored.PHASES) whose gains hold the flight posture
_GRP = 5


def ricochet_names(model: Model) -> tuple[str, ...]:
    """Names of θ's entries: the adaptive numbers, ``let_go_s``, ``fly_<joint>``."""
    return theta_names(model) + ("let_go_s",) + tuple(
        f"fly_{model.names[j]}" for j in range(model.n) if model.actuated[j])


def ricochet_bounds(model: Model, let_go: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(P,), (P,): θ's bounds; ``let_go`` (s, s) bounds ``t_r``."""
    lo, hi = theta_bounds(model)
    n_act = sum(bool(a) for a in model.actuated)
    return (np.concatenate([lo, [let_go[0]], np.full(n_act, -FLIGHT_RANGE)]),
            np.concatenate([hi, [let_go[1]], np.full(n_act, FLIGHT_RANGE)]))


def ricochet_nominal(model: Model, let_go: float) -> np.ndarray:
    """(P,) θ of the plan's own controller, letting go at ``let_go`` s, posture held."""
    n_act = sum(bool(a) for a in model.actuated)
    return np.concatenate([nominal_theta(model), [let_go], np.zeros(n_act)])


def flight_posture(t, q, qd, params):
    """(n,) N m: PD to ``target`` (``params = (target, kp, kd)``, each (n,))."""
    target, kp, kd = params
    return kp * (target - q) - kd * qd


def split_theta(model: Model, theta):
    """(adaptive θ, t_r, flight offsets (n,) with zeros on passive joints)."""
    k = len(theta_names(model))
    act = [j for j in range(model.n) if model.actuated[j]]
    off = jnp.zeros(model.n, theta.dtype).at[jnp.asarray(act)].set(theta[k + 1:])
    return theta[:k], theta[k], off


def _rollout(model, p, hold, theta, anchor, rear, target, q0, qd0, *, n_bar, n_fly, dt):
    """One candidate: the bar part (``n_bar`` steps), the let-go sample ``k_r`` and the
    flight from it (``n_fly`` steps). Returns ``(bar trajectory, k_r, flight, adapted
    params, hold)``."""
    dtype = model.mass.dtype
    m = model.replace(anchor=anchor)
    h = None if hold is None else dataclasses.replace(hold, bar=rear)
    th_a, t_r, off = split_theta(model, theta)
    pp, hh = adapted(m, dataclasses.replace(p, target=target), h, th_a)
    tr = simulate_steps(m, q0, qd0, jnp.asarray(dt, dtype), (m, pp), hh,
                        jnp.asarray(0.0, dtype), n_steps=n_bar, controller=tailored_controller)
    k_r = jnp.clip(jnp.round(t_r / dt).astype(jnp.int32), 1, n_bar)
    q, qd = tr.q[k_r], tr.qd[k_r]
    fly = (q + off, pp.kp[_GRP], pp.kd[_GRP])
    x0 = jnp.concatenate([anchor, q])
    v0 = jnp.concatenate([jnp.zeros(2, dtype), qd])
    fl = simulate_flight_steps(m, x0, v0, jnp.asarray(dt, dtype), fly, tr.t[k_r],
                       jnp.zeros((), jnp.int32), n_steps=n_fly, controller=flight_posture)
    return tr, k_r, fl, pp, hh


def _scores(model: Model, p: TailoredParams, hold: HoldingBar | None, *, n_bar: int,
            n_fly: int, dt: float, radius: float, margin: float):
    """The jitted batch score ``(thetas (B, P), anchor, rear, target, q0, qd0) -> (score,
    closest in flight m, swing energy left J, residual, energy lost J)`` (lower is
    better)."""
    rr = reroot(model, model.grasp_link, "distal")
    perm = np.asarray(mirror_map(rr, model))
    weight = jnp.sum(model.mass) * model.gravity

    def one(theta, anchor, rear, target, q0, qd0):
        tr, k_r, fl, pp, hh = _rollout(model, p, hold, theta, anchor, rear, target, q0, qd0,
                                      n_bar=n_bar, n_fly=n_fly, dt=dt)
        m = model.replace(anchor=anchor)
        pal = jax.vmap(lambda b, q: flight_palm(model, b, q))(fl.base, fl.q)
        d = jnp.linalg.norm(pal - target, axis=1)
        d = jnp.where(fl.t < fl.failed_at, d, jnp.inf)
        closest = jnp.min(d)
        i = jnp.argmax(d < radius)
        reached = (closest < margin * radius) & (tr.t[k_r] > pp.release) & jnp.isinf(
            tr.failed_at)
        # work-energy residuals / peak E_K: the bar part to the let-go, the flight to i
        ek, ep = jax.vmap(lambda q, qd: energy(m, q, qd))(tr.q, tr.qd)
        upto = jnp.arange(n_bar + 1) <= k_r
        r_bar = jnp.max(jnp.where(upto, jnp.abs(ek + ep - ek[0] - ep[0] - tr.work), 0.0))
        fk, fp = jax.vmap(lambda b, q, bv, qd: floating_energy(model, b, q, bv, qd))(
            fl.base, fl.q, fl.base_velocity, fl.qd)
        upto_f = jnp.arange(n_fly + 1) <= jnp.where(reached, i, n_fly)
        r_fly = jnp.max(jnp.where(upto_f, jnp.abs(fk + fp - fk[0] - fp[0] - fl.work), 0.0))
        peak = jnp.maximum(jnp.maximum(jnp.max(jnp.where(upto, ek, 0.0)),
                                       jnp.max(jnp.where(upto_f, fk, 0.0))), 1e-12)
        rel = jnp.maximum(r_bar, r_fly) / peak
        a2, q2, qd2, _, _ = _catch_core(model.replace(anchor=fl.base[i]), rr, perm, model,
                                        fl.q[i], fl.qd[i], fl.base_velocity[i])
        ek2, ep2 = energy(model.replace(anchor=a2), q2, qd2)
        left = ek2 + ep2 - weight * a2[1]
        lost = fk[i] + fp[i] - (ek2 + ep2)
        resolved = rel <= RESIDUAL_BOUND
        # the hand-over holds and no joint whips (HOLD_DRIFT_MAX, SPEED_MAX)
        held = tr.t <= (pp.release if hh is not None else -1.0)
        pal_bar = jax.vmap(lambda q: palm(m, q))(tr.q)
        drift = jnp.max(jnp.where(held, jnp.linalg.norm(pal_bar - rear, axis=1), 0.0))
        speed = jnp.maximum(jnp.max(jnp.where(upto[:, None], jnp.abs(tr.qd), 0.0)),
                            jnp.max(jnp.where(upto_f[:, None], jnp.abs(fl.qd), 0.0)))
        sane = (drift <= HOLD_DRIFT_MAX) & (speed <= SPEED_MAX)
        ok = reached & resolved & sane
        excess = jnp.maximum(drift / HOLD_DRIFT_MAX - 1, 0) + jnp.maximum(
            speed / SPEED_MAX - 1, 0)
        miss = 1e6 + jnp.maximum(closest, margin * radius) + 1e-2 * jnp.where(
            resolved, 0.0, rel / RESIDUAL_BOUND) + 1e-2 * excess
        score = jnp.where(ok, -1e-3 * left, jnp.where(jnp.isfinite(miss), miss, 1e9))
        return score, closest, jnp.where(ok, left, jnp.nan), rel, jnp.where(ok, lost, jnp.nan)

    return jax.jit(jax.vmap(one, in_axes=(0, None, None, None, None, None)))


def search_ricochet(model: Model, p: TailoredParams, hold: HoldingBar | None, start: tuple,
                    target, *, n_bar: int, n_fly: int, dt: float, radius: float,
                    spec: Adapt, let_go: tuple[float, float], index: int, progress=None
                    ) -> tuple[np.ndarray, dict]:
    """θ for one ricochetal swing from ``start = (anchor, rear, q0, qd0)`` to ``target``
    (module docstring) and what the search found: ``{"theta": {name: value},
    "closest_m", "swing_energy_J", "energy_lost_J", "residual", "rollouts", "rounds",
    "feasible"}``; ``progress(round, closest_m, feasible)`` after every round."""
    dtype = model.mass.dtype
    zero = jnp.zeros(2, dtype)
    model = model.replace(anchor=zero)
    p = dataclasses.replace(p, target=zero)
    hold = None if hold is None else dataclasses.replace(hold, bar=zero)
    score = program(("ricochet", model.name, model.names, n_bar, n_fly, float(dt),
                     float(radius), float(spec.margin), value_key(model, p, hold)),
                    lambda: _scores(model, p, hold, n_bar=n_bar, n_fly=n_fly, dt=dt,
                                    radius=radius, margin=spec.margin))
    args = tuple(jnp.asarray(x, dtype) for x in (*start[:2], target, *start[2:]))
    lo, hi = ricochet_bounds(model, let_go)
    rng = np.random.default_rng([spec.seed, index])
    best, best_s, parts, rounds = cross_entropy(
        lambda th: score(jnp.asarray(th, dtype), *args),
        ricochet_nominal(model, 0.5 * (let_go[0] + let_go[1])), lo, hi, spec, rng,
        (np.inf, np.nan, np.nan, np.nan), progress)
    return best, {"theta": dict(zip(ricochet_names(model), best.tolist(), strict=True)),
                  "closest_m": parts[0], "swing_energy_J": parts[1],
                  "energy_lost_J": parts[3], "residual": parts[2],
                  "rollouts": spec.batch * rounds, "rounds": rounds,
                  "feasible": bool(best_s < 1e6)}


def play_ricochet(model: Model, p: TailoredParams, hold: HoldingBar | None, start: tuple,
                  target, theta, *, n_bar: int, n_fly: int, dt: float, radius: float) -> dict:
    """Play θ's ricochetal swing from ``start = (anchor, rear, q0, qd0)`` on the grid of
    step ``dt``: the bar part to the let-go sample (``sim.simulate``, ``n_bar`` steps as the
    search, cut there), the flight from it
    (``sim.simulate_flight``, ``n_fly`` steps at most), the palm's entry into the grasp
    radius of ``target`` located (``sim.flight_entry``) and caught from flight. Returns
    ``{"bar": Trajectory, "flight": Flight, "t_let_go", "entry" (None: no catch),
    "params" and "hold" (the bar part's tailored parameters and hand-over, θ applied),
    "catch" (a :class:`._reroot.Catch` or None), "flight_s", "flight_length_m" (the COM's
    horizontal travel), "let_go_speed_m_s" (the COM's), "catch_speed_m_s" (the palm's)}``."""
    from ..dynamics import com_state
    from ..sim import RK4, Trajectory, flight_entry, simulate, simulate_flight
    from ._reroot import catch

    anchor, rear, q0, qd0 = start
    dtype = model.mass.dtype
    m = model.replace(anchor=jnp.asarray(anchor, dtype))
    h = None if hold is None else dataclasses.replace(hold, bar=jnp.asarray(rear, dtype))
    theta = jnp.asarray(theta, dtype)
    th_a, t_r, off = split_theta(model, theta)
    pp, hh = adapted(m, dataclasses.replace(p, target=jnp.asarray(target, dtype)), h, th_a)
    # the bar part as the search played it: n_bar steps (one program for every swing),
    # cut at the let-go sample
    k_r = min(max(1, int(round(float(t_r) / dt))), n_bar)
    full = jax.device_get(simulate(m, q0, qd0, solver=RK4(dt), n_steps=n_bar,
                                   controller=tailored_controller, params=(m, pp), hold=hh))
    keep = slice(0, k_r + 1)
    bar = Trajectory(t=full.t[keep], q=full.q[keep], qd=full.qd[keep], tau=full.tau[keep],
                     work=full.work[keep], failed_at=np.asarray(
                         full.failed_at if full.failed_at <= full.t[k_r] else np.inf, dtype),
                     mode=None if full.mode is None else full.mode[keep],
                     switches=None if full.switches is None else full.switches[keep],
                     unlocated=full.unlocated)
    bar = jax.device_put(bar).check()
    t_let = float(bar.t[-1])
    q, qd = bar.q[-1], bar.qd[-1]
    params = (q + off, pp.kp[_GRP], pp.kd[_GRP])
    b0 = jnp.asarray(anchor, dtype)
    fl = simulate_flight(m, q, qd, b0, jnp.zeros(2, dtype), solver=RK4(dt), n_steps=n_fly,
                         controller=flight_posture, params=params, t0=t_let).check()
    entry = flight_entry(m, fl, np.asarray(target, float), radius, controller=flight_posture,
                         params=params)
    c0, v0 = com_state(m, b0, q, jnp.zeros(2, dtype), qd)
    out = {"bar": bar, "flight": fl, "t_let_go": t_let, "entry": entry, "catch": None,
           "params": (m, pp), "hold": hh,
           "let_go_speed_m_s": float(jnp.linalg.norm(v0)), "flight_s": float("nan"),
           "flight_length_m": float("nan"), "catch_speed_m_s": float("nan")}
    if entry is not None:
        mb = m.replace(anchor=jnp.asarray(entry["base"], dtype))
        c = catch(mb, entry["q"], entry["qd"], base_velocity=entry["base_velocity"])
        c1, _ = com_state(m, jnp.asarray(entry["base"], dtype), jnp.asarray(entry["q"]),
                          jnp.asarray(entry["base_velocity"]), jnp.asarray(entry["qd"]))
        out.update(catch=c, flight_s=entry["t"] - t_let,
                   flight_length_m=float(c1[0] - c0[0]), catch_speed_m_s=c.palm_speed)
    return out


__all__ = ["FLIGHT_RANGE", "flight_posture", "play_ricochet", "ricochet_bounds",
           "ricochet_names", "ricochet_nominal", "search_ricochet", "split_theta"]
