"""Swings that adapt to the next bar: the tailored controller re-tuned at every swing.

The tailored control of Chapter 4 (with the hold-arm phase, §4.3.2) is tuned for one bar
spacing. On a ladder of unknown bars, strategy ``adaptive`` keeps its phase machine and
gains and, before each swing, chooses a few of its numbers for *this* swing — from the
state the last catch left and the position of the next bar — by a batched search over
whole rollouts (the cross-entropy method: sample, keep the best eighth, refit, repeat;
``rounds`` of them, and on up to ``max_rounds`` while no candidate reaches the margin):

* ``release_scale`` — the hand-over's length, × the plan's ``release_s``;
* ``pump_scale`` — the desired joint velocities of the downswing rows (SFD, SBD: the
  stretch that pumps energy in), ×;
* ``alert_shift`` (rad) — added to the alert angle (``alert_rule = "scene"``) and to the
  alert lead (``"reach"``): when GRP begins;
* ``hold_<joint>`` (rad) — added to every actuated joint's HLD desired angle: the posture
  the body takes while both hands hold.

θ = 0 offsets and unit scales are the plan's own controller. Each candidate swing is the
full rollout at the ladder's step; its score is lexicographic: a candidate whose palm
comes within ``margin × grasp radius`` of the target bar after the release beats every
one that does not. Among those, with ``lookahead``, the next swing decides: from the state
this candidate's catch leaves (the catch's impulse applied, ``_reroot``) the plan's own
controller (θ nominal) swings at the bar after, and the nearer it gets (down to the
margin) the better — a swing is chosen for the swing it leaves, not only for its own
catch; ties, and the last swing, go to the swing energy the catch leaves (kinetic plus
potential about the new pivot: the more, the easier the next swing). A candidate that
never gets there is ranked by its closest sampled approach. A candidate the step does not
resolve is not a swing: its work-energy residual (``experiments._accuracy``: ``max |E(t) −
E(0) − W(t)|`` up to the catch, over the peak kinetic energy) must stay within
:data:`RESIDUAL_BOUND`, half the reports' tolerance, or it ranks with those that miss (an
unresolved whip can look like the best catch, and the search would find it). The chosen θ
is played by the
ordinary swing path (the grasp located between samples, the catch applied), and recorded
so a resumed traverse replays it.

Sampling is seeded by ``(seed, swing index)``: a swing's search depends only on its start,
its bar and the plan, so a resumed traverse ends where an uninterrupted one does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..backend import program, value_key
from ..control import TailoredParams, tailored_controller
from ..dynamics import HoldingBar, energy, palm
from ..experiments import ENERGY_TOLERANCE
from ..model import Model
from ..sim import simulate_steps
from ._reroot import _catch_core, mirror_map, reroot

#: bounds of θ's leading entries: release scale, pump scale, alert shift (rad)
LEADING = (("release_scale", 0.6, 1.4), ("pump_scale", 0.5, 1.6), ("alert_shift", -0.4, 0.4))
#: rad, bound of every HLD posture offset
HOLD_RANGE = 0.6
#: rows of TailoredParams (control._tailored.PHASES): HLD, SFD, SBD
_HLD, _SFD, _SBD = 0, 1, 3
#: largest work-energy residual / peak E_K a candidate swing may have (module docstring)
RESIDUAL_BOUND = 0.5 * ENERGY_TOLERANCE


@dataclass(frozen=True)
class Adapt:
    """The per-swing search of strategy ``adaptive`` (module docstring)."""

    batch: int = 64        # candidate swings per round
    rounds: int = 3        # cross-entropy rounds
    max_rounds: int = 12   # rounds while no candidate reaches the margin
    margin: float = 0.5    # the closest approach a candidate must reach, × grasp radius
    lookahead: bool = True  # rank by the plan's own next swing too (module docstring)
    seed: int = 0


def theta_names(model: Model) -> tuple[str, ...]:
    """Names of θ's entries for ``model`` (module docstring)."""
    return tuple(n for n, _, _ in LEADING) + tuple(
        f"hold_{model.names[j]}" for j in range(model.n) if model.actuated[j])


def theta_bounds(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """(P,), (P,): θ's lower and upper bounds."""
    n_act = sum(bool(a) for a in model.actuated)
    lo = np.array([b[1] for b in LEADING] + [-HOLD_RANGE] * n_act)
    hi = np.array([b[2] for b in LEADING] + [HOLD_RANGE] * n_act)
    return lo, hi


def nominal_theta(model: Model) -> np.ndarray:
    """(P,) θ of the plan's own controller."""
    n_act = sum(bool(a) for a in model.actuated)
    return np.array([1.0, 1.0, 0.0] + [0.0] * n_act)


def adapted(model: Model, p: TailoredParams, hold: HoldingBar | None, theta
            ) -> tuple[TailoredParams, HoldingBar | None]:
    """The tailored parameters and hand-over hold with θ applied (module docstring)."""
    th = jnp.asarray(theta, p.kp.dtype)
    act = jnp.asarray([j for j in range(model.n) if model.actuated[j]], jnp.int32)
    vel = p.velocity.at[_SFD].multiply(th[1]).at[_SBD].multiply(th[1])
    angle = p.angle.at[_HLD, act].add(th[len(LEADING):])
    rel = p.release * th[0]
    p2 = dataclasses.replace(p, release=rel, velocity=vel, angle=angle,
                             alert_angle=p.alert_angle + th[2],
                             alert_lead=p.alert_lead + th[2])
    h2 = None if hold is None else dataclasses.replace(hold, release=rel)
    return p2, h2


def _scores(model: Model, p: TailoredParams, hold: HoldingBar | None, *, n_steps: int,
            dt: float, radius: float, margin: float, lookahead: bool):
    """The jitted batch score ``(thetas (B, P), anchor, rear, target, q0, qd0, after) ->
    (B,)`` (lower is better) and its parts; ``after`` (2,) m is the bar after the target
    (nan: none)."""
    rr = reroot(model, model.grasp_link, "distal")
    perm = np.asarray(mirror_map(rr, model))
    dtype = model.mass.dtype
    t = dt * jnp.arange(n_steps + 1, dtype=dtype)
    weight = jnp.sum(model.mass) * model.gravity

    def closest_of(anchor, rear, target, q0, qd0, theta):
        """(closest sampled approach after the release (m), the first sample inside the
        grasp radius, the trajectory, the model) of one swing."""
        m = model.replace(anchor=anchor)
        h = None if hold is None else dataclasses.replace(hold, bar=rear)
        pp, hh = adapted(m, dataclasses.replace(p, target=target), h, theta)
        tr = simulate_steps(m, q0, qd0, jnp.asarray(dt, dtype), (m, pp), hh,
                            jnp.asarray(0.0, dtype), n_steps=n_steps,
                            controller=tailored_controller)
        d = jnp.linalg.norm(jax.vmap(lambda a: palm(m, a))(tr.q) - target, axis=1)
        d = jnp.where((t > pp.release) & (t < tr.failed_at), d, jnp.inf)
        return jnp.min(d), jnp.argmax(d < radius), tr, m

    def residual(m, tr, i):
        """Work-energy residual / peak E_K over the samples up to ``i``."""
        ek, ep = jax.vmap(lambda q, qd: energy(m, q, qd))(tr.q, tr.qd)
        upto = jnp.arange(n_steps + 1) <= i
        r = jnp.max(jnp.where(upto, jnp.abs(ek + ep - ek[0] - ep[0] - tr.work), 0.0))
        return r / jnp.maximum(jnp.max(jnp.where(upto, ek, 0.0)), 1e-12)

    nominal = jnp.asarray(nominal_theta(model), dtype)

    def one(theta, anchor, rear, target, q0, qd0, after):
        closest, i, tr, m = closest_of(anchor, rear, target, q0, qd0, theta)
        reached = closest < margin * radius
        rel = residual(m, tr, jnp.where(reached, i, n_steps))
        a2, q2, qd2, _, _ = _catch_core(m, rr, perm, model, tr.q[i], tr.qd[i])
        ek, ep = energy(model.replace(anchor=a2), q2, qd2)
        left = ek + ep - weight * a2[1]  # J, swing energy about the new pivot
        resolved = rel <= RESIDUAL_BOUND
        ok = reached & resolved
        s = -1e-3 * left
        if lookahead:  # how near the plan's own controller then gets to the bar after
            has_next = jnp.all(jnp.isfinite(after))
            nxt, _, _, _ = closest_of(a2, anchor, jnp.where(has_next, after, target), q2,
                                      qd2, nominal)
            s = s + jnp.where(has_next, 10.0 * jnp.maximum(nxt, margin * radius), 0.0)
        # not a catch: ranked by how far it stays, and 1 cm per bound the residual exceeds
        miss = 1e6 + jnp.maximum(closest, margin * radius) + 1e-2 * jnp.where(
            resolved, 0.0, rel / RESIDUAL_BOUND)
        return (jnp.where(ok, s, jnp.where(jnp.isfinite(miss), miss, 1e9)), closest,
                jnp.where(ok, left, jnp.nan), rel)

    return jax.jit(jax.vmap(one, in_axes=(0, None, None, None, None, None, None)))


def cross_entropy(evaluate, mu, lo, hi, spec: Adapt, rng, parts, progress=None):
    """The cross-entropy search of ``adapt_swing`` (module docstring): ``spec.batch``
    candidates per round drawn about ``mu`` (spread a quarter of the bounds at first), the
    best so far kept in every batch, the best eighth refitted; ``spec.rounds`` rounds, and
    up to ``spec.max_rounds`` while no candidate scores below 1e6. ``evaluate(thetas (B, P))
    -> (scores (B,), *parts (B,) each)``; ``parts`` the best's parts before any round.
    Returns ``(best θ, its score, its parts, rounds)``; ``progress(round, parts[0],
    feasible)`` after every round."""
    sd = (hi - lo) / 4
    best, best_s = np.asarray(mu, float).copy(), np.inf
    n_elite = max(2, spec.batch // 8)
    rounds = 0
    while rounds < spec.rounds or (best_s >= 1e6 and rounds < spec.max_rounds):
        rounds += 1
        th = np.clip(mu + sd * rng.standard_normal((spec.batch, mu.size)), lo, hi)
        th[0] = best  # the best so far stays in the batch (round 1: the plan's own)
        s, *rest = (np.asarray(x) for x in evaluate(th))
        i = int(np.argmin(s))
        if s[i] < best_s:
            best, best_s = th[i].copy(), float(s[i])
            parts = tuple(float(x[i]) for x in rest)
        if progress is not None:
            progress(rounds, parts[0], best_s < 1e6)
        elite = th[np.argsort(s)[:n_elite]]
        mu, sd = elite.mean(axis=0), elite.std(axis=0) + 1e-3 * (hi - lo)
    return best, best_s, parts, rounds


def adapt_swing(model: Model, p: TailoredParams, hold: HoldingBar | None, start: tuple,
                target, *, n_steps: int, dt: float, radius: float, spec: Adapt,
                index: int, after=None, progress=None) -> tuple[np.ndarray, dict]:
    """θ for one swing from ``start = (anchor, rear, q0, qd0)`` to ``target`` with
    ``after`` the bar beyond it (None: the last; module docstring) and what the search
    found: ``{"theta": {name: value}, "closest_m", "swing_energy_J", "residual",
    "rollouts", "rounds", "feasible"}`` (the last: some candidate reached the margin within
    :data:`RESIDUAL_BOUND`); ``progress(round,
    closest_m, feasible)`` after every round."""
    dtype = model.mass.dtype
    zero = jnp.zeros(2, dtype)  # what varies per swing is an argument, not a constant
    model = model.replace(anchor=zero)
    p = dataclasses.replace(p, target=zero)
    hold = None if hold is None else dataclasses.replace(hold, bar=zero)
    score = program(("adapt", model.name, model.names, n_steps, float(dt), float(radius),
                     float(spec.margin), spec.lookahead, value_key(model, p, hold)),
                    lambda: _scores(model, p, hold, n_steps=n_steps, dt=dt, radius=radius,
                                    margin=spec.margin, lookahead=spec.lookahead))
    after = np.full(2, np.nan) if after is None else after
    args = tuple(jnp.asarray(x, dtype) for x in (*start[:2], target, *start[2:], after))
    lo, hi = theta_bounds(model)
    rng = np.random.default_rng([spec.seed, index])
    best, best_s, (best_c, best_e, best_r), rounds = cross_entropy(
        lambda th: score(jnp.asarray(th, dtype), *args), nominal_theta(model), lo, hi, spec,
        rng, (np.inf, np.nan, np.nan), progress)
    names = theta_names(model)
    return best, {"theta": dict(zip(names, best.tolist(), strict=True)),
                  "closest_m": best_c, "swing_energy_J": best_e, "residual": best_r,
                  "rollouts": spec.batch * rounds, "rounds": rounds,
                  "feasible": bool(best_s < 1e6)}
